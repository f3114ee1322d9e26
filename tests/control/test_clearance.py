import numpy as np
import pytest

from armvision import kinematics
from armvision.control.clearance import (
    arm_parts,
    box_bounds,
    clearance,
    segment_box_distance,
)
from armvision.robot import make_arm
from armvision.target_shapes import TARGETS

ARM = make_arm()
SIZE = np.array(TARGETS.box_size)


def brute_force(a, b, lower, upper, n=20001):
    s = np.linspace(0, 1, n)[:, None]
    p = a + s * (b - a)
    return np.linalg.norm(p - np.clip(p, lower, upper), axis=1).min()


def test_segment_box_distance_against_dense_sampling(rng):
    for _ in range(300):
        lower, upper = box_bounds(rng.uniform(-1, 1, 3), rng.uniform(0.2, 1.5, 3))
        a, b = rng.uniform(-3, 3, (2, 3))
        dist, on_seg, on_box = segment_box_distance(a, b, lower, upper)
        assert dist == pytest.approx(brute_force(a, b, lower, upper), abs=1e-6)
        assert dist == pytest.approx(np.linalg.norm(on_seg - on_box), abs=1e-12)
        assert np.all(on_box >= lower - 1e-12) and np.all(on_box <= upper + 1e-12)
        # on_seg lies on the segment
        d = b - a
        s = (on_seg - a) @ d / (d @ d)
        assert -1e-12 <= s <= 1 + 1e-12
        np.testing.assert_allclose(a + s * d, on_seg, atol=1e-9)


def test_segment_box_distance_special_cases():
    lower, upper = box_bounds(np.zeros(3), np.ones(3))
    # through the box
    assert segment_box_distance(np.array([-2.0, 0, 0]), np.array([2.0, 0, 0]), lower, upper)[0] == 0
    # a point (zero-length segment) off a corner
    p = np.array([1.5, 1.5, 1.5])
    assert segment_box_distance(p, p, lower, upper)[0] == pytest.approx(np.sqrt(3))
    # parallel to a face
    a, b = np.array([-3.0, 2.0, 0.1]), np.array([3.0, 2.0, 0.1])
    assert segment_box_distance(a, b, lower, upper)[0] == pytest.approx(1.5)


def test_parts_follow_the_kinematics(rng):
    for q in rng.uniform(ARM.lower, ARM.upper, (20, 4)):
        parts = {p.name: p for p in arm_parts(ARM, q)}
        joints = kinematics.joint_positions(ARM, q)
        spheres = kinematics.sphere_centres(ARM, q)
        np.testing.assert_allclose(parts["link3"].a, joints[1], atol=1e-12)
        np.testing.assert_allclose(parts["link3"].b, joints[2], atol=1e-12)
        np.testing.assert_allclose(parts["link4"].b, joints[3], atol=1e-12)
        for k, name in enumerate(("yellow", "blue", "green", "red")):
            np.testing.assert_allclose(parts[name].a, spheres[k], atol=1e-12)
            assert parts[name].radius == ARM.spheres[k].radius
        assert parts["link4"].radius == 0.1 and parts["link1"].radius == 0.35


def near_box(rng, q):
    """A box placed so that its surface passes about 0.3-0.8 m from some arm part."""
    parts = arm_parts(ARM, q)
    part = parts[rng.integers(1, len(parts))]
    centre = part.a + rng.uniform(0, 1) * (part.b - part.a)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    return centre + direction * rng.uniform(0.9, 1.4)


def test_clearance_gradient_matches_central_differences(rng):
    h = 1e-6
    checked = 0
    for q in rng.uniform(ARM.lower_array + 0.1, ARM.upper_array - 0.1, (200, 4)):
        box = near_box(rng, q)
        c = clearance(ARM, q, box, SIZE)
        gaps = np.sort(c.distances)
        if gaps[1] - gaps[0] < 1e-3:
            continue  # two parts tie for nearest: the minimum has a kink there
        radii = np.array([p.radius for p in arm_parts(ARM, q)])
        if np.any(c.distances <= -radii + 1e-3):
            continue  # a part's axis inside the box: no distance gradient (see below)
        fd = np.empty(4)
        soft_fd = np.empty(4)
        for i in range(4):
            dq = np.zeros(4)
            dq[i] = h
            plus, minus = clearance(ARM, q + dq, box, SIZE), clearance(ARM, q - dq, box, SIZE)
            fd[i] = (plus.distance - minus.distance) / (2 * h)
            soft_fd[i] = (plus.soft_distance - minus.soft_distance) / (2 * h)
        np.testing.assert_allclose(c.gradient, fd, atol=1e-5)
        np.testing.assert_allclose(c.soft_gradient, soft_fd, atol=1e-5)
        checked += 1
    assert checked > 150


def test_clearance_is_the_surface_gap():
    q = np.zeros(4)  # upright: link 4 from (0, 0, 6) to the EE at (0, 0, 9)
    box = np.array([1.0, 0.0, 7.5])  # its -x face at x = 0.8, beside link 4 and green
    c = clearance(ARM, q, box, SIZE)
    # green sphere at z = 6.2 (radius 0.4) is below the box's bottom (7.1): link 4 is nearest
    assert c.part == "link4"
    assert c.distance == pytest.approx(0.8 - 0.1)
    assert c.soft_distance <= c.distance
    # moving q3 positive tilts the arm toward +x: the gap closes
    assert c.gradient[2] < 0


def test_overlap_gives_a_negative_gap_and_a_way_out():
    q = np.zeros(4)
    c = clearance(ARM, q, np.array([0.05, 0.0, 7.5]), SIZE)
    assert c.distance < 0
    assert np.linalg.norm(c.gradient) > 0
