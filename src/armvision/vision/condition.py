"""Image conditioning: undo what a real camera did to a frame before it is segmented.

The front ends (:mod:`armvision.vision.segment`, :mod:`armvision.vision.dark`) threshold
hue, saturation and value at levels measured on clean renders. A real camera breaks
them in two ways, and both are measured from the image itself:

- **Noise.** White, photon or salt-and-pepper noise puts saturated speckle on the dark
  ground (hue noise at a low value is full saturation) and breaks every outline. The
  noise is measured from the differences of neighbouring pixels along sampled rows (the
  sigma their mean absolute value implies, and the fraction of isolated spikes); a noisy
  image is median-filtered, pass after pass with the kernel chosen by the noise still
  measured, until what is left is below :attr:`ConditionSettings.max_noise`.
- **Levels.** The scene has two references whose values a clean render always shows: the
  sky, most of every view, is grey 178 in every channel whatever the light (SPEC section
  4), and the black links are within a few levels of 0. Dim light, added brightness, lost
  contrast and a colour cast move them. When the sky's median or the darkest values are
  off, each channel is mapped by the affine map that puts them back (this inverts a
  gain, a contrast factor and a white-balance error exactly). A brighter sky with lifted
  black is light added to every value (hue and saturation kept, the sky clipped): the
  map is then applied to the value channel alone.

A clean render is returned as it is (the same array, not a copy), so clean figures are
unchanged; only the measurement is spent (about 0.07 ms of CPU time per 800 x 800 image,
``condition`` on a clean render; 0.2 ms before the measurement was trimmed).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

Array = np.ndarray

#: The sky's grey in every channel, and the black links' level (SPEC section 4).
SKY = 178.0
BLACK = 3.0


@dataclass(frozen=True)
class ConditionSettings:
    """When an image counts as noisy or off-level, and how it is put right.

    Attributes
    ----------
    row_step : int
        Rows sampled for the measurements, px (every ``row_step``-th row, full width).
    max_noise : float
        Robust noise sigma (grey levels) below which an image is left unfiltered.
    max_spikes : float
        Fraction of isolated spikes (a value differing from both horizontal neighbours
        by more than ``spike_levels`` the same way) below which an image is unfiltered.
    spike_levels : int
    max_passes : int
        Most median-filter passes.
    sky_tolerance : float
        An image whose channels' medians (the sky) are all within this of 178 is at
        level, and left as it is.
    max_black : float
        The darkest values (the ``black_percentile`` of every pixel's brightest
        channel) at or below this are at level: the map is then a pure gain.
    black_percentile : float
        Percent.
    min_range : float
        Below this spread between the sky's median and the darkest values (grey levels)
        the image has nothing to map (blank, or contrast beyond recovery): left as it is.
    max_cast : float
        The smallest ratio of the darkest to the brightest channel's median for the median
        to be the sky under a colour cast (a white-balance error is at most 1.5x apart).
    """

    row_step: int = 12
    max_noise: float = 3.0
    max_spikes: float = 0.002
    spike_levels: int = 60
    max_passes: int = 3
    sky_tolerance: float = 4.0
    max_black: float = 16.0
    black_percentile: float = 0.05
    min_range: float = 6.0
    max_cast: float = 0.4


CONDITION = ConditionSettings()


@dataclass(frozen=True)
class Conditioning:
    """What was measured in an image and what was done to it.

    Attributes
    ----------
    noise : float
        Robust noise sigma measured before filtering, grey levels.
    spikes : float
        Fraction of isolated spikes before filtering.
    residual_noise : float
        The same sigma after filtering, grey levels.
    passes : int
        Median-filter passes applied.
    gain : ndarray, shape (3,)
        Per-channel gain of the level map (ones: none applied).
    """

    noise: float
    spikes: float
    residual_noise: float
    passes: int
    gain: Array

    @property
    def changed(self) -> bool:
        """True when the image was filtered or its levels mapped."""
        return self.passes > 0 or bool(np.any(self.gain != 1.0))


def measure_noise(image: Array, settings: ConditionSettings = CONDITION) -> tuple[float, float]:
    """Noise sigma (grey levels) and spike fraction of a (H, W, 3) uint8 image.

    From the horizontal differences of every ``row_step``-th row: sigma is sqrt(pi / 2)
    times their mean absolute value (each clipped at ``spike_levels``) over sqrt 2, the
    Gaussian sigma that mean implies (a clean render, flat almost everywhere, gives well
    under 1); a spike is a value beyond ``spike_levels`` of both neighbours, the same
    way.
    """
    # The sampled rows as a view (each row's bytes are contiguous, which is all OpenCV
    # needs): no copy. d[:, k] = |row[k + 3] - row[k]|: for the value x = row[k + 3],
    # its left neighbour's difference is d[:, k] and its right one's d[:, k + 3].
    rows = image[:: settings.row_step].reshape(-1, image.shape[1] * 3)
    d = cv2.absdiff(rows[:, 3:], rows[:, :-3])
    left, right = d[:, :-3], d[:, 3:]
    # The mean absolute difference, each clipped at ``spike_levels`` (the few edges of a
    # clean render add little; a median is no good: noise quantised by a filter or by
    # few photons leaves most neighbours equal).
    t = settings.spike_levels
    sigma = float(np.sqrt(np.pi / 2) * cv2.mean(cv2.min(left, t))[0] / np.sqrt(2.0))
    # A spike is beyond t of both neighbours, the same way. Beyond t of both either way
    # is rare (a clean render has a few such values, on its sharpest edges), so the way
    # is checked at those alone.
    _, both = cv2.threshold(cv2.min(left, right), t, 255, cv2.THRESH_BINARY)
    spikes = 0
    if cv2.countNonZero(both):
        k, r = cv2.findNonZero(both).reshape(-1, 2).T  # (column, row); numpy's: 0.4 ms
        x = rows[r, k + 3]
        spikes = int(np.count_nonzero((x > rows[r, k]) == (x > rows[r, k + 6])))
    return sigma, spikes / left.size


def _denoise(image: Array, sigma: float, spikes: float, settings: ConditionSettings) -> Array:
    """One median pass: 3 px for sparse spikes or mild noise, 5 px otherwise."""
    mild = sigma < 3 * settings.max_noise and spikes < 0.05
    return cv2.medianBlur(image, 3 if mild else 5)


def _channel_medians(sample: Array) -> Array:
    """Each channel's median of a (h, w, 3) uint8 sample, shape (3,), float.

    ``np.median(sample.reshape(-1, 3), axis=0)`` exactly (the middle value, or the mean of
    the two middle ones), from one partition of a contiguous (3, h w) copy: under half
    the time.
    """
    values = np.ascontiguousarray(sample.transpose(2, 0, 1)).reshape(3, -1)
    n = values.shape[1]
    middle = (n - 1) // 2, n // 2
    values.partition(middle, axis=1)
    return (values[:, middle[0]].astype(float) + values[:, middle[1]]) / 2


def level_gains(
    image: Array, settings: ConditionSettings = CONDITION
) -> tuple[Array, Array, bool] | None:
    """Per-channel ``(gain, low, brighter)`` that put the sky at 178 and black at 3.

    ``(x - low) gain`` is the map; ``brighter`` says the sky is above its grey and black
    lifted. None when every channel is already at level, or there is nothing to map: the
    sky and black too close, or the image's median too far from grey to be a sky (its
    channels more than :attr:`ConditionSettings.max_cast` apart as a ratio).
    """
    median = _channel_medians(image[:: settings.row_step, :: settings.row_step])
    if np.all(np.abs(median - SKY) <= settings.sky_tolerance):
        return None
    # The darkest values of the brightest channel, over the whole image: the black
    # links (thin: a sample can miss them; a saturated sphere has a channel at 0 but is
    # bright in another).
    value = cv2.max(cv2.max(image[..., 0], image[..., 1]), image[..., 2])
    counts = cv2.calcHist([value], [0], None, [256], [0, 256]).ravel()
    low = float(np.searchsorted(np.cumsum(counts), counts.sum() * settings.black_percentile / 100))
    if np.any(median - low < settings.min_range):
        return None
    if median.min() < settings.max_cast * median.max():
        return None
    if low <= settings.max_black:
        low, target_low = 0.0, 0.0
    else:
        target_low = BLACK
    gain = (SKY - target_low) / (median - low)
    return gain, low - target_low / gain, bool(np.all(median > SKY) and low > 0)


def condition(image: Array, settings: ConditionSettings = CONDITION) -> tuple[Array, Conditioning]:
    """The image with its noise filtered and its levels restored, and what was done.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8, BGR
    settings : ConditionSettings

    Returns
    -------
    image : ndarray, shape (H, W, 3), uint8
        The input itself when nothing was needed.
    conditioning : Conditioning
    """
    sigma, spikes = measure_noise(image, settings)
    out, residual, passes = image, sigma, 0
    s, f = sigma, spikes
    while (s > settings.max_noise or f > settings.max_spikes) and passes < settings.max_passes:
        out = _denoise(out, s, f, settings)
        passes += 1
        s, f = measure_noise(out, settings)
    residual = s
    gain = np.ones(3)
    levels = level_gains(out, settings)
    if levels is not None:
        gain, low, brighter = levels
        if brighter:
            # Brighter sky and lifted black: light added to every pixel's value, as a
            # brightness error does, keeping hue and saturation (where the sky clips,
            # no per-channel map is right). Undo it on the value alone.
            hsv = cv2.cvtColor(out, cv2.COLOR_BGR2HSV_FULL)
            g, lo = float(np.mean(gain)), float(np.mean(low))
            lut = np.clip(np.rint((np.arange(256) - lo) * g), 0, 255).astype(np.uint8)
            hsv[..., 2] = cv2.LUT(hsv[..., 2], lut)
            out = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR_FULL)
        else:
            lut = np.clip(np.rint((np.arange(256)[:, None] - low[None, :]) * gain), 0, 255)
            lut = lut.astype(np.uint8)
            out = cv2.merge([cv2.LUT(c, lut[:, i].copy()) for i, c in enumerate(cv2.split(out))])
    return out, Conditioning(sigma, spikes, residual, passes, gain)
