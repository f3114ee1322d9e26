"""The seed team's black-arm method (their image1_Q4.3.py / image2_Q4.3.py), by hand."""

import numpy as np
import pytest
from _frames import frame

from armvision.sim import World
from armvision.vision.baseline.black import (
    FIXED_PX,
    SeedBlackEstimator,
    assign,
    black_mask,
    circles,
)
from armvision.vision.baseline.merge import NoAnswer

YELLOW, BLUE = np.array(FIXED_PX[0][0]), np.array(FIXED_PX[0][1])  # camera 1's


def test_circles_near_yellow_or_blue_are_dropped_then_nearest_green_farthest_red():
    # Rule "closer than 45 px to the fixed yellow (399, 529) or blue (399, 472): dropped".
    centres = np.array([[399, 500], [420, 470], [400, 380], [405, 300], [399, 340]], np.int16)
    red, green = assign(centres, YELLOW, BLUE)
    # Left: (400, 380) 92 px from blue, (405, 300) 172 px, (399, 340) 132 px.
    assert green.tolist() == [400, 380] and red.tolist() == [405, 300]


def test_radius_shrinks_by_5_until_two_are_left():
    # Rule "the radius shrinks by 5 px": at 45 and 40 px only one circle is left; at 35
    # px (399, 437), 35 px from blue, joins it.
    centres = np.array([[399, 437], [399, 300], [400, 470]], np.int16)
    red, green = assign(centres, YELLOW, BLUE)
    assert green.tolist() == [399, 437] and red.tolist() == [399, 300]


def test_one_circle_stands_for_both_and_none_is_no_answer():
    red, green = assign(np.array([[410, 350]], np.int16), YELLOW, BLUE)
    assert red.tolist() == green.tolist() == [410, 350]
    # Rule "no circle at all": their rounding of None raises.
    with pytest.raises(NoAnswer, match="Hough"):
        circles(black_mask(frame()))


def test_estimator_runs_on_a_render_of_the_black_arm():
    with World("black", targets=True) as w:
        q = np.array([0.0, 0.4, 0.3, 0.2])
        w.set_time(2.0)
        w.set_q(q)
        estimate = SeedBlackEstimator().estimate(*w.render())
    assert estimate.q[0] == 0.0 and np.isfinite(estimate.q).all()
    np.testing.assert_array_equal(estimate.spheres_base[0], np.zeros(3))  # their origin


def test_old_import_path_still_works():
    from armvision.vision.seed_black import SeedBlackEstimator as Old

    assert Old is SeedBlackEstimator
