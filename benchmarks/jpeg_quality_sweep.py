"""Our estimators on JPEG images at any quality, not only ImageNet-C's five.

    python benchmarks/jpeg_quality_sweep.py [--poses 20] [--qualities 100,95,90,80,70,50,25]
        [--estimators colour_joints,targets,black_arm] [--seed 0] [--json F]

The robustness benchmark's JPEG family uses ImageNet-C's qualities (25, 18, 15, 10, 7).
A real camera stream compressed for transport (ROS's ``compressed`` image transport, a
webcam's MJPEG) is mostly at 70-95. This sweeps OpenCV's JPEG (4:2:0 chroma, as
ImageNet-C's PIL) over any qualities, on the benchmark's own poses and scoring
(:mod:`armvision.tasks.robustness`: EE or sphere error, flags, silent failures), both
cameras encoded, single frames, and prints one row per quality and estimator with the
milliseconds per estimate.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
from _table import print_table, save_json  # noqa: E402

from armvision.tasks import robustness as R  # noqa: E402
from armvision.tasks.robustness import cells as RC  # noqa: E402


def jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    """``image`` through OpenCV's JPEG at ``quality`` (1-100) and back."""
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return cv2.imdecode(data, cv2.IMREAD_COLOR)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=20)
    parser.add_argument("--qualities", default="100,95,90,80,70,50,25")
    parser.add_argument("--estimators", default=",".join(R.ESTIMATORS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json")
    args = parser.parse_args()
    qualities = [int(q) for q in args.qualities.split(",")]
    if any(not 1 <= q <= 100 for q in qualities):
        parser.error("--qualities must be integers in 1-100")
    wanted = set(args.estimators.split(","))
    people = [s for s in R.subjects() if s.method == "ours" and s.estimator in wanted]
    built = [s.make() for s in people]
    frames = RC._pose_frames(args.seed, args.poses)
    rows, cells = [], []
    for quality in [0, *qualities]:  # 0: the clean render
        outcomes: list[list] = [[] for _ in people]
        seconds = np.zeros(len(people))
        for frame in frames:
            for k, (subject, estimator) in enumerate(zip(people, built, strict=True)):
                images = frame.images[subject.world]
                if quality:
                    images = tuple(jpeg(RC.unpack(im), quality) for im in images)
                start = time.perf_counter()
                est, crashed = RC._run(estimator, images, None)
                seconds[k] += time.perf_counter() - start
                joints = RC._joints(subject, "single_frame")
                outcomes[k].append(RC._score(subject, est, frame, crashed, joints))
        for k, subject in enumerate(people):
            cell = RC._cell(subject, outcomes[k], RC._joints(subject, "single_frame"))
            med = cell[R.PRIMARY[subject.estimator][0]]
            p95 = cell[R.PRIMARY_P95[subject.estimator]]
            ms = 1e3 * seconds[k] / len(frames)
            cells.append({"quality": quality or None, "estimator": subject.estimator, **cell})
            rows.append(
                [
                    quality or "clean",
                    subject.estimator,
                    "-" if med is None else f"{1e3 * med:.1f}",
                    "-" if p95 is None else f"{1e3 * p95:.1f}",
                    f"{cell['fraction_flagged']:.2f}",
                    cell["silent_failures"],
                    cell["lost"],
                    f"{ms:.0f}",
                ]
            )
            print("  ".join(str(x) for x in rows[-1]), flush=True)
    print_table(
        f"our estimators on OpenCV JPEG, {len(frames)} poses, seed {args.seed} (mm)",
        ["quality", "estimator", "median", "p95", "flagged", "silent", "lost", "ms"],
        rows,
    )
    if args.json:
        save_json(args.json, {"cells": cells, "poses": len(frames)})


if __name__ == "__main__":
    main()
