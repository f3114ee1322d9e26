"""``armvision run --corrupt FAMILY-SEVERITY``: a whole run under one image corruption.

The sweep's ``--robustness`` conditions are these runs, one per unit.
"""

import json

import numpy as np
import pytest

from armvision.cli import main
from armvision.corruptions import Condition, PairCorrupter
from armvision.io import to_json
from armvision.sweep.cluster import run_unit
from armvision.tasks.base import TaskContext
from armvision.tasks.runner import run_alone


def test_a_condition_names_a_family_and_a_severity():
    assert Condition.parse("gaussian_noise-3") == Condition("gaussian_noise", 3)
    assert Condition("jpeg", 5).name == "jpeg-5"
    for bad in ("jpeg", "jpeg-0", "jpeg-6", "fog-2", "-3", ""):
        with pytest.raises(ValueError, match="FAMILY-SEVERITY"):
            Condition.parse(bad)


def test_each_camera_has_its_own_stream_seeded_by_the_run():
    image = np.full((40, 40, 3), 120, np.uint8)
    a1, a2 = PairCorrupter(Condition("gaussian_noise", 2), seed=4)(image, image)
    b1, b2 = PairCorrupter(Condition("gaussian_noise", 2), seed=4)(image, image)
    c1, _ = PairCorrupter(Condition("gaussian_noise", 2), seed=5)(image, image)
    np.testing.assert_array_equal(a1, b1)
    np.testing.assert_array_equal(a2, b2)
    assert not np.array_equal(a1, a2)  # the two cameras do not share their noise
    assert not np.array_equal(a1, c1)
    assert (image == 120).all()  # the render is not modified


def test_the_clean_view_is_the_render_itself():
    image = np.zeros((4, 4, 3), np.uint8)
    pair = TaskContext().camera_view()(image, image)
    assert pair[0] is image and pair[1] is image


@pytest.mark.slow
def test_a_corrupted_task_is_deterministic_and_differs_from_the_clean_one():
    clean = run_alone("2.1", duration=0.5)
    noisy = run_alone("2.1", duration=0.5, options={"corrupt": "jpeg-5"})
    again = run_alone("2.1", duration=0.5, options={"corrupt": "jpeg-5"})
    assert to_json(noisy.metrics) == to_json(again.metrics)
    assert to_json(noisy.metrics["ours"]) != to_json(clean.metrics["ours"])
    # A sweep unit under that condition is the same run.
    unit = run_unit("2.1", 0, "jpeg-5", 0.5, {})
    assert unit["metrics_json"] == to_json(noisy.metrics)


@pytest.mark.slow
def test_run_says_the_condition_and_refuses_a_bad_one(tmp_path, capsys):
    out = tmp_path / "r"
    args = ["run", "--tasks", "2.2", "--duration", "0.2", "--quiet", "--out", str(out)]
    assert main([*args, "--corrupt", "jpeg-9"]) == 2
    err = capsys.readouterr().err
    assert "--corrupt" in err and "FAMILY-SEVERITY" in err and "Traceback" not in err
    assert not out.exists()
    assert main([*args, "--corrupt", "jpeg-3"]) == 0
    assert json.loads((out / "summary.json").read_text())["corruption"] == "jpeg-3"
    assert "corrupted by jpeg-3" in (out / "report.md").read_text()


@pytest.mark.slow
def test_a_joint_unseen_at_the_upright_start_is_held_only_loosely():
    # ImageNet-C's pixelation at severity 3 from task 2.1's upright start, where q1 cannot
    # be seen: the first estimate put q1 near 1 rad, and a fixed tracking prior (0.1 rad
    # per frame) held it there, q2 and q3 sharing the growing tilt for 8 frames (q3
    # 0.054 rad off at frame 4). The prior now grows from the last fit's uncertainty of
    # each joint (FitSettings.prior_sigma_rad): measured 0.024 rad at most.
    result = run_alone("2.1", duration=0.4, options={"corrupt": "pixelate-3"})
    worst = max(result.metrics["ours"][f"q{j}"]["max"] for j in (2, 3, 4))
    assert worst <= 0.04
