"""A sweep end to end: check the input, run what is missing, write the figures."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from armvision.sweep import results
from armvision.sweep.cluster import SweepRun, check_address, execute, require_ray
from armvision.sweep.plan import SweepSpec, UnitStore


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep produced: its units and figures, and where they went."""

    run: SweepRun
    summary: dict[str, Any]
    out: Path


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    address: str | None = None,
    cpus: int | None = None,
    stream: TextIO | None = sys.stderr,
) -> SweepOutcome:
    """Run every unit of ``spec`` missing from ``out``, then write its figures there.

    Every check (the folder, Ray installed, ``address`` answering) comes before anything
    is written. Finished units are kept in ``out/units/`` as they arrive; ``summary.json``,
    ``units.csv`` and ``report.html`` are written at the end, over every finished unit
    (units that failed are listed in ``summary.json``).

    Parameters
    ----------
    spec : SweepSpec
    out : path
    address : str, optional
        None: start Ray on this machine with its cores (or ``cpus``); ``"auto"``,
        ``"HOST:PORT"`` or ``"ray://HOST:PORT"``: join that cluster.
    cpus : int, optional
        CPUs of a Ray started here (default: all cores).
    stream : text stream or None
        Progress; None for silence.

    Raises
    ------
    InputError
        Bad folder, Ray missing, address unreachable.
    SweepInterrupted
        Ctrl-C (the finished units are kept).
    """
    store = UnitStore(out)
    store.check(spec)
    require_ray()
    check_address(address)
    run = execute(spec, store, address=address, cpus=cpus, stream=stream)
    cluster = run.cluster.as_dict() if run.cluster is not None else None
    figures = results.summary(
        spec, run.records, run.failed, cluster=cluster, wall_s=run.wall_s, start_s=run.start_s
    )
    store.open(spec)
    results.write(store.out, spec, figures, results.units_csv(spec, run.records))
    if stream is not None:
        stream.write(
            f"  {run.ran} units run, {len(run.records) - run.ran} kept from before, "
            f"{len(run.failed)} failed; figures in {store.out / 'report.html'}\n"
        )
    return SweepOutcome(run, figures, store.out)
