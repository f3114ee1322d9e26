"""Where the colour-joint estimator's error under a corruption comes from, at the true q.

    python benchmarks/joint_bias.py [--poses 20] [--families defocus_blur,motion_blur]
        [--severities 3] [--seed 0]

For each cell (the robustness benchmark's poses and seeded streams, single frames), the
observations the estimator fitted (its silhouette points less its image offsets, the
yellow sphere's refitted with q where it does that) are compared with the true q:

- per moving sphere, the centre error of its points after the offset (the shift of the
  predicted circle that fits them, its radius held at the model's less the inset), px:
  mean and spread of du and dv over the pose-camera views, and the median length;
- its radius error (points' median distance from that shifted centre, less the model), px;
- the EE error as estimated, and refitted (single-frame prior, the estimator's starts) on
  the same points with every sphere view's centre error removed, or its radius error:
  which of the two carries the EE error; and with one sphere's centre errors removed
  (``blue fixed``, ``green fixed``, ``red fixed``): which sphere carries it.

Truth is read here only (a benchmark); the estimator is the library's, unchanged.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import replace

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import print_table  # noqa: E402

from armvision import corruptions, kinematics  # noqa: E402
from armvision.robot import BASE_IN_WORLD  # noqa: E402
from armvision.tasks import robustness as R  # noqa: E402
from armvision.tasks.robustness import cells as RC  # noqa: E402
from armvision.vision import solver  # noqa: E402
from armvision.vision.joints import JointEstimator  # noqa: E402
from armvision.vision.joints_observations import fit_circle_shift  # noqa: E402
from armvision.vision.segment import ColourFrame  # noqa: E402

SPHERE_NAMES = ("yellow", "blue", "green", "red")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=20)
    parser.add_argument("--families", default="defocus_blur,motion_blur,gaussian_noise,shot_noise")
    parser.add_argument("--severities", default="3")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    frames = RC._pose_frames(args.seed, args.poses)
    estimator = JointEstimator()
    views = estimator._views
    prior = solver.Prior(np.zeros(4), np.full(4, 1.0), np.array([True, False, False, False]))
    ee_rows, sphere_rows = [], []
    for family in [f for f in args.families.split(",") if f]:
        for severity in [int(s) for s in args.severities.split(",")]:
            kinds = ["estimate", "centres fixed", "radii fixed"]
            kinds += [f"{SPHERE_NAMES[s]} fixed" for s in range(1, 4)]
            ee: dict[str, list[float]] = {kind: [] for kind in kinds}
            errors: dict[int, list[tuple[float, float, float]]] = {1: [], 2: [], 3: []}
            for p, frame in enumerate(frames):
                truth = frame.truth["colour"]
                images = tuple(
                    corruptions.corrupt(
                        im, family, severity, R.stream(args.seed, family, severity, p, "colour", c)
                    )
                    for c, im in enumerate(frame.images["colour"])
                )
                est = estimator.estimate(images[0], images[1])
                pair = (ColourFrame(images[0]), ColourFrame(images[1]))
                centres = kinematics.sphere_jacobians(estimator.arm, truth.q)[0]
                obs, _ = views.observations(pair, list(est.offset_px), centres)
                res = estimator._residuals(truth.q, obs)[0]
                uv = estimator._stack.sphere_images(centres + BASE_IN_WORLD, estimator.radii)[0]
                centred, rounded = obs.points.copy(), obs.points.copy()
                alone = {s: obs.points.copy() for s in range(1, 4)}  # one sphere's removed
                for c in range(2):
                    for s in range(1, 4):
                        at = (obs.camera == c) & (obs.sphere == s)
                        if np.count_nonzero(at) < 6:
                            continue
                        pts = obs.points[at]
                        d = pts - uv[c, s]
                        dist = np.linalg.norm(d, axis=1)
                        model = float(np.median(dist - res[at]))  # radius less the inset
                        shift = fit_circle_shift(pts, uv[c, s], model)
                        moved = np.linalg.norm(pts - uv[c, s] - shift, axis=1)
                        grow = float(np.median(moved - model))
                        errors[s].append((float(shift[0]), float(shift[1]), grow))
                        centred[at] = pts - shift
                        alone[s][at] = pts - shift
                        rounded[at] = pts - grow * d / dist[:, None]

                def ee_of(points: np.ndarray, obs=obs, truth=truth) -> float:
                    fit = estimator._best_fit(replace(obs, points=points), prior, None)
                    return float(
                        np.linalg.norm(kinematics.fk(estimator.arm, fit.x) - truth.joints_base[3])
                    )

                ee["estimate"].append(float(np.linalg.norm(est.ee_base - truth.joints_base[3])))
                ee["centres fixed"].append(ee_of(centred))
                ee["radii fixed"].append(ee_of(rounded))
                for s, points in alone.items():
                    ee[f"{SPHERE_NAMES[s]} fixed"].append(ee_of(points))
            for kind, values in ee.items():
                v = 1e3 * np.array(values)
                ee_rows.append(
                    [family, severity, kind, f"{np.median(v):.1f}", f"{np.percentile(v, 95):.1f}"]
                )
            for s, e in errors.items():
                a = np.array(e).reshape(-1, 3)
                sphere_rows.append(
                    [
                        family,
                        severity,
                        SPHERE_NAMES[s],
                        len(a),
                        f"{a[:, 0].mean():+.2f} / {a[:, 0].std():.2f}",
                        f"{a[:, 1].mean():+.2f} / {a[:, 1].std():.2f}",
                        f"{np.median(np.hypot(a[:, 0], a[:, 1])):.2f}",
                        f"{a[:, 2].mean():+.2f} / {a[:, 2].std():.2f}",
                    ]
                )
            print(ee_rows[-len(kinds) :], flush=True)
    print_table(
        f"colour joints: EE error, estimated and refitted with oracle corrections, {len(frames)} "
        "poses (mm)",
        ["family", "sev", "points", "median", "p95"],
        ee_rows,
    )
    print_table(
        "moving spheres' centre and radius errors after the offset, at the true q (px)",
        [
            "family",
            "sev",
            "sphere",
            "views",
            "du mean / sd",
            "dv mean / sd",
            "|c| median",
            "radius",
        ],
        sphere_rows,
    )


if __name__ == "__main__":
    main()
