"""The robustness benchmark as the runner's task: every job, then its results and prose.

:func:`run_robustness` runs the families' jobs (:mod:`armvision.tasks.robustness.cells`)
and gathers their cells into ``metrics.json``, the tables, the figures, the headline and
the report's description (:func:`_about`); :data:`TASK_ROBUSTNESS` is what
:mod:`armvision.tasks.runner` calls.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from typing import Any

import numpy as np

from armvision import corruptions
from armvision.tasks.base import TaskContext, TaskResult
from armvision.tasks.robustness.cells import Job, _Clock, run_jobs
from armvision.tasks.robustness.figures import error_figure, example_mosaic
from armvision.tasks.robustness.plan import (
    CAMERA_FAMILIES,
    CLEAN,
    CLEAN_SEQUENCE,
    DEFAULT_FRAMES,
    DEFAULT_POSES,
    ESTIMATORS,
    EXPENSIVE_POSES,
    FAMILIES,
    FAULT_PERIOD,
    IMAGE_FAMILIES,
    JOINT_FLOOR_M,
    MAX_Q1,
    MAX_Q234,
    METHODS,
    SEED_BLACK_NOISE_POSES,
    TARGET_FLOOR_M,
    TIME_FAMILIES,
)
from armvision.tasks.robustness.tables import (
    detail_table,
    relative_errors,
    summary_table,
    uncertainty,
    uncertainty_line,
    uncertainty_table,
)

Array = np.ndarray


def _families(option: Any) -> tuple[list[str], list[str]]:
    names = list(FAMILIES) if option is None else list(option)
    unknown = [n for n in names if n not in FAMILIES]
    if unknown:
        raise ValueError(f"unknown robustness families {unknown}; the families are {FAMILIES}")
    return [n for n in names if n in IMAGE_FAMILIES], [n for n in names if n in TIME_FAMILIES]


def run_robustness(ctx: TaskContext) -> TaskResult:
    """Run the benchmark (see the module docstring).

    ``ctx.options`` may set ``robustness_poses``, ``robustness_frames`` and
    ``robustness_families`` (a list of family names) for a smaller run.
    """
    n_poses = int(ctx.options.get("robustness_poses", DEFAULT_POSES))
    n_frames = int(ctx.options.get("robustness_frames", DEFAULT_FRAMES))
    image_families, time_families = _families(ctx.options.get("robustness_families"))
    workers = int(ctx.options.get("robustness_jobs", min(os.cpu_count() or 1, 2)))
    if mp.current_process().daemon:
        workers = 1  # a daemonic worker process cannot start its own
    option = ctx.options.get("robustness_families")
    camera_families = [n for n in (FAMILIES if option is None else option) if n in CAMERA_FAMILIES]
    names = [CLEAN, *image_families, CLEAN_SEQUENCE, *time_families, *camera_families]
    jobs = [Job(name, ctx.seed, n_poses, n_frames, ctx.frame_rate) for name in names]
    progress = ctx.progress("robust", len(jobs))
    done = [0]

    def tick() -> None:
        done[0] += 1
        progress.update(done[0])

    results = run_jobs(jobs, workers, tick)
    cells = [c for r in results for c in r[0]]
    clock = _Clock({}, {}, {})
    examples: dict[str, list[Array]] = {}
    seconds = {}
    for job, (_, part, shown, took) in zip(jobs, results, strict=True):
        clock.corrupt.update(part.corrupt)
        clock.images.update(part.images)
        for key, value in part.estimate.items():
            clock.estimate[f"{job.family}/{key}"] = value
            clock.calls[f"{job.family}/{key}"] = part.calls[key]
        examples.update(shown)
        seconds[job.family] = took
        clock.calibrations.update(part.calibrations)
        for family, kinds in part.sigma.items():
            for kind, parts in kinds.items():
                clock.sigma.setdefault(family, {}).setdefault(kind, []).extend(parts)

    families = image_families + time_families
    table = summary_table(cells, families)
    details = detail_table(cells, families)
    rel = relative_errors(cells, families)
    metrics: dict[str, Any] = {
        "cells": cells,
        "poses": n_poses,
        "poses_noise_families": min(n_poses, EXPENSIVE_POSES),
        "poses_noise_families_seed_black_arm": min(n_poses, SEED_BLACK_NOISE_POSES),
        "poses_noise_families_ours": n_poses,
        "trajectory_frames": n_frames,
        "fault_period_frames": FAULT_PERIOD,
        "families": {
            name: {"source": f.source, "parameters": f.parameter}
            for name, f in corruptions.FAMILIES.items()
            if name in image_families
        },
        "relative_error": rel,
    }
    sure = uncertainty(clock.sigma, names)
    metrics["uncertainty"] = sure
    tables = {
        "relative_error.md": table,
        "severities_1_3_5.md": details,
        "uncertainty.md": uncertainty_table(sure),
    }
    if camera_families:
        from armvision.tasks import camera_pose

        metrics["camera_pose"] = {
            "calibration_frames": camera_pose.CALIBRATION_FRAMES,
            "severities": clock.calibrations,
        }
        tables["camera_pose.md"] = camera_pose.table(cells, clock.calibrations)
    silent = {
        m: int(
            sum(
                c["silent_failures"]
                for c in cells
                if c["method"] == m and c["family"] not in (CLEAN, CLEAN_SEQUENCE)
            )
        )
        for m in METHODS
    }
    estimates = {
        m: int(
            sum(
                c["frames"]
                for c in cells
                if c["method"] == m and c["family"] not in (CLEAN, CLEAN_SEQUENCE)
            )
        )
        for m in METHODS
    }
    headline: dict[str, Any] = {
        "silent_failures": silent,
        "corrupted_estimates": estimates,
        "corruption_ms_per_image": {
            f: 1e3 * clock.corrupt[f] / max(1, clock.images[f]) for f in image_families
        },
        "single_frame_ms_per_estimate": {
            k: 1e3 * v / max(1, clock.calls[k]) for k, v in clock.estimate.items()
        },
        "family_wall_s": seconds,
        "workers": workers,
    }
    figures = {f"errors_{e}.png": error_figure(cells, families, e) for e in ESTIMATORS if families}
    return TaskResult(
        name="robustness",
        title="Robustness to image corruptions and camera faults",
        metrics=metrics,
        figures=figures,
        tables=tables,
        headline=headline,
        description=_about(n_poses, n_frames) + _paragraph(uncertainty_line(sure)),
        images={"examples.png": example_mosaic(examples)} if image_families else {},
    )


def _paragraph(text: str) -> str:
    return f"\n\n{text}" if text else ""


def _about(n_poses: int, n_frames: int) -> str:
    from armvision.tasks import camera_pose  # it uses this module's scoring

    moves = "; ".join(move.label for move in camera_pose.MOVES)
    dim = corruptions.DIM_LIGHT
    return (
        f"Every estimator (colour joints, targets, black arm; armvision's and the seed "
        f"team's) on corrupted images. Single frames: {n_poses} random poses (|q1| <= "
        f"{MAX_Q1}, |q2..q4| <= {MAX_Q234} rad; the black arm at the same q2..q4 with q1 "
        f"= 0), each rendered once at a random time (targets on their paths, light in its "
        f"sweep), corrupted by each family at severities 1-5, each camera with its own "
        f"seeded stream, and estimated without a previous frame. ImageNet-C's families "
        f"(Hendrycks and Dietterich, 2019) use its published severity parameters, the "
        f"blur radii in pixels as published (not scaled from 224 to 800 px); dim_light "
        f"multiplies every value by {dim[0]:g} down to {dim[-1]:g}, colour_cast is a white-balance "
        f"error, occluders are discs and bars in the links' black, the sky's grey or the "
        f"targets' orange. Time faults: {n_frames} frames of task 2.1's path at 30 Hz "
        f"(both arms, targets moving), every estimator tracking with its previous "
        f"estimate; camera 2 k frames behind camera 1 (lag), or repeating its last "
        f"frame (repeat) or blank (blank) for k frames of every {FAULT_PERIOD}, k = 1-5; "
        f"all frames scored. A silent failure is an estimate whose error exceeds "
        f"max({JOINT_FLOOR_M} m, 3 ee_sigma_m) (targets: max({TARGET_FLOOR_M} m, 3 "
        f"sigma), the sphere or the box) while it is not flagged; an estimate without "
        f"a flag or a sigma counts as unflagged with sigma 0, and a refused frame "
        f"(no robot, no target) as flagged. Target identity is scored where both objects "
        f"are at least half visible in both views (ray-cast truth; under the occluder "
        f"families, less the part the occluders cover). `metrics.json` holds one cell per family, "
        f"severity, estimator and method. The default run uses {DEFAULT_POSES} poses and "
        f"{DEFAULT_FRAMES} frames per cell (the seed's methods under the noise families "
        f"{EXPENSIVE_POSES} poses, its black arm there {SEED_BLACK_NOISE_POSES}; ours every "
        f"pose) to stay within 10 minutes "
        f"on 2 cores. Moved "
        f"cameras (camera_pose): camera 2 moved, severities 1-5: {moves}; the colour "
        f"joint estimator on random single "
        f"frames assuming the nominal cameras and then the cameras calibrated from frames "
        f"of the moved world (camera_pose.md)."
    )


class _RobustnessTask:
    """The benchmark as the runner calls it (it writes no bag)."""

    records = False

    def __call__(self, ctx: TaskContext) -> TaskResult:
        return run_robustness(ctx)


TASK_ROBUSTNESS = _RobustnessTask()
