"""The robustness benchmark's camera-pose family: camera 2 moved, then calibrated.

At each severity camera 2 is moved (:data:`MOVES`: its focal length off, its centre
shifted, turned about its optical axis, all three) and the colour world renders with it.
The colour joint estimator then estimates random single-frame poses twice:

- ``nominal_assumed``: assuming the nominal cameras of SPEC section 2, as every estimate
  did before calibration existed; what counts is that the estimates are flagged (no
  silent failure: an EE error above ``max(0.05 m, 3 ee_sigma_m)`` unflagged);
- ``calibrated``: assuming the cameras :func:`armvision.vision.calibration.calibrate`
  finds from :data:`CALIBRATION_FRAMES` frames of task 2.1's path (q1 = 0 known) rendered
  with the moved camera, starting from the nominal cameras; what counts is the error.

Only armvision's colour joint estimator is scored: the seed team's takes no camera model
(a fixed metres-per-pixel merge), and the calibration is of the colour arm.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from armvision.camera import CAMERAS, Camera
from armvision.sim import World
from armvision.sim.trajectories import task21
from armvision.vision.calibration import CalibrationError, calibrate, moved_camera, rotation_angle
from armvision.vision.estimates import JointsFromImages, NoRobotError
from armvision.vision.methods import joint_estimator

Array = np.ndarray

#: The family's name in the benchmark.
FAMILY = "camera_pose"
#: The two ways each severity is estimated.
MODES = ("nominal_assumed", "calibrated")
#: Frames of task 2.1's path (times spread over its 60 s) the calibration is given.
CALIBRATION_FRAMES = 12
#: Random poses per severity (single frames, no previous estimate).
DEFAULT_POSES = 6


@dataclass(frozen=True)
class Move:
    """How camera 2 is moved at one severity.

    Attributes
    ----------
    label : str
    shift_m : tuple of float
        Its optical centre moved by this, world frame, m.
    roll_deg : float
        Turned by this about its own optical axis, deg.
    focal : float
        Its focal length scaled by ``1 + focal``.
    """

    label: str
    shift_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    roll_deg: float = 0.0
    focal: float = 0.0

    def apply(self, cam: Camera) -> Camera:
        """``cam`` moved as this says."""
        w = np.radians(self.roll_deg) * cam.R[2]  # the optical axis, world frame
        return moved_camera(cam, np.array(self.shift_m), w, self.focal)


#: Severity 1 to 5, in the order of the error they cause with the nominal cameras.
MOVES = (
    Move("focal length +3 %", focal=0.03),
    Move("centre shifted 0.3 m along world x (sideways)", shift_m=(0.3, 0.0, 0.0)),
    Move("turned 1 deg about its optical axis", roll_deg=1.0),
    Move("turned 3 deg about its optical axis", roll_deg=3.0),
    Move(
        "turned 3 deg, focal +3 %, shifted 0.3 m",
        shift_m=(0.3, 0.0, 0.0),
        roll_deg=3.0,
        focal=0.03,
    ),
)


def moved_cameras(severity: int) -> tuple[Camera, Camera]:
    """The world's cameras at ``severity`` (1 to 5): camera 1 nominal, camera 2 moved."""
    return CAMERAS[0], MOVES[severity - 1].apply(CAMERAS[1])


def calibration_frames(cameras: tuple[Camera, ...], n: int) -> list[tuple[Array, Array]]:
    """``n`` frames of task 2.1's path (t spread over 60 s), rendered with ``cameras``."""
    with World("colour", targets=True, cameras=cameras) as world:
        out = []
        for t in 60.0 * np.arange(n) / n:
            world.set_time(float(t))
            world.set_q(task21(float(t)))
            one, two = world.render()
            out.append((one, two))
    return out


def camera_errors(true: Camera, got: Camera) -> dict[str, float]:
    """Position (m), rotation (deg) and relative focal error of ``got``."""
    return {
        "position_m": float(np.linalg.norm(true.C - got.C)),
        "rotation_deg": float(np.degrees(rotation_angle(true.R, got.R))),
        "focal": float(abs(got.f / true.f - 1)),
    }


def family_cells(
    score: Callable[[Any, Any], Any],
    cell: Callable[[list[Any]], dict[str, Any]],
    ordered: Callable[[int, str, dict[str, Any]], dict[str, Any]],
    poses: Callable[[int], tuple[Array, Array]],
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Every severity's two cells and what the calibration found.

    ``score(estimate, truth)``, ``cell(outcomes)``, ``ordered(severity, mode, figures)``
    and ``poses(severity) -> (q (n, 4), t (n,))`` are the benchmark's (the scoring lives
    in :mod:`armvision.tasks.robustness`). Returns ``(cells, calibrations)``, the latter
    ``{severity: {"move", "calibrated", "error_before", "error_after", ...}}``.
    """
    cells: list[dict[str, Any]] = []
    found: dict[str, Any] = {}
    nominal = joint_estimator("ours")
    for severity in range(1, len(MOVES) + 1):
        cams = moved_cameras(severity)
        q, t = poses(severity)
        frames = []
        with World("colour", targets=True, cameras=cams) as world:
            for i in range(len(q)):
                world.set_time(float(t[i]))
                world.set_q(q[i])
                frames.append((world.render(), world.truth()))
        record: dict[str, Any] = {
            "move": MOVES[severity - 1].label,
            "error_before": camera_errors(cams[1], CAMERAS[1]),
        }
        try:
            result = calibrate(calibration_frames(cams, CALIBRATION_FRAMES), fixed_q1=0.0)
        except CalibrationError as exc:
            result = None
            record["refused"] = str(exc)
        estimators = {"nominal_assumed": nominal}
        if result is not None:
            estimators["calibrated"] = joint_estimator("ours", cameras=result.cameras)
            record.update(
                error_after=camera_errors(cams[1], result.cameras[1]),
                camera1_after=camera_errors(cams[0], result.cameras[0]),
                residual_px_before=result.residual_px_before,
                residual_px_after=result.residual_px_after,
            )
        for mode in MODES:
            estimator = estimators.get(mode)
            outcomes = [
                score(None if estimator is None else _estimate(estimator, images), truth)
                for images, truth in frames
            ]
            cells.append(ordered(severity, mode, cell(outcomes)))
        found[str(severity)] = record
    return cells, found


def _estimate(estimator: JointsFromImages, images: tuple[Array, ...]) -> Any:
    try:
        return estimator.estimate(images[0], images[1])
    except NoRobotError:
        return None


def table(cells: list[dict[str, Any]], found: dict[str, Any]) -> str:
    """Markdown: per severity, the move, both modes' EE median / p95, flagged, silent."""
    lines = [
        "| severity | camera 2 | nominal assumed: EE median / p95 (m), flagged, silent | "
        "calibrated: camera 2 error after | calibrated: EE median / p95 (m), flagged, silent |",
        "|---|---|---|---|---|",
    ]

    def entry(c: dict[str, Any]) -> str:
        if c["ee_median_m"] is None:
            return "n/a"
        return (
            f"{c['ee_median_m']:.3f} / {c['ee_p95_m']:.3f}, "
            f"{100 * c['fraction_flagged']:.0f} %, {c['silent_failures']} of {c['frames']}"
        )

    for severity in range(1, len(MOVES) + 1):
        by_mode = {
            c["mode"]: c for c in cells if c["family"] == FAMILY and c["severity"] == severity
        }
        rec = found[str(severity)]
        after = rec.get("error_after")
        cal = (
            f"{1000 * after['position_m']:.0f} mm, {after['rotation_deg']:.3f} deg, "
            f"{100 * after['focal']:.2f} %"
            if after
            else f"refused: {rec.get('refused', '')}"
        )
        lines.append(
            f"| {severity} | {rec['move']} | {entry(by_mode['nominal_assumed'])} | {cal} | "
            f"{entry(by_mode['calibrated'])} |"
        )
    lines += [
        "",
        f"Camera 2 moved, camera 1 nominal; single-frame random poses. Nominal assumed: the "
        f"colour joint estimator assumes SPEC's cameras. Calibrated: it assumes the cameras "
        f"`calibrate` finds from {CALIBRATION_FRAMES} frames of task 2.1's path rendered with "
        f"the moved camera (q1 = 0 known, the nominal cameras as the start). Silent: EE "
        f"error above max(0.05 m, 3 ee_sigma_m) while not flagged.",
    ]
    return "\n".join(lines) + "\n"
