"""The target sphere in blurred views: its silhouette at the half levels, its shrink
measured, a streaked box still in the region of interest (seeded corruptions of
renders of two of the robustness benchmark's scenes)."""

from dataclasses import replace

import cv2
import numpy as np
import pytest
from _scenes import render_scenes

from armvision import corruptions
from armvision.camera import CAMERAS, project_sphere
from armvision.robot import BASE_IN_WORLD
from armvision.target_shapes import TARGETS
from armvision.vision.block_grid import block_grid, block_shift
from armvision.vision.fitting import fit_circle
from armvision.vision.segment import ColourFrame
from armvision.vision.targets import TargetDetector, TargetSettings
from armvision.vision.targets_views import block_half_levels, half_levels, view_of


@pytest.fixture(scope="module")
def scenes():
    """Benchmark poses 16 and 10 of seed 0 (time s, pose rad), rendered with the truth."""
    return render_scenes(
        (
            ("sphere beside the box", 38.764, [-1.001, -0.37, -0.511, 1.394]),
            ("arm low", 8.661, [0.14, -0.126, -1.191, -0.629]),
        )
    )


def error(p, truth):
    return np.inf if p is None else float(np.linalg.norm(p - truth))


def corrupted(images, family, severity, seeds):
    return [
        corruptions.corrupt(im, family, severity, np.random.default_rng(seed))
        for seed, im in zip(seeds, images, strict=True)
    ]


def test_a_defocused_spheres_silhouette_is_read_at_its_half_levels(scenes):
    # The half-level crossings (moved in by the boundary inset) put a sphere defocused at
    # severity 3 within a few tenths of a pixel of its true centre, its outline shrunk
    # only by the blur's curvature, which the fit measures and takes out.
    images, truth = scenes["arm low"]
    frames = [ColourFrame(im) for im in corrupted(images, "defocus_blur", 3, (5, 6))]
    settings = TargetSettings()
    for c, frame in enumerate(frames):
        assert half_levels(frame, settings)
        uv, rho = project_sphere(
            CAMERAS[c], truth.target_base + BASE_IN_WORLD, TARGETS.sphere_radius
        )
        points = view_of(frame, settings).points
        near = points[np.abs(np.linalg.norm(points - uv, axis=1) - rho) < 4.0]
        assert len(near) >= 20
        centre, radius = fit_circle(near)
        assert np.linalg.norm(centre - uv) < 0.35
        assert 0.4 < rho - settings.boundary_inset_px - radius < 1.2


def test_a_sphere_seen_on_part_of_its_outline_keeps_its_centre_under_defocus(scenes):
    # The box hides the sphere's lower side: fitted with its full radius to points that a
    # blur shrank, the sphere moved down by the shrink (23 mm from the labelled boundary;
    # 40 mm on the benchmark's light of that pose). The shrink, measured, is taken out.
    images, truth = scenes["sphere beside the box"]
    blurred = corrupted(images, "defocus_blur", 3, (5, 6))
    estimate = TargetDetector().estimate(*blurred)
    labelled = TargetDetector(settings=replace(TargetSettings(), soft_refine=False))
    before = labelled.estimate(*blurred)
    assert error(before.target_base, truth.target_base) > 0.018
    assert error(estimate.target_base, truth.target_base) < 0.014
    assert error(estimate.box_base, truth.box_base) < 0.03
    assert estimate.target_flagged  # a soft image
    # The sigma knows the half levels' model error (their points scatter by 0.1 px).
    assert 0.007 < estimate.target_sigma_m < 0.03
    assert error(estimate.target_base, truth.target_base) < 2 * estimate.target_sigma_m


def test_a_streaked_box_stays_in_the_region_of_interest(scenes):
    # A motion blur of severity 3 leaves camera 2's box (9 px wide) nowhere as saturated
    # as ``min_saturation``: the region of interest stopped short of it, the box was not
    # labelled there, and the only fit not contradicted took the sphere for the box.
    images, truth = scenes["sphere beside the box"]
    blurred = corrupted(images, "motion_blur", 3, (7, 8))
    frame = ColourFrame(blurred[1])
    assert frame.soft
    uv, _ = project_sphere(CAMERAS[1], truth.box_base + BASE_IN_WORLD, 0.01)
    right = frame.origin[0] + frame.labels.shape[1]
    assert right > uv[0] + 8.0
    estimate = TargetDetector().estimate(*blurred)
    assert estimate.target_seen.tolist() == [True, True]
    # The box, found and not taken for the sphere (that was 1.9 m off); camera 2's
    # streaked box sits on its predicted outline or not as the view's measured shift
    # moves by a few tenths of a pixel (6.0 cm off with camera 2's view of it, 6.1 without).
    assert estimate.box_seen[0]
    assert error(estimate.target_base, truth.target_base) < 0.05
    assert error(estimate.box_base, truth.box_base) < 0.08


def test_sharp_and_jpeg_frames_are_read_at_their_boundary_pixels(scenes):
    images, _ = scenes["arm low"]
    settings = TargetSettings()
    assert not half_levels(ColourFrame(images[0]), settings)
    jpeg = ColourFrame(corruptions.corrupt(images[0], "jpeg", 3, np.random.default_rng(1)))
    assert jpeg.soft and not half_levels(jpeg, settings)  # its ringing misplaces them


def opencv_pixelate(image, factor):
    """Pixelation as OpenCV does it: area down-sampling, nearest up-sampling."""
    h, w = image.shape[:2]
    small = cv2.resize(image, (int(w * factor), int(h * factor)), interpolation=cv2.INTER_AREA)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_NEAREST)


def ramp_shift(pixelate):
    """How far ``pixelate`` moves an image, (du, dv) px, measured on ramps.

    A pixel of a ramp whose value is 4 times its column (row) shows 4 times the mean
    column of the pixels its cell took (to an eighth of a pixel: the cell's mean is
    rounded to a level): the image sits that much less its own column off.
    """
    v, u = np.mgrid[:800, :800]
    shift = []
    for axis, index in ((1, u), (0, v)):
        ramp = np.repeat((4 * (index % 60)).astype(np.uint8)[..., None], 3, axis=2)
        shown = pixelate(ramp)[..., 0].astype(float) / 4
        inside = range(245, 285)  # a whole number of every grid's periods, clear of wraps
        lines = np.take(index % 60, inside, axis=axis)
        shift.append(float(np.mean(lines - np.take(shown, inside, axis=axis))))
    return np.array(shift)


def test_a_pixelated_views_block_grid_gives_its_shift():
    # OpenCV's pixelation (area down, nearest up) starts block j at ceil(j s): the image
    # sits 1/3 px (cells 5/3 and 10/3 px wide), 1/4 px (5/2) or 0 (whole) right of and
    # below the scene. PIL's (box both ways: ImageNet-C's, the benchmark's) shows every
    # cell where it took it, but for cells 5/2 px wide: the pixel on a cell edge is
    # taken by the cell before and shown by the cell after, 1/2 px left and up (the
    # blocks alone sit only 1/4 px off their nominal cells). Measured on ramps.
    v, u = np.mgrid[:800, :800]
    texture = np.repeat(((3 * u + 5 * v) % 256).astype(np.uint8)[..., None], 3, axis=2)
    for severity, opencv, pil in (
        (1, 1 / 3, 0.0),
        (2, 0.0, 0.0),
        (3, 0.25, -0.5),
        (4, 1 / 3, 0.0),
        (5, 0.0, 0.0),
    ):
        factor = corruptions.PIXELATE[severity - 1]
        for pixelate, expected in (
            (lambda im, f=factor: opencv_pixelate(im, f), opencv),
            (lambda im, s=severity: corruptions.pixelate(im, s, np.random.default_rng(0)), pil),
        ):
            np.testing.assert_allclose(ramp_shift(pixelate), [expected, expected], atol=0.05)
            shift = block_shift(pixelate(texture), (300, 300, 500, 500))
            assert shift is not None
            np.testing.assert_allclose(shift, [expected, expected], atol=0.01)
    assert block_shift(texture, (300, 300, 500, 500)) is None  # every column changes


def test_a_pixelated_views_blocks_are_mapped_to_the_cells_they_show():
    # PIL's box pixelation at factor 0.4 (cells 5/2 px wide): a cell edge on a pixel's
    # centre (2.5 j, j odd) is taken by the cell before and shown by the one after, so
    # those block edges sit a pixel before the scene's; OpenCV's takes every cell
    # exactly and shows it from ceil(2.5 j).
    v, u = np.mgrid[:800, :800]
    texture = np.repeat(((3 * u + 5 * v) % 256).astype(np.uint8)[..., None], 3, axis=2)
    region = (300, 300, 500, 500)
    pil = block_grid(corruptions.pixelate(texture, 3, np.random.default_rng(0)), region)
    opencv = block_grid(opencv_pixelate(texture, 0.4), region)
    assert pil is not None and opencv is not None
    j = np.arange(321)
    for axis in (pil.u, pil.v):
        np.testing.assert_array_equal(axis.taken - axis.shown, j % 2)
    np.testing.assert_allclose(opencv.u.taken, 2.5 * j)
    np.testing.assert_array_equal(opencv.u.shown, np.ceil(2.5 * j))
    # Pixel 401 ends a block at 402 (pixel-edge coordinates) whose cell ends at 403: a
    # boundary pixel there facing +u belongs at 402, or 401.5 fitted with the shift.
    points, normals = np.array([[401.0, 410.0]]), np.array([[1.0, 0.0]])
    np.testing.assert_allclose(pil.unwarp(points, normals)[0, 0], 402.0)
    np.testing.assert_allclose(pil.unwarp(points, normals, keep_shift=True)[0, 0], 401.5)
    # Facing -u, pixel 402 starts the block at 402 whose cell starts at 403.
    np.testing.assert_allclose(pil.unwarp(np.array([[402.0, 410.0]]), -normals)[0, 0], 403.0)


def test_a_pil_pixelated_sphere_and_box_are_where_the_cells_put_them(scenes):
    # ImageNet-C's pixelation at severity 3 (PIL, factor 0.4) puts both views 1/2 px
    # left of and above the scene, and its edges 0 or 1 px off by where they fall in
    # the blocks. Fitted with the blocks' offset alone (-1/4 px) and the labelled
    # boundary pixels: sphere 37 and 32 mm off, box 49 and 16 mm. With the shift and
    # those pixels unwarped: sphere 20 and 15 mm, box 23 and 13 mm. Read at the half
    # levels, then unwarped: sphere 5.8 and 8.4 mm, box 13 and 8.4 mm.
    for name in ("sphere beside the box", "arm low"):
        images, truth = scenes[name]
        pixelated = corrupted(images, "pixelate", 3, (3, 4))
        frames = (ColourFrame(pixelated[0]), ColourFrame(pixelated[1]))
        np.testing.assert_allclose(TargetDetector().block_shifts(frames), -0.5, atol=0.01)
        assert all(block_half_levels(frame, TargetSettings()) for frame in frames)
        estimate = TargetDetector().estimate(*pixelated)
        assert error(estimate.target_base, truth.target_base) < 0.014
        assert error(estimate.box_base, truth.box_base) < 0.02
        assert estimate.target_flagged  # a soft image
    jpeg = ColourFrame(corruptions.corrupt(images[0], "jpeg", 3, np.random.default_rng(1)))
    assert jpeg.soft and jpeg.block_grid() is None and not block_half_levels(jpeg, TargetSettings())


def test_a_pixelated_sphere_is_fitted_with_its_blocks_shift(scenes):
    # OpenCV's pixelation at ImageNet-C's factor 0.6 moves both views by a third of a
    # pixel right and down: 26 mm of the sphere here (both views' fit cannot tell it
    # from its position).
    images, truth = scenes["arm low"]
    pixelated = [opencv_pixelate(im, corruptions.PIXELATE[0]) for im in images]
    detector = TargetDetector()
    frames = (ColourFrame(pixelated[0]), ColourFrame(pixelated[1]))
    shifts = detector.block_shifts(frames)
    assert shifts is not None
    np.testing.assert_allclose(shifts, np.full((2, 2), 1 / 3), atol=0.03)
    estimate = detector.estimate(*pixelated)
    unshifted = TargetDetector(settings=replace(TargetSettings(), block_shift=False))
    before = unshifted.estimate(*pixelated)
    assert error(before.target_base, truth.target_base) > 0.02
    assert error(estimate.target_base, truth.target_base) < 0.015
    assert error(estimate.box_base, truth.box_base) < 0.025
    assert estimate.target_flagged  # a soft image
    assert TargetDetector().block_shifts((ColourFrame(images[0]), ColourFrame(images[1]))) is None
