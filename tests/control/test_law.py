import numpy as np
import pytest

from armvision import kinematics
from armvision.control.law import Damping, damped_pinv, limited_step, null_projector
from armvision.robot import make_arm

ARM = make_arm()
LOWER, UPPER = ARM.lower_array, ARM.upper_array


def random_q(rng, n):
    return rng.uniform(LOWER, UPPER, size=(n, 4))


def test_damped_inverse_is_the_pseudo_inverse_away_from_singularities(rng):
    damping = Damping(max_damping=0.1, threshold=0.5)
    checked = 0
    for q in random_q(rng, 200):
        J = kinematics.jacobian(ARM, q)
        if np.linalg.svd(J, compute_uv=False).min() < 0.5:
            continue
        np.testing.assert_allclose(damped_pinv(J, damping), np.linalg.pinv(J), atol=1e-12)
        checked += 1
    assert checked > 100


def test_damped_inverse_stays_bounded_at_a_singularity():
    # q = 0: the arm stands straight up, the Jacobian loses its z row (rank 2).
    J = kinematics.jacobian(ARM, np.zeros(4))
    assert np.linalg.matrix_rank(J, tol=1e-9) == 2
    damping = Damping(max_damping=0.1, threshold=0.5)
    near = kinematics.jacobian(ARM, np.array([0.0, 1e-4, 1e-4, 1e-4]))
    assert np.abs(np.linalg.pinv(near)).max() > 1e2  # the plain inverse blows up
    inv = damped_pinv(near, damping)
    # |J#| <= 1 / (2 lambda) for the damped direction; the others are 1 / sigma.
    assert np.linalg.norm(inv, 2) <= 1 / (2 * 0.1 * np.sqrt(1 - (1e-4 * 6.5 / 0.5) ** 2)) + 1e-6
    assert np.all(np.isfinite(damped_pinv(J, damping)))


def test_null_projector_properties(rng):
    for q in random_q(rng, 100):
        J = kinematics.jacobian(ARM, q)
        if np.linalg.svd(J, compute_uv=False).min() < 1e-3:
            continue
        P = null_projector(J, np.linalg.pinv(J))
        np.testing.assert_allclose(J @ P, 0.0, atol=1e-10)  # no task motion
        np.testing.assert_allclose(P @ P, P, atol=1e-10)  # a projector
        np.testing.assert_allclose(P, P.T, atol=1e-10)  # orthogonal
        assert np.trace(P) == pytest.approx(1.0, abs=1e-9)  # 4 joints - 3 task dims


def test_null_space_motion_leaves_the_end_effector_in_place(rng):
    q = np.array([0.4, -0.6, 0.5, 0.9])
    J = kinematics.jacobian(ARM, q)
    P = null_projector(J, np.linalg.pinv(J))
    z = rng.normal(size=4)
    dq = 1e-4 * P @ z
    moved = kinematics.fk(ARM, q + dq) - kinematics.fk(ARM, q)
    assert np.linalg.norm(moved) < 1e-7  # second order only
    assert np.linalg.norm(dq) > 1e-5


def test_limited_step_solves_the_task_when_it_can(rng):
    for q in random_q(rng, 50):
        q = np.clip(q, LOWER + 0.2, UPPER - 0.2)
        J = kinematics.jacobian(ARM, q)
        if np.linalg.svd(J, compute_uv=False).min() < 0.5:
            continue
        dx = 0.01 * rng.normal(size=3)
        step = limited_step(J, dx, q, LOWER, UPPER, max_step=0.5, damping=Damping())
        np.testing.assert_allclose(J @ step.dq, dx, atol=1e-12)
        assert not step.locked.any() and step.scale == 1.0


def test_a_joint_at_its_limit_is_locked_and_the_others_take_over():
    # Joints 1-3 turn the end effector about J2 and cannot change its distance from J2;
    # only joint 4 can. At q4's limit (the arm folded as far as it goes) a step asking
    # to come closer to J2 and sideways gets the sideways part from joints 1-3.
    q = np.array([0.3, -0.5, 0.4, UPPER[3]])
    J = kinematics.jacobian(ARM, q)
    radial = kinematics.fk(ARM, q) - np.array([0.0, 0.0, 2.5])
    radial /= np.linalg.norm(radial)
    sideways = J[:, 0] * 0.02 + J[:, 1] * 0.01
    sideways -= (sideways @ radial) * radial
    dx = sideways - 0.05 * radial
    assert (np.linalg.pinv(J) @ dx)[3] > 0  # unconstrained: joint 4 past its limit
    step = limited_step(J, dx, q, LOWER, UPPER, max_step=0.5)
    assert step.locked[3] and not step.locked[:3].any()
    assert step.dq[3] == 0.0
    assert np.all(q + step.dq <= UPPER) and np.all(q + step.dq >= LOWER)
    np.testing.assert_allclose(J @ step.dq, sideways, atol=1e-10)


def test_limited_step_respects_the_speed_limit_and_keeps_the_direction():
    q = np.array([0.1, -0.4, 0.3, 0.6])
    J = kinematics.jacobian(ARM, q)
    dx = np.array([1.0, -2.0, 0.5])
    free = limited_step(J, dx, q, LOWER - 10, UPPER + 10, max_step=100.0)
    capped = limited_step(J, dx, q, LOWER - 10, UPPER + 10, max_step=0.05)
    assert np.abs(capped.dq).max() == pytest.approx(0.05)
    np.testing.assert_allclose(capped.dq / capped.scale, free.dq, atol=1e-12)
    assert capped.scale < 1.0


def test_limited_step_never_leaves_the_limits(rng):
    for q in random_q(rng, 200):
        J = kinematics.jacobian(ARM, q)
        dx = rng.normal(size=3)
        step = limited_step(J, dx, q, LOWER, UPPER, max_step=0.16, damping=Damping())
        assert np.all(q + step.dq >= LOWER - 1e-12) and np.all(q + step.dq <= UPPER + 1e-12)
        assert np.abs(step.dq).max() <= 0.16 + 1e-12
        assert np.all(np.isfinite(step.dq))
