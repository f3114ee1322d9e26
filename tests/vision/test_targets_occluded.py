"""The target detector's second look for an object it lost (targets_occluded.py).

A shape of the sky's grey over part of a target, or a denoised target's shaded side,
reads as background inside it: the checks rejected every fit with it there and the
object was lost (None), though plainly in view.
"""

import cv2
import numpy as np
import pytest
from _scenes import render_scenes

from armvision import corruptions
from armvision.camera import CAMERAS, project
from armvision.robot import BASE_IN_WORLD
from armvision.tasks.robustness import stream
from armvision.vision.targets import TargetDetector


@pytest.fixture(scope="module")
def scenes():
    """Four of the robustness benchmark's scenes (time s, pose rad), with the truth."""
    return render_scenes(
        (
            ("arm below", 38.196, [-0.865, -0.986, -0.533, -0.126]),
            ("arm by the sphere", 37.283, [-0.93, -1.125, 1.248, 0.46]),
            ("arm left", 34.807, [-0.151, -0.506, 0.259, -0.089]),
            ("arm up", 11.549, [0.75, -1.269, -0.365, 0.643]),
        )
    )


def error(p, truth):
    return np.inf if p is None else float(np.linalg.norm(p - truth))


def grey_disc(images, camera, centre_base, offset_px, radius_px=10):
    """``images`` with a disc of the sky's grey over ``centre_base``'s image, moved by
    ``offset_px``, in ``camera`` (0 or 1)."""
    out = [im.copy() for im in images]
    uv = project(CAMERAS[camera], centre_base + BASE_IN_WORLD).reshape(-1)
    centre = (int(uv[0]) + offset_px[0], int(uv[1]) + offset_px[1])
    cv2.circle(out[camera], centre, radius_px, corruptions.SKY_GREY, -1)
    return out


def assert_identity(estimate, truth):
    assert error(estimate.target_base, truth.target_base) < error(
        estimate.target_base, truth.box_base
    )
    assert error(estimate.box_base, truth.box_base) < error(estimate.box_base, truth.target_base)


@pytest.mark.parametrize("camera, offset", [(0, (8, 8)), (0, (-8, 6)), (1, (0, 10))])
def test_a_sphere_partly_hidden_by_sky_grey_is_found(scenes, camera, offset):
    # A 10 px grey disc over a third to a half of the 10.6 px sphere in one view: the
    # sphere was lost (None) in every case.
    images, truth = scenes["arm below"]
    estimate = TargetDetector().estimate(*grey_disc(images, camera, truth.target_base, offset))
    assert error(estimate.target_base, truth.target_base) < 0.03  # 4-11 mm
    assert error(estimate.box_base, truth.box_base) < 0.03
    assert estimate.target_flagged  # how much of it is hidden is not known
    assert_identity(estimate, truth)


def test_a_box_partly_hidden_by_sky_grey_is_found(scenes):
    images, truth = scenes["arm by the sphere"]
    estimate = TargetDetector().estimate(*grey_disc(images, 0, truth.box_base, (8, 8)))
    assert error(estimate.box_base, truth.box_base) < 0.04  # 11 mm
    assert error(estimate.target_base, truth.target_base) < 0.02
    assert estimate.box_flagged
    assert_identity(estimate, truth)


def test_a_noisy_spheres_lit_cap_is_enough_to_find_it(scenes):
    # Gaussian noise at severity 3: the denoised sphere's shaded half reads as the sky
    # and the sphere was lost; its lit cap and the other view place it.
    images, truth = scenes["arm left"]
    noisy = [
        corruptions.gaussian_noise(im, 3, np.random.default_rng(seed))
        for seed, im in zip((7, 8), images, strict=True)
    ]
    estimate = TargetDetector().estimate(*noisy)
    assert error(estimate.target_base, truth.target_base) < 0.03  # 5 mm
    assert error(estimate.box_base, truth.box_base) < 0.04
    assert estimate.target_flagged
    assert_identity(estimate, truth)


def test_a_noisy_box_is_found_among_the_blobs_beside_the_sphere(scenes):
    # The benchmark's Gaussian noise at severity 2 on its pose 11 (its own streams): the
    # box was lost; the centroid of all the orange boundary outside the sphere, specks
    # of noise included, started it 1.2-1.6 m off. Among the blobs one by one it is found.
    images, truth = scenes["arm up"]
    noisy = [
        corruptions.gaussian_noise(im, 2, stream(0, "gaussian_noise", 2, 11, "colour", c))
        for c, im in enumerate(images)
    ]
    estimate = TargetDetector().estimate(*noisy)
    assert error(estimate.box_base, truth.box_base) < 0.04  # 11 mm
    assert error(estimate.target_base, truth.target_base) < 0.05  # 25 mm, as before
    assert estimate.box_flagged and estimate.target_flagged  # denoised blob points
    assert_identity(estimate, truth)


def test_an_orange_disc_is_not_taken_for_a_lost_sphere(scenes):
    # Orange occluders at severity 3 cut the sphere from both views; a disc of them
    # beside the arm in one view, with orange near where the other view would show it,
    # made a sphere 10-13 m off when one view's estimate alone was let through.
    images, truth = scenes["arm left"]
    shown = [
        corruptions.occluders_orange(im, 3, np.random.default_rng(4 + c))
        for c, im in enumerate(images)
    ]
    estimate = TargetDetector().estimate(*shown)
    assert estimate.target_base is None or error(estimate.target_base, truth.target_base) < 0.1
    assert error(estimate.box_base, truth.box_base) < 0.03


def test_a_clean_render_never_needs_the_second_look(scenes, monkeypatch):
    # The second look is for an object the search lost; clean estimates are unchanged.
    images, truth = scenes["arm below"]
    detector = TargetDetector()

    def refuse(*args, **kwargs):
        raise AssertionError("the second look ran on a clean render")

    monkeypatch.setattr(detector._occluded_search, "fit", refuse)
    estimate = detector.estimate(*images)
    assert error(estimate.target_base, truth.target_base) < 0.01


# -- an object seen in one view, placed where the other view shows its outline ----------


@pytest.fixture(scope="module")
def benchmark_scenes():
    """Four more of the robustness benchmark's scenes (its poses 4 and 12 of seed 0, 4 and
    18 of seed 1), with the truth."""
    return render_scenes(
        (
            ("box by a disc", 31.967, [-0.052, 0.442, -0.801, 0.2]),
            ("sphere by the red sphere", 34.781, [1.032, -0.278, 0.337, 0.723]),
            ("targets apart", 3.2971576, [-0.601542, 0.564063, -0.884305, 0.881357]),
            ("box right of the sphere", 5.5859899, [-0.844051, 0.638108, -0.779793, 0.39883]),
        )
    )


def corrupted(images, family, severity, seed, pose):
    """``images`` corrupted as the benchmark's ``pose`` of ``seed`` is (its own streams)."""
    return [
        corruptions.corrupt(im, family, severity, stream(seed, family, severity, pose, "colour", c))
        for c, im in enumerate(images)
    ]


def test_a_sphere_cut_by_an_orange_bar_is_placed_where_both_views_show_its_outline(scenes):
    # Orange occluders at severity 1 (the benchmark's pose 0): a bar over half the sphere
    # in camera 1 merges with it into one blob with no circle of its own; camera 2's circle
    # alone, at the distance its size gives, fitted to the bar's edges 20 px off, and the
    # sphere was lost. Along camera 2's ray, the distance where camera 1's arcs lie on the
    # predicted circle places it.
    images, truth = scenes["arm left"]
    estimate = TargetDetector().estimate(*corrupted(images, "occluders_orange", 1, 0, 0))
    assert error(estimate.target_base, truth.target_base) < 0.15  # 97 mm: half hidden
    assert error(estimate.box_base, truth.box_base) < 0.03
    assert estimate.target_flagged
    assert_identity(estimate, truth)


@pytest.mark.parametrize(
    "scene, seed, pose",
    [("arm left", 0, 0), ("sphere by the red sphere", 0, 12), ("targets apart", 1, 4)],
)
def test_a_noisy_spheres_cap_and_the_other_views_arc_place_it(
    scenes, benchmark_scenes, scene, seed, pose
):
    # Gaussian noise at severity 3: the denoised sphere is a cap in both views, its
    # circles 25-30 % too small, so no pair of them makes one sphere; on its ray at the
    # distance its size gave, it was lost (poses 0 and 4: the fit slid 27 px off in the
    # other view) or put 17 m off, seen in one view (pose 12).
    images, truth = {**scenes, **benchmark_scenes}[scene]
    estimate = TargetDetector().estimate(*corrupted(images, "gaussian_noise", 3, seed, pose))
    assert error(estimate.target_base, truth.target_base) < 0.06  # 18-35 mm
    assert error(estimate.box_base, truth.box_base) < 0.04
    assert estimate.target_flagged
    assert_identity(estimate, truth)


def test_a_box_merged_with_an_orange_disc_is_not_fitted_to_the_spheres_outline(
    benchmark_scenes,
):
    # Orange occluders at severity 2 (the benchmark's pose 4): in camera 1 the box's blob
    # merges with a disc; the box seen in camera 2 alone was fitted to the sphere's outline
    # in camera 1 (its image centre inside the sphere's), 1.9 m off. Looked for again,
    # along camera 2's ray where camera 1 shows its edges.
    images, truth = benchmark_scenes["box by a disc"]
    estimate = TargetDetector().estimate(*corrupted(images, "occluders_orange", 2, 0, 4))
    assert error(estimate.box_base, truth.box_base) < 0.05  # 18 mm
    assert error(estimate.target_base, truth.target_base) < 0.02
    assert estimate.box_flagged
    assert_identity(estimate, truth)


def test_a_box_seen_in_one_view_is_not_swapped_for_orange_bars_seen_in_both(benchmark_scenes):
    # Orange occluders at severity 3 (seed 1, pose 18): the blob-by-blob search finds the
    # box in camera 2 only (in camera 1 an occluder touches it), 25 mm off. Looked for again
    # as lost, a "box" of orange bars seen in both views, 12 m off, passed every test; the
    # second look may only move it along camera 2's ray, where it was seen.
    images, truth = benchmark_scenes["box right of the sphere"]
    estimate = TargetDetector().estimate(*corrupted(images, "occluders_orange", 3, 1, 18))
    assert error(estimate.box_base, truth.box_base) < 0.05  # 25 mm
    assert error(estimate.target_base, truth.target_base) < 0.02
    assert estimate.box_flagged
    assert_identity(estimate, truth)


# -- what the searches must never do: crash, or trust an object seen in one view ---------


@pytest.fixture(scope="module")
def far_scenes():
    """The benchmark's pose 18 of seed 0 and pose 14 of seed 1 (full precision)."""
    return render_scenes(
        (
            (
                "arm folded down",
                19.780758228379778,
                [
                    -0.6292719215617005,
                    -0.28773213448713175,
                    -1.3406696739138366,
                    -1.2895440858733278,
                ],
            ),
            (
                "arm raised",
                33.24975915608586,
                [0.020907566266862077, 0.9708053893194375, 0.9055510680966776, -0.5873446315510755],
            ),
        )
    )


def test_a_fit_flung_far_by_noise_is_not_slid_along_its_ray(far_scenes):
    # Gaussian noise at severity 4 (seed 0, pose 18): a fit put an object so far away
    # that sliding it along its ray in 2 cm steps asked for 148 GiB (a crash in the
    # benchmark's cell). Such a fit is not slid; the estimate is found, flagged.
    images, truth = far_scenes["arm folded down"]
    estimate = TargetDetector().estimate(*corrupted(images, "gaussian_noise", 4, 0, 18))
    assert error(estimate.target_base, truth.target_base) < 0.1  # 36 mm
    assert error(estimate.box_base, truth.box_base) < 0.05  # 11 mm
    assert estimate.target_flagged and estimate.box_flagged


def test_an_object_seen_in_one_view_is_flagged(far_scenes):
    # Sky-grey occluders at severity 5 (seed 1, pose 14): bars over the box in camera 2
    # hide it; camera 1's image of it, clipped by another, put it 0.9 m too far with a
    # sigma of 22 mm. Its distance rests on one image's size: flagged.
    images, truth = far_scenes["arm raised"]
    estimate = TargetDetector().estimate(*corrupted(images, "occluders_grey", 5, 1, 14))
    assert estimate.box_seen.sum() == 1
    assert estimate.box_flagged
    sphere = error(estimate.target_base, truth.target_base)  # 52 mm, seen in both
    assert estimate.target_flagged or sphere < max(0.10, 3 * estimate.target_sigma_m)
