import numpy as np
import pytest

from armvision import kinematics
from armvision.robot import make_arm
from armvision.sim import World
from armvision.vision.joints import (
    JointEstimate,
    JointEstimator,
    NoRobotError,
    fit_circle,
    fit_circle_shift,
    inverse_kinematics,
)

ARM = make_arm()


@pytest.fixture(scope="module")
def world():
    with World(targets=False) as w:
        yield w


@pytest.fixture(scope="module")
def estimator():
    return JointEstimator()


def render_at(world, q):
    world.set_q(q)
    return world.render()


def test_circle_fits(rng):
    angle = rng.uniform(0, 2 * np.pi, 50)
    points = np.column_stack([300 + 12 * np.cos(angle), 200 + 12 * np.sin(angle)])
    centre, radius = fit_circle(points)
    np.testing.assert_allclose(centre, [300, 200], atol=1e-9)
    assert abs(radius - 12) < 1e-9
    shift = fit_circle_shift(points + [0.7, -3.0], np.array([300.0, 200.0]), 12.0)
    np.testing.assert_allclose(shift, [0.7, -3.0], atol=1e-4)


def test_inverse_kinematics_with_offsets_is_exact(rng):
    for q in rng.uniform(ARM.lower, ARM.upper, size=(100, 4)):
        if abs(q[1]) < 0.05 and abs(q[2]) < 0.05:
            continue  # q1 is not determined with the arm upright
        spheres = kinematics.sphere_centres(ARM, q)
        solved = inverse_kinematics(ARM, *spheres[1:])
        np.testing.assert_allclose(kinematics.sphere_centres(ARM, solved), spheres, atol=2e-2)


def test_single_frames_at_random_q_are_centimetre_accurate(world, estimator, rng):
    # A smoke version of benchmarks/bench_joints.py (which runs 500 q).
    errors = []
    for q in rng.uniform(ARM.lower, ARM.upper, size=(30, 4)):
        estimate = estimator.estimate(*render_at(world, q))
        errors.append(np.linalg.norm(estimate.ee_base - kinematics.fk(ARM, q)))
        assert abs(estimate.q[0]) <= np.pi / 2 + 1e-9  # the |q1| <= pi/2 twin
    assert np.median(errors) < 0.02 and np.percentile(errors, 95) < 0.05


def test_a_3px_calibration_error_is_measured_and_absorbed(world, estimator):
    q = np.array([0.4, 0.6, -0.5, 0.9])
    images = render_at(world, q)
    shifted = [np.roll(image, 3, axis=0) for image in images]  # 3 px down
    for image in shifted:
        image[:3] = 178
    plain = estimator.estimate(*images)
    moved = estimator.estimate(*shifted)
    np.testing.assert_allclose(moved.offset_px - plain.offset_px, [[0, 3], [0, 3]], atol=0.3)
    ee = kinematics.fk(ARM, q)
    assert np.linalg.norm(moved.ee_base - ee) < max(0.02, 1.5 * np.linalg.norm(plain.ee_base - ee))


def test_twin_follows_the_previous_estimate(world, estimator):
    q = np.array([0.5, 0.4, 0.3, -0.6])
    images = render_at(world, q)
    alone = estimator.estimate(*images)
    np.testing.assert_allclose(alone.q, q, atol=0.03)
    near_twin = JointEstimate.from_q(kinematics.twin(q) + 0.02)
    tracked = estimator.estimate(*images, prev=near_twin)
    np.testing.assert_allclose(tracked.q, kinematics.twin(q), atol=0.03)


def test_a_sphere_hidden_in_one_view_is_flagged_and_survived(world, estimator):
    q = np.array([0.3, -0.5, 0.7, 0.6])
    image1, image2 = render_at(world, q)
    truth = world.truth()
    from armvision.camera import CAMERA1, project_sphere
    from armvision.robot import BASE_IN_WORLD

    uv, radius = project_sphere(CAMERA1, truth.spheres_base[2] + BASE_IN_WORLD, 0.4)
    yy, xx = np.mgrid[:800, :800]
    image1 = image1.copy()
    image1[(xx - uv[0]) ** 2 + (yy - uv[1]) ** 2 <= (radius + 2) ** 2] = 178
    estimate = estimator.estimate(image1, image2)
    assert not estimate.visible[2, 0] and estimate.visible[2, 1]
    assert estimate.visible[[0, 1, 3]].all()
    assert np.linalg.norm(estimate.ee_base - truth.joints_base[3]) < 0.05


def test_no_robot_is_a_clear_error(estimator):
    grey = np.full((800, 800, 3), 178, np.uint8)
    with pytest.raises(NoRobotError, match="no arm"):
        estimator.estimate(grey, grey)


@pytest.mark.slow
def test_tracking_a_trajectory_has_no_twin_flips_and_small_errors(estimator):
    from armvision.sim.trajectories import task41
    from armvision.tasks.metrics import joint_errors, twin_flips

    estimates, truths = [], []
    prev = None
    with World() as w:
        for i in range(90):  # 3 s of task 4.1, light sweep and targets on
            w.set_joint_command(task41((i + 1) / 30))
            w.step()
            prev = estimator.estimate(*w.render(), prev=prev)
            estimates.append(prev.q)
            truths.append(w.q)
    errors = joint_errors(np.array(estimates), np.array(truths))
    assert twin_flips(np.array(estimates), np.array(truths)) == 0
    assert np.sqrt(np.mean(errors[15:] ** 2, axis=0)).max() < 0.03
    assert np.abs(errors).max() < 0.15


@pytest.mark.parametrize("tilted", [(0.0, 0.05, 0.05, 0.0), (0.0, 0.15, 0.1, 0.0)])
def test_a_joint_the_last_frame_could_not_see_is_taken_from_the_images(world, estimator, tilted):
    """Upright, q1 cannot be seen: its uncertainty is the single-frame prior's, and the next
    frame ties it to its guess only that loosely. With the guess 1 rad off (any guess fits
    an upright arm), a slightly tilted arm's q2-q4 come out right; with a fixed 0.1 rad
    tie, q3 was 0.06-0.13 rad off, taking the tilt q1 was not allowed to."""
    from dataclasses import replace

    upright = estimator.estimate(*render_at(world, np.zeros(4)))
    assert upright.held[0] and upright.q_sigma_rad[0] > 0.5
    assert np.all(upright.q_sigma_rad[1:] < 0.02)
    guess = replace(upright, q=np.r_[1.0, upright.q[1:]])
    q = np.array(tilted)
    got = estimator.estimate(*render_at(world, q), prev=guess)
    assert np.abs(got.q[1:] - q[1:]).max() < 0.02  # measured 0.001
    assert abs(kinematics.wrap_angle(got.q[0])) < 0.1  # measured 0.02, 0.005


def test_the_prior_grows_from_the_last_fits_uncertainty(estimator):
    s = estimator.settings
    prev = JointEstimate(
        q=np.array([0.3, 0.1, -0.2, 0.4]),
        ee_base=np.zeros(3),
        spheres_base=np.zeros((4, 3)),
        visible=np.ones((4, 2), bool),
        residual_px=0.3,
        offset_px=np.zeros((2, 2)),
        q_sigma_rad=np.array([5.0, 0.3, 0.001, np.nan]),
    )
    prior = estimator._prior(prev)
    np.testing.assert_array_equal(prior.centre, prev.q)
    expected = [s.single_frame_prior_sigma_rad, np.hypot(0.3, s.prior_sigma_rad)]
    np.testing.assert_allclose(prior.sigma[:2], expected)
    assert s.prior_sigma_rad < prior.sigma[2] < 1.001 * s.prior_sigma_rad
    assert prior.sigma[3] == s.prior_sigma_rad  # not reported: the plain continuity prior
    np.testing.assert_array_equal(estimator._prior(None).centre, np.zeros(4))
