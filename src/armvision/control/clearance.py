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
    R = kinematics.rotations(q)
    joints = kinematics.joint_positions(arm, q)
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


def segment_box_distance(
    a: Array, b: Array, lower: Array, upper: Array
) -> tuple[float, Array, Array]:
    """Distance between the segment ``a``-``b`` and a solid axis-aligned box, exactly.

    The squared distance from ``a + s (b - a)`` to the box is a convex, piecewise
    quadratic function of ``s``; its pieces end where a coordinate crosses a face's
    plane. Each piece's minimum is found in closed form and the least is kept.

    Parameters
    ----------
    a, b : ndarray, shape (3,), m
    lower, upper : ndarray, shape (3,), m
        The box's corners.

    Returns
    -------
    distance : float
        m; 0 when the segment touches or enters the box.
    on_segment : ndarray, shape (3,)
        The segment's point nearest the box.
    on_box : ndarray, shape (3,)
        The box's point nearest it.
    """
    d = b - a
    knots = [0.0, 1.0]
    for bound in (lower, upper):
        for i in range(3):
            if d[i] != 0.0:
                s = (bound[i] - a[i]) / d[i]
                if 0.0 < s < 1.0:
                    knots.append(float(s))
    knots.sort()
    candidates = list(knots)
    for s0, s1 in zip(knots[:-1], knots[1:], strict=True):
        p = a + 0.5 * (s0 + s1) * d
        below, above = p < lower, p > upper
        # On this piece the excess per axis is alpha + beta s (zero inside the slab).
        alpha = np.where(below, lower - a, np.where(above, a - upper, 0.0))
        beta = np.where(below, -d, np.where(above, d, 0.0))
        den = float(beta @ beta)
        if den > 0.0:
            candidates.append(min(max(-float(alpha @ beta) / den, s0), s1))
    s_all = np.array(candidates)
    points = a + s_all[:, None] * d
    nearest = np.clip(points, lower, upper)
    dist2 = np.sum((points - nearest) ** 2, axis=1)
    k = int(np.argmin(dist2))
    return float(np.sqrt(dist2[k])), points[k], nearest[k]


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
    parts = arm_parts(arm, q)
    gaps = np.empty(len(parts))
    grads = np.zeros((len(parts), 4))
    centre = 0.5 * (lower + upper)
    for k, part in enumerate(parts):
        dist, p, on_box = segment_box_distance(part.a, part.b, lower, upper)
        gaps[k] = dist - part.radius
        if part.moved_by == 0:
            continue
        n = p - on_box if dist > 0 else p - centre  # inside: push away from the centre
        norm = float(np.linalg.norm(n))
        if norm == 0.0:
            continue
        J = kinematics.point_jacobian(arm, q, p, part.moved_by)
        grads[k] = (n / norm) @ J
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
