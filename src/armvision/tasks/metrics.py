"""Error statistics shared by the tasks."""

from __future__ import annotations

from typing import Any

import numpy as np

from armvision.kinematics import twin, wrap_angle

Array = np.ndarray


def joint_errors(estimated: Array, true: Array) -> Array:
    """Estimated minus true joint angles, (N, 4), with q1 wrapped to [-pi, pi)."""
    error = np.asarray(estimated, dtype=float) - np.asarray(true, dtype=float)
    error[:, 0] = wrap_angle(error[:, 0])
    return error


def stats(error: Array) -> dict[str, float]:
    """RMSE, largest absolute value and 95th percentile of an error series (NaN ignored)."""
    a = np.abs(np.asarray(error, dtype=float))
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"rmse": float("nan"), "max": float("nan"), "p95": float("nan")}
    return {
        "rmse": float(np.sqrt(np.mean(a**2))),
        "max": float(a.max()),
        "p95": float(np.percentile(a, 95)),
    }


def joint_stats(estimated: Array, true: Array, joints: tuple[int, ...]) -> dict[str, Any]:
    """``{"q2": {"rmse", "max", "p95"}, ...}`` for the given joints (1-based), rad."""
    error = joint_errors(estimated, true)
    return {f"q{j}": stats(error[:, j - 1]) for j in joints}


def twin_flips(estimated: Array, true: Array, min_separation: float = 0.5) -> int:
    """Frames where the estimate is nearer the true q's twin than the true q itself.

    Counted only where the two are at least ``min_separation`` rad apart.
    """
    true = np.asarray(true, dtype=float)
    to_true = np.linalg.norm(joint_errors(estimated, true), axis=1)
    to_twin = np.linalg.norm(joint_errors(estimated, twin(true)), axis=1)
    apart = np.linalg.norm(joint_errors(twin(true), true), axis=1) >= min_separation
    return int(np.count_nonzero(apart & (to_twin < to_true)))
