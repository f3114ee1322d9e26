"""Running the robustness benchmark's cells: the estimators on the scenes, scored.

The estimators under test (:func:`subjects`); one family's cells, single frames
(:func:`image_family_cells`), a time fault tracked through the trajectory
(:func:`sequence_family_cells`) or the moved cameras (:func:`camera_pose_cells`); and the
jobs, one family each, run in this process or a pool of them (:func:`run_jobs`). Each
cell is scored by :mod:`armvision.tasks.robustness.scoring`.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from armvision import corruptions
from armvision.tasks.robustness.plan import (
    CAMERA_FAMILIES,
    CELL_KEYS,
    CLEAN,
    CLEAN_SEQUENCE,
    COST,
    EXPENSIVE,
    EXPENSIVE_POSES,
    SEED_BLACK_NOISE_POSES,
    SIGMA_KINDS,
    TIME_FAMILIES,
)
from armvision.tasks.robustness.scenes import (
    Frame,
    camera2_source,
    random_poses,
    render_poses,
    render_trajectory,
    stream,
    unpack,
    visible_under,
)
from armvision.tasks.robustness.scoring import (
    joint_cell,
    score_joints,
    score_targets,
    sigma_samples,
    target_cell,
)
from armvision.vision.baseline.merge import NoAnswer
from armvision.vision.estimates import NoRobotError
from armvision.vision.methods import joint_estimator, target_detector

Array = np.ndarray


# -- the estimators -----------------------------------------------------------------------


@dataclass(frozen=True)
class Subject:
    """One estimator and method under test, and which world's images it reads."""

    estimator: str
    method: str
    world: str  # "colour" or "black"
    make: Callable[[], Any]


def subjects() -> list[Subject]:
    """Our and the seed's estimator for each of :data:`ESTIMATORS`, freshly built.

    The seed team's code estimates no q1 (it holds it at 0, as their task 2.1 does).
    """
    return [
        Subject("colour_joints", "ours", "colour", lambda: joint_estimator("ours", "colour")),
        Subject("colour_joints", "seed", "colour", lambda: joint_estimator("seed", fixed_q1=0.0)),
        Subject("targets", "ours", "colour", lambda: target_detector("ours")),
        Subject("targets", "seed", "colour", lambda: target_detector("seed")),
        Subject(
            "black_arm", "ours", "black", lambda: joint_estimator("ours", "black", fixed_q1=0.0)
        ),
        Subject("black_arm", "seed", "black", lambda: joint_estimator("seed", "black")),
    ]


def _run(
    estimator: Any, images: tuple[Array, ...], prev: Any, stamps: Array | None = None
) -> tuple[Any, bool]:
    """``(estimate, crashed)``; None when the estimator refused or raised.

    ``stamps`` (2,) s: when each camera's image was taken (None: not given).
    """
    try:
        if stamps is None:
            return estimator.estimate(images[0], images[1], prev), False
        return estimator.estimate(images[0], images[1], prev, stamps=stamps), False
    except (NoRobotError, NoAnswer):  # refused: no robot seen, or their code answers nothing
        return None, False
    except Exception:  # noqa: BLE001 - a crash under corruption is a result, counted
        return None, True


# -- the benchmark ------------------------------------------------------------------------


@dataclass
class _Clock:
    corrupt: dict[str, float]
    images: dict[str, int]
    estimate: dict[str, float]
    calls: dict[str, int] = field(default_factory=dict)
    #: What the camera-pose family's calibrations found, per severity.
    calibrations: dict[str, Any] = field(default_factory=dict)
    #: Our estimators' unflagged ``(error, sigma)`` (:func:`sigma_samples`), per family
    #: and :data:`SIGMA_KINDS` kind, for the pooled coverage of
    #: :func:`~armvision.tasks.robustness.tables.uncertainty`.
    sigma: dict[str, dict[str, list[Array]]] = field(default_factory=dict)


def _collect(clock: _Clock | None, family: str, subject: Subject, outcomes: list) -> None:
    """Keep our estimators' unflagged (error, sigma) of one cell in ``clock.sigma``."""
    if clock is None or subject.method != "ours":
        return
    for kind, (estimator, what) in SIGMA_KINDS.items():
        if estimator != subject.estimator:
            continue
        got = sigma_samples(outcomes, what)
        if got is not None:
            clock.sigma.setdefault(family, {}).setdefault(kind, []).append(got)


def _score(
    subject: Subject,
    est: Any,
    frame: Frame,
    crashed: bool,
    joints: Sequence[int],
    visible: Array | None = None,
):
    """Score one estimate against ``frame``'s truth.

    ``visible`` (2, 2): the targets' fractions left to see, where not ``frame.visible``
    (:func:`~armvision.tasks.robustness.scenes.visible_under`).
    """
    if subject.estimator == "targets":
        seen = frame.visible if visible is None else visible
        return score_targets(est, frame.truth["colour"], seen, crashed)
    return score_joints(est, frame.truth[subject.world], joints, crashed)


def _cell(subject: Subject, outcomes: list, joints: Sequence[int]) -> dict[str, Any]:
    if subject.estimator == "targets":
        return target_cell(outcomes)
    return joint_cell(outcomes, joints)


def _joints(subject: Subject, mode: str) -> tuple[int, ...]:
    if subject.estimator == "colour_joints" and mode == "single_frame":
        return (1, 2, 3, 4)
    return (2, 3, 4)


def _ordered(family: str, severity: int, subject: Subject, mode: str, figures: dict) -> dict:
    cell = {
        "family": family,
        "severity": severity,
        "estimator": subject.estimator,
        "method": subject.method,
        "mode": mode,
        **figures,
    }
    return {k: cell[k] for k in CELL_KEYS}


def image_family_cells(
    frames: list[Frame],
    family: str,
    seed: int,
    clock: _Clock,
    examples: dict[str, list[Array]],
    *,
    people: Sequence[Subject] | None = None,
    severities: Sequence[int] = corruptions.SEVERITIES,
) -> list[dict[str, Any]]:
    """One image family (or :data:`CLEAN`) at each of ``severities``, single frames.

    The family's cells are over the first :func:`poses_for` frames; ``people`` (default
    every :func:`subjects`) are the estimators run. ``clock`` gathers each estimator's
    time (``estimate``, ``calls``, keyed ``estimator/method``); ``examples`` camera 1's
    colour image of the first pose, per family, one per severity.
    """
    cells = []
    people = subjects() if people is None else list(people)
    built = [s.make() for s in people]
    frames = frames[: poses_for(family, len(frames))]
    for severity in (0,) if family == CLEAN else severities:
        outcomes: list[list] = [[] for _ in people]
        for p, frame in enumerate(frames):
            start = time.perf_counter()
            pairs: dict[str, tuple[Array, ...]] = {}
            for world, images in frame.images.items():
                if family == CLEAN:
                    pairs[world] = images
                    continue
                pairs[world] = tuple(
                    corruptions.corrupt(
                        image, family, severity, stream(seed, family, severity, p, world, c)
                    )
                    for c, image in enumerate(images)
                )
            clock.corrupt[family] = clock.corrupt.get(family, 0.0) + time.perf_counter() - start
            clock.images[family] = clock.images.get(family, 0) + 2 * len(pairs)
            if p == 0:
                examples.setdefault(family, []).append(pairs["colour"][0])
            visible = visible_under(frame, family, severity, seed, p)
            for k, (subject, estimator) in enumerate(zip(people, built, strict=True)):
                if p >= poses_for(family, len(frames), subject):
                    continue
                start = time.perf_counter()
                est, crashed = _run(estimator, pairs[subject.world], None)
                key = f"{subject.estimator}/{subject.method}"
                clock.estimate[key] = clock.estimate.get(key, 0.0) + time.perf_counter() - start
                clock.calls[key] = clock.calls.get(key, 0) + 1
                outcomes[k].append(
                    _score(subject, est, frame, crashed, _joints(subject, "single_frame"), visible)
                )
        for subject, got in zip(people, outcomes, strict=True):
            joints = _joints(subject, "single_frame")
            _collect(clock, family, subject, got)
            cells.append(
                _ordered(family, severity, subject, "single_frame", _cell(subject, got, joints))
            )
    return cells


def sequence_outcomes(
    frames: list[Frame], family: str, k: int, subject: Subject, *, stamps: bool = True
) -> tuple[list[Any], list[Any]]:
    """One estimator tracking through one time fault: ``(outcomes, estimates)`` per frame.

    Each image comes with its own camera's stamp, as a ROS system delivers it: the time
    of the frame it shows (a repeated frame keeps its old stamp; a blank one has the
    current frame's). ``stamps=False`` hands the estimator none.
    """
    blank = np.zeros_like(unpack(frames[0].images["colour"][0]))
    estimator = subject.make()
    prev: Any = None
    outcomes, estimates = [], []
    for i, frame in enumerate(frames):
        source = i if family == CLEAN_SEQUENCE else camera2_source(family, k, i)
        first = unpack(frame.images[subject.world][0])
        second = blank if source is None else unpack(frames[source].images[subject.world][1])
        t1 = frame.truth[subject.world].t
        t2 = t1 if source is None else frames[source].truth[subject.world].t
        est, crashed = _run(
            estimator, (first, second), prev, np.array([t1, t2]) if stamps else None
        )
        if est is not None:
            prev = est
        estimates.append(est)
        outcomes.append(_score(subject, est, frame, crashed, _joints(subject, "sequence")))
    return outcomes, estimates


def sequence_family_cells(
    frames: list[Frame], family: str, clock: _Clock | None = None
) -> list[dict[str, Any]]:
    """One time fault at k = 1..5 (or :data:`CLEAN_SEQUENCE`), each estimator tracking.

    ``clock`` (optional) collects our estimators' (error, sigma) (:func:`_collect`).
    """
    cells = []
    for k in (0,) if family == CLEAN_SEQUENCE else corruptions.SEVERITIES:
        for subject in subjects():
            got = sequence_outcomes(frames, family, k, subject)[0]
            _collect(clock, family, subject, got)
            joints = _joints(subject, "sequence")
            cells.append(_ordered(family, k, subject, "sequence", _cell(subject, got, joints)))
    return cells


def poses_for(family: str, n_poses: int, subject: Subject | None = None) -> int:
    """Poses a family's cells use: all, but the seed's under the noise families.

    Under noise the seed's estimators' costs grow a hundredfold (their HoughCircles on a
    speckled mask: seconds per frame), so the seed's cells there use the first
    :data:`EXPENSIVE_POSES` poses to keep the benchmark within 10 minutes on 2 cores,
    its black-arm estimator's the first :data:`SEED_BLACK_NOISE_POSES`; ours use every
    pose (as without a ``subject``: the poses any cell of the family uses).
    """
    if family in EXPENSIVE and subject is not None and subject.method == "seed":
        if subject.estimator == "black_arm":
            return min(n_poses, SEED_BLACK_NOISE_POSES)
        return min(n_poses, EXPENSIVE_POSES)
    return n_poses


def camera_pose_cells(
    seed: int, n_poses: int, clock: _Clock | None = None
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The camera-pose family's cells (:mod:`armvision.tasks.camera_pose`), scored here.

    Each severity photographs its own ``min(n_poses, camera_pose.DEFAULT_POSES)`` random
    poses; the colour joint estimator (ours) is the one scored. ``clock`` (optional)
    collects its (error, sigma) of both modes (:func:`_collect`).
    """
    from armvision.tasks import camera_pose  # it uses this module's scoring

    subject = subjects()[0]
    joints = _joints(subject, "single_frame")

    def poses(severity: int) -> tuple[Array, Array]:
        n = min(n_poses, camera_pose.DEFAULT_POSES)
        return random_poses(n, stream(seed, camera_pose.FAMILY, severity))

    def cell(outcomes: list) -> dict[str, Any]:
        _collect(clock, camera_pose.FAMILY, subject, outcomes)
        return joint_cell(outcomes, joints)

    return camera_pose.family_cells(
        lambda est, truth: score_joints(est, truth, joints, False),
        cell,
        lambda severity, mode, figures: _ordered(
            camera_pose.FAMILY, severity, subject, mode, figures
        ),
        poses,
    )


@functools.lru_cache(maxsize=2)
def _pose_frames(seed: int, n_poses: int) -> list[Frame]:
    q, t = random_poses(n_poses, stream(seed, "poses"))
    return render_poses(q, t)


@functools.lru_cache(maxsize=1)
def _trajectory_frames(n_frames: int, frame_rate: float) -> list[Frame]:
    return render_trajectory(n_frames, frame_rate)


@dataclass(frozen=True)
class Job:
    """One family's share of the benchmark (a process's unit of work)."""

    family: str
    seed: int
    n_poses: int
    n_frames: int
    frame_rate: float


def run_job(job: Job) -> tuple[list[dict[str, Any]], _Clock, dict[str, list[Array]], float]:
    """``(cells, clock, examples, seconds)`` of one family; renders (once per process)."""
    start = time.perf_counter()
    clock = _Clock({}, {}, {})
    examples: dict[str, list[Array]] = {}
    if job.family in CAMERA_FAMILIES:
        cells, clock.calibrations = camera_pose_cells(job.seed, job.n_poses, clock)
    elif job.family in TIME_FAMILIES or job.family == CLEAN_SEQUENCE:
        frames = _trajectory_frames(job.n_frames, job.frame_rate)
        cells = sequence_family_cells(frames, job.family, clock)
    else:
        frames = _pose_frames(job.seed, job.n_poses)
        cells = image_family_cells(frames, job.family, job.seed, clock, examples)
    return cells, clock, examples, time.perf_counter() - start


def run_jobs(
    jobs: list[Job], workers: int, tick: Callable[[], None]
) -> list[tuple[list[dict[str, Any]], _Clock, dict[str, list[Array]], float]]:
    """Every job, in ``workers`` processes (1: this one); results in the jobs' order."""
    if workers <= 1:
        out = []
        for job in jobs:
            out.append(run_job(job))
            tick()
        return out
    results: dict[int, Any] = {}
    order = sorted(range(len(jobs)), key=lambda i: -COST.get(jobs[i].family, 1.0))
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(run_job, jobs[i]): i for i in order}
        for future in as_completed(futures):
            results[futures[future]] = future.result()
            tick()
    return [results[i] for i in range(len(jobs))]
