"""The two orange objects as data: the target sphere, the box, and their paths.

SPEC section 3. Both are the same orange, so colour alone cannot tell them apart; their
shapes differ. Paths are in the **world** frame, as the original published them;
:func:`sphere_path_base` and :func:`box_path_base` give the base-frame versions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armvision.robot import BASE_IN_WORLD

Array = np.ndarray

#: Angular frequency of both paths, rad/s (period 30 s).
OMEGA = np.pi / 15.0


@dataclass(frozen=True)
class TargetGeometry:
    """Sizes and colour of the two orange objects.

    Attributes
    ----------
    sphere_radius : float
        m.
    box_size : tuple of float
        Full extent (x, y, z), m; the box stands upright and axis-aligned.
    rgba : tuple of float
        Material colour in the simulator (orange).
    """

    sphere_radius: float = 0.4
    box_size: tuple[float, float, float] = (0.4, 0.4, 0.8)
    rgba: tuple[float, float, float, float] = (1.0, 0.5, 0.045, 1.0)


TARGETS = TargetGeometry()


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
