"""The ROS bridge live: rates, losses, estimator coverage and latency, accuracy, rosbag.

    .venv-ros/bin/python benchmarks/bench_ros.py [--seconds 30] [--bag-seconds 5]
        [--out DIR] [--json F]

Needs Debian's ROS 1 and the ROS venv (``make ros-setup``). Starts its own roscore on
loopback, ``armvision ros world`` and ``armvision ros estimate`` as processes, and a
recorder node in this process, then:

1. drives the arm on task 2.1's trajectory from a coursework-style command publisher
   (30 Hz on the four joint command topics) for ``--seconds`` and measures: both
   cameras' frame rate and lost frames, the joint-state rate, the fraction of image
   pairs the estimator published for, image-to-estimate latency, and the estimated
   joints against /robot/joint_states (the world's truth, as in the original);
2. records ``--bag-seconds`` of every topic with ``rosbag record`` and reads the bag back:
   its message counts against what the recorder received over the same stamps.

Figures (PNG) go to ``--out``. Real-time figures depend on the machine's load: the
script prints the load average before and after.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import machine, print_table, save_json  # noqa: E402

from armvision.report.plots import OURS, joint_plot, line_plot  # noqa: E402
from armvision.ros.interface import (  # noqa: E402
    BOX_TOPIC,
    CAMERA_TOPICS,
    ESTIMATED_JOINT_STATE_TOPIC,
    JOINT_STATE_TOPIC,
    TARGET_TOPIC,
    TRUE_BOX_TOPIC,
    TRUE_TARGET_TOPIC,
)
from armvision.ros.live import (  # noqa: E402
    Driver,
    NodeProcess,
    Recorder,
    Roscore,
    measure,
    wait_until,
)
from armvision.sim.trajectories import task21  # noqa: E402


def load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def start_nodes(core: Roscore, recorder: Recorder, logs: Path) -> dict[str, NodeProcess]:
    nodes = {
        "world": NodeProcess(["world"], core.env, logs / "world.log"),
        "estimate": NodeProcess(["estimate"], core.env, logs / "estimate.log"),
    }
    wait_until(
        lambda: (
            recorder.counts()[ESTIMATED_JOINT_STATE_TOPIC] > 30
            or not all(n.running() for n in nodes.values())
        ),
        90.0,
        "the first estimates",
    )
    for name, node in nodes.items():
        if not node.running():
            sys.exit(f"{name} node exited:\n{node.output()}")
    return nodes


def estimation_run(recorder: Recorder, seconds: float, out: Path) -> dict:
    start = recorder.snapshot()[CAMERA_TOPICS[0]].stamp[-1] + 0.5
    driver = Driver(task21).start()
    time.sleep(seconds + 1.0)
    driver.stop()
    time.sleep(0.5)
    series = recorder.snapshot()
    m = measure(series, start, start + seconds)
    summary = m.summary()

    print_table(
        f"Live run, {seconds:g} s, task 2.1 trajectory ({load()})",
        ["figure", "camera 1", "camera 2", "target"],
        [
            ["frame rate (Hz)", m.camera_rate[0], m.camera_rate[1], "30"],
            ["lost frames", m.lost_frames[0], m.lost_frames[1], "0"],
            ["joint-state rate (Hz)", m.joint_state_rate, "", "50"],
            ["image pairs", m.pairs, "", ""],
            ["pairs estimated (%)", 100 * m.estimated_fraction, "", ">= 99"],
            [
                "image-to-estimate latency median / p95 / max (ms)",
                f"{m.latency_ms['median']:.1f} / {m.latency_ms['p95']:.1f} / "
                f"{m.latency_ms['max']:.1f}",
                "",
                "median <= 50",
            ],
            ["capture-to-estimate latency median (ms)", m.capture_latency_ms["median"], "", ""],
            [
                "capture-to-image-arrival median / p95 (ms)",
                f"{m.image_delay_ms['median']:.1f} / {m.image_delay_ms['p95']:.1f}",
                "",
                "",
            ],
        ],
    )
    err = np.abs(m.joint_error)
    print_table(
        "Estimated joints against /robot/joint_states (rad)",
        ["joint", "max error", "RMSE"],
        [
            [f"q{i + 1}", float(err[:, i].max()), float(np.sqrt(np.mean(err[:, i] ** 2)))]
            for i in range(4)
        ]
        + [["all", float(err.max()), "target: max <= 0.05"]],
    )

    # Figures: the three moving joints, and latency over the run.
    t = m.estimate_stamp - start
    true = m.estimate_q - m.joint_error
    commanded = task21(m.estimate_stamp - driver.t0)
    for joint in (2, 3, 4):
        fig = joint_plot(
            t,
            joint=joint,
            true=true[:, joint - 1],
            commanded=commanded[:, joint - 1],
            ours=m.estimate_q[:, joint - 1],
            seed=None,
            title=f"ROS live run: q{joint} on {ESTIMATED_JOINT_STATE_TOPIC} vs {JOINT_STATE_TOPIC}",
        )
        fig.savefig(out / f"ros_q{joint}.png")
    fig = line_plot(
        m.latency_stamp - start,
        {"image-to-estimate latency": (1e3 * m.latency, {"color": OURS, "lw": 0.8})},
        ylabel="latency (ms)",
        title=f"armvision ros estimate: latency per image pair ({load()})",
        hline=50.0,
    )
    fig.savefig(out / "ros_latency.png")
    return summary


def bag_run(core: Roscore, recorder: Recorder, seconds: float, out: Path) -> dict:
    import rosbag

    topics = [
        *CAMERA_TOPICS,
        JOINT_STATE_TOPIC,
        ESTIMATED_JOINT_STATE_TOPIC,
        TARGET_TOPIC,
        BOX_TOPIC,
        TRUE_TARGET_TOPIC,
        TRUE_BOX_TOPIC,
    ]
    path = out / "live.bag"
    driver = Driver(task21).start()
    subprocess.run(
        ["rosbag", "record", "-q", "-O", str(path), f"--duration={seconds:g}", *topics],
        env=core.env,
        check=True,
        timeout=seconds + 60,
    )
    driver.stop()
    stamps: dict[str, list[float]] = {t: [] for t in topics}
    seqs: dict[str, list[int]] = {t: [] for t in topics}
    with rosbag.Bag(str(path)) as bag:
        for topic, msg, _ in bag.read_messages(topics=topics):
            stamps[topic].append(msg.header.stamp.to_sec())
            seqs[topic].append(msg.header.seq)
    present = [t for t in topics if stamps[t]]
    lo = max(min(stamps[t]) for t in present) + 0.1
    hi = min(max(stamps[t]) for t in present) - 0.1
    seen = recorder.snapshot()
    rows, result = [], {}
    for topic in topics:
        in_bag = [s for s in stamps[topic] if lo <= s <= hi]
        heard = [s for s in seen[topic].stamp if lo <= s <= hi]
        gaps = int(np.sum(np.diff(seqs[topic]) - 1)) if len(seqs[topic]) > 1 else 0
        rows.append([topic, len(stamps[topic]), len(in_bag), len(heard), gaps])
        result[topic] = {
            "in_bag": len(stamps[topic]),
            "window_bag": len(in_bag),
            "window_recorder": len(heard),
            "seq_gaps": gaps,
        }
    print_table(
        f"rosbag record, {seconds:g} s, read back ({path.stat().st_size / 1e6:.0f} MB)",
        [
            "topic",
            "messages in bag",
            f"in [{lo - lo:.1f}, {hi - lo:.1f}] s: bag",
            "recorder",
            "seq gaps in bag",
        ],
        rows,
    )
    path.unlink()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--bag-seconds", type=float, default=5.0)
    parser.add_argument("--out", default="results/bench_ros")
    parser.add_argument("--json")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(
        f"machine: {machine()}, {os.cpu_count()} cores; {load()}; "
        f"{time.strftime('%Y-%m-%d %H:%M:%S')}"
    )
    with tempfile.TemporaryDirectory(prefix="bench_ros_") as tmp, Roscore(tmp) as core:
        core.use_here()
        recorder = Recorder("bench_ros")
        nodes = start_nodes(core, recorder, Path(tmp))
        try:
            results = {"estimation": estimation_run(recorder, args.seconds, out)}
            results["bag"] = bag_run(core, recorder, args.bag_seconds, out)
        finally:
            codes = {name: node.stop() for name, node in nodes.items()}
            for name, node in nodes.items():
                tail = [
                    line
                    for line in node.output().splitlines()
                    if "published" in line or "estimated" in line or "behind" in line
                ]
                print(f"{name} (exit {codes[name]}): " + " | ".join(tail[-3:]))
            recorder.close()
    results["load_after"] = load()
    print(f"\n{load()}; figures in {out}")
    save_json(args.json, results)


if __name__ == "__main__":
    main()
