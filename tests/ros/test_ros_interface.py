"""The ROS interface's data and conversions, without ROS."""

import math

import numpy as np
import pytest

from armvision.ros import strip_remappings
from armvision.ros.interface import (
    BOX_COMMAND_TOPICS,
    CAMERA_TOPICS,
    JOINT_COMMAND_TOPICS,
    JOINT_NAMES,
    TARGET_COMMAND_TOPICS,
    RawImage,
    check_command,
    image_from_bytes,
    image_to_raw,
)


def test_names_are_the_originals():
    # SPEC section 6.
    assert CAMERA_TOPICS == ("/camera1/robot/image_raw", "/camera2/robot/image_raw")
    assert JOINT_NAMES == ("base_to_link0", "link0_to_link1", "link0_to_link1_2", "link1_to_link2")
    assert JOINT_COMMAND_TOPICS[0] == "/robot/joint1_position_controller/command"
    assert JOINT_COMMAND_TOPICS[3] == "/robot/joint4_position_controller/command"
    assert TARGET_COMMAND_TOPICS[1] == "/target/y_position_controller/command"
    assert BOX_COMMAND_TOPICS[2] == "/target2/z2_position_controller/command"


def test_image_round_trip_is_exact(rng):
    image = rng.integers(0, 256, (800, 800, 3), dtype=np.uint8)
    raw = image_to_raw(image)
    assert (raw.height, raw.width, raw.step, raw.encoding) == (800, 800, 2400, "bgr8")
    assert len(raw.data) == 800 * 800 * 3
    np.testing.assert_array_equal(image_from_bytes(raw), image)


def test_padded_rows_and_rgb8(rng):
    image = rng.integers(0, 256, (800, 800, 3), dtype=np.uint8)
    padded = np.zeros((800, 2400 + 16), np.uint8)
    padded[:, :2400] = image[..., ::-1].reshape(800, 2400)  # rgb8 with 16 bytes of padding
    raw = RawImage(800, 800, 2416, "rgb8", padded.tobytes())
    np.testing.assert_array_equal(image_from_bytes(raw), image)


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        (RawImage(800, 800, 800, "mono8", bytes(640000)), "encoding 'mono8'"),
        (RawImage(600, 800, 2400, "bgr8", bytes(600 * 2400)), "800 x 600"),
        (RawImage(800, 800, 2400, "bgr8", bytes(1000)), "1000 bytes"),
    ],
)
def test_bad_images_say_what_is_wrong(raw, message):
    with pytest.raises(ValueError, match=message):
        image_from_bytes(raw)


def test_commands_are_clipped_or_ignored():
    assert check_command(0.5, -1.0, 1.0, "joint 2") == (0.5, "")
    value, warning = check_command(3.0, -1.0, 1.0, "joint 2")
    assert value == 1.0 and "clipped to 1" in warning
    value, warning = check_command(-math.inf, -1.0, 1.0, "joint 2")
    assert value is None and "ignored" in warning
    value, warning = check_command(math.nan, -1.0, 1.0, "joint 2")
    assert value is None and "not a finite number" in warning


def test_remapping_arguments_are_left_to_rospy():
    argv = ["ros", "world", "--variant", "black", "__name:=sim", "__log:=/tmp/x.log"]
    assert strip_remappings(argv) == ["ros", "world", "--variant", "black"]
