"""A pixelated image's block grid: where its blocks show their cells, and how far off.

A pixelated image is a coarser image, each of its pixels the mean over a cell of the
scene, shown enlarged. Cell ``j`` of a grid of ``n`` cells across ``W`` pixels is
nominally ``[j s, (j + 1) s)``, ``s = W / n`` (pixel-edge coordinates, from the image's
edge). Two things decide where the scene ends up: which pixels the down-sampler averages
into each cell (the cell *taken*), and which pixels the up-sampler fills with it (the
block *shown*). Their difference moves the image, and where it varies from cell to
cell it warps it. Two pairings are modelled, told apart by where the blocks start:

- **OpenCV** (area down-sampling, nearest up-sampling): a cell is taken exactly over
  ``[j s, (j + 1) s)``, and block ``j`` is shown from ``ceil(j s)``. Every block, and
  with it the whole image, sits on average 1/3 px right of and below its cell for
  ``s`` = 5/3 or 10/3, 1/4 px for 5/2, 0 for whole ``s``.
- **PIL** (box both ways, ImageNet-C's own operation, which
  :func:`armvision.corruptions.pixelate` uses): a cell takes the whole pixels whose
  centres lie in ``(j s, (j + 1) s]``, its edge at ``floor(j s + 1/2)``, and shows on
  the pixels whose centres fall in ``[j s, (j + 1) s)``, from ``ceil(j s - 1/2)``.
  The two agree but where a pixel's centre lies on a cell edge (``j s`` a half-integer:
  ``s`` = 5/2, every other edge): the down-sampler gives that pixel to the cell before,
  the up-sampler shows it the cell after. At ImageNet-C's factor 0.4 (blocks of 2 and 3
  px) cells of 3 px are shown on 2 and cells of 2 px on 3, and the image sits 1/2 px
  left of and above the scene (measured on a ramp; the shown blocks alone sit only 1/4
  px off their nominal cells). Every other factor is shown where it is taken.

A whole-image shift of a third of a pixel is 15-20 mm of the target sphere at its
distance, and the fit of both views cannot tell it from the sphere's position; the warp
within the blocks (up to a pixel at a 5/2 px cell's edge, PIL's) moves each edge of an
outline by its own amount, which no offset takes out.

:func:`block_grid` reads the grid off the image: the columns (rows) where the image
changes are the block edges ``b``; the cell width ``s`` is the widest for which every
edge's offset ``b - j s`` from its nearest cell edge lies within one pixel's spread
(the best of the widths near it); the edges that start a block as one pairing's
up-sampler would say which pairing made it. An image that is not pixelated changes on
almost every column and fits no grid: None. :meth:`BlockGrid.unwarp` moves outline
points to where the scene's outline was.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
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

#: How close a block edge must be to a modelled one, px (float rounding only).
_ON_EDGE = 1e-6


@dataclass(frozen=True)
class AxisGrid:
    """One axis of a block grid, pixel-edge coordinates from the image's edge.

    Attributes
    ----------
    shown : ndarray, shape (n + 1,), px
        Where block ``j`` starts (and ``j - 1`` ends) in the image.
    taken : ndarray, shape (n + 1,), px
        Where the scene's cell that block shows starts.
    """

    shown: Array
    taken: Array

    @property
    def shift(self) -> float:
        """How far the image sits from the scene along this axis, px (mean over cells).

        The grid repeats, so each cell's start counts once (the last edge is the
        image's, 0 off).
        """
        return float(np.mean((self.shown - self.taken)[:-1]))

    def to_scene(self, x: Array) -> Array:
        """Image coordinates ``x`` (pixel-edge, px) to the scene's, block by block.

        Linear within each block: a block's level is its cell's mean, so an edge a
        fraction ``f`` into a cell shows (at its ramp's mean level) a fraction ``f``
        into the block.
        """
        return np.interp(x, self.shown, self.taken)


@dataclass(frozen=True)
class BlockGrid:
    """A pixelated image's block grid on both axes (:func:`block_grid`).

    Attributes
    ----------
    u, v : AxisGrid
        Along the columns and the rows.
    """

    u: AxisGrid
    v: AxisGrid

    @property
    def shift(self) -> Array:
        """``(du, dv)``, px: the image's mean shift from the scene.

        Add it to the principal point to fit the image as it is.
        """
        return np.array([self.u.shift, self.v.shift])

    def unwarp(self, points: Array, normals: Array, *, keep_shift: bool = False) -> Array:
        """Boundary pixel centres moved to where the scene's would be.

        Parameters
        ----------
        points : ndarray, shape (N, 2), px
            Boundary pixel centres ``(u, v)`` (pixel-centre coordinates: pixel ``k``
            at ``k``).
        normals : ndarray, shape (N, 2)
            Their outline's outward unit normals: the outline lies half a pixel out
            along it, and that is the position mapped (:meth:`unwarp_edges`).
        keep_shift : bool
            Leave the mean shift in (for a caller that moves its cameras by
            :attr:`shift`): only the warp within the blocks is taken out.

        Returns
        -------
        ndarray, shape (N, 2), px
        """
        half = 0.5 * np.asarray(normals, dtype=float)
        return (
            self.unwarp_edges(np.asarray(points, dtype=float) + half, keep_shift=keep_shift) - half
        )

    def unwarp_edges(self, edges: Array, *, keep_shift: bool = False) -> Array:
        """Outline positions (half-level crossings) moved to where the scene's would be.

        Parameters
        ----------
        edges : ndarray, shape (N, 2), px
            Points on an outline ``(u, v)``, pixel-centre coordinates.
        keep_shift : bool
            As in :meth:`unwarp`.

        Returns
        -------
        ndarray, shape (N, 2), px
        """
        out = np.array(edges, dtype=float, copy=True)
        for a, axis in enumerate((self.u, self.v)):
            edge = out[:, a] + 0.5  # the grid counts pixel k from k to k + 1
            out[:, a] += axis.to_scene(edge) - edge + (axis.shift if keep_shift else 0.0)
        return out


def _edges(region: Array, axis: int) -> Array:
    """Indices ``i`` (into ``region`` along ``axis``) where line ``i`` differs from ``i - 1``.

    ``region`` (H, W, C) or (H, W), uint8; OpenCV's absolute difference and maximum
    (a crisp frame is tested on every call, so this is kept cheap).
    """
    h, w = region.shape[:2]
    flat = region.reshape(h, -1)  # a view for an image's region: rows of W * C levels
    if axis == 1:
        c = flat.shape[1] // w
        diff = cv2.absdiff(flat[:, c:], flat[:, :-c])
        changed = cv2.reduce(diff, 0, cv2.REDUCE_MAX).reshape(w - 1, c).max(axis=1)
    else:
        changed = cv2.reduce(cv2.absdiff(flat[1:], flat[:-1]), 1, cv2.REDUCE_MAX).ravel()
    return 1 + np.flatnonzero(changed)


def _cell_width(edges: Array, length: int, settings: BlockGridSettings) -> int | None:
    """The number of cells ``n`` across ``length`` px whose grid the edges fit, or None."""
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
    return int(n[near[np.argmin(spread[near])]])


def _axis_grid(edges: Array, length: int, settings: BlockGridSettings) -> AxisGrid | None:
    """One axis's grid from its block edges (full-image indices), or None."""
    n = _cell_width(edges, length, settings)
    if n is None:
        return None
    nominal = np.arange(n + 1) * (length / n)
    pairings = (
        (np.ceil(nominal - _ON_EDGE), nominal),  # OpenCV: area down, nearest up
        (np.ceil(nominal - 0.5 - _ON_EDGE), np.floor(nominal + 0.5 + _ON_EDGE)),  # PIL: box
    )
    for shown, taken in pairings:
        if np.isin(edges, shown).all():
            return AxisGrid(shown, taken)
    # Neither up-sampler's rounding: the blocks' mean offset from their cells, a shift.
    j = np.rint(edges / (length / n))
    mean = float(np.mean(edges - j * (length / n)))
    return AxisGrid(nominal + mean, nominal)


def block_grid(
    image: Array, region: tuple[int, int, int, int], settings: BlockGridSettings = BLOCK_GRID
) -> BlockGrid | None:
    """A pixelated image's block grid, read over ``region``; None if it is not pixelated.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8
    region : tuple of int
        ``(x0, y0, x1, y1)``: where to read the block edges (an object's region of
        interest: sky alone has none).
    settings : BlockGridSettings

    Returns
    -------
    BlockGrid or None
        None when the region is not pixelated on both axes.
    """
    x0, y0, x1, y1 = region
    patch = image[y0:y1, x0:x1]
    if patch.shape[0] < 3 or patch.shape[1] < 3:
        return None
    h, w = image.shape[:2]
    axes = []
    for axis, start, length in ((1, x0, w), (0, y0, h)):
        edges = _edges(patch, axis)
        lines = patch.shape[axis] - 1
        if lines - len(edges) < settings.min_repeated * lines:
            return None
        got = _axis_grid(edges + start, length, settings)
        if got is None:
            return None
        axes.append(got)
    return BlockGrid(axes[0], axes[1])


def block_shift(
    image: Array, region: tuple[int, int, int, int], settings: BlockGridSettings = BLOCK_GRID
) -> Array | None:
    """How far a pixelated image sits from the scene, ``(du, dv)`` px, or None.

    :attr:`BlockGrid.shift` of :func:`block_grid` (same parameters).

    Returns
    -------
    ndarray, shape (2,), px, or None
        The image content's shift from where the cells took it (add it to the principal
        point); None when the region is not pixelated on both axes.
    """
    grid = block_grid(image, region, settings)
    return None if grid is None else grid.shift
