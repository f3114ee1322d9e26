"""Where the target sphere and the box go: their paths S(t) and B(t) (SPEC section 3).

Truth-side data: the simulated world moves the objects along these paths, and only the
world (``sim/``, the ROS world node) and the evaluation (``tasks/``) may read them;
vision and control never do (``tests/test_architecture.py``). Paths are in the
**world** frame, as the original published them; :func:`sphere_path_base` and
:func:`box_path_base` give the base-frame versions. The objects' sizes are in
:mod:`armvision.target_shapes`.
"""

from __future__ import annotations

import numpy as np

from armvision.robot import BASE_IN_WORLD

Array = np.ndarray

#: Angular frequency of both paths, rad/s (period 30 s).
OMEGA = np.pi / 15.0


def sphere_path_world(t: Array | float) -> Array:
    """Target sphere centre S(t) = (0.5 + 2.5 cos wt, 2.5 sin wt, 7 + sin wt), world frame.

    Returns
    -------
    ndarray, shape (..., 3), m
    """
    wt = OMEGA * np.asarray(t, dtype=float)
    return np.stack([0.5 + 2.5 * np.cos(wt), 2.5 * np.sin(wt), 7.0 + np.sin(wt)], axis=-1)


def box_path_world(t: Array | float) -> Array:
    """Box centre B(t) = (2 + 2 cos wt, 2.2 + 1.5 sin wt, 7.5), world frame.

    Returns
    -------
    ndarray, shape (..., 3), m
    """
    wt = OMEGA * np.asarray(t, dtype=float)
    return np.stack(
        [2.0 + 2.0 * np.cos(wt), 2.2 + 1.5 * np.sin(wt), np.full_like(wt, 7.5)], axis=-1
    )


def sphere_path_base(t: Array | float) -> Array:
    """S(t) in the base frame, shape (..., 3), m."""
    return sphere_path_world(t) - BASE_IN_WORLD


def box_path_base(t: Array | float) -> Array:
    """B(t) in the base frame, shape (..., 3), m."""
    return box_path_world(t) - BASE_IN_WORLD
