"""What a replay is set up with: its settings and the constants it shares."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from armvision.io import InputError
from armvision.robot import Variant
from armvision.vision.joints import FitSettings

Array = np.ndarray


#: The image size the estimators take (H, W), px.
IMAGE_SHAPE = (800, 800)
COMPRESSED_SUFFIX = "/compressed"
IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
#: Ground truth of the sphere and the box where the bag has them (``armvision ros world``).
TRUE_TARGET_TOPIC = "/armvision/truth/target"
TRUE_BOX_TOPIC = "/armvision/truth/box"
PRIORS = ("previous", "command")
#: The joint fit of armvision's closed loop (``tasks.loop_state.JOINT_FIT``, the same
#: values; a test keeps them equal): used with ``prior="command"``.
LOOP_FIT = FitSettings(prior_sigma_rad=0.01)
#: Methods whose estimators keep no memory between pairs (``prev`` unused), so their
#: pairs can be split across processes.
MEMORYLESS = frozenset({"seed"})
#: Rough cost per pair of each method, ms (``benchmarks/bench_replay.py``).
COST_MS = {"ours": 3.5, "seed": 8.0}
#: Bags with fewer images per camera are replayed in one process whatever ``jobs`` says:
#: a fresh process takes about a second to start (imports), the time of ~100 pairs.
PARALLEL_MIN_PAIRS = 300
#: Pairs a process estimates before its span of a method with memory and throws away:
#: its estimates re-seed there (its rate tracking is young for 10 of them; a start's
#: error then shrinks about tenfold a pair, to rounding, 1e-14 rad, by 15).
WARM_UP_PAIRS = 15
#: Pairs a process estimates past its span's end for a method with memory: the next
#: span's first estimates are checked against them (see :data:`JOIN_TOLERANCE`).
OVERLAP_PAIRS = 3
#: Largest difference, rad or m, of two processes' estimates of the overlap's pairs for
#: the later one's span to be taken; else it is estimated again from the earlier one's.
JOIN_TOLERANCE = 1e-9
#: The least pairs a span given to another process has (else this one keeps them).
MIN_SPAN_PAIRS = 40


@dataclass(frozen=True)
class ReplaySettings:
    """How a bag is replayed.

    Attributes
    ----------
    pair_tolerance_s : float, s
        Largest header-stamp difference of a camera-1 and a camera-2 image that are paired
        (half a frame at the cameras' 30 Hz).
    pair_wait_s : float, s
        How far (in stamps) one camera may run ahead of the other before its images are
        given up as unpaired: bounds the images held waiting when a camera stops.
    truth_gap_s : float, s
        Joint states are interpolated to a pair's stamp only between samples at most this
        far apart (and not extrapolated); other pairs are not scored.
    prior : {"previous", "command"}
        See the module docstring.
    variant : {"colour", "black"}
        The arm the images show.
    fixed_q1 : float or None, rad
        q1 is known to be this (tasks 2.1, 4.3: 0); None: estimated.
    """

    pair_tolerance_s: float = 0.5 / 30.0
    pair_wait_s: float = 1.0
    truth_gap_s: float = 0.1
    prior: str = "previous"
    variant: Variant = "colour"
    fixed_q1: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.pair_tolerance_s) and self.pair_tolerance_s > 0):
            raise InputError(
                f"the pair tolerance must be a positive number of seconds, "
                f"got {self.pair_tolerance_s:g}"
            )
        if self.prior not in PRIORS:
            raise InputError(f"unknown prior {self.prior!r}: use one of {', '.join(PRIORS)}")
        if self.variant not in ("colour", "black"):
            raise InputError(f"unknown variant {self.variant!r}: use colour or black")
        if self.fixed_q1 is not None and not -math.pi <= self.fixed_q1 <= math.pi:
            raise InputError(f"--fixed-q1 must be in [-pi, pi], got {self.fixed_q1:g}")
