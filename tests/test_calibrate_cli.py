"""``armvision calibrate`` and the ``--cameras`` options at the command line."""

import json

import cv2
import numpy as np
import pytest

from armvision.camera import CAMERAS
from armvision.camera_file import cameras_to_dict, read_cameras, same_cameras
from armvision.cli import main
from armvision.vision.calibration import moved_camera


def write_cameras(path, cameras=CAMERAS, mutate=None):
    data = cameras_to_dict(cameras)
    if mutate is not None:
        mutate(data)
    path.write_text(json.dumps(data))
    return path


def render(folder, q, *extra):
    assert main(["render", "--q", *map(str, q), "--out", str(folder), *extra]) == 0


def refused(capsys, argv, out, says):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert says in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert not out.exists()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}")]


def test_a_folder_without_pairs_is_refused(tmp_path, capsys):
    frames = tmp_path / "frames"
    (frames / "a").mkdir(parents=True)
    out = tmp_path / "cameras.json"
    refused(capsys, ["calibrate", str(frames), "--out", str(out)], out, "has no frames")


def test_a_frame_with_one_image_is_refused(tmp_path, capsys):
    frames = tmp_path / "frames"
    (frames / "a").mkdir(parents=True)
    cv2.imwrite(str(frames / "a" / "camera1.png"), np.zeros((800, 800, 3), np.uint8))
    out = tmp_path / "cameras.json"
    refused(capsys, ["calibrate", str(frames), "--out", str(out)], out, "no camera2.png")


def test_images_of_the_wrong_size_are_refused(tmp_path, capsys):
    frames = tmp_path / "frames"
    for name in ("camera1.png", "camera2.png"):
        (frames / "a").mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(frames / "a" / name), np.zeros((480, 640, 3), np.uint8))
    out = tmp_path / "cameras.json"
    refused(capsys, ["calibrate", str(frames), "--out", str(out)], out, "800 x 800")


@pytest.mark.parametrize(
    ("mutate", "says"),
    [
        (lambda d: d["camera2"].pop("principal_px"), "no principal_px"),
        (
            lambda d: d["camera1"].__setitem__("R_world_to_cam", [[1, 0, 0], [0, 1, 0], [0, 1, 1]]),
            "not a rotation",
        ),
    ],
)
def test_bad_start_files_are_refused(tmp_path, capsys, mutate, says):
    frames = tmp_path / "frames"
    render(frames / "a", [0, 0.3, 0.2, 0.1])
    start = write_cameras(tmp_path / "start.json", mutate=mutate)
    out = tmp_path / "cameras.json"
    argv = ["calibrate", str(frames), "--out", str(out), "--start", str(start)]
    refused(capsys, argv, out, says)


def test_frames_that_cannot_determine_the_cameras_are_refused(tmp_path, capsys):
    frames = tmp_path / "frames"
    for name in "abc":
        render(frames / name, [0, 0.3, -0.2, 0.4], "--no-targets")
    out = tmp_path / "cameras.json"
    argv = ["calibrate", str(frames), "--out", str(out), "--fixed-q1", "0"]
    refused(capsys, argv, out, "do not determine")


def test_render_with_the_nominal_camera_file_is_bit_identical(tmp_path):
    q = [0.2, 0.5, -0.4, 0.8]
    render(tmp_path / "plain", q, "--t", "2")
    path = write_cameras(tmp_path / "nominal.json")
    render(tmp_path / "filed", q, "--t", "2", "--cameras", str(path))
    for name in ("camera1.png", "camera2.png"):
        assert (tmp_path / "plain" / name).read_bytes() == (tmp_path / "filed" / name).read_bytes()


def test_estimate_with_the_cameras_that_rendered(tmp_path, capsys):
    moved = (
        CAMERAS[0],
        moved_camera(CAMERAS[1], [0.2, 0.1, -0.1], np.radians([1.0, 0.0, -1.0]), 0.02),
    )
    path = write_cameras(tmp_path / "moved.json", moved)
    q = [0.0, 0.5, -0.4, 0.6]
    render(tmp_path / "shot", q, "--no-targets", "--cameras", str(path))
    capsys.readouterr()
    shot = [str(tmp_path / "shot" / n) for n in ("camera1.png", "camera2.png")]
    assert main(["estimate", *shot]) == 0
    nominal = json.loads(capsys.readouterr().out)
    assert main(["estimate", *shot, "--cameras", str(path)]) == 0
    told = json.loads(capsys.readouterr().out)
    error = np.abs(np.array(told["q"]) - q).max()
    assert error < 0.03
    assert np.abs(np.array(nominal["q"]) - q).max() > 2 * error
    assert main(["estimate", *shot, "--method", "seed", "--cameras", str(path)]) == 2
    assert "takes no --cameras" in capsys.readouterr().err


@pytest.mark.slow
def test_calibrate_writes_a_camera_file(tmp_path, capsys):
    frames = tmp_path / "frames"
    truth = (CAMERAS[0], moved_camera(CAMERAS[1], [0.1, 0.0, 0.05], np.radians([0.5, 0, 0]), 0.01))
    path = write_cameras(tmp_path / "truth.json", truth)
    qs = [[0, a, b, c] for a, b, c in np.random.default_rng(3).uniform(-1.4, 1.4, (14, 3))]
    for k, q in enumerate(qs):
        render(frames / f"{k:02d}", q, "--t", str(2 * k), "--cameras", str(path))
    out = tmp_path / "cameras.json"
    capsys.readouterr()
    assert main(["calibrate", str(frames), "--out", str(out), "--fixed-q1", "0"]) == 0
    printed = capsys.readouterr().out
    assert "residual RMS" in printed and "+-" in printed and f"wrote {out}" in printed
    got = read_cameras(out)
    assert not same_cameras(got, CAMERAS)
    assert np.linalg.norm(got[1].C - truth[1].C) < 0.05
    data = json.loads(out.read_text())
    assert data["calibration"]["frames"] == 14
    assert data["calibration"]["edge_move_chi2"] > 0
    assert data["calibration"]["residual_px_after"] < data["calibration"]["residual_px_before"]


def test_bags_are_read_and_checked(tmp_path, capsys):
    from armvision.record import BagRecorder
    from armvision.sim import World
    from armvision.sim.trajectories import task21

    bag = tmp_path / "run.bag"
    with BagRecorder(bag) as recorder, World("colour") as world:
        for k in range(4):
            world.set_q(task21(0.0))  # the arm never moves: nothing to calibrate from
            recorder.frame(k / 30, images=world.render(), q_true=world.q)
    out = tmp_path / "cameras.json"
    refused(capsys, ["calibrate", str(bag), "--out", str(out)], out, "4 frames do not determine")
    empty = tmp_path / "empty.bag"
    with BagRecorder(empty) as recorder:
        recorder.frame(0.0, q_true=np.zeros(4))
    refused(capsys, ["calibrate", str(empty), "--out", str(out)], out, "has no /camera1")
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag")
    refused(capsys, ["calibrate", str(junk), "--out", str(out)], out, "not a readable ROS 1 bag")


def test_a_moved_principal_point_renders_where_the_model_projects(tmp_path):
    from armvision.camera import project
    from armvision.sim import World

    shifted = (CAMERAS[0].shifted(12.0, -7.0), CAMERAS[1])
    p = np.array([[0.0, 2.0, 7.0]])
    with World("colour", targets=False, cameras=shifted, markers_world=p) as world:
        world.set_q([0.0, 0.0, 1.2, 0.0])  # the arm out of the way
        image = world.render()[0]
    magenta = (image[..., 0] > 200) & (image[..., 2] > 200) & (image[..., 1] < 80)
    v, u = np.nonzero(magenta)
    np.testing.assert_allclose([u.mean(), v.mean()], project(shifted[0], p)[0], atol=0.3)


@pytest.mark.slow
def test_run_renders_with_one_file_and_estimates_with_another(tmp_path, capsys):
    moved = (
        moved_camera(CAMERAS[0], [0.0, 0.2, 0.1], np.radians([0.0, 0.0, 1.5]), 0.02),
        CAMERAS[1],
    )
    path = write_cameras(tmp_path / "moved.json", moved)
    worst = {}
    for name, extra in (("nominal", []), ("told", ["--estimator-cameras", str(path)])):
        out = tmp_path / name
        argv = ["run", "--tasks", "2.1", "--duration", "0.3", "--quiet", "--out", str(out)]
        assert main([*argv, "--cameras", str(path), *extra]) == 0
        metrics = json.loads((out / "2.1" / "metrics.json").read_text())
        worst[name] = max(metrics["ours"][f"q{j}"]["max"] for j in (2, 3, 4))
    assert worst["told"] < 0.02
    assert worst["nominal"] > 2 * worst["told"]
    bad = write_cameras(tmp_path / "bad.json", mutate=lambda d: d["camera1"].pop("size_px"))
    out = tmp_path / "refused"
    assert main(["run", "--tasks", "2.1", "--out", str(out), "--cameras", str(bad)]) == 2
    assert "no size_px" in capsys.readouterr().err
    assert not out.exists()
