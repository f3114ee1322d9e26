"""Task 4.2's second check: a still target, and the box put where plain following goes.

On its path B(t) the box never comes near the arm, so the null-space term has nothing to
do there. This scenario holds the target still at :data:`IN_THE_WAY_TARGET` and puts the
box :data:`IN_THE_WAY_GAP_M` from where plain following (no null space) settles the arm,
then runs both loops, with and without the term, for :data:`IN_THE_WAY_S` seconds.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from armvision import kinematics
from armvision.control.clearance import arm_parts, clearance
from armvision.control.servo import TargetFollower, predicted_q
from armvision.report.plots import line_plot
from armvision.robot import make_arm
from armvision.sim import World
from armvision.target_shapes import TARGETS
from armvision.tasks.base import TaskContext
from armvision.tasks.closed_loop import run_loop
from armvision.tasks.follow_figures import STYLES
from armvision.tasks.follow_score import REQUIRED_CLEARANCE_M

Array = np.ndarray

#: The box-in-the-way check of 4.2: a still target, and how long to hold it, s.
IN_THE_WAY_TARGET = (3.0, 1.0, 6.0)
IN_THE_WAY_S = 3.0
#: How far from the arm the box is put, m.
IN_THE_WAY_GAP_M = 0.15


def box_in_the_way(target: Array, gap_m: float = IN_THE_WAY_GAP_M) -> Array:
    """A box centre ``gap_m`` from the arm where plain following of ``target`` settles.

    Where it settles is found with perfect perception on the joints' motion model; the
    box goes beside the middle of link 4, horizontally square to it, at the distance
    (found by bisection) where its gap to the nearest arm part is ``gap_m``.

    Returns
    -------
    ndarray, shape (3,), m
        Base frame.
    """
    arm = make_arm()
    follower = TargetFollower(arm)
    q = np.zeros(4)
    for _ in range(60):
        command = follower.step(q, kinematics.fk(arm, q), target)
        q = predicted_q(q, command.q, arm, follower.settings.dt)
    link4 = arm_parts(arm, q)[2]
    side = np.cross(link4.b - link4.a, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    middle = 0.5 * (link4.a + link4.b)
    lo, hi = 0.0, 3.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if clearance(arm, q, middle + mid * side, TARGETS.box_size).distance < gap_m:
            lo = mid
        else:
            hi = mid
    return middle + hi * side


def box_in_the_way_runs(ctx: TaskContext) -> tuple[dict[str, Any], dict[str, Any], Figure]:
    """The null-space term where it has work to do: a box put in the arm's way.

    Returns
    -------
    results : dict
        Per loop (``ours``, ``ours_without_null_space``): the least true clearance and
        the largest distance to the target once settled, m.
    setup : dict
        The target, the box (base frame, m) and the duration, s.
    figure : Figure
        Both loops' clearance.
    """
    target = np.array(IN_THE_WAY_TARGET)
    box = box_in_the_way(target)

    def place(world: World, i: int) -> None:
        if i == 0:
            world.place_targets(target_base=target, box_base=box)

    short = dataclasses.replace(ctx, duration=min(IN_THE_WAY_S, ctx.duration))
    runs = {
        "ours": run_loop("ours", short, avoid=True, event=place, label="4.2w"),
        "ours_without_null_space": run_loop("ours", short, event=place, label="4.2wn"),
    }
    settled = runs["ours"].t >= min(1.0, 0.5 * short.duration)
    out: dict[str, Any] = {
        name: {
            "min_clearance": float(rec.clearance_true.min()),
            "max_distance_settled": float(rec.distance[settled].max()),
        }
        for name, rec in runs.items()
    }
    setup = {"target_base": target.tolist(), "box_base": box.tolist(), "duration_s": short.duration}
    figure = line_plot(
        runs["ours"].t,
        {
            "armvision (true)": (runs["ours"].clearance_true, STYLES["ours_true"]),
            "without null space (true)": (
                runs["ours_without_null_space"].clearance_true,
                STYLES["no_null"],
            ),
        },
        ylabel="arm to box surface (m)",
        title=f"Task 4.2, box in the way: still target, box placed {IN_THE_WAY_GAP_M:g} m from "
        "where plain following puts the arm",
        hline=REQUIRED_CLEARANCE_M,
    )
    return out, setup, figure
