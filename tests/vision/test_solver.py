"""The bounded robust least-squares solver on problems with known answers."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import least_squares, lsq_linear

from armvision.vision import solver
from armvision.vision.solver import Prior, SolverSettings, posterior_sigmas, solve

TIGHT = SolverSettings(max_iterations=200, step_tolerance=1e-12, gain_tolerance=0.0)
#: The target detector's rules: small damped steps are tried, no gain test.
TARGET_RULES = SolverSettings(
    max_iterations=200,
    step_tolerance=1e-12,
    initial_damping=1e-3,
    damping_tries=8,
    diagonal_floor=1e-6,
    converged_damping=1e-2,
    gain_tolerance=0.0,
)


def linear(A, y):
    """The residuals of ``A x - y`` as the solver's model."""
    return lambda x: (A @ x - y, A, None)


def problem(rng, n=120, p=3, noise=0.3):
    A = rng.normal(size=(n, p)) * [1.0, 3.0, 0.5][:p]
    x_true = rng.normal(size=p)
    return A, x_true, A @ x_true + noise * rng.normal(size=n)


def huber_gradient(A, r, delta):
    """J^T psi(r): zero at a minimum of the Huber cost (psi = r clipped to +-delta)."""
    return A.T @ np.clip(r, -delta, delta)


def test_outliers_are_discounted_and_the_huber_optimum_is_reached(rng):
    A, x_true, y = problem(rng)
    y[:12] += rng.choice([-1, 1], 12) * rng.uniform(20, 60, 12)  # 10 % gross outliers
    fit = solve(linear(A, y), np.zeros(3), TIGHT)
    plain = np.linalg.lstsq(A, y, rcond=None)[0]
    assert np.abs(fit.x - x_true).max() < 0.1
    assert np.abs(plain - x_true).max() > 0.5  # what the outliers do without the loss
    np.testing.assert_allclose(huber_gradient(A, fit.residuals, 1.0), 0.0, atol=1e-8)
    assert fit.converged
    # The same optimum as scipy's Huber least squares (a convex problem: one minimum).
    ref = least_squares(
        lambda x: A @ x - y, np.zeros(3), loss="huber", f_scale=1.0, xtol=1e-14, ftol=1e-14
    )
    np.testing.assert_allclose(fit.x, ref.x, atol=1e-7)
    np.testing.assert_allclose(fit.cost, ref.cost, rtol=1e-10)


def test_the_target_rules_reach_the_same_optimum(rng):
    A, _, y = problem(rng)
    y[:12] += 40.0
    a = solve(linear(A, y), np.zeros(3), TIGHT)
    b = solve(linear(A, y), np.zeros(3), TARGET_RULES)
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)


def test_active_bounds_match_bounded_linear_least_squares(rng):
    A, x_true, y = problem(rng)
    lower = x_true + [-1.0, 0.2, -1.0]  # the unbounded optimum lies outside in x[1]
    upper = x_true + [1.0, 1.0, -0.3]  # ... and in x[2]
    wide = SolverSettings(huber_px=1e9, max_iterations=200, step_tolerance=1e-12)
    fit = solve(linear(A, y), np.zeros(3), wide, (lower, upper))
    ref = lsq_linear(A, y, bounds=(lower, upper), tol=1e-14)
    np.testing.assert_allclose(fit.x, ref.x, atol=1e-8)
    assert fit.x[1] == lower[1] and fit.x[2] == upper[2]
    g = A.T @ fit.residuals  # the cost's gradient: zero where free, outward at a bound
    assert abs(g[0]) < 1e-6 and g[1] > 0 and g[2] < 0


def test_the_prior_block_is_the_regularised_closed_form(rng):
    A, _, y = problem(rng, n=40)
    centre, sigma = rng.normal(size=3), np.array([0.05, 0.5, 5.0])
    wide = SolverSettings(huber_px=1e9, max_iterations=200, step_tolerance=1e-12)
    fit = solve(linear(A, y), np.zeros(3), wide, prior=Prior(centre, sigma))
    W = np.diag(1 / sigma**2)
    expected = np.linalg.solve(A.T @ A + W, A.T @ y + W @ centre)
    np.testing.assert_allclose(fit.x, expected, atol=1e-9)
    r = A @ fit.x - y
    expected_cost = 0.5 * r @ r + 0.5 * np.sum(((fit.x - centre) / sigma) ** 2)
    np.testing.assert_allclose(fit.cost, expected_cost, rtol=1e-12)
    assert fit.residuals.shape == (40,) and fit.jacobian.shape == (40, 3)  # images only


def test_posterior_sigmas_are_the_linear_posterior_ones(rng):
    A = rng.normal(size=(30, 3))
    sigma = np.array([0.05, 0.5, 5.0])
    expected = np.sqrt(np.diag(np.linalg.inv(A.T @ A + np.diag(1 / sigma**2))))
    got = posterior_sigmas(A, Prior(np.zeros(3), sigma))
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    # A parameter the residuals do not see keeps its prior's sigma.
    A[:, 2] = 0.0
    assert posterior_sigmas(A, Prior(np.zeros(3), sigma))[2] == pytest.approx(5.0)


def test_angle_priors_wrap():
    # The data say -pi + 0.03, the prior pi - 0.01: the same angle 0.04 further down.
    # The optimum is their weighted mean across the wrap, not 2 pi away.
    a, centre = -np.pi + 0.03, np.pi - 0.01
    data = lambda x: (10.0 * (x - a), np.array([[10.0]]), None)  # noqa: E731
    prior = Prior(np.array([centre]), np.array([0.01]), np.array([True]))
    fit = solve(data, np.array([a]), TIGHT, prior=prior)
    expected = (100.0 * a + 1e4 * (centre - 2 * np.pi)) / (100.0 + 1e4)
    np.testing.assert_allclose(fit.x, [expected], atol=1e-9)
    np.testing.assert_allclose(prior.residuals(np.array([a])), [4.0], atol=1e-9)
    unwrapped = Prior(np.array([centre]), np.array([0.01]))
    assert unwrapped.residuals(np.array([a]))[0] < -600


def test_covariance_is_the_linear_least_squares_one(rng):
    # With 1 px noise per residual the spread of the solution is (A^T A)^-1.
    A, x_true, _ = problem(rng, n=60)
    wide = SolverSettings(huber_px=1e9)
    fits = np.array(
        [solve(linear(A, A @ x_true + rng.normal(size=60)), x_true, wide).x for _ in range(600)]
    )
    fit = solve(linear(A, A @ x_true), x_true, wide)
    expected = np.linalg.inv(A.T @ A)
    np.testing.assert_allclose(fit.covariance(), expected, rtol=1e-9)
    np.testing.assert_allclose(fit.sigmas(), np.sqrt(np.diag(expected)), rtol=1e-9)
    np.testing.assert_allclose(np.cov(fits.T), expected, atol=0.15 * np.abs(expected).max())
    np.testing.assert_allclose(fits.std(axis=0), fit.sigmas(), rtol=0.1)


def test_undetermined_parameters_have_no_sigma():
    assert solver.parameter_sigmas(np.ones((2, 3))) is None  # fewer rows than parameters
    sigma = solver.parameter_sigmas(np.column_stack([np.ones(5), np.zeros(5)]))
    assert sigma is not None and sigma[1] > 1e5  # a column the residuals do not see


def test_a_nonlinear_problem_converges_from_afar(rng):
    # A circle's centre and radius from noisy points with outliers: distances, not squares.
    angle = rng.uniform(0, 2 * np.pi, 80)
    points = np.array([3.0, -2.0]) + 5.0 * np.column_stack([np.cos(angle), np.sin(angle)])
    points += 0.05 * rng.normal(size=points.shape)
    points[:8] *= 1.5

    def circle(x):
        d = points - x[:2]
        dist = np.linalg.norm(d, axis=1)
        J = np.column_stack([-d / dist[:, None], -np.ones(len(d))])
        return dist - x[2], J, None

    fit = solve(circle, np.array([0.0, 0.0, 1.0]), SolverSettings(huber_px=0.2))
    np.testing.assert_allclose(fit.x, [3.0, -2.0, 5.0], atol=0.05)
    assert fit.converged and 0 < fit.iterations < 20


def test_starting_at_the_optimum_takes_no_step(rng):
    A, _, y = problem(rng)
    best = solve(linear(A, y), np.zeros(3), TIGHT).x
    again = solve(linear(A, y), best, SolverSettings())
    assert again.iterations == 0 and again.converged
    np.testing.assert_array_equal(again.x, best)


def test_the_start_is_clipped_into_the_box(rng):
    A, _, y = problem(rng)
    seen = []

    def model(x):
        seen.append(x.copy())
        return A @ x - y, A, None

    solve(model, np.array([5.0, -5.0, 0.0]), SolverSettings(), (-np.ones(3), np.ones(3)))
    assert np.all(np.abs(np.array(seen)) <= 1.0)


@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(4, 30),
    p=st.integers(1, 3),
)
def test_without_outliers_or_bounds_it_is_linear_least_squares(seed, n, p):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, p)) + np.eye(n, p) * 3.0  # well conditioned
    y = rng.normal(size=n)
    fit = solve(linear(A, y), np.zeros(p), SolverSettings(huber_px=1e9, step_tolerance=1e-12))
    np.testing.assert_allclose(fit.x, np.linalg.lstsq(A, y, rcond=None)[0], atol=1e-8)


@given(seed=st.integers(0, 2**32 - 1), width=st.floats(0.05, 2.0))
def test_bounded_huber_fits_satisfy_the_optimality_conditions(seed, width):
    # At a minimum of a convex cost in a box: the gradient is zero in free coordinates
    # and points out of the box at an active bound; the solution is inside the box.
    rng = np.random.default_rng(seed)
    A, _, y = problem(rng, n=30)
    y[:3] += 30.0
    centre = rng.normal(size=3)
    lower, upper = centre - width, centre + width
    fit = solve(linear(A, y), centre, TIGHT, (lower, upper))
    assert np.all((fit.x >= lower) & (fit.x <= upper))
    g = huber_gradient(A, fit.residuals, 1.0)
    free = (fit.x > lower) & (fit.x < upper)
    scale = 1e-6 * (1 + np.abs(A.T @ np.clip(y, -1, 1)).max())
    assert np.all(np.abs(g[free]) < scale)
    assert np.all(g[fit.x == lower] > -scale) and np.all(g[fit.x == upper] < scale)


@pytest.mark.parametrize("n_prior", [0, 3])
def test_huber_cost_and_weights(n_prior):
    r = np.array([0.5, -2.0, 4.0, 0.3, -0.2, 3.0])
    w = solver.huber_weights(r, 1.0, n_prior)
    image = len(r) - n_prior
    expected_w = np.where(np.abs(r) <= 1, 1.0, 1 / np.abs(r))
    expected_w[image:] = 1.0
    np.testing.assert_allclose(w, expected_w)
    a = np.abs(r[:image])
    expected = np.sum(np.where(a <= 1, a * a / 2, a - 0.5)) + 0.5 * np.sum(r[image:] ** 2)
    assert solver.huber_cost(r, 1.0, n_prior) == pytest.approx(expected)
