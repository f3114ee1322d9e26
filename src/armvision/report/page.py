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
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

#: The methods a task's metrics compare, in the order the report's columns show them.
METHODS = {
    "ours": "armvision",
    "ours_without_null_space": "armvision without null space",
    "seed": "seed team's method",
}

#: The key of a task's metrics that says which plug-in methods ran (`--method`) and how
#: they failed; each plug-in's figures are keyed by its NAME beside ``ours`` and ``seed``.
PLUGINS = "plugins"


def methods_of(metrics: Mapping[str, Any]) -> dict[str, str]:
    """The methods of a task's metrics (or a summary) and their column titles.

    :data:`METHODS`, then each plug-in of ``metrics["plugins"]``, titled by its NAME.
    """
    plugins = metrics.get(PLUGINS)
    names = list(plugins) if isinstance(plugins, Mapping) else []
    return {**METHODS, **{name: f"{name} (plug-in)" for name in names if name not in METHODS}}


#: Human labels of the metrics' keys (metrics.json keeps its keys; see :func:`label`).
LABELS = {
    "rmse": "RMSE",
    "rms": "RMS",
    "max": "max",
    "mean": "mean",
    "p95": "95th percentile",
    "target": "sphere centre",
    "box": "box centre",
    "identity_accuracy": "sphere and box told apart",
    "lost_frames": "frames with the sphere lost",
    "target_identity_accuracy": "sphere told from the box (the sphere alone)",
    "no_answer_frames": "frames the seed's code answers nothing for",
    "min_clearance": "least clearance to the box",
    "max_distance_settled": "largest distance to the sphere once settled",
    "frames": "frames",
    "duration_s": "duration",
    "frame_rate_hz": "frame rate",
    "light_sweep": "light sweep",
    "variant": "arm",
    "held_frames": "frames an angle was held (the images did not determine it)",
    "twin_flips": "frames estimated as the twin configuration",
    "hidden_frames": "frames a joint sphere was hidden",
    "one_view": "in one view",
    "both_views": "in both views",
    "configs": "configurations",
    "count": "number of configurations",
    "clipped": "clipped to the joint limits",
    "excerpt": "the excerpt's own table",
    "reported_mean": "reported mean",
    "window_s": "scored window",
    "reach_bound": "reach bound (the least any controller can do)",
    "unreachable_fraction": "sphere out of reach",
    "target_lost_frames": "frames with the sphere lost",
    "converged_s": "converged after",
    "excess": "beyond the reach bound",
    "reachable_only": "while the sphere is in reach",
    "estimated_ee_error": "end-effector estimate error",
    "estimated_target_error": "sphere estimate error",
    "required_clearance_m": "required clearance",
    "ratio_to_without_null_space": "ratio to without null space",
    "box_in_the_way": "box in the way",
    "box_in_the_way_setup": "box in the way: set-up",
    "target_base": "sphere",
    "box_base": "box",
    # summary.json's headline keys
    "max_error_rad": "largest error, any joint",
    "target_max_m": "sphere centre max",
    "ee_distance_mean_m": "end effector, FK against vision: mean",
    "ee_distance_max_m": "end effector, FK against vision: max",
    "ee_to_sphere_rms_m": "end effector to sphere: RMS",
    "ee_to_sphere_max_m": "end effector to sphere: max",
    "excess_rms_m": "beyond the reach bound: RMS",
    "reach_bound_rms_m": "reach bound RMS (the least any controller can do)",
    "min_clearance_m": "least clearance to the box",
    "failed_frames": "frames the plug-in failed on",
    "raised": "raised",
    "not_finite": "answered NaN or inf",
    "wrong_shape": "answered the wrong shape",
    "timeout": "timed out",
    "total": "in all",
    "first_failure": "first failure",
    "factory": "factory",
    PLUGINS: "plug-in methods",
    **METHODS,
}

_UNIT_SUFFIXES = (("_rad", "rad"), ("_m", "m"), ("_s", "s"), ("_hz", "Hz"))
_ANGLES = ("q1", "q2", "q3", "q4")
_LENGTHS = (
    "target",
    "box",
    "mean",
    "max",
    "rms",
    "min_clearance",
    "max_distance_settled",
    "target_base",
    "box_base",
    "reported_mean",
)
_FRACTIONS = ("identity_accuracy", "target_identity_accuracy", "unreachable_fraction")
#: Grids of 4.2 that the top of the report leads with (grid, column).
_LEAD_GRIDS = (("box_in_the_way", "min_clearance"),)


def label(key: str) -> str:
    """A metric key as the report names it: ``"q2_rmse_rad"`` -> ``"q2 RMSE"``."""
    if key in LABELS:
        return LABELS[key]
    for suffix, _ in _UNIT_SUFFIXES:
        if key.endswith(suffix) and len(key) > len(suffix):
            key = key[: -len(suffix)]
            break
    return " ".join(LABELS.get(word, word) for word in key.split("_"))


def unit_of(path: tuple[str, ...]) -> str:
    """The unit of the figure at ``path`` of keys: "m", "rad", "s", "Hz", "%" or ""."""
    if any(part.startswith("ratio") for part in path):
        return ""
    if any(part in _ANGLES for part in path):  # "q2 max": an angle's max
        return "rad"
    for part in reversed(path):
        if part in _FRACTIONS:
            return "%"
        for suffix, unit in _UNIT_SUFFIXES:
            if part.endswith(suffix):
                return unit
        if part in _LENGTHS:
            return "m"
    return ""


def _number(value: float, unit: str) -> tuple[str, str]:
    """``value`` rounded for its unit, and the unit it is shown in."""
    if unit == "m" and abs(value) < 0.1:
        return f"{value * 1000:.3g}", "mm"
    if unit == "%":
        return f"{value * 100:.3g}", "%"
    if unit == "Hz":
        return f"{value:g}", unit
    return f"{value:.3g}" if unit else f"{value:.4g}", unit


def format_value(value: Any, unit: str = "") -> str:
    """A figure as the tables print it: rounded by its unit, with the unit.

    Lengths under 0.1 m in mm and others in m, to 3 significant digits; angles in rad
    and times in s to 3; fractions in %; counts as they are; lists as ``(a, b) unit``.
    """
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text, shown = _number(value, unit)
        return f"{text} {shown}" if shown else text
    if isinstance(value, list | tuple) and all(isinstance(v, int | float) for v in value):
        if unit == "m":  # coordinates: all in m
            parts, shown = [f"{v:.3g}" for v in value], "m"
        else:
            parts, shown = [_number(float(v), unit)[0] for v in value], _number(1.0, unit)[1]
        return "(" + ", ".join(parts) + ")" + (f" {shown}" if shown else "")
    return str(value)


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
        if key in ("ours", "seed", PLUGINS) or _is_grid(value) or _is_records(value):
            continue
        if isinstance(value, Mapping):
            value = ", ".join(f"{k} {format_number(v)}" for k, v in value.items())
        out.append((key, value))
    return out


def _is_records(value: Any) -> bool:
    """A list of dicts (the robustness cells): the task's own tables show it."""
    return isinstance(value, list) and bool(value) and isinstance(value[0], Mapping)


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
        if key in ("ours", "seed", PLUGINS) or not _is_grid(value):
            continue
        columns = list(dict.fromkeys(c for row in value.values() for c in row))
        rows = [(name, [row.get(c) for c in columns]) for name, row in value.items()]
        out.append((key, columns, rows))
    return out


@dataclass(frozen=True)
class Table:
    """One table of the report, as text cells.

    Attributes
    ----------
    header : list of str
    rows : list of list of str
    classes : list of str
        Per column: "" for text (left-aligned), "num" for figures (right-aligned, header
        too), "num ours" / "num seed" for a method's figures (coloured in the HTML).
    anchors : list of str or None
        Per row: the id its first cell links to in the HTML (e.g. ``task-2.1``), if any.
    """

    header: list[str]
    rows: list[list[str]]
    classes: list[str]
    anchors: list[str | None] = field(default_factory=list)


def _method_class(method: str) -> str:
    if method == "seed":
        return "num seed"
    return "num ours" if method in METHODS else "num plugin"


def _is_method_dict(value: Any, methods: Mapping[str, str] = METHODS) -> bool:
    return (
        isinstance(value, Mapping)
        and bool(value)
        and set(value) <= set(methods)
        and not any(isinstance(v, Mapping) for v in value.values())
    )


def _is_method_grid(value: Any, methods: Mapping[str, str] = METHODS) -> bool:
    return _is_grid(value) and set(value) <= set(methods)


def _paths(prefix: tuple[str, ...], value: Any, out: dict[tuple[str, ...], Any]) -> None:
    if isinstance(value, Mapping):
        for key, sub in value.items():
            _paths((*prefix, str(key)), sub, out)
    else:
        out[prefix] = value


def results_table(metrics: Mapping[str, Any]) -> Table | None:
    """Every figure of a task by method: one row per figure, one column per method.

    Gathers the methods' own figures (``ours``, ``seed``, ``ours_without_null_space``),
    figures given per method (``twin_flips``) and tables whose rows are the methods
    (``excess``: rms and max per method), so a task shows one table, not five.
    """
    known = methods_of(metrics)
    rows: dict[tuple[str, ...], dict[str, Any]] = {}
    for method in known:
        if isinstance(metrics.get(method), Mapping):
            figures: dict[tuple[str, ...], Any] = {}
            _paths((), metrics[method], figures)
            for path, value in figures.items():
                rows.setdefault(path, {})[method] = value
    for key, value in metrics.items():
        if key in known or key == PLUGINS:
            continue
        if _is_method_dict(value, known):
            rows[(key,)] = dict(value)
        elif _is_method_grid(value, known):
            columns = list(dict.fromkeys(c for row in value.values() for c in row))
            for column in columns:
                rows[(key, column)] = {m: value[m].get(column) for m in value}
    if not rows:
        return None
    methods = [m for m in known if any(m in values for values in rows.values())]
    body = []
    for path, values in rows.items():
        if len(path) == 2 and _is_method_grid(metrics.get(path[0]), known):
            name = f"{label(path[0])}: {label(path[1])}"
        else:
            name = " ".join(label(part) for part in path)
        unit = unit_of(path)
        body.append(
            [name] + [format_value(values[m], unit) if m in values else "" for m in methods]
        )
    return Table(
        ["result"] + [known[m] for m in methods],
        body,
        [""] + [_method_class(m) for m in methods],
    )


def _scored_joints(metrics: Mapping[str, Any]) -> set[str]:
    ours = metrics.get("ours")
    return {k for k in ours if k in _ANGLES} if isinstance(ours, Mapping) else set()


def run_table(metrics: Mapping[str, Any]) -> Table | None:
    """The run's own figures and settings (frames, duration, set-ups), labelled."""
    scored = _scored_joints(metrics)
    known = methods_of(metrics)
    body = []
    for key, value in metrics.items():
        if (
            key in known
            or key == PLUGINS
            or _is_method_dict(value, known)
            or _is_grid(value)
            or _is_records(value)
        ):
            continue
        if isinstance(value, Mapping):
            items = list(value.items())
            if scored and all(k in _ANGLES for k, _ in items):
                items = [(k, v) for k, v in items if k in scored]  # q1 fixed in 2.1: not shown
            text = ", ".join(f"{label(k)} {format_value(v, unit_of((key, k)))}" for k, v in items)
        else:
            text = format_value(value, unit_of((key,)))
        body.append([label(key), text])
    return Table(["run", "value"], body, ["", ""]) if body else None


def other_grids(metrics: Mapping[str, Any]) -> list[Table]:
    """Tables of the run that are not by method (``hidden_frames``: sphere by view)."""
    out = []
    known = methods_of(metrics)
    for key, value in metrics.items():
        if key in known or key == PLUGINS or not _is_grid(value) or _is_method_grid(value, known):
            continue
        columns = list(dict.fromkeys(c for row in value.values() for c in row))
        body = [
            [label(name)] + [format_value(row.get(c), unit_of((key, c))) for c in columns]
            for name, row in value.items()
        ]
        out.append(
            Table([label(key)] + [label(c) for c in columns], body, [""] + ["num"] * len(columns))
        )
    return out


def plugin_table(metrics: Mapping[str, Any]) -> Table | None:
    """The plug-ins that ran on a task: factory, frames failed, the first failure."""
    plugins = metrics.get(PLUGINS)
    if not isinstance(plugins, Mapping) or not plugins:
        return None
    columns = ("factory", "failed_frames", "first_failure")
    body = [
        [name]
        + [format_value(about.get(c)) if about.get(c) is not None else "none" for c in columns]
        for name, about in plugins.items()
    ]
    return Table([label(PLUGINS), *(label(c) for c in columns)], body, ["", "", "num", ""])


def plugin_notes(metrics: Mapping[str, Any]) -> list[str]:
    """One sentence per plug-in that failed on some frames of a task (Markdown)."""
    plugins = metrics.get(PLUGINS)
    frames = metrics.get("frames")
    out = []
    for name, about in plugins.items() if isinstance(plugins, Mapping) else []:
        failed = about.get("failed_frames") or 0
        if not failed:
            continue
        of = f" of {frames}" if isinstance(frames, int) else ""
        out.append(
            f"**{name}** (plug-in) failed on {failed}{of} frames (counted by kind in its "
            f"column; first: {about.get('first_failure')}). Its figures cover the frames it "
            f"answered; no other method's figures depend on it."
        )
    return out


def _timing(key: str) -> bool:
    return key.endswith("_ms") or "ms_per" in key or key.endswith("per_s")


def lead_table(pages: list[TaskPage], summary: Mapping[str, Any]) -> Table:
    """The run's results at a glance: each task's headline figures, ours and the seed's.

    From ``summary.json``'s headlines (speed figures left out: they are the machine's,
    not the method's), and 4.2's box-in-the-way clearances.
    """
    tasks = summary.get("tasks", {})
    plugins = [m for m in methods_of(summary) if m not in METHODS]
    known = methods_of(summary)
    body: list[list[str]] = []
    anchors: list[str | None] = []

    def theirs(value: Mapping[str, Any], unit: str) -> list[str]:
        return [format_value(value[m], unit) if m in value else "" for m in plugins]

    for page in pages:
        rows: list[list[str]] = []
        for key, value in tasks.get(page.name, {}).items():
            if key == "title" or _timing(key):
                continue
            unit = unit_of((key,))
            if _is_method_dict(value, known):
                ours = format_value(value["ours"], unit) if "ours" in value else ""
                rows.append(
                    [label(key), ours]
                    + [format_value(value["seed"], unit) if "seed" in value else ""]
                    + theirs(value, unit)
                )
                if "ours_without_null_space" in value:
                    shown = format_value(value["ours_without_null_space"], unit)
                    rows.append(
                        [f"{label(key)}, without null space", shown, ""] + [""] * len(plugins)
                    )
            elif isinstance(value, int | float) and not isinstance(value, bool):
                shown = format_value(value, unit)
                rows.append([label(key), shown, shown] + [shown] * len(plugins))
        for grid, column in _LEAD_GRIDS:
            by_method = page.metrics.get(grid)
            if by_method is None or not _is_method_grid(by_method):
                continue
            grid_rows: Mapping[str, Any] = by_method
            unit = unit_of((grid, column))
            name = f"{label(grid)}: {label(column)}"
            seed = format_value(grid_rows["seed"].get(column), unit) if "seed" in grid_rows else ""
            rows.append(
                [name, format_value(grid_rows["ours"].get(column), unit), seed]
                + [""] * len(plugins)
            )
            if "ours_without_null_space" in grid_rows:
                shown = format_value(grid_rows["ours_without_null_space"].get(column), unit)
                rows.append([f"{name}, without null space", shown, ""] + [""] * len(plugins))
        for i, row in enumerate(rows):
            body.append([f"{page.name} {page.title}" if i == 0 else "", *row])
            anchors.append(f"task-{page.name}" if i == 0 else None)
    return Table(
        ["task", "result", METHODS["ours"], METHODS["seed"], *(known[m] for m in plugins)],
        body,
        ["", "", "num ours", "num seed", *(["num plugin"] * len(plugins))],
        anchors,
    )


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
