"""Their ``state_estimation.py``: two cameras' pixels merged into one 3D point.

Each camera node publishes integer pixels (column, row) per object: camera 1's column is
their y, camera 2's their x, and both rows are a z. The merge:

- **Fixed origin** (:data:`ORIGIN_PX`): x = u2 - 392, y = u1 - 392, z = 529 - v, in
  pixels, whatever the image shows (392 and 529 were their yellow sphere's pixel in their
  frames; the yellow sphere itself is never detected).
- **z rule**: v from camera 1, unless camera 1 reports 0 (its "not seen"), then camera 2.
- **Scale**: metres = pixels x 0.04 (:data:`METRES_PER_PIXEL`) for the target and the end
  effector; the joint angles use the pixel vectors themselves.
- **Not seen**: a node reports an object it does not see as (392, 0)
  (:data:`MISSING_PX`), which the merge takes as any other pixel.
"""

from __future__ import annotations

import numpy as np

Array = np.ndarray

#: Their pixel origin (column, row), px: the base frame's x / y and z zero.
ORIGIN_PX = (392, 529)
#: What their nodes publish for an object they do not see (column, row), px.
MISSING_PX = (392, 0)
#: Their scale from pixels to metres, m/px.
METRES_PER_PIXEL = 0.04


class NoAnswer(Exception):
    """Their code would publish nothing for this frame: it crashes or never returns.

    The message says which of their steps fails and why.
    """


def merge_px(uv1: Array, uv2: Array) -> Array:
    """One object's position in their frame from its pixel in each camera, px.

    Parameters
    ----------
    uv1, uv2 : array_like, shape (2,), int px
        Its (column, row) in camera 1 and camera 2, as their nodes publish it
        (:data:`MISSING_PX` where not seen).

    Returns
    -------
    ndarray, shape (3,), float px
        (u2 - 392, u1 - 392, 529 - v) with v = v1, or v2 when v1 is 0.
    """
    v = uv2[1] if uv1[1] == 0 else uv1[1]
    return np.array([uv2[0] - ORIGIN_PX[0], uv1[0] - ORIGIN_PX[0], ORIGIN_PX[1] - v], dtype=float)


def to_metres(p_px: Array) -> Array:
    """Their metres from their pixel position (``p * 0.04``), same shape."""
    return METRES_PER_PIXEL * np.asarray(p_px, dtype=float)
