"""Run coursework tasks and write their results, all or nothing.

``run(["2.1", "4.1"], "results")`` runs each task, prints its time, and only when every
task has finished writes, for each, ``results/<task>/`` (``metrics.json``,
``series.csv``, the plots) plus ``results/summary.json``. Files go in under temporary
names and are renamed at the end, so an error or Ctrl-C leaves the folder as it was.

One run at a time writes into a folder (a lock on it; a second gets a one-line error).
A run killed outright (SIGKILL) may leave temporary files; the next run into the folder
removes them, and a rerun removes what the previous report had that the new one has not
(the folders of tasks it does not run, its animation).
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import functools
import io
import multiprocessing as mp
import os
import re
import signal
import stat
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from armvision import __version__
from armvision.io import AtomicWriter, InputError, check_writable_dir
from armvision.plugins import DEFAULT_TIMEOUT_S, Method
from armvision.report.page import html_page, markdown
from armvision.report.tables import TaskPage
from armvision.rerun_log import check_rrd_path, require_rerun
from armvision.tasks.base import Progress, TaskContext, TaskResult
from armvision.tasks.closed_loop import ClosedLoops
from armvision.tasks.fk_table import run_fk_table
from armvision.tasks.follow_tasks import TASK32, TASK42, FollowTask
from armvision.tasks.joint_state import TASK21, TASK41, TASK43
from armvision.tasks.robustness import TASK_ROBUSTNESS
from armvision.tasks.target_task import TASK22

#: Every task of the coursework, in the order the report shows them.
ALL_TASKS = ("2.1", "2.2", "3.1", "3.2", "4.1", "4.2", "4.3")

#: The tasks armvision can run now (beyond the coursework's, runnable by name only:
#: ``robustness``, the corruption benchmark, not part of ``all``).
TASKS: dict[str, Callable[[TaskContext], TaskResult]] = {
    "2.1": TASK21,
    "2.2": TASK22,
    "3.1": run_fk_table,
    "3.2": TASK32,
    "4.1": TASK41,
    "4.2": TASK42,
    "4.3": TASK43,
    "robustness": TASK_ROBUSTNESS,
}

#: A file that marks a folder as an armvision report (safe to overwrite).
MARKER = ".armvision-report"
#: The report's own files at the top of the folder (beside the task folders and MARKER).
REPORT_FILES = ("summary.json", "annotated.gif", "report.md", "report.html")
#: Temporary files of ours (AtomicWriter's ``.<name>.<8 random>.tmp``, the writability
#: probe) that a run killed outright leaves behind.
_LEFTOVER = re.compile(r"^\..+\.[a-z0-9_]{8}\.tmp$|^\.armvision-probe-[a-z0-9_]{8}$")
#: The shortest ``--duration``: 3 frames at 30 Hz (a closed loop scores the frames after
#: its first second, or after half the run when shorter).
MIN_DURATION_S = 0.1


def check_duration(duration: float) -> None:
    """Refuse a ``--duration`` shorter than :data:`MIN_DURATION_S` (or not finite)."""
    if not np.isfinite(duration) or duration < MIN_DURATION_S - 1e-9:
        raise InputError(
            f"--duration must be at least {MIN_DURATION_S:g} s (3 frames at 30 Hz), "
            f"got {duration:g}"
        )


def parse_tasks(text: str | Sequence[str] | None) -> list[str]:
    """Task names from ``"2.1,4.1"`` (or a list); all runnable tasks when None or "all".

    Raises
    ------
    InputError
        A name that is not a task, or one not runnable yet.
    """
    if text is None or text == "all" or text == ["all"]:
        return [t for t in ALL_TASKS if t in TASKS]
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text)]
    names = [n for n in names if n]
    if not names:
        raise InputError("--tasks is empty: give task names such as 2.1,4.1 (or all)")
    for name in names:
        if name not in ALL_TASKS and name not in TASKS:
            raise InputError(
                f"unknown task {name!r}: the tasks are {', '.join(ALL_TASKS)} (or all), "
                f"and {', '.join(t for t in TASKS if t not in ALL_TASKS)}"
            )
        if name not in TASKS:
            raise InputError(f"task {name} is not implemented yet; available: {', '.join(TASKS)}")
    return list(dict.fromkeys(names))


def leftovers(out: Path) -> list[Path]:
    """Our temporary files in ``out`` and its task folders (a killed run's), if any."""
    if not out.is_dir():
        return []
    found = [*out.glob(".*"), *out.glob("*/.*")]
    return sorted(p for p in found if _LEFTOVER.match(p.name) and p.is_file())


def _only_leftovers(entry: Path, left: set[Path]) -> bool:
    if entry.is_dir() and not entry.is_symlink():
        return all(_only_leftovers(sub, left) for sub in entry.iterdir())
    return entry in left


def check_out(out: str | Path, force: bool) -> Path:
    """Refuse an output folder that holds files other than a previous report.

    Temporary files a killed run of ours left (:func:`leftovers`) do not count.
    """
    out = check_writable_dir(out)
    left = set(leftovers(out))
    others = [e for e in out.iterdir() if not _only_leftovers(e, left)] if out.is_dir() else []
    if others and not (out / MARKER).exists() and not force:
        raise InputError(
            f"{out} already holds files that are not an armvision report: choose another "
            f"--out, or add --force to write into it anyway"
        )
    return out


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold ``out`` (created if need be) for one run; another gets :class:`InputError`.

    The lock is the kernel's (``flock`` on the folder), so it ends with the process, a
    killed one too. A folder this created and left empty is removed again.
    """
    try:
        out.mkdir(parents=True)
        created = True
    except FileExistsError:
        created = False
    except OSError as error:
        raise InputError(f"cannot create {out}: {error.strerror} (choose another --out)") from None
    fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(
                f"another armvision run is writing to {out}: wait for it to finish, or "
                f"choose another --out"
            ) from None
        try:
            yield
        finally:
            if created:
                with contextlib.suppress(OSError):
                    out.rmdir()  # only if still empty
    finally:
        os.close(fd)


def clean_leftovers(out: Path) -> None:
    """Delete a killed run's temporary files (call only while holding :func:`locked`)."""
    for path in leftovers(out):
        path.unlink(missing_ok=True)
    for task_dir in out.iterdir() if out.is_dir() else []:
        if task_dir.is_dir() and task_dir.name in ALL_TASKS and not any(task_dir.iterdir()):
            task_dir.rmdir()


@dataclass(frozen=True)
class RunOutcome:
    """What a run produced: the results, their wall times, and where they went."""

    results: list[TaskResult]
    seconds: dict[str, float]
    out: Path


def _run_one(name: str, ctx: TaskContext, loops: ClosedLoops) -> tuple[TaskResult, float]:
    """Run one task; the closed-loop tasks draw on ``loops``, this process's loops."""
    start = time.perf_counter()
    task = TASKS[name]
    result = task(ctx, loops) if isinstance(task, FollowTask) else task(ctx)
    return result.render_figures(), time.perf_counter() - start


def _run_group(
    names: list[str], contexts: dict[str, TaskContext]
) -> list[tuple[str, TaskResult, float]]:
    """Run tasks one after another in this process, sharing their work."""
    loops = ClosedLoops()
    out = []
    for name in names:
        result, seconds = _run_one(name, contexts[name], loops)
        out.append((name, result, seconds))
    return out


#: Tasks that share work (3.2's closed loops are 4.2's without the box term and its
#: seed baseline): they run in one process, in this order.
SHARED_WORK = (("3.2", "4.2"),)


def _groups(names: Sequence[str]) -> list[list[str]]:
    """``names`` split into the groups that run in one process each."""
    groups, placed = [], set()
    for together in SHARED_WORK:
        members = [n for n in together if n in names]
        if len(members) > 1:
            groups.append(members)
            placed.update(members)
    return groups + [[n] for n in names if n not in placed]


def _ignore_interrupts() -> None:
    # Workers leave Ctrl-C to the parent, which stops them; no tracebacks from each.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


#: Rough relative cost of each task (for scheduling the longest first).
COST = {"4.2": 3.0, "3.2": 2.0, "2.2": 1.0, "2.1": 1.0, "4.1": 1.0, "4.3": 1.0, "3.1": 0.1}
COST["robustness"] = 6.0
#: Which task ``--record`` records, in order of preference (the first one in the run).
RECORD_PREFERENCE = ("3.2", "4.2", "4.1", "2.1", "4.3", "2.2")


def check_record_path(path: str | Path) -> Path:
    """Refuse a ``--record`` path that is not a writable ``.bag`` file name."""
    path = Path(path)
    if path.suffix != ".bag":
        raise InputError(f"--record {path}: give a file name ending in .bag (a ROS 1 bag)")
    if path.is_dir():
        raise InputError(f"--record {path}: is a folder; give a file name ending in .bag")
    parent = path.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise InputError(f"--record {path}: {parent} is not a writable folder")
    if path.exists():
        try:
            path.open("ab").close()  # writes nothing; fails on a protected file
        except OSError as error:
            raise InputError(
                f"--record {path}: cannot replace it ({error.strerror}); choose another "
                f"file name, or remove it"
            ) from None
        # In a sticky folder (/tmp), only the owner of a file may replace it.
        owner, euid = path.stat().st_uid, os.geteuid()
        if parent.stat().st_mode & stat.S_ISVTX and euid not in (0, owner, parent.stat().st_uid):
            raise InputError(
                f"--record {path}: belongs to another user in a sticky folder, so it cannot "
                f"be replaced; choose another file name"
            )
    return path


@dataclass(frozen=True)
class _Recording:
    """A file one task of the run writes beside the report (``--record``, ``--rerun``).

    It is written under ``temp`` and put in place at the end, before the report.
    """

    flag: str
    task: str
    final: Path
    temp: Path

    @classmethod
    def of(cls, flag: str, final: Path, names: Sequence[str]) -> _Recording:
        """The recording of ``final`` by the task :func:`recorded_task` picks of ``names``."""
        task = recorded_task(names)
        if task is None:
            raise InputError(
                f"{flag}: none of the tasks {', '.join(names)} runs the cameras in time; "
                f"add one of {', '.join(RECORD_PREFERENCE)}"
            )
        return cls(flag, task, final, final.with_name(f".{final.name}.{os.getpid()}.tmp"))

    def put_in_place(self) -> None:
        """Rename the finished file to its final name; InputError when that fails."""
        try:
            os.replace(self.temp, self.final)
        except OSError as error:
            raise InputError(
                f"{self.flag} {self.final}: cannot be written ({error.strerror}); "
                f"nothing was written, choose another file name"
            ) from None


def recorded_task(names: Sequence[str]) -> str | None:
    """The task of ``names`` that ``--record`` records (None if none can)."""
    for name in RECORD_PREFERENCE:
        if name in names and getattr(TASKS[name], "records", False):
            return name
    return None


def run(
    tasks: Sequence[str],
    out: str | Path,
    *,
    duration: float = 60.0,
    seed: int = 0,
    force: bool = False,
    jobs: int | None = None,
    options: dict[str, Any] | None = None,
    record: str | Path | None = None,
    record_image_every: int = 6,
    rerun: str | Path | None = None,
    rerun_image_every: int = 2,
    methods: Sequence[Method] = (),
    method_timeout: float = DEFAULT_TIMEOUT_S,
    stream: TextIO | None = sys.stderr,
) -> RunOutcome:
    """Run ``tasks`` and write their results into ``out`` (see the module docstring).

    Parameters
    ----------
    tasks : sequence of str
        Task names, e.g. ``["2.1", "4.1"]``.
    out : path
    duration : float
        Simulated seconds per timed task (> 0).
    seed : int
        Seeds the run's randomness (random configurations and placements); every task
        gets the same seed, so a task's results do not depend on which others run.
    force : bool
        Write into a folder that holds other files.
    jobs : int, optional
        Tasks run at once in separate processes (default: one per CPU core, at most 2).
        Results do not depend on it.
    options : dict
        Task-specific settings (see :class:`~armvision.tasks.base.TaskContext`).
    record : path, optional
        Write a ROS 1 bag of one task (see :func:`recorded_task`) under the original
        topic names (:mod:`armvision.record`).
    record_image_every : int
        Keep the camera images of every n-th frame in the bag (default 6: 5 Hz, about
        1.2 GB per minute; 1 keeps all 30 Hz).
    rerun : path, optional
        Write a Rerun recording (``.rrd``) of the same task (:mod:`armvision.rerun_log`;
        needs ``armvision[rerun]``).
    rerun_image_every : int
        Log the camera images of every n-th frame (default 2: 15 Hz, about 30 MB per
        minute); everything else is logged every frame.
    methods : sequence of Method
        Plug-in methods (``--method``, :func:`armvision.plugins.methods_from_args`), each
        run beside ours and the seed's on the tasks it fits.
    method_timeout : float
        The longest one call of a plug-in may take, s (> 0); a longer one is a failure.
    stream : text stream or None
        Where progress bars and times go; None for silence.
    """
    wall_start = time.perf_counter()
    names = parse_tasks(list(tasks))
    check_duration(duration)
    if seed < 0:
        raise InputError(f"--seed must be an integer >= 0, got {seed}")
    out_dir = check_out(out, force)
    if jobs is not None and jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {jobs}")
    jobs = min(jobs or min(os.cpu_count() or 1, 2), len(names))
    bag = None
    if record is not None:
        path = check_record_path(record)
        if record_image_every < 1:
            raise InputError(f"--record-image-every must be >= 1, got {record_image_every}")
        bag = _Recording.of("--record", path, names)
    recording = None
    if rerun is not None:
        path = check_rrd_path(rerun)
        if rerun_image_every < 1:
            raise InputError(f"--rerun-image-every must be >= 1, got {rerun_image_every}")
        require_rerun()
        recording = _Recording.of("--rerun", path, names)
    if not method_timeout > 0 or not np.isfinite(method_timeout):
        raise InputError(
            f"--method-timeout must be a number of seconds > 0, got {method_timeout:g}"
        )
    methods = tuple(methods)
    for method in methods:
        if stream is not None and not set(method.tasks()) & set(names):
            stream.write(
                f"armvision: warning: --method {method.name} fits none of the tasks of this "
                f"run (it runs on {', '.join(method.tasks())})\n"
            )
    plugin_options = (
        {"methods": methods, "method_timeout_s": float(method_timeout)} if methods else {}
    )

    def options_for(name: str) -> dict[str, Any]:
        extra: dict[str, Any] = {}
        if bag is not None and name == bag.task:
            extra = {"record": str(bag.temp), "record_image_every": record_image_every}
        if recording is not None and name == recording.task:
            extra |= {"rerun": str(recording.temp), "rerun_image_every": rerun_image_every}
        return {**(options or {}), **plugin_options, **extra}

    contexts = {
        name: TaskContext(
            duration=duration,
            seed=seed,
            rng=np.random.default_rng(seed),
            progress=functools.partial(
                _progress,
                enabled=stream is not None,
                # A stream cannot go to another process: workers use their stderr.
                stream=stream if jobs == 1 else None,
                in_place=jobs == 1,
            ),
            options=options_for(name),
        )
        for name in names
    }
    done: dict[str, tuple[TaskResult, float]] = {}

    def report(name: str) -> None:
        if stream is not None:
            stream.write(f"  {name:<5} done in {done[name][1]:.1f} s\n")
            stream.flush()

    with locked(out_dir):
        clean_leftovers(out_dir)
        try:
            if bag is not None:
                _probe(bag.temp, f"--record {bag.final}")
            _run_all(names, contexts, jobs, done, report)
            results = [done[n][0] for n in names]
            seconds = {n: done[n][1] for n in names}
            # The recordings first: if one cannot be put in place, the report is not
            # written either.
            for output in (bag, recording):
                if output is not None:
                    output.put_in_place()
            write(results, seconds, out_dir, contexts[names[0]])
            if bag is not None and stream is not None:
                stream.write(f"  recorded task {bag.task} to {bag.final}\n")
            if recording is not None and stream is not None:
                stream.write(
                    f"  Rerun recording of task {recording.task} in {recording.final} "
                    f"(open it with: rerun {recording.final})\n"
                )
        finally:
            for output in (bag, recording):
                if output is not None:
                    output.temp.unlink(missing_ok=True)
    if stream is not None:
        wall = time.perf_counter() - wall_start
        stream.write(f"  all done in {wall:.1f} s (jobs={jobs}); results in {out_dir}\n")
    return RunOutcome(results, seconds, out_dir)


def _probe(path: Path, what: str) -> None:
    """Create ``path`` (empty) now, so a folder that refuses files fails before the run."""
    try:
        path.touch()
    except OSError as error:
        raise InputError(
            f"{what}: cannot write in {path.parent} ({error.strerror}); choose another place"
        ) from None


def _run_all(
    names: list[str],
    contexts: dict[str, TaskContext],
    jobs: int,
    done: dict[str, tuple[TaskResult, float]],
    report: Callable[[str], None],
) -> None:
    """Run every task, in this process or ``jobs`` worker processes, into ``done``."""
    if jobs == 1:
        loops = ClosedLoops()
        for name in names:
            done[name] = _run_one(name, contexts[name], loops)
            report(name)
        return
    groups = sorted(_groups(names), key=lambda g: -sum(COST.get(n, 1.0) for n in g))
    pool = ProcessPoolExecutor(
        max_workers=jobs, mp_context=mp.get_context("spawn"), initializer=_ignore_interrupts
    )
    try:
        futures = [pool.submit(_run_group, group, contexts) for group in groups]
        for future in as_completed(futures):
            for name, result, seconds in future.result():
                done[name] = (result, seconds)
                report(name)
    except BaseException:
        for process in list(getattr(pool, "_processes", {}).values()):
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _progress(
    label: str, total: int, *, enabled: bool, stream: TextIO | None, in_place: bool
) -> Progress:
    return Progress(label, total, stream=stream or sys.stderr, enabled=enabled, in_place=in_place)


def csv_text(series: dict[str, np.ndarray]) -> str:
    """Columns of equal length as CSV text (floats to 9 significant digits)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    names = list(series)
    writer.writerow(names)
    columns = [np.asarray(series[n]) for n in names]
    for row in zip(*columns, strict=True):
        writer.writerow(f"{float(v):.9g}" for v in row)
    return buffer.getvalue()


def summary(results: list[TaskResult], seconds: dict[str, float], ctx: TaskContext) -> dict:
    """Every task's headline figures, for ``summary.json``.

    With plug-in methods, ``plugins`` says for each what it is (kind to factory) and the
    tasks it ran on.
    """
    out = {
        "armvision": __version__,
        "duration_s": ctx.duration,
        "seed": ctx.seed,
        "corruption": ctx.options.get("corrupt"),
        "tasks": {r.name: {"title": r.title, **r.headline} for r in results},
        "wall_time_s": {**seconds, "total": sum(seconds.values())},
    }
    methods: Sequence[Method] = ctx.options.get("methods", ())
    if methods:
        ran = [r.name for r in results]
        out["plugins"] = {
            m.name: {**m.about(), "tasks": [t for t in m.tasks() if t in ran]} for m in methods
        }
    return out


def write(
    results: list[TaskResult], seconds: dict[str, float], out: Path, ctx: TaskContext
) -> None:
    """Put every result and the report on disk at once.

    Everything goes in under temporary names and is renamed at the end: the marker first
    (a run killed half-way through the renames leaves a folder the next run recognises),
    the report last. Then what a previous report here had and this one has not (the
    folders of tasks not run now, an animation) is removed.
    """
    pages = []
    was_report = (out / MARKER).exists()
    with AtomicWriter(out) as writer:
        writer.write_text(
            MARKER, "This folder is an armvision report; armvision run may overwrite it.\n"
        )
        for result in results:
            folder = result.name
            writer.write_json(f"{folder}/metrics.json", result.metrics)
            if result.series:
                writer.write_text(f"{folder}/series.csv", csv_text(result.series))
            shown: dict[str, bytes] = {}
            for name, png in result.figure_png.items():
                writer.write_bytes(f"{folder}/{name}", png)
                shown[name] = png
            for name, text in {**result.tables, **result.files}.items():
                writer.write_text(f"{folder}/{name}", text)
            for name, image in result.images.items():
                writer.write_image(f"{folder}/{name}", image)
            for name, data in result.blobs.items():
                writer.write_bytes(f"{folder}/{name}", data)
            pages.append(
                TaskPage(
                    name=result.name,
                    title=result.title,
                    description=result.description,
                    metrics=result.metrics,
                    tables=result.tables,
                    images=shown,
                    seconds=seconds[result.name],
                )
            )
        run_summary = summary(results, seconds, ctx)
        writer.write_json("summary.json", run_summary)
        # The report leads with the closed loop's animation when it ran (the arm chasing
        # the sphere), else the first task's.
        animated = min(
            (r for r in results if "annotated.gif" in r.blobs),
            key=lambda r: (r.name != "3.2", results.index(r)),
            default=None,
        )
        animation = None
        if animated is not None:
            animation = ("annotated.gif", animated.blobs["annotated.gif"])
            writer.write_bytes("annotated.gif", animation[1])
        writer.write_text(
            "report.md", markdown(pages, run_summary, animation[0] if animation else None)
        )
        writer.write_text("report.html", html_page(pages, run_summary, animation))
    if was_report:
        remove_stale(out, set(writer.committed))


def remove_stale(out: Path, keep: set[Path]) -> None:
    """Delete the report files in ``out`` that are not in ``keep`` (a previous report's).

    Only the report's own: the task folders (``2.1``, ...) and :data:`REPORT_FILES`.
    """
    for entry in list(out.iterdir()):
        if entry.is_dir() and not entry.is_symlink() and entry.name in ALL_TASKS:
            for path in sorted(entry.rglob("*"), reverse=True):  # files before folders
                if path.is_dir() and not path.is_symlink():
                    with contextlib.suppress(OSError):
                        path.rmdir()  # only if empty
                elif path not in keep:
                    path.unlink()
            with contextlib.suppress(OSError):
                entry.rmdir()
        elif entry.name in REPORT_FILES and entry not in keep and not entry.is_dir():
            entry.unlink()


def run_alone(
    name: str,
    *,
    seed: int = 0,
    duration: float = 60.0,
    options: dict[str, Any] | None = None,
) -> TaskResult:
    """Run one task alone, in this process, and return its result; nothing is written.

    The task runs as ``armvision run --tasks NAME --seed SEED --duration DURATION`` runs
    it (same context, same randomness), so its ``metrics`` equal that run's
    ``metrics.json``. Its figures are dropped undrawn. ``armvision sweep`` makes one call
    per unit.

    Parameters
    ----------
    name : str
        A task name, e.g. ``"2.1"``.
    seed : int
    duration : float
        Simulated seconds of a timed task (at least :data:`MIN_DURATION_S`).
    options : dict, optional
        Task-specific settings (e.g. ``{"configs": "random:10"}`` for 3.1).

    Raises
    ------
    InputError
        An unknown task or a duration too short.
    """
    (name,) = parse_tasks([name])
    check_duration(duration)
    ctx = TaskContext(
        duration=duration,
        seed=seed,
        rng=np.random.default_rng(seed),
        options=dict(options or {}),
    )
    result = TASKS[name](ctx)
    result.figures = {}
    return result
