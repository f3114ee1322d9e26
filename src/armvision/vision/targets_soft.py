"""A blurred view's sphere: its outline's shrink measured and taken out (soft frames only).

In a view whose silhouette is read at its ramps' half levels
(:func:`~armvision.vision.targets_views.soft_silhouette`), the crossings round a blurred
disc lie inside its true outline, by an amount that depends on the blur's kernel as much
as on its width: on the benchmark's 20 poses at severity 3, 0.6-0.95 px for the target
sphere under defocus (a disk kernel, ``edge_sigma`` 2.3-3.1 px) and 0.2-0.5 px under
motion blur (a line, 2.0-3.1 px). A sphere seen over part of its outline only (the box
beside it, the image edge) and fitted with its full radius moves towards the side it is
not seen on by about that shrink (0.7-0.9 px, 25-40 mm at severity 3 defocus).

So the shrink is measured, not assumed: after the fit, a circle free in centre and radius
through the sphere's own points of each such view (:func:`~armvision.vision.fitting.
fit_circle`) says how far inside the fitted sphere's image they lie; the points are moved
out by that much along their directions from that circle's centre and the fit redone.
The 3D sphere's image radius needs no such measurement: it follows from the two views'
centres (a view's radius moves a sphere along that view's ray, which the other view
sees across: 0.3 px of radius is 0.5 m of depth against some 13 px in the other view).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from armvision.vision.fitting import fit_circle
from armvision.vision.targets_model import SPHERE, Fit
from armvision.vision.targets_views import arc_coverage

if TYPE_CHECKING:
    from armvision.vision.targets_settings import TargetSettings

Array = np.ndarray


def sphere_shrink(fit: Fit, points: Array, refined: Array, settings: TargetSettings) -> Array:
    """How far inside the fitted sphere's image its points lie in each refined view, px.

    Parameters
    ----------
    fit : Fit
        A fit with the sphere in its model.
    points : ndarray, shape (N, 2), px
        The points it was fitted to (``fit.view`` says whose).
    refined : ndarray, shape (2,), bool
        The views read at their half levels; the others get 0.
    settings : TargetSettings
        ``shrink_band_px``, ``min_shrink_points``, ``min_shrink_cover``,
        ``max_shrink_px`` and ``boundary_inset_px``.

    Returns
    -------
    ndarray, shape (2,), px
        Per view, the sphere's image radius less the inset less the radius of the free
        circle through its points (within ``shrink_band_px`` of its outline), clipped to
        ``[0, max_shrink_px]``; 0 with fewer than ``min_shrink_points`` or with less than
        ``min_shrink_cover`` of the circle covered.
    """
    out = np.zeros(2)
    sphere = fit.image.sphere
    if sphere is None:
        return out
    near = (fit.owner == SPHERE) & (np.abs(fit.residuals) <= settings.shrink_band_px)
    for c in np.flatnonzero(refined):
        mine = points[near & (fit.view == c)]
        if len(mine) < settings.min_shrink_points:
            continue
        if arc_coverage(mine - sphere.uv[c]) < settings.min_shrink_cover:
            continue
        _, radius = fit_circle(mine)
        shrink = float(sphere.rho[c]) - settings.boundary_inset_px - radius
        out[c] = np.clip(shrink, 0.0, settings.max_shrink_px)
    return out


def grown(fit: Fit, points: Array, shrink: Array, settings: TargetSettings) -> Array:
    """``points`` with the sphere's own moved out by each view's ``shrink`` (2,), px.

    The sphere's points (within ``shrink_band_px`` of its fitted outline, nearer it than
    the box's) move along their directions from the free circle through them.
    """
    out = points.copy()
    near = (fit.owner == SPHERE) & (np.abs(fit.residuals) <= settings.shrink_band_px)
    for c in np.flatnonzero(shrink > 0):
        mine = near & (fit.view == c)
        centre, _ = fit_circle(points[mine])
        d = points[mine] - centre
        unit = d / np.maximum(np.sqrt(np.einsum("ij,ij->i", d, d)), 1e-9)[:, None]
        out[mine] = points[mine] + shrink[c] * unit
    return out
