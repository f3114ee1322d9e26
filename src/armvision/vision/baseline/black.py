"""Their black-arm method (``image1_Q4.3.py`` / ``image2_Q4.3.py``), task 4.3.

Per camera (their ``detect_black``):

1. **Mask**: ``cv2.inRange`` on the BGR image from (0, 0, 0) to (180, 255, 50).
2. **Circles**: ``cv2.HoughCircles(mask, HOUGH_GRADIENT, dp=0.9, minDist=0.8,
   maxRadius=17, param1=100, param2=6)``, centres rounded to whole pixels. With no
   circle at all their rounding of ``None`` raises: no answer.
3. **Fixed yellow and blue** (q1 = 0 in the task): their pixels (:data:`FIXED_PX`,
   measured in their frames: blue (399, 472) in camera 1 and (396, 471) in camera 2,
   yellow (399, 529) in both). Circles closer than 45 px to either are dropped, the
   radius shrinking by 5 px until at least two are left.
4. **Assignment**: of those left, the nearest to the fixed blue is green, the farthest
   red (the first such on a tie); a single circle stands for both.
5. The node publishes red, green and the fixed blue, with its target detection
   (:func:`~armvision.vision.baseline.targets.detect_target`; its crash or hang drops
   the frame), and their ``state_estimation.py`` merges and turns them into angles as
   for the colour arm (:mod:`~armvision.vision.baseline.joints`).
"""

from __future__ import annotations

import cv2
import numpy as np

from armvision.io import check_image
from armvision.vision.baseline.joints import joint_angles
from armvision.vision.baseline.merge import NoAnswer, merge_px, to_metres
from armvision.vision.baseline.targets import detect_target
from armvision.vision.estimates import JointEstimate, NoRobotError

Array = np.ndarray

#: Their black ``cv2.inRange`` bounds on the BGR image (lower, upper).
BLACK_BGR = ((0, 0, 0), (180, 255, 50))
#: Their ``cv2.HoughCircles`` parameters.
HOUGH = {"dp": 0.9, "minDist": 0.8, "maxRadius": 17, "param1": 100, "param2": 6}
#: Their fixed (yellow, blue) pixels per camera (column, row), px.
FIXED_PX = (((399, 529), (399, 472)), ((399, 529), (396, 471)))
#: Circles nearer than this to the fixed yellow or blue are dropped at first, px ...
START_RADIUS_PX = 45
#: ... and the radius shrinks by this until two circles are left, px.
RADIUS_STEP_PX = 5


def black_mask(image: Array) -> Array:
    """Their black mask, uint8 0 / 255, the image's shape without channels."""
    return cv2.inRange(image, BLACK_BGR[0], BLACK_BGR[1])


def circles(mask: Array) -> Array:
    """Their Hough circles' centres rounded as they round them, (N, 2) int16.

    Raises
    ------
    NoAnswer
        No circle at all (their rounding of ``None`` raises a TypeError).
    """
    found = cv2.HoughCircles(
        mask,
        cv2.HOUGH_GRADIENT,
        dp=HOUGH["dp"],
        minDist=HOUGH["minDist"],
        param1=HOUGH["param1"],
        param2=HOUGH["param2"],
        maxRadius=int(HOUGH["maxRadius"]),
    )
    if found is None:
        raise NoAnswer("no Hough circle in a view: their rounding of None raises")
    return np.rint(found[0, :, :2]).astype(np.int16)


def assign(centres: Array, yellow: Array, blue: Array) -> tuple[Array, Array]:
    """Red and green pixels from the circle centres, by their rules 3-4 (module doc).

    Parameters
    ----------
    centres : ndarray, shape (N, 2), N >= 1, px
    yellow, blue : array_like, shape (2,), px
        Their fixed pixels of the two spheres in this camera.

    Returns
    -------
    red, green : ndarray, shape (2,), px
    """
    if len(centres) == 1:
        return centres[0].copy(), centres[0].copy()
    c = centres.astype(float)
    to_blue = np.linalg.norm(c - np.asarray(blue, float), axis=1)
    to_yellow = np.linalg.norm(c - np.asarray(yellow, float), axis=1)
    radius = START_RADIUS_PX
    while True:
        kept = (to_blue >= radius) & (to_yellow >= radius)
        radius -= RADIUS_STEP_PX
        if np.count_nonzero(kept) >= 2:
            break
    left, distance = centres[kept], to_blue[kept]
    return left[np.argmax(distance)].copy(), left[np.argmin(distance)].copy()


class SeedBlackEstimator:
    """Their black-arm method with the estimator interface of ours (module doc).

    q1 is 0 by construction (their yellow and blue pixels are fixed).

    Parameters
    ----------
    with_target_detection : bool
        As :class:`~armvision.vision.baseline.joints.SeedJointEstimator`'s: their target
        detection in each camera's message (default), or left out for frames without
        targets.
    """

    def __init__(self, *, with_target_detection: bool = True) -> None:
        self.with_target_detection = with_target_detection

    def camera_pixels(self, image: Array, camera: int) -> Array:
        """One camera node's message: blue, green, red pixels, (3, 2) int.

        Raises
        ------
        NoAnswer
            No Hough circle, or the node's target detection crashes or hangs.
        """
        yellow, blue = FIXED_PX[camera]
        red, green = assign(circles(black_mask(image)), np.array(yellow), np.array(blue))
        if self.with_target_detection:
            detect_target(image)  # the same callback: if it fails, nothing is published
        return np.array([blue, green, red], dtype=int)

    def estimate(
        self,
        image1: Array,
        image2: Array,
        prev: JointEstimate | None = None,
        *,
        stamps: object = None,
    ) -> JointEstimate:
        """Their q from the two images (BGR uint8).

        ``prev`` and ``stamps`` are not used (their code has no memory and no clock).

        Raises
        ------
        NoRobotError
            Neither image has a black pixel.
        NoAnswer
            Their nodes would publish nothing for this frame, or their angles are NaN.
        """
        check_image(image1, "camera 1 image")
        check_image(image2, "camera 2 image")
        if not (black_mask(image1).any() or black_mask(image2).any()):
            raise NoRobotError("no arm in the images: no black pixel in either camera")
        px1, px2 = self.camera_pixels(image1, 0), self.camera_pixels(image2, 1)
        merged = np.array([merge_px(a, b) for a, b in zip(px1, px2, strict=True)])
        q = np.array([0.0, *joint_angles(*merged)])
        if not np.isfinite(q).all():
            raise NoAnswer("their joint 4 angle is NaN (arccos of 0/0 or of a cosine past 1)")
        spheres = np.vstack([np.zeros(3), to_metres(merged)])
        return JointEstimate(
            q=q,
            ee_base=spheres[3],
            spheres_base=spheres,
            visible=np.ones((4, 2), bool),
            residual_px=float("nan"),
            offset_px=np.zeros((2, 2)),
            held=np.zeros(4, bool),
        )
