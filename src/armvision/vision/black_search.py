"""Starts of the black arm's fit: a coarse search for the joints that explain the images.

Used without a previous estimate, or when the fit from it is poor (step 5 of
:mod:`armvision.vision.black`): link 3's direction over a grid (its samples must lie on
dark pixels in both views), then q4 (and q1 when it is free) for the best few, scored by
how well the whole model explains the observed outline. The fit refines the best few.
"""

from __future__ import annotations

import numpy as np

from armvision import camera as cam_mod
from armvision import kinematics
from armvision.robot import BASE_IN_WORLD
from armvision.vision.black_model import LINK_ROWS, BlackArmModel, Observations
from armvision.vision.dark import DarkFrame

Array = np.ndarray


def search_starts(
    model: BlackArmModel, frames: tuple[DarkFrame, DarkFrame], obs: Observations, offsets: Array
) -> list[Array]:
    """A few plausible q for the images, best first (see the module docstring)."""
    cap = 12.0
    l1, l3, _ = model.arm.link_lengths
    # Stage 1: link 3 alone over a grid of (q2, q3), u3 = Rz(q1) (s3, -s2 c3, c2 c3).
    grid = np.linspace(-np.pi / 2, np.pi / 2, 25)
    a, b = (g.ravel() for g in np.meshgrid(grid, grid, indexing="ij"))
    q1_stage1 = 0.0 if model.fixed_q1 is None else model.fixed_q1
    c1, s1 = np.cos(q1_stage1), np.sin(q1_stage1)
    v = np.column_stack([np.sin(b), -np.sin(a) * np.cos(b), np.cos(a) * np.cos(b)])
    u3 = np.column_stack([c1 * v[:, 0] - s1 * v[:, 1], s1 * v[:, 0] + c1 * v[:, 1], v[:, 2]])
    t = np.array([0.3, 0.45, 0.6, 0.75, 0.9, 1.0])
    j2 = np.array([0.0, 0.0, l1])
    cost1 = inside_cost(model, frames, j2 + l3 * t[None, :, None] * u3[:, None, :], offsets, cap)
    order = np.argsort(cost1)
    if model.fixed_q1 is not None:
        # Every good (q2, q3): near |q3| = pi/2 many q2 give one link 3 but not one link 4.
        best = order[:60]
        triples = np.column_stack([np.full(len(best), model.fixed_q1), a[best], b[best]])
        base_cost = cost1[best]
    else:
        # A few distinct directions of link 3, each with its twist about itself (which
        # turns link 4's plane): (q1, q2, q3) from R3 = Rz(q1) Rx(q2) Ry(q3).
        chosen: list[int] = []
        for i in order:
            if all(np.linalg.norm(u3[i] - u3[k]) * l3 > 0.6 for k in chosen):
                chosen.append(int(i))
            if len(chosen) == 6:
                break
        twist = np.linspace(0.0, np.pi, 24, endpoint=False)  # the twin covers the rest
        triples = np.concatenate([twisted(u3[i], twist) for i in chosen])
        base_cost = np.repeat(cost1[chosen], len(twist))
    # Stage 2: q4 for each; link 4 and the red sphere must lie on dark pixels too.
    q4 = np.linspace(-np.pi / 2, np.pi / 2, 37)
    qs = np.column_stack([np.repeat(triples, len(q4), axis=0), np.tile(q4, len(triples))])
    qs = model.arm.clip(qs)
    joints = kinematics.joint_positions(model.arm, qs)  # (M, 4, 3)
    s_link = np.array([0.15, 0.3, 0.45, 0.6, 0.75, 0.9, 1.0, 1.05])
    link4 = joints[:, 2, None] + s_link[None, :, None] * (joints[:, 3] - joints[:, 2])[:, None]
    cost_in = np.repeat(base_cost, len(q4)) + inside_cost(model, frames, link4, offsets, cap)
    best = np.argsort(cost_in)[:100]
    score = cost_in[best] + explain_cost(model, qs[best], obs, offsets, cap)
    starts: list[Array] = []
    for i in best[np.argsort(score)]:
        if all(np.abs(qs[i] - other).max() > 0.2 for other in starts):
            starts.append(qs[i])
        if len(starts) == 3:
            break
    return starts


def inside_cost(
    model: BlackArmModel,
    frames: tuple[DarkFrame, DarkFrame],
    samples_base: Array,
    offsets: Array,
    cap: float,
) -> Array:
    """Mean squared distance (capped) of model points to the dark pixels, per row."""
    total = np.zeros(samples_base.shape[0])
    for c, frame in enumerate(frames):
        uv = cam_mod.project(model.cameras[c], samples_base + BASE_IN_WORLD) + offsets[c]
        dist = frame.lookup_distance(uv, cap)
        total += np.mean(dist.astype(float) ** 2, axis=-1)
    return total


def explain_cost(
    model: BlackArmModel, qs: Array, obs: Observations, offsets: Array, cap: float
) -> Array:
    """Mean squared distance (capped) of observed outline points to a coarse model.

    Spheres as circles of radius f r / z, links as capsules of half-width f r / z.
    """
    if len(obs.points) == 0:
        return np.zeros(len(qs))
    joints = kinematics.joint_positions(model.arm, qs) + BASE_IN_WORLD  # (M, 4, 3)
    spheres = kinematics.sphere_centres(model.arm, qs) + BASE_IN_WORLD
    keep = np.arange(0, len(obs.points), max(1, len(obs.points) // 120))
    total = np.zeros(len(qs))
    for c, cam in enumerate(model.cameras):
        pts = obs.points[keep][obs.camera[keep] == c]
        if len(pts) == 0:
            continue
        best = np.full((len(qs), len(pts)), np.inf)
        zs = cam_mod.depth(cam, spheres)
        uvs = cam_mod.project(cam, spheres) + offsets[c]
        for k in range(4):
            r = cam.f * model.radii[k] / zs[:, k]
            dist = np.linalg.norm(pts[None] - uvs[:, k, None], axis=-1) - r[:, None]
            best = np.minimum(best, np.abs(dist))
        uvj = cam_mod.project(cam, joints) + offsets[c]
        zj = cam_mod.depth(cam, joints)
        for (ia, ib), radius in zip(LINK_ROWS, model.link_radius, strict=True):
            a, b = uvj[:, ia, None], uvj[:, ib, None]
            ab = b - a
            t = np.clip(
                np.sum((pts[None] - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-9), 0, 1
            )
            foot = a + t[..., None] * ab
            depth = (1 - t) * zj[:, ia, None] + t * zj[:, ib, None]
            dist = np.linalg.norm(pts[None] - foot, axis=-1) - cam.f * radius / depth
            best = np.minimum(best, np.abs(dist))
        total += np.mean(np.minimum(best, cap) ** 2, axis=1)
    return total


def twisted(z3: Array, twist: Array) -> Array:
    """(q1, q2, q3), (T, 3), with R3 z = ``z3`` (a unit vector, z3_z >= 0) at each twist.

    The twist turns R3's x axis about z3; from R3 = Rz(q1) Rx(q2) Ry(q3), whose columns
    are x3 = (c1 c3 - s1 s2 s3, ..., -c2 s3), y3 = (-s1 c2, c1 c2, s2), z3 = (..., c2 c3):
    q2 = asin(y3_z), q1 = atan2(-y3_x, y3_y), q3 = atan2(-x3_z, z3_z).
    """
    helper = np.array([1.0, 0.0, 0.0]) if abs(z3[2]) > 0.9 else np.array([0.0, 0.0, 1.0])
    e1 = np.cross(helper, z3)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(z3, e1)
    x3 = np.cos(twist)[:, None] * e1 + np.sin(twist)[:, None] * e2
    y3 = np.cross(z3, x3)
    q2 = np.arcsin(np.clip(y3[:, 2], -1.0, 1.0))
    q1 = np.arctan2(-y3[:, 0], y3[:, 1])
    q3 = np.arctan2(-x3[:, 2], np.full(len(twist), z3[2]))
    return np.column_stack([q1, q2, q3])
