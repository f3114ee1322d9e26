"""A controller plug-in in one short file: proportional resolved-rate control.

``q_command = q + J+(q) k dt (target - ee)``, each joint's step limited, joint limits kept.
It is fed armvision's estimates (or, given the same NAME, a joint estimator of yours)::

    armvision run --tasks 3.2,4.2 --method pcontrol=examples/p_controller.py:ProportionalController
"""

import numpy as np

from armvision import kinematics
from armvision.robot import make_arm


class ProportionalController:
    """``step(q, ee, target, box)`` -> the joint command, rad (the box is ignored)."""

    def __init__(self, gain: float = 6.0, dt: float = 1 / 30, max_step: float = 0.15) -> None:
        self.arm, self.gain, self.dt, self.max_step = make_arm(), gain, dt, max_step

    def step(self, q, ee, target, box=None):
        """The joint command from the estimated q, end effector and target (base frame)."""
        if target is None:
            return q  # target not seen: stay where the arm is
        J = kinematics.jacobian(self.arm, q)
        dq = np.linalg.pinv(J) @ (self.gain * self.dt * (target - ee))
        dq = np.clip(dq, -self.max_step, self.max_step)
        return np.clip(q + dq, self.arm.lower_array, self.arm.upper_array)
