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
from dataclasses import replace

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
    frames = RC._pose_frames(args.seed, args.poses)
    rows, cells = [], []
    for quality in [0, *qualities]:  # 0: the clean render
        # The benchmark's clean cells of the frames encoded (its own loop and scoring).
        encoded = (
            [
                replace(
                    frame,
                    images={
                        world: tuple(jpeg(RC.unpack(im), quality) for im in images)
                        for world, images in frame.images.items()
                    },
                )
                for frame in frames
            ]
            if quality
            else frames
        )
        clock = RC._Clock({}, {}, {})
        got = R.image_family_cells(encoded, R.CLEAN, args.seed, clock, {}, people=people)
        for cell in got:
            key = f"{cell['estimator']}/{cell['method']}"
            ms = 1e3 * clock.estimate[key] / clock.calls[key]
            med = cell[R.PRIMARY[cell["estimator"]][0]]
            p95 = cell[R.PRIMARY_P95[cell["estimator"]]]
            figures = {k: v for k, v in cell.items() if k not in ("family", "severity")}
            cells.append({"quality": quality or None, **figures, "ms": ms})
            rows.append(
                [
                    quality or "clean",
                    cell["estimator"],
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
