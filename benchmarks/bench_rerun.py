"""What ``armvision run --rerun`` costs: wall and CPU time with and without it, file size.

    .venv/bin/python benchmarks/bench_rerun.py [--task 2.1] [--duration 60] [--repeat 2]
        [--rerun-image-every 2] [--json F]

Runs ``armvision run --tasks TASK --duration D --jobs 1 --quiet`` as a child process,
alternately without and with ``--rerun``, ``--repeat`` times each, and reports for each
way the best wall time and the best CPU time of the process (user + system, the SDK's
writer threads included), the overhead of recording in both, and the ``.rrd``'s size and
rows. Then the logger alone: as many frames of real images and estimates (with the
closed loop's extra entities: distance, reach bound, clearance) logged in this process,
its CPU time (the SDK's writer threads included) against the task's. The machine may be
shared: on a busy one the A/B difference is within the noise, the logger-alone figure
is the steadier; the load average before and after is printed beside the table.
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

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import machine, print_table, save_json

import armvision
from armvision.rerun_log import rows_per_entity


def load_average() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.1f} {five:.1f} {fifteen:.1f} (on {os.cpu_count()} cores)"


def run_once(args: argparse.Namespace, out: Path, rrd: Path | None) -> tuple[float, float]:
    """(wall s, CPU s) of one ``armvision run`` child process."""
    command = [
        sys.executable,
        "-m",
        "armvision",
        "run",
        "--tasks",
        args.task,
        "--duration",
        str(args.duration),
        "--jobs",
        "1",
        "--quiet",
        "--force",
        "--out",
        str(out),
    ]
    if rrd is not None:
        command += ["--rerun", str(rrd), "--rerun-image-every", str(args.rerun_image_every)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def isolated(args: argparse.Namespace, frames: int) -> dict[str, float]:
    """The logger alone: ``frames`` frames of real images and estimates, CPU and wall s.

    60 distinct frames of the task's world (rendered and estimated here first, not
    timed) are logged over and over with the time moving on, as a run would log them.
    The process's CPU time includes the SDK's own writer threads.
    """
    from armvision.rerun_log import RerunLogger
    from armvision.sim import World
    from armvision.sim.trajectories import task21
    from armvision.vision.methods import Vision

    vision = Vision.of("ours")
    inputs = []
    with World("colour", targets=True) as world:
        joint = found = None
        for i in range(60):
            world.set_joint_command(task21((i + 1) / 30))
            world.step(1 / 30)
            images = world.render()
            frames_ = vision.frames(*images)
            joint = vision.estimate_joints(frames_, joint)
            found = vision.estimate_targets(frames_, found)
            inputs.append((images, joint, found, world.truth()))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "isolated.rrd"
        cpu0, wall0 = time.process_time(), time.perf_counter()
        with RerunLogger(
            path, image_every=args.rerun_image_every, chase=True, clearance=True
        ) as log:
            for i in range(frames):
                images, joint, found, truth = inputs[i % len(inputs)]
                log.frame(
                    (i + 1) / 30,
                    images=images,
                    joint=joint,
                    targets=found,
                    q_true=truth.q,
                    target_true_base=truth.target_base,
                    box_true_base=truth.box_base,
                    goal_base=truth.target_base,
                    clearance_estimated_m=1.0,
                )
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        size = path.stat().st_size / 1e6
    return {"cpu_s": cpu, "wall_s": wall, "mb": size}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="2.1")
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--rerun-image-every", type=int, default=2)
    parser.add_argument("--json", default=None)
    parser.add_argument(
        "--alone-only", action="store_true", help="only the logger-alone measurement"
    )
    args = parser.parse_args()

    print(machine(), f"armvision {armvision.__version__}")
    load_before = load_average()
    print(f"load average before: {load_before}")
    frames = int(round(args.duration * 30))
    if args.alone_only:
        alone = isolated(args, frames)
        print(
            f"the logger alone, {frames} frames (images every {args.rerun_image_every}): "
            f"CPU {alone['cpu_s']:.1f} s, wall {alone['wall_s']:.1f} s, "
            f"{1e3 * alone['cpu_s'] / frames:.2f} ms CPU per frame; file {alone['mb']:.1f} MB"
        )
        print(f"load average after: {load_average()}")
        return
    times: dict[str, list[tuple[float, float]]] = {"without": [], "with": []}
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "run.rrd"
        for k in range(args.repeat):
            for way in ("without", "with"):
                wall, cpu = run_once(args, Path(tmp) / f"out_{way}", rrd if way == "with" else None)
                times[way].append((wall, cpu))
                print(f"  run {k + 1} {way:<7} --rerun: wall {wall:6.1f} s, CPU {cpu:6.1f} s")
        size_mb = rrd.stat().st_size / 1e6
        rows = rows_per_entity(rrd)
    alone = isolated(args, int(round(args.duration * 30)))
    load_after = load_average()
    best = {way: (min(w for w, _ in v), min(c for _, c in v)) for way, v in times.items()}
    overhead_wall = 100 * (best["with"][0] / best["without"][0] - 1)
    overhead_cpu = 100 * (best["with"][1] / best["without"][1] - 1)
    print_table(
        f"armvision run --tasks {args.task} --duration {args.duration:g}, best of {args.repeat}",
        ["", "wall s", "CPU s"],
        [
            ["without --rerun", f"{best['without'][0]:.1f}", f"{best['without'][1]:.1f}"],
            ["with --rerun", f"{best['with'][0]:.1f}", f"{best['with'][1]:.1f}"],
            ["overhead", f"{overhead_wall:+.1f} %", f"{overhead_cpu:+.1f} %"],
        ],
    )
    print(
        f"\n.rrd: {size_mb:.1f} MB, {len(rows)} entities on sim_time, "
        f"{min(rows.values())}-{max(rows.values())} rows each ({frames} frames; images "
        f"every {args.rerun_image_every})"
    )
    share = 100 * alone["cpu_s"] / best["without"][1]
    print(
        f"the logger alone, {frames} frames of the 3.2/4.2 loop's entities (images every "
        f"{args.rerun_image_every}): CPU {alone['cpu_s']:.1f} s, wall {alone['wall_s']:.1f} s, "
        f"{1e3 * alone['cpu_s'] / frames:.2f} ms CPU per frame = {share:.1f} % of the task's "
        f"CPU time without --rerun; file {alone['mb']:.1f} MB"
    )
    print(f"load average after: {load_after}")
    save_json(
        args.json,
        {
            "task": args.task,
            "duration_s": args.duration,
            "runs": times,
            "best_wall_s": {k: v[0] for k, v in best.items()},
            "best_cpu_s": {k: v[1] for k, v in best.items()},
            "overhead_wall_percent": overhead_wall,
            "overhead_cpu_percent": overhead_cpu,
            "rrd_mb": size_mb,
            "rows": rows,
            "logger_alone": alone,
            "logger_alone_percent_of_task_cpu": share,
            "load_before": load_before,
            "load_after": load_after,
        },
    )


if __name__ == "__main__":
    main()
