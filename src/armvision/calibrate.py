"""``armvision calibrate``: both cameras from images of the arm, written as a camera file.

The command's logic; the fit itself is :mod:`armvision.vision.calibration`. FRAMES is
either a folder whose subfolders each hold ``camera1.png`` and ``camera2.png`` (what
``armvision render --out`` writes), or a ROS 1 bag with the original camera topics
(``/camera1/robot/image_raw``, ``/camera2/robot/image_raw``; images of the two paired by
their header stamps). Every input is checked before anything is fitted, and the camera
file is written (under a temporary name, then renamed) only when the frames determine
the cameras.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TextIO

import numpy as np

from armvision.camera import CAMERAS, Camera
from armvision.camera_file import CAMERA_NAMES, cameras_to_dict, read_cameras
from armvision.io import AtomicWriter, InputError, check_image, read_image
from armvision.record import CAMERA_TOPICS

Array = np.ndarray
#: Frame pairs a bag's stamps may differ by and still pair, s (half a 30 Hz frame).
PAIR_TOLERANCE_S = 1 / 60


def folder_frames(folder: Path) -> list[tuple[Array, Array]]:
    """The image pairs of FRAMES' subfolders, in name order.

    Raises
    ------
    InputError
        No subfolder holds a pair, a subfolder holds only one of the two, or an image is
        unreadable or not 800 x 800 BGR.
    """
    pairs = []
    for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
        have = [(sub / f"{name}.png").is_file() for name in CAMERA_NAMES]
        if not any(have):
            continue
        if not all(have):
            missing = CAMERA_NAMES[have.index(False)]
            raise InputError(
                f"{sub} has no {missing}.png: each frame folder needs camera1.png and "
                "camera2.png (what armvision render --out writes)"
            )
        pairs.append((read_image(sub / "camera1.png"), read_image(sub / "camera2.png")))
    if not pairs:
        raise InputError(
            f"{folder} has no frames: give a folder whose subfolders each hold camera1.png "
            "and camera2.png (what armvision render --out writes), or a ROS 1 bag"
        )
    return pairs


def _image(msg: Any, where: str) -> Array:
    encoding = str(msg.encoding)
    if encoding not in ("bgr8", "rgb8"):
        raise InputError(f"{where}: image encoding {encoding}; expected bgr8 (or rgb8)")
    data = np.frombuffer(bytes(msg.data), np.uint8)
    if data.size != int(msg.height) * int(msg.width) * 3:
        raise InputError(f"{where}: {data.size} bytes for a {msg.width} x {msg.height} image")
    image = data.reshape(int(msg.height), int(msg.width), 3)
    if encoding == "rgb8":
        image = image[..., ::-1]
    image = np.ascontiguousarray(image)
    check_image(image, where)
    return image


def bag_frames(path: Path, max_frames: int) -> list[tuple[Array, Array]]:
    """Image pairs of a ROS 1 bag's two camera topics, at most ``max_frames`` (evenly spread).

    Raises
    ------
    InputError
        Not a readable bag, a camera topic missing, no pairs within half a frame, or an
        image of the wrong size or encoding.
    """
    try:
        from rosbags.rosbag1 import Reader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as error:  # pragma: no cover - rosbags is a dependency
        raise InputError(f"reading bags needs the rosbags package ({error})") from None
    store = get_typestore(Stores.ROS1_NOETIC)
    stamps: dict[str, list[tuple[float, Any, Any]]] = {t: [] for t in CAMERA_TOPICS}
    try:
        with Reader(path) as reader:
            connections = [c for c in reader.connections if c.topic in CAMERA_TOPICS]
            missing = sorted(set(CAMERA_TOPICS) - {c.topic for c in connections})
            if missing:
                raise InputError(
                    f"{path} has no {' or '.join(missing)}: calibration needs both cameras' "
                    "images on the original topics"
                )
            # Headers first (cheap); images decoded only for the pairs kept.
            for conn, _, raw in reader.messages(connections=connections):
                msg: Any = store.deserialize_ros1(raw, conn.msgtype)
                t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
                stamps[conn.topic].append((t, msg, conn))
    except InputError:
        raise
    except Exception as error:  # rosbags raises its own types for a damaged file
        raise InputError(
            f"{path}: not a readable ROS 1 bag ({type(error).__name__}: {error})"
        ) from None
    one, two = (sorted(stamps[t], key=lambda m: m[0]) for t in CAMERA_TOPICS)
    times_two = np.array([m[0] for m in two])
    pairs = []
    for t, msg, _ in one:
        if not len(times_two):
            break
        j = int(np.argmin(np.abs(times_two - t)))
        if abs(times_two[j] - t) <= PAIR_TOLERANCE_S:
            pairs.append((msg, two[j][1], t))
    if not pairs:
        raise InputError(
            f"{path}: no camera1 and camera2 images within {1000 * PAIR_TOLERANCE_S:.0f} ms "
            "of each other: give a bag of the original camera topics"
        )
    keep = np.unique(
        np.linspace(0, len(pairs) - 1, min(max_frames, len(pairs))).round().astype(int)
    )
    return [
        (
            _image(pairs[k][0], f"{path} {CAMERA_TOPICS[0]} at {pairs[k][2]:.3f} s"),
            _image(pairs[k][1], f"{path} {CAMERA_TOPICS[1]} at {pairs[k][2]:.3f} s"),
        )
        for k in keep
    ]


def check_out(out: Path) -> None:
    """Raise :class:`InputError` unless ``out`` can be written as a camera file."""
    if out.is_dir():
        raise InputError(f"--out {out} is a folder: give a file name, e.g. cameras.json")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"--out {out}: no folder {parent} (create it first)")


def _describe(start: tuple[Camera, ...], result: Any, stream: TextIO) -> None:
    from armvision.vision.calibration import rotation_angle

    w = stream.write
    w(
        f"calibrated from {result.frames} frames ({result.points} silhouette points, "
        f"{result.rounds} rounds, {result.gauge}); residual RMS "
        f"{result.residual_px_before:.3f} px before, {result.residual_px_after:.3f} px after"
        + (
            f"; outlines then held between {result.edge_pixels} edge pixels, which moved "
            f"the cameras by a chi-square of {result.edge_move_chi2:.1f} under the first "
            "fit's sigmas\n"
            if result.edge_pixels
            else "\n"
        )
    )
    for k, (name, s0, cam, sig) in enumerate(
        zip(CAMERA_NAMES, start, result.cameras, result.sigma, strict=True)
    ):
        moved = cam.C - s0.C
        turned = np.degrees(rotation_angle(s0.R, cam.R))
        chi2 = (
            f" (the fitted move's chi-square {result.move_chi2[k]:.1f}; "
            f"significant from {result.move_chi2_bound[k]:.1f})"
        )
        if not result.kept[k]:
            w(f"{name}: moved{chi2}\n")
        elif result.move_chi2_bound[k] > 0:
            w(f"{name}: kept at the start, the frames do not show it moved{chi2}\n")
        else:
            w(f"{name}: held at the start\n")
        w(
            "  position_world  "
            + "  ".join(
                f"{x:.4f} +- {1000 * s:.1f} mm" for x, s in zip(cam.C, sig.position_m, strict=True)
            )
            + f"   (moved {1000 * np.linalg.norm(moved):.1f} mm)\n"
        )
        w(
            "  rotation        turned "
            f"{turned:.4f} deg from the start; sigma about world x, y, z "
            + ", ".join(f"{np.degrees(s):.4f}" for s in sig.rotation_rad)
            + " deg\n"
        )
        w(
            f"  f_px            {cam.f:.3f} +- {cam.f * sig.focal:.3f} px "
            f"({100 * (cam.f / s0.f - 1):+.3f} % from the start)\n"
        )


def run(
    frames_path: str | Path,
    out: str | Path,
    *,
    start: str | Path | None = None,
    fixed_q1: float | None = None,
    max_frames: int = 40,
    stream: TextIO,
) -> int:
    """The ``calibrate`` command: check, fit, print, write (see the module).

    Raises
    ------
    InputError
        Bad input or frames from which the cameras cannot be determined; nothing written.
    """
    from armvision.vision.calibration import CalibrationError, calibrate

    frames_path, out = Path(frames_path), Path(out)
    if max_frames < 3:
        raise InputError(f"--max-frames must be at least 3, got {max_frames}")
    if fixed_q1 is not None and not -np.pi <= fixed_q1 <= np.pi:
        raise InputError(f"--fixed-q1 must be in [-pi, pi], got {fixed_q1:g}")
    check_out(out)
    start_cams: tuple[Camera, Camera] = (
        (CAMERAS[0], CAMERAS[1]) if start is None else read_cameras(start)
    )
    if frames_path.is_dir():
        pairs = folder_frames(frames_path)
        if len(pairs) > max_frames:
            keep = np.linspace(0, len(pairs) - 1, max_frames).round().astype(int)
            pairs = [pairs[k] for k in np.unique(keep)]
    elif frames_path.is_file():
        pairs = bag_frames(frames_path, max_frames)
    else:
        raise InputError(
            f"{frames_path}: no such folder or bag (give a folder of frame folders or a ROS 1 bag)"
        )
    try:
        result = calibrate(pairs, start_cams, fixed_q1=fixed_q1)
    except CalibrationError as error:
        raise InputError(f"{error}; nothing written") from None
    _describe(start_cams, result, stream)
    data = cameras_to_dict(result.cameras)
    data["calibration"] = {
        "frames": result.frames,
        "points": result.points,
        "start": "nominal (SPEC section 2)" if start is None else str(start),
        "fixed_q1": fixed_q1,
        "gauge": result.gauge,
        "residual_px_before": result.residual_px_before,
        "residual_px_after": result.residual_px_after,
        "edge_pixels": result.edge_pixels,
        "edge_move_chi2": result.edge_move_chi2,
        "kept": dict(zip(CAMERA_NAMES, result.kept, strict=True)),
        "move_chi2": dict(zip(CAMERA_NAMES, result.move_chi2, strict=True)),
        "move_chi2_bound": dict(zip(CAMERA_NAMES, result.move_chi2_bound, strict=True)),
        "sigma": {
            name: {
                "position_m": sig.position_m,
                "rotation_rad": sig.rotation_rad,
                "focal": sig.focal,
            }
            for name, sig in zip(CAMERA_NAMES, result.sigma, strict=True)
        },
    }
    parent = out.parent if str(out.parent) else Path(".")
    with AtomicWriter(parent) as writer:
        writer.write_json(out.name, data)
    stream.write(f"wrote {out}\n")
    return 0
