"""The MuJoCo world of the coursework: arm, targets, light sweep, two cameras."""

from armvision.sim._gl import RenderUnavailable
from armvision.sim.world import Truth, World

__all__ = ["RenderUnavailable", "Truth", "World"]
