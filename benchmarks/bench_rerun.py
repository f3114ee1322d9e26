"""What ``armvision run --rerun`` costs: wall and CPU time with and without it, file size.

    .venv/bin/python benchmarks/bench_rerun.py [--task 2.1] [--duration 60] [--repeat 2]
        [--rerun-image-every 2] [--json F]

Runs ``armvision run --tasks TASK --duration D --jobs 1 --quiet`` as a child process,
alternately without and with ``--rerun``, ``--repeat`` times each, and reports for each
way the best wall time and the best CPU time of the process (user + system, the SDK's
writer threads included), the overhead of recording in both, and the ``.rrd``'s size and
rows. The machine may be shared: CPU time is the steadier figure; the load average
before and after is printed beside the table.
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="2.1")
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--rerun-image-every", type=int, default=2)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()

    print(machine())
    load_before = load_average()
    print(f"load average before: {load_before}")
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
    load_after = load_average()
    best = {way: (min(w for w, _ in v), min(c for _, c in v)) for way, v in times.items()}
    overhead_wall = 100 * (best["with"][0] / best["without"][0] - 1)
    overhead_cpu = 100 * (best["with"][1] / best["without"][1] - 1)
    frames = int(round(args.duration * 30))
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
            "load_before": load_before,
            "load_after": load_after,
        },
    )


if __name__ == "__main__":
    main()
