import cv2
import numpy as np
import pytest

from armvision.sim import World
from armvision.vision.joints import NoRobotError
from armvision.vision.seed_black import (
    BLACK_BOUNDS,
    HOUGH,
    SeedBlackEstimator,
    assign,
    black_mask,
    circles,
)

YELLOW, BLUE = np.array([400.0, 540.0]), np.array([400.0, 470.0])


def test_their_parameters():
    assert HOUGH == {"dp": 0.9, "minDist": 0.8, "maxRadius": 17, "param1": 100, "param2": 6}
    assert BLACK_BOUNDS == ((0, 0, 0), (180, 255, 50))


def test_circles_near_the_fixed_spheres_are_dropped_then_nearest_and_farthest():
    found = np.array(
        [
            [402, 545, 10],  # on yellow
            [398, 475, 12],  # on blue
            [420, 380, 6],  # green: the nearest to blue of the rest
            [450, 300, 5],  # red: the farthest
            [430, 350, 5],
        ],
        float,
    )
    green, red, any_found = assign(found, YELLOW, BLUE)
    assert any_found
    np.testing.assert_array_equal(green, [420, 380])
    np.testing.assert_array_equal(red, [450, 300])


def test_the_radius_shrinks_until_two_circles_are_left():
    # Both within 45 px of blue: at 45 and 40 px fewer than two are left, at 35 both.
    found = np.array([[400, 430, 5], [400, 434, 5]], float)  # 40 and 36 px from blue
    green, red, _ = assign(found, YELLOW, BLUE)
    np.testing.assert_array_equal(green, [400, 434])
    np.testing.assert_array_equal(red, [400, 430])


def test_one_circle_stands_for_both_and_none_falls_back_to_blue():
    green, red, found = assign(np.array([[300.0, 300.0, 5.0]]), YELLOW, BLUE)
    assert found and np.array_equal(green, red) and np.array_equal(green, [300, 300])
    green, red, found = assign(np.zeros((0, 3)), YELLOW, BLUE)
    assert not found and np.array_equal(green, BLUE) and np.array_equal(red, BLUE)


def test_the_estimator_runs_on_a_render_roughly_as_theirs_did():
    q = np.array([0.0, 0.5, 0.4, 0.3])
    with World("black") as w:
        w.set_time(10.0)
        w.set_q(q)
        images = w.render()
    mask = black_mask(images[0])
    assert np.array_equal(mask, cv2.inRange(images[0], *BLACK_BOUNDS))
    assert len(circles(mask)) > 2  # many circles, most of them on the links
    estimate = SeedBlackEstimator().estimate(*images)
    assert estimate.q[0] == 0.0 and estimate.visible.shape == (4, 2)
    assert np.all(np.abs(estimate.q) <= np.pi / 2 + 1e-9)


def test_no_black_pixel_is_a_clear_error():
    grey = np.full((800, 800, 3), 178, np.uint8)
    with pytest.raises(NoRobotError, match="no arm"):
        SeedBlackEstimator().estimate(grey, grey)
