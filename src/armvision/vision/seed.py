"""Old import path of the seed team's joint-angle baseline: see :mod:`armvision.vision.baseline`."""

from armvision.vision.baseline.joints import SeedJointEstimator, detect_sphere, joint_angles
from armvision.vision.baseline.merge import METRES_PER_PIXEL, NoAnswer

__all__ = ["METRES_PER_PIXEL", "NoAnswer", "SeedJointEstimator", "detect_sphere", "joint_angles"]
