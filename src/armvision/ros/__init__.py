"""ROS 1 bridge: armvision's world, estimators and controller as ROS nodes.

The original coursework ran in ROS 1 with Gazebo; its users' nodes subscribe to the
camera topics and publish joint commands. The nodes here speak exactly that interface
(SPEC section 6, names in :mod:`armvision.ros.interface`), so such nodes run unchanged
against armvision's MuJoCo world, and armvision's estimators serve live ROS systems:

- ``armvision ros world``: :mod:`armvision.ros.world`, the simulator as Gazebo was.
- ``armvision ros estimate``: :mod:`armvision.ros.estimate`, joint angles and targets
  from the two camera topics.
- ``armvision ros follow``: :mod:`armvision.ros.follower`, the closed-loop controller.

Nothing else in armvision needs ROS: this package is imported only when a ``ros``
command runs, and rospy (Debian's ROS 1 packages, importable only from Debian's own
``/usr/bin/python3``) is imported through :func:`import_rospy`, which says what to
install when it is missing. Images cross as raw ``bgr8`` bytes, without cv_bridge.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence
from types import ModuleType

from armvision.io import InputError

#: The Debian packages the bridge needs (Debian 12 ships ROS 1 Noetic's core).
DEBIAN_PACKAGES = (
    "ros-core",
    "python3-rospy",
    "python3-std-msgs",
    "python3-sensor-msgs",
    "python3-geometry-msgs",
    "python3-message-filters",
    "python3-rosbag",
    "python3-rostopic",
)

#: What the nodes import, rospy first (so a missing rospy is what the error names).
_MODULES = ("rospy", "std_msgs.msg", "sensor_msgs.msg", "geometry_msgs.msg", "message_filters")


class RosUnavailable(InputError):
    """rospy (or a message package) cannot be imported by this Python."""


def import_rospy() -> ModuleType:
    """Import rospy and the message packages the nodes use, or say how to get them.

    Raises
    ------
    RosUnavailable
        One line: what is missing, the apt-get command, and which Python to use.
    """
    try:
        modules = [importlib.import_module(name) for name in _MODULES]
    except ImportError as error:
        raise RosUnavailable(
            f"the ROS commands need rospy, which {sys.executable} cannot import "
            f"({error}): install Debian's ROS 1 packages with "
            f"'sudo apt-get install {' '.join(DEBIAN_PACKAGES)}' and run armvision from a "
            f"venv of /usr/bin/python3 made with --system-site-packages "
            f"('make ros-setup' creates .venv-ros; then '.venv-ros/bin/armvision ros ...')"
        ) from None
    return modules[0]


def strip_remappings(argv: Sequence[str]) -> list[str]:
    """``argv`` without ROS remapping arguments (``name:=value``).

    roslaunch adds ``__name:=`` and ``__log:=``; users remap topics the same way. rospy
    reads them from ``sys.argv`` itself; argparse must not see them.

    Examples
    --------
    >>> strip_remappings(["ros", "world", "__name:=sim", "/camera1/robot/image_raw:=/c1"])
    ['ros', 'world']
    """
    return [arg for arg in argv if ":=" not in arg]
