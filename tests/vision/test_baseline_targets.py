"""The seed team's target detection (their image1.py / image2.py ``detect_target``).

Each frame is drawn for one of their rules and its answer worked out by hand.
"""

import numpy as np
import pytest
from _frames import frame

from armvision.vision.baseline.merge import MISSING_PX, NoAnswer
from armvision.vision.baseline.targets import SeedTargetDetector, detect_target


def near(a, b, px=1):
    return max(abs(a[0] - b[0]), abs(a[1] - b[1])) <= px


def test_two_contours_the_one_with_most_points_is_the_target():
    # Rule "two or more contours: the longest, the centre of its enclosing circle".
    image = frame([("orange", (600, 150), 10)], [("orange", 650, 140, 660, 170)])
    assert near(detect_target(image), (600, 150))
    # The box has only 4 points however big it is; the small disc still wins.
    image = frame([("orange", (300, 200), 6)], [("orange", 400, 100, 460, 300)])
    assert near(detect_target(image), (300, 200))


def test_one_small_contour_is_not_seen():
    # Rule "one contour of fewer than 15 points": a square has 4.
    image = frame(boxes=[("orange", 500, 100, 540, 140)])
    assert detect_target(image) == MISSING_PX


def test_no_orange_crashes_their_code():
    # Rule "no contour": their contours[0] raises.
    with pytest.raises(NoAnswer, match="no orange"):
        detect_target(frame())


def test_merged_blob_eroded_until_two():
    # Rule "one larger contour: erode until two": two discs joined by a 2 px bridge
    # come apart after one erosion; the bigger is the target.
    image = frame([("orange", (300, 200), 14), ("orange", (340, 200), 9)])
    image[199:201, 300:340] = (8, 100, 200)
    assert near(detect_target(image), (300, 200))


def test_erosion_that_never_splits_is_no_answer():
    # Rule "their loop never ends": a disc touching a thin bar; the bar erodes away
    # before the two come apart, and the disc goes on eroding to nothing.
    image = frame([("orange", (300, 200), 12)], [("orange", 311, 196, 360, 199)])
    with pytest.raises(NoAnswer, match="never ends"):
        detect_target(image)


def test_detector_merges_as_their_state_estimation():
    # Camera 1 sees the target at (600, 150), camera 2 at (500, 170): their merge is
    # ((500 - 392), (600 - 392), (529 - 150)) * 0.04 m (z from camera 1), box None.
    one = frame([("orange", (600, 150), 10)], [("orange", 650, 140, 660, 170)])
    two = frame([("orange", (500, 170), 10)], [("orange", 700, 140, 710, 170)])
    estimate = SeedTargetDetector().estimate(one, two)
    np.testing.assert_allclose(
        estimate.target_base, 0.04 * np.array([500 - 392, 600 - 392, 529 - 150]), atol=0.041
    )
    assert estimate.box_base is None and estimate.target_seen.all()
    # Not seen in camera 1 (392, 0): y is 0 and z comes from camera 2.
    small = frame(boxes=[("orange", 500, 100, 540, 140)])
    estimate = SeedTargetDetector().estimate(small, two)
    np.testing.assert_allclose(
        estimate.target_base, 0.04 * np.array([500 - 392, 0, 529 - 170]), atol=0.041
    )
    assert estimate.target_seen.tolist() == [False, True]
