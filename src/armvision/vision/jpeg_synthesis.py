"""A JPEG frame's sphere outlines corrected by analysis by synthesis.

JPEG at low quality (ImageNet-C's 25 to 7) moves a small sphere's half-level outline
(:mod:`armvision.vision.soft_edges`) by a few tenths of a pixel, differently in every
view: the shift is set by the sphere's own pixels (its shading, where it sits on the
8 x 8 / 16 x 16 block grid) and the quantiser. Measured on the red sphere (the end
effector's, 20 poses x 2 views, JPEG quality 15, against the true centre): the
crossings' centre is 0.24 px off (median); the same outline read on the JPEG of the
clean render's sphere pixels alone, pasted on a flat grey, lands within 0.02 px of the
frame's: its neighbours (links, targets, ground) matter little, the sphere and the grid
everything. That shift can be predicted, and taken out:

1. the frame's quality is read off the image itself (:func:`frame_quality`);
2. a model of the sphere (:func:`sphere_patch`: an ellipse at the outline's fitted
   centre and radius, shaded as a Lambertian sphere so that after JPEG it shades as the
   decoded pixels do, on the grey around it) is drawn on the image's own block grid,
   passed through JPEG at that quality, and read as the frame was (the same labelled
   points, normals and profiles);
3. the shift of the model's crossings' centre from its own is the JPEG's
   (:func:`centre_bias`), and the frame's crossings move back by it.

The green and blue spheres (joint 4's and joint 2's) sit between two links, and there
the neighbours do matter: JPEG's ringing and chroma bleed from the links' black, and
the horizon behind the green's top, move their outlines by as much as their own pixels
do. They are modelled on the frame's own scene around them (:func:`background_image`:
the decoded patch, the sphere and its edge ramp filled in from around it), and the
green's points that read the horizon rather than its edge are dropped first
(:func:`horizon_row`; the half level there falls between the ground and the sky,
which no model placed by those points predicts). Their centre errors fall by a
quarter to a third (:class:`JpegSynthesisSettings` ``background_colours``), and with
them the EE's (JPEG severities 1 / 2 / 3, 60 poses over seeds 0-2: median 7.0 / 10.2
/ 10.9 -> 6.7 / 8.3 / 8.9 mm, p95 19.0 / 28.3 / 36.6 -> 17.2 / 27.8 / 32.6 mm).

How far that gets is set by the model. At the true centre (JPEG quality 15, 40 views)
the clean render's exact sphere pixels predict the frame's shift to 0.02 px, those
pixels' outline with a planar shading to 0.10, a circle with the exact colours to 0.14;
this model, from the decoded image alone, leaves the red sphere's centre 0.12 px off
(median; 0.19 as read; p90 0.35 and 0.40; JPEG severities 2 and 3, seeds 0 and 1). The
rest JPEG has destroyed: which pixels at the outline were the sphere's, and their
colour, are what decides the shift, and the decoded image does not say them.

Only frames whose quality is found take this path (:class:`~armvision.vision.
joints_observations.SphereViews`); a crisp render is never soft and never comes here, a
blur or a pixelation is no JPEG and is left as it was.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from armvision.vision.fitting import fit_circle, fit_circle_shift
from armvision.vision.segment import Colour

Array = np.ndarray


@dataclass(frozen=True)
class JpegSynthesisSettings:
    """How a JPEG frame's quality is read and its spheres' outlines corrected.

    Attributes
    ----------
    colours : tuple of Colour
        The spheres whose outlines are corrected: the red (the end effector's, and the
        EE error's largest carrier: at the true q, removing its centre errors alone
        takes the JPEG severity 2 / 3 EE medians from 11.3 / 12.5 to 3.9 / 6.3 mm, 20
        poses), and the green and blue, which carry the rest through the chain (the
        green's alone 9.8 / 10.6 -> 8.3 / 7.8 mm, seed 0, with the red's corrected).
        Corrected on a flat grey, as the red is, the green and blue centre errors
        hardly moved (20 poses x 2 views x severities 2, 3 x seeds 0, 1: median 0.39
        -> 0.36 and 0.21 -> 0.21 px) and the EE got no better; on their own background
        (``background_colours``) they do (below).
    background_colours : tuple of Colour
        The spheres modelled on the frame's own scene around them (:func:`background_image`:
        the decoded patch with the sphere's disc and ``hole_px`` beyond filled in from
        around it: sky, ground, the links' black) rather than a flat grey
        (:func:`background_of`). The green and blue sit between two links, where
        JPEG's ringing and chroma bleed from the links' black and the horizon move
        their outlines: centre error against the true circle (same views, median / p90
        at severities 2 and 3), green 0.36 / 1.10 and 0.42 / 1.17 px as corrected on a
        flat grey before, 0.28 / 0.62 and 0.33 / 0.87 on their own background (with
        ``horizon_colours``), blue 0.18 / 0.33 and 0.20 / 0.36 -> 0.12 / 0.22 and 0.12 /
        0.25. The red, at the chain's end with only link 4 beside it, gains nothing from
        it (0.12 / 0.39 and 0.14 / 0.43 px on a flat grey, 0.14 / 0.33 and 0.13 / 0.49
        on its own), and the EE is worse (JPEG severities 1-3 over seeds 0-2, 60 poses:
        EE p95 17.2 / 27.8 / 32.6 mm without, 17.6 / 37.9 / 39.5 with it): it keeps the
        grey.
    hole_px : float
        How far beyond the outline the own background is filled in rather than read,
        px: the sphere's edge ramp (``edge_sigma`` 0.6-1.1 px under JPEG, twice that
        either side) whose pixels are the sphere's as much as the scene's (the green's
        and blue's centre medians 0.31 / 0.13 px at 5 px, 0.29 / 0.12 at 2, severity 2,
        without ``horizon_colours``).
    qualities : tuple of int
        The JPEG qualities tried (1-100).
    block_px : int
        The JPEG grid's macro block (4:2:0 chroma subsampling: 16 px), px; patches start
        on it.
    margin_px : int
        The patch reaches this far beyond the sphere's outline, px (then out to whole
        blocks).
    max_change : float
        A region is JPEG only when re-encoding it at some quality changes it by at most
        this mean absolute grey level per pixel and channel...
    max_dip : float
        ...and by at most this share of the least change of the next ``dip_window``
        qualities (a crisp, blurred or pixelated image changes less the higher the
        quality, with no dip)...
    dip_window : int
    near_least : float
        ...and by at most this many times the least change of any quality: the lowest
        such quality is the frame's. Measured on the red sphere's region (20 poses x 2
        views x seeds 0, 1): ImageNet-C's five JPEG qualities found in 390 of 400
        views, none in the other 10 and none wrong; no quality in any of 480 crisp,
        blurred or pixelated views, nor in any frame of every other family at
        severities 1-5 as the estimator reads it (seed 0).
    inner_px : float
        The shading is fitted to the pixels this far and more inside the outline, px.
    dark_share : float
        A channel whose mean there is under this share of the brightest channel's is a
        sphere colour's dark channel (0-4, SPEC section 4): 0 in the model.
    shading_iterations : int
        How often the model's shading is moved by what the round trip takes from it.
    jitter_px : float
        The bias is the mean over the model at its centre and moved this far along
        each axis (five models), px: a single model's bias jumps with the few pixels
        its outline gains or loses (red sphere, JPEG severities 2 and 3, seeds 0 and
        1: centre error median / p90 0.19 / 0.40 px as read, 0.14 / 0.37 px corrected
        by one model, 0.12 / 0.35 by five; a 3 x 3 grid 0.12 / 0.35).
    max_bias_px : float
        A larger predicted shift is not trusted (the model does not fit the sphere):
        the outline is left as it is, px.
    horizon_colours : tuple of Colour
        The spheres whose silhouette points reading the horizon are dropped (with at
        least 8 left; before the synthesis correction, which then reads the points
        kept): a labelled point at most ``horizon_below_px`` above the horizon
        (:func:`horizon_row`) or below it, whose profile (out to the soft edges' reach)
        comes within ``horizon_band_px`` of it or crosses it. There the profile's
        outside runs from the ground into the sky, its outside level is the sky's and
        its half level falls on the horizon: the green's crossings 0-2 px from the
        horizon read 0.9-1.6 px outside its true circle (median; elsewhere -0.1 to
        +0.2; 20 poses x 2 views, JPEG severities 2 and 3, seeds 0 and 1), its centre
        p90 over the views 1.12 / 1.29 px as read, 0.89 / 0.99 without them (median
        0.39 / 0.41 either way). The blue sphere's points never came within 9 px of the
        horizon there, the red's read it within 0.2 px. The synthesis does not model it
        (where the sphere's top meets the horizon the half level falls between the
        ground and the sky, and the outline read there is what places the model):
        corrected on its own background without this, the green's centre p90 is 1.14 /
        1.30 px at severities 2 / 3, with it 0.62 / 0.87. Alone (the green otherwise
        read as it was) it made the EE worse where the green's other biases had
        cancelled this one (seed 0, severity 2: 9.8 -> 10.7 mm median); with them
        modelled it does not.
    horizon_band_px : float
    horizon_below_px : float
    horizon_reach : float
        The horizon is looked for within this many sphere radii of its centre (rows
        and columns either side).
    horizon_min_step : float
        ...as a fall of at least this many grey levels (the rows' medians) from the
        rows above to the rows below (the sky's 178 against the ground's 55-155).
    """

    colours: tuple[Colour, ...] = (Colour.RED, Colour.GREEN, Colour.BLUE)
    qualities: tuple[int, ...] = tuple(range(5, 96))
    block_px: int = 16
    margin_px: int = 10
    max_change: float = 1.5
    max_dip: float = 0.75
    dip_window: int = 5
    near_least: float = 1.5
    inner_px: float = 1.5
    dark_share: float = 0.33
    shading_iterations: int = 3
    jitter_px: float = 0.15
    max_bias_px: float = 1.0
    horizon_colours: tuple[Colour, ...] = (Colour.GREEN,)
    horizon_band_px: float = 1.0
    horizon_below_px: float = 0.5
    horizon_reach: float = 4.0
    horizon_min_step: float = 30.0
    background_colours: tuple[Colour, ...] = (Colour.GREEN, Colour.BLUE)
    hole_px: float = 2.0


JPEG_SYNTHESIS = JpegSynthesisSettings()


def _jpeg(image: Array, quality: int) -> Array:
    """``image`` through a JPEG round trip at ``quality`` (OpenCV's, 4:2:0)."""
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("OpenCV could not encode a JPEG")
    decoded = cv2.imdecode(data, cv2.IMREAD_COLOR)
    if decoded is None:
        raise RuntimeError("OpenCV could not decode a JPEG")
    return np.asarray(decoded)


def block_region(
    shape: tuple[int, ...], centre: Array, reach: float, block: int
) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)``: the whole blocks within ``reach`` px of ``centre``, clipped."""
    h, w = shape[:2]
    x0 = max(int(np.floor((centre[0] - reach) / block)) * block, 0)
    y0 = max(int(np.floor((centre[1] - reach) / block)) * block, 0)
    x1 = min(int(np.ceil((centre[0] + reach) / block)) * block, w)
    y1 = min(int(np.ceil((centre[1] + reach) / block)) * block, h)
    return x0, y0, x1, y1


def _shading(x: Array, y: Array, values: Array, iterations: int = 15) -> Array:
    """``(a, lx, ly, lz)`` of ``clip(a + max(0, l . n), 0, 255)`` fitted to ``values``.

    ``n = (x, y, sqrt(1 - x^2 - y^2))`` is a unit sphere's normal at image offsets
    ``(x, y)`` in radii; Gauss-Newton from the least squares plane in ``n``.
    """
    z = np.sqrt(np.clip(1.0 - x * x - y * y, 0.0, 1.0))
    n = np.column_stack([x, y, z])
    design = np.column_stack([np.ones(len(x)), n])
    p = np.linalg.lstsq(design, values, rcond=None)[0]
    for _ in range(iterations):
        lit = n @ p[1:]
        model = p[0] + np.maximum(lit, 0.0)
        live = (model > 0.0) & (model < 255.0)
        jac = np.column_stack([np.ones(len(x)), n * (lit > 0)[:, None]]) * live[:, None]
        r = np.clip(model, 0.0, 255.0) - values
        step = np.linalg.lstsq(jac, -r, rcond=None)[0]
        p = p + step
        if np.abs(step).max() < 1e-2:
            break
    return p


def _geometry(region: tuple[int, int, int, int], centre: Array) -> tuple[Array, Array]:
    """Each pixel's offset from ``centre`` in ``region``: ``du, dv`` (h, w), px."""
    x0, y0, x1, y1 = region
    vv, uu = np.mgrid[y0:y1, x0:x1]
    return uu - centre[0], vv - centre[1]


def shading_of(
    patch: Array,
    centre_local: tuple[Array, Array],
    radius: float,
    settings: JpegSynthesisSettings,
    stretch: Array | None = None,
) -> Array | None:
    """Per channel ``(a, lx, ly, lz)`` (3, 4) of the sphere's pixels in ``patch``, or None.

    The pixels ``inner_px`` and more inside the outline; a channel whose mean there is
    under ``dark_share`` of the brightest's is a sphere colour's dark channel: all zero.
    """
    x, y = _unit(centre_local, radius, stretch)
    fit = np.hypot(x, y) < 1.0 - settings.inner_px / radius
    if np.count_nonzero(fit) < 6:
        return None
    values = patch[fit].astype(np.float64)
    mean = values.mean(axis=0)
    out = np.zeros((3, 4))
    for k in range(3):
        if mean[k] >= settings.dark_share * mean.max():
            out[k] = _shading(x[fit], y[fit], values[:, k])
    return out


def _unit(
    centre_local: tuple[Array, Array], radius: float, stretch: Array | None
) -> tuple[Array, Array]:
    """Pixel offsets ``(du, dv)`` px as coordinates in a sphere image's unit disc.

    The disc's radius is ``radius`` px, stretched by ``stretch`` as :func:`draw_sphere`'s.
    """
    du, dv = centre_local
    x, y = du / radius, dv / radius
    if stretch is None:
        return x, y
    k = float(np.hypot(*stretch))
    e = np.asarray(stretch, float) / max(k, 1e-12)
    along = (x * e[0] + y * e[1]) / np.sqrt(k)
    across = (-x * e[1] + y * e[0]) * np.sqrt(k)
    return along * e[0] - across * e[1], along * e[1] + across * e[0]


def draw_sphere(
    centre_local: tuple[Array, Array],
    radius: float,
    shading: Array,
    background: Array,
    stretch: Array | None = None,
) -> Array:
    """A sphere's image, (h, w, 3) uint8: a disc shaded by ``shading`` on ``background``.

    The disc has ``radius`` px (a pixel is the sphere's when its centre is inside); with
    ``stretch`` (2,) it is an ellipse of that equal-area radius stretched by
    ``|stretch|`` along ``stretch`` (a sphere off the optical axis, :func:`stretch_of`).
    Each channel ``k`` inside is ``clip(a + max(0, l . n), 0, 255)`` for the unit
    sphere's normal ``n`` there, ``shading[k] = (a, lx, ly, lz)`` (3, 4); ``background``
    (3,) the grey outside.
    """
    x, y = _unit(centre_local, radius, stretch)
    out = np.empty((*x.shape, 3))
    out[...] = background
    inside = x * x + y * y < 1.0
    x, y = x[inside], y[inside]
    n = np.column_stack([x, y, np.sqrt(np.clip(1.0 - x * x - y * y, 0.0, 1.0))])
    for c in range(3):
        out[inside, c] = np.clip(shading[c, 0] + np.maximum(n @ shading[c, 1:], 0.0), 0.0, 255.0)
    return np.rint(out).astype(np.uint8)


def stretch_of(centre: Array, principal: Array, f: float) -> Array:
    """How a sphere's image at ``centre`` (px) is stretched: ``k e``, (2,).

    Along the line ``e`` from the principal point by ``k = sqrt(1 + tan^2 theta)``
    (``1 / cos theta``, the centre's angle ``theta`` off the optical axis; the image
    of a small sphere); ``e`` is arbitrary on the axis.
    """
    d = np.asarray(centre, float) - principal
    dist = float(np.hypot(*d))
    e = d / dist if dist > 1e-9 else np.array([1.0, 0.0])
    return np.sqrt(1.0 + (dist / f) ** 2) * e


def background_of(
    patch: Array, centre_local: tuple[Array, Array], radius: float, settings: JpegSynthesisSettings
) -> Array:
    """The grey around a sphere, (3,): its background in the model.

    The median of the unsaturated, lit pixels of the ring ``margin_px / 2`` to
    ``margin_px`` outside its outline (178, the sky's, if none).
    """
    r = np.hypot(*centre_local)
    p = patch.astype(np.int16)
    ring = (r > radius + settings.margin_px / 2) & (r < radius + settings.margin_px)
    back = ring & (p.max(axis=2) - p.min(axis=2) < 20) & (p.min(axis=2) >= 30)
    return np.median(p[back], axis=0) if back.any() else np.full(3, 178.0)


def _hole(
    centre_local: tuple[Array, Array],
    radius: float,
    settings: JpegSynthesisSettings,
    stretch: Array | None = None,
) -> Array:
    """(h, w) uint8: 1 on the sphere's disc and ``hole_px`` beyond its outline."""
    x, y = _unit(centre_local, radius, stretch)
    return (np.hypot(x, y) < 1.0 + settings.hole_px / radius).astype(np.uint8)


def background_image(patch: Array, hole: Array) -> Array:
    """The scene behind a sphere, (h, w, 3) float: ``patch`` with ``hole`` filled in.

    ``patch`` (h, w, 3) uint8, the decoded frame around the sphere; ``hole`` (h, w)
    uint8, 1 on the sphere's disc and its edge ramp (:func:`_hole`). The hole is filled
    smoothly from its rim (OpenCV's Navier-Stokes inpainting): the sky above it, the
    ground below, a link's black beside it reach in, though an edge across it (the
    horizon) is not kept sharp far from the rim. The sphere is drawn over the disc;
    on its edge ramp, next to the rim, the model's outside is the scene around the
    sphere rather than the sphere's decoded blur.
    """
    filled = cv2.inpaint(np.ascontiguousarray(patch), hole, 3.0, cv2.INPAINT_NS)
    return np.asarray(filled).astype(np.float64)


def sphere_patch(
    image: Array,
    region: tuple[int, int, int, int],
    centre: Array,
    radius: float,
    quality: int,
    settings: JpegSynthesisSettings = JPEG_SYNTHESIS,
    stretch: Array | None = None,
    own_background: bool = False,
) -> Array | None:
    """A model of a sphere's image in ``region`` of ``image`` after JPEG, (h, w, 3) uint8.

    A disc at ``centre`` (full-image px), :func:`draw_sphere`, on the grey around it
    (:func:`background_of`), or with ``own_background`` on the frame's own scene
    around it (:func:`background_image`), its shading chosen so that after JPEG at ``quality`` it
    shades as the decoded pixels do: the shading fitted to the decoded pixels, then
    moved by what the round trip takes from it (``shading_iterations`` times). None when too
    little of the sphere is seen.
    """
    x0, y0, x1, y1 = region
    patch = image[y0:y1, x0:x1]
    local = _geometry(region, centre)
    seen = shading_of(patch, local, radius, settings, stretch)
    if seen is None:
        return None
    if own_background:
        background = background_image(patch, _hole(local, radius, settings, stretch))
    else:
        background = background_of(patch, local, radius, settings)
    shading = seen.copy()
    for _ in range(settings.shading_iterations):
        synth = _jpeg(draw_sphere(local, radius, shading, background, stretch), quality)
        after = shading_of(synth, local, radius, settings, stretch)
        if after is None:
            break
        shading = shading + (seen - after)
    model = draw_sphere(local, radius, shading, background, stretch)
    return _jpeg(model, quality)


def darkest(patch: Array, sigma: float) -> Array:
    """A patch's darkest channel after Gaussian smoothing by ``sigma`` px, float32."""
    smooth = cv2.GaussianBlur(patch, (0, 0), sigma) if sigma > 0 else patch
    return cv2.min(cv2.min(smooth[..., 0], smooth[..., 1]), smooth[..., 2]).astype(np.float32)


def free_circle(points: Array) -> tuple[Array, float]:
    """The centre (2,) and radius of the circle through ``points`` (Kasa's fit), px."""
    centre, radius = fit_circle(points)
    return np.asarray(centre, float), float(radius)


def frame_quality(
    image: Array,
    regions: list[tuple[int, int, int, int]],
    settings: JpegSynthesisSettings = JPEG_SYNTHESIS,
) -> int | None:
    """The JPEG quality ``image`` was saved at, read off ``regions``, or None: not JPEG.

    JPEG is nearly idempotent: a decoded image re-encoded at its own quality changes
    least. Each quality of ``settings.qualities`` re-encodes each region ``(x0, y0, x1,
    y1)`` (block-aligned, at least two blocks a side); its change is the mean absolute
    difference over the regions less their outer half blocks. The quality is the lowest
    whose change dips below the higher qualities' (``max_dip``) and is near the least
    (``near_least``, ``max_change``).
    """
    b = settings.block_px // 2
    total = np.zeros(len(settings.qualities))
    pixels = 0
    for x0, y0, x1, y1 in regions:
        patch = np.ascontiguousarray(image[y0:y1, x0:x1])
        if patch.shape[0] < 4 * b or patch.shape[1] < 4 * b:
            continue
        inner = patch[b:-b, b:-b].astype(np.int16)
        for i, q in enumerate(settings.qualities):
            total[i] += float(np.abs(_jpeg(patch, q)[b:-b, b:-b] - inner).sum())
        pixels += inner.size
    if pixels == 0:
        return None
    change = total / pixels
    # Each quality's dip: its change over the least change of the next ``dip_window``
    # qualities (a blurred or crisp image changes less the higher the quality: no dip).
    n, k = len(change), settings.dip_window
    if n <= k:
        return None
    after = np.array([change[i + 1 : i + 1 + k].min() for i in range(n - k)])
    with np.errstate(divide="ignore", invalid="ignore"):
        dip = np.where(after > 0, change[: n - k] / after, np.inf)
    least = float(change[: n - k].min())
    found = np.flatnonzero(
        (dip <= settings.max_dip)
        & (change[: n - k] <= settings.near_least * least)
        & (change[: n - k] <= settings.max_change)
    )
    if not len(found):
        return None
    # A frame saved at q is nearly as unchanged at the qualities whose quantisers divide
    # its own (twice its scale, q 25 and 50): the lowest is the quality.
    return settings.qualities[int(found[0])]


def horizon_row(
    image: Array, centre: Array, radius: float, settings: JpegSynthesisSettings = JPEG_SYNTHESIS
) -> float | None:
    """The image row where the sky above meets the ground below near a sphere, px, or None.

    ``image`` (h, w, 3) uint8, ``centre`` (2,) px and ``radius`` px the sphere's circle.
    Over the rows and columns within ``horizon_reach`` radii of the centre, each row's
    median grey (the sphere and the links are the columns' minority); the horizon is
    where those medians fall most over three rows, if by ``horizon_min_step`` or more,
    placed half way between the levels above and below.
    """
    h, w = image.shape[:2]
    reach = settings.horizon_reach * max(radius, 1.0)
    v0, v1 = max(int(centre[1] - reach), 0), min(int(centre[1] + reach) + 1, h)
    u0, u1 = max(int(centre[0] - reach), 0), min(int(centre[0] + reach) + 1, w)
    if v1 - v0 < 8 or u1 - u0 < 8:
        return None
    grey = image[v0:v1, u0:u1].astype(np.float32).mean(axis=2)
    rows = np.median(grey, axis=1)
    fall = rows[:-3] - rows[3:]
    i = int(np.argmax(fall))
    if fall[i] < settings.horizon_min_step:
        return None
    above, below = rows[i], rows[i + 3]
    level = 0.5 * (above + below)
    seg = rows[i : i + 4]
    j = int(np.argmax(seg < level))  # the first row of the four below the level
    a, b = seg[j - 1], seg[j]
    frac = float(np.clip((a - level) / max(float(a - b), 1e-6), 0.0, 1.0))
    return float(v0 + i + j - 1 + frac)


def centre_bias(
    image: Array,
    read: Callable[[Array, Array], tuple[Array, Array]],
    crossings: Array,
    quality: int,
    curvature: float,
    settings: JpegSynthesisSettings = JPEG_SYNTHESIS,
    camera: tuple[Array, float] | None = None,
    own_background: bool = False,
) -> Array | None:
    """How far JPEG moved a sphere's half-level crossings' centre, (2,) px, or None.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8
        The decoded frame.
    read : callable
        ``read(patch, origin)``: a synthetic ``patch`` (h, w, 3) whose top-left pixel is
        at full-image ``origin`` (2,), read as the frame was (the same labelled points
        and normals, the same profiles): its crossings (N, 2) px and which were placed
        (N,) bool.
    crossings : ndarray, shape (N, 2), px
        The frame's crossings of the sphere's outline.
    quality : int
        The frame's JPEG quality (:func:`frame_quality`).
    curvature : float
        px^2; the half-level crossings of a disc lie ``curvature / radius`` inside it.
    settings : JpegSynthesisSettings
    camera : tuple or None
        ``(principal, f)``: the principal point (2,) and focal length, px, which shape
        the sphere's image off the axis (:func:`stretch_of`); None: a circle.
    own_background : bool
        The model on the frame's own scene around the sphere rather than a flat grey
        (:func:`sphere_patch`).

    Returns
    -------
    ndarray, shape (2,), px, or None
        The mean over the models (``jitter_px``) of the shift of a model's crossings'
        centre from its own; the model (:func:`sphere_patch`) sits at the crossings'
        free circle, its radius that circle's plus ``curvature / radius``. None when no
        model can be drawn or read, or the shift exceeds ``max_bias_px``.
    """
    centre, radius = free_circle(crossings)
    radius_model = radius + curvature / max(radius, 1.0)
    region = block_region(image.shape, centre, radius + settings.margin_px, settings.block_px)
    origin = np.array(region[:2], float)
    stretch = None if camera is None else stretch_of(centre, *camera)
    j = settings.jitter_px
    found = []
    for d in ((0.0, 0.0), (j, 0.0), (-j, 0.0), (0.0, j), (0.0, -j)) if j > 0 else ((0.0, 0.0),):
        at = centre + np.array(d)
        synth = sphere_patch(
            image, region, at, radius_model, quality, settings, stretch, own_background
        )
        if synth is None:
            return None
        moved, ok = read(synth, origin)
        if np.count_nonzero(ok) < 8:
            return None
        found.append(fit_circle_shift(moved[ok], at, radius))
    bias = np.mean(found, axis=0)
    if np.hypot(*bias) > settings.max_bias_px:
        return None
    return bias
