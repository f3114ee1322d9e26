"""Which estimator serves which method and arm: the one place that decides it.

The CLI (``armvision estimate --method --variant --fixed-q1``), the tasks and the ROS
estimator node all get their estimators here (modules of :mod:`armvision.vision`):

========  =======  ======================================  =======================================
method    variant  joints                                  targets
========  =======  ======================================  =======================================
``ours``  colour   ``joints.JointEstimator``               ``targets.TargetDetector``
``ours``  black    ``black.BlackJointEstimator``           ``targets.TargetDetector``
``seed``  colour   ``baseline.joints.SeedJointEstimator``  ``baseline.targets.SeedTargetDetector``
``seed``  black    ``baseline.black.SeedBlackEstimator``   ``baseline.targets.SeedTargetDetector``
========  =======  ======================================  =======================================

``baseline`` is another name for ``seed``: the seed team's published code, rewritten in
:mod:`armvision.vision.baseline` (their code is followed where it and their report
disagree). ``fixed_q1`` says q1 is known and held there (tasks 2.1 and 4.3, q1 = 0):
armvision's estimators then fit q2..q4 only. Their code has no q1: their colour-arm
rules are applied in the frame turned by ``fixed_q1`` (0 when it is None), their
black-arm method assumes q1 = 0 (fixed yellow and blue pixels) and takes no other.
Their estimators raise :class:`~armvision.vision.baseline.merge.NoAnswer` on a frame
their code would crash or hang on (it publishes nothing for it).

:class:`Vision` pairs a joint and a target method and, when both are armvision's, lets
them share one colour conversion per image (:class:`~armvision.vision.segment.ColourFrame`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from armvision.camera import CAMERAS, Camera
from armvision.robot import Variant
from armvision.vision import timing
from armvision.vision.baseline.black import SeedBlackEstimator
from armvision.vision.baseline.joints import SeedJointEstimator
from armvision.vision.baseline.targets import SeedTargetDetector
from armvision.vision.black import BlackFitSettings, BlackJointEstimator
from armvision.vision.estimates import (
    JointEstimate,
    JointsFromImages,
    TargetEstimate,
    TargetsFromImages,
)
from armvision.vision.joints import FitSettings, JointEstimator
from armvision.vision.segment import ColourFrame
from armvision.vision.targets import TargetDetector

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
    cameras: tuple[Camera, ...] = CAMERAS,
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
    cameras : tuple of Camera
        The cameras armvision's estimators assume (default the nominal two; e.g. from
        ``armvision calibrate``). The seed team's method has its fixed pixel scale and
        takes none.

    Raises
    ------
    ValueError
        An unknown method or variant, a ``fixed_q1`` the method cannot hold, settings
        for another estimator, or cameras for the seed team's method.
    """
    name = method_name(method)
    if variant not in ("colour", "black"):
        raise ValueError(f"unknown variant {variant!r}: use colour or black")
    if name == "seed":
        if settings is not None:
            raise ValueError("the seed team's methods take no fit settings")
        if cameras is not CAMERAS:
            raise ValueError("the seed team's methods take no camera models (fixed 0.04 m/px)")
        if variant == "black":
            if fixed_q1 is not None and fixed_q1 != 0.0:
                raise ValueError(
                    "the seed team's black-arm method assumes q1 = 0 (fixed yellow and blue "
                    f"pixels), got {fixed_q1:g}"
                )
            return SeedBlackEstimator()  # q1 = 0 by construction
        # Their code has no q1: 0 unless fixed_q1 gives it.
        return SeedJointEstimator(fixed_q1=0.0 if fixed_q1 is None else fixed_q1)
    if variant == "black":
        if settings is not None and not isinstance(settings, BlackFitSettings):
            raise ValueError("the black arm's estimator takes BlackFitSettings")
        if settings is None:
            return BlackJointEstimator(cameras=cameras, fixed_q1=fixed_q1)
        return BlackJointEstimator(cameras=cameras, fixed_q1=fixed_q1, settings=settings)
    if settings is not None and not isinstance(settings, FitSettings):
        raise ValueError("the colour arm's estimator takes FitSettings")
    if settings is None:
        return JointEstimator(cameras=cameras, fixed_q1=fixed_q1)
    return JointEstimator(cameras=cameras, settings=settings, fixed_q1=fixed_q1)


def target_detector(
    method: str = "ours", cameras: tuple[Camera, ...] = CAMERAS
) -> TargetsFromImages:
    """The target (sphere and box) detector of ``method``, assuming ``cameras``.

    Raises
    ------
    ValueError
        An unknown method, or cameras for the seed team's.
    """
    if method_name(method) == "ours":
        return TargetDetector(cameras=cameras)
    if cameras is not CAMERAS:
        raise ValueError("the seed team's methods take no camera models (fixed 0.04 m/px)")
    return SeedTargetDetector()


@dataclass(frozen=True)
class Frames:
    """One image pair, with its colour conversion when an estimator uses it.

    Attributes
    ----------
    images : tuple of ndarray, each (800, 800, 3), uint8
        Camera 1's and camera 2's BGR images.
    colour : tuple of ColourFrame, or None
        Both images' hue classes, computed once for every estimator that uses them.
    stamps : ndarray, shape (2,), s, or None
        When each image was taken (each camera's own stamp); None: not known.
    """

    images: tuple[Array, Array]
    colour: tuple[ColourFrame, ColourFrame] | None
    stamps: Array | None = None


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
        cameras: tuple[Camera, ...] = CAMERAS,
    ) -> Vision:
        """``method``'s joint estimator (as :func:`joint_estimator`) and target detector."""
        return cls(
            joint_estimator(method, variant, fixed_q1=fixed_q1, settings=settings, cameras=cameras),
            target_detector(method, cameras),
        )

    def frames(
        self, image1: Array, image2: Array, stamps: tuple[float, float] | Array | None = None
    ) -> Frames:
        """The pair, converted once for the estimators that share a colour conversion.

        ``stamps``: when each image was taken, s (see :class:`Frames`).

        Raises
        ------
        InputError
            An image is not an (800, 800, 3) uint8 array, or the stamps not two numbers.
        """
        shared = isinstance(self.joints, JointEstimator) or isinstance(self.targets, TargetDetector)
        colour = (ColourFrame(image1), ColourFrame(image2)) if shared else None
        times = None if stamps is None else timing.check_stamps(stamps)
        return Frames((image1, image2), colour, times)

    def estimate_joints(self, frames: Frames, prev: JointEstimate | None = None) -> JointEstimate:
        """The joint method's estimate (raises what it raises, e.g. NoRobotError)."""
        if isinstance(self.joints, JointEstimator) and frames.colour is not None:
            return self.joints.estimate_frames(frames.colour, prev, stamps=frames.stamps)
        if frames.stamps is None:  # a method written before stamps takes none
            return self.joints.estimate(*frames.images, prev)
        return self.joints.estimate(*frames.images, prev, stamps=frames.stamps)

    def estimate_targets(
        self, frames: Frames, prev: TargetEstimate | None = None
    ) -> TargetEstimate:
        """The target method's estimate."""
        if isinstance(self.targets, TargetDetector) and frames.colour is not None:
            return self.targets.estimate_frames(frames.colour, prev, stamps=frames.stamps)
        if frames.stamps is None:
            return self.targets.estimate(*frames.images, prev)
        return self.targets.estimate(*frames.images, prev, stamps=frames.stamps)
