"""Pieces every model-fitting estimator shares besides the solver.

The twin rule of the arm's joint estimators and the algebraic circle fit. The robust
least-squares solver itself (Huber loss, damping, bounds, prior, parameter sigmas) is
:mod:`armvision.vision.solver`.
"""

from __future__ import annotations

import numpy as np

from armvision import kinematics

Array = np.ndarray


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


def fit_circle(points: Array) -> tuple[Array, float]:
    """Algebraic (Kasa) least-squares circle through ``points`` (N >= 3, 2): centre, radius.

    Minimises ``sum (|p - c|^2 - r^2)^2``. With coordinates ``(u, v)`` about the points'
    mean, the centre ``(a, b)`` solves
    ``[[Suu, Suv], [Suv, Svv]] (a, b) = (Suuu + Suvv, Svvv + Suuv) / 2`` and
    ``r^2 = a^2 + b^2 + (Suu + Svv) / N`` (sums over the points). Collinear or coincident
    points give their mean and radius 0.
    """
    m = points.mean(axis=0)
    u, v = points[:, 0] - m[0], points[:, 1] - m[1]
    uu, vv, uv = u * u, v * v, u * v
    suu, svv, suv = uu.sum(), vv.sum(), uv.sum()
    ru, rv = 0.5 * (u @ (uu + vv)), 0.5 * (v @ (uu + vv))
    det = suu * svv - suv * suv
    if abs(det) < 1e-12:
        return m, 0.0
    a = (svv * ru - suv * rv) / det
    b = (suu * rv - suv * ru) / det
    return np.array([a + m[0], b + m[1]]), float(np.sqrt(a * a + b * b + (suu + svv) / len(u)))


def fit_circle_shift(points: Array, centre: Array, radius: float, iterations: int = 3) -> Array:
    """Shift ``delta`` of a circle of known centre and radius that best fits ``points``.

    Minimises ``sum (|p - (centre + delta)| - radius)^2`` by Gauss-Newton (the residual's
    gradient in delta is minus the unit vector from the centre to the point).
    """
    delta = np.zeros(2)
    for _ in range(iterations):
        d = points - (centre + delta)
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        n = d / np.maximum(dist, 1e-9)[:, None]
        a, b, c = n[:, 0] @ n[:, 0] + 1e-9, n[:, 0] @ n[:, 1], n[:, 1] @ n[:, 1] + 1e-9
        g = n.T @ (dist - radius)
        det = a * c - b * b
        step = np.array([c * g[0] - b * g[1], a * g[1] - b * g[0]]) / det
        delta += step
        if np.abs(step).max() < 1e-3:
            break
    return delta
