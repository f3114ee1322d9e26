"""``armvision ros world``: the MuJoCo world as the coursework's Gazebo world was.

The node runs the world in real time and speaks the original interface
(:mod:`armvision.ros.interface`): both cameras at 30 Hz, the true joint state at 50 Hz,
the four joint position commands and the six target and box position commands. Unless
told otherwise it moves the sphere and the box on S(t) and B(t) itself, as the original's
target node did, while no command for them arrives.

Time: the world runs on its own clock, t from 0 at the start, and keeps it in step with
the wall clock. Events fall on a 150 Hz grid of t (every 5th tick a camera frame, every
3rd a joint state); at each event the world is stepped to that instant and its messages
are stamped with the wall-clock time that instant maps to. When the machine cannot keep
up, the world never skips a frame: it catches up a little (up to :data:`MAX_LAG`), and
beyond that it slows down, as Gazebo does when its real-time factor drops below 1. The
stamps then jump forward by the time lost and the node says so. Every frame is still
1/30 s of the world's time after the last one.

:class:`WorldBridge` holds the node's state and rules (which command wins, clipping,
the box's y offset) without ROS, so they are tested without a master; :func:`run` wires
it to rospy.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armvision.robot import BASE_IN_WORLD, Variant
from armvision.ros.interface import (
    BOX_COMMAND_TOPICS,
    BOX_Y_COMMAND_OFFSET,
    CAMERA_FRAMES,
    CAMERA_RATE,
    CAMERA_TOPICS,
    JOINT_COMMAND_TOPICS,
    JOINT_STATE_RATE,
    JOINT_STATE_TOPIC,
    TARGET_BOUNDS_WORLD,
    TARGET_COMMAND_TOPICS,
    TRUE_BOX_TOPIC,
    TRUE_TARGET_TOPIC,
    check_command,
)
from armvision.sim import World
from armvision.target_paths import box_path_world, sphere_path_world

Array = np.ndarray

#: The event grid, Hz: a multiple of both the camera and the joint-state rate.
TICK_RATE = 150.0
#: Beyond this lag behind the wall clock (s) the world slows down instead of catching up.
MAX_LAG = 0.1
#: A commanded sphere or box goes back to its path after this long without a command, s.
COMMAND_TIMEOUT = 1.0
#: Bad commands on one topic are warned about at most once per this period, s.
WARN_PERIOD = 2.0
#: The objects the node moves, with their paths (world frame) and command topics.
OBJECTS = ("target", "box")
_PATHS = {"target": sphere_path_world, "box": box_path_world}


@dataclass
class _Commanded:
    """A sphere's or the box's commanded centre (world frame) and when it last changed."""

    position_world: Array | None = None
    last_t: float = -math.inf


class WorldBridge:
    """The world node's state and rules, without ROS.

    Commands may arrive from any thread (rospy calls each subscriber in its own); the
    node's loop calls :meth:`advance` to apply them and move the world on.

    Parameters
    ----------
    world : World
    target_motion : bool
        Move the sphere and the box on S(t), B(t) while no command for them arrives
        (within :data:`COMMAND_TIMEOUT`); otherwise they stay where they are until
        commanded.
    command_timeout : float
        s.
    """

    def __init__(
        self, world: World, *, target_motion: bool = True, command_timeout: float = COMMAND_TIMEOUT
    ) -> None:
        self.world = world
        self.target_motion = target_motion
        self.command_timeout = command_timeout
        self._lock = threading.Lock()
        self._q_command = world.q_command
        self._commanded = {name: _Commanded() for name in OBJECTS}
        # Where each object is heading (world frame): its path, a user's command, or its
        # resting place.
        self._goal_world = {name: _PATHS[name](world.t) for name in OBJECTS}
        self._q_last = world.q
        self._t_last = world.t

    # -- commands (any thread) ------------------------------------------------------------

    def joint_command(self, joint: int, value: float) -> str:
        """A position command for joint ``joint`` (1 to 4), rad.

        Returns
        -------
        str
            A warning when the command was clipped to the joint limits or ignored (not
            finite); empty otherwise.
        """
        arm = self.world.arm
        low, high = arm.lower[joint - 1], arm.upper[joint - 1]
        applied, warning = check_command(value, low, high, f"joint {joint}")
        if applied is not None:
            with self._lock:
                self._q_command[joint - 1] = applied
        return warning

    def object_command(self, name: str, axis: int, value: float) -> str:
        """A position command for the sphere (``"target"``) or the box, one axis.

        ``value`` is world frame, m, as the original's topics carry it; for the box's y
        the centre goes to ``value - BOX_Y_COMMAND_OFFSET``. Axes not yet commanded keep
        the object's present position.

        Returns
        -------
        str
            A warning when the command was clipped to :data:`TARGET_BOUNDS_WORLD` or
            ignored (not finite); empty otherwise.
        """
        offset = BOX_Y_COMMAND_OFFSET if (name, axis) == ("box", 1) else 0.0
        low, high = TARGET_BOUNDS_WORLD[axis]
        label = f"{name} {'xyz'[axis]}{'2' if name == 'box' else ''}"
        applied, warning = check_command(value, low + offset, high + offset, label)
        if applied is not None:
            with self._lock:
                cmd = self._commanded[name]
                if cmd.position_world is None:
                    cmd.position_world = self._goal_world[name].copy()
                cmd.position_world[axis] = applied - offset
                cmd.last_t = self.world.t
        return warning

    # -- the node's loop ------------------------------------------------------------------

    def advance(self, t: float) -> None:
        """Apply the commands received and move the world on to time ``t`` (s)."""
        world = self.world
        with self._lock:
            world.set_joint_command(self._q_command)
            for name in OBJECTS:
                cmd = self._commanded[name]
                if cmd.position_world is not None and (
                    not self.target_motion or t - cmd.last_t <= self.command_timeout
                ):
                    self._goal_world[name] = cmd.position_world.copy()
                else:
                    cmd.position_world = None
                    if self.target_motion:
                        self._goal_world[name] = _PATHS[name](t)
            world.set_target_command(self._goal_world["target"] - BASE_IN_WORLD)
            world.set_box_command(self._goal_world["box"] - BASE_IN_WORLD)
        if t > world.t:
            world.step(t - world.t)

    def joint_state(self) -> tuple[Array, Array]:
        """The joints now and their mean velocity since the last call, rad and rad/s."""
        q, t = self.world.q, self.world.t
        velocity = (q - self._q_last) / (t - self._t_last) if t > self._t_last else np.zeros(4)
        self._q_last, self._t_last = q, t
        return q, velocity

    def object_positions(self) -> tuple[Array | None, Array | None]:
        """Where the sphere and the box are now, base frame, m (None without targets).

        The world's own truth, published as Gazebo's model states were.
        """
        truth = self.world.truth()
        return truth.target_base, truth.box_base


@dataclass(frozen=True)
class Schedule:
    """The event grid: which ticks carry a camera frame, which a joint state."""

    tick_rate: float = TICK_RATE
    camera_rate: float = CAMERA_RATE
    joint_state_rate: float = JOINT_STATE_RATE

    def __post_init__(self) -> None:
        for rate in (self.camera_rate, self.joint_state_rate):
            if abs(self.tick_rate / rate - round(self.tick_rate / rate)) > 1e-9:
                raise ValueError(f"tick rate {self.tick_rate} Hz is not a multiple of {rate} Hz")

    def events(self, tick: int) -> tuple[bool, bool]:
        """(camera frame, joint state) at ``tick``."""
        return (
            tick % round(self.tick_rate / self.camera_rate) == 0,
            tick % round(self.tick_rate / self.joint_state_rate) == 0,
        )

    def next_event(self, tick: int) -> int:
        """The first tick at or after ``tick`` with any event."""
        while not any(self.events(tick)):
            tick += 1
        return tick


def run(
    variant: Variant = "colour",
    *,
    target_motion: bool = True,
    real_time_factor: float = 1.0,
    cameras: str | Path | None = None,
) -> int:
    """Run the world node until shutdown (Ctrl-C, rosnode kill, roslaunch); exit code.

    Parameters
    ----------
    real_time_factor : float
        Seconds of the world's time per second of the wall clock, in (0, 1]: below 1 the
        world runs in slow motion (Gazebo's ``real_time_factor``), and its stamps with it,
        so nodes that lag the cameras by a wall-clock latency lag it by less of the world's
        time. It still slows down further when the machine cannot keep up.
    cameras : path, optional
        A camera file the world renders with (default: the nominal cameras).

    Raises
    ------
    RosUnavailable, NoMaster
        rospy is missing, or no master answers (checked before anything starts).
    ValueError
        ``real_time_factor`` is not in (0, 1].
    """
    if not 0.0 < real_time_factor <= 1.0:
        raise ValueError(f"the real-time factor must be in (0, 1], got {real_time_factor:g}")
    from armvision.camera import CAMERAS
    from armvision.camera_file import read_cameras

    world_cameras = CAMERAS if cameras is None else read_cameras(cameras)
    from armvision.ros import import_rospy
    from armvision.ros.node import (
        check_master,
        image_msg,
        init_node,
        joint_state_msg,
        point_msg,
        shutting_down,
        stamp,
    )

    rospy = import_rospy()
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import Image, JointState
    from std_msgs.msg import Float64

    check_master()
    with World(variant, cameras=world_cameras) as world:
        world.render()  # make the GL context before real time starts
        bridge = WorldBridge(world, target_motion=target_motion)
        init_node("armvision_world")

        warned: dict[str, float] = {}

        def warn(topic: str, message: str) -> None:
            # At most one warning per topic and WARN_PERIOD: a node may stream bad values.
            now = time.monotonic()
            if message and now - warned.get(topic, -math.inf) >= WARN_PERIOD:
                warned[topic] = now
                rospy.logwarn("%s (%s)", message, topic)

        def on_joint(joint: int, topic: str) -> Callable[[Any], None]:
            return lambda msg: warn(topic, bridge.joint_command(joint, msg.data))

        def on_object(name: str, axis: int, topic: str) -> Callable[[Any], None]:
            return lambda msg: warn(topic, bridge.object_command(name, axis, msg.data))

        images = [rospy.Publisher(t, Image, queue_size=10) for t in CAMERA_TOPICS]
        joints = rospy.Publisher(JOINT_STATE_TOPIC, JointState, queue_size=10)
        truths = [
            rospy.Publisher(t, PointStamped, queue_size=10)
            for t in (TRUE_TARGET_TOPIC, TRUE_BOX_TOPIC)
        ]
        subscribers = [
            rospy.Subscriber(topic, Float64, on_joint(k + 1, topic))
            for k, topic in enumerate(JOINT_COMMAND_TOPICS)
        ]
        for name, topics in (("target", TARGET_COMMAND_TOPICS), ("box", BOX_COMMAND_TOPICS)):
            subscribers += [
                rospy.Subscriber(topic, Float64, on_object(name, axis, topic))
                for axis, topic in enumerate(topics)
            ]
        rospy.loginfo(
            "armvision world (%s variant, targets %s): cameras on %s at %g Hz, joint states "
            "on %s at %g Hz",
            variant,
            "on S(t), B(t) until commanded" if target_motion else "still until commanded",
            ", ".join(CAMERA_TOPICS),
            CAMERA_RATE,
            JOINT_STATE_TOPIC,
            JOINT_STATE_RATE,
        )

        schedule = Schedule()
        frames = states = 0
        tick = 0
        lost_s = 0.0  # wall-clock time the world fell behind and did not make up
        t0 = started = time.time()
        while not rospy.is_shutdown():
            t = tick / schedule.tick_rate
            wait = t0 + t / real_time_factor - time.time()
            if wait > 0:
                time.sleep(wait)
            elif -wait > MAX_LAG:
                t0 -= wait  # slow down: this instant of the world's time maps to now
                lost_s -= wait
                rospy.logwarn_throttle(
                    5.0,
                    "the world runs slower than real time (machine busy): %.2f s behind "
                    "the wall clock so far, no frame skipped",
                    lost_s,
                )
            camera, joint_state = schedule.events(tick)
            bridge.advance(t)
            when = stamp(t0 + t / real_time_factor)
            try:
                if camera:
                    for pub, image, frame in zip(
                        images, world.render(), CAMERA_FRAMES, strict=True
                    ):
                        pub.publish(image_msg(image, when, frame))
                    for pub, p in zip(truths, bridge.object_positions(), strict=True):
                        if p is not None:
                            pub.publish(point_msg(when, p))
                    frames += 1
                if joint_state:
                    joints.publish(joint_state_msg(when, *bridge.joint_state()))
                    states += 1
            except Exception:  # a publish racing the shutdown thread may fail any way
                if shutting_down():
                    break
                raise
            tick = schedule.next_event(tick + 1)
        for sub in subscribers:
            sub.unregister()
        elapsed = time.time() - started
        rospy.loginfo(
            "armvision world: published %d camera pairs and %d joint states in %.1f s "
            "(real-time factor %.3f)",
            frames,
            states,
            elapsed,
            world.t / elapsed if elapsed > 0 else 1.0,
        )
    return 0
