"""The ROS bridge live: rates, losses, estimator coverage and latency, accuracy, rosbag.

    .venv-ros/bin/python benchmarks/bench_ros.py [--seconds 30] [--bag-seconds 5]
        [--follow-seconds 30] [--out DIR] [--json F]

Needs Debian's ROS 1 and the ROS venv (``make ros-setup``). Starts its own roscore on
loopback, ``armvision ros world`` and ``armvision ros estimate`` as processes, and a
recorder node in this process, then:

1. drives the arm on task 2.1's trajectory from a coursework-style command publisher
   (30 Hz on the four joint command topics) for ``--seconds`` and measures: both
   cameras' frame rate and lost frames, the joint-state rate, the fraction of image
   pairs the estimator published for, image-to-estimate latency, and the estimated
   joints against /robot/joint_states (the world's truth, as in the original);
2. records ``--bag-seconds`` of every topic with ``rosbag record`` and reads the bag back:
   its message counts against what the recorder received over the same stamps;
3. starts world, estimator and ``armvision ros follow`` afresh and scores the follower
   over [5, ``--follow-seconds``] s as task 3.2 is (true EE-to-sphere distance, and its
   excess over the reach bound); then the same with ``--avoid-box`` (task 4.2, with the
   clearance to the box).

Figures (PNG) go to ``--out``. Real-time figures depend on the machine's load: the
script prints the load average before and after.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
# The live-ROS harness (a private master, node processes, a recorder) is the ROS tests'.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "ros"))

from _table import machine, print_table, save_json  # noqa: E402
from ros_live import (  # noqa: E402
    Driver,
    NodeProcess,
    Recorder,
    Roscore,
    follow_metrics,
    measure,
    wait_until,
)

from armvision.report.plots import OURS, joint_plot, line_plot, xyz_plot  # noqa: E402
from armvision.ros.interface import (  # noqa: E402
    BOX_TOPIC,
    CAMERA_TOPICS,
    ESTIMATED_JOINT_STATE_TOPIC,
    JOINT_STATE_TOPIC,
    TARGET_TOPIC,
    TRUE_BOX_TOPIC,
    TRUE_TARGET_TOPIC,
)
from armvision.sim.trajectories import task21  # noqa: E402


def load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def start_nodes(
    core: Roscore, recorder: Recorder, logs: Path, commands: list[list[str]]
) -> dict[str, NodeProcess]:
    nodes = {
        " ".join(args): NodeProcess(args, core.env, logs / f"{'_'.join(args)}.log")
        for args in commands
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


def cpu_now(nodes: dict[str, NodeProcess]) -> dict[str, float]:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    here = usage.ru_utime + usage.ru_stime
    return {**{name: node.cpu_seconds() for name, node in nodes.items()}, "recorder": here}


def estimation_run(
    recorder: Recorder, nodes: dict[str, NodeProcess], seconds: float, out: Path
) -> dict:
    start = recorder.snapshot()[CAMERA_TOPICS[0]].stamp[-1] + 0.5
    frames0, cpu0 = recorder.counts()[CAMERA_TOPICS[0]], cpu_now(nodes)
    driver = Driver(task21).start()
    time.sleep(seconds + 1.0)
    driver.stop()
    frames, cpu1 = recorder.counts()[CAMERA_TOPICS[0]] - frames0, cpu_now(nodes)
    time.sleep(0.5)
    series = recorder.snapshot()
    m = measure(series, start, start + seconds)
    summary = m.summary()
    # CPU each process needs per camera frame (pair): what real time asks of the machine.
    cpu_ms = {name: 1e3 * (cpu1[name] - cpu0[name]) / frames for name in cpu0}
    summary["cpu_ms_per_frame"] = cpu_ms
    print_table(
        "CPU time per camera frame pair (ms; 33.3 ms of one core = one core at 30 Hz)",
        ["process", "CPU ms per frame", "share of one core at 30 Hz (%)"],
        [[name, ms, 100 * ms * 30 / 1e3] for name, ms in cpu_ms.items()]
        + [["all", sum(cpu_ms.values()), 100 * sum(cpu_ms.values()) * 30 / 1e3]],
    )

    print_table(
        f"Live run, {seconds:g} s, task 2.1 trajectory ({load()})",
        ["figure", "camera 1", "camera 2", "target"],
        [
            ["frame rate (Hz)", m.camera_rate[0], m.camera_rate[1], "30"],
            ["lost frames", m.lost_frames[0], m.lost_frames[1], "0"],
            ["world behind the wall clock (s)", m.world_behind_s, "", "0"],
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
        stdout=subprocess.DEVNULL,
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


def follow_run(
    core: Roscore, recorder: Recorder, logs: Path, seconds: float, avoid: bool, out: Path
) -> dict:
    """World, estimator and follower started afresh (arm upright, sphere at S(0))."""
    recorder.clear()
    follow = ["follow", "--avoid-box"] if avoid else ["follow"]
    nodes = start_nodes(core, recorder, logs, [["world"], ["estimate"], follow])
    frames = round(30 * seconds)
    try:
        # Frames of the world's time: it slows down on a busy machine rather than skip.
        wait_until(
            lambda: recorder.counts()[CAMERA_TOPICS[0]] >= frames, 3 * seconds + 60, "the run"
        )
        series = recorder.snapshot()
    finally:
        stop_nodes(nodes)
    stamps = series[CAMERA_TOPICS[0]].stamp
    t0 = stamps[0]
    m = follow_metrics(series, stamps[150], stamps[frames - 1])
    live = measure(series, stamps[150], stamps[frames - 1])
    summary = {**m.summary(), "live": live.summary()}
    name = "4.2 (--avoid-box)" if avoid else "3.2"
    ex = summary["excess_m"]
    d = summary["distance_m"]
    print_table(
        f"armvision ros follow{' --avoid-box' if avoid else ''}: task {name} live, "
        f"[5, {seconds:g}] s ({load()})",
        ["figure", "value", "target"],
        [
            ["EE-to-sphere distance RMS / max (m)", f"{d['rms']:.3f} / {d['max']:.3f}", ""],
            ["reach bound max (m)", summary["reach_bound_m"]["max"], ""],
            [
                "distance beyond the reach bound RMS / max (m)",
                f"{ex['rms']:.3f} / {ex['max']:.3f}",
                "<= 0.10 / <= 0.25",
            ],
            [
                "min clearance to the box (m)",
                summary["min_clearance_m"],
                ">= 0.25" if avoid else "",
            ],
            [
                "camera rate (Hz), lost frames, world behind (s)",
                f"{live.camera_rate[0]:.2f}, {live.lost_frames[0]}, {live.world_behind_s:.2f}",
                "30, 0, 0",
            ],
        ],
    )
    t = m.t - t0
    tag = "42" if avoid else "32"
    for k, axis in enumerate("xyz"):
        series_xyz = {
            "sphere (true)": (m.target[:, k], {"color": "#222222", "lw": 2.2, "alpha": 0.45}),
            "EE (true)": (m.ee[:, k], {"color": OURS, "lw": 1.1}),
        }
        if avoid:
            series_xyz["box (true)"] = (m.box[:, k], {"color": "#6d4c41", "lw": 1.4, "ls": "-."})
        xyz_plot(
            t,
            series_xyz,
            axis=axis,
            title=f"ROS live, task {name}: end effector and sphere, {axis}",
        ).savefig(out / f"ros_follow{tag}_{axis}.png")
    line_plot(
        t,
        {
            "EE to sphere (true)": (m.distance, {"color": OURS, "lw": 1.0}),
            "reach bound (least possible)": (
                m.reach_bound,
                {"color": "#888888", "lw": 2.0, "ls": "--"},
            ),
            "clearance to the box": (m.clearance, {"color": "#6d4c41", "lw": 1.0, "ls": "-."}),
        },
        ylabel="m",
        title=f"ROS live, task {name}: distance to the sphere, clearance to the box",
        hline=0.25 if avoid else None,
    ).savefig(out / f"ros_follow{tag}_distance.png")
    return summary


def stop_nodes(nodes: dict[str, NodeProcess]) -> None:
    codes = {name: node.stop() for name, node in nodes.items()}
    for name, node in nodes.items():
        tail = [
            line
            for line in node.output().splitlines()
            if any(w in line for w in ("published", "estimated", "commands in", "behind"))
        ]
        print(f"  {name} (exit {codes[name]}): " + " | ".join(tail[-2:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--bag-seconds", type=float, default=5.0)
    parser.add_argument(
        "--follow-seconds", type=float, default=30.0, help="each follower run (0: none)"
    )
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
        logs = Path(tmp)
        recorder = Recorder("bench_ros")
        nodes = start_nodes(core, recorder, logs, [["world"], ["estimate"]])
        try:
            results = {"estimation": estimation_run(recorder, nodes, args.seconds, out)}
            results["bag"] = bag_run(core, recorder, args.bag_seconds, out)
        finally:
            stop_nodes(nodes)
        if args.follow_seconds > 0:
            for avoid in (False, True):
                key = "follow_avoid_box" if avoid else "follow"
                results[key] = follow_run(core, recorder, logs, args.follow_seconds, avoid, out)
        recorder.close()
    results["load_after"] = load()
    print(f"\n{load()}; figures in {out}")
    save_json(args.json, results)


if __name__ == "__main__":
    main()
