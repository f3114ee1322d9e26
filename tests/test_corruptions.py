"""The corruption families: what each does to an image, monotone in severity, seeded."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from armvision import corruptions as C

SEVERITIES = C.SEVERITIES


def scene(size: int = 160) -> np.ndarray:
    """A small stand-in for a render: sky grey, dark ground, coloured discs, a black bar."""
    image = np.full((size, size, 3), 178, np.uint8)
    image[int(0.7 * size) :] = 80
    for (u, v), r, colour in (
        ((40, 50), 14, (0, 216, 216)),
        ((80, 70), 11, (201, 4, 4)),
        ((110, 40), 8, (3, 3, 154)),
        ((120, 100), 10, C.TARGET_ORANGE),
    ):
        cv2.circle(image, (u, v), r, colour, -1)
    cv2.line(image, (40, 50), (110, 40), (10, 10, 10), 5)
    return image


def run(name: str, image: np.ndarray, severity: int, seed: int = 3) -> np.ndarray:
    return C.corrupt(image, name, severity, np.random.default_rng(seed))


def high_frequency(image: np.ndarray) -> float:
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float64)
    return float(cv2.Laplacian(grey, cv2.CV_64F).var())


@pytest.mark.parametrize("name", list(C.FAMILIES))
def test_shape_dtype_kept_input_untouched_and_seeded(name):
    image = scene()
    before = image.copy()
    outs = [run(name, image, s) for s in SEVERITIES]
    for out in outs:
        assert out.shape == image.shape and out.dtype == np.uint8
        assert not np.array_equal(out, image), f"{name} left the image unchanged"
    np.testing.assert_array_equal(image, before)
    np.testing.assert_array_equal(run(name, image, 3), run(name, image, 3))


@pytest.mark.parametrize(
    "name", ["gaussian_noise", "shot_noise", "impulse_noise", "motion_blur", "colour_cast"]
)
def test_random_families_differ_between_seeds(name):
    image = scene()
    assert not np.array_equal(run(name, image, 3, seed=1), run(name, image, 3, seed=2))


@pytest.mark.parametrize("name", ["gaussian_noise", "shot_noise", "impulse_noise"])
def test_noise_grows_with_severity(name):
    image = np.full((200, 200, 3), 128, np.uint8)
    spread = [float(np.std(run(name, image, s).astype(float))) for s in SEVERITIES]
    assert all(a < b for a, b in zip(spread, spread[1:], strict=False)), spread


def test_gaussian_noise_has_the_published_sigma():
    image = np.full((300, 300, 3), 128, np.uint8)
    for s, c in zip(SEVERITIES[:3], C.GAUSSIAN_NOISE[:3], strict=True):  # unclipped ones
        std = float(np.std(run("gaussian_noise", image, s).astype(float)))
        assert std == pytest.approx(255 * c, rel=0.03)


def test_shot_noise_is_poisson():
    # v = 64 at c = 60 photons: lambda = 15.06, counts up to 60 stay below the clip.
    image = np.full((300, 300, 3), 64, np.uint8)
    counts = run("shot_noise", image, 1).astype(float) * C.SHOT_NOISE[0] / 255
    lam = 64 * C.SHOT_NOISE[0] / 255
    assert counts.mean() == pytest.approx(lam, rel=0.01)
    assert counts.var() == pytest.approx(lam, rel=0.03)


def test_impulse_noise_sets_the_published_fraction_to_black_or_white():
    image = np.full((300, 300, 3), 128, np.uint8)
    for s, amount in zip(SEVERITIES, C.IMPULSE_NOISE, strict=True):
        out = run("impulse_noise", image, s)
        assert set(np.unique(out)) <= {0, 128, 255}
        assert np.mean(out != 128) == pytest.approx(amount, rel=0.05)


@pytest.mark.parametrize("name", ["defocus_blur", "motion_blur"])
def test_blurs_lower_high_frequency_energy_with_severity(name):
    image = scene()
    energy = [high_frequency(image)] + [high_frequency(run(name, image, s)) for s in SEVERITIES]
    assert all(a > b for a, b in zip(energy, energy[1:], strict=False)), energy


def test_kernels_are_normalised_and_motion_runs_along_its_angle():
    for radius, alias in C.DEFOCUS_BLUR:
        # As the authors', the antialiasing reflects at the kernel's edge: the disks
        # that touch it (radius 8 and 10) sum to about 1.01.
        assert C.disk_kernel(radius, alias).sum() == pytest.approx(1.0, abs=0.02)
    kernel = C.motion_kernel(10, 3, 0.0)
    assert kernel.sum() == pytest.approx(1.0, abs=1e-6)
    rows, cols = np.nonzero(kernel)
    centre = (kernel.shape[0] - 1) // 2
    assert set(rows) == {centre}  # angle 0: one row
    assert cols.min() == centre  # one-sided, from the pixel itself
    vertical = C.motion_kernel(10, 3, 90.0)
    assert set(np.nonzero(vertical)[1]) == {centre}


def test_brightness_contrast_and_dim_light_move_as_documented():
    image = scene()
    v = [cv2.cvtColor(image, cv2.COLOR_BGR2HSV)[..., 2].mean()]
    v += [
        cv2.cvtColor(run("brightness", image, s), cv2.COLOR_BGR2HSV)[..., 2].mean()
        for s in SEVERITIES
    ]
    assert all(a < b for a, b in zip(v, v[1:], strict=False))
    spread = [image.std()] + [run("contrast", image, s).std() for s in SEVERITIES]
    assert all(a > b for a, b in zip(spread, spread[1:], strict=False))
    for s, gain in zip(SEVERITIES, C.DIM_LIGHT, strict=True):
        out = run("dim_light", image, s)
        np.testing.assert_allclose(out.astype(float), image * gain, atol=0.5 + 1e-9)


def test_jpeg_is_opencvs_round_trip_at_falling_quality():
    # The error against the clean image is not monotone on flat colours (quantisation
    # tables round differently), so the test pins what the family is: a round trip at
    # ImageNet-C's qualities, which fall with severity.
    image = scene()
    assert all(a > b for a, b in zip(C.JPEG_QUALITY, C.JPEG_QUALITY[1:], strict=False))
    for s, quality in zip(SEVERITIES, C.JPEG_QUALITY, strict=True):
        _, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
        np.testing.assert_array_equal(run("jpeg", image, s), cv2.imdecode(data, cv2.IMREAD_COLOR))
    worst, mildest = (np.abs(run("jpeg", image, s).astype(float) - image).mean() for s in (5, 1))
    assert worst > 2 * mildest


def test_pixelate_leaves_fewer_distinct_rows_with_severity():
    image = scene(200)
    image[:, :, 0] = np.arange(200, dtype=np.uint8)[:, None]  # every row differs
    rows = []
    for s, factor in zip(SEVERITIES, C.PIXELATE, strict=True):
        out = run("pixelate", image, s)
        changes = 1 + int(np.count_nonzero(np.any(out[1:] != out[:-1], axis=(1, 2))))
        assert changes <= int(200 * factor)
        rows.append(changes)
    assert all(a > b for a, b in zip(rows, rows[1:], strict=False)), rows


def test_colour_cast_keeps_grey_level_and_grows():
    image = np.full((50, 50, 3), 100, np.uint8)
    gains = [run("colour_cast", image, s)[0, 0].astype(float) / 100 for s in SEVERITIES]
    logs = [np.log(g) for g in gains]
    for log in logs:
        assert abs(log.sum()) < 0.03  # the gains' product stays about 1
    size = [np.abs(log).max() for log in logs]
    assert all(a < b for a, b in zip(size, size[1:], strict=False)), size


@pytest.mark.parametrize(
    ("name", "colour"),
    [
        ("occluders_black", C.LINK_BLACK),
        ("occluders_grey", C.SKY_GREY),
        ("occluders_orange", C.TARGET_ORANGE),
    ],
)
def test_occluders_paint_their_colour_over_more_of_the_image_with_severity(name, colour):
    image = np.full((400, 400, 3), (90, 30, 200), np.uint8)
    painted = []
    for s in SEVERITIES:
        out = run(name, image, s)
        exact = np.all(out == colour, axis=2)
        changed = np.any(out != image, axis=2)
        assert exact.sum() > 0.8 * changed.sum()  # the rest is antialiased edges
        painted.append(changed)
    for a, b in zip(painted, painted[1:], strict=False):
        assert np.all(b[a]) and b.sum() > a.sum()  # the same seed adds occluders


@pytest.mark.parametrize("name", C.OCCLUDER_FAMILIES)
@pytest.mark.parametrize("severity", [1, 3, 5])
def test_the_occluder_mask_is_where_the_occluders_paint(name, severity):
    image = np.full((400, 400, 3), (90, 30, 200), np.uint8)
    out = run(name, image, severity, seed=11)
    mask = C.occluder_mask(image.shape, severity, np.random.default_rng(11))
    changed = np.abs(out.astype(int) - image).max(axis=2)
    share = changed / changed.max()  # how much of each pixel is painted (antialiasing)
    assert mask.any()
    assert np.all(share[mask] >= 0.4)
    assert not np.any((share > 0.6) & ~mask)
    assert np.count_nonzero(~mask & (share > 0)) < 0.2 * mask.sum()  # edges only


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="severity"):
        run("jpeg", scene(), 6)
    with pytest.raises(ValueError, match="uint8"):
        C.corrupt(scene().astype(np.float32), "jpeg", 1, np.random.default_rng(0))
    with pytest.raises(KeyError, match="unknown corruption"):
        run("fog", scene(), 1)
