import numpy as np
import pytest

from armvision import kinematics
from armvision.camera import CAMERA1
from armvision.io import InputError
from armvision.robot import BASE_IN_WORLD, make_arm
from armvision.sim import World
from armvision.vision.black import BlackJointEstimator
from armvision.vision.dark import BACKGROUND, DARK
from armvision.vision.joints import JointEstimate, NoRobotError

ARM = make_arm("black")
SKY = 178


@pytest.fixture(scope="module")
def world():
    with World("black", targets=False) as w:
        yield w


@pytest.fixture(scope="module")
def estimator():
    return BlackJointEstimator(fixed_q1=0.0)


@pytest.fixture(scope="module")
def free_estimator():
    return BlackJointEstimator(fixed_q1=None)


def render_at(world, q):
    world.set_q(q)
    return world.render()


def random_q(rng, n, q1=0.0):
    q = rng.uniform(ARM.lower, ARM.upper, size=(n, 4))
    if q1 is not None:
        q[:, 0] = q1
    return q


def shift(image, du, dv):
    """The image moved by whole pixels, sky grey filling the gap."""
    out = np.full_like(image, SKY)
    h, w = image.shape[:2]
    out[max(dv, 0) : h + min(dv, 0), max(du, 0) : w + min(du, 0)] = image[
        max(-dv, 0) : h + min(-dv, 0), max(-du, 0) : w + min(-du, 0)
    ]
    return out


@pytest.mark.slow
def test_dark_pixels_are_the_arm_even_at_the_lowest_light(estimator):
    # Segmentation ids say what each pixel shows. The lowest light (t = 0) is the hard
    # case: the base's shaded side is then as dark as the arm, and the targets' unlit
    # sides are dim. (Segmentation renders are slow, so one instant only.)
    with World("black") as w:
        arm_geoms = [w.model.geom(n).id for n in ("link1", "link3", "link4")]
        arm_geoms += [w.model.geom(f"sphere_{n}").id for n in ("yellow", "blue", "green", "red")]
        target = [w.model.geom("target").id, w.model.geom("box").id]
        w.set_time(0.0)
        w.set_q([0.0, 0.9, 0.4, -0.7])
        yy, xx = np.mgrid[:800, :800]
        uv = np.column_stack([xx.ravel(), yy.ravel()])
        images = w.render()
        frames = estimator.frames(*images)
        for c, (image, frame) in enumerate(zip(images, frames, strict=True)):
            seg = w.render_camera(c, segmentation=True).ravel()
            classes = frame.classes_at(uv)
            on_arm = np.isin(seg, arm_geoms)
            assert np.mean(classes[on_arm] == DARK) > 0.99
            assert np.all(classes[~on_arm] != DARK)
            assert np.any(image.reshape(-1, 3)[seg == w.model.geom("base").id].max(axis=1) < 20)
            assert not np.any(classes[np.isin(seg, target)] == DARK)
            assert np.all(classes[seg == -1] == BACKGROUND)  # the sky


def test_silhouette_points_lie_on_the_model_outline(world, estimator):
    # With the true q as the previous estimate the fit hardly moves: the outline model
    # (perspective sphere images, cylinder contour lines) explains every point.
    q = np.array([0.0, 0.6, -0.5, 0.9])
    estimate = estimator.estimate(*render_at(world, q), prev=JointEstimate.from_q(q, ARM))
    assert estimate.residual_px < 0.5
    np.testing.assert_allclose(estimate.q, q, atol=0.005)
    np.testing.assert_allclose(estimate.offset_px, 0.0, atol=0.2)


def test_single_frames_at_random_q_are_centimetre_accurate(world, estimator, rng):
    # A smoke version of benchmarks/bench_black.py (which runs 300 q).
    errors = []
    for q in random_q(rng, 15):
        estimate = estimator.estimate(*render_at(world, q))
        assert estimate.q[0] == 0.0
        errors.append(np.linalg.norm(estimate.ee_base - kinematics.fk(ARM, q)))
    assert np.median(errors) < 0.01 and np.max(errors) < 0.05


def test_q1_free_single_frames_and_the_twin_rule(world, free_estimator, rng):
    errors = []
    for q in random_q(rng, 8, q1=None):
        estimate = free_estimator.estimate(*render_at(world, q))
        assert abs(estimate.q[0]) <= np.pi / 2 + 1e-9  # the |q1| <= pi/2 twin
        errors.append(np.linalg.norm(estimate.ee_base - kinematics.fk(ARM, q)))
    assert np.median(errors) < 0.02


@pytest.mark.parametrize("q", [(0.72, -0.37, 1.56, 1.51), (2.16, -0.24, 1.51, 1.49)])
def test_q1_free_near_the_q2_singularity(world, free_estimator, q):
    # Link 3 nearly horizontal: q2 and q1 barely move it, only its twist (link 4's plane)
    # tells them apart, so the search must scan the twist, not q1.
    q = np.array(q)
    estimate = free_estimator.estimate(*render_at(world, q))
    assert np.linalg.norm(estimate.ee_base - kinematics.fk(ARM, q)) < 0.03
    assert estimate.residual_px < 0.6


def test_twin_follows_the_previous_estimate(world, free_estimator):
    q = np.array([0.5, 0.4, 0.3, -0.6])
    images = render_at(world, q)
    np.testing.assert_allclose(free_estimator.estimate(*images).q, q, atol=0.03)
    near_twin = JointEstimate.from_q(kinematics.twin(q) + 0.02, ARM)
    tracked = free_estimator.estimate(*images, prev=near_twin)
    np.testing.assert_allclose(tracked.q, kinematics.twin(q), atol=0.03)


def test_a_calibration_shift_is_measured_and_absorbed(world, estimator):
    q = np.array([0.0, 0.6, -0.5, 0.9])
    image1, image2 = render_at(world, q)
    plain = estimator.estimate(image1, image2)
    moved = estimator.estimate(shift(image1, 2, 3), shift(image2, -1, 3))
    np.testing.assert_allclose(moved.offset_px - plain.offset_px, [[2, 3], [-1, 3]], atol=0.3)
    ee = kinematics.fk(ARM, q)
    assert np.linalg.norm(moved.ee_base - ee) < 0.02
    # Without the offset in the model the same shift costs decimetres.
    from dataclasses import replace

    rigid = BlackJointEstimator(
        fixed_q1=0.0, settings=replace(estimator.settings, estimate_offset=False)
    )
    assert (
        np.linalg.norm(rigid.estimate(shift(image1, 2, 3), shift(image2, -1, 3)).ee_base - ee)
        > 0.05
    )


def test_a_sphere_hidden_by_the_target_is_flagged_and_survived(estimator):
    q = np.array([0.0, 0.5, 0.6, -0.8])
    with World("black") as w:
        w.set_q(q)
        red_world = w.truth().spheres_base[3] + BASE_IN_WORLD
        in_front = red_world + 0.3 * (CAMERA1.C - red_world)
        w.place_targets(target_base=in_front - BASE_IN_WORLD, box_base=np.array([5.0, 5.0, 8.0]))
        images = w.render()
        fractions = w.visible_fractions()
    assert fractions[3, 0] < 0.1 and fractions[3, 1] > 0.5  # red hidden in camera 1 only
    estimate = estimator.estimate(*images)
    assert not estimate.visible[3, 0] and estimate.visible[3, 1]
    assert estimate.visible[:3].all()
    assert np.linalg.norm(estimate.ee_base - kinematics.fk(ARM, q)) < 0.02


def test_visibility_agrees_with_ray_casting(estimator, rng):
    agree, total = 0, 0
    with World("black") as w:
        for q in random_q(rng, 12):
            w.set_time(rng.uniform(0, 60))
            images = render_at(w, q)
            truth = w.visible_fractions()[:4]
            estimate = estimator.estimate(*images)
            clear = (truth > 0.5) | (truth < 0.05)  # leave the half-hidden out
            agree += np.count_nonzero((estimate.visible == (truth >= 0.1)) & clear)
            total += np.count_nonzero(clear)
    assert agree / total > 0.95


def test_the_ground_cutting_the_arm_is_not_taken_for_its_outline(world, estimator):
    # Link 4 hangs down to the ground, and half the red sphere is below it.
    from dataclasses import replace

    q = np.array([0.0, 1.55, 0.2, 1.55])
    images = render_at(world, q)
    assert world.truth().spheres_base[3, 2] + BASE_IN_WORLD[2] < 0
    estimate = estimator.estimate(*images)
    assert np.linalg.norm(estimate.ee_base - kinematics.fk(ARM, q)) < 0.01
    assert estimate.residual_px < 0.6
    # Taking the cut for an outline leaves residuals the model cannot explain.
    blind = BlackJointEstimator(
        fixed_q1=0.0, settings=replace(estimator.settings, scene_margin_m=-10.0)
    )
    assert blind.estimate(*images).residual_px > 1.0


def test_no_robot_is_a_clear_error(estimator):
    grey = np.full((800, 800, 3), SKY, np.uint8)
    with pytest.raises(NoRobotError, match="no arm"):
        estimator.estimate(grey, grey)


@pytest.mark.parametrize(
    "image, message",
    [
        (np.zeros((400, 400, 3), np.uint8), "800 x 800"),
        (np.zeros((800, 800), np.uint8), "3 colour channels"),
        (np.zeros((800, 800, 3), np.float32), "uint8"),
    ],
)
def test_wrong_images_are_clear_errors(world, estimator, image, message):
    good = render_at(world, np.zeros(4))[0]
    with pytest.raises(InputError, match=message):
        estimator.estimate(good, image)


def test_a_blank_camera_beside_a_real_one_is_a_stale_estimate(world, estimator):
    """A camera that sent nothing (all zero) does not refuse the pair; both blank does."""
    good = render_at(world, np.zeros(4))[0]
    blank = np.zeros((800, 800, 3), np.uint8)
    est = estimator.estimate(good, blank)
    assert est.flagged and "stale" in est.flags
    assert est.silhouette_points[1] == 0 and est.silhouette_points[0] > 0
    with pytest.raises(InputError, match="dark over 100%"):
        estimator.estimate(blank, blank)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="fixed_q1"):
        BlackJointEstimator(fixed_q1=float("nan"))


@pytest.mark.slow
def test_tracking_the_task_trajectory_is_accurate():
    from armvision.sim.trajectories import task21
    from armvision.tasks.metrics import joint_errors

    estimator = BlackJointEstimator(fixed_q1=0.0)
    estimates, truths = [], []
    prev = None
    with World("black") as w:
        for i in range(90):  # 3 s of task 4.3, light sweep and targets on
            w.set_joint_command(task21((i + 1) / 30))
            w.step()
            prev = estimator.estimate(*w.render(), prev=prev)
            estimates.append(prev.q)
            truths.append(w.q)
    errors = joint_errors(np.array(estimates), np.array(truths))
    assert np.abs(errors).max() < 0.02
    assert np.sqrt(np.mean(errors**2, axis=0)).max() < 0.005


def test_an_arm_with_no_outline_is_held_or_refused(world, estimator):
    # Everything around the dark arm painted orange (as if a target covered it all):
    # the arm is there, but no boundary pixel borders the background.
    q = np.array([0.0, 0.5, 0.4, -0.6])
    images = render_at(world, q)
    covered = []
    for image in images:
        out = image.copy()
        out[image.max(axis=2) > 40] = (9, 102, 201)
        covered.append(out)
    with pytest.raises(NoRobotError, match="no arm outline"):
        estimator.estimate(*covered)
    prev = JointEstimate.from_q(q + 0.01, ARM)
    held = estimator.estimate(*covered, prev=prev)
    np.testing.assert_allclose(held.q[1:], prev.q[1:])
    assert held.held[1:].all() and not held.held[0] and np.isnan(held.residual_px)
