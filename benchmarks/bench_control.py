"""Closed-loop speed: render, vision and control per iteration, and the control law alone.

    python benchmarks/bench_control.py [--seconds 20] [--repeat 2000] [--json F]

Figure asked by issue 5: the whole loop (render both cameras, estimate the arm and the
targets from the images, compute the command, step the world) at 30 or more iterations
per second, so a 60 s task takes no more than 60 s. The loop is task 3.2's (armvision's
estimators and follower, with and without the null-space box term); the law alone is
timed on recorded estimates.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import machine, print_table, save_json, time_calls  # noqa: E402

from armvision import kinematics  # noqa: E402
from armvision.tasks.base import TaskContext  # noqa: E402
from armvision.tasks.closed_loop import run_loop  # noqa: E402
from armvision.tasks.loop_record import LoopRecord  # noqa: E402
from armvision.tasks.loop_state import ours_controller  # noqa: E402


def stage_rows(name: str, rec: LoopRecord, wall: float) -> list[list[object]]:
    ms = 1e3 * rec.stage_s
    rows = []
    for j, stage in enumerate(rec.STAGES):
        rows.append(
            [name, stage, f"{np.median(ms[:, j]):.2f}", f"{np.percentile(ms[:, j], 95):.2f}"]
        )
    total = ms.sum(axis=1)
    rows.append([name, "loop (sum)", f"{np.median(total):.2f}", f"{np.percentile(total, 95):.2f}"])
    rows.append([name, "iterations/s (wall)", f"{len(rec.t) / wall:.1f}", ""])
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per loop")
    parser.add_argument("--repeat", type=int, default=2000, help="calls of the law alone")
    parser.add_argument("--json")
    args = parser.parse_args()
    ctx = TaskContext(duration=args.seconds)
    results: dict[str, object] = {"seconds": args.seconds, "machine": machine()}
    rows: list[list[object]] = []
    records = {}
    for name, avoid in (("follow (3.2)", False), ("follow + null space (4.2)", True)):
        start = time.perf_counter()
        rec = run_loop("ours", ctx, avoid=avoid)
        wall = time.perf_counter() - start
        records[name] = rec
        rows += stage_rows(name, rec, wall)
        results[name] = {
            "iterations_per_s_wall": len(rec.t) / wall,
            "median_ms": {
                stage: float(1e3 * np.median(rec.stage_s[:, j]))
                for j, stage in enumerate(rec.STAGES)
            },
            "median_loop_ms": float(1e3 * np.median(rec.stage_s.sum(axis=1))),
        }
    print_table(
        f"Closed loop, ms per iteration ({machine()})",
        ["loop", "stage", "median", "p95"],
        rows,
    )

    rec = records["follow + null space (4.2)"]
    law_rows = []
    for name, avoid in (("follower", False), ("follower + null space", True)):
        follower = ours_controller(avoid, 1 / 30)
        state = {"i": 0}

        def one(follower=follower, state=state) -> None:
            i = state["i"] % len(rec.t)
            q = rec.q_est[i]
            target = rec.target_est[i] if np.isfinite(rec.target_est[i]).all() else None
            follower.step(q, kinematics.fk(follower.arm, q), target, rec.box_est[i])
            state["i"] += 1

        t = time_calls(one, repeat=args.repeat)
        law_rows.append([name, f"{1e3 * np.median(t):.3f}", f"{1e3 * np.percentile(t, 95):.3f}"])
        results[f"law_ms_{'null' if avoid else 'plain'}"] = float(1e3 * np.median(t))
    print_table("Control law alone, ms per call", ["law", "median", "p95"], law_rows)
    save_json(args.json, results)


if __name__ == "__main__":
    main()
