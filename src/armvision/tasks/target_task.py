"""Task 2.2: the target sphere and the box in 3D, from the two camera images.

The sphere and the box move on S(t) and B(t) (SPEC section 3) while the arm follows the
task 2.1 trajectory, so it sometimes crosses in front of them, at 30 Hz with the light
sweeping. Every frame our detector (on the colour frames the joint estimator shares) and
the seed team's method find both objects (theirs: the target only), each with its own
previous estimate, and are compared with the true centres read from the simulator.
"""

from __future__ import annotations

import json
import time
from contextlib import nullcontext
from typing import Any

import numpy as np

from armvision.report.overlay import annotate_pair, gif_bytes, gif_stride
from armvision.report.plots import coordinate_plot
from armvision.sim import World
from armvision.sim.trajectories import task21
from armvision.tasks import plugin_runs
from armvision.tasks.base import TaskContext, TaskResult
from armvision.tasks.seed_about import BASELINE
from armvision.vision.baseline.merge import NoAnswer
from armvision.vision.estimates import TargetEstimate
from armvision.vision.methods import Vision, target_detector

Array = np.ndarray

#: Identity is scored in frames where both objects are at least this visible in both views.
IDENTITY_VISIBLE = 0.5
AXES = "xyz"

ABOUT = (
    "The target sphere and the box move on their paths S(t) and B(t) while the arm "
    "follows the task 2.1 trajectory (so it sometimes passes in front of them), at 30 Hz "
    "with the ambient light sweeping between 0.1 and 0.7. Every frame both centres are "
    "found from the two camera images alone: by armvision (hue segmentation, the sphere "
    "told from the box by shape, and a fit of both 3D centres to the orange silhouette "
    "points of both views, with the perspective images of a sphere and of a box) and by "
    "the seed team's method (below), and compared with the true centres read from the "
    "simulator. Errors are 3D distances in m, over the frames where an object was found; "
    "a frame where the sphere is not found counts as lost. Identity is the fraction of "
    "frames, among those where both objects are at least half visible in both views, in "
    "which both are found and neither is nearer the other's true centre than its own "
    "(`details.json` has the same for the sphere alone, `target_identity_accuracy`, and "
    "the frames the seed's code answers nothing for, `no_answer_frames`)."
)


def _finite(x: float | None) -> float:
    """A sigma for the CSV: NaN for None or inf."""
    return float("nan") if x is None or not np.isfinite(x) else float(x)


def _vector(p: Array | None) -> Array:
    return np.full(3, np.nan) if p is None else np.asarray(p, dtype=float)


def _error_stats(error: Array) -> dict[str, float | None]:
    """RMSE and largest of a 3D error series over the frames it is finite (None: none)."""
    e = error[np.isfinite(error)]
    if not e.size:
        return {"rmse": None, "max": None}
    return {"rmse": float(np.sqrt(np.mean(e**2))), "max": float(e.max())}


def identity(target: Array, box: Array, true_target: Array, true_box: Array) -> Array:
    """Per frame: both objects found and neither nearer the other's true centre, (N,) bool.

    All inputs (N, 3), m; NaN rows where not found.
    """
    to_own_t = np.linalg.norm(target - true_target, axis=1)
    to_other_t = np.linalg.norm(target - true_box, axis=1)
    to_own_b = np.linalg.norm(box - true_box, axis=1)
    to_other_b = np.linalg.norm(box - true_target, axis=1)
    with np.errstate(invalid="ignore"):
        return (to_own_t < to_other_t) & (to_own_b < to_other_b)


def target_identity(target: Array, true_target: Array, true_box: Array, scored: Array) -> Any:
    """The sphere's identity alone: scored frames where it is found nearer its own centre.

    Nearer its own true centre than the box's; None without scored frames. Inputs
    (N, 3), m, NaN where not found.
    """
    with np.errstate(invalid="ignore"):
        right = np.linalg.norm(target - true_target, axis=1) < np.linalg.norm(
            target - true_box, axis=1
        )
    return float(right[scored].mean()) if scored.any() else None


def scores(
    target: Array, box: Array, true_target: Array, true_box: Array, scored: Array
) -> dict[str, Any]:
    """The ``metrics.json`` block of one method (see the module and ``ABOUT``)."""
    right = identity(target, box, true_target, true_box)
    return {
        "target": _error_stats(np.linalg.norm(target - true_target, axis=1)),
        "box": _error_stats(np.linalg.norm(box - true_box, axis=1)),
        "identity_accuracy": float(right[scored].mean()) if scored.any() else None,
        "lost_frames": int(np.count_nonzero(np.isnan(target[:, 0]))),
    }


def run_target_task(ctx: TaskContext) -> TaskResult:
    """Run task 2.2 for ``ctx.duration`` seconds; see the module docstring."""
    n = ctx.frames
    ours, seed = Vision.of("ours", cameras=ctx.estimator_cameras()), target_detector("seed")
    t = np.empty(n)
    true_t, true_b, ours_t, ours_b, seed_t, seed_b = (np.empty((n, 3)) for _ in range(6))
    visible = np.empty((n, 2, 2))  # (target, box) x (camera 1, camera 2)
    seen_t, seen_b = np.empty((n, 2), bool), np.empty((n, 2), bool)
    tracked, residual = np.empty(n, bool), np.empty(n)
    # Each object's flag and sigma (m; NaN where the method says nothing or inf).
    flag_t, flag_b = np.zeros(n), np.zeros(n)
    sigma_t, sigma_b = np.full(n, np.nan), np.full(n, np.nan)
    seconds = {"ours": 0.0, "ours_colour_frames": 0.0, "seed": 0.0}
    prev_ours: TargetEstimate | None = None
    prev_seed: TargetEstimate | None = None
    no_answer = np.zeros(n, bool)
    progress = ctx.progress("2.2", n)
    gif_every = gif_stride(n)
    animation = []
    rerun = ctx.rerun_logger()
    view = ctx.camera_view()
    plugins = plugin_runs.target_runs(ctx)
    with (
        ctx.recorder() or nullcontext() as recorder,
        rerun or nullcontext(),
        World("colour", targets=True, cameras=ctx.world_cameras()) as world,
    ):
        for i in range(n):
            t[i] = (i + 1) / ctx.frame_rate
            command = world.set_joint_command(task21(t[i]))
            world.step(1.0 / ctx.frame_rate)
            image1, image2 = view(*world.render())
            truth = world.truth()
            assert truth.target_base is not None and truth.box_base is not None
            true_t[i], true_b[i] = truth.target_base, truth.box_base
            visible[i] = world.visible_fractions()[4:]
            start = time.perf_counter()
            frames = ours.frames(image1, image2)
            converted = time.perf_counter()
            prev_ours = ours.estimate_targets(frames, prev_ours)
            middle = time.perf_counter()
            try:
                prev_seed = seed.estimate(image1, image2, prev_seed)
                seed_t[i], seed_b[i] = _vector(prev_seed.target_base), _vector(prev_seed.box_base)
            except NoAnswer:
                no_answer[i] = True
                seed_t[i], seed_b[i] = np.nan, np.nan
            seconds["ours_colour_frames"] += converted - start
            seconds["ours"] += middle - converted
            seconds["seed"] += time.perf_counter() - middle
            ours_t[i], ours_b[i] = _vector(prev_ours.target_base), _vector(prev_ours.box_base)
            for run in plugins:
                run.frame(i, t[i], image1, image2)
            seen_t[i], seen_b[i] = prev_ours.target_seen, prev_ours.box_seen
            tracked[i], residual[i] = prev_ours.tracked, prev_ours.residual_px
            flag_t[i] = float(prev_ours.target_flagged)
            flag_b[i] = float(prev_ours.box_flagged)
            sigma_t[i] = _finite(prev_ours.target_sigma_m)
            sigma_b[i] = _finite(prev_ours.box_sigma_m)
            if recorder is not None:
                recorder.frame(
                    t[i],
                    images=(image1, image2),
                    q_true=truth.q,
                    q_command=command,
                    target_command_base=truth.target_base,
                    box_command_base=truth.box_base,
                    target_estimated_base=prev_ours.target_base,
                    box_estimated_base=prev_ours.box_base,
                )
            if rerun is not None:
                rerun.frame(
                    t[i],
                    images=(image1, image2),
                    targets=prev_ours,
                    q_true=truth.q,
                    target_true_base=truth.target_base,
                    box_true_base=truth.box_base,
                )
            if i % gif_every == 0 or i == n // 2:
                error = np.linalg.norm(ours_t[i] - true_t[i])
                frame = annotate_pair(
                    (image1, image2),
                    q=None,
                    target_base=prev_ours.target_base,
                    box_base=prev_ours.box_base,
                    label=f"task 2.2  t = {t[i]:4.1f} s  sphere error "
                    + ("lost" if prev_ours.lost else f"{error:.3f} m"),
                )
                if i % gif_every == 0:
                    animation.append(frame)
                if i == n // 2:
                    example = (image1, image2, frame)
            progress.update(i + 1)
    plugin_runs.close_all(plugins)
    found = {run.name: plugin_runs.target_positions(run) for run in plugins}

    scored = np.all(visible >= IDENTITY_VISIBLE, axis=(1, 2))
    metrics = {
        "ours": scores(ours_t, ours_b, true_t, true_b, scored),
        "seed": scores(seed_t, seed_b, true_t, true_b, scored),
    }
    for run in plugins:
        mine, its_box = found[run.name]
        # Frames it failed on are NaN (not found) in its series, counted apart here.
        metrics[run.name] = {
            **scores(mine, its_box, true_t, true_b, scored),
            "failed_frames": run.log.counts(),
        }
    if plugins:
        metrics["plugins"] = {run.name: run.about() for run in plugins}
    who_ran = ("ours", "seed", *found)
    seconds |= {run.name: run.seconds for run in plugins}
    timing = {who: 1e3 * s / n for who, s in seconds.items()}
    details: dict[str, Any] = {
        "frames": n,
        "duration_s": ctx.duration,
        "frame_rate_hz": ctx.frame_rate,
        "light_sweep": True,
        "identity_frames": int(np.count_nonzero(scored)),
        "target_identity_accuracy": {
            "ours": target_identity(ours_t, true_t, true_b, scored),
            "seed": target_identity(seed_t, true_t, true_b, scored),
            **{
                name: target_identity(mine, true_t, true_b, scored)
                for name, (mine, _) in found.items()
            },
        },
        "no_answer_frames": {"ours": 0, "seed": int(np.count_nonzero(no_answer))},
        "box_lost_frames": {
            "ours": int(np.count_nonzero(np.isnan(ours_b[:, 0]))),
            "seed": int(np.count_nonzero(np.isnan(seed_b[:, 0]))),
            **{name: int(np.count_nonzero(np.isnan(b[:, 0]))) for name, (_, b) in found.items()},
        },
        "ours_seen_frames": {
            "target": {
                "both_views": int(seen_t.all(axis=1).sum()),
                "one_view": int((seen_t.sum(axis=1) == 1).sum()),
            },
            "box": {
                "both_views": int(seen_b.all(axis=1).sum()),
                "one_view": int((seen_b.sum(axis=1) == 1).sum()),
            },
        },
        "ours_tracked_frames": int(np.count_nonzero(tracked)),
        "hidden_frames": {
            name: {
                "less_than_half_in_a_view": int(
                    np.count_nonzero((visible[:, k] < 0.5).any(axis=1))
                ),
                "hidden_in_a_view": int(np.count_nonzero((visible[:, k] < 0.1).any(axis=1))),
            }
            for k, name in enumerate(("target", "box"))
        },
        "ms_per_frame": timing,
    }
    series: dict[str, Array] = {"t": t}
    for name, true, mine, theirs in (
        ("target", true_t, ours_t, seed_t),
        ("box", true_b, ours_b, seed_b),
    ):
        for j, a in enumerate(AXES):
            series[f"{name}_{a}_true"] = true[:, j]
            series[f"{name}_{a}_ours"] = mine[:, j]
            series[f"{name}_{a}_seed"] = theirs[:, j]
        series[f"{name}_error_ours"] = np.linalg.norm(mine - true, axis=1)
        series[f"{name}_error_seed"] = np.linalg.norm(theirs - true, axis=1)
        for plugin, positions in found.items():
            estimated = positions[0 if name == "target" else 1]
            for j, a in enumerate(AXES):
                series[f"{name}_{a}_{plugin}"] = estimated[:, j]
            series[f"{name}_error_{plugin}"] = np.linalg.norm(estimated - true, axis=1)
    for k, (name, seen) in enumerate((("target", seen_t), ("box", seen_b))):
        for c in range(2):
            series[f"{name}_visible_cam{c + 1}"] = visible[:, k, c]
            series[f"{name}_seen_cam{c + 1}"] = seen[:, c].astype(float)
    series["residual_px"] = residual
    series["tracked"] = tracked.astype(float)
    for run in plugins:
        series[f"{run.name}_failure"] = run.log.codes.astype(float)
    series["target_flagged"] = flag_t
    series["target_sigma_m"] = sigma_t
    series["box_flagged"] = flag_b
    series["box_sigma_m"] = sigma_b

    figures = {
        f"target_{a}.png": coordinate_plot(
            t,
            axis=a,
            true=true_t[:, j],
            ours=ours_t[:, j],
            seed=seed_t[:, j],
            title=f"Task 2.2: target sphere centre {a}, estimated from the images against true",
            others={name: positions[0][:, j] for name, positions in found.items()},
        )
        for j, a in enumerate(AXES)
    }
    figures.update(
        {
            f"box_{a}.png": coordinate_plot(
                t,
                axis=a,
                true=true_b[:, j],
                ours=ours_b[:, j],
                seed=seed_b[:, j],
                title=f"Task 2.2: box centre {a}, estimated from the images against true",
                what="box centre",
                others={name: positions[1][:, j] for name, positions in found.items()},
            )
            for j, a in enumerate(AXES)
        }
    )
    headline = {
        key: {who: metrics[who][name][stat] for who in who_ran}
        for key, name, stat in (
            ("target_rmse_m", "target", "rmse"),
            ("target_max_m", "target", "max"),
            ("box_rmse_m", "box", "rmse"),
        )
    }
    headline["identity_accuracy"] = {w: metrics[w]["identity_accuracy"] for w in who_ran}
    headline["target_identity_accuracy"] = details["target_identity_accuracy"]
    headline["lost_frames"] = {w: metrics[w]["lost_frames"] for w in who_ran}
    headline["no_answer_frames"] = details["no_answer_frames"]
    if plugins:
        headline["failed_frames"] = {
            run.name: metrics[run.name]["failed_frames"]["total"] for run in plugins
        }
    headline["ms_per_frame"] = timing
    return TaskResult(
        name="2.2",
        title="Target detection",
        metrics=metrics,
        series=series,
        figures=figures,
        files={"details.json": json.dumps(details, indent=2) + "\n"},
        headline=headline,
        description=f"{ABOUT}\n\n{BASELINE['2.2']}",
        images={
            "frame_camera1.png": example[0],
            "frame_camera2.png": example[1],
            "frame_annotated.png": example[2],
        },
        blobs={"annotated.gif": gif_bytes(animation, fps=10.0)},
    )


class _TargetTask:
    """Task 2.2 as the runner calls it (it can record a bag, ``armvision run --record``)."""

    records = True

    def __call__(self, ctx: TaskContext) -> TaskResult:
        return run_target_task(ctx)


TASK22 = _TargetTask()
