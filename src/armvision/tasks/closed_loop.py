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
baseline) is run once.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import numpy as np

from armvision import kinematics
from armvision.camera import Camera
from armvision.control.baseline import SeedController
from armvision.control.clearance import clearance
from armvision.control.servo import (
    Avoidance,
    Command,
    FollowSettings,
    Gains,
    TargetFollower,
    predicted_q,
)
from armvision.plugins import (
    FailureLog,
    Method,
    PluginController,
    PluginFailure,
    PluginJoints,
    PluginTargets,
)
from armvision.record import BagRecorder
from armvision.report.overlay import annotate_pair, gif_stride
from armvision.robot import Arm, make_arm
from armvision.sim import Truth, World
from armvision.target_shapes import TARGETS
from armvision.tasks.base import Progress, TaskContext
from armvision.tasks.plugin_runs import timeout_s
from armvision.vision.baseline.merge import NoAnswer
from armvision.vision.estimates import JointEstimate, TargetEstimate
from armvision.vision.joints import FitSettings
from armvision.vision.methods import Frames, Vision
from armvision.vision.refine import CameraRefiner

Array = np.ndarray

#: The joint estimator's settings in the loop: its prior is the previous estimate moved on
#: by the controller's own command, which the joints' position controllers carry out, so
#: it is trusted more than a prior from the estimate alone (FitSettings' default 0.1 rad).
JOINT_FIT = FitSettings(prior_sigma_rad=0.01)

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

#: The recorded series of a loop and their widths (columns).
_SERIES = (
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


@dataclass(frozen=True)
class LoopSpec:
    """Which closed loop: everything that decides it besides the run's duration and rate.

    Attributes
    ----------
    kind : {"ours", "seed"}
        armvision's estimators and follower, or the seed team's.
    avoid : bool
        With the null-space box term (ours only; ignored for the seed's).
    seed_q : {"command", "vision"}
        The q the seed law starts from: their own previous command (the default, as
        their ``robot_control.py`` does), or their joint estimate from the images (as in
        the course's lab template, ``q = detect_joint_angles(image)``).
    plugin : Method or None
        With kind ``"plugin"``: the plug-in method whose controller runs.
    """

    kind: str
    avoid: bool = False
    seed_q: str = "command"
    plugin: Method | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("ours", "seed", "plugin"):
            raise ValueError(f"kind must be 'ours', 'seed' or 'plugin', got {self.kind!r}")
        if (self.kind == "plugin") != (
            self.plugin is not None and self.plugin.controller is not None
        ):
            raise ValueError("a plugin loop needs a plug-in method with a controller, and only it")
        if self.seed_q not in ("vision", "command"):
            raise ValueError(f"seed_q must be 'vision' or 'command', got {self.seed_q!r}")
        if self.kind != "ours" and self.avoid:
            object.__setattr__(self, "avoid", False)


def ours_controller(avoid: bool, dt: float) -> TargetFollower:
    """armvision's follower, with or without the null-space box term."""
    arm = make_arm()
    avoidance = Avoidance(box_size=TARGETS.box_size) if avoid else None
    return TargetFollower(arm, Gains(), FollowSettings(dt=dt, avoidance=avoidance))


def _vec(p: Array | None) -> Array:
    return np.full(3, np.nan) if p is None else np.asarray(p, dtype=float)


class _Loop:
    """One closed loop's state: its vision, its controller, and what it recorded."""

    def __init__(
        self,
        spec: LoopSpec,
        n: int,
        dt: float,
        label: str,
        cameras: tuple[Camera, ...],
        timeout: float = 10.0,
        refine: bool = False,
    ) -> None:
        self.spec, self.n, self.dt, self.label = spec, n, dt, label
        # Online camera refinement (our loop only, ``--refine-cameras``).
        self.refiner = CameraRefiner(cameras) if refine and spec.kind == "ours" else None
        self.arm: Arm = make_arm()
        self.plugin: PluginController | None = None
        self.failures: FailureLog | None = None
        self.own_joints = False
        self.frame_index = 0
        self.broken: str | None = None  # why a plug-in's parts could not be made
        self.seed_ctl: SeedController | None = None
        self.follower: TargetFollower | None = None
        if spec.kind == "ours":
            self.vision = Vision.of("ours", settings=JOINT_FIT, cameras=cameras)
            self.follower = ours_controller(spec.avoid, dt)
        elif spec.kind == "plugin":
            try:
                self.vision, self.plugin = _plugin_parts(spec, timeout, cameras)
            except Exception as error:  # its factory: every frame of the loop fails
                self.broken = f"its factory raised {type(error).__name__}: {error}"
                self.vision = Vision.of("ours", settings=JOINT_FIT, cameras=cameras)
                self.plugin = PluginController(None, timeout)
            self.own_joints = isinstance(self.vision.joints, PluginJoints)
            self.failures = FailureLog(n)
            self.last_command = np.zeros(4)  # the arm starts upright, commanded at 0
        else:
            self.vision = Vision.of("seed")
            self.follower, self.seed_ctl = None, SeedController(self.arm)
        self.prior: JointEstimate | None = None
        self.prev_target: TargetEstimate | None = None
        self.rec = {name: np.full((n, width), np.nan) for name, width in _SERIES}
        self.t = np.empty(n)
        self.clear_true, self.clear_est = np.empty(n), np.full(n, np.nan)
        self.seen = np.zeros(n, bool)
        self.no_answer = np.zeros(n, bool)
        # Frames since the seed's last answer (their node started one frame before).
        self.since_answer = 1
        self.stage_s = np.empty((n, 3))
        self.gif_every = gif_stride(n)
        self.animation: list[Array] = []
        self.example: tuple[Array, Array, Array] | None = None

    def see(self, i: int, frames: Frames) -> tuple[JointEstimate | None, TargetEstimate | None]:
        """The arm and the targets by this loop's vision, each from its previous estimate.

        (None, None) for frame i when the seed team's code answers nothing for it
        (:class:`~armvision.vision.baseline.merge.NoAnswer`; counted in ``no_answer``).
        """
        if self.failures is not None:
            return self._see_plugin(i, frames)
        try:
            joint = self.vision.estimate_joints(frames, self.prior)
            found = self.vision.estimate_targets(frames, self.prev_target)
        except NoAnswer:  # only the seed team's estimators raise it
            self.no_answer[i] = True
            return None, None
        if self.refiner is not None and self.refiner.update(frames.images, joint):
            self.vision = Vision.of("ours", settings=JOINT_FIT, cameras=self.refiner.cameras)
        return joint, found

    def _see_plugin(
        self, i: int, frames: Frames
    ) -> tuple[JointEstimate | None, TargetEstimate | None]:
        """A plug-in loop's estimates: a part that fails gives None (and is counted)."""
        assert self.failures is not None
        self.frame_index = i
        joint = found = None
        if self.broken is not None:
            self.failures.add(i, PluginFailure("raised", self.broken), (i + 1) * self.dt)
            self.no_answer[i] = True
            return None, None
        try:
            joint = self.vision.estimate_joints(frames, self.prior)
        except PluginFailure as failure:
            self.failures.add(i, failure, (i + 1) * self.dt)
            self.no_answer[i] = True
        try:
            found = self.vision.estimate_targets(frames, self.prev_target)
        except PluginFailure as failure:
            self.failures.add(i, failure, (i + 1) * self.dt)
        return joint, found

    def _command_plugin(self, joint: JointEstimate | None, found: TargetEstimate | None) -> Command:
        """The plug-in controller's command; the last one again where a part failed."""
        assert self.plugin is not None and self.failures is not None
        command = None
        if joint is not None:
            target = None if found is None else found.target_base
            box = None if found is None else found.box_base
            try:
                command = self.plugin.step(joint.q, joint.ee_base, target, box)
            except PluginFailure as failure:
                self.failures.add(self.frame_index, failure, (self.frame_index + 1) * self.dt)
        if command is None:
            command = _hold(self.last_command)
        self.last_command = np.asarray(command.q, dtype=float)
        if joint is not None:
            if self.own_joints:
                self.prior = joint  # the plug-in's own previous answer
            else:  # armvision's estimator, as in our loop: moved on by the command
                self.prior = dataclasses.replace(
                    joint,
                    q=predicted_q(joint.q, command.q, self.arm, self.dt),
                    step=np.zeros(4),
                )
        self.prev_target = found if found is not None else self.prev_target
        return command

    def command(self, joint: JointEstimate | None, found: TargetEstimate | None) -> Command:
        """The controller's command from the estimates; sets the next frame's priors."""
        if self.plugin is not None:
            return self._command_plugin(joint, found)
        if self.follower is not None:
            assert joint is not None and found is not None
            if joint.stale and self.prior is not None:
                # A stale pair (a camera repeated, blanked or lags beyond what the tracked
                # motion bridges): the joints are where our own command put them.
                joint = dataclasses.replace(
                    joint, q=self.prior.q, ee_base=kinematics.fk(self.arm, self.prior.q)
                )
            command = self.follower.step(joint.q, joint.ee_base, found.target_base, found.box_base)
            # The next frame's prior: this estimate moved on by our own command.
            self.prior = dataclasses.replace(
                joint, q=predicted_q(joint.q, command.q, self.arm, self.dt), step=np.zeros(4)
            )
        else:
            assert self.seed_ctl is not None
            if joint is None or found is None or found.target_base is None:
                command = self.seed_ctl.hold()  # no message: no callback, no new command
                self.since_answer += 1
            else:
                command = self.seed_ctl.step(
                    joint.ee_base,
                    found.target_base,
                    self.since_answer * self.dt,
                    q=joint.q if self.spec.seed_q == "vision" else None,
                )
                self.since_answer = 1
                self.prior = joint
        self.prev_target = found if found is not None else self.prev_target
        return command

    def log(
        self,
        i: int,
        truth: Truth,
        joint: JointEstimate | None,
        found: TargetEstimate | None,
        command: Command,
    ) -> None:
        """Frame i's estimates and command, and the truth beside them."""
        assert truth.target_base is not None and truth.box_base is not None
        rec = self.rec
        self.t[i] = truth.t
        rec["ee_true"][i] = truth.joints_base[3]
        rec["target_true"][i] = truth.target_base
        rec["box_true"][i] = truth.box_base
        rec["q_true"][i] = truth.q
        if joint is not None:
            rec["ee_est"][i] = joint.ee_base
            rec["q_est"][i] = joint.q
        rec["q_command"][i] = command.q
        if found is not None:
            rec["target_est"][i] = _vec(found.target_base)
            rec["box_est"][i] = _vec(found.box_base)
            self.seen[i] = found.target_base is not None
        rec["goal"][i] = _vec(command.goal)
        box = truth.box_base
        self.clear_true[i] = clearance(self.arm, truth.q, box, TARGETS.box_size).distance
        if command.clearance_m is not None:
            self.clear_est[i] = command.clearance_m

    def annotate(
        self,
        i: int,
        images: tuple[Array, Array],
        truth: Truth,
        joint: JointEstimate | None,
        found: TargetEstimate | None,
    ) -> None:
        """Frame i annotated for the GIF (every ``gif_every``-th) and the example (middle)."""
        middle = i == self.n // 2
        if i % self.gif_every and not middle:
            return
        assert truth.target_base is not None
        frame = annotate_pair(
            images,
            q=None if joint is None else joint.q,
            offsets_px=None if joint is None else joint.offset_px,
            target_base=None if found is None else found.target_base,
            box_base=None if found is None else found.box_base,
            arm=self.arm,
            label=f"{self.label}  t = {self.t[i]:4.1f} s  end effector to sphere "
            f"{np.linalg.norm(truth.joints_base[3] - truth.target_base):.3f} m",
        )
        if i % self.gif_every == 0:
            self.animation.append(frame)
        if middle:
            self.example = (images[0], images[1], frame)

    def record(self) -> LoopRecord:
        """What the loop recorded."""
        assert self.example is not None
        return LoopRecord(
            t=self.t,
            clearance_true=self.clear_true,
            clearance_est=self.clear_est,
            target_seen=self.seen,
            no_answer=self.no_answer,
            stage_s=self.stage_s,
            example=self.example,
            animation=self.animation,
            failures=self.failures,
            camera_refinements=None
            if self.refiner is None
            else [a.to_dict() for a in self.refiner.attempts],
            **self.rec,
        )

    def close(self) -> None:
        """End a plug-in's threads."""
        for part in (self.plugin, self.vision.joints, self.vision.targets):
            if isinstance(part, PluginController | PluginJoints | PluginTargets):
                part.close()


def _hold(q: Array) -> Command:
    """The command of a frame a plug-in failed on: the last one again."""
    return Command(
        q=np.array(q, dtype=float),
        dq=np.zeros(4),
        goal=None,
        error=np.zeros(3),
        target=None,
        target_velocity=np.zeros(3),
        target_lost_s=float("inf"),
        reachable=False,
        clearance_m=None,
        locked=np.zeros(4, bool),
        speed_scale=1.0,
    )


def _plugin_parts(
    spec: LoopSpec, timeout: float, cameras: tuple[Camera, ...]
) -> tuple[Vision, PluginController]:
    """A plug-in loop's vision (its own parts, else armvision's) and its controller."""
    method = spec.plugin
    assert method is not None and method.controller is not None
    ours = Vision.of("ours", settings=JOINT_FIT, cameras=cameras)
    joints = (
        ours.joints
        if method.joints is None
        else PluginJoints(method.joints.make(), "colour", timeout)
    )
    targets = (
        ours.targets if method.targets is None else PluginTargets(method.targets.make(), timeout)
    )
    return Vision(joints, targets), PluginController(method.controller.make(), timeout)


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
    loop = _Loop(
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
                    goal_base=_vec(command.goal),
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
