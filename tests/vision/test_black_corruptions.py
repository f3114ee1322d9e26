"""The black-arm estimator under fixed-seed image corruptions: accurate, or flagged.

Each case renders a few poses with the targets on, corrupts both cameras with their own
seeded stream (as the robustness benchmark does) and checks that every estimate is
within ``max(0.05 m, 3 ee_sigma_m)`` of the truth or flagged (no silent failure), and
that the median EE error is within the issue's bar for the severity.
"""

import cv2
import numpy as np
import pytest

from armvision import corruptions
from armvision.sim import World
from armvision.vision.black import BlackJointEstimator
from armvision.vision.dark import DarkFrame

#: q1 = 0 poses of the black arm (task 4.3).
POSES = [
    (0.0, 0.08, -0.38, 0.99),
    (0.0, 0.09, 0.16, 0.88),
    (0.0, -0.73, -1.12, -0.51),
    (0.0, 0.26, -0.09, 0.15),
]


@pytest.fixture(scope="module")
def views():
    with World("black", targets=True) as w:
        out = []
        for q in POSES:
            w.set_q(q)
            out.append((np.array(q), w.render(), w.truth().joints_base[3]))
        return out


@pytest.fixture(scope="module")
def estimator():
    return BlackJointEstimator(fixed_q1=0.0)


def corrupted(images, family, severity, pose):
    return [
        corruptions.corrupt(im, family, severity, np.random.default_rng([7, severity, pose, c]))
        for c, im in enumerate(images)
    ]


def errors_and_silent(views, estimator, family, severity):
    errors, silent, estimates = [], 0, []
    for p, (_, images, ee_true) in enumerate(views):
        est = estimator.estimate(*corrupted(images, family, severity, p))
        error = float(np.linalg.norm(est.ee_base - ee_true))
        errors.append(error)
        estimates.append(est)
        silent += int(error > max(0.05, 3 * est.ee_sigma_m) and not est.flagged)
    return np.array(errors), silent, estimates


@pytest.mark.slow
@pytest.mark.parametrize("severity", [1, 3])
def test_black_occluders_are_left_out_of_the_fit(views, estimator, severity):
    errors, silent, estimates = errors_and_silent(views, estimator, "occluders_black", severity)
    assert silent == 0
    assert np.median(errors) < 0.02
    # The occluders' outlines are not the arm's: the estimates say so.
    assert all("outliers" in e.flags for e in estimates)


def test_one_black_bar_across_the_arm_does_not_pull_the_fit(views, estimator):
    q, images, ee_true = views[0]
    clean = estimator.estimate(*images)
    image = images[0].copy()
    cv2.line(image, (330, 380), (540, 425), (10, 10, 10), 12)  # across link 3 in camera 1
    cv2.circle(image, (410, 230), 27, (10, 10, 10), -1)  # a disc in the sky
    est = estimator.estimate(image, images[1])
    assert np.linalg.norm(est.ee_base - ee_true) < 0.02
    assert est.flagged and "outliers" in est.flags
    assert np.linalg.norm(est.ee_base - clean.ee_base) < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("family", ["defocus_blur", "motion_blur"])
def test_blurred_views_are_accurate_or_flagged(views, estimator, family):
    errors, silent, _ = errors_and_silent(views, estimator, family, 1)
    assert silent == 0
    assert np.median(errors) < 0.02


def test_a_blurred_outline_is_measured_and_a_sharp_one_is_not(views):
    _, images, _ = views[0]
    sharp = DarkFrame(images[0])
    blurred = DarkFrame(corruptions.corrupt(images[0], "defocus_blur", 1, np.random.default_rng(0)))
    assert sharp.edge_px <= 1.5 and not sharp.blurred
    assert blurred.edge_px > 2.5 and blurred.blurred
    # The midpoint threshold keeps the thin links: the blurred dark area is near the sharp one.
    assert 0.8 < np.count_nonzero(blurred.dark) / np.count_nonzero(sharp.dark) < 1.3


@pytest.mark.parametrize("severity", [1, 3])
def test_pixelated_views_are_read_at_the_cells_half_level(views, estimator, severity):
    # ImageNet-C's pixelation (PIL's box both ways): a block mixing the arm with the sky
    # was dark only when the arm filled over 80 % of its cell, the outline was placed
    # only to its block, and at factor 0.4 the blocks show their cells up to a pixel
    # off. Median EE error on these poses at severities 1 and 3: 28 and 20 mm before;
    # 8.2 and 11.6 classified at the half level and unwarped; 3.4 and 5.2 read at the
    # ramps' half levels too. Flagged: the sigma does not know the cells' loss.
    errors, silent, estimates = errors_and_silent(views, estimator, "pixelate", severity)
    assert silent == 0
    assert np.median(errors) < 0.008
    assert max(errors) < 0.025
    assert all("soft" in e.flags for e in estimates)
    frames = estimator.frames(*corrupted(views[0][1], "pixelate", severity, 0))
    assert all(frame.grid is not None for frame in frames)
    assert all(frame.grid is None for frame in estimator.frames(*views[0][1]))


def test_clean_views_take_the_plain_path(views, estimator):
    for _, images, ee_true in views:
        est = estimator.estimate(*images)
        assert not est.flagged
        assert np.linalg.norm(est.ee_base - ee_true) < 0.02


def test_what_the_denoiser_leaves_of_the_noise_is_not_outline(views, estimator):
    # Gaussian noise sigma 46 (severity 3): the median filter leaves dark specks and
    # pinholes whose boundaries took boundary points from the arm's outline and pulled
    # the fit. On these 4 poses, before the specks were left out: 9.6 % of the
    # silhouette points more than 3 px off the model at the true q, EE errors 8.5,
    # 12.5, 28.6 and 185 mm; after: 5.5 %, 6.6, 15.2, 16.9 and 6.0 mm.
    off, total, errors = 0, 0, []
    for p, (q, images, ee_true) in enumerate(views):
        noisy = corrupted(images, "gaussian_noise", 3, p)
        frames = estimator.frames(*noisy)
        for frame in frames:
            assert frame.conditioning.passes > 0
            least = frame.thresholds.noisy_min_area_px
            assert all(cv2.contourArea(c.reshape(-1, 1, 2)) >= least for c in frame._contours())
        obs = estimator._observations(frames, [True, True])
        uncut = ~estimator._cut_by_scene(obs, q)
        residuals = estimator._residuals(estimator._params(q, np.zeros((2, 2))), obs.subset(uncut))
        off += int(np.count_nonzero(np.abs(residuals[0]) > 3.0))
        total += residuals[0].size
        errors.append(float(np.linalg.norm(estimator.estimate(*noisy).ee_base - ee_true)))
    assert off / total < 0.075
    assert max(errors) < 0.03
