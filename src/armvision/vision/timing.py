"""When each camera's image was taken: stamps, repeated and blank frames, tracked motion.

Pure numpy, shared by the colour and black-arm joint estimators and the target detector.
The coursework's two cameras are published by separate nodes, so the two images of a
pair can be frames apart while the arm and the targets move, and a camera can repeat its
last frame or deliver a blank one. Given each image's stamp (optional, seconds on any
common clock), an estimator:

- takes the pair's **time** as the newer stamp, and each camera's **lag** as how much
  older its image is (:func:`frame_times`);
- models a lagging camera's image at the state extrapolated back by that lag with the
  velocity tracked from its previous estimates (:func:`tracked_rate`), so the estimate
  is of the newer image's instant;
- calls a camera's image **stale** when it is identical to that camera's previous one
  (:func:`fingerprint`) or its stamp did not advance, and **blank** when it is one
  uniform value (:func:`is_blank`); such estimates are flagged (``stale``). An image
  identical to the previous one keeps the previous one's time, whatever its stamp says.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from armvision.io import InputError

Array = np.ndarray


@dataclass(frozen=True)
class TimeSettings:
    """How stamps and the tracked motion are used.

    Attributes
    ----------
    smoothing : float
        Weight of the newest step in the tracked velocity (exponential smoothing,
        dimensionless, 0-1]; 1: the last step alone. The velocity comes from the
        estimates it corrects, so it closes a loop: its error moves a lagging camera's
        model, which moves the next estimate. The loop's gain grows with the lag times
        the smoothing; 0.6 diverged at 2 frames of lag (30 Hz), 0.2 holds at 3
        (``benchmarks/time_faults.py``).
    max_lag_s : float
        Lags beyond this are not modelled (the loop above would not hold), s: the
        estimate is flagged ``stale`` (default: 3 frames at 30 Hz, and a little).
    max_gap_s : float
        A previous estimate older than this gives no velocity, s.
    min_rate_frames : int
        A lagging camera's estimate is flagged ``stale`` until the velocity has been
        tracked through this many stamped estimates (the smoothing's start-up, while
        the velocity still carries the errors of the first, unbridged frames).
    """

    smoothing: float = 0.2
    max_lag_s: float = 0.11
    max_gap_s: float = 0.5
    min_rate_frames: int = 10


TIME = TimeSettings()


def check_stamps(stamps: Any) -> Array:
    """``stamps`` as a (2,) float array of seconds (NaN: none given).

    Raises
    ------
    InputError
        Not two finite numbers.
    """
    if stamps is None:
        return np.full(2, np.nan)
    try:
        out = np.asarray(stamps, dtype=float).reshape(-1)
    except (TypeError, ValueError) as error:
        raise InputError(f"stamps must be two numbers (s), got {stamps!r}") from error
    if out.shape != (2,) or not np.all(np.isfinite(out)):
        raise InputError(
            f"stamps must be two finite numbers, camera 1's and camera 2's (s), got {stamps!r}"
        )
    return out


#: Rows of an image its fingerprint reads: every this-many-th (a repeated frame is
#: identical in all of them; two different frames of a moving scene agreeing in every
#: sampled row do not happen). A sixteenth of the bytes: well under 0.1 ms, not 0.6.
FINGERPRINT_ROW_STEP = 16


def fingerprint(image: Array) -> int:
    """A checksum (CRC-32) of every :data:`FINGERPRINT_ROW_STEP`-th row of the image.

    Equal for a repeated frame.
    """
    rows = np.ascontiguousarray(image[3::FINGERPRINT_ROW_STEP])
    return zlib.crc32(rows.data)


def is_blank(image: Array) -> bool:
    """True when every pixel of the image has one value (a camera that sent nothing)."""
    sample = image[::97, ::89]  # 81 pixels: any real image varies among them
    if sample.min() != sample.max():
        return False
    return bool(image.min() == image.max())


@dataclass(frozen=True)
class FrameTimes:
    """What the stamps and the images say about one pair.

    Attributes
    ----------
    stamps : ndarray, shape (2,), s
        When each camera's image was taken (NaN: not known); a repeated image keeps the
        time it first came with.
    time : float
        The pair's instant, the newer stamp, s (NaN: not known).
    lag : ndarray, shape (2,), s
        How much older each camera's image is than ``time`` (zero: not known).
    stale : ndarray, shape (2,), bool
        The camera repeated its previous image, its stamp did not advance, or its image
        is blank.
    fingerprints : tuple of int
        :func:`fingerprint` of each image.
    """

    stamps: Array
    time: float
    lag: Array
    stale: Array
    fingerprints: tuple[int, int]


def frame_times(
    images: tuple[Array, Array],
    stamps: Array,
    prev_stamps: Array | None,
    prev_fingerprints: tuple[int, int] | None,
) -> FrameTimes:
    """Each image's time and staleness against the previous estimate's.

    Parameters
    ----------
    images : tuple of ndarray, (H, W, 3) uint8
    stamps : ndarray, shape (2,), s
        The stamps handed in (NaN: none).
    prev_stamps : ndarray, shape (2,), s, or None
        The previous estimate's :attr:`FrameTimes.stamps`.
    prev_fingerprints : tuple of int, or None
        The previous estimate's fingerprints.
    """
    prints = (fingerprint(images[0]), fingerprint(images[1]))
    times = np.array(stamps, dtype=float)
    stale = np.array([is_blank(image) for image in images])
    for c in range(2):
        if prev_fingerprints is not None and prints[c] == prev_fingerprints[c]:
            stale[c] = True
            if prev_stamps is not None and np.isfinite(prev_stamps[c]):
                times[c] = min(times[c], prev_stamps[c]) if np.isfinite(times[c]) else np.nan
        if prev_stamps is not None and np.isfinite(prev_stamps[c]) and times[c] <= prev_stamps[c]:
            stale[c] = True
    known = np.isfinite(times)
    time = float(np.max(times[known])) if known.any() else float("nan")
    lag = np.where(known, time - times, 0.0) if known.all() else np.zeros(2)
    return FrameTimes(times, time, lag, stale, prints)


@dataclass(frozen=True)
class PairTiming:
    """How an estimator treats one pair in time (:func:`pair_timing`).

    Attributes
    ----------
    times : FrameTimes
    rate : ndarray, shape (K,), or None
        The velocity tracked to the previous estimate (rad/s or m/s); None: not known.
    shift : ndarray, shape (2, K), or None
        :func:`lag_shift`: how far back each camera's image shows the state.
    stale : bool
        Flag the estimate ``stale``: a stale image, a lag beyond ``max_lag_s``, or a
        lag the velocity cannot yet bridge (unknown, or tracked through fewer than
        ``min_rate_frames`` estimates).
    """

    times: FrameTimes
    rate: Array | None
    shift: Array | None
    stale: bool


def pair_timing(
    images: tuple[Array, Array],
    stamps: Any,
    prev: Any,
    prev_rate: Array | None,
    settings: TimeSettings = TIME,
) -> PairTiming:
    """Times, lag model and staleness of one pair against the previous estimate.

    Parameters
    ----------
    images : tuple of ndarray
    stamps : pair of float, s, or None
        As handed to the estimator (checked by :func:`check_stamps`).
    prev : JointEstimate or TargetEstimate or None
        The previous estimate (its ``stamps``, ``fingerprints``, ``rate_frames``).
    prev_rate : ndarray, shape (K,), or None
        Its tracked velocity (NaN entries: not known).
    """
    times = frame_times(
        images,
        check_stamps(stamps),
        None if prev is None else prev.stamps,
        None if prev is None else prev.fingerprints,
    )
    rate = None
    if prev_rate is not None and np.all(np.isfinite(prev_rate)):
        rate = np.asarray(prev_rate, float).reshape(-1)
    shift = lag_shift(rate, times.lag, settings)
    lags = bool(np.any(times.lag > 0))
    young = rate is None or prev is None or prev.rate_frames < settings.min_rate_frames
    stale = (
        bool(times.stale.any()) or bool(np.any(times.lag > settings.max_lag_s)) or (lags and young)
    )
    return PairTiming(times, rate, shift, stale)


def next_rate(
    pair: PairTiming,
    step: Array,
    prev: Any,
    settings: TimeSettings = TIME,
) -> tuple[Array, int]:
    """The velocity tracked through this estimate and through how many estimates.

    ``step`` (K,) is the change since ``prev`` (angles wrapped). Returns the velocity
    (K,) (NaN: not known) and its count (0: not known).
    """
    dt = pair.times.time - (np.nan if prev is None else prev.time)
    rate = tracked_rate(step, dt, pair.rate, settings)
    if rate is None:
        return np.full(np.size(step), np.nan), 0
    count = 0 if pair.rate is None or prev is None else prev.rate_frames
    return rate, count + (1 if np.isfinite(dt) and dt > 0 else 0)


def tracked_rate(
    step: Array,
    dt: float,
    prev_rate: Array | None,
    settings: TimeSettings = TIME,
) -> Array | None:
    """The velocity tracked through this estimate: the step over its time, smoothed.

    Parameters
    ----------
    step : ndarray, shape (K,)
        Change of the state since the previous estimate (angles wrapped), rad or m.
    dt : float
        Time between the two estimates, s (not positive or NaN: no new information).
    prev_rate : ndarray, shape (K,), or None
        The previous estimate's velocity.

    Returns
    -------
    ndarray, shape (K,), or None
        rad/s or m/s; None when no velocity is known.
    """
    prev_ok = prev_rate is not None and bool(np.all(np.isfinite(prev_rate)))
    if not (np.isfinite(dt) and 0.0 < dt <= settings.max_gap_s):
        return np.asarray(prev_rate, float) if prev_ok and dt == 0.0 else None
    raw = np.asarray(step, float) / dt
    if not prev_ok:
        return raw
    a = settings.smoothing
    return a * raw + (1.0 - a) * np.asarray(prev_rate, float)


def lag_shift(rate: Array | None, lag: Array, settings: TimeSettings = TIME) -> Array | None:
    """How far back each camera's image shows the state: ``rate * lag`` per camera.

    Returns ``(2, K)`` (rad or m), or None when nothing lags or no velocity is known or
    a lag exceeds ``max_lag_s``.
    """
    if rate is None or not np.any(lag > 0) or np.any(lag > settings.max_lag_s):
        return None
    return np.asarray(lag, float)[:, None] * np.asarray(rate, float)[None, :]
