"""``armvision ros follow``: the closed-loop controller as a node (tasks 3.2 and 4.2).

Estimates in, joint commands out: the node takes the estimator's topics (joint state,
target, box, all stamped with their image pair's stamp), runs
:class:`armvision.control.servo.TargetFollower` once per image pair and publishes the
command on the four joint command topics, as a coursework node did. With
``--avoid-box`` the follower keeps the arm clear of the box in its null space (4.2).

The estimator publishes a pair's target and box before its joint state, but each topic
has its own connection, so they may arrive in any order, and a target not found is not
published at all. :class:`FrameAssembler` collects the messages of one stamp and hands a
frame on as soon as it is complete, or when a later joint state shows nothing more
will come for it.

With ``--rerun FILE.rrd`` the node also logs, on each frame's stamp, the joint command
it sent and the estimated end effector's distance to the estimated sphere as time
series (:func:`log_step`), finished and put in place when the node shuts down.

The follower lags the world by the pipeline's wall-clock latency (render, estimate,
follow, command), which grows when the machine is busy. :class:`LatencyMeter` measures
per frame how many frame periods old the frame is when its command goes out, and the
follower aims the target's feed-forward that much further ahead
(``TargetFollower.step``'s ``lead``), as a visual servo on a real robot must. When frames
back up in the node's queue, the follower commands from the newest and lets the tracker
take the stale ones only (:meth:`TargetFollower.observe`); the last log line counts them.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from armvision.ros.interface import (
    BOX_TOPIC,
    CAMERA_RATE,
    ESTIMATED_JOINT_STATE_TOPIC,
    JOINT_COMMAND_TOPICS,
    TARGET_TOPIC,
)

if TYPE_CHECKING:
    from armvision.rerun_log import RerunLogger

Array = np.ndarray

#: Frames waiting in the assembler beyond which the oldest are handed on incomplete.
MAX_PENDING = 3
#: Successive frame-stamp spacings whose median is taken as the frame period.
PERIOD_WINDOW = 31
#: The follower aims at most this many frame periods ahead for its latency, 1 s of the
#: world's time (under a load average of 22 the live test's frames were a median 12 and a
#: p95 32 periods old; a longer stall is not extrapolated along a straight line).
MAX_LEAD_FRAMES = 30.0
#: Commands whose latency the final log line summarises (the last ones).
AGES_KEPT = 10_000


@dataclass(frozen=True)
class Frame:
    """The estimates of one image pair.

    Attributes
    ----------
    t : float
        The pair's stamp, s.
    q : ndarray, shape (4,), rad
    target, box : ndarray, shape (3,), m, base frame, or None
        None when the estimator published none for this pair.
    """

    t: float
    q: Array
    target: Array | None
    box: Array | None


class FrameAssembler:
    """Groups joint states, targets and boxes by stamp into :class:`Frame` objects.

    Parameters
    ----------
    need_box : bool
        A frame is complete only with its box (for avoidance); else joints and target.
    """

    def __init__(self, *, need_box: bool = False) -> None:
        self.need_box = need_box
        self._pending: dict[int, dict[str, Any]] = {}
        self._done_up_to = -1

    @staticmethod
    def _key(t: float) -> int:
        return round(t * 1e4)

    def add(self, kind: str, t: float, value: Array) -> list[Frame]:
        """Add a ``"joints"``, ``"target"`` or ``"box"`` estimate stamped ``t``.

        Returns
        -------
        list of Frame
            The frames this completes, oldest first (often none, at most a few).
        """
        key = self._key(t)
        if key <= self._done_up_to:
            return []  # late for a frame already handed on
        self._pending.setdefault(key, {"t": t})[kind] = np.asarray(value, dtype=float)
        ready = []
        for k in sorted(self._pending):
            parts = self._pending[k]
            complete = "joints" in parts and "target" in parts
            complete = complete and ("box" in parts or not self.need_box)
            # A later frame's joint state: nothing more is coming for this one.
            superseded = "joints" in parts and any(
                later > k and "joints" in p for later, p in self._pending.items()
            )
            overflow = len(self._pending) > MAX_PENDING
            if not (complete or superseded or overflow):
                break
            del self._pending[k]
            self._done_up_to = k
            if "joints" in parts:
                ready.append(
                    Frame(parts["t"], parts["joints"], parts.get("target"), parts.get("box"))
                )
        return ready


def log_step(log: RerunLogger, frame: Frame, q_command: Array) -> None:
    """Log one step at the frame's stamp: the command sent and the estimated EE-to-sphere.

    The distance is from the end effector of the frame's joint estimate to its target
    estimate (NaN when the frame has none), m.
    """
    from armvision import kinematics

    ee = kinematics.fk(log.arm, frame.q)
    d = np.nan if frame.target is None else float(np.linalg.norm(ee - frame.target))
    log.frame(frame.t, q_command=q_command, ee_to_sphere_estimated_m=d)


class LatencyMeter:
    """How many frame periods old a frame is when its command goes out.

    The world stamps every frame with the wall-clock time its instant maps to,
    ``t0 + t / real_time_factor``, and its frames are one frame period of the world's
    time apart; so the spacing of successive stamps is the frame period on the wall
    clock, for any real-time factor. Its median over the last ``window`` spacings is
    taken (the stamps jump forward where the world slowed down, and a frame the node did
    not get doubles one spacing). A frame's age, the wall clock at the command minus its
    stamp, divided by that period is its latency in frames, on the world's time scale.

    Parameters
    ----------
    window : int
        Spacings in the median.
    max_frames : float
        Latencies are capped at this many frames (see :data:`MAX_LEAD_FRAMES`).

    Examples
    --------
    >>> meter = LatencyMeter()
    >>> for k in range(5):  # half real time: 1/30 s of the world's time every 1/15 s
    ...     meter.frame(100.0 + k / 15)
    >>> round(meter.period, 4)
    0.0667
    >>> round(meter.frames_old(100.0 + 4 / 15, now=100.0 + 4 / 15 + 0.1), 3)
    1.5
    """

    def __init__(self, window: int = PERIOD_WINDOW, max_frames: float = MAX_LEAD_FRAMES) -> None:
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.max_frames = max_frames
        self._spacings: deque[float] = deque(maxlen=window)
        self._last: float | None = None
        self._busy: deque[float] = deque(maxlen=window)

    def frame(self, stamp: float) -> None:
        """Take a frame's stamp (every frame, commanded or skipped), s of the wall clock."""
        if self._last is not None and stamp > self._last:
            self._spacings.append(stamp - self._last)
        if self._last is None or stamp > self._last:
            self._last = stamp

    @property
    def period(self) -> float | None:
        """The frame period on the wall clock, s; None before two frames."""
        if not self._spacings:
            return None
        return float(np.median(self._spacings))

    def commanded(self, started: float, sent: float) -> None:
        """Take how long a command took from the frame's pick-up to its publication, s.

        Their median is added to a frame's age at pick-up (:meth:`frames_old`'s
        ``pending``).
        """
        self._busy.append(max(sent - started, 0.0))

    @property
    def busy_s(self) -> float:
        """The median time from a frame's pick-up to its command going out, s (0 first)."""
        return float(np.median(self._busy)) if self._busy else 0.0

    def frames_old(self, stamp: float, now: float, pending: float = 0.0) -> float:
        """Latency of the frame stamped ``stamp`` at wall-clock ``now`` (+ ``pending`` s).

        Returns
        -------
        float
            Frame periods, in [0, ``max_frames``]; 0 while the period is unknown.
        """
        period = self.period
        if period is None:
            return 0.0
        age = (now + pending - stamp) / period
        return min(max(age, 0.0), self.max_frames) if math.isfinite(age) else 0.0


def newest(frames: queue.Queue[Frame], first: Frame) -> tuple[Frame, list[Frame]]:
    """``first`` or a newer frame waiting in ``frames``; the stale ones, oldest first.

    Drains the queue without waiting.
    """
    stale: list[Frame] = []
    latest = first
    while True:
        try:
            frame = frames.get_nowait()
        except queue.Empty:
            return latest, stale
        stale.append(latest)
        latest = frame


def run(*, avoid_box: bool = False, rerun: str | Path | None = None) -> int:
    """Run the follower node until shutdown; exit code.

    ``rerun``: also log each step to this Rerun recording (``.rrd``, :func:`log_step`).

    Raises
    ------
    RosUnavailable, NoMaster
        rospy is missing, or no master answers.
    InputError
        A bad ``rerun`` path or no Rerun SDK (checked before anything starts).
    """
    from armvision.rerun_log import RerunLogger, check_recording

    final = None if rerun is None else check_recording(rerun)
    from armvision import kinematics
    from armvision.control.servo import Avoidance, FollowSettings, Gains, TargetFollower
    from armvision.robot import make_arm
    from armvision.ros import import_rospy
    from armvision.ros.node import check_master, init_node, joint_positions, shutting_down
    from armvision.target_shapes import TARGETS

    rospy = import_rospy()
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    check_master()
    arm = make_arm()
    # As tasks 3.2 and 4.2 build it (armvision.tasks.loop_state.ours_controller).
    avoidance = Avoidance(box_size=TARGETS.box_size) if avoid_box else None
    follower = TargetFollower(arm, Gains(), FollowSettings(dt=1 / CAMERA_RATE, avoidance=avoidance))
    assembler = FrameAssembler(need_box=avoid_box)
    frames: queue.Queue[Frame] = queue.Queue()
    init_node("armvision_follow")
    commands = [rospy.Publisher(t, Float64, queue_size=10) for t in JOINT_COMMAND_TOPICS]

    def point(msg: Any) -> Array:
        return np.array([msg.point.x, msg.point.y, msg.point.z])

    lock = threading.Lock()  # rospy calls each subscriber from its own thread

    def on(kind: str, convert: Any) -> Any:
        def callback(msg: Any) -> None:
            with lock:
                for frame in assembler.add(kind, msg.header.stamp.to_sec(), convert(msg)):
                    frames.put(frame)

        return callback

    subscribers = [
        rospy.Subscriber(ESTIMATED_JOINT_STATE_TOPIC, JointState, on("joints", joint_positions)),
        rospy.Subscriber(TARGET_TOPIC, PointStamped, on("target", point)),
        rospy.Subscriber(BOX_TOPIC, PointStamped, on("box", point)),
    ]
    log = (
        None
        if final is None
        else RerunLogger(final, chase=True, atomic=True, application="armvision_ros")
    )
    rospy.loginfo(
        "armvision follow%s: %s, %s, %s in; joint commands out",
        " (keeping clear of the box)" if avoid_box else "",
        ESTIMATED_JOINT_STATE_TOPIC,
        TARGET_TOPIC,
        BOX_TOPIC,
    )
    meter = LatencyMeter()
    ages: deque[float] = deque(maxlen=AGES_KEPT)  # frame periods old at each command
    steps = skipped = 0
    start = time.time()
    while not rospy.is_shutdown():
        try:
            frame = frames.get(timeout=0.1)
        except queue.Empty:
            continue
        frame, stale = newest(frames, frame)
        for old in stale:  # the tracker takes them; the command is the newest frame's
            meter.frame(old.t)
            follower.observe(old.target, old.box)
        skipped += len(stale)
        meter.frame(frame.t)
        picked = time.time()
        lead = meter.frames_old(frame.t, picked, meter.busy_s)
        command = follower.step(
            frame.q,
            kinematics.fk(arm, frame.q),
            frame.target,
            frame.box,
            lead=lead * follower.settings.dt,
        )
        try:
            for pub, value in zip(commands, command.q, strict=True):
                pub.publish(Float64(float(value)))
        except Exception:  # a publish racing the shutdown thread may fail any way
            if shutting_down():
                break
            raise
        sent = time.time()
        meter.commanded(picked, sent)
        if meter.period is not None:  # uncapped, for the log
            ages.append((sent - frame.t) / meter.period)
        steps += 1
        if log is not None:
            log_step(log, frame, command.q)
    for sub in subscribers:
        sub.unregister()
    if log is not None:
        log.close()  # what was logged up to the shutdown, finished, in place
        rospy.loginfo("armvision follow: %d steps logged to %s", log.frames, final)
    median, p95 = np.percentile(ages, [50, 95]) if ages else (math.nan, math.nan)
    rospy.loginfo(
        "armvision follow: %d commands in %.1f s, %d stale frames skipped; frames %.2f / "
        "%.2f periods old when their command went out (median / p95 of the last %d), "
        "frame period %s s",
        steps,
        time.time() - start,
        skipped,
        median,
        p95,
        len(ages),
        "n/a" if meter.period is None else f"{meter.period:.4f}",
    )
    return 0
