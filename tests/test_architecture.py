"""The dependency rules of STYLE.md, checked on the source by walking its imports."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "armvision"

# package -> armvision packages it must never import
FORBIDDEN = {
    "robot": {"sim", "vision", "control", "tasks", "report", "cli", "camera"},
    "kinematics": {"sim", "vision", "control", "tasks", "report", "cli", "camera"},
    "camera": {"sim", "vision", "control", "tasks", "report", "cli", "kinematics"},
    "vision": {"sim", "control", "tasks", "report", "cli"},
    "control": {"sim", "vision", "tasks", "report", "cli"},
    "sim": {"vision", "control", "tasks", "report", "cli"},
    "report": {"cli", "sweep"},
    "sweep": {"cli"},
}
PURE = {"kinematics", "camera", "control"}  # numpy only (plus the standard library)


def imports_of(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module


def modules(package):
    target = SRC / package
    return sorted(target.rglob("*.py")) if target.is_dir() else [SRC / f"{package}.py"]


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_dependencies_point_one_way(package):
    for path in modules(package):
        for name in imports_of(path):
            parts = name.split(".")
            if parts[0] == "armvision" and len(parts) > 1:
                assert parts[1] not in FORBIDDEN[package], f"{path.name} imports {name}"


@pytest.mark.parametrize("package", sorted(PURE))
def test_pure_cores_use_numpy_only(package):
    allowed = {"numpy", "math", "dataclasses", "typing", "__future__", "collections", "armvision"}
    for path in modules(package):
        for name in imports_of(path):
            assert name.split(".")[0] in allowed, f"{path.name} imports {name}"


def test_only_tasks_read_ground_truth():
    # Ground truth leaves the world through World.truth() and Truth; nobody but tasks/
    # (and the CLI's render command, which writes it for the user, and the ROS world node,
    # which publishes it as Gazebo's model states did) may touch them.
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC).parts
        if rel[0] in {"tasks", "sim", "cli.py"} or rel == ("ros", "world.py"):
            continue
        text = path.read_text()
        assert ".truth(" not in text and "Truth" not in text, f"{path} reads ground truth"
