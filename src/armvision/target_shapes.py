"""The two orange objects' shapes: the target sphere's radius and the box's size.

SPEC section 3. Both are the same orange, so colour alone cannot tell them apart; their
shapes differ. Known in advance, like the arm of :mod:`armvision.robot`: the simulator
builds them from here and vision and control may use them. Where they go is in
:mod:`armvision.target_paths` (truth-side).
"""

from __future__ import annotations

from dataclasses import dataclass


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
