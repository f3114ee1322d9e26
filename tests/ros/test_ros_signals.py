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


#: A node whose pre-shutdown hook, run after rospy's own (which closes every topic),
#: publishes as a node's loop may in that moment, and says what the node could tell.
WINDOW_NODE = """
import rospy
from std_msgs.msg import Float64
from armvision.ros.node import shutting_down

rospy.init_node("armvision_window", disable_signals=True)
pub = rospy.Publisher("/armvision_test/window", Float64, queue_size=1)

def hook(reason):
    try:
        pub.publish(Float64(1.0))
        print("published")
    except Exception as error:
        print(f"failed: {error}; is_shutdown {rospy.is_shutdown()}; "
              f"shutting_down {shutting_down()}")

rospy.core.add_preshutdown_hook(hook)
print(f"before: shutting_down {shutting_down()}")
rospy.signal_shutdown("test")
print(f"after: shutting_down {shutting_down()}")
"""


def test_a_publish_failing_before_is_shutdown_turns_true_is_seen_as_the_shutdown(core, tmp_path):
    # The race the nodes' loops meet (the world's traceback at a SIGINT, seen once): the
    # topics close before rospy.is_shutdown() says so; shutting_down() says so already.
    node = NodeProcess(
        [sys.executable, "-c", WINDOW_NODE], core.env, tmp_path / "node.log", command=True
    )
    wait_until(lambda: not node.running(), HANG_S, "the node to end")
    assert node.stop() == 0, node.output()
    out = node.output()
    assert "before: shutting_down False" in out, out
    assert "closed topic; is_shutdown False; shutting_down True" in out, out
    assert "after: shutting_down True" in out, out
