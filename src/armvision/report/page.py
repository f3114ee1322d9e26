"""The report of a run: ``report.md`` and a self-contained ``report.html``.

For each task: what was measured and how, a table of our figures against the seed
baseline's (read from the task's ``metrics.json`` content, so the report cannot disagree
with it), the task's own tables (the FK table of 3.1), and its plots. The HTML embeds
every image as a data URI, so the one file can be mailed or published as it is.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

#: Units of the metric names, for the table headers.
_UNITS = {
    "rad": ("q1", "q2", "q3", "q4"),
    "m": ("target", "box", "mean", "max", "rms", "min_clearance"),
}


@dataclass(frozen=True)
class TaskPage:
    """What the report shows of one task.

    Attributes
    ----------
    name, title : str
    description : str
        Markdown.
    metrics : dict
        The task's ``metrics.json`` content.
    tables : dict of str to str
        Extra Markdown tables (file name to text), shown as they are.
    images : dict of str to bytes
        Image files of the task (name to PNG or GIF bytes), in display order.
    seconds : float
        Wall time of the task.
    """

    name: str
    title: str
    description: str
    metrics: Mapping[str, Any]
    tables: Mapping[str, str]
    images: Mapping[str, bytes]
    seconds: float


def format_number(value: Any) -> str:
    """A metric as the report prints it (4 significant digits; integers as they are)."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "n/a"
        return f"{value:.4g}"
    return str(value)


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, Mapping):
        for key, sub in value.items():
            _flatten(f"{prefix} {key}".strip(), sub, out)
    else:
        out[prefix] = value


def comparison_rows(metrics: Mapping[str, Any]) -> list[tuple[str, Any, Any]]:
    """Rows ``(metric, ours, seed)`` of every figure both methods report.

    Nested dicts flatten to names such as ``"q2 rmse"``; figures only one side has (our
    variants, e.g. ``"no_nullspace rms"``) get a row with None on the other side.
    """
    ours: dict[str, Any] = {}
    seed: dict[str, Any] = {}
    _flatten("", metrics.get("ours", {}), ours)
    _flatten("", metrics.get("seed", {}), seed)
    names = list(ours) + [n for n in seed if n not in ours]
    return [(n, ours.get(n), seed.get(n)) for n in names]


def other_rows(metrics: Mapping[str, Any]) -> list[tuple[str, Any]]:
    """The run's own figures (frames, duration...), not a method's.

    Scalars, and dicts of scalars as one ``"a 1, b 2"`` row; dicts of dicts go to
    :func:`grids`.
    """
    out = []
    for key, value in metrics.items():
        if key in ("ours", "seed") or _is_grid(value):
            continue
        if isinstance(value, Mapping):
            value = ", ".join(f"{k} {format_number(v)}" for k, v in value.items())
        out.append((key, value))
    return out


def _is_grid(value: Any) -> bool:
    return (
        isinstance(value, Mapping)
        and bool(value)
        and all(isinstance(v, Mapping) for v in value.values())
    )


def grids(metrics: Mapping[str, Any]) -> list[tuple[str, list[str], list[tuple[str, list]]]]:
    """Run figures shaped as a table (e.g. ``hidden_frames``: sphere by view).

    Returns ``(title, column names, [(row name, values), ...])`` per table.
    """
    out = []
    for key, value in metrics.items():
        if key in ("ours", "seed") or not _is_grid(value):
            continue
        columns = list(dict.fromkeys(c for row in value.values() for c in row))
        rows = [(name, [row.get(c) for c in columns]) for name, row in value.items()]
        out.append((key, columns, rows))
    return out


def _unit(metric: str) -> str:
    head = metric.split()[0]
    for unit, names in _UNITS.items():
        if head in names:
            return unit
    return ""


def markdown(
    pages: list[TaskPage], summary: Mapping[str, Any], animation: str | None = None
) -> str:
    """The whole report as Markdown; images referenced as ``<task>/<file>``.

    ``animation`` is the path of the annotated GIF shown under the introduction.
    """
    lines = [
        "# armvision: the coursework, reproduced",
        "",
        _intro(summary),
        "",
    ]
    if animation:
        lines += [f"![both camera views with the estimates drawn over them]({animation})", ""]
    lines += [
        "| task | title | wall time (s) |",
        "|---|---|---|",
    ]
    lines += [f"| {p.name} | {p.title} | {p.seconds:.1f} |" for p in pages]
    for page in pages:
        lines += ["", f"## Task {page.name}: {page.title}", "", page.description, ""]
        lines += _comparison_table(page.metrics)
        extra = other_rows(page.metrics)
        if extra:
            lines += ["", "| run | value |", "|---|---|"]
            lines += [f"| {name} | {format_number(v)} |" for name, v in extra]
        for title, columns, rows in grids(page.metrics):
            lines += [
                "",
                f"| {title} | " + " | ".join(columns) + " |",
                "|---|" + "---|" * len(columns),
            ]
            lines += [
                f"| {name} | " + " | ".join(format_number(v) for v in values) + " |"
                for name, values in rows
            ]
        for text in page.tables.values():
            lines += ["", text.rstrip()]
        for name in page.images:
            lines += ["", f"![{page.name} {name}]({page.name}/{name})"]
    return "\n".join(lines) + "\n"


def _comparison_table(metrics: Mapping[str, Any]) -> list[str]:
    rows = comparison_rows(metrics)
    if not rows:
        return []
    lines = ["| metric | unit | armvision | seed baseline |", "|---|---|---|---|"]
    lines += [
        f"| {name} | {_unit(name)} | {format_number(ours)} | {format_number(seed)} |"
        for name, ours, seed in rows
    ]
    return lines


def _intro(summary: Mapping[str, Any]) -> str:
    return (
        f"Every task of the two-camera robot vision and control coursework, run in "
        f"armvision's MuJoCo world ({summary.get('duration_s', 60):g} s per timed task "
        f"at 30 Hz, light sweep on, seed {summary.get('seed', 0)}), with armvision's "
        f"methods and the seed team's published ones side by side. Angles in rad, "
        f"positions in m in the base frame (the world moved up 0.5 m to joint 1). "
        f"Ground truth comes from the simulator; the estimators and controllers never "
        f"see it. armvision {summary.get('armvision', '')}."
    )


def _mime(name: str) -> str:
    return "image/gif" if name.endswith(".gif") else "image/png"


def _md_inline(text: str) -> str:
    """The little Markdown the descriptions use (``code``), escaped for HTML."""
    parts = html.escape(text).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def _md_table_to_html(text: str) -> str:
    rows = [r.strip() for r in text.strip().splitlines() if r.strip().startswith("|")]
    body = [r for r in rows if not set(r.replace("|", "").strip()) <= set("-: ")]
    notes = [r for r in text.strip().splitlines() if r.strip() and not r.strip().startswith("|")]
    out = ["<table>"]
    for i, row in enumerate(body):
        cells = [c.strip() for c in row.strip("|").split("|")]
        tag = "th" if i == 0 else "td"
        out.append("<tr>" + "".join(f"<{tag}>{_md_inline(c)}</{tag}>" for c in cells) + "</tr>")
    out.append("</table>")
    out += [f"<p class='note'>{_md_inline(n)}</p>" for n in notes]
    return "\n".join(out)


_CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; margin: 2em auto;
       max-width: 60em; color: #222; line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.7em; } h2 { margin-top: 2em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child, td.text { text-align: left; }
th { background: #f1f4f9; }
td.ours { color: #1f5fbf; font-weight: 600; } td.seed { color: #b35f00; }
img { max-width: 100%; margin: 0.5em 0; border: 1px solid #eee; }
p.note { color: #555; font-size: 0.9em; }
code { background: #f4f4f4; padding: 0 0.2em; }
"""


def _data_uri(name: str, data: bytes) -> str:
    return f"data:{_mime(name)};base64,{base64.b64encode(data).decode('ascii')}"


def html_page(
    pages: list[TaskPage],
    summary: Mapping[str, Any],
    animation: tuple[str, bytes] | None = None,
) -> str:
    """The whole report as one self-contained HTML page (images embedded).

    ``animation`` is ``(name, GIF bytes)`` of the annotated views, shown at the top.
    """
    parts = [
        "<!DOCTYPE html>",
        "<html lang='en'><head><meta charset='utf-8'>",
        "<title>armvision: the coursework, reproduced</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>armvision: the coursework, reproduced</h1>",
        f"<p>{_md_inline(_intro(summary))}</p>",
    ]
    if animation is not None:
        parts.append(
            f"<img alt='both camera views with the estimates drawn over them' "
            f"src='{_data_uri(*animation)}'>"
        )
    parts += [
        "<table><tr><th>task</th><th>title</th><th>wall time (s)</th></tr>",
    ]
    parts += [
        f"<tr><td><a href='#task-{p.name}'>{p.name}</a></td>"
        f"<td class='text'>{html.escape(p.title)}</td>"
        f"<td>{p.seconds:.1f}</td></tr>"
        for p in pages
    ]
    parts.append("</table>")
    for page in pages:
        parts.append(f"<h2 id='task-{page.name}'>Task {page.name}: {html.escape(page.title)}</h2>")
        parts += [f"<p>{_md_inline(para)}</p>" for para in page.description.split("\n\n")]
        rows = comparison_rows(page.metrics)
        if rows:
            parts.append(
                "<table><tr><th>metric</th><th>unit</th><th>armvision</th>"
                "<th>seed baseline</th></tr>"
            )
            parts += [
                f"<tr><td>{html.escape(n)}</td><td>{_unit(n)}</td>"
                f"<td class='ours'>{format_number(o)}</td>"
                f"<td class='seed'>{format_number(s)}</td></tr>"
                for n, o, s in rows
            ]
            parts.append("</table>")
        extra = other_rows(page.metrics)
        if extra:
            parts.append("<table><tr><th>run</th><th>value</th></tr>")
            parts += [
                f"<tr><td>{html.escape(n)}</td><td>{html.escape(format_number(v))}</td></tr>"
                for n, v in extra
            ]
            parts.append("</table>")
        for title, columns, grid in grids(page.metrics):
            head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
            parts.append(f"<table><tr><th>{html.escape(title)}</th>{head}</tr>")
            parts += [
                f"<tr><td>{html.escape(name)}</td>"
                + "".join(f"<td>{format_number(v)}</td>" for v in values)
                + "</tr>"
                for name, values in grid
            ]
            parts.append("</table>")
        parts += [_md_table_to_html(text) for text in page.tables.values()]
        for name, data in page.images.items():
            parts.append(
                f"<img alt='{page.name} {html.escape(name)}' src='{_data_uri(name, data)}'>"
            )
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
