"""What every armvision node shares: joining the ROS graph, and building messages.

rospy and the message packages are imported inside the functions (after
:func:`armvision.ros.import_rospy` has checked they exist), so this module imports
without ROS.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import threading
from typing import Any

import numpy as np

from armvision.io import InputError
from armvision.ros.interface import (
    BASE_FRAME,
    JOINT_NAMES,
    RawImage,
    ee_covariance,
    image_to_raw,
)

Array = np.ndarray

#: How long to wait for the master to answer before giving up, s.
MASTER_TIMEOUT = 3.0


class NoMaster(InputError):
    """No ROS master answers at ROS_MASTER_URI."""


def init_node(name: str) -> None:
    """Join the graph as ``name``; SIGINT and SIGTERM then shut the node down cleanly.

    rospy's own signal handler runs the whole shutdown (closing every connection) inside
    the handler, that is in the main thread at whatever point the signal interrupted it.
    If that point was inside a ``publish``, holding a queued connection's lock (a plain,
    non-reentrant one), the shutdown waits for that lock forever: the node ignores Ctrl-C
    until roslaunch kills it (seen once in CI). Here the handler only starts a thread
    that shuts rospy down, as ``rosnode kill`` does from rospy's XML-RPC thread; the
    node's loop sees ``rospy.is_shutdown()`` and ends. Main thread only.
    """
    from armvision.ros import import_rospy

    rospy = import_rospy()
    rospy.init_node(name, disable_signals=True)

    def on_signal(signum: int, frame: object) -> None:
        # Not a daemon: the interpreter waits for the connections to close at exit.
        threading.Thread(
            target=rospy.signal_shutdown, args=(f"signal-{signum}",), name="armvision-shutdown"
        ).start()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, on_signal)


def shutting_down() -> bool:
    """rospy's shutdown has begun (a publish may then fail on a closed topic).

    ``rospy.is_shutdown()`` turns true only after the pre-shutdown hooks have run, and
    one of them closes every topic: with the shutdown in its own thread
    (:func:`init_node`), a node's loop can meet a closed topic while it is still false.
    """
    import rospy.core

    return bool(rospy.core.is_shutdown_requested())


def master_uri() -> str:
    """The master's URI, as rospy will use it (``ROS_MASTER_URI`` or its default)."""
    import rosgraph

    return str(rosgraph.get_master_uri())


def check_master(timeout: float = MASTER_TIMEOUT) -> str:
    """Check that a ROS master answers; returns its URI.

    Raises
    ------
    NoMaster
        Nothing answers at the URI within ``timeout`` s; the message names
        ROS_MASTER_URI and says how to start a master.
    """
    import rosgraph

    uri = master_uri()
    previous = socket.getdefaulttimeout()
    socket.setdefaulttimeout(timeout)
    try:
        online = rosgraph.is_master_online(uri)
    finally:
        socket.setdefaulttimeout(previous)
    if not online:
        where = (
            f"ROS_MASTER_URI={uri}"
            if os.environ.get("ROS_MASTER_URI")
            else f"ROS_MASTER_URI (unset, so the default {uri})"
        )
        raise NoMaster(
            f"no ROS master answers at {where}: start one with 'roscore', or set "
            f"ROS_MASTER_URI to a running master (and ROS_IP to this machine's address)"
        )
    return uri


def stamp(seconds: float) -> Any:
    """A ``rospy.Time`` for a wall-clock time in seconds."""
    import rospy

    return rospy.Time.from_sec(seconds)


def image_msg(image: Array, when: Any, frame_id: str) -> Any:
    """A ``bgr8`` sensor_msgs/Image of a BGR image, without cv_bridge."""
    from sensor_msgs.msg import Image

    raw = image_to_raw(image)
    msg = Image()
    msg.header.stamp = when
    msg.header.frame_id = frame_id
    msg.height, msg.width, msg.step = raw.height, raw.width, raw.step
    msg.encoding = raw.encoding
    msg.is_bigendian = 0
    msg.data = raw.data
    return msg


def raw_image(msg: Any) -> RawImage:
    """The pixel fields of a sensor_msgs/Image."""
    return RawImage(msg.height, msg.width, msg.step, msg.encoding, msg.data)


def joint_state_msg(when: Any, q: Array, velocity: Array | None = None) -> Any:
    """A sensor_msgs/JointState with the original joint names."""
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp = when
    msg.name = list(JOINT_NAMES)
    msg.position = [float(x) for x in q]
    msg.velocity = [] if velocity is None else [float(x) for x in velocity]
    return msg


def point_msg(when: Any, p: Array, frame_id: str = BASE_FRAME) -> Any:
    """A geometry_msgs/PointStamped."""
    from geometry_msgs.msg import PointStamped

    msg = PointStamped()
    msg.header.stamp = when
    msg.header.frame_id = frame_id
    msg.point.x, msg.point.y, msg.point.z = (float(x) for x in p)
    return msg


def ee_pose_msg(when: Any, p: Array, ee_sigma_m: float | None) -> Any:
    """A geometry_msgs/PoseWithCovarianceStamped of the end effector (base frame).

    The covariance as :func:`~armvision.ros.interface.ee_covariance`.
    """
    from geometry_msgs.msg import PoseWithCovarianceStamped

    msg = PoseWithCovarianceStamped()
    msg.header.stamp = when
    msg.header.frame_id = BASE_FRAME
    position = msg.pose.pose.position
    position.x, position.y, position.z = (float(x) for x in p)
    msg.pose.pose.orientation.w = 1.0
    msg.pose.covariance = ee_covariance(ee_sigma_m)
    return msg


def flags_msg(record: dict[str, Any]) -> Any:
    """A std_msgs/String holding ``record`` as one line of JSON."""
    from std_msgs.msg import String

    return String(data=json.dumps(record, allow_nan=False, separators=(",", ":")))


def joint_positions(msg: Any) -> Array:
    """q (4,), rad, from a JointState, by the original joint names (any order).

    Raises
    ------
    ValueError
        A joint name is missing or has no position.
    """
    names = list(msg.name)
    missing = [n for n in JOINT_NAMES if n not in names]
    if missing or len(msg.position) != len(names):
        raise ValueError(
            f"joint state lacks {', '.join(missing) or 'positions'}: expected the joints "
            f"{', '.join(JOINT_NAMES)}"
        )
    return np.array([msg.position[names.index(n)] for n in JOINT_NAMES], dtype=float)
