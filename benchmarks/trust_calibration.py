"""Calibrate and check the joint estimators' flags and ee_sigma_m (vision/trust.py).

Renders random poses as the robustness task does (:func:`armvision.tasks.robustness.
random_poses`, same seeded streams), runs our colour and black-arm estimators on each
pair clean, as two copies of camera 1's image, with the cameras swapped, as pure noise,
and under every corruption family and severity (the robustness task's corruption
streams; the noise families on fewer poses), and optionally under the time faults on
task 2.1's trajectory. Writes one JSON line per estimate (the features the flags judge,
the error against the truth) and prints, per input kind, the flag rate, the residual
percentiles and the silent failures before (no flag, no sigma: error > 0.05 m) and after
(error > max(0.05 m, 3 ee_sigma_m) and not flagged).

Usage::

    PYTHONPATH=src MUJOCO_GL=egl python benchmarks/trust_calibration.py \\
        --clean-poses 200 --corrupt-poses 20 --noise-poses 6 --frames 90 --out /tmp/trust.jsonl

``--features FILE`` re-reads a written file and only prints the summary (with the
current thresholds of :class:`~armvision.vision.trust.TrustSettings` re-applied).
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from typing import Any

import numpy as np

from armvision import corruptions
from armvision.robot import make_arm
from armvision.tasks import robustness as rb
from armvision.vision import trust
from armvision.vision.black import BlackJointEstimator
from armvision.vision.joints import JointEstimator

Array = np.ndarray
#: Each estimator's thresholds, as the estimators use them.
SETTINGS = {"colour": trust.COLOUR_TRUST, "black": trust.BLACK_TRUST}


def est_arm(estimator: str) -> Any:
    return make_arm("colour" if estimator == "colour" else "black")


def record(kind: str, severity: int, pose: int, estimator: str, est: Any, truth: Any) -> dict:
    """One estimate's features and error (est None: refused)."""
    joints = (1, 2, 3, 4) if estimator == "colour" else (2, 3, 4)
    out = rb.score_joints(est, truth, joints, crashed=False)
    row: dict[str, Any] = {
        "kind": kind,
        "severity": severity,
        "pose": pose,
        "estimator": estimator,
        "error_m": None if np.isnan(out.ee_error_m) else out.ee_error_m,
        "refused": est is None,
    }
    if est is not None:
        row.update(
            residual_px=None if np.isnan(est.residual_px) else float(est.residual_px),
            camera_residual_px=[None if np.isnan(x) else float(x) for x in est.camera_residual_px],
            offset_px=float(np.linalg.norm(est.offset_px, axis=1).max()),
            points=[int(n) for n in est.silhouette_points],
            held=bool(np.any(est.held)),
            held_moves_ee=bool(np.any(est.held & (trust.levers(est_arm(estimator), est.q) >= 0.5))),
            view_shift_px=None if np.isnan(est.view_shift_px) else float(est.view_shift_px),
            ee_sigma_m=None if not np.isfinite(est.ee_sigma_m) else float(est.ee_sigma_m),
            correlation=SETTINGS[estimator].correlation,
            flags=list(est.flags),
        )
    return row


def _run(estimator: Any, a: Array, b: Array, prev: Any = None) -> Any:
    try:
        return estimator.estimate(a, b, prev)
    except Exception:  # noqa: BLE001 - a refusal is a result here
        return None


def single_frames(args: argparse.Namespace, rows: list[dict]) -> None:
    """Clean / duplicate / swapped / pure noise / every corruption family, single frames."""
    n = max(args.clean_poses, args.corrupt_poses)
    t0 = time.perf_counter()
    q, t = rb.random_poses(n, rb.stream(args.seed, "poses"))
    frames = rb.render_poses(q, t)
    print(f"rendered {n} poses in {time.perf_counter() - t0:.0f} s", flush=True)
    ests = {"colour": JointEstimator(), "black": BlackJointEstimator(fixed_q1=0.0)}
    rng = np.random.default_rng(args.seed)
    families = list(corruptions.FAMILIES) if args.families is None else args.families.split(",")
    for p, frame in enumerate(frames):
        for world, est in ests.items():
            a, b = frame.images[world]
            truth = frame.truth[world]
            inputs = [("clean", 0, a, b)] if p < args.clean_poses else []
            if p < args.corrupt_poses:
                noise = rng.integers(0, 256, (2, *a.shape), dtype=np.uint8)
                inputs += [
                    ("duplicate", 0, a, a),
                    ("swapped", 0, b, a),
                    ("pure_noise", 0, noise[0], noise[1]),
                ]
                for family in families:
                    if family in rb.EXPENSIVE and p >= args.noise_poses:
                        continue
                    for severity in corruptions.SEVERITIES:
                        pair = [
                            corruptions.corrupt(
                                image,
                                family,
                                severity,
                                rb.stream(args.seed, family, severity, p, world, c),
                            )
                            for c, image in enumerate((a, b))
                        ]
                        inputs.append((family, severity, pair[0], pair[1]))
            for kind, severity, x, y in inputs:
                rows.append(record(kind, severity, p, world, _run(est, x, y), truth))
        if p % 10 == 9:
            print(f"pose {p + 1}/{n}: {time.perf_counter() - t0:.0f} s", flush=True)


def time_faults(args: argparse.Namespace, rows: list[dict]) -> None:
    """The robustness task's lag / repeat / blank faults, each estimator tracking."""
    frames = rb.render_trajectory(args.frames, 30.0)
    blank = np.zeros_like(frames[0].images["colour"][0])
    for family in ("clean_sequence", *rb.TIME_FAMILIES):
        for k in (0,) if family == "clean_sequence" else corruptions.SEVERITIES:
            for world, make in (
                ("colour", JointEstimator),
                ("black", lambda: BlackJointEstimator(fixed_q1=0.0)),
            ):
                est, prev = make(), None
                for i, frame in enumerate(frames):
                    source = i if family == "clean_sequence" else rb.camera2_source(family, k, i)
                    second = blank if source is None else frames[source].images[world][1]
                    e = _run(est, frame.images[world][0], second, prev)
                    if e is not None:
                        prev = e
                    rows.append(record(family, k, i, world, e, frame.truth[world]))
        print(f"time fault {family} done", flush=True)


def sigma_now(row: dict) -> float:
    """A recorded ee_sigma_m rescaled to the current ``correlation`` (sigma is linear in it).

    Rows written before the correlation was recorded were made with 3.0.
    """
    if row["refused"]:
        return 0.0
    if row["ee_sigma_m"] is None:
        return np.inf
    return row["ee_sigma_m"] * SETTINGS[row["estimator"]].correlation / row.get("correlation", 3.0)


def reapply(row: dict) -> bool:
    """Whether the current thresholds flag a recorded estimate."""
    if row["refused"]:
        return True
    ts = SETTINGS[row["estimator"]]
    cam = np.array([np.nan if x is None else x for x in row["camera_residual_px"]])
    sigma = sigma_now(row)
    reasons = trust.flags(
        ts,
        points_per_camera=np.array(row["points"]),
        residual_px=np.nan if row["residual_px"] is None else row["residual_px"],
        camera_residual_px=cam,
        offset_px=np.array([[row["offset_px"], 0.0], [0.0, 0.0]]),
        held=np.array([row.get("held_moves_ee", row["held"])]),
        sigma_m=sigma,
        view_shift_px=None
        if row.get("view_shift_px") is None
        else np.array([row["view_shift_px"]]),
    )
    return bool(reasons)


def summary(rows: list[dict]) -> None:
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["estimator"], r["kind"])].append(r)
    print(
        f"{'estimator':8} {'kind':18} {'n':>5} {'flag%':>6} {'res p50':>8} {'res p99':>8} "
        f"{'cam p99':>8} {'err>3sig%':>9} {'before':>6} {'after':>6}"
    )
    for (estimator, kind), got in sorted(groups.items()):
        err = np.array([np.nan if r["error_m"] is None else r["error_m"] for r in got])
        flagged = np.array([reapply(r) for r in got])
        sigma = np.array([sigma_now(r) for r in got], float)
        res = np.array([np.nan if r.get("residual_px") is None else r["residual_px"] for r in got])
        cam = np.array(
            [
                np.nanmax([np.nan if x is None else x for x in r["camera_residual_px"]] + [0.0])
                if not r["refused"]
                else np.nan
                for r in got
            ]
        )
        ok = np.isfinite(err)
        before = int(np.sum(ok & (err > rb.JOINT_FLOOR_M)))
        after = int(np.sum(ok & (err > np.maximum(rb.JOINT_FLOOR_M, 3 * sigma)) & ~flagged))
        beyond = float(np.mean(err[ok] > 3 * sigma[ok])) * 100 if ok.any() else float("nan")

        def pct(x: Array, q: float) -> str:
            x = x[np.isfinite(x)]
            return f"{np.percentile(x, q):8.2f}" if x.size else f"{'-':>8}"

        print(
            f"{estimator:8} {kind:18} {len(got):5d} {100 * flagged.mean():6.1f} "
            f"{pct(res, 50)} {pct(res, 99)} {pct(cam, 99)} {beyond:9.1f} {before:6d} {after:6d}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clean-poses", type=int, default=200)
    ap.add_argument("--corrupt-poses", type=int, default=20)
    ap.add_argument("--noise-poses", type=int, default=rb.EXPENSIVE_POSES)
    ap.add_argument("--frames", type=int, default=0, help="time-fault frames (0: skip)")
    ap.add_argument("--families", default=None, help="comma-separated image families")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="trust_features.jsonl")
    ap.add_argument("--features", default=None, help="summarise this file, run nothing")
    args = ap.parse_args()
    if args.features:
        with open(args.features) as f:
            rows = [json.loads(line) for line in f]
    else:
        rows = []
        single_frames(args, rows)
        if args.frames:
            time_faults(args, rows)
        with open(args.out, "w") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
    summary(rows)


if __name__ == "__main__":
    main()
