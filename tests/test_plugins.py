"""Plug-in methods: finding, checking and guarding them (armvision.plugins)."""

import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from armvision.cli import main
from armvision.io import InputError
from armvision.plugins import (
    FailureLog,
    Guard,
    PluginController,
    PluginFailure,
    PluginJoints,
    PluginTargets,
    joint_estimator,
    methods_from_args,
    target_detector,
)
from armvision.vision.estimates import JointEstimate, TargetEstimate
from armvision.vision.joints import JointEstimator

HERE = Path(__file__).resolve().parent
FIXTURES = HERE / "_plugins.py"
IMAGE = np.zeros((800, 800, 3), np.uint8)


def spec(name, attribute):
    return f"{name}={FIXTURES}:{attribute}"


def test_kinds_are_told_by_what_the_object_has():
    (joints,) = methods_from_args([spec("j", "Flaky")])
    assert joints.joints is not None and joints.joints.kind == "joints"
    assert joints.tasks() == ("2.1", "4.1")  # not 4.3: it does not declare the black arm
    (targets,) = methods_from_args([spec("t", "OursTargets")])
    assert targets.targets is not None and targets.tasks() == ("2.2",)
    (control,) = methods_from_args([spec("c", "ours_follower")])
    assert control.controller is not None and control.tasks() == ("3.2", "4.2")


def test_one_name_joins_a_joint_estimator_and_a_controller():
    (method,) = methods_from_args([spec("m", "Flaky"), spec("m", "RaisingController")])
    assert method.joints is not None and method.controller is not None
    assert method.tasks() == ("2.1", "3.2", "4.1", "4.2")


def test_a_module_path_and_the_current_folder(tmp_path, monkeypatch):
    (tmp_path / "my_joints.py").write_text(
        "class Mine:\n    variants = ('colour', 'black')\n"
        "    def estimate(self, a, b, prev=None):\n        return [0, 0, 0, 0]\n"
    )
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    (method,) = methods_from_args(["mine=my_joints:Mine"])
    assert method.joints is not None and method.joints.variants == ("colour", "black")
    assert "4.3" in method.tasks()
    # A relative file path is kept absolute (worker processes may start elsewhere).
    (by_path,) = methods_from_args(["mine=my_joints.py:Mine"])
    assert by_path.joints is not None and Path(by_path.joints.target.split(":")[0]).is_absolute()


def test_an_installed_entry_point_is_found_by_name(tmp_path, monkeypatch):
    site = tmp_path / "site"
    (site / "their_pkg").mkdir(parents=True)
    (site / "their_pkg" / "__init__.py").write_text(
        "class Joints:\n    def estimate(self, a, b, prev=None):\n        return [0, 0, 0, 0]\n"
    )
    info = site / "their_pkg-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: their-pkg\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[armvision.methods]\ntheirs = their_pkg:Joints\n")
    monkeypatch.syspath_prepend(str(site))
    (method,) = methods_from_args(["theirs"])
    assert method.joints is not None and method.joints.target == "their_pkg:Joints"


@pytest.mark.parametrize(
    "value, message",
    [
        ("x=no_such_module_here:make", "cannot import 'no_such_module_here'"),
        (spec("x", "nothing"), "implements no armvision protocol"),
        (spec("x", "broken_factory"), "the factory raised OSError: the model file is missing"),
        (spec("x", "NOT_CALLABLE"), "is not callable"),
        (spec("x", "missing"), "has no attribute 'missing'"),
        (spec("x", "Both"), "has both estimate() and step()"),
        (spec("ours", "Flaky"), "'ours' is taken"),
        ("bad name=m:f", "must start with a letter"),
        ("x=justamodule", "package.module:factory"),
        ("not_installed_anywhere", "no installed method 'not_installed_anywhere'"),
        (f"x={HERE}/nope.py:f", "no such file"),
    ],
)
def test_bad_methods_are_refused_in_one_line(value, message):
    with pytest.raises(InputError) as error:
        methods_from_args([value])
    assert message in str(error.value) and "\n" not in str(error.value)
    assert str(error.value).startswith(f"--method {value}")


def test_two_joint_estimators_for_one_name_are_refused():
    with pytest.raises(InputError, match="already has a joints"):
        methods_from_args([spec("m", "Flaky"), spec("m", "Sleeper")])


@pytest.mark.parametrize(
    "value, message",
    [
        ("x=no_such_module_here:make", "cannot import 'no_such_module_here'"),
        (spec("x", "nothing"), "which implements no armvision protocol"),
    ],
)
def test_the_cli_says_what_is_wrong_exits_2_and_writes_nothing(tmp_path, capsys, value, message):
    out = tmp_path / "results"
    code = main(
        ["run", "--tasks", "2.1", "--duration", "0.1", "--out", str(out), "--method", value]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and message in err and err.startswith("armvision run: error:")
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_the_cli_refuses_a_zero_timeout(tmp_path, capsys):
    code = main(["run", "--out", str(tmp_path / "o"), "--method-timeout", "0"])
    assert code == 2 and "--method-timeout must be > 0" in capsys.readouterr().err


def test_guard_turns_raises_and_hangs_into_failures():
    # The calls that must return get a timeout that only catches a hang; the short one is
    # set only for the call that never returns before it (no test depends on speed).
    guard = Guard(timeout_s=60.0)
    assert guard.call(lambda x: x + 1, 1) == 2
    with pytest.raises(PluginFailure) as failure:
        guard.call(lambda: 1 / 0)
    assert failure.value.why == "raised" and "ZeroDivisionError" in str(failure.value)
    release = threading.Event()
    guard.timeout_s = 0.2
    with pytest.raises(PluginFailure) as failure:
        guard.call(release.wait, 600.0)  # returns only when released
    assert failure.value.why == "timeout"
    with pytest.raises(PluginFailure, match="still busy"):
        guard.call(lambda: 0)  # not called again while the hung call runs
    guard.timeout_s = 60.0
    release.set()
    for _ in range(1200):  # once it has returned, calls go through again (60 s: a hang)
        try:
            assert guard.call(lambda: 5) == 5
            break
        except PluginFailure:
            time.sleep(0.05)
    else:
        raise AssertionError("the guard never recovered")
    guard.close()


def _flaky():
    import importlib.util

    spec_ = importlib.util.spec_from_file_location("_plugins_fixture", FIXTURES)
    module = importlib.util.module_from_spec(spec_)
    spec_.loader.exec_module(module)
    return module


def test_joint_adapter_checks_answers_and_keeps_the_plugins_own_prev():
    plugin = _flaky().Flaky()
    adapter = PluginJoints(plugin)
    first = adapter.estimate(IMAGE, IMAGE)
    assert isinstance(first, JointEstimate) and first.q.tolist() == [0, 0, 0, 1]
    whys = []
    for _ in range(4):
        with pytest.raises(PluginFailure) as failure:
            adapter.estimate(IMAGE, IMAGE, first)
        whys.append(failure.value.why)
    assert whys == ["raised", "not_finite", "wrong_shape", "wrong_shape"]
    sixth = adapter.estimate(IMAGE, IMAGE, first)
    assert sixth.q[3] == 6.0
    # The plug-in saw its own answer (the list), not the adapter's JointEstimate.
    assert plugin.prevs[0] is None and plugin.prevs[1] == [0.0, 0.0, 0.0, 1.0]
    assert not IMAGE.any()  # it zeroed its copy, not ours
    adapter.close()


def test_our_own_estimator_passes_through_unchanged():
    adapter = PluginJoints(JointEstimator())
    from armvision.sim.snapshot import snapshot

    shot = snapshot([0.0, 0.4, -0.3, 0.5], t=1.0)
    mine = adapter.estimate(*shot.images)
    ours = JointEstimator().estimate(*shot.images)
    np.testing.assert_array_equal(mine.q, ours.q)
    adapter.close()


def test_target_answers_of_every_accepted_shape():
    class Answers:
        kind = "targets"

        def __init__(self):
            self.answers = iter(
                [[1.0, 2.0, 3.0], ([1.0, 2.0, 3.0], None), None, [1.0, 2.0], [np.inf, 0, 0]]
            )

        def estimate(self, image1, image2, prev=None):
            return next(self.answers)

    adapter = PluginTargets(Answers())
    one = adapter.estimate(IMAGE, IMAGE)
    assert isinstance(one, TargetEstimate) and one.target_base.tolist() == [1, 2, 3]
    assert one.box_base is None
    assert adapter.estimate(IMAGE, IMAGE).target_base.tolist() == [1, 2, 3]
    assert adapter.estimate(IMAGE, IMAGE).lost
    for why in ("wrong_shape", "not_finite"):
        with pytest.raises(PluginFailure) as failure:
            adapter.estimate(IMAGE, IMAGE)
        assert failure.value.why == why
    adapter.close()


def test_controller_answers_become_commands():
    class Echo:
        def step(self, q, ee, target, box=None):
            return q + 0.1

    ctl = PluginController(Echo())
    command = ctl.step(np.zeros(4), np.zeros(3), None)
    np.testing.assert_allclose(command.q, 0.1)
    np.testing.assert_allclose(command.dq, 0.1)
    ctl.close()


def test_failure_log_counts_by_kind():
    log = FailureLog(5)
    log.add(1, PluginFailure("raised", "ValueError: boom"), t=0.07)
    log.add(1, PluginFailure("timeout", "late"))  # a frame counts once
    log.add(3, PluginFailure("timeout", "late"))
    assert log.codes.tolist() == [0, 1, 0, 4, 0]
    assert log.counts() == {
        "total": 2,
        "raised": 1,
        "not_finite": 0,
        "wrong_shape": 0,
        "timeout": 1,
    }
    assert log.first == "frame 2 (t = 0.07 s): raised: ValueError: boom"


def test_names_resolve_to_estimators_for_replay():
    methods = methods_from_args([spec("mine", "Flaky"), spec("tg", "OursTargets")])
    assert isinstance(joint_estimator("ours"), JointEstimator)
    assert isinstance(joint_estimator("mine", methods=methods), PluginJoints)
    assert isinstance(target_detector("tg", methods=methods), PluginTargets)
    with pytest.raises(InputError, match="handles the colour arm only"):
        joint_estimator("mine", "black", methods=methods)
    with pytest.raises(InputError, match="no joint estimator"):
        joint_estimator("tg", methods=methods)
    with pytest.raises(InputError, match="unknown method"):
        joint_estimator("nobody", methods=methods)


def test_stamps_reach_a_plugin_that_takes_them_and_only_that_one():
    from armvision.plugins import PluginJoints

    class Plain:
        def estimate(self, image1, image2, prev=None):
            return [0.0, 0.1, 0.2, 0.3]

    class Stamped:
        seen = None

        def estimate(self, image1, image2, prev=None, stamps=None):
            Stamped.seen = stamps
            return [0.0, 0.1, 0.2, 0.3]

    image = np.zeros((800, 800, 3), np.uint8)
    for plugin in (Plain(), Stamped()):
        joints = PluginJoints(plugin, timeout_s=60)
        try:
            estimate = joints.estimate(image, image, None, stamps=(2.0, 1.9))
        finally:
            joints.close()
        np.testing.assert_allclose(estimate.q, [0.0, 0.1, 0.2, 0.3])
    assert Stamped.seen == (2.0, 1.9)
