"""The robustness benchmark's scenes: the frames it renders and what camera 2 delivers.

Random single-frame poses of both arms (:func:`random_poses`, :func:`render_poses`),
how much of the targets is left to see under occluders (:func:`visible_under`), task
2.1's trajectory (:func:`render_trajectory`, images kept as PNG bytes,
:func:`pack`/:func:`unpack`), the seeded stream of each corruption (:func:`stream`), and
camera 2's time faults (:func:`camera2_source`, :class:`Camera2Fault`).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from armvision import corruptions
from armvision.camera import project
from armvision.sim import World
from armvision.sim.trajectories import task21
from armvision.tasks.robustness.plan import (
    FAULT_PERIOD,
    FAULT_START,
    MAX_Q1,
    MAX_Q234,
    MAX_TIME,
    TIME_FAMILIES,
)

Array = np.ndarray


@dataclass(frozen=True)
class Frame:
    """Both worlds' images at one instant, their truth, and the targets' visibility."""

    images: dict[str, tuple[Array, ...]]  # world -> (camera 1, camera 2)
    truth: dict[str, Any]
    visible: Array  # (2, 2): (sphere, box) x (camera 1, camera 2), colour world
    #: (2, 2, 64, 2) px: where the points ``visible`` is measured at fall in each view,
    #: and (2, 2, 64) whether each is seen (:meth:`World.visible_points`); None for the
    #: trajectory's frames.
    target_pixels: Array | None = None
    target_seen: Array | None = None


def random_poses(n: int, rng: np.random.Generator) -> tuple[Array, Array]:
    """``n`` colour-arm poses (n, 4) rad and the times (n,) s they are photographed at."""
    q = np.column_stack([rng.uniform(-MAX_Q1, MAX_Q1, n), rng.uniform(-MAX_Q234, MAX_Q234, (n, 3))])
    return q, rng.uniform(0.0, MAX_TIME, n)


def render_poses(q: Array, t: Array) -> list[Frame]:
    """Each pose in the colour world and (q1 = 0) in the black world, rendered once."""
    frames: dict[int, dict[str, Any]] = {i: {"images": {}, "truth": {}} for i in range(len(q))}
    with World("colour", targets=True) as colour, World("black", targets=True) as black:
        for i in range(len(q)):
            for name, world, pose in (
                ("colour", colour, q[i]),
                ("black", black, np.r_[0.0, q[i, 1:]]),
            ):
                world.set_time(float(t[i]))
                world.set_q(pose)
                frames[i]["images"][name] = world.render()
                frames[i]["truth"][name] = world.truth()
                if name == "colour":
                    points, seen = world.visible_points()
                    frames[i]["visible"] = seen[4:].mean(axis=-1)
                    frames[i]["target_pixels"] = np.stack(
                        [project(cam, points[4:]) for cam in world.cameras], axis=1
                    )
                    frames[i]["target_seen"] = seen[4:]
    return [Frame(**f) for f in frames.values()]


def visible_under(frame: Frame, family: str, severity: int, seed: int, pose: int) -> Array:
    """The targets' visible fractions (2, 2) once ``family``'s occluders cover them.

    An occluder family's shapes (:func:`armvision.corruptions.occluder_mask`, from the
    stream the corruption drew them from) hide the points they cover, as the arm does;
    every other family leaves ``frame.visible`` as it is.
    """
    if family not in corruptions.OCCLUDER_FAMILIES or frame.target_pixels is None:
        return frame.visible
    assert frame.target_seen is not None
    out = np.empty((2, 2))
    for c in range(2):
        shape = unpack(frame.images["colour"][c]).shape
        mask = corruptions.occluder_mask(
            shape, severity, stream(seed, family, severity, pose, "colour", c)
        )
        uv = frame.target_pixels[:, c]
        inside = np.all(np.isfinite(uv), axis=-1)
        px = np.where(inside[..., None], np.rint(uv), -1).astype(int)
        inside &= (px[..., 0] >= 0) & (px[..., 0] < shape[1])
        inside &= (px[..., 1] >= 0) & (px[..., 1] < shape[0])
        covered = np.zeros(inside.shape, dtype=bool)
        covered[inside] = mask[px[..., 1][inside], px[..., 0][inside]]
        out[:, c] = (frame.target_seen[:, c] & ~covered).mean(axis=-1)
    return out


def pack(image: Array) -> Array:
    """An image as lossless PNG bytes (1-D uint8), some 30 times smaller (see :func:`unpack`)."""
    ok, data = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return data


def unpack(image: Array) -> Array:
    """The BGR image of :func:`pack`'s bytes; an image already unpacked as it is."""
    if image.ndim == 3:
        return image
    out = cv2.imdecode(image, cv2.IMREAD_COLOR)
    if out is None:
        raise RuntimeError("PNG decoding failed")
    return np.asarray(out)


def render_trajectory(n: int, frame_rate: float) -> list[Frame]:
    """Task 2.1's path for ``n`` frames, both arms, the targets moving, light sweeping.

    The images are kept :func:`pack`-ed (90 frames of four 800 x 800 images would hold
    0.7 GB in every worker process).
    """
    out = []
    with World("colour", targets=True) as colour, World("black", targets=True) as black:
        for i in range(n):
            t = (i + 1) / frame_rate
            images, truths = {}, {}
            for name, world in (("colour", colour), ("black", black)):
                world.set_joint_command(task21(t))
                world.step(1.0 / frame_rate)
                images[name] = tuple(pack(image) for image in world.render())
                truths[name] = world.truth()
            out.append(Frame(images, truths, colour.visible_fractions()[4:]))
    return out


def stream(seed: int, *keys: int | str) -> np.random.Generator:
    """An independent, reproducible generator for one (family, severity, pose, camera)."""
    words = [seed] + [zlib.crc32(k.encode()) if isinstance(k, str) else int(k) for k in keys]
    return np.random.default_rng(words)


def camera2_source(family: str, k: int, i: int) -> int | None:
    """Which frame camera 2 delivers at frame ``i`` under a time fault (None: blank).

    ``lag``: frame ``i - k`` (frame 0 before that); ``repeat``: the last frame before the
    fault for the ``k`` faulty frames of each :data:`FAULT_PERIOD`; ``blank``: nothing.
    """
    if family not in TIME_FAMILIES:
        raise ValueError(f"unknown time fault {family!r}; the faults are {TIME_FAMILIES}")
    if family == "lag":
        return max(0, i - k)
    position = i % FAULT_PERIOD
    faulty = FAULT_START <= position < FAULT_START + k
    if not faulty:
        return i
    if family == "repeat":
        return i - (position - FAULT_START) - 1
    return None  # blank


class Camera2Fault:
    """A time fault of camera 2 in a running loop: what :func:`camera2_source` delivers.

    A :data:`~armvision.tasks.closed_loop.CameraFault`. A repeated or lagging frame keeps
    the stamp it was taken with; a blank one (all zero) has the current frame's.
    """

    def __init__(self, family: str, k: int) -> None:
        camera2_source(family, k, 0)  # checks the family
        self.family, self.k = family, k
        self._kept: dict[int, tuple[Array, float]] = {}

    def __call__(
        self, i: int, images: tuple[Array, Array], stamps: tuple[float, float]
    ) -> tuple[tuple[Array, Array], tuple[float, float]]:
        """The images and stamps of frame ``i`` as the faulty camera 2 delivers them."""
        self._kept[i] = (images[1], stamps[1])
        for old in [j for j in self._kept if j < i - FAULT_PERIOD - self.k]:
            del self._kept[old]
        source = camera2_source(self.family, self.k, i)
        if source is None:
            return (images[0], np.zeros_like(images[1])), stamps
        image, stamp = self._kept[source]
        return (images[0], image), (stamps[0], stamp)
