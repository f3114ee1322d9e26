"""``armvision.evaluate``: a method's figures on the coursework tasks, for notebooks.

The tasks run here, in this process, as ``armvision run --method`` runs them (same
context and randomness for a seed), and nothing is written: each task's metrics come
back as a dict, equal to the ``metrics.json`` of that run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from armvision.io import InputError
from armvision.plugins import DEFAULT_TIMEOUT_S, Method, method_of
from armvision.tasks.base import TaskContext
from armvision.tasks.closed_loop import ClosedLoops
from armvision.tasks.follow_tasks import FollowTask
from armvision.tasks.runner import TASKS, check_duration, parse_tasks

#: What ``method`` may be besides a plug-in: the built-in methods (run alone).
BUILT_IN = ("ours", "seed", "baseline")


def evaluate(
    method: str | Callable[[], object] | Method,
    tasks: str | Sequence[str] | None = None,
    *,
    duration: float = 60.0,
    seed: int = 0,
    timeout: float = DEFAULT_TIMEOUT_S,
    name: str | None = None,
) -> dict[str, dict[str, Any]]:
    """Run ``method`` beside ours and the seed's on ``tasks``; each task's metrics.

    Parameters
    ----------
    method : str, callable or Method
        ``"NAME=package.module:factory"``, an installed NAME (entry point
        ``armvision.methods``), a factory (called with no arguments; keyed ``name``,
        default its ``__name__``), or ``"ours"`` / ``"seed"`` for the built-in ones alone.
    tasks : str or sequence of str, optional
        ``"2.1,4.1"`` or a list; default: the tasks the method fits (every task for a
        built-in method).
    duration : float
        Simulated seconds per timed task.
    seed : int
        As ``armvision run --seed``.
    timeout : float
        The longest one call of the plug-in may take, s.
    name : str, optional
        The key of a factory's figures (default its ``__name__``).

    Returns
    -------
    dict
        Task name to that task's metrics (``metrics.json``): ``ours``, ``seed`` and the
        method's NAME with the same structure (plus its ``failed_frames``), and
        ``plugins`` (what ran, its first failure).

    Raises
    ------
    InputError
        A method that cannot be imported or implements no protocol, an unknown task,
        a bad duration or timeout.

    Examples
    --------
    >>> import armvision
    >>> from armvision.vision.joints import JointEstimator
    >>> m = armvision.evaluate(JointEstimator, "2.1", duration=0.1, name="mine")
    >>> m["2.1"]["mine"]["q2"] == m["2.1"]["ours"]["q2"]
    True
    """
    check_duration(duration)
    if seed < 0:
        raise InputError(f"seed must be an integer >= 0, got {seed}")
    if not timeout > 0 or not np.isfinite(timeout):
        raise InputError(f"timeout must be a number of seconds > 0, got {timeout}")
    plugins: tuple[Method, ...] = ()
    if not (isinstance(method, str) and method in BUILT_IN):
        plugins = (method_of(method, name),)
    if tasks is None and plugins:
        tasks = list(plugins[0].tasks())
    names = parse_tasks(tasks)
    options: dict[str, Any] = {}
    if plugins:
        options = {"methods": plugins, "method_timeout_s": float(timeout)}
    loops = ClosedLoops()
    out = {}
    for task_name in names:
        ctx = TaskContext(
            duration=duration, seed=seed, rng=np.random.default_rng(seed), options=dict(options)
        )
        task = TASKS[task_name]
        result = task(ctx, loops) if isinstance(task, FollowTask) else task(ctx)
        result.figures = {}
        out[task_name] = result.metrics
    return out
