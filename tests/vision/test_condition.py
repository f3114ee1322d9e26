"""Image conditioning (vision/condition.py) and the estimators that survive corruption.

Every corrupted case is a fixed-seed corruption of one rendered pose: the estimate must
be within the stated bound of the truth, or flagged.
"""

import numpy as np
import pytest

from armvision import corruptions
from armvision.sim import World
from armvision.vision import condition as C
from armvision.vision.black import BlackJointEstimator
from armvision.vision.estimates import TargetEstimate
from armvision.vision.joints import JointEstimator
from armvision.vision.targets import TargetDetector

Q = [0.4, 0.6, -0.5, 0.7]


@pytest.fixture(scope="module")
def colour():
    with World("colour", targets=True) as w:
        w.set_time(7.0)
        w.set_q(Q)
        yield w.render(), w.truth()


@pytest.fixture(scope="module")
def black():
    with World("black", targets=True) as w:
        w.set_time(7.0)
        w.set_q([0.0, *Q[1:]])
        yield w.render(), w.truth()


def corrupted(images, family, severity, seed=0):
    return tuple(
        corruptions.corrupt(im, family, severity, np.random.default_rng([seed, c]))
        for c, im in enumerate(images)
    )


def test_a_clean_render_is_left_as_it_is(colour, black):
    for image in (*colour[0], *black[0]):
        out, done = C.condition(image)
        assert out is image
        assert not done.changed and done.noise < 1.0 and done.passes == 0


def test_noise_is_measured_and_filtered(colour):
    image = colour[0][0]
    noised = corrupted((image,), "gaussian_noise", 1)[0]  # sigma 20 grey levels
    sigma, _ = C.measure_noise(noised)
    assert 17 < sigma < 23
    out, done = C.condition(noised)
    assert done.passes >= 1 and done.residual_noise <= C.CONDITION.max_noise
    salted = corrupted((image,), "impulse_noise", 1)[0]  # 3 % of values 0 or 255
    assert C.measure_noise(salted)[1] > 0.01
    assert C.condition(salted)[1].passes >= 1


@pytest.mark.parametrize(
    "family, severity",
    [("dim_light", 4), ("contrast", 3), ("brightness", 3), ("colour_cast", 4)],
)
def test_levels_are_put_back(colour, family, severity):
    image = colour[0][0]
    out, done = C.condition(corrupted((image,), family, severity)[0])
    assert np.any(done.gain != 1.0)
    sky = np.median(out.reshape(-1, 3), axis=0)
    assert np.all(np.abs(sky - C.SKY) <= 6), sky
    assert np.percentile(out.max(axis=2), 0.05) <= 20  # the links black again


def test_what_is_not_a_scene_is_left_alone():
    blank = np.zeros((800, 800, 3), np.uint8)
    assert C.condition(blank)[0] is blank
    orange = np.full((800, 800, 3), (9, 102, 201), np.uint8)  # no sky: nothing to map to
    assert C.condition(orange)[0] is orange


def _ee_error(est, truth):
    return float(np.linalg.norm(est.ee_base - truth.joints_base[3]))


@pytest.mark.parametrize(
    "family, severity, bound_m",
    [
        ("gaussian_noise", 1, 0.03),
        ("shot_noise", 2, 0.03),
        ("impulse_noise", 2, 0.03),
        ("contrast", 3, 0.01),
        ("brightness", 3, 0.01),
        ("dim_light", 5, 0.01),
        ("colour_cast", 3, 0.01),
    ],
)
def test_colour_joints_survive_or_flag(colour, family, severity, bound_m):
    images, truth = colour
    est = JointEstimator().estimate(*corrupted(images, family, severity))
    assert _ee_error(est, truth) <= bound_m or est.flagged


@pytest.mark.parametrize(
    "family, severity", [("gaussian_noise", 1), ("contrast", 3), ("brightness", 3)]
)
def test_black_arm_survives_or_flags(black, family, severity):
    images, truth = black
    est = BlackJointEstimator(fixed_q1=0.0).estimate(*corrupted(images, family, severity))
    assert _ee_error(est, truth) <= 0.02 or est.flagged


def test_clean_targets_carry_a_sigma_and_no_flag(colour):
    images, truth = colour
    est = TargetDetector().estimate(*images)
    error = np.linalg.norm(est.target_base - truth.target_base)
    assert not est.target_flagged and not est.box_flagged
    assert 0.0005 < est.target_sigma_m < 0.05 and 0.0005 < est.box_sigma_m < 0.05
    assert error <= 3 * est.target_sigma_m + 0.005
    out = est.as_dict()
    assert out["target_flagged"] is False and out["box_flagged"] is False
    assert out["target_sigma_m"] == pytest.approx(est.target_sigma_m)


@pytest.mark.parametrize(
    "family, severity", [("gaussian_noise", 1), ("contrast", 3), ("dim_light", 5)]
)
def test_targets_survive_or_flag(colour, family, severity):
    images, truth = colour
    est = TargetDetector().estimate(*corrupted(images, family, severity))
    if est.target_base is None:
        assert est.target_flagged
        return
    error = np.linalg.norm(est.target_base - truth.target_base)
    assert error <= 0.02 or est.target_flagged


def test_nothing_found_is_flagged():
    est = TargetEstimate.nothing()
    assert est.target_flagged and est.box_flagged
    out = est.as_dict()
    assert out["target_sigma_m"] is None and out["box_flagged"] is True
