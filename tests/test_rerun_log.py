"""Rerun recordings (armvision.rerun_log, run --rerun): written, read back through the SDK.

The recordings are read back with ``rerun.chunk.RrdReader`` (rerun-sdk 0.46's reader):
every entity path on the ``sim_time`` timeline with one row per frame, and the logged
poses against the truth (the run's own ``series.csv``, or the q the test logged).
"""

import csv
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from armvision import kinematics
from armvision.camera import CAMERAS, project
from armvision.cli import main
from armvision.io import InputError
from armvision.robot import BASE_IN_WORLD, make_arm
from armvision.vision.estimates import JointEstimate, TargetEstimate

# make test installs the extra: there a missing SDK fails instead of skipping.
if os.environ.get("ARMVISION_REQUIRE_RERUN"):
    import rerun as rr
else:
    rr = pytest.importorskip(
        "rerun", reason="needs the rerun extra: pip install 'armvision[rerun]'"
    )

from armvision.rerun_log import (  # noqa: E402
    RERUN_VERSION,
    RerunLogger,
    check_rrd_path,
    read_column,
    require_rerun,
    rows_per_entity,
)

#: Every entity a frame with images, a joint and a target estimate and the truth logs.
ARM_AND_TARGETS = {
    "base/arm/true/links",
    "base/arm/true/spheres",
    "base/arm/estimated/links",
    "base/arm/estimated/spheres",
    "base/target/true",
    "base/target/estimated",
    "base/box/true",
    "base/box/estimated",
    "series/joints/true",
    "series/joints/estimated",
    "series/residual_px/joints",
    "series/residual_px/targets",
    "series/flags/held",
    "series/flags/target_seen",
    "series/flags/box_seen",
    "series/flags/target_tracked",
    *(
        f"base/camera{c}/overlay/{part}"
        for c in (1, 2)
        for part in ("skeleton", "spheres", "target", "box")
    ),
}
IMAGES = {"base/camera1/image", "base/camera2/image"}
CHASE = {"series/ee_to_sphere/true", "series/ee_to_sphere/estimated"}
CHASE |= {"series/ee_to_sphere/reach_bound", "base/goal"}
CLEARANCE = {"base/clearance", "series/clearance/true", "series/clearance/estimated"}
#: What task 2.1 logs: the estimated arm, no target estimate.
JOINT_TASK = {
    e for e in ARM_AND_TARGETS if "target/estimated" not in e and "box/estimated" not in e
}
JOINT_TASK -= {f"series/{n}" for n in ("residual_px/targets", "flags/target_seen")}
JOINT_TASK -= {"series/flags/box_seen", "series/flags/target_tracked"}
JOINT_TASK -= {f"base/camera{c}/overlay/{p}" for c in (1, 2) for p in ("target", "box")}


def _image(value):
    return np.full((800, 800, 3), value, np.uint8)


def _targets(i):
    if i % 10 == 3:  # lost now and then
        return TargetEstimate.nothing()
    return TargetEstimate(
        np.array([2.0, 1.0, 6.0 + 0.01 * i]),
        np.array([-2.0, 1.5, 5.0]),
        np.array([True, i % 2 == 0]),
        np.array([True, True]),
        residual_px=0.5,
        tracked=i > 0,
    )


def _log_synthetic(path, n=45, **kwargs):
    """n frames of a known arm and targets; returns (t, q) as logged."""
    arm = make_arm()
    t = np.arange(1, n + 1) / 30
    q = np.stack([0.3 * np.sin(t), 0.5 * np.sin(2 * t), -0.4 * t, 0.2 * np.cos(t)], axis=1)
    with RerunLogger(path, image_every=2, chase=True, clearance=True, **kwargs) as log:
        for i in range(n):
            log.frame(
                t[i],
                images=(_image(100), _image(200)),
                joint=JointEstimate.from_q(q[i] + 0.01, arm),
                targets=_targets(i),
                q_true=q[i],
                target_true_base=np.array([2.0, 1.0, 6.0]),
                box_true_base=np.array([-2.0, 1.5, 5.0]),
                goal_base=np.array([np.nan] * 3) if i == 0 else np.array([1.0, 1.0, 7.0]),
                clearance_estimated_m=None if i < 2 else 1.5,
            )
    return t, q


def test_every_entity_has_a_row_per_frame_and_the_poses_read_back(tmp_path):
    path = tmp_path / "synthetic.rrd"
    n = 45  # one flush of 30 frames, the rest on close
    t, q = _log_synthetic(path, n)
    rows = rows_per_entity(path)
    expected = ARM_AND_TARGETS | CHASE | CLEARANCE
    assert set(rows) == expected | IMAGES
    assert {e: rows[e] for e in expected} == dict.fromkeys(expected, n)
    assert rows["base/camera1/image"] == rows["base/camera2/image"] == 23  # every 2nd

    arm = make_arm()
    times, centres = read_column(path, "base/arm/true/spheres", "Ellipsoids3D:centers")
    np.testing.assert_allclose(times, t, atol=1e-9)
    np.testing.assert_allclose(
        np.array(centres), kinematics.sphere_centres(arm, q), atol=1e-5
    )  # float32 in the file
    _, strips = read_column(path, "base/arm/true/links", "LineStrips3D:strips")
    np.testing.assert_allclose(
        np.array([s[0] for s in strips]), kinematics.joint_positions(arm, q), atol=1e-5
    )
    _, values = read_column(path, "series/joints/true", "Scalars:scalars")
    np.testing.assert_allclose(np.array(values), q, atol=1e-12)
    _, values = read_column(path, "series/joints/estimated", "Scalars:scalars")
    np.testing.assert_allclose(np.array(values), q + 0.01, atol=1e-12)
    _, dist = read_column(path, "series/ee_to_sphere/true", "Scalars:scalars")
    ee = kinematics.fk(arm, q)
    np.testing.assert_allclose(
        np.array(dist)[:, 0], np.linalg.norm(ee - [2.0, 1.0, 6.0], axis=1), atol=1e-12
    )
    # A lost target is a row with no instance: the viewer shows nothing, not a stale one.
    _, target = read_column(path, "base/target/estimated", "Ellipsoids3D:centers")
    assert [len(v) for v in target] == [0 if i % 10 == 3 else 1 for i in range(n)]
    _, goal = read_column(path, "base/goal", "Points3D:positions")
    assert [len(v) for v in goal] == [0] + [1] * (n - 1)
    _, flags = read_column(path, "series/flags/target_seen", "Scalars:scalars")
    assert np.array(flags)[0].tolist() == [1.0, 1.0] and np.array(flags)[1].tolist() == [
        1.0,
        0.0,
    ]


def test_the_cameras_are_logged_at_their_poses_with_rerun_pixel_convention(tmp_path):
    path = tmp_path / "cameras.rrd"
    _log_synthetic(path, 3)
    p_base = np.array([[1.0, -2.0, 4.0], [0.0, 0.0, 0.0], [-3.0, 2.5, 8.0]])
    for cam in CAMERAS:
        entity = f"base/{cam.name}"
        _, translation = read_column(path, entity, "Transform3D:translation")
        _, mat = read_column(path, entity, "Transform3D:mat3x3")
        _, k = read_column(path, entity, "Pinhole:image_from_camera")
        _, resolution = read_column(path, entity, "Pinhole:resolution")
        assert resolution == [[[800.0, 800.0]]]  # one static row, one instance
        # Rerun's matrices are column-major; the transform maps camera to base.
        cam_to_base = np.array(mat[0][0], dtype=float).reshape(3, 3).T
        K = np.array(k[0][0], dtype=float).reshape(3, 3).T
        p_cam = (p_base - np.array(translation[0][0])) @ cam_to_base  # R^T's inverse
        uv = (p_cam @ K.T)[:, :2] / p_cam[:, 2:]
        # Rerun's pixel grid starts at the top-left pixel's corner, armvision's at its
        # centre: the same points half a pixel apart.
        expected = project(cam, p_base + BASE_IN_WORLD) + 0.5
        np.testing.assert_allclose(uv, expected, atol=1e-3)


def test_an_error_while_logging_leaves_no_file(tmp_path):
    path = tmp_path / "interrupted.rrd"
    with pytest.raises(KeyboardInterrupt):
        with RerunLogger(path) as log:
            log.frame(0.0, q_true=np.zeros(4))
            raise KeyboardInterrupt
    assert not path.exists()
    log.close()  # idempotent after the abort


def test_close_finishes_a_file_the_rerun_tool_verifies(tmp_path):
    path = tmp_path / "verified.rrd"
    _log_synthetic(path, 5)
    binary = Path(sys.executable).parent / "rerun"
    if not binary.exists():
        pytest.skip("the rerun-sdk wheel's rerun binary is not next to this Python")
    done = subprocess.run(
        [str(binary), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "verified without error" in done.stdout + done.stderr


@pytest.mark.parametrize(
    ("name", "message"),
    [("run.bag", "ending in .rrd"), ("missing/run.rrd", "not a writable folder")],
)
def test_bad_rrd_paths_are_refused(tmp_path, name, message):
    with pytest.raises(InputError, match=message):
        check_rrd_path(tmp_path / name)
    (tmp_path / "folder.rrd").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        check_rrd_path(tmp_path / "folder.rrd")


@pytest.mark.parametrize("name", ["run.bag", "missing/run.rrd", "folder.rrd"])
def test_run_with_a_bad_rerun_path_exits_2_and_writes_nothing(tmp_path, capsys, name):
    (tmp_path / "folder.rrd").mkdir()
    before = sorted(tmp_path.rglob("*"))
    code = main(
        ["run", "--tasks", "2.1", "--duration", "1", "--out", str(tmp_path / "out")]
        + ["--rerun", str(tmp_path / name)]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "--rerun" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert sorted(tmp_path.rglob("*")) == before


def test_a_run_without_the_sdk_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun raises ImportError
    code = main(
        ["run", "--tasks", "2.1", "--duration", "1", "--out", str(tmp_path / "out")]
        + ["--rerun", str(tmp_path / "run.rrd")]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "pip install 'armvision[rerun]'" in err and f"rerun-sdk=={RERUN_VERSION}" in err
    assert list(tmp_path.iterdir()) == []


def test_another_sdk_release_is_refused(monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", types.SimpleNamespace(__version__="0.20.0"))
    with pytest.raises(InputError, match="found 0.20.0") as refused:
        require_rerun()
    assert f"pip install rerun-sdk=={RERUN_VERSION}" in str(refused.value)


def test_rerun_without_a_camera_task_is_refused(tmp_path, capsys):
    code = main(["run", "--tasks", "3.1", "--out", str(tmp_path / "out")] + ["--rerun", "x.rrd"])
    assert code == 2
    assert "runs the cameras in time" in capsys.readouterr().err


def _series(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


@pytest.mark.slow
def test_task_21_run_writes_a_recording_of_its_frames(tmp_path, capsys):
    rrd = tmp_path / "run21.rrd"
    code = main(
        ["run", "--tasks", "2.1", "--duration", "1", "--quiet", "--jobs", "1"]
        + ["--out", str(tmp_path / "out"), "--rerun", str(rrd)]
    )
    assert code == 0, capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "run21.rrd"]  # no temp
    rows = rows_per_entity(rrd)
    assert set(rows) == JOINT_TASK | IMAGES | {"base/target/true", "base/box/true"}
    assert all(rows[e] == 30 for e in rows if e not in IMAGES)  # 1 s at 30 Hz
    assert rows["base/camera1/image"] == 15  # every 2nd by default
    series = _series(tmp_path / "out" / "2.1" / "series.csv")
    times, q = read_column(rrd, "series/joints/true", "Scalars:scalars")
    np.testing.assert_allclose(times, series["t"], atol=1e-9)
    for j in range(4):
        np.testing.assert_allclose(np.array(q)[:, j], series[f"q{j + 1}_true"], rtol=1e-8)
        _, est = read_column(rrd, "series/joints/estimated", "Scalars:scalars")
        np.testing.assert_allclose(np.array(est)[:, j], series[f"q{j + 1}_ours"], rtol=1e-8)


@pytest.mark.slow
def test_task_42_run_logs_the_closed_loop_and_the_clearance(tmp_path, capsys):
    rrd = tmp_path / "run42.rrd"
    code = main(
        ["run", "--tasks", "4.2", "--duration", "1", "--quiet", "--jobs", "1"]
        + ["--out", str(tmp_path / "out"), "--rerun", str(rrd), "--rerun-image-every", "1"]
    )
    assert code == 0, capsys.readouterr().err
    rows = rows_per_entity(rrd)
    assert set(rows) == ARM_AND_TARGETS | CHASE | CLEARANCE | IMAGES
    assert set(rows.values()) == {30}  # every entity, images too, one row per frame
    series = _series(tmp_path / "out" / "4.2" / "series.csv")
    _, strips = read_column(rrd, "base/arm/true/links", "LineStrips3D:strips")
    ee = np.array([s[0][-1] for s in strips])
    true_ee = np.stack([series[f"ours_ee_true_{a}"] for a in "xyz"], axis=1)
    np.testing.assert_allclose(ee, true_ee, atol=1e-5)
    _, target = read_column(rrd, "base/target/true", "Ellipsoids3D:centers")
    true_sphere = np.stack([series[f"sphere_true_{a}"] for a in "xyz"], axis=1)
    np.testing.assert_allclose(np.array([v[0] for v in target]), true_sphere, atol=1e-5)
    _, box = read_column(rrd, "base/box/true", "Boxes3D:centers")
    true_box = np.stack([series[f"box_true_{a}"] for a in "xyz"], axis=1)
    np.testing.assert_allclose(np.array([v[0] for v in box]), true_box, atol=1e-5)
    for entity, column in (
        ("series/ee_to_sphere/true", "ours_distance"),
        ("series/ee_to_sphere/reach_bound", "reach_bound"),
        ("series/clearance/true", "ours_clearance_true"),
    ):
        _, values = read_column(rrd, entity, "Scalars:scalars")
        np.testing.assert_allclose(np.array(values)[:, 0], series[column], atol=1e-7)


@pytest.mark.slow
def test_an_interrupted_run_leaves_no_recording(tmp_path, monkeypatch):
    from armvision.tasks import runner

    frame = RerunLogger.frame

    def interrupt_at_frame_5(self, t, **kwargs):
        if self.frames == 5:
            raise KeyboardInterrupt
        frame(self, t, **kwargs)

    monkeypatch.setattr(RerunLogger, "frame", interrupt_at_frame_5)
    with pytest.raises(KeyboardInterrupt):
        runner.run(
            ["2.1"], tmp_path / "out", duration=1.0, jobs=1, stream=None, rerun=tmp_path / "x.rrd"
        )
    assert list(tmp_path.iterdir()) == []  # no recording, no temporary file, no results


_BAD_NODE_OPTIONS = [
    ("node.bag", [], "ending in .rrd"),
    ("missing/node.rrd", [], "not a writable folder"),
    ("node.rrd", ["--rerun-image-every", "0"], "--rerun-image-every must be >= 1"),
]


@pytest.mark.parametrize(
    ("node", "name", "extra", "message"),
    [
        (node, *bad)
        for node in ("estimate", "world", "follow")
        for bad in _BAD_NODE_OPTIONS
        if node != "follow" or not bad[1]  # the follower logs no images
    ],
)
def test_ros_nodes_check_their_rerun_path_before_starting(
    tmp_path, capsys, node, name, extra, message
):
    # No master runs here: the check comes first (one line, exit 2), nothing is created.
    code = main(["ros", node, "--rerun", str(tmp_path / name), *extra])
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("node", ["estimate", "world", "follow"])
def test_ros_nodes_without_the_sdk_say_how_to_install_it(tmp_path, capsys, monkeypatch, node):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun raises ImportError
    code = main(["ros", node, "--rerun", str(tmp_path / "node.rrd")])
    assert code == 2
    err = capsys.readouterr().err
    assert "pip install 'armvision[rerun]'" in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_an_atomic_recording_appears_finished_on_close_and_never_half_way(tmp_path):
    path = tmp_path / "node.rrd"
    q = np.array([0.1, 0.2, -0.3, 0.4])
    log = RerunLogger(path, chase=True, atomic=True)
    for k in range(4):
        log.frame(1.0 + k / 30, q_command=q * k, ee_to_sphere_estimated_m=np.nan if k == 2 else k)
    assert not path.exists() and [p.name for p in tmp_path.iterdir()] == [log.path.name]
    log.close()
    assert list(tmp_path.iterdir()) == [path]
    rows = rows_per_entity(path)
    assert rows == {"series/joints/command": 4, "series/ee_to_sphere/estimated": 4}
    times, commands = read_column(path, "series/joints/command", "Scalars:scalars")
    np.testing.assert_allclose(times, 1.0 + np.arange(4) / 30, atol=1e-9)
    np.testing.assert_allclose(np.array(commands), np.outer(np.arange(4), q), atol=1e-12)
    _, dist = read_column(path, "series/ee_to_sphere/estimated", "Scalars:scalars")
    np.testing.assert_allclose(np.array(dist)[:, 0], [0, 1, np.nan, 3], atol=1e-12)

    aborted = RerunLogger(tmp_path / "aborted.rrd", atomic=True)
    aborted.frame(0.0, q_true=q)
    aborted.abort()
    assert list(tmp_path.iterdir()) == [path]


def test_a_process_that_dies_without_closing_leaves_no_temporary_file(tmp_path):
    script = (
        "import sys\n"
        "from armvision.rerun_log import RerunLogger\n"
        f"log = RerunLogger({str(tmp_path / 'node.rrd')!r}, atomic=True)\n"
        "log.frame(0.0, q_command=[0, 0, 0, 0])\n"
        "raise SystemExit(3)  # a crash: no close\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=300)
    assert done.returncode == 3, done.stderr
    assert list(tmp_path.iterdir()) == []


def _moved_cameras():
    from armvision.vision.calibration import moved_camera

    return (
        moved_camera(CAMERAS[0], [0.3, -0.2, 0.1], np.radians([1.0, -0.5, 2.0]), 0.02),
        moved_camera(CAMERAS[1], [-0.1, 0.2, 0.25], np.radians([0.0, 1.5, -1.0]), 0.01),
    )


def _pose(path, name):
    _, translation = read_column(path, f"base/{name}", "Transform3D:translation")
    _, mat = read_column(path, f"base/{name}", "Transform3D:mat3x3")
    return np.array(translation[0][0]), np.array(mat[0][0], dtype=float).reshape(3, 3).T


def test_pinholes_at_the_real_cameras_and_overlays_through_the_assumed_ones(tmp_path):
    # The world's cameras (a camera file) hang the images in 3D; the estimator's own
    # cameras project what it found, so an overlay lands where the estimator saw it.
    real, assumed = _moved_cameras(), CAMERAS
    path = tmp_path / "cameras.rrd"
    arm = make_arm()
    q = np.array([0.2, 0.4, -0.3, 0.5])
    with RerunLogger(path, cameras=real, estimator_cameras=assumed) as log:
        log.frame(0.0, joint=JointEstimate.from_q(q, arm), q_true=q)
    for cam in real:
        translation, cam_to_base = _pose(path, cam.name)
        np.testing.assert_allclose(translation, cam.C - BASE_IN_WORLD, atol=1e-5)
        np.testing.assert_allclose(cam_to_base, cam.R.T, atol=1e-6)
    for cam in assumed:
        _, strips = read_column(path, f"base/{cam.name}/overlay/skeleton", "LineStrips2D:strips")
        expected = project(cam, kinematics.joint_positions(arm, q) + BASE_IN_WORLD) + 0.5
        np.testing.assert_allclose(np.array(strips[0][0]), expected, atol=1e-3)
    with pytest.raises(ValueError, match="same two cameras"):
        RerunLogger(tmp_path / "bad.rrd", cameras=real, estimator_cameras=real[:1])


def test_a_run_logs_the_camera_files_cameras(tmp_path):
    import json

    from armvision.camera_file import cameras_to_dict
    from armvision.tasks.base import TaskContext

    real, assumed = _moved_cameras(), (CAMERAS[0], _moved_cameras()[1])
    files = {}
    for key, cams in (("cameras", real), ("estimator_cameras", assumed)):
        files[key] = tmp_path / f"{key}.json"
        files[key].write_text(json.dumps(cameras_to_dict(cams)))
    path = tmp_path / "run.rrd"
    ctx = TaskContext(options={"rerun": str(path), **{k: str(v) for k, v in files.items()}})
    log = ctx.rerun_logger()
    assert log is not None
    log.close()
    assert [c.C.tolist() for c in log.cameras] == [c.C.tolist() for c in real]
    assert [c.C.tolist() for c in log.estimator_cameras] == [c.C.tolist() for c in assumed]
    for cam in real:
        np.testing.assert_allclose(_pose(path, cam.name)[0], cam.C - BASE_IN_WORLD, atol=1e-5)
