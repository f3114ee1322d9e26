"""Which of issue 14's bars a robustness run meets, cell by cell.

    python benchmarks/robustness_bars.py RUN/robustness/metrics.json [--json OUT]

Reads the ``metrics.json`` of ``armvision run --tasks robustness`` and prints, for each
bar that it can decide, every cell with its figures and whether it meets the bar, then
one line per bar: ``met`` or ``missed (k of n cells)`` (``undecided`` where the file
lacks a figure the bar needs, e.g. a run from before ``ee_unflagged_median_m``). Our
method's cells only (the seed team's is the baseline, not held to the bars).

The bars (issue 14, "What it must reach"); pixel families are the image families of
:data:`armvision.tasks.robustness.plan.IMAGE_FAMILIES` (not the time faults, not the
moved cameras):

- silent failures 0 in every cell (camera_pose's ``nominal_assumed`` cells, issue 15's,
  are listed apart and not judged);
- colour joints, pixel families, severity 1-3: EE median <= 10 mm and p95 <= 30 mm;
- colour joints, pixel families, severity 4-5: EE median <= 30 mm, or flagged: the
  unflagged estimates' median (``ee_unflagged_median_m``) <= 30 mm, or none unflagged;
- targets, pixel families, severity 1-3: sphere median <= 20 mm and identity >= 99 %;
- black arm, pixel families, severity 1-3: EE median <= 20 mm;
- uncertainty over the benchmark (``uncertainty.overall``): of the unflagged estimates
  at least 90 % within 2 sigma, and the median sigma at most 3x the median error;
- camera 2 one to three frames behind (``lag`` 1-3, task 2.1's moving trajectory): joint
  max error (``joint_max_rad``, every estimate) <= 0.05 rad for both joint estimators,
  sphere median <= 30 mm;
- repeated or blank frames (``repeat``, ``blank``, every severity: k of every
  ``fault_period_frames``): no crash, and at least that share of the estimates flagged
  (the stale ones). Task 3.2's closed loop under them is
  ``benchmarks/closed_loop_faults.py``'s, not this file's.

Bad input (no file, not JSON, no ``cells``) is a one-line message and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from _table import print_table, save_json

from armvision.tasks.robustness.plan import IMAGE_FAMILIES

MM = 1e3
MET, MISSED, UNDECIDED = "met", "missed", "undecided"


@dataclass
class Bar:
    """One bar: its name, what it asks, and every cell judged against it."""

    name: str
    asks: str
    header: list[str]
    rows: list[list[Any]] = field(default_factory=list)
    verdicts: list[str] = field(default_factory=list)

    def add(self, row: list[Any], verdict: str) -> None:
        self.rows.append([*row, verdict])
        self.verdicts.append(verdict)

    @property
    def verdict(self) -> str:
        """``met``, ``missed (k of n cells)``, or ``undecided (k of n cells)``."""
        n = len(self.verdicts)
        missed = self.verdicts.count(MISSED)
        undecided = self.verdicts.count(UNDECIDED)
        if missed:
            return f"{MISSED} ({missed} of {n} cells)"
        if undecided:
            return f"{UNDECIDED} ({undecided} of {n} cells)"
        return f"{MET} ({n} cells)" if n else f"{UNDECIDED} (no cells)"


def _mm(value: Any) -> Any:
    return "-" if value is None else round(MM * float(value), 1)


def _le(value: Any, limit: float) -> bool | None:
    return None if value is None else float(value) <= limit


def _judge(*tests: bool | None) -> str:
    """MISSED when any test fails, UNDECIDED when any cannot be told, else MET."""
    if any(t is False for t in tests):
        return MISSED
    if any(t is None for t in tests):
        return UNDECIDED
    return MET


def _ours(
    cells: list[dict],
    estimator: str | None,
    severities: tuple[int, ...],
    families: tuple[str, ...] = IMAGE_FAMILIES,
    mode: str = "single_frame",
) -> list[dict]:
    """Our cells of one estimator (None: every one) in ``families`` at ``severities``."""
    return [
        c
        for c in cells
        if c.get("method") == "ours"
        and (estimator is None or c.get("estimator") == estimator)
        and c.get("family") in families
        and c.get("severity") in severities
        and c.get("mode", "single_frame") == mode
    ]


def _key(cell: dict) -> list[Any]:
    return [cell["family"], cell["severity"]]


def check_bars(metrics: dict[str, Any]) -> tuple[list[Bar], list[dict]]:
    """Every bar judged on ``metrics`` (a robustness ``metrics.json``), and the cells of
    camera_pose's ``nominal_assumed`` mode (issue 15's, not judged)."""
    cells = metrics["cells"]
    bars = []

    silent = Bar(
        "silent_failures",
        "silent failures 0 and no crash in every cell (ours)",
        ["family", "sev", "estimator", "mode", "frames", "silent", "crashes", "flagged"],
    )
    issue15 = []
    for c in cells:
        if c.get("method") != "ours":
            continue
        if c.get("family") == "camera_pose" and c.get("mode") == "nominal_assumed":
            issue15.append(c)
            continue
        silent.add(
            [
                c["family"],
                c["severity"],
                c["estimator"],
                c.get("mode"),
                c.get("frames"),
                c.get("silent_failures"),
                c.get("crashes"),
                c.get("fraction_flagged"),
            ],
            _judge(
                None if c.get("silent_failures") is None else c["silent_failures"] == 0,
                None if c.get("crashes") is None else c["crashes"] == 0,
            ),
        )
    bars.append(silent)

    low = Bar(
        "colour_joints_severity_1_3",
        "colour joints, pixel families, severity <= 3: EE median <= 10 mm, p95 <= 30 mm",
        ["family", "sev", "median mm", "p95 mm", "flagged"],
    )
    for c in _ours(cells, "colour_joints", (1, 2, 3)):
        low.add(
            [*_key(c), _mm(c["ee_median_m"]), _mm(c["ee_p95_m"]), c["fraction_flagged"]],
            _judge(_le(c["ee_median_m"], 0.010), _le(c["ee_p95_m"], 0.030)),
        )
    bars.append(low)

    high = Bar(
        "colour_joints_severity_4_5",
        "colour joints, pixel families, severity 4-5: EE median <= 30 mm, or flagged "
        "(unflagged median <= 30 mm, or none unflagged)",
        ["family", "sev", "median mm", "flagged", "unflagged", "unflagged median mm"],
    )
    for c in _ours(cells, "colour_joints", (4, 5)):
        unflagged_median = c.get("ee_unflagged_median_m")
        if _le(c["ee_median_m"], 0.030):
            verdict = MET
        elif c.get("fraction_flagged") == 1.0:
            verdict = MET  # every estimate flagged (or refused)
        elif "ee_unflagged_median_m" not in c:
            verdict = UNDECIDED  # a run from before the key: rerun to decide
        else:
            verdict = _judge(True if unflagged_median is None else unflagged_median <= 0.030)
        high.add(
            [
                *_key(c),
                _mm(c["ee_median_m"]),
                c["fraction_flagged"],
                c.get("ee_unflagged"),
                _mm(unflagged_median) if "ee_unflagged_median_m" in c else "not in file",
            ],
            verdict,
        )
    bars.append(high)

    targets = Bar(
        "targets_severity_1_3",
        "targets, pixel families, severity <= 3: sphere median <= 20 mm, identity >= 99 %",
        ["family", "sev", "sphere median mm", "identity", "flagged"],
    )
    for c in _ours(cells, "targets", (1, 2, 3)):
        targets.add(
            [*_key(c), _mm(c["sphere_median_m"]), c["identity"], c["fraction_flagged"]],
            _judge(
                _le(c["sphere_median_m"], 0.020),
                None if c["identity"] is None else c["identity"] >= 0.99,
            ),
        )
    bars.append(targets)

    black = Bar(
        "black_arm_severity_1_3",
        "black arm, pixel families, severity <= 3: EE median <= 20 mm",
        ["family", "sev", "median mm", "p95 mm", "flagged"],
    )
    for c in _ours(cells, "black_arm", (1, 2, 3)):
        black.add(
            [*_key(c), _mm(c["ee_median_m"]), _mm(c["ee_p95_m"]), c["fraction_flagged"]],
            _judge(_le(c["ee_median_m"], 0.020)),
        )
    bars.append(black)

    sigma = Bar(
        "uncertainty",
        "over the benchmark: unflagged within 2 sigma >= 90 %, median sigma <= 3x median error",
        ["estimate", "unflagged", "within 2 sigma", "median error mm", "median sigma mm", "ratio"],
    )
    overall = metrics.get("uncertainty", {}).get("overall", {})
    for kind, u in overall.items():
        coverage, ratio = u.get("coverage_2sigma"), u.get("sigma_over_error")
        sigma.add(
            [
                kind,
                u.get("unflagged"),
                coverage,
                _mm(u.get("median_error_m")),
                _mm(u.get("median_sigma_m")),
                ratio,
            ],
            _judge(
                None if coverage is None else coverage >= 0.90,
                None if ratio is None else ratio <= 3.0,
            ),
        )
    bars.append(sigma)

    def sequences(family: str, severities: tuple[int, ...]) -> list[dict]:
        return _ours(cells, None, severities, (family,), "sequence")

    lag = Bar(
        "lag_1_3",
        "camera 2 1-3 frames behind: joint max <= 0.05 rad, sphere median <= 30 mm",
        ["family", "sev", "estimator", "joint max rad", "sphere median mm", "flagged"],
    )
    for c in sequences("lag", (1, 2, 3)):
        if c["estimator"] == "targets":
            verdict = _judge(_le(c["sphere_median_m"], 0.030))
        else:  # a run from before joint_max_rad cannot tell
            verdict = _judge(_le(c.get("joint_max_rad"), 0.05))
        lag.add(
            [
                *_key(c),
                c["estimator"],
                c.get("joint_max_rad", "not in file"),
                _mm(c.get("sphere_median_m")),
                c.get("fraction_flagged"),
            ],
            verdict,
        )
    bars.append(lag)

    period = metrics.get("fault_period_frames")
    stale = Bar(
        "repeat_blank",
        "repeated or blank frames (k of every fault period): no crash, at least k / period "
        "of the estimates flagged",
        ["family", "sev", "estimator", "crashes", "flagged", "faulty share"],
    )
    for family in ("repeat", "blank"):
        for c in sequences(family, (1, 2, 3, 4, 5)):
            share = None if not period else c["severity"] / period
            flagged = c.get("fraction_flagged")
            stale.add(
                [*_key(c), c["estimator"], c.get("crashes"), flagged, share],
                _judge(
                    None if c.get("crashes") is None else c["crashes"] == 0,
                    None if share is None or flagged is None else flagged >= share - 1e-9,
                ),
            )
    bars.append(stale)
    return bars, issue15


def _load(path: str) -> dict[str, Any]:
    try:
        metrics = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise SystemExit(f"{path}: no such file (give a robustness run's metrics.json)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise SystemExit(f"{path}: not a JSON file ({error})") from None
    if not isinstance(metrics, dict) or not isinstance(metrics.get("cells"), list):
        raise SystemExit(
            f"{path}: no 'cells' list: not the robustness benchmark's metrics.json "
            "(armvision run --tasks robustness writes it as robustness/metrics.json)"
        )
    return metrics


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("metrics", help="a robustness run's metrics.json")
    parser.add_argument("--json", help="also write the bars and their cells here")
    args = parser.parse_args(argv)
    try:
        metrics = _load(args.metrics)
        bars, issue15 = check_bars(metrics)
    except SystemExit as error:
        print(f"robustness_bars: {error}", file=sys.stderr)
        return 2
    except (KeyError, TypeError, ValueError) as error:
        print(
            f"robustness_bars: {args.metrics}: a cell lacks or mangles {error} "
            "(not the robustness benchmark's metrics.json?)",
            file=sys.stderr,
        )
        return 2
    for bar in bars:
        print_table(f"{bar.name}: {bar.asks}", [*bar.header, "verdict"], bar.rows)
    if issue15:
        print_table(
            "camera_pose, nominal_assumed (issue 15's, not judged here)",
            ["sev", "estimator", "frames", "median mm", "p95 mm", "flagged", "silent"],
            [
                [
                    c["severity"],
                    c["estimator"],
                    c["frames"],
                    _mm(c["ee_median_m"]),
                    _mm(c["ee_p95_m"]),
                    c["fraction_flagged"],
                    c["silent_failures"],
                ]
                for c in issue15
            ],
        )
    print()
    for bar in bars:
        print(f"{bar.name}: {bar.verdict}")
    save_json(
        args.json,
        {
            "bars": {
                bar.name: {
                    "asks": bar.asks,
                    "verdict": bar.verdict,
                    "columns": [*bar.header, "verdict"],
                    "cells": bar.rows,
                }
                for bar in bars
            },
            "camera_pose_nominal_assumed": issue15,
        },
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
