"""Scenes of the robustness benchmark rendered for the target tests: the colour world with
the targets on their paths and the light of that time."""

import numpy as np

from armvision.sim import World


def render_scenes(scenes):
    """``scenes`` ((name, t s, q rad), ...) rendered: name -> (the two images, the truth)."""
    out = {}
    with World("colour", targets=True) as world:
        for name, t, q in scenes:
            world.set_time(t)
            world.set_q(np.array(q))
            out[name] = (world.render(), world.truth())
    return out
