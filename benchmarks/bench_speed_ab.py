"""Clean-image estimation speed of two source trees, side by side in one run.

    python benchmarks/bench_speed_ab.py BEFORE_SRC AFTER_SRC [--frames 300] [--rounds 3]
        [--variant colour|black] [--clock wall|cpu] [--interleave]

Renders task 4.1's trajectory once (clean frames, as ``bench_joints.py`` times), then
times, in fresh processes alternating between the trees (``--rounds`` each, so a busy
machine slows both alike), the colour joint estimator tracking (with its previous
estimate) and the target detector on every frame (``--variant black``: the black arm's
world on task 4.3's path and the black-arm estimator with q1 = 0, tracking, instead).
Prints the median ms per frame pair of each tree (the median over rounds of each
round's median) and their ratio. To get a
"before" tree: ``git archive COMMIT src | tar -x -C DIR``.

``--clock cpu`` times each pair by the process's CPU time (every thread's) instead of the
wall clock: on a machine loaded beyond its cores the wall clock counts the time other
processes ran, which alternation evens out only over many rounds; CPU time leaves most
of it out (not all: they still share the caches). ``--interleave`` loads both trees into
one process (each its own copy of the package) and alternates them frame by frame, the
order swapped every frame, so both see the load of the same moment: on a machine loaded
beyond its cores the figure that holds best.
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
clock = time.process_time if sys.argv[3] == "cpu" else time.perf_counter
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
        t = clock()
        prev = est.estimate(a, b, prev)
        times.append(clock() - t)
    out[name] = float(np.median(times) * 1e3)
print(json.dumps(out))
"""

INTERLEAVED = r"""
import importlib, json, sys, time
import numpy as np
clock = time.process_time if sys.argv[3] == "cpu" else time.perf_counter
def load(src):
    # Each tree's own copy of the package: its modules, imported from src, set aside.
    for k in [k for k in sys.modules if k.split(".")[0] == "armvision"]:
        del sys.modules[k]
    sys.path.insert(0, src)
    names = ("joints", "targets", "black")
    mods = {m: importlib.import_module("armvision.vision." + m) for m in names}
    assert mods["joints"].__file__.startswith(src), (mods["joints"].__file__, src)
    sys.path.remove(src)
    makers = (
        ("joints", mods["joints"].JointEstimator),
        ("targets", mods["targets"].TargetDetector),
    )
    if sys.argv[2] == "black":
        makers = (("black_arm", lambda: mods["black"].BlackJointEstimator(fixed_q1=0.0)),)
    return {k: v for k, v in sys.modules.items() if k.split(".")[0] == "armvision"}, makers
data = np.load(sys.argv[1])
frames = list(zip(data["cam1"], data["cam2"]))
trees = [load(src) for src in sys.argv[4:6]]
out = [{}, {}]
for j, (name, _) in enumerate(trees[0][1]):
    ests = [tree[1][j][1]() for tree in trees]
    prevs, times = [None, None], [[], []]
    for i, (a, b) in enumerate(frames[:20] + frames):
        for t in ((0, 1) if i % 2 else (1, 0)):
            sys.modules.update(trees[t][0])  # a lazy import inside finds its own tree
            if i == 20:
                prevs[t] = None  # warm-up over: tracking starts afresh
            start = clock()
            prevs[t] = ests[t].estimate(a, b, prevs[t])
            if i >= 20:
                times[t].append(clock() - start)
    for t in (0, 1):
        out[t][name] = float(np.median(times[t]) * 1e3)
print(json.dumps(out))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--variant", choices=("colour", "black"), default="colour")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall")
    parser.add_argument("--interleave", action="store_true")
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
        for _ in range(args.rounds if args.interleave else 0):
            trees = [str(Path(getattr(args, name)).resolve()) for name in ("before", "after")]
            run = subprocess.run(
                [sys.executable, "-c", INTERLEAVED, str(path), args.variant, args.clock, *trees],
                env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"},
                capture_output=True,
                text=True,
                check=True,
            )
            pair = json.loads(run.stdout.strip().splitlines()[-1])
            for name, times in zip(("before", "after"), pair, strict=True):
                results[name].append(times)
                print(name, times, flush=True)
        for _ in range(0 if args.interleave else args.rounds):
            for name in ("before", "after"):
                env = {**os.environ, "PYTHONPATH": str(Path(getattr(args, name)).resolve())}
                run = subprocess.run(
                    [sys.executable, "-c", WORKER, str(path), args.variant, args.clock],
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
        print(
            f"{k}: before {b:.2f} ms, after {a:.2f} ms per pair ({args.clock} clock), "
            f"ratio x{a / b:.2f}"
        )


if __name__ == "__main__":
    main()
