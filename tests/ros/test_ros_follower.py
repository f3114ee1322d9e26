"""The follower node's frame assembly (FrameAssembler), without ROS."""

import numpy as np

from armvision.ros.follower import MAX_PENDING, FrameAssembler

Q = np.zeros(4)
P = np.ones(3)


def test_a_frame_is_handed_on_when_joints_and_target_are_in():
    a = FrameAssembler()
    assert a.add("joints", 1.0, Q) == []
    (frame,) = a.add("target", 1.0, P)
    assert frame.t == 1.0 and frame.box is None
    np.testing.assert_array_equal(frame.target, P)


def test_order_does_not_matter():
    a = FrameAssembler()
    assert a.add("target", 1.0, P) == []
    (frame,) = a.add("joints", 1.0, Q)
    np.testing.assert_array_equal(frame.target, P)


def test_a_frame_without_a_target_goes_on_when_the_next_joint_state_comes():
    a = FrameAssembler()
    assert a.add("joints", 1.0, Q) == []
    (frame,) = a.add("joints", 1.0 + 1 / 30, Q)
    assert frame.t == 1.0 and frame.target is None
    (frame,) = a.add("target", 1.0 + 1 / 30, P)  # the second frame completes as usual
    np.testing.assert_array_equal(frame.target, P)
    assert a.add("target", 1.0, P) == []  # too late for the first: ignored


def test_avoidance_waits_for_the_box():
    a = FrameAssembler(need_box=True)
    a.add("joints", 1.0, Q)
    assert a.add("target", 1.0, P) == []
    (frame,) = a.add("box", 1.0, 2 * P)
    np.testing.assert_array_equal(frame.box, 2 * P)


def test_stray_messages_cannot_pile_up():
    a = FrameAssembler()
    handed = []
    for k in range(MAX_PENDING + 3):
        handed += a.add("target", k / 30, P)  # targets with no joint states ever
    assert handed == [] and len(a._pending) <= MAX_PENDING
