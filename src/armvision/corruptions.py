"""Image corruptions for the robustness benchmark: what a real camera does to a frame.

Every family is a pure function ``corrupt(image, severity, rng) -> image`` on a BGR
``(H, W, 3) uint8`` image (the simulator's 800 x 800), with ``severity`` 1 (mild) to 5
(severe) and the randomness injected as a :class:`numpy.random.Generator`. The input is
never modified; the output has the input's shape and dtype.

Nine families are ImageNet-C's (Hendrycks and Dietterich, "Benchmarking Neural Network
Robustness to Common Corruptions and Perturbations", ICLR 2019), with the severity
parameters of the authors' code as packaged in ``imagecorruptions`` (bethgelab,
``imagecorruptions/corruptions.py``), reimplemented here with numpy, OpenCV and PIL:
Gaussian, shot and impulse noise; defocus and motion blur; brightness; contrast;
pixelate; JPEG. Those parameters were written for 224 x 224 images. The intensity ones
(noise, brightness, contrast, JPEG quality) and pixelate's resolution factor do not
depend on the image size and are used as published. The blur radii are in pixels and
are also kept as published, **not** scaled by 800 / 224: what matters to the estimators
is the blur against the spheres' 8-18 px radii (SPEC section 2), and scaled kernels (11
to 36 px radius) would erase the red sphere at severity 1. A defocus of 3-10 px and a
motion streak of 10-20 px are what a real 800 px camera shows.

The other families are armvision's own: light far below the sweep's low end (down to
a tenth of it), a colour cast (white-balance error), and occluders (discs and bars in
the links' black, the sky's grey, or the targets' orange).

Time faults (a camera lagging, repeating a frame, or delivering a blank one) act on a
sequence of frames, not one image; the benchmark (:mod:`armvision.tasks.robustness`)
models them.
"""

from __future__ import annotations

import functools
import zlib
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from PIL import Image

Array = np.ndarray
Corruption = Callable[[Array, int, np.random.Generator], Array]

SEVERITIES = (1, 2, 3, 4, 5)

#: Colours of the occluders (BGR): the black links render at 2-20 grey levels, the sky
#: at 178, and the targets' orange is about (9, 102, 201) (SPEC sections 3 and 4).
LINK_BLACK = (10, 10, 10)
SKY_GREY = (178, 178, 178)
TARGET_ORANGE = (9, 102, 201)


def _check(image: Array, severity: int) -> None:
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(
            f"a corruption needs a BGR (H, W, 3) uint8 image, got {image.shape} {image.dtype}"
        )
    if severity not in SEVERITIES:
        raise ValueError(f"severity must be 1 to 5, got {severity!r}")


def _to_uint8(x: Array) -> Array:
    """Values in [0, 255] (float) to uint8, rounded and clipped."""
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


# -- ImageNet-C ---------------------------------------------------------------------------

#: Standard deviation of the added noise, in units of the full range (ImageNet-C:
#: 0.08, 0.12, 0.18, 0.26, 0.38, i.e. 20 to 97 grey levels).
GAUSSIAN_NOISE = (0.08, 0.12, 0.18, 0.26, 0.38)
#: Photons per unit intensity of the Poisson noise (ImageNet-C: 60, 25, 12, 5, 3).
SHOT_NOISE = (60, 25, 12, 5, 3)
#: Fraction of values set to 0 or 255 (ImageNet-C, skimage's ``s&p``: .03 to .27).
IMPULSE_NOISE = (0.03, 0.06, 0.09, 0.17, 0.27)
#: Disk radius (px) and the Gaussian sigma that antialiases it (ImageNet-C).
DEFOCUS_BLUR = ((3, 0.1), (4, 0.5), (6, 0.5), (8, 0.5), (10, 0.5))
#: Radius (px) and sigma (px) of the one-sided motion kernel (ImageNet-C).
MOTION_BLUR = ((10, 3), (15, 5), (15, 8), (15, 12), (20, 15))
#: Added to the HSV value channel, full range 1 (ImageNet-C).
BRIGHTNESS = (0.1, 0.2, 0.3, 0.4, 0.5)
#: Factor on each channel's deviation from its mean (ImageNet-C).
CONTRAST = (0.4, 0.3, 0.2, 0.1, 0.05)
#: Resolution factor of the box down-sampling (ImageNet-C).
PIXELATE = (0.6, 0.5, 0.4, 0.3, 0.25)
#: JPEG quality (ImageNet-C; 4:2:0 chroma subsampling as PIL's default and OpenCV's).
JPEG_QUALITY = (25, 18, 15, 10, 7)


def gaussian_noise(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """Add white Gaussian noise, ``x + N(0, c)`` on [0, 1], c = :data:`GAUSSIAN_NOISE`.

    Every value gets its own draw (channels independent), as ImageNet-C.
    """
    _check(image, severity)
    c = GAUSSIAN_NOISE[severity - 1]
    noise = rng.standard_normal(image.shape, dtype=np.float32) * np.float32(255.0 * c)
    return _to_uint8(image + noise)


#: Levels of the uniform draw in the shot-noise sampler (see :func:`poisson_table`).
POISSON_LEVELS = 1 << 16


@functools.lru_cache(maxsize=8)
def poisson_table(photons: float) -> Array:
    """Inverse CDFs of ``Poisson(v photons / 255)`` for every grey level v, (256, L) int16.

    Row ``v``, column ``j``: the smallest count whose CDF exceeds ``(j + 0.5) / L``, with
    ``L`` = :data:`POISSON_LEVELS`. A uniform integer ``j`` then draws an exact Poisson
    variate up to the ``1 / L`` quantisation of its probabilities (1.5e-5), some ten
    times faster than numpy's sampler on an 800 x 800 x 3 image.
    """
    lam = np.arange(256) * (photons / 255.0)
    top = int(np.ceil(lam.max() + 12.0 * np.sqrt(lam.max()) + 20.0))
    k = np.arange(top + 1)
    log_pmf = k[None, :] * np.log(np.maximum(lam[:, None], 1e-300)) - lam[:, None]
    log_pmf -= np.cumsum(np.log(np.maximum(k, 1)))[None, :]
    pmf = np.exp(log_pmf)
    pmf[0] = 0.0
    pmf[0, 0] = 1.0  # v = 0: no photons
    cdf = np.cumsum(pmf, axis=1)
    # Levels below cdf[k] (j + 0.5 < cdf[k] L) map to counts <= k; the last count takes
    # whatever mass is left.
    below = np.clip(np.ceil(cdf * POISSON_LEVELS - 0.5), 0, POISSON_LEVELS).astype(np.int64)
    below[:, -1] = POISSON_LEVELS
    per_count = np.diff(below, axis=1, prepend=0)
    table = np.repeat(np.tile(k.astype(np.int16), 256), per_count.ravel())
    return table.reshape(256, POISSON_LEVELS)


def shot_noise(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """Poisson (photon) noise: ``Poisson(x c) / c`` on [0, 1], c = :data:`SHOT_NOISE`.

    Drawn by inverse CDF (:func:`poisson_table`), one uniform draw per value.
    """
    _check(image, severity)
    c = SHOT_NOISE[severity - 1]
    table = poisson_table(float(c))
    j = rng.integers(0, POISSON_LEVELS, size=image.shape, dtype=np.int32)
    counts = table.ravel()[image.astype(np.int32) * POISSON_LEVELS + j]
    return _to_uint8(counts.astype(np.float32) * np.float32(255.0 / c))


def impulse_noise(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """Salt and pepper: a fraction :data:`IMPULSE_NOISE` of values set to 0 or 255.

    Values are chosen independently per channel (skimage's ``s&p`` on a colour image),
    half salt, half pepper.
    """
    _check(image, severity)
    amount = IMPULSE_NOISE[severity - 1]
    draw = rng.random(image.shape)
    out = image.copy()
    out[draw < amount / 2] = 0
    out[(draw >= amount / 2) & (draw < amount)] = 255
    return out


def disk_kernel(radius: int, alias_blur: float) -> Array:
    """ImageNet-C's defocus kernel: a normalised disk, Gaussian-smoothed, float32 (K, K).

    As in the authors' code the smoothing reflects at the kernel's edge, so the disks
    that touch it (radius 8 and 10) sum to about 1.01 (kept: a 1 % brightening).
    """
    extent = max(8, radius)
    grid = np.arange(-extent, extent + 1)
    x, y = np.meshgrid(grid, grid)
    disk = (x**2 + y**2 <= radius**2).astype(np.float32)
    disk /= disk.sum()
    size = (3, 3) if radius <= 8 else (5, 5)
    return cv2.GaussianBlur(disk, size, sigmaX=alias_blur)


def defocus_blur(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """Out of focus: convolve with a disk of radius :data:`DEFOCUS_BLUR` px (3 to 10).

    ``rng`` is not used (the blur is deterministic).
    """
    _check(image, severity)
    radius, alias = DEFOCUS_BLUR[severity - 1]
    kernel = disk_kernel(radius, alias)
    return cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REFLECT)


def motion_kernel(radius: int, sigma: float, angle_deg: float) -> Array:
    """ImageNet-C's motion kernel: ``2 radius + 1`` taps along a line, float32 (K, K).

    Tap ``i`` (0 at the pixel itself) weighs ``exp(-i^2 / (2 sigma^2))`` (normalised) and
    samples the image ``i`` px back along ``angle_deg`` (0 = along +u), rounded to whole
    pixels as in the authors' shift-and-add.
    """
    width = 2 * radius + 1
    taps = np.arange(width)
    weights = np.exp(-(taps**2) / (2.0 * sigma**2))
    weights /= weights.sum()
    a = np.deg2rad(angle_deg)
    du = -np.ceil(taps * np.cos(a) - 0.5).astype(int)
    dv = -np.ceil(taps * np.sin(a) - 0.5).astype(int)
    size = 2 * width + 1
    kernel = np.zeros((size, size), np.float32)
    # filter2D correlates: kernel[centre + d] weighs the pixel at offset d. A tap that
    # copies the image shifted by (du, dv) reads the pixel at offset (-du, -dv).
    np.add.at(kernel, (width - dv, width - du), weights.astype(np.float32))
    return kernel


def motion_blur(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """Camera shake: a one-sided streak of :data:`MOTION_BLUR` (radius, sigma) px.

    The direction is uniform in [-45, 45] degrees from ``rng``, as ImageNet-C.
    """
    _check(image, severity)
    radius, sigma = MOTION_BLUR[severity - 1]
    angle = float(rng.uniform(-45.0, 45.0))
    kernel = motion_kernel(radius, sigma, angle)
    return cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REPLICATE)


def brightness(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """Brighter: :data:`BRIGHTNESS` added to the HSV value channel (range 1), clipped.

    ``rng`` is not used.
    """
    _check(image, severity)
    hsv = cv2.cvtColor(image.astype(np.float32) / 255.0, cv2.COLOR_BGR2HSV)
    hsv[..., 2] = np.clip(hsv[..., 2] + BRIGHTNESS[severity - 1], 0.0, 1.0)
    return _to_uint8(cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR) * 255.0)


def contrast(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """Less contrast: ``(x - mean) c + mean`` per channel, c = :data:`CONTRAST`.

    ``rng`` is not used.
    """
    _check(image, severity)
    x = image.astype(np.float32)
    mean = x.mean(axis=(0, 1), keepdims=True)
    return _to_uint8((x - mean) * CONTRAST[severity - 1] + mean)


def pixelate(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """Box down-sampling by :data:`PIXELATE` (0.6 to 0.25), then box up-sampling.

    ImageNet-C's own operation: PIL's ``BOX`` resize both ways, per channel. (OpenCV's
    nearest up-sampling would shift the image by up to a third of a pixel.) ``rng`` is
    not used.
    """
    _check(image, severity)
    h, w = image.shape[:2]
    c = PIXELATE[severity - 1]
    picture = Image.fromarray(np.ascontiguousarray(image))
    small = picture.resize((int(w * c), int(h * c)), Image.Resampling.BOX)
    return np.asarray(small.resize((w, h), Image.Resampling.BOX)).copy()


def jpeg(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """JPEG round trip at quality :data:`JPEG_QUALITY` (25 down to 7). ``rng`` unused."""
    _check(image, severity)
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY[severity - 1]])
    decoded = cv2.imdecode(data, cv2.IMREAD_COLOR) if ok else None
    if decoded is None:
        raise RuntimeError("OpenCV could not encode and decode a JPEG")
    return decoded


# -- armvision's own ---------------------------------------------------------------------

#: Gain on every pixel value: the scene lit by this fraction of the light it had. The
#: world renders within the sweep's 0.1-0.7; severity 5 is a tenth of what it rendered
#: (a tenth of the sweep's low end for a frame rendered there).
DIM_LIGHT = (0.6, 0.4, 0.25, 0.15, 0.1)
#: Size of the white-balance error: channel gains ``exp(c * d)``, ``d`` a unit
#: direction with zero sum (grey stays grey in brightness), from ``rng``.
COLOUR_CAST = (0.1, 0.2, 0.3, 0.45, 0.6)
#: Occluders per image, half discs and half bars.
OCCLUDER_COUNT = (2, 4, 6, 8, 10)
#: Disc radius and bar width ranges (px), and bar length range (px).
OCCLUDER_DISC_RADIUS = (8, 30)
OCCLUDER_BAR_WIDTH = (6, 16)
OCCLUDER_BAR_LENGTH = (80, 260)
#: Where occluder centres fall (u, v ranges as fractions of the image): the part of the
#: 800 x 800 views where the arm and the targets appear.
OCCLUDER_REGION = ((0.25, 0.75), (0.05, 0.6))


def dim_light(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """Too little light: every value times :data:`DIM_LIGHT` (0.6 down to 0.1). No rng."""
    _check(image, severity)
    return _to_uint8(image.astype(np.float32) * DIM_LIGHT[severity - 1])


def colour_cast(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """A white-balance error: per-channel gains ``exp(c d)``, c = :data:`COLOUR_CAST`.

    ``d`` is a random unit vector in the plane of zero sum (a hue direction), from ``rng``.
    """
    _check(image, severity)
    d = rng.normal(size=3)
    d -= d.mean()
    d /= np.linalg.norm(d)
    gains = np.exp(COLOUR_CAST[severity - 1] * d).astype(np.float32)
    return _to_uint8(image.astype(np.float32) * gains)


def occluders(
    image: Array, severity: int, rng: np.random.Generator, colour: tuple[int, int, int]
) -> Array:
    """Draw :data:`OCCLUDER_COUNT` discs and bars of one BGR ``colour`` over the scene.

    Centres uniform in :data:`OCCLUDER_REGION`; disc radii, bar widths, lengths and
    angles uniform in their ranges; filled, antialiased edges.
    """
    _check(image, severity)
    h, w = image.shape[:2]
    out = image.copy()
    (u0, u1), (v0, v1) = OCCLUDER_REGION
    for k in range(OCCLUDER_COUNT[severity - 1]):
        centre = np.array([rng.uniform(u0, u1) * w, rng.uniform(v0, v1) * h])
        if k % 2 == 0:
            radius = rng.uniform(*OCCLUDER_DISC_RADIUS)
            cv2.circle(
                out,
                (int(round(centre[0] * 16)), int(round(centre[1] * 16))),
                int(round(radius * 16)),
                colour,
                thickness=-1,
                lineType=cv2.LINE_AA,
                shift=4,
            )
        else:
            length = rng.uniform(*OCCLUDER_BAR_LENGTH)
            width = rng.uniform(*OCCLUDER_BAR_WIDTH)
            angle = rng.uniform(0.0, 180.0)
            box = cv2.boxPoints(((centre[0], centre[1]), (length, width), angle))
            cv2.fillPoly(out, [np.rint(box * 16).astype(np.int32)], colour, cv2.LINE_AA, shift=4)
    return out


#: The occluder families (:func:`occluders` in one colour each).
OCCLUDER_FAMILIES = ("occluders_black", "occluders_grey", "occluders_orange")


def occluder_mask(shape: tuple[int, ...], severity: int, rng: np.random.Generator) -> Array:
    """Where :func:`occluders` draws, given a generator in the same state.

    Parameters
    ----------
    shape : tuple
        The image's shape, ``(H, W)`` or ``(H, W, 3)``.
    severity : int
        1 to 5.
    rng : numpy.random.Generator
        Drawn from as :func:`occluders` draws from it (a copy of its stream).

    Returns
    -------
    ndarray of bool, shape (H, W)
        True where an occluder covers at least half the pixel.
    """
    canvas = np.zeros((*shape[:2], 3), np.uint8)
    return occluders(canvas, severity, rng, (255, 255, 255))[..., 0] >= 128


def occluders_black(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """Occluders in the links' black (:data:`LINK_BLACK`); see :func:`occluders`."""
    return occluders(image, severity, rng, LINK_BLACK)


def occluders_grey(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """Occluders in the sky's grey (:data:`SKY_GREY`); see :func:`occluders`."""
    return occluders(image, severity, rng, SKY_GREY)


def occluders_orange(image: Array, severity: int, rng: np.random.Generator) -> Array:
    """Occluders in the targets' orange (:data:`TARGET_ORANGE`); see :func:`occluders`."""
    return occluders(image, severity, rng, TARGET_ORANGE)


# -- the registry -------------------------------------------------------------------------


@dataclass(frozen=True)
class Family:
    """One corruption family: its function, where its parameters come from, a summary."""

    name: str
    corrupt: Corruption
    source: str
    parameter: str


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family("gaussian_noise", gaussian_noise, "ImageNet-C", f"sigma {GAUSSIAN_NOISE}"),
        Family("shot_noise", shot_noise, "ImageNet-C", f"photons {SHOT_NOISE}"),
        Family("impulse_noise", impulse_noise, "ImageNet-C", f"fraction {IMPULSE_NOISE}"),
        Family("defocus_blur", defocus_blur, "ImageNet-C", f"radius, alias {DEFOCUS_BLUR}"),
        Family("motion_blur", motion_blur, "ImageNet-C", f"radius, sigma {MOTION_BLUR}"),
        Family("brightness", brightness, "ImageNet-C", f"V + {BRIGHTNESS}"),
        Family("contrast", contrast, "ImageNet-C", f"factor {CONTRAST}"),
        Family("pixelate", pixelate, "ImageNet-C", f"factor {PIXELATE}"),
        Family("jpeg", jpeg, "ImageNet-C", f"quality {JPEG_QUALITY}"),
        Family("dim_light", dim_light, "armvision", f"gain {DIM_LIGHT}"),
        Family("colour_cast", colour_cast, "armvision", f"log gain {COLOUR_CAST}"),
        Family("occluders_black", occluders_black, "armvision", f"count {OCCLUDER_COUNT}"),
        Family("occluders_grey", occluders_grey, "armvision", f"count {OCCLUDER_COUNT}"),
        Family("occluders_orange", occluders_orange, "armvision", f"count {OCCLUDER_COUNT}"),
    )
}


def corrupt(image: Array, family: str, severity: int, rng: np.random.Generator) -> Array:
    """Apply the registered ``family`` at ``severity`` (1 to 5).

    Raises
    ------
    KeyError
        ``family`` is not in :data:`FAMILIES`.
    """
    if family not in FAMILIES:
        raise KeyError(f"unknown corruption {family!r}; the families are {', '.join(FAMILIES)}")
    return FAMILIES[family].corrupt(image, severity, rng)


# -- a whole run under one corruption -------------------------------------------------------


@dataclass(frozen=True)
class Condition:
    """One family at one severity, named ``"jpeg-3"`` on the command line.

    Attributes
    ----------
    family : str
        A key of :data:`FAMILIES`.
    severity : int
        1 to 5.
    """

    family: str
    severity: int

    @property
    def name(self) -> str:
        """``"jpeg-3"``."""
        return f"{self.family}-{self.severity}"

    @classmethod
    def parse(cls, text: str) -> Condition:
        """``"jpeg-3"`` to a condition.

        Raises
        ------
        ValueError
            Not ``FAMILY-SEVERITY`` with a known family and a severity of 1 to 5; the
            message lists the families.

        Examples
        --------
        >>> Condition.parse("motion_blur-2")
        Condition(family='motion_blur', severity=2)
        """
        family, _, level = text.strip().rpartition("-")
        if family not in FAMILIES or level not in {str(s) for s in SEVERITIES}:
            raise ValueError(
                f"{text!r} is not FAMILY-SEVERITY (e.g. jpeg-3) with a severity of 1 to 5 "
                f"and one of the families {', '.join(FAMILIES)}"
            )
        return cls(family, int(level))


class PairCorrupter:
    """Corrupts every pair a run renders, each camera with its own seeded stream.

    The streams depend on the run's seed, the condition and the camera only, so a task
    corrupted this way gives the same figures run alone, in a full run or in a sweep.

    Parameters
    ----------
    condition : Condition
    seed : int
        The run's ``--seed``.
    """

    def __init__(self, condition: Condition, seed: int) -> None:
        self.condition = condition
        tag = zlib.crc32(condition.name.encode())
        self._rngs = [np.random.default_rng([seed, tag, camera]) for camera in (1, 2)]

    def __call__(self, image1: Array, image2: Array) -> tuple[Array, Array]:
        """Camera 1's and camera 2's images as the corrupted cameras deliver them."""
        family, severity = self.condition.family, self.condition.severity
        return (
            corrupt(image1, family, severity, self._rngs[0]),
            corrupt(image2, family, severity, self._rngs[1]),
        )
