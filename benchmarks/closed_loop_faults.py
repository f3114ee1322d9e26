"""Task 3.2's closed loop (ours) with camera 2 repeating, blanking or lagging frames.

Runs :func:`armvision.tasks.closed_loop.run_loop` as task 3.2 does (armvision's vision
and follower, light sweeping, targets on their paths) with camera 2 under the robustness
task's time faults (:class:`armvision.tasks.robustness.Camera2Fault`: ``k`` faulty frames
in every 10, or ``k`` frames behind), and prints task 3.2's figures
(:func:`armvision.tasks.follow_score.score`) for each against the loop without a fault:
the end effector to sphere distance (RMS, max) over the scored window, the estimated
EE and target errors (RMS), and the ratio of the distance RMS to the fault-free loop's.

Usage::

    PYTHONPATH=src MUJOCO_GL=egl python benchmarks/closed_loop_faults.py --duration 30
"""

from __future__ import annotations

import argparse

from armvision.tasks.base import TaskContext
from armvision.tasks.closed_loop import run_loop
from armvision.tasks.follow_score import score
from armvision.tasks.robustness import Camera2Fault


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument(
        "--faults", default="none,repeat:1,repeat:3,repeat:5,blank:1,blank:3,blank:5"
    )
    args = parser.parse_args()
    ctx = TaskContext(duration=args.duration)
    print(
        f"{'fault':>10} {'dist rms m':>10} {'dist max m':>10} {'EE est rms m':>12} "
        f"{'target est rms m':>16} {'lost':>5} {'rms / none':>10} {'max / none':>10}"
    )
    base = None
    for name in args.faults.split(","):
        fault = None
        if name != "none":
            family, k = name.split(":")
            fault = Camera2Fault(family, int(k))
        rec = run_loop("ours", ctx, camera_fault=fault)
        m = score({"ours": rec}, ctx)
        d = m["ours"]
        if base is None:
            base = d
        ee, tgt = m["estimated_ee_error"]["ours"], m["estimated_target_error"]["ours"]
        print(
            f"{name:>10} {d['rms']:>10.4f} {d['max']:>10.4f} {ee['rms']:>12.4f} "
            f"{tgt['rms'] if tgt else float('nan'):>16.4f} {m['target_lost_frames']['ours']:>5} "
            f"{d['rms'] / base['rms']:>10.2f} {d['max'] / base['max']:>10.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
