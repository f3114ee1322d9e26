"""What the robustness benchmark runs and how it judges: its settings, in one place.

The estimators and methods under test, the families (image corruptions of
:mod:`armvision.corruptions`, camera 2's time faults, moved cameras) and their clean
references, how many poses and frames each family's cells use, the time faults' period,
the random poses' ranges, the silent-failure and uncertainty thresholds, and the keys of
a cell in ``metrics.json`` (:data:`CELL_KEYS`, in order).
"""

from __future__ import annotations

from armvision import corruptions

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
#: first this many poses (see :func:`~armvision.tasks.robustness.cells.poses_for`).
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
    "ee_unflagged_median_m",
    "ee_unflagged_p95_m",
    "joint_max_rad",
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
