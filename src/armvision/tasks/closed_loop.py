"""The closed loop of tasks 3.2 and 4.2: render, see, command, step; and the run's loops.

Every frame, at 30 Hz in the simulated world (light sweeping, targets on their paths):
render both cameras; estimate the arm (joint estimator, with the previous estimate moved
on by the controller's own last command as its prior) and the target (and the box) from
the two images, sharing one colour conversion per image; compute the command; apply it
and step. The controllers see only those estimates and their own past commands; the
truth (MuJoCo's poses) is recorded beside them for scoring only.

A loop is armvision's follower (with or without its null-space box term), the seed
team's controller with their vision, or a plug-in's controller (``--method``) fed by
armvision's estimators or by the plug-in's own joint estimator (and target detector),
each in its own world (:class:`LoopSpec`). A plug-in's frame that fails (it raises,
answers NaN or the wrong shape, or times out) keeps the command of the frame before
and is counted in the record's ``failures``.
:func:`run_loop` runs one; :class:`ClosedLoops` holds the loops of one run so that a
loop two tasks need (3.2's are 4.2's without the box term, and both tasks' seed
baseline) is run once. Which loop and its state frame by frame are in
:mod:`armvision.tasks.loop_state`, what it recorded in :mod:`armvision.tasks.loop_record`
(both re-exported here).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from contextlib import nullcontext

import numpy as np

from armvision.control.servo import Command
from armvision.plugins import Method
from armvision.record import BagRecorder
from armvision.sim import Truth, World
from armvision.tasks.base import Progress, TaskContext
from armvision.tasks.loop_record import LoopRecord
from armvision.tasks.loop_state import (
    JOINT_FIT,
    LoopSpec,
    LoopState,
    ours_controller,
    vec_or_nan,
)
from armvision.tasks.plugin_runs import timeout_s
from armvision.vision.estimates import JointEstimate, TargetEstimate

__all__ = [
    "JOINT_FIT",
    "CameraFault",
    "ClosedLoops",
    "Event",
    "LoopRecord",
    "LoopSpec",
    "ours_controller",
    "run_loop",
]

Array = np.ndarray

#: Called every frame before the render as ``event(world, frame_index)``: a test or a
#: scenario may hide or move the target there.
Event = Callable[[World, int], None]
#: Called every frame after the render as ``fault(frame_index, images, stamps)``, returns
#: the images and stamps the vision gets: a camera that repeats or blanks its frames
#: (``benchmarks/closed_loop_faults.py``, ``tests/tasks``).
CameraFault = Callable[
    [int, tuple[Array, Array], tuple[float, float]],
    tuple[tuple[Array, Array], tuple[float, float]],
]


def _write_bag_frame(
    recorder: BagRecorder,
    t: float,
    images: tuple[Array, Array],
    truth: Truth,
    joint: JointEstimate | None,
    found: TargetEstimate | None,
    command: Command,
) -> None:
    recorder.frame(
        t,
        images=images,
        q_true=truth.q,
        q_command=command.q,
        q_estimated=None if joint is None else joint.q,
        target_command_base=truth.target_base,
        box_command_base=truth.box_base,
        target_estimated_base=None if found is None else found.target_base,
        box_estimated_base=None if found is None else found.box_base,
    )


def run_loop(
    kind: str,
    ctx: TaskContext,
    *,
    avoid: bool = False,
    event: Event | None = None,
    label: str | None = None,
    seed_q: str = "command",
    record: bool = False,
    plugin: Method | None = None,
    camera_fault: CameraFault | None = None,
) -> LoopRecord:
    """Run one closed loop for ``ctx.duration`` seconds from the upright pose.

    Parameters
    ----------
    kind : {"ours", "seed"}
        armvision's estimators and follower, or the seed team's.
    ctx : TaskContext
    avoid : bool
        With the null-space box term (ours only).
    event : callable, optional
        ``event(world, i)`` before frame i's render (hide or move the target).
    label : str, optional
        Progress bar label.
    seed_q : {"command", "vision"}
        See :class:`LoopSpec`.
    record : bool
        Write the loop to the bag and the Rerun recording the runner asked for
        (``armvision run --record``, ``--rerun``).
    plugin : Method, optional
        With kind ``"plugin"``: the plug-in method whose controller runs.
    camera_fault : callable, optional
        Changes what the cameras deliver (see :data:`CameraFault`); the bag and the
        recording keep the rendered images.

    Every image pair goes to the vision with its cameras' stamps (the world's time of
    the render), as a ROS system delivers them.
    """
    spec = LoopSpec(kind, avoid, seed_q, plugin)
    n, dt = ctx.frames, 1.0 / ctx.frame_rate
    loop = LoopState(
        spec,
        n,
        dt,
        label or kind,
        ctx.estimator_cameras(),
        timeout_s(ctx),
        refine=bool(ctx.options.get("refine_cameras", False)),
    )
    progress: Progress = ctx.progress(label or kind, n)
    recorder = ctx.recorder() if record else None
    rerun = ctx.rerun_logger(chase=True, clearance=avoid) if record else None
    view = ctx.camera_view()
    with (
        recorder or nullcontext(),
        rerun or nullcontext(),
        World(
            "colour", targets=True, frame_rate=ctx.frame_rate, cameras=ctx.world_cameras()
        ) as world,
        contextlib.closing(loop),
    ):
        for i in range(n):
            if event is not None:
                event(world, i)
            tick = time.perf_counter()
            images = view(*world.render())
            seen, stamps = images, (world.t, world.t)
            if camera_fault is not None:
                seen, stamps = camera_fault(i, images, stamps)
            tock = time.perf_counter()
            joint, found = loop.see(i, loop.vision.frames(*seen, stamps))
            tack = time.perf_counter()
            command = loop.command(joint, found)
            world.set_joint_command(command.q)
            done = time.perf_counter()
            loop.stage_s[i] = (tock - tick, tack - tock, done - tack)
            truth = world.truth()
            loop.log(i, truth, joint, found, command)
            if recorder is not None:
                _write_bag_frame(recorder, loop.t[i], images, truth, joint, found, command)
            if rerun is not None:
                rerun.frame(
                    loop.t[i],
                    images=images,
                    joint=joint,
                    targets=found,
                    q_true=truth.q,
                    target_true_base=truth.target_base,
                    box_true_base=truth.box_base,
                    goal_base=vec_or_nan(command.goal),
                    clearance_estimated_m=command.clearance_m,
                )
            loop.annotate(i, images, truth, joint, found)
            world.step(dt)
            progress.update(i + 1)
    return loop.record()


class ClosedLoops:
    """The closed loops of one run, each run once however many tasks use it.

    A loop is decided by its :class:`LoopSpec` and the run's duration and frame rate;
    asking again for the same one gives the record already made. Loops with an event
    (a scenario that moves the target) are not kept, and the loop that writes the run's
    bag or Rerun recording is always run. The runner gives the tasks of one process one
    ``ClosedLoops``.
    """

    def __init__(self) -> None:
        self._done: dict[tuple[LoopSpec, float, float], LoopRecord] = {}

    def get(
        self, spec: LoopSpec, ctx: TaskContext, *, label: str | None = None, record: bool = False
    ) -> LoopRecord:
        """The loop ``spec`` over ``ctx``'s duration, run now or earlier in this run."""
        key = (spec, ctx.duration, ctx.frame_rate)
        recording = record and ("record" in ctx.options or "rerun" in ctx.options)
        if not recording and key in self._done:
            return self._done[key]
        result = run_loop(
            spec.kind,
            ctx,
            avoid=spec.avoid,
            label=label,
            seed_q=spec.seed_q,
            record=record,
            plugin=spec.plugin,
        )
        self._done[key] = result
        return result
