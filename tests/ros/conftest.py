"""Fixtures of the live ROS tests: a private roscore on loopback and a recorder node.

They run only where rospy imports (the ROS venv, ``make ros-test``); elsewhere the tests
that use them are skipped.
"""

import shutil

import pytest

# Scripts the tests run as nodes: not modules for --doctest-modules.
collect_ignore = ["coursework_node.py", "signal_node.py"]


@pytest.fixture(scope="session")
def core(tmp_path_factory):
    pytest.importorskip("rospy", reason="rospy: run these in the ROS venv (make ros-test)")
    if shutil.which("roscore") is None:
        pytest.skip("no roscore on PATH (Debian package ros-core)")
    from ros_live import Roscore

    with Roscore(tmp_path_factory.mktemp("ros_home")) as master:
        master.use_here()
        yield master


@pytest.fixture(scope="session")
def recorder(core):
    from ros_live import Recorder

    rec = Recorder("armvision_test", keep_images=True)
    yield rec
    rec.close()
