"""What a sweep runs, and the finished units it keeps on disk.

A sweep is tasks x seeds x conditions; each combination is a :class:`Unit`, run once, and
reports every method the task computes (armvision's and the seed baseline's come from the
same frames, so splitting them would render everything twice). A finished unit's metrics
go to ``DIR/units/<task>/<condition>/seed-<n>.json`` as soon as they arrive, atomically,
so an interrupted or crashed sweep keeps them and a rerun runs only what is missing.
``DIR/sweep.json`` holds the settings every unit shares (duration, task options): a rerun
with other settings is refused rather than mixed in.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from armvision import __version__
from armvision.corruptions import FAMILIES as CORRUPTIONS
from armvision.corruptions import SEVERITIES, Condition
from armvision.io import InputError, check_writable_dir, to_json
from armvision.tasks.runner import COST, check_duration, parse_tasks

#: The methods a task reports (its metrics.json's ``ours`` and ``seed``).
METHODS = ("ours", "seed")
#: The image-corruption families of the robustness benchmark (:mod:`armvision.corruptions`).
FAMILIES: tuple[str, ...] = tuple(CORRUPTIONS)
#: The condition of a unit without corruption.
CLEAN = "clean"
#: Marks a folder as an armvision sweep (its settings).
SETTINGS = "sweep.json"


@dataclass(frozen=True, order=True)
class Unit:
    """One task run with one seed under one condition.

    Attributes
    ----------
    task : str
        ``"2.1"``.
    seed : int
    condition : str
        ``"clean"``, or a robustness family and severity (e.g. ``"jpeg-3"``): every
        camera image of the task corrupted so, as ``armvision run --corrupt`` does.
    """

    task: str
    seed: int
    condition: str = CLEAN

    @property
    def key(self) -> str:
        """``"2.1/clean/seed-3"``, unique within a sweep."""
        return f"{self.task}/{self.condition}/seed-{self.seed}"

    def path(self, out: Path) -> Path:
        """Where the unit's record is kept in the sweep folder ``out``."""
        return out / "units" / self.task / self.condition / f"seed-{self.seed}.json"


@dataclass(frozen=True)
class SweepSpec:
    """Everything a sweep runs.

    Attributes
    ----------
    tasks : tuple of str
    seeds : tuple of int
        ``0 .. N-1`` for ``--seeds N``.
    methods : tuple of str
        The methods reported (a subset of :data:`METHODS`).
    conditions : tuple of str
        ``"clean"`` first, then family-severity names (``"jpeg-3"``).
    duration : float
        Simulated seconds per timed task.
    options : dict
        Task-specific settings (``configs`` of 3.1).
    plugins : tuple of str
        Plug-in methods as ``--method`` takes them, each ``NAME=TARGET`` with its target
        made absolute (``package.module:factory`` or ``/path/file.py:factory``): every
        unit runs them beside ours and the seed's, as ``armvision run --method`` does.
        Their code must be importable on every node of the cluster.
    method_timeout : float, s
        ``--method-timeout`` of the plug-ins.
    """

    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    methods: tuple[str, ...] = METHODS
    conditions: tuple[str, ...] = (CLEAN,)
    duration: float = 60.0
    options: Mapping[str, Any] = field(default_factory=dict)
    plugins: tuple[str, ...] = ()
    method_timeout: float = 10.0

    def units(self) -> list[Unit]:
        """Every unit, the costliest tasks first (so the last units to finish are short)."""
        units = [
            Unit(task, seed, condition)
            for task in self.tasks
            for condition in self.conditions
            for seed in self.seeds
        ]
        return sorted(units, key=lambda u: (-COST.get(u.task, 1.0), u.task, u.condition, u.seed))

    def settings(self) -> dict[str, Any]:
        """What every unit of the folder must share for its figures to be pooled."""
        settings: dict[str, Any] = {
            "duration_s": float(self.duration),
            "options": dict(self.options),
        }
        if self.plugins:  # a sweep without plug-ins keeps the settings it always had
            settings["plugins"] = list(self.plugins)
            settings["method_timeout_s"] = float(self.method_timeout)
        return settings

    def unit_options(self) -> dict[str, Any]:
        """The plug-in methods' values and their timeout, for each unit.

        What :func:`armvision.sweep.cluster.run_unit` hands a unit's task besides the
        task options.
        """
        if not self.plugins:
            return {}
        return {"plugins": list(self.plugins), "method_timeout_s": float(self.method_timeout)}


def plugin_name(value: str) -> str:
    """The NAME of a ``--method`` value (``NAME=TARGET`` or ``NAME``)."""
    return value.partition("=")[0].strip()


def parse_methods(text: str | Sequence[str] | None, plugins: Sequence[str] = ()) -> tuple[str, ...]:
    """Methods from ``"ours,seed"``; when None, ours, seed and every plug-in's NAME."""
    known = tuple(dict.fromkeys([*METHODS, *(plugin_name(v) for v in plugins)]))
    if text is None:
        return known
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text)]
    names = [n for n in names if n]
    if not names:
        raise InputError(f"--methods is empty: give some of {', '.join(known)}")
    for name in names:
        if name not in known:
            raise InputError(
                f"unknown method {name!r}: the methods are {', '.join(known)} (a plug-in "
                "is named by its --method NAME=...)"
            )
    return tuple(dict.fromkeys(names))


def parse_conditions(text: str | Sequence[str] | None) -> tuple[str, ...]:
    """Conditions from ``--robustness FAMILIES``; just ``("clean",)`` when None.

    Each item is a family (all five severities) or one family at one severity
    (``jpeg-3``); the clean images always come first, as the reference.

    Raises
    ------
    InputError
        An item that is neither.

    Examples
    --------
    >>> parse_conditions("jpeg-2,pixelate")
    ('clean', 'jpeg-2', 'pixelate-1', 'pixelate-2', 'pixelate-3', 'pixelate-4', 'pixelate-5')
    """
    if text is None:
        return (CLEAN,)
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text)]
    names = [n for n in names if n]
    known = ", ".join(FAMILIES)
    if not names:
        raise InputError(f"--robustness is empty; the known families: {known}")
    conditions = [CLEAN]
    for name in names:
        if name in FAMILIES:
            conditions += [Condition(name, s).name for s in SEVERITIES]
            continue
        try:
            conditions.append(Condition.parse(name).name)
        except ValueError:
            raise InputError(
                f"unknown robustness condition {name!r}: give a family (all five severities) "
                f"or FAMILY-SEVERITY (e.g. jpeg-3); the families: {known} "
                f"(leave out --robustness for the clean images)"
            ) from None
    return tuple(dict.fromkeys(conditions))


def make_spec(
    tasks: str | Sequence[str] | None,
    seeds: int,
    *,
    methods: str | Sequence[str] | None = None,
    robustness: str | Sequence[str] | None = None,
    duration: float = 60.0,
    options: Mapping[str, Any] | None = None,
    plugins: Sequence[str] = (),
    method_timeout: float = 10.0,
) -> SweepSpec:
    """A checked :class:`SweepSpec` from command-line values (raises :class:`InputError`).

    ``plugins`` are ``--method`` values already checked (imported) by the caller, their
    targets absolute (:func:`armvision.plugins.methods_from_args` makes them so).
    """
    names = parse_tasks(tasks)
    if seeds < 1:
        raise InputError(f"--seeds must be at least 1, got {seeds}")
    if not duration > 0 or duration != duration or duration == float("inf"):
        raise InputError(f"--duration must be a positive number of seconds, got {duration:g}")
    check_duration(duration)  # each unit is a run: at least its 3 frames
    return SweepSpec(
        tasks=tuple(names),
        seeds=tuple(range(seeds)),
        methods=parse_methods(methods, plugins),
        conditions=parse_conditions(robustness),
        duration=float(duration),
        options=dict(options or {}),
        plugins=tuple(plugins),
        method_timeout=float(method_timeout),
    )


class UnitStore:
    """The sweep folder: its settings, and one JSON record per finished unit."""

    def __init__(self, out: str | Path) -> None:
        self.out = Path(out)

    def check(self, spec: SweepSpec) -> None:
        """Refuse a folder that is not a sweep, or a sweep with other settings; write nothing.

        Raises
        ------
        InputError
        """
        check_writable_dir(self.out)
        settings_path = self.out / SETTINGS
        if settings_path.is_file():
            try:
                held = json.loads(settings_path.read_text())
            except (OSError, ValueError) as error:
                raise InputError(
                    f"{settings_path}: unreadable ({error}); choose another --out"
                ) from None
            theirs = {k: held.get(k) for k in spec.settings()}
            if theirs != json.loads(to_json(spec.settings())):
                raise InputError(
                    f"{self.out} holds a sweep with other settings ({_describe(theirs)}; "
                    f"this one: {_describe(spec.settings())}): choose another --out"
                )
        elif self.out.is_dir() and any(self.out.iterdir()):
            raise InputError(
                f"{self.out} already holds files that are not an armvision sweep: "
                f"choose another --out"
            )

    def open(self, spec: SweepSpec) -> None:
        """Create the folder and its settings file (once)."""
        self.out.mkdir(parents=True, exist_ok=True)
        if not (self.out / SETTINGS).is_file():
            _write_atomic(
                self.out / SETTINGS, to_json({"armvision": __version__, **spec.settings()})
            )

    def load(self, unit: Unit) -> dict[str, Any] | None:
        """The unit's record if it finished (None if missing or unreadable)."""
        path = unit.path(self.out)
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        same = (record.get("task"), record.get("seed"), record.get("condition"))
        return record if same == (unit.task, unit.seed, unit.condition) else None

    def save(self, unit: Unit, record: Mapping[str, Any]) -> Path:
        """Keep a finished unit's record (temporary name, then rename)."""
        path = unit.path(self.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        _write_atomic(path, to_json(dict(record)))
        return path


def _describe(settings: Mapping[str, Any]) -> str:
    options = settings.get("options") or {}
    text = f"--duration {settings.get('duration_s')}"
    return text + "".join(f" --{k} {v}" for k, v in options.items())


def _write_atomic(path: Path, text: str) -> None:
    fd, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text + "\n")
        os.chmod(temp, 0o644)
        os.replace(temp, path)
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise
