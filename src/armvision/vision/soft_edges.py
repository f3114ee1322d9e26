"""Sub-pixel outlines in a soft image: where each edge's ramp crosses its half level.

In a blurred, JPEG-compressed or pixelated frame (:attr:`ColourFrame.soft
<armvision.vision.segment.ColourFrame.soft>`) a sphere's edge is a ramp some
``edge_sigma`` wide, and the half-level labels only place it to within a pixel or so: their
threshold compares each pixel with the brightest background nearby, which beside the white
base or a lit patch of ground is not the background the sphere is seen against, and the
boundary pixels snap to the pixel grid. Here each silhouette point is moved along its
contour normal to where the profile of the frame's darkest channel (0 on every sphere's
colour, the background's grey outside) crosses halfway between its inside and outside
levels, read off that same ray: a symmetric blur leaves a straight edge there whatever the
background's grey. A one-sided motion streak moves every edge by the same amount (the
streak's median along the edge normal is the streak's median times the normal's share),
which the yellow sphere's image offset absorbs.

Points the ramp cannot place are left out of the fit: a profile with too little contrast,
more than one crossing (JPEG's ringing) or none near the labelled edge, or an outside that
is not flat (another object within the blur's reach along the ray); and silhouette points
within the blur's reach of where something hides the sphere along its outline (a link's
black, blurred, reads as sphere).

A crisp render is never refined (the labelled boundary pixels are exact there).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from armvision.vision.segment import ColourFrame, Outline

Array = np.ndarray


@dataclass(frozen=True)
class SoftEdgeSettings:
    """How far along each normal the profile is read, and which points are kept.

    Attributes
    ----------
    step_px : float
        Sampling step along the normal, px.
    reach_sigmas, reach_px : float
        The profile runs ``reach_sigmas edge_sigma + reach_px`` either side of the point.
    min_contrast : float
        Grey levels between the inside and outside levels below which a point is dropped.
    max_outside_spread : float
        A point is dropped when the outer quarter of its profile varies by more than this
        share of its contrast (something else within the blur's reach).
    clear_sigmas, clear_px : float
        A silhouette point within ``clear_sigmas edge_sigma + clear_px`` of a boundary
        point that is not on the silhouette is dropped, px.
    yellow_clear_sigmas, yellow_clear_px : float
        The fixed yellow sphere's outline is read only where the directions that the base
        and link 1 never hide reach ``yellow_clear_sigmas edge_sigma + yellow_clear_px``
        further either side, px.
    curvature : float
        A refined frame's half-level crossings lie ``curvature edge_sigma^2 / radius``
        inside a blurred disc's true outline (0.71 computed for ImageNet-C's defocus
        disks, 0.5 for a Gaussian; 0.6 measured best of 0.5 to 0.7 over defocus and motion
        blur at severities 1 to 3, 20 poses).
    min_sigma_px, max_sigma_px : float
        Only a frame whose measured ``edge_sigma`` lies between these is refined, px. A
        wider blur (defocus and motion blur at severities 4 and 5: 2.8 to 8 px) reaches
        across the small spheres and the gaps between them (colour-joint EE median 0.27
        -> 1.4 m at defocus severity 5 refined, 20 poses). Every narrower soft frame is
        refined: JPEG's and pixelation's too (0.6-1.1 px measured), with the image
        offsets refitted (``FitSettings.refit_max_sigma_px`` of the joint estimator):
        without that refit JPEG's short, ringing yellow arc made them worse (EE median
        15 -> 40 mm at quality 25).
    """

    step_px: float = 0.5
    reach_sigmas: float = 2.0
    reach_px: float = 3.0
    min_contrast: float = 20.0
    max_outside_spread: float = 0.25
    clear_sigmas: float = 2.0
    clear_px: float = 0.0
    yellow_clear_sigmas: float = 1.0
    yellow_clear_px: float = 0.0
    curvature: float = 0.6
    min_sigma_px: float = 0.0
    max_sigma_px: float = 3.3

    def refines(self, frame: ColourFrame) -> bool:
        """Whether ``frame``'s outlines are refined: soft, blurred within the bounds."""
        return frame.soft and self.min_sigma_px <= frame.edge_sigma <= self.max_sigma_px


SOFT_EDGES = SoftEdgeSettings()


def half_level_points(
    frame: ColourFrame, points: Array, normals: Array, settings: SoftEdgeSettings = SOFT_EDGES
) -> tuple[Array, Array]:
    """Each point moved along its normal to its profile's half-level crossing.

    Parameters
    ----------
    frame : ColourFrame
        A soft frame (its :attr:`~armvision.vision.segment.ColourFrame.darkest` is read).
    points : ndarray, shape (N, 2), px
        Boundary pixel centres, full-image ``(u, v)``.
    normals : ndarray, shape (N, 2)
        Outward unit normals.
    settings : SoftEdgeSettings

    Returns
    -------
    points : ndarray, shape (N, 2), px
        The crossings (the input point where ``ok`` is False).
    ok : ndarray, shape (N,), bool
        Where the profile placed the edge.
    """
    darkest = frame.darkest
    n = len(points)
    if n == 0 or darkest.size == 0:
        return points.copy(), np.zeros(n, bool)
    reach = settings.reach_sigmas * frame.edge_sigma + settings.reach_px
    t = np.arange(-reach, reach + 1e-9, settings.step_px)
    k = len(t)
    local = points - frame.origin
    xy = (local[:, None, :] + t[None, :, None] * normals[:, None, :]).astype(np.float32)
    profile = cv2.remap(
        darkest, xy[..., 0], xy[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    inside = profile[:, : k // 4].min(axis=1)
    outer = profile[:, 3 * k // 4 :]
    outside = outer.max(axis=1)
    contrast = outside - inside
    level = 0.5 * (inside + outside)
    above = profile >= level[:, None]
    # Crossings from the inside (below the level) to the outside between samples i, i+1;
    # the one nearest the labelled edge (t = 0) counts.
    cross = ~above[:, :-1] & above[:, 1:]
    middle = 0.5 * (t[:-1] + t[1:])
    i = np.argmin(np.where(cross, np.abs(middle)[None, :], np.inf), axis=1)
    rows = np.arange(n)
    a, b = profile[rows, i], profile[rows, i + 1]
    frac = np.clip((level - a) / np.maximum(b - a, 1e-6), 0.0, 1.0)
    crossing = t[i] + frac * settings.step_px
    changes = np.count_nonzero(above[:, :-1] != above[:, 1:], axis=1)
    ok = cross[rows, i] & (changes == 1) & (contrast >= settings.min_contrast)
    ok &= outer.max(axis=1) - outer.min(axis=1) <= settings.max_outside_spread * contrast
    ok &= np.abs(crossing) < reach / 2
    out = points + np.where(ok, crossing, 0.0)[:, None] * normals
    return out, ok


def refine_outline(
    frame: ColourFrame, outline: Outline, settings: SoftEdgeSettings = SOFT_EDGES
) -> Outline:
    """``outline`` with its silhouette points at their half-level crossings.

    The silhouette keeps only the points :func:`half_level_points` placed that lie clear
    of every boundary point not on the silhouette (``clear_sigmas``, ``clear_px``).
    """
    if outline.normals is None:
        raise ValueError("refine_outline needs an Outline with normals")
    sil = np.flatnonzero(outline.silhouette)
    hidden = outline.points[~outline.silhouette]
    keep = np.ones(len(sil), bool)
    if len(hidden) and len(sil):
        clear = settings.clear_sigmas * frame.edge_sigma + settings.clear_px
        d = outline.points[sil, None, :] - hidden[None, :, :]
        keep = np.einsum("ijk,ijk->ij", d, d).min(axis=1) > clear * clear
    sil = sil[keep]
    moved, ok = half_level_points(frame, outline.points[sil], outline.normals[sil], settings)
    points = outline.points.copy()
    points[sil] = moved
    silhouette = np.zeros(len(points), bool)
    silhouette[sil[ok]] = True
    return replace(outline, points=points, silhouette=silhouette)
