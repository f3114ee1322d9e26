"""Following the target sphere with the end effector, optionally keeping clear of the box.

The law (tasks 3.2 and 4.2), once per frame with ``dt`` the frame period::

    e   = g - p                                     (goal minus end effector, by vision)
    dx  = f (g' - g) + dt (Kp e + Kd de/dt + Ki int e)
    dq  = J#(q) dx + (I - J#(q) J(q)) z
    q_command = q + dq

``g`` is the estimated target clamped to the arm's reach, ``g'`` the same one frame ahead
(the feed-forward of the target's estimated velocity, weight ``f``; one frame plus the
estimates' age when they arrive late, ``TargetFollower.step``'s ``lead``), ``J#`` the
damped least-squares inverse of the 3x4 position Jacobian (:mod:`armvision.control.law`),
and ``z`` the secondary step in the null space: for 4.2, up the gradient of the clearance
between the whole arm and the estimated box (:mod:`armvision.control.clearance`), with
a gain that fades to zero beyond ``influence_m``, plus a pull of every joint toward
mid-range. Joint limits are respected by an active set and the step is limited to the
joints' top speed. With a box, a velocity damper finally bounds how fast a step may
close the gap (:func:`velocity_damper`).

The controller sees only estimates (vision) and its own past commands; it never reads
ground truth. The seed team's law is :mod:`armvision.control.baseline`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from armvision import kinematics
from armvision.control.clearance import clearance
from armvision.control.filters import AlphaBetaTracker, TrackerSettings
from armvision.control.law import Damping, limited_step
from armvision.robot import Arm

Array = np.ndarray


@dataclass(frozen=True)
class Gains:
    """Gains of the task-space law (the same for x, y and z).

    Attributes
    ----------
    kp : float
        1/s. ``kp * dt`` is the share of the error removed per frame (1 = in one step).
    kd : float
        Weight of the error's rate, dimensionless.
    ki : float
        1/s^2.
    integral_limit : float
        Largest norm of the error integral, m s (anti-windup).
    integral_zone : float
        The error is integrated only while its norm is below this, m (so the approach
        from far away winds nothing up).
    feedforward : float
        Weight of the target's estimated motion over the next frame (0 to 1).
    """

    kp: float = 12.0
    kd: float = 0.0
    ki: float = 1.0
    integral_limit: float = 0.02
    integral_zone: float = 0.05
    feedforward: float = 1.0


@dataclass(frozen=True)
class Avoidance:
    """The null-space term that keeps the arm clear of the box (task 4.2).

    Attributes
    ----------
    gain : float
        Joint step per frame along the clearance gradient, rad per (m/rad), at full
        strength.
    influence_m : float
        Beyond this clearance the term is off; it grows quadratically as the gap
        closes and is at full strength at ``safe_m``.
    safe_m : float
    softness_m : float
        ``tau`` of the smooth minimum over the arm's parts.
    min_gap_m : float
        A velocity damper (Faverjon and Tournassoud 1987) on top of the null-space term:
        a step may close the gap by at most ``damper * (gap - min_gap_m)``, so the gap
        stays above ``min_gap_m`` even where the task itself drives the arm at the box
        (then at the cost of tracking).
    damper : float
        0 to 1.
    box_size : tuple of float
        Full extent of the box, m (``armvision.target_shapes.TARGETS.box_size``).
    """

    gain: float = 0.05
    influence_m: float = 1.2
    safe_m: float = 0.4
    softness_m: float = 0.05
    min_gap_m: float = 0.3
    damper: float = 0.3
    box_size: tuple[float, float, float] = (0.4, 0.4, 0.8)

    def strength(self, gap: float) -> float:
        """0 beyond ``influence_m``, 1 at or below ``safe_m``, quadratic between."""
        if gap >= self.influence_m:
            return 0.0
        if gap <= self.safe_m:
            return 1.0
        x = (self.influence_m - gap) / (self.influence_m - self.safe_m)
        return x * x


@dataclass(frozen=True)
class FollowSettings:
    """Everything but the gains.

    Attributes
    ----------
    dt : float
        Frame period, s.
    damping : Damping
    reach_margin_m : float
        The goal is kept this far inside the arm's reachable shell.
    speed_fraction : float
        Share of the joints' top speed a command may ask for in one frame.
    centring_gain : float
        1/s. A null-space pull of every joint toward the middle of its range,
        ``z_i = -k dt (q_i - mid_i) / half_range_i`` (Liegeois 1977): without it the
        target circling the base winds q1 up to its +-pi limit within two periods.
    tracker : TrackerSettings
        Smoothing and drop-outs of the estimated target.
    avoidance : Avoidance or None
        The null-space box term; None for plain following (task 3.2).
    """

    dt: float = 1.0 / 30.0
    damping: Damping = field(default_factory=Damping)
    reach_margin_m: float = 0.005
    speed_fraction: float = 0.95
    centring_gain: float = 0.5
    tracker: TrackerSettings = field(default_factory=TrackerSettings)
    avoidance: Avoidance | None = None


@dataclass(frozen=True)
class Command:
    """One frame's output of a controller.

    Attributes
    ----------
    q : ndarray, shape (4,), rad
        The joint command (within limits).
    dq : ndarray, shape (4,), rad
        ``q`` minus the joint estimate it started from.
    goal : ndarray, shape (3,), m, or None
        Where the end effector is sent (base frame); None before any target was seen.
    error : ndarray, shape (3,), m
        Goal minus estimated end effector (zero without a goal).
    target : ndarray, shape (3,), m, or None
        The smoothed target estimate.
    target_velocity : ndarray, shape (3,), m/s
    target_lost_s : float
        Time since the target was last seen, s.
    reachable : bool
        The target lies within the arm's reach (the goal is the target itself).
    clearance_m : float or None
        Estimated clearance to the box (from the estimated q and box), when known.
    locked : ndarray, shape (4,), bool
        Joints stopped at a limit.
    speed_scale : float
        Factor the step was shrunk by for the speed limit (1 = not limited).
    """

    q: Array
    dq: Array
    goal: Array | None
    error: Array
    target: Array | None
    target_velocity: Array
    target_lost_s: float
    reachable: bool
    clearance_m: float | None
    locked: Array
    speed_scale: float


def velocity_damper(dq: Array, gap: float, gradient: Array, avoidance: Avoidance) -> Array:
    """``dq`` with the part closing the gap beyond what :class:`Avoidance` allows removed.

    To first order the step changes the gap by ``gradient . dq``; it must not be below
    ``-damper * (gap - min_gap_m)``. A step that would close faster gets the least
    change (along ``gradient``) that meets the bound.
    """
    bound = -avoidance.damper * (gap - avoidance.min_gap_m)
    rate = float(gradient @ dq)
    norm2 = float(gradient @ gradient)
    if rate >= bound or norm2 == 0.0:
        return dq
    return dq + (bound - rate) / norm2 * gradient


def reach_shell(arm: Arm) -> tuple[Array, float, float]:
    """The arm's reachable set for the end effector: a shell about J2.

    ``|EE - J2| = |l3 + l4 exp(i q4)|``, so with q4 within its limits the end effector
    lies between ``r_min`` (q4 at its limit) and ``r_max = l3 + l4`` of J2; q1 to q3 turn
    that distance in any direction the target paths need.

    Returns
    -------
    centre : ndarray, shape (3,), m
        J2, base frame.
    r_min, r_max : float
        m.
    """
    l1, l3, l4 = arm.link_lengths
    q4_max = min(abs(arm.lower[3]), abs(arm.upper[3]))
    r_min = math.sqrt(l3 * l3 + l4 * l4 + 2 * l3 * l4 * math.cos(q4_max))
    return np.array([0.0, 0.0, l1]), r_min, l3 + l4


def reach_bound(arm: Arm, points: Array) -> Array:
    """The least possible end-effector distance to each point, (N,), m.

    The distance from the point to the arm's reachable shell about J2
    (:func:`reach_shell`), zero inside it: no controller can bring the end effector
    nearer.

    Parameters
    ----------
    arm : Arm
    points : ndarray, shape (N, 3), m
        Base frame.
    """
    centre, r_min, r_max = reach_shell(arm)
    r = np.linalg.norm(np.asarray(points, dtype=float) - centre, axis=1)
    return np.maximum(np.maximum(r_min - r, r - r_max), 0.0)


def clamp_to_reach(arm: Arm, p: Array, margin: float = 0.0) -> Array:
    """``p`` moved radially about J2 into the reachable shell (less ``margin``), m."""
    centre, r_min, r_max = reach_shell(arm)
    d = np.asarray(p, dtype=float) - centre
    r = float(np.linalg.norm(d))
    lo, hi = r_min + margin, r_max - margin
    if lo <= r <= hi:
        return np.asarray(p, dtype=float).copy()
    if r == 0.0:
        d, r = np.array([0.0, 0.0, 1.0]), 1.0
    return centre + d * (min(max(r, lo), hi) / r)


def predicted_q(q: Array, command: Array, arm: Arm, dt: float) -> Array:
    """Where the joints will be one frame after ``command``, from ``q``.

    The joints' position controllers clip the command to the limits and slew toward it
    at up to ``arm.max_joint_speed`` (SPEC section 1): the controller's own motion
    model, a prior for the next frame's joint estimate.
    """
    step = arm.max_joint_speed * dt
    target = arm.clip(command)
    return np.asarray(q, dtype=float) + np.clip(target - q, -step, step)


class TargetFollower:
    """The armvision controller: follow the target, keep clear of the box if asked.

    Parameters
    ----------
    arm : Arm
    gains : Gains
    settings : FollowSettings

    Examples
    --------
    >>> from armvision.robot import make_arm
    >>> arm = make_arm()
    >>> follower = TargetFollower(arm)
    >>> q = np.array([0.0, -0.3, 0.3, 0.3])
    >>> cmd = follower.step(q, kinematics.fk(arm, q), np.array([3.0, 0.0, 6.5]))
    >>> bool(np.all(arm.within_limits(cmd.q)))
    True
    """

    def __init__(
        self, arm: Arm, gains: Gains = Gains(), settings: FollowSettings = FollowSettings()
    ) -> None:
        self.arm = arm
        self.gains = gains
        self.settings = settings
        self.tracker = AlphaBetaTracker(settings.dt, settings.tracker)
        self._lower, self._upper = arm.lower_array, arm.upper_array
        self._mid = 0.5 * (self._lower + self._upper)
        self._half_range = 0.5 * (self._upper - self._lower)
        self._integral = np.zeros(3)
        self._last_error: Array | None = None
        self._last_q1: float | None = None
        self._box: Array | None = None

    def observe(self, target: Array | None, box: Array | None = None) -> None:
        """Take a frame's target and box without commanding (a frame skipped as stale).

        The tracker takes the measurement (its velocity stays right when a controller
        that falls behind skips to the newest frame); the next :meth:`step` commands.

        Parameters
        ----------
        target, box : ndarray, shape (3,), m, or None
            As for :meth:`step`.
        """
        if box is not None:
            self._box = np.asarray(box, dtype=float)
        self.tracker.update(target)

    def step(
        self,
        q: Array,
        ee: Array,
        target: Array | None,
        box: Array | None = None,
        *,
        lead: float = 0.0,
    ) -> Command:
        """One frame: estimates in, joint command out.

        Parameters
        ----------
        q : ndarray, shape (4,), rad
            The estimated joint angles.
        ee : ndarray, shape (3,), m
            The estimated end effector, base frame.
        target : ndarray, shape (3,), m, or None
            The estimated target centre; None when it was not found this frame.
        box : ndarray, shape (3,), m, or None
            The estimated box centre (used with ``settings.avoidance``); None keeps the
            last one seen.
        lead : float
            How much older than the command the estimates are, s (of the clock ``dt``
            counts): the time from the frame's instant to when the command takes effect.
            The feed-forward then carries the target's estimated motion over ``lead +
            dt`` rather than ``dt``, since the command is built on joint angles that old
            (a visual servo's latency, e.g. the ROS follower's, measured per frame). The
            error and its correction stay those of the frame's instant. 0 (offline, as
            tasks 3.2 and 4.2 run) is the law above exactly.

        Returns
        -------
        Command

        Raises
        ------
        ValueError
            ``lead`` is negative or not finite.
        """
        if not (math.isfinite(lead) and lead >= 0.0):
            raise ValueError(f"lead must be a finite time >= 0 s, got {lead!r}")
        g, s = self.gains, self.settings
        dt = s.dt
        q = np.array(q, dtype=float)
        ee = np.asarray(ee, dtype=float)
        if self._last_q1 is not None:
            # q1 = +pi and -pi are one angle: read the estimate next to the last command.
            q[0] = self._last_q1 + float(kinematics.wrap_angle(q[0] - self._last_q1))
        if box is not None:
            self._box = np.asarray(box, dtype=float)
        track = self.tracker.update(target)
        J = kinematics.jacobian(self.arm, q)
        gap: float | None = None
        gradient = np.zeros(4)
        # The null-space step: toward mid-range while following, off the box if asked.
        secondary = np.zeros(4)
        if track is not None:
            secondary -= s.centring_gain * dt * (q - self._mid) / self._half_range
        if s.avoidance is not None and self._box is not None:
            c = clearance(
                self.arm, q, self._box, s.avoidance.box_size, softness=s.avoidance.softness_m
            )
            gap, gradient = c.distance, c.gradient
            strength = s.avoidance.strength(c.soft_distance)
            if strength > 0:
                secondary = secondary + s.avoidance.gain * strength * c.soft_gradient
        goal: Array | None = None
        error = np.zeros(3)
        reachable = False
        dx = np.zeros(3)  # nothing seen yet: hold still (or only make room for the box)
        if track is not None:
            goal = clamp_to_reach(self.arm, track.position, s.reach_margin_m)
            ahead = clamp_to_reach(
                self.arm, track.position + track.velocity * (dt + lead), s.reach_margin_m
            )
            reachable = bool(np.allclose(goal, track.position))
            error = goal - ee
            if self._last_error is None or track.restarted:
                rate = np.zeros(3)
            else:
                rate = (error - self._last_error) / dt
            self._last_error = error
            dx = g.feedforward * (ahead - goal) + dt * (
                g.kp * error + g.kd * rate + g.ki * self._integral
            )
        step = limited_step(
            J,
            dx,
            q,
            self._lower,
            self._upper,
            max_step=s.speed_fraction * self.arm.max_joint_speed * dt,
            damping=s.damping,
            secondary=secondary,
        )
        dq = step.dq
        if s.avoidance is not None and gap is not None:
            dq = np.clip(
                velocity_damper(dq, gap, gradient, s.avoidance), self._lower - q, self._upper - q
            )
        self._last_q1 = float(q[0] + dq[0])
        # Integrate only while the law is in charge: target seen, reachable and near, the
        # step neither at a joint limit nor speed-limited (anti-windup).
        if (
            track is not None
            and reachable
            and track.lost_s == 0.0
            and float(np.linalg.norm(error)) < g.integral_zone
            and not step.locked.any()
            and step.scale == 1.0
        ):
            self._integral = self._integral + error * dt
            norm = float(np.linalg.norm(self._integral))
            if norm > g.integral_limit:
                self._integral *= g.integral_limit / norm
        return Command(
            q=q + dq,
            dq=dq,
            goal=goal,
            error=error,
            target=None if track is None else track.position,
            target_velocity=np.zeros(3) if track is None else track.velocity,
            target_lost_s=math.inf if track is None else track.lost_s,
            reachable=reachable,
            clearance_m=gap,
            locked=step.locked,
            speed_scale=step.scale,
        )
