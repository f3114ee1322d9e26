"""The bridge against real ROS: a roscore, the world and estimator nodes as processes,
ROS's own command-line tools, a coursework-style node, rosbag and roslaunch.

Runs in the ROS venv (``make ros-test``); skipped where rospy is missing.
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from ros_live import (
    Driver,
    NodeProcess,
    Roscore,
    follow_metrics,
    measure,
    stamp_key,
    wait_until,
)

from armvision.ros.interface import (
    CAMERA_TOPICS,
    EE_TOPIC,
    ESTIMATE_FLAGS_TOPIC,
    ESTIMATED_JOINT_STATE_TOPIC,
    JOINT_COMMAND_TOPICS,
    JOINT_NAMES,
    JOINT_STATE_TOPIC,
    TARGET_TOPIC,
    TRUE_TARGET_TOPIC,
)
from armvision.sim.trajectories import task21

# A live ROS system with runs of 30 s of the world's time: the slow tier.
pytestmark = pytest.mark.slow

pytest.importorskip("rospy", reason="rospy: run these in the ROS venv (make ros-test)")
if shutil.which("roscore") is None:
    pytest.skip("no roscore on PATH (Debian package ros-core)", allow_module_level=True)

REPO = Path(__file__).resolve().parents[2]
#: Length of the live run, s of the world's time: 900 camera frames.
RUN_SECONDS = 30.0
#: Length of the follower's run, s of the world's time: scored from 5 s on, as task 3.2 is.
FOLLOW_SECONDS = 30.0
#: A wait that only catches a hang, s. No test here asserts a rate, a latency or a
#: duration by the wall clock: on a busy machine the world slows down (its real-time factor
#: drops below 1) and everything arrives later. `benchmarks/bench_ros.py` measures those.
HANG_S = 120.0
#: Messages of each topic the rosbag test records (a count, not a stretch of wall clock).
BAG_MESSAGES = 60


@pytest.fixture(scope="module")
def nodes(core, recorder, tmp_path_factory):
    logs = tmp_path_factory.mktemp("logs")
    # Half real time: the estimator and the follower lag the cameras by a wall-clock
    # latency that grows on a busy machine; in slow motion it costs half as much of the
    # world's time (bench_ros.py measures the bridge at full real time).
    world = NodeProcess(["world", "--real-time-factor", "0.5"], core.env, logs / "world.log")
    estimate = NodeProcess(["estimate"], core.env, logs / "estimate.log")
    running = {"world": world, "estimate": estimate}
    try:
        wait_until(
            lambda: recorder.counts()[ESTIMATED_JOINT_STATE_TOPIC] > 5 or not all_running(running),
            HANG_S,
            "the first estimates",
        )
        assert all_running(running), logs_of(running)
        yield running
    finally:
        codes = {name: node.stop() for name, node in running.items()}
    assert codes == {"world": 0, "estimate": 0}, logs_of(running)
    for node in running.values():
        assert "Traceback" not in node.output(), node.output()


def all_running(nodes):
    return all(n.running() for n in nodes.values())


def logs_of(nodes):
    return "\n".join(f"--- {name}\n{n.output()}" for name, n in nodes.items())


def ros(*args, env, timeout=30.0, check=True):
    return subprocess.run(
        list(args), env=env, capture_output=True, text=True, timeout=timeout, check=check
    )


def latest_q(recorder, topic=JOINT_STATE_TOPIC):
    series = recorder.snapshot()[topic]
    return series.stamp[-1], np.array(series.value[-1])


def test_rostopic_pub_moves_the_arm_and_the_images_show_it(core, recorder, nodes):
    from armvision.ros.interface import image_from_bytes
    from armvision.ros.node import raw_image
    from armvision.vision.joints import JointEstimator

    ros(
        "rostopic",
        "pub",
        "-1",
        JOINT_COMMAND_TOPICS[1],
        "std_msgs/Float64",
        "data: 0.8",
        env=core.env,
    )
    wait_until(lambda: abs(latest_q(recorder)[1][1] - 0.8) < 1e-9, HANG_S, "q2 = 0.8")
    moved_at, q = latest_q(recorder)
    np.testing.assert_allclose(q, [0, 0.8, 0, 0], atol=1e-9)

    # The next images show it there: estimate q from them here, independently of the node.
    def images_after_move():
        latest = [recorder.latest_image(t) for t in CAMERA_TOPICS]
        ok = all(m is not None and m.header.stamp.to_sec() > moved_at for m in latest)
        return latest if ok else None

    wait_until(lambda: images_after_move() is not None, HANG_S, "images after the move")
    images = [image_from_bytes(raw_image(m)) for m in images_after_move()]
    np.testing.assert_allclose(JointEstimator().estimate(*images).q, [0, 0.8, 0, 0], atol=0.03)
    # ... and so does the estimator node.
    wait_until(
        lambda: latest_q(recorder, ESTIMATED_JOINT_STATE_TOPIC)[0] > moved_at,
        HANG_S,
        "an estimate",
    )
    np.testing.assert_allclose(
        latest_q(recorder, ESTIMATED_JOINT_STATE_TOPIC)[1], [0, 0.8, 0, 0], atol=0.03
    )


def test_rostopic_sees_the_topics(core, nodes):
    topics = ros("rostopic", "list", env=core.env).stdout.split()
    expected = [
        *CAMERA_TOPICS,
        JOINT_STATE_TOPIC,
        ESTIMATED_JOINT_STATE_TOPIC,
        *JOINT_COMMAND_TOPICS,
    ]
    assert set(expected) <= set(topics)
    echo = ros("rostopic", "echo", "-n", "1", JOINT_STATE_TOPIC, env=core.env).stdout
    assert all(name in echo for name in JOINT_NAMES) and "position:" in echo
    info = ros("rostopic", "info", CAMERA_TOPICS[0], env=core.env).stdout
    assert "sensor_msgs/Image" in info and "/armvision_world" in info


def test_the_estimates_flags_and_the_ee_covariance_are_published(core, nodes):
    """JointState and PointStamped hold no flag: the node says it on its own topics."""
    info = ros("rostopic", "info", ESTIMATE_FLAGS_TOPIC, env=core.env).stdout
    assert "std_msgs/String" in info and "/armvision_estimate" in info
    echo = ros("rostopic", "echo", "-n", "1", ESTIMATE_FLAGS_TOPIC, env=core.env).stdout
    text = echo.split("data:", 1)[1].split("\n---", 1)[0].strip()
    record = json.loads(yaml.safe_load(text))
    assert set(record) >= {"stamps", "joints", "target", "box", "warning"}
    assert isinstance(record["joints"]["flagged"], bool) and "stale" in record["joints"]
    info = ros("rostopic", "info", EE_TOPIC, env=core.env).stdout
    assert "geometry_msgs/PoseWithCovarianceStamped" in info
    echo = ros("rostopic", "echo", "-n", "1", EE_TOPIC, env=core.env).stdout
    pose = yaml.safe_load(echo.split("\n---", 1)[0])
    covariance = pose["pose"]["covariance"]
    assert len(covariance) == 36 and pose["header"]["frame_id"] == "base"
    assert 0 < covariance[0] == covariance[7] == covariance[14]


def test_bad_commands_are_clipped_or_ignored_with_a_warning(core, recorder, nodes):
    ros(
        "rostopic",
        "pub",
        "-1",
        JOINT_COMMAND_TOPICS[3],
        "std_msgs/Float64",
        "data: 9.0",
        env=core.env,
    )
    wait_until(lambda: abs(latest_q(recorder)[1][3] - np.pi / 2) < 1e-9, HANG_S, "q4 at its limit")
    ros(
        "rostopic",
        "pub",
        "-1",
        JOINT_COMMAND_TOPICS[3],
        "std_msgs/Float64",
        "data: .nan",
        env=core.env,
    )
    ros(
        "rostopic",
        "pub",
        "-1",
        "/target/x_position_controller/command",
        "std_msgs/Float64",
        "data: .inf",
        env=core.env,
    )
    before = recorder.counts()[CAMERA_TOPICS[0]]
    wait_until(lambda: recorder.counts()[CAMERA_TOPICS[0]] > before + 10, HANG_S, "more frames")
    assert abs(latest_q(recorder)[1][3] - np.pi / 2) < 1e-9
    log = nodes["world"].output()
    assert "joint 4 command 9 is outside" in log and "clipped to 1.5708" in log
    assert "joint 4 command nan is not a finite number: ignored" in log
    assert "target x command inf is not a finite number: ignored" in log
    ros(
        "rostopic",
        "pub",
        "-1",
        JOINT_COMMAND_TOPICS[3],
        "std_msgs/Float64",
        "data: 0.0",
        env=core.env,
    )


def test_a_coursework_style_node_receives_both_cameras(core, nodes, tmp_path):
    script = REPO / "tests" / "ros" / "coursework_node.py"
    out = ros(sys.executable, str(script), "10", env=core.env, timeout=HANG_S).stdout
    assert "camera1 800x800 bgr8" in out and "camera2 800x800 bgr8" in out, out


def test_rosbag_record_reads_back_with_the_expected_counts(core, recorder, nodes, tmp_path):
    import rosbag

    bag_path = tmp_path / "live.bag"
    topics = [*CAMERA_TOPICS, JOINT_STATE_TOPIC, ESTIMATED_JOINT_STATE_TOPIC, TRUE_TARGET_TOPIC]
    ros(
        "rosbag",
        "record",
        "-q",
        "-O",
        str(bag_path),
        f"--limit={BAG_MESSAGES}",  # so many of each topic, however long that takes
        *topics,
        env=core.env,
        timeout=HANG_S,
    )
    stamps = {t: [] for t in topics}
    seqs = {t: [] for t in topics}
    with rosbag.Bag(str(bag_path)) as bag:
        for topic, msg, _ in bag.read_messages(topics=topics):
            stamps[topic].append(msg.header.stamp.to_sec())
            seqs[topic].append(msg.header.seq)
    counts = {t: len(s) for t, s in stamps.items()}
    assert counts == dict.fromkeys(topics, BAG_MESSAGES), counts
    # In the stretch every topic covered, the bag holds exactly what the recorder got ...
    start = max(min(s) for s in stamps.values()) + 0.1
    stop = min(max(s) for s in stamps.values()) - 0.1
    seen = recorder.snapshot()
    for topic in topics:
        in_bag = sorted(s for s in stamps[topic] if start <= s <= stop)
        heard = sorted(s for s in seen[topic].stamp if start <= s <= stop)
        assert in_bag == heard, topic
    # ... and every message published while it recorded: no gaps in header.seq.
    for topic in (*CAMERA_TOPICS, JOINT_STATE_TOPIC):
        np.testing.assert_array_equal(np.diff(seqs[topic]), 1)


def test_a_30_s_run_loses_nothing_and_matches_the_truth(core, recorder, nodes):
    # 900 frames of the world's time, however long the wall clock takes for them: on a
    # busy machine the world slows down rather than skip frames (rates and latency by the
    # wall clock are benchmarks/bench_ros.py's, not a test's).
    first = recorder.counts()[CAMERA_TOPICS[0]]
    frames = round(30 * RUN_SECONDS)
    driver = Driver(task21).start()
    try:
        wait_until(
            lambda: recorder.counts()[CAMERA_TOPICS[0]] >= first + frames + 15,
            10 * RUN_SECONDS,
            f"{frames} frames",
        )
    finally:
        driver.stop()
    stamps = recorder.snapshot()[CAMERA_TOPICS[0]].stamp[first : first + frames]
    wait_until(  # the last pairs' estimates arrive
        lambda: recorder.snapshot()[ESTIMATED_JOINT_STATE_TOPIC].stamp[-1] >= stamps[-1],
        HANG_S,
        "the last estimates",
    )
    seen = recorder.snapshot()
    m = measure(seen, stamps[0], stamps[-1])
    print(m.summary())
    # Every frame published arrived, in order, on both cameras ...
    assert m.lost_frames == (0, 0)
    for topic in CAMERA_TOPICS:
        seq = np.asarray(seen[topic].seq)
        np.testing.assert_array_equal(np.diff(seq), 1, err_msg=topic)
    # ... each 1/30 s of the world's time after the last: the stamps step by exactly that,
    # except where the world fell behind the wall clock and slowed down (a jump forward,
    # never a frame skipped or squeezed in).
    steps = np.diff(stamps)
    assert steps.min() >= 1 / 30 - 2e-3, steps.min()
    on_time = steps[steps < 1.5 / 30]
    np.testing.assert_allclose(on_time, 1 / 30, atol=2e-3)
    assert m.pairs >= frames - 1
    # Joint states at 50 Hz of the world's time: 5 for every 3 frames.
    states = np.asarray(seen[JOINT_STATE_TOPIC].stamp)
    in_window = np.count_nonzero((states >= stamps[0]) & (states <= stamps[-1]))
    assert abs(in_window - (frames - 1) * 50 / 30) <= 2, in_window
    # Every pair is estimated, or the estimator says it skipped it: between its first and
    # last flags records in the window, records plus the frames they say were skipped
    # are camera 1's frames (how many it keeps up with depends on how busy the machine
    # is: benchmarks/bench_ros.py measures that, 100 % on a quiet one) ...
    flags = seen[ESTIMATE_FLAGS_TOPIC]
    frame_keys = set(stamp_key(stamps).tolist())
    records = [
        (s, k)
        for s, k in zip(stamp_key(flags.stamp).tolist(), flags.value, strict=True)
        if s in frame_keys
    ]
    assert len(records) >= 100, nodes["estimate"].output()[-2000:]
    between = [s for s in frame_keys if records[0][0] <= s <= records[-1][0]]
    assert len(records) + sum(k for _, k in records[1:]) == len(between)
    # ... each record with its joint state ...
    joint_states = set(stamp_key(seen[ESTIMATED_JOINT_STATE_TOPIC].stamp).tolist())
    assert all(s in joint_states for s, _ in records)
    print(f"estimated {len(records)} of {frames} pairs")
    # ... with task 2.1's accuracy (q1 = 0), scored against the joint state of the very
    # same instant (every third frame shares its tick with one), so no interpolation
    # across a slow-down is needed.
    true = dict(zip(np.round(states, 6), seen[JOINT_STATE_TOPIC].value, strict=True))
    estimated = seen[ESTIMATED_JOINT_STATE_TOPIC]
    error = np.array(
        [
            np.subtract(q, true[key])
            for stamp, q in zip(estimated.stamp, estimated.value, strict=True)
            if stamps[0] <= stamp <= stamps[-1] and (key := np.round(stamp, 6)) in true
        ]
    )
    assert len(error) >= 0.3 * len(records), len(error)
    assert np.abs(error).max() <= 0.05, np.abs(error).max(axis=0)


def test_the_follower_tracks_the_sphere(core, recorder, nodes, tmp_path):
    # Task 3.2's accuracy (issue 5): true EE-to-sphere distance RMS <= 0.10 m and max
    # <= 0.25 m, here in excess of the reach bound (the sphere's path leaves the arm's
    # reach for part of each period; no controller can then get nearer), after 5 s.
    follow = NodeProcess(["follow"], core.env, tmp_path / "follow.log")
    # Frames of the world's time (it slows down on a busy machine rather than skip).
    first = recorder.counts()[CAMERA_TOPICS[0]]
    frames = round(30 * FOLLOW_SECONDS)
    wait_until(
        lambda: recorder.counts()[CAMERA_TOPICS[0]] >= first + frames,
        10 * FOLLOW_SECONDS,
        f"{frames} frames",
    )
    assert follow.stop() == 0, follow.output()
    assert "Traceback" not in follow.output(), follow.output()
    stamps = recorder.snapshot()[CAMERA_TOPICS[0]].stamp[first:]
    m = follow_metrics(recorder.snapshot(), stamps[150], stamps[frames - 1])
    print(m.summary())
    assert len(m.t) == frames - 150
    excess = m.distance - m.reach_bound
    assert np.sqrt(np.mean(excess**2)) <= 0.10
    assert excess.max() <= 0.25


def test_no_master_is_a_clear_error(tmp_path):
    from ros_live import free_port

    env = Roscore(tmp_path).env | {"ROS_MASTER_URI": f"http://127.0.0.1:{free_port()}"}
    run = subprocess.run(
        [sys.executable, "-m", "armvision.cli", "ros", "world"],
        env=env,
        capture_output=True,
        text=True,
        timeout=HANG_S,
    )
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "ROS_MASTER_URI=http://127.0.0.1:" in run.stderr
    assert "roscore" in run.stderr


def test_roslaunch_starts_world_estimator_and_follower(tmp_path):
    # Its own master (roslaunch starts one), so its nodes meet none of the fixture's.
    core = Roscore(tmp_path)
    env = core.env | {"ROS_PACKAGE_PATH": str(REPO)}
    launch = NodeProcess(
        ["roslaunch", "-p", str(core.port), "armvision", "armvision.launch", "avoid_box:=true"],
        env,
        tmp_path / "launch.log",
        command=True,
    )
    try:
        wait_until(
            lambda: "/armvision_estimate" in ros("rosnode", "list", env=env, check=False).stdout,
            HANG_S,
            "the launched nodes",
        )
        echo = ros(
            "rostopic", "echo", "-n", "1", ESTIMATED_JOINT_STATE_TOPIC, env=env, timeout=HANG_S
        ).stdout
        assert all(name in echo for name in JOINT_NAMES)
        for topic in (TARGET_TOPIC, JOINT_COMMAND_TOPICS[1]):  # the follower commands
            echo = ros("rostopic", "echo", "-n", "1", topic, env=env, timeout=HANG_S).stdout
            assert ("point:" if topic == TARGET_TOPIC else "data:") in echo
    finally:
        launch.stop(timeout=30)
    assert "armvision world: published" in launch.output(), launch.output()


def test_bags_of_armvision_run_record_open_in_ros_tools(tmp_path):
    import yaml

    from armvision.record import read_counts

    bag = tmp_path / "run.bag"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "armvision.cli",
            "run",
            "--tasks",
            "2.1",
            "--duration",
            "1",
            "--record",
            str(bag),
            "--out",
            str(tmp_path / "out"),
            "--quiet",
        ],
        check=True,
        timeout=300,
    )
    # ROS 1's tools exit 0 even on chunks they cannot read (LZ4): count, do not trust codes.
    info = yaml.safe_load(
        subprocess.run(
            ["rosbag", "info", "--yaml", str(bag)], capture_output=True, text=True, check=True
        ).stdout
    )
    assert info["compression"] in ("none", "bz2")
    counts = {t["topic"]: t["messages"] for t in info["topics"]}
    assert counts == read_counts(bag) and counts[JOINT_STATE_TOPIC] == 30
    for topic in (JOINT_STATE_TOPIC, ESTIMATED_JOINT_STATE_TOPIC):
        rows = subprocess.run(
            ["rostopic", "echo", "-b", str(bag), "-p", topic],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.splitlines()
        assert len(rows) == 1 + counts[topic]  # a header line, then one per message
        assert all(name in rows[0] or name in rows[1] for name in JOINT_NAMES)
