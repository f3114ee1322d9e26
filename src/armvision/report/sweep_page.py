"""The report of a sweep: ``report.html``, each task's figures with their spread over seeds.

Per task and condition: one small panel per metric with every method's mean and its
95 % interval as an error bar, and a table of the same numbers (mean, standard deviation,
interval, seeds counted), read from ``summary.json``'s content so the page cannot disagree
with it. Self-contained like the run report (images as data URIs).
"""

from __future__ import annotations

import html
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

from matplotlib.figure import Figure

from armvision.report.labels import format_number, unit_of
from armvision.report.page import _CSS, _data_uri
from armvision.report.plots import OURS, SEED

#: Display names and colours of the methods.
METHOD_NAMES = {"ours": "armvision", "seed": "seed baseline"}
METHOD_COLOURS = {"ours": OURS, "seed": SEED}


def _unit_of_name(name: str) -> str:
    """The unit of a flattened metric name (``"q2 rmse_rad"``), as the report names it."""
    return unit_of(tuple(name.split()))


def spread_text(spread: Mapping[str, Any]) -> str:
    """``"0.0031 [0.0028, 0.0034]"``: the mean and its interval (the mean alone for n = 1)."""
    mean = spread.get("mean")
    interval = spread.get("ci95")
    if mean is None:
        return "n/a"
    if not interval:
        return format_number(mean)
    return f"{format_number(mean)} [{format_number(interval[0])}, {format_number(interval[1])}]"


def seed_independent(table: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> bool:
    """True when more than one seed ran and every figure was the same at each."""
    spreads = [s for by_method in table.values() for s in by_method.values()]
    return bool(spreads) and all(
        s.get("n", 0) > 1 and s.get("min") == s.get("max")
        for s in spreads
        if s.get("mean") is not None
    )


def errorbar_figure(
    table: Mapping[str, Mapping[str, Mapping[str, Any]]], methods: Sequence[str], title: str
) -> Figure:
    """Small multiples, one panel per metric: each method's mean with its 95 % interval.

    A panel whose values are all positive and more than 20 times apart is drawn on a log
    scale (armvision's millimetres beside the baseline's metres).

    Parameters
    ----------
    table : dict
        ``{metric: {method: spread}}`` (see :func:`armvision.sweep.stats.spread`).
    methods : sequence of str
    title : str
    """
    names = list(table)
    columns = min(4, max(1, len(names)))
    rows = max(1, math.ceil(len(names) / columns))
    fig = Figure(figsize=(2.1 * columns + 0.6, 1.55 * rows + 0.7), dpi=100, layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False)
    for index, ax in enumerate(axes.flat):
        if index >= len(names):
            ax.set_visible(False)
            continue
        name = names[index]
        shown: list[float] = []
        for position, method in enumerate(methods):
            spread = table[name].get(method)
            if not spread or spread.get("mean") is None:
                continue
            mean = spread["mean"]
            interval = spread.get("ci95")
            error = None
            shown.append(mean)
            if interval:
                error = [[mean - interval[0]], [interval[1] - mean]]
                shown += list(interval)
            ax.errorbar(
                [position],
                [mean],
                yerr=error,
                fmt="o",
                ms=4,
                capsize=4,
                color=METHOD_COLOURS.get(method, "#444444"),
                label=METHOD_NAMES.get(method, method),
            )
        # Methods far apart (mm against m) share a panel on a log scale, so both bars show.
        if shown and min(shown) > 0 and max(shown) / min(shown) > 20:
            ax.set_yscale("log")
        unit = _unit_of_name(name)
        ax.set_title(f"{name} ({unit})" if unit else name, fontsize=8)
        ax.set_xticks(range(len(methods)), [METHOD_NAMES.get(m, m) for m in methods], fontsize=7)
        ax.set_xlim(-0.6, len(methods) - 0.4)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(title, fontsize=10)
    return fig


def _png(fig: Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()


def _intro(summary: Mapping[str, Any]) -> str:
    seeds = summary.get("seeds", 0)
    units = summary.get("units", {})
    cluster = summary.get("cluster") or {}
    where = ""
    if cluster:
        where = (
            f" on Ray ({cluster.get('address')}, {cluster.get('nodes')} node(s), "
            f"{format_number(cluster.get('cpus'))} CPUs)"
        )
    failed = units.get("failed", 0)
    return (
        f"Every task below was run with {seeds} seeds (0 to {seeds - 1}), "
        f"{format_number(summary.get('duration_s'))} s per timed task at 30 Hz, light sweep "
        f"on; {units.get('done', 0)} of {units.get('total', 0)} units finished"
        f"{f', {failed} failed' if failed else ''}{where}. Each figure is the mean over "
        f"seeds with its {summary.get('interval', '')}. Angles in rad, positions in m in the "
        f"base frame. armvision {summary.get('armvision', '')}."
    )


def html_page(summary: Mapping[str, Any]) -> str:
    """The sweep report as one self-contained HTML page, from ``summary.json``'s content."""
    methods = list(summary.get("methods", ("ours", "seed")))
    title = "armvision: the coursework over seeds"
    parts = [
        "<!DOCTYPE html>",
        "<html lang='en'><head><meta charset='utf-8'>",
        f"<title>{title}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>{title}</h1>",
        f"<p>{html.escape(_intro(summary))}</p>",
    ]
    failed = summary.get("failed") or []
    if failed:
        parts.append("<table><tr><th>failed unit</th><th>error</th></tr>")
        parts += [
            f"<tr><td>{html.escape(f['unit'])}</td><td class='text'>"
            f"{html.escape(f['error'])}</td></tr>"
            for f in failed
        ]
        parts.append("</table>")
    for task, entry in summary.get("tasks", {}).items():
        heading = f"Task {task}: {entry.get('title', '')}"
        parts.append(f"<h2 id='task-{html.escape(task)}'>{html.escape(heading)}</h2>")
        for condition, table in entry.get("conditions", {}).items():
            if not table:
                continue
            parts.append(f"<p class='note'>condition: {html.escape(condition)}</p>")
            if seed_independent(table):
                parts.append(
                    "<p class='note'>Every figure is the same at every seed: this task's "
                    "run does not depend on the seed (its paths, light and placements are "
                    "fixed), so the interval has zero width.</p>"
                )
            figure = errorbar_figure(table, methods, f"{heading} ({condition})")
            parts.append(
                f"<img alt='{html.escape(task)} mean and 95 % interval per metric' "
                f"src='{_data_uri('errorbars.png', _png(figure))}'>"
            )
            head = "".join(
                f"<th>{html.escape(METHOD_NAMES.get(m, m))}: mean [95 % CI]</th>"
                f"<th>std</th><th>n</th>"
                for m in methods
            )
            parts.append(f"<table><tr><th>metric</th><th>unit</th>{head}</tr>")
            for name, by_method in table.items():
                cells = ""
                for method in methods:
                    spread = by_method.get(method) or {}
                    css = " class='ours'" if method == "ours" else " class='seed'"
                    cells += (
                        f"<td{css}>{html.escape(spread_text(spread))}</td>"
                        f"<td>{format_number(spread.get('std'))}</td>"
                        f"<td>{format_number(spread.get('n'))}</td>"
                    )
                parts.append(
                    f"<tr><td>{html.escape(name)}</td><td>{_unit_of_name(name)}</td>{cells}</tr>"
                )
            parts.append("</table>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
