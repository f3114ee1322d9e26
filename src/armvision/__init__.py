"""armvision: the two-camera robot vision and control coursework, without ROS.

Conventions, written once for the whole package
------------------------------------------------
Units
    metres, radians, seconds, pixels.
Frames
    ``world``: z up, ground at z = 0, the robot stands at the origin.
    ``base``: DH frame 0, the world frame moved up to joint 1, so
    ``p_base = p_world - BASE_IN_WORLD`` with ``BASE_IN_WORLD = (0, 0, 0.5)``.
    ``cam``: OpenCV camera frame, x right, y down, z forward (optical axis).
    Every position a user sees (FK, estimated joints, targets) is in the base frame
    unless its name says otherwise: ``p_base``, ``p_world``, ``uv_cam1``.
Joint vector
    ``q = (q1, q2, q3, q4)``, shape ``(4,)`` or a batch ``(..., 4)``, radians.
Images
    ``(H, W, 3) uint8`` in **BGR** order (OpenCV's), 800 x 800. MuJoCo renders RGB; the
    simulator converts once, so every image that leaves ``sim`` is BGR.
Pixels
    ``uv = (u, v)`` = (column, row), origin at the top-left pixel's centre, so the
    centre of an 800 x 800 image is (399.5, 399.5). Point sets have shape ``(N, 2)``.
Sphere order
    ``SPHERES = ("yellow", "blue", "green", "red")`` (joint 1, joints 2-3, joint 4, end
    effector); joint-point order ``JOINTS = ("j1", "j2", "j4", "ee")``.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"


def evaluate(*args: Any, **kwargs: Any) -> dict[str, dict[str, Any]]:
    """A method's metrics on the coursework tasks: :func:`armvision.tasks.evaluate.evaluate`.

    For notebooks: ``armvision.evaluate("mine=my_pkg.joints:make", tasks="2.1",
    duration=10)`` runs the tasks (nothing is written) and returns each one's metrics.
    """
    from armvision.tasks.evaluate import evaluate as run  # imported on use: keeps import light

    return run(*args, **kwargs)
