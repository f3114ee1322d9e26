"""Speed of the foundation: rendering both cameras, FK and the Jacobian.

    python benchmarks/bench_foundation.py [--frames 300] [--json out.json]

Targets (issue 2): both cameras at 60 or more frame pairs per second; one FK plus
Jacobian call in 50 us or less; a vectorised batch of 10,000 q in 20 ms or less.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import machine, print_table, save_json, time_calls  # noqa: E402

from armvision import kinematics  # noqa: E402
from armvision.robot import make_arm  # noqa: E402
from armvision.sim import World  # noqa: E402
from armvision.sim.trajectories import task41  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--json")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    arm = make_arm()
    results = {}

    with World() as world:
        frame = iter(range(10**9))

        def render_pair() -> None:
            world.set_joint_command(task41(next(frame) / 30))
            world.step()
            world.render()

        t = time_calls(render_pair, repeat=args.frames)
        results["render_pairs_per_s"] = float(1 / np.median(t))
        results["render_pair_ms_median"] = float(np.median(t) * 1e3)
        results["render_pair_ms_p95"] = float(np.percentile(t, 95) * 1e3)

    q1 = rng.uniform(-1.5, 1.5, 4)
    t = time_calls(lambda: (kinematics.fk(arm, q1), kinematics.jacobian(arm, q1)), repeat=20000)
    results["fk_plus_jacobian_us"] = float(np.median(t) * 1e6)
    qb = rng.uniform(-1.5, 1.5, (10000, 4))
    t = time_calls(lambda: kinematics.fk(arm, qb), repeat=50)
    results["fk_batch_10000_ms"] = float(np.median(t) * 1e3)
    t = time_calls(lambda: (kinematics.fk(arm, qb), kinematics.jacobian(arm, qb)), repeat=50)
    results["fk_plus_jacobian_batch_10000_ms"] = float(np.median(t) * 1e3)

    rows = [
        [
            "render both cameras (step + 2 x 800x800)",
            f"{results['render_pairs_per_s']:.1f} pairs/s",
            f"median {results['render_pair_ms_median']:.2f} ms, p95 "
            f"{results['render_pair_ms_p95']:.2f} ms",
            ">= 60 pairs/s",
        ],
        ["fk + jacobian, one q", f"{results['fk_plus_jacobian_us']:.1f} us", "median", "<= 50 us"],
        ["fk, batch of 10,000 q", f"{results['fk_batch_10000_ms']:.2f} ms", "median", "<= 20 ms"],
        [
            "fk + jacobian, batch of 10,000 q",
            f"{results['fk_plus_jacobian_batch_10000_ms']:.2f} ms",
            "median",
            "<= 20 ms",
        ],
    ]
    print_table(
        f"Foundation speed ({machine()}, MUJOCO_GL={os.environ['MUJOCO_GL']})",
        ["what", "figure", "detail", "target"],
        rows,
    )
    save_json(args.json, results)


if __name__ == "__main__":
    main()
