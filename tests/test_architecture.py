"""The dependency rules of STYLE.md, checked on the source by walking its imports (ast)."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "armvision"

# Every top-level module and package of armvision -> the armvision modules it may import.
# Dependencies point one way: robot -> kinematics, camera -> sim, vision, control -> tasks
# -> report, cli. A module or package missing from this table fails the test below.
BASE = {"robot", "io"}
ALLOWED = {
    "__init__": {"tasks"},  # armvision.evaluate, imported when called
    "__main__": {"cli"},
    "robot": set(),
    "io": set(),
    "camera": set(),
    "camera_file": {"camera", "io"},  # the camera file: JSON in and out, checked
    # The calibrate command: frames from folders or bags, the fit, the camera file.
    "calibrate": BASE | {"camera", "camera_file", "record", "vision"},
    "kinematics": {"robot"},
    "target_shapes": set(),
    "target_paths": {"robot"},
    "corruptions": set(),  # image faults for the robustness benchmark: evaluation side
    "record": BASE,
    # Plug-in methods (--method): load, check and guard them; resolve method names.
    "plugins": BASE | {"kinematics", "camera", "target_shapes", "vision", "control"},
    # The Rerun logger draws the arm, the cameras and the estimates (rerun imported lazily).
    "rerun_log": BASE | {"kinematics", "camera", "target_shapes", "control", "vision"},
    "control": BASE | {"kinematics", "target_shapes"},
    "vision": BASE | {"kinematics", "camera", "target_shapes"},
    "sim": BASE | {"kinematics", "camera", "target_shapes", "target_paths"},
    "report": BASE | {"kinematics", "camera", "target_shapes"},
    "tasks": BASE
    | {
        "kinematics",
        "camera",
        "camera_file",
        "target_shapes",
        "target_paths",
        "record",
        "corruptions",
    }
    | {"rerun_log", "plugins"}
    | {"sim", "vision", "control", "report"},
    "ros": BASE
    | {
        "kinematics",
        "camera",
        "camera_file",
        "target_shapes",
        "target_paths",
        "record",
        "rerun_log",
    }
    | {"sim", "vision", "control"},
    "sweep": BASE | {"report", "tasks", "corruptions", "plugins"},  # Ray lives here, lazily
    # Replay of a recorded bag: the estimators over its images, scored on its truth topics
    # (evaluation, like tasks/; it reads no simulator).
    "replay": BASE | {"kinematics", "record", "vision", "control", "tasks", "plugins", "rerun_log"},
    "cli": BASE
    | {
        "kinematics",
        "camera",
        "camera_file",
        "calibrate",
        "target_shapes",
        "target_paths",
        "record",
        "rerun_log",
        "corruptions",
    }
    | {"sim", "vision", "control", "report", "tasks", "ros", "sweep", "plugins", "replay"},
}
PURE = {"kinematics", "camera", "control", "target_shapes", "target_paths"}  # numpy + stdlib

# Modules inside a package held to a narrower table (their package's rule applies too):
# the seed team's baseline is their code rewritten, so it uses none of armvision's own
# estimators, fits or controller, only the shared estimate types and the controller's
# Command; the old import paths of the baseline only re-export it; the baseline's
# paragraphs are plain text. A module may import what a listed name or its children are.
INNER = {
    ("vision", "baseline"): {"io", "vision.estimates", "vision.baseline"},
    ("vision", "seed.py"): {"vision.baseline"},
    ("vision", "seed_black.py"): {"vision.baseline"},
    ("control", "baseline.py"): {"robot", "kinematics", "control.servo"},
    ("tasks", "seed_about.py"): set(),
}

# Ground truth: the simulator, the objects' paths, World.truth() and its Truth. Only the
# world (sim/, and the ROS world node, which publishes it as Gazebo's model states did),
# the evaluation (tasks/) and the CLI (its render command writes truth.json) touch them.
TRUTH_MODULES = {"sim", "target_paths"}
# Replay scores a bag's estimates on the truth topics the bag holds (evaluation, as tasks/).
TRUTH_READERS = {
    ("tasks",),
    ("sim",),
    ("target_paths.py",),
    ("cli",),
    ("ros", "world.py"),
    ("replay",),
}


def top_level(path):
    return path.relative_to(SRC).parts[0].removesuffix(".py")


def armvision_imports(tree):
    """(node, module) for every armvision module a tree imports, ``armvision.x.y`` -> x.y."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
            if node.module == "armvision":  # from armvision import sim, kinematics, ...
                names = [f"armvision.{alias.name}" for alias in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "armvision" and len(parts) > 1:
                yield node, ".".join(parts[1:])


def is_module(name):
    return (SRC / name).is_dir() or (SRC / f"{name}.py").is_file()


def all_sources():
    return sorted(SRC.rglob("*.py"))


def test_the_table_covers_every_module():
    tops = {top_level(p) for p in all_sources()}
    assert tops == set(ALLOWED), f"modules missing from ALLOWED: {tops - set(ALLOWED)}"
    for allowed in ALLOWED.values():
        assert all(is_module(m) for m in allowed)


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_dependencies_point_one_way(package):
    paths = [p for p in all_sources() if top_level(p) == package]
    assert paths
    for path in paths:
        for node, name in armvision_imports(ast.parse(path.read_text())):
            target = name.split(".")[0]
            if target == package or not is_module(target):  # itself, or __version__
                continue
            assert target in ALLOWED[package], f"{path.name}:{node.lineno} imports {name}"


def outside(source, allowed):
    """(line, module) for each armvision import of ``source`` that ``allowed`` lacks."""
    for node, name in armvision_imports(ast.parse(source)):
        if not any(name == a or name.startswith(f"{a}.") for a in allowed):
            yield node.lineno, name


@pytest.mark.parametrize("inner", sorted(INNER))
def test_inner_modules_keep_their_narrower_table(inner):
    allowed = INNER[inner]
    assert SRC.joinpath(*inner).exists(), f"INNER names a missing module: {inner}"
    assert all(is_module(m.split(".")[0]) for m in allowed)
    paths = [p for p in all_sources() if p.relative_to(SRC).parts[: len(inner)] == inner]
    assert paths
    for path in paths:
        bad = list(outside(path.read_text(), allowed))
        assert not bad, f"{path.relative_to(SRC)} imports {bad}"


@pytest.mark.parametrize(
    "planted",
    [
        "from armvision.vision.joints import JointEstimator",
        "from armvision.vision import segment",
        "import armvision.vision.fitting",
        "from armvision.camera import CAMERAS",
    ],
)
def test_the_inner_check_catches_a_plant(planted):
    # The baseline using armvision's own vision must fail the rule above.
    source = (SRC / "vision" / "baseline" / "joints.py").read_text() + "\n" + planted + "\n"
    assert list(outside(source, INNER[("vision", "baseline")]))


@pytest.mark.parametrize("package", sorted(PURE))
def test_pure_cores_use_numpy_only(package):
    allowed = {"numpy", "math", "dataclasses", "typing", "__future__", "collections", "armvision"}
    for path in [p for p in all_sources() if top_level(p) == package]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                assert name.split(".")[0] in allowed, f"{path.name} imports {name}"


def truth_uses(source):
    """Where a module's source touches ground truth: (line, what)."""
    tree = ast.parse(source)
    for node, name in armvision_imports(tree):
        if name.split(".")[0] in TRUTH_MODULES:
            yield node.lineno, f"imports armvision.{name}"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr in {"truth", "Truth"}:
            yield node.lineno, f".{node.attr}"
        elif isinstance(node, ast.Name) and node.id == "Truth":
            yield node.lineno, "Truth"
        elif isinstance(node, ast.alias) and node.name.split(".")[-1] == "Truth":
            yield node.lineno, "imports Truth"


def test_only_tasks_read_ground_truth():
    for path in all_sources():
        rel = path.relative_to(SRC).parts
        if any(rel[: len(reader)] == reader for reader in TRUTH_READERS):
            continue
        uses = list(truth_uses(path.read_text()))
        assert not uses, f"{path.relative_to(SRC)} reads ground truth: {uses}"


@pytest.mark.parametrize(
    "planted",
    [
        "from armvision.target_paths import sphere_path_base",
        "from armvision import target_paths",
        "import armvision.sim.world",
        "from armvision.sim import World",
        "from armvision.sim.world import Truth",
        "def peek(world):\n    return world.truth().target_base",
    ],
)
def test_the_truth_check_catches_a_plant(planted):
    # The check above must fail on each of these in vision/ (or control/): a test that
    # cannot fail is a defect.
    source = (SRC / "vision" / "targets.py").read_text() + "\n" + planted + "\n"
    assert list(truth_uses(source))
