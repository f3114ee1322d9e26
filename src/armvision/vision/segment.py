"""The colour front end: one camera image to colour classes, blobs and outlines.

Classes come from **hue**, which the light sweep does not move (a pure colour scaled by
the light keeps its hue), not from fixed BGR thresholds, which it does (SPEC section 4:
yellow falls from (0, 216, 216) to (0, 154, 154) and overlaps orange in BGR).

The image is converted to HSV once; saturated pixels (spheres and targets: the sky, the
ground, the white base and the black links are all unsaturated) bound a region of
interest, and only that region is labelled. For each class, :meth:`ColourFrame.outline`
gives the blob's boundary pixels and says which of them border the background (sky,
ground, base): only those are the object's true silhouette. Boundary pixels beside a
black link, another colour or the image edge may be where something hides the object,
so the fits downstream leave them out.

A blurred, JPEG-compressed or pixelated image has soft colour edges, which the sharp
thresholds shrink; such an image is detected and labelled at the half level instead
(:meth:`ColourFrame._soft_labels`, :attr:`ColourFrame.soft`). A clean render has none and
is labelled as before.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from enum import IntEnum

import cv2
import numpy as np

from armvision.io import check_image
from armvision.vision.block_grid import BlockGrid, block_grid
from armvision.vision.condition import condition

Array = np.ndarray


class Colour(IntEnum):
    """Colour classes of the label image (0 = nothing saturated)."""

    NONE = 0
    RED = 1
    ORANGE = 2
    YELLOW = 3
    GREEN = 4
    BLUE = 5


#: Sphere name to colour class.
SPHERE_COLOUR = {
    "yellow": Colour.YELLOW,
    "blue": Colour.BLUE,
    "green": Colour.GREEN,
    "red": Colour.RED,
}


@dataclass(frozen=True)
class ColourThresholds:
    """Hue windows and the floors of a coloured pixel.

    Hue is OpenCV's full range, 0-255 for 0-360 deg.

    Attributes
    ----------
    hue : dict
        Colour -> (low, high) inclusive; a window with low > high wraps through 0.
    min_saturation : int
        0-255; the grey sky and ground, the white base and the black links have ~0.
    min_value : int
        0-255; dark pixels on a sphere's unlit rim still have an exact hue, so this is
        low.
    background_min_value : int
        An unsaturated pixel at least this bright is background (sky, ground, base);
        darker is a black link.
    noisy_min_chroma : int
        In an image that had to be denoised (:mod:`armvision.vision.condition`), a
        coloured pixel also needs this chroma (max minus min of B, G, R): what noise
        leaves on the black links is saturated but dark and grey-ish (30 measured best
        of 10 to 40 on Gaussian and shot noise, benchmarks/bench_robustness.py).
    soft_fraction : float
        Soft edges: when the pixels of some colour but less saturation than
        ``min_saturation`` (at least ``soft_min_saturation`` and ``soft_min_chroma``)
        outnumber the saturated ones by more than this fraction, the image's colour edges
        are spread (defocus or motion blur, JPEG's chroma, pixelation); a crisp render has
        none (0 measured). A soft image is labelled at the half level instead.
    soft_min_saturation, soft_min_chroma : int
        0-255; the floors of a coloured pixel in a soft image.
    soft_radius_px : int
        In a soft image a pixel is of a colour when its chroma (max minus min of B, G, R)
        is at least ``soft_level`` times the largest chroma of that colour within this
        radius: the half-intensity level, where a symmetric blur leaves a straight edge.
    soft_level : float
    soft_smooth_sigma : float
        px; a soft image's region is Gaussian-smoothed by this before it is labelled
        (JPEG's blocks and ringing; 1.0 measured best of 0, 0.7, 1 and 2: JPEG quality
        25's colour-joint error 58 -> 17 mm median over 4 poses, blur within a few mm).
    soft_background : float
        In a soft image a probe is background only where its darkest channel is at least
        this share of the local grey (blur spreads the black links into the sky, and the
        colour bled into a link would otherwise count as silhouette).
    soft_probe_sigmas : float
        In a soft image the silhouette test probes this many ``edge_sigma`` further out.
    soft_min_blob : float
        In a soft image, blobs smaller than this fraction of their colour's largest are
        dropped (JPEG's blocks leave patches of a wrong hue where colours meet).
    soft_roi_saturation : int
        0-255; in a soft image the region of interest also takes in the pixels this
        saturated (on a grid of every other pixel): a streak longer than an object is
        wide leaves its colour less saturated than ``min_saturation`` everywhere (the
        box, 9 px wide, under ImageNet-C's motion blur at severity 3: 134 at most).
    """

    hue: tuple[tuple[Colour, int, int], ...] = (
        (Colour.RED, 247, 8),
        (Colour.ORANGE, 12, 30),
        (Colour.YELLOW, 34, 52),
        (Colour.GREEN, 70, 100),
        (Colour.BLUE, 155, 185),
    )
    min_saturation: int = 150
    min_value: int = 5
    background_min_value: int = 30
    noisy_min_chroma: int = 30
    soft_fraction: float = 0.03
    soft_min_blob: float = 0.15
    soft_background: float = 0.6
    soft_probe_sigmas: float = 1.0
    soft_min_saturation: int = 40
    soft_min_chroma: int = 12
    soft_radius_px: int = 6
    soft_level: float = 0.5
    soft_smooth_sigma: float = 1.0
    soft_roi_saturation: int = 75

    def hue_table(self) -> Array:
        """A 256-entry lookup table from hue to colour class, uint8 (read-only, cached)."""
        return _hue_table(self.hue)


@functools.cache
def _hue_table(hue: tuple[tuple[Colour, int, int], ...]) -> Array:
    """:meth:`ColourThresholds.hue_table` of these hue windows, built once."""
    table = np.zeros(256, np.uint8)
    for colour, low, high in hue:
        if low <= high:
            table[low : high + 1] = colour
        else:
            table[low:] = colour
            table[: high + 1] = colour
    table.flags.writeable = False
    return table


THRESHOLDS = ColourThresholds()


@dataclass(frozen=True)
class Outline:
    """Boundary pixels of one colour's blobs in one image.

    Attributes
    ----------
    points : ndarray, shape (N, 2), float
        ``(u, v)`` of boundary pixel centres, full-image coordinates.
    silhouette : ndarray, shape (N,), bool
        True where the pixel just outside is background, so the point is on the object's
        true outline and not where something hides it.
    area : int
        Pixels of this colour, px^2.
    centroid : ndarray, shape (2,)
        Centre of mass of those pixels, px.
    normals : ndarray, shape (N, 2), or None
        The contour's outward unit normal at each point (None: not known).
    blob : ndarray, shape (N,), int, or None
        In a soft frame, which of the colour's blobs each point bounds (an index into
        ``blob_areas``); None in a crisp frame.
    blob_areas : ndarray, shape (K,), px^2, or None
    blob_centroids : ndarray, shape (K, 2), px, or None
        Each blob's pixel count and centre of mass, full-image coordinates.
    """

    points: Array
    silhouette: Array
    area: int
    centroid: Array
    normals: Array | None = None
    blob: Array | None = None
    blob_areas: Array | None = None
    blob_centroids: Array | None = None

    def blobs_only(self, chosen: Array) -> Outline:
        """The outline of only the blobs ``chosen`` (K,) bool: their points, area, centroid.

        Needs the per-blob fields (a soft frame's outline); at least one blob chosen.
        """
        if self.blob is None or self.blob_areas is None or self.blob_centroids is None:
            raise ValueError("blobs_only needs an Outline with its blobs (a soft frame's)")
        keep = chosen[self.blob]
        areas = self.blob_areas[chosen]
        return Outline(
            self.points[keep],
            self.silhouette[keep],
            int(round(float(areas.sum()))),
            areas @ self.blob_centroids[chosen] / areas.sum(),
            None if self.normals is None else self.normals[keep],
            np.cumsum(chosen)[self.blob[keep]] - 1,
            areas,
            self.blob_centroids[chosen],
        )


#: What an outline is cached by: colour, ``max_points``, ``min_share``, ``keep_small``
#: (in a soft frame).
_OutlineKey = tuple[Colour, int | None, float, bool]


class ColourFrame:
    """One camera image, converted and labelled once, for every detector that needs it.

    Parameters
    ----------
    image : ndarray, shape (800, 800, 3), uint8, BGR
    thresholds : ColourThresholds
    margin : int
        px of context kept around the saturated pixels' bounding box.
    """

    #: Sampling step of the search for the region of interest, px.
    ROI_STEP = 4

    def __init__(
        self, image: Array, thresholds: ColourThresholds = THRESHOLDS, margin: int = 10
    ) -> None:
        check_image(image, "camera image")
        # A noisy or off-level image is filtered and mapped back to the clean levels
        # the thresholds were measured on (a clean render is left as it is).
        #: The image as given, before conditioning (the same array).
        self.raw = image
        image, self.conditioning = condition(image)
        self.image = image
        self.thresholds = thresholds
        self.shape = image.shape[:2]
        self._masks: dict[Colour, Array] = {}
        self.labels: Array = np.zeros((0, 0), np.uint8)
        #: True when the colour edges were soft and the labels are at the half level.
        self.soft = False
        #: The soft edges' blur sigma, px (0 when not soft): a blurred disc's half level
        #: lies about sigma^2 / (2 radius) inside its edge.
        self.edge_sigma = 0.0
        self.value: Array = np.zeros((0, 0), np.uint8)
        self._outlines: dict[_OutlineKey, Outline | None] = {}
        self._low: Array = np.zeros((0, 0), np.uint8)
        self._grey: Array = np.zeros((0, 0), np.float32)
        self._darkest: Array | None = None
        self._grid: tuple[BlockGrid | None] | None = None
        # Find the saturated region on every 4th pixel (any blob 4 px across shows), then
        # convert and label only that region at full resolution.
        h, w = self.shape
        step = self.ROI_STEP
        small = cv2.resize(image, (w // step, h // step), interpolation=cv2.INTER_NEAREST)
        small_s = cv2.extractChannel(cv2.cvtColor(small, cv2.COLOR_BGR2HSV_FULL), 1)
        _, small_mask = cv2.threshold(
            small_s, thresholds.min_saturation - 1, 255, cv2.THRESH_BINARY
        )
        x, y, bw, bh = cv2.boundingRect(small_mask)
        if bw == 0:
            self.origin = np.zeros(2, int)
            self.labels = np.zeros((0, 0), np.uint8)
            return
        x0, y0 = max(step * x - margin, 0), max(step * y - margin, 0)
        x1, y1 = min(step * (x + bw) + margin, w), min(step * (y + bh) + margin, h)
        self._label(image, x0, y0, x1, y1)
        if self.soft:
            wider = self._soft_region(image, (x0, y0, x1, y1), margin)
            if wider is not None:
                self._label(image, *wider)

    def _soft_region(
        self, image: Array, region: tuple[int, int, int, int], margin: int
    ) -> tuple[int, int, int, int] | None:
        """A soft frame's region of interest grown to the coloured pixels it missed, or None.

        A streak longer than an object is wide spreads its colour thin: ImageNet-C's
        motion blur at severity 3 leaves the box (9 px wide) saturated on a strip one
        or two pixels wide, or nowhere (165 and 134 at most in two views of the
        benchmark's poses, ``min_saturation`` 150), which the search on every
        ``ROI_STEP``-th pixel misses: the object is then not labelled at all. The search
        is repeated at ``soft_roi_saturation`` on the grid of every other pixel.
        """
        h, w = self.shape
        step, half = self.ROI_STEP, self.ROI_STEP // 2
        x0, y0, x1, y1 = region
        for du, dv in ((0, 0), (half, 0), (0, half), (half, half)):
            small = np.ascontiguousarray(image[dv::step, du::step])
            sat = cv2.extractChannel(cv2.cvtColor(small, cv2.COLOR_BGR2HSV_FULL), 1)
            level = self.thresholds.soft_roi_saturation - 1
            _, mask = cv2.threshold(sat, level, 255, cv2.THRESH_BINARY)
            x, y, bw, bh = cv2.boundingRect(mask)
            if bw == 0:
                continue
            x0 = min(x0, max(step * x + du - margin, 0))
            y0 = min(y0, max(step * y + dv - margin, 0))
            x1 = max(x1, min(step * (x + bw) + du + margin, w))
            y1 = max(y1, min(step * (y + bh) + dv + margin, h))
        if (x0, y0, x1, y1) == region:
            return None
        return x0, y0, x1, y1

    def _label(self, image: Array, x0: int, y0: int, x1: int, y1: int) -> None:
        """Convert and label the region ``[y0:y1, x0:x1]`` of ``image`` (full resolution)."""
        thresholds = self.thresholds
        self.soft, self.edge_sigma = False, 0.0
        self.origin = np.array([x0, y0])
        hsv = cv2.cvtColor(image[y0:y1, x0:x1], cv2.COLOR_BGR2HSV_FULL)
        saturated = cv2.inRange(
            hsv, (0, thresholds.min_saturation, thresholds.min_value), (255, 255, 255)
        )
        if self.conditioning.passes:
            region = image[y0:y1, x0:x1]
            low = cv2.min(cv2.min(region[..., 0], region[..., 1]), region[..., 2])
            chroma = cv2.subtract(cv2.extractChannel(hsv, 2), low)
            saturated = cv2.bitwise_and(
                saturated,
                cv2.compare(chroma, thresholds.noisy_min_chroma - 1, cv2.CMP_GT),  # type: ignore[call-overload]
            )
        hue_class = cv2.LUT(cv2.extractChannel(hsv, 0), thresholds.hue_table())
        self.labels = cv2.bitwise_and(hue_class, saturated)
        self.value = cv2.extractChannel(hsv, 2)  # max(B, G, R) in the region
        soft = self._soft_labels(image[y0:y1, x0:x1], hsv, hue_class, saturated)
        if soft is not None:
            self.labels, self.soft = soft, True

    def _soft_labels(
        self, region: Array, hsv: Array, hue_class: Array, saturated: Array
    ) -> Array | None:
        """Labels at the half level when the region's colour edges are soft, else None.

        Blur, JPEG's chroma and pixelation spread a sphere's colour into a ring whose
        saturation falls below the sharp threshold, so the sharp mask shrinks (by most of
        the blur's width) and circles fitted to it come out small. Chroma is linear in the
        mix of a colour with grey (sky, ground, base) or black (links), so the pixels at
        half their colour's nearby peak chroma are where the edge was.
        """
        t = self.thresholds
        if self.conditioning.passes:
            # A denoised image: the median filter's own softening is not a soft camera,
            # and the noisy thresholds above were measured for it.
            return None
        n_sharp = cv2.countNonZero(self.labels)
        if n_sharp == 0:
            return None
        weak = cv2.inRange(hsv, (0, t.soft_min_saturation, t.min_value), (255, 255, 255))
        # Without the chroma floor there can only be more weak pixels: when even those
        # are few (a crisp render has none), the edges are sharp, and the chroma is not
        # needed.
        n_bound = cv2.countNonZero(cv2.bitwise_and(hue_class, weak)) - n_sharp
        if n_bound <= t.soft_fraction * n_sharp:
            return None
        low = cv2.min(cv2.min(region[..., 0], region[..., 1]), region[..., 2])
        chroma = cv2.subtract(cv2.extractChannel(hsv, 2), low)
        weak = cv2.bitwise_and(
            weak,
            cv2.compare(chroma, t.soft_min_chroma - 1, cv2.CMP_GT),  # type: ignore[call-overload]
        )
        weak_classes = cv2.bitwise_and(hue_class, weak)
        n_weak = cv2.countNonZero(weak_classes) - n_sharp
        if n_weak <= t.soft_fraction * n_sharp:
            return None
        if t.soft_smooth_sigma > 0:
            region = cv2.GaussianBlur(region, (0, 0), t.soft_smooth_sigma)
            hsv = cv2.cvtColor(region, cv2.COLOR_BGR2HSV_FULL)
            hue_class = cv2.LUT(cv2.extractChannel(hsv, 0), t.hue_table())
            low = cv2.min(cv2.min(region[..., 0], region[..., 1]), region[..., 2])
            chroma = cv2.subtract(cv2.extractChannel(hsv, 2), low)
            weak = cv2.inRange(hsv, (0, t.soft_min_saturation, t.min_value), (255, 255, 255))
            weak = cv2.bitwise_and(
                weak,
                cv2.compare(chroma, t.soft_min_chroma - 1, cv2.CMP_GT),  # type: ignore[call-overload]
            )
            weak_classes = cv2.bitwise_and(hue_class, weak)
        # The background's grey beside each pixel: the brightest of the darkest channel
        # nearby (sky 178, ground, base; a sphere's colour has its darkest channel at 0).
        r = t.soft_radius_px
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        grey = cv2.dilate(low, kernel).astype(np.float32)
        half = cv2.compare(low.astype(np.float32), t.soft_level * grey, cv2.CMP_LE)
        labels = cv2.bitwise_and(weak_classes, half)
        self.edge_sigma = self._edge_sigma(low, grey, weak_classes, labels)
        self._low, self._grey = low, grey
        return labels

    def _edge_sigma(self, low: Array, grey: Array, classes: Array, labels: Array) -> float:
        """The soft edges' blur sigma, px, from the width of their ramp.

        Across a straight edge blurred by sigma the colour's share of a pixel (1 minus
        its darkest channel over the background grey) runs from 1/4 to 3/4 over about
        1.35 sigma (a Gaussian's quartiles; a disk's is close), so the pixels on that
        ramp per pixel of outline (where the outline borders the background) give sigma.
        """
        with np.errstate(divide="ignore", invalid="ignore"):
            share = 1.0 - low.astype(np.float32) / grey
        lit = grey >= self.thresholds.background_min_value
        ramp = (share > 0.25) & (share < 0.75) & (classes > 0) & lit
        inner = cv2.erode(labels, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
        outline = (labels > 0) & (inner != labels) & lit
        n_outline = np.count_nonzero(outline)
        if n_outline == 0:
            return 0.0
        return float(np.count_nonzero(ramp)) / n_outline / 1.35

    @property
    def darkest(self) -> Array:
        """A soft frame's darkest channel (min of B, G, R), float32, region coordinates.

        Of the region as it was labelled (after ``soft_smooth_sigma``'s smoothing); every
        sphere colour has it near 0, the background its grey. Empty when not soft.
        """
        if self._darkest is None:
            self._darkest = self._low.astype(np.float32)
        return self._darkest

    def block_grid(self) -> BlockGrid | None:
        """A soft frame's pixelation grid over its region of interest (cached).

        :func:`~armvision.vision.block_grid.block_grid`; None when the frame is not soft
        (a crisp render is never read) or not pixelated.
        """
        if self._grid is None:
            grid = None
            if self.soft:
                h, w = self.labels.shape
                x0, y0 = (int(v) for v in self.origin)
                grid = block_grid(self.image, (x0, y0, x0 + w, y0 + h))
            self._grid = (grid,)
        return self._grid[0]

    def mask(self, colour: Colour) -> Array:
        """Pixels of ``colour`` in the region of interest, uint8 0/255 (cached)."""
        if colour not in self._masks:
            self._masks[colour] = cv2.compare(
                self.labels,
                int(colour),
                cv2.CMP_EQ,  # type: ignore[call-overload]
            )
        return self._masks[colour]

    def is_background(self, uv: Array) -> Array:
        """True where the pixels at integer ``uv`` (N, 2) are sky, ground or base.

        The points must lie within the region of interest's margin (probes a few pixels
        outside a blob do). Pixels outside the image are not background: a blob cut by
        the image edge has no true outline there.
        """
        uv = np.asarray(uv)
        h, w = self.labels.shape
        local = uv - self.origin
        lu = np.minimum(np.maximum(local[:, 0], 0), w - 1)
        lv = np.minimum(np.maximum(local[:, 1], 0), h - 1)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < self.shape[1])
        inside &= (uv[:, 1] >= 0) & (uv[:, 1] < self.shape[0])
        unsaturated = self.labels[lv, lu] == Colour.NONE
        bright = self.value[lv, lu] >= self.thresholds.background_min_value
        if self.soft:
            # Blur spreads a link's black into the sky: only near-pure grey is background.
            pure = self._low[lv, lu] >= self.thresholds.soft_background * self._grey[lv, lu]
            return inside & unsaturated & bright & pure
        return inside & unsaturated & bright

    def outline(
        self,
        colour: Colour,
        *,
        max_points: int | None = 48,
        min_area: int = 3,
        keep_small: bool = False,
    ) -> Outline | None:
        """Boundary of all blobs of ``colour`` (one sphere may be cut in two by a link).

        Parameters
        ----------
        colour : Colour
        max_points : int or None
            Keep at most this many boundary points, evenly spaced along the boundary.
        min_area : int
            Blobs smaller than this (px^2) are ignored; None is returned if nothing is
            left.
        keep_small : bool
            In a soft image, keep the blobs under ``soft_min_blob`` of the colour's
            largest too (a caller that tells its objects from other blobs of the colour
            by itself); no effect on a sharp image.

        Returns
        -------
        Outline or None
        """
        return self.outlines({colour: max_points}, min_area=min_area, keep_small=keep_small)[colour]

    def outlines(
        self,
        wanted: dict[Colour, int | None],
        *,
        min_area: int = 3,
        probe_px: float = 4.0,
        min_share: float = 0.0,
        keep_small: bool = False,
    ) -> dict[Colour, Outline | None]:
        """:meth:`outline` of several colours at once (one vectorised pass; cached).

        Parameters
        ----------
        wanted : dict
            Colour to ``max_points``.
        min_area : int
        probe_px : float
            How far outside a boundary point, along the contour's normal, the background
            test looks, px; it looks at half that distance too, and both must be
            background.
        min_share : float
            Blobs smaller than this share of their colour's largest are left out (a soft
            frame's ``soft_min_blob`` applies whatever this is, unless ``keep_small``).
        keep_small : bool
            As :meth:`outline`'s.
        """
        small = keep_small and self.soft
        keys = {c: (c, m, float(min_share), small) for c, m in wanted.items()}
        todo = [key for key in keys.values() if key not in self._outlines]
        if todo:
            self._outlines.update(self._compute_outlines(todo, min_area, probe_px))
        return {c: self._outlines[key] for c, key in keys.items()}

    def _blobs(
        self, colour: Colour, min_area: int, min_share: float = 0.0, keep_small: bool = False
    ) -> tuple[list[Array], float, Array, Array, Array] | None:
        """Contours of ``colour``'s blobs, their pixel count and centroid (ROI coords).

        Then each blob's pixel count (K,) and centroid (K, 2).
        """
        contours, _ = cv2.findContours(self.mask(colour), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        kept, weights, centres = [], [], []
        for contour in contours:
            m = cv2.moments(contour)
            # A blob's pixel count is its contour's polygon area plus about half its
            # perimeter (the polygon runs through the boundary pixels' centres).
            pixels = m["m00"] + len(contour) / 2 + 1
            if len(contour) < 3 or pixels < min_area:
                continue
            kept.append(contour.reshape(-1, 2))
            weights.append(pixels)
            centres.append(
                (m["m10"] / m["m00"], m["m01"] / m["m00"])
                if m["m00"] > 0
                else contour.reshape(-1, 2).mean(axis=0)
            )
        soft_share = self.thresholds.soft_min_blob if self.soft and not keep_small else 0.0
        share = max(min_share, soft_share)
        if share > 0 and weights:
            big = share * max(weights)
            chosen = [i for i, w in enumerate(weights) if w >= big]
            kept = [kept[i] for i in chosen]
            weights = [weights[i] for i in chosen]
            centres = [centres[i] for i in chosen]
        area = float(sum(weights))
        if not kept or area < min_area:
            return None
        blob_areas, blob_centres = np.array(weights), np.array(centres, dtype=float)
        return kept, area, (blob_areas @ blob_centres) / area, blob_areas, blob_centres

    def _compute_outlines(
        self, todo: list[_OutlineKey], min_area: int, probe_px: float
    ) -> dict[_OutlineKey, Outline | None]:
        out: dict[_OutlineKey, Outline | None] = {}
        if self.labels.size == 0:
            return {key: None for key in todo}
        contours: list[Array] = []
        keeps, centroids, counts, groups = [], [], [], []
        blob_ids: list[tuple[Array | None, Array | None, Array | None]] = []
        base = 0
        for key in todo:
            blobs = self._blobs(key[0], min_area, key[2], key[3])
            if blobs is None:
                out[key] = None
                continue
            kept, area, centroid, blob_areas, blob_centres = blobs
            total = sum(len(c) for c in kept)
            max_points = key[1]
            keep = np.arange(total)
            if max_points is not None and total > max_points:
                keep = np.arange(max_points) * total // max_points
            if self.soft:
                ids = np.repeat(np.arange(len(kept)), [len(c) for c in kept])[keep]
                blob_ids.append((ids, blob_areas, blob_centres + self.origin))
            else:
                blob_ids.append((None, None, None))
            contours.extend(kept)
            keeps.append(keep + base)
            centroids.append(centroid)
            counts.append(len(keep))
            groups.append((key, len(keep), int(round(area)), centroid))
            base += total
        if not groups:
            return out
        pts = np.concatenate(contours).astype(float)
        lengths = np.array([len(c) for c in contours])
        keep = np.concatenate(keeps)
        centroid = np.repeat(np.array(centroids), counts, axis=0)
        # The contour's own normal (not the direction from the blob's centre): where a
        # link cuts across a sphere, it points into the link. Tangents from the points
        # two steps either side along the same contour.
        start = np.repeat(np.cumsum(lengths) - lengths, lengths)[keep]
        n = np.repeat(lengths, lengths)[keep]
        offset = keep - start
        tangent = pts[start + (offset + 2) % n] - pts[start + (offset - 2) % n]
        pts = pts[keep]
        normal = np.column_stack([tangent[:, 1], -tangent[:, 0]])
        normal /= np.maximum(np.sqrt(np.einsum("ij,ij->i", normal, normal)), 1e-9)[:, None]
        # Outward: OpenCV traces outer borders with negative oriented area, along which
        # (t_y, -t_x) points inward. The contour's own orientation is right on any shape
        # (two blobs of one colour, a crescent); the direction away from the colour's
        # centroid is only a fallback for contours of no area (a line of pixels).
        signed_area = np.array([cv2.contourArea(c, oriented=True) for c in contours])
        orientation = np.repeat(np.sign(signed_area), lengths)[keep]
        normal *= np.where(orientation == 0, 1.0, orientation)[:, None]
        flat = orientation == 0
        normal[flat & (np.einsum("ij,ij->i", normal, pts - centroid) < 0)] *= -1
        points = pts + self.origin
        if self.soft:
            probe_px += self.thresholds.soft_probe_sigmas * self.edge_sigma
        probes = np.rint(
            np.concatenate([points + 0.5 * probe_px * normal, points + probe_px * normal])
        ).astype(int)
        background = self.is_background(probes)
        silhouette = background[: len(points)] & background[len(points) :]
        first = 0
        for g, (key, count, area_px, centroid_local) in enumerate(groups):
            last = first + count
            blob, areas, blob_centroids = blob_ids[g]
            out[key] = Outline(
                points[first:last],
                silhouette[first:last],
                area_px,
                centroid_local + self.origin,
                normal[first:last],
                blob,
                areas,
                blob_centroids,
            )
            first = last
        return out
