"""What one estimate scores against the truth, and the figures of one cell.

:func:`score_joints` and :func:`score_targets` turn an estimate (None: refused) into a
:class:`JointOutcome` or :class:`TargetOutcome`; :func:`joint_cell` and
:func:`target_cell` reduce a cell's outcomes to its figures (EE or sphere and box median
and p95, identity, flagged and silent failures, and the coverage of the stated sigmas,
:func:`sigma_samples` and :func:`coverage`). Thresholds are those of
:mod:`armvision.tasks.robustness.plan`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from armvision.kinematics import twin
from armvision.tasks.metrics import joint_errors
from armvision.tasks.robustness.plan import (
    COVERAGE_SIGMAS,
    JOINT_FLOOR_M,
    SIGMAS,
    TARGET_FLOOR_M,
    TWIN_SEPARATION,
)
from armvision.tasks.target_task import IDENTITY_VISIBLE

Array = np.ndarray


@dataclass(frozen=True)
class JointOutcome:
    """One joint estimate against the truth (NaN errors when the estimator refused)."""

    ee_error_m: float
    q_error_rad: Array  # (J,) over the scored joints
    nearer_twin: bool | None  # None where q and its twin are too close to tell
    flagged: bool
    sigma_m: float
    lost: bool
    crashed: bool
    sigma_stated: bool = False  # the estimate carried a sigma (the seed's carry none)


@dataclass(frozen=True)
class TargetOutcome:
    """One target estimate against the truth (NaN where an object was not found)."""

    sphere_error_m: float
    box_error_m: float
    identity: bool | None  # None where either object is less than half visible
    sphere_flagged: bool
    box_flagged: bool
    sphere_sigma_m: float
    box_sigma_m: float
    crashed: bool
    sigma_stated: bool = False  # the estimate carried sigmas (the seed's carry none)


def _sigma(value: Any) -> float:
    return 0.0 if value is None else float(value)


def score_joints(est: Any, truth: Any, joints: Sequence[int], crashed: bool) -> JointOutcome:
    """Score a :class:`~armvision.vision.estimates.JointEstimate` (None: refused) at ``truth``."""
    idx = [j - 1 for j in joints]
    if est is None or not np.all(np.isfinite(est.ee_base)):
        return JointOutcome(
            np.nan, np.full(len(idx), np.nan), None, True, 0.0, lost=True, crashed=crashed
        )
    ee_error = float(np.linalg.norm(np.asarray(est.ee_base) - truth.joints_base[3]))
    q_est, q_true = np.asarray(est.q)[None, :], truth.q[None, :]
    error = joint_errors(q_est, q_true)[0]
    to_twin = joint_errors(q_est, twin(q_true))[0]
    apart = np.linalg.norm(joint_errors(twin(q_true), q_true)) >= TWIN_SEPARATION
    nearer_twin = bool(np.linalg.norm(to_twin) < np.linalg.norm(error)) if apart else None
    return JointOutcome(
        ee_error,
        error[idx],
        nearer_twin,
        bool(getattr(est, "flagged", False)),
        _sigma(getattr(est, "ee_sigma_m", None)),
        lost=False,
        crashed=False,
        sigma_stated=getattr(est, "ee_sigma_m", None) is not None,
    )


def score_targets(est: Any, truth: Any, visible: Array, crashed: bool) -> TargetOutcome:
    """Score a :class:`~armvision.vision.targets.TargetEstimate` (None: crashed).

    ``visible`` is the (2, 2) visible fraction of (sphere, box) in (camera 1, camera 2).
    """
    scored = bool(np.all(visible >= IDENTITY_VISIBLE))
    if est is None:
        return TargetOutcome(
            np.nan, np.nan, False if scored else None, True, True, 0.0, 0.0, crashed
        )
    t, b = est.target_base, est.box_base
    t_err = np.nan if t is None else float(np.linalg.norm(t - truth.target_base))
    b_err = np.nan if b is None else float(np.linalg.norm(b - truth.box_base))
    identity = None
    if scored:
        identity = bool(
            t is not None
            and b is not None
            and t_err < np.linalg.norm(t - truth.box_base)
            and b_err < np.linalg.norm(b - truth.target_base)
        )
    return TargetOutcome(
        t_err,
        b_err,
        identity,
        bool(getattr(est, "target_flagged", False) or getattr(est, "stale", False)) or t is None,
        bool(getattr(est, "box_flagged", False) or getattr(est, "stale", False)) or b is None,
        _sigma(getattr(est, "target_sigma_m", None)),
        _sigma(getattr(est, "box_sigma_m", None)),
        crashed,
        sigma_stated=getattr(est, "target_sigma_m", None) is not None,
    )


def _median_p95(values: Array) -> tuple[float | None, float | None]:
    v = values[np.isfinite(values)]
    if not v.size:
        return None, None
    return float(np.median(v)), float(np.percentile(v, 95))


def _silent(error: Array, flagged: Array, sigma: Array, floor: float) -> Array:
    with np.errstate(invalid="ignore"):
        return np.isfinite(error) & (error > np.maximum(floor, SIGMAS * sigma)) & ~flagged


def sigma_samples(outcomes: Sequence[Any], what: str) -> Array | None:
    """The unflagged estimates' ``(error, sigma)``, shape (n, 2), m; None: no sigma stated.

    ``what`` is ``"ee"`` (:class:`JointOutcome`), ``"sphere"`` or ``"box"``
    (:class:`TargetOutcome`). Only estimates with a finite error count (a refused frame
    or a lost object has none, and is flagged).
    """
    if not any(o.sigma_stated for o in outcomes):
        return None
    if what == "ee":
        rows = [(o.ee_error_m, o.sigma_m, o.flagged) for o in outcomes]
    elif what == "sphere":
        rows = [(o.sphere_error_m, o.sphere_sigma_m, o.sphere_flagged) for o in outcomes]
    elif what == "box":
        rows = [(o.box_error_m, o.box_sigma_m, o.box_flagged) for o in outcomes]
    else:
        raise ValueError(f"unknown estimate {what!r}; expected 'ee', 'sphere' or 'box'")
    picked = [
        (e, s)
        for (e, s, f), o in zip(rows, outcomes, strict=True)
        if o.sigma_stated and not f and np.isfinite(e)
    ]
    return np.array(picked, float).reshape(-1, 2)


def coverage(samples: Array | None) -> dict[str, Any]:
    """How well the stated sigmas describe the errors of ``samples`` (:func:`sigma_samples`).

    ``unflagged`` estimates, ``within_2sigma`` of them with error <= 2 sigma,
    ``coverage_2sigma`` their fraction, ``median_error_m``, ``median_sigma_m`` and
    ``sigma_over_error`` (median sigma / median error). None where nothing says (no
    sigma stated, no unflagged estimate, a zero median error).
    """
    if samples is None:
        return dict.fromkeys(
            (
                "unflagged",
                "within_2sigma",
                "coverage_2sigma",
                "median_error_m",
                "median_sigma_m",
                "sigma_over_error",
            )
        )
    error, sigma = samples[:, 0], samples[:, 1]
    n = len(samples)
    within = int(np.count_nonzero(error <= COVERAGE_SIGMAS * sigma))
    med_e = float(np.median(error)) if n else None
    med_s = float(np.median(sigma)) if n else None
    ratio = None
    if med_e is not None and med_s is not None and med_e > 0 and np.isfinite(med_s):
        ratio = med_s / med_e
    return {
        "unflagged": n,
        "within_2sigma": within,
        "coverage_2sigma": within / n if n else None,
        "median_error_m": med_e,
        "median_sigma_m": med_s if med_s is None or np.isfinite(med_s) else None,
        "sigma_over_error": ratio,
    }


def _coverage_keys(prefix: str, samples: Array | None) -> dict[str, Any]:
    c = coverage(samples)
    return {
        f"{prefix}_{k}": c[k]
        for k in ("unflagged", "within_2sigma", "coverage_2sigma", "sigma_over_error")
    }


def _all_coverage_keys(samples: dict[str, Array | None]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for prefix in ("ee", "sphere", "box"):
        out.update(_coverage_keys(prefix, samples.get(prefix)))
    return out


def joint_cell(outcomes: Sequence[JointOutcome], joints: Sequence[int]) -> dict[str, Any]:
    """The figures of one joint-estimator cell.

    ``ee_median_m``/``ee_p95_m`` over the estimates made (``lost`` counts the refused
    frames, ``crashes`` those where the estimator raised something other than "no
    robot"); ``joint_rmse_rad`` over every scored joint of every estimate; ``identity``
    the fraction of estimates nearer the true q than its twin (frames where the two are
    apart); ``fraction_flagged`` counts refused frames as flagged;
    ``ee_unflagged_median_m``/``ee_unflagged_p95_m`` over the unflagged estimates alone
    (None when every frame is flagged): what a user who heeds the flags is given;
    ``joint_max_rad`` the largest scored joint error of any estimate, flagged or not
    (task 2.1's figure, on the time faults' trajectory).
    """
    ee = np.array([o.ee_error_m for o in outcomes])
    q = np.array([o.q_error_rad for o in outcomes])
    flagged = np.array([o.flagged for o in outcomes])
    sigma = np.array([o.sigma_m for o in outcomes])
    twins = [o.nearer_twin for o in outcomes if o.nearer_twin is not None]
    silent = _silent(ee, flagged, sigma, JOINT_FLOOR_M)
    median, p95 = _median_p95(ee)
    unflagged_median, unflagged_p95 = _median_p95(ee[~flagged])
    finite = q[np.isfinite(q)]
    n = len(outcomes)
    return {
        "frames": n,
        "ee_median_m": median,
        "ee_p95_m": p95,
        "joint_rmse_rad": float(np.sqrt(np.mean(finite**2))) if finite.size else None,
        "joints": ",".join(f"q{j}" for j in joints),
        "sphere_median_m": None,
        "sphere_p95_m": None,
        "box_median_m": None,
        "box_p95_m": None,
        "identity": float(1.0 - np.mean(twins)) if twins else None,
        "fraction_flagged": float(flagged.mean()) if n else None,
        "silent_failures": int(silent.sum()),
        "silent_fraction": float(silent.mean()) if n else None,
        "lost": int(sum(o.lost for o in outcomes)),
        "crashes": int(sum(o.crashed for o in outcomes)),
        **_all_coverage_keys({"ee": sigma_samples(outcomes, "ee")}),
        "ee_unflagged_median_m": unflagged_median,
        "ee_unflagged_p95_m": unflagged_p95,
        "joint_max_rad": float(np.abs(finite).max()) if finite.size else None,
    }


def target_cell(outcomes: Sequence[TargetOutcome]) -> dict[str, Any]:
    """The figures of one target-detector cell.

    Sphere and box errors over the frames each was found (``lost``: frames the sphere
    was not); ``identity`` over frames where both are at least half visible in both
    views (the ``visible`` each outcome was scored with: under occluders, what they
    leave, :func:`~armvision.tasks.robustness.scenes.visible_under`; a frame missing
    either counts wrong); a frame is flagged when the sphere's
    estimate is (or it was not found), and silent when the sphere or the box is off by
    more than ``max(0.10 m, 3 sigma)`` unflagged.
    """
    t_err = np.array([o.sphere_error_m for o in outcomes])
    b_err = np.array([o.box_error_m for o in outcomes])
    t_flag = np.array([o.sphere_flagged for o in outcomes])
    b_flag = np.array([o.box_flagged for o in outcomes])
    silent = _silent(
        t_err, t_flag, np.array([o.sphere_sigma_m for o in outcomes]), TARGET_FLOOR_M
    ) | _silent(b_err, b_flag, np.array([o.box_sigma_m for o in outcomes]), TARGET_FLOOR_M)
    ids = [o.identity for o in outcomes if o.identity is not None]
    t_med, t_p95 = _median_p95(t_err)
    b_med, b_p95 = _median_p95(b_err)
    n = len(outcomes)
    return {
        "frames": n,
        "ee_median_m": None,
        "ee_p95_m": None,
        "joint_rmse_rad": None,
        "joints": "",
        "sphere_median_m": t_med,
        "sphere_p95_m": t_p95,
        "box_median_m": b_med,
        "box_p95_m": b_p95,
        "identity": float(np.mean(ids)) if ids else None,
        "fraction_flagged": float(t_flag.mean()) if n else None,
        "silent_failures": int(silent.sum()),
        "silent_fraction": float(silent.mean()) if n else None,
        "lost": int(np.count_nonzero(np.isnan(t_err))),
        "crashes": int(sum(o.crashed for o in outcomes)),
        **_all_coverage_keys(
            {"sphere": sigma_samples(outcomes, "sphere"), "box": sigma_samples(outcomes, "box")}
        ),
        "ee_unflagged_median_m": None,
        "ee_unflagged_p95_m": None,
        "joint_max_rad": None,
    }
