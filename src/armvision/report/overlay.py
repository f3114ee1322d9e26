"""Camera frames annotated with what the estimators saw, and GIFs of them.

Over each view: the estimated skeleton (J1, J2, J4 and the end effector joined by
lines), the estimated spheres' image circles, and the estimated target sphere and box,
all projected with the camera model (plus the measured calibration offset), so a viewer
sees at once where an estimate and the picture disagree.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import cv2
import numpy as np

from armvision import kinematics
from armvision.camera import CAMERAS, Camera, project, project_sphere
from armvision.robot import BASE_IN_WORLD, Arm, make_arm
from armvision.target_shapes import TARGETS

Array = np.ndarray

#: The part of each 800 x 800 view the arm and targets can reach (x0, y0, x1, y1), px.
WINDOW = (100, 140, 700, 660)

SKELETON = (255, 255, 255)
SPHERE = (255, 255, 0)  # cyan, BGR
TARGET = (255, 0, 255)  # magenta
BOX = (0, 255, 255)  # yellow


def _px(uv: Array, scale: float) -> tuple[int, int]:
    return int(round(uv[0] * scale)), int(round(uv[1] * scale))


def annotate_view(
    image: Array,
    cam: Camera,
    *,
    q: Array | None,
    offset_px: Array | None = None,
    target_base: Array | None = None,
    box_base: Array | None = None,
    arm: Arm | None = None,
    scale: float = 0.55,
    window: tuple[int, int, int, int] = WINDOW,
) -> Array:
    """The ``window`` of one camera image, scaled, with the estimates drawn over it."""
    arm = make_arm() if arm is None else arm
    x0w, y0w, x1w, y1w = window
    crop = image[y0w:y1w, x0w:x1w]
    out = cv2.resize(
        crop, (int((x1w - x0w) * scale), int((y1w - y0w) * scale)), interpolation=cv2.INTER_AREA
    )
    origin = np.array([x0w, y0w], dtype=float)

    def _pt(uv: Array, s: float) -> tuple[int, int]:
        return _px(uv - origin, s)

    if q is not None:
        shift = np.zeros(2) if offset_px is None else np.asarray(offset_px)
        joints = project(cam, kinematics.joint_positions(arm, q) + BASE_IN_WORLD) + shift
        for a, b in zip(joints[:-1], joints[1:], strict=True):
            cv2.line(out, _pt(a, scale), _pt(b, scale), (0, 0, 0), 3, cv2.LINE_AA)
            cv2.line(out, _pt(a, scale), _pt(b, scale), SKELETON, 1, cv2.LINE_AA)
        centres = kinematics.sphere_centres(arm, q) + BASE_IN_WORLD
        radii = np.array([s.radius for s in arm.spheres])
        uv, rho = project_sphere(cam, centres, radii)
        for c, r in zip(uv + shift, rho, strict=True):
            cv2.circle(out, _pt(c, scale), max(1, round(float(r) * scale)), SPHERE, 1, cv2.LINE_AA)
    if target_base is not None:
        uv, rho = project_sphere(
            cam, np.asarray(target_base) + BASE_IN_WORLD, TARGETS.sphere_radius
        )
        cv2.circle(
            out, _pt(uv, scale), max(2, round(float(rho) * scale) + 2), TARGET, 1, cv2.LINE_AA
        )
    if box_base is not None:
        half = np.asarray(TARGETS.box_size) / 2
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        corners = project(cam, np.asarray(box_base) + BASE_IN_WORLD + signs * half) - origin
        corners *= scale
        x0, y0 = np.floor(corners.min(axis=0)).astype(int) - 2
        x1, y1 = np.ceil(corners.max(axis=0)).astype(int) + 2
        cv2.rectangle(out, (int(x0), int(y0)), (int(x1), int(y1)), BOX, 1, cv2.LINE_AA)
    return out


def annotate_pair(
    images: Sequence[Array],
    *,
    q: Array | None,
    offsets_px: Array | None = None,
    target_base: Array | None = None,
    box_base: Array | None = None,
    arm: Arm | None = None,
    label: str = "",
    cameras: Sequence[Camera] = CAMERAS,
    scale: float = 0.55,
) -> Array:
    """Both views side by side, annotated, with a caption; BGR uint8."""
    views = [
        annotate_view(
            image,
            cam,
            q=q,
            offset_px=None if offsets_px is None else offsets_px[i],
            target_base=target_base,
            box_base=box_base,
            arm=arm,
            scale=scale,
        )
        for i, (image, cam) in enumerate(zip(images, cameras, strict=True))
    ]
    gap = np.full((views[0].shape[0], 4, 3), 255, np.uint8)
    pair = np.hstack([views[0], gap, views[1]])
    caption = np.full((22, pair.shape[1], 3), 40, np.uint8)
    if label:
        cv2.putText(
            caption,
            label,
            (8, 15),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
    return np.vstack([caption, pair])


#: Frames in the annotated GIF of a run (spread evenly over it).
GIF_FRAMES = 120


def gif_stride(n: int, frames: int = GIF_FRAMES) -> int:
    """Every how many of a run's ``n`` images one goes into its GIF (``frames`` of them).

    Frames ``0, stride, 2 stride, ...`` are kept: about ``frames`` of a long run, every
    image of a run shorter than ``frames``.
    """
    return max(1, n // frames)


def gif_bytes(frames: Sequence[Array], *, fps: float = 10.0) -> bytes:
    """An animated GIF of BGR frames (looping), as bytes."""
    from PIL import Image

    if not frames:
        raise ValueError("a GIF needs at least one frame")
    pictures = [
        Image.fromarray(cv2.cvtColor(f, cv2.COLOR_BGR2RGB)).quantize(
            colors=64, method=Image.Quantize.FASTOCTREE
        )
        for f in frames
    ]
    buffer = io.BytesIO()
    pictures[0].save(
        buffer,
        format="GIF",
        save_all=True,
        append_images=pictures[1:],
        duration=int(round(1000 / fps)),
        loop=0,
        disposal=1,
    )
    return buffer.getvalue()
