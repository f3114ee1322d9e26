"""Replay of recorded bags: pairing, the estimates of a recorded run, bags with compressed
and unsynchronised cameras, and bad input (one line, exit 2, nothing written)."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from rosbags.rosbag1 import Reader, Writer
from rosbags.typesys import Stores, get_typestore

from armvision import record, replay
from armvision.cli import main
from armvision.io import InputError
from armvision.tasks.base import TaskContext
from armvision.tasks.closed_loop import run_loop
from armvision.tasks.loop_state import JOINT_FIT

TYPES = get_typestore(Stores.ROS1_NOETIC)
FRAME_NS = 33_333_333
ROOT = Path(__file__).resolve().parents[1]


# -- pairing -----------------------------------------------------------------------------


def _pair_all(events, tolerance_ns=FRAME_NS // 2):
    """Push (camera, stamp) events in order; returns the pairs as stamp tuples."""
    pairer = replay.Pairer(tolerance_ns)
    pairs = []
    for camera, stamp in events:
        pairs += pairer.push(camera, stamp, stamp)
    pairs += pairer.finish()
    return [(one, two) for _, one, two in pairs], pairer.unpaired


def test_pairer_pairs_camera_2_arriving_late_with_jittered_stamps(rng):
    n = 40
    one = [i * FRAME_NS for i in range(n)]
    two = [i * FRAME_NS + int(rng.integers(-5_000_000, 5_000_000)) for i in range(n)]
    # Camera 2 reaches the bag 1 to 3 frames late (its own messages stay in order).
    arrival = np.maximum.accumulate(np.arange(n) + rng.integers(1, 4, size=n)) + 0.5
    events = [(float(i), 0, s) for i, s in enumerate(one)]
    events += [(a, 1, s) for a, s in zip(arrival, two, strict=True)]
    order = [(camera, stamp) for _, camera, stamp in sorted(events)]
    pairs, unpaired = _pair_all(order)
    assert pairs == list(zip(one, two, strict=True))
    assert unpaired == [0, 0]


def test_pairer_leaves_frames_without_a_partner_unpaired():
    one = [i * FRAME_NS for i in range(10) if i != 4]  # camera 1 dropped frame 4
    two = [i * FRAME_NS + 1_000_000 for i in range(10) if i not in (2, 7)]
    events = sorted([(0, s) for s in one] + [(1, s) for s in two], key=lambda e: e[1])
    pairs, unpaired = _pair_all(events)
    assert [p[0] // FRAME_NS for p in pairs] == [0, 1, 3, 5, 6, 8, 9]
    assert all(two - one == 1_000_000 for one, two in pairs)
    assert unpaired == [2, 1]  # camera 1's frames 2 and 7; camera 2's frame 4


def test_pairer_takes_the_nearest_and_respects_the_tolerance():
    pairs, unpaired = _pair_all([(1, 95), (1, 104), (0, 100), (1, 200)], tolerance_ns=10)
    assert pairs == [(100, 104)]
    assert unpaired == [0, 2]
    pairs, unpaired = _pair_all([(0, 100), (1, 111)], tolerance_ns=10)
    assert pairs == [] and unpaired == [1, 1]


def test_pairer_holds_no_more_than_it_must_when_a_camera_stops():
    pairer = replay.Pairer(FRAME_NS // 2, wait_ns=10 * FRAME_NS)
    for i in range(5):
        pairer.push(0, i * FRAME_NS, i)
        pairer.push(1, i * FRAME_NS, i)
    for i in range(5, 100):  # camera 2 has stopped
        pairer.push(0, i * FRAME_NS, i)
        assert len(pairer._queues[0]) <= 12
    assert pairer.unpaired[0] >= 100 - 5 - 12
    pairer = replay.Pairer(FRAME_NS // 2, wait_ns=10 * FRAME_NS)
    for i in range(100):  # camera 1 never publishes
        pairer.push(1, i * FRAME_NS, i)
        assert len(pairer._queues[1]) <= 12
    pairer.finish()
    assert pairer.unpaired == [0, 100]


def test_pairer_refuses_stamps_that_go_back():
    pairer = replay.Pairer(10)
    pairer.push(0, 100, None)
    with pytest.raises(InputError, match="camera 1's stamps go back"):
        pairer.push(0, 50, None)


def test_a_span_takes_memory_methods_from_their_warm_up_to_their_overlap():
    span = replay.Span(20, 40, warm=5, overlap=3)
    assert [i for i in range(60) if span.covers(i, memoryless=True)] == list(range(20, 40))
    assert [i for i in range(60) if span.covers(i, memoryless=False)] == list(range(15, 43))
    assert (span.reach(True), span.reach(False)) == (40, 43)
    last = replay.Span(20, None, warm=5, overlap=3)
    assert last.covers(10**9, memoryless=False) and last.reach(False) is None
    assert not last.covers(14, memoryless=False)


def test_replay_uses_the_closed_loops_fit():
    assert replay.LOOP_FIT == JOINT_FIT


# -- a recorded closed loop (task 3.2's armvision loop) ----------------------------------


@pytest.fixture(scope="module")
def loop_bag(tmp_path_factory):
    """1 s of task 3.2's armvision loop, recorded with every frame's images."""
    bag = tmp_path_factory.mktemp("loop") / "loop.bag"
    ctx = TaskContext(duration=1.0, options={"record": str(bag), "record_image_every": 1})
    return bag, run_loop("ours", ctx, record=True)


@pytest.mark.slow
def test_replaying_a_recorded_loop_repeats_its_estimates(loop_bag, tmp_path):
    bag, loop = loop_bag
    out = tmp_path / "replayed"
    args = ["replay", str(bag), "--out", str(out), "--method", "ours", "--prior", "command"]
    assert main([*args, "--jobs", "1"]) == 0
    rows = list(csv.DictReader((out / "estimates.csv").open()))
    assert len(rows) == len(loop.t) == 30

    def column(name):
        return np.array([float(r[name]) if r[name] else np.nan for r in rows])

    for j in range(4):
        np.testing.assert_allclose(column(f"ours_q{j + 1}"), loop.q_est[:, j], rtol=0, atol=1e-12)
        np.testing.assert_allclose(column(f"q{j + 1}_true"), loop.q_true[:, j], rtol=0, atol=0)
    for k, axis in enumerate("xyz"):
        np.testing.assert_allclose(column(f"ours_ee_{axis}"), loop.ee_est[:, k], atol=1e-12)
        np.testing.assert_allclose(column(f"ours_sphere_{axis}"), loop.target_est[:, k], atol=1e-12)
        np.testing.assert_allclose(column(f"ours_box_{axis}"), loop.box_est[:, k], atol=1e-12)
        np.testing.assert_allclose(
            column(f"sphere_true_{axis}"), loop.target_true[:, k], atol=1e-12
        )
        np.testing.assert_allclose(column(f"box_true_{axis}"), loop.box_true[:, k], atol=1e-12)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["pairs"] == 30 and metrics["unpaired"] == {"camera1": 0, "camera2": 0}
    assert metrics["replay_vs_recorded"]["q_max_abs_rad"] <= 1e-12
    assert metrics["replay_vs_recorded"]["q_frames"] == 30
    assert metrics["replay_vs_recorded"]["target_max_m"] <= 1e-12
    # Scored against the bag's truth, the replay's errors are the loop's own.
    q_error = np.abs(loop.q_est - loop.q_true)
    assert metrics["ours"]["q2"]["max"] == pytest.approx(q_error[:, 1].max(), abs=1e-12)
    sphere = np.linalg.norm(loop.target_est - loop.target_true, axis=1)
    assert metrics["ours"]["target"]["max"] == pytest.approx(np.nanmax(sphere), abs=1e-12)
    assert metrics["truth"]["target"].startswith("/target/")
    for name in ("joints.png", "targets.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob(".*"))  # no temporary files left


@pytest.mark.slow
def test_replay_without_the_commands_stays_near_the_loop(loop_bag):
    """With its own previous estimate as the prior (any bag), the estimates stay close."""
    bag, loop = loop_bag
    settings = replay.ReplaySettings()
    result = replay.replay(bag, [replay.builtin_method("ours", settings)], settings)
    q = result.methods["ours"].q
    assert np.abs(q - loop.q_est).max() < 0.05  # measured 0.017 rad
    assert not np.array_equal(q, loop.q_est)  # the prior differs, so the fits do
    np.testing.assert_allclose(result.methods["ours"].target, loop.target_est, atol=1e-12)


def _split_at_the_first_pair(monkeypatch, kill=False, least=5):
    """Make a 2-process replay of a short bag split it: the other process's start is
    waited for before the first pair (it would come too late to take any), and spans
    of a few pairs are dealt. Returns the spans dealt; ``kill``: the process is killed
    once it has its span."""
    estimating = replay.estimating
    monkeypatch.setattr(replay.run, "PARALLEL_MIN_PAIRS", 0)
    monkeypatch.setattr(estimating, "MIN_SPAN_PAIRS", least)
    deal, dealt = estimating._Dealer.deal, []

    def waiting_deal(self, index):
        for worker in self.starting:
            assert worker.conn.poll(120), "the other process did not start"
        deal(self, index)
        for worker in self.dealt[len(dealt) :]:
            dealt.append(worker.span)
            if kill:
                worker.process.kill()

    monkeypatch.setattr(estimating._Dealer, "deal", waiting_deal)
    return dealt


def _nested_close(a, b):
    """Equal dicts, lists and strings; floats within 1e-9."""
    assert type(a) is type(b)
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            _nested_close(a[key], b[key])
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _nested_close(x, y)
    elif isinstance(a, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-9)
    else:
        assert a == b


def _series_equal(a, b, *, atol=0.0):
    for name in ("q", "ee", "target", "box"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0, atol=atol)
    for name in ("flagged", "no_answer", "no_robot", "done"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))


@pytest.mark.slow
@pytest.mark.parametrize("case", ["joined", "disagreeing", "killed", "command"])
def test_replay_with_two_processes_gives_one_processs_estimates(loop_bag, monkeypatch, case):
    """Split in time, armvision's estimates (which carry their prior from pair to pair)
    agree with one process's after the warm-up (measured 1e-14 rad); a span that would
    not agree, or whose process died, is estimated again from the span before, and
    then they are equal, as with ``prior="command"`` (kept in one process) and as the
    seed team's (memoryless) always are."""
    bag, _ = loop_bag
    settings = replay.ReplaySettings(prior="command" if case == "command" else "previous")
    methods = [replay.builtin_method(m, settings) for m in ("ours", "seed")]
    one = replay.replay(bag, methods, settings, jobs=1)
    dealt = _split_at_the_first_pair(monkeypatch, kill=case == "killed")
    if case == "disagreeing":
        monkeypatch.setattr(replay.estimating, "JOIN_TOLERANCE", -1.0)  # nothing agrees
    two = replay.replay(bag, methods, settings, jobs=2)
    assert [span.start for span in dealt] == [16]  # pairs 16..29 of 30 in the other one
    _series_equal(one.methods["seed"], two.methods["seed"])
    if case == "joined":
        _series_equal(one.methods["ours"], two.methods["ours"], atol=replay.JOIN_TOLERANCE)
        assert not np.array_equal(two.methods["ours"].q, one.methods["ours"].q)  # rounding
        _nested_close(replay.metrics(two), replay.metrics(one))
    else:
        _series_equal(one.methods["ours"], two.methods["ours"])
        assert replay.metrics(two) == replay.metrics(one)


@pytest.mark.slow
def test_replaying_the_bag_of_armvision_run_repeats_its_estimates(tmp_path):
    """``armvision run --tasks 3.2 --record``, then ``armvision replay`` of its bag."""
    bag, results, out = tmp_path / "run.bag", tmp_path / "results", tmp_path / "replayed"
    env = {"PYTHONPATH": str(ROOT / "src"), "MUJOCO_GL": "egl", "PATH": "/usr/bin:/bin"}
    run = [sys.executable, "-m", "armvision", "run", "--tasks", "3.2", "--duration", "1"]
    run += ["--out", str(results), "--record", str(bag), "--record-image-every", "1", "--quiet"]
    subprocess.run(run, check=True, env=env, timeout=600, capture_output=True)
    rep = [sys.executable, "-m", "armvision", "replay", str(bag), "--out", str(out)]
    rep += ["--prior", "command", "--jobs", "1"]
    subprocess.run(rep, check=True, env=env, timeout=600, capture_output=True)
    ran = list(csv.DictReader((results / "3.2" / "series.csv").open()))
    replayed = list(csv.DictReader((out / "estimates.csv").open()))
    assert len(ran) == len(replayed) == 30
    for key in ("ee", "sphere"):
        for axis in "xyz":
            a = np.array([float(r[f"ours_{key}_est_{axis}"] or "nan") for r in ran])
            b = np.array([float(r[f"ours_{key}_{axis}"] or "nan") for r in replayed])
            np.testing.assert_allclose(b, a, rtol=1e-7, atol=1e-9)  # series.csv's digits
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["replay_vs_recorded"]["q_max_abs_rad"] == 0.0  # the bag's own, in full
    assert metrics["replay_vs_recorded"]["q_frames"] == 30
    assert metrics["replay_vs_recorded"]["target_max_m"] == 0.0


# -- bags built here: compressed images, camera 2 late ------------------------------------


def _loop_images(bag):
    """The (stamp_ns, camera-1 image, camera-2 image) of each frame of a recorded loop."""
    by_stamp = {}
    with Reader(bag) as reader:
        cams = [c for c in reader.connections if c.topic in record.CAMERA_TOPICS]
        for connection, _, raw in reader.messages(connections=cams):
            m = TYPES.deserialize_ros1(raw, connection.msgtype)
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            image = np.frombuffer(m.data, np.uint8).reshape(m.height, m.width, 3)
            by_stamp.setdefault(stamp, [None, None])[
                record.CAMERA_TOPICS.index(connection.topic)
            ] = image
    return [(s, *by_stamp[s]) for s in sorted(by_stamp)]


def _header(stamp_ns, frame_id, seq):
    T = TYPES.types
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    time = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    return T["std_msgs/msg/Header"](seq=seq, stamp=time, frame_id=frame_id)


def _compressed(image, stamp_ns, frame_id, seq, fmt):
    ok, data = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", image)
    assert ok
    return TYPES.types["sensor_msgs/msg/CompressedImage"](
        header=_header(stamp_ns, frame_id, seq),
        format=f"bgr8; {fmt} compressed bgr8",
        data=data.reshape(-1),
    )


def _write_bag(path, messages, compression=None):
    """Write (topic, msgtype, bag_ns, message) in bag-time order."""
    writer = Writer(path)
    if compression is not None:
        writer.set_compression(compression)
    with writer:
        connections = {}
        for topic, msgtype, ns, message in sorted(messages, key=lambda m: m[2]):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=TYPES)
            writer.write(connections[topic], ns, TYPES.serialize_ros1(message, msgtype))


def _joint_state(q, stamp_ns, seq):
    return TYPES.types["sensor_msgs/msg/JointState"](
        header=_header(stamp_ns, "", seq),
        name=list(record.JOINT_NAMES),
        position=np.asarray(q, dtype=float),
        velocity=np.zeros(0),
        effort=np.zeros(0),
    )


@pytest.mark.slow
def test_compressed_bag_with_camera_2_late_is_paired_and_estimated(loop_bag, tmp_path, rng):
    """Camera 1 PNG, camera 2 JPEG reaching the bag 1 to 3 frames late with stamps a few
    ms off and two frames dropped; truth at 50 Hz as Gazebo's joint states."""
    source, loop = loop_bag
    frames = _loop_images(source)
    cam1 = record.CAMERA_TOPICS[0] + "/compressed"
    cam2 = record.CAMERA_TOPICS[1] + "/compressed"
    kind = "sensor_msgs/msg/CompressedImage"
    messages = []
    dropped = {7, 19}
    # Camera 2's messages reach the bag 1 to 3 frames late, in their own order.
    late_frames = np.maximum.accumulate(np.arange(len(frames)) + rng.integers(1, 4, len(frames)))
    for i, (stamp, image1, image2) in enumerate(frames):
        messages.append((cam1, kind, stamp + 1000, _compressed(image1, stamp, "camera1", i, "png")))
        if i in dropped:
            continue
        late = frames[0][0] + int(late_frames[i]) * FRAME_NS + 2000 + 1000 * i
        jitter = int(rng.integers(-4_000_000, 4_000_000)) if i else 2_000_000  # stamps >= 0
        messages.append(
            (cam2, kind, late, _compressed(image2, stamp + jitter, "camera2", i, "jpeg"))
        )
    # Joint states at 50 Hz from the loop's truth (linear between its 30 Hz samples).
    t_loop = np.array([s for s, _, _ in frames])
    for k, ns in enumerate(range(int(t_loop[0]), int(t_loop[-1]) + 20_000_001, 20_000_000)):
        q = [np.interp(ns, t_loop, loop.q_true[:, j]) for j in range(4)]
        messages.append(
            (record.JOINT_STATES, "sensor_msgs/msg/JointState", ns, _joint_state(q, ns, k))
        )
    bag = tmp_path / "compressed.bag"
    _write_bag(bag, messages)

    out = tmp_path / "out"
    assert main(["replay", str(bag), "--out", str(out), "--method", "ours", "--jobs", "1"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["pairs"] == len(frames) - len(dropped)
    assert metrics["unpaired"] == {"camera1": len(dropped), "camera2": 0}
    assert metrics["transports"] == ["compressed", "compressed"]
    rows = list(csv.DictReader((out / "estimates.csv").open()))
    stamps1 = [int(r["stamp1_ns"]) for r in rows]
    assert stamps1 == [s for i, (s, _, _) in enumerate(frames) if i not in dropped]
    assert all(abs(int(r["stamp2_ns"]) - int(r["stamp1_ns"])) < 4_000_000 for r in rows)
    # Estimated, and near the truth. JPEG costs accuracy: on this second from the upright
    # start (q1 barely observable) q1's RMSE was 0.13 rad with camera 2 JPEG, 0.009 with
    # both PNG; q2..q4 0.008-0.016 rad (the loop on raw images: 0.001-0.002).
    ours = metrics["ours"]
    assert ours["joint_frames"] == metrics["pairs"]
    for j in ("q2", "q3", "q4"):
        assert ours[j]["rmse"] < 0.05, (j, ours[j])
    assert ours["q1"]["rmse"] < 0.3
    assert metrics["truth"]["target"] is None  # no target topics in this bag


# -- bad input ----------------------------------------------------------------------------


def _fails(capsys, argv, *, match):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("armvision replay: error: "), err
    assert match in err, err
    assert "Traceback" not in err


def test_not_a_bag_is_refused(tmp_path, capsys):
    text = tmp_path / "notes.bag"
    text.write_text("not a bag\n")
    out = tmp_path / "out"
    _fails(capsys, ["replay", str(text), "--out", str(out)], match="not a readable ROS 1 bag")
    _fails(capsys, ["replay", str(tmp_path / "missing.bag"), "--out", str(out)], match="no such")
    _fails(capsys, ["replay", str(tmp_path), "--out", str(out)], match="is a folder")
    assert not out.exists()


def test_a_bag_without_camera_topics_is_refused(tmp_path, capsys):
    bag = tmp_path / "joints.bag"
    _write_bag(
        bag, [(record.JOINT_STATES, "sensor_msgs/msg/JointState", 1, _joint_state([0] * 4, 1, 0))]
    )
    out = tmp_path / "out"
    _fails(capsys, ["replay", str(bag), "--out", str(out)], match="no camera 1 images")
    assert not out.exists()


@pytest.mark.slow
def test_an_unwritable_out_is_refused_before_reading(loop_bag, tmp_path, capsys):
    bag, _ = loop_bag
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    _fails(capsys, ["replay", str(bag), "--out", str(blocker)], match="it is a file")
    _fails(capsys, ["replay", str(bag), "--out", str(blocker / "sub")], match="not a writable")
    assert blocker.read_text() == "x"


@pytest.mark.slow
def test_bad_methods_and_options_are_refused(loop_bag, tmp_path, capsys):
    bag, _ = loop_bag
    out = tmp_path / "out"
    _fails(capsys, ["replay", str(bag), "--out", str(out), "--method", "mine"], match="mine")
    spec = ["--method", "mine=pkg.mod:make"]
    _fails(capsys, ["replay", str(bag), "--out", str(out), *spec], match="pkg.mod")
    control = ["--method", f"ctl={ROOT / 'examples' / 'p_controller.py'}:ProportionalController"]
    _fails(capsys, ["replay", str(bag), "--out", str(out), *control], match="controller alone")
    twice = ["--method", "ours", "--method", "ours"]
    _fails(capsys, ["replay", str(bag), "--out", str(out), *twice], match="repeat")
    zero = ["--pair-tolerance", "0"]
    _fails(capsys, ["replay", str(bag), "--out", str(out), *zero], match="positive")
    assert not out.exists()


@pytest.mark.slow
def test_a_bad_image_midway_leaves_nothing_written(loop_bag, tmp_path, capsys, monkeypatch):
    """Estimates already made are thrown away with the rest: all or nothing."""
    source, _ = loop_bag
    frames = _loop_images(source)[:6]
    cam = [t + "/compressed" for t in record.CAMERA_TOPICS]
    kind = "sensor_msgs/msg/CompressedImage"
    messages = []
    for i, (stamp, image1, image2) in enumerate(frames):
        for topic, image in zip(cam, (image1, image2), strict=True):
            message = _compressed(image, stamp, "camera", i, "jpeg")
            if i == 4 and topic == cam[1]:
                message.data = np.frombuffer(b"garbage", np.uint8).copy()
            messages.append((topic, kind, stamp, message))
    bag = tmp_path / "bad.bag"
    _write_bag(bag, messages)
    out = tmp_path / "out"
    out.mkdir()
    _fails(capsys, ["replay", str(bag), "--out", str(out), "--jobs", "1"], match="does not decode")
    assert list(out.iterdir()) == []
    # The other process's span (pairs 4 and 5) has it: raised here all the same.
    dealt = _split_at_the_first_pair(monkeypatch, least=1)
    argv = ["replay", str(bag), "--out", str(out), "--method", "seed", "--jobs", "2"]
    _fails(capsys, argv, match="does not decode")
    assert [span.start for span in dealt] == [4] and list(out.iterdir()) == []


@pytest.mark.slow
def test_a_replay_without_truth_writes_estimates_and_says_it_is_unscored(loop_bag, tmp_path):
    source, _ = loop_bag
    frames = _loop_images(source)[:4]
    messages = []
    for i, (stamp, image1, image2) in enumerate(frames):
        for topic, image in zip(record.CAMERA_TOPICS, (image1, image2), strict=True):
            message = TYPES.types["sensor_msgs/msg/Image"](
                header=_header(stamp, "camera", i),
                height=800,
                width=800,
                encoding="bgr8",
                is_bigendian=0,
                step=2400,
                data=image.reshape(-1),
            )
            messages.append((topic, "sensor_msgs/msg/Image", stamp, message))
    bag = tmp_path / "images.bag"
    _write_bag(bag, messages)
    out = tmp_path / "out"
    assert main(["replay", str(bag), "--out", str(out), "--jobs", "1"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scored"] is False and metrics["pairs"] == 4
    assert "q2" not in metrics["ours"] and "q2" not in metrics["seed"]
    header = (out / "estimates.csv").read_text().splitlines()[0].split(",")
    assert "ours_q2" in header and "seed_q2" in header and "q2_true" not in header
    command = ["--prior", "command"]
    assert main(["replay", str(bag), "--out", str(tmp_path / "o2"), *command]) == 2
    assert not (tmp_path / "o2").exists()


@pytest.mark.slow
def test_truth_topics_of_the_ros_world_score_the_targets(loop_bag, tmp_path):
    """``armvision ros world`` publishes the sphere and the box as stamped points."""
    source, loop = loop_bag
    frames = _loop_images(source)[:5]
    T = TYPES.types
    messages = []
    for i, (stamp, image1, image2) in enumerate(frames):
        for topic, image in zip(record.CAMERA_TOPICS, (image1, image2), strict=True):
            message = T["sensor_msgs/msg/Image"](
                header=_header(stamp, "camera", i),
                height=800,
                width=800,
                encoding="bgr8",
                is_bigendian=0,
                step=2400,
                data=image.reshape(-1),
            )
            messages.append((topic, "sensor_msgs/msg/Image", stamp, message))
        for topic, p in (
            (replay.TRUE_TARGET_TOPIC, loop.target_true[i]),
            (replay.TRUE_BOX_TOPIC, loop.box_true[i]),
        ):
            point = T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2])
            message = T["geometry_msgs/msg/PointStamped"](
                header=_header(stamp + 2_000_000, "base", i), point=point
            )
            messages.append((topic, "geometry_msgs/msg/PointStamped", stamp + 1, message))
    bag = tmp_path / "world.bag"
    _write_bag(bag, messages)
    settings = replay.ReplaySettings()
    result = replay.replay(bag, [replay.builtin_method("ours", settings)], settings)
    metrics = replay.metrics(result)
    assert metrics["truth"] == {
        "joints": None,
        "target": replay.TRUE_TARGET_TOPIC,
        "box": replay.TRUE_BOX_TOPIC,
    }
    np.testing.assert_array_equal(result.truth.target, loop.target_true[:5])
    error = np.linalg.norm(result.methods["ours"].target - loop.target_true[:5], axis=1)
    assert metrics["ours"]["target"]["max"] == pytest.approx(error.max())
    assert metrics["ours"]["target"]["frames"] == 5


@pytest.mark.slow
def test_bz2_chunks_read_as_uncompressed_ones(loop_bag, tmp_path):
    """Uncompressed bags are read in place (a memory map), others through rosbags."""
    source, _ = loop_bag
    messages = []
    for i, (stamp, image1, image2) in enumerate(_loop_images(source)[:4]):
        for topic, image in zip(record.CAMERA_TOPICS, (image1, image2), strict=True):
            message = TYPES.types["sensor_msgs/msg/Image"](
                header=_header(stamp, "camera", i),
                height=800,
                width=800,
                encoding="bgr8",
                is_bigendian=0,
                step=2400,
                data=image.reshape(-1),
            )
            messages.append((topic, "sensor_msgs/msg/Image", stamp, message))
    plain, packed = tmp_path / "plain.bag", tmp_path / "bz2.bag"
    _write_bag(plain, messages)
    _write_bag(packed, messages, Writer.CompressionFormat.BZ2)
    assert packed.stat().st_size < plain.stat().st_size
    settings = replay.ReplaySettings()
    ours = [replay.builtin_method("ours", settings)]
    a, b = (replay.replay(bag, ours, settings).methods["ours"] for bag in (plain, packed))
    assert np.isfinite(a.q).all()
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.target, b.target)


def test_the_readme_names_every_replay_option():
    import argparse

    from armvision.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    readme = (ROOT / "README.md").read_text()
    assert "armvision replay BAG --out DIR" in readme
    for action in sub.choices["replay"]._actions:
        for option in action.option_strings:
            if option not in ("-h", "--help"):
                assert option in readme, option


def test_raw_images_rgb8_and_padded_rows_decode_to_bgr(rng):
    from types import SimpleNamespace

    bgr = rng.integers(0, 256, (800, 800, 3), dtype=np.uint8)
    padded = np.zeros((800, 2408), np.uint8)
    padded[:, :2400] = bgr[:, :, ::-1].reshape(800, 2400)
    rgb = SimpleNamespace(encoding="rgb8", height=800, width=800, step=2408, data=padded.ravel())
    np.testing.assert_array_equal(replay.decode_image(rgb, replay.IMAGE_TYPE, "x"), bgr)
    mono = SimpleNamespace(encoding="mono8", height=800, width=800, step=800, data=bgr[:, :, 0])
    with pytest.raises(InputError, match="not bgr8 or rgb8"):
        replay.decode_image(mono, replay.IMAGE_TYPE, "x")
    small = SimpleNamespace(encoding="bgr8", height=8, width=8, step=24, data=bgr[:8, :8])
    with pytest.raises(InputError, match="8 x 8, expected 800 x 800"):
        replay.decode_image(small, replay.IMAGE_TYPE, "x")


@pytest.mark.slow
def test_a_plugin_replays_beside_ours_and_ours_as_a_plugin_gives_ours(loop_bag, tmp_path):
    bag, _ = loop_bag
    out = tmp_path / "replayed"
    mine = ["--method", "mine=armvision.vision.joints:JointEstimator"]
    assert main(["replay", str(bag), "--out", str(out), "--method", "ours", *mine]) == 0
    rows = list(csv.DictReader((out / "estimates.csv").open()))
    for j in range(1, 5):
        assert [r[f"mine_q{j}"] for r in rows] == [r[f"ours_q{j}"] for r in rows]
    assert all(r["mine_sphere_x"] == "" for r in rows)  # it has no target detector
    metrics = json.loads((out / "metrics.json").read_text())
    for k in ("q2", "q3", "q4"):
        assert metrics["mine"][k] == metrics["ours"][k]


def test_a_replay_writes_a_rerun_recording_of_its_estimates_and_truth(loop_bag, tmp_path):
    import os

    if not os.environ.get("ARMVISION_REQUIRE_RERUN"):
        pytest.importorskip("rerun", reason="needs the rerun extra: pip install 'armvision[rerun]'")
    from armvision.rerun_log import read_column, rows_per_entity

    bag, loop = loop_bag
    out, rrd = tmp_path / "replayed", tmp_path / "replay.rrd"
    argv = ["replay", str(bag), "--out", str(out), "--method", "ours", "--prior", "command"]
    assert main([*argv, "--jobs", "1", "--rerun", str(rrd), "--rerun-image-every", "4"]) == 0
    rows = rows_per_entity(rrd)
    assert rows["series/joints/estimated"] == rows["series/joints/true"] == 30
    assert rows["base/arm/estimated/spheres"] == rows["base/target/true"] == 30
    assert rows["base/camera1/image"] == rows["base/camera2/image"] == 8  # pairs 0, 4, ..., 28
    _, q_est = read_column(rrd, "series/joints/estimated", "Scalars:scalars")
    _, q_true = read_column(rrd, "series/joints/true", "Scalars:scalars")
    np.testing.assert_allclose(np.array(q_est, dtype=float), loop.q_est, atol=1e-6)
    np.testing.assert_allclose(np.array(q_true, dtype=float), loop.q_true, atol=1e-6)
    assert not list(tmp_path.glob(".*"))  # the temporary recording was renamed


def test_a_bad_rerun_path_is_refused_before_reading(loop_bag, tmp_path, capsys):
    bag, _ = loop_bag
    out = tmp_path / "replayed"
    argv = ["replay", str(bag), "--out", str(out), "--rerun", str(tmp_path / "x.txt")]
    assert main(argv) == 2
    assert "ending in .rrd" in capsys.readouterr().err
    assert not out.exists()
