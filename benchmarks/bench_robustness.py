"""Our estimators under every image corruption, quickly: which family breaks which.

    python benchmarks/bench_robustness.py [--poses 8] [--families a,b] [--severities 1,3,5]
        [--estimators colour_joints,targets,black_arm] [--seed 0] [--save DIR] [--json F]

The robustness benchmark's single-frame part (:mod:`armvision.tasks.robustness`: the
same poses, streams and scoring) for armvision's own estimators only, one process, and
a table of every cell: median / p95 error, fraction flagged, silent failures, lost
frames, and ms per estimate. ``--save DIR`` writes camera 1's colour image of the first
pose of every cell as a PNG (to look at what the estimators were given).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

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
    frames = RC._pose_frames(args.seed, args.poses)
    save = Path(args.save) if args.save else None
    if save:
        save.mkdir(parents=True, exist_ok=True)
    rows, cells = [], []
    for family in [R.CLEAN, *families]:
        for severity in (0,) if family == R.CLEAN else severities:
            clock, examples = RC._Clock({}, {}, {}), {}
            got = R.image_family_cells(
                frames, family, args.seed, clock, examples, people=people, severities=(severity,)
            )
            if save:
                cv2.imwrite(str(save / f"{family}_{severity}_colour.png"), examples[family][0])
            for cell in got:
                key = f"{cell['estimator']}/{cell['method']}"
                ms = 1e3 * clock.estimate[key] / clock.calls[key]
                med, p95 = (
                    cell[R.PRIMARY[cell["estimator"]][0]],
                    cell[R.PRIMARY_P95[cell["estimator"]]],
                )
                cells.append({**cell, "ms": ms})
                rows.append(
                    [
                        family,
                        severity,
                        cell["estimator"],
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
