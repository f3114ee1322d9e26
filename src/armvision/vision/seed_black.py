"""The seed team's method for the black arm (task 4.3), reimplemented as a baseline.

What they did (SPEC section 5, report excerpt section 4.3), and what this module does
the same way:

- **A black mask** with ``cv2.inRange`` on the BGR image. The excerpt gives no bounds; a
  public implementation of the same method uses (0, 0, 0) to (180, 255, 50), which keeps
  the arm (and the targets' and base's darkest pixels) and drops the sky and ground.
- **Circles** from ``cv2.HoughCircles(mask, HOUGH_GRADIENT, dp=0.9, minDist=0.8,
  maxRadius=17, param1=100, param2=6)``: many, most of them on the links.
- **Distance filtering around the fixed yellow and blue positions**: q1 = 0 in the task,
  so the yellow and blue spheres stay where they are; circles closer than 45 px to either
  are dropped, the radius shrinking by 5 px until two circles are left. Their fixed
  positions were pixels measured in their frames; here they are the nominal camera
  model's images of the two spheres at q = 0.
- **Assignment**: of the circles left, the nearest to the blue position is green and the
  farthest is red; one circle stands for both; with none, both fall back to the blue
  position (as theirs did).
- Then the colour method's **0.04 m/px orthographic merge** and **atan2 angle chains**
  (:func:`armvision.vision.seed.merge`, :func:`~armvision.vision.seed.angles`).
"""

from __future__ import annotations

import cv2
import numpy as np

from armvision import camera as cam_mod
from armvision import kinematics
from armvision.camera import CAMERAS, Camera
from armvision.io import check_image
from armvision.robot import BASE_IN_WORLD, make_arm
from armvision.vision.estimates import JointEstimate, NoRobotError
from armvision.vision.seed import angles, merge

Array = np.ndarray

#: Their ``cv2.inRange`` bounds for black, BGR (lower, upper).
BLACK_BOUNDS = ((0, 0, 0), (180, 255, 50))
#: Their ``cv2.HoughCircles`` parameters (SPEC section 5).
HOUGH = {"dp": 0.9, "minDist": 0.8, "maxRadius": 17, "param1": 100, "param2": 6}
#: Circles nearer than this to the fixed yellow or blue position are dropped at first, px.
START_RADIUS_PX = 45
#: ... and the radius shrinks by this until two circles are left, px.
RADIUS_STEP_PX = 5


def black_mask(image: Array) -> Array:
    """Their ``cv2.inRange(image, (0, 0, 0), (180, 255, 50))``, uint8 0/255."""
    return cv2.inRange(image, BLACK_BOUNDS[0], BLACK_BOUNDS[1])


def circles(mask: Array) -> Array:
    """``cv2.HoughCircles`` on the mask with their parameters: (N, 3) of u, v, radius."""
    found = cv2.HoughCircles(
        mask,
        cv2.HOUGH_GRADIENT,
        dp=HOUGH["dp"],
        minDist=HOUGH["minDist"],
        param1=HOUGH["param1"],
        param2=HOUGH["param2"],
        maxRadius=int(HOUGH["maxRadius"]),
    )
    return np.zeros((0, 3)) if found is None else found[0].astype(float)


def assign(found: Array, yellow: Array, blue: Array) -> tuple[Array, Array, bool]:
    """Green and red centres from the circles, as they did; whether any was found.

    Parameters
    ----------
    found : ndarray, shape (N, 3)
        Circles (u, v, radius), px.
    yellow, blue : ndarray, shape (2,)
        The fixed positions of the yellow and blue spheres, px.
    """
    if len(found) == 0:
        return blue.copy(), blue.copy(), False
    centres = found[:, :2]
    if len(found) == 1:
        return centres[0].copy(), centres[0].copy(), True
    to_blue = np.linalg.norm(centres - blue, axis=1)
    to_yellow = np.linalg.norm(centres - yellow, axis=1)
    radius = START_RADIUS_PX
    while True:
        kept = (to_blue >= radius) & (to_yellow >= radius)
        if np.count_nonzero(kept) >= 2:
            break
        radius -= RADIUS_STEP_PX
    left, distance = centres[kept], to_blue[kept]
    return left[np.argmin(distance)].copy(), left[np.argmax(distance)].copy(), True


class SeedBlackEstimator:
    """The seed team's black-arm method with the estimator interface of ours.

    q1 is 0 by construction (their method assumes the yellow and blue spheres fixed).

    Parameters
    ----------
    cameras : tuple of Camera
        The camera models their fixed yellow and blue positions are taken from.
    """

    def __init__(self, cameras: tuple[Camera, ...] = CAMERAS) -> None:
        arm = make_arm("black")
        centres = kinematics.sphere_centres(arm, np.zeros(4)) + BASE_IN_WORLD
        self.fixed = [
            (
                cam_mod.project_sphere(cam, centres[0], arm.spheres[0].radius)[0],
                cam_mod.project_sphere(cam, centres[1], arm.spheres[1].radius)[0],
            )
            for cam in cameras
        ]

    def estimate(
        self, image1: Array, image2: Array, prev: JointEstimate | None = None
    ) -> JointEstimate:
        """Estimate q from the two images (BGR uint8); ``prev`` is not used by them.

        Raises
        ------
        NoRobotError
            Neither image has a black pixel.
        """
        check_image(image1, "camera 1 image")
        check_image(image2, "camera 2 image")
        uvs: list[list[Array | None]] = []
        found_any = np.zeros(2, bool)
        dark_any = False
        for c, image in enumerate((image1, image2)):
            mask = black_mask(image)
            dark_any |= bool(mask.any())
            yellow, blue = self.fixed[c]
            green, red, found_any[c] = assign(circles(mask), yellow, blue)
            uvs.append([yellow, blue, green, red])
        if not dark_any:
            raise NoRobotError("no arm in the images: no black pixel in either camera")
        positions, _ = merge(uvs[0], uvs[1], None)
        q = angles(positions[1], positions[2], positions[3], q1_moves=False)
        visible = np.ones((4, 2), bool)
        visible[2:] = found_any[None]
        return JointEstimate(
            q=q,
            ee_base=positions[3],  # their end effector by vision: the red sphere
            spheres_base=positions,
            visible=visible,
            residual_px=float("nan"),
            offset_px=np.zeros((2, 2)),
            held=np.zeros(4, bool),
        )
