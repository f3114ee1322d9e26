"""A noisy frame's sphere outlines fitted to its raw pixels: a blurred disc, least squares.

A frame with Gaussian or shot noise is median-filtered before it is labelled
(:mod:`armvision.vision.condition`), and its boundary points are then placed where the
filtered darkest channel meets the background (:mod:`armvision.vision.denoised_edges`).
Each of those crossings rests on a few filtered pixels: at noise severity 3 the moving
spheres' circles fitted to them err by 0.23 px (Gaussian) and 0.27 px (shot) per view,
median against their clean views' (8 poses, 48 views), most of the EE error left.

Here each moving sphere view's circle is fitted to the *raw* frame instead, to every
pixel in a band about its visible outline: the mean of the channels that are 0 on that
sphere's colour (:data:`ZERO_CHANNELS`: the red sphere's blue and green, say; the
background's grey in all of them), modelled as the background's level ``b`` (one per
sector of the outline) times what of the pixel the disc leaves uncovered, ``1 - Phi((r -
d) / edge_px)``, through the noise's clip at 0: ``E clip(v + n, 0, 255)`` for ``n`` a
zero-mean Gaussian of ``clip_sigma``, read off the inside's raised mean (``clip_sigma =
sqrt(2 pi) mean``: white noise on a 0 channel is clipped to half its draws; photon noise
leaves a 0 channel at 0, and so about no clip). Under white noise this least squares is
the efficient estimator of the centre and radius, unbiased by the clip (a synthetic
disc of radius 7 px under sigma 46, 60 draws: radius +0.004 px, centre sd 0.04 px).

Only the band within ``band_px`` of the denoised outline's circle, at the angles its
silhouette covers, is read (:func:`fit_disc`). The silhouette points are then shifted by
the fitted circle's change from theirs (:func:`refit_outline`): centre and radius, the
points keeping their scatter about it, so that the joint fit's sigma, which is measured
from that scatter, stays what it was calibrated on. A fit that fails, moves the circle by
more than ``max_shift_px`` or has too few pixels leaves the outline as it was.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from armvision.vision.segment import Colour, Outline

Array = np.ndarray

#: The BGR channels that are 0 on each sphere colour (at most 4 in a clean render).
ZERO_CHANNELS: dict[Colour, tuple[int, ...]] = {
    Colour.RED: (0, 1),
    Colour.GREEN: (0, 2),
    Colour.BLUE: (1, 2),
    Colour.YELLOW: (0,),
}


@dataclass(frozen=True)
class DiscFitSettings:
    """How a sphere view's circle is fitted to the raw noisy pixels about its outline.

    Attributes
    ----------
    band_px : float
        Pixels within this of the labelled circle, either side, are read, px.
    bin_deg : float
        A band pixel is read where the silhouette has a point in its bin of this many
        degrees about the labelled centre.
    sectors : int
        The background's level is fitted in this many sectors of the outline.
    edge_px : float
        Sigma of the render's edge, px: a pixel's coverage of a straight edge is a ramp
        1 px wide (sigma 0.29). Measured on 20 poses' clean and Gaussian noise 3 views
        (the fit's radius against the true one, the moving spheres): 0.3 leaves clean
        -0.07 / +0.01 / +0.02 px (blue / green / red) and the noise moves it by -0.03 to
        -0.06; 0.5 leaves -0.05 / +0.04 / +0.05 and the noise -0.06 to -0.09, which the
        fit's held radius turns into centre error (EE median Gaussian 3, seeds 0 / 1 / 2:
        9.1 / 7.2 / 8.8 mm at 0.5, 8.9 / 5.7 / 8.4 at 0.3).
    iterations : int
        Gauss-Newton steps.
    min_points : int
        Silhouette points below which a view is left as it was.
    min_pixels : int
        Band pixels below which a view is left as it was.
    max_shift_px : float
        A fit moving the centre or the radius further than this from the labelled
        circle is not used, px.
    """

    band_px: float = 3.0
    bin_deg: float = 6.0
    sectors: int = 8
    edge_px: float = 0.3
    iterations: int = 8
    min_points: int = 12
    min_pixels: int = 60
    max_shift_px: float = 2.0


DISC_FIT = DiscFitSettings()

_SQRT2 = np.sqrt(2.0)
_SQRT2PI = np.sqrt(2.0 * np.pi)


def _erf(x: Array) -> Array:
    """erf, Abramowitz and Stegun 7.1.26 (absolute error under 1.5e-7)."""
    s = np.sign(x)
    a = np.abs(x)
    t = 1.0 / (1.0 + 0.3275911 * a)
    poly = t * (
        0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429)))
    )
    return s * (1.0 - poly * np.exp(-a * a))


def _cdf(x: Array) -> Array:
    return 0.5 * (1.0 + _erf(x / _SQRT2))


def _pdf(x: Array) -> Array:
    return np.exp(-0.5 * x * x) / _SQRT2PI


def clipped_mean(v: Array, sigma: float, top: float = 255.0) -> tuple[Array, Array]:
    """``E clip(v + n, 0, top)`` for ``n ~ N(0, sigma^2)``, and its derivative in ``v``."""
    if sigma < 1e-3:
        return np.clip(v, 0.0, top), ((v > 0) & (v < top)).astype(float)
    z0, z1 = v / sigma, (v - top) / sigma
    low = v * _cdf(z0) + sigma * _pdf(z0)  # E max(X, 0)
    high = (v - top) * _cdf(z1) + sigma * _pdf(z1)  # E max(X - top, 0)
    return low - high, _cdf(z0) - _cdf(z1)


def _kasa(points: Array) -> tuple[Array, float]:
    """Algebraic circle through ``points`` (N, 2): centre (2,), radius."""
    a = np.column_stack([2 * points, np.ones(len(points))])
    b = (points**2).sum(axis=1)
    sol = np.linalg.lstsq(a, b, rcond=None)[0]
    centre = sol[:2]
    return centre, float(np.sqrt(max(sol[2] + centre @ centre, 1e-9)))


def fit_disc(
    raw: Array,
    channels: tuple[int, ...],
    points: Array,
    settings: DiscFitSettings = DISC_FIT,
) -> tuple[Array, float] | None:
    """The circle of the disc whose outline ``points`` are, fitted to ``raw``'s pixels.

    Parameters
    ----------
    raw : ndarray, shape (H, W, 3), uint8
        The frame as the camera gave it (not denoised).
    channels : tuple of int
        The channels that are 0 on the disc (:data:`ZERO_CHANNELS`).
    points : ndarray, shape (N, 2), px
        Its silhouette points, full-image ``(u, v)``.
    settings : DiscFitSettings

    Returns
    -------
    (centre, radius) : ndarray (2,) px and float px, or None where no fit is used.
    """
    s = settings
    if len(points) < s.min_points:
        return None
    c0, r0 = _kasa(points)
    h, w = raw.shape[:2]
    reach = r0 + s.band_px
    x0, x1 = int(max(np.floor(c0[0] - reach), 0)), int(min(np.ceil(c0[0] + reach), w - 1))
    y0, y1 = int(max(np.floor(c0[1] - reach), 0)), int(min(np.ceil(c0[1] + reach), h - 1))
    if x1 <= x0 or y1 <= y0:
        return None
    ys, xs = np.mgrid[y0 : y1 + 1, x0 : x1 + 1]
    px = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)
    d0 = np.hypot(px[:, 0] - c0[0], px[:, 1] - c0[1])
    band = np.abs(d0 - r0) <= s.band_px
    bins = int(round(360.0 / s.bin_deg))
    seen = np.zeros(bins, bool)
    angle = np.arctan2(points[:, 1] - c0[1], points[:, 0] - c0[0])
    seen[((angle + np.pi) / (2 * np.pi) * bins).astype(int) % bins] = True
    pa = np.arctan2(px[:, 1] - c0[1], px[:, 0] - c0[0])
    pbin = ((pa + np.pi) / (2 * np.pi) * bins).astype(int) % bins
    keep = band & seen[pbin]
    if np.count_nonzero(keep) < s.min_pixels:
        return None
    px = px[keep]
    rows, cols = px[:, 1].astype(int), px[:, 0].astype(int)
    y = raw[rows, cols][:, list(channels)].astype(float).mean(axis=1)
    sector = ((pa[keep] + np.pi) / (2 * np.pi) * s.sectors).astype(int) % s.sectors
    inside = d0[keep] < r0 - 1.5
    outside = d0[keep] > r0 + 1.5
    if not inside.any() or not outside.any():
        return None
    sigma = float(_SQRT2PI * y[inside].mean())
    # Each sector's background level, started at its outside pixels' mean (unclipped).
    b = np.array(
        [
            y[outside & (sector == k)].mean()
            if np.any(outside & (sector == k))
            else y[outside].mean()
            for k in range(s.sectors)
        ]
    )
    used = np.unique(sector)
    centre, radius = c0.copy(), r0
    e = s.edge_px
    n_b = s.sectors
    for _ in range(s.iterations):
        dx, dy = px[:, 0] - centre[0], px[:, 1] - centre[1]
        d = np.maximum(np.hypot(dx, dy), 1e-6)
        z = (radius - d) / e
        cover = _cdf(z)
        bk = b[sector]
        v = bk * (1.0 - cover)
        mean, slope = clipped_mean(v, sigma)
        g = -bk * _pdf(z) / e  # dv/dr
        jac = np.zeros((len(y), 3 + n_b))
        jac[:, 0] = g * dx / d
        jac[:, 1] = g * dy / d
        jac[:, 2] = g
        jac[np.arange(len(y)), 3 + sector] = 1.0 - cover
        jac *= slope[:, None]
        jac = jac[:, np.concatenate([[0, 1, 2], 3 + used])]
        step = np.linalg.lstsq(jac, y - mean, rcond=None)[0]
        if not np.all(np.isfinite(step)):
            return None
        centre = centre + step[:2]
        radius += float(step[2])
        b[used] += step[3:]
        if np.hypot(*step[:2]) < 1e-3 and abs(step[2]) < 1e-3:
            break
    if np.hypot(*(centre - c0)) > s.max_shift_px or abs(radius - r0) > s.max_shift_px:
        return None
    return centre, radius


def refit_outline(
    raw: Array, colour: Colour, outline: Outline, settings: DiscFitSettings = DISC_FIT
) -> Outline:
    """``outline`` with its silhouette points shifted to the circle :func:`fit_disc` fits.

    Each point moves by the change from the points' own (algebraic) circle to the fitted
    one: the centre's shift, and the radius's change along its ray from the old centre.
    Moved onto the fitted circle instead, their residuals vanished and the fit's sigma
    with them (Gaussian noise 1-3, 20 poses: 2-sigma coverage 17/20, 19/20, 14/17). The
    outline is returned as it was when the view has no fit.
    """
    channels = ZERO_CHANNELS.get(colour)
    on = outline.silhouette
    if channels is None or not on.any():
        return outline
    fit = fit_disc(raw, channels, outline.points[on], settings)
    if fit is None:
        return outline
    centre, radius = fit
    c0, r0 = _kasa(outline.points[on])
    d = outline.points[on] - c0
    length = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
    points = outline.points.copy()
    points[on] += (centre - c0) + (radius - r0) * d / length[:, None]
    return replace(outline, points=points)
