"""The bounded robust least-squares solver every model-fitting estimator uses.

Minimises over parameters ``x`` (P,) inside a box ``lower <= x <= upper``::

    cost(x) = sum_i huber(r_i(x); delta) + 1/2 sum_j ((x_j - c_j) / sigma_j)^2

``r`` are image residuals (px) from the estimator's model, ``huber(a) = a^2 / 2`` for
``|a| <= delta`` and ``delta (|a| - delta / 2)`` beyond; the second sum is an optional
Gaussian prior (centre ``c``, sigma per parameter; differences of angle parameters
wrapped to [-pi, pi)). The method is Levenberg-Marquardt on the iteratively reweighted
(IRLS) normal equations:

1. Huber weights ``w_i = min(1, delta / |r_i|)`` (1 for the prior's rows);
   ``H = J^T W J``, ``g = J^T W r``.
2. Parameters at a bound that the gradient pushes further out are held (an active set:
   stepping them and clipping would stall the fit).
3. The step solves ``(H + mu diag(diag(H) + floor)) dx = -g`` on the free parameters and
   is clipped to the box. A step that does not lower the cost is retried with ``mu``
   ten times larger (up to ``damping_tries`` times); an accepted one divides ``mu`` by
   ten (not below 1e-9).
4. Stop after ``max_iterations``; when the step is below ``step_tolerance`` (judged
   before trying it when ``mu <= converged_damping``, after accepting it otherwise);
   when no damping lowers the cost; or when an accepted step gains less than
   ``gain_tolerance (1 + cost)``.

With 1 px of independent noise per image residual, the covariance of the solution is
``(J^T J)^-1`` over the image rows (the prior left out: it says what the images
determine, :meth:`Solution.sigmas`).

Why not :func:`scipy.optimize.least_squares`: it has box bounds and a Huber loss, but its
per-call overhead was about 1 ms (``trf``; 0.8 ms ``dogbox``) on a 4-parameter,
300-residual problem where this loop takes 0.1 ms, and the joint estimator runs one to
three fits in its 3.5 ms per frame pair.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from armvision.kinematics import wrap_angle

Array = np.ndarray
T = TypeVar("T")
#: The model: parameters (P,) -> image residuals (N,), px, their Jacobian (N, P), and
#: whatever else the estimator wants back with the solution.
Residuals = Callable[[Array], tuple[Array, Array, T]]


@dataclass(frozen=True)
class SolverSettings:
    """How the solver damps, retries and stops.

    Attributes
    ----------
    huber_px : float
        Image residuals beyond this (px) count linearly, not quadratically.
    max_iterations : int
        Accepted steps at most.
    step_tolerance : float
        A step whose largest component is below this (units of the parameters) ends the
        fit.
    initial_damping : float
        ``mu`` of the first step.
    damping_tries : int
        Steps tried per iteration, ``mu`` ten times larger each time, before giving up.
    diagonal_floor : float
        Added to ``diag(H)`` in the damping term, so a parameter the residuals do not
        see is still damped.
    converged_damping : float
        A step below ``step_tolerance`` counts as converged without being tried when
        ``mu`` is at most this (a nearly undamped Gauss-Newton step); more damped small
        steps are tried, and the fit ends after accepting one.
    gain_tolerance : float
        The fit ends when an accepted step lowers the cost by less than this times
        ``1 + cost`` (0: never).
    """

    huber_px: float = 1.0
    max_iterations: int = 20
    step_tolerance: float = 1e-5
    initial_damping: float = 1e-4
    damping_tries: int = 6
    diagonal_floor: float = 1e-9
    converged_damping: float = np.inf
    gain_tolerance: float = 1e-6


@dataclass(frozen=True)
class Prior:
    """A Gaussian prior on the parameters.

    Attributes
    ----------
    centre : ndarray, shape (P,)
    sigma : ndarray, shape (P,)
        A parameter this far from its centre costs as much as a 1 px image residual.
    angles : ndarray, shape (P,), bool, or None
        Parameters whose difference to the centre is wrapped to [-pi, pi).
    """

    centre: Array
    sigma: Array
    angles: Array | None = None

    def residuals(self, x: Array) -> Array:
        """``(x - centre) / sigma``, angle differences wrapped, shape (P,)."""
        diff = x - self.centre
        if self.angles is not None:
            diff[self.angles] = wrap_angle(diff[self.angles])
        return diff / self.sigma


@dataclass(frozen=True)
class Solution(Generic[T]):
    """Where the solver stopped.

    Attributes
    ----------
    x : ndarray, shape (P,)
    cost : float
        Huber cost of the image residuals plus the prior's half squares.
    residuals : ndarray, shape (N,), px
        Image residuals at ``x`` (the prior's left out).
    jacobian : ndarray, shape (N, P)
        Their Jacobian at ``x``.
    extra : T
        What the model returned with them.
    iterations : int
        Accepted steps.
    converged : bool
        Stopped before ``max_iterations``: by a step or gain below tolerance, or because
        no damped step lowered the cost (a minimum, to the cost's float precision).
    """

    x: Array
    cost: float
    residuals: Array
    jacobian: Array
    extra: T
    iterations: int
    converged: bool

    @property
    def rms_px(self) -> float:
        """Root-mean-square image residual, px (inf without residuals)."""
        return float(np.sqrt(np.mean(self.residuals**2))) if self.residuals.size else np.inf

    def covariance(self) -> Array | None:
        """``(J^T J)^-1`` of the image rows: the covariance with 1 px noise per residual.

        None when the images do not determine the parameters at all (fewer residuals
        than parameters, or a singular ``J^T J``).
        """
        return image_covariance(self.jacobian)

    def sigmas(self) -> Array | None:
        """Standard deviation of each parameter, shape (P,), or None (see covariance)."""
        return parameter_sigmas(self.jacobian)


def huber_weights(r: Array, delta: float, n_prior: int = 0) -> Array:
    """IRLS weights of the Huber loss, shape (N,).

    1 for residuals within ``delta``, ``delta / |r|`` beyond; 1 for the last ``n_prior``
    (prior) residuals.
    """
    w = np.ones_like(r)
    a = np.abs(r[: len(r) - n_prior])
    w[: len(r) - n_prior] = np.where(a <= delta, 1.0, delta / np.maximum(a, 1e-12))
    return w


def huber_cost(r: Array, delta: float, n_prior: int = 0) -> float:
    """Huber cost of the residuals plus half the squares of the last ``n_prior``."""
    a = np.abs(r[: len(r) - n_prior])
    image = np.where(a <= delta, 0.5 * a * a, delta * (a - 0.5 * delta)).sum()
    return float(image + 0.5 * np.sum(r[len(r) - n_prior :] ** 2))


def image_covariance(jacobian: Array) -> Array | None:
    """``(J^T J + 1e-12 I)^-1`` for a Jacobian (N, P), or None (see Solution.covariance)."""
    n = jacobian.shape[1]
    if len(jacobian) < n:
        return None
    H = jacobian.T @ jacobian
    try:
        return np.linalg.inv(H + 1e-12 * np.eye(n))
    except np.linalg.LinAlgError:
        return None


def parameter_sigmas(jacobian: Array) -> Array | None:
    """Square roots of the diagonal of :func:`image_covariance`, shape (P,), or None."""
    cov = image_covariance(jacobian)
    return None if cov is None else np.sqrt(np.abs(np.diag(cov)))


def posterior_sigmas(jacobian: Array, prior: Prior) -> Array:
    """1-sigma of each parameter at a fit, images and ``prior`` together, shape (P,).

    From the cost's Gauss-Newton Hessian ``J^T J + diag(1 / sigma^2)``: the image
    residuals weighed as the cost does (1 px, within the Huber threshold), the prior as
    its half squares.
    """
    H = jacobian.T @ jacobian + np.diag(1.0 / np.asarray(prior.sigma, float) ** 2)
    return np.sqrt(np.abs(np.diag(np.linalg.inv(H))))


def solve(
    residuals: Residuals[T],
    x0: Array,
    settings: SolverSettings,
    bounds: tuple[Array, Array] | None = None,
    prior: Prior | None = None,
) -> Solution[T]:
    """Minimise the bounded Huber cost of ``residuals`` from ``x0`` (see the module).

    Parameters
    ----------
    residuals : callable
        ``x (P,) -> (r (N,) px, J (N, P), extra)``.
    x0 : ndarray, shape (P,)
        The start; clipped to the box.
    settings : SolverSettings
    bounds : (lower, upper), each ndarray of shape (P,), optional
        The box (``-inf`` / ``inf`` for an unbounded parameter); None: unbounded.
    prior : Prior, optional

    Returns
    -------
    Solution
    """
    n = len(x0)
    if bounds is None:
        lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
    else:
        lower, upper = (np.asarray(b, dtype=float) for b in bounds)
    n_prior = 0 if prior is None else n
    prior_rows = None if prior is None else np.diag(1 / np.asarray(prior.sigma, dtype=float))
    delta, tol = settings.huber_px, settings.step_tolerance

    def evaluate(x: Array) -> tuple[Array, Array, T, float]:
        r, J, extra = residuals(x)
        if prior is not None:
            r = np.concatenate([r, prior.residuals(x)])
            J = np.concatenate([J, prior_rows])
        return r, J, extra, huber_cost(r, delta, n_prior)

    diag = np.arange(n)
    x = np.clip(x0, lower, upper)
    r, J, extra, cost = evaluate(x)
    mu = settings.initial_damping
    iterations, converged = 0, True
    for _ in range(settings.max_iterations):
        JW = J * huber_weights(r, delta, n_prior)[:, None]
        H = JW.T @ J
        g = JW.T @ r
        free = ~(((x <= lower) & (g > 0)) | ((x >= upper) & (g < 0)))
        all_free = bool(free.all())
        diagonal = np.diag(H).copy()
        accepted = small = False
        for _ in range(settings.damping_tries):
            damped = H.copy()
            damped[diag, diag] += mu * (diagonal + settings.diagonal_floor)
            if all_free:
                step = -np.linalg.solve(damped, g)
            else:
                step = np.zeros(n)
                step[free] = -np.linalg.solve(damped[np.ix_(free, free)], g[free])
            x_new = np.clip(x + step, lower, upper)
            small = bool(np.abs(x_new - x).max() < tol) if n else True
            if small and mu <= settings.converged_damping:
                break
            r_new, J_new, extra_new, cost_new = evaluate(x_new)
            if cost_new <= cost:
                accepted = True
                break
            mu *= 10
        if not accepted:
            break
        gain = cost - cost_new
        x, r, J, extra, cost = x_new, r_new, J_new, extra_new, cost_new
        iterations += 1
        mu = max(mu / 10, 1e-9)
        if small or gain < settings.gain_tolerance * (1 + cost):
            break
    else:
        converged = False
    m = len(r) - n_prior
    return Solution(x, cost, r[:m], J[:m], extra, iterations, converged)
