"""Running and measuring a live ROS system: a private master, node processes, a recorder.

A test harness, not part of the installed package: the ROS tests and
``benchmarks/bench_ros.py`` import it from here (``tests/ros``). :class:`Roscore` starts
a master on loopback with its own port and ROS_HOME and stops it with SIGINT;
:class:`NodeProcess` runs an ``armvision ros`` command as a child process;
:class:`Recorder` is a node in this process that records every message of the
interface's topics with its stamp and arrival time.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from armvision.ros import import_rospy
from armvision.ros.interface import (
    BOX_TOPIC,
    CAMERA_TOPICS,
    ESTIMATE_FLAGS_TOPIC,
    ESTIMATED_JOINT_STATE_TOPIC,
    IMAGE_BUFF_SIZE,
    JOINT_STATE_TOPIC,
    TARGET_TOPIC,
    TRUE_BOX_TOPIC,
    TRUE_TARGET_TOPIC,
)

Array = np.ndarray


def free_port() -> int:
    """A TCP port on loopback that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_until(
    condition: Callable[[], bool], timeout: float, what: str, poll: float = 0.05
) -> None:
    """Poll ``condition`` until it holds; TimeoutError naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(poll)


class Roscore:
    """A ROS master on loopback, for one run.

    Parameters
    ----------
    home : path
        ROS_HOME (logs) of the master and every node started with :attr:`env`.
    port : int, optional
        Default: a free port.

    Examples
    --------
    Not run here: it needs Debian's ROS 1 (``tests/ros`` runs it for real).

    >>> with Roscore(tmp_path) as core:                        # doctest: +SKIP
    ...     node = NodeProcess(["world"], core.env, tmp_path / "world.log")
    """

    def __init__(self, home: str | Path, port: int | None = None) -> None:
        self.home = Path(home)
        self.port = free_port() if port is None else port
        self.uri = f"http://127.0.0.1:{self.port}"
        self.env = {
            **os.environ,
            "ROS_MASTER_URI": self.uri,
            "ROS_IP": "127.0.0.1",
            "ROS_HOME": str(self.home),
        }
        self.env.pop("ROS_HOSTNAME", None)
        self._process: subprocess.Popen[bytes] | None = None
        self._log: IO[bytes] | None = None

    def start(self, timeout: float = 20.0) -> Roscore:
        """Start the master and wait until it answers."""
        import rosgraph

        self.home.mkdir(parents=True, exist_ok=True)
        self._log = open(self.home / "roscore.log", "wb")  # noqa: SIM115 (closed in stop)
        self._process = subprocess.Popen(
            ["roscore", "-p", str(self.port)],
            env=self.env,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # stop() ends rosmaster and rosout with it
        )
        process = self._process

        def online() -> bool:
            if process.poll() is not None:
                raise RuntimeError(f"roscore exited; see {self.home / 'roscore.log'}")
            return bool(rosgraph.is_master_online(self.uri))

        wait_until(online, timeout, f"roscore at {self.uri}")
        return self

    def use_here(self) -> None:
        """Point this process's rospy at the master (before its node starts)."""
        for key in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME"):
            os.environ[key] = self.env[key]
        os.environ.pop("ROS_HOSTNAME", None)

    def stop(self, timeout: float = 15.0) -> None:
        """Stop the master with SIGINT (SIGKILL if it does not go)."""
        if self._process is not None:
            _interrupt(self._process, timeout)
            with contextlib.suppress(ProcessLookupError):  # what it left behind, if anything
                os.killpg(self._process.pid, signal.SIGKILL)
            self._process = None
        if self._log is not None:
            self._log.close()
            self._log = None

    def __enter__(self) -> Roscore:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _interrupt(process: subprocess.Popen[bytes], timeout: float) -> int:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            # A hang: SIGABRT first, so faulthandler (PYTHONFAULTHANDLER, set by
            # NodeProcess) writes every thread's stack to the log the test shows.
            process.send_signal(signal.SIGABRT)
            try:
                process.wait(5.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    return int(process.returncode)


class NodeProcess:
    """``armvision ros <args>`` (or any command) as a child process, logging to a file.

    Parameters
    ----------
    args : sequence of str
        The ``armvision ros`` arguments (e.g. ``["world", "--no-target-motion"]``), or,
        with ``command``, the whole command line.
    env : mapping
        Usually :attr:`Roscore.env`.
    log : path
        stdout and stderr go here.
    command : bool
        ``args`` is a whole command line rather than ``armvision ros`` arguments.
    """

    def __init__(
        self, args: Sequence[str], env: Mapping[str, str], log: str | Path, *, command: bool = False
    ) -> None:
        self.log = Path(log)
        argv = list(args) if command else [sys.executable, "-m", "armvision.cli", "ros", *args]
        self._out = open(self.log, "wb")  # noqa: SIM115 (closed in stop)
        # A session of its own: stop() ends whatever it started too (roslaunch's master).
        self.process = subprocess.Popen(
            argv,
            env={**env, "PYTHONFAULTHANDLER": "1"},
            stdout=self._out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def running(self) -> bool:
        """The process has not exited."""
        return self.process.poll() is None

    def stop(self, timeout: float = 15.0) -> int:
        """SIGINT, as roslaunch and Ctrl-C do; returns the exit code."""
        code = _interrupt(self.process, timeout)
        with contextlib.suppress(ProcessLookupError):  # what it left behind, if anything
            os.killpg(self.process.pid, signal.SIGKILL)
        self._out.close()
        return code

    def output(self) -> str:
        """What the process has written so far."""
        return self.log.read_text(errors="replace")

    def cpu_seconds(self) -> float:
        """CPU time the process has used so far (user + system, all threads), s (Linux)."""
        fields = Path(f"/proc/{self.process.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@dataclass
class Series:
    """Messages of one topic as they arrived.

    Attributes
    ----------
    stamp, arrival : list of float
        header.stamp and the wall-clock time of arrival here, s.
    seq : list of int
        header.seq (-1 for the flags topic, a std_msgs/String: its stamp is the record's
        camera 1 stamp).
    value : list
        What the topic's extractor took from each message (q, a point, the flags record's
        ``pairs_skipped``, or None).
    """

    stamp: list[float] = field(default_factory=list)
    arrival: list[float] = field(default_factory=list)
    seq: list[int] = field(default_factory=list)
    value: list[Any] = field(default_factory=list)

    def arrays(self) -> tuple[Array, Array, Array]:
        """(stamp, arrival, value) as arrays (value stacked, shape (N, ...))."""
        values = np.array(self.value, dtype=float) if self.value else np.zeros((0,))
        return np.array(self.stamp), np.array(self.arrival), values


def _q(msg: Any) -> Array:
    from armvision.ros.node import joint_positions

    return joint_positions(msg)


def _point(msg: Any) -> Array:
    return np.array([msg.point.x, msg.point.y, msg.point.z])


class Recorder:
    """A node in this process that records the interface's topics.

    Parameters
    ----------
    name : str
        The node's name (a process has one node: the first Recorder starts it).
    keep_images : bool
        Keep the latest message of each camera (:meth:`latest_image`).

    Images are taken as raw bytes (rospy.AnyMsg) and only their header is read, so that
    recording both cameras costs this process little: it shares the machine with the
    nodes it measures.
    """

    def __init__(self, name: str = "armvision_recorder", *, keep_images: bool = False) -> None:
        rospy = import_rospy()
        from geometry_msgs.msg import PointStamped
        from sensor_msgs.msg import Image, JointState
        from std_msgs.msg import String

        if not rospy.core.is_initialized():
            rospy.init_node(name, anonymous=True, disable_signals=True)
        self.rospy = rospy
        self.keep_images = keep_images
        self._image_class = Image
        self._latest_images: dict[str, bytes] = {}
        self._lock = threading.Lock()
        self.series: dict[str, Series] = {}
        topics: list[tuple[str, Any, Callable[[Any], Any] | None]] = [
            *((t, rospy.AnyMsg, None) for t in CAMERA_TOPICS),
            (JOINT_STATE_TOPIC, JointState, _q),
            (ESTIMATED_JOINT_STATE_TOPIC, JointState, _q),
            *(
                (t, PointStamped, _point)
                for t in (TARGET_TOPIC, BOX_TOPIC, TRUE_TARGET_TOPIC, TRUE_BOX_TOPIC)
            ),
            (ESTIMATE_FLAGS_TOPIC, String, None),
        ]
        self._subscribers = []
        for topic, cls, extract in topics:
            self.series[topic] = Series()
            self._subscribers.append(
                rospy.Subscriber(
                    topic,
                    cls,
                    self._callback(topic, extract),
                    queue_size=None,
                    buff_size=IMAGE_BUFF_SIZE,
                )
            )

    def _callback(self, topic: str, extract: Callable[[Any], Any] | None) -> Callable[[Any], None]:
        image = topic in CAMERA_TOPICS

        def record(msg: Any) -> None:
            arrival = time.time()
            if image:
                # A serialized Header starts the message: seq, stamp secs, stamp nsecs.
                seq, secs, nsecs = struct.unpack_from("<3I", msg._buff)
                stamp, value = secs + 1e-9 * nsecs, None
            elif topic == ESTIMATE_FLAGS_TOPIC:
                flags = json.loads(msg.data)
                seq, stamp, value = -1, flags["stamps"][0], flags.get("pairs_skipped")
            else:
                seq, stamp = int(msg.header.seq), msg.header.stamp.to_sec()
                value = None if extract is None else extract(msg)
            with self._lock:
                series = self.series[topic]
                series.stamp.append(stamp)
                series.arrival.append(arrival)
                series.seq.append(seq)
                series.value.append(value)
                if image and self.keep_images:
                    self._latest_images[topic] = msg._buff

        return record

    def latest_image(self, topic: str) -> Any:
        """The latest sensor_msgs/Image of a camera topic (needs ``keep_images``), or None."""
        with self._lock:
            buff = self._latest_images.get(topic)
        return None if buff is None else self._image_class().deserialize(buff)

    def counts(self) -> dict[str, int]:
        """Messages received so far, per topic."""
        with self._lock:
            return {topic: len(s.stamp) for topic, s in self.series.items()}

    def clear(self) -> None:
        """Forget everything recorded so far."""
        with self._lock:
            for topic in self.series:
                self.series[topic] = Series()

    def snapshot(self) -> dict[str, Series]:
        """A copy of everything recorded so far."""
        with self._lock:
            return {
                topic: Series(list(s.stamp), list(s.arrival), list(s.seq), list(s.value))
                for topic, s in self.series.items()
            }

    def close(self) -> None:
        """Unsubscribe from everything."""
        for sub in self._subscribers:
            sub.unregister()
        self._subscribers = []


class Driver:
    """Publishes a joint trajectory on the four command topics, as a coursework node did.

    Parameters
    ----------
    trajectory : callable
        ``t -> q`` (4,), rad, with ``t`` in s since :meth:`start`.
    rate : float
        Hz.
    """

    def __init__(self, trajectory: Callable[[float], Array], rate: float = 30.0) -> None:
        rospy = import_rospy()
        from std_msgs.msg import Float64

        from armvision.ros.interface import JOINT_COMMAND_TOPICS

        self.rospy = rospy
        self.trajectory = trajectory
        self.rate = rate
        self._float = Float64
        self._publishers = [
            rospy.Publisher(t, Float64, queue_size=10) for t in JOINT_COMMAND_TOPICS
        ]
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.t0 = 0.0

    def start(self) -> Driver:
        """Start publishing (in a thread); returns self."""
        self.t0 = time.time()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()
        return self

    def _loop(self) -> None:
        k = 0
        while not self._stop.is_set():
            q = self.trajectory(time.time() - self.t0)
            for pub, value in zip(self._publishers, q, strict=True):
                pub.publish(self._float(float(value)))
            k += 1
            self._stop.wait(max(0.0, self.t0 + k / self.rate - time.time()))

    def stop(self) -> None:
        """Stop publishing."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        for pub in self._publishers:
            pub.unregister()


def stamp_key(stamps: Array) -> Array:
    """Stamps as integer 0.1 ms keys (events are 1/150 s apart), to match them exactly."""
    return np.round(np.asarray(stamps) * 1e4).astype(np.int64)


@dataclass(frozen=True)
class LiveMetrics:
    """What a live run showed, over a window of stamps.

    Attributes
    ----------
    duration : float
        s, from the first to the last camera frame's arrival in the window.
    camera_rate : tuple of float
        Frames per second of camera 1 and camera 2 as they arrived (wall clock), Hz.
    lost_frames : tuple of int
        Frames of each camera published and never received (gaps in header.seq). The
        world never skips one; when it runs slower than real time its rate drops.
    world_behind_s : float
        Wall-clock time the world fell behind and did not make up (camera 1's stamps
        jump forward by it), s: 0 when it kept real time.
    pairs : int
        Stamps both cameras delivered.
    estimated_fraction : float
        Of those pairs, the fraction with an estimated joint state.
    latency_ms : dict
        Image-to-estimate latency (the estimate's arrival minus the later of its two
        images' arrivals here): ``median``, ``p95``, ``max``.
    capture_latency_ms : dict
        The estimate's arrival minus its stamp (the instant the images show).
    image_delay_ms : dict
        An image's arrival minus its stamp: rendering and transport.
    joint_state_rate : float
        As they arrived (wall clock), Hz.
    joint_error : ndarray, shape (N, 4)
        Estimated minus true q at each estimate's stamp (true q interpolated from
        /robot/joint_states; q1 wrapped), rad. Estimates between two joint states
        further apart than 1.5 / 50 s (where the world slowed down) are left out.
    estimate_stamp : ndarray, shape (N,)
        s.
    estimate_q : ndarray, shape (N, 4)
        rad.
    latency : ndarray, shape (M,)
        Image-to-estimate latency of each estimate of a complete pair, s, at
        ``latency_stamp`` (M,), s.
    """

    duration: float
    camera_rate: tuple[float, float]
    lost_frames: tuple[int, int]
    world_behind_s: float
    pairs: int
    estimated_fraction: float
    latency_ms: dict[str, float]
    capture_latency_ms: dict[str, float]
    image_delay_ms: dict[str, float]
    joint_state_rate: float
    joint_error: Array
    estimate_stamp: Array
    estimate_q: Array
    latency: Array
    latency_stamp: Array

    def summary(self) -> dict[str, Any]:
        """JSON-ready headline figures."""
        err = np.abs(self.joint_error)
        return {
            "duration_s": self.duration,
            "camera_rate_hz": list(self.camera_rate),
            "lost_frames": list(self.lost_frames),
            "world_behind_s": self.world_behind_s,
            "pairs": self.pairs,
            "estimated_fraction": self.estimated_fraction,
            "latency_ms": self.latency_ms,
            "capture_latency_ms": self.capture_latency_ms,
            "image_delay_ms": self.image_delay_ms,
            "joint_state_rate_hz": self.joint_state_rate,
            "joint_max_error_rad": err.max(axis=0).tolist() if len(err) else None,
            "joint_rmse_rad": np.sqrt(np.mean(self.joint_error**2, axis=0)).tolist()
            if len(err)
            else None,
        }


def _stats_ms(seconds: Array) -> dict[str, float]:
    if len(seconds) == 0:
        return {"median": float("nan"), "p95": float("nan"), "max": float("nan")}
    ms = 1e3 * np.asarray(seconds)
    return {
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "max": float(ms.max()),
    }


def _window(series: Series, start: float, stop: float) -> tuple[Array, Array, Array, Array]:
    stamp, arrival, value = series.arrays()
    seq = np.array(series.seq, dtype=np.int64)
    keep = (stamp >= start) & (stamp <= stop)
    return stamp[keep], arrival[keep], seq[keep], value[keep] if len(value) else value


def measure(
    series: Mapping[str, Series],
    start: float,
    stop: float,
    camera_rate: float = 30.0,
    joint_state_rate: float = 50.0,
) -> LiveMetrics:
    """Rates, losses, coverage, latency and accuracy of a run, over stamps in [start, stop].

    Raises
    ------
    ValueError
        The window holds no camera frames.
    """
    from armvision.kinematics import wrap_angle

    cams = [_window(series[t], start, stop) for t in CAMERA_TOPICS]
    if any(len(c[0]) < 2 for c in cams):
        raise ValueError(f"no camera frames between stamps {start:.3f} and {stop:.3f}")
    rates, lost = [], []
    for stamp, arrival, seq, _ in cams:
        order = np.argsort(stamp)
        arrival, seq = arrival[order], seq[order]
        rates.append(float((len(arrival) - 1) / (arrival.max() - arrival.min())))
        lost.append(int((np.diff(seq) - 1).clip(0).sum()))
    gaps = np.diff(np.sort(cams[0][0])) - 1.0 / camera_rate
    behind = float(gaps[gaps > 0.5 / camera_rate].sum())
    k1, k2 = stamp_key(cams[0][0]), stamp_key(cams[1][0])
    arrival1 = dict(zip(k1.tolist(), cams[0][1].tolist(), strict=True))
    arrival2 = dict(zip(k2.tolist(), cams[1][1].tolist(), strict=True))
    pairs = set(arrival1) & set(arrival2)

    e_stamp, e_arrival, _, e_q = _window(series[ESTIMATED_JOINT_STATE_TOPIC], start, stop)
    e_keys = stamp_key(e_stamp).tolist()
    matched = [i for i, k in enumerate(e_keys) if k in pairs]
    latency = [e_arrival[i] - max(arrival1[e_keys[i]], arrival2[e_keys[i]]) for i in matched]

    j_stamp, j_arrival, _, j_q = _window(series[JOINT_STATE_TOPIC], start - 0.1, stop + 0.1)
    order = np.argsort(j_stamp)
    j_stamp, j_q = j_stamp[order], j_q[order]
    error = np.zeros((0, 4))
    scored = np.zeros(len(e_stamp), bool)
    if len(e_stamp) and len(j_stamp) > 1:
        after = np.searchsorted(j_stamp, e_stamp).clip(1, len(j_stamp) - 1)
        scored = j_stamp[after] - j_stamp[after - 1] <= 1.5 / joint_state_rate
        true = np.column_stack([np.interp(e_stamp, j_stamp, j_q[:, i]) for i in range(4)])
        error = (e_q - true)[scored]
        error[:, 0] = wrap_angle(error[:, 0])
    j_in = (j_stamp >= start) & (j_stamp <= stop)
    j_arrival = j_arrival[order][j_in]
    js_rate = (
        float((len(j_arrival) - 1) / (j_arrival.max() - j_arrival.min()))
        if len(j_arrival) > 1
        else float("nan")
    )
    return LiveMetrics(
        duration=float(max(c[1].max() for c in cams) - min(c[1].min() for c in cams)),
        camera_rate=(rates[0], rates[1]),
        lost_frames=(lost[0], lost[1]),
        world_behind_s=behind,
        pairs=len(pairs),
        estimated_fraction=len({e_keys[i] for i in matched}) / max(1, len(pairs)),
        latency_ms=_stats_ms(np.array(latency)),
        capture_latency_ms=_stats_ms(e_arrival - e_stamp),
        image_delay_ms=_stats_ms(np.concatenate([c[1] - c[0] for c in cams])),
        joint_state_rate=js_rate,
        joint_error=error,
        estimate_stamp=e_stamp[scored],
        estimate_q=e_q[scored] if len(e_q) else np.zeros((0, 4)),
        latency=np.array(latency),
        latency_stamp=e_stamp[matched],
    )


@dataclass(frozen=True)
class FollowMetrics:
    """How closely the arm followed the sphere in a live run (true geometry).

    Attributes
    ----------
    t : ndarray, shape (N,)
        Stamps of the sphere's true positions (one per camera frame), s.
    ee, target : ndarray, shape (N, 3)
        True end effector (FK of /robot/joint_states, interpolated to ``t``) and sphere
        centre (/armvision/truth/target), base frame, m.
    distance : ndarray, shape (N,)
        m.
    reach_bound : ndarray, shape (N,)
        The least distance any controller could keep: the sphere's distance from the
        arm's reachable shell (zero when it is within reach), m.
    box : ndarray, shape (N, 3)
        True box centre (/armvision/truth/box), base frame, m.
    clearance : ndarray, shape (N,)
        Smallest true distance between any part of the arm and the box, m.
    """

    t: Array
    ee: Array
    target: Array
    distance: Array
    reach_bound: Array
    box: Array
    clearance: Array

    def summary(self) -> dict[str, Any]:
        """RMS and max of the distance and of its excess over the reach bound, m."""
        excess = self.distance - self.reach_bound
        return {
            "distance_m": {"rms": _rms(self.distance), "max": float(self.distance.max())},
            "excess_m": {"rms": _rms(excess), "max": float(excess.max())},
            "reach_bound_m": {"max": float(self.reach_bound.max())},
            "min_clearance_m": float(self.clearance.min()),
            "frames": len(self.t),
        }


def _rms(x: Array) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def follow_metrics(series: Mapping[str, Series], start: float, stop: float) -> FollowMetrics:
    """The true end effector against the true sphere over stamps in [start, stop].

    Raises
    ------
    ValueError
        No true sphere positions or joint states in the window.
    """
    from armvision import kinematics
    from armvision.control.clearance import clearance
    from armvision.control.servo import reach_bound
    from armvision.robot import make_arm
    from armvision.target_shapes import TARGETS

    arm = make_arm()
    t, _, _, target = _window(series[TRUE_TARGET_TOPIC], start, stop)
    b_t, _, _, box = _window(series[TRUE_BOX_TOPIC], start, stop)
    j_t, _, _, j_q = _window(series[JOINT_STATE_TOPIC], start - 0.1, stop + 0.1)
    if len(t) == 0 or len(j_t) < 2 or not np.array_equal(t, b_t):
        raise ValueError(f"no sphere positions or joint states between {start:.3f} and {stop:.3f}")
    order = np.argsort(j_t)
    q = np.column_stack([np.interp(t, j_t[order], j_q[order, i]) for i in range(4)])
    ee = np.array([kinematics.fk(arm, qi) for qi in q])
    bound = reach_bound(arm, target)
    gap = np.array(
        [clearance(arm, qi, bi, TARGETS.box_size).distance for qi, bi in zip(q, box, strict=True)]
    )
    return FollowMetrics(t, ee, target, np.linalg.norm(ee - target, axis=1), bound, box, gap)
