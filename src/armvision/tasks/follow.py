"""Tasks 3.2 and 4.2: the end effector follows the target sphere, in closed loop by vision.

Every frame, at 30 Hz in the simulated world (light sweeping, targets on their paths):
render both cameras; estimate the arm (joint estimator, with the previous estimate moved
on by the controller's own last command as its prior) and the target (and the box) from
the two images, sharing one colour conversion per image; compute the command; apply it
and step. The controllers see only those estimates and their own past commands; the
truth (MuJoCo's poses) is recorded beside them for scoring only.

Three loops can run, each in its own world: armvision's follower, the same without its
null-space box term (4.2), and the seed team's controller with their vision.

The sphere's path is partly out of the arm's reach: with q4 within +-pi/2 the end
effector stays at least ``|3.5 + 3i| = 4.61`` m from J2, and for about half of each
30 s period the sphere comes closer than that (down to 3.87 m). No controller can then
bring the end effector nearer than the gap, so the metrics give that unavoidable
distance (the *reach bound*) and each loop's distance in excess of it beside the plain
end-effector-to-sphere distance.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import numpy as np

from armvision import kinematics
from armvision.control.baseline import SeedController
from armvision.control.clearance import arm_parts, clearance
from armvision.control.follow import (
    Avoidance,
    Command,
    FollowSettings,
    Gains,
    TargetFollower,
    predicted_q,
    reach_shell,
)
from armvision.report.overlay import annotate_pair, gif_bytes
from armvision.report.plots import line_plot, xyz_plot
from armvision.robot import make_arm
from armvision.sim import World
from armvision.targets import TARGETS
from armvision.tasks.base import TaskContext, TaskResult
from armvision.tasks.seed_about import BASELINE
from armvision.vision.baseline.joints import SeedJointEstimator
from armvision.vision.baseline.merge import NoAnswer
from armvision.vision.baseline.targets import SeedTargetDetector
from armvision.vision.joints import FitSettings, JointEstimate, JointEstimator
from armvision.vision.segment import ColourFrame
from armvision.vision.targets import TargetDetector, TargetEstimate

Array = np.ndarray

#: The scored window of a 60 s run, s; scaled with the duration of shorter runs.
WINDOW_S = (5.0, 60.0)
#: The clearance the null-space term must keep, m (issue 5).
REQUIRED_CLEARANCE_M = 0.25
#: Frames in the annotated GIF of a run (spread evenly over it).
GIF_FRAMES = 120
#: A loop counts as converged once its excess distance stays below this, m.
CONVERGED_M = 0.05

#: The joint estimator's settings in the loop: its prior is the previous estimate moved on
#: by the controller's own command, which the joints' position controllers carry out, so
#: it is trusted more than a prior from the estimate alone (FitSettings' default 0.1 rad).
JOINT_FIT = FitSettings(prior_sigma_rad=0.01)

#: Called every frame before the render as ``event(world, frame_index)``: a test or a
#: scenario may hide or move the target there.
Event = Callable[[World, int], None]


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

    #: Column names of ``stage_s``.
    STAGES = ("render", "vision", "control")

    @property
    def distance(self) -> Array:
        """True end-effector-to-sphere-centre distance, (N,), m."""
        return np.linalg.norm(self.ee_true - self.target_true, axis=1)


def ours_controller(avoid: bool, dt: float) -> TargetFollower:
    """armvision's follower, with or without the null-space box term."""
    arm = make_arm()
    avoidance = Avoidance(box_size=TARGETS.box_size) if avoid else None
    return TargetFollower(arm, Gains(), FollowSettings(dt=dt, avoidance=avoidance))


def _vec(p: Array | None) -> Array:
    return np.full(3, np.nan) if p is None else np.asarray(p, dtype=float)


def run_loop(
    kind: str,
    ctx: TaskContext,
    *,
    avoid: bool = False,
    event: Event | None = None,
    label: str | None = None,
    seed_q: str = "command",
    record: bool = False,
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
        The q the seed law starts from: their own previous command (the default, as
        their ``robot_control.py`` does), or their joint estimate from the images (as in
        the course's lab template, ``q = detect_joint_angles(image)``).
    record : bool
        Write the loop to the bag the runner asked for (``armvision run --record``).
    """
    if kind not in ("ours", "seed"):
        raise ValueError(f"kind must be 'ours' or 'seed', got {kind!r}")
    if seed_q not in ("vision", "command"):
        raise ValueError(f"seed_q must be 'vision' or 'command', got {seed_q!r}")
    # The same loop twice in a run (3.2's are 4.2's without the box term, and both
    # tasks' seed baseline) is run once: a loop is decided by these inputs alone. The
    # loop that writes the run's bag is always run.
    key = ("loop", kind, avoid and kind == "ours", seed_q, ctx.duration, ctx.frame_rate)
    recording = record and "record" in ctx.options
    if event is None and not recording and key in ctx.shared:
        return ctx.shared[key]
    result = _run_loop(
        kind, ctx, avoid=avoid, event=event, label=label, seed_q=seed_q, record=record
    )
    if event is None:
        ctx.shared[key] = result
    return result


def _run_loop(
    kind: str,
    ctx: TaskContext,
    *,
    avoid: bool,
    event: Event | None,
    label: str | None,
    seed_q: str,
    record: bool,
) -> LoopRecord:
    """:func:`run_loop` itself, without the sharing."""
    n, dt = ctx.frames, 1.0 / ctx.frame_rate
    arm = make_arm()
    follower = ours_controller(avoid, dt) if kind == "ours" else None
    seed_ctl = SeedController(arm) if kind == "seed" else None
    joints_ours, targets_ours = JointEstimator(settings=JOINT_FIT), TargetDetector()
    joints_seed, targets_seed = SeedJointEstimator(), SeedTargetDetector()
    rec: dict[str, Array] = {
        name: np.full((n, width), np.nan)
        for name, width in (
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
    }
    t = np.empty(n)
    clear_true, clear_est = np.empty(n), np.full(n, np.nan)
    seen = np.zeros(n, bool)
    no_answer = np.zeros(n, bool)
    since_answer = 1  # frames since the seed's last answer (their node started one before)
    stage_s = np.empty((n, 3))
    prior: JointEstimate | None = None
    prev_target: TargetEstimate | None = None
    progress = ctx.progress(label or kind, n)
    gif_every = max(3, n // GIF_FRAMES)
    animation: list[Array] = []
    recorder = ctx.recorder() if record else None
    with (
        recorder or nullcontext(),
        World("colour", targets=True, frame_rate=ctx.frame_rate) as world,
    ):
        for i in range(n):
            if event is not None:
                event(world, i)
            tick = time.perf_counter()
            image1, image2 = world.render()
            tock = time.perf_counter()
            joint: JointEstimate | None
            found: TargetEstimate | None
            if kind == "ours":
                frames = (ColourFrame(image1), ColourFrame(image2))
                joint = joints_ours.estimate_frames(frames, prior)
                found = targets_ours.estimate_frames(frames, prev_target)
            else:
                try:
                    joint = joints_seed.estimate(image1, image2, prior)
                    found = targets_seed.estimate(image1, image2, prev_target)
                except NoAnswer:
                    joint, found = None, None
                    no_answer[i] = True
            tack = time.perf_counter()
            command: Command
            if follower is not None:
                assert joint is not None and found is not None
                command = follower.step(joint.q, joint.ee_base, found.target_base, found.box_base)
                # The next frame's prior: this estimate moved on by our own command.
                prior = dataclasses.replace(
                    joint, q=predicted_q(joint.q, command.q, arm, dt), step=np.zeros(4)
                )
            else:
                assert seed_ctl is not None
                if joint is None or found is None or found.target_base is None:
                    command = seed_ctl.hold()  # no message: no callback, no new command
                    since_answer += 1
                else:
                    command = seed_ctl.step(
                        joint.ee_base,
                        found.target_base,
                        since_answer * dt,
                        q=joint.q if seed_q == "vision" else None,
                    )
                    since_answer = 1
                    prior = joint
            prev_target = found if found is not None else prev_target
            world.set_joint_command(command.q)
            done = time.perf_counter()
            stage_s[i] = (tock - tick, tack - tock, done - tack)
            truth = world.truth()
            assert truth.target_base is not None and truth.box_base is not None
            t[i] = truth.t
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
                seen[i] = found.target_base is not None
            rec["goal"][i] = _vec(command.goal)
            clear_true[i] = clearance(arm, truth.q, truth.box_base, TARGETS.box_size).distance
            if command.clearance_m is not None:
                clear_est[i] = command.clearance_m
            if recorder is not None:
                recorder.frame(
                    t[i],
                    images=(image1, image2),
                    q_true=truth.q,
                    q_command=command.q,
                    q_estimated=None if joint is None else joint.q,
                    target_command_base=truth.target_base,
                    box_command_base=truth.box_base,
                    target_estimated_base=None if found is None else found.target_base,
                    box_estimated_base=None if found is None else found.box_base,
                )
            if i % gif_every == 0 or i == n // 2:
                frame = annotate_pair(
                    (image1, image2),
                    q=None if joint is None else joint.q,
                    offsets_px=None if joint is None else joint.offset_px,
                    target_base=None if found is None else found.target_base,
                    box_base=None if found is None else found.box_base,
                    arm=arm,
                    label=f"{label or kind}  t = {t[i]:4.1f} s  end effector to sphere "
                    f"{np.linalg.norm(truth.joints_base[3] - truth.target_base):.3f} m",
                )
                if i % gif_every == 0:
                    animation.append(frame)
                if i == n // 2:
                    example = (image1, image2, frame)
            world.step(dt)
            progress.update(i + 1)
    return LoopRecord(
        t=t,
        clearance_true=clear_true,
        clearance_est=clear_est,
        target_seen=seen,
        no_answer=no_answer,
        stage_s=stage_s,
        example=example,
        animation=animation,
        **rec,
    )


# -- scoring ----------------------------------------------------------------------------


def window(ctx: TaskContext) -> tuple[float, float]:
    """The scored window: [5, 60] s for a 60 s run, scaled for other durations."""
    scale = ctx.duration / WINDOW_S[1]
    return WINDOW_S[0] * scale, WINDOW_S[1] * scale


def reach_bound(points: Array) -> Array:
    """The least possible end-effector distance to each point, (N,), m.

    The distance from the point to the arm's reachable shell about J2
    (:func:`~armvision.control.follow.reach_shell`), zero inside it.
    """
    centre, r_min, r_max = reach_shell(make_arm())
    r = np.linalg.norm(points - centre, axis=1)
    return np.maximum(np.maximum(r_min - r, r - r_max), 0.0)


def _stats(d: Array) -> dict[str, float]:
    return {"rms": float(np.sqrt(np.mean(d**2))), "max": float(np.max(d))}


def _converged_s(rec: LoopRecord, bound: Array) -> float | None:
    """First time after which the excess distance stays below CONVERGED_M for 1 s."""
    ok = (rec.distance - bound) < CONVERGED_M
    run = max(1, int(round(1.0 / max(rec.t[1] - rec.t[0], 1e-9)))) if len(rec.t) > 1 else 1
    for i in range(len(ok) - run + 1):
        if ok[i : i + run].all():
            return float(rec.t[i])
    return None


def score(records: dict[str, LoopRecord], ctx: TaskContext) -> dict[str, Any]:
    """Metrics of the loops over the scored window (see the module docstring)."""
    lo, hi = window(ctx)
    any_rec = next(iter(records.values()))
    in_window = (any_rec.t >= lo - 1e-9) & (any_rec.t <= hi + 1e-9)
    bound = reach_bound(any_rec.target_true)
    reachable = in_window & (bound == 0.0)
    metrics: dict[str, Any] = {}
    for name, rec in records.items():
        metrics[name] = _stats(rec.distance[in_window])
    metrics["window_s"] = [lo, hi]
    metrics["reach_bound"] = {
        **_stats(bound[in_window]),
        "unreachable_fraction": float(np.mean(bound[in_window] > 0)),
    }
    metrics["excess"] = {
        name: _stats((rec.distance - bound)[in_window]) for name, rec in records.items()
    }
    metrics["reachable_only"] = {
        name: _stats(rec.distance[reachable]) if reachable.any() else None
        for name, rec in records.items()
    }
    metrics["estimated_ee_error"] = {}
    for name, rec in records.items():
        err = np.linalg.norm(rec.ee_est - rec.ee_true, axis=1)[in_window]
        err = err[np.isfinite(err)]
        metrics["estimated_ee_error"][name] = _stats(err) if err.size else None
    target_err = {}
    for name, rec in records.items():
        found = in_window & np.all(np.isfinite(rec.target_est), axis=1)
        err = np.linalg.norm(rec.target_est - rec.target_true, axis=1)[found]
        target_err[name] = _stats(err) if found.any() else None
    metrics["estimated_target_error"] = target_err
    metrics["target_lost_frames"] = {
        name: int(np.count_nonzero(~rec.target_seen)) for name, rec in records.items()
    }
    metrics["no_answer_frames"] = {
        name: int(np.count_nonzero(rec.no_answer)) for name, rec in records.items()
    }
    metrics["converged_s"] = {name: _converged_s(rec, bound) for name, rec in records.items()}
    metrics["frames"] = len(any_rec.t)
    metrics["duration_s"] = ctx.duration
    metrics["frame_rate_hz"] = ctx.frame_rate
    return metrics


# -- the tasks --------------------------------------------------------------------------

_STYLES = {
    "sphere_true": {"color": "#222222", "lw": 2.2, "alpha": 0.45},
    "sphere_est": {"color": "#e07b00", "lw": 0.9, "ls": "--"},
    "ours_true": {"color": "#1f5fbf", "lw": 1.1},
    "ours_est": {"color": "#1f5fbf", "lw": 0.8, "ls": ":"},
    "no_null": {"color": "#7a3fb0", "lw": 0.9},
    "seed_true": {"color": "#c2185b", "lw": 0.9, "alpha": 0.8},
    "box": {"color": "#6d4c41", "lw": 1.4, "ls": "-."},
}


def _xyz_figures(task: str, records: dict[str, LoopRecord], *, with_box: bool) -> dict[str, Any]:
    ours = records["ours"]
    figures = {}
    for k, axis in enumerate("xyz"):
        series: dict[str, tuple[Array, dict]] = {
            "sphere (true)": (ours.target_true[:, k], _STYLES["sphere_true"]),
            "sphere (armvision's estimate)": (ours.target_est[:, k], _STYLES["sphere_est"]),
            "EE armvision (true)": (ours.ee_true[:, k], _STYLES["ours_true"]),
            "EE armvision (estimate)": (ours.ee_est[:, k], _STYLES["ours_est"]),
        }
        if "ours_without_null_space" in records:
            series["EE without null space (true)"] = (
                records["ours_without_null_space"].ee_true[:, k],
                _STYLES["no_null"],
            )
        series["EE seed (true)"] = (records["seed"].ee_true[:, k], _STYLES["seed_true"])
        if with_box:
            series["box (true)"] = (ours.box_true[:, k], _STYLES["box"])
        fig = xyz_plot(
            ours.t,
            series,
            axis=axis,
            title=f"Task {task}: end effector and sphere, {axis} (closed loop by vision)",
        )
        low, high = fig.axes[0].get_ylim()
        fig.axes[0].set_ylim(low, high + 0.35 * (high - low))  # room for the legend
        figures[f"{axis}.png"] = fig
    bound = reach_bound(ours.target_true)
    distance_series: dict[str, tuple[Array, dict]] = {
        "armvision": (ours.distance, _STYLES["ours_true"]),
    }
    if "ours_without_null_space" in records:
        distance_series["without null space"] = (
            records["ours_without_null_space"].distance,
            _STYLES["no_null"],
        )
    distance_series["seed"] = (records["seed"].distance, _STYLES["seed_true"])
    distance_series["reach bound (least possible)"] = (
        bound,
        {"color": "#888888", "lw": 2.0, "ls": "--"},
    )
    figures["distance.png"] = line_plot(
        ours.t,
        distance_series,
        ylabel="EE to sphere centre (m, true)",
        title=f"Task {task}: true end-effector-to-sphere distance",
    )
    excess_series = {
        name: (1e3 * (rec.distance - bound), style)
        for name, (rec, style) in {
            "armvision": (ours, _STYLES["ours_true"]),
            "without null space": (records.get("ours_without_null_space"), _STYLES["no_null"]),
        }.items()
        if rec is not None
    }
    fig = line_plot(
        ours.t,
        excess_series,
        ylabel="distance - reach bound (mm)",
        title=f"Task {task}: distance in excess of the least possible (armvision; the seed's "
        "is off this scale)",
    )
    settled = ours.t >= window_start(ours.t)
    scale = float(np.nanmax(np.abs(1e3 * (ours.distance - bound)[settled]), initial=1.0))
    fig.axes[0].set_ylim(-0.2 * scale, 1.5 * scale)
    figures["excess.png"] = fig
    return figures


def window_start(t: Array) -> float:
    """Start of the scored window for a run whose images are at times ``t``."""
    duration = float(t[-1] + (t[1] - t[0] if len(t) > 1 else 0.0))
    return WINDOW_S[0] * duration / WINDOW_S[1]


def _series(records: dict[str, LoopRecord], *, with_box: bool) -> dict[str, Array]:
    ours = records["ours"]
    out: dict[str, Array] = {"t": ours.t}
    for k, axis in enumerate("xyz"):
        out[f"sphere_true_{axis}"] = ours.target_true[:, k]
        if with_box:
            out[f"box_true_{axis}"] = ours.box_true[:, k]
    out["reach_bound"] = reach_bound(ours.target_true)
    for name, rec in records.items():
        for k, axis in enumerate("xyz"):
            out[f"{name}_ee_true_{axis}"] = rec.ee_true[:, k]
            out[f"{name}_ee_est_{axis}"] = rec.ee_est[:, k]
            out[f"{name}_sphere_est_{axis}"] = rec.target_est[:, k]
            if with_box:
                out[f"{name}_box_est_{axis}"] = rec.box_est[:, k]
        for j in range(4):
            out[f"{name}_q{j + 1}_command"] = rec.q_command[:, j]
        out[f"{name}_distance"] = rec.distance
        if with_box:
            out[f"{name}_clearance_true"] = rec.clearance_true
    return out


def _timing_note(records: dict[str, LoopRecord]) -> dict[str, float]:
    """Our loop's mean time per stage, ms, and its rate.

    For the summary, not for ``metrics.json``: wall times differ from run to run, the
    metrics must not.
    """
    rec = records["ours"]
    ms = {k: 1e3 * float(np.mean(rec.stage_s[:, j])) for j, k in enumerate(rec.STAGES)}
    ms["total"] = 1e3 * float(np.mean(rec.stage_s.sum(axis=1)))
    return {
        "ours_iterations_per_s": 1e3 / ms["total"],
        **{f"ours_{k}_ms": v for k, v in ms.items()},
    }


def run_follow(ctx: TaskContext) -> TaskResult:
    """Task 3.2: closed-loop following of the sphere (see the module docstring)."""
    records = {
        "ours": run_loop("ours", ctx, label="3.2", record=True),
        "seed": run_loop("seed", ctx, label="3.2s"),
    }
    metrics = score(records, ctx)
    return TaskResult(
        name="3.2",
        title="Closed-loop control",
        metrics=metrics,
        series=_series(records, with_box=False),
        figures=_xyz_figures("3.2", records, with_box=False),
        headline={
            "ee_to_sphere_rms_m": {w: metrics[w]["rms"] for w in records},
            "ee_to_sphere_max_m": {w: metrics[w]["max"] for w in records},
            "reach_bound_rms_m": metrics["reach_bound"]["rms"],
            "excess_rms_m": {w: metrics["excess"][w]["rms"] for w in records},
            **_timing_note(records),
        },
        description=_about("3.2", metrics),
        images=_images(records["ours"]),
        blobs={"annotated.gif": gif_bytes(records["ours"].animation, fps=10.0)},
    )


def run_avoid(ctx: TaskContext) -> TaskResult:
    """Task 4.2: following with the null-space box term, beside the same without it."""
    records = {
        "ours": run_loop("ours", ctx, avoid=True, label="4.2", record=True),
        "ours_without_null_space": run_loop("ours", ctx, avoid=False, label="4.2n"),
        "seed": run_loop("seed", ctx, label="4.2s"),
    }
    metrics = score(records, ctx)
    for name, rec in records.items():
        metrics[name]["min_clearance"] = float(rec.clearance_true.min())
    metrics["required_clearance_m"] = REQUIRED_CLEARANCE_M
    plain = metrics["ours_without_null_space"]
    metrics["ratio_to_without_null_space"] = {
        k: metrics["ours"][k] / plain[k] if plain[k] > 0 else None for k in ("rms", "max")
    }
    in_the_way, setup, way_figure = _box_in_the_way_runs(ctx)
    metrics["box_in_the_way"] = in_the_way
    metrics["box_in_the_way_setup"] = setup
    figures = _xyz_figures("4.2", records, with_box=True)
    figures["clearance_box_in_the_way.png"] = way_figure
    clear_series: dict[str, tuple[Array, dict]] = {
        "armvision (true)": (records["ours"].clearance_true, _STYLES["ours_true"]),
        "armvision (its estimate)": (records["ours"].clearance_est, _STYLES["ours_est"]),
        "without null space (true)": (
            records["ours_without_null_space"].clearance_true,
            _STYLES["no_null"],
        ),
        "seed (true)": (records["seed"].clearance_true, _STYLES["seed_true"]),
    }
    figures["clearance.png"] = line_plot(
        records["ours"].t,
        clear_series,
        ylabel="arm to box surface (m)",
        title="Task 4.2: smallest gap between any arm part and the box "
        f"(dotted: {REQUIRED_CLEARANCE_M} m)",
        hline=REQUIRED_CLEARANCE_M,
    )
    return TaskResult(
        name="4.2",
        title="Null-space control",
        metrics=metrics,
        series=_series(records, with_box=True),
        figures=figures,
        headline={
            "ee_to_sphere_rms_m": {w: metrics[w]["rms"] for w in records},
            "ee_to_sphere_max_m": {w: metrics[w]["max"] for w in records},
            "min_clearance_m": {w: metrics[w]["min_clearance"] for w in records},
            "reach_bound_rms_m": metrics["reach_bound"]["rms"],
            **_timing_note(records),
        },
        description=_about("4.2", metrics),
        images=_images(records["ours"]),
        blobs={"annotated.gif": gif_bytes(records["ours"].animation, fps=10.0)},
    )


#: The box-in-the-way check of 4.2: a still target, and how long to hold it, s.
IN_THE_WAY_TARGET = (3.0, 1.0, 6.0)
IN_THE_WAY_S = 3.0


def box_in_the_way(target: Array, gap_m: float = 0.15) -> Array:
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


def _box_in_the_way_runs(ctx: TaskContext) -> tuple[dict[str, Any], dict[str, Any], Any]:
    """The null-space term where it has work to do: a box put 0.15 m from the arm."""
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
            "armvision (true)": (runs["ours"].clearance_true, _STYLES["ours_true"]),
            "without null space (true)": (
                runs["ours_without_null_space"].clearance_true,
                _STYLES["no_null"],
            ),
        },
        ylabel="arm to box surface (m)",
        title="Task 4.2, box in the way: still target, box placed 0.15 m from where plain "
        "following puts the arm",
        hline=REQUIRED_CLEARANCE_M,
    )
    return out, setup, figure


def _images(rec: LoopRecord) -> dict[str, Array]:
    return {
        "frame_camera1.png": rec.example[0],
        "frame_camera2.png": rec.example[1],
        "frame_annotated.png": rec.example[2],
    }


@dataclass(frozen=True)
class FollowTask:
    """Task 3.2 (``avoid`` False) or 4.2 (True), as the runner calls it."""

    name: str
    avoid: bool
    #: It can write a bag of its frames (``armvision run --record``).
    records: bool = True

    def __call__(self, ctx: TaskContext) -> TaskResult:
        """Run the task."""
        return run_avoid(ctx) if self.avoid else run_follow(ctx)


TASK32 = FollowTask("3.2", avoid=False)
TASK42 = FollowTask("4.2", avoid=True)


def _about(task: str, metrics: dict[str, Any]) -> str:
    lo, hi = metrics["window_s"]
    text = (
        f"The arm starts upright and follows the target sphere on its path at 30 Hz for "
        f"{metrics['duration_s']:g} s, with the light sweeping and the box moving. Every "
        f"frame both cameras are rendered, the arm and the targets are estimated from the "
        f"two images alone, and the controller's joint command is applied. armvision: "
        f"damped least-squares Jacobian control with feed-forward of the target's "
        f"estimated velocity, the goal kept inside the arm's reach, joint limits "
        f"respected; the seed team: their law and their vision (below). Scored on the true "
        f"end-effector-to-sphere-centre distance over t in [{lo:g}, {hi:g}] s. For "
        f"{100 * metrics['reach_bound']['unreachable_fraction']:.0f}% of that window the "
        f"sphere is out of reach (closer to J2 than the folded arm's 4.61 m), so no "
        f"controller can do better than the reach bound (RMS "
        f"{metrics['reach_bound']['rms']:.3f} m, max {metrics['reach_bound']['max']:.3f} m)."
    )
    if task == "4.2":
        way = metrics["box_in_the_way"]
        text += (
            " The null-space term climbs the gradient of the clearance between every arm "
            "part (links as capsules, spheres) and the estimated box, and a velocity damper "
            "keeps any step from closing that gap below 0.3 m; the same loop without them "
            "is reported beside. Clearances are true surface-to-surface gaps. On B(t) the "
            "box comes no nearer than "
            f"{metrics['ours_without_null_space']['min_clearance']:.2f} m to the arm even "
            "without the term, so a second check puts it where it matters: a "
            "still target, and the box placed 0.15 m from where plain following puts the "
            f"arm ({metrics['box_in_the_way_setup']['duration_s']:g} s): smallest gap without "
            f"the term "
            f"{way['ours_without_null_space']['min_clearance']:.3f} m, with it "
            f"{way['ours']['min_clearance']:.3f} m."
        )
    return f"{text}\n\n{BASELINE['3.2']}"
