import csv
import json

import numpy as np
import pytest

from armvision import kinematics
from armvision.control.clearance import clearance
from armvision.control.servo import TargetFollower, predicted_q, reach_bound
from armvision.robot import make_arm
from armvision.target_paths import sphere_path_base
from armvision.target_shapes import TARGETS
from armvision.tasks.base import TaskContext
from armvision.tasks.box_in_the_way import box_in_the_way
from armvision.tasks.closed_loop import run_loop
from armvision.tasks.follow_score import window
from armvision.tasks.runner import run

ARM = make_arm()


def column(path, name):
    with path.open() as f:
        return np.array([float(row[name]) for row in csv.DictReader(f)])


@pytest.mark.slow
def test_task_3_2_follows_the_sphere(tmp_path):
    out = tmp_path / "r"
    run(["3.2"], out, duration=3.0, stream=None, jobs=1)
    folder = out / "3.2"
    names = {p.name for p in folder.iterdir()}
    assert {"metrics.json", "series.csv", "x.png", "y.png", "z.png", "distance.png"} <= names
    metrics = json.loads((folder / "metrics.json").read_text())
    assert set(metrics["ours"]) == {"rms", "max"} == set(metrics["seed"])
    assert metrics["window_s"] == pytest.approx([0.25, 3.0])
    assert metrics["frames"] == 90
    t = column(folder / "series.csv", "t")
    distance = column(folder / "series.csv", "ours_distance")
    assert np.all(np.isfinite(distance))
    # From upright, 3.9 m away, the loop closes in well under 1.5 s and then stays on.
    assert metrics["converged_s"]["ours"] is not None and metrics["converged_s"]["ours"] < 1.5
    assert distance[t > 1.5].max() < 0.05
    assert metrics["estimated_ee_error"]["ours"]["max"] < 0.05
    assert metrics["seed"]["rms"] > 3 * metrics["ours"]["rms"]


@pytest.mark.slow
def test_task_4_2_reports_clearance_with_and_without_the_null_space(tmp_path):
    out = tmp_path / "r"
    run(["4.2"], out, duration=2.0, stream=None, jobs=1)
    folder = out / "4.2"
    assert {"clearance.png", "x.png", "distance.png"} <= {p.name for p in folder.iterdir()}
    metrics = json.loads((folder / "metrics.json").read_text())
    for who in ("ours", "ours_without_null_space", "seed"):
        assert set(metrics[who]) == {"rms", "max", "min_clearance"}
        assert metrics[who]["min_clearance"] > 0.25
    assert set(metrics["ratio_to_without_null_space"]) == {"rms", "max"}
    way = metrics["box_in_the_way"]
    assert way["ours_without_null_space"]["min_clearance"] < 0.2
    assert way["ours"]["min_clearance"] >= 0.25 and way["ours"]["max_distance_settled"] < 0.05


def test_reach_bound_and_window():
    assert window(TaskContext(duration=60.0)) == (5.0, 60.0)
    assert window(TaskContext(duration=6.0)) == pytest.approx((0.5, 6.0))
    # The sphere at t = 20 s is 3.88 m from J2, inside the folded arm's 4.61 m.
    p = np.array([sphere_path_base(20.0), [3.0, 0.0, 6.5], [0.0, 0.0, 10.0]])
    r = np.linalg.norm(p[0] - [0.0, 0.0, 2.5])
    assert r == pytest.approx(3.88, abs=0.01)
    np.testing.assert_allclose(reach_bound(ARM, p), [np.hypot(3.5, 3.0) - r, 0.0, 1.0], atol=1e-12)


def hide_between(start, stop):
    """Put the sphere under the ground for frames [start, stop), then back on its path."""

    def event(world, i):
        if i == start:
            world.place_targets(target_base=np.array([0.0, 0.0, -40.0]))
        if start <= i < stop:
            assert world.visible_fractions()[4].max() == 0.0  # really hidden
        if i == stop:
            world.follow_paths()

    return event


@pytest.mark.slow
def test_a_hidden_sphere_holds_the_arm_and_it_recovers():
    ctx = TaskContext(duration=4.0)
    rec = run_loop("ours", ctx, event=hide_between(45, 75))  # 1 s hidden from t = 1.5 s
    assert np.all(np.isfinite(rec.q_command)) and np.all(ARM.within_limits(rec.q_command))
    assert not rec.target_seen[48:75].any()
    # While hidden, the arm holds near where it was: no runaway.
    ee = rec.ee_true
    assert np.linalg.norm(ee[45:75] - ee[44], axis=1).max() < 0.3
    steps = np.abs(np.diff(rec.q_command[50:75], axis=0)).max()
    assert steps < 0.01
    # Back in view, the end effector is on the sphere again within a second.
    distance = rec.distance
    assert distance[105:].max() < 0.05


@pytest.mark.slow
def test_a_sphere_out_of_reach_gives_the_nearest_point_and_it_recovers():
    def event(world, i):
        if i == 30:
            world.set_target_command(np.array([9.0, 0.0, 6.5]))  # 9.8 m from J2
        if i == 105:
            world.follow_paths()

    ctx = TaskContext(duration=5.0)
    rec = run_loop("ours", ctx, event=event)
    assert np.all(np.isfinite(rec.q_command)) and np.all(ARM.within_limits(rec.q_command))
    excess = rec.distance - reach_bound(ARM, rec.target_true)
    # Stretched toward it at full reach, steady, and back on the path afterwards.
    assert np.abs(excess[75:105]).max() < 0.05
    assert np.abs(np.diff(rec.q_command[80:105], axis=0)).max() < 0.01
    assert rec.distance[135:].max() < 0.05


def test_box_in_the_way_is_where_plain_following_puts_link_4():
    target = np.array([3.0, 1.0, 6.0])
    box = box_in_the_way(target, gap_m=0.15)
    follower, q = TargetFollower(ARM), np.zeros(4)
    for _ in range(60):
        q = predicted_q(q, follower.step(q, kinematics.fk(ARM, q), target).q, ARM, 1 / 30)
    assert clearance(ARM, q, box, TARGETS.box_size).distance == pytest.approx(0.15, abs=1e-6)


@pytest.mark.slow
def test_an_unexpected_push_is_seen_at_once_and_corrected():
    # The joint estimator's prior is the controller's own prediction; a push the
    # controller did not command must still be read from the images.
    def push(world, i):
        if i == 45:
            q = world.q
            q[1] += 0.3
            q[3] -= 0.3
            world.set_q(ARM.clip(q))

    rec = run_loop("ours", TaskContext(duration=3.0), event=push)
    error = np.abs(rec.q_est - rec.q_true)
    assert rec.distance[45] > 0.5  # it really moved
    assert error[46:].max() < 0.01
    assert rec.distance[75:].max() < 0.05


@pytest.mark.slow
def test_a_camera_repeating_or_blanking_frames_keeps_the_loop_on_the_sphere():
    """Camera 2 repeating or blanking frames: nothing crashes, the figures stay near.

    Issue 14: within 1.5 times the fault-free loop's distance RMS and maximum.
    """
    from armvision.tasks.follow_score import score
    from armvision.tasks.robustness import Camera2Fault

    ctx = TaskContext(duration=4.0)
    clean = score({"ours": run_loop("ours", ctx)}, ctx)
    for family in ("repeat", "blank"):
        faulty = score({"ours": run_loop("ours", ctx, camera_fault=Camera2Fault(family, 3))}, ctx)
        assert faulty["target_lost_frames"]["ours"] == 0, family
        for figure in ("rms", "max"):
            assert faulty["ours"][figure] <= 1.5 * clean["ours"][figure], (family, figure)
        assert faulty["estimated_ee_error"]["ours"]["rms"] < 0.05, family


def test_refine_cameras_gives_our_loop_a_refiner_and_records_its_attempts():
    plain = run_loop("ours", TaskContext(duration=0.2))
    assert plain.camera_refinements is None
    refined = run_loop("ours", TaskContext(duration=0.2, options={"refine_cameras": True}))
    assert refined.camera_refinements == []  # clean nominal frames: nothing attempted
    np.testing.assert_array_equal(refined.ee_est, plain.ee_est)


def test_the_description_rounds_the_scoring_window():
    from armvision.tasks.follow_tasks import _about

    metrics = {
        "window_s": [1 / 24, 0.5],
        "frame_rate_hz": 30.0,
        "duration_s": 0.5,
        "reach_bound": {"unreachable_fraction": 0.0, "rms": 0.0, "max": 0.0},
    }
    assert "over t in [0.0417, 0.5] s" in _about("3.2", metrics)
    metrics["window_s"] = [5.0, 60.0]
    assert "over t in [5, 60] s" in _about("3.2", metrics)
