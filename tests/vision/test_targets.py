import json
from dataclasses import replace

import numpy as np
import pytest

from armvision.camera import CAMERA1, CAMERA2, CAMERAS, project, project_sphere, triangulate
from armvision.io import InputError
from armvision.robot import BASE_IN_WORLD
from armvision.sim import World
from armvision.sim.trajectories import task21
from armvision.target_shapes import TARGETS
from armvision.vision.baseline.targets import SeedTargetDetector
from armvision.vision.segment import Colour, ColourFrame
from armvision.vision.targets import (
    TargetDetector,
    TargetEstimate,
    circles_through,
    fit_circle,
)

ARM_AWAY = np.array([0.0, -1.2, 0.0, -0.3])  # the arm leaning away, below the targets


@pytest.fixture(scope="module")
def world():
    with World() as w:
        yield w


@pytest.fixture(scope="module")
def detector():
    return TargetDetector()


def place(world, sphere, box, q=ARM_AWAY, t=20.0):
    """Render with the sphere and box at base-frame positions (None: leave as is)."""
    world.set_time(t)  # the light level
    world.set_q(q)
    world.place_targets(target_base=sphere, box_base=box)
    return world.render()


def error(estimate_p, true_p):
    return np.inf if estimate_p is None else float(np.linalg.norm(estimate_p - true_p))


def behind(box, camera, along, side):
    """A sphere centre on ``camera``'s ray through ``box`` (base), ``along`` m farther
    (negative: nearer), ``side`` m off the ray horizontally."""
    ray = box + BASE_IN_WORLD - camera.C
    ray /= np.linalg.norm(ray)
    lateral = np.cross(ray, [0.0, 0.0, 1.0])
    return box + along * ray + side * lateral / np.linalg.norm(lateral)


def test_plane_geometry_is_exact(rng):
    angle = rng.uniform(0, 2 * np.pi, (3, 50))
    a, b, c = (np.column_stack([300 + 12 * np.cos(t), 200 + 12 * np.sin(t)]) for t in angle)
    centre, radius = circles_through(a, b, c)
    np.testing.assert_allclose(centre, np.tile([300, 200], (50, 1)), atol=1e-6)
    np.testing.assert_allclose(radius, 12, atol=1e-6)
    assert np.isinf(circles_through(a[:1], a[:1] + 1, a[:1] + 2)[1][0])  # collinear
    fitted, r = fit_circle(a)
    np.testing.assert_allclose(fitted, [300, 200], atol=1e-9)
    assert abs(r - 12) < 1e-9


@pytest.mark.parametrize(
    "sphere, box",
    [
        ([3.0, 0.0, 6.5], [4.0, 2.2, 7.0]),  # S(0), B(0)
        ([-2.0, 0.0, 6.5], [0.0, 2.2, 7.0]),  # S(15), B(15): the far side
        ([0.5, -2.5, 5.5], [2.0, 0.7, 7.0]),
        ([2.2, 1.8, 7.4], [-0.5, 3.5, 6.8]),
    ],
)
def test_apart_both_are_found_to_millimetres_and_centimetres(world, detector, sphere, box):
    sphere, box = np.array(sphere), np.array(box)
    estimate = detector.estimate(*place(world, sphere, box))
    assert error(estimate.target_base, sphere) < 0.01
    assert error(estimate.box_base, box) < 0.03
    assert estimate.target_seen.tolist() == [True, True]
    assert estimate.box_seen.tolist() == [True, True]
    assert not estimate.lost and not estimate.tracked
    assert estimate.residual_px < 0.6


def test_each_objects_sigma_floor_is_added_in_quadrature(world, detector):
    images = place(world, np.array([3.0, 0.0, 6.5]), np.array([4.0, 2.2, 7.0]))
    default = detector.estimate(*images)
    settings = replace(detector.settings, sphere_floor_m=0.02, box_floor_m=0.0)
    other = TargetDetector(settings=settings).estimate(*images)
    # The box's fit alone is well under its 11 mm floor (the floor is what its sigma
    # lacked on clean renders), the sphere's floor was 0: both now as set.
    assert detector.settings.box_floor_m == pytest.approx(0.011)
    assert other.box_sigma_m < default.box_sigma_m
    assert default.box_sigma_m**2 == pytest.approx(other.box_sigma_m**2 + 0.011**2, rel=1e-6)
    assert other.target_sigma_m**2 == pytest.approx(default.target_sigma_m**2 + 0.02**2, rel=1e-6)


def test_perspective_is_modelled_where_blob_centres_are_biased(world, detector):
    # A camera sees the faces the box turns to it (a side, its underside from below):
    # the centroid of its image is not the projection of its centre, and triangulating
    # centroids misplaces it by centimetres. The fit predicts the silhouette.
    sphere, box = np.array([-2.0, -2.5, 6.0]), np.array([-2.0, 3.5, 7.6])
    images = place(world, sphere, box)
    estimate = detector.estimate(*images)
    assert error(estimate.box_base, box) < 0.015
    centroids = []
    for image, cam in zip(images, CAMERAS, strict=True):
        frame = ColourFrame(image)
        v, u = np.nonzero(frame.mask(Colour.ORANGE))
        pixels = np.column_stack([u, v]) + frame.origin
        near = np.linalg.norm(pixels - project(cam, box + BASE_IN_WORLD), axis=1) < 25
        centroids.append(pixels[near].mean(axis=0))
    naive = triangulate(CAMERAS, (centroids[0], centroids[1])).p_world - BASE_IN_WORLD
    assert error(naive, box) > 0.03


@pytest.mark.parametrize(
    "camera, along, side",
    [
        (CAMERA1, 2.0, 0.0),  # the sphere right behind the box in camera 1
        (CAMERA1, -2.0, 0.1),  # in front of it
        (CAMERA2, 2.5, 0.25),  # partly overlapping in camera 2
        (CAMERA2, -1.5, 0.0),  # the sphere in front hides the box in camera 2
        (CAMERA1, -3.0, 0.35),
        (CAMERA2, 3.5, -0.3),
    ],
)
def test_overlapping_in_one_view_keeps_identity(world, detector, camera, along, side):
    box = np.array([1.5, 1.5, 7.0])
    sphere = behind(box, camera, along, side)
    images = place(world, sphere, box)
    visible = world.visible_fractions()[4:]
    estimate = detector.estimate(*images)
    assert error(estimate.target_base, sphere) < 0.03
    assert error(estimate.target_base, box) > error(estimate.target_base, sphere)
    if visible[1].max() > 0.25:
        assert error(estimate.box_base, box) < 0.2
        assert error(estimate.box_base, sphere) > error(estimate.box_base, box)


def test_touching_sphere_and_box(world, detector):
    box = np.array([1.0, 1.0, 7.0])
    sphere = box + [0.0, 0.2 + 0.4 + 0.01, -0.1]  # 1 cm from the box's +y face
    estimate = detector.estimate(*place(world, sphere, box))
    assert error(estimate.target_base, sphere) < 0.01
    assert error(estimate.box_base, box) < 0.03


def test_partly_hidden_by_the_arm(world, detector):
    # Task 2.2 at t = 15.7 s: link 4 and the green sphere pass in front of the target in
    # camera 1 (about a fifth of it shows).
    t = 15.7
    world.set_time(t)
    world.set_q(task21(t))
    world.follow_paths()
    images = world.render()
    truth = world.truth()
    visible = world.visible_fractions()[4]
    assert visible[0] < 0.5 and visible[1] > 0.9  # what the test is about
    estimate = detector.estimate(*images)
    assert error(estimate.target_base, truth.target_base) < 0.02
    assert error(estimate.box_base, truth.box_base) < 0.05


def test_one_out_of_view(world, detector):
    # The sphere far to the left of camera 1's field of view, the box below the ground.
    sphere, box = np.array([0.0, 17.0, 6.5]), np.array([1.0, 1.0, -3.0])
    images = place(world, sphere, box)
    assert not (project(CAMERA1, sphere + BASE_IN_WORLD)[0] < 800)
    estimate = detector.estimate(*images)
    assert estimate.target_seen.tolist() == [False, True]
    assert estimate.box_base is None and estimate.box_seen.tolist() == [False, False]
    # One view: on camera 2's ray, at the distance its image size gives.
    uv, _ = project_sphere(CAMERA2, estimate.target_base + BASE_IN_WORLD, TARGETS.sphere_radius)
    true_uv, _ = project_sphere(CAMERA2, sphere + BASE_IN_WORLD, TARGETS.sphere_radius)
    assert np.linalg.norm(uv - true_uv) < 0.5
    assert error(estimate.target_base, sphere) < 0.1 * np.linalg.norm(sphere - CAMERA2.C)


def test_a_sphere_that_cannot_be_seen_is_lost_not_guessed(world, detector):
    sphere, box = np.array([2.0, 0.0, 6.5]), np.array([1.0, 2.0, 7.0])
    before = detector.estimate(*place(world, sphere, box))
    assert not before.lost
    gone = np.array([2.0, 0.0, -5.0])  # under the ground: in neither view
    images = place(world, gone, box)
    for prev in (None, before):  # a previous estimate must not fill it in
        estimate = detector.estimate(*images, prev=prev)
        assert estimate.lost and estimate.target_base is None
        assert estimate.target_seen.tolist() == [False, False]
        assert error(estimate.box_base, box) < 0.03
        out = estimate.as_dict()
        assert out["target_base"] is None and out["target_lost"] is True


def test_no_orange_at_all():
    with World(targets=False) as w:
        w.set_q(ARM_AWAY)
        estimate = TargetDetector().estimate(*w.render())
    assert estimate.target_base is None and estimate.box_base is None
    assert not estimate.target_seen.any() and not estimate.box_seen.any()
    grey = np.full((800, 800, 3), 178, np.uint8)
    assert TargetDetector().estimate(grey, grey).lost


def test_tracking_keeps_identity_and_says_so(detector):
    errors, tracked = [], []
    prev = None
    with World() as w:
        for i in range(45):  # 1.5 s of task 2.2
            w.set_joint_command(task21((i + 1) / 30))
            w.step()
            prev = detector.estimate(*w.render(), prev=prev)
            truth = w.truth()
            errors.append(
                [error(prev.target_base, truth.target_base), error(prev.box_base, truth.box_base)]
            )
            tracked.append(prev.tracked)
    errors = np.array(errors)
    assert not tracked[0] and all(tracked[1:])
    assert errors[:, 0].max() < 0.015 and errors[:, 1].max() < 0.04


def test_estimate_frames_shares_the_colour_frames(world, detector):
    images = place(world, np.array([3.0, 0.0, 6.5]), np.array([4.0, 2.2, 7.0]))
    frames = (ColourFrame(images[0]), ColourFrame(images[1]))
    from_frames = detector.estimate_frames(frames)
    from_images = detector.estimate(*images)
    np.testing.assert_array_equal(from_frames.target_base, from_images.target_base)
    assert any(key[0] == Colour.ORANGE for key in frames[0]._outlines)  # cached for others


def test_bad_input_is_refused(detector):
    image = np.full((800, 800, 3), 178, np.uint8)
    for bad, message in (
        (np.zeros((800, 800), np.uint8), "3 colour channels"),
        (np.zeros((600, 800, 3), np.uint8), "800 x 800"),
        (np.zeros((800, 800, 3), np.float32), "uint8"),
        ("camera1.png", "numpy array"),
    ):
        with pytest.raises(InputError, match=message):
            detector.estimate(bad, image)
        with pytest.raises(InputError, match=message):
            SeedTargetDetector().estimate(image, bad)
    with pytest.raises(ValueError, match="two frames"):
        detector.estimate_frames((ColourFrame(image),))
    with pytest.raises(ValueError, match="two cameras"):
        TargetDetector(cameras=(CAMERA1,))


def test_as_dict_is_json_ready(world, detector):
    estimate = detector.estimate(
        *place(world, np.array([3.0, 0.0, 6.5]), np.array([4.0, 2.2, 7.0]))
    )
    out = json.loads(json.dumps(estimate.as_dict()))
    assert {"target_base", "box_base", "target_seen", "box_seen"} <= set(out)
    assert len(out["target_base"]) == 3 and len(out["box_base"]) == 3
    assert out["target_seen"] == [True, True] and out["box_seen"] == [True, True]
    assert out["targets_tracked"] is False
    nothing = json.loads(json.dumps(TargetEstimate.nothing().as_dict()))
    assert nothing["target_base"] is None and nothing["box_base"] is None


def test_seed_method_finds_the_sphere_metres_off(world):
    sphere, box = np.array([3.0, 0.0, 6.5]), np.array([4.0, 2.2, 7.0])
    estimate = SeedTargetDetector().estimate(*place(world, sphere, box, t=0.0 + 20.0))
    assert estimate.target_seen.tolist() == [True, True]
    # Their orthographic merge is tens of centimetres to metres off, as published.
    assert 0.05 < error(estimate.target_base, sphere) < 1.5
    # The contour-length choice tells them apart when they are apart; no box.
    assert estimate.box_base is None
    assert error(estimate.target_base, sphere) < error(estimate.target_base, box)


def test_a_wrong_previous_estimate_does_not_swap_them(world, detector):
    sphere, box = np.array([2.0, 0.5, 6.8]), np.array([3.0, 2.5, 7.0])
    images = place(world, sphere, box)
    swapped = TargetEstimate(box, sphere, np.ones(2, bool), np.ones(2, bool))
    estimate = detector.estimate(*images, prev=swapped)
    assert error(estimate.target_base, sphere) < 0.01
    assert error(estimate.box_base, box) < 0.03
    assert not estimate.tracked  # the previous identities did not explain the images
