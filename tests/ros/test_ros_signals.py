"""Ctrl-C ends a node cleanly whatever it was doing when the signal came.

Runs in the ROS venv (``make ros-test``); skipped where rospy is missing.
"""

import shutil
import sys
from pathlib import Path

import pytest
from ros_live import NodeProcess, wait_until

pytest.importorskip("rospy", reason="rospy: run these in the ROS venv (make ros-test)")
if shutil.which("roscore") is None:
    pytest.skip("no roscore on PATH (Debian package ros-core)", allow_module_level=True)

NODE = Path(__file__).with_name("signal_node.py")
#: A wait that only catches a hang, s.
HANG_S = 120.0


def test_sigint_inside_a_publish_ends_the_node(core, tmp_path):
    # The CI failure this pins: the world ignored SIGINT, because rospy's handler ran its
    # shutdown while the interrupted publish held the lock that shutdown needs.
    from signal_node import TOPIC

    listener = NodeProcess(
        ["rostopic", "echo", "-n", "1000000", TOPIC], core.env, tmp_path / "echo.log", command=True
    )
    node = NodeProcess(
        [sys.executable, str(NODE), "armvision"], core.env, tmp_path / "node.log", command=True
    )
    try:
        wait_until(lambda: not node.running(), HANG_S, "the node to end after its SIGINT")
    except TimeoutError:
        node.stop()  # SIGABRT: faulthandler writes where it hangs to the log
        pytest.fail(f"the node ignored its SIGINT:\n{node.output()}")
    finally:
        listener.stop()
    assert node.stop() == 0, node.output()
    assert "clean exit" in node.output()
