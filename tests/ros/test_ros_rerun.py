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
