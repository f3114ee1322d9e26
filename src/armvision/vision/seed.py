"""The seed team's method, reimplemented as a baseline (SPEC section 5, report excerpt).

What they did, and what this module does the same way:

- **Colour masks in BGR** with fixed ``cv2.inRange`` bounds (no hue), dilated, and
  **moments** for blob centres; a blob with no pixels counts as hidden.
- **A fixed 0.04 m/px orthographic merge**: x from camera 2's u, y from camera 1's u,
  z from camera 1's v (camera 2's when the sphere is hidden in camera 1), all relative
  to the yellow sphere's pixel, which they took for joint 1 (the base origin). A sphere
  hidden in a camera keeps that camera's coordinate from the last frame.
- **Sphere centres taken for joints**, and angles from ``atan2`` chains: q2 and q3 from
  the blue-to-green vector, q4 from the angle between blue-to-green and green-to-red with
  the sign of their cross product along joint 4's axis.

For task 4.1 (q1 moving) the excerpt says nothing; our reading of a method in the same
spirit takes q1 from the horizontal direction of the blue-to-green vector (as if q3
were 0) and applies the q1 = 0 formulas in the frame turned by q1.
"""

from __future__ import annotations

import cv2
import numpy as np

from armvision.io import check_image
from armvision.kinematics import wrap_angle
from armvision.robot import SPHERES
from armvision.vision.estimates import JointEstimate, NoRobotError

Array = np.ndarray

#: Metres per pixel of their orthographic merge.
METRES_PER_PIXEL = 0.04
#: Their BGR bounds per sphere (lower, upper): the lit channel at least 100, the others
#: near zero (up to 5, for the few levels of specular a render adds; the original's blue
#: was (201, 4, 4)). Orange, BGR about (9, 102, 201), stays out of yellow's bounds here
#: only because its blue channel is 9 when it is bright enough to pass 100 in green.
BGR_BOUNDS = {
    "yellow": ((0, 100, 100), (5, 255, 255)),
    "blue": ((100, 0, 0), (255, 5, 5)),
    "green": ((0, 100, 0), (5, 255, 5)),
    "red": ((0, 0, 100), (5, 5, 255)),
}
_KERNEL = np.ones((5, 5), np.uint8)


def masks(image: Array) -> dict[str, Array]:
    """Their four ``cv2.inRange(image, lower, upper)`` masks, computed together.

    Every bound is "channel >= 100" or "channel <= 5" (or the trivial 0 / 255), so six
    channel thresholds combined by AND give exactly the same masks, faster.
    """
    channels = cv2.split(image)
    masks = {}
    for name, (lower, upper) in BGR_BOUNDS.items():
        mask = None
        for ch, low, high in zip(channels, lower, upper, strict=True):
            parts = []
            if low > 0:
                parts.append(cv2.threshold(ch, low - 1, 255, cv2.THRESH_BINARY)[1])
            if high < 255:
                parts.append(cv2.threshold(ch, high, 255, cv2.THRESH_BINARY_INV)[1])
            for part in parts:
                mask = part if mask is None else cv2.bitwise_and(mask, part)
        assert mask is not None
        masks[name] = mask
    return masks


def blob_centre(mask: Array) -> Array | None:
    """Centre of mass of a mask dilated as theirs (5 x 5 kernel, three times), px.

    Computed only around the mask's pixels: dilation reaches 6 px, so the result is the
    same as on the whole image. None when the mask is empty.
    """
    x, y, w, h = cv2.boundingRect(mask)
    if w == 0:
        return None
    pad = 3 * (_KERNEL.shape[0] // 2)
    x0, y0 = max(x - pad, 0), max(y - pad, 0)
    crop = mask[y0 : y + h + pad, x0 : x + w + pad]
    m = cv2.moments(cv2.dilate(crop, _KERNEL, iterations=3), binaryImage=True)
    return np.array([m["m10"] / m["m00"] + x0, m["m01"] / m["m00"] + y0])


def merge(
    uv1: list[Array | None], uv2: list[Array | None], last: Array | None
) -> tuple[Array, Array]:
    """Their orthographic merge of the four spheres' pixels into base-frame metres.

    Returns
    -------
    positions : ndarray, shape (4, 3), m
    visible : ndarray, shape (4, 2), bool
    """
    visible = np.array([[a is not None, b is not None] for a, b in zip(uv1, uv2, strict=True)])
    positions = np.zeros((4, 3)) if last is None else last.copy()
    y1, y2 = uv1[0], uv2[0]  # yellow: the origin in each view
    for i in range(4):
        a, b = uv1[i], uv2[i]
        if a is not None and y1 is not None:
            positions[i, 1] = METRES_PER_PIXEL * (a[0] - y1[0])
            positions[i, 2] = -METRES_PER_PIXEL * (a[1] - y1[1])
        if b is not None and y2 is not None:
            positions[i, 0] = METRES_PER_PIXEL * (b[0] - y2[0])
            if a is None:
                positions[i, 2] = -METRES_PER_PIXEL * (b[1] - y2[1])
    return positions, visible


def angles(blue: Array, green: Array, red: Array, *, q1_moves: bool) -> Array:
    """Their atan2 chains from (merged) sphere centres taken as joints, rad, (4,)."""
    v = green - blue
    q1 = 0.0
    if q1_moves:
        q1 = float(wrap_angle(np.arctan2(v[1], v[0]) + np.pi / 2))
        c, s = np.cos(q1), np.sin(q1)
        turn = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # Rz(-q1)
        v, blue, green, red = turn @ v, turn @ blue, turn @ green, turn @ red
    w = red - green
    q2 = np.arctan2(-v[1], v[2])
    q3 = np.arctan2(v[0], np.hypot(v[1], v[2]))
    cos4 = np.dot(v, w) / max(np.linalg.norm(v) * np.linalg.norm(w), 1e-12)
    x3 = np.array([np.cos(q3), np.sin(q2) * np.sin(q3), -np.cos(q2) * np.sin(q3)])
    q4 = np.arccos(np.clip(cos4, -1, 1)) * np.sign(np.dot(np.cross(v, w), x3))
    half = np.pi / 2
    return np.array([q1, *np.clip([q2, q3, q4], -half, half)])


class SeedJointEstimator:
    """The seed team's joint-angle method, with the estimator interface of ours.

    Parameters
    ----------
    q1_moves : bool
        Estimate q1 too (task 4.1) with our reading of their method; otherwise q1 = 0.
    """

    def __init__(self, *, q1_moves: bool = False) -> None:
        self.q1_moves = q1_moves

    def estimate(
        self, image1: Array, image2: Array, prev: JointEstimate | None = None
    ) -> JointEstimate:
        """Estimate q from the two images (BGR uint8); ``prev`` holds hidden spheres."""
        check_image(image1, "camera 1 image")
        check_image(image2, "camera 2 image")
        masks1, masks2 = masks(image1), masks(image2)
        uv1 = [blob_centre(masks1[n]) for n in SPHERES]
        uv2 = [blob_centre(masks2[n]) for n in SPHERES]
        if all(p is None for p in uv1 + uv2):
            raise NoRobotError(
                "no arm in the images: none of the four sphere colours is in either camera"
            )
        positions, visible = merge(uv1, uv2, None if prev is None else prev.spheres_base)
        q = angles(positions[1], positions[2], positions[3], q1_moves=self.q1_moves)
        return JointEstimate(
            q=q,
            ee_base=positions[3],  # their end effector by vision: the red sphere
            spheres_base=positions,
            visible=visible,
            residual_px=float("nan"),
            offset_px=np.zeros((2, 2)),
            held=np.asarray(~visible.all(axis=1)),
        )
