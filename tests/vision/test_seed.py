import cv2
import numpy as np

from armvision import kinematics
from armvision.robot import make_arm
from armvision.sim import World
from armvision.vision.seed import BGR_BOUNDS, SeedJointEstimator, angles, masks, merge


def test_masks_are_their_inrange_masks():
    with World() as w:
        w.set_time(7.0)
        w.set_q([0.2, 0.9, 0.4, -0.7])
        for image in w.render():
            fast = masks(image)
            for name, (lower, upper) in BGR_BOUNDS.items():
                assert np.array_equal(fast[name], cv2.inRange(image, lower, upper))
                assert fast[name].any()


def test_their_angle_formulas_invert_a_chain_of_joints(rng):
    # Their formulas are right for joints at q1 = 0; their error is taking sphere
    # centres for joints and the orthographic merge.
    arm = make_arm()
    for q in rng.uniform(-1.4, 1.4, size=(50, 4)):
        q[0] = 0.0
        j = kinematics.joint_positions(arm, q)
        np.testing.assert_allclose(angles(j[1], j[2], j[3], q1_moves=False), q, atol=1e-9)


def test_merge_uses_004_metres_per_pixel_from_the_yellow_pixel():
    uv1 = [np.array([400.0, 500.0]), np.array([410.0, 450.0]), None, None]
    uv2 = [np.array([390.0, 505.0]), np.array([370.0, 455.0]), None, None]
    positions, visible = merge(uv1, uv2, None)
    np.testing.assert_allclose(positions[1], [0.04 * -20, 0.04 * 10, 0.04 * 50])
    assert visible.tolist() == [[True, True], [True, True], [False, False], [False, False]]


def test_seed_estimator_runs_on_a_render():
    with World(targets=False) as w:
        q = np.array([0.0, 0.5, 0.4, 0.3])
        w.set_q(q)
        estimate = SeedJointEstimator().estimate(*w.render())
    assert estimate.visible.all()
    assert np.abs(estimate.q - q).max() < 0.3  # roughly right, as their plots were
