"""Plug-in methods inside the tasks: each one run beside ``ours`` and ``seed`` on the same frames.

The runner hands the tasks the ``--method`` plug-ins in ``ctx.options["methods"]``
(:class:`armvision.plugins.Method`) and their timeout in ``ctx.options
["method_timeout_s"]``. A task makes one :class:`EstimatorRun` per plug-in that fits it
(:func:`joint_runs`, :func:`target_runs`) and feeds it every frame's images; the closed
loops make their own (:mod:`armvision.tasks.closed_loop`). A failed frame is a NaN in
the plug-in's series and a count in its ``failed_frames``; it changes nothing else.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from armvision.plugins import (
    DEFAULT_TIMEOUT_S,
    FailureLog,
    Method,
    PluginFailure,
    PluginJoints,
    PluginTargets,
    plugin_about,
)
from armvision.robot import Variant
from armvision.tasks.base import TaskContext

Array = np.ndarray


def methods(ctx: TaskContext) -> tuple[Method, ...]:
    """The plug-in methods of the run (none without ``--method``)."""
    return tuple(ctx.options.get("methods", ()))


def timeout_s(ctx: TaskContext) -> float:
    """The longest a plug-in's call may take, s (``--method-timeout``)."""
    return float(ctx.options.get("method_timeout_s", DEFAULT_TIMEOUT_S))


class EstimatorRun:
    """One plug-in estimator over one task's ``n`` frames.

    Attributes
    ----------
    method : Method
    estimates : list
        Its estimate of each frame (None where it failed).
    log : FailureLog
    seconds : float
        Wall time of its calls, s.
    """

    def __init__(
        self,
        method: Method,
        adapter: PluginJoints | PluginTargets | None,
        n: int,
        why_none: str = "",
    ):
        self.method = method
        self.why_none = why_none
        self.name = method.name
        self.adapter = adapter
        self.estimates: list[Any] = [None] * n
        self.log = FailureLog(n)
        self.seconds = 0.0
        self._prev: Any = None

    def frame(self, i: int, t: float, image1: Array, image2: Array) -> Any:
        """Frame ``i``'s estimate from its own previous one; None when it failed."""
        start = time.perf_counter()
        try:
            if self.adapter is None:
                raise PluginFailure("raised", f"its factory raised {self.why_none}")
            self._prev = self.adapter.estimate(image1, image2, self._prev)
            self.estimates[i] = self._prev
        except PluginFailure as failure:
            self.log.add(i, failure, t)
        self.seconds += time.perf_counter() - start
        return self.estimates[i]

    def close(self) -> None:
        """End the plug-in's thread."""
        if self.adapter is not None:
            self.adapter.close()

    def about(self) -> dict[str, Any]:
        """Its entry in the task's ``plugins`` metrics."""
        kind = "joints" if isinstance(self.adapter, PluginJoints) else "targets"
        return plugin_about(self.method, self.log, (kind,))


def _made(factory: Any) -> tuple[Any, str]:
    """The factory's object, or None and what it raised (every frame then fails)."""
    try:
        return factory(), ""
    except Exception as error:  # counted: every frame of the task fails as "raised"
        return None, f"{type(error).__name__}: {error}"


def joint_runs(ctx: TaskContext, variant: Variant) -> list[EstimatorRun]:
    """A run for each plug-in with a joint estimator for the ``variant`` arm."""
    out = []
    for method in methods(ctx):
        part = method.joints
        if part is None or variant not in part.variants:
            continue
        plugin, why = _made(part.make)
        adapter = None if plugin is None else PluginJoints(plugin, variant, timeout_s(ctx))
        out.append(EstimatorRun(method, adapter, ctx.frames, why))
    return out


def target_runs(ctx: TaskContext) -> list[EstimatorRun]:
    """A run for each plug-in with a target detector."""
    out = []
    for method in methods(ctx):
        if method.targets is None:
            continue
        plugin, why = _made(method.targets.make)
        adapter = None if plugin is None else PluginTargets(plugin, timeout_s(ctx))
        out.append(EstimatorRun(method, adapter, ctx.frames, why))
    return out


def close_all(runs: Sequence[EstimatorRun]) -> None:
    """End every run's plug-in thread."""
    for run in runs:
        run.close()


def finite_or_none(value: Any) -> Any:
    """``value`` with every NaN float (nested in dicts) as None.

    A method that failed on every frame has no figures, and JSON has no NaN.
    """
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, float) and np.isnan(value):
        return None
    return value


def joint_q(run: EstimatorRun) -> Array:
    """The run's q of every frame, (N, 4), rad; NaN where it failed."""
    return np.array([np.full(4, np.nan) if e is None else e.q for e in run.estimates])


def target_positions(run: EstimatorRun) -> tuple[Array, Array]:
    """The run's sphere and box centres of every frame, each (N, 3), m; NaN where none."""

    def vec(p: Array | None) -> Array:
        return np.full(3, np.nan) if p is None else np.asarray(p, dtype=float)

    target = np.array([vec(None if e is None else e.target_base) for e in run.estimates])
    box = np.array([vec(None if e is None else e.box_base) for e in run.estimates])
    return target, box
