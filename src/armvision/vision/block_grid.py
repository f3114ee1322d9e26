"""A pixelated image's block grid, and how far its blocks sit from where they were taken.

A pixelated image is a coarser image, each of its pixels the mean over a cell of the
scene, shown enlarged by repeating it (nearest-neighbour up-sampling). Cell ``j`` of a
grid of ``n`` cells across ``W`` pixels covers ``[j s, (j + 1) s)``, ``s = W / n``
(pixel-edge coordinates, from the image's edge); the enlarged block that shows it spans
whole pixels, and where those start depends on the up-sampler's rounding. OpenCV's
nearest up-sampling starts block ``j`` at ``ceil(j s)``: every block, and with it the
whole image, sits on average 1/3 px right of and below its cell for ``s`` = 5/3 or
10/3, 1/4 px for 5/2, 0 for whole ``s`` (measured on a ramp, and on the targets: the
sphere's image 0.2-0.45 px off its true projection in both views and both axes at
ImageNet-C's factor 0.6, 0 at 0.5). PIL's box up-sampling (ImageNet-C's own, which
:func:`armvision.corruptions.pixelate` uses) shows each pixel the cell under its
centre: no shift but -1/4 px for ``s`` = 5/2 (blocks of 2 and 3 px). A whole-image
shift of a third of a pixel is 15-20 mm of the target sphere at its distance, and the
fit of both views cannot tell it from the sphere's position.

:func:`block_shift` reads the grid off the image: the columns (rows) where the image
changes are the block edges ``b``; the cell width ``s`` is the widest for which every
edge's offset ``b - j s`` from its nearest cell edge lies within one pixel's spread
(the best of the widths near it), and the shift is their mean. An image that is not
pixelated changes on almost every column and fits no grid: None.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Array = np.ndarray


@dataclass(frozen=True)
class BlockGridSettings:
    """When an image counts as pixelated.

    Attributes
    ----------
    min_repeated : float
        At least this fraction of the columns (rows) must repeat the one before
        (pixelation's 0.6 to 0.25 repeat 40 to 75 %).
    min_edges : int
        At least this many block edges must be seen per axis.
    max_cells : float
        The grid has at most this fraction of the image's pixels as cells.
    near_width : float
        Cell widths within this factor of the widest that fits are its rivals.
    """

    min_repeated: float = 0.2
    min_edges: int = 8
    max_cells: float = 0.9
    near_width: float = 0.95


BLOCK_GRID = BlockGridSettings()


def _edges(region: Array, axis: int) -> Array:
    """Indices ``i`` (into ``region`` along ``axis``) where line ``i`` differs from ``i - 1``."""
    diff = np.diff(region.astype(np.int16), axis=axis)
    other = tuple(a for a in range(region.ndim) if a != axis)
    return 1 + np.flatnonzero(np.any(diff != 0, axis=other))


def _axis_shift(edges: Array, length: int, settings: BlockGridSettings) -> float | None:
    """The blocks' mean offset from their cells along one axis of ``length`` px, or None.

    ``edges`` are full-image indices of block edges (pixel-edge coordinates).
    """
    if len(edges) < settings.min_edges:
        return None
    n = np.arange(2, int(settings.max_cells * length) + 1)
    s = length / n[:, None]  # (K, 1) candidate cell widths, widest first
    offset = edges[None, :] - np.rint(edges[None, :] / s) * s  # (K, E)
    spread = offset.max(axis=1) - offset.min(axis=1)
    fits = np.flatnonzero(spread < 1.0)
    if not len(fits):
        return None
    # Whole pixels fit finer grids too (every other cell edge without a block edge):
    # the cells are the widest that fit, the best fit among the widths within
    # ``near_width`` of them (a slightly different width drifts over the region).
    widest = float(s[fits[0], 0])
    near = fits[s[fits, 0] >= settings.near_width * widest]
    best = near[np.argmin(spread[near])]
    return float(offset[best].mean())


def block_shift(
    image: Array, region: tuple[int, int, int, int], settings: BlockGridSettings = BLOCK_GRID
) -> Array | None:
    """How far a pixelated image's blocks sit from their cells, ``(du, dv)`` px, or None.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8
    region : tuple of int
        ``(x0, y0, x1, y1)``: where to read the block edges (an object's region of
        interest: sky alone has none).
    settings : BlockGridSettings

    Returns
    -------
    ndarray, shape (2,), px, or None
        The image content's shift from where the cells put it (add it to the principal
        point); None when the region is not pixelated on both axes.
    """
    x0, y0, x1, y1 = region
    patch = image[y0:y1, x0:x1]
    if patch.shape[0] < 3 or patch.shape[1] < 3:
        return None
    h, w = image.shape[:2]
    shift = []
    for axis, start, length in ((1, x0, w), (0, y0, h)):
        edges = _edges(patch, axis)
        lines = patch.shape[axis] - 1
        if lines - len(edges) < settings.min_repeated * lines:
            return None
        got = _axis_shift(edges + start, length, settings)
        if got is None:
            return None
        shift.append(got)
    return np.array(shift)
