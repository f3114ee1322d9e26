import csv
import json

import numpy as np
import pytest

from armvision.tasks.runner import TASKS, parse_tasks, run
from armvision.tasks.target_task import identity, scores


@pytest.mark.slow
def test_task_2_2_writes_plots_series_and_metrics(tmp_path):
    out = tmp_path / "results"
    outcome = run(["2.2"], out, duration=2.0, stream=None)
    folder = out / "2.2"
    names = {p.name for p in folder.iterdir()}
    assert {"metrics.json", "series.csv", "details.json"} <= names
    assert {f"target_{a}.png" for a in "xyz"} | {f"box_{a}.png" for a in "xyz"} <= names
    assert (folder / "target_x.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    metrics = json.loads((folder / "metrics.json").read_text())
    # The shape the issue asks for, exactly.
    assert set(metrics) == {"ours", "seed"}
    for who in ("ours", "seed"):
        assert set(metrics[who]) == {"target", "box", "identity_accuracy", "lost_frames"}
        assert set(metrics[who]["target"]) == {"rmse", "max"} == set(metrics[who]["box"])
    ours = metrics["ours"]
    assert ours["target"]["rmse"] < 0.01 and ours["target"]["max"] < 0.03
    assert ours["box"]["rmse"] < 0.03
    assert ours["identity_accuracy"] == 1.0 and ours["lost_frames"] == 0
    assert metrics["seed"]["target"]["rmse"] > 0.05  # the baseline is decimetres off
    rows = list(csv.DictReader((folder / "series.csv").read_text().splitlines()))
    assert len(rows) == 60
    assert {"t", "target_x_true", "target_x_ours", "target_x_seed", "box_z_ours"} <= set(rows[0])
    assert {"target_flagged", "target_sigma_m", "box_flagged", "box_sigma_m"} <= set(rows[0])
    flagged = [float(r["target_flagged"]) for r in rows]
    assert sum(flagged) <= 0.2 * len(rows)  # clean frames: few flagged
    error = [float(r["target_error_ours"]) for r in rows]
    assert abs(np.sqrt(np.mean(np.square(error))) - ours["target"]["rmse"]) < 1e-6
    details = json.loads((folder / "details.json").read_text())
    assert details["frames"] == 60 and details["light_sweep"] is True
    summary = json.loads((out / "summary.json").read_text())
    assert summary["tasks"]["2.2"]["identity_accuracy"]["ours"] == 1.0
    assert outcome.results[0].description


def test_2_2_is_registered():
    assert "2.2" in TASKS and "2.2" in parse_tasks("all")


def test_scores_count_lost_frames_and_swaps():
    true_t = np.zeros((4, 3))
    true_b = np.tile([2.0, 0.0, 0.0], (4, 1))
    target = np.array([[0.01, 0, 0], [np.nan] * 3, [1.9, 0, 0], [0.0, 0.02, 0]])
    box = np.array([[2.0, 0, 0], [2.0, 0, 0], [0.1, 0, 0], [np.nan] * 3])
    assert identity(target, box, true_t, true_b).tolist() == [True, False, False, False]
    scored = np.array([True, True, True, False])
    s = scores(target, box, true_t, true_b, scored)
    assert s["lost_frames"] == 1
    assert abs(s["identity_accuracy"] - 1 / 3) < 1e-12
    # Errors over the frames where the object was found; the swap counts as found.
    np.testing.assert_allclose(s["target"]["max"], 1.9)
    np.testing.assert_allclose(s["box"]["rmse"], np.sqrt((0 + 0 + 1.9**2) / 3))
    nothing = scores(target[:0], box[:0], true_t[:0], true_b[:0], scored[:0])
    assert nothing["target"] == {"rmse": None, "max": None} and nothing["identity_accuracy"] is None
