"""A short full run: report files, figures against metrics.json, bag, Chromium."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from armvision.record import read_counts
from armvision.report.labels import format_value, label
from armvision.report.tables import comparison_rows
from armvision.tasks.runner import run

# A whole run of the report: the slow tier.
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "results"
    bag = out.parent / "run.bag"
    run(["2.1", "4.1"], out, duration=1.0, stream=None, record=bag, record_image_every=3)
    return out, bag


def test_report_files_are_written(report):
    out, _ = report
    for name in (
        "report.md",
        "report.html",
        "summary.json",
        "annotated.gif",
        "2.1/metrics.json",
        "4.1/series.csv",
        "4.1/q1.png",
        "4.1/annotated.gif",
    ):
        assert (out / name).is_file(), name
    assert (out / "annotated.gif").read_bytes()[:6] == b"GIF89a"
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["tasks"]) == {"2.1", "4.1"}
    assert set(summary["wall_time_s"]) == {"2.1", "4.1", "total"}


def test_report_tables_match_metrics_json(report):
    out, _ = report
    md = (out / "report.md").read_text()
    for task in ("2.1", "4.1"):
        metrics = json.loads((out / task / "metrics.json").read_text())
        section = md.split(f"## Task {task}:")[1].split("## Task")[0]
        shown = {
            m.group(1): (m.group(2), m.group(3))
            for m in re.finditer(r"^\| (q\d [\w ]+?) \| ([^|]+) \| ([^|]+) \|$", section, re.M)
        }
        rows = comparison_rows(metrics)
        assert rows and len(shown) == len(rows)
        for name, ours, seed in rows:
            joint, figure = name.split()
            shown_name = f"{joint} {label(figure)}"
            assert shown[shown_name] == (
                format_value(ours, "rad"),
                format_value(seed, "rad"),
            ), name
        html = (out / "report.html").read_text()
        for _, ours, _seed in rows:
            assert f"<td class='num ours'>{format_value(ours, 'rad')}</td>" in html
        # The top of the page leads with the headline figures of summary.json.
        top = html.split("<h2")[0]
        summary = json.loads((out / "summary.json").read_text())
        for key, value in summary["tasks"][task].items():
            if key.endswith("_rmse_rad"):
                assert f"{format_value(value['ours'], 'rad')}</td>" in top, key
                assert f"{format_value(value['seed'], 'rad')}</td>" in top, key


def test_the_bag_reads_back_with_the_original_topics(report):
    _, bag = report
    counts = read_counts(bag)
    frames = 30  # 1 s of the recorded task (4.1) at 30 Hz
    assert counts["/robot/joint_states"] == frames
    assert counts["/armvision/joint_states_estimated"] == frames
    for i in range(1, 5):
        assert counts[f"/robot/joint{i}_position_controller/command"] == frames
    for topic in (
        "/target/x_position_controller/command",
        "/target2/y2_position_controller/command",
    ):
        assert counts[topic] == frames
    assert counts["/camera1/robot/image_raw"] == counts["/camera2/robot/image_raw"] == 10

    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore

    types = get_typestore(Stores.ROS1_NOETIC)
    with Reader(bag) as reader:
        image_connections = [c for c in reader.connections if c.topic.endswith("image_raw")]
        _, _, raw = next(reader.messages(connections=image_connections))
        image = types.deserialize_ros1(raw, "sensor_msgs/msg/Image")
    assert (image.height, image.width, image.encoding, image.step) == (800, 800, "bgr8", 2400)


def test_report_opens_in_headless_chromium(report, tmp_path):
    import cv2

    if shutil.which("chromium") is None:
        # `make test` installs Debian's chromium and sets this, so CI cannot skip.
        if os.environ.get("ARMVISION_REQUIRE_CHROMIUM"):
            pytest.fail("chromium is not installed (apt-get install chromium)")
        pytest.skip("Debian chromium not installed")
    out, _ = report
    png = tmp_path / "shot.png"
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "docs" / "screenshot_report.py"),
            str(out / "report.html"),
            str(png),
            "--height",
            "1600",
        ],
        check=True,
        timeout=180,
    )
    shot = cv2.imread(str(png))
    assert shot is not None and shot.shape[:2] == (1600, 1280)
    # Not a blank page: text, tables and the annotated views make it busy.
    assert shot.std() > 20 and (shot < 100).mean() > 0.01
