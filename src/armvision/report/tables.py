"""The report's tables, built from a task's ``metrics.json`` content.

Each task's figures by method (:func:`results_table`), the run's own figures and
settings (:func:`run_table`), its tables that are not by method (:func:`other_grids`),
the plug-ins that ran (:func:`plugin_table`, :func:`plugin_notes`), and the run's
results at a glance that the report opens with (:func:`lead_table`). A :class:`Table`
is text cells; :mod:`armvision.report.page` writes it as Markdown or HTML. A
:class:`TaskPage` is what the report shows of one task: its metrics, tables and images.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from armvision.report.labels import (
    ANGLES,
    METHODS,
    PLUGINS,
    format_number,
    format_value,
    label,
    methods_of,
    unit_of,
)

#: Grids of 4.2 that the top of the report leads with (grid, column).
_LEAD_GRIDS = (("box_in_the_way", "min_clearance"),)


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
    return {k for k in ours if k in ANGLES} if isinstance(ours, Mapping) else set()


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
            if scored and all(k in ANGLES for k, _ in items):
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
