"""The robustness benchmark: every estimator on corrupted camera images.

Two parts, both scored against the simulator's truth:

- **Single frames.** Random poses of the colour arm (with the targets where S(t) and
  B(t) put them, the light at a random point of its sweep) and of the black arm at the
  same q2..q4 (q1 = 0), each rendered once. Every family of :mod:`armvision.corruptions`
  at severities 1 to 5 corrupts both images, each camera with its own seeded stream, and
  every estimator runs on the pair without a previous frame (as ``armvision estimate``).
- **Time faults** on a moving trajectory (task 2.1's path, 30 Hz, both arms), each
  estimator tracking with its previous estimate: camera 2 ``k`` frames behind camera 1
  (``lag``); camera 2 repeating its last frame (``repeat``) or delivering a blank (all
  zero) one (``blank``) for ``k`` frames in every :data:`FAULT_PERIOD`; ``k`` is the
  severity, 1 to 5.
- **Moved cameras** (``camera_pose``, :mod:`armvision.tasks.camera_pose`): camera 2
  moved at severities 1 to 5, the colour joint estimator assuming the nominal cameras
  (``mode`` ``nominal_assumed``: must be flagged) and the cameras calibrated from frames
  of the moved world (``calibrated``: must be accurate); its own table, not in the
  relative-error ones.

Every cell (family, severity, estimator, method) gives the figures of :func:`joint_cell`
or :func:`target_cell`; ``metrics.json`` holds the list of cells. An estimate is
*flagged* when it says so (``flagged``, ``target_flagged``, ``box_flagged``) or when the
estimator refuses the frame (raises, or finds no target); a *silent failure* is an
estimate whose error exceeds ``max(0.05 m, 3 ee_sigma_m)`` (targets: ``max(0.10 m,
3 sigma)``) while it is not flagged. Estimators that carry no flag or sigma count as
unflagged with sigma 0.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import os
import time
import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from matplotlib.figure import Figure

from armvision import corruptions
from armvision.kinematics import twin
from armvision.report.plots import OURS, SEED
from armvision.sim import World
from armvision.sim.trajectories import task21
from armvision.tasks.base import TaskContext, TaskResult
from armvision.tasks.metrics import joint_errors
from armvision.tasks.target_task import IDENTITY_VISIBLE
from armvision.vision.baseline.merge import NoAnswer
from armvision.vision.estimates import NoRobotError
from armvision.vision.methods import joint_estimator, target_detector

Array = np.ndarray

ESTIMATORS = ("colour_joints", "targets", "black_arm")
METHODS = ("ours", "seed")
IMAGE_FAMILIES = tuple(corruptions.FAMILIES)
TIME_FAMILIES = ("lag", "repeat", "blank")
#: Moved cameras (:mod:`armvision.tasks.camera_pose`): its own cells and table.
CAMERA_FAMILIES = ("camera_pose",)
FAMILIES = IMAGE_FAMILIES + TIME_FAMILIES + CAMERA_FAMILIES
#: The reference cells: single frames uncorrupted, and the trajectory with no fault.
CLEAN = "clean"
CLEAN_SEQUENCE = "clean_sequence"

#: Random poses of the single-frame part, and frames of the time-fault trajectory
#: (defaults; ``--tasks robustness`` runs these, tests pass fewer in ``options``).
DEFAULT_POSES = 20
DEFAULT_FRAMES = 90
#: The noise families, where the estimators' own costs explode: their cells use the
#: first this many poses (see :func:`poses_for`).
EXPENSIVE = ("gaussian_noise", "shot_noise", "impulse_noise")
EXPENSIVE_POSES = 6
#: The seed team's black-arm estimator under noise takes 3 to 17 s a frame (its
#: HoughCircles on a speckled mask); its noise cells use the first this many poses.
SEED_BLACK_NOISE_POSES = 2
#: Rough relative cost of each family's job (the longest are started first).
COST = {
    "impulse_noise": 8.0,
    "shot_noise": 6.0,
    "gaussian_noise": 5.0,
    "lag": 3.0,
    "repeat": 3.0,
    "blank": 3.0,
    "camera_pose": 6.0,
}
#: Repeat and blank faults: ``k`` faulty frames of camera 2 in every period, starting at
#: this position of it.
FAULT_PERIOD = 10
FAULT_START = 4
#: Random poses: |q1| at most this (so the true q, not its twin, is the one nearer the
#: zero-pose prior of a single frame), q2..q4 within this of zero, rad.
MAX_Q1 = 1.2
MAX_Q234 = 1.4
#: Seconds of the world's clock a pose is photographed at: uniform in [0, this).
MAX_TIME = 40.0
#: Silent-failure thresholds: the error floor, m, and the multiple of the stated sigma.
JOINT_FLOOR_M = 0.05
TARGET_FLOOR_M = 0.10
SIGMAS = 3.0
#: An estimate is nearer its twin than the true q only counts where the two are at
#: least this far apart, rad (as :func:`armvision.tasks.metrics.twin_flips`).
TWIN_SEPARATION = 0.5
#: Severities the report's detail table shows.
TABLE_SEVERITIES = (1, 3, 5)

CELL_KEYS = (
    "family",
    "severity",
    "estimator",
    "method",
    "mode",
    "frames",
    "ee_median_m",
    "ee_p95_m",
    "joint_rmse_rad",
    "joints",
    "sphere_median_m",
    "sphere_p95_m",
    "box_median_m",
    "box_p95_m",
    "identity",
    "fraction_flagged",
    "silent_failures",
    "silent_fraction",
    "lost",
    "crashes",
    "ee_unflagged",
    "ee_within_2sigma",
    "ee_coverage_2sigma",
    "ee_sigma_over_error",
    "sphere_unflagged",
    "sphere_within_2sigma",
    "sphere_coverage_2sigma",
    "sphere_sigma_over_error",
    "box_unflagged",
    "box_within_2sigma",
    "box_coverage_2sigma",
    "box_sigma_over_error",
)
#: Uncertainty that means something (issue 14): of the unflagged estimates, at least
#: this fraction within :data:`COVERAGE_SIGMAS` sigma of the truth, and the median sigma
#: at most :data:`MAX_SIGMA_OVER_ERROR` times the median error.
COVERAGE_SIGMAS = 2.0
MIN_COVERAGE = 0.90
MAX_SIGMA_OVER_ERROR = 3.0
#: The estimates whose sigma is scored: (estimator, what), the cell keys' prefixes.
SIGMA_KINDS = {
    "colour_joints_ee": ("colour_joints", "ee"),
    "black_arm_ee": ("black_arm", "ee"),
    "target_sphere": ("targets", "sphere"),
    "box": ("targets", "box"),
}


# -- what one estimate scores -------------------------------------------------------------


@dataclass(frozen=True)
class JointOutcome:
    """One joint estimate against the truth (NaN errors when the estimator refused)."""

    ee_error_m: float
    q_error_rad: Array  # (J,) over the scored joints
    nearer_twin: bool | None  # None where q and its twin are too close to tell
    flagged: bool
    sigma_m: float
    lost: bool
    crashed: bool
    sigma_stated: bool = False  # the estimate carried a sigma (the seed's carry none)


@dataclass(frozen=True)
class TargetOutcome:
    """One target estimate against the truth (NaN where an object was not found)."""

    sphere_error_m: float
    box_error_m: float
    identity: bool | None  # None where either object is less than half visible
    sphere_flagged: bool
    box_flagged: bool
    sphere_sigma_m: float
    box_sigma_m: float
    crashed: bool
    sigma_stated: bool = False  # the estimate carried sigmas (the seed's carry none)


def _sigma(value: Any) -> float:
    return 0.0 if value is None else float(value)


def score_joints(est: Any, truth: Any, joints: Sequence[int], crashed: bool) -> JointOutcome:
    """Score a :class:`~armvision.vision.estimates.JointEstimate` (None: refused) at ``truth``."""
    idx = [j - 1 for j in joints]
    if est is None or not np.all(np.isfinite(est.ee_base)):
        return JointOutcome(
            np.nan, np.full(len(idx), np.nan), None, True, 0.0, lost=True, crashed=crashed
        )
    ee_error = float(np.linalg.norm(np.asarray(est.ee_base) - truth.joints_base[3]))
    q_est, q_true = np.asarray(est.q)[None, :], truth.q[None, :]
    error = joint_errors(q_est, q_true)[0]
    to_twin = joint_errors(q_est, twin(q_true))[0]
    apart = np.linalg.norm(joint_errors(twin(q_true), q_true)) >= TWIN_SEPARATION
    nearer_twin = bool(np.linalg.norm(to_twin) < np.linalg.norm(error)) if apart else None
    return JointOutcome(
        ee_error,
        error[idx],
        nearer_twin,
        bool(getattr(est, "flagged", False)),
        _sigma(getattr(est, "ee_sigma_m", None)),
        lost=False,
        crashed=False,
        sigma_stated=getattr(est, "ee_sigma_m", None) is not None,
    )


def score_targets(est: Any, truth: Any, visible: Array, crashed: bool) -> TargetOutcome:
    """Score a :class:`~armvision.vision.targets.TargetEstimate` (None: crashed).

    ``visible`` is the (2, 2) visible fraction of (sphere, box) in (camera 1, camera 2).
    """
    scored = bool(np.all(visible >= IDENTITY_VISIBLE))
    if est is None:
        return TargetOutcome(
            np.nan, np.nan, False if scored else None, True, True, 0.0, 0.0, crashed
        )
    t, b = est.target_base, est.box_base
    t_err = np.nan if t is None else float(np.linalg.norm(t - truth.target_base))
    b_err = np.nan if b is None else float(np.linalg.norm(b - truth.box_base))
    identity = None
    if scored:
        identity = bool(
            t is not None
            and b is not None
            and t_err < np.linalg.norm(t - truth.box_base)
            and b_err < np.linalg.norm(b - truth.target_base)
        )
    return TargetOutcome(
        t_err,
        b_err,
        identity,
        bool(getattr(est, "target_flagged", False) or getattr(est, "stale", False)) or t is None,
        bool(getattr(est, "box_flagged", False) or getattr(est, "stale", False)) or b is None,
        _sigma(getattr(est, "target_sigma_m", None)),
        _sigma(getattr(est, "box_sigma_m", None)),
        crashed,
        sigma_stated=getattr(est, "target_sigma_m", None) is not None,
    )


def _median_p95(values: Array) -> tuple[float | None, float | None]:
    v = values[np.isfinite(values)]
    if not v.size:
        return None, None
    return float(np.median(v)), float(np.percentile(v, 95))


def _silent(error: Array, flagged: Array, sigma: Array, floor: float) -> Array:
    with np.errstate(invalid="ignore"):
        return np.isfinite(error) & (error > np.maximum(floor, SIGMAS * sigma)) & ~flagged


def sigma_samples(outcomes: Sequence[Any], what: str) -> Array | None:
    """The unflagged estimates' ``(error, sigma)``, shape (n, 2), m; None: no sigma stated.

    ``what`` is ``"ee"`` (:class:`JointOutcome`), ``"sphere"`` or ``"box"``
    (:class:`TargetOutcome`). Only estimates with a finite error count (a refused frame
    or a lost object has none, and is flagged).
    """
    if not any(o.sigma_stated for o in outcomes):
        return None
    if what == "ee":
        rows = [(o.ee_error_m, o.sigma_m, o.flagged) for o in outcomes]
    elif what == "sphere":
        rows = [(o.sphere_error_m, o.sphere_sigma_m, o.sphere_flagged) for o in outcomes]
    elif what == "box":
        rows = [(o.box_error_m, o.box_sigma_m, o.box_flagged) for o in outcomes]
    else:
        raise ValueError(f"unknown estimate {what!r}; expected 'ee', 'sphere' or 'box'")
    picked = [
        (e, s)
        for (e, s, f), o in zip(rows, outcomes, strict=True)
        if o.sigma_stated and not f and np.isfinite(e)
    ]
    return np.array(picked, float).reshape(-1, 2)


def coverage(samples: Array | None) -> dict[str, Any]:
    """How well the stated sigmas describe the errors of ``samples`` (:func:`sigma_samples`).

    ``unflagged`` estimates, ``within_2sigma`` of them with error <= 2 sigma,
    ``coverage_2sigma`` their fraction, ``median_error_m``, ``median_sigma_m`` and
    ``sigma_over_error`` (median sigma / median error). None where nothing says (no
    sigma stated, no unflagged estimate, a zero median error).
    """
    if samples is None:
        return dict.fromkeys(
            (
                "unflagged",
                "within_2sigma",
                "coverage_2sigma",
                "median_error_m",
                "median_sigma_m",
                "sigma_over_error",
            )
        )
    error, sigma = samples[:, 0], samples[:, 1]
    n = len(samples)
    within = int(np.count_nonzero(error <= COVERAGE_SIGMAS * sigma))
    med_e = float(np.median(error)) if n else None
    med_s = float(np.median(sigma)) if n else None
    ratio = None
    if med_e is not None and med_s is not None and med_e > 0 and np.isfinite(med_s):
        ratio = med_s / med_e
    return {
        "unflagged": n,
        "within_2sigma": within,
        "coverage_2sigma": within / n if n else None,
        "median_error_m": med_e,
        "median_sigma_m": med_s if med_s is None or np.isfinite(med_s) else None,
        "sigma_over_error": ratio,
    }


def _coverage_keys(prefix: str, samples: Array | None) -> dict[str, Any]:
    c = coverage(samples)
    return {
        f"{prefix}_{k}": c[k]
        for k in ("unflagged", "within_2sigma", "coverage_2sigma", "sigma_over_error")
    }


def _all_coverage_keys(samples: dict[str, Array | None]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for prefix in ("ee", "sphere", "box"):
        out.update(_coverage_keys(prefix, samples.get(prefix)))
    return out


def joint_cell(outcomes: Sequence[JointOutcome], joints: Sequence[int]) -> dict[str, Any]:
    """The figures of one joint-estimator cell.

    ``ee_median_m``/``ee_p95_m`` over the estimates made (``lost`` counts the refused
    frames, ``crashes`` those where the estimator raised something other than "no
    robot"); ``joint_rmse_rad`` over every scored joint of every estimate; ``identity``
    the fraction of estimates nearer the true q than its twin (frames where the two are
    apart); ``fraction_flagged`` counts refused frames as flagged.
    """
    ee = np.array([o.ee_error_m for o in outcomes])
    q = np.array([o.q_error_rad for o in outcomes])
    flagged = np.array([o.flagged for o in outcomes])
    sigma = np.array([o.sigma_m for o in outcomes])
    twins = [o.nearer_twin for o in outcomes if o.nearer_twin is not None]
    silent = _silent(ee, flagged, sigma, JOINT_FLOOR_M)
    median, p95 = _median_p95(ee)
    finite = q[np.isfinite(q)]
    n = len(outcomes)
    return {
        "frames": n,
        "ee_median_m": median,
        "ee_p95_m": p95,
        "joint_rmse_rad": float(np.sqrt(np.mean(finite**2))) if finite.size else None,
        "joints": ",".join(f"q{j}" for j in joints),
        "sphere_median_m": None,
        "sphere_p95_m": None,
        "box_median_m": None,
        "box_p95_m": None,
        "identity": float(1.0 - np.mean(twins)) if twins else None,
        "fraction_flagged": float(flagged.mean()) if n else None,
        "silent_failures": int(silent.sum()),
        "silent_fraction": float(silent.mean()) if n else None,
        "lost": int(sum(o.lost for o in outcomes)),
        "crashes": int(sum(o.crashed for o in outcomes)),
        **_all_coverage_keys({"ee": sigma_samples(outcomes, "ee")}),
    }


def target_cell(outcomes: Sequence[TargetOutcome]) -> dict[str, Any]:
    """The figures of one target-detector cell.

    Sphere and box errors over the frames each was found (``lost``: frames the sphere
    was not); ``identity`` over frames where both are at least half visible in both
    views (a frame missing either counts wrong); a frame is flagged when the sphere's
    estimate is (or it was not found), and silent when the sphere or the box is off by
    more than ``max(0.10 m, 3 sigma)`` unflagged.
    """
    t_err = np.array([o.sphere_error_m for o in outcomes])
    b_err = np.array([o.box_error_m for o in outcomes])
    t_flag = np.array([o.sphere_flagged for o in outcomes])
    b_flag = np.array([o.box_flagged for o in outcomes])
    silent = _silent(
        t_err, t_flag, np.array([o.sphere_sigma_m for o in outcomes]), TARGET_FLOOR_M
    ) | _silent(b_err, b_flag, np.array([o.box_sigma_m for o in outcomes]), TARGET_FLOOR_M)
    ids = [o.identity for o in outcomes if o.identity is not None]
    t_med, t_p95 = _median_p95(t_err)
    b_med, b_p95 = _median_p95(b_err)
    n = len(outcomes)
    return {
        "frames": n,
        "ee_median_m": None,
        "ee_p95_m": None,
        "joint_rmse_rad": None,
        "joints": "",
        "sphere_median_m": t_med,
        "sphere_p95_m": t_p95,
        "box_median_m": b_med,
        "box_p95_m": b_p95,
        "identity": float(np.mean(ids)) if ids else None,
        "fraction_flagged": float(t_flag.mean()) if n else None,
        "silent_failures": int(silent.sum()),
        "silent_fraction": float(silent.mean()) if n else None,
        "lost": int(np.count_nonzero(np.isnan(t_err))),
        "crashes": int(sum(o.crashed for o in outcomes)),
        **_all_coverage_keys(
            {"sphere": sigma_samples(outcomes, "sphere"), "box": sigma_samples(outcomes, "box")}
        ),
    }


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


# -- the scenes ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Frame:
    """Both worlds' images at one instant, their truth, and the targets' visibility."""

    images: dict[str, tuple[Array, ...]]  # world -> (camera 1, camera 2)
    truth: dict[str, Any]
    visible: Array  # (2, 2): (sphere, box) x (camera 1, camera 2), colour world


def random_poses(n: int, rng: np.random.Generator) -> tuple[Array, Array]:
    """``n`` colour-arm poses (n, 4) rad and the times (n,) s they are photographed at."""
    q = np.column_stack([rng.uniform(-MAX_Q1, MAX_Q1, n), rng.uniform(-MAX_Q234, MAX_Q234, (n, 3))])
    return q, rng.uniform(0.0, MAX_TIME, n)


def render_poses(q: Array, t: Array) -> list[Frame]:
    """Each pose in the colour world and (q1 = 0) in the black world, rendered once."""
    frames: dict[int, dict[str, Any]] = {i: {"images": {}, "truth": {}} for i in range(len(q))}
    with World("colour", targets=True) as colour, World("black", targets=True) as black:
        for i in range(len(q)):
            for name, world, pose in (
                ("colour", colour, q[i]),
                ("black", black, np.r_[0.0, q[i, 1:]]),
            ):
                world.set_time(float(t[i]))
                world.set_q(pose)
                frames[i]["images"][name] = world.render()
                frames[i]["truth"][name] = world.truth()
                if name == "colour":
                    frames[i]["visible"] = world.visible_fractions()[4:]
    return [Frame(f["images"], f["truth"], f["visible"]) for f in frames.values()]


def pack(image: Array) -> Array:
    """An image as lossless PNG bytes (1-D uint8), some 30 times smaller (see :func:`unpack`)."""
    ok, data = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return data


def unpack(image: Array) -> Array:
    """The BGR image of :func:`pack`'s bytes; an image already unpacked as it is."""
    if image.ndim == 3:
        return image
    out = cv2.imdecode(image, cv2.IMREAD_COLOR)
    if out is None:
        raise RuntimeError("PNG decoding failed")
    return np.asarray(out)


def render_trajectory(n: int, frame_rate: float) -> list[Frame]:
    """Task 2.1's path for ``n`` frames, both arms, the targets moving, light sweeping.

    The images are kept :func:`pack`-ed (90 frames of four 800 x 800 images would hold
    0.7 GB in every worker process).
    """
    out = []
    with World("colour", targets=True) as colour, World("black", targets=True) as black:
        for i in range(n):
            t = (i + 1) / frame_rate
            images, truths = {}, {}
            for name, world in (("colour", colour), ("black", black)):
                world.set_joint_command(task21(t))
                world.step(1.0 / frame_rate)
                images[name] = tuple(pack(image) for image in world.render())
                truths[name] = world.truth()
            out.append(Frame(images, truths, colour.visible_fractions()[4:]))
    return out


def stream(seed: int, *keys: int | str) -> np.random.Generator:
    """An independent, reproducible generator for one (family, severity, pose, camera)."""
    words = [seed] + [zlib.crc32(k.encode()) if isinstance(k, str) else int(k) for k in keys]
    return np.random.default_rng(words)


def camera2_source(family: str, k: int, i: int) -> int | None:
    """Which frame camera 2 delivers at frame ``i`` under a time fault (None: blank).

    ``lag``: frame ``i - k`` (frame 0 before that); ``repeat``: the last frame before the
    fault for the ``k`` faulty frames of each :data:`FAULT_PERIOD`; ``blank``: nothing.
    """
    if family not in TIME_FAMILIES:
        raise ValueError(f"unknown time fault {family!r}; the faults are {TIME_FAMILIES}")
    if family == "lag":
        return max(0, i - k)
    position = i % FAULT_PERIOD
    faulty = FAULT_START <= position < FAULT_START + k
    if not faulty:
        return i
    if family == "repeat":
        return i - (position - FAULT_START) - 1
    return None  # blank


class Camera2Fault:
    """A time fault of camera 2 in a running loop: what :func:`camera2_source` delivers.

    A :data:`~armvision.tasks.closed_loop.CameraFault`. A repeated or lagging frame keeps
    the stamp it was taken with; a blank one (all zero) has the current frame's.
    """

    def __init__(self, family: str, k: int) -> None:
        camera2_source(family, k, 0)  # checks the family
        self.family, self.k = family, k
        self._kept: dict[int, tuple[Array, float]] = {}

    def __call__(
        self, i: int, images: tuple[Array, Array], stamps: tuple[float, float]
    ) -> tuple[tuple[Array, Array], tuple[float, float]]:
        """The images and stamps of frame ``i`` as the faulty camera 2 delivers them."""
        self._kept[i] = (images[1], stamps[1])
        for old in [j for j in self._kept if j < i - FAULT_PERIOD - self.k]:
            del self._kept[old]
        source = camera2_source(self.family, self.k, i)
        if source is None:
            return (images[0], np.zeros_like(images[1])), stamps
        image, stamp = self._kept[source]
        return (images[0], image), (stamps[0], stamp)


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
    #: and :data:`SIGMA_KINDS` kind, for the pooled coverage of :func:`uncertainty`.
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


def _score(subject: Subject, est: Any, frame: Frame, crashed: bool, joints: Sequence[int]):
    if subject.estimator == "targets":
        return score_targets(est, frame.truth["colour"], frame.visible, crashed)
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
    frames: list[Frame], family: str, seed: int, clock: _Clock, examples: dict[str, list[Array]]
) -> list[dict[str, Any]]:
    """One image family (or :data:`CLEAN`) at every severity, single frames.

    The family's cells are over the first :func:`poses_for` frames.
    """
    cells = []
    people = subjects()
    built = [s.make() for s in people]
    frames = frames[: poses_for(family, len(frames))]
    for severity in (0,) if family == CLEAN else corruptions.SEVERITIES:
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
            for k, (subject, estimator) in enumerate(zip(people, built, strict=True)):
                if p >= poses_for(family, len(frames), subject):
                    continue
                start = time.perf_counter()
                est, crashed = _run(estimator, pairs[subject.world], None)
                key = f"{subject.estimator}/{subject.method}"
                clock.estimate[key] = clock.estimate.get(key, 0.0) + time.perf_counter() - start
                clock.calls[key] = clock.calls.get(key, 0) + 1
                outcomes[k].append(
                    _score(subject, est, frame, crashed, _joints(subject, "single_frame"))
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
    """Poses a family's cells use: all, or :data:`EXPENSIVE_POSES` for the noise families.

    Under noise the seed's estimators' costs grow a hundredfold (their HoughCircles on a
    speckled mask: seconds per frame), so those cells use fewer poses to keep the
    benchmark within 10 minutes on 2 cores; the seed's black-arm estimator
    (``subject``) fewest, :data:`SEED_BLACK_NOISE_POSES`.
    """
    if family in EXPENSIVE:
        if subject is not None and (subject.estimator, subject.method) == ("black_arm", "seed"):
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


# -- tables and figures -------------------------------------------------------------------

#: The error each estimator is judged by in the summary, and its name.
PRIMARY = {
    "colour_joints": ("ee_median_m", "EE median"),
    "targets": ("sphere_median_m", "sphere median"),
    "black_arm": ("ee_median_m", "EE median"),
}
PRIMARY_P95 = {"colour_joints": "ee_p95_m", "targets": "sphere_p95_m", "black_arm": "ee_p95_m"}


def _find(cells: list[dict], family: str, severity: int, estimator: str, method: str) -> dict:
    for c in cells:
        if (c["family"], c["severity"], c["estimator"], c["method"]) == (
            family,
            severity,
            estimator,
            method,
        ):
            return c
    raise KeyError((family, severity, estimator, method))


def _reference(family: str) -> str:
    return CLEAN_SEQUENCE if family in TIME_FAMILIES else CLEAN


def relative_errors(cells: list[dict], families: Sequence[str]) -> dict[str, dict[str, Any]]:
    """ImageNet-C style, per family and estimator: error relative to clean.

    ``{family: {"<estimator>_<method>": mean over severities of E_s / E_clean}}``, with E
    the estimator's :data:`PRIMARY` error; plus ``"<estimator>_ce"``: sum over severities
    of ours over sum of the seed's (ImageNet-C's corruption error, the seed baseline in
    AlexNet's place). None where an error is missing.
    """
    out: dict[str, dict[str, Any]] = {}
    for family in families:
        row: dict[str, Any] = {}
        for estimator in ESTIMATORS:
            key = PRIMARY[estimator][0]
            sums = {}
            for method in METHODS:
                clean = _find(cells, _reference(family), 0, estimator, method)[key]
                errors = [
                    _find(cells, family, s, estimator, method)[key] for s in corruptions.SEVERITIES
                ]
                ok = clean is not None and clean > 0 and all(e is not None for e in errors)
                row[f"{estimator}_{method}"] = (
                    float(np.mean([e / clean for e in errors])) if ok else None
                )
                sums[method] = sum(errors) if all(e is not None for e in errors) else None
            row[f"{estimator}_ce"] = (
                sums["ours"] / sums["seed"] if sums["ours"] is not None and sums["seed"] else None
            )
        out[family] = row
    return out


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, int):
        return str(value)
    if abs(value) >= 100:
        return f"{value:.0f}"
    return f"{value:.{digits}g}"


def summary_table(cells: list[dict], families: Sequence[str]) -> str:
    """Markdown: error relative to clean per family, ours and seed, every estimator."""
    rel = relative_errors(cells, families)
    head = ["family"]
    for estimator in ESTIMATORS:
        head += [f"{estimator} ours", f"{estimator} seed", f"{estimator} CE"]
    lines = [
        "| " + " | ".join(head) + " |",
        "|---|" + "---|" * (len(head) - 1),
    ]
    for family in families:
        row = rel[family]
        values = []
        for estimator in ESTIMATORS:
            values += [
                _fmt(row[f"{estimator}_ours"]),
                _fmt(row[f"{estimator}_seed"]),
                _fmt(row[f"{estimator}_ce"]),
            ]
        lines.append(f"| {family} | " + " | ".join(values) + " |")
    clean_row = []
    for estimator in ESTIMATORS:
        key = PRIMARY[estimator][0]
        clean_row += [_fmt(_find(cells, CLEAN, 0, estimator, m)[key]) + " m" for m in METHODS] + [
            ""
        ]
    lines.append("| clean error (single frames) | " + " | ".join(clean_row) + " |")
    lines += [
        "",
        "Each cell: the mean over severities 1-5 of the median error (EE for the joint "
        "estimators, the sphere's centre for the targets) divided by the same method's "
        "clean median (single frames; the trajectory with no fault for lag, repeat, "
        "blank). CE: the sum over severities of ours over the seed's (ImageNet-C's "
        "corruption error with the seed baseline as the reference; below 1 is better "
        "than the seed).",
    ]
    return "\n".join(lines) + "\n"


def detail_table(cells: list[dict], families: Sequence[str]) -> str:
    """Markdown: median / p95 (m) and silent failures at severities 1, 3 and 5."""
    head = ["family", "estimator", "method", "clean"] + [f"severity {s}" for s in TABLE_SEVERITIES]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---|" * (len(head) - 1)]

    def entry(c: dict) -> str:
        med, p95 = PRIMARY[c["estimator"]][0], PRIMARY_P95[c["estimator"]]
        return f"{_fmt(c[med])} / {_fmt(c[p95])} / {c['silent_failures']} of {c['frames']}"

    for family in families:
        for estimator in ESTIMATORS:
            for method in METHODS:
                clean = _find(cells, _reference(family), 0, estimator, method)
                row = [family, estimator, method, entry(clean)]
                row += [entry(_find(cells, family, s, estimator, method)) for s in TABLE_SEVERITIES]
                lines.append("| " + " | ".join(row) + " |")
    lines += [
        "",
        "Each entry: median / p95 error (m; EE for the joint estimators, sphere centre for "
        "the targets) / silent failures of frames. Clean: single frames for the image "
        "families, the trajectory with no fault for lag, repeat and blank.",
    ]
    return "\n".join(lines) + "\n"


def uncertainty(sigma: dict[str, dict[str, list[Array]]], families: Sequence[str]) -> dict:
    """Pooled :func:`coverage` of our estimators, per family and over the whole benchmark.

    ``sigma`` is :attr:`_Clock.sigma` (family -> kind -> arrays of (error, sigma));
    ``families`` the order to report them in (the clean references included). Returns
    ``{"bar": ..., "families": {family: {kind: coverage}}, "overall": {kind: coverage}}``
    with the kinds of :data:`SIGMA_KINDS`; a kind no cell of a family stated a sigma
    for is left out of that family.
    """
    pooled: dict[str, list[Array]] = {kind: [] for kind in SIGMA_KINDS}
    per_family: dict[str, dict[str, Any]] = {}
    for family in families:
        row = {}
        for kind in SIGMA_KINDS:
            parts = sigma.get(family, {}).get(kind)
            if not parts:
                continue
            row[kind] = coverage(np.vstack(parts))
            pooled[kind] += parts
        per_family[family] = row
    overall = {kind: coverage(np.vstack(parts)) for kind, parts in pooled.items() if parts}
    return {
        "bar": {
            "sigmas": COVERAGE_SIGMAS,
            "min_coverage": MIN_COVERAGE,
            "max_sigma_over_error": MAX_SIGMA_OVER_ERROR,
        },
        "families": per_family,
        "overall": overall,
    }


def _percent(value: Any) -> str:
    return "n/a" if value is None else f"{100 * value:.1f} %"


def uncertainty_table(summary: dict) -> str:
    """Markdown: per family and overall, each estimate's coverage, sigma/error and count."""
    kinds = list(SIGMA_KINDS)
    head = ["family", *kinds]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---|" * len(kinds)]

    def entry(c: dict | None) -> str:
        if c is None:
            return ""
        if not c["unflagged"]:
            return "none unflagged"
        ratio = _fmt(c["sigma_over_error"])
        return f"{_percent(c['coverage_2sigma'])} / {ratio} / {c['unflagged']}"

    rows = [*summary["families"].items(), ("**overall**", summary["overall"])]
    for family, row in rows:
        lines.append(f"| {family} | " + " | ".join(entry(row.get(k)) for k in kinds) + " |")
    bar = summary["bar"]
    lines += [
        "",
        f"Each entry, over our estimators' unflagged estimates (every severity and mode "
        f"of the family pooled): the fraction whose true error is within "
        f"{bar['sigmas']:g} sigma / median sigma over median error / how many. The bar "
        f"(issue 14): {100 * bar['min_coverage']:.0f} % or more within "
        f"{bar['sigmas']:g} sigma, and sigma over error {bar['max_sigma_over_error']:g} "
        f"or less.",
    ]
    return "\n".join(lines) + "\n"


def uncertainty_line(summary: dict) -> str:
    """One sentence of the overall figures, for the report's description."""
    parts = [
        f"{kind.replace('_', ' ').replace(' ee', ' EE')} {_percent(c['coverage_2sigma'])} "
        f"within 2 sigma, "
        f"sigma/error {_fmt(c['sigma_over_error'])} ({c['unflagged']} estimates)"
        for kind, c in summary["overall"].items()
    ]
    if not parts:
        return ""
    return (
        "Uncertainty (our unflagged estimates over the whole benchmark, "
        "`uncertainty.md`): " + "; ".join(parts) + "."
    )


def error_figure(cells: list[dict], families: Sequence[str], estimator: str) -> Figure:
    """Median (solid) and p95 (dashed) error against severity, a panel per family."""
    key, label = PRIMARY[estimator]
    key95 = PRIMARY_P95[estimator]
    cols = 5
    rows = int(np.ceil(len(families) / cols))
    fig = Figure(figsize=(11.0, 2.1 * rows + 0.6), dpi=100, layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, sharey=True)).ravel()
    severities = (0, *corruptions.SEVERITIES)
    for ax, family in zip(axes, families, strict=False):
        for method, colour in (("ours", OURS), ("seed", SEED)):
            ref = _find(cells, _reference(family), 0, estimator, method)
            cs = [ref] + [_find(cells, family, s, estimator, method) for s in severities[1:]]
            med = [np.nan if c[key] is None else c[key] for c in cs]
            p95 = [np.nan if c[key95] is None else c[key95] for c in cs]
            ax.plot(severities, med, "o-", color=colour, lw=1.2, ms=3, label=f"{method} median")
            ax.plot(severities, p95, "--", color=colour, lw=0.9, label=f"{method} p95")
        ax.set_yscale("log")
        ax.set_title(family, fontsize=9)
        ax.grid(alpha=0.3, which="both", lw=0.4)
        ax.axhline(
            TARGET_FLOOR_M if estimator == "targets" else JOINT_FLOOR_M,
            color="#b00020",
            lw=0.7,
            ls=":",
        )
    for ax in axes[len(families) :]:
        ax.set_visible(False)
    for ax in axes[::cols]:
        ax.set_ylabel(f"{label} (m)", fontsize=8)
    fig.suptitle(
        f"{estimator}: {label} and p95 error against severity (0 = clean; red: the "
        f"silent-failure floor)",
        fontsize=10,
    )
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower right", fontsize=8, ncol=4, frameon=False)
    return fig


def example_mosaic(examples: dict[str, list[Array]], crop: int = 160) -> Array:
    """Camera 1 of the first pose, one row per family: clean, then severities 1 to 5."""
    clean = examples.get(CLEAN, [None])[0]
    rows = []
    for family, images in examples.items():
        if family == CLEAN:
            continue
        tiles = [clean, *images] if clean is not None else images
        row = []
        for image in tiles:
            tile = cv2.resize(image[40:560, 140:660], (crop, crop), interpolation=cv2.INTER_AREA)
            row.append(tile)
        strip = np.hstack(row)
        label = np.full((18, strip.shape[1], 3), 255, np.uint8)
        cv2.putText(label, family, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
        rows.append(np.vstack([label, strip]))
    return np.vstack(rows)


# -- the task -----------------------------------------------------------------------------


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
        f"(no robot, no target) as flagged. `metrics.json` holds one cell per family, "
        f"severity, estimator and method. The default run uses {DEFAULT_POSES} poses and "
        f"{DEFAULT_FRAMES} frames per cell (the noise families {EXPENSIVE_POSES} poses, "
        f"the seed's black arm there {SEED_BLACK_NOISE_POSES}) to stay within 10 minutes "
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
