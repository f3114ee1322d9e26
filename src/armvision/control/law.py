"""Resolved-rate building blocks: damped pseudo-inverse, null-space projector, limits.

Pure functions of arrays. ``J`` is a task Jacobian, shape (m, n) (here the 3x4 position
Jacobian of the end effector, m/rad); joint vectors have shape (n,).

The damped least-squares (DLS) inverse (Nakamura and Hanafusa 1986; Maciejewski and
Klein 1988) is, from the singular value decomposition ``J = U diag(sigma) V^T``::

    J# = V diag(sigma / (sigma^2 + lambda^2)) U^T
    lambda^2 = (1 - (sigma_min / epsilon)^2) lambda_max^2   if sigma_min < epsilon, else 0

so it equals the Moore-Penrose pseudo-inverse away from singularities and stays bounded
(``|J#| <= 1 / (2 lambda)``) at them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Array = np.ndarray


@dataclass(frozen=True)
class Damping:
    """Settings of the damped least-squares inverse.

    Attributes
    ----------
    max_damping : float
        ``lambda_max``, in the units of ``J``'s singular values (m/rad).
    threshold : float
        ``epsilon``: damping starts when the smallest singular value falls below it.
    """

    max_damping: float = 0.1
    threshold: float = 0.5


def damping_factor(sigma_min: float, damping: Damping) -> float:
    """``lambda^2`` for the smallest singular value ``sigma_min`` (see the module docstring)."""
    if sigma_min >= damping.threshold:
        return 0.0
    return (1.0 - (sigma_min / damping.threshold) ** 2) * damping.max_damping**2


def damped_pinv(J: Array, damping: Damping | None = None) -> Array:
    """Damped least-squares inverse of ``J``.

    Parameters
    ----------
    J : ndarray, shape (m, n)
    damping : Damping, optional
        None gives the plain Moore-Penrose pseudo-inverse (``numpy.linalg.pinv``).

    Returns
    -------
    ndarray, shape (n, m)

    Examples
    --------
    >>> J = np.array([[1.0, 0.0], [0.0, 1e-6]])
    >>> bool(np.abs(damped_pinv(J, Damping(0.1, 0.5))).max() < 5.0)
    True
    """
    J = np.asarray(J, dtype=float)
    if damping is None:
        return np.linalg.pinv(J)
    U, sigma, Vt = np.linalg.svd(J, full_matrices=False)
    lam2 = damping_factor(float(sigma.min()) if sigma.size else 0.0, damping)
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(sigma > 0, sigma / (sigma**2 + lam2), 0.0)
    return (Vt.T * gain) @ U.T


def null_projector(J: Array, J_inv: Array) -> Array:
    """``I - J# J``: joint velocities through it leave the task (nearly) unchanged.

    Exact (``J (I - J# J) = 0``) for the plain pseudo-inverse of a full-rank ``J``;
    with damping, the leak into the task is of order ``lambda^2 / sigma^2``.

    Parameters
    ----------
    J : ndarray, shape (m, n)
    J_inv : ndarray, shape (n, m)

    Returns
    -------
    ndarray, shape (n, n)
    """
    return np.eye(J.shape[1]) - J_inv @ J


@dataclass(frozen=True)
class LimitedStep:
    """A joint step that respects the limits.

    Attributes
    ----------
    dq : ndarray, shape (n,), rad
        The step to add to q.
    locked : ndarray, shape (n,), bool
        Joints stopped at a limit this step (left out of the task's inverse).
    scale : float
        Factor (<= 1) the step was shrunk by to respect the speed limit.
    sigma_min : float
        Smallest singular value of the Jacobian of the free joints, m/rad.
    """

    dq: Array
    locked: Array
    scale: float
    sigma_min: float


def limited_step(
    J: Array,
    task_step: Array,
    q: Array,
    lower: Array,
    upper: Array,
    *,
    max_step: float,
    damping: Damping | None = None,
    secondary: Array | None = None,
) -> LimitedStep:
    """``dq = J# dx + (I - J# J) z`` within joint limits and a per-joint step limit.

    Joints the step would push past a limit are stopped at it and taken out of the
    inverse, and the rest solve for what remains of ``dx`` (an active set, at most n
    rounds), so a joint at its limit does not stall the others. The whole step is then
    scaled down, keeping its direction, if any joint would move more than ``max_step``.

    Parameters
    ----------
    J : ndarray, shape (m, n)
    task_step : ndarray, shape (m,)
        ``dx`` wanted this step (m).
    q, lower, upper : ndarray, shape (n,), rad
    max_step : float
        Largest joint change in one step, rad.
    damping : Damping, optional
    secondary : ndarray, shape (n,), optional
        ``z``: a joint step projected onto the task's null space.

    Returns
    -------
    LimitedStep
    """
    n = J.shape[1]
    free = np.ones(n, bool)
    dq = np.zeros(n)
    sigma_min = 0.0
    for _ in range(n):
        fixed = ~free
        dq[fixed] = np.clip(dq[fixed], lower[fixed] - q[fixed], upper[fixed] - q[fixed])
        J_free = J[:, free]
        remaining = task_step - J[:, fixed] @ dq[fixed]
        inv = damped_pinv(J_free, damping)
        sigma_min = float(np.linalg.svd(J_free, compute_uv=False).min()) if free.any() else 0.0
        step = inv @ remaining
        if secondary is not None:
            step = step + null_projector(J_free, inv) @ secondary[free]
        dq[free] = step
        target = q + dq
        over = free & ((target < lower) | (target > upper))
        if not over.any():
            break
        free &= ~over
        dq[over] = np.clip(dq[over], lower[over] - q[over], upper[over] - q[over])
        if not free.any():
            break
    dq = np.clip(dq, lower - q, upper - q)
    biggest = float(np.abs(dq).max())
    scale = 1.0 if biggest <= max_step else max_step / biggest
    return LimitedStep(dq * scale, ~free, scale, sigma_min)
