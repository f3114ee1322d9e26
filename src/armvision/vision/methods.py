"""Which estimator serves which method and arm: the one place that decides it.

The CLI (``armvision estimate --method --variant --fixed-q1``), the tasks and the ROS
estimator node all get their estimators here:

==========  ========  =====================================  ==========================
method      variant   joints                                 targets
==========  ========  =====================================  ==========================
``ours``    colour    :class:`~.joints.JointEstimator`        :class:`~.targets.TargetDetector`
``ours``    black     :class:`~.black.BlackJointEstimator`    :class:`~.targets.TargetDetector`
``seed``    colour    :class:`~.seed.SeedJointEstimator`      ``SeedTargetDetector``
``seed``    black     :class:`~.seed_black.SeedBlackEstimator` ``SeedTargetDetector``
==========  ========  =====================================  ==========================

``baseline`` is another name for ``seed`` (the seed team's published method).
``fixed_q1`` says q1 is known and held there (task 4.3's black arm, q1 = 0): armvision's
black-arm estimator then fits q2..q4 only, the seed team's methods use their q1 = 0
formulas (they have no other). armvision's colour estimator always estimates q1.

:class:`Vision` pairs a joint and a target method and, when both are armvision's, lets
them share one colour conversion per image (:class:`~armvision.vision.segment.ColourFrame`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from armvision.robot import Variant
from armvision.vision.black import BlackFitSettings, BlackJointEstimator
from armvision.vision.estimates import (
    JointEstimate,
    JointsFromImages,
    TargetEstimate,
    TargetsFromImages,
)
from armvision.vision.joints import FitSettings, JointEstimator
from armvision.vision.seed import SeedJointEstimator
from armvision.vision.seed_black import SeedBlackEstimator
from armvision.vision.segment import ColourFrame
from armvision.vision.targets import SeedTargetDetector, TargetDetector

Array = np.ndarray
Method = Literal["ours", "seed"]

#: Method names as the CLI and the tasks spell them.
METHODS: tuple[str, ...] = ("ours", "seed")
#: Other spellings of a method.
ALIASES: dict[str, Method] = {"baseline": "seed"}


def method_name(method: str) -> Method:
    """The canonical name of ``method`` (``"baseline"`` is ``"seed"``).

    Raises
    ------
    ValueError
        An unknown method.
    """
    name = ALIASES.get(method, method)
    if name == "ours":
        return "ours"
    if name == "seed":
        return "seed"
    known = ", ".join([*METHODS, *ALIASES])
    raise ValueError(f"unknown method {method!r}: use one of {known}")


def joint_estimator(
    method: str = "ours",
    variant: Variant = "colour",
    *,
    fixed_q1: float | None = None,
    settings: FitSettings | BlackFitSettings | None = None,
) -> JointsFromImages:
    """The joint-angle estimator of ``method`` for the ``variant`` arm.

    Parameters
    ----------
    method : {"ours", "seed", "baseline"}
    variant : {"colour", "black"}
    fixed_q1 : float or None, rad
        q1 is known to be this (see the module docstring); None: q1 moves.
    settings : FitSettings or BlackFitSettings, optional
        armvision's fit settings for that arm (default: the estimator's own).

    Raises
    ------
    ValueError
        An unknown method or variant, a ``fixed_q1`` the method cannot hold, or settings
        for another estimator.
    """
    name = method_name(method)
    if variant not in ("colour", "black"):
        raise ValueError(f"unknown variant {variant!r}: use colour or black")
    if name == "seed":
        if settings is not None:
            raise ValueError("the seed team's methods take no fit settings")
        if fixed_q1 is not None and fixed_q1 != 0.0:
            raise ValueError(f"the seed team's methods hold q1 at 0 only, got {fixed_q1:g}")
        if variant == "black":
            return SeedBlackEstimator()  # q1 = 0 by construction
        return SeedJointEstimator(q1_moves=fixed_q1 is None)
    if variant == "black":
        if settings is not None and not isinstance(settings, BlackFitSettings):
            raise ValueError("the black arm's estimator takes BlackFitSettings")
        if settings is None:
            return BlackJointEstimator(fixed_q1=fixed_q1)
        return BlackJointEstimator(fixed_q1=fixed_q1, settings=settings)
    if fixed_q1 is not None:
        raise ValueError("fixed_q1 applies to the black arm only (the colour arm's q1 is seen)")
    if settings is not None and not isinstance(settings, FitSettings):
        raise ValueError("the colour arm's estimator takes FitSettings")
    return JointEstimator() if settings is None else JointEstimator(settings=settings)


def target_detector(method: str = "ours") -> TargetsFromImages:
    """The target (sphere and box) detector of ``method``.

    Raises
    ------
    ValueError
        An unknown method.
    """
    return TargetDetector() if method_name(method) == "ours" else SeedTargetDetector()


@dataclass(frozen=True)
class Frames:
    """One image pair, with its colour conversion when an estimator uses it.

    Attributes
    ----------
    images : tuple of ndarray, each (800, 800, 3), uint8
        Camera 1's and camera 2's BGR images.
    colour : tuple of ColourFrame, or None
        Both images' hue classes, computed once for every estimator that uses them.
    """

    images: tuple[Array, Array]
    colour: tuple[ColourFrame, ColourFrame] | None


@dataclass(frozen=True)
class Vision:
    """A joint method and a target method run on the same image pairs.

    Parameters
    ----------
    joints : JointsFromImages
    targets : TargetsFromImages

    Examples
    --------
    >>> from armvision.sim.snapshot import snapshot   # any two BGR (800, 800, 3) images
    >>> shot = snapshot([0.0, 0.5, -0.3, 0.4], t=2.0)
    >>> vision = Vision.of("ours")
    >>> frames = vision.frames(*shot.images)       # one colour conversion per image
    >>> arm = vision.estimate_joints(frames, None)  # None: no previous estimate
    >>> objects = vision.estimate_targets(frames, None)
    >>> bool(np.allclose(arm.q, shot.truth.q, atol=0.03))
    True
    >>> bool(np.linalg.norm(objects.target_base - shot.truth.target_base) < 0.02)
    True
    """

    joints: JointsFromImages
    targets: TargetsFromImages

    @classmethod
    def of(
        cls,
        method: str = "ours",
        variant: Variant = "colour",
        *,
        fixed_q1: float | None = None,
        settings: FitSettings | BlackFitSettings | None = None,
    ) -> Vision:
        """``method``'s joint estimator (as :func:`joint_estimator`) and target detector."""
        return cls(
            joint_estimator(method, variant, fixed_q1=fixed_q1, settings=settings),
            target_detector(method),
        )

    def frames(self, image1: Array, image2: Array) -> Frames:
        """The pair, converted once for the estimators that share a colour conversion."""
        shared = isinstance(self.joints, JointEstimator) or isinstance(self.targets, TargetDetector)
        colour = (ColourFrame(image1), ColourFrame(image2)) if shared else None
        return Frames((image1, image2), colour)

    def estimate_joints(self, frames: Frames, prev: JointEstimate | None = None) -> JointEstimate:
        """The joint method's estimate (raises what it raises, e.g. NoRobotError)."""
        if isinstance(self.joints, JointEstimator) and frames.colour is not None:
            return self.joints.estimate_frames(frames.colour, prev)
        return self.joints.estimate(*frames.images, prev)

    def estimate_targets(
        self, frames: Frames, prev: TargetEstimate | None = None
    ) -> TargetEstimate:
        """The target method's estimate."""
        if isinstance(self.targets, TargetDetector) and frames.colour is not None:
            return self.targets.estimate_frames(frames.colour, prev)
        return self.targets.estimate(*frames.images, prev)
