"""Our estimators under every image corruption, quickly: which family breaks which.

    python benchmarks/bench_robustness.py [--poses 8] [--families a,b] [--severities 1,3,5]
        [--estimators colour_joints,targets,black_arm] [--seed 0] [--save DIR] [--json F]

The robustness benchmark's single-frame part (:mod:`armvision.tasks.robustness`: the
same poses, streams and scoring) for armvision's own estimators only, one process, and
a table of every cell: median / p95 error, fraction flagged, silent failures, lost
frames, and ms per estimate. ``--save DIR`` writes camera 1 of the first pose of every
cell as a PNG (to look at what the estimators were given).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
from _table import print_table, save_json  # noqa: E402

from armvision import corruptions  # noqa: E402
from armvision.tasks import robustness as R  # noqa: E402
from armvision.tasks.robustness import cells as RC  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=8)
    parser.add_argument("--families", default=",".join(corruptions.FAMILIES))
    parser.add_argument("--severities", default="1,2,3,4,5")
    parser.add_argument("--estimators", default=",".join(R.ESTIMATORS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--save")
    parser.add_argument("--json")
    args = parser.parse_args()
    families = [f for f in args.families.split(",") if f]
    severities = [int(s) for s in args.severities.split(",")]
    wanted = set(args.estimators.split(","))
    people = [s for s in R.subjects() if s.method == "ours" and s.estimator in wanted]
    built = [s.make() for s in people]
    frames = RC._pose_frames(args.seed, args.poses)
    save = Path(args.save) if args.save else None
    if save:
        save.mkdir(parents=True, exist_ok=True)
    rows, cells = [], []
    for family in ["clean", *families]:
        for severity in (0,) if family == "clean" else severities:
            outcomes: list[list] = [[] for _ in people]
            seconds = np.zeros(len(people))
            for p, frame in enumerate(frames):
                pairs = {}
                for world, images in frame.images.items():
                    if family == "clean":
                        pairs[world] = images
                        continue
                    pairs[world] = tuple(
                        corruptions.corrupt(
                            im, family, severity, R.stream(args.seed, family, severity, p, world, c)
                        )
                        for c, im in enumerate(images)
                    )
                if save and p == 0:
                    for world in pairs:
                        cv2.imwrite(str(save / f"{family}_{severity}_{world}.png"), pairs[world][0])
                visible = R.visible_under(frame, family, severity, args.seed, p)
                for k, (subject, estimator) in enumerate(zip(people, built, strict=True)):
                    start = time.perf_counter()
                    est, crashed = RC._run(estimator, pairs[subject.world], None)
                    seconds[k] += time.perf_counter() - start
                    joints = RC._joints(subject, "single_frame")
                    outcomes[k].append(RC._score(subject, est, frame, crashed, joints, visible))
            for k, subject in enumerate(people):
                cell = RC._cell(subject, outcomes[k], RC._joints(subject, "single_frame"))
                key, _ = R.PRIMARY[subject.estimator]
                key95 = R.PRIMARY_P95[subject.estimator]
                med, p95 = cell[key], cell[key95]
                ms = 1e3 * seconds[k] / len(frames)
                cells.append({"family": family, "severity": severity, **cell, "ms": ms})
                rows.append(
                    [
                        family,
                        severity,
                        subject.estimator,
                        "-" if med is None else f"{1e3 * med:.1f}",
                        "-" if p95 is None else f"{1e3 * p95:.1f}",
                        f"{cell['fraction_flagged']:.2f}",
                        cell["silent_failures"],
                        cell["lost"],
                        "-" if cell["identity"] is None else f"{cell['identity']:.2f}",
                        f"{ms:.0f}",
                    ]
                )
                print("  ".join(str(x) for x in rows[-1]), flush=True)
    print_table(
        f"our estimators, {len(frames)} poses (mm)",
        ["family", "sev", "estimator", "median", "p95", "flagged", "silent", "lost", "id", "ms"],
        rows,
    )
    if args.json:
        save_json(args.json, {"cells": cells, "poses": len(frames)})


if __name__ == "__main__":
    main()
