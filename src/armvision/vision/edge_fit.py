"""The calibration's edge refinement: each outline held between its pixels.

The renderer (and a camera's sensor, before blur) decides each pixel by whether its
centre sees the sphere, so a sphere's outline passes outside every pixel of its colour
and inside every background pixel next to it. :func:`edge_refine` refits the bundle
adjustment (:mod:`armvision.vision.bundle`) to that: the image's quantisation becomes a
constraint instead of noise (the boundary pixels' centres scatter about 0.27 px about the
outline, correlated along it and, for the fixed yellow sphere, the same in every frame).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from armvision import kinematics
from armvision.camera import sphere_image, sphere_image_radius
from armvision.robot import BASE_IN_WORLD, SPHERES
from armvision.vision import solver
from armvision.vision.bundle import INSET_COLUMNS, Points, Problem
from armvision.vision.segment import SPHERE_COLOUR, ColourFrame

Array = np.ndarray


#: Angular bins round each outline: a band pixel takes part where a silhouette point
#: lies in its bin or the next (not where another object hides the sphere).
_EDGE_BINS = 90


def _angle_bins(d: Array) -> Array:
    """The angular bin of each offset ``d`` (N, 2) from an outline's centre, shape (N,)."""
    turn = (np.arctan2(d[:, 1], d[:, 0]) + np.pi) / (2 * np.pi)
    return np.floor(turn * _EDGE_BINS).astype(int) % _EDGE_BINS


def edge_points(
    problem: Problem,
    x: Array,
    pairs: Sequence[tuple[ColourFrame, ColourFrame]],
    band_px: float,
) -> tuple[Points, Array]:
    """Every pixel near each sphere view's predicted outline, and which side it is on.

    The renderer (and a camera's sensor, before blur) decides each pixel by whether its
    centre sees the sphere, so the outline passes outside every pixel of the sphere's
    colour and inside every background pixel next to it. Fitting boundary pixels'
    centres to the outline treats their up to one pixel of quantisation as noise (about
    0.27 px RMS, correlated along an outline and, for the fixed yellow sphere, the same
    in every frame); holding the outline between the two sets of pixels uses it as a
    constraint. Pixels within ``band_px`` of the outline ``x`` predicts, in the angular
    bins the silhouette points of ``problem`` cover, are kept when they are of the
    sphere's colour (side +1) or background (sky, ground, base: side -1); a pixel of
    another object says nothing about this sphere's edge.

    Returns
    -------
    points : Points
        Pixel centres, with their frame, camera and sphere.
    side : ndarray, shape (N,)
        +1 inside the sphere's image, -1 outside.
    """
    cams = problem.cameras(x)
    q = problem.split(x)[1]
    pts = problem.pts
    centres = kinematics.sphere_jacobians(problem.arm, q)[0] + BASE_IN_WORLD  # (F, 4, 3)
    group = (pts.frame * 2 + pts.camera) * 4 + pts.sphere
    order = np.argsort(group, kind="stable")
    keys, starts = np.unique(group[order], return_index=True)
    ends = np.append(starts[1:], len(order))
    out: list[tuple[Array, Array, int, int, int]] = []
    for key, a, b in zip(keys, starts, ends, strict=True):
        k, c, s = int(key) // 8, (int(key) // 4) % 2, int(key) % 4
        sil = pts.points[order[a:b]]
        if len(sil) < 5:
            continue
        cam, frame = cams[c], pairs[k][c]
        xc = cam.R @ (centres[k, s] - cam.C)
        uv = sphere_image(cam.f, cam.cx, cam.cy, xc, problem.radii[s])[0]
        lo = np.floor(sil.min(axis=0) - band_px - 1).astype(int)
        hi = np.ceil(sil.max(axis=0) + band_px + 1).astype(int)
        uu, vv = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        grid = np.column_stack([uu.ravel(), vv.ravel()])
        d = grid - uv
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        nrm = d / np.maximum(dist, 1e-9)[:, None]
        reach = sphere_image_radius(cam.f, xc, problem.radii[s], nrm)
        near = np.abs(dist - reach) < band_px
        covered = np.zeros(_EDGE_BINS, bool)
        covered[_angle_bins(sil - uv)] = True
        covered |= np.roll(covered, 1) | np.roll(covered, -1)
        near &= covered[_angle_bins(d)]
        grid = grid[near]
        local = grid - frame.origin
        h, w = frame.labels.shape
        inside = (local[:, 0] >= 0) & (local[:, 0] < w) & (local[:, 1] >= 0) & (local[:, 1] < h)
        grid, local = grid[inside], local[inside]
        mine = frame.mask(SPHERE_COLOUR[SPHERES[s]])[local[:, 1], local[:, 0]] > 0
        keep = mine | frame.is_background(grid)
        out.append((grid[keep].astype(float), np.where(mine[keep], 1.0, -1.0), k, c, s))
    if not out:
        none = np.zeros(0, int)
        return Points(np.zeros((0, 2)), none, none, none), np.zeros(0)
    counts = [len(o[1]) for o in out]
    return (
        Points(
            np.concatenate([o[0] for o in out]),
            np.repeat([o[2] for o in out], counts),
            np.repeat([o[3] for o in out], counts),
            np.repeat([o[4] for o in out], counts),
        ),
        np.concatenate([o[1] for o in out]),
    )


def edge_refine(
    problem: Problem,
    x: Array,
    pairs: Sequence[tuple[ColourFrame, ColourFrame]],
    bounds: tuple[Array, Array],
    prior: solver.Prior,
    *,
    width_px: float,
    band_px: float,
    max_iterations: int,
) -> tuple[Array, int]:
    """The solution ``x`` refitted with each outline held between its pixels.

    A pixel's residual is the soft hinge ``w softplus(side e / w)`` of its signed
    distance ``e`` past the outline (``e`` as :class:`Problem` measures it, the inset
    now the rendered outline's own shrink inside the sphere's true image, about 0.05 px
    for a tessellated sphere): nearly zero on the right side, linear beyond. Returns the
    refitted parameters and the pixels used.
    """
    points, side = edge_points(problem, x, pairs, band_px)
    if len(side) == 0:
        return x, 0
    edges = Problem(problem.arm, problem.cams, points)

    def residuals(z: Array) -> tuple[Array, Array, None]:
        e, J, _ = edges.residuals(z)
        v = side * e / width_px
        r = width_px * np.logaddexp(0.0, v)
        slope = side * 0.5 * (1.0 + np.tanh(0.5 * v))  # side * sigmoid(v)
        return r, J * slope[:, None], None

    x0 = x.copy()
    x0[INSET_COLUMNS] = 0.0
    centre = prior.centre.copy()
    centre[INSET_COLUMNS] = 0.0
    solve = solver.SolverSettings(
        huber_px=10 * band_px,
        max_iterations=max_iterations,
        step_tolerance=1e-8,
    )
    sol = solver.solve(residuals, x0, solve, bounds, solver.Prior(centre, prior.sigma))
    return sol.x, len(side)
