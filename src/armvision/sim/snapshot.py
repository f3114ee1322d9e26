"""One rendered instant of the world: both camera images and the ground truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armvision.camera import CAMERAS, Camera
from armvision.robot import Variant
from armvision.sim.world import Truth, World


@dataclass(frozen=True)
class Snapshot:
    """Both camera images (BGR, camera 1 first) and the truth at that instant."""

    images: tuple[np.ndarray, ...]
    truth: Truth


def snapshot(
    q: np.ndarray,
    *,
    t: float = 0.0,
    variant: Variant = "colour",
    targets: bool = True,
    light_sweep: bool = True,
    cameras: tuple[Camera, ...] = CAMERAS,
) -> Snapshot:
    """Render the world with the arm at ``q`` (within limits) at time ``t``.

    The targets sit on S(t) and B(t) and the light at its level for ``t``; ``cameras``
    are the world's (default the nominal two).
    """
    with World(variant, targets=targets, light_sweep=light_sweep, cameras=cameras) as world:
        world.set_time(t)
        world.set_q(q)
        return Snapshot(world.render(), world.truth())
