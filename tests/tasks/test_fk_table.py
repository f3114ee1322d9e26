import csv
import json

import numpy as np
import pytest

from armvision.cli import main
from armvision.io import InputError
from armvision.robot import make_arm
from armvision.tasks.excerpt import FK_TABLE_Q
from armvision.tasks.fk_table import (
    MIN_ABS_ANGLE,
    ConfigSpec,
    parse_configs,
    random_configurations,
)
from armvision.tasks.runner import run


def test_task_3_1_on_the_excerpt_configurations(tmp_path):
    out = tmp_path / "r"
    run(["3.1"], out, stream=None)
    folder = out / "3.1"
    metrics = json.loads((folder / "metrics.json").read_text())
    assert set(metrics["ours"]) == {"mean", "max"} == set(metrics["seed"])
    assert metrics["configs"] == "excerpt" and metrics["count"] == 10 and metrics["clipped"] == 8
    # The bar: mean 0.03 m or less, max 0.08 m or less.
    assert metrics["ours"]["mean"] <= 0.03 and metrics["ours"]["max"] <= 0.08
    assert metrics["seed"]["mean"] > 5 * metrics["ours"]["mean"]
    assert metrics["excerpt"]["mean"] == pytest.approx(0.81, abs=0.005)
    markdown = (folder / "fk_table.md").read_text()
    assert "clipped" in markdown and "**mean**" in markdown and "**max**" in markdown
    assert markdown.count("\n| ") >= 12
    rows = list(csv.DictReader((folder / "fk_table.csv").open()))
    assert len(rows) == 10
    assert float(rows[0]["q2"]) == 1.6 and float(rows[0]["q2_used"]) == pytest.approx(np.pi / 2)
    used = np.array([[float(r[f"q{j}_used"]) for j in range(1, 5)] for r in rows])
    np.testing.assert_allclose(used, make_arm().clip(FK_TABLE_Q), atol=1e-8)
    d = [float(r["distance_ours"]) for r in rows]
    assert np.mean(d) == pytest.approx(metrics["ours"]["mean"], abs=1e-6)


def test_random_configurations_avoid_zero_and_respect_limits(rng):
    arm = make_arm()
    q = random_configurations(arm, 500, rng)
    assert q.shape == (500, 4)
    assert np.all(np.abs(q) >= MIN_ABS_ANGLE) and np.all(arm.within_limits(q))
    assert (q > 0).any(axis=0).all() and (q < 0).any(axis=0).all()


def test_random_run_is_seeded(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    run(["3.1"], a, seed=5, options={"configs": "random:3"}, stream=None)
    run(["3.1"], b, seed=5, options={"configs": "random:3"}, stream=None)
    assert (a / "3.1/fk_table.csv").read_bytes() == (b / "3.1/fk_table.csv").read_bytes()
    metrics = json.loads((a / "3.1/metrics.json").read_text())
    assert metrics["configs"] == "random:3" and metrics["count"] == 3 and metrics["clipped"] == 0


@pytest.mark.parametrize(
    "text, expected",
    [
        (None, ConfigSpec("excerpt", 10)),
        ("excerpt", ConfigSpec("excerpt", 10)),
        ("random:50", ConfigSpec("random", 50)),
        (" random:1 ", ConfigSpec("random", 1)),
    ],
)
def test_parse_configs(text, expected):
    assert parse_configs(text) == expected


@pytest.mark.parametrize("text", ["random:0", "random:1001", "random:", "random:2.5", "all", ""])
def test_bad_configs(text):
    with pytest.raises(InputError, match="--configs must be"):
        parse_configs(text)


def test_cli_refuses_bad_configs_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["run", "--tasks", "3.1", "--configs", "random:-3", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--configs must be" in err and "random:N" in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_cli_passes_configs_through(tmp_path, capsys):
    out = tmp_path / "y"
    args = ["run", "--tasks", "3.1", "--configs", "random:2", "--out", str(out), "--quiet"]
    assert main(args) == 0
    assert json.loads((out / "3.1/metrics.json").read_text())["count"] == 2
