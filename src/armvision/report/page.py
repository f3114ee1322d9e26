"""The report of a run: ``report.md`` and a self-contained ``report.html``.

For each task: what was measured and how, a table of our figures against the seed
baseline's (read from the task's ``metrics.json`` content, so the report cannot disagree
with it), the task's own tables (the FK table of 3.1), and its plots. The HTML embeds
every image as a data URI, so the one file can be mailed or published as it is.

This module writes the page, in Markdown and in HTML; the tables come from
:mod:`armvision.report.tables` and the figures' labels, units and rounding from
:mod:`armvision.report.labels` (their names stay importable from here).
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Mapping
from typing import Any

from armvision.report.labels import (
    LABELS,
    METHODS,
    PLUGINS,
    format_number,
    format_value,
    label,
    methods_of,
    unit_of,
)
from armvision.report.tables import (
    Table,
    TaskPage,
    comparison_rows,
    grids,
    lead_table,
    other_grids,
    other_rows,
    plugin_notes,
    plugin_table,
    results_table,
    run_table,
)

__all__ = [
    "LABELS",
    "METHODS",
    "PLUGINS",
    "Table",
    "TaskPage",
    "comparison_rows",
    "format_number",
    "format_value",
    "grids",
    "html_page",
    "label",
    "lead_table",
    "markdown",
    "methods_of",
    "other_grids",
    "other_rows",
    "plugin_notes",
    "plugin_table",
    "results_table",
    "run_table",
    "unit_of",
]


def _wall_times(pages: list[TaskPage]) -> str:
    times = ", ".join(f"{p.name} {p.seconds:.1f} s" for p in pages)
    return f"Wall time per task: {times}."


def _md_table(table: Table) -> list[str]:
    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

    lines = [line(table.header)]
    lines.append("|" + "|".join("---:" if "num" in c else "---" for c in table.classes) + "|")
    lines += [line(row) for row in table.rows]
    return lines


def _html_table(table: Table) -> str:
    def cell(tag: str, text: str, css: str, anchor: str | None = None) -> str:
        attr = f" class='{css}'" if css else ""
        inner = _md_inline(text)
        if anchor and text:
            inner = f"<a href='#{anchor}'>{inner}</a>"
        return f"<{tag}{attr}>{inner}</{tag}>"

    out = ["<table>"]
    head = zip(table.header, table.classes, strict=True)
    out.append("<tr>" + "".join(cell("th", h, c) for h, c in head) + "</tr>")
    for i, row in enumerate(table.rows):
        anchor = table.anchors[i] if i < len(table.anchors) else None
        cells = [
            cell("td", text, css, anchor if j == 0 else None)
            for j, (text, css) in enumerate(zip(row, table.classes, strict=True))
        ]
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _task_tables(page: TaskPage) -> list[Table]:
    tables = [results_table(page.metrics), plugin_table(page.metrics), run_table(page.metrics)]
    return [t for t in tables if t is not None] + other_grids(page.metrics)


def markdown(
    pages: list[TaskPage], summary: Mapping[str, Any], animation: str | None = None
) -> str:
    """The whole report as Markdown; images referenced as ``<task>/<file>``.

    ``animation`` is the path of the annotated GIF shown under the results.
    """
    lines = ["# armvision: the coursework, reproduced", "", _intro(summary), ""]
    lines += _md_table(lead_table(pages, summary))
    lines += ["", _wall_times(pages), ""]
    if animation:
        lines += [f"![both camera views with the estimates drawn over them]({animation})", ""]
    for page in pages:
        lines += ["", f"## Task {page.name}: {page.title}", "", page.description]
        for table in _task_tables(page):
            lines += ["", *_md_table(table)]
        for note in plugin_notes(page.metrics):
            lines += ["", note]
        for text in page.tables.values():
            lines += ["", text.rstrip()]
        for name in page.images:
            lines += ["", f"![{page.name} {name}]({page.name}/{name})"]
    return "\n".join(lines) + "\n"


def _intro(summary: Mapping[str, Any]) -> str:
    plugins = [m for m in methods_of(summary) if m not in METHODS]
    theirs = ""
    if plugins:
        theirs = (
            f" Beside them, on the tasks each fits, the plug-in method"
            f"{'s' if len(plugins) > 1 else ''} {', '.join(f'**{p}**' for p in plugins)} "
            f"(`--method`), on the same frames with the same metrics."
        )
    return _intro_text(summary) + theirs


def _intro_text(summary: Mapping[str, Any]) -> str:
    return (
        f"Every task of the two-camera robot vision and control coursework, run in "
        f"armvision's MuJoCo world ({summary.get('duration_s', 60):g} s per timed task "
        f"at 30 Hz, light sweep on, seed {summary.get('seed', 0)}), with armvision's "
        f"methods and the seed team's published ones side by side."
        + (
            f" Every camera image was corrupted by {summary['corruption']} (family-severity, "
            f"armvision run --corrupt) before any method saw it."
            if summary.get("corruption")
            else ""
        )
        + " Angles in rad, "
        f"positions in the base frame (the world moved up 0.5 m to joint 1). "
        f"Ground truth comes from the simulator; the estimators and controllers never "
        f"see it. armvision {summary.get('armvision', '')}."
    )


def _mime(name: str) -> str:
    return "image/gif" if name.endswith(".gif") else "image/png"


def _md_inline(text: str) -> str:
    """The little Markdown the descriptions and tables use (``code``, **bold**), as HTML."""
    parts = html.escape(text).replace("\\*", "*").split("`")
    out = "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))
    return re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", out)


_FIGURE = re.compile(r"^\**[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\**( ?[a-z%]+)?$")


def _md_table_to_html(text: str) -> str:
    """A task's Markdown table as HTML, columns of figures right-aligned, header too.

    Lines of text before and after the table become notes in their places.
    """
    lines = [r.strip() for r in text.strip().splitlines() if r.strip()]
    rows = [r for r in lines if r.startswith("|")]
    body = [r for r in rows if not set(r.replace("|", "").strip()) <= set("-: ")]
    first = next((i for i, r in enumerate(lines) if r.startswith("|")), len(lines))
    before = [f"<p class='note'>{_md_inline(n)}</p>" for n in lines[:first]]
    after = [f"<p class='note'>{_md_inline(n)}</p>" for n in lines[first:] if n[0] != "|"]
    if not body:
        return "\n".join(before + after)
    cells = [[c.strip() for c in row.strip("|").split("|")] for row in body]
    width = len(cells[0])
    classes = []
    for j in range(width):
        column = [row[j].replace("\\*", "").rstrip("*") for row in cells[1:] if j < len(row)]
        filled = [c for c in column if c]
        classes.append("num" if filled and all(_FIGURE.match(c) for c in filled) else "")
    table = Table(cells[0], [r + [""] * (width - len(r)) for r in cells[1:]], classes)
    return "\n".join([*before, _html_table(table), *after])


_CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; margin: 2em auto;
       max-width: 64em; color: #222; line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.7em; } h2 { margin-top: 2em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th.num, td.num { text-align: right; white-space: nowrap; font-variant-numeric: tabular-nums;
                 padding: 0.25em 0.45em; }
th { background: #f1f4f9; }
td.ours { color: #1f5fbf; font-weight: 600; } td.seed { color: #b35f00; }
td.plugin { color: #2e7d32; }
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

    It opens with the results of every task, ours against the seed team's; then
    ``animation``, ``(name, GIF bytes)`` of the annotated views; then each task.
    """
    parts = [
        "<!DOCTYPE html>",
        "<html lang='en'><head><meta charset='utf-8'>",
        "<title>armvision: the coursework, reproduced</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>armvision: the coursework, reproduced</h1>",
        f"<p>{_md_inline(_intro(summary))}</p>",
        _html_table(lead_table(pages, summary)),
        f"<p class='note'>{html.escape(_wall_times(pages))}</p>",
    ]
    if animation is not None:
        parts.append(
            f"<img alt='both camera views with the estimates drawn over them' "
            f"src='{_data_uri(*animation)}'>"
        )
    for page in pages:
        parts.append(f"<h2 id='task-{page.name}'>Task {page.name}: {html.escape(page.title)}</h2>")
        # One paragraph per blank-line-separated block (the seed baseline's has its own).
        parts += [f"<p>{_md_inline(para)}</p>" for para in page.description.split("\n\n")]
        parts += [_html_table(table) for table in _task_tables(page)]
        parts += [f"<p class='note'>{_md_inline(n)}</p>" for n in plugin_notes(page.metrics)]
        parts += [_md_table_to_html(text) for text in page.tables.values()]
        for name, data in page.images.items():
            parts.append(
                f"<img alt='{page.name} {html.escape(name)}' src='{_data_uri(name, data)}'>"
            )
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
