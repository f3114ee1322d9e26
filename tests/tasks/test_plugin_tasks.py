"""Plug-in methods in the tasks: beside ours and the seed's, keyed by NAME, failures counted."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import armvision
from armvision.cli import main
from armvision.plugins import methods_from_args
from armvision.tasks.runner import run, run_alone

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "tests" / "_plugins.py"
EXAMPLES = ROOT / "examples"


def spec(name, attribute):
    return f"{name}={FIXTURES}:{attribute}"


def without_failures(block):
    return {k: v for k, v in block.items() if k != "failed_frames"}


def failure_column(out, task, name):
    with open(out / task / "series.csv") as f:
        return [float(row[f"{name}_failure"]) for row in csv.DictReader(f)]


@pytest.fixture(scope="module")
def plain_21():
    """Task 2.1 without plug-ins, 6 frames."""
    return run_alone("2.1", duration=0.2).metrics


def test_our_estimator_as_a_plugin_gives_our_figures(plain_21):
    metrics = armvision.evaluate(
        "mine=armvision.vision.joints:JointEstimator", tasks="2.1", duration=0.2
    )["2.1"]
    assert without_failures(metrics["mine"]) == metrics["ours"] == plain_21["ours"]
    assert metrics["mine"]["failed_frames"]["total"] == 0
    assert metrics["twin_flips"]["mine"] == metrics["twin_flips"]["ours"]
    assert metrics["seed"] == plain_21["seed"]
    assert metrics["plugins"]["mine"]["factory"] == "joints armvision.vision.joints:JointEstimator"


def test_a_black_arm_plugin_runs_on_4_3_and_our_black_estimator_gives_our_figures():
    metrics = armvision.evaluate(spec("black", "ours_black"), duration=0.1)
    assert list(metrics) == ["4.3"]  # it declares the black arm only
    assert without_failures(metrics["4.3"]["black"]) == metrics["4.3"]["ours"]


@pytest.mark.slow
def test_a_misbehaving_plugin_is_counted_frame_by_frame_and_changes_nothing_else(
    tmp_path, plain_21
):
    out = tmp_path / "results"
    run(
        ["2.1"], out, duration=0.2, methods=methods_from_args([spec("flaky", "Flaky")]), stream=None
    )
    metrics = json.loads((out / "2.1" / "metrics.json").read_text())
    for key in ("ours", "seed", "hidden_frames", "held_frames", "no_answer_frames"):
        assert metrics[key] == plain_21[key], key
    assert {k: v for k, v in metrics["twin_flips"].items() if k != "flaky"} == plain_21[
        "twin_flips"
    ]
    # Good, raises, NaN, 3 floats, a string, good: codes 0 1 2 3 3 0.
    assert failure_column(out, "2.1", "flaky") == [0, 1, 2, 3, 3, 0]
    assert metrics["flaky"]["failed_frames"] == {
        "total": 4,
        "raised": 1,
        "not_finite": 1,
        "wrong_shape": 2,
        "timeout": 0,
    }
    assert metrics["plugins"]["flaky"]["first_failure"].startswith(
        "frame 2 (t = 0.07 s): raised: ValueError: boom"
    )
    assert np.isfinite(metrics["flaky"]["q2"]["rmse"])  # over its two good frames
    summary = json.loads((out / "summary.json").read_text())
    assert summary["tasks"]["2.1"]["failed_frames"] == {"flaky": 4}
    assert "flaky" in summary["tasks"]["2.1"]["q2_rmse_rad"]
    assert summary["plugins"]["flaky"]["tasks"] == ["2.1"]
    report = (out / "report.md").read_text()
    assert "flaky (plug-in)" in report and "**flaky** (plug-in) failed on 4 of 6 frames" in report
    assert "flaky (plug-in)" in (out / "report.html").read_text()


@pytest.mark.slow
def test_a_plugin_past_the_timeout_fails_every_frame_and_the_run_goes_on(tmp_path, plain_21):
    # It sleeps 120 s per call against a 0.5 s timeout: nothing here depends on speed.
    out = tmp_path / "results"
    code = main(
        ["run", "--tasks", "2.1", "--duration", "0.2", "--out", str(out), "--quiet"]
        + ["--method", spec("sleepy", "Sleeper"), "--method-timeout", "0.5"]
    )
    assert code == 0
    metrics = json.loads((out / "2.1" / "metrics.json").read_text())
    assert metrics["ours"] == plain_21["ours"] and metrics["seed"] == plain_21["seed"]
    assert metrics["sleepy"]["failed_frames"]["timeout"] == 6 == metrics["frames"]
    assert metrics["sleepy"]["q2"]["rmse"] is None or np.isnan(metrics["sleepy"]["q2"]["rmse"])
    assert failure_column(out, "2.1", "sleepy") == [4.0] * 6


@pytest.mark.slow
def test_our_target_detector_and_controllers_as_plugins_give_our_figures(tmp_path):
    out = tmp_path / "results"
    methods = methods_from_args(
        [spec("tg", "OursTargets"), spec("follow", "ours_follower"), spec("avoid", "ours_avoider")]
    )
    run(["2.2", "3.2", "4.2"], out, duration=0.5, methods=methods, stream=None, jobs=1)
    m22, m32, m42 = (
        json.loads((out / t / "metrics.json").read_text()) for t in ("2.2", "3.2", "4.2")
    )
    assert without_failures(m22["tg"]) == m22["ours"]
    assert without_failures(m32["follow"]) == m32["ours"]
    assert without_failures(m42["avoid"]) == m42["ours"]
    assert without_failures(m42["follow"]) == m42["ours_without_null_space"]
    for grid in ("excess", "reachable_only", "estimated_ee_error", "estimated_target_error"):
        assert m32[grid]["follow"] == m32[grid]["ours"], grid
    assert m32["follow"]["failed_frames"]["total"] == 0
    assert set(m32["plugins"]) == {"follow", "avoid"}  # controllers run on both tasks
    assert set(m42["plugins"]) == {"follow", "avoid"}
    assert "tg" not in m32 and "follow" not in m22  # each where it fits


@pytest.mark.slow
def test_a_raising_controller_holds_its_command_and_is_counted(tmp_path):
    out = tmp_path / "results"
    plain = run_alone("3.2", duration=0.2).metrics
    run(
        ["3.2"],
        out,
        duration=0.2,
        methods=methods_from_args([spec("bad", "RaisingController")]),
        stream=None,
    )
    metrics = json.loads((out / "3.2" / "metrics.json").read_text())
    assert metrics["ours"] == plain["ours"] and metrics["seed"] == plain["seed"]
    assert metrics["bad"]["failed_frames"]["raised"] == 6
    assert "RuntimeError: no control today" in metrics["plugins"]["bad"]["first_failure"]
    # Held at the start command: the arm stays upright.
    with open(out / "3.2" / "series.csv") as f:
        rows = list(csv.DictReader(f))
    assert all(float(r[f"bad_q{j}_command"]) == 0.0 for r in rows for j in range(1, 5))


@pytest.mark.slow
def test_the_worked_examples_run_through_the_cli(tmp_path, capsys):
    # What CI runs: the example joint estimator on 2.1 and, named alike, the example
    # controller fed by it on 3.2 (two worker processes: the plug-ins load in each).
    out = tmp_path / "results"
    code = main(
        ["run", "--tasks", "2.1,3.2", "--duration", "0.5", "--out", str(out), "--quiet"]
        + ["--method", f"centroids={EXAMPLES / 'centroid_joints.py'}:CentroidJoints"]
        + ["--method", f"centroids={EXAMPLES / 'p_controller.py'}:ProportionalController"]
        + ["--method", f"pcontrol={EXAMPLES / 'p_controller.py'}:ProportionalController"]
    )
    assert code == 0, capsys.readouterr().err
    m21 = json.loads((out / "2.1" / "metrics.json").read_text())
    m32 = json.loads((out / "3.2" / "metrics.json").read_text())
    assert m21["centroids"]["failed_frames"]["total"] == 0
    for joint in ("q2", "q3", "q4"):
        assert m21["centroids"][joint]["max"] < 0.2  # colour centroids: coarser than ours
    for name in ("centroids", "pcontrol"):
        assert m32[name]["failed_frames"]["total"] == 0 and np.isfinite(m32[name]["rms"])
    assert m32["plugins"]["centroids"]["factory"].startswith("joints ")  # its own joints
    assert m32["plugins"]["pcontrol"]["factory"].startswith("controller ")  # fed by ours
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["plugins"]) == {"centroids", "pcontrol"}
    assert "pcontrol (plug-in)" in (out / "report.md").read_text()


@pytest.mark.slow
def test_a_factory_that_raises_inside_a_task_fails_its_frames_not_the_run():
    from armvision.plugins import Method, Part

    def late():
        raise OSError("the GPU went away")

    method = Method(
        "late",
        joints=Part("t:late", "joints", factory=late),
        controller=Part("t:late", "controller", factory=late),
    )
    metrics = armvision.evaluate(method, tasks="2.1,3.2", duration=0.1)
    for task in ("2.1", "3.2"):
        assert metrics[task]["late"]["failed_frames"]["raised"] == 3, task
        assert "OSError: the GPU went away" in metrics[task]["plugins"]["late"]["first_failure"]
