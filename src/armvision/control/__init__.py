"""Control laws: pure numpy, fed by estimates, never by the simulator.

- :mod:`~armvision.control.law`: damped least-squares inverse, null-space projector,
  joint steps within limits;
- :mod:`~armvision.control.clearance`: the gap between the whole arm and a box, with its
  gradient in q;
- :mod:`~armvision.control.filters`: a constant-velocity tracker for the target;
- :mod:`~armvision.control.servo`: the target follower (tasks 3.2, 4.2) and the seed
  team's controller.
"""
