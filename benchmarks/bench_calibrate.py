"""Camera calibration from the arm's own images: accuracy, effect on estimates, time.

    python benchmarks/bench_calibrate.py [--trials 3] [--frames 40] [--poses 200] [--seed 0]
                                         [--json F]

Figures asked by issue 15:
- from 40 frames of the 2.1 trajectory (q1 = 0 known, t = 0, 1.5, ..., 58.5 s, targets
  and light sweep on) rendered with each camera moved by 0.3 m, turned by 3 deg (random
  directions and axes, seeded) and its focal length off by 3 % (random sign),
  calibrating from the nominal start: position error 2 cm or less, rotation 0.05 deg
  or less, focal length 0.2 % or less;
- after it, the EE error median over random poses (targets hidden, no previous
  estimate, the colour estimator given the calibrated cameras) 6 mm or less, beside the
  same with the nominal cameras assumed;
- on frames of the nominal cameras, calibration changes nothing measurable: 1 mm and
  0.01 deg or less (a camera whose fitted move is not significant stays at the start;
  the last column gives each camera's chi-square against its bound);
- ``calibrate`` on 40 frames (the library call, images in memory) in 30 s or less:
  wall-clock time and the process's CPU time (the wall time depends on the machine's
  load; the CPU time much less).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import machine, print_table, save_json  # noqa: E402

from armvision import kinematics  # noqa: E402
from armvision.camera import CAMERAS, Camera  # noqa: E402
from armvision.robot import make_arm  # noqa: E402
from armvision.sim import World  # noqa: E402
from armvision.sim.trajectories import task21  # noqa: E402
from armvision.vision.calibration import calibrate, moved_camera, rotation_angle  # noqa: E402
from armvision.vision.joints import JointEstimator  # noqa: E402


def perturbed(
    cam: Camera, rng: np.random.Generator, move_m: float, turn_deg: float, focal: float
) -> Camera:
    """``cam`` moved by ``move_m`` and turned by ``turn_deg`` (random direction, axis).

    Its focal length is scaled by 1 +- ``focal`` (random sign).
    """
    d = rng.normal(size=3)
    a = rng.normal(size=3)
    w = np.radians(turn_deg) * a / np.linalg.norm(a)
    return moved_camera(cam, move_m * d / np.linalg.norm(d), w, focal * rng.choice([-1, 1]))


def trajectory_frames(cameras: tuple[Camera, ...], n: int) -> list[tuple[np.ndarray, ...]]:
    times = 60.0 * np.arange(n) / n
    with World("colour", cameras=cameras) as world:
        out = []
        for t in times:
            world.set_time(float(t))
            world.set_q(task21(t))
            out.append(world.render())
        return out


def errors(true: tuple[Camera, ...], got: tuple[Camera, ...]) -> tuple[float, float, float]:
    """Worst position (m), rotation (deg), focal (relative) error over the cameras."""
    pos = max(float(np.linalg.norm(a.C - b.C)) for a, b in zip(true, got, strict=True))
    rot = max(np.degrees(rotation_angle(a.R, b.R)) for a, b in zip(true, got, strict=True))
    foc = max(abs(b.f / a.f - 1) for a, b in zip(true, got, strict=True))
    return pos, rot, foc


def ee_median(
    world_cams: tuple[Camera, ...], est_cams: tuple[Camera, ...], qs: np.ndarray
) -> float:
    arm = make_arm()
    estimator = JointEstimator(arm, est_cams)
    errs = []
    with World(targets=False, cameras=world_cams) as world:
        for q in qs:
            world.set_q(q)
            estimate = estimator.estimate(*world.render())
            errs.append(np.linalg.norm(estimate.ee_base - kinematics.fk(arm, q)))
    return float(np.median(errs))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--poses", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    arm = make_arm()
    qs = rng.uniform(arm.lower, arm.upper, size=(args.poses, 4))

    rows, record = [], {"machine": machine(), "trials": []}
    for trial in range(args.trials + 1):
        nominal = trial == 0
        true = CAMERAS if nominal else tuple(perturbed(c, rng, 0.3, 3.0, 0.03) for c in CAMERAS)
        frames = trajectory_frames(true, args.frames)
        start, cpu = time.perf_counter(), time.process_time()
        result = calibrate(frames, CAMERAS, fixed_q1=0.0)
        seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
        pos, rot, foc = errors(true, result.cameras)
        before = errors(true, CAMERAS)
        ee_cal = ee_median(true, result.cameras, qs)
        ee_nom = ee_median(true, CAMERAS, qs) if not nominal else ee_cal
        name = "nominal" if nominal else f"moved {trial}"
        rows.append(
            [
                name,
                f"{100 * before[0]:.0f} cm, {before[1]:.2f} deg, {100 * before[2]:.1f} %",
                f"{1000 * pos:.2f}",
                f"{rot:.4f}",
                f"{100 * foc:.3f}",
                f"{result.residual_px_before:.2f} -> {result.residual_px_after:.3f}",
                f"{1000 * ee_nom:.1f}",
                f"{1000 * ee_cal:.1f}",
                f"{seconds:.1f} ({cpu:.1f} CPU)",
                ", ".join(
                    f"{'kept' if k else 'moved'} {d2:.0f}/{b:.0f}"
                    for k, d2, b in zip(
                        result.kept, result.move_chi2, result.move_chi2_bound, strict=True
                    )
                ),
                f"{result.edge_move_chi2:.1f}",
            ]
        )
        record["trials"].append(
            {
                "name": name,
                "position_error_m": pos,
                "rotation_error_deg": rot,
                "focal_error": foc,
                "residual_px_before": result.residual_px_before,
                "residual_px_after": result.residual_px_after,
                "ee_median_m_nominal_assumed": ee_nom,
                "ee_median_m_calibrated": ee_cal,
                "calibrate_s": seconds,
                "calibrate_cpu_s": cpu,
                "frames": result.frames,
                "points": result.points,
                "rounds": result.rounds,
                "position_sigma_m": [float(sg.position_m.max()) for sg in result.sigma],
                "rotation_sigma_deg": [
                    float(np.degrees(sg.rotation_rad.max())) for sg in result.sigma
                ],
                "focal_sigma": [sg.focal for sg in result.sigma],
                "kept": list(result.kept),
                "move_chi2": list(result.move_chi2),
                "move_chi2_bound": list(result.move_chi2_bound),
                "edge_move_chi2": result.edge_move_chi2,
            }
        )
    print_table(
        f"Calibration from {args.frames} frames of the 2.1 trajectory, nominal start",
        [
            "cameras",
            "start off by",
            "pos err mm",
            "rot err deg",
            "focal err %",
            "residual px",
            f"EE median mm, nominal ({args.poses} poses)",
            "EE median mm, calibrated",
            f"calibrate s, wall (CPU), {args.frames} frames",
            "camera 1, 2: kept or moved, chi-square / bound",
            "edge refinement's move, chi-square",
        ],
        rows,
    )
    if args.json:
        save_json(args.json, record)


if __name__ == "__main__":
    main()
