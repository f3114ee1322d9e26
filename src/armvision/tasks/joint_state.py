"""Tasks 2.1, 4.1 and 4.3 (the black arm): joint angles from the two images.

The arm follows the task's trajectory at 30 Hz in the simulated world (light sweep on,
targets moving as in the original, so they sometimes hide a sphere); every frame both
our estimator and the seed team's method estimate q from the two images alone, each
with its own previous estimate, and are compared with the true q. Frames the seed
team's code answers nothing for (it crashes or hangs) are counted and left out.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import numpy as np

from armvision.camera import Camera
from armvision.report.overlay import annotate_pair, gif_bytes, gif_stride
from armvision.report.plots import joint_plot
from armvision.robot import SPHERES, Arm, Variant, make_arm
from armvision.sim import World
from armvision.sim.trajectories import Trajectory, task21, task41
from armvision.tasks import plugin_runs
from armvision.tasks.base import TaskContext, TaskResult
from armvision.tasks.metrics import joint_errors, joint_stats, twin_flips
from armvision.tasks.seed_about import BASELINE
from armvision.vision.baseline.merge import NoAnswer
from armvision.vision.estimates import JointEstimate, JointsFromImages
from armvision.vision.methods import joint_estimator

Array = np.ndarray

#: A sphere is hidden in a view when less than this fraction of it can be seen.
HIDDEN_FRACTION = 0.1


@dataclass(frozen=True)
class JointTask:
    """One joint-angle task: its trajectory, arm and which joints the coursework scores."""

    name: str
    title: str
    trajectory: Trajectory
    variant: Variant
    joints: tuple[int, ...]
    ours: Callable[[tuple[Camera, ...]], JointsFromImages]  # given the cameras it assumes
    seed: Callable[[], JointsFromImages]
    about: str
    #: It can write a bag of its frames (``armvision run --record``) and a Rerun
    #: recording (``--rerun``).
    records: bool = True

    def __call__(self, ctx: TaskContext) -> TaskResult:
        """Run the task."""
        return run_joint_task(self, ctx)


def run_joint_task(task: JointTask, ctx: TaskContext) -> TaskResult:
    """Run a joint-angle task for ``ctx.duration`` seconds; see the module docstring."""
    n = ctx.frames
    ours, seed = task.ours(ctx.estimator_cameras()), task.seed()
    t = np.empty(n)
    commanded, true, est_ours, est_seed = (np.empty((n, 4)) for _ in range(4))
    visible_fraction = np.empty((n, 6, 2))
    ours_visible = np.empty((n, 4, 2), bool)
    residual = np.empty(n)
    held = np.empty((n, 4), bool)
    flagged = np.zeros(n, bool)
    ee_sigma = np.full(n, np.nan)
    seconds = {"ours": 0.0, "seed": 0.0}
    prev_ours: JointEstimate | None = None
    prev_seed: JointEstimate | None = None
    no_answer = np.zeros(n, bool)
    progress = ctx.progress(task.name, n)
    gif_every = gif_stride(n)
    animation = []
    rerun = ctx.rerun_logger(variant=task.variant)
    view = ctx.camera_view()
    plugins = plugin_runs.joint_runs(ctx, task.variant)
    with (
        ctx.recorder() or nullcontext() as recorder,
        rerun or nullcontext(),
        World(task.variant, targets=True, cameras=ctx.world_cameras()) as world,
    ):
        for i in range(n):
            t[i] = (i + 1) / ctx.frame_rate
            commanded[i] = world.set_joint_command(task.trajectory(t[i]))
            world.step(1.0 / ctx.frame_rate)
            image1, image2 = view(*world.render())
            truth = world.truth()
            true[i] = truth.q
            visible_fraction[i] = world.visible_fractions()
            start = time.perf_counter()
            prev_ours = ours.estimate(image1, image2, prev_ours)
            middle = time.perf_counter()
            try:
                prev_seed = seed.estimate(image1, image2, prev_seed)
                est_seed[i] = prev_seed.q
            except NoAnswer:
                no_answer[i] = True
                est_seed[i] = np.nan
            seconds["ours"] += middle - start
            seconds["seed"] += time.perf_counter() - middle
            est_ours[i] = prev_ours.q
            for run in plugins:
                run.frame(i, t[i], image1, image2)
            ours_visible[i], residual[i], held[i] = (
                prev_ours.visible,
                prev_ours.residual_px,
                prev_ours.held,
            )
            flagged[i] = bool(getattr(prev_ours, "flagged", False))
            sigma = getattr(prev_ours, "ee_sigma_m", None)
            ee_sigma[i] = np.nan if sigma is None else sigma
            if recorder is not None:
                recorder.frame(
                    t[i],
                    images=(image1, image2),
                    q_true=true[i],
                    q_command=commanded[i],
                    q_estimated=est_ours[i],
                    target_command_base=truth.target_base,
                    box_command_base=truth.box_base,
                )
            if rerun is not None:
                rerun.frame(
                    t[i],
                    images=(image1, image2),
                    joint=prev_ours,
                    q_true=truth.q,
                    target_true_base=truth.target_base,
                    box_true_base=truth.box_base,
                )
            if i % gif_every == 0 or i == n // 2:
                error = np.abs(joint_errors(est_ours[i : i + 1], true[i : i + 1]))[0]
                frame = annotate_pair(
                    (image1, image2),
                    q=prev_ours.q,
                    offsets_px=prev_ours.offset_px,
                    arm=ours_arm(task),
                    label=f"task {task.name}  t = {t[i]:4.1f} s  "
                    f"largest joint error {error[list(j - 1 for j in task.joints)].max():.3f} rad",
                )
                if i % gif_every == 0:
                    animation.append(frame)
                if i == n // 2:
                    example = (image1, image2, frame)
            progress.update(i + 1)
    plugin_runs.close_all(plugins)
    est_plugin = {run.name: plugin_runs.joint_q(run) for run in plugins}

    hidden = visible_fraction[:, :4] < HIDDEN_FRACTION
    metrics: dict[str, Any] = {
        "ours": joint_stats(est_ours, true, task.joints),
        "seed": joint_stats(est_seed, true, task.joints),
        **{
            run.name: {
                **plugin_runs.finite_or_none(joint_stats(est_plugin[run.name], true, task.joints)),
                "failed_frames": run.log.counts(),
            }
            for run in plugins
        },
        "frames": n,
        "duration_s": ctx.duration,
        "frame_rate_hz": ctx.frame_rate,
        "light_sweep": True,
        "variant": task.variant,
        "hidden_frames": {
            name: {
                "one_view": int(np.count_nonzero(hidden[:, k].any(axis=1))),
                "both_views": int(np.count_nonzero(hidden[:, k].all(axis=1))),
            }
            for k, name in enumerate(SPHERES)
        },
        "held_frames": {f"q{j + 1}": int(np.count_nonzero(held[:, j])) for j in range(4)},
        "flagged_frames": int(np.count_nonzero(flagged)),
        "twin_flips": {
            "ours": twin_flips(est_ours, true),
            "seed": twin_flips(est_seed, true),
            **{name: twin_flips(q, true) for name, q in est_plugin.items()},
        },
        "no_answer_frames": {"ours": 0, "seed": int(np.count_nonzero(no_answer))},
    }
    if plugins:
        metrics["plugins"] = {run.name: run.about() for run in plugins}
    series: dict[str, Array] = {"t": t}
    for j in range(4):
        series[f"q{j + 1}_commanded"] = commanded[:, j]
        series[f"q{j + 1}_true"] = true[:, j]
        series[f"q{j + 1}_ours"] = est_ours[:, j]
        series[f"q{j + 1}_seed"] = est_seed[:, j]
        for name, q in est_plugin.items():
            series[f"q{j + 1}_{name}"] = q[:, j]
    for k, name in enumerate(SPHERES):
        for c in range(2):
            series[f"{name}_visible_cam{c + 1}"] = visible_fraction[:, k, c]
            series[f"{name}_detected_cam{c + 1}"] = ours_visible[:, k, c].astype(float)
    series["residual_px"] = residual
    series["flagged"] = flagged.astype(float)
    series["ee_sigma_m"] = ee_sigma
    for run in plugins:
        series[f"{run.name}_failure"] = run.log.codes.astype(float)

    figures = {
        f"q{j}.png": joint_plot(
            t,
            joint=j,
            true=true[:, j - 1],
            commanded=commanded[:, j - 1],
            ours=est_ours[:, j - 1],
            seed=est_seed[:, j - 1],
            title=f"Task {task.name}: joint {j}, estimated from the images against true",
            others={name: q[:, j - 1] for name, q in est_plugin.items()},
        )
        for j in task.joints
    }
    who_ran = ("ours", "seed", *est_plugin)
    headline = {
        f"q{j}_rmse_rad": {who: metrics[who][f"q{j}"]["rmse"] for who in who_ran}
        for j in task.joints
    }
    headline["max_error_rad"] = {
        who: _largest([metrics[who][f"q{j}"]["max"] for j in task.joints]) for who in who_ran
    }
    headline["no_answer_frames"] = metrics["no_answer_frames"]
    if plugins:
        headline["failed_frames"] = {
            run.name: int(run.log.codes.astype(bool).sum()) for run in plugins
        }
    seconds |= {run.name: run.seconds for run in plugins}
    timing = {who: 1e3 * s / n for who, s in seconds.items()}
    return TaskResult(
        name=task.name,
        title=task.title,
        metrics=metrics,
        series=series,
        figures=figures,
        headline={**headline, "ms_per_frame": timing},
        description=f"{task.about}\n\n{BASELINE[task.name]}",
        images={
            "frame_camera1.png": example[0],
            "frame_camera2.png": example[1],
            "frame_annotated.png": example[2],
        },
        blobs={"annotated.gif": gif_bytes(animation, fps=10.0)},
    )


def _largest(values: list[float | None]) -> float | None:
    """The largest, None when any is None (a plug-in that answered no frame)."""
    return None if any(v is None for v in values) else max(v for v in values if v is not None)


def ours_arm(task: JointTask) -> Arm:
    """The arm model the task's estimator uses (for drawing its estimate)."""
    return make_arm(task.variant)


def _about(name: str, motion: str, joints: str) -> str:
    return (
        f"The arm follows the task {name} trajectory ({motion}) for the whole run at 30 Hz "
        f"with the ambient light sweeping between 0.1 and 0.7 and the targets moving on "
        f"their paths. Every frame, {joints} are estimated from the two camera images "
        f"alone, by armvision (hue segmentation, silhouette points, a calibrated pinhole "
        f"model fit with the sphere offsets) and by the seed team's method (below), and "
        f"compared with the true angles read from the simulator. Errors in rad."
    )


TASK21 = JointTask(
    name="2.1",
    title="Joint state estimation",
    trajectory=task21,
    variant="colour",
    joints=(2, 3, 4),
    ours=lambda cameras: joint_estimator("ours", "colour", cameras=cameras),
    seed=lambda: joint_estimator("seed", "colour", fixed_q1=0.0),
    about=_about("2.1", "q1 = 0, q2..q4 = (pi/2) sin(pi t / 15, 18, 20)", "q2, q3 and q4"),
)

TASK41 = JointTask(
    name="4.1",
    title="Joint state estimation II",
    trajectory=task41,
    variant="colour",
    joints=(1, 2, 3, 4),
    ours=lambda cameras: joint_estimator("ours", "colour", cameras=cameras),
    seed=lambda: joint_estimator("seed", "colour", fixed_q1=0.0),  # their code has no q1
    about=_about("4.1", "as 2.1 plus q1 = pi sin(pi t / 15)", "all four angles"),
)

TASK43 = JointTask(
    name="4.3",
    title="Joint state estimation for the black arm",
    trajectory=task21,
    variant="black",
    joints=(2, 3, 4),
    ours=lambda cameras: joint_estimator("ours", "black", fixed_q1=0.0, cameras=cameras),
    seed=lambda: joint_estimator("seed", "black", fixed_q1=0.0),
    about=(
        "The all-black arm follows the task 2.1 trajectory (q1 = 0, q2..q4 = (pi/2) "
        "sin(pi t / 15, 18, 20)) for the whole run at 30 Hz with the ambient light "
        "sweeping between 0.1 and 0.7 and the targets moving on their paths. Every frame, "
        "q2, q3 and q4 are estimated from the two camera images alone, by armvision (the "
        "dark shape's outline fitted with the calibrated pinhole model of every sphere "
        "and link, q1 held at 0 as the coursework does) and by the seed team's method "
        "(below), and compared with the true angles read from the simulator. Errors in rad."
    ),
)
