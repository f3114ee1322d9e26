import numpy as np
import pytest

from armvision import kinematics
from armvision.control.clearance import clearance
from armvision.control.filters import AlphaBetaTracker, TrackerSettings
from armvision.control.servo import (
    Avoidance,
    FollowSettings,
    Gains,
    TargetFollower,
    clamp_to_reach,
    predicted_q,
    reach_shell,
)
from armvision.robot import make_arm
from armvision.target_shapes import TARGETS

ARM = make_arm()
DT = 1 / 30


def plant(controller, target, frames, q0=None, box=None, **kw):
    """The joints as the simulator moves them (clip, 5 rad/s), perfect perception."""
    q = np.zeros(4) if q0 is None else np.asarray(q0, float)
    qs, cmds = [], []
    for i in range(frames):
        p = target(i * DT) if callable(target) else target
        cmd = controller.step(q, kinematics.fk(ARM, q), p, box, **kw)
        cmds.append(cmd)
        q = predicted_q(q, cmd.q, ARM, DT)
        qs.append(q)
    return np.array(qs), cmds


def test_reach_shell_contains_every_pose(rng):
    centre, r_min, r_max = reach_shell(ARM)
    assert r_min == pytest.approx(np.hypot(3.5, 3.0)) and r_max == pytest.approx(6.5)
    q = rng.uniform(ARM.lower, ARM.upper, (2000, 4))
    r = np.linalg.norm(kinematics.fk(ARM, q) - centre, axis=1)
    assert r.min() >= r_min - 1e-9 and r.max() <= r_max + 1e-9
    inside = np.array([3.0, 0.0, 6.5])
    np.testing.assert_array_equal(clamp_to_reach(ARM, inside), inside)
    near = np.array([0.0, 1.0, 4.0])  # 1.8 m from J2
    assert np.linalg.norm(clamp_to_reach(ARM, near) - centre) == pytest.approx(r_min)


def test_tracker_follows_a_constant_velocity_and_coasts_then_holds():
    tracker = AlphaBetaTracker(DT, TrackerSettings(alpha=0.5, beta=0.1, coast_s=0.3))
    v = np.array([0.3, -0.2, 0.1])
    for i in range(120):
        state = tracker.update(np.array([1.0, 2.0, 3.0]) + v * i * DT)
    np.testing.assert_allclose(state.velocity, v, atol=1e-6)
    last = state.position.copy()
    for _ in range(5):  # 5 frames unseen: coast at v
        state = tracker.update(None)
    np.testing.assert_allclose(state.position, last + 5 * DT * v, atol=1e-9)
    for _ in range(30):  # beyond coast_s: hold still
        state = tracker.update(None)
    held = state.position.copy()
    state = tracker.update(None)
    np.testing.assert_array_equal(state.position, held)
    assert state.lost_s == pytest.approx(36 * DT)
    state = tracker.update(held + np.array([2.0, 0.0, 0.0]))  # reappears far away
    assert state.restarted and np.allclose(state.velocity, 0)


def test_follower_reaches_a_still_target_fast():
    target = np.array([3.0, 0.0, 6.5])
    qs, cmds = plant(TargetFollower(ARM), target, 45)
    dist = np.linalg.norm(kinematics.fk(ARM, qs) - target, axis=1)
    assert dist[-1] < 1e-3
    assert np.argmax(dist < 0.01) * DT < 1.0  # from the upright start, 3.9 m away
    assert all(ARM.within_limits(c.q) for c in cmds)


def test_follower_keeps_up_with_a_moving_target():
    def circle(t):
        w = np.pi / 15
        return np.array([0.5 + 2.5 * np.cos(w * t), 2.5 * np.sin(w * t), 6.5 + np.sin(w * t)])

    qs, _ = plant(TargetFollower(ARM), circle, 300)  # 10 s, all reachable
    dist = np.linalg.norm(
        kinematics.fk(ARM, qs) - np.array([circle((i + 1) * DT) for i in range(300)]), axis=1
    )
    assert dist[60:].max() < 0.01


def test_an_unreachable_target_gives_the_nearest_reachable_point_without_runaway():
    centre, r_min, _ = reach_shell(ARM)
    target = np.array([0.5, -1.0, 4.5])  # 2.2 m from J2: inside the dead zone
    follower = TargetFollower(ARM)
    qs, cmds = plant(follower, target, 150)
    assert np.all(np.isfinite(qs))
    ee = kinematics.fk(ARM, qs)
    dist = np.linalg.norm(ee - target, axis=1)
    best = r_min - np.linalg.norm(target - centre)
    assert dist[-1] == pytest.approx(best, abs=0.03)
    assert np.abs(np.diff(qs[-30:], axis=0)).max() < 1e-3  # settled, not winding up
    assert not cmds[-1].reachable
    assert np.linalg.norm(follower._integral) == 0.0  # anti-windup: never integrated


def test_a_hidden_target_holds_the_arm_and_it_recovers():
    target = np.array([3.0, 0.0, 6.5])
    follower = TargetFollower(ARM)
    q = np.zeros(4)
    history = []
    for i in range(150):
        seen = not (45 <= i < 75)  # hidden for a second
        cmd = follower.step(q, kinematics.fk(ARM, q), target if seen else None)
        q = predicted_q(q, cmd.q, ARM, DT)
        history.append(q)
    history = np.array(history)
    assert np.all(np.isfinite(history))
    ee = kinematics.fk(ARM, history[45:75])
    assert np.linalg.norm(ee - ee[0], axis=1).max() < 1e-3  # held still while hidden
    assert np.linalg.norm(kinematics.fk(ARM, q) - target) < 1e-3


def test_never_seen_target_holds_still():
    follower = TargetFollower(ARM)
    q = np.array([0.2, 0.3, -0.2, 0.4])
    cmd = follower.step(q, kinematics.fk(ARM, q), None)
    np.testing.assert_array_equal(cmd.q, q)
    assert cmd.goal is None


def test_null_space_term_keeps_the_arm_off_a_box_in_its_way():
    # A still target; the box beside link 4 where plain following passes close.
    target = np.array([3.0, 1.0, 6.0])
    plain_q, _ = plant(TargetFollower(ARM), target, 60)
    plain_parts_q = plain_q[-1]
    # Put the box 0.35 m from the arm's final pose, on its +y side.
    from armvision.control.clearance import arm_parts

    link4 = arm_parts(ARM, plain_parts_q)[2]
    mid = 0.5 * (link4.a + link4.b)
    box = mid + np.array([0.0, 0.1 + 0.2 + 0.15, 0.0])
    plain_gap = clearance(ARM, plain_parts_q, box, TARGETS.box_size).distance
    settings = FollowSettings(avoidance=Avoidance())
    qs, cmds = plant(TargetFollower(ARM, settings=settings), target, 90, box=box)
    gaps = [clearance(ARM, q, box, TARGETS.box_size).distance for q in qs]
    ee_dist = np.linalg.norm(kinematics.fk(ARM, qs[-1]) - target)
    assert plain_gap < 0.2
    assert min(gaps[60:]) > plain_gap + 0.1 and min(gaps[60:]) >= 0.25
    assert ee_dist < 0.01  # the null space leaves the end effector on target
    assert cmds[-1].clearance_m == pytest.approx(gaps[-2], abs=1e-9)


def test_gains_are_parameters():
    slow = TargetFollower(ARM, Gains(kp=2.0, ki=0.0, feedforward=0.0))
    fast = TargetFollower(ARM, Gains(kp=12.0, ki=0.0, feedforward=0.0))
    target = np.array([3.0, 0.0, 6.5])
    d_slow = np.linalg.norm(kinematics.fk(ARM, plant(slow, target, 40)[0][-1]) - target)
    d_fast = np.linalg.norm(kinematics.fk(ARM, plant(fast, target, 40)[0][-1]) - target)
    assert d_fast < 0.01 < d_slow


def test_q1_read_next_to_the_last_command_across_plus_minus_pi():
    follower = TargetFollower(ARM)
    q = np.array([np.pi - 0.01, 0.3, 0.2, 0.5])
    target = kinematics.fk(ARM, q)
    first = follower.step(q, kinematics.fk(ARM, q), target)
    # The same arm reported with q1 wrapped to -pi + 0.01 (one angle): no swing round.
    wrapped = q.copy()
    wrapped[0] = q[0] - 2 * np.pi  # -pi + 0.01
    second = follower.step(wrapped, kinematics.fk(ARM, q), target)
    assert abs(second.q[0] - first.q[0]) < 0.02
    assert ARM.within_limits(second.q)


def test_velocity_damper_bounds_how_fast_the_gap_closes(rng):
    from armvision.control.servo import velocity_damper

    avoidance = Avoidance(min_gap_m=0.3, damper=0.5)
    for _ in range(200):
        dq, g = rng.normal(size=4) * 0.1, rng.normal(size=4)
        gap = rng.uniform(0.0, 1.0)
        out = velocity_damper(dq, gap, g, avoidance)
        bound = -0.5 * (gap - 0.3)
        assert g @ out >= bound - 1e-12
        if g @ dq >= bound:
            np.testing.assert_array_equal(out, dq)
        else:
            assert g @ out == pytest.approx(bound)
            change = out - dq  # the least change: along the gradient
            np.testing.assert_allclose(np.cross(change[:3], g[:3]), 0, atol=1e-12)


def test_the_reach_shell_is_the_true_reachable_set_on_the_sphere_path(rng):
    # The closest the end effector can come to the sphere (bounded least squares from
    # many starts) is exactly the distance to the shell: the reach bound is attained.
    from scipy.optimize import least_squares

    from armvision.target_paths import sphere_path_base

    centre, r_min, r_max = reach_shell(ARM)
    for t in (15.0, 20.0, 25.0):
        p = sphere_path_base(t)
        bound = max(r_min - np.linalg.norm(p - centre), 0.0)
        best = min(
            np.linalg.norm(
                kinematics.fk(
                    ARM,
                    least_squares(
                        lambda q, p=p: kinematics.fk(ARM, q) - p,
                        q0,
                        jac=lambda q: kinematics.jacobian(ARM, q),
                        bounds=(ARM.lower, ARM.upper),
                    ).x,
                )
                - p
            )
            for q0 in rng.uniform(ARM.lower, ARM.upper, (12, 4))
        )
        assert bound > 0.1
        assert best == pytest.approx(bound, abs=1e-4)


def circle_path(t):
    w = np.pi / 15  # S(t) lowered into reach, as above
    return np.array([0.5 + 2.5 * np.cos(w * t), 2.5 * np.sin(w * t), 6.5 + np.sin(w * t)])


def delayed_plant(follower, frames, late, lead_frames):
    """As :func:`plant`, but each command is built on estimates ``late`` frames old."""
    q = np.zeros(4)
    seen = [q]  # the joints at each frame's instant
    dist = []
    for i in range(frames):
        k = max(i - late, 0)  # the frame the estimates come from
        cmd = follower.step(
            seen[k], kinematics.fk(ARM, seen[k]), circle_path(k * DT), lead=lead_frames * DT
        )
        q = predicted_q(q, cmd.q, ARM, DT)
        seen.append(q)
        dist.append(np.linalg.norm(kinematics.fk(ARM, q) - circle_path((i + 1) * DT)))
    return np.array(dist)


@pytest.mark.parametrize("late", [1, 3])
def test_a_lead_of_the_estimates_age_makes_up_for_the_latency(late):
    lagging = delayed_plant(TargetFollower(ARM), 300, late, 0)
    led = delayed_plant(TargetFollower(ARM), 300, late, late)
    on_time = delayed_plant(TargetFollower(ARM), 300, 0, 0)
    # Without a lead the arm trails the sphere by more than twice its travel over the
    # latency (0.52 m/s * late / 30 s; the command is built on joint angles that old and
    # removes only kp dt of the error); with it, within a centimetre as with none.
    assert lagging[150:].min() > 2 * 0.52 * late * DT
    assert led[150:].max() < 0.01
    assert on_time[150:].max() < 0.01


def test_no_lead_is_the_offline_law_exactly():
    a, b, c = TargetFollower(ARM), TargetFollower(ARM), TargetFollower(ARM)
    q = np.zeros(4)
    for i in range(40):
        p = circle_path(i * DT)
        ca = a.step(q, kinematics.fk(ARM, q), p)
        cb = b.step(q, kinematics.fk(ARM, q), p, lead=0.0)
        c.step(q, kinematics.fk(ARM, q), p)
        np.testing.assert_array_equal(ca.q, cb.q)
        q = predicted_q(q, ca.q, ARM, DT)
    p = circle_path(40 * DT)  # the same history, then one frame with a lead: it differs
    led = c.step(q, kinematics.fk(ARM, q), p, lead=0.1).q
    assert not np.allclose(led, a.step(q, kinematics.fk(ARM, q), p).q, atol=1e-4)


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf")])
def test_a_lead_must_be_a_finite_time(bad):
    with pytest.raises(ValueError, match="lead must be"):
        TargetFollower(ARM).step(np.zeros(4), kinematics.fk(ARM, np.zeros(4)), None, lead=bad)


def test_observed_frames_keep_the_tracker_current():
    # A follower that commands every other frame and observes the rest tracks the
    # target's velocity as one that commands every frame.
    every, half = TargetFollower(ARM), TargetFollower(ARM)
    q = np.zeros(4)
    for i in range(90):
        p = circle_path(i * DT)
        cmd = every.step(q, kinematics.fk(ARM, q), p)
        if i % 2:
            half.observe(p)
        else:
            half.step(q, kinematics.fk(ARM, q), p)
    assert half.tracker.state is not None
    np.testing.assert_allclose(half.tracker.state.velocity, cmd.target_velocity, atol=1e-9)
    np.testing.assert_allclose(half.tracker.state.position, cmd.target, atol=1e-9)
