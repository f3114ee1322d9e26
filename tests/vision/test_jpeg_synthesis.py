"""A JPEG frame's red sphere outline, corrected by analysis by synthesis.

The robustness benchmark's first 8 seed-0 poses and its seeded JPEG streams: the red
sphere's half-level crossings, against its true circle, with and without the correction
(:mod:`armvision.vision.jpeg_synthesis`); and the frames that must not take that path.
"""

from dataclasses import replace

import numpy as np
import pytest

from armvision import corruptions, kinematics
from armvision.robot import BASE_IN_WORLD
from armvision.tasks.robustness.scenes import random_poses, render_poses, stream
from armvision.vision.fitting import fit_circle_shift
from armvision.vision.joints import JointEstimator
from armvision.vision.joints_observations import SphereViews
from armvision.vision.jpeg_synthesis import (
    JPEG_SYNTHESIS,
    background_image,
    block_region,
    frame_quality,
    horizon_row,
    stretch_of,
)
from armvision.vision.segment import Colour, ColourFrame

POSES = 8


@pytest.fixture(scope="module")
def scenes():
    q, t = random_poses(20, stream(0, "poses"))
    frames = render_poses(q[:POSES], t[:POSES])
    est = JointEstimator()
    out = []
    for frame in frames:
        centres = kinematics.sphere_jacobians(est.arm, frame.truth["colour"].q)[0]
        uv, rho = est._stack.sphere_images(centres + BASE_IN_WORLD, est.radii)[:2]
        out.append((frame, uv[:, 3], rho[:, 3]))
    return est, out


def _jpeg(image, pose, camera, severity):
    return corruptions.corrupt(
        image, "jpeg", severity, stream(0, "jpeg", severity, pose, "colour", camera)
    )


def _views_with(est, **jpeg):
    """``est``'s sphere views with its JPEG synthesis settings changed by ``jpeg``."""
    return SphereViews(
        est.arm, est._views.cameras, est._views.settings, jpeg=replace(JPEG_SYNTHESIS, **jpeg)
    )


def _red_errors(views, scenes, severity):
    """The red crossings' centre error against the true circle, px, per view."""
    errors = []
    for p, (frame, uv, rho) in enumerate(scenes):
        for c in range(2):
            f = ColourFrame(_jpeg(frame.images["colour"][c], p, c, severity))
            outline = views.outlines(f)[Colour.RED]
            points = outline.points[outline.silhouette]
            near = np.linalg.norm(points - uv[c], axis=1) < rho[c] + 3.0  # the sphere's blob
            radius = rho[c] - views.curvature(f) / rho[c]
            errors.append(np.hypot(*fit_circle_shift(points[near], uv[c], radius)))
    return np.array(errors)


@pytest.mark.parametrize("severity", [2, 3])
def test_the_red_sphere_centre_is_corrected(scenes, severity):
    # Measured (8 poses x 2 views): median 0.18 / 0.22 px as read at severities 2 / 3,
    # 0.12 / 0.13 corrected; 20 poses 0.18 / 0.25 -> 0.13 / 0.14.
    est, scenes = scenes
    without = _views_with(est, colours=())
    read = _red_errors(without, scenes, severity)
    corrected = _red_errors(est._views, scenes, severity)
    assert np.median(read) > 0.17  # what there is to correct
    assert np.median(corrected) <= 0.16, np.median(corrected)
    assert np.median(corrected) <= 0.8 * np.median(read)
    assert np.mean(corrected < read) >= 0.6


def test_the_quality_is_read_off_the_image(scenes):
    est, scenes = scenes
    frame, uv, rho = scenes[0]
    image = frame.images["colour"][0]
    region = block_region(image.shape, uv[0], rho[0] + 10, 16)
    for severity, quality in enumerate(corruptions.JPEG_QUALITY, start=1):
        assert frame_quality(_jpeg(image, 0, 0, severity), [region]) == quality
    # Not JPEG: the clean render, a defocus and a pixelation.
    assert frame_quality(image, [region]) is None
    for family in ("defocus_blur", "pixelate"):
        other = corruptions.corrupt(image, family, 2, stream(0, family, 2, 0, "colour", 0))
        assert frame_quality(other, [region]) is None, family


@pytest.mark.parametrize("family", ["defocus_blur", "pixelate"])
def test_soft_frames_that_are_not_jpeg_are_left_as_they_were(scenes, family):
    est, scenes = scenes
    frame, _, _ = scenes[1]
    image = corruptions.corrupt(
        frame.images["colour"][1], family, 2, stream(0, family, 2, 1, "colour", 1)
    )
    without = _views_with(est, colours=())
    f = ColourFrame(image)
    assert f.soft
    a, b = est._views.outlines(f)[Colour.RED], without.outlines(ColourFrame(image))[Colour.RED]
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.silhouette, b.silhouette)


def test_stretch_is_the_image_of_a_sphere_off_the_axis():
    # 1 / cos of the angle off the axis, along the line from the principal point.
    principal, f = np.array([399.5, 399.5]), 476.7
    s = stretch_of(principal + [300.0, 0.0], principal, f)
    np.testing.assert_allclose(s, [np.hypot(1.0, 300.0 / f), 0.0])
    assert np.hypot(*stretch_of(principal, principal, f)) == pytest.approx(1.0)


def test_a_block_region_starts_on_the_grid():
    x0, y0, x1, y1 = block_region((800, 800, 3), np.array([100.3, 795.0]), 18.0, 16)
    assert (x0, y0, x1, y1) == (80, 768, 128, 800)


def _green_points(views, scenes, severity):
    """Per view, the green crossings' radial errors against the true circle (px), and rows."""
    est, scenes = scenes
    out = []
    for p, (frame, _, _) in enumerate(scenes):
        centres = kinematics.sphere_jacobians(est.arm, frame.truth["colour"].q)[0]
        uv, rho = est._stack.sphere_images(centres + BASE_IN_WORLD, est.radii)[:2]
        for c in range(2):
            f = ColourFrame(_jpeg(frame.images["colour"][c], p, c, severity))
            outline = views.outlines(f)[Colour.GREEN]
            points = outline.points[outline.silhouette]
            dist = np.linalg.norm(points - uv[c, 2], axis=1)
            near = dist < rho[c, 2] + 3.0
            radius = rho[c, 2] - views.curvature(f) / rho[c, 2]
            centre = np.hypot(*fit_circle_shift(points[near], uv[c, 2], radius))
            out.append((dist[near] - radius, points[near, 1], centre))
    return out


def test_the_green_sphere_drops_the_points_that_read_the_horizon(scenes):
    # Where the green's top meets the horizon (row 441.5 in both cameras) its crossings
    # read the sky-ground line, not its edge. Measured (8 poses x 2 views x severities
    # 2 and 3): 27 crossings within 2 px of the horizon, median 0.72 px outside (the
    # others' 0.01); 9 of them kept, 0.36; the worst view's centre 1.72 -> 0.97 px,
    # no view's worse.
    est, _ = scenes
    without = _views_with(est, horizon_colours=())
    read = [v for s in (2, 3) for v in _green_points(without, scenes, s)]
    kept = [v for s in (2, 3) for v in _green_points(est._views, scenes, s)]

    def at_horizon(views):
        return np.concatenate([e[np.abs(v - 441.5) < 2.0] for e, v, _ in views])

    before, after = at_horizon(read), at_horizon(kept)
    assert len(before) >= 15 and np.median(before) > 0.5  # what there is to drop
    assert len(after) <= 0.5 * len(before), (len(after), len(before))
    centres_read = np.array([c for _, _, c in read])
    centres_kept = np.array([c for _, _, c in kept])
    assert np.all(centres_kept <= centres_read + 0.05)
    assert np.max(centres_read - centres_kept) > 0.5


def test_the_horizon_is_read_off_a_jpeg_frame(scenes):
    est, scenes = scenes
    frame, _, _ = scenes[3]
    clean = frame.images["colour"][0]
    sky = np.abs(clean[:, 100].astype(float).mean(axis=1) - clean[0, 100].mean()) < 8
    true_row = float(np.argmin(sky)) - 0.5  # between the last sky row and the ground's
    image = _jpeg(clean, 3, 0, 3)
    centres = kinematics.sphere_jacobians(est.arm, frame.truth["colour"].q)[0]
    uv, rho = est._stack.sphere_images(centres + BASE_IN_WORLD, est.radii)[:2]
    row = horizon_row(image, uv[0, 2], rho[0, 2])
    assert row is not None and abs(row - true_row) < 1.0, (row, true_row)
    assert horizon_row(image, uv[0, 3] - [0, 80], rho[0, 3]) is None  # all sky


def _centre_errors(views, scenes, severity, sphere):
    """A moving sphere's crossings' centre error against its true circle, px, per view."""
    est, scenes = scenes
    colour = (None, Colour.BLUE, Colour.GREEN, Colour.RED)[sphere]
    errors = []
    for p, (frame, _, _) in enumerate(scenes):
        centres = kinematics.sphere_jacobians(est.arm, frame.truth["colour"].q)[0]
        uv, rho = est._stack.sphere_images(centres + BASE_IN_WORLD, est.radii)[:2]
        for c in range(2):
            f = ColourFrame(_jpeg(frame.images["colour"][c], p, c, severity))
            outline = views.outlines(f)[colour]
            points = outline.points[outline.silhouette]
            near = np.linalg.norm(points - uv[c, sphere], axis=1) < rho[c, sphere] + 3.0
            radius = rho[c, sphere] - views.curvature(f) / rho[c, sphere]
            errors.append(np.hypot(*fit_circle_shift(points[near], uv[c, sphere], radius)))
    return np.array(errors)


@pytest.mark.parametrize(
    "sphere, read_above, bound, share", [(1, 0.18, 0.16, 0.75), (2, 0.32, 0.31, 0.85)]
)
def test_the_green_and_blue_spheres_are_corrected_on_their_own_background(
    scenes, sphere, read_above, bound, share
):
    # The blue (1) and green (2) between two links, modelled on the frame's own scene
    # around them, the green's horizon points dropped. Measured (8 poses x 2 views x
    # severities 2 and 3, median): blue 0.20 px as read before (only the red
    # corrected), 0.13 now; green 0.36 -> 0.27 (20 poses x seeds 0, 1: blue 0.18 / 0.20
    # -> 0.12 / 0.12, green 0.36 / 0.42 -> 0.28 / 0.33 at severities 2 / 3).
    est, _ = scenes
    before = _views_with(est, colours=(Colour.RED,), horizon_colours=(), background_colours=())
    read = np.concatenate([_centre_errors(before, scenes, s, sphere) for s in (2, 3)])
    now = np.concatenate([_centre_errors(est._views, scenes, s, sphere) for s in (2, 3)])
    assert np.median(read) > read_above  # what there is to correct
    assert np.median(now) <= bound, np.median(now)
    assert np.median(now) <= share * np.median(read), (np.median(now), np.median(read))


def test_the_background_is_filled_in_from_around_the_sphere():
    # A horizon (sky 178 over ground 80 at row 20) and a link's black bar (columns
    # 30-35) around a sphere: its hole is filled from its rim, the sky at its top, the
    # ground at its bottom, darker beside the bar; outside it the scene as it was.
    patch = np.full((48, 48, 3), 178, np.uint8)
    patch[20:] = 80
    patch[:, 30:36] = 0
    vv, uu = np.mgrid[0:48, 0:48]
    patch[np.hypot(uu - 23.5, vv - 23.5) < 10.0] = (0, 200, 0)  # the sphere
    hole = (np.hypot(uu - 23.5, vv - 23.5) < 13.0).astype(np.uint8)
    scene = background_image(patch, hole)
    assert scene.shape == (48, 48, 3) and scene.dtype == np.float64
    assert abs(scene[12, 20].mean() - 178) < 10  # sky at the hole's top
    assert abs(scene[34, 20].mean() - 80) < 10  # ground at its bottom
    assert scene[28, 30].mean() < scene[28, 14].mean() - 15  # the bar's black reaches in
    assert np.all(scene[..., 1] < 190)  # none of the sphere's green
    np.testing.assert_array_equal(scene[hole == 0], patch[hole == 0])
