"""Each method's estimators over the pairs, in this process or split in time across processes."""

from __future__ import annotations

import bisect
import dataclasses
import queue
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from multiprocessing import get_context
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, TypeVar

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
    JOIN_TOLERANCE,
    MIN_SPAN_PAIRS,
    OVERLAP_PAIRS,
    WARM_UP_PAIRS,
    ReplaySettings,
)
from armvision.robot import make_arm
from armvision.vision.baseline.merge import NoAnswer
from armvision.vision.estimates import JointEstimate, NoRobotError, TargetEstimate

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

    def state(self) -> tuple[Any, ...]:
        """What it remembers of the pairs so far (its priors): picklable."""
        return (self.prev_joint, self.prev_target, self.prev_stamp)

    def restore(self, state: tuple[Any, ...] | None) -> None:
        """Carry on from :meth:`state` (None: from the start)."""
        if state is not None:
            self.prev_joint, self.prev_target, self.prev_stamp = state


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


@dataclass
class Span:
    """The pairs one process estimates, by index: ``start <= i < end``.

    Methods with memory begin ``warm`` pairs before ``start`` (those estimates are
    thrown away: they re-seed its prior) and go on ``overlap`` pairs past ``end`` (the
    next span's first estimates are checked against them). Memoryless methods take
    exactly the span.

    Attributes
    ----------
    start : int
    end : int or None
        None: to the bag's end. This process's own span's end is set while it runs, as
        other processes become ready and take the rest.
    warm, overlap : int
    """

    start: int
    end: int | None = None
    warm: int = 0
    overlap: int = 0

    def covers(self, index: int, memoryless: bool) -> bool:
        """Whether a method (memoryless or not) estimates pair ``index`` here."""
        end = self.end
        if memoryless:
            return self.start <= index and (end is None or index < end)
        return self.start - self.warm <= index and (end is None or index < end + self.overlap)

    def reach(self, memoryless: bool) -> int | None:
        """The index past the last pair a method estimates here (None: the bag's end)."""
        if self.end is None:
            return None
        return self.end if memoryless else self.end + self.overlap


@dataclass
class _SpanResult:
    span: Span
    stamps: Array  # (N, 2) int64 ns, every pair read
    series: dict[str, MethodSeries]
    #: Each split method's memory (:meth:`_MethodRun.state`) after the last pair it took.
    states: dict[str, Any]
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


def _run_span(
    bag: Path,
    topics: BagTopics,
    settings: ReplaySettings,
    whole: Sequence[ReplayMethod],
    split: Sequence[ReplayMethod],
    span: Span,
    with_side: bool,
    dealer: _Dealer | None = None,
    resume: dict[str, Any] | None = None,
) -> _SpanResult:
    """``whole`` over every pair, ``split`` over ``span``'s pairs.

    The bag is read to its end only when something needs it (``whole``, ``with_side``,
    a span to the end). ``dealer`` hands parts of the span to other processes as they become ready;
    ``resume`` gives split methods the memory to start from (:meth:`_MethodRun.state`).
    """
    # The side topics are needed for command priors even where they are not reported.
    side = _Side() if (with_side or settings.prior == "command") else None
    every = [_MethodRun(m, settings) for m in whole]
    parts = [(_MethodRun(m, settings), m.memoryless) for m in split]
    for run, _ in parts:
        if resume and run.method.name in resume:
            run.restore(resume[run.method.name])
    stamps: list[tuple[int, int]] = []

    def wanted(index: int) -> list[_MethodRun]:
        return every + [run for run, memoryless in parts if span.covers(index, memoryless)]

    def done_at(index: int) -> bool:
        """Nothing left to estimate or read at pair ``index`` and after."""
        if every or with_side:
            return False
        reach = [span.reach(memoryless) for _, memoryless in parts]
        return all(r is not None and index >= r for r in reach)

    def decoded() -> Iterator[tuple[Pair, tuple[Array, Array] | None, Array | None]]:
        """Each pair with its images decoded (when this process estimates it), its command."""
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
        if done_at(pair.index):
            break
        stamps.append(pair.stamps_ns)
        if images is not None:
            for run in wanted(pair.index):
                run.step(pair.index, images, pair.stamps_ns, command)
        if dealer is not None:
            dealer.deal(pair.index)
    n = len(stamps)
    unpaired = side.unpaired if side is not None else [0, 0]
    series: dict[str, MethodSeries] = {}
    for run in every:
        run.series.grow(n)
        series[run.method.name] = run.series.trimmed(n)
    states = {}
    for run, _ in parts:
        run.series.grow(n)
        run.series.done[: span.start] = False  # the warm-up's
        series[run.method.name] = run.series.trimmed(n)
        states[run.method.name] = run.state()
    return _SpanResult(
        span,
        np.array(stamps, dtype=np.int64).reshape(-1, 2),
        series,
        states,
        side if with_side else None,
        unpaired,
    )


def _worker(conn: Connection) -> None:
    """A process of a parallel replay: says it is ready, runs the span it is sent.

    Ctrl-C is for the process that started it; one OpenCV thread.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)
    conn.send(("ready", None))
    task = conn.recv()
    if task is None:
        return
    try:
        result = _run_span(*task)
    except BaseException as error:  # raised by the process that started this one
        conn.send(("error", error))
        return
    conn.send(("done", result))


@dataclass
class _Worker:
    process: Any
    conn: Connection
    span: Span | None = None


def _send(worker: _Worker, message: Any) -> bool:
    """Send a process ``message``; False if it has died."""
    try:
        worker.conn.send(message)
    except OSError:
        return False
    return True


class _Dealer:
    """Gives other processes, as each becomes ready, the end of this process's span.

    When one is ready at pair ``index``, it takes ``1 / (2 + still starting)`` of the
    pairs left before this process's end (in time: a contiguous span), so that all
    share the rest evenly if the others start soon; fewer than :data:`MIN_SPAN_PAIRS`
    are not worth it, and it is sent nothing.
    """

    def __init__(
        self,
        workers: list[_Worker],
        span: Span,
        pairs: int,
        task: Callable[[Span], tuple[Any, ...]],
    ) -> None:
        self.starting = list(workers)
        self.dealt: list[_Worker] = []
        self.span, self.pairs, self.task = span, pairs, task

    def deal(self, index: int) -> None:
        """Hand out work to the processes ready after pair ``index`` was estimated."""
        for worker in list(self.starting):
            if not worker.conn.poll():
                continue
            self.starting.remove(worker)
            try:
                worker.conn.recv()  # ("ready", None)
            except (EOFError, OSError):  # it died
                continue  # starting: its share stays here
            end = self.pairs if self.span.end is None else self.span.end
            share = (end - index - 1) // (2 + len(self.starting))
            if share < MIN_SPAN_PAIRS:
                _send(worker, None)
                continue
            worker.span = Span(end - share, self.span.end, WARM_UP_PAIRS, OVERLAP_PAIRS)
            if not _send(worker, self.task(worker.span)):
                continue
            self.span.end = end - share
            self.dealt.append(worker)

    def results(self) -> list[_SpanResult | None]:
        """What each process dealt a span returned (None: it died), in dealing order.

        Raises what a process raised (an image it could not take).
        """
        out: list[_SpanResult | None] = []
        for worker in self.dealt:
            try:
                kind, value = worker.conn.recv()
            except (EOFError, OSError):  # it died
                out.append(None)
                continue
            if kind == "error":
                raise value
            out.append(value)
        return out


def run_parallel(
    bag: Path,
    topics: BagTopics,
    settings: ReplaySettings,
    methods: Sequence[ReplayMethod],
    jobs: int,
) -> _SpanResult:
    """``methods`` over the bag's pairs in ``jobs`` processes (1: this one).

    This process reads the whole bag (pairs, truth) and runs the methods that cannot be
    split over all pairs. The splittable ones (:attr:`ReplayMethod.splittable`; with
    ``prior="command"`` only the memoryless ones, so that the replay of a closed loop
    repeats its estimates exactly) are split in time: this process starts at the first
    pair, and each other process, once started (spawned: no state inherited), takes a
    contiguous span of the rest and reads its pairs from the bag itself (no image
    crosses processes). A method with memory warms up on :data:`WARM_UP_PAIRS` pairs
    before its span; where two spans meet, the later one's first estimates must agree
    with the earlier one's estimates of the same pairs within :data:`JOIN_TOLERANCE`,
    or that span is estimated again here, from where the earlier one left off.
    """
    split = [m for m in methods if m.splittable and (m.memoryless or settings.prior != "command")]
    whole = [m for m in methods if m not in split]
    if jobs <= 1 or not split:
        result = _run_span(bag, topics, settings, methods, (), Span(0), True)
        return result
    context = get_context("spawn")
    workers = []
    threads = cv2.getNumThreads()
    try:
        for _ in range(jobs - 1):
            mine, theirs = context.Pipe()
            process = context.Process(target=_worker, args=(theirs,), daemon=True)
            process.start()
            theirs.close()
            workers.append(_Worker(process, mine))
        cv2.setNumThreads(1)  # the cores are for the processes
        span = Span(0, None, 0, OVERLAP_PAIRS)
        dealer = _Dealer(
            workers,
            span,
            min(topics.counts[t] for t in topics.cameras),
            lambda part: (bag, topics, settings, (), split, part, False),
        )
        first = _run_span(bag, topics, settings, whole, split, span, True, dealer)
        for worker in dealer.starting:
            _send(worker, None)  # too late: nothing for it
        others = dealer.results()
    finally:
        cv2.setNumThreads(threads)
        for worker in workers:
            if worker.process.is_alive():
                worker.process.terminate()
            worker.process.join()
            worker.conn.close()
    n = len(first.stamps)
    parts: list[tuple[Span, _SpanResult | None]] = [(first.span, first)]
    parts += [(w.span, r) for w, r in zip(dealer.dealt, others, strict=True) if w.span]
    parts.sort(key=lambda p: p[0].start)
    series = dict(first.series)
    for method in split:
        series[method.name] = _join(bag, topics, settings, method, parts, n)
    return _SpanResult(first.span, first.stamps, series, {}, first.side, first.unpaired)


def _agree(a: MethodSeries, b: MethodSeries, rows: slice) -> bool:
    """Whether two series' estimates of ``rows`` agree (within :data:`JOIN_TOLERANCE`)."""
    if not b.done[rows].all():
        return False
    for name in ("q", "ee", "target", "box"):
        x, y = getattr(a, name)[rows], getattr(b, name)[rows]
        if not np.allclose(x, y, rtol=0, atol=JOIN_TOLERANCE, equal_nan=True):
            return False
    return all(
        np.array_equal(getattr(a, name)[rows], getattr(b, name)[rows])
        for name in ("flagged", "no_answer", "no_robot")
    )


def _copy_rows(out: MethodSeries, part: MethodSeries, lo: int, hi: int) -> None:
    hi = min(hi, len(part.q))
    rows = np.zeros(len(out.q), bool)
    rows[lo:hi] = part.done[lo:hi]
    for f in dataclasses.fields(MethodSeries):
        getattr(out, f.name)[rows] = getattr(part, f.name)[rows]


def _join(
    bag: Path,
    topics: BagTopics,
    settings: ReplaySettings,
    method: ReplayMethod,
    parts: list[tuple[Span, _SpanResult | None]],
    n: int,
) -> MethodSeries:
    """One split method's series over all ``n`` pairs from the spans' (in time order).

    A span whose process died, or (with memory) whose first estimates disagree with the
    span before's overlap, is estimated again here, carrying on from the span before.
    """
    out = MethodSeries.empty(n)
    name, memoryless = method.name, method.memoryless
    state = None
    covered = 0  # pairs [0, covered) are in ``out``
    for span, result in parts:
        if covered >= n:
            break
        reach = span.reach(memoryless)
        hi = n if reach is None else min(reach, n)
        lo = span.start
        if result is not None and memoryless:
            _copy_rows(out, result.series[name], lo, hi)
        elif result is not None and (
            lo == 0 or _agree(out, result.series[name], slice(lo, min(covered, hi)))
        ):
            _copy_rows(out, result.series[name], covered, hi)
            state = result.states[name]
        else:
            again, state = _resume(bag, topics, settings, method, state, covered, hi)
            _copy_rows(out, again, covered, hi)
        covered = max(covered, hi)
    return out


def _resume(
    bag: Path,
    topics: BagTopics,
    settings: ReplaySettings,
    method: ReplayMethod,
    state: Any,
    lo: int,
    hi: int,
) -> tuple[MethodSeries, Any]:
    """``method`` over pairs ``lo <= i < hi``, starting from its memory ``state``."""
    span = Span(lo, hi)
    resume = {method.name: state}
    result = _run_span(bag, topics, settings, (), (method,), span, False, resume=resume)
    return result.series[method.name], result.states[method.name]
