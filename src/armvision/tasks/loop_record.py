"""What one closed loop of tasks 3.2 and 4.2 recorded: its time series and timings.

:class:`LoopRecord` is what :func:`armvision.tasks.closed_loop.run_loop` returns and the
tasks score (:mod:`armvision.tasks.follow_score`) and draw
(:mod:`armvision.tasks.follow_figures`); :data:`SERIES` names the recorded series.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from armvision.plugins import FailureLog

Array = np.ndarray

#: The recorded series of a loop and their widths (columns).
SERIES = (
    ("ee_true", 3),
    ("ee_est", 3),
    ("target_true", 3),
    ("target_est", 3),
    ("box_true", 3),
    ("box_est", 3),
    ("goal", 3),
    ("q_true", 4),
    ("q_est", 4),
    ("q_command", 4),
)


@dataclass(frozen=True)
class LoopRecord:
    """One closed loop's time series (N frames) and timings.

    Attributes
    ----------
    t : ndarray, shape (N,), s
        Time of each image.
    ee_true, ee_est : ndarray, shape (N, 3), m
        The end effector, true and by the loop's own vision (base frame).
    target_true, box_true : ndarray, shape (N, 3), m
    target_est, box_est : ndarray, shape (N, 3), m
        NaN where not found.
    goal : ndarray, shape (N, 3), m
        Where the controller sent the end effector (NaN before any target).
    q_true, q_est, q_command : ndarray, shape (N, 4), rad
    clearance_true : ndarray, shape (N,), m
        Smallest gap between the arm's parts and the box, true geometry.
    clearance_est : ndarray, shape (N,), m
        The controller's own estimate (NaN when it has none).
    target_seen : ndarray, shape (N,), bool
        The target was found in at least one view.
    no_answer : ndarray, shape (N,), bool
        The loop's vision answered nothing (the seed team's code crashes or hangs on the
        frame): no estimate, and the command of the frame before.
    stage_s : ndarray, shape (N, 3), s
        Wall time of each iteration's render, vision and control.
    example : tuple of ndarray
        The two camera images of the middle frame and their annotated pair.
    animation : list of ndarray
        Annotated frame pairs spread over the run (for a GIF).
    """

    t: Array
    ee_true: Array
    ee_est: Array
    target_true: Array
    target_est: Array
    box_true: Array
    box_est: Array
    goal: Array
    q_true: Array
    q_est: Array
    q_command: Array
    clearance_true: Array
    clearance_est: Array
    target_seen: Array
    no_answer: Array
    stage_s: Array
    example: tuple[Array, Array, Array]
    animation: list[Array]
    #: A plug-in loop's failures, frame by frame (None for the built-in loops).
    failures: FailureLog | None = None
    #: Our loop's camera refinements (``--refine-cameras``; None when off), each a
    #: :meth:`~armvision.vision.refine.Refinement.to_dict`.
    camera_refinements: list[dict[str, Any]] | None = None

    #: Column names of ``stage_s``.
    STAGES = ("render", "vision", "control")

    @property
    def distance(self) -> Array:
        """True end-effector-to-sphere-centre distance, (N,), m."""
        return np.linalg.norm(self.ee_true - self.target_true, axis=1)
