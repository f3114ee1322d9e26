"""Clean-image estimation speed of two source trees, side by side in one run.

    python benchmarks/bench_speed_ab.py BEFORE_SRC AFTER_SRC [--frames 300] [--rounds 3]
        [--variant colour|black]

Renders task 4.1's trajectory once (clean frames, as ``bench_joints.py`` times), then
times, in fresh processes alternating between the trees (``--rounds`` each, so a busy
machine slows both alike), the colour joint estimator tracking (with its previous
estimate) and the target detector on every frame (``--variant black``: the black arm's
world on task 4.3's path and the black-arm estimator with q1 = 0, tracking, instead).
Prints the median ms per frame pair of each tree (the median over rounds of each
round's median) and their ratio. To get a
"before" tree: ``git archive COMMIT src | tar -x -C DIR``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

WORKER = r"""
import json, sys, time
import numpy as np
from armvision.vision.joints import JointEstimator
from armvision.vision.targets import TargetDetector
data = np.load(sys.argv[1])
frames = list(zip(data["cam1"], data["cam2"]))
out = {}
makers = (("joints", JointEstimator), ("targets", TargetDetector))
if sys.argv[2] == "black":
    from armvision.vision.black import BlackJointEstimator
    makers = (("black_arm", lambda: BlackJointEstimator(fixed_q1=0.0)),)
for name, make in makers:
    est, prev, times = make(), None, []
    for a, b in frames[:20]:  # warm-up
        prev = est.estimate(a, b, prev)
    prev = None
    for a, b in frames:
        t = time.perf_counter()
        prev = est.estimate(a, b, prev)
        times.append(time.perf_counter() - t)
    out[name] = float(np.median(times) * 1e3)
print(json.dumps(out))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--variant", choices=("colour", "black"), default="colour")
    args = parser.parse_args()
    from armvision.sim import World
    from armvision.sim.trajectories import task21, task41

    path = task21 if args.variant == "black" else task41  # task 4.3 is 2.1's path, q1 = 0

    cam1, cam2 = [], []
    with World(args.variant, targets=True) as world:
        for i in range(args.frames):
            world.set_joint_command(path((i + 1) / 30))
            world.step()
            a, b = world.render()
            cam1.append(a)
            cam2.append(b)
    results: dict[str, list[dict[str, float]]] = {"before": [], "after": []}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "frames.npz"
        np.savez(path, cam1=np.array(cam1), cam2=np.array(cam2))
        for _ in range(args.rounds):
            for name in ("before", "after"):
                env = {**os.environ, "PYTHONPATH": str(Path(getattr(args, name)).resolve())}
                run = subprocess.run(
                    [sys.executable, "-c", WORKER, str(path), args.variant],
                    env=env,
                    capture_output=True,
                    text=True,
                    check=True,
                )
                results[name].append(json.loads(run.stdout.strip().splitlines()[-1]))
                print(name, results[name][-1], flush=True)
    summary = {
        name: {k: float(np.median([r[k] for r in rounds])) for k in rounds[0]}
        for name, rounds in results.items()
    }
    for k in summary["before"]:
        b, a = summary["before"][k], summary["after"][k]
        print(f"{k}: before {b:.2f} ms, after {a:.2f} ms per pair, ratio x{a / b:.2f}")


if __name__ == "__main__":
    main()
