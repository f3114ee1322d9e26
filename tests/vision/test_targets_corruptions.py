"""The target detector on corrupted renders: a motion blur's shift, orange not a target."""

from dataclasses import replace

import cv2
import numpy as np
import pytest
from _scenes import render_scenes

from armvision import corruptions
from armvision.camera import CAMERAS, project
from armvision.robot import BASE_IN_WORLD
from armvision.sim import World
from armvision.vision.segment import ColourFrame
from armvision.vision.targets import TargetDetector

ARM_AWAY = np.array([0.0, -1.2, 0.0, -0.3])
SPHERE = np.array([3.0, 0.0, 6.5])  # base frame
BOX = np.array([4.0, 2.2, 7.0])


@pytest.fixture(scope="module")
def images():
    with World() as world:
        world.set_time(20.0)
        world.set_q(ARM_AWAY)
        world.place_targets(target_base=SPHERE, box_base=BOX)
        return world.render()


def error(p, truth):
    return np.inf if p is None else float(np.linalg.norm(p - truth))


def kernel_shift(severity, angle):
    """How far ImageNet-C's motion kernel moves the image, (du, dv) px."""
    radius, sigma = corruptions.MOTION_BLUR[severity - 1]
    k = corruptions.motion_kernel(radius, sigma, angle)
    v, u = np.mgrid[: k.shape[0], : k.shape[1]]
    centre = (k.shape[0] - 1) / 2
    # filter2D correlates: the image moves against the kernel's centre of mass.
    return -np.array([(k * u).sum() - centre, (k * v).sum() - centre])


def test_a_motion_blurs_shift_is_measured_on_the_yellow_sphere_and_fitted_with(images):
    severity = 2
    blurred = [
        corruptions.motion_blur(im, severity, np.random.default_rng(seed))
        for seed, im in zip((3, 4), images, strict=True)
    ]
    angles = [np.random.default_rng(seed).uniform(-45.0, 45.0) for seed in (3, 4)]
    detector = TargetDetector()
    frames = (ColourFrame(blurred[0]), ColourFrame(blurred[1]))
    shifts = detector.blur_shifts(frames)
    assert shifts is not None
    for c in range(2):
        true = kernel_shift(severity, angles[c])
        assert np.linalg.norm(true) > 3.0  # 130 mm or more at the targets' distance
        # The half level of the streak moves a little less than its centre of mass.
        assert np.linalg.norm(shifts[c] - true) < 1.2
    estimate = detector.estimate(*blurred)
    unshifted = TargetDetector(settings=replace(detector.settings, blur_shift=False))
    before = unshifted.estimate(*blurred)
    assert error(before.target_base, SPHERE) > 0.08  # what the shift did unmeasured
    assert error(estimate.target_base, SPHERE) < 0.04
    assert error(estimate.box_base, BOX) < 0.06
    # Still flagged (the robot's own offset in another world is a setting), and the
    # shift's uncertainty is in the sigma (a clean fit's is 3-6 mm).
    assert estimate.target_flagged
    assert 0.015 < estimate.target_sigma_m < 0.05
    assert error(estimate.target_base, SPHERE) < 2 * estimate.target_sigma_m


def test_sharp_frames_measure_no_shift(images):
    frames = (ColourFrame(images[0]), ColourFrame(images[1]))
    assert TargetDetector().blur_shifts(frames) is None


def _orange_shapes(image, camera, avoid):
    """An orange bar and two orange discs (one sphere-sized) away from the ``avoid`` points."""
    out = image.copy()
    uv = project(camera, avoid + BASE_IN_WORLD)
    left = uv[:, 0].min() - 90.0
    top = uv[:, 1].min()
    bar = cv2.boxPoints(((left, top + 20.0), (200.0, 12.0), 80.0))
    cv2.fillPoly(out, [np.rint(bar).astype(np.int32)], corruptions.TARGET_ORANGE)
    for centre, radius in (((left + 40.0, top - 80.0), 11), ((left - 60.0, top + 60.0), 25)):
        cv2.circle(out, (int(centre[0]), int(centre[1])), radius, corruptions.TARGET_ORANGE, -1)
    return out


def test_orange_that_is_neither_target_is_told_apart_by_two_view_consistency(images):
    avoid = np.array([SPHERE, BOX])
    shown = [_orange_shapes(im, cam, avoid) for im, cam in zip(images, CAMERAS, strict=True)]
    estimate = TargetDetector().estimate(*shown)
    assert error(estimate.target_base, SPHERE) < 0.01
    assert error(estimate.box_base, BOX) < 0.03
    # Identity: each nearer its own object than the other.
    assert error(estimate.target_base, SPHERE) < error(estimate.target_base, BOX)
    assert error(estimate.box_base, BOX) < error(estimate.box_base, SPHERE)


@pytest.fixture(scope="module")
def scenes():
    """Two of the robustness benchmark's scenes (time s, pose rad): the targets on their
    paths, the light of that time, rendered with the truth."""
    return render_scenes(
        (
            ("far box", 19.11, [-0.22, 0.905, -0.234, -0.026]),
            ("arm by the sphere", 37.283, [-0.93, -1.125, 1.248, 0.46]),
        )
    )


def test_a_blurred_box_is_not_contradicted_by_its_own_rounded_corners(scenes):
    # Defocus of radius 6 px rounds the 11 x 21 px box onto the sky at its corners: the
    # fit was rejected as "background inside the box" and nothing was found.
    images, truth = scenes["far box"]
    blurred = [
        corruptions.defocus_blur(im, 3, np.random.default_rng(seed))
        for seed, im in zip((5, 6), images, strict=True)
    ]
    estimate = TargetDetector().estimate(*blurred)
    assert error(estimate.target_base, truth.target_base) < 0.04
    assert error(estimate.box_base, truth.box_base) < 0.06
    assert estimate.box_seen.tolist() == [True, True]
    assert estimate.target_flagged and estimate.box_flagged  # soft edges


def test_a_noisy_targets_shaded_side_is_not_taken_for_the_sky(scenes):
    # Noise and the denoising take the saturation off the sphere's shaded side (not its
    # chroma): the fit was rejected as "sky inside the sphere" and nothing was found.
    images, truth = scenes["arm by the sphere"]
    noisy = [
        corruptions.gaussian_noise(im, 2, np.random.default_rng(seed))
        for seed, im in zip((7, 8), images, strict=True)
    ]
    estimate = TargetDetector().estimate(*noisy)
    assert error(estimate.target_base, truth.target_base) < 0.04
    assert error(estimate.box_base, truth.box_base) < 0.06
