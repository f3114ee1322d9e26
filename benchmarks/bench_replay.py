"""Replay throughput: camera pairs per second over a bag of raw images.

    python benchmarks/bench_replay.py [--seconds 5] [--repeat 2] [--jobs 1 2] [--trials 3]
        [--methods ours seed ours+seed] [--bag BAG] [--json F]

Records ``--seconds`` of task 3.2's armvision loop (every frame's images, raw bgr8, as
``armvision run --record --record-image-every 1`` writes them), writes that bag
``--repeat`` times end to end (stamps running on) so the replay is long enough to time,
then times ``armvision.replay.replay`` (reading, pairing, decoding, estimating; not
writing the results) for ``ours``, ``seed`` and both, with each ``--jobs`` (bags of fewer
than ``replay.PARALLEL_MIN_PAIRS`` pairs are replayed in one process whatever it says). Processes
beyond the first are started afresh (spawn), and that start-up is in the figure. The CPU
time per pair (every process's, start-up included) is printed beside, with the CPU time
per pair of the estimators alone (the same methods over the same pairs' images, already
decoded into memory, in this process: the baseline) and the difference, the overhead per
pair of reading, pairing, decoding, starting processes, warming up and joining spans.
Each is run ``--trials`` times: the best and the median rate are printed (the machine is
shared), and the load average at each row.

Issue 16's target: 150 pairs/s or more on 2 cores for raw images. The machine's load
average is printed before and after: the figures are wall time on a shared machine.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import machine, print_table, save_json  # noqa: E402
from rosbags.rosbag1 import Reader, Writer  # noqa: E402

from armvision import replay  # noqa: E402
from armvision.replay.bag import decode_image, read_pairs  # noqa: E402
from armvision.replay.estimating import _MethodRun  # noqa: E402

CAMERAS = ("/camera1/robot/image_raw", "/camera2/robot/image_raw")


def make_bag(folder: Path, seconds: float, repeat: int) -> tuple[Path, int]:
    """A bag of ``repeat`` copies of a recorded loop's camera images; its pair count."""
    # Imported here: the replay's other processes import this module again (spawn), and
    # the simulator is no part of what they cost.
    from armvision.tasks.base import TaskContext
    from armvision.tasks.closed_loop import run_loop

    source = folder / "loop.bag"
    run_loop(
        "ours",
        TaskContext(duration=seconds, options={"record": str(source), "record_image_every": 1}),
        record=True,
    )
    from rosbags.typesys import Stores, get_typestore

    types = get_typestore(Stores.ROS1_NOETIC)
    with Reader(source) as reader:
        cams = [c for c in reader.connections if c.topic in CAMERAS]
        messages = [
            (c.topic, c.msgtype, t, types.deserialize_ros1(raw, c.msgtype))
            for c, t, raw in reader.messages(connections=cams)
        ]
    span = max(t for _, _, t, _ in messages) + 33_333_333
    bag = folder / "replay.bag"
    with Writer(bag) as writer:
        connections: dict = {}
        for k in range(repeat):
            for topic, msgtype, t, message in messages:
                if topic not in connections:
                    connections[topic] = writer.add_connection(topic, msgtype, typestore=types)
                ns = t + k * span
                sec, nsec = divmod(ns, 1_000_000_000)
                message.header.stamp.sec, message.header.stamp.nanosec = sec, nsec
                writer.write(connections[topic], ns, types.serialize_ros1(message, msgtype))
    source.unlink()
    return bag, len(messages) // 2 * repeat


def _cpu_s() -> float:
    """CPU time of this process and of its finished child processes, s."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def estimators_alone(bag: Path, method_sets: list[tuple[str, ...]], trials: int) -> dict:
    """CPU ms per pair of each set of methods' estimators alone (best of ``trials``).

    The pairs' images are decoded and copied into memory first; each method steps over
    them in order with its own prior, as a 1-process replay does.
    """
    settings = replay.ReplaySettings()
    topics = replay.bag_topics(bag)
    pairs = [
        (pair, tuple(decode_image(m, t, "bench").copy() for t, m in pair.messages))
        for pair in read_pairs(bag, topics, settings)
    ]
    out = {}
    for names in method_sets:
        best = float("inf")
        for _ in range(trials):
            runs = [_MethodRun(replay.builtin_method(n, settings), settings) for n in names]
            start = time.process_time()
            for pair, images in pairs:
                for run in runs:
                    run.step(pair.index, images, pair.stamps_ns, None)  # type: ignore[arg-type]
            best = min(best, 1e3 * (time.process_time() - start) / len(pairs))
        out[names] = best
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="loop recorded, s")
    parser.add_argument("--repeat", type=int, default=2, help="copies of it in the bag")
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2], help="processes")
    parser.add_argument("--trials", type=int, default=3, help="runs of each (best, median)")
    parser.add_argument(
        "--methods",
        nargs="+",
        default=["ours", "seed", "ours+seed"],
        help="sets of methods timed (NAME or NAME+NAME)",
    )
    parser.add_argument("--bag", help="time this bag of raw images instead of recording one")
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args()

    print(f"machine: {machine()}, {os.cpu_count()} cores; load {os.getloadavg()}")
    rows, figures = [], {}
    with tempfile.TemporaryDirectory(prefix="bench-replay-") as tmp:
        if args.bag:
            bag = Path(args.bag)
            topics = replay.bag_topics(bag)
            pairs = sum(1 for _ in read_pairs(bag, topics, replay.ReplaySettings()))
        else:
            bag, pairs = make_bag(Path(tmp), args.seconds, args.repeat)
        size_mb = bag.stat().st_size / 1e6
        print(f"bag: {pairs} raw bgr8 pairs, {size_mb:.0f} MB")
        settings = replay.ReplaySettings()
        method_sets = [tuple(m.split("+")) for m in args.methods]
        alone = estimators_alone(bag, method_sets, args.trials)
        for names in method_sets:
            methods = [replay.builtin_method(n, settings) for n in names]
            for jobs in args.jobs:
                walls, cpus = [], []
                for _ in range(args.trials):
                    cpu0 = _cpu_s()
                    start = time.perf_counter()
                    result = replay.replay(bag, methods, settings, jobs=jobs)
                    walls.append(time.perf_counter() - start)
                    cpus.append(1e3 * (_cpu_s() - cpu0) / pairs)
                    assert len(result.t) == pairs
                best = min(range(args.trials), key=lambda k: walls[k])
                label = "+".join(names)
                rates = sorted(pairs / w for w in walls)
                load = os.getloadavg()[0]
                overhead = min(cpus) - alone[names]
                rows.append(
                    [
                        label,
                        jobs,
                        pairs,
                        rates[-1],
                        statistics.median(rates),
                        cpus[best],
                        min(cpus),
                        alone[names],
                        overhead,
                        load,
                    ]
                )
                figures[f"{label}_jobs{jobs}"] = {
                    "pairs": pairs,
                    "wall_s": walls,
                    "best_pairs_per_s": rates[-1],
                    "median_pairs_per_s": statistics.median(rates),
                    "cpu_ms_per_pair": cpus,
                    "estimators_alone_cpu_ms_per_pair": alone[names],
                    "overhead_cpu_ms_per_pair": overhead,
                    "load_1min": load,
                }
    print_table(
        "Replay throughput (raw images; reading, pairing, decoding, estimating)",
        [
            "methods",
            "jobs",
            "pairs",
            "best pairs/s",
            "median pairs/s",
            "CPU ms/pair (best run)",
            "CPU ms/pair (least)",
            "estimators alone CPU ms/pair",
            "overhead CPU ms/pair",
            "load",
        ],
        rows,
    )
    print(f"\nload after: {os.getloadavg()}")
    save_json(args.json, {"machine": machine(), "figures": figures})


if __name__ == "__main__":
    main()
