"""The seed team's joint angles (their image1.py, image2.py, state_estimation.py).

Every expected value is worked out by hand from their rules (named in each test) on
frames drawn for it, and the check runs through ``armvision estimate --method seed
--fixed-q1 0``, their task 2.1 method.
"""

import json

import cv2
import numpy as np
import pytest
from _frames import arm_frame, frame

from armvision.cli import main
from armvision.sim import World
from armvision.vision.baseline.joints import SeedJointEstimator, detect_sphere, joint_angles
from armvision.vision.baseline.merge import MISSING_PX, NoAnswer, merge_px


def seed_cli(tmp_path, image1, image2, capsys, *extra):
    cv2.imwrite(str(tmp_path / "c1.png"), image1)
    cv2.imwrite(str(tmp_path / "c2.png"), image2)
    argv = ["estimate", str(tmp_path / "c1.png"), str(tmp_path / "c2.png"), "--method", "seed"]
    assert main([*argv, "--fixed-q1", "0", *extra]) == 0
    return json.loads(capsys.readouterr().out)


def test_sphere_centre_is_the_dilated_blob_truncated_and_exact_zero_channels():
    # Rule "moments of the dilated mask, truncated": a disc centred on a pixel is there.
    image = frame([("green", (420, 380))])
    assert detect_sphere(image, "green") == (420, 380)
    # Rule "the other channels exactly 0": a green with one level of blue is not green.
    image = frame([("green", (420, 380))])
    image[image[..., 1] == 180] = (1, 180, 0)
    assert detect_sphere(image, "green") == MISSING_PX


def test_merge_fixed_origin_and_the_z_rule():
    # Rule "origin fixed at (392, 529)": (u2 - 392, u1 - 392, 529 - v).
    np.testing.assert_array_equal(merge_px((400, 460), (392, 462)), [0, 8, 69])
    # Rule "z from camera 1 unless camera 1 reports 0": camera 1's (392, 0) -> camera 2's v.
    np.testing.assert_array_equal(merge_px(MISSING_PX, (420, 380)), [28, 0, 149])


def test_q3_and_q4_by_hand_through_the_cli(tmp_path, capsys):
    # Camera 1 (their y, z): blue (400, 460), green (400, 380), red (400, 300).
    # Camera 2 (their x, z): blue (392, 460), green (420, 380), red (440, 300).
    image1 = arm_frame(blue=(400, 460), green=(400, 380), red=(400, 300))
    image2 = arm_frame(blue=(392, 460), green=(420, 380), red=(440, 300))
    out = seed_cli(tmp_path, image1, image2, capsys)
    # Merged (px): blue (0, 8, 69), green (28, 8, 149), red (48, 8, 229).
    # d = (28, 0, 80): q2 = atan2(|0|, .) = 0; q3 = atan2(28, hypot(0, 80)), positive
    # (green's x above blue's); w = (20, 0, 80): q4 = arccos(6960 / sqrt(7184 * 6800)),
    # no sign rule with q2 = 0.
    expected = [0.0, 0.0, np.arctan2(28, 80), np.arccos(6960 / np.sqrt(7184 * 6800))]
    np.testing.assert_allclose(out["q"], expected, atol=1e-12)
    # Rule "0.04 m/px": their end effector is the red sphere in metres.
    np.testing.assert_allclose(out["ee_base"], [0.04 * 48, 0.04 * 8, 0.04 * 229], atol=1e-12)


def test_q2_sign_and_q4_sign_rule_by_hand(tmp_path, capsys):
    # Camera 1: blue (392, 460), green (420, 390), red (440, 349); camera 2: all at u = 392.
    image1 = arm_frame(blue=(392, 460), green=(420, 390), red=(440, 349))
    image2 = arm_frame(blue=(392, 460), green=(392, 390), red=(392, 349))
    out = seed_cli(tmp_path, image1, image2, capsys)
    # Merged: blue (0, 0, 69), green (0, 28, 139), red (0, 48, 180); d = (0, 28, 70).
    # Rule "q2 negative when green's y exceeds blue's": q2 = -atan2(28, 70).
    # q4's rule: q2 < 0, rise = 180 - 69 = 111, s1 = 28, s2 = 48, on the line
    # (48 / 28) * 70 = 120; 111 < 120, so q4 = -arccos(d.w / |d||w|), w = (0, 20, 41).
    q4 = -np.arccos((28 * 20 + 70 * 41) / np.sqrt((28**2 + 70**2) * (20**2 + 41**2)))
    np.testing.assert_allclose(out["q"], [0.0, -np.arctan2(28, 70), 0.0, q4], atol=1e-12)
    # The same red 20 px higher (rise 131 > 120): no flip.
    image1 = arm_frame(blue=(392, 460), green=(420, 390), red=(440, 329))
    image2 = arm_frame(blue=(392, 460), green=(392, 390), red=(392, 329))
    out = seed_cli(tmp_path, image1, image2, capsys)
    assert out["q"][3] > 0


def test_hidden_sphere_is_392_0_and_z_comes_from_camera_2(tmp_path, capsys):
    # Green hidden in camera 1: camera 1 reports (392, 0), so green's y is 0 and its z
    # camera 2's: green (28, 0, 149) merged, blue (0, 8, 69), red (48, 8, 229).
    image1 = arm_frame(blue=(400, 460), green=None, red=(400, 300))
    image2 = arm_frame(blue=(392, 460), green=(420, 380), red=(440, 300))
    out = seed_cli(tmp_path, image1, image2, capsys)
    d, w = np.array([28, -8, 80]), np.array([20, 8, 80])
    # q2: d_y = -8 (green's y below blue's) so positive; q4's rule with q2 > 0: rise 160,
    # s1 = hypot(28, 8), s2 = 48, on the line s2 / s1 * 80 = 131.9 < 160: flipped.
    q4 = -np.arccos(d @ w / np.sqrt((d @ d) * (w @ w)))
    expected = [0.0, np.arctan2(8, np.hypot(28, 80)), np.arctan2(28, np.hypot(8, 80)), q4]
    np.testing.assert_allclose(out["q"], expected, atol=1e-12)
    assert out["visible"]["green"] == [False, True]


def test_no_orange_means_no_answer(tmp_path, capsys):
    # Rule "one message per camera": their target detection crashes without orange, so
    # the node publishes nothing and the frame has no joint angles either.
    empty = {"discs": [], "boxes": []}
    image1 = arm_frame(blue=(400, 460), green=(400, 380), red=(400, 300), targets=empty)
    image2 = arm_frame(blue=(392, 460), green=(420, 380), red=(440, 300))
    with pytest.raises(NoAnswer, match="no orange"):
        SeedJointEstimator().estimate(image1, image2)
    out = seed_cli(tmp_path, image1, image2, capsys)
    assert out["q"] is None and "no orange" in out["no_answer"]


def test_fixed_q1_turns_their_frame():
    # Their rules in the frame turned by q1: a chain turned by q1 gives the same angles.
    blue, green, red = np.array([0.0, 0, 69]), np.array([28.0, 8, 149]), np.array([48.0, 8, 229])
    q1 = 0.7
    c, s = np.cos(q1), np.sin(q1)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    from armvision.vision.baseline.joints import _turn

    turned = _turn(q1, np.array([Rz @ blue, Rz @ green, Rz @ red]))
    np.testing.assert_allclose(joint_angles(*turned), joint_angles(blue, green, red), atol=1e-12)


def test_on_a_render_of_task_21_their_angles_are_roughly_right():
    with World(targets=True) as w:
        q = np.array([0.0, 0.5, 0.4, 0.3])
        w.set_time(2.0)
        w.set_q(q)
        estimate = SeedJointEstimator().estimate(*w.render())
    assert estimate.q[0] == 0.0
    assert np.abs(estimate.q[1:] - q[1:]).max() < 0.3  # roughly, as their plots were


def test_old_import_path_still_works():
    from armvision.vision.seed import SeedJointEstimator as Old

    assert Old is SeedJointEstimator


def test_without_target_detection_a_frame_without_orange_is_answered():
    empty = {"discs": [], "boxes": []}
    image1 = arm_frame(blue=(400, 460), green=(400, 380), red=(400, 300), targets=empty)
    image2 = arm_frame(blue=(392, 460), green=(420, 380), red=(440, 300), targets=empty)
    q = SeedJointEstimator(with_target_detection=False).estimate(image1, image2).q
    np.testing.assert_allclose(q[2], np.arctan2(28, 80), atol=1e-12)
