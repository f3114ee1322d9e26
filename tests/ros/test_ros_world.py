"""The world node's rules (WorldBridge, Schedule), without ROS."""

import numpy as np
import pytest

from armvision.robot import BASE_IN_WORLD
from armvision.ros.interface import BOX_Y_COMMAND_OFFSET, TARGET_BOUNDS_WORLD
from armvision.ros.world import COMMAND_TIMEOUT, Schedule, WorldBridge
from armvision.sim import World
from armvision.target_paths import box_path_world, sphere_path_world


@pytest.fixture(scope="module")
def world():
    with World() as w:
        yield w


def fresh(world, **kw):
    world.set_q(np.zeros(4))
    world.set_time(0.0)
    world.follow_paths()
    return WorldBridge(world, **kw)


def test_joint_commands_move_the_arm_at_the_slew_limit(world):
    bridge = fresh(world)
    assert bridge.joint_command(2, 0.8) == ""
    bridge.advance(0.1)  # 5 rad/s: 0.5 rad in 0.1 s
    np.testing.assert_allclose(world.q, [0, 0.5, 0, 0], atol=1e-12)
    bridge.advance(0.2)
    np.testing.assert_allclose(world.q, [0, 0.8, 0, 0], atol=1e-12)
    q, velocity = bridge.joint_state()
    np.testing.assert_allclose(q, [0, 0.8, 0, 0])
    np.testing.assert_allclose(velocity, [0, 4.0, 0, 0], atol=1e-9)  # 0.8 rad in 0.2 s


def test_bad_joint_commands_are_clipped_or_ignored(world):
    bridge = fresh(world)
    assert "clipped to 1.5708" in bridge.joint_command(4, 9.0)
    assert "ignored" in bridge.joint_command(3, float("nan"))
    assert "ignored" in bridge.joint_command(1, float("inf"))
    bridge.advance(1.0)
    np.testing.assert_allclose(world.q, [0, 0, 0, np.pi / 2], atol=1e-12)


def test_targets_follow_their_paths_until_commanded(world):
    bridge = fresh(world)
    bridge.advance(2.0)
    target, box = bridge.object_positions()
    np.testing.assert_allclose(target, sphere_path_world(2.0) - BASE_IN_WORLD, atol=1e-9)
    np.testing.assert_allclose(box, box_path_world(2.0) - BASE_IN_WORLD, atol=1e-9)


def test_target_commands_are_world_frame_and_the_box_y_has_its_offset(world):
    bridge = fresh(world, target_motion=False)  # no timeout back to the paths
    bridge.advance(0.5)
    start = sphere_path_world(0.0)
    for axis, value in enumerate((1.0, 2.0, 8.0)):
        assert bridge.object_command("box", axis, value) == ""
    assert bridge.object_command("target", 2, 9.0) == ""  # z only: x and y stay
    bridge.advance(3.0)  # 5 m/s: there by now
    target, box = bridge.object_positions()
    np.testing.assert_allclose(target + BASE_IN_WORLD, [start[0], start[1], 9.0], atol=1e-9)
    np.testing.assert_allclose(box + BASE_IN_WORLD, [1.0, 2.0 - BOX_Y_COMMAND_OFFSET, 8.0])


def test_commanded_targets_go_back_to_their_paths_when_commands_stop(world):
    bridge = fresh(world)
    bridge.object_command("target", 0, -3.0)
    bridge.advance(0.9)
    assert bridge.object_positions()[0][0] == pytest.approx(3.0 - 5 * 0.9)  # from S(0), 5 m/s
    bridge.advance(0.9 + COMMAND_TIMEOUT + 2.0)  # silence: back on S(t) at 5 m/s
    t = world.t
    np.testing.assert_allclose(
        bridge.object_positions()[0], sphere_path_world(t) - BASE_IN_WORLD, atol=1e-9
    )


def test_without_target_motion_they_stay_until_commanded_and_then_stay(world):
    bridge = fresh(world, target_motion=False)
    bridge.advance(5.0)
    target, box = bridge.object_positions()
    np.testing.assert_allclose(target, sphere_path_world(0.0) - BASE_IN_WORLD, atol=1e-9)
    np.testing.assert_allclose(box, box_path_world(0.0) - BASE_IN_WORLD, atol=1e-9)
    assert "clipped" in bridge.object_command("target", 1, 100.0)
    bridge.advance(20.0)
    assert bridge.object_positions()[0][1] == pytest.approx(TARGET_BOUNDS_WORLD[1][1])


def test_schedule_puts_cameras_at_30_hz_and_joint_states_at_50_hz():
    s = Schedule()
    ticks = range(150)
    assert sum(s.events(k)[0] for k in ticks) == 30
    assert sum(s.events(k)[1] for k in ticks) == 50
    assert s.events(0) == (True, True) and s.events(15) == (True, True)
    assert s.next_event(1) == 3 and s.next_event(4) == 5
    with pytest.raises(ValueError, match="multiple"):
        Schedule(tick_rate=100.0)
