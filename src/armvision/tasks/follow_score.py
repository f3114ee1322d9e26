"""Scoring the closed loops of tasks 3.2 and 4.2 against the truth.

Scored on the true end-effector-to-sphere-centre distance over a window that leaves out
the first seconds (the arm starts upright, metres away). The sphere's path is partly out
of the arm's reach: with q4 within its limits the end effector stays at least ``r_min``
(:func:`~armvision.control.servo.reach_shell`, 4.61 m for the coursework arm) from J2,
and for about half of each 30 s period the sphere comes closer than that. No controller
can then bring the end effector nearer than the gap, so the metrics give that unavoidable
distance (the *reach bound*, :func:`~armvision.control.servo.reach_bound`) and each
loop's distance in excess of it beside the plain distance.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from armvision.control.servo import reach_bound
from armvision.robot import make_arm
from armvision.tasks.base import TaskContext
from armvision.tasks.loop_record import LoopRecord

Array = np.ndarray

#: The scored window of a 60 s run, s; scaled with the duration of shorter runs.
WINDOW_S = (5.0, 60.0)
#: The clearance the null-space term must keep, m (issue 5).
REQUIRED_CLEARANCE_M = 0.25
#: A loop counts as converged once its excess distance stays below this, m.
CONVERGED_M = 0.05


def window(ctx: TaskContext) -> tuple[float, float]:
    """The scored window: [5, 60] s for a 60 s run, scaled for other durations."""
    scale = ctx.duration / WINDOW_S[1]
    return WINDOW_S[0] * scale, WINDOW_S[1] * scale


def _stats(d: Array) -> dict[str, float]:
    return {"rms": float(np.sqrt(np.mean(d**2))), "max": float(np.max(d))}


def _converged_s(rec: LoopRecord, bound: Array) -> float | None:
    """First time after which the excess distance stays below CONVERGED_M for 1 s."""
    ok = (rec.distance - bound) < CONVERGED_M
    run = max(1, int(round(1.0 / max(rec.t[1] - rec.t[0], 1e-9)))) if len(rec.t) > 1 else 1
    for i in range(len(ok) - run + 1):
        if ok[i : i + run].all():
            return float(rec.t[i])
    return None


def score(records: dict[str, LoopRecord], ctx: TaskContext) -> dict[str, Any]:
    """Metrics of the loops over the scored window (see the module docstring).

    ``records`` maps a loop's name in the metrics (``ours``, ``seed``, ...) to its record.
    """
    lo, hi = window(ctx)
    any_rec = next(iter(records.values()))
    in_window = (any_rec.t >= lo - 1e-9) & (any_rec.t <= hi + 1e-9)
    bound = reach_bound(make_arm(), any_rec.target_true)
    reachable = in_window & (bound == 0.0)
    metrics: dict[str, Any] = {}
    for name, rec in records.items():
        metrics[name] = _stats(rec.distance[in_window])
    metrics["window_s"] = [lo, hi]
    metrics["reach_bound"] = {
        **_stats(bound[in_window]),
        "unreachable_fraction": float(np.mean(bound[in_window] > 0)),
    }
    metrics["excess"] = {
        name: _stats((rec.distance - bound)[in_window]) for name, rec in records.items()
    }
    metrics["reachable_only"] = {
        name: _stats(rec.distance[reachable]) if reachable.any() else None
        for name, rec in records.items()
    }
    metrics["estimated_ee_error"] = {}
    for name, rec in records.items():
        err = np.linalg.norm(rec.ee_est - rec.ee_true, axis=1)[in_window]
        err = err[np.isfinite(err)]  # a frame the seed's code answers nothing for has none
        metrics["estimated_ee_error"][name] = _stats(err) if err.size else None
    target_err = {}
    for name, rec in records.items():
        found = in_window & np.all(np.isfinite(rec.target_est), axis=1)
        err = np.linalg.norm(rec.target_est - rec.target_true, axis=1)[found]
        target_err[name] = _stats(err) if found.any() else None
    metrics["estimated_target_error"] = target_err
    metrics["target_lost_frames"] = {
        name: int(np.count_nonzero(~rec.target_seen)) for name, rec in records.items()
    }
    metrics["no_answer_frames"] = {
        name: int(np.count_nonzero(rec.no_answer)) for name, rec in records.items()
    }
    metrics["converged_s"] = {name: _converged_s(rec, bound) for name, rec in records.items()}
    refined = {
        name: rec.camera_refinements
        for name, rec in records.items()
        if rec.camera_refinements is not None
    }
    if refined:  # run --refine-cameras
        metrics["camera_refinements"] = refined
    metrics["frames"] = len(any_rec.t)
    metrics["duration_s"] = ctx.duration
    metrics["frame_rate_hz"] = ctx.frame_rate
    return metrics


def window_start(t: Array) -> float:
    """Start of the scored window for a run whose images are at times ``t``."""
    duration = float(t[-1] + (t[1] - t[0] if len(t) > 1 else 0.0))
    return WINDOW_S[0] * duration / WINDOW_S[1]


def timing_note(records: dict[str, LoopRecord]) -> dict[str, float]:
    """Our loop's mean time per stage, ms, and its rate.

    For the summary, not for ``metrics.json``: wall times differ from run to run, the
    metrics must not.
    """
    rec = records["ours"]
    ms = {k: 1e3 * float(np.mean(rec.stage_s[:, j])) for j, k in enumerate(rec.STAGES)}
    ms["total"] = 1e3 * float(np.mean(rec.stage_s.sum(axis=1)))
    return {
        "ours_iterations_per_s": 1e3 / ms["total"],
        **{f"ours_{k}_ms": v for k, v in ms.items()},
    }
