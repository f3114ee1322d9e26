"""``benchmarks/robustness_bars.py``: each bar of issue 14 judged on a metrics.json."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "robustness_bars.py"


def cell(family, severity, estimator, **figures):
    base = {
        "family": family,
        "severity": severity,
        "estimator": estimator,
        "method": "ours",
        "mode": "single_frame",
        "frames": 6,
        "ee_median_m": 0.004,
        "ee_p95_m": 0.008,
        "sphere_median_m": None,
        "identity": 1.0,
        "fraction_flagged": 0.0,
        "silent_failures": 0,
        "crashes": 0,
        "ee_unflagged": 6,
        "ee_unflagged_median_m": 0.004,
    }
    return {**base, **figures}


METRICS = {
    "cells": [
        cell("gaussian_noise", 1, "colour_joints"),
        cell("jpeg", 3, "colour_joints", ee_p95_m=0.031),  # p95 over 30 mm: missed
        # Severity 5, median 0.5 m: met when the unflagged ones are accurate, not else.
        cell("contrast", 5, "colour_joints", ee_median_m=0.5, fraction_flagged=0.75),
        cell("colour_cast", 4, "colour_joints", ee_median_m=0.05, ee_unflagged_median_m=0.2),
        cell("motion_blur", 2, "black_arm", ee_median_m=0.025),  # over 20 mm: missed
        cell("defocus_blur", 3, "black_arm", ee_median_m=0.019),
        cell("pixelate", 2, "targets", sphere_median_m=0.01, identity=0.95),  # identity
        cell("gaussian_noise", 4, "targets", crashes=1),  # a crash: no silent failure, missed
        # Time faults: not pixel families; their own bars.
        cell("lag", 3, "colour_joints", mode="sequence", ee_median_m=0.3, joint_max_rad=0.04),
        cell("lag", 2, "black_arm", mode="sequence", joint_max_rad=0.06),  # over 0.05 rad
        cell("lag", 1, "targets", mode="sequence", sphere_median_m=0.02),
        cell("lag", 4, "targets", mode="sequence", sphere_median_m=0.04),  # beyond the bar
        cell("blank", 2, "black_arm", mode="sequence", silent_failures=1, fraction_flagged=0.2),
        cell("repeat", 3, "targets", mode="sequence", fraction_flagged=0.25, crashes=0),
        cell("camera_pose", 3, "colour_joints", mode="nominal_assumed", silent_failures=2),
        {**cell("jpeg", 3, "colour_joints", ee_median_m=0.9, silent_failures=5), "method": "seed"},
    ],
    "fault_period_frames": 10,
    "uncertainty": {
        "overall": {
            "colour_joints_ee": {
                "unflagged": 10,
                "within_2sigma": 8,
                "coverage_2sigma": 0.8,
                "median_error_m": 0.004,
                "median_sigma_m": 0.005,
                "sigma_over_error": 1.25,
            }
        }
    },
}


def run(tmp_path, metrics):
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps(metrics))
    out = tmp_path / "bars.json"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), str(path), "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    return done, out


def test_each_bar_reports_the_cells_that_miss_it(tmp_path):
    done, out = run(tmp_path, METRICS)
    assert done.returncode == 0, done.stderr
    verdicts = dict(line.split(": ", 1) for line in done.stdout.splitlines()[-8:])
    assert verdicts == {
        # the blank cell and the crash; not the seed's, not issue 15's
        "silent_failures": "missed (2 of 14 cells)",
        "colour_joints_severity_1_3": "missed (1 of 2 cells)",
        "colour_joints_severity_4_5": "missed (1 of 2 cells)",
        "targets_severity_1_3": "missed (1 of 1 cells)",
        "black_arm_severity_1_3": "missed (1 of 2 cells)",
        "uncertainty": "missed (1 of 1 cells)",
        "lag_1_3": "missed (1 of 3 cells)",  # the black arm's 0.06 rad
        "repeat_blank": "missed (1 of 2 cells)",  # repeat 3: 25 % flagged of 30 % stale
    }
    bars = json.loads(out.read_text())["bars"]
    high = {tuple(row[:2]): row[-1] for row in bars["colour_joints_severity_4_5"]["cells"]}
    assert high == {("contrast", 5): "met", ("colour_cast", 4): "missed"}
    low = {tuple(row[:2]): row[-1] for row in bars["colour_joints_severity_1_3"]["cells"]}
    assert low == {("gaussian_noise", 1): "met", ("jpeg", 3): "missed"}
    assert "camera_pose, nominal_assumed" in done.stdout


def test_a_run_without_the_unflagged_median_is_undecided_not_met(tmp_path):
    old = [dict(c) for c in METRICS["cells"]]
    for c in old:
        c.pop("ee_unflagged_median_m")
    done, _ = run(tmp_path, {**METRICS, "cells": old})
    assert "colour_joints_severity_4_5: undecided (2 of 2 cells)" in done.stdout
    old = [{k: v for k, v in c.items() if k != "joint_max_rad"} for c in METRICS["cells"]]
    done, _ = run(tmp_path, {**METRICS, "cells": old})
    assert "lag_1_3: missed (1 of 3 cells)" not in done.stdout  # cannot tell, so not met
    assert "lag_1_3: undecided (2 of 3 cells)" in done.stdout


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    for text in ("not json", json.dumps({"no": "cells"})):
        path = tmp_path / "m.json"
        path.write_text(text)
        done = subprocess.run(
            [sys.executable, str(SCRIPT), str(path)], capture_output=True, text=True, timeout=120
        )
        assert done.returncode == 2
        assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr
