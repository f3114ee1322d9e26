"""Reading a ROS 1 bag: its camera topics, their images decoded, paired by header stamp."""

from __future__ import annotations

import heapq
import mmap
import os
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from armvision import record
from armvision.io import InputError
from armvision.replay.settings import (
    COMPRESSED_SUFFIX,
    COMPRESSED_TYPE,
    IMAGE_SHAPE,
    IMAGE_TYPE,
    TRUE_BOX_TOPIC,
    TRUE_TARGET_TOPIC,
    ReplaySettings,
)

Array = np.ndarray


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
