"""The estimator node's work (PairEstimator), without ROS: bytes in, estimates out."""

import os

import numpy as np
import pytest

from armvision.ros.estimate import PairEstimator
from armvision.ros.interface import RawImage, image_to_raw
from armvision.sim import World


def test_estimates_follow_the_arm_and_targets_from_message_bytes():
    estimator = PairEstimator()
    qs = [np.array([0.0, 0.3 * k, -0.2 * k, 0.25 * k]) for k in range(4)]
    with World() as world:
        for k, q in enumerate(qs):
            world.set_q(q)
            world.set_time(2.0 + k / 30)
            image1, image2 = world.render()
            result = estimator.estimate(image_to_raw(image1), image_to_raw(image2), t=k / 30)
            assert result.warning == ""
            np.testing.assert_allclose(result.joints.q, q, atol=0.03)
            truth = world.truth()
            np.testing.assert_allclose(result.targets.target_base, truth.target_base, atol=0.05)
            np.testing.assert_allclose(result.targets.box_base, truth.box_base, atol=0.05)


def test_no_arm_is_a_warning_not_an_error():
    sky = np.full((800, 800, 3), 178, np.uint8)
    result = PairEstimator().estimate(image_to_raw(sky), image_to_raw(sky), t=0.0)
    assert result.joints is None and "no arm" in result.warning
    assert result.targets.target_base is None and result.targets.box_base is None


def test_a_wrong_image_is_a_value_error():
    small = RawImage(400, 400, 1200, "bgr8", bytes(400 * 1200))
    with pytest.raises(ValueError, match="expected 800 x 800"):
        PairEstimator().estimate(small, small, t=0.0)


def test_a_gap_in_time_forgets_the_previous_estimate():
    estimator = PairEstimator(max_gap=1.0)
    with World() as world:
        world.set_q(np.array([0.0, 0.5, 0.3, 0.4]))
        raws_a = [image_to_raw(i) for i in world.render()]
        world.set_q(np.array([0.0, 0.55, 0.3, 0.4]))
        raws_b = [image_to_raw(i) for i in world.render()]
    estimator.estimate(*raws_a, t=10.0)
    tracked = estimator.estimate(*raws_b, t=10.0 + 1 / 30).joints
    assert tracked.step[1] == pytest.approx(0.05, abs=0.01)  # it knew the previous frame
    restarted = estimator.estimate(*raws_b, t=2.0).joints  # back in time: the world restarted
    np.testing.assert_array_equal(restarted.step, 0.0)


def test_each_pair_says_how_far_to_trust_it_and_a_repeated_frame_is_stale():
    """The flags topic's record, and camera 2 repeating its image (with a new stamp)."""
    import json

    from armvision.ros.estimate import flags_record
    from armvision.ros.interface import UNKNOWN_VARIANCE, ee_covariance

    estimator = PairEstimator()
    with World() as world:
        raws = []
        for k in range(3):
            world.set_q(np.array([0.0, 0.3 + 0.05 * k, -0.2, 0.25]))
            world.set_time(2.0 + k / 30)
            raws.append([image_to_raw(i) for i in world.render()])
    first = estimator.estimate(*raws[0], t=2.0)
    record = flags_record(first, (2.0, 2.0))
    json.dumps(record, allow_nan=False)  # what the node publishes as std_msgs/String
    assert record["joints"]["flagged"] is False and record["joints"]["stale"] is False
    assert record["pairs_skipped"] == 0
    assert record["target"]["found"] and record["target"]["flagged"] is False
    sigma = record["joints"]["ee_sigma_m"]
    assert 0 < sigma < 0.05
    cov = ee_covariance(sigma)
    assert cov[0] == cov[7] == cov[14] == pytest.approx(sigma**2 / 3)
    assert cov[21] == UNKNOWN_VARIANCE and sum(cov) == pytest.approx(sigma**2 + 3e6)
    fresh = estimator.estimate(*raws[1], t=2.0 + 1 / 30)
    assert not fresh.joints.flagged
    repeated = estimator.estimate(raws[2][0], raws[1][1], t=2.0 + 2 / 30)  # camera 2 repeats
    record = flags_record(repeated, (2.0 + 2 / 30, 2.0 + 2 / 30))
    assert record["joints"]["stale"] and "stale" in record["joints"]["flags"]
    assert record["target"]["stale"] and record["target"]["flagged"]
    lost = flags_record(
        PairEstimator().estimate(*[image_to_raw(np.full((800, 800, 3), 178, np.uint8))] * 2, t=0.0),
        (0.0, 0.0),
    )
    assert lost["joints"] is None and "no arm" in lost["warning"] and lost["target"]["flagged"]


def test_the_black_arm_has_its_own_estimator():
    from armvision.vision.black import BlackJointEstimator

    estimator = PairEstimator(BlackJointEstimator())
    q = np.array([0.3, 0.4, -0.3, 0.5])
    with World("black") as world:
        world.set_q(q)
        raws = [image_to_raw(i) for i in world.render()]
    result = estimator.estimate(*raws, t=0.0)
    assert result.warning == ""
    np.testing.assert_allclose(result.joints.q, q, atol=0.05)
    assert result.targets.target_base is not None


def test_the_node_logs_what_it_sees_and_estimates_to_rerun(tmp_path):
    if not os.environ.get("ARMVISION_REQUIRE_RERUN"):  # make test: the extra is installed
        pytest.importorskip("rerun", reason="the rerun extra: pip install 'armvision[rerun]'")
    from armvision.rerun_log import RerunLogger, read_column, rows_per_entity
    from armvision.ros.estimate import log_pair

    estimator = PairEstimator()
    path = tmp_path / "node.rrd"
    qs = [np.array([0.1 * k, 0.3, -0.2, 0.25 * k]) for k in range(5)]
    estimated = []
    with World() as world, RerunLogger(path, image_every=2) as log:
        for k, q in enumerate(qs):
            world.set_q(q)
            world.set_time(2.0 + k / 30)
            raws = [image_to_raw(i) for i in world.render()]
            result = estimator.estimate(*raws, t=2.0 + k / 30)
            log_pair(log, *raws, 2.0 + k / 30, result)
            estimated.append(result.joints.q)
    rows = rows_per_entity(path)
    # What the node sees and estimates, no truth: it has none.
    assert "base/arm/true/links" not in rows and "series/joints/true" not in rows
    for entity in (
        "base/arm/estimated/spheres",
        "base/target/estimated",
        "series/joints/estimated",
    ):
        assert rows[entity] == 5
    assert rows["base/camera1/image"] == rows["base/camera2/image"] == 3
    times, q = read_column(path, "series/joints/estimated", "Scalars:scalars")
    np.testing.assert_allclose(times, 2.0 + np.arange(5) / 30, atol=1e-9)
    np.testing.assert_allclose(np.array(q), np.array(estimated), atol=1e-12)


class _Refiner:
    """A stand-in CameraRefiner: says the cameras changed on the second pair."""

    def __init__(self, cameras):
        self.cameras, self.seen = cameras, []

    def update(self, images, estimate):
        self.seen.append(estimate)
        return len(self.seen) == 2


def test_a_refiner_sees_every_pair_and_its_cameras_replace_the_estimators():
    from armvision.camera import CAMERAS
    from armvision.tasks.camera_pose import moved_cameras

    moved = moved_cameras(3)
    refiner = _Refiner(moved)
    estimator = PairEstimator(refiner=refiner)
    with World(targets=True) as world:
        raws = [image_to_raw(im) for im in world.render()]
    sky = image_to_raw(np.full((800, 800, 3), 178, np.uint8))
    assert estimator.vision.joints.cameras == CAMERAS
    estimator.estimate(sky, sky, t=0.0)  # no arm: the refiner is told (None)
    assert refiner.seen == [None]
    estimator.estimate(*raws, t=0.1)
    assert refiner.seen[1] is not None
    assert estimator.vision.joints.cameras == moved
    assert estimator.vision.targets.cameras == moved
