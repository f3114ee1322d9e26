"""Where the colour arm's joint fit starts (step 3 of the joint estimator).

The three moving spheres triangulated (pinhole geometry of :mod:`armvision.camera`, not
an orthographic merge) and inverted in closed form with the sphere offsets of SPEC
section 1 modelled, so sphere centres are never taken for joints; without them (a sphere
hidden in one view), a few fixed starts. :mod:`armvision.vision.joints` describes the
method.
"""

from __future__ import annotations

import numpy as np

from armvision import camera as cam_mod
from armvision import kinematics
from armvision.camera import Camera
from armvision.robot import BASE_IN_WORLD, Arm
from armvision.vision.fitting import fit_circle
from armvision.vision.joints_observations import Observations

Array = np.ndarray

#: Moving spheres, as indices into SPHERES.
MOVING = (1, 2, 3)


def closed_form(
    arm: Arm, cameras: tuple[Camera, ...], obs: Observations, *, circles: bool = True
) -> Array | None:
    """q from the triangulated moving spheres, offsets modelled (SPEC section 1).

    Each sphere's image centre is the circle fitted to its silhouette points where it has
    five or more (``circles``), else its blobs' centroid; ``circles=False``: the
    centroids alone (a soft frame's second start: a few points on a short arc can put
    a small sphere's circle pixels off, and q4 in another basin).
    """
    if not obs.used[1:].all():
        return None
    centres = obs.centres.copy()  # blob centroids; a circle fit is better where it can
    for c in range(2 if circles else 0):
        for s in MOVING:
            points = obs.points[obs.group == c * 4 + s]
            if len(points) >= 5:
                centres[c, s] = fit_circle(points)[0]
    p = cam_mod.triangulate(cameras, (centres[0, 1:], centres[1, 1:]))
    blue, green, red = p.p_world - BASE_IN_WORLD
    return inverse_kinematics(arm, blue, green, red)


#: Starts used when nothing better exists (no previous estimate, a sphere hidden).
FALLBACK_STARTS = [
    np.array(q, dtype=float)
    for q in [
        (0.0, 0.0, 0.0, 0.0),
        (0.0, 0.8, 0.8, 0.8),
        (0.0, -0.8, 0.8, -0.8),
        (0.0, 0.8, -0.8, -0.8),
        (0.0, -0.8, -0.8, 0.8),
        (1.2, 0.6, 0.0, 0.6),
        (-1.2, 0.6, 0.0, -0.6),
        (0.0, 0.0, 1.2, 0.0),
        (0.0, 0.0, -1.2, 0.0),
    ]
]


def inverse_kinematics(arm: Arm, blue: Array, green: Array, red: Array) -> Array:
    """q from the three moving sphere centres (base frame), offsets modelled.

    Link 4's direction ``u4`` and J4 come from green and red (both offset along link 4);
    link 3's direction from J2 to J4; q1 is the angle at which the blue sphere, offset
    0.3 along ``R2 z``, best matches (a one-dimensional search, coarse to fine, which
    also works when q2 is near zero and the blue sphere says little). Returns the twin
    with the smaller |q1| (the caller resolves twins).
    """
    s_blue, s_green = arm.spheres[1], arm.spheres[2]
    l1, l3, l4 = arm.link_lengths
    u4 = red - green
    u4 /= max(np.linalg.norm(u4), 1e-9)
    j4 = green - s_green.offset * u4
    j2 = np.array([0.0, 0.0, l1])
    u3 = j4 - j2
    u3 /= max(np.linalg.norm(u3), 1e-9)
    j2_blue = s_blue.offset

    def candidates(q1: Array) -> tuple[Array, Array, Array]:
        c1, s1 = np.cos(q1), np.sin(q1)
        # u3 = Rz(q1) (s3, -s2 c3, c2 c3): turn back by -q1.
        vx = c1 * u3[0] + s1 * u3[1]
        vy = -s1 * u3[0] + c1 * u3[1]
        q3 = np.arcsin(np.clip(vx, -1, 1))
        q2 = np.arctan2(-vy, np.full_like(q1, u3[2]))
        # The blue sphere each candidate predicts: J2 + offset (s1 s2, -c1 s2, c2).
        pred = j2 + j2_blue * np.column_stack([s1 * np.sin(q2), -c1 * np.sin(q2), np.cos(q2)])
        err = np.linalg.norm(pred - blue, axis=1)
        inside = (np.abs(q2) <= np.pi / 2 + 0.05) & (np.abs(q3) <= np.pi / 2 + 0.05)
        return q2, q3, np.where(inside, err, np.inf)

    # A coarse grid over q1, then three rounds of a grid ten times finer around the best.
    q1 = np.linspace(-np.pi, np.pi, 181)
    step = q1[1] - q1[0]
    for _ in range(4):
        q2, q3, err = candidates(q1)
        i = int(np.argmin(err))
        best = q1[i]
        q1 = best + np.linspace(-step, step, 21)
        step /= 10
    q = np.array([best, q2[i], q3[i], 0.0])
    R3 = kinematics.rotations(q)[3]
    w = R3.T @ u4
    q[3] = np.arctan2(-w[1], w[2])
    q = arm.clip(q)
    return q if abs(q[0]) <= np.pi / 2 else kinematics.twin(q)
