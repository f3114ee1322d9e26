"""Their target detection (``image1.py`` / ``image2.py``, ``detect_target``), per camera.

The rules, in their order:

1. **Mask**: ``cv2.inRange`` on the BGR image (not HSV) with B in [5, 11], G and R in
   [50, 255] (:data:`ORANGE_BGR`).
2. **Contours**: every contour of the mask, holes included (``RETR_TREE``), points
   compressed (``CHAIN_APPROX_SIMPLE``).
3. **Two or more contours**: the target is the contour with the most points (a circle
   needs many, a box's straight edges few; the first such on a tie), its centre the
   centre of its least enclosing circle, truncated to whole pixels.
4. **No contour**: their code indexes the first contour of an empty list and crashes
   (:class:`~armvision.vision.baseline.merge.NoAnswer`).
5. **One contour of fewer than 15 points**: not seen, (392, 0).
6. **One larger contour** (the sphere and the box merged): erode the mask with a 3 x 3
   kernel, once more each time, until exactly two contours are left, then rule 3 on
   them. When erosion empties the mask without ever leaving exactly two (the thinner
   box can vanish before the two come apart) their loop never ends: no answer here.

The box is never detected: their code has no box.
"""

from __future__ import annotations

import cv2
import numpy as np

from armvision.io import check_image
from armvision.vision.baseline.merge import MISSING_PX, NoAnswer, merge_px, to_metres
from armvision.vision.estimates import TargetEstimate

Array = np.ndarray

#: Their ``cv2.inRange`` bounds of orange on the BGR image (lower, upper).
ORANGE_BGR = ((5, 50, 50), (11, 255, 255))
#: A single contour with fewer points than this is "not seen".
MIN_CONTOUR_POINTS = 15
_KERNEL = np.ones((3, 3), np.uint8)


def _contours(mask: Array) -> list[Array]:
    found, _ = cv2.findContours(mask, cv2.RETR_TREE, cv2.CHAIN_APPROX_SIMPLE)
    return list(found)


def _centre_of_longest(contours: list[Array]) -> tuple[int, int]:
    longest = contours[int(np.argmax([len(c) for c in contours]))]
    (u, v), _ = cv2.minEnclosingCircle(longest)
    return int(u), int(v)


def detect_target(image: Array) -> tuple[int, int]:
    """The target's pixel (column, row) in one camera image, by their rules (module doc).

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8, BGR

    Returns
    -------
    tuple of int
        Whole pixels; :data:`~armvision.vision.baseline.merge.MISSING_PX` when not seen.

    Raises
    ------
    NoAnswer
        Where their code crashes (no orange at all) or loops forever (erosion empties the
        mask before it splits in two).
    """
    mask = cv2.inRange(image, ORANGE_BGR[0], ORANGE_BGR[1])
    contours = _contours(mask)
    if len(contours) >= 2:
        return _centre_of_longest(contours)
    if not contours:
        raise NoAnswer("no orange contour in a view: their detect_target indexes an empty list")
    if len(contours[0]) < MIN_CONTOUR_POINTS:
        return MISSING_PX
    eroded = mask
    while True:
        shrunk = cv2.erode(eroded, _KERNEL)
        if np.array_equal(shrunk, eroded):
            raise NoAnswer(
                "the orange blob erodes away before it splits in two: their "
                "detect_target's erosion loop never ends"
            )
        eroded = shrunk
        contours = _contours(eroded)
        if len(contours) == 2:
            return _centre_of_longest(contours)


class SeedTargetDetector:
    """Their target method, with the detector interface of ours.

    Each camera's :func:`detect_target`, then their merge
    (:func:`~armvision.vision.baseline.merge.merge_px`, 0.04 m/px). No memory: each frame
    stands alone, as in their nodes. ``target_seen`` is whether a view's detection found
    it (not their (392, 0)); the box is never found.
    """

    def estimate(
        self,
        image1: Array,
        image2: Array,
        prev: TargetEstimate | None = None,
        *,
        stamps: object = None,
    ) -> TargetEstimate:
        """Their estimate from the two images (BGR uint8).

        ``prev`` and ``stamps`` are not used (their code has no memory and no clock).

        Raises
        ------
        NoAnswer
            Their detection would crash or hang on either image.
        """
        check_image(image1, "camera 1 image")
        check_image(image2, "camera 2 image")
        uv1, uv2 = detect_target(image1), detect_target(image2)
        seen = np.array([uv1 != MISSING_PX, uv2 != MISSING_PX])
        return TargetEstimate(
            target_base=to_metres(merge_px(np.array(uv1), np.array(uv2))),
            box_base=None,
            target_seen=seen,
            box_seen=np.zeros(2, bool),
        )
