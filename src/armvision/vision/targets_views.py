"""What one image says about the orange target sphere and box (steps 1-2 of the detector).

The target detector's per-view front end (:mod:`armvision.vision.targets` describes the
method): the orange class's silhouette points and boundary (from
:mod:`armvision.vision.segment`), the sphere candidates among them (circles through
triples of points along the contour, refined and kept when their disc is filled), and
the background probe every check of the detector uses.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import cv2
import numpy as np

from armvision.vision.fitting import fit_circle
from armvision.vision.segment import Colour, ColourFrame, Outline
from armvision.vision.soft_edges import SOFT_EDGES, refine_outline

if TYPE_CHECKING:
    from armvision.vision.targets_settings import TargetSettings

Array = np.ndarray

#: Unit directions of a ring of probes, (16, 2).
RING = np.column_stack([np.cos(np.arange(16) * np.pi / 8), np.sin(np.arange(16) * np.pi / 8)])


# -- plane geometry ---------------------------------------------------------------------------


def circles_through(a: Array, b: Array, c: Array) -> tuple[Array, Array]:
    """Circumcircles of the triangles ``a``, ``b``, ``c`` (each (N, 2)).

    Returns
    -------
    centre : ndarray, shape (N, 2)
    radius : ndarray, shape (N,)
        ``inf`` for collinear points.
    """
    bx, by = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    cx, cy = c[:, 0] - a[:, 0], c[:, 1] - a[:, 1]
    d = 2.0 * (bx * cy - by * cx)
    b2, c2 = bx * bx + by * by, cx * cx + cy * cy
    flat = np.abs(d) < 1e-9
    d = np.where(flat, 1.0, d)
    ux = (cy * b2 - by * c2) / d
    uy = (bx * c2 - cx * b2) / d
    radius = np.where(flat, np.inf, np.sqrt(ux * ux + uy * uy))
    return np.column_stack([ux + a[:, 0], uy + a[:, 1]]), radius


def arc_coverage(offsets: Array, bins: int = 36) -> float:
    """Fraction of the directions round a circle's centre that ``offsets`` (N, 2) cover."""
    angle = np.arctan2(offsets[:, 1], offsets[:, 0])
    index = ((angle + np.pi) * (bins / (2 * np.pi))).astype(np.intp) % bins
    return np.count_nonzero(np.bincount(index, minlength=bins)) / bins


def background(frame: ColourFrame, uv: Array, *, grey: bool = False) -> Array:
    """Which pixels ``uv`` (N, 2) are background, anywhere in the image.

    :meth:`~armvision.vision.segment.ColourFrame.is_background` inside the frame's
    region of interest; outside it nothing is saturated, so a pixel there is background
    when it is bright. Pixels off the image are not (an object may be there, unseen).
    With ``grey``, in a denoised image a faint orange pixel is not background
    (:func:`_grey`): what says an object is not there needs that, what says nothing can
    hide it does not.
    """
    uv = np.rint(uv).astype(np.intp)
    local = uv - frame.origin
    in_roi = np.all((local >= 0) & (local < frame.labels.shape[::-1]), axis=1)
    if in_roi.all():
        out = frame.is_background(uv)
        return _grey(frame, uv, out) if grey and frame.conditioning.passes else out
    out = np.zeros(len(uv), bool)
    if in_roi.any():
        out[in_roi] = frame.is_background(uv[in_roi])
    h, w = frame.shape
    rest = ~in_roi & np.all((uv >= 0) & (uv < (w, h)), axis=1)
    if rest.any():
        pixels = frame.image[uv[rest, 1], uv[rest, 0]]
        out[rest] = pixels.max(axis=1) >= frame.thresholds.background_min_value
    return _grey(frame, uv, out) if grey and frame.conditioning.passes else out


def _grey(frame: ColourFrame, uv: Array, out: Array) -> Array:
    """``out`` less the pixels ``uv`` that are of the targets' warm hue but faint.

    In a denoised image a target's shaded side loses the saturation of a colour but
    keeps most of its hue and its chroma (60-100 levels bright): such a pixel (red over
    green over blue, hue 0-60 deg, chroma at least ``noisy_min_chroma``) is not the sky.
    A view of pure noise has few of them (a sixth): it still says where no object is.
    """
    h, w = frame.shape
    on = out & np.all((uv >= 0) & (uv < (w, h)), axis=1)
    if on.any():
        b, g, r = frame.image[uv[on, 1], uv[on, 0]].astype(np.int16).T
        warm = (r >= g) & (g >= b)  # hue 0-60 deg, the orange's side of red and yellow
        out = out.copy()
        out[on] = ~(warm & (r - b >= frame.thresholds.noisy_min_chroma))
    return out


def filled(background: Array, settings: TargetSettings) -> bool:
    """True when at most ``max_background_probes`` of the probes are ``background``."""
    return int(np.count_nonzero(background)) <= settings.max_background_probes


# -- what the detector works with ---------------------------------------------------------


@dataclass(frozen=True)
class Circle:
    """A sphere candidate in one view.

    Attributes
    ----------
    centre : ndarray, shape (2,), px
    radius : float, px
    cover : float
        Fraction of its circumference that silhouette points cover.
    """

    centre: Array
    radius: float
    cover: float


@dataclass
class View:
    """What one image says about the orange objects.

    Attributes
    ----------
    points : ndarray, shape (N, 2)
        Silhouette points of the orange class (next to background), px.
    boundary : ndarray, shape (M, 2)
        Every orange boundary point kept, px.
    find_circles : callable
        Finds the sphere candidates (on first use of :attr:`circles`: a tracked fit
        that explains the images never needs them).
    """

    points: Array
    boundary: Array
    find_circles: Callable[[Array], list[Circle]] = field(repr=False)
    _circles: list[Circle] | None = field(default=None, repr=False)

    @property
    def circles(self) -> list[Circle]:
        """Sphere candidates, best covered first."""
        if self._circles is None:
            self._circles = self.find_circles(self.points) if len(self.points) else []
        return self._circles

    def box_points(self, circle: Circle | None, margin_px: float = 1.5) -> Array:
        """The boundary outside ``circle``'s disc (the box's, if it is the sphere)."""
        if circle is None:
            return self.boundary
        d = self.boundary - circle.centre
        outside = np.einsum("ij,ij->i", d, d) > (circle.radius + margin_px) ** 2
        return self.boundary[outside]


# -- one view ---------------------------------------------------------------------------


def view_of(frame: ColourFrame, settings: TargetSettings) -> View:
    """The orange class's silhouette points and boundary in ``frame``, as a :class:`View`."""
    outline = frame.outline(
        Colour.ORANGE,
        max_points=settings.outline_points,
        min_area=settings.min_area_px,
    )
    if outline is None:
        empty = np.zeros((0, 2))
        return View(empty, empty, lambda points: [])
    if half_levels(frame, settings):
        points = soft_silhouette(frame, outline, settings)
    else:
        chosen = outline.silhouette
        if block_half_levels(frame, settings):
            points, chosen = _half_level_silhouette(frame, outline, settings)
        else:
            points = outline.points[chosen]
        points = unwarped(frame, points, outline, chosen, settings)
    return View(points, outline.points, lambda points: find_circles(points, frame, settings))


def block_half_levels(frame: ColourFrame, settings: TargetSettings) -> bool:
    """Whether a pixelated ``frame``'s silhouette is read at its ramps' half levels.

    A frame whose block grid is read (:meth:`~armvision.vision.segment.ColourFrame.block_grid`:
    pixelated, never JPEG or a blur) and that the soft edges refine, with
    ``block_half_levels``: a block that mixes the object with the sky is a step of its
    own between them, and where the ramp crosses half way places the edge within the
    cell (the labelled boundary only to the block), which the grid then maps to the
    scene (:func:`unwarped`).
    """
    return (
        settings.block_half_levels
        and settings.soft_refine
        and frame.soft
        and SOFT_EDGES.refines(frame)
        and frame.block_grid() is not None
    )


def unwarped(
    frame: ColourFrame, points: Array, outline: Outline, chosen: Array, settings: TargetSettings
) -> Array:
    """``points`` (``outline``'s ``chosen`` ones) where the scene's would be, if pixelated.

    A pixelated view's blocks show their cells up to a pixel off (ImageNet-C's factor
    0.4: a cell of 3 px on a block of 2), each edge by its own amount: the points move
    block by block (:meth:`~armvision.vision.block_grid.BlockGrid.unwarp`), less the
    whole-image shift the detector fits with (``block_shift``). Other views' are
    returned as they are.
    """
    if not (settings.block_unwarp and settings.block_shift and frame.soft):
        return points
    grid = frame.block_grid()
    if grid is None or outline.normals is None:
        return points
    return grid.unwarp(points, outline.normals[chosen], keep_shift=True)


def half_levels(frame: ColourFrame, settings: TargetSettings) -> bool:
    """Whether ``frame``'s orange silhouette is read at its ramps' half levels.

    A blurred frame (``soft_refine``; edges at least ``soft_refine_sigma_px`` wide and
    refined by :data:`~armvision.vision.soft_edges.SOFT_EDGES`); never a crisp one.
    """
    return (
        settings.soft_refine
        and SOFT_EDGES.refines(frame)
        and frame.edge_sigma >= settings.soft_refine_sigma_px
    )


def soft_silhouette(frame: ColourFrame, outline: Outline, settings: TargetSettings) -> Array:
    """A soft frame's silhouette points where a sharp render's boundary pixels would lie.

    The labelled boundary of a blurred object lies where each pixel crosses a threshold
    set by the brightest background nearby, not at the edge: a blurred sphere's shrinks
    by 1.3-1.9 px (defocus at severity 3), unevenly (by up to 1.3 px more on the side
    beside the white base or a lit patch of ground), and moves its centre with it. Each
    silhouette point is moved to its ramp's half-level crossing
    (:func:`~armvision.vision.soft_edges.refine_outline`: within 0.1-0.2 px of the true
    centre) and then ``boundary_inset_px`` inwards along its normal, where the model
    expects a boundary pixel centre. Points the ramp cannot place are left out.
    """
    return _half_level_silhouette(frame, outline, settings)[0]


def _half_level_silhouette(
    frame: ColourFrame, outline: Outline, settings: TargetSettings
) -> tuple[Array, Array]:
    """:func:`soft_silhouette`'s points, and which of ``outline``'s points they are (N,) bool."""
    assert outline.normals is not None  # frame.outline always gives the normals
    refined = refine_outline(frame, outline)
    on = refined.silhouette
    return refined.points[on] - settings.boundary_inset_px * outline.normals[on], on


def find_circles(points: Array, frame: ColourFrame, settings: TargetSettings) -> list[Circle]:
    """Sphere candidates among one view's silhouette points, best covered first.

    Every triple of points (``triple_spacings`` apart along the contour) votes for
    its circle; the circles with most votes (binned by 2 px in centre and radius) are
    refined on the points that agree with them and kept when their disc is filled.
    """
    s = settings
    n = len(points)
    spacings = [k for k in s.triple_spacings if 2 * k < n]
    if n < s.min_circle_points or not spacings:
        return []
    first = np.tile(np.arange(0, n, 2), len(spacings))
    step = np.repeat(spacings, len(first) // len(spacings))
    centres, radii = circles_through(
        points[first], points[(first + step) % n], points[(first + 2 * step) % n]
    )
    low, high = s.radius_px
    ok = (radii >= low) & (radii <= high)
    if not ok.any():
        return []
    centres, radii = centres[ok], radii[ok]
    # One integer per 2 px bin of (u, v, radius): u, v < 4096 px, radius < 1024 px.
    bins = np.rint(np.column_stack([centres + 2048.0, radii]) / 2.0).astype(np.int64)
    key = (bins[:, 0] * 2048 + bins[:, 1]) * 512 + bins[:, 2]
    _, inverse, votes = np.unique(key, return_inverse=True, return_counts=True)
    found: list[Circle] = []
    for b in np.argsort(-votes)[: 2 * s.circle_candidates]:
        if len(found) == s.circle_candidates:
            break
        members = inverse == b
        centre = centres[members].mean(axis=0)
        if any(np.sum((c.centre - centre) ** 2) < (0.5 * c.radius) ** 2 for c in found):
            continue  # the same circle as one found already
        refined = _refine_circle(points, centre, float(radii[members].mean()), settings)
        if refined is None:
            continue
        centre, radius, inliers = refined
        if low <= radius <= high and _disc_is_filled(frame, centre, radius, settings):
            found.append(Circle(centre, radius, arc_coverage(inliers - centre)))
    return sorted(found, key=lambda c: -c.cover)


def _refine_circle(
    points: Array, centre: Array, radius: float, settings: TargetSettings
) -> tuple[Array, float, Array] | None:
    """The least-squares circle through the points that agree with a rough one.

    Twice: select the points within ``circle_tolerance_px``, fit. Returns the circle
    and its points, or None with fewer than ``min_circle_points``.
    """
    tol = settings.circle_tolerance_px
    inliers = points
    for _ in range(2):
        d = points - centre
        inliers = points[np.abs(np.sqrt(np.einsum("ij,ij->i", d, d)) - radius) <= tol]
        if len(inliers) < settings.min_circle_points:
            return None
        centre, radius = fit_circle(inliers)
    return centre, radius, inliers


def _disc_is_filled(
    frame: ColourFrame, centre: Array, radius: float, settings: TargetSettings
) -> bool:
    """True when the disc is not background inside (a sphere, or what hides one)."""
    probes = np.vstack([centre, centre + settings.probe_fraction * radius * RING])
    return filled(background(frame, probes), settings)


# -- blobs one by one (a view with orange that is neither target) -------------------------


@dataclass(frozen=True)
class Blob:
    """One connected orange blob of a view.

    Attributes
    ----------
    points : ndarray, shape (N, 2)
        Its silhouette points (next to background), px.
    boundary : ndarray, shape (M, 2)
        All its boundary points, px.
    area : int
        Its pixels, px^2.
    circles : list of Circle
        Sphere candidates among its silhouette points, best covered first.
    """

    points: Array
    boundary: Array
    area: int
    circles: list[Circle]


def blobs_of(frame: ColourFrame, settings: TargetSettings) -> list[Blob]:
    """The orange class's blobs in ``frame``, one by one, each with its sphere candidates.

    Unlike :func:`view_of`, which spreads ``outline_points`` over every orange boundary,
    each blob keeps up to ``blob_points`` of its own silhouette points, and its circles
    are searched among radii ``blob_radius_px``: a sphere beside or merged with large
    orange shapes that are neither target keeps enough points to be found. Only the
    ``blob_count`` largest blobs of at least ``blob_min_area_px`` count (noise leaves
    specks of every colour).
    """
    outline = frame.outline(
        Colour.ORANGE, max_points=None, min_area=settings.min_area_px, keep_small=True
    )
    if outline is None:
        return []
    count, labels, stats, _ = cv2.connectedComponentsWithStats(
        frame.mask(Colour.ORANGE), connectivity=8
    )
    local = np.rint(outline.points - frame.origin).astype(np.intp)
    h, w = labels.shape
    local[:, 0] = np.clip(local[:, 0], 0, w - 1)
    local[:, 1] = np.clip(local[:, 1], 0, h - 1)
    owner = labels[local[:, 1], local[:, 0]]
    # A sphere merged with a larger shape keeps a small arc: every point, more candidates,
    # radii a target sphere can have.
    search = replace(
        settings,
        radius_px=settings.blob_radius_px,
        circle_candidates=2 * settings.circle_candidates,
    )
    out = []
    areas = stats[1:, cv2.CC_STAT_AREA]
    largest = 1 + np.argsort(-areas, kind="stable")[: settings.blob_count]
    for k in sorted(largest.tolist()):
        mine = owner == k
        area = int(stats[k, cv2.CC_STAT_AREA])
        if area < settings.blob_min_area_px or not mine.any():
            continue
        chosen = np.flatnonzero(mine & outline.silhouette)
        limit = settings.blob_points
        if len(chosen) > limit:
            chosen = chosen[np.arange(limit) * len(chosen) // limit]
        points = unwarped(frame, outline.points[chosen], outline, chosen, settings)
        circles = find_circles(points, frame, search) if len(points) else []
        out.append(Blob(points, outline.points[mine], area, circles))
    return out
