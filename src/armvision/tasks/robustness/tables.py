"""The robustness benchmark's tables: errors relative to clean, details, uncertainty.

ImageNet-C style relative errors and corruption errors (:func:`relative_errors`,
:func:`summary_table`), median / p95 and silent failures at a few severities
(:func:`detail_table`), and the pooled coverage of our estimators' sigmas
(:func:`uncertainty`, :func:`uncertainty_table`, :func:`uncertainty_line`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from armvision import corruptions
from armvision.tasks.robustness.plan import (
    CLEAN,
    CLEAN_SEQUENCE,
    COVERAGE_SIGMAS,
    ESTIMATORS,
    MAX_SIGMA_OVER_ERROR,
    METHODS,
    MIN_COVERAGE,
    SIGMA_KINDS,
    TABLE_SEVERITIES,
    TIME_FAMILIES,
)
from armvision.tasks.robustness.scoring import coverage

Array = np.ndarray

#: The error each estimator is judged by in the summary, and its name.
PRIMARY = {
    "colour_joints": ("ee_median_m", "EE median"),
    "targets": ("sphere_median_m", "sphere median"),
    "black_arm": ("ee_median_m", "EE median"),
}
PRIMARY_P95 = {"colour_joints": "ee_p95_m", "targets": "sphere_p95_m", "black_arm": "ee_p95_m"}


def _find(cells: list[dict], family: str, severity: int, estimator: str, method: str) -> dict:
    for c in cells:
        if (c["family"], c["severity"], c["estimator"], c["method"]) == (
            family,
            severity,
            estimator,
            method,
        ):
            return c
    raise KeyError((family, severity, estimator, method))


def _reference(family: str) -> str:
    return CLEAN_SEQUENCE if family in TIME_FAMILIES else CLEAN


def relative_errors(cells: list[dict], families: Sequence[str]) -> dict[str, dict[str, Any]]:
    """ImageNet-C style, per family and estimator: error relative to clean.

    ``{family: {"<estimator>_<method>": mean over severities of E_s / E_clean}}``, with E
    the estimator's :data:`PRIMARY` error; plus ``"<estimator>_ce"``: sum over severities
    of ours over sum of the seed's (ImageNet-C's corruption error, the seed baseline in
    AlexNet's place). None where an error is missing.
    """
    out: dict[str, dict[str, Any]] = {}
    for family in families:
        row: dict[str, Any] = {}
        for estimator in ESTIMATORS:
            key = PRIMARY[estimator][0]
            sums = {}
            for method in METHODS:
                clean = _find(cells, _reference(family), 0, estimator, method)[key]
                errors = [
                    _find(cells, family, s, estimator, method)[key] for s in corruptions.SEVERITIES
                ]
                ok = clean is not None and clean > 0 and all(e is not None for e in errors)
                row[f"{estimator}_{method}"] = (
                    float(np.mean([e / clean for e in errors])) if ok else None
                )
                sums[method] = sum(errors) if all(e is not None for e in errors) else None
            row[f"{estimator}_ce"] = (
                sums["ours"] / sums["seed"] if sums["ours"] is not None and sums["seed"] else None
            )
        out[family] = row
    return out


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, int):
        return str(value)
    if abs(value) >= 100:
        return f"{value:.0f}"
    return f"{value:.{digits}g}"


def summary_table(cells: list[dict], families: Sequence[str]) -> str:
    """Markdown: error relative to clean per family, ours and seed, every estimator."""
    rel = relative_errors(cells, families)
    head = ["family"]
    for estimator in ESTIMATORS:
        head += [f"{estimator} ours", f"{estimator} seed", f"{estimator} CE"]
    lines = [
        "| " + " | ".join(head) + " |",
        "|---|" + "---|" * (len(head) - 1),
    ]
    for family in families:
        row = rel[family]
        values = []
        for estimator in ESTIMATORS:
            values += [
                _fmt(row[f"{estimator}_ours"]),
                _fmt(row[f"{estimator}_seed"]),
                _fmt(row[f"{estimator}_ce"]),
            ]
        lines.append(f"| {family} | " + " | ".join(values) + " |")
    clean_row = []
    for estimator in ESTIMATORS:
        key = PRIMARY[estimator][0]
        clean_row += [_fmt(_find(cells, CLEAN, 0, estimator, m)[key]) + " m" for m in METHODS] + [
            ""
        ]
    lines.append("| clean error (single frames) | " + " | ".join(clean_row) + " |")
    lines += [
        "",
        "Each cell: the mean over severities 1-5 of the median error (EE for the joint "
        "estimators, the sphere's centre for the targets) divided by the same method's "
        "clean median (single frames; the trajectory with no fault for lag, repeat, "
        "blank). CE: the sum over severities of ours over the seed's (ImageNet-C's "
        "corruption error with the seed baseline as the reference; below 1 is better "
        "than the seed).",
    ]
    return "\n".join(lines) + "\n"


def detail_table(cells: list[dict], families: Sequence[str]) -> str:
    """Markdown: median / p95 (m) and silent failures at severities 1, 3 and 5."""
    head = ["family", "estimator", "method", "clean"] + [f"severity {s}" for s in TABLE_SEVERITIES]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---|" * (len(head) - 1)]

    def entry(c: dict) -> str:
        med, p95 = PRIMARY[c["estimator"]][0], PRIMARY_P95[c["estimator"]]
        return f"{_fmt(c[med])} / {_fmt(c[p95])} / {c['silent_failures']} of {c['frames']}"

    for family in families:
        for estimator in ESTIMATORS:
            for method in METHODS:
                clean = _find(cells, _reference(family), 0, estimator, method)
                row = [family, estimator, method, entry(clean)]
                row += [entry(_find(cells, family, s, estimator, method)) for s in TABLE_SEVERITIES]
                lines.append("| " + " | ".join(row) + " |")
    lines += [
        "",
        "Each entry: median / p95 error (m; EE for the joint estimators, sphere centre for "
        "the targets) / silent failures of frames. Clean: single frames for the image "
        "families, the trajectory with no fault for lag, repeat and blank.",
    ]
    return "\n".join(lines) + "\n"


def uncertainty(sigma: dict[str, dict[str, list[Array]]], families: Sequence[str]) -> dict:
    """Pooled :func:`coverage` of our estimators, per family and over the whole benchmark.

    ``sigma`` is :attr:`~armvision.tasks.robustness.cells._Clock.sigma` (family -> kind
    -> arrays of (error, sigma)); ``families`` the order to report them in (the clean
    references included). Returns
    ``{"bar": ..., "families": {family: {kind: coverage}}, "overall": {kind: coverage}}``
    with the kinds of :data:`SIGMA_KINDS`; a kind no cell of a family stated a sigma
    for is left out of that family.
    """
    pooled: dict[str, list[Array]] = {kind: [] for kind in SIGMA_KINDS}
    per_family: dict[str, dict[str, Any]] = {}
    for family in families:
        row = {}
        for kind in SIGMA_KINDS:
            parts = sigma.get(family, {}).get(kind)
            if not parts:
                continue
            row[kind] = coverage(np.vstack(parts))
            pooled[kind] += parts
        per_family[family] = row
    overall = {kind: coverage(np.vstack(parts)) for kind, parts in pooled.items() if parts}
    return {
        "bar": {
            "sigmas": COVERAGE_SIGMAS,
            "min_coverage": MIN_COVERAGE,
            "max_sigma_over_error": MAX_SIGMA_OVER_ERROR,
        },
        "families": per_family,
        "overall": overall,
    }


def _percent(value: Any) -> str:
    return "n/a" if value is None else f"{100 * value:.1f} %"


def uncertainty_table(summary: dict) -> str:
    """Markdown: per family and overall, each estimate's coverage, sigma/error and count."""
    kinds = list(SIGMA_KINDS)
    head = ["family", *kinds]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---|" * len(kinds)]

    def entry(c: dict | None) -> str:
        if c is None:
            return ""
        if not c["unflagged"]:
            return "none unflagged"
        ratio = _fmt(c["sigma_over_error"])
        return f"{_percent(c['coverage_2sigma'])} / {ratio} / {c['unflagged']}"

    rows = [*summary["families"].items(), ("**overall**", summary["overall"])]
    for family, row in rows:
        lines.append(f"| {family} | " + " | ".join(entry(row.get(k)) for k in kinds) + " |")
    bar = summary["bar"]
    lines += [
        "",
        f"Each entry, over our estimators' unflagged estimates (every severity and mode "
        f"of the family pooled): the fraction whose true error is within "
        f"{bar['sigmas']:g} sigma / median sigma over median error / how many. The bar "
        f"(issue 14): {100 * bar['min_coverage']:.0f} % or more within "
        f"{bar['sigmas']:g} sigma, and sigma over error {bar['max_sigma_over_error']:g} "
        f"or less.",
    ]
    return "\n".join(lines) + "\n"


def uncertainty_line(summary: dict) -> str:
    """One sentence of the overall figures, for the report's description."""
    parts = [
        f"{kind.replace('_', ' ').replace(' ee', ' EE')} {_percent(c['coverage_2sigma'])} "
        f"within 2 sigma, "
        f"sigma/error {_fmt(c['sigma_over_error'])} ({c['unflagged']} estimates)"
        for kind, c in summary["overall"].items()
    ]
    if not parts:
        return ""
    return (
        "Uncertainty (our unflagged estimates over the whole benchmark, "
        "`uncertainty.md`): " + "; ".join(parts) + "."
    )
