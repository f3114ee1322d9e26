"""armvision sweep on Ray: speed-up of 2 workers over 1, scheduler overhead per unit, bytes.

    python benchmarks/bench_sweep.py [--task 2.1] [--duration 60] [--units 4]
                                     [--tiny 20] [--json F]

Figures asked by the sweep issue:
- speed-up: the same sweep of ``--units`` units (``--task`` at ``--duration`` simulated
  seconds: about a minute of CPU each at 60 s) with Ray on 1 CPU, then on 2; speed-up =
  wall(1) / wall(2), Ray's start excluded (``ray_start_s`` in summary.json); and the busy
  workers, units x mean unit time / wall, which the machine's other load moves less;
- overhead per unit: ``--tiny`` units of task 3.1 (the excerpt's FK table, well under a
  second) on 1 CPU: (wall - Ray's start - the units' own time) / units;
- data per unit: the result each unit sends back (its metrics as JSON), and its arguments.

Each sweep runs as ``armvision sweep`` in a fresh process into a temporary folder. The
machine is shared: note the load average printed with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import machine, print_table, save_json  # noqa: E402


def sweep(out: Path, *args: str) -> dict:
    command = [sys.executable, "-m", "armvision.cli", "sweep", "--quiet", "--out", str(out)]
    start = time.perf_counter()
    subprocess.run([*command, *args], check=True)
    summary = json.loads((out / "summary.json").read_text())
    summary["process_s"] = time.perf_counter() - start
    return summary


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="2.1")
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--units", type=int, default=4)
    parser.add_argument("--tiny", type=int, default=20)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    figures: dict = {"machine": machine(), "cores": os.cpu_count(), "load_before": load()}
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as temp:
        common = ["--tasks", args.task, "--seeds", str(args.units)]
        common += ["--duration", f"{args.duration:g}"]
        walls = {}
        for cpus in (1, 2):
            s = sweep(Path(temp) / f"cpu{cpus}", *common, "--cpus", str(cpus))
            walls[cpus] = s["wall_time_s"] - s["ray_start_s"]
            unit = s["unit_seconds"]["mean"]
            rows.append(
                [
                    f"{args.units} x {args.task} ({args.duration:g} s)",
                    cpus,
                    f"{walls[cpus]:.1f}",
                    f"{unit:.1f}",
                    f"{s['ray_start_s']:.1f}",
                ]
            )
            figures[f"cpus_{cpus}"] = {
                "wall_s": walls[cpus],
                "unit_s_mean": unit,
                "ray_start_s": s["ray_start_s"],
                "load_after": load(),
            }
            # Unit time kept busy per wall second: how many workers were at work on
            # average, a figure the machine's other load changes far less than the walls.
            figures[f"cpus_{cpus}"]["busy_workers"] = args.units * unit / walls[cpus]
        speedup = walls[1] / walls[2]
        results_bytes = s["result_bytes_per_unit"]
        figures["speedup_2_over_1"] = speedup
        tiny = sweep(
            Path(temp) / "tiny", "--tasks", "3.1", "--seeds", str(args.tiny), "--cpus", "1"
        )
        busy = tiny["unit_seconds"]["total"]
        overhead = (tiny["wall_time_s"] - tiny["ray_start_s"] - busy) / args.tiny
        argument_bytes = len(pickle.dumps(("2.1", 19, "clean", 60.0, {"configs": "random:10"})))
        figures.update(
            {
                "tiny_units": args.tiny,
                "tiny_unit_s_mean": tiny["unit_seconds"]["mean"],
                "overhead_per_unit_s": overhead,
                "ray_start_s": tiny["ray_start_s"],
                "result_bytes_per_unit": {
                    args.task: results_bytes,
                    "3.1": tiny["result_bytes_per_unit"],
                },
                "argument_bytes_per_unit": argument_bytes,
                "load_after": load(),
            }
        )
    print(f"machine: {figures['machine']}, {figures['cores']} cores")
    print(f"load average before: {figures['load_before']}; after: {figures['load_after']}")
    print_table(
        "Sweep wall time with Ray on 1 and 2 CPUs (Ray's start excluded)",
        ["sweep", "CPUs", "wall (s)", "unit mean (s)", "Ray start (s)"],
        rows,
    )
    print(f"speed-up, 2 CPUs over 1: {speedup:.2f}x")
    workers = [figures[f"cpus_{c}"]["busy_workers"] for c in (1, 2)]
    print(f"unit time kept busy per wall second: {workers[0]:.2f} of 1, {workers[1]:.2f} of 2")
    print(
        f"scheduler overhead per unit ({args.tiny} units of 3.1 on 1 CPU, "
        f"{figures['tiny_unit_s_mean']:.2f} s each): {1e3 * overhead:.0f} ms"
    )
    sizes = figures["result_bytes_per_unit"]
    print(
        f"data per unit: result {sizes[args.task]} B ({args.task}), {sizes['3.1']} B (3.1); "
        f"arguments {argument_bytes} B"
    )
    save_json(args.json, figures)


if __name__ == "__main__":
    main()
