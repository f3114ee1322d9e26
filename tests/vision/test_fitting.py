"""The twin rule and the circle fit every estimator shares."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from armvision import kinematics
from armvision.robot import make_arm
from armvision.vision.fitting import fit_circle, joint_distance, resolve_twin

ARM = make_arm()


def test_without_a_previous_estimate_q1_is_within_a_right_angle():
    q = np.array([0.4, 0.3, -0.2, 0.1])
    np.testing.assert_allclose(resolve_twin(q, None), q, atol=1e-15)
    far = np.array([2.5, 0.3, -0.2, 0.1])
    np.testing.assert_allclose(resolve_twin(far, None), [2.5 - np.pi, -0.3, 0.2, -0.1])
    # q1 is wrapped first: 2 pi + 0.4 is 0.4.
    np.testing.assert_allclose(resolve_twin(q + [2 * np.pi, 0, 0, 0], None), q, atol=1e-12)
    # Exactly a right angle keeps q.
    edge = np.array([np.pi / 2, 0.2, 0.0, 0.0])
    np.testing.assert_allclose(resolve_twin(edge, None), edge, atol=1e-15)


def test_with_a_previous_estimate_the_nearer_twin_wins():
    q = np.array([0.3, 0.5, -0.4, 0.2])
    twin = kinematics.twin(q)
    np.testing.assert_allclose(resolve_twin(q, q + 0.05), q)
    np.testing.assert_allclose(resolve_twin(q, twin + 0.05), twin)
    np.testing.assert_allclose(resolve_twin(twin, q - 0.05), q)  # whichever the fit gave


@pytest.mark.parametrize("prev_q1, expected", [(3.1, np.pi), (-3.1, -np.pi)])
def test_q1_at_pi_is_reported_on_the_side_of_the_previous_estimate(prev_q1, expected):
    # +pi and -pi are one angle; the one nearer the previous estimate is reported, so
    # the step between frames stays small.
    prev = np.array([prev_q1, 0.2, 0.3, -0.1])
    for q1 in (np.pi, -np.pi):
        out = resolve_twin(np.array([q1, 0.2, 0.3, -0.1]), prev)
        assert out[0] == pytest.approx(expected, abs=1e-12)
        np.testing.assert_allclose(out[1:], [0.2, 0.3, -0.1])


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_q1_across_the_wrap_stays_with_the_previous_estimate(sign):
    # Estimate just past the wrap from a previous one just before it: the same q, not
    # its twin, with q1 reported in [-pi, pi).
    prev = np.array([sign * (np.pi - 0.02), 0.2, 0.3, -0.1])
    q = np.array([-sign * (np.pi - 0.01), 0.2, 0.3, -0.1])
    out = resolve_twin(q, prev)
    assert -np.pi <= out[0] <= np.pi
    np.testing.assert_allclose(out[1:], q[1:])
    assert joint_distance(out, prev) == pytest.approx(0.03**2, abs=1e-12)
    # Its twin, near q1 = 0, would be far.
    assert joint_distance(kinematics.twin(q), prev) > 9.0


def test_joint_distance_wraps_q1_only():
    assert joint_distance([np.pi - 0.1, 0, 0, 0], [-np.pi + 0.1, 0, 0, 0]) == pytest.approx(0.04)
    assert joint_distance([0, 1.5, 0, 0], [0, -1.5, 0, 0]) == pytest.approx(9.0)


q_limits = st.tuples(
    st.floats(-4.0, 4.0),
    st.floats(-np.pi / 2, np.pi / 2),
    st.floats(-np.pi / 2, np.pi / 2),
    st.floats(-np.pi / 2, np.pi / 2),
).map(np.array)


@given(q=q_limits, prev=st.one_of(st.none(), q_limits))
def test_the_twin_rule_reports_the_same_arm(q, prev):
    out = resolve_twin(q, prev)
    assert -np.pi <= out[0] <= np.pi
    np.testing.assert_allclose(
        kinematics.sphere_centres(ARM, out), kinematics.sphere_centres(ARM, q), atol=1e-9
    )
    if prev is None:
        assert abs(out[0]) <= np.pi / 2 + 1e-12
    else:
        # Never farther from the previous estimate than the other member of the pair.
        assert joint_distance(out, prev) <= joint_distance(kinematics.twin(out), prev) + 1e-9


# -- circle fit --------------------------------------------------------------------------


@given(
    cx=st.floats(-500, 1500),
    cy=st.floats(-500, 1500),
    r=st.floats(2.0, 300.0),
    start=st.floats(0, 2 * np.pi),
    arc=st.floats(0.5, 2 * np.pi),
)
def test_the_circle_fit_is_exact_on_exact_arcs(cx, cy, r, start, arc):
    a = start + np.linspace(0, arc, 25)
    points = np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])
    centre, radius = fit_circle(points)
    np.testing.assert_allclose(centre, [cx, cy], atol=1e-6 * (1 + r))
    assert radius == pytest.approx(r, rel=1e-6)


def test_the_circle_fit_minimises_the_algebraic_distance(rng):
    a = rng.uniform(0, 2 * np.pi, 60)
    points = np.column_stack([40 + 9 * np.cos(a), -7 + 9 * np.sin(a)]) + rng.normal(0, 0.5, (60, 2))
    centre, radius = fit_circle(points)

    def algebraic(c, r):
        return np.sum((np.sum((points - c) ** 2, axis=1) - r * r) ** 2)

    best = algebraic(centre, radius)
    for dc in rng.normal(0, 0.05, (50, 3)):
        assert algebraic(centre + dc[:2], radius + dc[2]) >= best
    # The same circle as the linear least-squares form x^2 + y^2 = 2 a x + 2 b y + c.
    A = np.column_stack([2 * points, np.ones(len(points))])
    sol = np.linalg.lstsq(A, np.sum(points**2, axis=1), rcond=None)[0]
    np.testing.assert_allclose(centre, sol[:2], atol=1e-9)
    assert radius == pytest.approx(np.sqrt(sol[2] + sol[:2] @ sol[:2]), abs=1e-9)


def test_collinear_points_have_no_circle():
    points = np.column_stack([np.arange(5.0), 2 * np.arange(5.0)])
    centre, radius = fit_circle(points)
    assert radius == 0.0
    np.testing.assert_allclose(centre, points.mean(axis=0))
