"""Each method's estimators over the pairs, in this process or split across processes."""

from __future__ import annotations

import bisect
import dataclasses
import queue
import signal
import threading
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import cv2
import numpy as np

from armvision import record
from armvision.control.servo import predicted_q
from armvision.replay.bag import (
    BagTopics,
    Pair,
    _Side,
    decode_image,
    read_pairs,
)
from armvision.replay.methods import (
    ReplayMethod,
    _Absent,
)
from armvision.replay.settings import (
    READ_COST_MS,
    SHARES,
    ReplaySettings,
)
from armvision.robot import make_arm
from armvision.vision.baseline.merge import NoAnswer
from armvision.vision.estimates import JointEstimate, NoRobotError, TargetEstimate

if TYPE_CHECKING:
    pass

Array = np.ndarray
T = TypeVar("T")


@dataclass
class MethodSeries:
    """What one method estimated over N pairs (NaN where it gave nothing).

    Attributes
    ----------
    q : ndarray, shape (N, 4), rad
    ee : ndarray, shape (N, 3), m, base frame
    target, box : ndarray, shape (N, 3), m, base frame
    flagged : ndarray, shape (N,), bool
        The joint estimate says it cannot be trusted.
    no_answer : ndarray, shape (N,), bool
        The method answered nothing (the seed team's code would crash or hang).
    no_robot : ndarray, shape (N,), bool
        The joint estimator found no arm in the images.
    done : ndarray, shape (N,), bool
        The pair was estimated by this process (all of them after merging).
    """

    q: Array
    ee: Array
    target: Array
    box: Array
    flagged: Array
    no_answer: Array
    no_robot: Array
    done: Array

    @classmethod
    def empty(cls, n: int) -> MethodSeries:
        """N pairs of nothing: NaN estimates, no flags."""
        nan3 = lambda: np.full((n, 3), np.nan)  # noqa: E731
        return cls(
            np.full((n, 4), np.nan),
            nan3(),
            nan3(),
            nan3(),
            *(np.zeros(n, bool) for _ in range(4)),
        )

    def grow(self, n: int) -> None:
        """Make room for ``n`` pairs (arrays grow as the bag is read)."""
        if len(self.q) >= n:
            return
        extra = MethodSeries.empty(max(n, 2 * len(self.q)) - len(self.q))
        for f in dataclasses.fields(self):
            setattr(self, f.name, np.concatenate([getattr(self, f.name), getattr(extra, f.name)]))

    def trimmed(self, n: int) -> MethodSeries:
        """The first ``n`` pairs."""
        return MethodSeries(*(getattr(self, f.name)[:n] for f in dataclasses.fields(self)))


class _MethodRun:
    """One method's estimators over the pairs, each with its own prior."""

    def __init__(self, method: ReplayMethod, settings: ReplaySettings) -> None:
        self.method, self.settings = method, settings
        self.vision = method.vision()
        self.arm = make_arm(settings.variant)
        self.prev_joint: JointEstimate | None = None
        self.prev_target: TargetEstimate | None = None
        self.prev_stamp: int | None = None
        self.series = MethodSeries.empty(256)

    def step(
        self, i: int, images: tuple[Array, Array], stamps: tuple[int, int], command: Array | None
    ) -> None:
        """Estimate pair ``i`` (each image's header stamp, ns) into the series."""
        stamp = stamps[0]
        s = self.series
        s.grow(i + 1)
        s.done[i] = True
        prior = self.prev_joint
        if prior is not None and command is not None and self.prev_stamp is not None:
            dt = (stamp - self.prev_stamp) / 1e9
            prior = dataclasses.replace(
                prior, q=predicted_q(prior.q, command, self.arm, dt), step=np.zeros(4)
            )
        # Each camera's own stamp, s: a camera that lags is fitted at the tracked motion.
        frames = self.vision.frames(*images, (stamps[0] * 1e-9, stamps[1] * 1e-9))
        joint = None
        try:
            if not isinstance(self.vision.joints, _Absent):
                joint = self.vision.estimate_joints(frames, prior)
        except NoAnswer:
            s.no_answer[i] = True
        except NoRobotError:
            s.no_robot[i] = True
            joint = None
        found: TargetEstimate | None = None
        if not isinstance(self.vision.targets, _Absent):
            try:
                found = self.vision.estimate_targets(frames, self.prev_target)
            except NoAnswer:
                s.no_answer[i] = True
        if joint is not None:
            s.q[i], s.ee[i], s.flagged[i] = joint.q, joint.ee_base, joint.flagged
            self.prev_joint = joint
        if found is not None:
            if found.target_base is not None:
                s.target[i] = found.target_base
            if found.box_base is not None:
                s.box[i] = found.box_base
            self.prev_target = found
        self.prev_stamp = stamp


def _latest(times: list[int], values: list[float], before_ns: int) -> float | None:
    k = bisect.bisect_left(times, before_ns)
    return values[k - 1] if k else None


def _joint_command(side: _Side, before_ns: int) -> Array | None:
    """The last command of every joint sent before ``before_ns`` (None if one has none)."""
    q = []
    for topic in record.JOINT_COMMANDS:
        times, values = side.commands.get(topic, ([], []))
        value = _latest(times, values, before_ns + (side.clock_offset_ns or 0))
        if value is None:
            return None
        q.append(value)
    return np.array(q)


@dataclass(frozen=True)
class _Unit:
    """The work of one process: methods over all pairs, or over some pair residues."""

    whole: tuple[ReplayMethod, ...]
    shared: tuple[tuple[ReplayMethod, frozenset[int]], ...]


def plan_units(methods: Sequence[ReplayMethod], jobs: int) -> list[_Unit]:
    """Split the methods over ``jobs`` processes by their rough cost.

    Methods with memory run whole, each in one process (the first processes); the pairs
    of memoryless methods are dealt out by index modulo :data:`SHARES` to the least
    loaded process. Processes left with nothing are dropped.
    """
    jobs = max(1, jobs)
    if jobs == 1:
        return [_Unit(tuple(methods), ())]
    load = [READ_COST_MS] * jobs
    whole: list[list[ReplayMethod]] = [[] for _ in range(jobs)]
    shared: list[dict[str, set[int]]] = [{} for _ in range(jobs)]
    for method in methods:
        if not method.memoryless:
            k = int(np.argmin(load))
            whole[k].append(method)
            load[k] += method.cost_ms
    for method in methods:
        if method.memoryless:
            for r in range(SHARES):
                k = int(np.argmin(load))
                shared[k].setdefault(method.name, set()).add(r)
                load[k] += method.cost_ms / SHARES
    by_name = {m.name: m for m in methods}
    units = [
        _Unit(
            tuple(whole[k]),
            tuple((by_name[name], frozenset(rs)) for name, rs in shared[k].items()),
        )
        for k in range(jobs)
    ]
    return [u for u in units if u.whole or u.shared]


@dataclass
class _UnitResult:
    stamps: Array  # (N, 2) int64 ns
    series: dict[str, MethodSeries]
    side: _Side | None
    unpaired: list[int]


#: Pairs read and decoded ahead of the estimators (each about 3.8 MB raw).
PREFETCH = 4


def _prefetched(items: Iterator[T], depth: int) -> Iterator[T]:
    """The items of ``items``, made in a background thread up to ``depth`` ahead.

    An exception raised making an item is raised here, in its place; stopping early stops
    the thread.
    """
    slots: queue.Queue[tuple[bool, Any]] = queue.Queue(depth)
    stop = threading.Event()
    end = object()

    def put(entry: tuple[bool, Any]) -> bool:
        while not stop.is_set():
            try:
                slots.put(entry, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in items:
                if not put((True, item)):
                    return
            put((True, end))
        except BaseException as error:  # handed to the consumer, raised there
            put((False, error))
        finally:
            close = getattr(items, "close", None)
            if close is not None:
                close()  # a generator stopped early: its bag is closed now, not at GC

    thread = threading.Thread(target=produce, name="replay-reader", daemon=True)
    thread.start()
    try:
        while True:
            ok, item = slots.get()
            if not ok:
                raise item
            if item is end:
                return
            yield item
    finally:
        stop.set()
        thread.join()


def _run_unit(
    bag: Path, topics: BagTopics, settings: ReplaySettings, unit: _Unit, with_side: bool
) -> _UnitResult:
    # The side topics are needed for command priors even where they are not reported.
    side = _Side() if (with_side or settings.prior == "command") else None
    runs: list[tuple[_MethodRun, frozenset[int] | None]] = [
        (_MethodRun(m, settings), None) for m in unit.whole
    ]
    runs += [(_MethodRun(m, settings), residues) for m, residues in unit.shared]
    stamps: list[tuple[int, int]] = []

    def wanted(index: int) -> list[_MethodRun]:
        return [run for run, rs in runs if rs is None or index % SHARES in rs]

    def decoded() -> Iterator[tuple[Pair, tuple[Array, Array] | None, Array | None]]:
        """Each pair with its images decoded (when this unit estimates it) and its command."""
        for pair in read_pairs(bag, topics, settings, side):
            if not wanted(pair.index):
                yield pair, None, None
                continue
            one, two = (
                decode_image(m, t, f"{topic} image at {s / 1e9:.3f} s")
                for (t, m), topic, s in zip(
                    pair.messages, topics.cameras, pair.stamps_ns, strict=True
                )
            )
            command = None
            if settings.prior == "command" and side is not None:
                command = _joint_command(side, pair.stamp_ns)
            yield pair, (one, two), command

    # Reading and decoding in a thread, estimating here: the two overlap where OpenCV,
    # numpy and file reads let go of the GIL.
    for pair, images, command in _prefetched(decoded(), PREFETCH):
        stamps.append(pair.stamps_ns)
        if images is None:
            continue
        for run in wanted(pair.index):
            run.step(pair.index, images, pair.stamps_ns, command)
    n = len(stamps)
    unpaired = side.unpaired if side is not None else [0, 0]
    series: dict[str, MethodSeries] = {}
    for run, _ in runs:
        run.series.grow(n)
        series[run.method.name] = run.series.trimmed(n)
    return _UnitResult(
        np.array(stamps, dtype=np.int64).reshape(-1, 2),
        series,
        side if with_side else None,
        unpaired,
    )


def _worker_start() -> None:
    """A worker process: Ctrl-C is for the process that started it; one OpenCV thread."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)


def _merge(results: list[_UnitResult], names: Sequence[str]) -> _UnitResult:
    first = results[0]
    n = len(first.stamps)
    merged: dict[str, MethodSeries] = {}
    for name in names:
        out = MethodSeries.empty(n)
        for result in results:
            part = result.series.get(name)
            if part is None:
                continue
            rows = part.done
            for f in dataclasses.fields(MethodSeries):
                getattr(out, f.name)[rows] = getattr(part, f.name)[rows]
        merged[name] = out
    return _UnitResult(first.stamps, merged, first.side, first.unpaired)
