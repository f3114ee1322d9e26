"""The follower node's frame assembly, latency and queue, without ROS."""

import queue

import numpy as np
import pytest

from armvision.ros.follower import (
    MAX_PENDING,
    Frame,
    FrameAssembler,
    LatencyMeter,
    newest,
)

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


@pytest.mark.parametrize("real_time_factor", [1.0, 0.5, 0.2])
def test_latency_is_counted_in_frame_periods_at_any_real_time_factor(real_time_factor):
    meter = LatencyMeter()
    assert meter.period is None and meter.frames_old(5.0, now=6.0) == 0.0  # not yet known
    t0, dt = 1.8e9, 1 / 30  # the world's stamps: t0 + t / real_time_factor
    stamps = [t0 + k * dt / real_time_factor for k in range(40)]
    for s in stamps:
        meter.frame(s)
    assert meter.period == pytest.approx(dt / real_time_factor, rel=1e-5)
    # 2.5 frame periods of the world's time after the last frame, on the wall clock:
    now = stamps[-1] + 2.5 * dt / real_time_factor
    assert meter.frames_old(stamps[-1], now) == pytest.approx(2.5, abs=1e-4)
    assert meter.frames_old(stamps[-1], now, pending=0.5 * dt / real_time_factor) == (
        pytest.approx(3.0, abs=1e-4)
    )


def test_the_period_ignores_the_worlds_slow_downs_and_a_missing_frame():
    meter = LatencyMeter(window=11)
    t, p = 100.0, 1 / 15
    for k in range(12):
        t += p
        if k == 4:
            t += 0.8  # the world fell behind the wall clock: its stamps jump forward
        if k != 8:  # a frame the node never got: one spacing of two periods
            meter.frame(t)
    meter.frame(t - 3 * p)  # out of order: not a spacing, not the newest
    assert meter.period == pytest.approx(p)


def test_the_latency_is_capped_and_never_negative():
    meter = LatencyMeter(max_frames=4.0)
    for k in range(3):
        meter.frame(k / 30)
    assert meter.frames_old(2 / 30, now=2 / 30 + 10.0) == 4.0  # a stall: capped
    assert meter.frames_old(2 / 30, now=2 / 30 - 0.01) == 0.0  # clocks a little apart


def test_the_busy_time_is_the_median_of_the_last_commands():
    meter = LatencyMeter(window=3)
    assert meter.busy_s == 0.0
    for took in (0.5, 0.01, 0.02, 0.03):  # the first one drops out of the window
        meter.commanded(10.0, 10.0 + took)
    assert meter.busy_s == pytest.approx(0.02)
    meter.commanded(10.0, 9.0)  # a clock step back counts as none
    assert meter.busy_s == pytest.approx(0.02)


def frame(t):
    return Frame(t, Q, P, None)


def test_the_newest_waiting_frame_is_commanded_and_the_stale_ones_counted():
    waiting: queue.Queue[Frame] = queue.Queue()
    latest, stale = newest(waiting, frame(1.0))
    assert latest.t == 1.0 and stale == []
    for t in (2.0, 3.0, 4.0):
        waiting.put(frame(t))
    latest, stale = newest(waiting, frame(1.0))
    assert latest.t == 4.0 and [f.t for f in stale] == [1.0, 2.0, 3.0]
    assert waiting.empty()
