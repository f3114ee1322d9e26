import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

from armvision.cli import main
from armvision.kinematics import fk
from armvision.robot import make_arm


def run_cli(*args, env=None):
    """The installed entry point in a fresh process, as a user runs it."""
    full_env = {**os.environ, **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "armvision.cli", *args],
        capture_output=True,
        text=True,
        env=full_env,
        timeout=120,
    )


def test_fk_prints_json(capsys):
    assert main(["fk", "1", "1", "1", "-1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["q"] == [1.0, 1.0, 1.0, -1.0]
    np.testing.assert_allclose(out["ee_base"], [3.14, 3.1, 6.12], atol=0.005)


def test_fk_outside_limits_warns_but_answers(capsys):
    assert main(["fk", "1.6", "1.6", "1.6", "-1.6"]) == 0
    captured = capsys.readouterr()
    assert "warning" in captured.err and "q2 = 1.6" in captured.err
    np.testing.assert_allclose(json.loads(captured.out)["ee_base"], [-0.11, 3.41, 5.5], atol=0.005)


@pytest.mark.parametrize(
    "args, message",
    [
        (["fk", "1", "2", "3"], "required"),
        (["fk", "1", "2", "3", "4", "5"], "unrecognized"),
        (["fk", "1", "2", "x", "4"], "not a number: 'x'"),
        (["fk", "1", "2", "nan", "4"], "must be finite"),
        (["render", "--q", "0", "0", "0"], "expected 4 arguments"),
    ],
)
def test_bad_numbers_get_one_line_and_exit_2(args, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(args)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_render_writes_images_and_truth(tmp_path, capsys):
    out = tmp_path / "shot"
    q = [0.3, 0.5, -0.4, 0.8]
    assert main(["render", "--q", *map(str, q), "--t", "3", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["camera1.png", "camera2.png", "truth.json"]
    for name in ("camera1.png", "camera2.png"):
        image = cv2.imread(str(out / name), cv2.IMREAD_UNCHANGED)
        assert image.shape == (800, 800, 3) and image.dtype == np.uint8
    truth = json.loads((out / "truth.json").read_text())
    assert set(truth) >= {
        "t",
        "variant",
        "q",
        "joints_base",
        "spheres_base",
        "target_base",
        "box_base",
    }
    assert truth["t"] == 3.0 and truth["variant"] == "colour" and truth["q"] == q
    assert list(truth["joints_base"]) == ["j1", "j2", "j4", "ee"]
    assert list(truth["spheres_base"]) == ["yellow", "blue", "green", "red"]
    np.testing.assert_allclose(truth["joints_base"]["ee"], fk(make_arm(), q), atol=1e-9)
    np.testing.assert_allclose(truth["spheres_base"]["yellow"], [0, 0, 0.35], atol=1e-9)
    assert len(truth["target_base"]) == 3 and len(truth["box_base"]) == 3


def test_render_black_without_targets(tmp_path):
    out = tmp_path / "black"
    assert (
        main(
            [
                "render",
                "--q",
                "0",
                "0",
                "0",
                "0",
                "--variant",
                "black",
                "--no-targets",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    truth = json.loads((out / "truth.json").read_text())
    assert truth["variant"] == "black" and truth["target_base"] is None
    assert truth["box_base"] is None


def test_render_refuses_q_outside_limits_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "none"
    assert main(["render", "--q", "0", "1.6", "0", "0", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "q2 = 1.6" in err and "joint limits" in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_render_refuses_an_unwritable_out(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["render", "--q", "0", "0", "0", "0", "--out", str(blocker / "sub")]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert main(["render", "--q", "0", "0", "0", "0", "--out", str(blocker)]) == 2
    assert "it is a file" in capsys.readouterr().err


@pytest.mark.parametrize(
    "env, hint",
    [
        ({"MUJOCO_GL": "bogus"}, "MUJOCO_GL"),
        ({"MUJOCO_GL": "egl", "__EGL_VENDOR_LIBRARY_DIRS": "/nonexistent"}, "libegl1"),
    ],
)
def test_no_usable_opengl_gets_a_clear_error(tmp_path, env, hint):
    out = tmp_path / "gl"
    result = run_cli("render", "--q", "0", "0", "0", "0", "--out", str(out), env=env)
    assert result.returncode == 2
    err = result.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert hint in err and "MUJOCO_GL" in err
    assert not out.exists()


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp("render")
    assert main(["render", "--q", "0.4", "0.6", "-0.5", "0.9", "--t", "2", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("method", ["ours", "seed"])
def test_estimate_prints_the_contract_keys(rendered, method, capsys):
    cam1, cam2 = str(rendered / "camera1.png"), str(rendered / "camera2.png")
    assert main(["estimate", cam1, cam2, "--method", method]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"q", "ee_base", "spheres_base", "visible", "residual_px"} <= set(out)
    assert list(out["spheres_base"]) == ["yellow", "blue", "green", "red"]
    assert all(len(v) == 2 for v in out["visible"].values())
    truth = json.loads((rendered / "truth.json").read_text())
    error = np.linalg.norm(np.subtract(out["ee_base"], truth["joints_base"]["ee"]))
    assert {"target_base", "box_base", "target_seen", "box_seen"} <= set(out)
    assert all(
        len(out[k]) == 2 and all(isinstance(b, bool) for b in out[k])
        for k in ("target_seen", "box_seen")
    )
    target_error = np.linalg.norm(np.subtract(out["target_base"], truth["target_base"]))
    if method == "ours":
        np.testing.assert_allclose(out["q"], truth["q"], atol=0.03)
        assert error < 0.03
        assert target_error < 0.02
        assert np.linalg.norm(np.subtract(out["box_base"], truth["box_base"])) < 0.05
        assert out["target_seen"] == [True, True] and out["box_seen"] == [True, True]
        assert out["target_flagged"] is False and out["box_flagged"] is False
        assert 0 < out["target_sigma_m"] < 0.05 and 0 < out["box_sigma_m"] < 0.05
    else:
        assert error < 3.0  # the baseline: metres off, as published
        assert target_error < 3.0


def test_estimate_with_prev_picks_the_twin(rendered, capsys):
    from armvision.kinematics import twin

    cam1, cam2 = str(rendered / "camera1.png"), str(rendered / "camera2.png")
    prev = twin(np.array([0.4, 0.6, -0.5, 0.9]))
    assert main(["estimate", cam1, cam2, "--prev", *map(str, prev)]) == 0
    np.testing.assert_allclose(json.loads(capsys.readouterr().out)["q"], prev, atol=0.03)


def test_estimate_bad_input(tmp_path, rendered, capsys):
    cam1 = str(rendered / "camera1.png")
    missing = str(tmp_path / "nope.png")
    assert main(["estimate", cam1, missing]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "junk.png").write_text("not an image")
    assert main(["estimate", cam1, str(tmp_path / "junk.png")]) == 2
    assert "not a readable image" in capsys.readouterr().err
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((400, 400, 3), np.uint8))
    assert main(["estimate", cam1, str(tmp_path / "small.png")]) == 2
    assert "800 x 800" in capsys.readouterr().err
    cv2.imwrite(str(tmp_path / "grey.png"), np.zeros((800, 800), np.uint8))
    assert main(["estimate", cam1, str(tmp_path / "grey.png")]) == 2
    assert "grey-scale" in capsys.readouterr().err
    cv2.imwrite(str(tmp_path / "sky.png"), np.full((800, 800, 3), 178, np.uint8))
    cv2.imwrite(str(tmp_path / "sky2.png"), np.full((800, 800, 3), 180, np.uint8))
    sky, sky2 = str(tmp_path / "sky.png"), str(tmp_path / "sky2.png")
    assert main(["estimate", sky, sky2]) == 2
    err = capsys.readouterr().err.strip()
    assert "no arm" in err and len(err.splitlines()) == 1
    # One camera's image twice is not the two views (issue 14: q was off by 1 rad).
    assert main(["estimate", cam1, cam1]) == 2
    err = capsys.readouterr().err.strip()
    assert "same image" in err and len(err.splitlines()) == 1


@pytest.fixture(scope="module")
def rendered_black(tmp_path_factory):
    out = tmp_path_factory.mktemp("render_black")
    q = ["0", "0.6", "-0.5", "0.9"]
    assert main(["render", "--variant", "black", "--q", *q, "--t", "2", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize(
    "extra",
    [
        [],
        ["--fixed-q1", "0"],
        ["--method", "seed"],
        ["--method", "baseline", "--fixed-q1", "0"],
        ["--prev", "0", "0.6", "-0.5", "0.9"],
    ],
)
def test_estimate_the_black_arm(rendered_black, extra, capsys):
    cam1, cam2 = str(rendered_black / "camera1.png"), str(rendered_black / "camera2.png")
    assert main(["estimate", cam1, cam2, "--variant", "black", *extra]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["variant"] == "black"
    assert list(out["spheres_base"]) == ["yellow", "blue", "green", "red"]
    truth = json.loads((rendered_black / "truth.json").read_text())
    seed = "seed" in extra or "baseline" in extra
    if not seed:
        np.testing.assert_allclose(out["q"], truth["q"], atol=0.01)
        np.testing.assert_allclose(out["spheres_base"]["yellow"], [0, 0, 0.25], atol=1e-9)
    if "--fixed-q1" in extra or seed:
        assert out["q"][0] == 0.0


@pytest.mark.parametrize("method", ["ours", "seed"])
def test_estimate_fixed_q1_for_the_colour_arm(rendered, method, capsys):
    cam1, cam2 = str(rendered / "camera1.png"), str(rendered / "camera2.png")
    argv = ["estimate", cam1, cam2, "--method", method, "--fixed-q1", "0.4"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["q"][0] == pytest.approx(0.4, abs=1e-12)
    if method == "ours":  # the render's q1 is 0.4: the other three are found as without
        np.testing.assert_allclose(out["q"], [0.4, 0.6, -0.5, 0.9], atol=0.03)


def test_estimate_fixed_q1_bad_input(rendered_black, capsys):
    cam1, cam2 = str(rendered_black / "camera1.png"), str(rendered_black / "camera2.png")
    assert main(["estimate", cam1, cam2, "--variant", "black", "--fixed-q1", "4"]) == 2
    assert "[-pi, pi]" in capsys.readouterr().err
    seed = ["--method", "seed", "--variant", "black", "--fixed-q1", "0.5"]
    assert main(["estimate", cam1, cam2, *seed]) == 2
    assert "q1 = 0" in capsys.readouterr().err
    argv = ["estimate", cam1, cam2, "--variant", "black", "--method", "baseline", "--fixed-q1", "1"]
    assert main(argv) == 2
    assert "q1 = 0" in capsys.readouterr().err


# -- a newcomer's paper cuts: each answered with one line and exit 2, nothing written ------


@pytest.mark.parametrize(
    "args, message",
    [
        (["run", "--duration", "0.001"], "--duration must be at least 0.1 s"),
        (["run", "--duration", "0.05", "--tasks", "3.2"], "--duration must be at least 0.1 s"),
        (["run", "--seed", "-1"], "--seed must be an integer >= 0, got -1"),
    ],
)
def test_run_refuses_what_its_tasks_cannot_take(tmp_path, args, message, capsys):
    out = tmp_path / "out"
    assert main([*args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_negative_numbers_in_scientific_notation_are_values(capsys):
    from armvision.cli import build_parser

    # estimate prints such numbers; fk, --q and --prev take them back.
    assert main(["fk", "-2e-05", "0", "-1E-3", "-.5"]) == 0
    assert json.loads(capsys.readouterr().out)["q"] == [-2e-05, 0.0, -1e-3, -0.5]
    parser = build_parser()
    args = parser.parse_args(["render", "--q", "-2e-05", "1e-3", "-3.5e+0", "-1", "--t", "0"])
    assert args.q == [-2e-05, 1e-3, -3.5, -1.0]
    args = parser.parse_args(["estimate", "a.png", "b.png", "--prev", "-2e-05", "0", "0", "-1e-1"])
    assert args.prev == [-2e-05, 0.0, 0.0, -0.1]
    # Options are still options.
    with pytest.raises(SystemExit):
        parser.parse_args(["fk", "-x", "0", "0", "0"])


@pytest.mark.parametrize("value", ["-inf", "-Infinity", "-nan"])
def test_a_negative_non_number_gets_the_options_message(capsys, tmp_path, value):
    # A value argparse would take for an option: the message says what is wrong with it.
    render = ["render", "--q", "0", value, "0", "0", "--out", str(tmp_path / "r")]
    for argv in (["fk", value, "0", "0", "0"], render):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        err = capsys.readouterr().err
        assert exit_info.value.code == 2
        assert f"must be finite, got '{value}'" in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "r").exists()


def test_version_and_python_dash_m():
    from armvision import __version__

    result = subprocess.run(
        [sys.executable, "-m", "armvision", "--version"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0 and result.stdout.strip() == f"armvision {__version__}"
    result = subprocess.run(
        [sys.executable, "-m", "armvision", "fk", "0", "0", "0", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0 and json.loads(result.stdout)["q"] == [0, 0, 0, 0]


def _sub_commands(parser):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield name, sub
                yield from ((f"{name} {n}", s) for n, s in _sub_commands(sub))


def test_every_sub_command_says_what_it_does_and_every_option_has_help():
    from armvision.cli import build_parser

    commands = dict(_sub_commands(build_parser()))
    assert {"fk", "render", "estimate", "run", "ros", "ros world", "ros follow"} <= set(commands)
    for name, parser in commands.items():
        assert parser.description, name
        for action in parser._actions:
            if action.option_strings and action.dest != "help":
                assert action.help, f"{name} {action.option_strings[0]}"
    assert "(default 0)" in commands["run"].format_help()  # --seed
    assert "(default ./render)" in commands["render"].format_help()


def test_run_help_lists_the_tasks():
    from armvision.cli import build_parser
    from armvision.tasks.runner import TASKS

    text = dict(_sub_commands(build_parser()))["run"].format_help()
    for name in TASKS:  # the coursework's and those run by name only (robustness)
        assert f"\n  {name}  " in text, name


def test_the_readme_names_every_run_option():
    from pathlib import Path

    from armvision.cli import build_parser

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    run = dict(_sub_commands(build_parser()))["run"]
    for action in run._actions:
        for option in action.option_strings:
            if option not in ("-h", "--help"):
                assert option in readme, option


def test_estimate_on_a_folder_says_so(tmp_path, capsys):
    assert main(["estimate", str(tmp_path), str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "is a folder" in err and "no such file" not in err and len(err.splitlines()) == 1


def test_osmesa_without_its_library_gets_a_clear_error(tmp_path):
    import ctypes.util

    if ctypes.util.find_library("OSMesa"):
        pytest.skip("libOSMesa is installed here, so osmesa works")
    out = tmp_path / "gl"
    result = run_cli(
        "render", "--q", "0", "0", "0", "0", "--out", str(out), env={"MUJOCO_GL": "osmesa"}
    )
    assert result.returncode == 2
    err = result.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "MUJOCO_GL=osmesa" in err and "libosmesa6" in err
    assert not out.exists()


def test_a_reader_that_goes_away_gets_no_traceback():
    # armvision fk ... | head: the pipe closes before the JSON is written.
    read, write = os.pipe()
    os.close(read)
    result = subprocess.run(
        [sys.executable, "-m", "armvision", "fk", "0.1", "0.2", "0.3", "0.4"],
        stdout=write,
        stderr=subprocess.PIPE,
        text=True,
        timeout=120,
    )
    os.close(write)
    assert result.stderr == ""
    assert result.returncode == 128 + 13  # as if killed by SIGPIPE
