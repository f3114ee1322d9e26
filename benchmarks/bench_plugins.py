"""What running a method as a plug-in costs per frame: the guard, the image copies, FK.

    python benchmarks/bench_plugins.py [--calls 300] [--json out.json]

A plug-in's call goes to a thread of its own (for ``--method-timeout``) with copies of
both 800 x 800 images, and a 4-float answer is turned into a JointEstimate (FK). This
times that against calling the same trivial estimator directly, and armvision's own
estimator both ways on a rendered pair.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import machine, print_table, save_json, time_calls  # noqa: E402

from armvision.plugins import PluginJoints  # noqa: E402
from armvision.sim.snapshot import snapshot  # noqa: E402
from armvision.vision.joints import JointEstimator  # noqa: E402


class Trivial:
    def estimate(self, image1, image2, prev=None):
        return [0.0, 0.1, 0.2, 0.3]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=300)
    parser.add_argument("--json")
    args = parser.parse_args()
    images = snapshot([0.2, 0.5, -0.3, 0.4], t=2.0).images
    rows, data = [], {}
    for name, make in (
        ("trivial (4 floats)", Trivial),
        ("armvision JointEstimator", JointEstimator),
    ):
        direct, guarded = make(), PluginJoints(make())
        calls = args.calls if make is Trivial else max(args.calls // 10, 10)
        t_direct = time_calls(lambda d=direct: d.estimate(*images), repeat=calls)
        t_guarded = time_calls(lambda g=guarded: g.estimate(*images), repeat=calls)
        guarded.close()
        ms = 1e3 * np.median(t_direct), 1e3 * np.median(t_guarded)
        rows.append([name, calls, ms[0], ms[1], ms[1] - ms[0]])
        data[name] = {"direct_ms": ms[0], "plugin_ms": ms[1]}
    print_table(
        f"Median per call, ms ({machine()})",
        ["estimator", "calls", "direct", "as a plug-in", "overhead"],
        rows,
    )
    save_json(args.json, data)


if __name__ == "__main__":
    main()
