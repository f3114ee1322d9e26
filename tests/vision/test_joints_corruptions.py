"""The colour joint estimator under fixed-seed image corruptions, over seeded poses.

The robustness benchmark's first single-frame poses (seed 0) and its seeded streams per
(family, severity, pose, camera): the EE median must stay within bounds that held only
after the causes were fixed (the figures before and after are in each test), and no
estimate may be a silent failure (beyond ``max(0.05 m, 3 ee_sigma_m)`` unflagged).
"""

from dataclasses import replace

import numpy as np
import pytest

from armvision import corruptions, kinematics
from armvision.robot import BASE_IN_WORLD, SPHERES
from armvision.tasks.robustness.scenes import random_poses, render_poses, stream
from armvision.vision.joints import FitSettings, JointEstimator
from armvision.vision.joints_observations import fit_circle_shift
from armvision.vision.segment import SPHERE_COLOUR, ColourFrame


@pytest.fixture(scope="module")
def seeded_poses():
    """The robustness benchmark's first eight single-frame poses (seed 0, of its 20)."""
    q, t = random_poses(20, stream(0, "poses"))
    return render_poses(q[:8], t[:8])


def _errors(poses, family, severity, est=None):
    est = JointEstimator() if est is None else est
    out = []
    for p, frame in enumerate(poses):
        images = tuple(
            corruptions.corrupt(im, family, severity, stream(0, family, severity, p, "colour", c))
            for c, im in enumerate(frame.images["colour"])
        )
        estimate = est.estimate(*images)
        error = float(np.linalg.norm(estimate.ee_base - frame.truth["colour"].joints_base[3]))
        silent = error > max(0.05, 3 * estimate.ee_sigma_m) and not estimate.flagged
        assert not silent, (p, error, estimate.ee_sigma_m)
        out.append((error, estimate))
    return out


@pytest.mark.parametrize(
    "family, severity, bound_m",
    [
        ("defocus_blur", 3, 0.016),
        ("motion_blur", 2, 0.009),
        ("jpeg", 2, 0.020),
        ("pixelate", 1, 0.010),
    ],
)
def test_soft_outlines_placed_on_their_ramps(seeded_poses, family, severity, bound_m):
    # EE median over these eight poses from the half-level labels alone: 25.4 mm (defocus
    # 3), 14.6 (motion 2), 42.7 (JPEG 2), 12.4 (pixelate 1); placed on their ramps
    # (vision/soft_edges.py), the offsets refitted where the edges are narrow: 10.1, 4.2,
    # 10.9, 6.7 mm. Every estimate is still flagged soft.
    got = _errors(seeded_poses, family, severity)
    assert all("soft" in estimate.flags for _, estimate in got)
    errors = np.array([error for error, _ in got])
    assert np.median(errors) <= bound_m, np.round(1e3 * errors, 1)


@pytest.mark.parametrize("family", ["shot_noise", "gaussian_noise"])
def test_what_denoising_leaves_does_not_carry_the_fit(seeded_poses, family):
    # Severity 3, the first six poses (the benchmark's noise cells). What the median
    # filter leaves yellow on the targets, 190 px from the yellow sphere, carried camera
    # 1's offset 30-140 px: EE median 238 mm (shot) and 196 mm (Gaussian). With only the
    # yellow points near the nominal outline, and without the blobs under 30 % of their
    # colour's largest: 14 and 18 mm.
    got = _errors(seeded_poses[:6], family, 3)
    errors = np.array([error for error, _ in got])
    assert np.median(errors) <= 0.03, np.round(1e3 * errors, 1)
    offsets = np.array([estimate.offset_px for _, estimate in got])
    assert np.abs(offsets).max() <= 5.0, offsets


def test_a_stretched_low_contrast_keeps_the_offset_on_the_yellow_outline(seeded_poses):
    # Contrast severity 3 (the frames' levels stretched fivefold): on pose 2 a black
    # link's edge beside the green sphere labelled yellow carried camera 1's offset 81 px
    # (EE 1.77 m, flagged). Only yellow points near the nominal outline now measure it:
    # every offset within 0.5 px, the largest EE error of the eight 27 mm.
    got = _errors(seeded_poses, "contrast", 3)
    offsets = np.array([estimate.offset_px for _, estimate in got])
    assert np.abs(offsets).max() <= 2.0, offsets
    errors = np.array([error for error, _ in got])
    assert errors.max() <= 0.05, np.round(1e3 * errors, 1)


@pytest.mark.parametrize(
    "family, severity, bound_m", [("gaussian_noise", 1, 0.025), ("shot_noise", 3, 0.032)]
)
def test_a_noisy_frames_offsets_are_refitted_with_q(seeded_poses, family, severity, bound_m):
    # The first six poses (the benchmark's noise cells). What the median filter leaves of
    # Gaussian and shot noise scatters the short yellow arc's offset 0.5-1 px: the
    # largest EE error 41 mm (Gaussian 1) and 44 mm (shot 3) with the yellow's offset
    # alone, 17 and 22 mm with the offsets refitted with q from every sphere.
    got = _errors(seeded_poses[:6], family, severity)
    errors = np.array([error for error, _ in got])
    assert errors.max() <= bound_m, np.round(1e3 * errors, 1)


@pytest.mark.parametrize("family, bound_m", [("defocus_blur", 0.0175), ("motion_blur", 0.020)])
def test_a_wide_blurs_inside_is_the_spheres_own(seeded_poses, family, bound_m):
    # Severity 3 (edge_sigma 2-3 px). A ramp longer than the profile's reach, or a sphere
    # narrower than the blur, never gets down to the colour's darkest channel: half way
    # to that raised inside put the crossings outside the edge. With the inside at the
    # spheres' level (vision/soft_edges.py, wide_inside_level), a disk's curvature on its
    # ramps' own sigma, and a streak's offsets refitted with q: the largest EE error of
    # these eight poses 19.3 -> 15.8 mm (defocus), 25.2 -> 15.4 mm (motion); the
    # medians 10.1 -> 9.0 and 12.6 -> 11.8 mm.
    got = _errors(seeded_poses, family, 3)
    errors = np.array([error for error, _ in got])
    assert errors.max() <= bound_m, np.round(1e3 * errors, 1)


def _rim_offsets(poses, family, severity):
    """Moving spheres' outline points, radially, against their true circles (px).

    Per point its distance from its sphere's true image centre less the true radius, and
    whether it lies on the lower or upper quarter of the circle (image v down), over the
    silhouette points the fit reads from each denoised view.
    """
    est = JointEstimator()
    views = est._views
    lower, upper = [], []
    for p, frame in enumerate(poses):
        truth = frame.truth["colour"]
        centres = kinematics.sphere_jacobians(est.arm, truth.q)[0]
        uv, rho = est._stack.sphere_images(centres + BASE_IN_WORLD, est.radii)[:2]
        for c, im in enumerate(frame.images["colour"]):
            image = corruptions.corrupt(
                im, family, severity, stream(0, family, severity, p, "colour", c)
            )
            colour_frame = ColourFrame(image)
            assert colour_frame.conditioning.passes > 0
            outlines = views.outlines(colour_frame)
            for s in (1, 2, 3):
                outline = outlines[SPHERE_COLOUR[SPHERES[s]]]
                if outline is None:
                    continue
                d = outline.points[outline.silhouette] - uv[c, s]
                dr = np.linalg.norm(d, axis=1) - rho[c, s]
                angle = np.arctan2(d[:, 1], d[:, 0])
                keep = np.abs(dr) < 4.0
                lower.extend(dr[keep & (np.abs(angle - np.pi / 2) < np.pi / 4)])
                upper.extend(dr[keep & (np.abs(angle + np.pi / 2) < np.pi / 4)])
    return np.array(lower), np.array(upper)


def test_a_denoised_spheres_dark_lower_rim_is_in_its_outline(seeded_poses):
    # The spheres are lit from above; their lower part shows only the ambient light
    # (value about 20), which after the median filter has less than the noisy chroma
    # floor: the labels lost it. Gaussian noise severity 3, these eight poses at the
    # true q: the lower quarter's labelled points lay 1.1 px further inside their true
    # circles than the upper quarter's (mean -1.40 against -0.31 px), the EE median was
    # 16.2 mm. Placed where the darkest channel meets the background
    # (vision/denoised_edges.py): 0.18 px apart (-0.07 against 0.11), EE median 10.8 mm.
    lower, upper = _rim_offsets(seeded_poses, "gaussian_noise", 3)
    assert len(lower) > 100 and len(upper) > 100
    assert abs(lower.mean() - upper.mean()) <= 0.4, (lower.mean(), upper.mean())
    errors = np.array([error for error, _ in _errors(seeded_poses, "gaussian_noise", 3)])
    assert np.median(errors) <= 0.015, np.round(1e3 * errors, 1)


def test_a_streaks_crossings_are_modelled_per_normal(seeded_poses):
    # Motion blur severity 3: a one-sided streak's half-level crossings on a small disc
    # lie inside its (shifted) outline by up to 0.9 px where the normal is across the
    # streak and not at all behind it, which no curvature term fits. With the streak read
    # off the ramps and each point's crossing shift modelled (vision/soft_edges.py,
    # Streak), the EE median over these eight poses 12.5 -> 8.5 mm. Still flagged soft.
    got = _errors(seeded_poses, "motion_blur", 3)
    assert all("soft" in estimate.flags for _, estimate in got)
    errors = np.array([error for error, _ in got])
    assert np.median(errors) <= 0.0105, np.round(1e3 * errors, 1)


def _centre_errors(poses, family, severity):
    """Moving spheres' circle centres in noisy views less their clean views', px.

    Per view, the shift of the true circle (radius held) that fits the silhouette points
    the fit reads, in the noisy frame less that in the clean render (which leaves out
    the camera's offset and what the clean outline carries): its length.
    """
    est = JointEstimator()
    views = est._views
    out = []
    for p, frame in enumerate(poses):
        truth = frame.truth["colour"]
        centres = kinematics.sphere_jacobians(est.arm, truth.q)[0]
        uv, rho = est._stack.sphere_images(centres + BASE_IN_WORLD, est.radii)[:2]
        for c, im in enumerate(frame.images["colour"]):
            clean = ColourFrame(im)
            reference, inset = views.outlines(clean), views.inset(clean)
            image = corruptions.corrupt(
                im, family, severity, stream(0, family, severity, p, "colour", c)
            )
            noisy = views.outlines(ColourFrame(image))
            for s in (1, 2, 3):
                colour = SPHERE_COLOUR[SPHERES[s]]
                o, r = noisy[colour], reference[colour]
                if o is None or r is None or np.count_nonzero(o.silhouette) < 12:
                    continue
                ref = fit_circle_shift(r.points[r.silhouette], uv[c, s], rho[c, s] - inset)
                got = fit_circle_shift(o.points[o.silhouette], uv[c, s], rho[c, s])
                out.append(float(np.hypot(*(got - ref))))
    return np.array(out)


@pytest.mark.parametrize("family", ["gaussian_noise", "shot_noise"])
def test_a_noisy_frames_spheres_are_fitted_on_its_raw_pixels(seeded_poses, family):
    # Severity 3, these eight poses, 48 moving-sphere views. The crossings of the
    # median-filtered darkest channel (vision/denoised_edges.py) scattered the circles
    # fitted to them: median / 75th percentile of the centre's error 0.23 / 0.39 px
    # (Gaussian), 0.27 / 0.43 px (shot), EE median 10.8 and 8.3 mm. Shifted onto the
    # blurred disc fitted to the raw pixels about them (vision/noisy_discs.py): 0.14 /
    # 0.21 and 0.09 / 0.16 px, EE median 9.7 and 4.4 mm.
    errors = _centre_errors(seeded_poses, family, 3)
    assert len(errors) >= 40
    assert np.median(errors) <= 0.19, np.round(errors, 2)
    assert np.percentile(errors, 75) <= 0.30, np.round(errors, 2)
    if family == "shot_noise":
        ee = np.array([error for error, _ in _errors(seeded_poses, family, 3)])
        assert np.median(ee) <= 0.0065, np.round(1e3 * ee, 1)


def test_a_pixelated_frames_outlines_are_moved_to_the_scenes_edges(seeded_poses):
    # ImageNet-C's pixelation at severity 3 (PIL's box resize, factor 0.4): cells of
    # 2.5 px shown on blocks of 2 and 3, each edge up to a pixel off and the image 1/2 px
    # up and left. These eight poses' EE errors, mm, as read: 3.3 8.0 19.4 9.0 4.2 4.0
    # 7.0 14.5; with the refined outlines moved block by block to where the scene's
    # edges would be (FitSettings.block_unwarp): 3.2 5.3 9.7 4.9 3.0 5.3 5.5 2.0.
    got = np.array([e for e, _ in _errors(seeded_poses, "pixelate", 3)])
    assert np.median(got) <= 0.0065 and got.max() <= 0.013, np.round(1e3 * got, 1)
    plain = JointEstimator(settings=replace(FitSettings(), block_unwarp=False))
    before = np.array([e for e, _ in _errors(seeded_poses, "pixelate", 3, plain)])
    assert before.max() > 0.013  # the test can tell
