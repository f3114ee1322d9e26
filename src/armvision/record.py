"""Recording a run as a ROS 1 bag, without ROS (the pure-Python ``rosbags`` library).

The topics and message types are the original system's (SPEC section 6), so ``rosbag
info``, ``rostopic echo -b`` and rqt open the file as they would a recording of the
Gazebo world:

===============================================  =========================  =================
topic                                            type                       what
===============================================  =========================  =================
/camera1/robot/image_raw, /camera2/robot/...     sensor_msgs/Image (bgr8)   the camera images
/robot/joint_states                              sensor_msgs/JointState     true joint angles
/robot/joint{1..4}_position_controller/command   std_msgs/Float64           joint commands
/target/{x,y,z}_position_controller/command      std_msgs/Float64           sphere, world m
/target2/{x2,y2,z2}_position_controller/command  std_msgs/Float64           box, world m
/armvision/joint_states_estimated                sensor_msgs/JointState     our estimate
/armvision/target, /armvision/box                geometry_msgs/PointStamped our estimates, base
===============================================  =========================  =================

Bags are written uncompressed: ROS 1's tools cannot read rosbags' LZ4 chunks (NOTES).
The box's y command, as in the original, omits the -0.3 visual offset that B(t) has.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from armvision.robot import BASE_IN_WORLD

Array = np.ndarray

#: The original's joint names, joint 1 to 4 (SPEC section 6).
JOINT_NAMES = ("base_to_link0", "link0_to_link1", "link0_to_link1_2", "link1_to_link2")
CAMERA_TOPICS = ("/camera1/robot/image_raw", "/camera2/robot/image_raw")
JOINT_STATES = "/robot/joint_states"
JOINT_COMMANDS = tuple(f"/robot/joint{i}_position_controller/command" for i in range(1, 5))
TARGET_COMMANDS = tuple(f"/target/{a}_position_controller/command" for a in "xyz")
BOX_COMMANDS = tuple(f"/target2/{a}2_position_controller/command" for a in "xyz")
ESTIMATED_JOINTS = "/armvision/joint_states_estimated"
ESTIMATED_TARGET = "/armvision/target"
ESTIMATED_BOX = "/armvision/box"
#: The box's visual centre is its y command minus this (SPEC section 6).
BOX_Y_VISUAL_OFFSET = 0.3


class BagRecorder:
    """Write frames of a run to a ROS 1 bag.

    Parameters
    ----------
    path : path
        The bag to write (``.bag``); replaced if it exists.
    image_every : int
        Keep the camera images of every n-th frame only (they are 1.9 MB each); every
        other topic is written every frame.

    Examples
    --------
    Inside a task's loop (not run here: it needs the loop's images and state;
    ``tests/tasks/test_report_run.py`` writes and reads back a real bag):

    >>> with BagRecorder("run.bag") as bag:          # doctest: +SKIP
    ...     bag.frame(t, images=(im1, im2), q_true=q, q_command=cmd)
    """

    def __init__(self, path: str | Path, *, image_every: int = 1) -> None:
        from rosbags.rosbag1 import Writer
        from rosbags.typesys import Stores, get_typestore

        if image_every < 1:
            raise ValueError(f"image_every must be >= 1, got {image_every}")
        self.path = Path(path)
        self.image_every = image_every
        self._types = get_typestore(Stores.ROS1_NOETIC)
        self.path.unlink(missing_ok=True)
        self._writer = Writer(self.path)
        self._writer.open()
        self._connections: dict[str, Any] = {}
        self._frames = 0
        self.counts: dict[str, int] = {}

    def _write(self, topic: str, msgtype: str, message: Any, stamp_ns: int) -> None:
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self._types
            )
        data = self._types.serialize_ros1(message, msgtype)
        self._writer.write(self._connections[topic], stamp_ns, data)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _header(self, t: float, frame_id: str, seq: int) -> Any:
        T = self._types.types
        sec = int(t)
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)))
        return T["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=frame_id)

    def _float(self, topic: str, value: float, stamp: int) -> None:
        msg = self._types.types["std_msgs/msg/Float64"](data=float(value))
        self._write(topic, "std_msgs/msg/Float64", msg, stamp)

    def _joint_state(self, topic: str, t: float, q: Array, seq: int, stamp: int) -> None:
        T = self._types.types
        msg = T["sensor_msgs/msg/JointState"](
            header=self._header(t, "", seq),
            name=list(JOINT_NAMES),
            position=np.asarray(q, dtype=np.float64),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )
        self._write(topic, "sensor_msgs/msg/JointState", msg, stamp)

    def _point(self, topic: str, t: float, p_base: Array, seq: int, stamp: int) -> None:
        T = self._types.types
        point = T["geometry_msgs/msg/Point"](
            x=float(p_base[0]), y=float(p_base[1]), z=float(p_base[2])
        )
        msg = T["geometry_msgs/msg/PointStamped"](header=self._header(t, "base", seq), point=point)
        self._write(topic, "geometry_msgs/msg/PointStamped", msg, stamp)

    def frame(
        self,
        t: float,
        *,
        images: tuple[Array, Array] | None = None,
        q_true: Array | None = None,
        q_command: Array | None = None,
        q_estimated: Array | None = None,
        target_command_base: Array | None = None,
        box_command_base: Array | None = None,
        target_estimated_base: Array | None = None,
        box_estimated_base: Array | None = None,
    ) -> None:
        """Write one frame's messages at time ``t`` (s since the start)."""
        stamp = int(round(t * 1e9))
        seq = self._frames
        if images is not None and seq % self.image_every == 0:
            T = self._types.types
            for topic, image in zip(CAMERA_TOPICS, images, strict=True):
                h, w = image.shape[:2]
                msg = T["sensor_msgs/msg/Image"](
                    header=self._header(t, topic.split("/")[1], seq),
                    height=h,
                    width=w,
                    encoding="bgr8",
                    is_bigendian=0,
                    step=3 * w,
                    data=np.ascontiguousarray(image).reshape(-1),
                )
                self._write(topic, "sensor_msgs/msg/Image", msg, stamp)
        if q_true is not None:
            self._joint_state(JOINT_STATES, t, q_true, seq, stamp)
        if q_command is not None:
            for topic, value in zip(JOINT_COMMANDS, q_command, strict=True):
                self._float(topic, value, stamp)
        if target_command_base is not None:
            world = np.asarray(target_command_base) + BASE_IN_WORLD
            for topic, value in zip(TARGET_COMMANDS, world, strict=True):
                self._float(topic, value, stamp)
        if box_command_base is not None:
            world = np.asarray(box_command_base) + BASE_IN_WORLD
            world[1] += BOX_Y_VISUAL_OFFSET
            for topic, value in zip(BOX_COMMANDS, world, strict=True):
                self._float(topic, value, stamp)
        if q_estimated is not None:
            self._joint_state(ESTIMATED_JOINTS, t, q_estimated, seq, stamp)
        if target_estimated_base is not None:
            self._point(ESTIMATED_TARGET, t, target_estimated_base, seq, stamp)
        if box_estimated_base is not None:
            self._point(ESTIMATED_BOX, t, box_estimated_base, seq, stamp)
        self._frames += 1

    def close(self) -> None:
        """Finish the bag (writes its index)."""
        self._writer.close()

    def abort(self) -> None:
        """Stop and delete the partial bag."""
        try:
            self._writer.close()
        finally:
            self.path.unlink(missing_ok=True)

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def read_counts(path: str | Path) -> dict[str, int]:
    """Messages per topic in a bag (read back with ``rosbags``)."""
    from rosbags.rosbag1 import Reader

    counts: dict[str, int] = {}
    with Reader(Path(path)) as reader:
        for connection in reader.connections:
            counts[connection.topic] = counts.get(connection.topic, 0) + connection.msgcount
    return counts
