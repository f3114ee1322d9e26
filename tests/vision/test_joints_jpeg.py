"""The colour joint estimator on JPEG-compressed renders (issue 14's JPEG cells).

The robustness benchmark's seed-0 single-frame poses and seeded streams, the poses
chosen where a cause was measured: JPEG turns part of the orange targets' shaded side
red, and those blobs (15-70 px, 13-210 px from the red sphere) joined the red sphere's
points; and a small sphere's few points on a short arc started the fit in another basin.
"""

import numpy as np
import pytest

from armvision import camera as cam_mod
from armvision import corruptions, kinematics
from armvision.camera import CAMERAS
from armvision.robot import BASE_IN_WORLD, JOINTS, make_arm
from armvision.tasks.robustness.scenes import random_poses, render_poses, stream
from armvision.tasks.runner import run_alone
from armvision.vision.joints import JointEstimator
from armvision.vision.segment import ColourFrame

#: Of the benchmark's 20 seed-0 poses: red blobs on the targets in one view (4, 7, 16),
#: and the short-arc start (18).
POSES = (4, 7, 16, 18)


@pytest.fixture(scope="module")
def jpeg_poses():
    q, t = random_poses(20, stream(0, "poses"))
    frames = render_poses(q[list(POSES)], t[list(POSES)])
    return dict(zip(POSES, frames, strict=True))


def _jpeg(frame, pose, severity):
    return tuple(
        corruptions.corrupt(im, "jpeg", severity, stream(0, "jpeg", severity, pose, "colour", c))
        for c, im in enumerate(frame.images["colour"])
    )


def test_tethers_are_fixed_at_any_pose():
    # The blob choice holds the blue sphere at its offset from joint 2 and the red one at
    # link 4's length less the offsets' difference from the green (both offsets run along
    # link 4): at any q.
    arm = make_arm("colour")
    rng = np.random.default_rng(3)
    blue, red = [], []
    for q in rng.uniform(-1.5, 1.5, (25, 4)):
        centres = kinematics.sphere_centres(arm, q)
        j2 = kinematics.joint_positions(arm, q)[JOINTS.index("j2")]
        blue.append(np.linalg.norm(centres[1] - j2))
        red.append(np.linalg.norm(centres[3] - centres[2]))
    np.testing.assert_allclose(blue, 0.3, atol=1e-12)
    np.testing.assert_allclose(red, 3.0 - (0.2 - 0.15), atol=1e-12)


@pytest.mark.parametrize("pose, severity", [(4, 1), (7, 2), (16, 2)])
def test_red_blobs_on_the_targets_are_not_the_red_sphere(jpeg_poses, pose, severity):
    # Before: the red points of one view reached 55-69 px off the red sphere's true
    # circle (a blob on the orange box's shaded side); after, only the blobs the two
    # views triangulate consistently (at link 4's length from the green) are kept.
    frame = jpeg_poses[pose]
    frames = tuple(ColourFrame(im) for im in _jpeg(frame, pose, severity))
    assert all(f.soft for f in frames)
    truth = frame.truth["colour"]
    est = JointEstimator()
    points, camera, sphere = est.silhouettes(frames, truth.q)
    red_world = kinematics.sphere_centres(est.arm, truth.q)[3] + BASE_IN_WORLD
    for c in range(2):
        centre, radius = cam_mod.project_sphere(CAMERAS[c], red_world, est.radii[3])
        at = (camera == c) & (sphere == 3)
        assert np.count_nonzero(at) >= 4
        off = np.abs(np.linalg.norm(points[at] - centre, axis=1) - radius)
        assert off.max() <= 3.0, (c, off.max())


def test_the_centroids_start_finds_the_lower_basin(jpeg_poses):
    # JPEG severity 3, pose 18: the circle fitted to the red sphere's 7 points in camera
    # 2 started the fit with q4 0.25 rad off, which it accepted (0.75 px): EE 522 mm. From
    # the blobs' centroids too, the lower cost (0.65 px) wins: 35 mm. Flagged either way.
    frame = jpeg_poses[18]
    estimate = JointEstimator().estimate(*_jpeg(frame, 18, 3))
    truth = frame.truth["colour"]
    error = np.linalg.norm(estimate.ee_base - truth.joints_base[3])
    assert error <= 0.08, error
    assert abs(estimate.q[3] - truth.q[3]) <= 0.05


@pytest.mark.slow
def test_task_21_under_jpeg_3_keeps_the_true_basin():
    # Task 2.1's first 0.3 s under JPEG quality 15: camera 2's red blob on the target
    # started the tracking in the q1 = +-pi/2 basin, largest joint error 0.23 rad (0.65
    # over 1 s); with the consistent red blob 0.009 rad.
    result = run_alone("2.1", duration=0.3, options={"corrupt": "jpeg-3"})
    worst = max(result.metrics["ours"][j]["max"] for j in ("q2", "q3", "q4"))
    assert worst <= 0.03, worst
