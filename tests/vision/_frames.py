"""Hand-made camera frames for the baseline's tests: discs of exact colours on grey."""

import cv2
import numpy as np

GREY = (178, 178, 178)
BGR = {
    "blue": (200, 0, 0),
    "green": (0, 180, 0),
    "red": (0, 0, 160),
    "orange": (8, 100, 200),
    "black": (20, 20, 20),
}


def frame(discs=(), boxes=(), radius=8):
    """An 800 x 800 BGR frame of ``discs`` (colour, (u, v)[, r]) and ``boxes`` (colour, corners)."""
    image = np.full((800, 800, 3), GREY, np.uint8)
    for disc in discs:
        colour, centre = disc[0], disc[1]
        r = disc[2] if len(disc) > 2 else radius
        cv2.circle(image, tuple(int(c) for c in centre), r, BGR[colour], -1)
    for colour, u0, v0, u1, v1 in boxes:
        cv2.rectangle(image, (u0, v0), (u1, v1), BGR[colour], -1)
    return image


#: The target sphere and the box apart (two contours): the sphere's centre is (600, 150).
TARGETS_APART = {"discs": [("orange", (600, 150), 10)], "boxes": [("orange", 650, 140, 660, 160)]}


def arm_frame(blue=None, green=None, red=None, targets=TARGETS_APART):
    """A frame with the three moving spheres where given (None: not drawn) and the targets."""
    discs = [(c, p) for c, p in (("blue", blue), ("green", green), ("red", red)) if p is not None]
    return frame(discs + list(targets["discs"]), targets["boxes"])
