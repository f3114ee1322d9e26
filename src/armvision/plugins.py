"""Your own method in the benchmark: plug-in joint estimators, target detectors, controllers.

A plug-in is a *factory*, a callable taking no arguments, named ``package.module:factory``
(or ``path/to/file.py:factory``), or listed under the ``armvision.methods`` entry-point
group of an installed package so that its name alone finds it. What the factory returns
decides what it is:

==============  ============================================================  ==========
kind            the object has                                                tasks
==============  ============================================================  ==========
``joints``      ``estimate(image1, image2, prev=None)`` returning the four    2.1, 4.1
                joint angles (any sequence of 4 floats, rad) or a             (4.3)
                :class:`~armvision.vision.estimates.JointEstimate`
``targets``     ``kind = "targets"`` and ``estimate(image1, image2,           2.2
                prev=None)`` returning a
                :class:`~armvision.vision.estimates.TargetEstimate`, the
                sphere's centre (3 floats, m, base frame), a pair
                ``(sphere, box)`` of such (either None where not found), or
                None (nothing found)
``controller``  ``step(q, ee, target, box=None)`` returning the joint         3.2, 4.2
                command (4 floats, rad, or a
                :class:`~armvision.control.servo.Command`)
==============  ============================================================  ==========

Images are BGR ``uint8`` ``(800, 800, 3)`` arrays, camera 1 first (copies: a plug-in may
change them); ``prev`` is what the method returned last (None at the start; after a
frame it failed on, what it returned before). A controller gets, every frame at 30 Hz,
the estimated joint angles ``q`` (4,), rad, end effector ``ee`` (3,), target centre
``target`` (3,) or None when not found, and box centre ``box`` (3,) or None, in m in the
base frame, from armvision's estimators, or from the joint estimator (and target
detector) named with the same NAME. An object may say which arms it handles,
``variants = ("colour", "black")`` (default colour only): with black it also runs on 4.3.

One NAME may be given several factories of different kinds (``--method mine=m:joints
--method mine=m:control``): they are one method, and its controller is fed by its own
joint estimator. :func:`methods_from_args` turns the command line's ``--method`` values
into :class:`Method` objects; :func:`joint_estimator`, :func:`target_detector` and
:func:`controller` resolve a method name (``ours``, ``seed`` or a plug-in) to an object
the tasks and ``replay`` can run.

Plug-ins run guarded (:class:`Guard`): a call that raises, answers NaN or the wrong shape,
or takes longer than the timeout is a :class:`PluginFailure` for that frame, never an
error of the run; the tasks count such frames per kind (:class:`FailureLog`).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import inspect
import math
import os
import queue
import re
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from armvision.control.servo import Command
from armvision.io import InputError
from armvision.robot import VARIANTS, Arm, Variant, make_arm
from armvision.vision.baseline.merge import NoAnswer
from armvision.vision.estimates import JointEstimate, JointsFromImages, TargetEstimate

Array = np.ndarray

#: The entry-point group an installed package lists its methods under.
ENTRY_POINT_GROUP = "armvision.methods"
#: What a plug-in can be.
KINDS = ("joints", "targets", "controller")
#: Which tasks run each kind (4.3 only for joint estimators that declare the black arm).
TASKS_OF_KIND = {"joints": ("2.1", "4.1", "4.3"), "targets": ("2.2",), "controller": ("3.2", "4.2")}
#: The default ``--method-timeout``: the longest one call of a plug-in may take, s.
DEFAULT_TIMEOUT_S = 10.0
#: Why a frame failed, in the order of their codes (1, 2, ...; 0 is a good frame).
FAILURES = ("raised", "not_finite", "wrong_shape", "timeout")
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


@runtime_checkable
class Controller(Protocol):
    """A control method: the joint command from the estimates of one frame."""

    def step(
        self, q: Array, ee: Array, target: Array | None, box: Array | None = None
    ) -> Command | Sequence[float]:
        """The joint command for this frame.

        Parameters
        ----------
        q : ndarray, shape (4,), rad
            The estimated joint angles.
        ee : ndarray, shape (3,), m
            The estimated end effector, base frame.
        target : ndarray, shape (3,), m, or None
            The estimated target sphere's centre; None when it was not found.
        box : ndarray, shape (3,), m, or None
            The estimated box centre; None when it was not found.

        Returns
        -------
        Command or sequence of 4 floats, rad
            The joint command (the joints' controllers clip it to the limits).
        """
        ...


class PluginFailure(NoAnswer):
    """A plug-in's call failed this frame: ``why`` is one of :data:`FAILURES`.

    A :class:`~armvision.vision.baseline.merge.NoAnswer`: code that handles a method
    answering nothing for a frame handles it too.
    """

    def __init__(self, why: str, message: str) -> None:
        super().__init__(f"{why}: {message}")
        self.why = why
        self.message = message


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
        """The parts it has, in :data:`KINDS` order."""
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


# -- finding and loading factories ---------------------------------------------------------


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


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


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


def classify(obj: object, where: str) -> tuple[str, tuple[str, ...]]:
    """What a factory returned: its kind and the arms it handles.

    Raises
    ------
    InputError
        It implements none of the protocols, declares an unknown kind or variant, or
        lacks the method its declared kind needs.
    """
    declared = getattr(obj, "kind", None)
    has_estimate = callable(getattr(obj, "estimate", None))
    has_step = callable(getattr(obj, "step", None))
    what = type(obj).__name__
    if declared is not None and declared not in KINDS:
        raise InputError(
            f"{where}: the factory's {what} says kind = {declared!r}; use one of {', '.join(KINDS)}"
        )
    if declared is None:
        if has_estimate and has_step:
            raise InputError(
                f"{where}: the factory's {what} has both estimate() and step(); say which it "
                f"is with kind = 'joints', 'targets' or 'controller'"
            )
        declared = "joints" if has_estimate else "controller" if has_step else None
    if declared is None:
        raise InputError(
            f"{where}: the factory returned {what}, which implements no armvision protocol: "
            f"give it estimate(image1, image2, prev=None) (a joint estimator; a target "
            f"detector with kind = 'targets') or step(q, ee, target, box=None) (a controller)"
        )
    needed = "step" if declared == "controller" else "estimate"
    if not callable(getattr(obj, needed, None)):
        raise InputError(
            f"{where}: the factory's {what} says kind = {declared!r} but has no {needed}()"
        )
    variants = getattr(obj, "variants", ("colour",))
    if isinstance(variants, str):
        variants = (variants,)
    try:
        variants = tuple(str(v) for v in variants)
    except TypeError:
        raise InputError(f"{where}: variants must be a tuple of {', '.join(VARIANTS)}") from None
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or not variants:
        raise InputError(f"{where}: variants {variants!r}: give some of {', '.join(VARIANTS)}")
    return declared, variants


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


# -- running a plug-in, guarded ------------------------------------------------------------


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


# -- resolving method names ----------------------------------------------------------------


def _find(name: str, methods: Sequence[Method]) -> Method | None:
    return next((m for m in methods if m.name == name), None)


def joint_estimator(
    name: str,
    variant: Variant = "colour",
    *,
    methods: Sequence[Method] = (),
    fixed_q1: float | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
) -> JointsFromImages:
    """The joint estimator of method ``name``: ``ours``, ``seed`` or a plug-in in ``methods``.

    A plug-in's is a fresh instance, guarded (:class:`PluginJoints`: a failed frame
    raises :class:`PluginFailure`, a ``NoAnswer``); ``fixed_q1`` applies to the
    built-in methods only.

    Raises
    ------
    InputError
        An unknown name, a plug-in without a joint estimator or not for ``variant``.
    """
    found = _find(name, methods)
    if found is None:
        from armvision.vision.methods import joint_estimator as built_in  # imported on use

        try:
            return built_in(name, variant, fixed_q1=fixed_q1)
        except ValueError as error:
            raise InputError(f"{error} (or a plug-in's NAME)") from None
    part = found.joints
    if part is None:
        raise InputError(f"method {name} has no joint estimator (it is {', '.join(found.about())})")
    if variant not in part.variants:
        raise InputError(
            f"method {name}'s joint estimator handles the {', '.join(part.variants)} arm only"
        )
    return PluginJoints(part.make(), variant, timeout_s)


def target_detector(
    name: str, *, methods: Sequence[Method] = (), timeout_s: float = DEFAULT_TIMEOUT_S
) -> Any:
    """The target detector of method ``name`` (see :func:`joint_estimator`)."""
    found = _find(name, methods)
    if found is None:
        from armvision.vision.methods import target_detector as built_in  # imported on use

        try:
            return built_in(name)
        except ValueError as error:
            raise InputError(f"{error} (or a plug-in's NAME)") from None
    if found.targets is None:
        raise InputError(f"method {name} has no target detector (it is {', '.join(found.about())})")
    return PluginTargets(found.targets.make(), timeout_s)


def controller(
    name: str, *, methods: Sequence[Method] = (), timeout_s: float = DEFAULT_TIMEOUT_S
) -> PluginController:
    """The controller of plug-in method ``name``, guarded."""
    found = _find(name, methods)
    if found is None or found.controller is None:
        raise InputError(f"method {name} has no plug-in controller")
    return PluginController(found.controller.make(), timeout_s)


# -- what the tasks record -----------------------------------------------------------------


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


__all__ = [
    "DEFAULT_TIMEOUT_S",
    "ENTRY_POINT_GROUP",
    "FAILURES",
    "Controller",
    "FailureLog",
    "Guard",
    "Method",
    "Part",
    "PluginController",
    "PluginFailure",
    "PluginJoints",
    "PluginTargets",
    "controller",
    "joint_estimator",
    "methods_from_args",
    "target_detector",
]
