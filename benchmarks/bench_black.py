"""Black-arm joint estimator (task 4.3): accuracy on random single frames, speed, q1 free.

    python benchmarks/bench_black.py [--configs 300] [--seed 0] [--frames 300] [--json F]
                                     [--speed-only]

Figures asked by issue 6:
- single frames at 300 seeded random q with q1 = 0 (targets hidden, the light at a
  random level of its sweep, no previous estimate): end-effector error (FK of the
  estimated q against the true EE), median 0.05 m or less; the seed baseline beside;
- speed: median time per frame pair 10 ms or less (tracking the task 2.1 trajectory with
  the previous estimate, light sweep and targets on, on frames rendered beforehand).
Also measured: the same frames shifted by a few pixels (a calibration error), and the
estimator with q1 free - random single frames with any q1, and tracking task 4.1.
"""

from __future__ import annotations

import argparse
import os
import time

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
from armvision.sim.trajectories import task21, task41  # noqa: E402
from armvision.tasks.metrics import joint_errors, joint_stats  # noqa: E402
from armvision.vision.baseline.black import SeedBlackEstimator  # noqa: E402
from armvision.vision.baseline.merge import NoAnswer  # noqa: E402
from armvision.vision.black import BlackJointEstimator  # noqa: E402

#: The calibration error of the shifted run, px (u, v) per camera.
SHIFT = ((2, 3), (-1, 3))


def render_track(trajectory, frames: int) -> tuple[list, np.ndarray]:
    images, truth = [], []
    with World("black") as world:
        for i in range(frames):
            world.set_joint_command(trajectory((i + 1) / 30))
            world.step()
            images.append(world.render())
            truth.append(world.q)
    return images, np.array(truth)


def track(estimator, images) -> np.ndarray:
    prev, out = None, []
    for pair in images:
        prev = estimator.estimate(*pair, prev=prev)
        out.append(prev.q)
    return np.array(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--json")
    parser.add_argument("--speed-only", action="store_true", help="only the speed table")
    args = parser.parse_args()
    if args.speed_only:
        speed(args)
        return
    rng = np.random.default_rng(args.seed)
    arm = make_arm("black")
    ours, free, seed = (
        BlackJointEstimator(fixed_q1=0.0),
        BlackJointEstimator(fixed_q1=None),
        SeedBlackEstimator(with_target_detection=False),
    )

    errors: dict[str, list[float]] = {"ours": [], "shifted": [], "seed": [], "q1_free": []}
    q1_error = []
    with World("black", targets=False) as world:
        for q in rng.uniform(arm.lower, arm.upper, size=(args.configs, 4)):
            world.set_time(rng.uniform(0.0, 40.0))  # the light anywhere in its sweep
            q_fixed = q.copy()
            q_fixed[0] = 0.0
            world.set_q(q_fixed)
            images = world.render()
            ee = kinematics.fk(arm, q_fixed)
            errors["ours"].append(float(np.linalg.norm(ours.estimate(*images).ee_base - ee)))
            shifted = [shift_image(im, *s) for im, s in zip(images, SHIFT, strict=True)]
            errors["shifted"].append(float(np.linalg.norm(ours.estimate(*shifted).ee_base - ee)))
            errors["seed"].append(float(np.linalg.norm(_seed_ee(seed, images) - ee)))
            world.set_q(q)  # any q1, for the estimator with q1 free
            estimate = free.estimate(*world.render())
            errors["q1_free"].append(
                float(np.linalg.norm(estimate.ee_base - kinematics.fk(arm, q)))
            )
            q1_error.append(float(joint_errors(estimate.q[None], q[None])[0, 0]))
    q1_twin_error = np.abs(np.array(q1_error))

    frames, truth = render_track(task21, args.frames)
    t_ours = time_calls(_tracking(ours, frames), repeat=len(frames), warmup=0)
    t_seed = time_calls(
        _tracking(SeedBlackEstimator(with_target_detection=False), frames),
        repeat=len(frames),
        warmup=0,
    )
    single = frames[len(frames) // 2]
    t_single = time_calls(lambda: ours.estimate(*single), repeat=30)
    tracked = track(BlackJointEstimator(fixed_q1=0.0), frames)
    frames41, truth41 = render_track(task41, 3 * args.frames)
    tracked41 = track(BlackJointEstimator(fixed_q1=None), frames41)

    results = {
        "configs": args.configs,
        "ee_error_m": {k: error_summary(v) for k, v in errors.items()},
        "q1_free_q1_error_rad": {
            "median": float(np.median(q1_twin_error)),
            "p95": float(np.percentile(q1_twin_error, 95)),
        },
        "tracking_task21_rad": joint_stats(tracked, truth, (2, 3, 4)),
        "tracking_task41_q1_free_rad": joint_stats(tracked41, truth41, (1, 2, 3, 4)),
        "ms_per_frame_pair": {
            "ours_tracking_median": float(np.median(t_ours) * 1e3),
            "ours_tracking_p95": float(np.percentile(t_ours, 95) * 1e3),
            "ours_single_frame_median": float(np.median(t_single) * 1e3),
            "seed_median": float(np.median(t_seed) * 1e3),
        },
    }
    e = results["ee_error_m"]

    def row(label: str, key: str, target: str, digits: int = 4) -> list[str]:
        return [
            label,
            f"{e[key]['median']:.{digits}f}",
            f"{e[key]['p95']:.{digits}f}",
            f"{e[key]['max']:.{digits - 1}f}",
            target,
        ]

    print_table(
        f"Black-arm estimator accuracy, m ({machine()})",
        ["what", "median", "p95", "max", "target"],
        [
            row(
                f"EE error, {args.configs} random q, q1 = 0 (single frames)",
                "ours",
                "median <= 0.05",
            ),
            row(f"same frames shifted {SHIFT} px", "shifted", "(calibration error)"),
            row("seed baseline, same frames", "seed", "", digits=3),
            row("q1 free, same q2..q4 with random q1", "q1_free", ""),
        ],
    )
    print_table(
        "Tracking (previous estimate), max / RMSE per joint, rad",
        ["run", "q1", "q2", "q3", "q4"],
        [
            ["task 2.1 trajectory, q1 = 0", "-"]
            + [_cell(results["tracking_task21_rad"][f"q{j}"]) for j in (2, 3, 4)],
            ["task 4.1 trajectory, q1 free"]
            + [_cell(results["tracking_task41_q1_free_rad"][f"q{j}"]) for j in (1, 2, 3, 4)],
        ],
    )
    ms = results["ms_per_frame_pair"]
    print_table(
        "Black-arm estimator speed, ms per frame pair",
        ["estimator", "median", "p95", "target"],
        [
            [
                "armvision, tracking task 2.1 (q1 = 0)",
                f"{ms['ours_tracking_median']:.2f}",
                f"{ms['ours_tracking_p95']:.2f}",
                "<= 10",
            ],
            ["armvision, single frame (search)", f"{ms['ours_single_frame_median']:.2f}", "", ""],
            ["seed baseline", f"{ms['seed_median']:.2f}", "", ""],
        ],
    )
    save_json(args.json, results)


def speed(args: argparse.Namespace) -> None:
    """The speed table alone, wall and CPU time (on a shared machine CPU time is steadier)."""
    frames, _ = render_track(task21, args.frames)
    rows, results = [], {}
    for name, estimator in (
        ("armvision, tracking task 2.1 (q1 = 0)", BlackJointEstimator(fixed_q1=0.0)),
        ("seed baseline", SeedBlackEstimator(with_target_detection=False)),
    ):
        one = _tracking(estimator, frames)
        wall, cpu = np.empty(len(frames)), np.empty(len(frames))
        for i in range(len(frames)):
            start, start_cpu = time.perf_counter(), time.process_time()
            one()
            wall[i], cpu[i] = time.perf_counter() - start, time.process_time() - start_cpu
        results[name] = {
            "wall_median_ms": float(np.median(wall) * 1e3),
            "wall_p95_ms": float(np.percentile(wall, 95) * 1e3),
            "cpu_median_ms": float(np.median(cpu) * 1e3),
        }
        r = results[name]
        rows.append(
            [
                name,
                f"{r['wall_median_ms']:.2f}",
                f"{r['wall_p95_ms']:.2f}",
                f"{r['cpu_median_ms']:.2f}",
            ]
        )
    print_table(
        f"Black-arm estimator speed, ms per frame pair "
        f"({machine()}, load {os.getloadavg()[0]:.1f})",
        ["estimator", "wall median", "wall p95", "CPU median"],
        rows,
    )
    save_json(args.json, results)


def _cell(stats: dict[str, float]) -> str:
    return f"{stats['max']:.4f} / {stats['rmse']:.4f}"


def _tracking(estimator, frames):
    state = {"prev": None, "i": 0}

    def one():
        images = frames[state["i"] % len(frames)]
        state["prev"] = estimator.estimate(*images, prev=state["prev"])
        state["i"] += 1

    return one


def _seed_ee(seed, images) -> np.ndarray:
    """The seed's end effector by vision, NaN where their code has no answer."""
    try:
        return seed.estimate(*images).ee_base
    except NoAnswer:
        return np.full(3, np.nan)


if __name__ == "__main__":
    main()
