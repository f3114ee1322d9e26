"""The Rerun logger: each frame of a run drawn into its recording.

The arm, the sphere and the box (true and estimated), the goal, the clearance, the camera
images and the estimators' overlays, and the time series, queued into a
:class:`~armvision.rerun_log.recording.RecordingFile` one row per entity and frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from armvision import kinematics
from armvision.camera import CAMERAS, Camera, project, project_sphere
from armvision.control.clearance import arm_parts, box_bounds, segment_box_distances
from armvision.control.servo import reach_bound
from armvision.rerun_log.recording import TIMELINE, RecordingFile, require_rerun
from armvision.rerun_log.scene import log_scene
from armvision.robot import BASE_IN_WORLD, Arm, make_arm
from armvision.target_shapes import TARGETS
from armvision.vision.estimates import JointEstimate, TargetEstimate

Array = np.ndarray


def _finite(p: Array | None) -> bool:
    return p is not None and bool(np.all(np.isfinite(p)))


class RerunLogger(RecordingFile):
    """Log frames of a run to a Rerun recording (``.rrd``), streamed as they come.

    Parameters
    ----------
    path : path
        The ``.rrd`` file to write (replaced if it exists).
    variant : {"colour", "black"}
        The arm the run shows.
    cameras : sequence of Camera
        The two cameras, their real poses (default: the coursework's): the pinholes and
        transforms, where the images hang in 3D.
    estimator_cameras : sequence of Camera, optional
        The cameras the estimators assume (a camera file, e.g. from ``armvision
        calibrate``), through which the overlays project what they found, so an overlay
        lands where the estimator saw it; default: ``cameras``.
    image_every : int
        Log the camera images of every n-th frame only (JPEG, about 15 kB each); every
        other entity is logged every frame.
    jpeg_quality : int
        0-100.
    chase : bool
        Log the end effector's distance to the sphere and the reach bound (3.2, 4.2).
    clearance : bool
        Log the arm's clearance from the box (4.2).
    flush_every : int
        Frames queued before they go to the file (one chunk per entity: far cheaper
        than a message per entity and frame); 30 is a second of the world's time.
    application : str
        The recording's application id (what the viewer shows).
    atomic : bool
        Write under a temporary name beside ``path`` (``.NAME.PID.tmp``) and put the
        file in place, finished, on :meth:`close`; :meth:`abort`, or the process ending
        without a close (a crash), leaves nothing. For the ROS nodes, which record until
        they are stopped.

    Examples
    --------
    Inside a task's loop (not run here: it needs the loop's images and estimates;
    ``tests/test_rerun_log.py`` writes and reads back real recordings):

    >>> with RerunLogger("run.rrd") as log:          # doctest: +SKIP
    ...     log.frame(t, images=(im1, im2), joint=estimate, q_true=q)
    """

    def __init__(
        self,
        path: str | Path,
        *,
        variant: str = "colour",
        cameras: Sequence[Camera] = CAMERAS,
        estimator_cameras: Sequence[Camera] | None = None,
        image_every: int = 1,
        jpeg_quality: int = 75,
        chase: bool = False,
        clearance: bool = False,
        flush_every: int = 30,
        application: str = "armvision",
        atomic: bool = False,
    ) -> None:
        rr = require_rerun()
        if image_every < 1:
            raise ValueError(f"image_every must be >= 1, got {image_every}")
        super().__init__(rr, path, atomic=atomic)
        self.arm: Arm = make_arm(variant)  # type: ignore[arg-type]
        self.cameras = tuple(cameras)
        self.estimator_cameras = (
            self.cameras if estimator_cameras is None else tuple(estimator_cameras)
        )
        if len(self.estimator_cameras) != len(self.cameras):
            raise ValueError("cameras and estimator_cameras must be the same two cameras")
        self.image_every = image_every
        self.jpeg_quality = int(jpeg_quality)
        self.chase, self.with_clearance = chase, clearance
        self.flush_every = int(flush_every)
        self.frames = 0
        self._sphere_radii = np.array([s.radius for s in self.arm.spheres])
        self._sphere_half_sizes = np.repeat(self._sphere_radii[:, None], 3, axis=1)
        half = np.asarray(TARGETS.box_size) / 2
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        self._box_corners = signs * half
        self._open(application)
        self._static()

    def _static(self) -> None:
        """The base, the cameras and every entity's style (:func:`log_scene`)."""
        log_scene(
            self._log,
            self.rr,
            self.arm,
            self.cameras,
            chase=self.chase,
            clearance=self.with_clearance,
        )

    # -- one frame -------------------------------------------------------------------------

    def frame(
        self,
        t: float,
        *,
        images: tuple[Array, Array] | None = None,
        joint: JointEstimate | None = None,
        targets: TargetEstimate | None = None,
        q_true: Array | None = None,
        target_true_base: Array | None = None,
        box_true_base: Array | None = None,
        goal_base: Array | None = None,
        clearance_estimated_m: float | None = None,
        q_command: Array | None = None,
        ee_to_sphere_estimated_m: float | None = None,
    ) -> None:
        """Log one frame at ``t`` (s of the world's time).

        Rows are queued and sent every ``flush_every`` frames (and on :meth:`close`); the
        images go at once.

        Parameters
        ----------
        t : float, s
        images : pair of ndarray, shape (H, W, 3), uint8 BGR, optional
            Camera 1 and camera 2 (logged every ``image_every``-th frame).
        joint : JointEstimate, optional
            The estimated arm (3D, overlay, residual, held joints).
        targets : TargetEstimate, optional
            The estimated sphere and box (3D, overlay, residual, seen flags).
        q_true : ndarray, shape (4,), rad, optional
        target_true_base, box_true_base : ndarray, shape (3,), m, optional
            The truth, for evaluation only (from the task, never from the estimators).
        goal_base : ndarray, shape (3,), m, optional
            The controller's goal for the end effector (NaN: none yet).
        clearance_estimated_m : float, optional
            The controller's own estimate of the clearance (4.2).
        q_command : ndarray, shape (4,), rad, optional
            The joint command a controller sent (``series/joints/command``).
        ee_to_sphere_estimated_m : float, optional
            With ``chase``: the estimated end effector's distance to the estimated sphere
            (NaN: no sphere), m, where no ``joint`` gives it (the follower node).
        """
        rr, arm = self.rr, self.arm
        self._t = float(t)
        q_est = None if joint is None else np.asarray(joint.q, dtype=float)
        if q_true is not None:
            q_true = np.asarray(q_true, dtype=float)
            self._arm("true", q_true)
            self._scalars("series/joints/true", q_true)
        if q_est is not None:
            self._arm("estimated", q_est)
            self._scalars("series/joints/estimated", q_est)
        if q_command is not None:
            self._scalars("series/joints/command", q_command)
        target_est = None if targets is None else targets.target_base
        box_est = None if targets is None else targets.box_base
        if target_true_base is not None:
            self._sphere("base/target/true", target_true_base)
        if box_true_base is not None:
            self._box("base/box/true", box_true_base)
        if targets is not None:
            self._sphere("base/target/estimated", target_est)
            self._box("base/box/estimated", box_est)
        if goal_base is not None:
            goal = np.asarray(goal_base, dtype=float).reshape(-1, 3)[: int(_finite(goal_base))]
            self._row("base/goal", rr.Points3D, len(goal), positions=goal)

        if joint is not None:
            self._scalars("series/residual_px/joints", joint.residual_px)
            self._scalars("series/flags/held", np.asarray(joint.held, dtype=float))
        if targets is not None:
            self._scalars("series/residual_px/targets", targets.residual_px)
            self._scalars("series/flags/target_seen", np.asarray(targets.target_seen, float))
            self._scalars("series/flags/box_seen", np.asarray(targets.box_seen, float))
            self._scalars("series/flags/target_tracked", float(targets.tracked))
        if self.chase:
            if q_true is not None and target_true_base is not None:
                ee = kinematics.fk(arm, q_true)
                self._scalars("series/ee_to_sphere/true", np.linalg.norm(ee - target_true_base))
                bound = reach_bound(arm, np.asarray(target_true_base, dtype=float)[None])
                self._scalars("series/ee_to_sphere/reach_bound", bound)
            if ee_to_sphere_estimated_m is not None:
                self._scalars("series/ee_to_sphere/estimated", ee_to_sphere_estimated_m)
            elif joint is not None:
                d_est = (
                    np.linalg.norm(joint.ee_base - target_est) if _finite(target_est) else np.nan
                )
                self._scalars("series/ee_to_sphere/estimated", d_est)
        if self.with_clearance:
            if q_true is not None and _finite(box_true_base):
                assert box_true_base is not None
                gap = self._clearance(q_true, np.asarray(box_true_base, dtype=float))
                self._scalars("series/clearance/true", gap)
            value = np.nan if clearance_estimated_m is None else clearance_estimated_m
            self._scalars("series/clearance/estimated", value)

        # The cameras: the image now and then (at once), the overlay every frame.
        if images is not None and self.frames % self.image_every == 0:
            self.rec.set_time(TIMELINE, duration=self._t)
            for cam, image in zip(self.cameras, images, strict=True):
                ok, jpeg = cv2.imencode(
                    ".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality]
                )
                if not ok:
                    raise RuntimeError(f"could not encode the {cam.name} image as JPEG")
                self._log(
                    f"base/{cam.name}/image",
                    rr.EncodedImage(contents=jpeg.tobytes(), media_type="image/jpeg"),
                )
        if joint is not None or targets is not None:
            for i, (cam, assumed) in enumerate(
                zip(self.cameras, self.estimator_cameras, strict=True)
            ):
                self._overlay(i, cam.name, assumed, joint, targets, target_est, box_est)
        self.frames += 1
        if self.frames % self.flush_every == 0:
            self.flush()

    def _arm(self, who: str, q: Array) -> None:
        rr, arm = self.rr, self.arm
        self._row(
            f"base/arm/{who}/links",
            rr.LineStrips3D,
            1,
            strips=[kinematics.joint_positions(arm, q)],
        )
        self._row(
            f"base/arm/{who}/spheres",
            rr.Ellipsoids3D,
            4,
            centers=kinematics.sphere_centres(arm, q),
            half_sizes=self._sphere_half_sizes,
        )

    def _sphere(self, entity: str, centre: Array | None) -> None:
        r = TARGETS.sphere_radius
        n = int(_finite(centre))
        self._row(
            entity,
            self.rr.Ellipsoids3D,
            n,
            centers=np.asarray(centre if n else np.empty(3), dtype=float).reshape(1, 3)[:n],
            half_sizes=np.full((n, 3), r),
        )

    def _box(self, entity: str, centre: Array | None) -> None:
        n = int(_finite(centre))
        self._row(
            entity,
            self.rr.Boxes3D,
            n,
            centers=np.asarray(centre if n else np.empty(3), dtype=float).reshape(1, 3)[:n],
            half_sizes=np.tile(np.asarray(TARGETS.box_size) / 2, (n, 1)),
        )

    def _clearance(self, q: Array, box_base: Array) -> float:
        """The true shortest gap between the arm's parts and the box, drawn; m."""
        parts = arm_parts(self.arm, q)
        a = np.array([part.a for part in parts])
        b = np.array([part.b for part in parts])
        radii = np.array([part.radius for part in parts])
        lower, upper = box_bounds(box_base, TARGETS.box_size)
        dist, on_part, on_box = segment_box_distances(a, b, lower, upper)
        gaps = dist - radii
        k = int(np.argmin(gaps))
        direction = on_part[k] - on_box[k]
        norm = float(np.linalg.norm(direction))
        surface = on_part[k] - (radii[k] * direction / norm if norm > 0 else 0.0)
        self._row(
            "base/clearance",
            self.rr.LineStrips3D,
            1,
            strips=[np.array([on_box[k], surface])],
            labels=[f"{parts[k].name} {gaps[k]:.2f} m"],
        )
        return float(gaps[k])

    def _overlay(
        self,
        i: int,
        name: str,
        cam: Camera,
        joint: JointEstimate | None,
        targets: TargetEstimate | None,
        target_base: Array | None,
        box_base: Array | None,
    ) -> None:
        """What the estimator found, projected into camera ``i`` (Rerun's pixel grid).

        ``cam`` is the camera the estimator assumes; ``name`` the entity's camera.
        """
        rr, arm = self.rr, self.arm
        root = f"base/{name}/overlay"
        half_px = 0.5  # armvision's pixel centres -> Rerun's pixel corners
        if joint is not None:
            shift = np.asarray(joint.offset_px[i], dtype=float) + half_px
            q = np.asarray(joint.q, dtype=float)
            skeleton = project(cam, kinematics.joint_positions(arm, q) + BASE_IN_WORLD) + shift
            self._row(f"{root}/skeleton", rr.LineStrips2D, 1, strips=[skeleton])
            uv, rho = project_sphere(
                cam, kinematics.sphere_centres(arm, q) + BASE_IN_WORLD, self._sphere_radii
            )
            self._row(
                f"{root}/spheres",
                rr.Ellipses2D,
                4,
                centers=uv + shift,
                half_sizes=np.repeat(np.asarray(rho, dtype=float)[:, None], 2, axis=1),
            )
        if targets is None:
            return
        if _finite(target_base):
            uv, rho = project_sphere(
                cam, np.asarray(target_base) + BASE_IN_WORLD, TARGETS.sphere_radius
            )
            centres = (np.asarray(uv, dtype=float) + half_px).reshape(1, 2)
            half = np.full((1, 2), float(rho))
        else:
            centres = half = np.empty((0, 2))
        self._row(f"{root}/target", rr.Ellipses2D, len(centres), centers=centres, half_sizes=half)
        if _finite(box_base):
            corners = project(cam, np.asarray(box_base) + BASE_IN_WORLD + self._box_corners)
            lo, hi = corners.min(axis=0), corners.max(axis=0)
            centres = ((lo + hi) / 2 + half_px).reshape(1, 2)
            half = ((hi - lo) / 2).reshape(1, 2)
        else:
            centres = half = np.empty((0, 2))
        self._row(f"{root}/box", rr.Boxes2D, len(centres), centers=centres, half_sizes=half)
