"""The methods a replay runs: the built-in ones and plug-ins, each a fresh :class:`Vision`."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from armvision.io import InputError
from armvision.plugins import DEFAULT_TIMEOUT_S, Method, PluginJoints, PluginTargets
from armvision.replay.settings import (
    COST_MS,
    LOOP_FIT,
    MEMORYLESS,
    ReplaySettings,
)
from armvision.robot import Variant
from armvision.vision.baseline.merge import NoAnswer
from armvision.vision.joints import FitSettings
from armvision.vision.methods import Vision, method_name

Array = np.ndarray


@dataclass(frozen=True)
class ReplayMethod:
    """A method replay runs: its name (a column) and how to make its estimators.

    Attributes
    ----------
    name : str
        The key of its columns and of its block in ``metrics.json``.
    vision : callable
        ``vision() -> Vision``: a fresh joint estimator and target detector (called once
        in every process that runs the method). Must be picklable (a module-level
        function or a ``functools.partial`` of one) when ``jobs > 1``.
    memoryless : bool
        Its estimators ignore ``prev``: its pairs may be split across processes.
    cost_ms : float
        Rough time per pair, ms.
    splittable : bool
        Its pairs may be split into spans of time across processes: memoryless, or all
        it remembers is its previous estimate (``prev``), which a warm-up re-seeds
        (:mod:`armvision.replay.estimating`). A plug-in may remember more: not split.
    """

    name: str
    vision: Callable[[], Vision]
    memoryless: bool = False
    cost_ms: float = 5.0
    splittable: bool = False


@dataclass(frozen=True)
class _BuiltinVision:
    """``Vision.of`` for a built-in method (picklable, unlike a lambda)."""

    method: str
    variant: Variant
    fixed_q1: float | None
    settings: FitSettings | None

    def __call__(self) -> Vision:
        return Vision.of(self.method, self.variant, fixed_q1=self.fixed_q1, settings=self.settings)


def builtin_method(name: str, settings: ReplaySettings = ReplaySettings()) -> ReplayMethod:
    """The replay of a built-in method (``ours``, ``seed`` or its alias ``baseline``).

    Raises
    ------
    InputError
        An unknown name, or a plug-in spec (``NAME=module:factory``) this build cannot load.
    """
    if "=" in name:
        raise InputError(
            f"--method {name}: plug-in methods (NAME=module:factory) cannot be replayed by "
            f"this version; use ours or seed"
        )
    try:
        canonical = method_name(name)
    except ValueError as error:
        raise InputError(f"--method {name}: {error}") from None
    fit = LOOP_FIT if settings.prior == "command" and settings.variant == "colour" else None
    if canonical == "seed":
        fit = None  # their methods take no fit settings
        if settings.variant == "black" and settings.fixed_q1 not in (None, 0.0):
            raise InputError(
                f"--method {name} --variant black: their method assumes q1 = 0; give "
                "--fixed-q1 0 or leave it out"
            )
    vision = _BuiltinVision(canonical, settings.variant, settings.fixed_q1, fit)
    return ReplayMethod(
        name=name,
        vision=vision,
        memoryless=canonical in MEMORYLESS,
        cost_ms=COST_MS.get(canonical, 5.0),
        splittable=True,
    )


#: The methods replayed when none is named.
DEFAULT_METHODS = ("ours", "seed")
#: The ``--method`` values that name a built-in method.
BUILTIN = frozenset({"ours", "seed", "baseline"})
#: ``resolve(name, settings) -> ReplayMethod``: how a ``--method`` value becomes a method.
Resolver = Callable[[str, ReplaySettings], ReplayMethod]


def resolve_methods(
    names: Sequence[str] | None,
    settings: ReplaySettings,
    resolve: Resolver = builtin_method,
) -> list[ReplayMethod]:
    """The methods of the ``--method`` values (default :data:`DEFAULT_METHODS`).

    ``resolve`` turns one value into a method: :func:`builtin_method` knows ``ours`` and
    ``seed``; a resolver of plug-ins (``NAME=module:factory``) can be given instead.
    """
    return [resolve(name, settings) for name in (names or DEFAULT_METHODS)]


class _Absent:
    """The part a plug-in does not have: replay leaves its columns empty (not failed)."""

    def __init__(self, what: str) -> None:
        self.what = what

    def estimate(self, image1: Array, image2: Array, prev: Any = None, **_: Any) -> Any:
        raise NoAnswer(f"the plug-in has no {self.what}")


@dataclass(frozen=True)
class _PluginVision:
    """A plug-in's estimators, guarded (picklable: its parts import their factories)."""

    method: Method
    variant: Variant
    timeout_s: float

    def __call__(self) -> Vision:
        m = self.method
        joints: Any = (
            _Absent("joint estimator")
            if m.joints is None
            else PluginJoints(m.joints.make(), self.variant, self.timeout_s)
        )
        targets: Any = (
            _Absent("target detector")
            if m.targets is None
            else PluginTargets(m.targets.make(), self.timeout_s)
        )
        return Vision(joints, targets)


def plugin_resolver(plugins: Sequence[Method], timeout_s: float = DEFAULT_TIMEOUT_S) -> Resolver:
    """A resolver of the built-in methods and these plug-ins (``armvision run --method``).

    A plug-in replays its joint estimator and target detector, each guarded as in the
    tasks (a failed frame is counted, never stops the replay); a controller needs a
    closed loop, so a plug-in with only a controller is refused.
    """
    by_name = {m.name: m for m in plugins}

    def resolve(value: str, settings: ReplaySettings) -> ReplayMethod:
        method = by_name.get(value.partition("=")[0].strip())
        if method is None:
            return builtin_method(value, settings)
        if method.joints is None and method.targets is None:
            raise InputError(
                f"--method {value}: a controller alone cannot be replayed (it needs a closed "
                f"loop: armvision run --tasks 3.2 --method ...)"
            )
        if method.joints is not None and settings.variant not in method.joints.variants:
            raise InputError(
                f"--method {value}: its joint estimator handles the "
                f"{', '.join(method.joints.variants)} arm only, not --variant {settings.variant}"
            )
        return ReplayMethod(method.name, _PluginVision(method, settings.variant, timeout_s))

    return resolve
