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
    block_region,
    frame_quality,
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
    without = SphereViews(
        est.arm,
        est._views.cameras,
        est._views.settings,
        jpeg=replace(JPEG_SYNTHESIS, colours=()),
    )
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
    without = SphereViews(
        est.arm, est._views.cameras, est._views.settings, jpeg=replace(JPEG_SYNTHESIS, colours=())
    )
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
