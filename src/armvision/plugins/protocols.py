"""What a plug-in is held to: its kinds and their protocols, and how one of its calls fails.

:func:`classify` tells what a factory returned (its kind and the arms it handles) or
says what it lacks; a call that fails is a :class:`PluginFailure`, one of
:data:`FAILURES`, and may take at most :data:`DEFAULT_TIMEOUT_S` by default.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from armvision.control.servo import Command
from armvision.io import InputError
from armvision.robot import VARIANTS
from armvision.vision.baseline.merge import NoAnswer

Array = np.ndarray

#: What a plug-in can be.
KINDS = ("joints", "targets", "controller")
#: Which tasks run each kind (4.3 only for joint estimators that declare the black arm).
TASKS_OF_KIND = {"joints": ("2.1", "4.1", "4.3"), "targets": ("2.2",), "controller": ("3.2", "4.2")}
#: The default ``--method-timeout``: the longest one call of a plug-in may take, s.
DEFAULT_TIMEOUT_S = 10.0
#: Why a frame failed, in the order of their codes (1, 2, ...; 0 is a good frame).
FAILURES = ("raised", "not_finite", "wrong_shape", "timeout")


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


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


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
