"""How the report names and prints a figure: titles, labels, units and rounding.

The methods' column titles, the metrics' labels, their units and their rounding, one
source for both reports (the run's, :mod:`armvision.report.page`, and the sweep's,
:mod:`armvision.report.sweep_page`) and for the tables built from a task's metrics
(:mod:`armvision.report.tables`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

#: The methods a task's metrics compare, in the order the report's columns show them.
METHODS = {
    "ours": "armvision",
    "ours_without_null_space": "armvision without null space",
    "seed": "seed team's method",
}

#: The key of a task's metrics that says which plug-in methods ran (`--method`) and how
#: they failed; each plug-in's figures are keyed by its NAME beside ``ours`` and ``seed``.
PLUGINS = "plugins"


def methods_of(metrics: Mapping[str, Any]) -> dict[str, str]:
    """The methods of a task's metrics (or a summary) and their column titles.

    :data:`METHODS`, then each plug-in of ``metrics["plugins"]``, titled by its NAME.
    """
    plugins = metrics.get(PLUGINS)
    names = list(plugins) if isinstance(plugins, Mapping) else []
    return {**METHODS, **{name: f"{name} (plug-in)" for name in names if name not in METHODS}}


#: Human labels of the metrics' keys (metrics.json keeps its keys; see :func:`label`).
LABELS = {
    "rmse": "RMSE",
    "rms": "RMS",
    "max": "max",
    "mean": "mean",
    "p95": "95th percentile",
    "target": "sphere centre",
    "box": "box centre",
    "identity_accuracy": "sphere and box told apart",
    "lost_frames": "frames with the sphere lost",
    "target_identity_accuracy": "sphere told from the box (the sphere alone)",
    "no_answer_frames": "frames the seed's code answers nothing for",
    "min_clearance": "least clearance to the box",
    "max_distance_settled": "largest distance to the sphere once settled",
    "frames": "frames",
    "duration_s": "duration",
    "frame_rate_hz": "frame rate",
    "light_sweep": "light sweep",
    "variant": "arm",
    "held_frames": "frames an angle was held (the images did not determine it)",
    "twin_flips": "frames estimated as the twin configuration",
    "hidden_frames": "frames a joint sphere was hidden",
    "one_view": "in one view",
    "both_views": "in both views",
    "configs": "configurations",
    "count": "number of configurations",
    "clipped": "clipped to the joint limits",
    "excerpt": "the excerpt's own table",
    "reported_mean": "reported mean",
    "window_s": "scored window",
    "reach_bound": "reach bound (the least any controller can do)",
    "unreachable_fraction": "sphere out of reach",
    "target_lost_frames": "frames with the sphere lost",
    "converged_s": "converged after",
    "excess": "beyond the reach bound",
    "reachable_only": "while the sphere is in reach",
    "estimated_ee_error": "end-effector estimate error",
    "estimated_target_error": "sphere estimate error",
    "required_clearance_m": "required clearance",
    "ratio_to_without_null_space": "ratio to without null space",
    "box_in_the_way": "box in the way",
    "box_in_the_way_setup": "box in the way: set-up",
    "target_base": "sphere",
    "box_base": "box",
    # summary.json's headline keys
    "max_error_rad": "largest error, any joint",
    "target_max_m": "sphere centre max",
    "ee_distance_mean_m": "end effector, FK against vision: mean",
    "ee_distance_max_m": "end effector, FK against vision: max",
    "ee_to_sphere_rms_m": "end effector to sphere: RMS",
    "ee_to_sphere_max_m": "end effector to sphere: max",
    "excess_rms_m": "beyond the reach bound: RMS",
    "reach_bound_rms_m": "reach bound RMS (the least any controller can do)",
    "min_clearance_m": "least clearance to the box",
    "failed_frames": "frames the plug-in failed on",
    "raised": "raised",
    "not_finite": "answered NaN or inf",
    "wrong_shape": "answered the wrong shape",
    "timeout": "timed out",
    "total": "in all",
    "first_failure": "first failure",
    "factory": "factory",
    PLUGINS: "plug-in methods",
    **METHODS,
}

_UNIT_SUFFIXES = (("_rad", "rad"), ("_m", "m"), ("_s", "s"), ("_hz", "Hz"))
#: The joints' keys: a figure under one of them is an angle.
ANGLES = ("q1", "q2", "q3", "q4")
_LENGTHS = (
    "target",
    "box",
    "mean",
    "max",
    "rms",
    "min_clearance",
    "max_distance_settled",
    "target_base",
    "box_base",
    "reported_mean",
)
_FRACTIONS = ("identity_accuracy", "target_identity_accuracy", "unreachable_fraction")


def label(key: str) -> str:
    """A metric key as the report names it: ``"q2_rmse_rad"`` -> ``"q2 RMSE"``."""
    if key in LABELS:
        return LABELS[key]
    for suffix, _ in _UNIT_SUFFIXES:
        if key.endswith(suffix) and len(key) > len(suffix):
            key = key[: -len(suffix)]
            break
    return " ".join(LABELS.get(word, word) for word in key.split("_"))


def unit_of(path: tuple[str, ...]) -> str:
    """The unit of the figure at ``path`` of keys: "m", "rad", "s", "Hz", "%" or ""."""
    if any(part.startswith("ratio") for part in path):
        return ""
    if any(part in ANGLES for part in path):  # "q2 max": an angle's max
        return "rad"
    for part in reversed(path):
        if part in _FRACTIONS:
            return "%"
        for suffix, unit in _UNIT_SUFFIXES:
            if part.endswith(suffix):
                return unit
        if part in _LENGTHS:
            return "m"
    return ""


def _number(value: float, unit: str) -> tuple[str, str]:
    """``value`` rounded for its unit, and the unit it is shown in."""
    if unit == "m" and abs(value) < 0.1:
        return f"{value * 1000:.3g}", "mm"
    if unit == "%":
        return f"{value * 100:.3g}", "%"
    if unit == "Hz":
        return f"{value:g}", unit
    return f"{value:.3g}" if unit else f"{value:.4g}", unit


def format_value(value: Any, unit: str = "") -> str:
    """A figure as the tables print it: rounded by its unit, with the unit.

    Lengths under 0.1 m in mm and others in m, to 3 significant digits; angles in rad
    and times in s to 3; fractions in %; counts as they are; lists as ``(a, b) unit``.
    """
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text, shown = _number(value, unit)
        return f"{text} {shown}" if shown else text
    if isinstance(value, list | tuple) and all(isinstance(v, int | float) for v in value):
        if unit == "m":  # coordinates: all in m
            parts, shown = [f"{v:.3g}" for v in value], "m"
        else:
            parts, shown = [_number(float(v), unit)[0] for v in value], _number(1.0, unit)[1]
        return "(" + ", ".join(parts) + ")" + (f" {shown}" if shown else "")
    return str(value)


def format_number(value: Any) -> str:
    """A metric as the report prints it (4 significant digits; integers as they are)."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "n/a"
        return f"{value:.4g}"
    return str(value)
