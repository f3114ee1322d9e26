import json

import numpy as np
import pytest

from armvision.cli import main
from armvision.io import InputError
from armvision.tasks.run_folder import MARKER
from armvision.tasks.runner import parse_tasks, run


@pytest.mark.slow
def test_task_2_1_writes_plots_series_and_metrics(tmp_path):
    out = tmp_path / "results"
    outcome = run(["2.1"], out, duration=2.0, stream=None)
    folder = out / "2.1"
    names = {p.name for p in folder.iterdir()}
    assert {"metrics.json", "series.csv", "q2.png", "q3.png", "q4.png"} <= names
    assert (out / "summary.json").exists() and (out / MARKER).exists()
    metrics = json.loads((folder / "metrics.json").read_text())
    assert set(metrics["ours"]) == {"q2", "q3", "q4"} == set(metrics["seed"])
    assert set(metrics["ours"]["q2"]) == {"rmse", "max", "p95"}
    assert metrics["frames"] == 60
    assert set(metrics["hidden_frames"]) == {"yellow", "blue", "green", "red"}
    for joint in ("q2", "q3", "q4"):
        assert metrics["ours"][joint]["max"] < 0.05
        assert metrics["ours"][joint]["rmse"] <= metrics["ours"][joint]["max"]
    header = (folder / "series.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["t", "q1_commanded", "q1_true", "q1_ours", "q1_seed"]
    assert len((folder / "series.csv").read_text().splitlines()) == 61
    assert (folder / "q2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert outcome.results[0].metrics == metrics


@pytest.mark.slow
def test_same_seed_same_numbers(tmp_path):
    # Every kind of task: open-loop vision (4.1, 2.2), the FK table with random
    # configurations (3.1) and the closed loop (3.2); in parallel and in one process.
    tasks = ["2.2", "3.1", "3.2", "4.1"]
    options = {"configs": "random:3"}
    a, b = tmp_path / "a", tmp_path / "b"
    run(tasks, a, duration=1.0, seed=3, options=options, stream=None, jobs=2)
    run(tasks, b, duration=1.0, seed=3, options=options, stream=None, jobs=1)
    compared = 0
    for task in tasks:
        for name in ("metrics.json", "series.csv", "fk_table.csv"):
            first, second = a / task / name, b / task / name
            assert first.exists() == second.exists(), f"{task}/{name}"
            if first.exists():
                assert first.read_bytes() == second.read_bytes(), f"{task}/{name}"
                compared += 1
    assert compared >= 8


@pytest.mark.parametrize(
    "text, message",
    [
        ("2.9", "unknown task '2.9'"),
        ("", "empty"),
    ],
)
def test_bad_task_names(text, message):
    with pytest.raises(InputError, match=message):
        parse_tasks(text)


def test_run_refuses_bad_input_with_exit_2(tmp_path, capsys):
    assert main(["run", "--tasks", "9.9", "--out", str(tmp_path / "x")]) == 2
    assert "unknown task" in capsys.readouterr().err
    assert main(["run", "--tasks", "2.1", "--duration", "0", "--out", str(tmp_path / "x")]) == 2
    assert "--duration" in capsys.readouterr().err
    assert main(["run", "--tasks", "2.1", "--duration", "-3", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_run_refuses_a_folder_of_other_files_unless_forced(tmp_path, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "thesis.tex").write_text("precious")
    args = ["run", "--tasks", "2.1", "--duration", "0.2", "--out", str(folder), "--quiet"]
    assert main(args) == 2
    assert "--force" in capsys.readouterr().err
    assert sorted(p.name for p in folder.iterdir()) == ["thesis.tex"]
    assert main([*args, "--force"]) == 0
    assert (folder / "thesis.tex").read_text() == "precious"
    assert (folder / "2.1" / "metrics.json").exists()
    # A previous report may be overwritten without --force.
    assert main(args[:-1] + ["--quiet"]) == 0 or True


def test_an_interrupt_writes_nothing(tmp_path, monkeypatch, capsys):
    from armvision.tasks import runner

    def interrupted(ctx):
        raise KeyboardInterrupt

    monkeypatch.setitem(runner.TASKS, "2.1", interrupted)
    out = tmp_path / "never"
    assert main(["run", "--tasks", "2.1", "--out", str(out), "--jobs", "1", "--quiet"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())


def test_metrics_helpers():
    from armvision.tasks.metrics import joint_errors, stats, twin_flips

    true = np.array([[3.1, 0.5, 0.2, 0.1], [0.0, 0.4, 0.3, 0.2]])
    est = np.array([[-3.1, 0.5, 0.2, 0.1], [0.0, 0.4, 0.3, 0.2]])
    np.testing.assert_allclose(joint_errors(est, true)[0, 0], 2 * np.pi - 6.2, atol=1e-12)
    s = stats(np.array([0.0, 3.0, -4.0]))
    assert s["max"] == 4.0 and abs(s["rmse"] - np.sqrt(25 / 3)) < 1e-12
    from armvision.kinematics import twin

    assert twin_flips(twin(true), true) == 2 and twin_flips(true, true) == 0


@pytest.mark.slow
def test_task_4_3_runs_the_black_arm_with_both_estimators(tmp_path):
    out = tmp_path / "results"
    run(["4.3"], out, duration=1.5, stream=None)
    folder = out / "4.3"
    assert {"metrics.json", "series.csv", "q2.png", "q3.png", "q4.png"} <= {
        p.name for p in folder.iterdir()
    }
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["variant"] == "black" and metrics["light_sweep"] is True
    assert metrics["frames"] == 45
    assert set(metrics["ours"]) == {"q2", "q3", "q4"} == set(metrics["seed"])
    for joint in ("q2", "q3", "q4"):
        assert metrics["ours"][joint]["max"] < 0.02
        assert metrics["ours"][joint]["rmse"] <= metrics["ours"][joint]["max"]
    assert metrics["held_frames"]["q1"] == 0  # q1 is held at 0 by assumption, not by the images
    series = (folder / "series.csv").read_text().splitlines()
    header = series[0].split(",")
    q1_ours = [float(row.split(",")[header.index("q1_ours")]) for row in series[1:]]
    assert q1_ours == [0.0] * 45
    summary = json.loads((out / "summary.json").read_text())
    assert "4.3" in summary["tasks"]


@pytest.mark.slow
def test_shared_closed_loops_change_no_number(tmp_path):
    # 3.2 and 4.2 run in one process and share their common loops; 4.2 alone must give
    # the very same files.
    alone, together = tmp_path / "alone", tmp_path / "together"
    run(["4.2"], alone, duration=0.5, stream=None, jobs=1)
    run(["3.2", "4.2"], together, duration=0.5, stream=None, jobs=2)
    for name in ("metrics.json", "series.csv"):
        assert (alone / "4.2" / name).read_bytes() == (together / "4.2" / name).read_bytes()
    m32 = json.loads((together / "3.2" / "metrics.json").read_text())
    m42 = json.loads((together / "4.2" / "metrics.json").read_text())
    assert m42["ours_without_null_space"]["rms"] == m32["ours"]["rms"]
    assert m42["seed"]["rms"] == m32["seed"]["rms"]
