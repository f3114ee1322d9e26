"""Running a plug-in guarded: its own thread, a timeout, its answers checked.

:class:`Guard` calls into one plug-in object with a timeout; :class:`PluginJoints`,
:class:`PluginTargets` and :class:`PluginController` check what each kind answers and
turn it into armvision's own types, raising :class:`~armvision.plugins.protocols.PluginFailure`
for a failed frame; :class:`FailureLog` is the tasks' record of those frames.
"""

from __future__ import annotations

import inspect
import math
import queue
import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from armvision.control.servo import Command
from armvision.plugins.loading import Method
from armvision.plugins.protocols import DEFAULT_TIMEOUT_S, FAILURES, PluginFailure, _one_line
from armvision.robot import Arm, Variant, make_arm
from armvision.vision.estimates import JointEstimate, TargetEstimate

Array = np.ndarray


class _Job:
    def __init__(self, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        self.fn, self.args = fn, args
        self.done = threading.Event()
        self.result: Any = None
        self.error: BaseException | None = None


def _serve(jobs: queue.SimpleQueue[_Job | None]) -> None:
    while True:
        job = jobs.get()
        if job is None:
            return
        try:
            job.result = job.fn(*job.args)
        except (Exception, SystemExit) as error:  # the plug-in's: recorded, frame by frame
            job.error = error
        job.done.set()


class Guard:
    """Calls into one plug-in object on a thread of its own, each with a timeout.

    A call that has not returned after ``timeout_s`` is a ``timeout`` failure; the
    plug-in's thread goes on with it (a thread cannot be stopped), and until it
    returns every later call is a ``timeout`` too, without calling the plug-in again.
    The thread is a daemon: a plug-in that never returns does not keep the process alive.

    Parameters
    ----------
    timeout_s : float
        s, > 0.
    """

    def __init__(self, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        if not timeout_s > 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout_s}")
        self.timeout_s = timeout_s
        self._jobs: queue.SimpleQueue[_Job | None] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._running: _Job | None = None

    def call(self, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)`` on the plug-in's thread; :class:`PluginFailure` if it fails."""
        if self._running is not None and not self._running.done.is_set():
            raise PluginFailure("timeout", "still busy with a call that timed out earlier")
        if self._thread is None:
            self._thread = threading.Thread(
                target=_serve, args=(self._jobs,), name="armvision-plugin", daemon=True
            )
            self._thread.start()
        job = _Job(fn, args)
        self._jobs.put(job)
        if not job.done.wait(self.timeout_s):
            self._running = job
            raise PluginFailure("timeout", f"took longer than {self.timeout_s:g} s")
        if job.error is not None:
            raise PluginFailure("raised", _one_line(job.error))
        return job.result

    def close(self) -> None:
        """Let the thread end (after a call still running, if one is)."""
        if self._thread is not None:
            self._jobs.put(None)
            self._thread = None


def _vector(value: Any, size: int, what: str) -> Array:
    """``value`` as a finite float vector of ``size``; PluginFailure otherwise."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise PluginFailure(
            "wrong_shape", f"{what}: expected {size} floats, got {type(value).__name__}"
        ) from None
    if v.shape != (size,):
        raise PluginFailure("wrong_shape", f"{what}: expected {size} floats, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise PluginFailure("not_finite", f"{what}: {np.array2string(v, precision=3)}")
    return v


def _call_estimate(
    guard: Guard, plugin: object, image1: Array, image2: Array, prev: Any, stamps: Any
) -> Any:
    """``plugin.estimate`` on copies of the images; with ``stamps=`` only if it takes them.

    A plug-in written for images alone (the smallest one there is) is called as it was
    written; one whose ``estimate`` has a ``stamps`` parameter also gets each image's
    stamp, as armvision's own estimators do.
    """
    method = plugin.estimate  # type: ignore[attr-defined]
    copies = (image1.copy(), image2.copy())
    if stamps is not None and _takes_stamps(method):
        return guard.call(lambda: method(*copies, prev, stamps=tuple(stamps)))
    return guard.call(method, *copies, prev)


def _takes_stamps(method: Any) -> bool:
    try:
        parameters = inspect.signature(method).parameters
    except (TypeError, ValueError):
        return False
    return "stamps" in parameters or any(
        p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()
    )


class PluginJoints:
    """A plug-in joint estimator as a :class:`JointsFromImages` that raises on failure.

    Its answers are checked and turned into :class:`JointEstimate` (FK fills in the end
    effector and spheres); a failure raises :class:`PluginFailure`. The plug-in's own
    ``prev`` is what it returned last: pass this adapter's last estimate (or None).
    """

    def __init__(
        self, plugin: object, variant: Variant = "colour", timeout_s: float = DEFAULT_TIMEOUT_S
    ) -> None:
        self.plugin = plugin
        self.arm: Arm = make_arm(variant)
        self.guard = Guard(timeout_s)
        self._answered: tuple[JointEstimate, Any] | None = None

    def estimate(
        self,
        image1: Array,
        image2: Array,
        prev: JointEstimate | None = None,
        *,
        stamps: tuple[float, float] | Array | None = None,
    ) -> JointEstimate:
        """The plug-in's estimate from copies of the images (see the class docstring)."""
        own = prev
        if prev is not None and self._answered is not None and prev is self._answered[0]:
            own = self._answered[1]
        raw = _call_estimate(self.guard, self.plugin, image1, image2, own, stamps)
        if isinstance(raw, JointEstimate):
            _vector(raw.q, 4, "q")
            estimate = raw
        else:
            estimate = JointEstimate.from_q(_vector(raw, 4, "q"), self.arm)
        self._answered = (estimate, raw)
        return estimate

    def close(self) -> None:
        """End the plug-in's thread."""
        self.guard.close()


def _position(value: Any, what: str) -> Array | None:
    return None if value is None else _vector(value, 3, what)


class PluginTargets:
    """A plug-in target detector as a :class:`TargetsFromImages` that raises on failure."""

    def __init__(self, plugin: object, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        self.plugin = plugin
        self.guard = Guard(timeout_s)
        self._answered: tuple[TargetEstimate, Any] | None = None

    def estimate(
        self,
        image1: Array,
        image2: Array,
        prev: TargetEstimate | None = None,
        *,
        stamps: tuple[float, float] | Array | None = None,
    ) -> TargetEstimate:
        """The plug-in's estimate from copies of the images."""
        own = prev
        if prev is not None and self._answered is not None and prev is self._answered[0]:
            own = self._answered[1]
        raw = _call_estimate(self.guard, self.plugin, image1, image2, own, stamps)
        if isinstance(raw, TargetEstimate):
            target, box = _position(raw.target_base, "target"), _position(raw.box_base, "box")
            estimate = raw
        else:
            if raw is None:
                target = box = None
            elif isinstance(raw, tuple | list) and len(raw) == 2 and not np.isscalar(raw[0]):
                target, box = _position(raw[0], "target"), _position(raw[1], "box")
            else:
                target, box = _vector(raw, 3, "target"), None
            seen = np.zeros(2, bool)
            estimate = TargetEstimate(
                target,
                box,
                target_seen=~seen if target is not None else seen,
                box_seen=~seen if box is not None else seen,
            )
        self._answered = (estimate, raw)
        return estimate

    def close(self) -> None:
        """End the plug-in's thread."""
        self.guard.close()


class PluginController:
    """A plug-in controller whose answers are checked and turned into :class:`Command`."""

    def __init__(self, plugin: object, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        self.plugin = plugin
        self.guard = Guard(timeout_s)

    def step(self, q: Array, ee: Array, target: Array | None, box: Array | None = None) -> Command:
        """The plug-in's command for these estimates (copies); PluginFailure on failure."""

        def copy(a: Array | None) -> Array | None:
            return None if a is None else np.array(a, dtype=float)

        raw = self.guard.call(
            self.plugin.step,  # type: ignore[attr-defined]
            copy(q),
            copy(ee),
            copy(target),
            copy(box),
        )
        q_from = np.asarray(q, dtype=float)
        if isinstance(raw, Command):
            _vector(raw.q, 4, "command")
            return raw
        command = _vector(raw, 4, "command")
        return Command(
            q=command,
            dq=command - q_from,
            goal=None,
            error=np.zeros(3),
            target=None,
            target_velocity=np.zeros(3),
            target_lost_s=math.inf,
            reachable=False,
            clearance_m=None,
            locked=np.zeros(4, bool),
            speed_scale=1.0,
        )

    def close(self) -> None:
        """End the plug-in's thread."""
        self.guard.close()


class FailureLog:
    """A plug-in's failures over a run, frame by frame.

    ``codes[i]`` is 0 for a good frame, else 1 + the index of its reason in
    :data:`FAILURES` (the first failure of the frame).
    """

    def __init__(self, n: int) -> None:
        self.codes = np.zeros(n, np.int8)
        self.first: str | None = None

    def add(self, i: int, failure: PluginFailure, t: float | None = None) -> None:
        """Frame ``i`` failed (the first failure of a frame counts)."""
        if self.codes[i]:
            return
        self.codes[i] = 1 + FAILURES.index(failure.why)
        if self.first is None:
            when = f"frame {i + 1}" + ("" if t is None else f" (t = {t:.2f} s)")
            self.first = f"{when}: {failure}"

    def counts(self) -> dict[str, int]:
        """``{"total": frames failed, "raised": ..., "not_finite", "wrong_shape", "timeout"}``."""
        out = {"total": int(np.count_nonzero(self.codes))}
        for k, why in enumerate(FAILURES):
            out[why] = int(np.count_nonzero(self.codes == k + 1))
        return out


def plugin_about(method: Method, log: FailureLog, kinds: Sequence[str]) -> dict[str, Any]:
    """The ``plugins`` entry of a task's metrics for ``method``: what ran, how it failed."""
    parts = {p.kind: p.target for p in method.parts if p.kind in kinds}
    return {
        "factory": "; ".join(f"{k} {t}" for k, t in parts.items()),
        "failed_frames": int(np.count_nonzero(log.codes)),
        "first_failure": log.first,
    }
