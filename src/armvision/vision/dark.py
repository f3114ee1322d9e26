"""The dark front end: one camera image to the black arm's silhouette (task 4.3).

In the black variant every sphere and link is black, so no colour tells the parts apart:
the whole arm is one dark shape. What the image does say, pixel by pixel, is one of
three things:

- **dark**: every channel at most ``max_value`` and the channels equal (grey) - the arm;
- **background**: grey and brighter - the sky (178), the ground (55-155 with the light
  sweep) and the white base;
- **unknown**: anything else - the orange targets, which may hide part of the arm (their
  unlit side is dim, but it is a colour, not grey), and whatever the caller marks as
  unknown (the base's shaded side, as dark as the arm at the lowest light).

:meth:`DarkFrame.silhouette` gives the dark region's boundary pixels with their outward
normals, and says which of them border the background: only those are the arm's true
outline. Boundary pixels beside a target or the image edge may be where something hides
the arm, so the fit downstream leaves them out.

A pixelated image (its block grid read, :mod:`~armvision.vision.block_grid`; a crisp
render never fits one) is classified at the half level, as a blurred one is, and
:meth:`DarkFrame.pixelated_points` places its outline within the cells.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from armvision.io import InputError, check_image
from armvision.vision.block_grid import BLOCK_GRID, BlockGrid, block_grid
from armvision.vision.condition import condition
from armvision.vision.soft_edges import image_half_level_points

Array = np.ndarray

BACKGROUND, DARK, UNKNOWN = 0, 1, 2
#: Class of each code ``grey + 2 dim + 4 marked`` (only grey and dim and unmarked is
#: dark; grey and bright is background, marked or not; the rest is unknown).
_CLASS_OF_CODE = np.full(256, UNKNOWN, np.uint8)
_CLASS_OF_CODE[[1, 5]] = BACKGROUND
_CLASS_OF_CODE[3] = DARK


@dataclass(frozen=True)
class DarkThresholds:
    """What counts as a dark (arm) pixel.

    Attributes
    ----------
    max_value : int
        0-255; every channel at most this. The arm renders at 2-20 grey levels, the
        ground at 55 or more.
    max_spread : int
        0-255; the largest difference between channels of a grey pixel. The arm, sky,
        ground and base are exactly grey; a dim orange is not.
    max_dark_fraction : float
        An image darker than this over its whole area is not a coursework camera image
        (the arm covers a few per cent of it).
    soft_edge_px : float
        px; the dark region's outline rising to the background over more than this (the
        median :meth:`DarkFrame.edge_width`) is blurred (defocus, motion, a denoising
        filter): a blurred edge crosses ``max_value`` well inside the arm, and a thin
        link never reaches it. Such a frame is classified again with a threshold half
        way between black and each pixel's local background (where a blurred straight
        edge is), the region of interest grown by the edge width.
    background_px : int
        Odd, px; the local background is the image's greyscale closing by this square
        (wider than the links, so they are filled in from around them; the step between
        sky and ground is kept).
    noisy_max_spread : int
        ``max_spread`` in an image that had to be denoised
        (:mod:`armvision.vision.condition`): what the filter leaves of colour noise on
        the links is grey to a few tens of levels, a dim orange still far from grey.
    noisy_min_area_px : float
        px^2; in an image that had to be denoised, a dark region's boundary (or a hole's)
        enclosing less than this is what the filter left of the noise, not the arm's
        outline (the smallest sphere's image is over 200 px^2), and is left out.
    pixelated_half_level : bool
        A pixelated frame (its block grid read, :mod:`~armvision.vision.block_grid`) is
        classified as a blurred one is, at the half level: a block that mixes the arm
        with the sky is dark when the arm is most of its cell (``max_value`` would ask
        for over 80 %), so its outline lies where the cells' is, as
        :meth:`~armvision.vision.block_grid.BlockGrid.unwarp` has it.
    pixelated_half_levels : bool
        A pixelated frame's silhouette points are read at their ramps' half levels
        (:meth:`DarkFrame.pixelated_points`): the classes place an edge only to its
        block.
    pixelated_smooth_sigma : float
        px; the brightest channel is Gaussian-smoothed by this before it is read so (a
        block that mixes the arm with the sky is a step of its own; smoothed, the ramp
        crosses half way where its share of the cell puts the edge; the colour front
        end's ``soft_smooth_sigma``).
    pixelated_min_repeated : float
        The grid is read only when at least this fraction of the region's columns
        repeats the one before: a crisp render of the black arm repeats up to 28 % (its
        sky and links are flat; measured on 40 of the benchmark's poses), ImageNet-C's
        pixelation 41 % or more, and the test costs a crisp frame a fraction of a
        millisecond.
    """

    max_value: int = 40
    max_spread: int = 3
    noisy_max_spread: int = 30
    noisy_min_area_px: float = 60.0
    max_dark_fraction: float = 0.3
    soft_edge_px: float = 2.5
    background_px: int = 41
    pixelated_half_level: bool = True
    pixelated_min_repeated: float = 0.35
    pixelated_half_levels: bool = True
    pixelated_smooth_sigma: float = 1.0


DARK_THRESHOLDS = DarkThresholds()


@dataclass(frozen=True)
class Silhouette:
    """Boundary pixels of the dark region in one image.

    Attributes
    ----------
    points : ndarray, shape (N, 2), float
        ``(u, v)`` of boundary pixel centres, full-image coordinates.
    normals : ndarray, shape (N, 2)
        Unit outward normals (toward the non-dark side).
    silhouette : ndarray, shape (N,), bool
        True where the pixels just outside are background, so the point is on the arm's
        true outline.
    """

    points: Array
    normals: Array
    silhouette: Array


class DarkFrame:
    """One camera image, classified once into dark, background and unknown pixels.

    Parameters
    ----------
    image : ndarray, shape (800, 800, 3), uint8, BGR
    unknown : ndarray, shape (800, 800), uint8, optional
        Non-zero where a dark pixel says nothing about the arm (it is classified unknown).
    thresholds : DarkThresholds
    margin : int
        px of context kept around the dark pixels' bounding box.

    Raises
    ------
    InputError
        The image is not a BGR uint8 800 x 800 array, or it is dark nearly everywhere.
    """

    #: Sampling step of the search for the region of interest, px.
    ROI_STEP = 4

    def __init__(
        self,
        image: Array,
        *,
        unknown: Array | None = None,
        thresholds: DarkThresholds = DARK_THRESHOLDS,
        margin: int = 12,
    ) -> None:
        check_image(image, "camera image")
        # Noise filtered and levels restored, as the colour front end does.
        image, self.conditioning = condition(image)
        self.image = image
        self.unknown = unknown
        self.thresholds = thresholds
        self.shape = image.shape[:2]
        self._distance: Array | None = None
        self._contour_cache: tuple[Array, list[Array]] | None = None
        h, w = self.shape
        step = self.ROI_STEP
        small = cv2.resize(image, (w // step, h // step), interpolation=cv2.INTER_NEAREST)
        small_dark = self._classify(small) == DARK
        if small_dark.mean() > thresholds.max_dark_fraction:
            raise InputError(
                f"camera image is dark over {100 * small_dark.mean():.0f}% of its area: "
                "not a coursework camera image (the arm covers a few per cent of it)"
            )
        if unknown is not None:
            small_unknown = cv2.resize(
                unknown, (w // step, h // step), interpolation=cv2.INTER_NEAREST
            )
            small_dark &= small_unknown == 0
        x, y, bw, bh = cv2.boundingRect(small_dark.astype(np.uint8))
        #: Median outline rise, px (0: not measured); True when classified as blurred.
        self.edge_px = 0.0
        self.blurred = False
        #: The pixelation's block grid over the region of interest (None: not pixelated).
        self.grid: BlockGrid | None = None
        if bw == 0:
            self.origin = np.zeros(2, int)
            self.classes = np.zeros((0, 0), np.uint8)
            self.dark = np.zeros((0, 0), np.uint8)
            return
        x0, y0 = max(step * x - margin, 0), max(step * y - margin, 0)
        x1, y1 = min(step * (x + bw) + margin, w), min(step * (y + bh) + margin, h)
        self.origin = np.array([x0, y0])
        roi_unknown = None if unknown is None else unknown[y0:y1, x0:x1]
        self.classes = self._classify(image[y0:y1, x0:x1], roi_unknown)
        self.dark = cv2.compare(self.classes, DARK, cv2.CMP_EQ)  # type: ignore[call-overload]
        self.edge_px = self.edge_width()
        self.blurred = self.edge_px > thresholds.soft_edge_px
        if thresholds.pixelated_half_level and not self.conditioning.passes:
            # A crisp render changes on nearly every column and fits no grid (None).
            gate = replace(BLOCK_GRID, min_repeated=thresholds.pixelated_min_repeated)
            self.grid = block_grid(image, (x0, y0, x1, y1), gate)
        if self.blurred or self.grid is not None:
            grow = int(np.ceil(3 * self.edge_px))
            x0, y0 = max(x0 - grow, 0), max(y0 - grow, 0)
            x1, y1 = min(x1 + grow, w), min(y1 + grow, h)
            self.origin = np.array([x0, y0])
            roi_unknown = None if unknown is None else unknown[y0:y1, x0:x1]
            self.classes = self._classify_blurred(image[y0:y1, x0:x1], roi_unknown)
            self.dark = cv2.compare(self.classes, DARK, cv2.CMP_EQ)  # type: ignore[call-overload]

    def _classify(self, image: Array, unknown: Array | None = None) -> Array:
        """BACKGROUND, DARK or UNKNOWN per pixel, uint8 (OpenCV ops, one lookup table)."""
        b, g, r = cv2.split(image)
        high = cv2.max(cv2.max(b, g), r)
        spread = cv2.subtract(high, cv2.min(cv2.min(b, g), r))
        t = self.thresholds
        max_spread = t.noisy_max_spread if self.conditioning.passes else t.max_spread
        # Code bits: 1 = grey, 2 = dim, 4 = marked unknown.
        code = cv2.threshold(spread, max_spread, 1, cv2.THRESH_BINARY_INV)[1]
        code = cv2.add(code, cv2.threshold(high, t.max_value, 2, cv2.THRESH_BINARY_INV)[1])
        if unknown is not None:
            code = cv2.add(code, cv2.threshold(unknown, 0, 4, cv2.THRESH_BINARY)[1])
        return cv2.LUT(code, _CLASS_OF_CODE)

    def _classify_blurred(self, image: Array, unknown: Array | None) -> Array:
        """:meth:`_classify` for a blurred frame (:attr:`DarkThresholds.soft_edge_px`).

        A grey pixel below the midpoint of black and its local background is dark too.
        """
        classes = self._classify(image, unknown)
        b, g, r = cv2.split(image)
        high = cv2.max(cv2.max(b, g), r)
        spread = cv2.subtract(high, cv2.min(cv2.min(b, g), r))
        t = self.thresholds
        size = t.background_px
        # Closing: the dark parts narrower than the square filled in from around them,
        # while a step between sky and ground stays where it is.
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (size, size))
        local = cv2.morphologyEx(high, cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_REPLICATE)
        mid = local.astype(np.float32) * 0.5 + 0.5 * t.max_value / 4
        grey = spread <= (t.noisy_max_spread if self.conditioning.passes else t.max_spread) * 3
        extra = grey & (high.astype(np.float32) < mid) & (classes == BACKGROUND)
        if unknown is not None:
            extra &= unknown == 0
        classes = classes.copy()
        classes[extra] = DARK
        return classes

    def edge_width(self, samples: int = 12, max_points: int = 120) -> float:
        """Median distance over which the outline rises to the background, px.

        Along each background-bordered boundary point's outward normal, the image's
        brightest channel is sampled at 1 to ``samples`` px; the width is where it first
        passes 90 % of the way from the boundary's value to the farthest sample's. 0 when
        there is no outline to measure.
        """
        if self.empty:
            return 0.0
        sil = self.silhouette(max_points=max_points)
        pts, nrm = sil.points[sil.silhouette], sil.normals[sil.silhouette]
        if len(pts) < 8:
            return 0.0
        h, w = self.shape
        steps = np.arange(0, samples + 1, dtype=float)
        uv = pts[:, None, :] + steps[None, :, None] * nrm[:, None, :]
        uv = np.rint(uv).astype(int)
        ok = ((uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)).all(1)
        if np.count_nonzero(ok) < 8:
            return 0.0
        uv = uv[ok]
        value = self.image[uv[..., 1], uv[..., 0]].max(axis=-1).astype(float)  # (N, S+1)
        rise = value[:, -1] - value[:, 0]
        good = rise > 30
        if np.count_nonzero(good) < 8:
            return 0.0
        frac = (value[good] - value[good, :1]) / rise[good, None]
        width = np.argmax(frac >= 0.9, axis=1).astype(float)
        return float(np.median(width))

    def pixelated_points(self, points: Array, normals: Array) -> Array:
        """A pixelated frame's boundary pixels moved to where the scene's would be.

        Each moves along its normal to where the brightest channel (smoothed by
        ``pixelated_smooth_sigma``) crosses half way from the arm to the background
        (:func:`~armvision.vision.soft_edges.image_half_level_points`), less half a
        pixel (where a boundary pixel's centre lies); a point the ramp cannot place keeps
        its pixel. Then the block grid's warp is taken out
        (:meth:`~armvision.vision.block_grid.BlockGrid.unwarp`). Points as they are
        when the frame is not pixelated.

        Parameters
        ----------
        points : ndarray, shape (N, 2), px
            Boundary pixel centres (of :meth:`silhouette`), full-image ``(u, v)``.
        normals : ndarray, shape (N, 2)
            Their outward unit normals.

        Returns
        -------
        ndarray, shape (N, 2), px
        """
        if self.grid is None:
            return points
        t = self.thresholds
        if t.pixelated_half_levels and len(points):
            x0, y0 = (int(v) for v in self.origin)
            h, w = self.classes.shape
            high = self.image[y0 : y0 + h, x0 : x0 + w].max(axis=2).astype(np.float32)
            high = cv2.GaussianBlur(high, (0, 0), t.pixelated_smooth_sigma)
            crossing, ok = image_half_level_points(
                high, self.origin, t.pixelated_smooth_sigma, points, normals
            )
            points = np.where(ok[:, None], crossing - 0.5 * normals, points)
        return self.grid.unwarp(points, normals)

    @property
    def empty(self) -> bool:
        """True when the image has no dark pixels (outside the unknown mask)."""
        return self.dark.size == 0 or not self.dark.any()

    def classes_at(self, uv: Array) -> Array:
        """The class of the pixels at ``uv`` (N, 2), rounded; UNKNOWN outside the region.

        Outside the region of interest nothing is dark, so a pixel there inside the image
        is background unless the image says otherwise (looked up directly).
        """
        uv = np.rint(np.asarray(uv, dtype=float)).astype(int)
        out = np.full(len(uv), UNKNOWN, np.uint8)
        h, w = self.shape
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        if self.classes.size:
            local = uv - self.origin
            rh, rw = self.classes.shape
            in_roi = inside & (local[:, 0] >= 0) & (local[:, 0] < rw)
            in_roi &= (local[:, 1] >= 0) & (local[:, 1] < rh)
            out[in_roi] = self.classes[local[in_roi, 1], local[in_roi, 0]]
        else:
            in_roi = np.zeros(len(uv), bool)
        rest = inside & ~in_roi
        if rest.any():
            pixels = np.ascontiguousarray(self.image[uv[rest, 1], uv[rest, 0]][None])
            marked = None if self.unknown is None else self.unknown[uv[rest, 1], uv[rest, 0]][None]
            out[rest] = self._classify(pixels, marked)[0]
        return out

    def silhouette(self, *, max_points: int = 240, probe_px: float = 3.0) -> Silhouette:
        """Boundary pixels of the dark region (outer outlines and holes), evenly spaced.

        Parameters
        ----------
        max_points : int
            Keep at most this many, evenly spaced along the boundaries.
        probe_px : float
            How far outside a boundary point, along its outward normal, the background
            test looks, px; it looks at half that distance too, and both must be
            background.
        """
        if self.empty:
            empty = np.zeros((0, 2))
            return Silhouette(empty, empty.copy(), np.zeros(0, bool))
        contours = self._contours()
        if not contours:
            empty = np.zeros((0, 2))
            return Silhouette(empty, empty.copy(), np.zeros(0, bool))
        pts = np.concatenate(contours).astype(float)
        lengths = np.array([len(c) for c in contours])
        total = len(pts)
        keep = np.arange(total)
        if total > max_points:
            keep = np.arange(max_points) * total // max_points
        start = np.repeat(np.cumsum(lengths) - lengths, lengths)[keep]
        n = np.repeat(lengths, lengths)[keep]
        offset = keep - start
        tangent = pts[start + (offset + 2) % n] - pts[start + (offset - 2) % n]
        points = pts[keep] + self.origin
        # OpenCV traces outer borders and hole borders alike with the region on the same
        # side, so turning the tangent by +90 degrees (image axes) points outward.
        normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        normal /= np.maximum(np.sqrt(np.einsum("ij,ij->i", normal, normal)), 1e-9)[:, None]
        probes = np.concatenate([points + 0.5 * probe_px * normal, points + probe_px * normal])
        background = self.classes_at(probes) == BACKGROUND
        return Silhouette(points, normal, background[: len(points)] & background[len(points) :])

    def _contours(self) -> list[Array]:
        """The dark region's boundaries (6 px or longer), (K, 2) int each; cached."""
        if self._contour_cache is None or self._contour_cache[0] is not self.dark:
            found, _ = cv2.findContours(self.dark, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
            kept = [c for c in found if len(c) >= 6]
            if self.conditioning.passes:
                # What the filter left of the noise: specks and pinholes, not outline.
                least = self.thresholds.noisy_min_area_px
                kept = [c for c in kept if cv2.contourArea(c) >= least]
            self._contour_cache = (self.dark, [c.reshape(-1, 2) for c in kept])
        return self._contour_cache[1]

    def distance_to_dark(self) -> Array:
        """Distance of every region pixel to the nearest dark pixel, px (0 on the arm).

        float32, region-of-interest coordinates (``origin`` is its top-left); cached.
        """
        if self._distance is None:
            inverse = cv2.compare(self.classes, DARK, cv2.CMP_NE)  # type: ignore[call-overload]
            self._distance = cv2.distanceTransform(inverse, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        return self._distance

    def lookup_distance(self, uv: Array, cap: float) -> Array:
        """:meth:`distance_to_dark` at ``uv`` (..., 2), nearest pixel, at most ``cap``.

        Points outside the region of interest are ``cap`` away.
        """
        uv = np.asarray(uv)
        if self.classes.size == 0:
            return np.full(uv.shape[:-1], cap, np.float32)
        dist = self.distance_to_dark()
        local = np.rint(uv - self.origin)
        rh, rw = dist.shape
        bad = ~np.isfinite(local).all(axis=-1)
        local = np.where(bad[..., None], -1, local).astype(int)
        inside = (local[..., 0] >= 0) & (local[..., 0] < rw)
        inside &= (local[..., 1] >= 0) & (local[..., 1] < rh)
        lu = np.clip(local[..., 0], 0, rw - 1)
        lv = np.clip(local[..., 1], 0, rh - 1)
        return np.where(inside, np.minimum(dist[lv, lu], cap), cap)
