"""The ``armvision ros`` commands' edges that need no master: parsing, a missing rospy,
and that nothing else in armvision ever imports ROS."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from armvision.cli import build_parser, main

SRC = Path(__file__).resolve().parents[2] / "src" / "armvision"
ROS_MODULES = {"rospy", "rosgraph", "rosbag", "message_filters", "sensor_msgs", "std_msgs"}
ROS_MODULES |= {"geometry_msgs", "roslib", "rospkg"}


def test_ros_commands_parse():
    args = build_parser().parse_args(["ros", "world", "--variant", "black", "--no-target-motion"])
    assert (args.ros_command, args.variant, args.no_target_motion) == ("world", "black", True)
    args = build_parser().parse_args(["ros", "estimate", "--variant", "black"])
    assert (args.ros_command, args.variant) == ("estimate", "black")
    args = build_parser().parse_args(["ros", "follow", "--avoid-box"])
    assert (args.ros_command, args.avoid_box) == ("follow", True)


def test_missing_rospy_is_one_line_saying_what_to_install(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rospy", None)  # import rospy now raises ImportError
    assert main(["ros", "world"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("armvision ros: error: ")
    assert "apt-get install ros-core python3-rospy" in err and "/usr/bin/python3" in err


def test_the_rest_of_armvision_never_imports_ros():
    code = (
        "import sys; from armvision.cli import main; main(['fk', '0', '0', '0', '0']);"
        "import armvision.sim, armvision.vision.joints, armvision.tasks.runner;"
        f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {sorted(ROS_MODULES)!r});"
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)


def test_only_the_ros_package_imports_ros_and_only_the_cli_imports_it():
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC).parts
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                if rel[0] != "ros":
                    assert name.split(".")[0] not in ROS_MODULES, f"{path} imports {name}"
                if name.startswith("armvision.ros"):
                    assert rel[0] in {"ros", "cli"}, f"{path} imports {name}"


@pytest.mark.parametrize("argv", [["ros"], ["ros", "fly"]])
def test_ros_needs_a_known_subcommand(argv, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
