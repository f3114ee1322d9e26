"""A joint-estimator plug-in in one short file: colour centroids and the pinhole model.

Each moving marker sphere (blue, green, red) is found by its hue in both images, its
centroid triangulated with the calibrated cameras, and q fitted to those 3D points by a
few Gauss-Newton steps on the arm's sphere kinematics, starting from the previous answer.
Run it beside armvision's own estimator and the seed team's::

    armvision run --tasks 2.1,4.1 --method centroids=examples/centroid_joints.py:CentroidJoints
"""

import cv2
import numpy as np

from armvision import kinematics
from armvision.camera import CAMERAS, triangulate
from armvision.robot import BASE_IN_WORLD, make_arm

#: OpenCV hue windows (0-180) of the blue, green and red spheres (SPHERES order 1..3).
HUES = ((110, 130), (50, 70), (0, 6))


class CentroidJoints:
    """``estimate(image1, image2, prev)`` -> the four joint angles, rad."""

    def __init__(self) -> None:
        self.arm = make_arm()

    def centroids(self, image: np.ndarray) -> list:
        """Each sphere's mask centroid (u, v), px, or None where it is not seen."""
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        out = []
        for low, high in HUES:
            mask = cv2.inRange(hsv, (low, 120, 40), (high, 255, 255))
            m = cv2.moments(mask, binaryImage=True)
            out.append((m["m10"] / m["m00"], m["m01"] / m["m00"]) if m["m00"] > 20 else None)
        return out

    def estimate(self, image1, image2, prev=None):
        """q from camera 1's and camera 2's BGR images; ``prev``: the last answer."""
        q = np.zeros(4) if prev is None else np.array(prev, dtype=float)
        found = [self.centroids(image1), self.centroids(image2)]
        seen = [k for k in range(3) if found[0][k] is not None and found[1][k] is not None]
        if not seen:
            return q  # nothing to go on: keep the last answer
        uvs = tuple(np.array([view[k] for k in seen]) for view in found)
        points = triangulate(CAMERAS, uvs).p_world - BASE_IN_WORLD  # base frame, m
        rows = [k + 1 for k in seen]  # blue, green, red among the four spheres
        for _ in range(8):
            centres, jacobians = kinematics.sphere_jacobians(self.arm, q)
            r = (points - centres[rows]).ravel()
            J = jacobians[rows].reshape(-1, 4)
            q = q + np.linalg.solve(J.T @ J + 1e-3 * np.eye(4), J.T @ r)
            q = np.clip(q, self.arm.lower_array, self.arm.upper_array)
        return q
