"""The ambient light sweep of the original world (SPEC section 4).

The original world swept the ambient light as a triangle wave between 0.1 and 0.7 in
steps of 0.001 per rendered frame to defeat fixed colour thresholds. Here the level is a
function of the frame index at 30 Hz, so a render at a given time always sees the same
light: frame 0 is at 0.1 and the level rises to 0.7 at frame 600 (20 s), then falls.
"""

from __future__ import annotations

import numpy as np

LOW, HIGH, STEP = 0.1, 0.7, 0.001
FRAME_RATE = 30.0
#: The level the world uses when the sweep is off (the middle of the range).
STEADY = 0.4


def ambient_level(frame: int | np.ndarray) -> np.ndarray:
    """Ambient level at a frame index: a triangle wave in [0.1, 0.7], 0.001 per frame.

    Examples
    --------
    >>> [round(float(ambient_level(n)), 3) for n in (0, 300, 600, 900, 1200)]
    [0.1, 0.4, 0.7, 0.4, 0.1]
    """
    steps = round((HIGH - LOW) / STEP)
    phase = np.mod(np.asarray(frame), 2 * steps)
    return LOW + STEP * np.where(phase <= steps, phase, 2 * steps - phase)


def frame_index(t: float) -> int:
    """The 30 Hz frame index of time ``t`` (s)."""
    return int(round(t * FRAME_RATE))
