"""Old import path of the seed team's black-arm baseline: see :mod:`armvision.vision.baseline`."""

from armvision.vision.baseline.black import (
    HOUGH,
    RADIUS_STEP_PX,
    START_RADIUS_PX,
    SeedBlackEstimator,
    assign,
    black_mask,
    circles,
)

__all__ = [
    "HOUGH",
    "RADIUS_STEP_PX",
    "START_RADIUS_PX",
    "SeedBlackEstimator",
    "assign",
    "black_mask",
    "circles",
]
