"""Finding and loading plug-in factories: the ``--method`` values into :class:`Method` objects.

A factory is ``package.module:factory``, ``path/to/file.py:factory`` or an installed
:data:`ENTRY_POINT_GROUP` entry point's NAME; each is imported, called once and
classified (:func:`~armvision.plugins.protocols.classify`) before a run, so a bad one
fails before anything runs.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import os
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from armvision.io import InputError
from armvision.plugins.protocols import TASKS_OF_KIND, _one_line, classify

#: The entry-point group an installed package lists its methods under.
ENTRY_POINT_GROUP = "armvision.methods"
#: Names a plug-in cannot take: the built-in methods and the metrics' own keys.
RESERVED = frozenset(
    {
        "ours",
        "seed",
        "baseline",
        "ours_without_null_space",
        "all",
        "plugins",
        "frames",
        "duration_s",
        "frame_rate_hz",
        "light_sweep",
        "variant",
        "hidden_frames",
        "held_frames",
        "flagged_frames",
        "twin_flips",
        "no_answer_frames",
        "window_s",
        "reach_bound",
        "excess",
        "reachable_only",
        "estimated_ee_error",
        "estimated_target_error",
        "target_lost_frames",
        "converged_s",
        "required_clearance_m",
        "ratio_to_without_null_space",
        "box_in_the_way",
        "box_in_the_way_setup",
    }
)
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]{0,39}$")


@dataclass(frozen=True)
class Part:
    """One factory of a plug-in method.

    Attributes
    ----------
    target : str
        ``package.module:factory`` or ``/absolute/path/file.py:factory``.
    kind : {"joints", "targets", "controller"}
    variants : tuple of str
        The arms a joint estimator handles.
    factory : callable or None
        The factory itself, when given as an object (:func:`armvision.evaluate`); else
        it is imported from ``target`` in each process that runs it.
    """

    target: str
    kind: str
    variants: tuple[str, ...] = ("colour",)
    factory: Callable[[], object] | None = field(default=None, compare=False, repr=False)

    def make(self) -> object:
        """A fresh instance (the factory called with no arguments)."""
        factory = self.factory if self.factory is not None else load_factory(self.target)
        return factory()


@dataclass(frozen=True)
class Method:
    """A plug-in method: its NAME and up to one part of each kind.

    Attributes
    ----------
    name : str
        How the report, ``summary.json`` and the metrics key it.
    joints, targets, controller : Part or None
    """

    name: str
    joints: Part | None = None
    targets: Part | None = None
    controller: Part | None = None

    @property
    def parts(self) -> tuple[Part, ...]:
        """The parts it has, in :data:`~armvision.plugins.protocols.KINDS` order."""
        return tuple(p for p in (self.joints, self.targets, self.controller) if p is not None)

    def tasks(self) -> tuple[str, ...]:
        """The tasks it runs on, in the report's order."""
        fit = set()
        for part in self.parts:
            for task in TASKS_OF_KIND[part.kind]:
                arm = "black" if task == "4.3" else "colour"
                if part.kind != "joints" or arm in part.variants:
                    fit.add(task)
        return tuple(t for t in ("2.1", "2.2", "3.2", "4.1", "4.2", "4.3") if t in fit)

    def about(self) -> dict[str, str]:
        """``{kind: factory}`` of its parts (for the metrics)."""
        return {p.kind: p.target for p in self.parts}


def _import(module: str, where: str) -> Any:
    """Import ``module`` (a dotted name, or a ``.py`` file path)."""
    if module.endswith(".py") or os.sep in module or "/" in module:
        path = Path(module).expanduser()
        if not path.is_file():
            raise InputError(f"{where}: no such file {path} (give package.module:factory)")
        unique = "armvision_plugin_" + re.sub(r"\W", "_", str(path.resolve()))
        if unique in sys.modules:
            return sys.modules[unique]
        spec = importlib.util.spec_from_file_location(unique, path)
        if spec is None or spec.loader is None:
            raise InputError(f"{where}: {path} is not a Python file")
        loaded = importlib.util.module_from_spec(spec)
        sys.modules[unique] = loaded
        try:
            spec.loader.exec_module(loaded)
        except Exception as error:
            del sys.modules[unique]
            raise InputError(f"{where}: importing {path} raised {_one_line(error)}") from None
        return loaded
    # As Python's -m and most app runners do: the current folder is importable.
    if "" not in sys.path and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as error:
        raise InputError(
            f"{where}: cannot import {module!r} ({_one_line(error)}); install it, or run "
            f"from the folder that holds it"
        ) from None
    except Exception as error:
        raise InputError(f"{where}: importing {module!r} raised {_one_line(error)}") from None


def load_factory(target: str, where: str | None = None) -> Callable[[], object]:
    """The callable ``target`` names: ``package.module:factory`` or ``file.py:factory``.

    ``factory`` may be dotted (``module:Class.create``).

    Raises
    ------
    InputError
        The module cannot be imported, has no such attribute, or it is not callable.
    """
    where = where or target
    module, sep, attribute = target.rpartition(":")
    if not sep or not module or not attribute:
        raise InputError(f"{where}: give the factory as package.module:factory")
    obj = _import(module, where)
    for piece in attribute.split("."):
        try:
            obj = getattr(obj, piece)
        except AttributeError:
            raise InputError(f"{where}: {module!r} has no attribute {attribute!r}") from None
    if not callable(obj):
        raise InputError(f"{where}: {attribute!r} in {module!r} is not callable")
    return obj


def entry_point(name: str) -> str | None:
    """The factory an installed package lists as ``name`` in :data:`ENTRY_POINT_GROUP`."""
    found = importlib.metadata.entry_points(group=ENTRY_POINT_GROUP, name=name)
    return next((ep.value.replace(" ", "") for ep in found), None)


def installed() -> dict[str, str]:
    """Every method installed packages list (name to factory)."""
    return {ep.name: ep.value for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def part_of(target: str, where: str, factory: Callable[[], object] | None = None) -> Part:
    """Load, call and classify one factory (the check before a run)."""
    made = factory if factory is not None else load_factory(target, where)
    try:
        obj = made()
    except Exception as error:
        raise InputError(f"{where}: the factory raised {_one_line(error)}") from None
    kind, variants = classify(obj, where)
    close = getattr(obj, "close", None)
    if callable(close):
        close()
    return Part(target, kind, variants, factory)


def _absolute(target: str) -> str:
    """``target`` with a file path made absolute (worker processes may start elsewhere)."""
    module, _, attribute = target.rpartition(":")
    if module.endswith(".py") or "/" in module or os.sep in module:
        return f"{Path(module).expanduser().resolve()}:{attribute}"
    return target


def check_name(name: str, where: str) -> str:
    """Refuse a NAME the report cannot key a column by."""
    if name in RESERVED:
        raise InputError(
            f"{where}: {name!r} is taken (a built-in method or a metric); choose another NAME"
        )
    if not _NAME.match(name):
        raise InputError(
            f"{where}: NAME {name!r} must start with a letter and hold only letters, digits, "
            f"'_' and '-' (at most 40)"
        )
    return name


def methods_from_args(values: Sequence[str] | None) -> tuple[Method, ...]:
    """The methods of the ``--method`` values: ``NAME=package.module:factory`` or ``NAME``.

    A bare NAME is looked up in the ``armvision.methods`` entry points. Every factory is
    imported and called once here, so a bad one fails before anything runs.

    Raises
    ------
    InputError
        A malformed value, an unknown NAME, a factory that cannot be imported or called,
        one whose object implements no protocol, or two factories of one kind for a NAME.
    """
    by_name: dict[str, dict[str, Part]] = {}
    for value in values or ():
        where = f"--method {value}"
        name, sep, target = value.partition("=")
        name, target = name.strip(), target.strip()
        check_name(name, where)
        if not sep:
            found = entry_point(name)
            if found is None:
                listed = ", ".join(sorted(installed())) or "none is installed"
                raise InputError(
                    f"{where}: no installed method {name!r} (entry points "
                    f"{ENTRY_POINT_GROUP}: {listed}); give NAME=package.module:factory"
                )
            target = found
        part = part_of(_absolute(target), where)
        parts = by_name.setdefault(name, {})
        if part.kind in parts:
            raise InputError(
                f"{where}: {name} already has a {part.kind} ({parts[part.kind].target}); give "
                f"each NAME at most one joint estimator, target detector and controller"
            )
        parts[part.kind] = part
    return tuple(
        Method(name, parts.get("joints"), parts.get("targets"), parts.get("controller"))
        for name, parts in by_name.items()
    )


def method_of(method: str | Callable[[], object] | Method, name: str | None = None) -> Method:
    """One :class:`Method` from what :func:`armvision.evaluate` accepts.

    ``"NAME=package.module:factory"``, an installed NAME, a :class:`Method`, or a factory
    (keyed by ``name``, default its ``__name__``).
    """
    if isinstance(method, Method):
        return method
    if isinstance(method, str):
        (found,) = methods_from_args([method])
        return found
    if not callable(method):
        raise InputError(f"evaluate: give a factory, NAME=package.module:factory, got {method!r}")
    key = check_name(str(name or getattr(method, "__name__", "plugin")), "evaluate")
    where = f"evaluate({key})"
    target = f"{getattr(method, '__module__', '?')}:{getattr(method, '__qualname__', key)}"
    part = part_of(target, where, factory=method)
    return Method(key, **{part.kind: part})
