"""The raw-pixel disc fit of a noisy frame's spheres (vision/noisy_discs.py), on synthetic discs."""

import numpy as np
import pytest

from armvision.vision import noisy_discs


def _disc_image(cx, cy, r, size=60, supersample=8):
    """A (size, size, 3) BGR image of a red disc on grey 178, each pixel's coverage exact."""
    t = (np.arange(size * supersample) + 0.5) / supersample - 0.5
    x, y = np.meshgrid(t, t)
    cover = ((x - cx) ** 2 + (y - cy) ** 2 <= r * r).reshape(size, supersample, size, supersample)
    cover = cover.mean(axis=(1, 3))
    image = np.empty((size, size, 3))
    image[..., 0] = image[..., 1] = 178.0 * (1.0 - cover)
    image[..., 2] = 178.0 + 77.0 * cover
    return image


def test_clipped_mean_is_the_clipped_noises_mean():
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 46.0, 400_000)
    v = np.array([0.0, 20.0, 100.0, 230.0])
    mean, slope = noisy_discs.clipped_mean(v, 46.0)
    sampled = [np.clip(x + noise, 0, 255).mean() for x in v]
    np.testing.assert_allclose(mean, sampled, atol=0.3)
    numeric = (
        noisy_discs.clipped_mean(v + 0.5, 46.0)[0] - noisy_discs.clipped_mean(v - 0.5, 46.0)[0]
    )
    np.testing.assert_allclose(slope, numeric, atol=1e-3)


@pytest.mark.parametrize("radius", [7.0, 12.0])
def test_a_noisy_disc_is_fitted_without_bias(radius):
    # White noise of sigma 46 grey levels (Gaussian noise severity 3), clipped to 0-255,
    # 30 seeded draws, starting from points 0.6 px off: the fitted radius -0.002 / +0.004
    # px from the true one on average (radius 7 / 12 px), -0.028 / -0.024 with the clip
    # at 0 not modelled; the centre at most 0.13 px off.
    rng = np.random.default_rng(1)
    radii, misses = [], []
    for _ in range(30):
        cx, cy = 30 + rng.uniform(-0.5, 0.5), 30 + rng.uniform(-0.5, 0.5)
        clean = _disc_image(cx, cy, radius)
        noisy = np.clip(np.rint(clean + rng.normal(0, 46.0, clean.shape)), 0, 255).astype(np.uint8)
        a = np.linspace(0, 2 * np.pi, 60, endpoint=False)
        points = np.column_stack(
            [cx + 0.4 + (radius + 0.3) * np.cos(a), cy + 0.4 + (radius + 0.3) * np.sin(a)]
        )
        fit = noisy_discs.fit_disc(noisy, (0, 1), points)
        assert fit is not None
        radii.append(fit[1] - radius)
        misses.append(np.hypot(fit[0][0] - cx, fit[0][1] - cy))
    assert abs(np.mean(radii)) <= 0.015, np.mean(radii)
    assert max(misses) <= 0.2, np.round(misses, 3)
