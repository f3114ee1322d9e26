"""One closed loop's state, frame by frame: its vision, its controller, what it records.

:class:`LoopSpec` says which loop (armvision's follower with or without its box term, the
seed team's, or a plug-in's); :class:`LoopState` holds its vision, its controller and
their priors, sees a frame's images, commands, and records the frame beside the truth
(for scoring only). :func:`armvision.tasks.closed_loop.run_loop` drives it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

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
from armvision.report.overlay import annotate_pair, gif_stride
from armvision.robot import Arm, make_arm
from armvision.sim import Truth
from armvision.target_shapes import TARGETS
from armvision.tasks.loop_record import SERIES, LoopRecord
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


def vec_or_nan(p: Array | None) -> Array:
    """``p`` as a float array, shape (3,); NaN for a point that is missing (None)."""
    return np.full(3, np.nan) if p is None else np.asarray(p, dtype=float)


class LoopState:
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
        self.rec = {name: np.full((n, width), np.nan) for name, width in SERIES}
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
            rec["target_est"][i] = vec_or_nan(found.target_base)
            rec["box_est"][i] = vec_or_nan(found.box_base)
            self.seen[i] = found.target_base is not None
        rec["goal"][i] = vec_or_nan(command.goal)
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
