"""Forward kinematics, joint and sphere positions, and the position Jacobian.

Pure functions of ``(arm, q)``; numpy only. Every function takes one joint vector,
shape (4,), or a batch, shape (..., 4), and returns arrays with the same leading shape.
All positions are in the base frame (see :mod:`armvision`).

The chain (SPEC section 1), with ``c_i = cos q_i`` and ``s_i = sin q_i``::

    R1 = Rz(q1), R2 = R1 Rx(q2), R3 = R2 Ry(q3), R4 = R3 Rx(q4)
    EE = J2 + l3 R3 z + l4 R4 z,  J2 = (0, 0, l1)

which in closed form is::

    x = c1 s3 (l3 + l4 c4) + s1 (s2 c3 (l3 + l4 c4) + l4 c2 s4)
    y = s1 s3 (l3 + l4 c4) - c1 (s2 c3 (l3 + l4 c4) + l4 c2 s4)
    z = l1 + c2 c3 (l3 + l4 c4) - l4 s2 s4
"""

from __future__ import annotations

import math

import numpy as np

from armvision.robot import Arm

Array = np.ndarray

#: Which rotation ``Rk`` (k = 1..4) turns about which local axis, joint by joint.
_JOINT_AXIS = ("z", "x", "y", "x")


def _as_q(q: Array) -> Array:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f"q must have shape (4,) or (..., 4), got shape {q.shape}")
    return q


def _trig(q: Array) -> tuple[tuple, tuple]:
    """``(cos q_i, sin q_i)`` per joint: Python floats for one q (fast), arrays for a batch."""
    if q.ndim == 1:
        values = q.tolist()
        return tuple(map(math.cos, values)), tuple(map(math.sin, values))
    c, s = np.cos(q), np.sin(q)
    return tuple(np.moveaxis(c, -1, 0)), tuple(np.moveaxis(s, -1, 0))


def _matrix(entries: list[list], batch: tuple[int, ...]) -> Array:
    """A matrix of floats (one q) or of equal-shape arrays (a batch), shape batch + (r, c)."""
    if not batch:
        return np.array(entries, dtype=float)
    out = np.empty(batch + (len(entries), len(entries[0])))
    for i, row in enumerate(entries):
        for j, value in enumerate(row):
            out[..., i, j] = value
    return out


def _axis_rotation(axis: str, angle: Array) -> Array:
    """Rotation matrices about a principal axis, shape (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(c), np.zeros_like(c)
    if axis == "x":
        rows = ((one, zero, zero), (zero, c, -s), (zero, s, c))
    elif axis == "y":
        rows = ((c, zero, s), (zero, one, zero), (-s, zero, c))
    else:
        rows = ((c, -s, zero), (s, c, zero), (zero, zero, one))
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def rotations(q: Array) -> Array:
    """Orientations ``R0 = I, R1, ..., R4`` of the chain in the base frame.

    Parameters
    ----------
    q : ndarray, shape (..., 4), rad

    Returns
    -------
    ndarray, shape (..., 5, 3, 3)
        ``Rk`` is the frame after joint k; its z axis runs along the link that follows.
    """
    q = _as_q(q)
    if q.ndim == 1:
        return _rotations_one(q)
    out = np.empty(q.shape[:-1] + (5, 3, 3))
    out[..., 0, :, :] = np.eye(3)
    for k, axis in enumerate(_JOINT_AXIS):
        out[..., k + 1, :, :] = out[..., k, :, :] @ _axis_rotation(axis, q[..., k])
    return out


def _rotations_one(q: Array) -> Array:
    """:func:`rotations` for one q, in closed form (about 10x faster than the batch path)."""
    (c1, c2, c3, c4), (s1, s2, s3, s4) = _trig(q)
    # Columns of R2 = Rz(q1) Rx(q2), then R3 = R2 Ry(q3), R4 = R3 Rx(q4).
    x2, y2, z2 = (c1, s1, 0.0), (-s1 * c2, c1 * c2, s2), (s1 * s2, -c1 * s2, c2)
    x3 = tuple(c3 * a - s3 * b for a, b in zip(x2, z2, strict=True))
    z3 = tuple(s3 * a + c3 * b for a, b in zip(x2, z2, strict=True))
    y4 = tuple(c4 * a + s4 * b for a, b in zip(y2, z3, strict=True))
    z4 = tuple(-s4 * a + c4 * b for a, b in zip(y2, z3, strict=True))
    columns = [
        ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
        ((c1, s1, 0.0), (-s1, c1, 0.0), (0.0, 0.0, 1.0)),
        (x2, y2, z2),
        (x3, y2, z3),
        (x3, y4, z4),
    ]
    return np.swapaxes(np.array(columns, dtype=float), -1, -2)


def cross(a: Array, b: Array) -> Array:
    """``np.cross`` over the last axis (broadcasting), without its overhead on small arrays."""
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _points(arm: Arm, R: Array) -> Array:
    """Joint points (J1, J2, J4, EE) from the chain's rotations, shape (..., 4, 3)."""
    l1, l3, l4 = arm.link_lengths
    j1 = np.zeros(R.shape[:-3] + (3,))
    j2 = j1 + l1 * R[..., 1, :, 2]
    j4 = j2 + l3 * R[..., 3, :, 2]
    ee = j4 + l4 * R[..., 4, :, 2]
    return np.stack([j1, j2, j4, ee], axis=-2)


def joint_positions(arm: Arm, q: Array) -> Array:
    """Joint points J1, J2 (= J3), J4 and the end effector, base frame.

    Parameters
    ----------
    arm : Arm
    q : ndarray, shape (..., 4), rad

    Returns
    -------
    ndarray, shape (..., 4, 3), m
        In :data:`armvision.robot.JOINTS` order.
    """
    return _points(arm, rotations(q))


def sphere_centres(arm: Arm, q: Array) -> Array:
    """Centres of the four marker spheres, base frame.

    ``centre = joint[anchor] + offset * R_frame z`` for each :class:`~armvision.robot.Sphere`.

    Returns
    -------
    ndarray, shape (..., 4, 3), m
        In :data:`armvision.robot.SPHERES` order.
    """
    R = rotations(q)
    joints = _points(arm, R)
    return np.stack(
        [joints[..., s.anchor, :] + s.offset * R[..., s.frame, :, 2] for s in arm.spheres],
        axis=-2,
    )


def fk(arm: Arm, q: Array) -> Array:
    """End-effector position in the base frame, from the closed form above.

    Parameters
    ----------
    arm : Arm
    q : ndarray, shape (..., 4), rad
        Any finite angles (limits are not applied).

    Returns
    -------
    ndarray, shape (..., 3), m

    Examples
    --------
    >>> from armvision.robot import make_arm
    >>> np.round(fk(make_arm(), [1.6, 1.6, 1.6, -1.6]), 2)
    array([-0.11,  3.41,  5.5 ])
    """
    q = _as_q(q)
    l1, l3, l4 = arm.link_lengths
    (c1, c2, c3, c4), (s1, s2, s3, s4) = _trig(q)
    reach = l3 + l4 * c4
    a = s2 * c3 * reach + l4 * c2 * s4
    ee = [c1 * s3 * reach + s1 * a, s1 * s3 * reach - c1 * a, l1 + c2 * c3 * reach - l4 * s2 * s4]
    return _matrix([ee], q.shape[:-1])[..., 0, :]


def dh_transforms(arm: Arm, q: Array) -> Array:
    """Homogeneous transforms ``T_0^i`` of the standard DH frames 0 to 4.

    ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` with ``theta_i = q_i + offset_i``.

    Returns
    -------
    ndarray, shape (..., 5, 4, 4)
        Frame 0 is the base; the origins of frames 2, 3 and 4 are J2, J4 and the EE.
    """
    q = _as_q(q)
    out = np.empty(q.shape[:-1] + (5, 4, 4))
    out[..., 0, :, :] = np.eye(4)
    for i, row in enumerate(arm.dh):
        theta = q[..., i] + row.theta_offset
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = np.cos(row.alpha), np.sin(row.alpha)
        A = np.zeros(q.shape[:-1] + (4, 4))
        A[..., 0, 0], A[..., 0, 1], A[..., 0, 2], A[..., 0, 3] = ct, -st * ca, st * sa, row.a * ct
        A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = st, ct * ca, -ct * sa, row.a * st
        A[..., 2, 1], A[..., 2, 2], A[..., 2, 3] = sa, ca, row.d
        A[..., 3, 3] = 1.0
        out[..., i + 1, :, :] = out[..., i, :, :] @ A
    return out


def fk_dh(arm: Arm, q: Array) -> Array:
    """End-effector position from the DH table (an independent route to :func:`fk`)."""
    return dh_transforms(arm, q)[..., 4, :3, 3]


def joint_axes(q: Array) -> Array:
    """Unit rotation axis of each joint in the base frame, shape (..., 4, 3).

    Joint 1 turns about the base z, joint 2 about ``R1 x``, joint 3 about ``R2 y``,
    joint 4 about ``R3 x``.
    """
    R = rotations(q)
    return np.stack([R[..., 0, :, 2], R[..., 1, :, 0], R[..., 2, :, 1], R[..., 3, :, 0]], axis=-2)


#: Joint point each joint turns about (index into JOINTS): J1, J2, J2, J4.
_PIVOT = (0, 1, 1, 2)


def point_jacobian(arm: Arm, q: Array, p_base: Array, moved_by: int) -> Array:
    """Position Jacobian of a point rigidly attached to the arm.

    Column i is ``axis_i x (p - pivot_i)`` for the joints that move the point and zero
    for the others.

    Parameters
    ----------
    arm : Arm
    q : ndarray, shape (..., 4), rad
    p_base : ndarray, shape (..., 3), m
        The point's current position.
    moved_by : int
        How many joints move the point: 4 for anything on link 4, 3 for link 3, 2 for
        the blue sphere, 1 for link 1, 0 for the fixed yellow sphere.

    Returns
    -------
    ndarray, shape (..., 3, 4), m/rad
    """
    if not 0 <= moved_by <= 4:
        raise ValueError(f"moved_by must be 0..4, got {moved_by}")
    R = rotations(q)
    joints = _points(arm, R)
    axes = np.stack([R[..., 0, :, 2], R[..., 1, :, 0], R[..., 2, :, 1], R[..., 3, :, 0]], axis=-2)
    pivots = joints[..., _PIVOT, :]
    cols = cross(axes, np.asarray(p_base, dtype=float)[..., None, :] - pivots)
    cols[..., moved_by:, :] = 0.0
    return np.swapaxes(cols, -1, -2)


def sphere_jacobians(arm: Arm, q: Array) -> tuple[Array, Array]:
    """Sphere centres and their position Jacobians in one pass.

    A sphere offset along frame k's axis is moved by joints 1..k only.

    Parameters
    ----------
    arm : Arm
    q : ndarray, shape (..., 4), rad

    Returns
    -------
    centres : ndarray, shape (..., 4, 3), m
        :data:`armvision.robot.SPHERES` order.
    jacobians : ndarray, shape (..., 4, 3, 4), m/rad
        ``d centre / d q`` per sphere.
    """
    q = _as_q(q)
    if q.ndim == 1:
        return _sphere_jacobians_one(arm, q)
    R = rotations(q)
    joints = _points(arm, R)
    centres = np.stack(
        [joints[..., s.anchor, :] + s.offset * R[..., s.frame, :, 2] for s in arm.spheres],
        axis=-2,
    )
    axes = np.stack([R[..., 0, :, 2], R[..., 1, :, 0], R[..., 2, :, 1], R[..., 3, :, 0]], axis=-2)
    pivots = joints[..., _PIVOT, :]
    # cols[..., s, i, :] = axis_i x (centre_s - pivot_i), zero for joints past the frame
    cols = cross(axes[..., None, :, :], centres[..., :, None, :] - pivots[..., None, :, :])
    for index, sphere in enumerate(arm.spheres):
        cols[..., index, sphere.frame :, :] = 0.0
    return centres, np.swapaxes(cols, -1, -2)


def _sphere_jacobians_one(arm: Arm, q: Array) -> tuple[Array, Array]:
    """:func:`sphere_jacobians` for one q with Python floats (the estimators' inner loop)."""
    l1, l3, l4 = arm.link_lengths
    (c1, c2, c3, c4), (s1, s2, s3, s4) = _trig(q)
    # Axes of the chain (columns of R1..R4), as in _rotations_one.
    z0 = (0.0, 0.0, 1.0)
    x1 = (c1, s1, 0.0)
    y2, z2 = (-s1 * c2, c1 * c2, s2), (s1 * s2, -c1 * s2, c2)
    x3 = (c3 * x1[0] - s3 * z2[0], c3 * x1[1] - s3 * z2[1], -s3 * z2[2])
    z3 = (s3 * x1[0] + c3 * z2[0], s3 * x1[1] + c3 * z2[1], c3 * z2[2])
    z4 = tuple(-s4 * a + c4 * b for a, b in zip(y2, z3, strict=True))
    j2 = (0.0, 0.0, l1)
    j4 = (l3 * z3[0], l3 * z3[1], l1 + l3 * z3[2])
    ee = (j4[0] + l4 * z4[0], j4[1] + l4 * z4[1], j4[2] + l4 * z4[2])
    joints = ((0.0, 0.0, 0.0), j2, j4, ee)
    frame_z = (z0, z0, z2, z3, z4)
    axes = (z0, x1, y2, x3)
    pivots = ((0.0, 0.0, 0.0), j2, j2, j4)
    centres = []
    jac = []
    for sphere in arm.spheres:
        a, z = joints[sphere.anchor], frame_z[sphere.frame]
        p = (a[0] + sphere.offset * z[0], a[1] + sphere.offset * z[1], a[2] + sphere.offset * z[2])
        centres.append(p)
        cols = []
        for i in range(4):
            if i >= sphere.frame:
                cols.append((0.0, 0.0, 0.0))
                continue
            w, o = axes[i], pivots[i]
            dx, dy, dz = p[0] - o[0], p[1] - o[1], p[2] - o[2]
            cols.append((w[1] * dz - w[2] * dy, w[2] * dx - w[0] * dz, w[0] * dy - w[1] * dx))
        jac.append(cols)
    return np.array(centres), np.swapaxes(np.array(jac), -1, -2)


def jacobian(arm: Arm, q: Array) -> Array:
    """Analytic 3x4 Jacobian of the end-effector position, ``d fk / d q``.

    Parameters
    ----------
    arm : Arm
    q : ndarray, shape (..., 4), rad

    Returns
    -------
    ndarray, shape (..., 3, 4), m/rad
    """
    q = _as_q(q)
    l1, l3, l4 = arm.link_lengths
    (c1, c2, c3, c4), (s1, s2, s3, s4) = _trig(q)
    reach = l3 + l4 * c4
    a = s2 * c3 * reach + l4 * c2 * s4
    # Partial derivatives of the closed form in the module docstring.
    da_dq2 = c2 * c3 * reach - l4 * s2 * s4
    da_dq3 = -s2 * s3 * reach
    dreach_dq4 = -l4 * s4
    da_dq4 = s2 * c3 * dreach_dq4 + l4 * c2 * c4
    entries = [
        [
            -s1 * s3 * reach + c1 * a,
            s1 * da_dq2,
            c1 * c3 * reach + s1 * da_dq3,
            c1 * s3 * dreach_dq4 + s1 * da_dq4,
        ],
        [
            c1 * s3 * reach + s1 * a,
            -c1 * da_dq2,
            s1 * c3 * reach - c1 * da_dq3,
            s1 * s3 * dreach_dq4 - c1 * da_dq4,
        ],
        [
            0.0,
            -s2 * c3 * reach - l4 * c2 * s4,
            -c2 * s3 * reach,
            c2 * c3 * dreach_dq4 - l4 * s2 * c4,
        ],
    ]
    return _matrix(entries, q.shape[:-1])


def wrap_angle(angle: Array) -> Array:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(angle, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def twin(q: Array) -> Array:
    """The other joint vector that puts every sphere and link in the same place.

    ``(q1 + pi, -q2, -q3, -q4)`` with q1 wrapped to [-pi, pi) (SPEC section 1).
    """
    q = _as_q(q)
    out = -q
    out[..., 0] = wrap_angle(q[..., 0] + np.pi)
    return out
