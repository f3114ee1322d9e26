"""Online camera refinement: the cameras re-calibrated from the frames already seen.

A running estimator hands every image pair and its estimate to a :class:`CameraRefiner`.
It keeps one pair in ``keep_every`` (so its window spans the arm's motion) and, when
the estimates since its last attempt were mostly flagged for what a wrong camera model
causes (``residual``, ``cameras_disagree``, ``offset``: :data:`CAMERA_FLAGS`), runs a
small bundle adjustment (:func:`armvision.vision.calibration.calibrate`) over the
window, started from the current cameras. The result replaces the cameras only when the
frames determine them (every sigma within the calibration's limits) and the residual
drops to at most ``min_drop`` of what the current cameras leave; otherwise the cameras
stay as they were, and the attempt is recorded with why. So clean estimates cost
nothing, and a camera knocked during a run is recovered once the window holds enough
frames of the knocked camera.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from armvision.camera import CAMERAS, Camera
from armvision.robot import Arm
from armvision.vision.calibration import (
    Calibration,
    CalibrationError,
    CalibrationSettings,
    calibrate,
)

Array = np.ndarray

#: The flags a wrong camera model raises (of :data:`armvision.vision.trust.FLAG_REASONS`).
CAMERA_FLAGS = ("residual", "cameras_disagree", "offset")


#: The bundle adjustment's settings online: a prior on each camera's move (0.05 m,
#: 0.02 rad, 2 %; against the thousands of silhouette residuals it holds only what the
#: window barely determines, a camera's distance against its focal length) and the
#: sigma limits loosened to match (a window spans a few seconds of motion).
ONLINE_CALIBRATION = CalibrationSettings(
    rounds=2,
    camera_prior=(0.05, 0.02, 0.02),
    max_position_sigma_m=0.2,
    max_rotation_sigma_rad=float(np.radians(0.5)),
    max_focal_sigma=0.02,
    # The window's few frames are refined often; the boundary-pixel fit is enough there
    # and several times cheaper than the edge refinement.
    edge_refine=False,
)


@dataclass(frozen=True)
class RefineSettings:
    """When and how the cameras are refined.

    Attributes
    ----------
    window : int
        Image pairs in a refinement's bundle adjustment (the most recent kept).
    keep_every : int
        Keep one pair in this many for the window (frames), so it spans more motion.
    min_interval : int
        Frames between attempts at the least; each attempt that changes nothing doubles
        the interval (up to ``max_backoff`` times this), an accepted one resets it, so
        a camera the frames cannot improve costs little.
    max_backoff : int
    trigger_fraction : float
        Attempt when at least this fraction of the estimates since the last attempt
        carry a :data:`CAMERA_FLAGS` flag (or were refused).
    min_drop : float
        Accept when the RMS residual after is at most this times the one before.
    polish_drop : float
        After an accepted refinement the next attempts come every ``min_interval``
        frames, flagged or not (each window holds newer frames of the moved camera), and
        are accepted while the residual drops to at most this times the one before; the
        first that does not ends them.
    calibration : CalibrationSettings
    """

    window: int = 12
    keep_every: int = 10
    min_interval: int = 30
    max_backoff: int = 16
    trigger_fraction: float = 0.5
    min_drop: float = 0.7
    polish_drop: float = 0.97
    calibration: CalibrationSettings = field(default_factory=lambda: ONLINE_CALIBRATION)


@dataclass(frozen=True)
class Refinement:
    """One attempt.

    Attributes
    ----------
    frame : int
        The frame (0-based, as handed to :meth:`CameraRefiner.update`) it was made at.
    accepted : bool
    residual_px_before, residual_px_after : float
        RMS residual of the window with the cameras before and the refined ones, px
        (NaN when the calibration refused).
    reason : str
        Why it was not accepted ("" when it was).
    """

    frame: int
    accepted: bool
    residual_px_before: float
    residual_px_after: float
    reason: str

    def to_dict(self) -> dict[str, Any]:
        """As JSON: NaN residuals as None."""

        def num(x: float) -> float | None:
            return float(x) if np.isfinite(x) else None

        return {
            "frame": self.frame,
            "accepted": self.accepted,
            "residual_px_before": num(self.residual_px_before),
            "residual_px_after": num(self.residual_px_after),
            "reason": self.reason,
        }


class CameraRefiner:
    """Refines the cameras an estimator assumes from the pairs it sees (see the module).

    Parameters
    ----------
    cameras : (Camera, Camera)
        Where the cameras are assumed to start.
    settings : RefineSettings
    fixed_q1 : float or None, rad
        q1 of every frame when it is known (as the estimator's); None: fitted.
    arm : Arm, optional
        The colour variant (default).
    """

    def __init__(
        self,
        cameras: tuple[Camera, ...] = CAMERAS,
        settings: RefineSettings = RefineSettings(),
        *,
        fixed_q1: float | None = None,
        arm: Arm | None = None,
    ) -> None:
        self.cameras: tuple[Camera, Camera] = (cameras[0], cameras[1])
        self.settings = settings
        self.fixed_q1 = fixed_q1
        self.arm = arm
        self.attempts: list[Refinement] = []
        self._window: deque[tuple[Array, Array]] = deque(maxlen=settings.window)
        self._frame = -1
        self._since = 0
        self._flagged = 0
        # After an accepted refinement, keep refining (flagged or not) while it helps.
        self._polishing = False
        self._interval = settings.min_interval

    def update(self, images: tuple[Array, Array], estimate: Any) -> bool:
        """Take one pair and its estimate (None: refused); True when the cameras changed.

        ``images``: camera 1's and camera 2's (800, 800, 3) uint8 BGR images. The
        estimate is anything with ``flags`` (a :class:`~armvision.vision.joints.
        JointEstimate`).
        """
        s = self.settings
        self._frame += 1
        self._since += 1
        if estimate is not None and self._frame % s.keep_every == 0:
            self._window.append((images[0], images[1]))
        flags = () if estimate is None else tuple(getattr(estimate, "flags", ()))
        if estimate is None or any(f in CAMERA_FLAGS for f in flags):
            self._flagged += 1
        due = (
            self._since >= self._interval
            and len(self._window) == s.window
            and (self._polishing or self._flagged >= s.trigger_fraction * self._since)
        )
        if not due:
            if self._since >= self._interval:  # a fresh count for the next interval
                self._since, self._flagged = 0, 0
            return False
        self._since, self._flagged = 0, 0
        changed = self._attempt()
        if changed:
            self._interval = s.min_interval
        else:
            self._interval = min(2 * self._interval, s.max_backoff * s.min_interval)
        return changed

    def _attempt(self) -> bool:
        """Refine each camera alone (the other held), keep the better; both if neither."""
        results: list[Calibration] = []
        errors: list[str] = []
        for free in ((False, True), (True, False), (True, True)):
            if free == (True, True) and results:
                break
            try:
                results.append(
                    calibrate(
                        list(self._window),
                        self.cameras,
                        fixed_q1=self.fixed_q1,
                        settings=self.settings.calibration,
                        arm=self.arm,
                        free=free,
                    )
                )
            except CalibrationError as error:
                which = "both cameras" if all(free) else f"camera {free.index(True) + 1} alone"
                errors.append(f"{which}: {error}")
        if not results:
            self.attempts.append(Refinement(self._frame, False, np.nan, np.nan, "; ".join(errors)))
            return False
        result = min(results, key=lambda r: r.residual_px_after)
        before, after = result.residual_px_before, result.residual_px_after
        drop = self.settings.polish_drop if self._polishing else self.settings.min_drop
        if not after <= drop * before:
            self._polishing = False
            self.attempts.append(
                Refinement(
                    self._frame,
                    False,
                    before,
                    after,
                    f"the residual dropped only from {before:.2f} to {after:.2f} px",
                )
            )
            return False
        self.cameras = result.cameras
        self._polishing = True
        self.attempts.append(Refinement(self._frame, True, before, after, ""))
        return True
