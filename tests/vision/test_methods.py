import subprocess
import sys

import numpy as np
import pytest

from armvision.vision.baseline.black import SeedBlackEstimator
from armvision.vision.baseline.joints import SeedJointEstimator
from armvision.vision.baseline.targets import SeedTargetDetector
from armvision.vision.black import BlackJointEstimator
from armvision.vision.estimates import (
    JointEstimate,
    JointsFromImages,
    TargetEstimate,
    TargetsFromImages,
)
from armvision.vision.joints import JointEstimator
from armvision.vision.methods import Vision, joint_estimator, method_name, target_detector
from armvision.vision.targets import TargetDetector


def test_old_import_paths_still_work():
    from armvision.vision.joints import JointEstimate as A
    from armvision.vision.joints import NoRobotError
    from armvision.vision.targets import TargetEstimate as B

    assert A is JointEstimate and B is TargetEstimate
    assert NoRobotError.__module__ == "armvision.vision.estimates"
    from armvision.vision.seed import SeedJointEstimator as C
    from armvision.vision.seed_black import SeedBlackEstimator as D

    assert C is SeedJointEstimator and D is SeedBlackEstimator


def test_each_method_and_variant_gets_its_estimator():
    assert type(joint_estimator("ours", "colour")) is JointEstimator
    black = joint_estimator("ours", "black", fixed_q1=0.0)
    assert type(black) is BlackJointEstimator and black.fixed_q1 == 0.0
    assert joint_estimator("ours", "black").fixed_q1 is None
    colour = joint_estimator("ours", "colour", fixed_q1=0.5)
    assert type(colour) is JointEstimator and colour.fixed_q1 == 0.5
    assert joint_estimator("ours", "colour").fixed_q1 is None
    # Their code has no q1: 0 unless given, and their colour rules turned by it.
    assert joint_estimator("seed", "colour").fixed_q1 == 0.0
    assert joint_estimator("baseline", "colour", fixed_q1=0.4).fixed_q1 == 0.4
    assert type(joint_estimator("seed", "black")) is SeedBlackEstimator
    assert type(target_detector("ours")) is TargetDetector
    assert type(target_detector("baseline")) is SeedTargetDetector
    assert isinstance(joint_estimator("seed"), SeedJointEstimator)
    assert method_name("baseline") == "seed"
    for est in (joint_estimator(m, v) for m in ("ours", "seed") for v in ("colour", "black")):
        assert isinstance(est, JointsFromImages)
    assert isinstance(target_detector("seed"), TargetsFromImages)


@pytest.mark.parametrize(
    "call",
    [
        lambda: joint_estimator("mine"),
        lambda: joint_estimator("ours", "green"),
        lambda: joint_estimator("seed", "black", fixed_q1=0.5),
        lambda: joint_estimator("ours", "colour", fixed_q1=float("nan")),
        lambda: target_detector("nobody"),
    ],
)
def test_what_no_method_can_do_is_refused(call):
    with pytest.raises(ValueError):
        call()


class FourFloats:
    """The smallest plug-in: four angles, the rest by FK."""

    def estimate(self, image1, image2, prev=None):
        return JointEstimate.from_q(np.array([0.1, 0.2, -0.3, 0.4]))


def test_a_plug_in_joint_method_runs_beside_our_target_detector():
    assert isinstance(FourFloats(), JointsFromImages)
    vision = Vision(FourFloats(), target_detector("ours"))
    sky = np.full((800, 800, 3), 200, np.uint8)
    frames = vision.frames(sky, sky)
    assert frames.colour is not None  # the target detector shares its conversion
    np.testing.assert_allclose(vision.estimate_joints(frames).q, [0.1, 0.2, -0.3, 0.4])
    assert vision.estimate_targets(frames).target_base is None


def test_python_dash_m_armvision_runs_the_cli():
    out = subprocess.run(
        [sys.executable, "-m", "armvision", "fk", "0", "0", "0", "0"],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    assert '"ee_base"' in out.stdout
