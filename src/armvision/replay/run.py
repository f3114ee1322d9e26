"""The whole replay: the pairs estimated, with the truth and recorded estimates at their stamps."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armvision import record
from armvision.io import InputError
from armvision.replay.bag import (
    BagTopics,
    _Side,
    bag_topics,
)
from armvision.replay.estimating import (
    MethodSeries,
    _latest,
    run_parallel,
)
from armvision.replay.methods import (
    ReplayMethod,
)
from armvision.replay.settings import (
    PARALLEL_MIN_PAIRS,
    TRUE_BOX_TOPIC,
    TRUE_TARGET_TOPIC,
    ReplaySettings,
)
from armvision.robot import BASE_IN_WORLD

Array = np.ndarray


@dataclass(frozen=True)
class Truth:
    """The truth a bag holds at each pair's stamp (NaN where it holds none).

    Attributes
    ----------
    q : ndarray, shape (N, 4), rad, or None
        None when the bag has no joint states.
    target, box : ndarray, shape (N, 3), m, base frame, or None
    target_source, box_source : str or None
        The topic(s) they came from.
    """

    q: Array | None
    target: Array | None
    box: Array | None
    target_source: str | None
    box_source: str | None


@dataclass(frozen=True)
class Replay:
    """A replayed bag: the pairs, each method's estimates, and the truth where it was.

    Attributes
    ----------
    bag : Path
    topics : BagTopics
    settings : ReplaySettings
    t : ndarray, shape (N,), s
        Each pair's camera-1 stamp, less the first pair's.
    stamps_ns : ndarray, shape (N, 2), int, ns
        Both images' stamps.
    unpaired : tuple of int
        Images of camera 1 and of camera 2 left without a partner.
    methods : dict of str to MethodSeries
    truth : Truth
    recorded_q : ndarray, shape (N, 4), rad, or None
        armvision's own joint estimate as recorded in the bag at each pair's stamp.
    recorded_target, recorded_box : ndarray, shape (N, 3), m, or None
    """

    bag: Path
    topics: BagTopics
    settings: ReplaySettings
    t: Array
    stamps_ns: Array
    unpaired: tuple[int, int]
    methods: dict[str, MethodSeries]
    truth: Truth
    recorded_q: Array | None
    recorded_target: Array | None
    recorded_box: Array | None


def _interpolate(times: list[int], values: list[Array], at: Array, gap_ns: float) -> Array:
    """Linear interpolation of samples to ``at`` where bracketed by samples within the gap."""
    t = np.asarray(times, dtype=np.int64)
    v = np.asarray(values, dtype=float)
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    out = np.full((len(at), v.shape[1]), np.nan)
    k = np.searchsorted(t, at, side="left")
    for i, (ki, a) in enumerate(zip(k, at, strict=True)):
        if ki < len(t) and t[ki] == a:
            out[i] = v[ki]
        elif 0 < ki < len(t) and t[ki] - t[ki - 1] <= gap_ns:
            w = (a - t[ki - 1]) / (t[ki] - t[ki - 1])
            out[i] = (1 - w) * v[ki - 1] + w * v[ki]
    return out


def _nearest(times: list[int], values: list[Array], at: Array, tolerance_ns: float) -> Array:
    """The sample nearest in stamp to each of ``at`` within the tolerance (NaN where none)."""
    t = np.asarray(times, dtype=np.int64)
    v = np.asarray(values, dtype=float).reshape(len(times), -1)
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    out = np.full((len(at), v.shape[1]), np.nan)
    k = np.searchsorted(t, at)
    for i, (ki, a) in enumerate(zip(k, at, strict=True)):
        near = [j for j in (ki - 1, ki) if 0 <= j < len(t)]
        if near:
            j = min(near, key=lambda j: abs(int(t[j]) - int(a)))
            if abs(int(t[j]) - int(a)) <= tolerance_ns:
                out[i] = v[j]
    return out


def _at_stamps(side: _Side, topic: str, at: Array, tolerance_ns: float) -> Array | None:
    """A PointStamped topic at each stamp (nearest within the tolerance), or None."""
    if topic not in side.points:
        return None
    times, values = side.points[topic]
    return _nearest(times, values, at, tolerance_ns)


def _held(side: _Side, topics: Sequence[str], at: Array) -> Array | None:
    """Three Float64 command topics held from their last value at or before each stamp."""
    if not all(t in side.commands for t in topics):
        return None
    out = np.full((len(at), 3), np.nan)
    for axis, topic in enumerate(topics):
        times, values = side.commands[topic]
        for i, a in enumerate(at):
            value = _latest(times, values, int(a) + 1 + (side.clock_offset_ns or 0))
            if value is not None:
                out[i, axis] = value
    return out


def _truth(side: _Side, at: Array, settings: ReplaySettings) -> Truth:
    gap = settings.truth_gap_s * 1e9
    q = _interpolate(side.joint_t, side.joint_q, at, gap) if side.joint_t else None
    tol = settings.pair_tolerance_s * 1e9
    target, target_source = _at_stamps(side, TRUE_TARGET_TOPIC, at, tol), TRUE_TARGET_TOPIC
    if target is None:
        world = _held(side, record.TARGET_COMMANDS, at)
        target = None if world is None else world - BASE_IN_WORLD
        target_source = "/target/{x,y,z}_position_controller/command"
    box, box_source = _at_stamps(side, TRUE_BOX_TOPIC, at, tol), TRUE_BOX_TOPIC
    if box is None:
        world = _held(side, record.BOX_COMMANDS, at)
        if world is not None:
            world[:, 1] -= record.BOX_Y_VISUAL_OFFSET
        box = None if world is None else world - BASE_IN_WORLD
        box_source = "/target2/{x2,y2,z2}_position_controller/command"
    return Truth(
        q=q,
        target=target,
        box=box,
        target_source=None if target is None else target_source,
        box_source=None if box is None else box_source,
    )


def _recorded_q(side: _Side, at: Array, tolerance_ns: float) -> Array | None:
    if not side.estimated_t:
        return None
    return _nearest(side.estimated_t, side.estimated_q, at, tolerance_ns)


def replay(
    bag: str | Path,
    methods: Sequence[ReplayMethod],
    settings: ReplaySettings = ReplaySettings(),
    *,
    jobs: int = 1,
) -> Replay:
    """Run ``methods`` over the camera pairs of ``bag`` (see the module docstring).

    Parameters
    ----------
    bag : path
        A ROS 1 bag with both cameras' images.
    methods : sequence of ReplayMethod
        Distinct names (:func:`builtin_method`).
    settings : ReplaySettings
    jobs : int
        Processes (1: this one). Each reads the bag; see :func:`run_parallel`. Bags of
        fewer than :data:`PARALLEL_MIN_PAIRS` images a camera use one.

    Raises
    ------
    InputError
        The bag is missing, not a bag, without camera images, without any pair, or holds an
        image the estimators cannot take; ``prior="command"`` without joint commands.
    """
    bag = Path(bag)
    names = [m.name for m in methods]
    if not names:
        raise InputError("no method to replay: give --method ours, seed or both")
    if len(set(names)) != len(names):
        raise InputError(f"--method names repeat: {', '.join(names)}")
    if jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {jobs}")
    topics = bag_topics(bag)
    if settings.prior == "command" and not all(
        topics.counts.get(t, 0) for t in record.JOINT_COMMANDS
    ):
        raise InputError(
            f"{bag}: --prior command needs the joint commands "
            f"({record.JOINT_COMMANDS[0]} ... joint4); the bag has none: use --prior previous"
        )
    if min(topics.counts[t] for t in topics.cameras) < PARALLEL_MIN_PAIRS:
        jobs = 1  # starting another process would cost more than it saves
    result = run_parallel(bag, topics, settings, methods, jobs)
    n = len(result.stamps)
    if n == 0:
        raise InputError(
            f"{bag}: no camera 1 image has a camera 2 image within "
            f"{settings.pair_tolerance_s * 1e3:g} ms of its stamp "
            f"({topics.counts[topics.cameras[0]]} and {topics.counts[topics.cameras[1]]} "
            "images); widen --pair-tolerance"
        )
    side = result.side
    assert side is not None
    at = result.stamps[:, 0]
    tol = settings.pair_tolerance_s * 1e9
    return Replay(
        bag=bag,
        topics=topics,
        settings=settings,
        t=(at - at[0]) / 1e9,
        stamps_ns=result.stamps,
        unpaired=(int(result.unpaired[0]), int(result.unpaired[1])),
        methods=result.series,
        truth=_truth(side, at, settings),
        recorded_q=_recorded_q(side, at, tol),
        recorded_target=_at_stamps(side, record.ESTIMATED_TARGET, at, tol),
        recorded_box=_at_stamps(side, record.ESTIMATED_BOX, at, tol),
    )
