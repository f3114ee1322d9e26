"""What estimators return, what they raise, and the interface a method implements.

Every joint-angle method (armvision's colour and black-arm estimators, the seed team's
baselines, or your own) returns a :class:`JointEstimate` from the two camera images;
every target method a :class:`TargetEstimate`. :class:`JointsFromImages` and
:class:`TargetsFromImages` are the whole interface the tasks, the CLI and the ROS
estimator node need, so a class with that one ``estimate`` method plugs in.

The smallest joint estimator::

    class MyJoints:
        def estimate(self, image1, image2, prev=None, *, stamps=None):
            q = my_angles(image1, image2)            # 4 floats, rad
            return JointEstimate.from_q(q)           # FK fills in the rest

Images are BGR ``uint8`` arrays of shape ``(800, 800, 3)``, camera 1 then camera 2;
positions are in the base frame, m; angles in rad.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from armvision import kinematics
from armvision.io import InputError
from armvision.robot import SPHERES, Arm, make_arm

Array = np.ndarray


class NoRobotError(InputError):
    """The images show no arm at all."""


@dataclass(frozen=True)
class JointEstimate:
    """Joint angles estimated from two images.

    Attributes
    ----------
    q : ndarray, shape (4,), rad
    ee_base : ndarray, shape (3,), m
        The end effector by vision, base frame (ours: FK of q).
    spheres_base : ndarray, shape (4, 3), m
        Sphere centres of the fitted arm, base frame, :data:`~armvision.robot.SPHERES`
        order.
    visible : ndarray, shape (4, 2), bool
        Each sphere's visibility in camera 1 and camera 2.
    residual_px : float
        Root-mean-square distance of the silhouette points to the fitted circles, px.
    offset_px : ndarray, shape (2, 2), px
        Measured image offset of the robot in each camera (from the yellow sphere).
    held : ndarray, shape (4,), bool
        Joints the images did not determine this frame, held by continuity.
    step : ndarray, shape (4,), rad
        Change of q since the previous estimate (zero without one); the next frame's
        fit starts from ``q + step``.
    flagged : bool
        The estimate should not be trusted (any of ``flags``); False from methods that
        do not judge themselves.
    ee_sigma_m : float or None
        1-sigma of the end effector's position from the fit's covariance, the pixel
        noise measured from its residuals, m (inf: the images do not fix it); None from
        methods that do not say.
    flags : tuple of str
        Why it is flagged, of :data:`armvision.vision.trust.FLAG_REASONS`.
    camera_residual_px : ndarray, shape (2,), px
        RMS residual of each camera's points (NaN: none, or not reported).
    silhouette_points : ndarray, shape (2,), int
        Silhouette points of each camera in the fit (zero: none, or not reported).
    view_shift_px : float
        Largest shift between a sphere view's fitted circle and its points, px (NaN:
        not reported).
    stamps : ndarray, shape (2,), s
        When camera 1's and camera 2's images were taken, as handed in (NaN: not
        given); an image identical to the camera's previous one keeps that one's time.
        The estimate is of the newer instant (:attr:`time`).
    rate : ndarray, shape (4,), rad/s
        Joint velocity tracked through the estimates' stamps (NaN: not known); a
        lagging camera's image is fitted at q moved back by ``rate`` times its lag.
    fingerprints : tuple of int, or None
        Checksums of the two images (:func:`armvision.vision.timing.fingerprint`): the
        next frame tells a repeated image by them. None: not reported.
    rate_frames : int
        Through how many stamped estimates ``rate`` has been tracked (0: not known).
    q_sigma_rad : ndarray, shape (4,), rad
        Each joint's 1-sigma in the fit, images (1 px per silhouette point, as the fit
        weighs them) and continuity prior together (NaN: not reported). The next
        frame's prior grows from it (:class:`~armvision.vision.joints.FitSettings`); for
        a calibrated uncertainty see ``ee_sigma_m``.
    """

    q: Array
    ee_base: Array
    spheres_base: Array
    visible: Array
    residual_px: float
    offset_px: Array
    held: Array = field(default_factory=lambda: np.zeros(4, bool))
    step: Array = field(default_factory=lambda: np.zeros(4))
    flagged: bool = False
    ee_sigma_m: float | None = None
    flags: tuple[str, ...] = ()
    camera_residual_px: Array = field(default_factory=lambda: np.full(2, np.nan))
    silhouette_points: Array = field(default_factory=lambda: np.zeros(2, int))
    view_shift_px: float = float("nan")
    stamps: Array = field(default_factory=lambda: np.full(2, np.nan))
    rate: Array = field(default_factory=lambda: np.full(4, np.nan))
    fingerprints: tuple[int, int] | None = None
    rate_frames: int = 0
    q_sigma_rad: Array = field(default_factory=lambda: np.full(4, np.nan))

    @property
    def time(self) -> float:
        """The instant the estimate is of: the newer stamp, s (NaN: no stamps)."""
        known = self.stamps[np.isfinite(self.stamps)]
        return float(known.max()) if known.size else float("nan")

    @property
    def stale(self) -> bool:
        """A camera repeated its image, its stamp did not advance, or it was blank."""
        return "stale" in self.flags

    @classmethod
    def from_q(cls, q: Array, arm: Arm | None = None) -> JointEstimate:
        """An estimate standing for a known q (a user's ``--prev``): everything visible."""
        arm = make_arm() if arm is None else arm
        q = np.asarray(q, dtype=float)
        return cls(
            q=q,
            ee_base=kinematics.fk(arm, q),
            spheres_base=kinematics.sphere_centres(arm, q),
            visible=np.ones((4, 2), bool),
            residual_px=float("nan"),
            offset_px=np.zeros((2, 2)),
        )

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (the ``armvision estimate`` output)."""
        return {
            "q": self.q.tolist(),
            "ee_base": self.ee_base.tolist(),
            "spheres_base": {
                n: p.tolist() for n, p in zip(SPHERES, self.spheres_base, strict=True)
            },
            "visible": {n: v.tolist() for n, v in zip(SPHERES, self.visible, strict=True)},
            "residual_px": None if np.isnan(self.residual_px) else self.residual_px,
            "offset_px": self.offset_px.tolist(),
            "held": self.held.tolist(),
            "flagged": bool(self.flagged),
            "flags": list(self.flags),
            "ee_sigma_m": _finite_or_none(self.ee_sigma_m),
            "camera_residual_px": [_finite_or_none(x) for x in self.camera_residual_px],
            "silhouette_points": [int(n) for n in self.silhouette_points],
            "view_shift_px": _finite_or_none(self.view_shift_px),
            "stamps": [_finite_or_none(x) for x in self.stamps],
            "stale": self.stale,
        }


def _finite_or_none(x: float | None) -> float | None:
    """A float for JSON: None for None, NaN or inf (JSON has neither)."""
    return None if x is None or not np.isfinite(x) else float(x)


@dataclass(frozen=True)
class TargetEstimate:
    """The target sphere's and the box's centres estimated from two images.

    Attributes
    ----------
    target_base : ndarray, shape (3,), m, or None
        The sphere's centre, base frame; None when it is seen in neither view (lost).
    box_base : ndarray, shape (3,), m, or None
        The box's centre, base frame; None when it is seen in neither view.
    target_seen, box_seen : ndarray, shape (2,), bool
        Whether each object was detected in camera 1 and camera 2. An object seen in one
        view only has its distance from that camera from its image size (and where the
        other view could hide it), far less certain than with two views.
    residual_px : float
        RMS distance of the silhouette points to the fitted outlines, px (NaN: nothing
        fitted).
    tracked : bool
        The fit started from the previous estimate, so the identities are the previous
        frame's; the positions still come from these images alone.
    step_base : ndarray, shape (2, 3), m
        How far the sphere (row 0) and the box (row 1) moved since the previous estimate
        (zero without one, or where either is missing); the next frame's fit starts
        from ``position + step``.
    stamps : ndarray, shape (2,), s
        When camera 1's and camera 2's images were taken, as handed in (NaN: not
        given); the estimate is of the newer instant (:attr:`time`).
    velocity_base : ndarray, shape (2, 3), m/s
        The sphere's (row 0) and the box's velocity tracked through the stamps (NaN: not
        known); a lagging camera's image is fitted with both moved back by it.
    fingerprints : tuple of int, or None
        Checksums of the two images (:func:`armvision.vision.timing.fingerprint`).
    rate_frames : int
        Through how many stamped estimates ``velocity_base`` has been tracked.
    stale : bool
        A camera repeated its image, its stamp did not advance, it was blank, or it lags
        more than the tracked motion can bridge: do not trust the estimate as current.
    target_flagged, box_flagged : bool
        True when that object's estimate should not be trusted: not found, its points
        fit worse than a clean image's, or its sigma too large (see
        :class:`~armvision.vision.targets.TargetSettings`). True for a lost object.
    target_sigma_m, box_sigma_m : float or None
        1-sigma of that object's centre (RMS length of its 3D error) from the fit's
        covariance with the pixel noise measured from its own residuals, m (inf: not
        found or not determined); None from a method that does not say.
    """

    target_base: Array | None
    box_base: Array | None
    target_seen: Array
    box_seen: Array
    residual_px: float = float("nan")
    tracked: bool = False
    step_base: Array = field(default_factory=lambda: np.zeros((2, 3)))
    stamps: Array = field(default_factory=lambda: np.full(2, np.nan))
    velocity_base: Array = field(default_factory=lambda: np.full((2, 3), np.nan))
    fingerprints: tuple[int, int] | None = None
    rate_frames: int = 0
    stale: bool = False

    @property
    def time(self) -> float:
        """The instant the estimate is of: the newer stamp, s (NaN: no stamps)."""
        known = self.stamps[np.isfinite(self.stamps)]
        return float(known.max()) if known.size else float("nan")

    target_flagged: bool = False
    target_sigma_m: float | None = None
    box_flagged: bool = False
    box_sigma_m: float | None = None

    @property
    def lost(self) -> bool:
        """True when the target sphere was not found."""
        return self.target_base is None

    @classmethod
    def nothing(cls) -> TargetEstimate:
        """The estimate of images that show neither object."""
        return cls(
            None,
            None,
            np.zeros(2, bool),
            np.zeros(2, bool),
            target_flagged=True,
            target_sigma_m=float("inf"),
            box_flagged=True,
            box_sigma_m=float("inf"),
        )

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (merged into the ``armvision estimate`` output)."""

        def vec(p: Array | None) -> list[float] | None:
            return None if p is None else [float(x) for x in p]

        return {
            "target_base": vec(self.target_base),
            "box_base": vec(self.box_base),
            "target_seen": [bool(x) for x in self.target_seen],
            "box_seen": [bool(x) for x in self.box_seen],
            "target_lost": self.lost,
            "targets_residual_px": None if np.isnan(self.residual_px) else self.residual_px,
            "targets_tracked": self.tracked,
            "targets_stale": bool(self.stale),
            "target_flagged": bool(self.target_flagged),
            "target_sigma_m": _finite_or_none(self.target_sigma_m),
            "box_flagged": bool(self.box_flagged),
            "box_sigma_m": _finite_or_none(self.box_sigma_m),
        }


@runtime_checkable
class JointsFromImages(Protocol):
    """A joint-angle method: q of the arm from one image pair.

    Implemented by :class:`~armvision.vision.joints.JointEstimator`,
    :class:`~armvision.vision.black.BlackJointEstimator` and the seed team's baselines;
    :func:`armvision.vision.methods.joint_estimator` picks one by name.
    """

    def estimate(
        self,
        image1: Array,
        image2: Array,
        prev: JointEstimate | None = None,
        *,
        stamps: tuple[float, float] | Array | None = None,
    ) -> JointEstimate:
        """Estimate q from camera 1's and camera 2's images.

        Parameters
        ----------
        image1, image2 : ndarray, shape (800, 800, 3), uint8
            BGR images of camera 1 and camera 2 taken at the same time.
        prev : JointEstimate, optional
            This method's estimate of the previous frame (continuity); None for a
            single frame.
        stamps : pair of float, s, optional
            When each image was taken (each camera's own stamp). A method may use them
            (armvision's model a lagging camera with the tracked motion and flag stale
            frames: :mod:`armvision.vision.timing`) or ignore them.

        Returns
        -------
        JointEstimate

        Raises
        ------
        NoRobotError
            The images show no arm.
        """
        ...


@runtime_checkable
class TargetsFromImages(Protocol):
    """A target method: the orange sphere's and box's centres from one image pair.

    Implemented by :class:`~armvision.vision.targets.TargetDetector` and the seed team's
    baseline; :func:`armvision.vision.methods.target_detector` picks one by name.
    """

    def estimate(
        self,
        image1: Array,
        image2: Array,
        prev: TargetEstimate | None = None,
        *,
        stamps: tuple[float, float] | Array | None = None,
    ) -> TargetEstimate:
        """Find both objects in camera 1's and camera 2's images.

        Parameters
        ----------
        image1, image2 : ndarray, shape (800, 800, 3), uint8
            BGR images of camera 1 and camera 2 taken at the same time.
        prev : TargetEstimate, optional
            This method's estimate of the previous frame; None for a single frame.
        stamps : pair of float, s, optional
            When each image was taken; a method may use or ignore them.

        Returns
        -------
        TargetEstimate
            ``target_base`` or ``box_base`` is None where that object was not found.
        """
        ...
