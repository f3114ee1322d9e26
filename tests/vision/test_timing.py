"""Stamps, repeated and blank frames, and the lag model (vision/timing.py and its users)."""

import numpy as np
import pytest

from armvision.io import InputError
from armvision.sim import World
from armvision.sim.trajectories import task21
from armvision.vision import timing
from armvision.vision.black import BlackJointEstimator
from armvision.vision.joints import JointEstimator
from armvision.vision.targets import TargetDetector

RATE = 30.0


def _image(value: int, seed: int | None = None) -> np.ndarray:
    if seed is None:
        return np.full((800, 800, 3), value, np.uint8)
    return np.random.default_rng(seed).integers(0, 256, (800, 800, 3), dtype=np.uint8)


def test_check_stamps_takes_two_finite_numbers():
    assert np.isnan(timing.check_stamps(None)).all()
    np.testing.assert_array_equal(timing.check_stamps((1, 2.5)), [1.0, 2.5])
    for bad in [(1.0,), (1.0, np.nan), (np.inf, 0.0), "now", (1.0, "x"), [1, 2, 3]]:
        with pytest.raises(InputError, match="stamps"):
            timing.check_stamps(bad)


def test_blank_and_fingerprints():
    assert timing.is_blank(_image(0)) and timing.is_blank(_image(178))
    speck = _image(0)
    speck[401, 403] = 1  # not on the sample grid: the full check finds it
    assert not timing.is_blank(speck)
    a, b = _image(0, seed=1), _image(0, seed=2)
    assert timing.fingerprint(a) == timing.fingerprint(a.copy()) != timing.fingerprint(b)


def test_frame_times_lag_and_staleness():
    a, b, c = (_image(0, seed=s) for s in range(3))
    first = timing.frame_times((a, b), np.array([1.0, 0.9]), None, None)
    assert first.time == 1.0 and first.lag == pytest.approx([0.0, 0.1])
    assert not first.stale.any()
    # Camera 2 repeats its image under a new stamp: it keeps its old time, and is stale.
    again = timing.frame_times((c, b), np.array([1.1, 1.1]), first.stamps, first.fingerprints)
    assert again.stale.tolist() == [False, True]
    assert again.stamps == pytest.approx([1.1, 0.9]) and again.lag == pytest.approx([0, 0.2])
    # A new image whose stamp did not advance is stale too.
    late = timing.frame_times((a, c), np.array([1.2, 0.9]), again.stamps, again.fingerprints)
    assert late.stale.tolist() == [False, True]
    # Without stamps, the images alone tell a repeat; no lag is known.
    bare = timing.frame_times((a, b), np.full(2, np.nan), None, (timing.fingerprint(a), 0))
    assert bare.stale.tolist() == [True, False] and np.isnan(bare.time)
    assert bare.lag.tolist() == [0.0, 0.0]
    blank = timing.frame_times((a, _image(0)), np.array([1.0, 1.0]), None, None)
    assert blank.stale.tolist() == [False, True]


def test_the_tracked_rate_smooths_and_the_shift_is_lag_times_rate():
    s = timing.TimeSettings(smoothing=0.5, max_lag_s=0.2, max_gap_s=1.0)
    assert timing.tracked_rate(np.array([0.1]), np.nan, None, s) is None
    first = timing.tracked_rate(np.array([0.1]), 0.1, None, s)
    np.testing.assert_allclose(first, [1.0])
    np.testing.assert_allclose(timing.tracked_rate(np.array([0.3]), 0.1, first, s), [2.0])
    assert timing.tracked_rate(np.array([0.1]), 2.0, first, s) is None  # too long ago
    shift = timing.lag_shift(np.array([1.0, -2.0]), np.array([0.0, 0.1]), s)
    np.testing.assert_allclose(shift, [[0, 0], [0.1, -0.2]])
    assert timing.lag_shift(None, np.array([0.0, 0.1]), s) is None
    assert timing.lag_shift(np.ones(2), np.zeros(2), s) is None
    assert timing.lag_shift(np.ones(2), np.array([0.0, 0.3]), s) is None  # beyond max_lag


@pytest.fixture(scope="module")
def moving():
    """Task 2.1's path with the targets moving: frames 0..N, each camera's image and t."""
    out = []
    with World("colour", targets=True) as colour, World("black", targets=True) as black:
        for i in range(24):
            t = (i + 1) / RATE
            frame = {}
            for name, world in (("colour", colour), ("black", black)):
                world.set_joint_command(task21(t))
                world.step(1.0 / RATE)
                frame[name] = (world.render(), world.truth())
            out.append(frame)
    return out


def _track(estimator, moving, world, lag, stamps=True):
    prev, out = None, []
    for i, frame in enumerate(moving):
        j = max(0, i - lag)
        (image1, _), truth = frame[world]
        (_, image2), truth2 = moving[j][world]
        given = (truth.t, truth2.t) if stamps else None
        prev = estimator.estimate(image1, image2, prev, stamps=given)
        out.append((prev, truth))
    return out


@pytest.mark.parametrize(
    "make, world",
    [(JointEstimator, "colour"), (lambda: BlackJointEstimator(fixed_q1=0.0), "black")],
)
def test_stamps_bridge_a_camera_two_frames_behind(moving, make, world):
    """With stamps the lag is modelled: the EE follows the newer image; without, it lags."""
    with_stamps = _track(make(), moving, world, lag=2)
    without = _track(make(), moving, world, lag=2, stamps=False)

    def ee_errors(run):
        return np.array([np.linalg.norm(e.ee_base - t.joints_base[3]) for e, t in run[-8:]])

    settled = with_stamps[-8:]
    assert all("stale" not in e.flags for e, _ in settled)  # the velocity has settled
    assert np.median(ee_errors(with_stamps)) < 0.5 * np.median(ee_errors(without))
    assert np.median(ee_errors(with_stamps)) < 0.015
    # Until the velocity is tracked through enough frames, a lagging pair is stale.
    assert "stale" in with_stamps[1][0].flags
    assert np.all(np.isfinite(settled[-1][0].rate)) and settled[-1][0].rate_frames >= 10


def test_the_targets_follow_the_newer_image_with_stamps(moving):
    run = _track(TargetDetector(), moving, "colour", lag=2)
    bare = _track(TargetDetector(), moving, "colour", lag=2, stamps=False)

    def errors(r):
        return [np.linalg.norm(e.target_base - t.target_base) for e, t in r[-8:]]

    assert not any(e.stale for e, _ in run[-8:]) and all(e.stale is False for e, _ in bare[-8:])
    assert np.median(errors(run)) < 0.5 * np.median(errors(bare))
    assert np.all(np.isfinite(run[-1][0].velocity_base))


@pytest.mark.parametrize(
    "make, world",
    [
        (JointEstimator, "colour"),
        (lambda: BlackJointEstimator(fixed_q1=0.0), "black"),
        (TargetDetector, "colour"),
    ],
)
def test_repeated_and_blank_frames_are_stale_never_a_crash(moving, make, world):
    estimator = make()
    (a, b), _ = moving[10][world]
    (c, _), truth = moving[11][world]
    first = estimator.estimate(a, b, None, stamps=(1.0, 1.0))
    repeated = estimator.estimate(c, b, first, stamps=(1.1, 1.1))  # new stamp, same image
    not_advanced = estimator.estimate(a, b, first, stamps=(1.0, 1.0))
    blank = estimator.estimate(c, np.zeros_like(b), first, stamps=(1.1, 1.1))
    unstamped = estimator.estimate(c, b, first)  # the images alone tell the repeat
    for est in (repeated, not_advanced, blank, unstamped):
        if hasattr(est, "flags"):
            assert est.flagged and "stale" in est.flags
        else:
            assert est.stale
    assert "stale" not in first.flags if hasattr(first, "flags") else not first.stale
