"""Replaying a ROS 1 bag: the estimators over recorded camera images, scored on its truth.

``armvision replay BAG --out DIR`` reads the two cameras of a bag (the original Gazebo
system's, a ``rosbag record`` of ``armvision ros world``, or ``armvision run --record``'s),
pairs them by header stamp, runs each method's joint estimator and target detector
(:mod:`armvision.vision.methods`) over the pairs in time order, and writes what they
estimated (``estimates.csv``, ``joints.png``, ``targets.png``) and, when the bag holds the
truth, how far off they were (``metrics.json``), all at once (:class:`~armvision.io.AtomicWriter`).

Camera topics (either transport, per camera; raw preferred when a bag has both):

==============================================  ===========================================
``/cameraN/robot/image_raw``                    sensor_msgs/Image, ``bgr8`` or ``rgb8``
``/cameraN/robot/image_raw/compressed``         sensor_msgs/CompressedImage, JPEG or PNG
==============================================  ===========================================

**Pairing.** The original's two camera nodes publish on their own, so a camera-2 image
can reach the bag a few frames after its camera-1 partner, and a frame of either can be
missing. Messages are read in bag order; each camera-1 image is paired with the camera-2
image nearest in header stamp within ``pair_tolerance_s`` (default half a frame at 30 Hz)
once every camera-2 image that could be nearer has been read; images without a partner
are counted, not estimated. Each camera's stamps must increase (a publisher that does not
stamp its images, or a bag of two runs, is refused with a message saying so).

**Truth** (for scoring only; the estimators never see it): ``/robot/joint_states``
(matched by the original's joint names, interpolated to the pair's stamp), the sphere and
box from ``/armvision/truth/{target,box}`` when the bag has them (``armvision ros
world``), else from the targets' position commands (``/target/...``, ``/target2/...``,
world frame, held from the last one sent by the pair's stamp; the box's y command less its
0.3 m offset; commands have no stamp, so their bag time is put on the stamps' clock by
the least difference of the images' bag times and stamps).
A bag written by armvision also holds armvision's own estimates
(``/armvision/joint_states_estimated``, ``/armvision/target``, ``/armvision/box``):
``metrics.json`` then says how far the replay's ``ours`` is from them. Stamped truth and
recorded estimates are taken at the pair's stamp, nearest within the pair tolerance.

**Priors.** Each estimator gets its own previous answer for the pair before as its prior
(``prior="previous"``). ``prior="command"`` instead moves that answer on by the joint
commands recorded in the bag, as armvision's closed loop does (the controller's own
command, which the joints' position controllers carry out), with the loop's fit settings:
the replay of a closed-loop run (tasks 3.2, 4.2) then repeats its estimates.

**Throughput** (``benchmarks/bench_replay.py``). Uncompressed bags are read in place
(a memory map) rather than copied out message by message; a thread reads, pairs and
decodes ahead of the estimators. With ``jobs > 1`` the pairs of the methods without
memory (the seed team's) are dealt out to extra processes, each reading the bag itself,
while this process runs the methods with memory (armvision's, which need the pair
before).
"""

from __future__ import annotations

import bisect
import dataclasses
import heapq
import math
import mmap
import os
import queue
import signal
import threading
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import cv2
import numpy as np

from armvision import record
from armvision.control.servo import predicted_q
from armvision.io import AtomicWriter, InputError, check_writable_dir
from armvision.kinematics import fk
from armvision.plugins import DEFAULT_TIMEOUT_S, Method, PluginJoints, PluginTargets
from armvision.robot import BASE_IN_WORLD, Variant, make_arm
from armvision.tasks.metrics import joint_stats, twin_flips
from armvision.vision.baseline.merge import NoAnswer
from armvision.vision.estimates import JointEstimate, NoRobotError, TargetEstimate
from armvision.vision.joints import FitSettings
from armvision.vision.methods import Vision, method_name

if TYPE_CHECKING:
    from matplotlib.figure import Figure

Array = np.ndarray
T = TypeVar("T")

#: The image size the estimators take (H, W), px.
IMAGE_SHAPE = (800, 800)
COMPRESSED_SUFFIX = "/compressed"
IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
#: Ground truth of the sphere and the box where the bag has them (``armvision ros world``).
TRUE_TARGET_TOPIC = "/armvision/truth/target"
TRUE_BOX_TOPIC = "/armvision/truth/box"
PRIORS = ("previous", "command")
#: The joint fit of armvision's closed loop (``tasks.closed_loop.JOINT_FIT``, the same
#: values; a test keeps them equal): used with ``prior="command"``.
LOOP_FIT = FitSettings(prior_sigma_rad=0.01)
#: Methods whose estimators keep no memory between pairs (``prev`` unused), so their
#: pairs can be split across processes.
MEMORYLESS = frozenset({"seed"})
#: Rough cost per pair of each method, ms (``benchmarks/bench_replay.py``), and of reading
#: one pair from the bag: only for splitting work across processes.
COST_MS = {"ours": 3.5, "seed": 8.0}
READ_COST_MS = 1.5
#: Pairs of a memoryless method are dealt to processes by pair index modulo this.
SHARES = 20
#: Bags with fewer images per camera are replayed in one process whatever ``jobs`` says:
#: a fresh process takes about a second to start (imports), the time of ~100 pairs.
PARALLEL_MIN_PAIRS = 300


@dataclass(frozen=True)
class ReplaySettings:
    """How a bag is replayed.

    Attributes
    ----------
    pair_tolerance_s : float, s
        Largest header-stamp difference of a camera-1 and a camera-2 image that are paired
        (half a frame at the cameras' 30 Hz).
    pair_wait_s : float, s
        How far (in stamps) one camera may run ahead of the other before its images are
        given up as unpaired: bounds the images held waiting when a camera stops.
    truth_gap_s : float, s
        Joint states are interpolated to a pair's stamp only between samples at most this
        far apart (and not extrapolated); other pairs are not scored.
    prior : {"previous", "command"}
        See the module docstring.
    variant : {"colour", "black"}
        The arm the images show.
    fixed_q1 : float or None, rad
        q1 is known to be this (tasks 2.1, 4.3: 0); None: estimated.
    """

    pair_tolerance_s: float = 0.5 / 30.0
    pair_wait_s: float = 1.0
    truth_gap_s: float = 0.1
    prior: str = "previous"
    variant: Variant = "colour"
    fixed_q1: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.pair_tolerance_s) and self.pair_tolerance_s > 0):
            raise InputError(
                f"the pair tolerance must be a positive number of seconds, "
                f"got {self.pair_tolerance_s:g}"
            )
        if self.prior not in PRIORS:
            raise InputError(f"unknown prior {self.prior!r}: use one of {', '.join(PRIORS)}")
        if self.variant not in ("colour", "black"):
            raise InputError(f"unknown variant {self.variant!r}: use colour or black")
        if self.fixed_q1 is not None and not -math.pi <= self.fixed_q1 <= math.pi:
            raise InputError(f"--fixed-q1 must be in [-pi, pi], got {self.fixed_q1:g}")


# -- methods -------------------------------------------------------------------------------


@dataclass(frozen=True)
class ReplayMethod:
    """A method replay runs: its name (a column) and how to make its estimators.

    Attributes
    ----------
    name : str
        The key of its columns and of its block in ``metrics.json``.
    vision : callable
        ``vision() -> Vision``: a fresh joint estimator and target detector (called once
        in every process that runs the method). Must be picklable (a module-level
        function or a ``functools.partial`` of one) when ``jobs > 1``.
    memoryless : bool
        Its estimators ignore ``prev``: its pairs may be split across processes.
    cost_ms : float
        Rough time per pair, ms, for splitting work.
    """

    name: str
    vision: Callable[[], Vision]
    memoryless: bool = False
    cost_ms: float = 5.0


@dataclass(frozen=True)
class _BuiltinVision:
    """``Vision.of`` for a built-in method (picklable, unlike a lambda)."""

    method: str
    variant: Variant
    fixed_q1: float | None
    settings: FitSettings | None

    def __call__(self) -> Vision:
        return Vision.of(self.method, self.variant, fixed_q1=self.fixed_q1, settings=self.settings)


def builtin_method(name: str, settings: ReplaySettings = ReplaySettings()) -> ReplayMethod:
    """The replay of a built-in method (``ours``, ``seed`` or its alias ``baseline``).

    Raises
    ------
    InputError
        An unknown name, or a plug-in spec (``NAME=module:factory``) this build cannot load.
    """
    if "=" in name:
        raise InputError(
            f"--method {name}: plug-in methods (NAME=module:factory) cannot be replayed by "
            f"this version; use ours or seed"
        )
    try:
        canonical = method_name(name)
    except ValueError as error:
        raise InputError(f"--method {name}: {error}") from None
    fit = LOOP_FIT if settings.prior == "command" and settings.variant == "colour" else None
    if canonical == "seed":
        fit = None  # their methods take no fit settings
        if settings.variant == "black" and settings.fixed_q1 not in (None, 0.0):
            raise InputError(
                f"--method {name} --variant black: their method assumes q1 = 0; give "
                "--fixed-q1 0 or leave it out"
            )
    vision = _BuiltinVision(canonical, settings.variant, settings.fixed_q1, fit)
    return ReplayMethod(
        name=name,
        vision=vision,
        memoryless=canonical in MEMORYLESS,
        cost_ms=COST_MS.get(canonical, 5.0),
    )


#: The methods replayed when none is named.
DEFAULT_METHODS = ("ours", "seed")
#: The ``--method`` values that name a built-in method.
BUILTIN = frozenset({"ours", "seed", "baseline"})
#: ``resolve(name, settings) -> ReplayMethod``: how a ``--method`` value becomes a method.
Resolver = Callable[[str, ReplaySettings], ReplayMethod]


def resolve_methods(
    names: Sequence[str] | None,
    settings: ReplaySettings,
    resolve: Resolver = builtin_method,
) -> list[ReplayMethod]:
    """The methods of the ``--method`` values (default :data:`DEFAULT_METHODS`).

    ``resolve`` turns one value into a method: :func:`builtin_method` knows ``ours`` and
    ``seed``; a resolver of plug-ins (``NAME=module:factory``) can be given instead.
    """
    return [resolve(name, settings) for name in (names or DEFAULT_METHODS)]


class _Absent:
    """The part a plug-in does not have: replay leaves its columns empty (not failed)."""

    def __init__(self, what: str) -> None:
        self.what = what

    def estimate(self, image1: Array, image2: Array, prev: Any = None, **_: Any) -> Any:
        raise NoAnswer(f"the plug-in has no {self.what}")


@dataclass(frozen=True)
class _PluginVision:
    """A plug-in's estimators, guarded (picklable: its parts import their factories)."""

    method: Method
    variant: Variant
    timeout_s: float

    def __call__(self) -> Vision:
        m = self.method
        joints: Any = (
            _Absent("joint estimator")
            if m.joints is None
            else PluginJoints(m.joints.make(), self.variant, self.timeout_s)
        )
        targets: Any = (
            _Absent("target detector")
            if m.targets is None
            else PluginTargets(m.targets.make(), self.timeout_s)
        )
        return Vision(joints, targets)


def plugin_resolver(plugins: Sequence[Method], timeout_s: float = DEFAULT_TIMEOUT_S) -> Resolver:
    """A resolver of the built-in methods and these plug-ins (``armvision run --method``).

    A plug-in replays its joint estimator and target detector, each guarded as in the
    tasks (a failed frame is counted, never stops the replay); a controller needs a
    closed loop, so a plug-in with only a controller is refused.
    """
    by_name = {m.name: m for m in plugins}

    def resolve(value: str, settings: ReplaySettings) -> ReplayMethod:
        method = by_name.get(value.partition("=")[0].strip())
        if method is None:
            return builtin_method(value, settings)
        if method.joints is None and method.targets is None:
            raise InputError(
                f"--method {value}: a controller alone cannot be replayed (it needs a closed "
                f"loop: armvision run --tasks 3.2 --method ...)"
            )
        if method.joints is not None and settings.variant not in method.joints.variants:
            raise InputError(
                f"--method {value}: its joint estimator handles the "
                f"{', '.join(method.joints.variants)} arm only, not --variant {settings.variant}"
            )
        return ReplayMethod(method.name, _PluginVision(method, settings.variant, timeout_s))

    return resolve


# -- reading the bag -----------------------------------------------------------------------


@dataclass(frozen=True)
class BagTopics:
    """What a bag holds that replay uses.

    Attributes
    ----------
    cameras : tuple of str
        The topic read for camera 1 and camera 2.
    transports : tuple of str
        ``"raw"`` or ``"compressed"``, each camera.
    counts : dict of str to int
        Messages per topic (the whole bag).
    """

    cameras: tuple[str, str]
    transports: tuple[str, str]
    counts: dict[str, int]


def _open_reader(bag: Path) -> Any:
    from rosbags.rosbag1 import Reader, ReaderError

    if bag.is_dir():
        raise InputError(f"{bag}: is a folder (give the path of a ROS 1 .bag file)")
    if not bag.is_file():
        raise InputError(f"{bag}: no such file (give the path of a ROS 1 .bag file)")
    reader = Reader(bag)
    try:
        reader.open()
    except ReaderError as error:
        raise InputError(
            f"{bag}: not a readable ROS 1 bag ({error}); give a bag written by rosbag record "
            "or armvision run --record"
        ) from None
    except OSError as error:
        raise InputError(f"{bag}: cannot be read ({error.strerror or error})") from None
    return reader


#: ROS 1 bag record ops (the bag format 2.0): message data and a connection record.
_OP_MSGDATA, _OP_CONNECTION = 0x02, 0x07


def _record_header(header: memoryview) -> tuple[int, int]:
    """The ``op`` and ``conn`` fields of a bag record header (``conn`` -1 if absent)."""
    op, conn, pos = -1, -1, 0
    while pos + 4 <= len(header):
        size = int.from_bytes(header[pos : pos + 4], "little")
        field_ = header[pos + 4 : pos + 4 + size]
        if field_[:3] == b"op=":
            op = field_[3]
        elif field_[:5] == b"conn=":
            conn = int.from_bytes(field_[5:9], "little")
        pos += 4 + size
    return op, conn


def _messages(reader: Any, connections: Sequence[Any], bag: Path) -> Iterator[tuple[Any, int, Any]]:
    """``reader.messages(connections)``, without copying when the bag is uncompressed.

    rosbags copies each message out of its chunk (three times for an 1.9 MB image); with
    uncompressed chunks (what ``armvision run --record`` and ``rosbag record`` write by
    default) the messages are read in place from a memory map of the file instead, found
    by the same index. The arrays deserialised from them keep the map alive.
    """
    from rosbags.rosbag1.reader import decompressors

    plain = decompressors["none"]
    if not all(chunk.decompressor is plain for chunk in reader.chunks.values()):
        yield from reader.messages(connections=connections)
        return
    with bag.open("rb") as file:
        if os.fstat(file.fileno()).st_size == 0:
            return
        view = memoryview(mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ))
    by_id = {c.id: c for c in reader.connections}
    for entry in heapq.merge(*(reader.indexes[c.id] for c in connections)):
        pos = reader.chunks[entry.chunk_pos].datapos + entry.offset
        while True:  # connection records may come first, as rosbags' reader allows
            size = int.from_bytes(view[pos : pos + 4], "little")
            op, conn = _record_header(view[pos + 4 : pos + 4 + size])
            pos += 4 + size
            length = int.from_bytes(view[pos : pos + 4], "little")
            pos += 4
            if op != _OP_CONNECTION:
                break
            pos += length
        if op != _OP_MSGDATA or conn not in by_id or pos + length > len(view):
            raise InputError(f"{bag}: a message record is corrupt (at byte {pos})")
        yield by_id[conn], entry.time, view[pos : pos + length]


def bag_topics(bag: str | Path) -> BagTopics:
    """The camera topics of ``bag`` and its message counts, checked.

    Raises
    ------
    InputError
        Not a file, not a ROS 1 bag, or without one of the two cameras (either transport).
    """
    bag = Path(bag)
    reader = _open_reader(bag)
    try:
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        for connection in reader.connections:
            counts[connection.topic] = counts.get(connection.topic, 0) + connection.msgcount
            types[connection.topic] = connection.msgtype
    finally:
        reader.close()
    cameras, transports = [], []
    for number, raw in enumerate(record.CAMERA_TOPICS, start=1):
        compressed = raw + COMPRESSED_SUFFIX
        if counts.get(raw, 0) and types[raw] == IMAGE_TYPE:
            cameras.append(raw)
            transports.append("raw")
        elif counts.get(compressed, 0) and types[compressed] == COMPRESSED_TYPE:
            cameras.append(compressed)
            transports.append("compressed")
        else:
            others = sorted(t for t, m in types.items() if m in (IMAGE_TYPE, COMPRESSED_TYPE))
            found = f"its image topics are {', '.join(others)}" if others else "it has none"
            raise InputError(
                f"{bag}: no camera {number} images ({raw} as sensor_msgs/Image or {compressed} "
                f"as sensor_msgs/CompressedImage); {found}"
            )
    return BagTopics((cameras[0], cameras[1]), (transports[0], transports[1]), counts)


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


#: Raw encodings replay takes, with their conversion to BGR (as the ROS bridge's
#: ``armvision.ros.interface.image_from_bytes``, which only the CLI may import).
_RAW_TO_BGR = {"bgr8": None, "rgb8": cv2.COLOR_RGB2BGR}


def _raw_image(message: Any, what: str) -> Array:
    """The BGR image of a sensor_msgs/Image (a view of its bytes for unpadded bgr8)."""
    encoding = str(message.encoding)
    height, width, step = int(message.height), int(message.width), int(message.step)
    if encoding not in _RAW_TO_BGR:
        raise InputError(f"{what}: image encoding {encoding!r} is not bgr8 or rgb8")
    if (height, width) != IMAGE_SHAPE:
        raise InputError(
            f"{what}: image is {width} x {height}, expected {IMAGE_SHAPE[1]} x "
            f"{IMAGE_SHAPE[0]} (the coursework cameras)"
        )
    data = np.asarray(message.data, dtype=np.uint8).reshape(-1)
    if step < 3 * width or data.size < height * step:
        raise InputError(
            f"{what}: image data has {data.size} bytes, step {step}: too few for "
            f"{width} x {height} x 3"
        )
    image = data[: height * step].reshape(height, step)[:, : 3 * width].reshape(height, width, 3)
    code = _RAW_TO_BGR[encoding]
    return image if code is None else cv2.cvtColor(image, code)


def decode_image(message: Any, msgtype: str, what: str) -> Array:
    """The BGR ``(800, 800, 3) uint8`` image of a sensor_msgs Image or CompressedImage.

    Raises
    ------
    InputError
        An encoding the estimators cannot use, data that does not decode, or another size.
    """
    if msgtype == IMAGE_TYPE:
        return _raw_image(message, what)
    form = str(message.format).lower()
    if form.startswith(("mono", "8uc1", "16uc1", "32fc1")) or "compresseddepth" in form:
        raise InputError(
            f"{what}: a {message.format!r} image; the estimators need colour (bgr8) images"
        )
    data = np.asarray(message.data, dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if image is None:
        raise InputError(f"{what}: compressed image ({message.format!r}) does not decode")
    if "compressed rgb8" in form:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    if image.shape[:2] != IMAGE_SHAPE:
        raise InputError(
            f"{what}: image is {image.shape[1]} x {image.shape[0]}, expected "
            f"{IMAGE_SHAPE[1]} x {IMAGE_SHAPE[0]} (the coursework cameras)"
        )
    return image


@dataclass
class _Pending:
    stamp: int
    index: int
    item: Any


class Pairer:
    """Pairs camera-1 and camera-2 images by stamp as they arrive (see the module docstring).

    Each camera's stamps must not go back. A camera-1 image is decided once a camera-2
    stamp beyond its own plus the tolerance has arrived (or camera 2 has ended, or camera
    1 has run ``wait_ns`` ahead of it): paired with the nearest unpaired camera-2 image
    within the tolerance, or left unpaired. Camera-2 images are likewise given up when
    camera 2 runs ``wait_ns`` ahead of every camera-1 image, so a camera that stops does
    not make the other's images pile up.

    Parameters
    ----------
    tolerance_ns : int, ns
    wait_ns : int, ns
        How far, in stamps, one camera may run ahead before the other's partner is given up.

    Examples
    --------
    >>> p = Pairer(10)
    >>> p.push(0, 100, "a") + p.push(0, 133, "b") + p.push(1, 102, "A") + p.push(1, 170, "C")
    [(100, 'a', 'A')]
    >>> p.finish(), p.unpaired
    ([], [1, 1])
    """

    def __init__(self, tolerance_ns: int, wait_ns: int = 1_000_000_000) -> None:
        self.tolerance_ns = tolerance_ns
        self.wait_ns = wait_ns
        self._queues: tuple[deque[_Pending], deque[_Pending]] = (deque(), deque())
        self._last = [-1, -1]
        self._count = [0, 0]
        self._ended = False
        #: Images of camera 1 and camera 2 left without a partner so far.
        self.unpaired = [0, 0]

    def push(self, camera: int, stamp: int, item: Any) -> list[tuple[int, Any, Any]]:
        """Add an image of ``camera`` (0 or 1); returns the pairs now decided.

        Each pair is ``(stamp of camera 1, item 1, item 2)``, in camera-1 stamp order.

        Raises
        ------
        InputError
            A stamp earlier than the camera's previous one.
        """
        if stamp == self._last[camera]:
            raise InputError(
                f"camera {camera + 1}'s image {self._count[camera] + 1} has the stamp of the one "
                f"before ({stamp / 1e9:.3f} s): replay pairs by header stamp, and this "
                "publisher does not stamp each image"
            )
        if stamp < self._last[camera]:
            raise InputError(
                f"camera {camera + 1}'s stamps go back at its image {self._count[camera] + 1} "
                f"({stamp / 1e9:.3f} s after {self._last[camera] / 1e9:.3f} s): a bag of more "
                "than one run? Split it (rosbag filter) and replay each part"
            )
        self._last[camera] = stamp
        self._queues[camera].append(_Pending(stamp, self._count[camera], item))
        self._count[camera] += 1
        return self._decide()

    def finish(self) -> list[tuple[int, Any, Any]]:
        """Decide what is left (the bag has ended)."""
        self._ended = True
        pairs = self._decide()
        self.unpaired[1] += len(self._queues[1])
        self._queues[1].clear()
        return pairs

    def _decide(self) -> list[tuple[int, Any, Any]]:
        ones, twos = self._queues
        tol = self.tolerance_ns
        pairs = []
        while ones:
            first = ones[0]
            while twos and twos[0].stamp < first.stamp - tol:
                twos.popleft()  # too early for this and every later camera-1 image
                self.unpaired[1] += 1
            waited = ones[-1].stamp - first.stamp > self.wait_ns
            if not (self._ended or waited or (twos and twos[-1].stamp > first.stamp + tol)):
                break  # a nearer camera-2 image may still come
            best = None
            for k, two in enumerate(twos):
                if two.stamp > first.stamp + tol:
                    break
                if best is None or abs(two.stamp - first.stamp) < abs(
                    twos[best].stamp - first.stamp
                ):
                    best = k
            ones.popleft()
            if best is None:
                self.unpaired[0] += 1
                continue
            for _ in range(best):  # earlier camera-2 images lost to a nearer one
                twos.popleft()
                self.unpaired[1] += 1
            partner = twos.popleft()
            pairs.append((first.stamp, first.item, partner.item))
        while not ones and twos and twos[-1].stamp - twos[0].stamp > self.wait_ns:
            twos.popleft()  # camera 1 has gone quiet: no partner for it is coming
            self.unpaired[1] += 1
        return pairs


@dataclass
class _Side:
    """The bag's non-image topics replay reads: truth, commands, recorded estimates."""

    joint_t: list[int] = field(default_factory=list)
    joint_q: list[Array] = field(default_factory=list)
    commands: dict[str, tuple[list[int], list[float]]] = field(default_factory=dict)
    points: dict[str, tuple[list[int], list[Array]]] = field(default_factory=dict)
    estimated_t: list[int] = field(default_factory=list)
    estimated_q: list[Array] = field(default_factory=list)
    #: Images of camera 1 and camera 2 left unpaired (set when the pairs are read).
    unpaired: list[int] = field(default_factory=lambda: [0, 0])
    #: Bag time less header stamp, the least over the camera images so far, ns: the bag's
    #: clock against the stamps' (0 in armvision's bags; wall time if ``rosbag record``
    #: ran without sim time). Float64 commands carry only bag time, so this maps them.
    clock_offset_ns: int | None = None


_COMMAND_TOPICS = (*record.JOINT_COMMANDS, *record.TARGET_COMMANDS, *record.BOX_COMMANDS)
_POINT_TOPICS = (TRUE_TARGET_TOPIC, TRUE_BOX_TOPIC, record.ESTIMATED_TARGET, record.ESTIMATED_BOX)


def _joint_vector(message: Any) -> Array | None:
    """q in the original's joint order from a JointState (None without all four joints)."""
    names = list(message.name)
    position = np.asarray(message.position, dtype=float)
    if not names and position.size == 4:
        return position
    try:
        return np.array([position[names.index(n)] for n in record.JOINT_NAMES])
    except (ValueError, IndexError):
        return None


@dataclass(frozen=True)
class Pair:
    """One camera pair as read from the bag."""

    index: int
    stamp_ns: int
    stamps_ns: tuple[int, int]
    messages: tuple[Any, Any]


def read_pairs(
    bag: Path, topics: BagTopics, settings: ReplaySettings, side: _Side | None = None
) -> Iterator[Pair]:
    """The bag's camera pairs in order (images still encoded); fills ``side`` on the way.

    After the iterator is exhausted, ``side.unpaired`` holds the unpaired counts.
    """
    from rosbags.typesys import Stores, get_typestore

    types = get_typestore(Stores.ROS1_NOETIC)
    wanted = {*topics.cameras}
    if side is not None:
        wanted |= {record.JOINT_STATES, record.ESTIMATED_JOINTS, *_COMMAND_TOPICS, *_POINT_TOPICS}
    pairer = Pairer(
        int(round(settings.pair_tolerance_s * 1e9)), int(round(settings.pair_wait_s * 1e9))
    )
    reader = _open_reader(bag)
    index = 0
    try:
        connections = [c for c in reader.connections if c.topic in wanted]
        for connection, bag_ns, raw in _messages(reader, connections, bag):
            topic = connection.topic
            if topic in topics.cameras:
                camera = topics.cameras.index(topic)
                message: Any = types.deserialize_ros1(raw, connection.msgtype)
                stamp = _stamp_ns(message.header)
                if side is not None:
                    offset = bag_ns - stamp
                    if side.clock_offset_ns is None or offset < side.clock_offset_ns:
                        side.clock_offset_ns = offset
                decided = pairer.push(camera, stamp, (stamp, connection.msgtype, message))
            else:
                assert side is not None
                _side_message(side, types, topic, connection.msgtype, raw, bag_ns)
                continue
            for stamp, one, two in decided:
                yield Pair(index, stamp, (one[0], two[0]), ((one[1], one[2]), (two[1], two[2])))
                index += 1
        for stamp, one, two in pairer.finish():
            yield Pair(index, stamp, (one[0], two[0]), ((one[1], one[2]), (two[1], two[2])))
            index += 1
    finally:
        reader.close()
    if side is not None:
        side.unpaired = list(pairer.unpaired)


def _side_message(side: _Side, types: Any, topic: str, msgtype: str, raw: Any, ns: int) -> None:
    message = types.deserialize_ros1(raw, msgtype)
    if topic in (record.JOINT_STATES, record.ESTIMATED_JOINTS):
        q = _joint_vector(message)
        if q is None:
            return
        stamp = _stamp_ns(message.header)
        if topic == record.JOINT_STATES:
            side.joint_t.append(stamp)
            side.joint_q.append(q)
        else:
            side.estimated_t.append(stamp)
            side.estimated_q.append(q)
    elif topic in _POINT_TOPICS:
        stamp = _stamp_ns(message.header)
        p = message.point
        times, values = side.points.setdefault(topic, ([], []))
        times.append(stamp)
        values.append(np.array([p.x, p.y, p.z], dtype=float))
    elif msgtype == "std_msgs/msg/Float64":
        times_c, values_c = side.commands.setdefault(topic, ([], []))
        times_c.append(ns)  # Float64 has no header: bag time
        values_c.append(float(message.data))


# -- estimating ----------------------------------------------------------------------------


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


# -- the whole replay ----------------------------------------------------------------------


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
        Processes (1: this one). Each reads the bag; see :func:`plan_units`. Bags of fewer
        than :data:`PARALLEL_MIN_PAIRS` images a camera use one.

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
    units = plan_units(methods, jobs)
    if len(units) == 1:
        results = [_run_unit(bag, topics, settings, units[0], True)]
    else:
        # This process runs the first unit (the methods with memory) while fresh processes
        # (spawned: no state of this one inherited) run the others. They ignore Ctrl-C:
        # this process handles it, and leaving the block ends them (Pool.terminate).
        context = get_context("spawn")
        with context.Pool(len(units) - 1, initializer=_worker_start) as pool:
            pending = [
                pool.apply_async(_run_unit, (bag, topics, settings, unit, False))
                for unit in units[1:]
            ]
            results = [_run_unit(bag, topics, settings, units[0], True)]
            results += [p.get() for p in pending]
    result = _merge(results, names)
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


# -- scores and files ----------------------------------------------------------------------


def _distance_stats(estimate: Array, true: Array) -> dict[str, Any]:
    """RMSE and largest of the 3D distance where both are known (None: no such pair)."""
    d = np.linalg.norm(estimate - true, axis=1)
    d = d[np.isfinite(d)]
    if not d.size:
        return {"rmse": None, "max": None, "frames": 0}
    return {"rmse": float(np.sqrt(np.mean(d**2))), "max": float(d.max()), "frames": int(d.size)}


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _json_stats(block: dict[str, Any]) -> dict[str, Any]:
    return {k: _finite_or_none(v) if isinstance(v, float) else v for k, v in block.items()}


def metrics(result: Replay) -> dict[str, Any]:
    """``metrics.json``: the pairs, each method's failures and, with truth, its errors.

    Joint errors are as task 2.1's (per joint RMSE, max, p95, rad, q1 wrapped), over the
    pairs where both the estimate and the truth exist; target and box errors as 2.2's
    (RMSE and largest distance, m).
    """
    n = len(result.t)
    truth = result.truth
    joints = (2, 3, 4) if result.settings.fixed_q1 is not None else (1, 2, 3, 4)
    out: dict[str, Any] = {
        "bag": str(result.bag),
        "pairs": n,
        "unpaired": {"camera1": result.unpaired[0], "camera2": result.unpaired[1]},
        "pair_tolerance_s": result.settings.pair_tolerance_s,
        "camera_topics": list(result.topics.cameras),
        "transports": list(result.topics.transports),
        "duration_s": float(result.t[-1]) if n else 0.0,
        "variant": result.settings.variant,
        "fixed_q1": result.settings.fixed_q1,
        "prior": result.settings.prior,
        "methods": list(result.methods),
        "truth": {
            "joints": record.JOINT_STATES if truth.q is not None else None,
            "target": truth.target_source,
            "box": truth.box_source,
        },
        "scored": truth.q is not None or truth.target is not None,
    }
    ee_true = None
    if truth.q is not None:
        arm = make_arm(result.settings.variant)
        ee_true = np.array(
            [fk(arm, q) if np.isfinite(q).all() else np.full(3, np.nan) for q in truth.q]
        ).reshape(-1, 3)
    for name, s in result.methods.items():
        block: dict[str, Any] = {
            "no_answer_frames": int(np.count_nonzero(s.no_answer)),
            "no_robot_frames": int(np.count_nonzero(s.no_robot)),
            "flagged_frames": int(np.count_nonzero(s.flagged)),
            "lost_frames": int(np.count_nonzero(np.isnan(s.target[:, 0]))),
        }
        if truth.q is not None and ee_true is not None:
            ok = np.isfinite(s.q).all(axis=1) & np.isfinite(truth.q).all(axis=1)
            block |= {
                k: _json_stats(v) for k, v in joint_stats(s.q[ok], truth.q[ok], joints).items()
            }
            block["joint_frames"] = int(np.count_nonzero(ok))
            block["twin_flips"] = twin_flips(s.q[ok], truth.q[ok]) if ok.any() else 0
            block["ee"] = _distance_stats(s.ee, ee_true)
        if truth.target is not None:
            block["target"] = _distance_stats(s.target, truth.target)
        if truth.box is not None:
            block["box"] = _distance_stats(s.box, truth.box)
        out[name] = block
    recorded: dict[str, Any] = {}
    for name, s in result.methods.items():
        if method_name_or_none(name) != "ours":
            continue
        if result.recorded_q is not None:
            d = np.abs(s.q - result.recorded_q)
            finite = np.isfinite(d)
            recorded["q_max_abs_rad"] = float(d[finite].max()) if finite.any() else None
            recorded["q_frames"] = int(np.count_nonzero(np.isfinite(d).all(axis=1)))
        for key, series in (("target", result.recorded_target), ("box", result.recorded_box)):
            if series is not None:
                dist = _distance_stats(getattr(s, key), series)
                recorded[f"{key}_max_m"] = dist["max"]
        if recorded:
            out["replay_vs_recorded"] = {"method": name, **recorded}
        break
    return out


def method_name_or_none(name: str) -> str | None:
    """The canonical built-in name of ``name``, or None for another method."""
    try:
        return method_name(name)
    except ValueError:
        return None


def columns(result: Replay) -> dict[str, Array]:
    """The columns of ``estimates.csv`` (one row per pair)."""
    cols: dict[str, Array] = {
        "t": result.t,
        "stamp1_ns": result.stamps_ns[:, 0],
        "stamp2_ns": result.stamps_ns[:, 1],
    }
    truth = result.truth
    if truth.q is not None:
        for j in range(4):
            cols[f"q{j + 1}_true"] = truth.q[:, j]
    for key, series in (("sphere", truth.target), ("box", truth.box)):
        if series is not None:
            for k, axis in enumerate("xyz"):
                cols[f"{key}_true_{axis}"] = series[:, k]
    for name, s in result.methods.items():
        for j in range(4):
            cols[f"{name}_q{j + 1}"] = s.q[:, j]
        for key, series in (("ee", s.ee), ("sphere", s.target), ("box", s.box)):
            for k, axis in enumerate("xyz"):
                cols[f"{name}_{key}_{axis}"] = series[:, k]
        cols[f"{name}_flagged"] = s.flagged.astype(int)
        cols[f"{name}_no_answer"] = s.no_answer.astype(int)
    return cols


def csv_text(cols: dict[str, Array]) -> str:
    """Comma-separated columns with a header row; NaN as an empty field."""

    def cell(x: Any) -> str:
        if isinstance(x, (int, np.integer)):
            return str(int(x))
        x = float(x)
        return repr(x) if math.isfinite(x) else ""

    names = list(cols)
    rows = zip(*(cols[k] for k in names), strict=True)
    lines = [",".join(names), *(",".join(cell(x) for x in row) for row in rows)]
    return "\n".join(lines) + "\n"


_COLOURS = ("#1f5fbf", "#e07b00", "#2a9d4b", "#9b3bb5", "#b00020")


def _figure(rows: int) -> tuple[Figure, Array]:
    from matplotlib.figure import Figure  # only when writing: worker processes start faster

    fig = Figure(figsize=(8.0, 1.9 * rows + 0.6), dpi=110, layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True))
    return fig, axes


def joints_figure(result: Replay) -> Figure:
    """q1..q4 of every method over time, with the truth when the bag has it."""
    fig, axes = _figure(4)
    for j, ax in enumerate(axes):
        if result.truth.q is not None:
            ax.plot(result.t, result.truth.q[:, j], color="#222222", lw=1.2, label="true")
        for (name, s), colour in zip(result.methods.items(), _COLOURS, strict=False):
            ax.plot(result.t, s.q[:, j], color=colour, lw=0.9, label=name)
        ax.set_ylabel(f"q{j + 1} (rad)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=4)
    axes[0].set_title(f"joint angles replayed from {result.bag.name}", fontsize=10)
    axes[-1].set_xlabel("t (s)")
    return fig


def targets_figure(result: Replay) -> Figure:
    """The sphere's (solid) and the box's (dashed) x, y, z by every method, and true."""
    fig, axes = _figure(3)
    for k, (ax, axis) in enumerate(zip(axes, "xyz", strict=True)):
        for key, ls, true in (
            ("target", "-", result.truth.target),
            ("box", "--", result.truth.box),
        ):
            label = "sphere" if key == "target" else "box"
            if true is not None:
                ax.plot(result.t, true[:, k], color="#222222", lw=1.2, ls=ls, label=f"{label} true")
            for (name, s), colour in zip(result.methods.items(), _COLOURS, strict=False):
                values = getattr(s, key)[:, k]
                ax.plot(result.t, values, color=colour, lw=0.9, ls=ls, label=f"{label} {name}")
        ax.set_ylabel(f"{axis} (m, base)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[0].set_title(f"target sphere and box replayed from {result.bag.name}", fontsize=10)
    axes[-1].set_xlabel("t (s)")
    return fig


def write(result: Replay, out: str | Path) -> list[Path]:
    """Write ``estimates.csv``, ``metrics.json``, ``joints.png`` and ``targets.png`` at once.

    Returns the paths written.
    """
    with AtomicWriter(out) as writer:
        writer.write_text("estimates.csv", csv_text(columns(result)))
        writer.write_json("metrics.json", metrics(result))
        for name, figure in (
            ("joints.png", joints_figure(result)),
            ("targets.png", targets_figure(result)),
        ):
            figure.savefig(writer.temp_path(name), format="png")
    return writer.committed


def check_out(out: str | Path) -> Path:
    """Refuse an ``--out`` that cannot be written, before any work (creates nothing)."""
    return check_writable_dir(out)


def default_jobs() -> int:
    """Processes to use when not told: up to 2 of the cores this process may use."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return max(1, min(2, cores))


def summary(result: Replay, written: Sequence[Path]) -> str:
    """What ``armvision replay`` prints: pairs, unpaired images, files, headline errors."""
    one, two = result.unpaired
    lines = [
        f"replayed {len(result.t)} camera pairs from {result.bag} "
        f"({one} camera 1 and {two} camera 2 images unpaired) with {', '.join(result.methods)}"
    ]
    scores = metrics(result)
    for name in result.methods:
        block = scores[name]
        parts = []
        joints = [k for k in ("q1", "q2", "q3", "q4") if k in block]
        if joints:
            worst = [block[k]["rmse"] for k in joints if block[k]["rmse"] is not None]
            if worst:
                parts.append(f"joint RMSE up to {max(worst):.3f} rad")
        if "target" in block and block["target"]["rmse"] is not None:
            parts.append(f"sphere RMSE {block['target']['rmse']:.3f} m")
        if block["no_answer_frames"]:
            parts.append(f"{block['no_answer_frames']} pairs without an answer")
        if parts:
            lines.append(f"  {name}: " + ", ".join(parts))
    if written:
        folder = written[0].parent
        lines.append(f"wrote {', '.join(p.name for p in written)} to {folder}")
    return "\n".join(lines)
