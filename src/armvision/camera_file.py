"""The camera file: both cameras' poses and intrinsics as JSON, checked where it enters.

The file holds one object per camera, ``camera1`` and ``camera2``::

    {
      "camera1": {
        "position_world": [18.0, 0.0, 6.0],
        "R_world_to_cam": [[0, 1, 0], [0, 0, -1], [-1, 0, 0]],
        "f_px": 476.7...,
        "principal_px": [399.5, 399.5],
        "size_px": [800, 800]
      },
      "camera2": {...}
    }

``position_world`` is the optical centre, m, world frame; ``R_world_to_cam`` the rotation
into OpenCV's camera frame (x right, y down, z along the optical axis), so
``p_cam = R_world_to_cam (p_world - position_world)``; ``f_px`` the focal length, px
(square pixels); ``principal_px`` ``(u, v)`` in 0-based pixel-centre coordinates;
``size_px`` ``[width, height]``, px (the coursework's 800 x 800). Other keys (what
``armvision calibrate`` adds: ``calibration``) are kept out of the cameras and ignored.
The nominal cameras written this way (:func:`cameras_to_dict` of
:data:`~armvision.camera.CAMERAS`) read back as exactly those cameras.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from armvision.camera import CAMERAS, Camera
from armvision.io import InputError

#: The cameras a file holds, in order.
CAMERA_NAMES = ("camera1", "camera2")
#: The keys of each camera's object.
CAMERA_KEYS = ("position_world", "R_world_to_cam", "f_px", "principal_px", "size_px")
#: The image size every estimator assumes, px (width, height).
SIZE_PX = (800, 800)
#: How far ``R_world_to_cam`` may be from a rotation: max |R R^T - I| and |det R - 1|.
ROTATION_TOLERANCE = 1e-6


def camera_to_dict(cam: Camera) -> dict[str, Any]:
    """One camera as the file's object (floats kept exactly: JSON writes their repr)."""
    return {
        "position_world": [float(x) for x in cam.centre_world],
        "R_world_to_cam": [[float(x) for x in row] for row in cam.R_world_to_cam],
        "f_px": float(cam.f),
        "principal_px": [float(cam.cx), float(cam.cy)],
        "size_px": [int(cam.width), int(cam.height)],
    }


def cameras_to_dict(cameras: tuple[Camera, ...] = CAMERAS) -> dict[str, Any]:
    """Both cameras as the file's JSON object."""
    if len(cameras) != len(CAMERA_NAMES):
        raise ValueError(f"a camera file holds {len(CAMERA_NAMES)} cameras, got {len(cameras)}")
    return {name: camera_to_dict(c) for name, c in zip(CAMERA_NAMES, cameras, strict=True)}


def _numbers(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where} must be numbers of shape {shape}, got {value!r}") from None
    if arr.shape != shape:
        raise InputError(f"{where} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{where} must be finite, got {arr.tolist()}")
    return arr


def camera_from_dict(name: str, data: Any, where: str = "camera file") -> Camera:
    """One camera from the file's object for ``name``.

    Raises
    ------
    InputError
        A key is missing, a value has the wrong shape, is not finite, the matrix is not a
        rotation, the focal length is not positive or the size is not 800 x 800.
    """
    at = f"{where}: {name}"
    if not isinstance(data, dict):
        raise InputError(f"{at} must be an object with keys {', '.join(CAMERA_KEYS)}")
    missing = [k for k in CAMERA_KEYS if k not in data]
    if missing:
        raise InputError(
            f"{at} has no {', '.join(missing)} (each camera needs {', '.join(CAMERA_KEYS)})"
        )
    position = _numbers(data["position_world"], (3,), f"{at}.position_world")
    R = _numbers(data["R_world_to_cam"], (3, 3), f"{at}.R_world_to_cam")
    off = max(float(np.abs(R @ R.T - np.eye(3)).max()), abs(float(np.linalg.det(R)) - 1.0))
    if off > ROTATION_TOLERANCE:
        raise InputError(
            f"{at}.R_world_to_cam is not a rotation (R R^T - I or det R - 1 is {off:.2g}; "
            "give an orthonormal matrix with determinant +1, rows the camera's x right, "
            "y down and z forward axes in world coordinates)"
        )
    f = _numbers(data["f_px"], (), f"{at}.f_px")
    if not float(f) > 0:
        raise InputError(f"{at}.f_px must be > 0 px, got {float(f):g}")
    principal = _numbers(data["principal_px"], (2,), f"{at}.principal_px")
    size = _numbers(data["size_px"], (2,), f"{at}.size_px")
    if tuple(size) != SIZE_PX:
        raise InputError(
            f"{at}.size_px must be [{SIZE_PX[0]}, {SIZE_PX[1]}] (the coursework images), "
            f"got {size.tolist()}"
        )
    return Camera(
        name,
        SIZE_PX[0],
        SIZE_PX[1],
        float(f),
        float(principal[0]),
        float(principal[1]),
        (float(position[0]), float(position[1]), float(position[2])),
        tuple((float(r[0]), float(r[1]), float(r[2])) for r in R),
    )


def cameras_from_dict(data: Any, where: str = "camera file") -> tuple[Camera, Camera]:
    """Both cameras, camera 1 first, from the file's JSON object (see the module)."""
    if not isinstance(data, dict):
        raise InputError(f"{where} must hold a JSON object with keys camera1 and camera2")
    missing = [n for n in CAMERA_NAMES if n not in data]
    if missing:
        raise InputError(f"{where} has no {' or '.join(missing)} (it needs camera1 and camera2)")
    one, two = (camera_from_dict(n, data[n], where) for n in CAMERA_NAMES)
    return one, two


def read_cameras(path: str | Path) -> tuple[Camera, Camera]:
    """Both cameras from a camera file.

    Raises
    ------
    InputError
        The file is missing, not JSON, or not a valid camera file (see
        :func:`camera_from_dict`).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such camera file (give a JSON file as the README describes)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(f"{path}: not JSON ({error})") from None
    return cameras_from_dict(data, str(path))


def same_cameras(a: tuple[Camera, ...], b: tuple[Camera, ...]) -> bool:
    """Whether two camera sets have exactly the same parameters (names aside)."""
    return len(a) == len(b) and all(
        (x.f, x.cx, x.cy, x.width, x.height) == (y.f, y.cx, y.cy, y.width, y.height)
        and np.array_equal(x.C, y.C)
        and np.array_equal(x.R, y.R)
        for x, y in zip(a, b, strict=True)
    )
