"""The seed team's controller (their ``robot_control.py``), rewritten as the baseline.

Once per end-effector message (one per frame their vision answers), with ``dt`` the
time since the previous one::

    p    = mean of the last 6 end-effector positions (by vision)
    g    = mean of the last 4 target positions (by vision)
    e    = g - p
    de   = (e - e_prev) / dt            (e_prev = 0 before the first message)
    S    = sum of the last 11 errors    (a sum, not an integral: no dt)
    e_i  = S if 10 < |S| < 25 else 0
    q    = their previous command       (0 at the start; vision's q is never used)
    q_new = q + dt J+(q) (Kp e + Kd de + Ki e_i)

with ``J+`` the plain pseudo-inverse of their hand-derived Jacobian, which is the
Jacobian of the DH forward kinematics (:func:`armvision.kinematics.jacobian`; their FK
is the same function), and Kp = 0.5, Kd = 0.7, Ki = 1e-5. No limits, damping or
feed-forward: the joints' controllers clip the command, but the law goes on from its
own unclipped command. Where their report says ``de = e_t - e_(t-1)`` and an integral,
the code divides by ``dt`` and sums the last 11 errors; the code is followed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from armvision import kinematics
from armvision.control.servo import Command
from armvision.robot import Arm

Array = np.ndarray


@dataclass(frozen=True)
class SeedGains:
    """Their gains and smoothing windows.

    Attributes
    ----------
    kp, kd, ki : float
        Diagonal of their Kp, Kd, Ki (0.5, 0.7, 1e-5).
    integral_window : tuple of float
        The error sum is used only while its norm lies in this open interval, m.
    target_frames, ee_frames, error_frames : int
        Messages averaged for the target (4) and the end effector (6), and errors
        summed for the integral term (11).
    """

    kp: float = 0.5
    kd: float = 0.7
    ki: float = 1e-5
    integral_window: tuple[float, float] = (10.0, 25.0)
    target_frames: int = 4
    ee_frames: int = 6
    error_frames: int = 11


class SeedController:
    """Their law (module doc), one :meth:`step` per end-effector message.

    Parameters
    ----------
    arm : Arm
        The arm whose Jacobian their hand-derived one equals.
    gains : SeedGains
    """

    def __init__(self, arm: Arm, gains: SeedGains = SeedGains()) -> None:
        self.arm = arm
        self.gains = gains
        self._targets: list[Array] = []
        self._ees: list[Array] = []
        self._errors: list[Array] = []
        self._error = np.zeros(3)
        self._q = np.zeros(4)

    def step(self, ee: Array, target: Array, dt: float, q: Array | None = None) -> Command:
        """One message: the new joint command.

        Parameters
        ----------
        ee, target : ndarray, shape (3,), m
            Their end effector (red sphere) and target by vision, their base frame.
        dt : float
            Time since the previous message (for the first, since they started), s.
        q : ndarray, shape (4,), rad, optional
            Start from this q instead of their previous command (not their code: the
            course template's reading, which starts from a joint estimate).
        """
        g = self.gains
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        self._ees = (self._ees + [np.asarray(ee, dtype=float)])[-g.ee_frames :]
        self._targets = (self._targets + [np.asarray(target, dtype=float)])[-g.target_frames :]
        goal = np.mean(self._targets, axis=0)
        error = goal - np.mean(self._ees, axis=0)
        de = (error - self._error) / dt
        self._error = error
        self._errors = (self._errors + [error])[-g.error_frames :]
        total = np.sum(self._errors, axis=0)
        low, high = g.integral_window
        e_i = total if low < float(np.linalg.norm(total)) < high else np.zeros(3)
        q_from = self._q if q is None else np.asarray(q, dtype=float)
        J_pinv = np.linalg.pinv(kinematics.jacobian(self.arm, q_from))
        dq = dt * (J_pinv @ (g.kp * error + g.kd * de + g.ki * e_i))
        self._q = q_from + dq
        return Command(
            q=self._q.copy(),
            dq=dq,
            goal=goal,
            error=error,
            target=goal,
            target_velocity=np.zeros(3),
            target_lost_s=0.0,
            reachable=True,
            clearance_m=None,
            locked=np.zeros(4, bool),
            speed_scale=1.0,
        )

    def hold(self) -> Command:
        """The command while their vision answers nothing: the last one, unchanged."""
        return Command(
            q=self._q.copy(),
            dq=np.zeros(4),
            goal=None,
            error=np.zeros(3),
            target=None,
            target_velocity=np.zeros(3),
            target_lost_s=math.inf,
            reachable=False,
            clearance_m=None,
            locked=np.zeros(4, bool),
            speed_scale=1.0,
        )
