"""Pieces every model-fitting estimator shares.

The Huber loss, the twin rule, and how well the images determine each parameter.

The residual vectors these functions take end with ``n_prior`` prior residuals (the
continuity prior, already divided by its sigma); the image residuals before them, in px,
get the Huber loss, the prior's a plain square.
"""

from __future__ import annotations

import numpy as np

from armvision import kinematics

Array = np.ndarray


def huber_weights(r: Array, delta: float, n_prior: int) -> Array:
    """IRLS weights of the Huber loss.

    1 for image residuals within ``delta`` px, ``delta / |r|`` beyond; 1 for the last
    ``n_prior`` (prior) residuals.
    """
    w = np.ones_like(r)
    a = np.abs(r[: len(r) - n_prior])
    w[: len(r) - n_prior] = np.where(a <= delta, 1.0, delta / np.maximum(a, 1e-12))
    return w


def huber_cost(r: Array, delta: float, n_prior: int) -> float:
    """Huber cost of the image residuals plus half the squares of the prior's."""
    a = np.abs(r[: len(r) - n_prior])
    image = np.where(a <= delta, 0.5 * a * a, delta * (a - 0.5 * delta)).sum()
    return float(image + 0.5 * np.sum(r[len(r) - n_prior :] ** 2))


def joint_distance(a: Array, b: Array) -> float:
    """Squared distance of two joint vectors, q1's difference wrapped to [-pi, pi)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d[0] = kinematics.wrap_angle(d[0])
    return float(np.sum(d * d))


def resolve_twin(q: Array, q_prev: Array | None) -> Array:
    """The member of ``{q, twin(q)}`` to report (SPEC section 1).

    Both put every sphere and link in the same place. With a previous estimate, the one
    nearer it (and of q1 = +pi and -pi, the same angle, the nearer); without, the one
    with |q1| <= pi/2.
    """
    q = np.array(q, dtype=float)
    q[0] = kinematics.wrap_angle(q[0])
    twin = kinematics.twin(q)
    if q_prev is None:
        return q if abs(q[0]) <= np.pi / 2 else twin
    chosen = min((q, twin), key=lambda c: joint_distance(c, q_prev)).copy()
    alt = chosen[0] - np.copysign(2 * np.pi, chosen[0])
    if abs(alt) <= np.pi + 1e-9 and abs(alt - q_prev[0]) < abs(chosen[0] - q_prev[0]):
        chosen[0] = alt
    return chosen


def parameter_sigmas(jacobian: Array) -> Array | None:
    """Standard deviation of each fitted parameter from the image-only Jacobian.

    With 1 px of noise per residual, the square roots of the diagonal of
    ``(J^T J)^-1``; None when the images do not determine the parameters at all (fewer
    residuals than parameters, or a singular ``J^T J``).
    """
    n = jacobian.shape[1]
    if len(jacobian) < n:
        return None
    H = jacobian.T @ jacobian
    try:
        return np.sqrt(np.abs(np.diag(np.linalg.inv(H + 1e-12 * np.eye(n)))))
    except np.linalg.LinAlgError:
        return None
