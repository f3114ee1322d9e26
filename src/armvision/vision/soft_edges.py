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

A blur wider than a small sphere (defocus and motion blur at severity 3) has its profiles'
inside level taken at the spheres' own (their darkest channel is 0-4), which a ramp longer
than the reach never shows; and a motion streak is told from a defocus by how much wider
its ramps are along one direction (:func:`ramps`).

A streak's crossings on a small disc do not lie on its moved outline: the taps slide
along the curved edge where the normal is across the streak (0.7-0.8 px inside on the
moving spheres at motion blur severity 3), not where it is along it. In a streaked frame
the streak is read off the ramps (:func:`streak`: direction, sign and the taps' sigma) and
each point's crossing shift modelled on a disc of its sphere's radius
(:meth:`Streak.crossing_shift`; the joint estimator takes it out,
:class:`~armvision.vision.joints_observations.SphereViews`).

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
    wide_sigma_px : float
        A refined frame blurred wider than this (``edge_sigma``, px: defocus and motion
        blur at severity 3, 2.0-3.1 px measured; JPEG's and pixelation's 0.6-1.1 never)
        takes ``wide_inside_level`` and ``wide_curvature``.
    wide_inside_level : float
        In such a frame the inside level is at most this, grey levels: every sphere
        colour's darkest channel (at most 4, SPEC section 4). The profile's own least is
        not: across a sphere narrower than the blur (the red's 16 px under a 6 px disk)
        or along a streak longer than the reach the ramp never gets down to it, and half
        way to a raised inside is outside the edge (20 poses, severity 3, EE median / p95
        with the profile's least and with this, the rest as now: defocus 10.9 / 19.9 ->
        8.4 / 18.2 mm, motion blur 15.9 / 43.3 -> 11.6 / 19.5 mm).
    wide_curvature : float
        ``curvature`` of such a frame, on the sigma of its spheres' own ramps
        (:class:`Ramps`) rather than ``edge_sigma``: 0.48 computed for ImageNet-C's
        severity-3 disk (0.71 sigma^2 / radius with the disk's sigma^2 = 9.25 px^2, its
        quartile sigma 3.7 px); 0.4 / 0.5 / 0.6 measured, defocus severity 3 EE median /
        p95 8.8 / 17.0, 8.9 / 14.8, 9.5 / 17.4 mm (20 poses).
    streak_curvature : float
        ``curvature`` of a wide frame whose blur is a streak (``FitSettings.refit_min_streak``
        of the joint estimator), on ``edge_sigma``: a one-sided streak's crossings have no
        disk's curvature (their inset varies with direction), and this is measured best
        of 0.4-1.2 (motion blur severity 3, 20 poses: EE median / p95 11.6 / 19.5 mm at
        0.8, 10.4 / 19.9 at 0.6, 12.1 / 24.4 at 1.0). Used only where the streak itself
        cannot be read (:func:`streak` None); otherwise each point's shift is modelled
        and the curvature is 0.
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
    wide_sigma_px: float = 2.0
    wide_inside_level: float = 4.0
    wide_curvature: float = 0.5
    streak_curvature: float = 0.8

    def wide_blur(self, frame: ColourFrame) -> bool:
        """Whether ``frame`` is refined and blurred wider than ``wide_sigma_px``."""
        return self.refines(frame) and frame.edge_sigma > self.wide_sigma_px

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
    if frame.darkest.size == 0:
        return points.copy(), np.zeros(len(points), bool)
    return _half_level(
        frame.darkest,
        frame.origin,
        frame.edge_sigma,
        settings.wide_blur(frame),
        points,
        normals,
        settings,
    )


def image_half_level_points(
    image: Array,
    origin: Array,
    edge_sigma: float,
    points: Array,
    normals: Array,
    settings: SoftEdgeSettings = SOFT_EDGES,
) -> tuple[Array, Array]:
    """:func:`half_level_points` on any image dark inside its outlines and bright outside.

    ``image`` (h, w) float32 at ``origin`` (its top-left pixel's full-image ``(u, v)``),
    ramps about ``edge_sigma`` px wide (the reach of the profiles): a darkest-channel
    image read as a frame of ``edge_sigma`` px is (the JPEG model's,
    :mod:`~armvision.vision.jpeg_synthesis`), or the black arm's brightest channel
    (:meth:`~armvision.vision.dark.DarkFrame.pixelated_points`).
    """
    return _half_level(image, origin, edge_sigma, False, points, normals, settings)


def _half_level(
    darkest: Array,
    origin: Array,
    edge_sigma: float,
    wide: bool,
    points: Array,
    normals: Array,
    settings: SoftEdgeSettings,
) -> tuple[Array, Array]:
    """:func:`half_level_points` on a darkest-channel image ``darkest`` at ``origin``."""
    n = len(points)
    if n == 0:
        return points.copy(), np.zeros(n, bool)
    reach = settings.reach_sigmas * edge_sigma + settings.reach_px
    t, profile = _sample(darkest, origin, points, normals, reach, settings.step_px)
    k = len(t)
    inside = profile[:, : k // 4].min(axis=1)
    if wide:
        # The spheres' own darkest channel (at most 4, SPEC section 4), not the profile's
        # least: a ramp longer than the reach, or a sphere narrower than the blur, never
        # gets down to it, and half way to a raised inside is too far out.
        inside = np.minimum(inside, settings.wide_inside_level)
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


def profiles(darkest: Array, origin: Array, points: Array, normals: Array, t: Array) -> Array:
    """An image sampled along each point's normal, (N, K), bilinear.

    ``darkest`` (h, w) float32 at ``origin`` (its top-left pixel's full-image ``(u,
    v)``), ``points`` (N, 2) full-image px, ``normals`` (N, 2) unit, ``t`` (K,) px along
    them; beyond the image its border repeats.
    """
    local = points - origin
    xy = (local[:, None, :] + t[None, :, None] * normals[:, None, :]).astype(np.float32)
    return cv2.remap(
        darkest, xy[..., 0], xy[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )


def _sample(
    darkest: Array, origin: Array, points: Array, normals: Array, reach: float, step: float
) -> tuple[Array, Array]:
    """Samples ``t`` (K,) px from ``-reach`` to ``reach`` and the :func:`profiles` there."""
    t = np.arange(-reach, reach + 1e-9, step)
    return t, profiles(darkest, origin, points, normals, t)


def _silhouettes(outlines: list[Outline]) -> tuple[Array, Array] | None:
    """Every outline's silhouette points and normals, (N, 2) each; None under 16 points."""
    points = [o.points[o.silhouette] for o in outlines]
    normals = [o.normals[o.silhouette] for o in outlines if o.normals is not None]
    if len(normals) != len(points) or sum(len(p) for p in points) < 16:
        return None
    return np.concatenate(points), np.concatenate(normals)


@dataclass(frozen=True)
class Ramps:
    """How wide a wide blur's ramps are on the spheres' own outlines (:func:`ramps`).

    Attributes
    ----------
    streak : float
        How much wider they are in one direction: each silhouette point's ramp width
        against its normal's direction phi, fitted with ``w0 + a cos 2 phi + b sin 2 phi``,
        ``hypot(a, b) / w0``. A disk or Gaussian blur's ramps are as wide every way (0); a
        one-sided motion streak's as wide as its share along the normal,
        ``|cos(phi - streak)|`` (2/3).
    sigma_px : float
        Their median width over 1.35 (a Gaussian's quartiles), px: the blur's width on the
        spheres themselves, where the frame's ``edge_sigma`` (counted over the whole
        region's ramps) scatters with what else is in view (defocus severity 3, 20 poses
        x 2 cameras: ``edge_sigma`` 2.3-3.1 px, this 3.70-3.89 px).
    """

    streak: float
    sigma_px: float


def ramps(
    frame: ColourFrame, outlines: list[Outline], settings: SoftEdgeSettings = SOFT_EDGES
) -> Ramps:
    """The ramps of ``frame``'s refined ``outlines``' silhouette points.

    A point's ramp width is where its profile runs from a quarter to three quarters of the
    way from its inside level (at most ``wide_inside_level``) to its outside level.
    ``Ramps(0, edge_sigma)`` with fewer than 16 points.
    """
    found = _silhouettes(outlines)
    if found is None:
        return Ramps(0.0, frame.edge_sigma)
    p, n = found
    reach = settings.reach_sigmas * frame.edge_sigma + settings.reach_px
    _, profile = _sample(frame.darkest, frame.origin, p, n, reach, settings.step_px)
    k = profile.shape[1]
    inside = np.minimum(profile[:, : k // 4].min(axis=1), settings.wide_inside_level)[:, None]
    outside = profile[:, 3 * k // 4 :].max(axis=1)[:, None]
    quarter = (profile > 0.75 * inside + 0.25 * outside) & (
        profile < 0.25 * inside + 0.75 * outside
    )
    width = np.count_nonzero(quarter, axis=1) * settings.step_px
    phi = 2.0 * np.arctan2(n[:, 1], n[:, 0])
    design = np.column_stack([np.ones(len(phi)), np.cos(phi), np.sin(phi)])
    w0, a, b = np.linalg.lstsq(design, width, rcond=None)[0]
    streak = float(np.hypot(a, b) / w0) if w0 > 0 else 0.0
    return Ramps(streak, float(np.median(width)) / 1.35)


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


#: A streaked frame's ramp-width amplitude over the taps' sigma: a half-Gaussian's
#: quartile spread is 0.831 sigma, but the spheres' curved outlines (8-25 px radii) cut
#: the long tail short: the amplitude over the true sigma measured 0.52 (motion blur
#: severities 1 / 2 / 3, sigma 3 / 5 / 8: 1.7 / 3.1 / 5.0 px fitted, 8 poses x 2 views).
STREAK_WIDTH_PER_SIGMA = 0.52


@dataclass(frozen=True)
class Streak:
    """A one-sided motion streak: half-Gaussian taps along one direction (:func:`streak`).

    ImageNet-C's motion kernel: tap ``i`` px along ``direction`` weighs
    ``exp(-i^2 / (2 sigma^2))``; the image's content moves that way.

    Attributes
    ----------
    direction : ndarray, shape (2,)
        Unit ``(u, v)`` the content is streaked along.
    sigma_px : float
        The taps' sigma, px.
    """

    direction: Array
    sigma_px: float

    def crossing_shift(
        self,
        normals: Array,
        radius: float,
        edge_sigma: float,
        settings: SoftEdgeSettings = SOFT_EDGES,
    ) -> tuple[Array, Array]:
        """How far outside a disc's outline its streaked half-level crossings lie, px (N,).

        A dark disc of ``radius`` px on a grey ground is drawn (2x supersampled), streaked
        with these taps and read as a wide blur's outlines are (:func:`half_level_points`,
        its reach on ``edge_sigma``) along 72 normals from the disc's centre moved by
        the straight edges' common shift; each crossing less the radius, interpolated at
        ``normals``' angles. A straight edge's crossing is that common shift along its
        normal alone; a disc's differs where the taps slide along its curved outline
        (inside, by up to 0.9 px on an 8 px disc, where the normal is across the streak)
        and where the profile's reach does not get to the levels.

        Parameters
        ----------
        normals : ndarray, shape (N, 2)
            Outward unit normals.
        radius : float
            The disc's radius, px.
        edge_sigma : float
            The frame's ``edge_sigma``, px (the profiles' reach).
        settings : SoftEdgeSettings
        """
        taps = np.arange(int(np.ceil(3.0 * self.sigma_px)) + 1, dtype=float)
        weights = np.exp(-(taps**2) / (2.0 * self.sigma_px**2))
        weights /= weights.sum()
        # The straight edges' common shift along the direction: the taps' half-weight
        # point, each tap a pixel wide.
        edges = np.arange(-1.0, taps[-1] + 1.0, 0.05)
        bright = (np.clip(edges[:, None] - taps[None, :] + 0.5, 0.0, 1.0) * weights).sum(axis=1)
        shift = float(edges[np.argmax(bright >= 0.5)]) * self.direction
        reach = settings.reach_sigmas * edge_sigma + settings.reach_px
        half = int(np.ceil(radius + taps[-1] + reach + 4.0))
        size, ss = 2 * half + 1, 2
        fine = (np.arange(size * ss) + 0.5) / ss - half - 0.5
        inside = fine[None, :] ** 2 + fine[:, None] ** 2 < radius * radius
        disc = np.where(inside, 0.0, 178.0).reshape(size, ss, size, ss).mean(axis=(1, 3))
        # filter2D correlates: the tap that moves the content by i * direction reads the
        # pixel i * direction back; bilinear weights for sub-pixel taps.
        m = int(np.ceil(taps[-1])) + 1
        kernel = np.zeros((2 * m + 1, 2 * m + 1))
        back = -taps[:, None] * self.direction[None, :] + m
        x0, y0 = np.floor(back[:, 0]).astype(int), np.floor(back[:, 1]).astype(int)
        fx, fy = back[:, 0] - x0, back[:, 1] - y0
        for dx, dy, w in (
            (0, 0, (1 - fx) * (1 - fy)),
            (1, 0, fx * (1 - fy)),
            (0, 1, (1 - fx) * fy),
            (1, 1, fx * fy),
        ):
            np.add.at(kernel, (y0 + dy, x0 + dx), weights * w)
        blurred = cv2.filter2D(
            disc.astype(np.float32), -1, kernel.astype(np.float32), borderType=cv2.BORDER_REPLICATE
        )
        angles = np.linspace(-np.pi, np.pi, 73)
        u = np.column_stack([np.cos(angles), np.sin(angles)])
        centre = np.array([half, half], float) + shift
        moved, ok = _half_level(
            blurred, np.zeros(2), edge_sigma, True, centre + radius * u, u, settings
        )
        crossing = np.einsum("ij,ij->i", moved - centre, u) - radius
        if np.count_nonzero(ok) < 8:
            return np.zeros(len(normals)), np.full(len(normals), np.nan)
        levels = ramp_levels(blurred, np.zeros(2), edge_sigma, moved, u, settings)
        a = np.arctan2(normals[:, 1], normals[:, 0])
        shift_at = np.interp(a, angles[ok], crossing[ok], period=2 * np.pi)
        width_at = np.interp(a, angles[ok], (levels[3] - levels[1])[ok], period=2 * np.pi)
        return shift_at, width_at


def ramp_levels(
    darkest: Array,
    origin: Array,
    edge_sigma: float,
    points: Array,
    normals: Array,
    settings: SoftEdgeSettings = SOFT_EDGES,
) -> tuple[Array, Array, Array, Array, Array]:
    """Where each point's profile first gets 10, 25, 50, 75 and 90 % of the way up, px.

    Along the outward normals (N, 2) from ``points`` (N, 2) of the darkest-channel image
    ``darkest`` at ``origin``, from the inside level (at most ``wide_inside_level``) to
    the outside level (the outer quarter's most), the reach as :func:`half_level_points`';
    five arrays (N,).
    """
    reach = settings.reach_sigmas * edge_sigma + settings.reach_px
    t, profile = _sample(darkest, origin, points, normals, reach, settings.step_px)
    k = profile.shape[1]
    inside = np.minimum(profile[:, : k // 4].min(axis=1), settings.wide_inside_level)
    outside = profile[:, 3 * k // 4 :].max(axis=1)
    level = (profile - inside[:, None]) / np.maximum(outside - inside, 1e-6)[:, None]
    first = [t[np.argmax(level >= share, axis=1)] for share in (0.1, 0.25, 0.5, 0.75, 0.9)]
    return first[0], first[1], first[2], first[3], first[4]


def streak(
    frame: ColourFrame, outlines: list[Outline], settings: SoftEdgeSettings = SOFT_EDGES
) -> Streak | None:
    """The streak a frame's refined ``outlines``' silhouette ramps show, or None.

    Each point's ramp width (a quarter to three quarters of the way up,
    :func:`ramp_levels`) against its normal's angle ``phi`` is fitted with
    ``w0 + A |cos(phi - theta)|`` for every ``theta`` (1 degree steps; the one that
    explains the most variance): a straight edge's ramp under the streak spans the taps'
    quartiles times the normal's share along it, ``sigma = A /``
    :data:`STREAK_WIDTH_PER_SIGMA`. The sign: along the streak the ramp's outer tail is
    the long one (the taps are densest at the pixel itself), the 10-50 and 50-90 % spans
    compared on the points within 35 degrees of the direction. None with fewer than 16
    points, fewer than 4 along the direction or a non-positive ``A``.

    Measured on motion blur severity 3 (20 poses x 2 views, against the seeded angle): the
    direction within 5 degrees in most views (14 at most), the sign right in every one,
    sigma 6.2-9.8 px for the kernel's 8.
    """
    found = _silhouettes(outlines)
    if found is None:
        return None
    p, n = found
    t10, t25, t50, t75, t90 = ramp_levels(
        frame.darkest, frame.origin, frame.edge_sigma, p, n, settings
    )
    width = t75 - t25
    phi = np.arctan2(n[:, 1], n[:, 0])
    thetas = np.deg2rad(np.arange(0.0, 180.0, 1.0))
    # Least squares of width on (1, |cos(phi - theta)|) for every theta at once: the best
    # theta explains the most variance (the largest squared correlation).
    share = np.abs(np.cos(phi[:, None] - thetas[None, :]))
    x = share - share.mean(axis=0)
    y = width - width.mean()
    sxx = np.maximum((x * x).sum(axis=0), 1e-12)
    sxy = y @ x
    best = int(np.argmax(sxy * sxy / sxx))
    theta, amplitude = float(thetas[best]), float(sxy[best] / sxx[best])
    if amplitude <= 0:
        return None
    share = np.cos(phi - theta)
    along = np.abs(share) > np.cos(np.deg2rad(35.0))
    if np.count_nonzero(along) < 4:
        return None
    skew = (t90 - t50) - (t50 - t10)
    sign = 1.0 if np.median(skew[along] * np.sign(share[along])) >= 0 else -1.0
    direction = sign * np.array([np.cos(theta), np.sin(theta)])
    return Streak(direction, amplitude / STREAK_WIDTH_PER_SIGMA)
