"""Clearance between the whole arm and an axis-aligned box, and its gradient in q.

The arm is modelled as its parts: the three links as capsules (segment plus radius, from
:attr:`armvision.robot.Arm.links`) and the four marker spheres (a point plus radius, from
:attr:`armvision.robot.Arm.spheres`). The clearance of a part is the distance from its
axis to the box minus its radius, i.e. the gap between the two surfaces (negative when
they overlap); the arm's clearance is the smallest over the parts.

The derivative of a part's clearance is ``n^T J_p``, with ``p`` the part's point nearest
the box, ``n`` the unit vector from the box to ``p`` and ``J_p`` the position Jacobian of
that point as a point of its link (the nearest point moves along the part as q changes,
but to first order that does not change the distance: the envelope theorem).

A capsule is a conservative stand-in for a rendered cylinder (its rounded ends reach
``radius`` further); at both ends of every link sits a sphere at least as wide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armvision import kinematics
from armvision.robot import Arm

Array = np.ndarray

#: Joints that move each joint point J1, J2, J4, EE (see kinematics.point_jacobian).
_POINT_MOVED_BY = (0, 1, 3, 4)


@dataclass(frozen=True)
class Part:
    """One part of the arm at one q: a segment from ``a`` to ``b`` with a radius.

    Attributes
    ----------
    name : str
        ``"link3"``, ``"red"``, ...
    a, b : ndarray, shape (3,), m
        Ends of the axis, base frame (equal for a sphere).
    radius : float
        m.
    moved_by : int
        How many joints move it (the ``moved_by`` of :func:`~armvision.kinematics.point_jacobian`).
    """

    name: str
    a: Array
    b: Array
    radius: float
    moved_by: int


def arm_parts(arm: Arm, q: Array) -> tuple[Part, ...]:
    """The links (capsules) and spheres of the arm at ``q``, base frame.

    Parameters
    ----------
    arm : Arm
    q : ndarray, shape (4,), rad

    Returns
    -------
    tuple of Part
        The links in :attr:`Arm.links` order, then the spheres in
        :data:`~armvision.robot.SPHERES` order.
    """
    return _parts(arm, *_chain(arm, q))


def _chain(arm: Arm, q: Array) -> tuple[Array, Array]:
    """Rotations R0..R4 (5, 3, 3) and joint points J1, J2, J4, EE (4, 3) at ``q``."""
    R = kinematics.rotations(q)
    l1, l3, l4 = arm.link_lengths
    j2 = l1 * R[1, :, 2]
    j4 = j2 + l3 * R[3, :, 2]
    return R, np.array([np.zeros(3), j2, j4, j4 + l4 * R[4, :, 2]])


def _parts(arm: Arm, R: Array, joints: Array) -> tuple[Part, ...]:
    parts = []
    for link in arm.links:
        a = joints[link.start]
        b = a + link.length * R[link.frame, :, 2]
        parts.append(Part(link.name, a, b, link.radius, moved_by=link.frame))
    for sphere in arm.spheres:
        c = joints[sphere.anchor] + sphere.offset * R[sphere.frame, :, 2]
        moved_by = sphere.frame if sphere.offset else _POINT_MOVED_BY[sphere.anchor]
        parts.append(Part(sphere.name, c, c, sphere.radius, moved_by=moved_by))
    return tuple(parts)


def box_bounds(centre: Array, size: Array | tuple[float, ...]) -> tuple[Array, Array]:
    """Lower and upper corners of an axis-aligned box, each shape (3,), m."""
    centre = np.asarray(centre, dtype=float)
    half = 0.5 * np.asarray(size, dtype=float)
    return centre - half, centre + half


def segment_box_distances(
    a: Array, b: Array, lower: Array, upper: Array
) -> tuple[Array, Array, Array]:
    """Distances between segments ``a``-``b`` and a solid axis-aligned box, exactly.

    The squared distance from ``a + s (b - a)`` to the box is a convex, piecewise
    quadratic function of ``s``; its pieces end where a coordinate crosses a face's
    plane (six knots). Each piece's minimum is found in closed form and the least kept.

    Parameters
    ----------
    a, b : ndarray, shape (P, 3), m
        Ends of P segments (equal for a point).
    lower, upper : ndarray, shape (3,), m
        The box's corners.

    Returns
    -------
    distance : ndarray, shape (P,), m
        0 where a segment touches or enters the box.
    on_segment : ndarray, shape (P, 3)
        Each segment's point nearest the box.
    on_box : ndarray, shape (P, 3)
        The box's point nearest it.
    """
    a, b = np.atleast_2d(a).astype(float), np.atleast_2d(b).astype(float)
    d = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        crossings = np.concatenate([(lower - a) / d, (upper - a) / d], axis=1)  # (P, 6)
    crossings = np.where(np.isfinite(crossings), np.clip(crossings, 0.0, 1.0), 0.0)
    knots = np.sort(np.concatenate([np.zeros((len(a), 1)), crossings, np.ones((len(a), 1))], 1))
    s0, s1 = knots[:, :-1], knots[:, 1:]  # (P, 7) pieces
    mid = a[:, None, :] + (0.5 * (s0 + s1))[..., None] * d[:, None, :]
    below, above = mid < lower, mid > upper
    # On a piece the excess along each axis is alpha + beta s (zero inside the slab).
    alpha = np.where(below, lower - a[:, None, :], np.where(above, a[:, None, :] - upper, 0.0))
    beta = np.where(below, -d[:, None, :], np.where(above, d[:, None, :], 0.0))
    den = np.einsum("pki,pki->pk", beta, beta)
    with np.errstate(divide="ignore", invalid="ignore"):
        stationary = np.where(den > 0, -np.einsum("pki,pki->pk", alpha, beta) / den, s0)
    s = np.concatenate([knots, np.clip(stationary, s0, s1)], axis=1)  # (P, 15)
    points = a[:, None, :] + s[..., None] * d[:, None, :]
    nearest = np.clip(points, lower, upper)
    dist2 = np.sum((points - nearest) ** 2, axis=2)
    k = np.argmin(dist2, axis=1)
    rows = np.arange(len(a))
    return np.sqrt(dist2[rows, k]), points[rows, k], nearest[rows, k]


def segment_box_distance(
    a: Array, b: Array, lower: Array, upper: Array
) -> tuple[float, Array, Array]:
    """:func:`segment_box_distances` for one segment ``a``-``b`` (each shape (3,))."""
    dist, on_segment, on_box = segment_box_distances(a[None], b[None], lower, upper)
    return float(dist[0]), on_segment[0], on_box[0]


@dataclass(frozen=True)
class Clearance:
    """The gap between the arm and the box at one q.

    Attributes
    ----------
    distance : float
        Smallest surface-to-surface gap over the parts, m (negative: overlap).
    part : str
        The part with that gap.
    distances : ndarray, shape (7,), m
        Each part's gap, :func:`arm_parts` order.
    gradient : ndarray, shape (4,), m/rad
        ``d distance / d q`` of the nearest part.
    soft_distance : float
        A smooth minimum of the gaps, ``-tau log sum exp(-d_i / tau)`` (<= ``distance``).
    soft_gradient : ndarray, shape (4,), m/rad
        Its gradient: the parts' gradients weighted by ``softmax(-d_i / tau)``.
    """

    distance: float
    part: str
    distances: Array
    gradient: Array
    soft_distance: float
    soft_gradient: Array


def clearance(
    arm: Arm,
    q: Array,
    box_centre: Array,
    box_size: Array | tuple[float, float, float],
    *,
    softness: float = 0.05,
) -> Clearance:
    """Clearance between the arm at ``q`` and the box, with its gradient in q.

    Parameters
    ----------
    arm : Arm
    q : ndarray, shape (4,), rad
    box_centre : ndarray, shape (3,), m
        Base frame.
    box_size : ndarray, shape (3,), m
        Full extent along x, y, z (``TARGETS.box_size``).
    softness : float
        ``tau`` of the smooth minimum, m.

    Returns
    -------
    Clearance
    """
    q = np.asarray(q, dtype=float)
    lower, upper = box_bounds(box_centre, box_size)
    R, joints = _chain(arm, q)
    parts = _parts(arm, R, joints)
    a = np.array([part.a for part in parts])
    b = np.array([part.b for part in parts])
    radii = np.array([part.radius for part in parts])
    dist, p, on_box = segment_box_distances(a, b, lower, upper)
    gaps = dist - radii
    # n: from the box to the part's nearest point (inside the box: from its centre).
    n = np.where((dist > 0)[:, None], p - on_box, p - 0.5 * (lower + upper))
    norm = np.linalg.norm(n, axis=1)
    n = np.divide(n, norm[:, None], out=np.zeros_like(n), where=norm[:, None] > 0)
    # d p / d q_i = axis_i x (p - pivot_i) for the joints that move the part.
    axes = np.array([R[0, :, 2], R[1, :, 0], R[2, :, 1], R[3, :, 0]])
    r = p[:, None, :] - joints[[0, 1, 1, 2]][None]  # (P, 4, 3): from each joint's pivot
    columns = np.stack(
        [
            axes[:, 1] * r[..., 2] - axes[:, 2] * r[..., 1],
            axes[:, 2] * r[..., 0] - axes[:, 0] * r[..., 2],
            axes[:, 0] * r[..., 1] - axes[:, 1] * r[..., 0],
        ],
        axis=-1,
    )
    moved = np.arange(4)[None, :] < np.array([part.moved_by for part in parts])[:, None]
    grads = np.einsum("pk,pik->pi", n, columns) * moved
    k = int(np.argmin(gaps))
    z = -(gaps - gaps[k]) / softness
    weights = np.exp(z)
    total = float(weights.sum())
    weights /= total
    soft = float(gaps[k] - softness * np.log(total))
    return Clearance(
        distance=float(gaps[k]),
        part=parts[k].name,
        distances=gaps,
        gradient=grads[k],
        soft_distance=soft,
        soft_gradient=weights @ grads,
    )
