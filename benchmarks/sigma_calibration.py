"""Calibrate the model-error floor of our estimators' sigmas on clean renders.

    PYTHONPATH=src MUJOCO_GL=egl python benchmarks/sigma_calibration.py [--poses 120]
        [--seed 0] [--json F]

Renders random poses as the robustness task does (:func:`armvision.tasks.robustness.
random_poses` and :func:`~armvision.tasks.robustness.render_poses`) but from a stream of
their own (``stream(seed, "sigma_calibration")``), so none of them is a pose of the
robustness benchmark, and runs our colour joint estimator, black-arm estimator (q1 = 0)
and target detector on each clean pair without a previous frame. For each estimate
(colour and black EE, target sphere, box), over the unflagged estimates, it prints the
error and the stated sigma (median, RMS), the fraction within 2 sigma, and the floor
that makes the stated RMS match the measured one when added in quadrature::

    floor^2 = max(0, mean(error^2) - mean(sigma_fit^2))

(a sigma is the RMS length of the 3D error, so this is its definition applied to what
the fit's covariance does not know: rendering, discretisation and model error). The
fit's own part ``sigma_fit`` is the stated sigma with the floor the estimator already
applies taken back out; the table also shows the coverage with the calibrated floor.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import print_table, save_json  # noqa: E402

from armvision.tasks import robustness as R  # noqa: E402
from armvision.tasks.robustness import cells as RC  # noqa: E402
from armvision.vision import trust  # noqa: E402
from armvision.vision.black import BlackJointEstimator  # noqa: E402
from armvision.vision.joints import JointEstimator  # noqa: E402
from armvision.vision.targets import TargetDetector, TargetSettings  # noqa: E402

Array = np.ndarray
#: The floor each estimate's sigma already carries, m (taken out to calibrate anew).
FLOORS = {
    "colour_joints_ee": trust.COLOUR_TRUST.floor_m,
    "black_arm_ee": trust.BLACK_TRUST.floor_m,
    "target_sphere": TargetSettings().sphere_floor_m,
    "box": TargetSettings().box_floor_m,
}


def collect(n: int, seed: int) -> dict[str, list[tuple[float, float, bool]]]:
    """``{kind: [(error, stated sigma, flagged), ...]}`` over ``n`` clean poses."""
    t0 = time.perf_counter()
    q, t = R.random_poses(n, R.stream(seed, "sigma_calibration"))
    frames = R.render_poses(q, t)
    print(f"rendered {n} poses in {time.perf_counter() - t0:.0f} s", flush=True)
    colour, black, targets = JointEstimator(), BlackJointEstimator(fixed_q1=0.0), TargetDetector()
    rows: dict[str, list[tuple[float, float, bool]]] = {k: [] for k in R.SIGMA_KINDS}
    for frame in frames:
        for kind, estimator, world in (
            ("colour_joints_ee", colour, "colour"),
            ("black_arm_ee", black, "black"),
        ):
            est, _ = RC._run(estimator, frame.images[world], None)
            o = R.score_joints(est, frame.truth[world], (2, 3, 4), False)
            if not o.lost:
                rows[kind].append((o.ee_error_m, o.sigma_m, o.flagged))
        est, _ = RC._run(targets, frame.images["colour"], None)
        o = R.score_targets(est, frame.truth["colour"], frame.visible, False)
        if np.isfinite(o.sphere_error_m):
            rows["target_sphere"].append((o.sphere_error_m, o.sphere_sigma_m, o.sphere_flagged))
        if np.isfinite(o.box_error_m):
            rows["box"].append((o.box_error_m, o.box_sigma_m, o.box_flagged))
    print(f"estimated in {time.perf_counter() - t0:.0f} s", flush=True)
    return rows


def calibrate(rows: list[tuple[float, float, bool]], floor: float) -> dict[str, Any]:
    """The figures of one estimate's unflagged rows; ``floor`` the one already applied."""
    a = np.array([(e, s) for e, s, f in rows if not f and np.isfinite(s)], float).reshape(-1, 2)
    error, sigma = a[:, 0], a[:, 1]
    fit = np.sqrt(np.maximum(sigma**2 - floor**2, 0.0))
    new = float(np.sqrt(max(0.0, np.mean(error**2) - np.mean(fit**2)))) if len(a) else np.nan
    with_new = np.hypot(fit, new)
    return {
        "estimates": len(rows),
        "unflagged": len(a),
        "error_median_mm": 1e3 * float(np.median(error)),
        "error_rms_mm": 1e3 * float(np.sqrt(np.mean(error**2))),
        "sigma_fit_median_mm": 1e3 * float(np.median(fit)),
        "sigma_fit_rms_mm": 1e3 * float(np.sqrt(np.mean(fit**2))),
        "coverage_fit": float(np.mean(error <= 2 * fit)),
        "stated_coverage": float(np.mean(error <= 2 * sigma)),
        "stated_ratio": float(np.median(sigma) / np.median(error)),
        "floor_mm": 1e3 * new,
        "coverage_with_floor": float(np.mean(error <= 2 * with_new)),
        "ratio_with_floor": float(np.median(with_new) / np.median(error)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=120)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json")
    args = parser.parse_args()
    rows = collect(args.poses, args.seed)
    out = {kind: calibrate(r, FLOORS[kind]) for kind, r in rows.items()}
    head = list(next(iter(out.values())))
    print_table(
        f"clean sigmas, {args.poses} poses (stream 'sigma_calibration', seed {args.seed})",
        ["estimate", *head],
        [[kind, *c.values()] for kind, c in out.items()],
    )
    if args.json:
        save_json(args.json, {"poses": args.poses, "seed": args.seed, "figures": out})


if __name__ == "__main__":
    main()
