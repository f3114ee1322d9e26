"""A constant-velocity tracker for an estimated target position that may drop out."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Array = np.ndarray


@dataclass(frozen=True)
class TrackerSettings:
    """Settings of :class:`AlphaBetaTracker`.

    Attributes
    ----------
    alpha : float
        Share of a position innovation taken at once (0 to 1).
    beta : float
        Share taken into the velocity, per frame (0 to 2 alpha^2 / (2 - alpha)).
    coast_s : float
        While the target is unseen, keep extrapolating this long, s, then hold still.
    jump_m : float
        An innovation larger than this (m) means the target was replaced or re-found
        elsewhere: restart from the measurement with zero velocity.
    """

    alpha: float = 0.5
    beta: float = 0.1
    coast_s: float = 0.3
    jump_m: float = 0.6


@dataclass(frozen=True)
class TrackState:
    """The tracker's belief after one frame.

    Attributes
    ----------
    position : ndarray, shape (3,), m
    velocity : ndarray, shape (3,), m/s
    lost_s : float
        Time since the last measurement, s (0 when measured this frame).
    restarted : bool
        This frame's measurement restarted the track (first, or after a jump).
    """

    position: Array
    velocity: Array
    lost_s: float
    restarted: bool


class AlphaBetaTracker:
    """Position and velocity of a point from noisy, sometimes missing measurements.

    ``x_pred = x + v dt``, ``r = z - x_pred``, ``x = x_pred + alpha r``,
    ``v = v + beta r / dt``. A missing measurement coasts (``x = x_pred``) for
    ``coast_s`` and then holds (``v = 0``).

    Parameters
    ----------
    dt : float
        Frame period, s.
    settings : TrackerSettings
    """

    def __init__(self, dt: float, settings: TrackerSettings = TrackerSettings()) -> None:
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        self.dt = dt
        self.settings = settings
        self.state: TrackState | None = None

    def update(self, z: Array | None) -> TrackState | None:
        """Take one frame's measurement (None when unseen); the new state, or None.

        None is returned only before the first measurement.
        """
        s, dt, prev = self.settings, self.dt, self.state
        if z is not None:
            z = np.asarray(z, dtype=float)
            if z.shape != (3,) or not np.all(np.isfinite(z)):
                raise ValueError(f"a measurement must be 3 finite values, got {z!r}")
        if prev is None:
            if z is None:
                return None
            self.state = TrackState(z.copy(), np.zeros(3), 0.0, True)
            return self.state
        coasting = prev.lost_s + dt <= s.coast_s
        velocity = prev.velocity if (z is not None or coasting) else np.zeros(3)
        predicted = prev.position + velocity * dt
        if z is None:
            self.state = TrackState(predicted, velocity, prev.lost_s + dt, False)
            return self.state
        r = z - predicted
        if float(np.linalg.norm(r)) > s.jump_m:
            self.state = TrackState(z.copy(), np.zeros(3), 0.0, True)
            return self.state
        # After a gap, the velocity is unreliable: take the position only.
        beta = s.beta if prev.lost_s == 0.0 else 0.0
        self.state = TrackState(predicted + s.alpha * r, velocity + beta * r / dt, 0.0, False)
        return self.state
