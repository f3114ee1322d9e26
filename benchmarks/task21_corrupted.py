"""Task 2.1 under every pixel family at severities 1-3: the largest joint error.

    python benchmarks/task21_corrupted.py [--duration 1.0] [--families a,b]
        [--severities 1,2,3] [--seed 0] [--json F]

Issue 14's bar: task 2.1 (the colour arm's joints, tracked from frame to frame) under
any image family at severity 3 or less, largest joint error 0.05 rad or less. Each
condition is run as ``armvision run --tasks 2.1 --corrupt FAMILY-SEVERITY --duration D``
runs it (:func:`armvision.tasks.runner.run_alone`: the same context, corruption streams
and estimator), except that the seed team's method is not run alongside (its figures are
not wanted here, and under noise it costs as much as ours): our estimates, and so every
figure printed, are those of the full run. The table gives, per condition and joint
(q2, q3, q4, the ones task 2.1 scores), the largest and the median absolute error over
the run's frames, and the frames flagged.

The default duration (1 s, 30 frames) keeps the whole script, 14 families x 3
severities and the clean run, well under 10 minutes (217 s wall on 2 busy cores,
2026-12-16). Task 2.1's trajectory is at its
fastest then: in the first second q2, q3 and q4 move by 0.33, 0.27 and 0.25 rad; a
longer ``--duration`` covers more poses.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from dataclasses import replace

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import print_table, save_json  # noqa: E402

from armvision.corruptions import Condition  # noqa: E402
from armvision.tasks.base import TaskContext  # noqa: E402
from armvision.tasks.joint_state import TASK21, run_joint_task  # noqa: E402
from armvision.tasks.robustness.plan import IMAGE_FAMILIES  # noqa: E402
from armvision.tasks.runner import check_duration  # noqa: E402
from armvision.vision.baseline.merge import NoAnswer  # noqa: E402

#: Task 2.1's bar, rad.
BAR_RAD = 0.05


class _NotRun:
    """Stands in for the seed team's method: answers nothing (its frames are left out)."""

    def estimate(self, image1: object, image2: object, prev: object = None) -> object:
        raise NoAnswer("not run by this benchmark")


def run(condition: str | None, duration: float, seed: int) -> dict:
    """Task 2.1 under ``condition`` (None: clean) as ``armvision run`` runs it, ours only."""
    task = replace(TASK21, seed=_NotRun)
    options = {} if condition is None else {"corrupt": condition}
    ctx = TaskContext(
        duration=duration, seed=seed, rng=np.random.default_rng(seed), options=options
    )
    with warnings.catch_warnings():
        # The seed's plot series is all NaN (not run): its mean is empty, as expected.
        warnings.filterwarnings("ignore", "Mean of empty slice", RuntimeWarning)
        result = run_joint_task(task, ctx)
    s = result.series
    errors = {
        f"q{j}": np.abs(
            np.angle(np.exp(1j * (np.asarray(s[f"q{j}_ours"]) - np.asarray(s[f"q{j}_true"]))))
        )
        for j in task.joints
    }
    return {
        "condition": condition or "clean",
        "frames": result.metrics["frames"],
        "max_rad": {j: float(e.max()) for j, e in errors.items()},
        "median_rad": {j: float(np.median(e)) for j, e in errors.items()},
        "stats_max_rad": {j: result.metrics["ours"][j]["max"] for j in errors},
        "flagged_frames": result.metrics["flagged_frames"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0, help="simulated s per run")
    parser.add_argument("--families", default=",".join(IMAGE_FAMILIES))
    parser.add_argument("--severities", default="1,2,3")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json")
    args = parser.parse_args()
    check_duration(args.duration)
    families = [f for f in args.families.split(",") if f]
    severities = [int(s) for s in args.severities.split(",")]
    conditions: list[str | None] = [None]
    conditions += [Condition(f, s).name for f in families for s in severities]
    start = time.perf_counter()
    results, rows = [], []
    for condition in conditions:
        r = run(condition, args.duration, args.seed)
        results.append(r)
        worst = max(r["max_rad"].values())
        rows.append(
            [r["condition"], r["frames"]]
            + [f"{r['max_rad'][j]:.3f} / {r['median_rad'][j]:.3f}" for j in ("q2", "q3", "q4")]
            + [r["flagged_frames"], "met" if worst <= BAR_RAD else "missed"]
        )
        print(f"  {r['condition']}: largest {worst:.3f} rad", flush=True)
    wall = time.perf_counter() - start
    print_table(
        f"task 2.1, ours, tracking, {args.duration:g} s ({results[0]['frames']} frames) per "
        f"condition, seed {args.seed}: joint error max / median (rad); bar max <= {BAR_RAD}",
        ["condition", "frames", "q2", "q3", "q4", "flagged", "bar"],
        rows,
    )
    judged = [r for r in results if r["condition"] != "clean"]
    missed = [r["condition"] for r in judged if max(r["max_rad"].values()) > BAR_RAD]
    print(
        f"\nbar (max joint error <= {BAR_RAD} rad, every condition): "
        + (f"missed ({len(missed)} of {len(judged)}: {', '.join(missed)})" if missed else "met")
    )
    print(f"{wall:.0f} s wall for {len(conditions)} runs of {args.duration:g} s")
    save_json(args.json, {"duration_s": args.duration, "seed": args.seed, "runs": results})


if __name__ == "__main__":
    main()
