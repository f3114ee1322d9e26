"""A sweep's figures on disk: ``summary.json``, ``units.csv`` and ``report.html``.

All three are written at once (temporary names, then renamed) from the finished units'
records, so they always agree with each other and with ``units/``.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from armvision import __version__
from armvision.io import AtomicWriter
from armvision.report.sweep_page import html_page
from armvision.sweep.plan import SweepSpec, Unit
from armvision.sweep.stats import INTERVAL, aggregate, method_values


def summary(
    spec: SweepSpec,
    records: Mapping[Unit, Mapping[str, Any]],
    failed: Mapping[Unit, str],
    *,
    cluster: Mapping[str, Any] | None = None,
    wall_s: float | None = None,
    start_s: float | None = None,
) -> dict[str, Any]:
    """The sweep's figures, for ``summary.json`` and the report.

    ``tasks[task]["conditions"][condition][metric][method]`` holds ``n``, ``mean``,
    ``std``, ``ci95``, ``min``, ``max`` over seeds (see :data:`INTERVAL`).
    """
    ordered = [records[u] for u in spec.units() if u in records]
    table = aggregate(ordered, spec.methods)
    titles = {r["task"]: r.get("title", "") for r in ordered}
    seconds = [float(r["seconds"]) for r in ordered if r.get("seconds") is not None]
    sizes = [int(r["result_bytes"]) for r in ordered if r.get("result_bytes") is not None]
    return {
        "armvision": __version__,
        "interval": INTERVAL,
        **spec.settings(),
        "seeds": len(spec.seeds),
        "tasks_run": list(spec.tasks),
        "methods": list(spec.methods),
        "conditions": list(spec.conditions),
        "units": {"total": len(spec.units()), "done": len(ordered), "failed": len(failed)},
        "failed": [{"unit": u.key, "error": failed[u]} for u in sorted(failed)],
        "tasks": {
            task: {"title": titles.get(task, ""), "conditions": table[task]}
            for task in spec.tasks
            if task in table
        },
        "unit_seconds": {
            "total": sum(seconds),
            "mean": sum(seconds) / len(seconds) if seconds else None,
        },
        "result_bytes_per_unit": max(sizes) if sizes else None,
        "cluster": dict(cluster) if cluster else None,
        "wall_time_s": wall_s,
        "ray_start_s": start_s,
    }


def units_csv(spec: SweepSpec, records: Mapping[Unit, Mapping[str, Any]]) -> str:
    """One row per unit and method: task, condition, seed, method, seconds, every metric."""
    rows = []
    columns: dict[str, None] = {}
    in_order = sorted(spec.units(), key=lambda u: (spec.tasks.index(u.task), u.condition, u.seed))
    for unit in in_order:
        record = records.get(unit)
        if record is None:
            continue
        for method, values in method_values(record["metrics"], spec.methods).items():
            columns.update(dict.fromkeys(values))
            rows.append((unit, method, float(record.get("seconds", float("nan"))), values))
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    names = list(columns)
    writer.writerow(["task", "condition", "seed", "method", "unit_seconds", *names])
    for unit, method, seconds, values in rows:
        cells = [f"{values[n]:.9g}" if n in values else "" for n in names]
        writer.writerow([unit.task, unit.condition, unit.seed, method, f"{seconds:.3f}", *cells])
    return buffer.getvalue()


def write(out: Path, spec: SweepSpec, run_summary: Mapping[str, Any], csv_text: str) -> None:
    """Put ``summary.json``, ``units.csv`` and ``report.html`` into ``out`` at once."""
    with AtomicWriter(out) as writer:
        writer.write_json("summary.json", dict(run_summary))
        writer.write_text("units.csv", csv_text)
        writer.write_text("report.html", html_page(run_summary))
