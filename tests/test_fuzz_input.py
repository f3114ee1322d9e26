"""Fuzzed input: whatever ``armvision estimate`` and the estimators are handed.

Any size, dtype and channel count, all-black, all-white, stripes, noise, truncated or
non-image files, 16-bit, grey and RGBA PNGs: the library answers with an estimate that
has no NaN in its JSON or raises :class:`~armvision.io.InputError`; the CLI exits 0
with JSON or 2 with one line on stderr. Never a traceback (the test would fail on any
other exception) and never a hang (pytest's generous per-example deadline is off; the
tests would simply never end, which CI's own timeout catches).
"""

from __future__ import annotations

import json
import os
import stat
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armvision.cli import main
from armvision.io import InputError, read_image, to_json
from armvision.sim.snapshot import snapshot
from armvision.vision.black import BlackJointEstimator
from armvision.vision.joints import JointEstimator
from armvision.vision.methods import Vision
from armvision.vision.targets import TargetDetector

SIZE = (800, 800)
FUZZ = settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.fixture(scope="module")
def real_pair():
    return snapshot([0.2, 0.5, -0.3, 0.4], t=2.0).images


@pytest.fixture(scope="module")
def estimators():
    return {
        "colour": JointEstimator(),
        "black": BlackJointEstimator(),
        "targets": TargetDetector(),
    }


def _no_nan(text: str) -> object:
    """Parse JSON text, failing on NaN or Infinity (JSON has neither)."""

    def refuse(token: str) -> object:
        raise AssertionError(f"{token} in the output")

    return json.loads(text, parse_constant=refuse)


# -- arrays ---------------------------------------------------------------------------------

DTYPES = [np.uint8, np.uint16, np.int8, np.int32, np.float32, np.float64, np.bool_]
PATTERNS = ["zeros", "full", "stripes", "disc", "sparse_noise", "gradient"]


def _pattern(
    shape: tuple[int, ...], dtype: type, pattern: str, value: int, seed: int
) -> np.ndarray:
    """An array of ``shape`` and ``dtype`` filled by ``pattern`` (cheap to make at 800 px)."""
    out = np.zeros(shape, np.float64)
    if out.size and pattern != "zeros":
        if pattern == "full":
            out[...] = value
        elif pattern == "stripes":
            out[...] = value * ((np.arange(out.shape[0]) // 17) % 2).reshape(
                (-1,) + (1,) * (out.ndim - 1)
            )
        elif pattern == "disc" and out.ndim >= 2:
            v, u = np.ogrid[: out.shape[0], : out.shape[1]]
            inside = (u - out.shape[1] / 2) ** 2 + (v - out.shape[0] / 2) ** 2 < 40**2
            out[...] = 178
            out[inside] = value
        elif pattern == "sparse_noise":
            rng = np.random.default_rng(seed)
            out[...] = 178
            flat = out.reshape(-1)
            hit = rng.integers(0, flat.size, max(1, flat.size // 500))
            flat[hit] = rng.integers(0, 256, hit.size)
        elif pattern == "gradient":
            out[...] = np.linspace(0, value, out.shape[-1])
    return out.astype(dtype)


shapes = st.one_of(
    st.just((800, 800, 3)),
    st.sampled_from([(800, 800), (800, 800, 1), (800, 800, 4), (800, 800, 2), (799, 800, 3)]),
    st.lists(st.integers(0, 40), min_size=0, max_size=4).map(tuple),
)
arrays = st.builds(
    _pattern,
    shapes,
    st.sampled_from(DTYPES),
    st.sampled_from(PATTERNS),
    st.integers(0, 255),
    st.integers(0, 2**16),
)
not_arrays = st.sampled_from([None, 0, 1.5, "camera1.png", [[0, 0, 0]], b"\x89PNG"])


def _library_answers(estimator, image1, image2) -> None:
    """An estimate whose JSON has no NaN and whose numbers are finite, or InputError."""
    try:
        est = estimator.estimate(image1, image2)
    except InputError as error:
        assert str(error) and "\n" not in str(error)
        return
    text = to_json(est.as_dict())
    _no_nan(text)
    if hasattr(est, "q"):
        assert np.all(np.isfinite(est.q)) and np.all(np.isfinite(est.ee_base))


@FUZZ
@given(image=st.one_of(arrays, not_arrays), which=st.sampled_from(["colour", "black", "targets"]))
def test_the_estimators_answer_or_raise_input_error(estimators, real_pair, image, which):
    estimator = estimators[which]
    _library_answers(estimator, real_pair[0], image)
    _library_answers(estimator, image, image)


@FUZZ
@given(image=st.one_of(arrays, not_arrays))
def test_vision_frames_checks_what_it_is_handed(real_pair, image):
    vision = Vision.of("ours")
    try:
        frames = vision.frames(real_pair[0], image)
    except InputError:
        return
    _no_nan(to_json(vision.estimate_joints(frames).as_dict()))
    _no_nan(to_json(vision.estimate_targets(frames).as_dict()))


@FUZZ
@given(
    stamps=st.one_of(
        st.none(),
        st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats()),
        st.lists(st.floats(-1e3, 1e3), max_size=3),
        st.sampled_from(["now", (1.0, "x"), {"a": 1}]),
    )
)
def test_stamps_are_two_finite_numbers_or_input_error(estimators, real_pair, stamps):
    for estimator in estimators.values():
        try:
            est = estimator.estimate(*real_pair, stamps=stamps)
        except InputError as error:
            assert "stamps" in str(error)
            continue
        _no_nan(to_json(est.as_dict()))


def test_pure_noise_and_not_the_two_views_are_flagged_or_refused(estimators, real_pair):
    """Two copies of camera 1's image, the cameras swapped, pure noise (issue 14)."""
    a, b = real_pair
    noise = np.random.default_rng(3).integers(0, 256, a.shape, dtype=np.uint8)
    for pair in ((a, a), (b, a), (noise, noise), (a, noise)):
        for which in ("colour", "black"):
            try:
                est = estimators[which].estimate(*pair)
            except InputError:
                continue
            assert est.flagged, which
        found = estimators["targets"].estimate(*pair)
        assert found.lost, "a target in views that are not the coursework's pair"
    assert not estimators["colour"].estimate(a, b).flagged  # the real pair is trusted


# -- files ----------------------------------------------------------------------------------


def _png(array: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", array)
    assert ok
    return data.tobytes()


@pytest.fixture(scope="module")
def good_files(tmp_path_factory, real_pair):
    folder = tmp_path_factory.mktemp("good")
    paths = []
    for c, image in enumerate(real_pair):
        path = folder / f"camera{c + 1}.png"
        path.write_bytes(_png(image))
        paths.append(str(path))
    return paths


def _file_bytes(kind: str, size: int, value: int, cut: float, seed: int, good: bytes) -> bytes:
    rng = np.random.default_rng(seed)
    h, w = (800, 800) if size == 800 else (size, size + 1)
    if kind == "random_bytes":
        return rng.integers(0, 256, rng.integers(0, 4096), dtype=np.uint8).tobytes()
    if kind == "text":
        return b"this is not an image\n" * (seed % 5)
    if kind == "truncated":
        return good[: int(len(good) * cut)]
    if kind == "corrupted":
        data = bytearray(good)
        for i in rng.integers(8, len(data), 16):
            data[i] = int(rng.integers(0, 256))
        return bytes(data)
    if kind == "grey":
        return _png(np.full((h, w), value, np.uint8))
    if kind == "grey16":
        return _png(np.full((h, w), value * 257, np.uint16))
    if kind == "rgb16":
        return _png(np.full((h, w, 3), value * 257, np.uint16))
    if kind == "rgba":
        return _png(np.full((h, w, 4), value, np.uint8))
    if kind == "rgba16":
        return _png(np.full((h, w, 4), value * 257, np.uint16))
    if kind == "colour":  # right kind, any size, one value: black, white, grey
        return _png(np.full((h, w, 3), value, np.uint8))
    if kind == "jpeg":
        ok, data = cv2.imencode(".jpg", np.full((h, w, 3), value, np.uint8))
        return data.tobytes()
    raise AssertionError(kind)


KINDS = [
    "random_bytes",
    "text",
    "truncated",
    "corrupted",
    "grey",
    "grey16",
    "rgb16",
    "rgba",
    "rgba16",
    "colour",
    "jpeg",
]


@FUZZ
@given(
    kind=st.sampled_from(KINDS),
    size=st.sampled_from([800, 1, 7, 64, 799]),
    value=st.sampled_from([0, 1, 128, 178, 254, 255]),
    cut=st.floats(0.0, 0.999),
    seed=st.integers(0, 2**16),
    first=st.booleans(),
)
def test_estimate_exits_0_with_json_or_2_with_one_line(
    tmp_path, good_files, capsys, kind, size, value, cut, seed, first
):
    good = Path(good_files[0]).read_bytes()
    path = tmp_path / f"fuzz-{kind}-{zlib.crc32(repr((size, value, cut, seed)).encode())}.png"
    path.write_bytes(_file_bytes(kind, size, value, cut, seed, good))
    args = [str(path), good_files[1]] if first else [good_files[0], str(path)]
    capsys.readouterr()
    code = main(["estimate", *args])
    out, err = capsys.readouterr()
    if code == 0:
        _no_nan(out)
    else:
        assert code == 2, err
        assert err.startswith("armvision estimate: error: ") and err.count("\n") == 1, err
        assert str(path) in err or "no arm" in err or "dark over" in err, err


def test_the_read_image_messages_name_what_was_wrong(tmp_path, good_files):
    good = Path(good_files[0]).read_bytes()
    cases = {
        "grey16": "grey-scale",
        "rgb16": "uint16 pixels",
        "rgba": "alpha channel",
        "truncated": "not a readable image",
        "text": "not a readable image",
    }
    for kind, message in cases.items():
        path = tmp_path / f"{kind}.png"
        path.write_bytes(_file_bytes(kind, 800, 128, 0.5, 1, good))
        with pytest.raises(InputError, match=message):
            read_image(path)


def test_a_file_that_cannot_be_read_is_input_error(tmp_path, good_files, capsys):
    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)  # reading it would wait for a writer forever: never opened
    assert main(["estimate", str(fifo), good_files[1]]) == 2
    assert "not a regular file" in capsys.readouterr().err
    locked = tmp_path / "locked.png"
    locked.write_bytes(Path(good_files[0]).read_bytes())
    locked.chmod(0)
    try:
        if os.access(locked, os.R_OK):
            pytest.skip("running as a user who reads any file (root)")
        assert main(["estimate", str(locked), good_files[1]]) == 2
        err = capsys.readouterr().err
        assert "cannot read" in err and err.count("\n") == 1
    finally:
        locked.chmod(stat.S_IRUSR | stat.S_IWUSR)
