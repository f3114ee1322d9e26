"""A denoised frame's sphere outlines placed where the sphere's dark meets the background.

Under Gaussian and shot noise the frame is median-filtered before it is labelled
(:mod:`armvision.vision.condition`), and a coloured pixel then also needs a chroma of
``noisy_min_chroma`` (30; :class:`~armvision.vision.segment.ColourThresholds`): what the
filter leaves of the noise on the black links is dark and saturated. But the spheres are
lit from above, and their unlit lower part shows only the ambient light: value 19-22 in a
clean render (the red sphere's (0, 0, 19)), which the noise's clipped floor (the zero
channels raised, the lit one not) leaves with a chroma of 10-30 after the filter. The
labels lose that crescent, and its boundary pixels lie up to several px inside the
sphere's outline there (Gaussian noise severity 3, 20 poses at the true q: the bottom
octant's points 1.2-1.8 px further inside than in a clean render, the top's as they
were; the circles fitted to them 0.5-0.6 px high), or probe the unlabelled dark and do
not count as silhouette at all. How much is lost depends on the sphere's size and how
it is lit in that view, so the yellow sphere's offset does not take it out.

Every sphere colour's darkest channel (min of B, G, R) is near 0 whether lit or not, the
black links' too, and the background's (sky, ground, base) is its grey: in it the
silhouette is a dark-on-bright edge whatever the shading. Each labelled boundary point is
moved along its contour normal to where the darkest channel, read from ``inside_px``
inside it to ``outside_px`` outside, first crosses halfway between the ray's least at
the point and its most beyond; it is on the silhouette when the pixels ``probe_px`` and
half that beyond the crossing are background (:meth:`ColourFrame.is_background
<armvision.vision.segment.ColourFrame.is_background>`). A ray that meets a link's or
another colour's dark all the way out finds no such edge: the point is where something
hides the sphere. Silhouette points within ``clear_px`` of one of those are left out too
(a link's edge beside the sphere).

Only denoised frames with noise left (``min_residual_noise``) are refined; a clean render
never is. In a frame with strong noise the moving spheres' silhouettes are then shifted to
the circles fitted to the raw pixels (:mod:`armvision.vision.noisy_discs`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from armvision.vision import noisy_discs
from armvision.vision.noisy_discs import DISC_FIT, DiscFitSettings
from armvision.vision.segment import Colour, ColourFrame, Outline
from armvision.vision.soft_edges import profiles

Array = np.ndarray


@dataclass(frozen=True)
class DenoisedEdgeSettings:
    """How a denoised frame's boundary points are placed on their edges.

    Attributes
    ----------
    inside_px, outside_px : float
        The darkest channel is read from this far inside each labelled boundary point to
        this far outside it, along the contour's outward normal, px (the lost crescent
        is a few px deep; 10 px outside let rays cross a thin link to the sky beyond it:
        shot noise 3 EE median 14.5 mm, 10.3 at 4 px, 20 poses).
    step_px : float
        Sampling step along the normal, px.
    min_contrast : float
        Grey levels between the ray's least (inside) and most (outside) below which the
        point is not placed (the ground's darkest grey is about 80, a sphere's under 30).
    probe_px : float
        Beyond the crossing, the pixels this far and half as far must be background.
    clear_px : float
        Silhouette points within this of a point not on the silhouette are left out, px
        (3 measured against 2: shot noise severity 1-3 EE median 6.2 / 8.1 / 10.3 ->
        4.7 / 7.2 / 9.5 mm, Gaussian within 0.3 mm, 20 poses).
    inset_px : float
        How far inside the true outline the crossings lie, px (0: measured best of -0.4
        to 0.2, Gaussian and shot noise severities 1-3, 20 poses).
    min_residual_noise : float
        Only a denoised frame with more noise left than this (``Conditioning.
        residual_noise``, grey levels: Gaussian and shot noise leave 2-4) is refined;
        impulse noise's filter leaves 0.07, and its labels lose less (EE median at
        severities 1-3 refined 6.5 / 10.1 / 9.1 mm, labelled 6.3 / 9.9 / 8.0, 20 poses).
    disc_fit_colours : tuple of Colour
        The spheres whose placed silhouette is then shifted to the circle fitted to the
        raw frame (:func:`armvision.vision.noisy_discs.refit_outline`): the moving ones.
        The yellow's is not: its arc clear of the base and link 1 is short, and fitted
        so its offset scattered more (Gaussian noise 3, 20 poses, dv sd 0.69 -> 1.06 px
        against its clean views'; EE median 9.1 -> 13.4 mm with it).
    disc_fit_min_noise : float
        Only a frame whose measured noise (``Conditioning.noise``, grey levels) is above
        this is refitted: Gaussian noise 1 measures 20, shot noise 1 22, Gaussian 2 28.
        At Gaussian 1 the crossings are already good (0.1 px) and the refit moved the
        spheres against the yellow's offset (-0.1 px in v): EE median 5.2 -> 8.2 mm
        refitted (20 poses); shot noise 1 4.7 -> 4.5.
    disc_fit : DiscFitSettings
    """

    inside_px: float = 2.0
    outside_px: float = 4.0
    step_px: float = 0.5
    min_contrast: float = 40.0
    probe_px: float = 3.0
    clear_px: float = 3.0
    inset_px: float = 0.0
    min_residual_noise: float = 1.0
    disc_fit_colours: tuple[Colour, ...] = (Colour.BLUE, Colour.GREEN, Colour.RED)
    disc_fit_min_noise: float = 25.0
    disc_fit: DiscFitSettings = DISC_FIT

    def refines(self, frame: ColourFrame) -> bool:
        """Whether ``frame`` was denoised with noise left, so its outlines are placed here."""
        c = frame.conditioning
        return c.passes > 0 and c.residual_noise > self.min_residual_noise and not frame.soft


DENOISED_EDGES = DenoisedEdgeSettings()


def darkest_channel(frame: ColourFrame) -> Array:
    """The frame's darkest channel over its labelled region, float32, region coordinates."""
    h, w = frame.labels.shape
    x0, y0 = (int(v) for v in frame.origin)
    region = frame.image[y0 : y0 + h, x0 : x0 + w]
    low = cv2.min(cv2.min(region[..., 0], region[..., 1]), region[..., 2])
    return low.astype(np.float32)


def edge_points(
    frame: ColourFrame,
    darkest: Array,
    points: Array,
    normals: Array,
    settings: DenoisedEdgeSettings = DENOISED_EDGES,
) -> tuple[Array, Array]:
    """Each point moved along its normal to where its dark meets the background.

    Parameters
    ----------
    frame : ColourFrame
        A denoised frame.
    darkest : ndarray, shape (h, w), float32
        Its :func:`darkest_channel`.
    points : ndarray, shape (N, 2), px
        Boundary pixel centres, full-image ``(u, v)``.
    normals : ndarray, shape (N, 2)
        Outward unit normals.
    settings : DenoisedEdgeSettings

    Returns
    -------
    points : ndarray, shape (N, 2), px
        The crossings (the input point where ``on`` is False).
    on : ndarray, shape (N,), bool
        Where the ray found the background beyond a crossing: on the silhouette.
    """
    n = len(points)
    if n == 0 or darkest.size == 0:
        return points.copy(), np.zeros(n, bool)
    s = settings
    t = np.arange(-s.inside_px, s.outside_px + 1e-9, s.step_px)
    profile = profiles(darkest, frame.origin, points, normals, t)
    at = int(round(s.inside_px / s.step_px))  # the sample at the labelled point
    inside = profile[:, : at + 1].min(axis=1)
    outside = profile[:, at:].max(axis=1)
    level = 0.5 * (inside + outside)
    above = profile >= level[:, None]
    # The first crossing outward of the level after the labelled point's inside.
    start = np.argmin(profile[:, : at + 1], axis=1)
    k = np.arange(len(t))
    cross = ~above[:, :-1] & above[:, 1:] & (k[None, :-1] >= start[:, None])
    found = cross.any(axis=1)
    i = np.argmax(cross, axis=1)
    rows = np.arange(n)
    a, b = profile[rows, i], profile[rows, i + 1]
    frac = np.clip((level - a) / np.maximum(b - a, 1e-6), 0.0, 1.0)
    crossing = t[i] + frac * s.step_px
    moved = points + np.where(found, crossing, 0.0)[:, None] * normals
    probes = np.rint(
        np.concatenate([moved + 0.5 * s.probe_px * normals, moved + s.probe_px * normals])
    ).astype(int)
    background = frame.is_background(probes)
    on = found & (outside - inside >= s.min_contrast) & background[:n] & background[n:]
    return np.where(on[:, None], moved, points), on


def refine_outline(
    frame: ColourFrame,
    darkest: Array,
    outline: Outline,
    settings: DenoisedEdgeSettings = DENOISED_EDGES,
    colour: Colour | None = None,
) -> Outline:
    """``outline`` with every boundary point placed by :func:`edge_points`.

    Its silhouette: the points placed on the background, less those within ``clear_px``
    of a point that was not. With the sphere's ``colour`` one of ``settings.disc_fit_colours``
    in a frame noisier than ``disc_fit_min_noise``, the silhouette points are then shifted
    to the circle fitted to the raw frame's pixels about them
    (:func:`armvision.vision.noisy_discs.refit_outline`).
    """
    if outline.normals is None:
        raise ValueError("refine_outline needs an Outline with normals")
    moved, on = edge_points(frame, darkest, outline.points, outline.normals, settings)
    hidden = outline.points[~on]
    if len(hidden) and on.any():
        d = moved[on, None, :] - hidden[None, :, :]
        near = np.einsum("ijk,ijk->ij", d, d).min(axis=1) <= settings.clear_px**2
        on[np.flatnonzero(on)[near]] = False
    placed = replace(outline, points=moved, silhouette=on)
    if (
        colour is None
        or colour not in settings.disc_fit_colours
        or frame.conditioning.noise <= settings.disc_fit_min_noise
    ):
        return placed
    return noisy_discs.refit_outline(frame.raw, colour, placed, settings.disc_fit)
