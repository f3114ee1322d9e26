"""``armvision ros estimate --rerun FILE``: a live node logs what it sees and estimates.

Runs in the ROS venv with the rerun extra (``make ros-test``); skipped elsewhere.
"""

import os
import shutil

import numpy as np
import pytest
from ros_live import NodeProcess, wait_until

from armvision.ros.interface import ESTIMATED_JOINT_STATE_TOPIC

pytestmark = pytest.mark.slow

pytest.importorskip("rospy", reason="rospy: run these in the ROS venv (make ros-test)")
if not os.environ.get("ARMVISION_REQUIRE_RERUN"):  # make test: the extra is installed
    pytest.importorskip("rerun", reason="the rerun extra: pip install 'armvision[rerun]'")
if shutil.which("roscore") is None:
    pytest.skip("no roscore on PATH (Debian package ros-core)", allow_module_level=True)

#: A wait that only catches a hang, s (no rate or latency is asserted).
HANG_S = 180.0
#: Estimates to wait for before stopping the node.
PAIRS = 40


def test_the_estimator_node_writes_a_recording_finished_at_shutdown(core, recorder, tmp_path):
    from armvision.rerun_log import read_column, rows_per_entity

    rrd = tmp_path / "estimate.rrd"
    world = NodeProcess(["world"], core.env, tmp_path / "world.log")
    estimate = NodeProcess(["estimate", "--rerun", str(rrd)], core.env, tmp_path / "estimate.log")
    try:
        recorder.clear()
        wait_until(
            lambda: (
                recorder.counts()[ESTIMATED_JOINT_STATE_TOPIC] >= PAIRS
                or not (world.running() and estimate.running())
            ),
            HANG_S,
            f"{PAIRS} estimates",
        )
        assert estimate.running(), estimate.output()
        assert not rrd.exists()  # under a temporary name until the node finishes
    finally:
        code = estimate.stop()  # SIGINT, as Ctrl-C and roslaunch do
        world.stop()
    assert code == 0, estimate.output()
    assert "Traceback" not in estimate.output(), estimate.output()
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix != ".log") == ["estimate.rrd"]

    rows = rows_per_entity(rrd)
    logged = rows["series/joints/estimated"]
    assert f"{logged} pairs logged to {rrd}" in estimate.output()
    assert logged >= PAIRS
    for entity in ("base/arm/estimated/spheres", "base/target/estimated", "series/flags/held"):
        assert rows[entity] == logged
    assert rows["base/camera1/image"] == rows["base/camera2/image"] == (logged + 1) // 2
    # The logged estimates are the ones the node published, at the same stamps.
    times, q = read_column(rrd, "series/joints/estimated", "Scalars:scalars")
    stamps, _, published = recorder.snapshot()[ESTIMATED_JOINT_STATE_TOPIC].arrays()
    # The stamps are epoch seconds (about 1.8e9 s), where a float64 holds only about
    # 0.2 us, and Rerun keeps integer nanoseconds: match to the nearest stamp within
    # 1 ms (frames are 33 ms apart), never by rounding, which splits pairs at random.
    matched = []
    for k, t in enumerate(times):
        j = int(np.argmin(np.abs(stamps - t))) if len(stamps) else -1
        if j >= 0 and abs(stamps[j] - t) < 1e-3:
            matched.append((k, j))
    assert len(matched) >= PAIRS - 5  # the recorder may have missed the first few
    np.testing.assert_allclose(
        np.array(q)[[a for a, _ in matched]], published[[b for _, b in matched]], atol=1e-9
    )


#: Camera frames of the world to wait for (2 s of the world's time).
WORLD_FRAMES = 60


def _nearest(stamps, t, within=1e-3):
    """Index of the stamp nearest ``t`` when within ``within`` s, else -1 (see above)."""
    if not len(stamps):
        return -1
    j = int(np.argmin(np.abs(stamps - t)))
    return j if abs(stamps[j] - t) < within else -1


def test_the_world_node_logs_its_truth_finished_at_shutdown(core, recorder, tmp_path):
    from armvision import kinematics
    from armvision.rerun_log import read_column, rows_per_entity
    from armvision.robot import make_arm
    from armvision.ros.interface import CAMERA_TOPICS, JOINT_STATE_TOPIC, TRUE_TARGET_TOPIC

    rrd = tmp_path / "world.rrd"
    args = ["world", "--rerun", str(rrd), "--rerun-image-every", "3"]
    world = NodeProcess(args, core.env, tmp_path / "world.log")
    try:
        recorder.clear()
        wait_until(
            lambda: recorder.counts()[CAMERA_TOPICS[0]] >= WORLD_FRAMES or not world.running(),
            HANG_S,
            f"{WORLD_FRAMES} camera frames",
        )
        assert world.running(), world.output()
        assert not rrd.exists()  # under a temporary name until the node finishes
    finally:
        code = world.stop()  # SIGINT, as Ctrl-C and roslaunch do
    out = world.output()
    assert code == 0, out
    assert "Traceback" not in out, out
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix != ".log") == ["world.rrd"]

    # One row per camera frame published, the images every 3rd.
    rows = rows_per_entity(rrd)
    published = int(out.split("published ")[1].split(" camera pairs")[0])
    assert f"{published} frames logged to {rrd}" in out
    assert published >= WORLD_FRAMES
    truth = (
        "base/arm/true/links",
        "base/arm/true/spheres",
        "series/joints/true",
        "base/target/true",
        "base/box/true",
    )
    assert set(rows) == {*truth, "base/camera1/image", "base/camera2/image"}  # no estimate
    assert {e: rows[e] for e in truth} == dict.fromkeys(truth, published)
    assert rows["base/camera1/image"] == rows["base/camera2/image"] == (published + 2) // 3

    # Logged on the frames' stamps, and the logged arm and target are the world's truth:
    # the joint states (every 3rd frame shares its tick with one) and the true target.
    snap = recorder.snapshot()
    frame_stamps = np.array(snap[CAMERA_TOPICS[0]].stamp)
    times, q = read_column(rrd, "series/joints/true", "Scalars:scalars")
    # Every frame seen here is logged, but for one whose publishing the shutdown cut
    # short (its images out, its truth not: the world counts and logs it no more).
    missing = [t for t in frame_stamps if _nearest(times, t) < 0]
    assert missing in ([], [frame_stamps.max()]), (missing, frame_stamps.max())
    q = np.array(q)
    state_stamps, _, q_published = snap[JOINT_STATE_TOPIC].arrays()
    pairs = [(k, j) for k, t in enumerate(times) if (j := _nearest(state_stamps, t)) >= 0]
    assert len(pairs) >= len(frame_stamps) // 3 - 2
    logged, true_q = q[[k for k, _ in pairs]], q_published[[j for _, j in pairs]]
    np.testing.assert_allclose(logged, true_q, atol=1e-9)
    arm = make_arm()
    _, centres = read_column(rrd, "base/arm/true/spheres", "Ellipsoids3D:centers")
    np.testing.assert_allclose(
        np.array(centres)[[k for k, _ in pairs]],
        kinematics.sphere_centres(arm, true_q),
        atol=1e-5,  # float32 in the file
    )
    target_stamps, _, target_published = snap[TRUE_TARGET_TOPIC].arrays()
    t_target, target = read_column(rrd, "base/target/true", "Ellipsoids3D:centers")
    pairs = [(k, j) for k, t in enumerate(t_target) if (j := _nearest(target_stamps, t)) >= 0]
    assert len(pairs) >= len(target_stamps) - 2
    np.testing.assert_allclose(
        np.array([target[k][0] for k, _ in pairs]),
        target_published[[j for _, j in pairs]],
        atol=1e-5,
    )


#: Commands to wait for from the follower, and frames of estimates to publish at most.
FOLLOW_FRAMES = 30
MAX_FOLLOW_FRAMES = 600


def test_the_follower_node_logs_its_commands_finished_at_shutdown(core, recorder, tmp_path):
    import threading
    import time

    import rospy
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from armvision import kinematics
    from armvision.rerun_log import read_column, rows_per_entity
    from armvision.robot import make_arm
    from armvision.ros.interface import JOINT_COMMAND_TOPICS, TARGET_TOPIC
    from armvision.ros.node import joint_state_msg, point_msg

    received = [[] for _ in JOINT_COMMAND_TOPICS]
    lock = threading.Lock()

    def on(joint):
        def callback(msg):
            with lock:
                received[joint].append(msg.data)

        return callback

    commands = [
        rospy.Subscriber(topic, Float64, on(j)) for j, topic in enumerate(JOINT_COMMAND_TOPICS)
    ]
    joints_pub = rospy.Publisher(ESTIMATED_JOINT_STATE_TOPIC, JointState, queue_size=100)
    target_pub = rospy.Publisher(TARGET_TOPIC, PointStamped, queue_size=100)
    rrd = tmp_path / "follow.rrd"
    follow = NodeProcess(["follow", "--rerun", str(rrd)], core.env, tmp_path / "follow.log")
    t0 = 1000.0
    q = np.array([[0.2, 0.1 * np.sin(k / 5), 0.3, -0.2] for k in range(MAX_FOLLOW_FRAMES)])
    targets = np.array([[1.0 + 0.01 * k, 2.0, 5.0] for k in range(MAX_FOLLOW_FRAMES)])
    try:
        # Only the follower publishes commands: once they connect, every one it sends
        # arrives here. Its own subscriptions may connect later: the frames published
        # before then are lost to it, so publish until enough commands came.
        wait_until(
            lambda: all(s.get_num_connections() > 0 for s in commands) or not follow.running(),
            HANG_S,
            "the follower's command topics",
        )
        assert follow.running(), follow.output()
        for k in range(MAX_FOLLOW_FRAMES):
            when = rospy.Time.from_sec(t0 + k / 30)
            target_pub.publish(point_msg(when, targets[k]))  # the estimator's order
            joints_pub.publish(joint_state_msg(when, q[k]))
            time.sleep(1 / 30)
            with lock:
                if min(len(r) for r in received) >= FOLLOW_FRAMES:
                    break
        time.sleep(1.0)  # the last command's way here (no rate is asserted)
        assert not rrd.exists()  # under a temporary name until the node finishes
    finally:
        code = follow.stop()
        for sub in commands:
            sub.unregister()
        joints_pub.unregister()
        target_pub.unregister()
    with lock:
        # A step the shutdown cut short reached only some joints' topics (and was not
        # logged): the complete steps are those every joint received.
        complete = min(len(r) for r in received)
        sent = np.array([r[:complete] for r in received]).T  # (steps, 4), in the order sent
    steps = len(sent)
    assert steps >= FOLLOW_FRAMES
    out = follow.output()
    assert code == 0, out
    assert "Traceback" not in out, out
    assert f"{steps} steps logged to {rrd}" in out
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix != ".log") == ["follow.rrd"]

    rows = rows_per_entity(rrd)
    assert rows == {"series/joints/command": steps, "series/ee_to_sphere/estimated": steps}
    # The commands logged are those sent, on the stamps of the frames they answered.
    times, logged = read_column(rrd, "series/joints/command", "Scalars:scalars")
    np.testing.assert_allclose(np.array(logged), sent, atol=1e-12)
    index = np.round((times - t0) * 30).astype(int)
    np.testing.assert_allclose(times, t0 + index / 30, atol=1e-6)
    assert np.all(np.diff(index) > 0)
    _, dist = read_column(rrd, "series/ee_to_sphere/estimated", "Scalars:scalars")
    dist = np.array(dist)[:, 0]
    expected = np.linalg.norm(kinematics.fk(make_arm(), q[index]) - targets[index], axis=1)
    found = np.isfinite(dist)  # a frame handed on before its target came has none
    assert found.sum() >= steps - 2
    np.testing.assert_allclose(dist[found], expected[found], atol=1e-9)
