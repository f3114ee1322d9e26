"""Their joint angles (``image1.py`` / ``image2.py`` and ``state_estimation.py``).

Per camera (their ``detect_red``, ``detect_green``, ``detect_blue``):

1. **Mask**: ``cv2.inRange`` on the BGR image, the sphere's channel in [100, 255] and
   the other two exactly 0 (:data:`SPHERE_BGR`); the yellow sphere is not looked for.
2. **Centre**: the mask dilated three times with a 5 x 5 kernel, its moments' centre
   truncated to whole pixels; an empty mask is "not seen", (392, 0).
3. **One message per camera**: the same callback also detects the target
   (:func:`~armvision.vision.baseline.targets.detect_target`); where that crashes or
   hangs, the camera publishes nothing, so the frame has no joint angles either
   (:class:`~armvision.vision.baseline.merge.NoAnswer`).

Then their merge (:mod:`~armvision.vision.baseline.merge`: fixed origin (392, 529), z from
camera 1 unless it reports 0, angles from the pixel vectors) and their angles
(:func:`joint_angles`). Their code has no q1 (their part 4 was the black arm): q1 is
taken as 0, or as the caller fixes it, and their rules are applied in the frame turned
by it.
"""

from __future__ import annotations

import cv2
import numpy as np

from armvision.io import check_image
from armvision.vision.baseline.merge import (
    MISSING_PX,
    NoAnswer,
    merge_px,
    to_metres,
)
from armvision.vision.baseline.targets import detect_target
from armvision.vision.estimates import JointEstimate, NoRobotError

Array = np.ndarray

#: Their ``cv2.inRange`` bounds per sphere on the BGR image (lower, upper).
SPHERE_BGR = {
    "blue": ((100, 0, 0), (255, 0, 0)),
    "green": ((0, 100, 0), (0, 255, 0)),
    "red": ((0, 0, 100), (0, 0, 255)),
}
_KERNEL = np.ones((5, 5), np.uint8)
_DILATIONS = 3


def detect_sphere(image: Array, colour: str) -> tuple[int, int]:
    """A sphere's pixel (column, row) in one image by their rules 1-2 (module doc).

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8, BGR
    colour : {"blue", "green", "red"}

    Returns
    -------
    tuple of int
        Whole pixels; :data:`~armvision.vision.baseline.merge.MISSING_PX` when not seen.
    """
    lower, upper = SPHERE_BGR[colour]
    mask = cv2.inRange(image, lower, upper)
    x, y, w, h = cv2.boundingRect(mask)
    if w == 0:
        return MISSING_PX
    # Dilation reaches 6 px: a crop that wide around the mask's pixels has the same
    # moments as the whole image, for a fraction of the work.
    pad = _DILATIONS * (_KERNEL.shape[0] // 2)
    x0, y0 = max(x - pad, 0), max(y - pad, 0)
    grown = cv2.dilate(mask[y0 : y + h + pad, x0 : x + w + pad], _KERNEL, iterations=_DILATIONS)
    m = cv2.moments(grown)
    return int(m["m10"] / m["m00"]) + x0, int(m["m01"] / m["m00"]) + y0


def joint_angles(blue: Array, green: Array, red: Array) -> Array:
    """q2, q3, q4 from the three spheres' merged positions, by their rules, rad, (3,).

    In their frame (x, y, z; any common scale), with d = green - blue, w = red - green:

    - **q2** = atan2(|d_y|, hypot(d_x, d_z)), negative when green's y exceeds blue's;
    - **q3** = atan2(|d_x|, hypot(d_y, d_z)), negative when green's x is below blue's;
    - **q4** = arccos(d . w / (|d| |w|)), its sign flipped when q2 < 0 and
      red_z - blue_z < (s2 / s1)(green_z - blue_z), or when q2 > 0 and
      red_z - blue_z > (s2 / s1)(green_z - blue_z), where s1 and s2 are the horizontal
      lengths of green - blue and red - blue.

    Not clipped (their code does not clip). NaN where their arccos gets 0/0 or a cosine
    rounded past 1.
    """
    blue, green, red = (np.asarray(p, dtype=float) for p in (blue, green, red))
    d, w = green - blue, red - green
    q2 = np.arctan2(abs(d[1]), np.hypot(d[0], d[2]))
    if green[1] > blue[1]:
        q2 = -q2
    q3 = np.arctan2(abs(d[0]), np.hypot(d[1], d[2]))
    if green[0] < blue[0]:
        q3 = -q3
    with np.errstate(divide="ignore", invalid="ignore"):
        q4 = np.arccos(np.dot(d, w) / (np.linalg.norm(d) * np.linalg.norm(w)))
        s1 = np.hypot(d[0], d[1])
        s2 = np.hypot(red[0] - blue[0], red[1] - blue[1])
        # The height red would have on the line blue-green at red's horizontal distance.
        on_line = (s2 / s1) * (green[2] - blue[2]) if q2 != 0 else 0.0
    rise = red[2] - blue[2]
    if (q2 < 0 and rise < on_line) or (q2 > 0 and rise > on_line):
        q4 = -q4
    return np.array([q2, q3, q4])


def _turn(q1: float, points: Array) -> Array:
    """Points (N, 3) seen in the frame turned by q1 about z: Rz(-q1) p."""
    if q1 == 0.0:
        return points
    c, s = np.cos(q1), np.sin(q1)
    return points @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class SeedJointEstimator:
    """Their joint-angle method with the estimator interface of ours (module doc).

    Parameters
    ----------
    fixed_q1 : float, rad
        q1, which their method does not estimate: 0 in their tasks (2.1, and 4.1 where
        it is wrong). Their rules are applied in the frame turned by it.
    with_target_detection : bool
        Run their target detection in each camera's message, as their nodes do, so a
        frame where it crashes or hangs has no answer (the default, for the tasks).
        False leaves it out: for frames without targets (benchmarks), on which their
        nodes would crash every time.
    """

    def __init__(self, *, fixed_q1: float = 0.0, with_target_detection: bool = True) -> None:
        if not np.isfinite(fixed_q1):
            raise ValueError(f"fixed_q1 must be finite, got {fixed_q1}")
        self.fixed_q1 = float(fixed_q1)
        self.with_target_detection = with_target_detection

    def camera_pixels(self, image: Array) -> Array:
        """One camera node's message: blue, green, red pixels, (3, 2) int.

        Raises
        ------
        NoAnswer
            The node's target detection crashes or hangs on this image.
        """
        spheres = [detect_sphere(image, colour) for colour in ("blue", "green", "red")]
        if self.with_target_detection:
            detect_target(image)  # the same callback: if it fails, nothing is published
        return np.array(spheres)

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
            Neither image has a pixel of any of their three sphere colours.
        NoAnswer
            Their nodes would publish nothing for this frame (see the module doc), or
            their angles come out NaN.
        """
        check_image(image1, "camera 1 image")
        check_image(image2, "camera 2 image")
        px1, px2 = self.camera_pixels(image1), self.camera_pixels(image2)
        missing = np.array(MISSING_PX)
        seen = np.column_stack([(px1 != missing).any(axis=1), (px2 != missing).any(axis=1)])
        if not seen.any():
            raise NoRobotError(
                "no arm in the images: none of their blue, green or red masks has a pixel "
                "in either camera"
            )
        merged = np.array([merge_px(a, b) for a, b in zip(px1, px2, strict=True)])  # px
        blue, green, red = _turn(self.fixed_q1, merged)
        q = np.array([self.fixed_q1, *joint_angles(blue, green, red)])
        if not np.isfinite(q).all():
            raise NoAnswer("their joint 4 angle is NaN (arccos of 0/0 or of a cosine past 1)")
        spheres = np.vstack([np.zeros(3), to_metres(merged)])  # yellow: their origin
        return JointEstimate(
            q=q,
            ee_base=spheres[3],  # their end effector by vision: the red sphere
            spheres_base=spheres,
            visible=np.vstack([np.zeros((1, 2), bool), seen]),
            residual_px=float("nan"),
            offset_px=np.zeros((2, 2)),
            held=np.zeros(4, bool),
        )
