"""Online camera refinement: nothing on clean estimates, a moved camera recovered."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from armvision import kinematics
from armvision.camera import CAMERAS
from armvision.robot import make_arm
from armvision.vision.joints import JointEstimator
from armvision.vision.refine import CameraRefiner, RefineSettings

SMALL = RefineSettings(window=3, keep_every=1, min_interval=4)


def _blank():
    return np.zeros((800, 800, 3), np.uint8)


def test_clean_estimates_never_start_a_refinement():
    refiner = CameraRefiner(settings=SMALL)
    for _ in range(20):
        assert not refiner.update((_blank(), _blank()), SimpleNamespace(flags=("held",)))
    assert refiner.attempts == [] and refiner.cameras == CAMERAS


def test_a_refinement_the_frames_cannot_support_keeps_the_cameras_and_says_why():
    refiner = CameraRefiner(settings=SMALL)
    changed = [
        refiner.update((_blank(), _blank()), SimpleNamespace(flags=("residual",))) for _ in range(4)
    ]
    assert not any(changed)
    assert len(refiner.attempts) == 1
    attempt = refiner.attempts[0]
    assert not attempt.accepted and attempt.frame == 3 and "frames show" in attempt.reason
    assert refiner.cameras == CAMERAS
    assert attempt.to_dict()["residual_px_before"] is None


@pytest.mark.slow
def test_a_moved_camera2_is_recovered_online_and_flagged_without_it():
    from armvision.sim import World
    from armvision.sim.trajectories import task21
    from armvision.tasks.camera_pose import moved_cameras

    arm = make_arm()
    cams = moved_cameras(3)  # camera 2 turned 1 deg about its optical axis
    frames = []
    with World("colour", targets=True, cameras=cams) as world:
        for i in range(84):
            t = 0.25 * i
            world.set_time(t)
            world.set_q(task21(t))
            frames.append((world.render(), task21(t)))

    def track(refiner):
        estimator, prev, out = JointEstimator(), None, []
        for images, q in frames:
            prev = estimator.estimate(*images, prev)
            out.append((float(np.linalg.norm(prev.ee_base - kinematics.fk(arm, q))), prev.flagged))
            if refiner is not None and refiner.update(images, prev):
                estimator = JointEstimator(cameras=refiner.cameras)
        return out[-24:]

    plain = track(None)
    # Without refinement: 65-146 mm off, and nearly all flagged (2 of these 24 tracked
    # frames are not: a residual pattern the flags do not catch yet).
    assert min(e for e, _ in plain) > 0.05
    assert np.mean([f for _, f in plain]) > 0.85
    refiner = CameraRefiner(settings=RefineSettings(window=12, keep_every=3, min_interval=12))
    refined = track(refiner)
    assert any(a.accepted for a in refiner.attempts)
    errors = np.array([e for e, _ in refined])
    # Measured: 2-10 mm, none flagged (one accepted refinement at frame 35).
    assert np.median(errors) < 0.012 and errors.max() < 0.025
    assert np.mean([f for _, f in refined]) < 0.1
