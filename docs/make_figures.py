"""Regenerate the README's pictures: the two camera views, and plots of a full run.

    python docs/make_figures.py [RESULTS_DIR]

The camera views are rendered here; the plots are copied from RESULTS_DIR (default
results/, as written by ``make run``) when it exists.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import cv2
import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from armvision.sim.snapshot import snapshot  # noqa: E402

HERE = Path(__file__).resolve().parent


def main() -> None:
    shot = snapshot(np.array([0.6, 0.7, -0.5, 0.9]), t=4.0)
    gap = np.full((800, 12, 3), 255, np.uint8)
    both = np.hstack([shot.images[0], gap, shot.images[1]])
    small = cv2.resize(both, (both.shape[1] // 2, both.shape[0] // 2), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(HERE / "camera_views.png"), small)
    results = Path(sys.argv[1] if len(sys.argv) > 1 else "results")
    copies = [
        ("4.1/q1.png", "task41_q1.png"),
        ("2.1/q2.png", "task21_q2.png"),
        ("3.2/distance.png", "task32_distance.png"),
        ("3.2/frame_annotated.png", "task32_frame.png"),
        ("annotated.gif", "annotated.gif"),
    ]
    for source, target in copies:
        if (results / source).exists():
            shutil.copy(results / source, HERE / target)


if __name__ == "__main__":
    main()
