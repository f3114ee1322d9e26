"""Joint trajectories of the coursework tasks (SPEC section 5).

Each is a function ``t -> q_command`` with ``t`` in s (scalar or array) and the command
of shape (..., 4), rad.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Array = np.ndarray
Trajectory = Callable[[Array | float], Array]


def task21(t: Array | float) -> Array:
    """Task 2.1 (and 4.3): q1 = 0, q2..q4 = (pi/2) sin(pi t / 15, 18, 20)."""
    t = np.asarray(t, dtype=float)
    half_pi = np.pi / 2
    return np.stack(
        [
            np.zeros_like(t),
            half_pi * np.sin(np.pi * t / 15),
            half_pi * np.sin(np.pi * t / 18),
            half_pi * np.sin(np.pi * t / 20),
        ],
        axis=-1,
    )


def task41(t: Array | float) -> Array:
    """Task 4.1: as 2.1 plus q1 = pi sin(pi t / 15)."""
    q = task21(t)
    q[..., 0] = np.pi * np.sin(np.pi * np.asarray(t, dtype=float) / 15)
    return q


TRAJECTORIES: dict[str, Trajectory] = {"2.1": task21, "4.1": task41, "4.3": task21}
