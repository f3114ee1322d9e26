"""The seed team's controller (their robot_control.py), worked by hand for a few messages."""

import numpy as np
import pytest

from armvision import kinematics
from armvision.control.baseline import SeedController, SeedGains
from armvision.robot import make_arm

ARM = make_arm()
DT = 1.0 / 30.0


def pinv_j(q):
    return np.linalg.pinv(kinematics.jacobian(ARM, q))


def test_first_messages_by_hand():
    seed = SeedController(ARM, SeedGains())
    ee1, target1 = np.array([0.0, 0.0, 6.5]), np.array([1.0, -0.5, 6.7])
    cmd = seed.step(ee1, target1, DT)
    # Rule "q their previous command, from 0"; "de = (e - 0) / dt" on the first message;
    # the sum of errors |e| = 1.14 is outside (10, 25), so no integral term.
    e1 = target1 - ee1
    expected = np.zeros(4) + DT * pinv_j(np.zeros(4)) @ (0.5 * e1 + 0.7 * e1 / DT)
    np.testing.assert_allclose(cmd.q, expected, atol=1e-12)
    # Second message, 2 frames later (one frame answered nothing): dt = 2 / 30; the
    # target is the mean of the last two (of up to 4), the end effector too (up to 6).
    ee2, target2 = np.array([0.2, 0.0, 6.5]), np.array([1.4, -0.5, 6.7])
    cmd2 = seed.step(ee2, target2, 2 * DT)
    e2 = 0.5 * (target1 + target2) - 0.5 * (ee1 + ee2)
    expected2 = cmd.q + 2 * DT * pinv_j(cmd.q) @ (0.5 * e2 + 0.7 * (e2 - e1) / (2 * DT))
    np.testing.assert_allclose(cmd2.q, expected2, atol=1e-12)


def test_the_sum_of_the_last_11_errors_is_used_only_between_10_and_25():
    seed = SeedController(ARM, SeedGains())
    ee, target = np.zeros(3), np.array([6.0, 0.0, 0.0])  # |e| = 6 every message
    q = np.array([0.1, 0.4, -0.3, 0.5])
    seed.step(ee, target, DT, q=q)  # sum 6: outside
    cmd = seed.step(ee, target, DT, q=q)  # sum 12: inside, e_i = (12, 0, 0)
    e = target - ee
    expected = q + DT * pinv_j(q) @ (0.5 * e + 0.7 * 0.0 + 1e-5 * 2 * e)
    np.testing.assert_allclose(cmd.q, expected, atol=1e-12)
    for _ in range(3):
        cmd = seed.step(ee, target, DT, q=q)  # sums 18, 24, then 30: outside again
    np.testing.assert_allclose(cmd.q, q + DT * pinv_j(q) @ (0.5 * e), atol=1e-12)


def test_hold_repeats_the_last_command_and_dt_must_be_positive():
    seed = SeedController(ARM)
    cmd = seed.step(np.zeros(3), np.ones(3), DT)
    np.testing.assert_array_equal(seed.hold().q, cmd.q)
    with pytest.raises(ValueError, match="dt"):
        seed.step(np.zeros(3), np.ones(3), 0.0)
