"""A sweep's figures: per task, metric and method, the spread over seeds.

The interval is the 95 % Student-t confidence interval of the mean over seeds,
``mean +- t(0.975, n - 1) * s / sqrt(n)`` with ``s`` the sample standard deviation
(``ddof=1``): the seeds are independent draws of the task's random configurations and
placements, and the interval says where the mean over all seeds would lie. With one seed
there is no interval (None).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

#: How the interval is computed, as ``summary.json`` and the report state it.
INTERVAL = (
    "95 % Student-t confidence interval of the mean over seeds: "
    "mean +- t(0.975, n-1) * std / sqrt(n), std the sample standard deviation (ddof 1)"
)


def flatten(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, float]:
    """Numeric leaves of a nested metrics dict as ``{"q2 rmse": 0.003, ...}``.

    Booleans become 0/1; None, strings and lists are left out.
    """
    out: dict[str, float] = {}
    for key, value in metrics.items():
        name = f"{prefix} {key}".strip()
        if isinstance(value, Mapping):
            out.update(flatten(value, name))
        elif isinstance(value, bool):
            out[name] = float(value)
        elif isinstance(value, int | float):
            out[name] = float(value)
    return out


def method_values(
    metrics: Mapping[str, Any], methods: Sequence[str]
) -> dict[str, dict[str, float]]:
    """``{method: {metric: value}}`` of one unit's metrics (the task's ``metrics.json``)."""
    return {
        m: flatten(metrics.get(m) or {}) for m in methods if isinstance(metrics.get(m), Mapping)
    }


def spread(values: Iterable[float], level: float = 0.95) -> dict[str, Any]:
    """Mean, sample standard deviation and the Student-t interval of the mean.

    Parameters
    ----------
    values : iterable of float
        One value per seed; NaN are left out (``n`` counts the rest).
    level : float
        Confidence level (0.95).

    Returns
    -------
    dict
        ``n``, ``mean``, ``std`` (ddof 1; None for n < 2), ``ci95`` ([low, high]; None
        for n < 2), ``min``, ``max``. All None when no value is finite.
    """
    a = np.asarray([v for v in values if v is not None], dtype=float)
    a = a[np.isfinite(a)]
    n = int(a.size)
    if n == 0:
        return {"n": 0, "mean": None, "std": None, "ci95": None, "min": None, "max": None}
    if a.min() == a.max():  # the same at every seed: exactly no spread
        mean, std = float(a[0]), (0.0 if n > 1 else None)
    else:
        mean, std = float(a.mean()), float(a.std(ddof=1))
    interval = None
    if std is not None:
        from scipy import stats as scipy_stats  # the cluster extra's (require_ray checks it)

        half = float(scipy_stats.t.ppf(0.5 + level / 2, n - 1)) * std / math.sqrt(n)
        interval = [mean - half, mean + half]
    return {
        "n": n,
        "mean": mean,
        "std": std,
        "ci95": interval,
        "min": float(a.min()),
        "max": float(a.max()),
    }


def aggregate(
    records: Iterable[Mapping[str, Any]], methods: Sequence[str]
) -> dict[str, dict[str, dict[str, dict[str, dict[str, Any]]]]]:
    """Pool unit records into ``{task: {condition: {metric: {method: spread}}}}``.

    Seeds are pooled in seed order, so the figures do not depend on the order in which
    units finished. Metrics keep the order the task reports them in.
    """
    by_group: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for record in sorted(records, key=lambda r: (r["task"], r["condition"], r["seed"])):
        by_group.setdefault((record["task"], record["condition"]), []).append(record)
    out: dict[str, dict[str, dict[str, dict[str, dict[str, Any]]]]] = {}
    for (task, condition), group in by_group.items():
        values = [method_values(r["metrics"], methods) for r in group]
        names: dict[str, None] = {}
        for unit in values:
            for method in methods:
                names.update(dict.fromkeys(unit.get(method, {})))
        table: dict[str, dict[str, dict[str, Any]]] = {}
        for name in names:
            table[name] = {
                method: spread(u[method][name] for u in values if name in u.get(method, {}))
                for method in methods
                if any(name in u.get(method, {}) for u in values)
            }
        out.setdefault(task, {})[condition] = table
    return out
