"""The camera file: exact round trip of the nominal cameras, loud on bad files."""

import json

import numpy as np
import pytest

from armvision.camera import CAMERAS
from armvision.camera_file import cameras_from_dict, cameras_to_dict, read_cameras, same_cameras
from armvision.io import InputError


def test_nominal_cameras_round_trip_exactly(tmp_path):
    path = tmp_path / "cameras.json"
    path.write_text(json.dumps(cameras_to_dict(CAMERAS)))
    back = read_cameras(path)
    assert same_cameras(back, CAMERAS)
    assert [c.name for c in back] == ["camera1", "camera2"]
    for a, b in zip(back, CAMERAS, strict=True):
        assert a.fovy == b.fovy  # what the scene is built from, bit for bit


def test_documented_keys():
    data = cameras_to_dict(CAMERAS)
    assert set(data) == {"camera1", "camera2"}
    one = data["camera1"]
    assert set(one) == {"position_world", "R_world_to_cam", "f_px", "principal_px", "size_px"}
    assert one["position_world"] == [18.0, 0.0, 6.0]
    assert one["size_px"] == [800, 800]
    assert one["principal_px"] == [399.5, 399.5]


def bad(mutate):
    data = cameras_to_dict(CAMERAS)
    mutate(data)
    return data


@pytest.mark.parametrize(
    ("mutate", "says"),
    [
        (lambda d: d.pop("camera2"), "no camera2"),
        (lambda d: d["camera1"].pop("f_px"), "no f_px"),
        (lambda d: d["camera1"].pop("R_world_to_cam"), "no R_world_to_cam"),
        (
            lambda d: d["camera1"].__setitem__(
                "R_world_to_cam", [[1, 0, 0], [0, 1, 0], [0, 0, -1]]
            ),
            "not a rotation",
        ),
        (
            lambda d: d["camera2"].__setitem__("R_world_to_cam", [[2, 0, 0], [0, 1, 0], [0, 0, 1]]),
            "not a rotation",
        ),
        (lambda d: d["camera1"].__setitem__("R_world_to_cam", [[1, 0], [0, 1]]), "shape"),
        (lambda d: d["camera1"].__setitem__("f_px", -3), "f_px must be > 0"),
        (lambda d: d["camera1"].__setitem__("size_px", [640, 480]), "size_px"),
        (lambda d: d["camera1"].__setitem__("position_world", [1, "x", 2]), "position_world"),
        (lambda d: d["camera1"].__setitem__("principal_px", [float("nan"), 1]), "finite"),
    ],
)
def test_bad_camera_files_say_what_is_wrong(mutate, says):
    with pytest.raises(InputError, match=says):
        cameras_from_dict(bad(mutate))


def test_unreadable_files(tmp_path):
    with pytest.raises(InputError, match="no such camera file"):
        read_cameras(tmp_path / "missing.json")
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(InputError, match="not JSON"):
        read_cameras(tmp_path / "x.json")


def test_extra_keys_are_ignored():
    data = cameras_to_dict(CAMERAS)
    data["calibration"] = {"frames": 3}
    assert same_cameras(cameras_from_dict(data), CAMERAS)
    np.testing.assert_array_equal(cameras_from_dict(data)[1].R, CAMERAS[1].R)
