import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from armvision import kinematics as k
from armvision.robot import make_arm
from armvision.tasks.excerpt import FK_TABLE_EE, FK_TABLE_Q

ARM = make_arm()


def random_q(rng, n, scale=np.pi):
    return rng.uniform(-scale, scale, size=(n, 4))


def test_fk_reproduces_the_excerpt_table():
    # Source: report excerpt section 3.1, printed to two decimals.
    np.testing.assert_allclose(k.fk(ARM, FK_TABLE_Q), FK_TABLE_EE, atol=0.005)
    for q, ee in zip(FK_TABLE_Q, FK_TABLE_EE, strict=True):
        np.testing.assert_allclose(k.fk(ARM, q), ee, atol=0.005)


def rotation_chain(q):
    """SPEC section 1, written out independently with explicit matrices."""

    def rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    def rx(a):
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])

    def ry(a):
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    r1 = rz(q[0])
    r2 = r1 @ rx(q[1])
    r3 = r2 @ ry(q[2])
    r4 = r3 @ rx(q[3])
    z = np.array([0, 0, 1.0])
    j1 = np.zeros(3)
    j2 = j1 + r1 @ (2.5 * z)
    j4 = j2 + r3 @ (3.5 * z)
    ee = j4 + r4 @ (3 * z)
    spheres = [j1 + 0.35 * z, j2 + 0.3 * r2 @ z, j4 + 0.2 * r4 @ z, ee + 0.15 * r4 @ z]
    return np.array([j1, j2, j4, ee]), np.array(spheres)


def test_dh_chain_and_closed_form_agree(rng):
    q = random_q(rng, 300, scale=4.0)
    np.testing.assert_allclose(k.fk(ARM, q), k.fk_dh(ARM, q), atol=1e-12)
    np.testing.assert_allclose(k.joint_positions(ARM, q)[:, 3], k.fk(ARM, q), atol=1e-12)
    frames = k.dh_transforms(ARM, q)
    joints = k.joint_positions(ARM, q)
    np.testing.assert_allclose(frames[:, 2, :3, 3], joints[:, 1], atol=1e-12)  # J2
    np.testing.assert_allclose(frames[:, 3, :3, 3], joints[:, 2], atol=1e-12)  # J4
    for qi, ji in zip(q[:50], joints[:50], strict=True):
        expected_joints, expected_spheres = rotation_chain(qi)
        np.testing.assert_allclose(ji, expected_joints, atol=1e-12)
        np.testing.assert_allclose(k.sphere_centres(ARM, qi), expected_spheres, atol=1e-12)


def test_batch_matches_single_calls(rng):
    q = random_q(rng, 20)
    batch = k.fk(ARM, q)
    J = k.jacobian(ARM, q)
    for i in range(len(q)):
        np.testing.assert_allclose(k.fk(ARM, q[i]), batch[i], atol=1e-14)
        np.testing.assert_allclose(k.jacobian(ARM, q[i]), J[i], atol=1e-14)
    assert k.fk(ARM, q.reshape(4, 5, 4)).shape == (4, 5, 3)
    assert k.jacobian(ARM, q.reshape(4, 5, 4)).shape == (4, 5, 3, 4)
    assert k.sphere_centres(ARM, q).shape == (20, 4, 3)


def central_difference(f, q, h=1e-6):
    cols = []
    for i in range(4):
        dq = np.zeros(4)
        dq[i] = h
        cols.append((f(q + dq) - f(q - dq)) / (2 * h))
    return np.stack(cols, axis=-1)


def test_jacobian_matches_central_differences_at_250_random_q(rng):
    for q in random_q(rng, 250):
        numeric = central_difference(lambda x: k.fk(ARM, x), q)
        np.testing.assert_allclose(k.jacobian(ARM, q), numeric, atol=1e-6)


@pytest.mark.parametrize("sphere, moved_by", [(1, 2), (2, 4), (3, 4)])
def test_point_jacobian_of_spheres_matches_central_differences(rng, sphere, moved_by):
    for q in random_q(rng, 40):
        p = k.sphere_centres(ARM, q)[sphere]
        numeric = central_difference(lambda x: k.sphere_centres(ARM, x)[sphere], q)
        np.testing.assert_allclose(k.point_jacobian(ARM, q, p, moved_by), numeric, atol=1e-6)


def test_twin_puts_everything_in_the_same_place(rng):
    q = random_q(rng, 100, scale=np.pi / 2)
    t = k.twin(q)
    np.testing.assert_allclose(k.sphere_centres(ARM, t), k.sphere_centres(ARM, q), atol=1e-12)
    np.testing.assert_allclose(k.joint_positions(ARM, t), k.joint_positions(ARM, q), atol=1e-12)
    assert np.all(np.abs(t[:, 0]) <= np.pi)
    np.testing.assert_allclose(k.twin(t), q, atol=1e-12)


def test_blue_sphere_does_not_move_with_q3():
    q = np.array([0.4, 0.7, -1.2, 0.3])
    q_other = q + np.array([0, 0, 2.0, 0])
    np.testing.assert_allclose(k.sphere_centres(ARM, q)[1], k.sphere_centres(ARM, q_other)[1])


def test_red_green_distance_is_constant(rng):
    s = k.sphere_centres(ARM, random_q(rng, 100))
    np.testing.assert_allclose(np.linalg.norm(s[:, 3] - s[:, 2], axis=1), 2.95, atol=1e-12)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="shape"):
        k.fk(ARM, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="moved_by"):
        k.point_jacobian(ARM, np.zeros(4), np.zeros(3), 5)


def test_sphere_jacobians_single_and_batch_agree_with_central_differences(rng):
    q = random_q(rng, 30)
    centres, jac = k.sphere_jacobians(ARM, q)
    np.testing.assert_allclose(centres, k.sphere_centres(ARM, q), atol=1e-12)
    for i in range(len(q)):
        c1, j1 = k.sphere_jacobians(ARM, q[i])
        np.testing.assert_allclose(c1, centres[i], atol=1e-12)
        np.testing.assert_allclose(j1, jac[i], atol=1e-12)
        for s in range(4):
            numeric = central_difference(lambda x, s=s: k.sphere_centres(ARM, x)[s], q[i])
            np.testing.assert_allclose(j1[s], numeric, atol=1e-6)


# -- properties --------------------------------------------------------------------------

angle = st.floats(-np.pi / 2, np.pi / 2)
#: Joint vectors within the limits, the limits themselves drawn often.
q_in_limits = st.tuples(
    st.floats(-np.pi, np.pi),
    st.one_of(angle, st.sampled_from([-np.pi / 2, np.pi / 2])),
    st.one_of(angle, st.sampled_from([-np.pi / 2, np.pi / 2])),
    st.one_of(angle, st.sampled_from([-np.pi / 2, np.pi / 2])),
).map(np.array)


@given(q=q_in_limits)
def test_the_twin_of_any_q_puts_every_sphere_and_joint_in_the_same_place(q):
    t = k.twin(q)
    np.testing.assert_allclose(k.sphere_centres(ARM, t), k.sphere_centres(ARM, q), atol=1e-12)
    np.testing.assert_allclose(k.joint_positions(ARM, t), k.joint_positions(ARM, q), atol=1e-12)
    assert -np.pi <= t[0] < np.pi
    assert ARM.within_limits(t)


@given(q=q_in_limits)
def test_fk_within_and_at_the_limits_matches_the_rotation_chain(q):
    joints, spheres = rotation_chain(q)
    np.testing.assert_allclose(k.fk(ARM, q), joints[3], atol=1e-12)
    np.testing.assert_allclose(k.fk_dh(ARM, q), joints[3], atol=1e-12)
    np.testing.assert_allclose(k.sphere_centres(ARM, q), spheres, atol=1e-12)
    # Links keep their lengths; link 1 stays upright.
    lengths = np.linalg.norm(np.diff(joints, axis=0), axis=1)
    np.testing.assert_allclose(lengths, [2.5, 3.5, 3.0], atol=1e-12)
    np.testing.assert_allclose(joints[1], [0.0, 0.0, 2.5], atol=1e-12)


@given(q=q_in_limits)
def test_the_jacobian_matches_central_differences_anywhere(q):
    np.testing.assert_allclose(
        k.jacobian(ARM, q), central_difference(lambda x: k.fk(ARM, x), q), atol=1e-6
    )
