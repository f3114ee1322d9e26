"""A run as a Rerun recording (``.rrd``): the world in 3D, the cameras, the time series.

Everything is logged on one ``sim_time`` timeline (the world's seconds), in the base
frame, and written to the file as the run goes: the images at once, the rest a second
at a time (one ``send_columns`` chunk per entity, far cheaper than a message per entity
and frame). No viewer is needed; open the file with ``rerun FILE.rrd``. Every entity
has one row per frame (an empty row where an estimate is missing, so the viewer shows
nothing rather than a stale one); the images one per ``image_every`` frames. Paths:

====================================  ====================================================
``base``                              the base frame (z up), the white base cylinder
``base/arm/{true,estimated}/links``   J1, J2, J4, EE as one line strip
``base/arm/{true,estimated}/spheres`` the four marker spheres, their radii and colours
                                      (estimated: wireframe)
``base/target/{true,estimated}``      the orange sphere (estimated: wireframe; cleared
``base/box/{true,estimated}``         when lost) and the box
``base/goal``                         where the controller sends the end effector (3.2)
``base/clearance``                    the shortest gap between the arm and the box (4.2)
``base/camera{1,2}``                  ``Transform3D`` + ``Pinhole`` (static, real poses)
``base/camera{1,2}/image``            the camera image, JPEG (every ``image_every``-th)
``base/camera{1,2}/overlay/...``      what the estimator found, projected (skeleton,
                                      sphere circles, target circle, box outline)
``series/joints/{true,estimated}``    q1..q4 (four series each), rad
``series/joints/command``             the controller's joint commands (the follower node)
``series/ee_to_sphere/...``           true and estimated distance, the reach bound, m
``series/clearance/{true,estimated}`` m (4.2)
``series/residual_px/{joints,...}``   the fits' RMS residuals, px
``series/flags/...``                  0/1: joints held, target and box seen per camera,
                                      target tracked
====================================  ====================================================

The Rerun SDK is an optional extra (``pip install 'armvision[rerun]'``), pinned to
:data:`RERUN_VERSION` because the ``.rrd`` format changes between releases; it is
imported only here, when a recording starts (:func:`require_rerun`).
"""

from __future__ import annotations

import os
import weakref
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import cv2
import numpy as np

from armvision import kinematics
from armvision.camera import CAMERAS, Camera, project, project_sphere
from armvision.control.clearance import arm_parts, box_bounds, segment_box_distances
from armvision.control.servo import reach_bound
from armvision.io import InputError
from armvision.robot import BASE_IN_WORLD, Arm, make_arm
from armvision.target_shapes import TARGETS
from armvision.vision.estimates import JointEstimate, TargetEstimate

Array = np.ndarray

#: The rerun-sdk release armvision records with (``armvision[rerun]`` pins it).
RERUN_VERSION = "0.46.1"
#: How to install it.
INSTALL_HINT = f"pip install 'armvision[rerun]' (or: pip install rerun-sdk=={RERUN_VERSION})"
#: The timeline everything is logged on.
TIMELINE = "sim_time"

_TRUE_LINK = (40, 40, 40, 255)
_EST_LINK = (0, 200, 255, 255)
_TARGET = (255, 120, 0, 255)
_BOX = (170, 90, 20, 255)
_OVERLAY_ARM = (255, 255, 255, 255)
_OVERLAY_SPHERE = (0, 255, 255, 255)  # cyan
_OVERLAY_TARGET = (255, 0, 255, 255)  # magenta
_OVERLAY_BOX = (255, 255, 0, 255)  # yellow
_CLEARANCE = (255, 40, 40, 255)
_TRUE_SERIES = [(40, 40, 40), (110, 110, 110), (160, 160, 160), (200, 200, 200)]
_EST_SERIES = [(0, 150, 255), (0, 200, 120), (255, 140, 0), (220, 0, 120)]
_CMD_SERIES = [(0, 90, 160), (0, 120, 70), (160, 90, 0), (130, 0, 70)]


class _Rows:
    """Rows of one entity queued for ``send_columns``: times, instance counts, fields."""

    def __init__(self, archetype: Any) -> None:
        self.archetype = archetype
        self.times: list[float] = []
        self.lengths: list[int] = []
        self.fields: dict[str, list[Any]] = {}

    def add(self, t: float, count: int, fields: dict[str, Any]) -> None:
        self.times.append(t)
        self.lengths.append(count)
        for name, value in fields.items():
            self.fields.setdefault(name, []).append(value)

    def flat(self) -> dict[str, Any]:
        """Each field's instances of every row, one after another."""
        out: dict[str, Any] = {}
        for name, rows in self.fields.items():
            if isinstance(rows[0], np.ndarray):
                out[name] = np.concatenate(rows)
            else:
                out[name] = [item for row in rows for item in row]
        return out

    def clear(self) -> None:
        self.times.clear()
        self.lengths.clear()
        self.fields.clear()


def require_rerun() -> ModuleType:
    """The ``rerun`` module, at the pinned version.

    Raises
    ------
    InputError
        rerun-sdk is not installed, or another release is (with how to install the pin).
    """
    try:
        import rerun
    except ImportError:
        raise InputError(
            f"--rerun needs the Rerun SDK, which is not installed: {INSTALL_HINT}"
        ) from None
    version = getattr(rerun, "__version__", "unknown")
    if version != RERUN_VERSION:
        raise InputError(
            f"--rerun needs rerun-sdk {RERUN_VERSION} (the .rrd format changes between "
            f"releases), found {version}: pip install rerun-sdk=={RERUN_VERSION}"
        )
    return rerun


def check_rrd_path(path: str | Path, option: str = "--rerun") -> Path:
    """Refuse a path that is not a writable ``.rrd`` file name (creates nothing)."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise InputError(f"{option} {path}: give a file name ending in .rrd (a Rerun recording)")
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; give a file name ending in .rrd")
    parent = path.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: {parent} is not a writable folder")
    return path


def check_recording(path: str | Path, image_every: int = 1) -> Path:
    """Check a ``--rerun`` recording's options before anything starts (creates nothing).

    Returns ``path``; raises :class:`~armvision.io.InputError` for a path that is not a
    writable ``.rrd`` file name (:func:`check_rrd_path`), ``image_every`` below 1
    (``--rerun-image-every``) or no Rerun SDK at the pinned version (:func:`require_rerun`).
    """
    final = check_rrd_path(path)
    if image_every < 1:
        raise InputError(f"--rerun-image-every must be >= 1, got {image_every}")
    require_rerun()
    return final


def _rgba(rgba: Sequence[float]) -> tuple[int, int, int, int]:
    return tuple(int(round(255 * c)) for c in rgba)  # type: ignore[return-value]


def _finite(p: Array | None) -> bool:
    return p is not None and bool(np.all(np.isfinite(p)))


def pinhole_matrix(cam: Camera) -> Array:
    """``cam``'s K in Rerun's pixel convention (origin at the top-left pixel's corner).

    armvision's pixel coordinates put the origin at the top-left pixel's centre
    (:mod:`armvision.camera`), Rerun's at its corner: half a pixel apart.
    """
    K = cam.K.copy()
    K[0, 2] += 0.5
    K[1, 2] += 0.5
    return K


class RerunLogger:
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
        self.rr = rr
        #: Where the finished recording goes; :attr:`path` is where it is written.
        self.final = Path(path)
        self.path = (
            self.final.with_name(f".{self.final.name}.{os.getpid()}.tmp") if atomic else self.final
        )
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
        self._closed = False
        self._t = 0.0
        self._buffer: dict[str, _Rows] = {}
        self._sphere_radii = np.array([s.radius for s in self.arm.spheres])
        self._sphere_half_sizes = np.repeat(self._sphere_radii[:, None], 3, axis=1)
        half = np.asarray(TARGETS.box_size) / 2
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        self._box_corners = signs * half
        self.path.unlink(missing_ok=True)
        # A process that ends without close() (a crash) leaves no temporary file.
        self._cleanup = (
            weakref.finalize(self, self.path.unlink, missing_ok=True) if atomic else None
        )
        self.rec = rr.RecordingStream(application)
        self.rec.save(str(self.path))
        self._static()

    # -- static scene ----------------------------------------------------------------------

    def _log(self, entity: str, *archetypes: Any, static: bool = False) -> None:
        self.rec.log(entity, *archetypes, static=static)

    def _static(self) -> None:
        rr, arm = self.rr, self.arm
        self._log("base", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        h = arm.base_height
        self._log(
            "base/ground/base_cylinder",
            rr.Cylinders3D(
                lengths=[h],
                radii=[arm.base_radius],
                centers=[[0.0, 0.0, -h / 2]],
                colors=[(230, 230, 230, 255)],
            ),
            static=True,
        )
        for cam in self.cameras:
            self._log(
                f"base/{cam.name}",
                rr.Transform3D(
                    translation=cam.C - BASE_IN_WORLD,
                    mat3x3=cam.R.T,  # the camera's axes (x right, y down, z forward) in base
                ),
                rr.Pinhole(
                    image_from_camera=pinhole_matrix(cam),
                    resolution=[cam.width, cam.height],
                    camera_xyz=rr.ViewCoordinates.RDF,
                    image_plane_distance=2.0,
                ),
                static=True,
            )
        # What does not change from frame to frame: colours, line widths, fill modes.
        sphere_colours = [_rgba(s.rgba) for s in arm.spheres]
        for who, solid in (("true", True), ("estimated", False)):
            fill = "solid" if solid else "majorwireframe"
            link = _TRUE_LINK if solid else _EST_LINK
            self._log(
                f"base/arm/{who}/links",
                rr.LineStrips3D.from_fields(radii=[0.05 if solid else 0.03], colors=[link]),
                static=True,
            )
            self._log(
                f"base/arm/{who}/spheres",
                rr.Ellipsoids3D.from_fields(colors=sphere_colours, fill_mode=fill),
                static=True,
            )
            self._log(
                f"base/target/{who}",
                rr.Ellipsoids3D.from_fields(colors=[_TARGET], fill_mode=fill),
                static=True,
            )
            self._log(
                f"base/box/{who}",
                rr.Boxes3D.from_fields(colors=[_BOX], fill_mode=fill),
                static=True,
            )
        self._log("base/goal", rr.Points3D.from_fields(radii=[0.08], colors=[_TARGET]), static=True)
        self._log(
            "base/clearance",
            rr.LineStrips3D.from_fields(radii=[0.03], colors=[_CLEARANCE]),
            static=True,
        )
        for cam in self.cameras:
            root = f"base/{cam.name}/overlay"
            self._log(
                f"{root}/skeleton", rr.LineStrips2D.from_fields(colors=[_OVERLAY_ARM]), static=True
            )
            for part, colour in (("spheres", _OVERLAY_SPHERE), ("target", _OVERLAY_TARGET)):
                self._log(f"{root}/{part}", rr.Ellipses2D.from_fields(colors=[colour]), static=True)
            self._log(f"{root}/box", rr.Boxes2D.from_fields(colors=[_OVERLAY_BOX]), static=True)
        series = {
            "series/joints/true": ([f"q{j} true" for j in range(1, 5)], _TRUE_SERIES),
            "series/joints/estimated": ([f"q{j} estimated" for j in range(1, 5)], _EST_SERIES),
            "series/joints/command": ([f"q{j} command" for j in range(1, 5)], _CMD_SERIES),
            "series/residual_px/joints": (["joint fit residual"], _EST_SERIES[:1]),
            "series/residual_px/targets": (["target fit residual"], [(255, 0, 255)]),
        }
        if self.chase:
            series["series/ee_to_sphere/true"] = (["EE to sphere (true)"], [(40, 40, 40)])
            series["series/ee_to_sphere/estimated"] = (
                ["EE to sphere (estimated)"],
                [(0, 150, 255)],
            )
            series["series/ee_to_sphere/reach_bound"] = (["reach bound"], [(200, 0, 0)])
        if self.with_clearance:
            series["series/clearance/true"] = (["clearance (true)"], [(40, 40, 40)])
            series["series/clearance/estimated"] = (["clearance (estimated)"], [(0, 150, 255)])
        for entity, (names, colours) in series.items():
            self._log(entity, rr.SeriesLines(names=names, colors=colours), static=True)
        flags = {
            "series/flags/held": [f"q{j} held" for j in range(1, 5)],
            "series/flags/target_seen": ["target seen cam1", "target seen cam2"],
            "series/flags/box_seen": ["box seen cam1", "box seen cam2"],
            "series/flags/target_tracked": ["target tracked"],
        }
        for entity, names in flags.items():
            self._log(entity, rr.SeriesPoints(names=names, marker_sizes=[1.5]), static=True)

    # -- buffered rows ---------------------------------------------------------------------

    def _row(self, entity: str, archetype: Any, count: int, **fields: Any) -> None:
        """Queue one row of ``entity`` at the current frame's time: ``count`` instances.

        Each field is an array with ``count`` rows, or a list of ``count`` items.
        """
        buffer = self._buffer.get(entity)
        if buffer is None:
            buffer = self._buffer[entity] = _Rows(archetype)
        buffer.add(self._t, count, fields)

    def _scalars(self, entity: str, values: Any) -> None:
        values = np.atleast_1d(np.asarray(values, dtype=float))
        self._row(entity, self.rr.Scalars, len(values), scalars=values)

    def flush(self) -> None:
        """Send the queued rows to the file (one chunk per entity)."""
        rr = self.rr
        for entity, rows in self._buffer.items():
            if not rows.times:
                continue
            self.rec.send_columns(
                entity,
                indexes=[rr.TimeColumn(TIMELINE, duration=np.array(rows.times))],
                columns=rows.archetype.columns(**rows.flat()).partition(rows.lengths),
            )
            rows.clear()
        self.rec.flush()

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

    # -- the end ---------------------------------------------------------------------------

    def close(self) -> None:
        """Flush everything to the file and finish it (its footer); idempotent."""
        if not self._closed:
            self._closed = True
            self.flush()
            self.rec.disconnect()
            if self._cleanup is not None:
                self._cleanup.detach()
                os.replace(self.path, self.final)

    def abort(self) -> None:
        """Stop and delete the partial recording."""
        self._buffer.clear()
        if self._cleanup is not None:
            self._cleanup.detach()  # closed but not put in place
            self._cleanup = None
        try:
            self.close()
        finally:
            self.path.unlink(missing_ok=True)

    def __enter__(self) -> RerunLogger:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def rows_per_entity(path: str | Path, timeline: str = TIMELINE) -> dict[str, int]:
    """Rows per entity path on ``timeline`` in a recording (read back with the SDK).

    Static rows (the cameras' poses, the series' styles) are not on a timeline and not
    counted. Entity paths are given without their leading ``/``.
    """
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(Path(path)).stream().to_chunks():
        if chunk.is_static or timeline not in chunk.timeline_names:
            continue
        entity = str(chunk.entity_path).lstrip("/")
        rows[entity] = rows.get(entity, 0) + int(chunk.num_rows)
    return rows


def read_column(path: str | Path, entity: str, column: str) -> tuple[Array, list[Any]]:
    """One component column of an entity: (``sim_time`` of each row, s; the values).

    ``column`` as Rerun names it, e.g. ``"Ellipsoids3D:centers"``; rows without it are
    left out; rows in time order.
    """
    from rerun.chunk import RrdReader

    times: list[float] = []
    values: list[Any] = []
    for chunk in RrdReader(Path(path)).stream().to_chunks():
        if str(chunk.entity_path).lstrip("/") != entity.lstrip("/"):
            continue
        batch = chunk.to_record_batch()
        if column not in batch.schema.names:
            continue
        data = batch.column(column).to_pylist()
        if TIMELINE in batch.schema.names:
            stamps = batch.column(TIMELINE).cast("int64").to_pylist()
        else:
            stamps = [None] * len(data)
        for stamp, value in zip(stamps, data, strict=True):
            if value is None:
                continue
            times.append(float("nan") if stamp is None else stamp * 1e-9)
            values.append(value)
    order = np.argsort(np.array(times), kind="stable")
    return np.array(times)[order], [values[k] for k in order]
