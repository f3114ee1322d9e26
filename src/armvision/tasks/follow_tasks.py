"""Tasks 3.2 and 4.2: the end effector follows the target sphere, in closed loop by vision.

The loops (:mod:`armvision.tasks.closed_loop`): armvision's follower, the same without
its null-space box term (4.2), and the seed team's controller with their vision, each in
its own world. Their scores (:mod:`armvision.tasks.follow_score`, with the reach bound
that no controller can beat where the sphere's path leaves the arm's reach), figures
(:mod:`armvision.tasks.follow_figures`) and 4.2's box-in-the-way scenario
(:mod:`armvision.tasks.box_in_the_way`) have modules of their own; this one puts them
together as the two tasks and writes what they measured.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from armvision.control.servo import Avoidance, reach_shell
from armvision.plugins import KINDS, plugin_about
from armvision.report.overlay import gif_bytes
from armvision.robot import make_arm
from armvision.tasks import plugin_runs
from armvision.tasks.base import TaskContext, TaskResult
from armvision.tasks.box_in_the_way import IN_THE_WAY_GAP_M, box_in_the_way_runs
from armvision.tasks.closed_loop import ClosedLoops
from armvision.tasks.follow_figures import (
    clearance_figure,
    example_images,
    series,
    xyz_figures,
)
from armvision.tasks.follow_score import REQUIRED_CLEARANCE_M, score, timing_note
from armvision.tasks.loop_record import LoopRecord
from armvision.tasks.loop_state import LoopSpec
from armvision.tasks.seed_about import BASELINE


def run_follow(ctx: TaskContext, loops: ClosedLoops | None = None) -> TaskResult:
    """Task 3.2: closed-loop following of the sphere (see the module docstring).

    ``loops`` holds the loops already run in this process (by 4.2); default: none.
    """
    loops = ClosedLoops() if loops is None else loops
    records = {
        "ours": loops.get(LoopSpec("ours"), ctx, label="3.2", record=True),
        "seed": loops.get(LoopSpec("seed"), ctx, label="3.2s"),
        **_plugin_loops(ctx, loops, "3.2"),
    }
    metrics = score(records, ctx)
    _plugin_metrics(metrics, records, ctx)
    return TaskResult(
        name="3.2",
        title="Closed-loop control",
        metrics=metrics,
        series=series(records, with_box=False),
        figures=xyz_figures("3.2", records, with_box=False),
        headline={
            "ee_to_sphere_rms_m": {w: metrics[w]["rms"] for w in records},
            "ee_to_sphere_max_m": {w: metrics[w]["max"] for w in records},
            "reach_bound_rms_m": metrics["reach_bound"]["rms"],
            "excess_rms_m": {w: metrics["excess"][w]["rms"] for w in records},
            **timing_note(records),
        },
        description=_about("3.2", metrics),
        images=example_images(records["ours"]),
        blobs={"annotated.gif": gif_bytes(records["ours"].animation, fps=10.0)},
    )


def run_avoid(ctx: TaskContext, loops: ClosedLoops | None = None) -> TaskResult:
    """Task 4.2: following with the null-space box term, beside the same without it.

    ``loops`` holds the loops already run in this process (by 3.2); default: none.
    """
    loops = ClosedLoops() if loops is None else loops
    records = {
        "ours": loops.get(LoopSpec("ours", avoid=True), ctx, label="4.2", record=True),
        "ours_without_null_space": loops.get(LoopSpec("ours"), ctx, label="4.2n"),
        "seed": loops.get(LoopSpec("seed"), ctx, label="4.2s"),
        **_plugin_loops(ctx, loops, "4.2"),
    }
    metrics = score(records, ctx)
    for name, rec in records.items():
        metrics[name]["min_clearance"] = float(rec.clearance_true.min())
    _plugin_metrics(metrics, records, ctx)
    metrics["required_clearance_m"] = REQUIRED_CLEARANCE_M
    plain = metrics["ours_without_null_space"]
    metrics["ratio_to_without_null_space"] = {
        k: metrics["ours"][k] / plain[k] if plain[k] > 0 else None for k in ("rms", "max")
    }
    in_the_way, setup, way_figure = box_in_the_way_runs(ctx)
    metrics["box_in_the_way"] = in_the_way
    metrics["box_in_the_way_setup"] = setup
    figures = xyz_figures("4.2", records, with_box=True)
    figures["clearance_box_in_the_way.png"] = way_figure
    figures["clearance.png"] = clearance_figure(records, REQUIRED_CLEARANCE_M)
    return TaskResult(
        name="4.2",
        title="Null-space control",
        metrics=metrics,
        series=series(records, with_box=True),
        figures=figures,
        headline={
            "ee_to_sphere_rms_m": {w: metrics[w]["rms"] for w in records},
            "ee_to_sphere_max_m": {w: metrics[w]["max"] for w in records},
            "min_clearance_m": {w: metrics[w]["min_clearance"] for w in records},
            "reach_bound_rms_m": metrics["reach_bound"]["rms"],
            **timing_note(records),
        },
        description=_about("4.2", metrics),
        images=example_images(records["ours"]),
        blobs={"annotated.gif": gif_bytes(records["ours"].animation, fps=10.0)},
    )


def _plugin_loops(ctx: TaskContext, loops: ClosedLoops, task: str) -> dict[str, LoopRecord]:
    """The loop of every plug-in with a controller (the same loop for 3.2 and 4.2)."""
    return {
        method.name: loops.get(
            LoopSpec("plugin", plugin=method), ctx, label=f"{task} {method.name}"
        )
        for method in plugin_runs.methods(ctx)
        if method.controller is not None
    }


def _plugin_metrics(
    metrics: dict[str, Any], records: dict[str, LoopRecord], ctx: TaskContext
) -> None:
    """Each plug-in loop's failure counts in its block, and the ``plugins`` entry."""
    about = {}
    for method in plugin_runs.methods(ctx):
        rec = records.get(method.name)
        if rec is None or rec.failures is None:
            continue
        metrics[method.name]["failed_frames"] = rec.failures.counts()
        about[method.name] = plugin_about(method, rec.failures, KINDS)
    if about:
        metrics["plugins"] = about


@dataclass(frozen=True)
class FollowTask:
    """Task 3.2 (``avoid`` False) or 4.2 (True), as the runner calls it."""

    name: str
    avoid: bool
    #: It can write a bag of its frames (``armvision run --record``).
    records: bool = True

    def __call__(self, ctx: TaskContext, loops: ClosedLoops | None = None) -> TaskResult:
        """Run the task; ``loops``: the closed loops this process has run (shared)."""
        return run_avoid(ctx, loops) if self.avoid else run_follow(ctx, loops)


TASK32 = FollowTask("3.2", avoid=False)
TASK42 = FollowTask("4.2", avoid=True)


def _number(x: float) -> str:
    """``x`` as prose writes it: 0.5, 1e-5."""
    return re.sub(r"e([+-])0*(\d)", lambda m: "e" + m.group(1).lstrip("+") + m.group(2), f"{x:g}")


def _about(task: str, metrics: dict[str, Any]) -> str:
    """The task's description, its numbers from the metrics and the settings' defaults."""
    lo, hi = metrics["window_s"]
    folded = reach_shell(make_arm())[1]  # r_min: the end effector's least distance to J2
    text = (
        f"The arm starts upright and follows the target sphere on its path at "
        f"{metrics['frame_rate_hz']:g} Hz for "
        f"{metrics['duration_s']:g} s, with the light sweeping and the box moving. Every "
        f"frame both cameras are rendered, the arm and the targets are estimated from the "
        f"two images alone, and the controller's joint command is applied. armvision: "
        f"damped least-squares Jacobian control with feed-forward of the target's "
        f"estimated velocity, the goal kept inside the arm's reach, joint limits "
        f"respected; the seed team: their law and their vision (below). Scored on the true "
        f"end-effector-to-sphere-centre distance over t in [{lo:.3g}, {hi:.3g}] s. For "
        f"{100 * metrics['reach_bound']['unreachable_fraction']:.0f}% of that window the "
        f"sphere is out of reach (closer to J2 than the folded arm's {folded:.2f} m), so no "
        f"controller can do better than the reach bound (RMS "
        f"{metrics['reach_bound']['rms']:.3f} m, max {metrics['reach_bound']['max']:.3f} m)."
    )
    if task == "4.2":
        way = metrics["box_in_the_way"]
        text += (
            " The null-space term climbs the gradient of the clearance between every arm "
            "part (links as capsules, spheres) and the estimated box, and a velocity damper "
            f"keeps any step from closing that gap below {_number(Avoidance().min_gap_m)} m; the "
            "same loop without them "
            "is reported beside. Clearances are true surface-to-surface gaps. On B(t) the "
            "box comes no nearer than "
            f"{metrics['ours_without_null_space']['min_clearance']:.2f} m to the arm even "
            "without the term, so a second check puts it where it matters: a "
            f"still target, and the box placed {_number(IN_THE_WAY_GAP_M)} m from where plain "
            "following puts the "
            f"arm ({metrics['box_in_the_way_setup']['duration_s']:g} s): smallest gap without "
            f"the term "
            f"{way['ours_without_null_space']['min_clearance']:.3f} m, with it "
            f"{way['ours']['min_clearance']:.3f} m."
        )
    return f"{text}\n\n{BASELINE['3.2']}"
