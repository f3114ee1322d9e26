"""Joint-angle estimator: accuracy on random single frames, calibration error, speed.

    python benchmarks/bench_joints.py [--configs 500] [--seed 0] [--frames 300] [--json F]

Figures asked by issue 3:
- single frames at 500 seeded random q within limits (targets hidden, no previous
  estimate): end-effector error (FK of the estimated q against the true EE), median
  0.02 m or less, p95 0.05 m or less;
- the same frames with both images shifted 3 px down (a calibration error): within 1.5
  times the unshifted errors;
- speed: median time per frame pair 5 ms or less (tracking the task 4.1 trajectory,
  with the previous estimate, on frames rendered beforehand), the seed baseline beside.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import (  # noqa: E402
    error_summary,
    machine,
    print_table,
    save_json,
    shift_image,
    time_calls,
)

from armvision import kinematics  # noqa: E402
from armvision.robot import make_arm  # noqa: E402
from armvision.sim import World  # noqa: E402
from armvision.sim.trajectories import task41  # noqa: E402
from armvision.vision.baseline.joints import SeedJointEstimator  # noqa: E402
from armvision.vision.baseline.merge import NoAnswer  # noqa: E402
from armvision.vision.joints import JointEstimator  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--json")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    arm = make_arm()
    ours, seed = JointEstimator(), SeedJointEstimator(with_target_detection=False)

    errors = {"plain": [], "shifted": [], "seed": []}
    with World(targets=False) as world:
        for q in rng.uniform(arm.lower, arm.upper, size=(args.configs, 4)):
            world.set_q(q)
            images = world.render()
            ee = kinematics.fk(arm, q)
            errors["plain"].append(np.linalg.norm(ours.estimate(*images).ee_base - ee))
            shifted = [shift_image(image, 0, 3) for image in images]  # 3 px down
            errors["shifted"].append(np.linalg.norm(ours.estimate(*shifted).ee_base - ee))
            errors["seed"].append(np.linalg.norm(_seed_ee(seed, images) - ee))
    err = {k: np.array(v) for k, v in errors.items()}

    frames = []
    with World() as world:
        for i in range(args.frames):
            world.set_joint_command(task41((i + 1) / 30))
            world.step()
            frames.append(world.render())

    def tracking(estimator):
        state = {"prev": None, "i": 0}

        def one():
            images = frames[state["i"] % len(frames)]
            try:
                state["prev"] = estimator.estimate(*images, prev=state["prev"])
            except NoAnswer:  # the seed's code has no answer for this frame
                state["prev"] = None
            state["i"] += 1

        return one

    t_ours = time_calls(tracking(ours), repeat=len(frames), warmup=0)
    t_seed = time_calls(
        tracking(SeedJointEstimator(with_target_detection=False)), repeat=len(frames), warmup=0
    )
    single = frames[len(frames) // 2]
    t_single = time_calls(lambda: ours.estimate(*single), repeat=50)

    results = {
        "configs": args.configs,
        "ee_error_m": {k: error_summary(v) for k, v in err.items()},
        "shift_ratio": {
            "median": float(np.median(err["shifted"]) / np.median(err["plain"])),
            "p95": float(np.percentile(err["shifted"], 95) / np.percentile(err["plain"], 95)),
        },
        "ms_per_frame_pair": {
            "ours_tracking_median": float(np.median(t_ours) * 1e3),
            "ours_tracking_p95": float(np.percentile(t_ours, 95) * 1e3),
            "ours_single_frame_median": float(np.median(t_single) * 1e3),
            "seed_median": float(np.median(t_seed) * 1e3),
        },
    }
    e = results["ee_error_m"]
    rows = [
        [
            f"EE error, {args.configs} random q (single frames)",
            f"{e['plain']['median']:.4f}",
            f"{e['plain']['p95']:.4f}",
            f"{e['plain']['max']:.3f}",
            "median <= 0.02, p95 <= 0.05",
        ],
        [
            "same frames shifted 3 px down",
            f"{e['shifted']['median']:.4f}",
            f"{e['shifted']['p95']:.4f}",
            f"{e['shifted']['max']:.3f}",
            f"x{results['shift_ratio']['median']:.2f} / x{results['shift_ratio']['p95']:.2f}"
            " (<= 1.5)",
        ],
        [
            "seed baseline, same frames",
            f"{e['seed']['median']:.3f}",
            f"{e['seed']['p95']:.3f}",
            f"{e['seed']['max']:.2f}",
            "",
        ],
    ]
    print_table(
        f"Joint estimator accuracy, m ({machine()})",
        ["what", "median", "p95", "max", "target"],
        rows,
    )
    ms = results["ms_per_frame_pair"]
    print_table(
        "Joint estimator speed, ms per frame pair",
        ["estimator", "median", "p95", "target"],
        [
            [
                "armvision, tracking task 4.1",
                f"{ms['ours_tracking_median']:.2f}",
                f"{ms['ours_tracking_p95']:.2f}",
                "<= 5",
            ],
            [
                "armvision, single frame (no previous)",
                f"{ms['ours_single_frame_median']:.2f}",
                "",
                "",
            ],
            ["seed baseline", f"{ms['seed_median']:.2f}", "", ""],
        ],
    )
    save_json(args.json, results)


def _seed_ee(seed, images) -> np.ndarray:
    """The seed's end effector by vision, NaN where their code has no answer."""
    try:
        return seed.estimate(*images).ee_base
    except NoAnswer:
        return np.full(3, np.nan)


if __name__ == "__main__":
    main()
