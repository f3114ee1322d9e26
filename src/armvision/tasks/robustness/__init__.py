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

The package's modules, along its seams: :mod:`~armvision.tasks.robustness.plan` (the
families, severities, pose counts and thresholds), :mod:`~armvision.tasks.robustness.scenes`
(the rendered frames, seeded streams and camera 2's time faults),
:mod:`~armvision.tasks.robustness.scoring` (an estimate against the truth, a cell's
figures), :mod:`~armvision.tasks.robustness.cells` (the estimators run on the scenes, the
jobs), :mod:`~armvision.tasks.robustness.tables` and
:mod:`~armvision.tasks.robustness.figures` (what the report shows) and
:mod:`~armvision.tasks.robustness.task` (the task the runner calls, and its description).
"""

from armvision.tasks.robustness.cells import (
    Job,
    Subject,
    camera_pose_cells,
    image_family_cells,
    poses_for,
    run_job,
    run_jobs,
    sequence_family_cells,
    sequence_outcomes,
    subjects,
)
from armvision.tasks.robustness.figures import (
    error_figure,
    example_mosaic,
)
from armvision.tasks.robustness.plan import (
    CAMERA_FAMILIES,
    CELL_KEYS,
    CLEAN,
    CLEAN_SEQUENCE,
    COST,
    COVERAGE_SIGMAS,
    DEFAULT_FRAMES,
    DEFAULT_POSES,
    ESTIMATORS,
    EXPENSIVE,
    EXPENSIVE_POSES,
    FAMILIES,
    FAULT_PERIOD,
    FAULT_START,
    IMAGE_FAMILIES,
    JOINT_FLOOR_M,
    MAX_Q1,
    MAX_Q234,
    MAX_SIGMA_OVER_ERROR,
    MAX_TIME,
    METHODS,
    MIN_COVERAGE,
    SEED_BLACK_NOISE_POSES,
    SIGMA_KINDS,
    SIGMAS,
    TABLE_SEVERITIES,
    TARGET_FLOOR_M,
    TIME_FAMILIES,
    TWIN_SEPARATION,
)
from armvision.tasks.robustness.scenes import (
    Camera2Fault,
    Frame,
    camera2_source,
    pack,
    random_poses,
    render_poses,
    render_trajectory,
    stream,
    unpack,
    visible_under,
)
from armvision.tasks.robustness.scoring import (
    JointOutcome,
    TargetOutcome,
    coverage,
    joint_cell,
    score_joints,
    score_targets,
    sigma_samples,
    target_cell,
)
from armvision.tasks.robustness.tables import (
    PRIMARY,
    PRIMARY_P95,
    detail_table,
    relative_errors,
    summary_table,
    uncertainty,
    uncertainty_line,
    uncertainty_table,
)
from armvision.tasks.robustness.task import (
    TASK_ROBUSTNESS,
    run_robustness,
)

__all__ = [
    "CAMERA_FAMILIES",
    "CELL_KEYS",
    "CLEAN",
    "CLEAN_SEQUENCE",
    "COST",
    "COVERAGE_SIGMAS",
    "Camera2Fault",
    "DEFAULT_FRAMES",
    "DEFAULT_POSES",
    "ESTIMATORS",
    "EXPENSIVE",
    "EXPENSIVE_POSES",
    "FAMILIES",
    "FAULT_PERIOD",
    "FAULT_START",
    "Frame",
    "IMAGE_FAMILIES",
    "JOINT_FLOOR_M",
    "Job",
    "JointOutcome",
    "MAX_Q1",
    "MAX_Q234",
    "MAX_SIGMA_OVER_ERROR",
    "MAX_TIME",
    "METHODS",
    "MIN_COVERAGE",
    "PRIMARY",
    "PRIMARY_P95",
    "SEED_BLACK_NOISE_POSES",
    "SIGMAS",
    "SIGMA_KINDS",
    "Subject",
    "TABLE_SEVERITIES",
    "TARGET_FLOOR_M",
    "TASK_ROBUSTNESS",
    "TIME_FAMILIES",
    "TWIN_SEPARATION",
    "TargetOutcome",
    "camera2_source",
    "camera_pose_cells",
    "coverage",
    "detail_table",
    "error_figure",
    "example_mosaic",
    "image_family_cells",
    "joint_cell",
    "pack",
    "poses_for",
    "random_poses",
    "relative_errors",
    "render_poses",
    "render_trajectory",
    "run_job",
    "run_jobs",
    "run_robustness",
    "score_joints",
    "score_targets",
    "sequence_family_cells",
    "sequence_outcomes",
    "sigma_samples",
    "stream",
    "subjects",
    "summary_table",
    "target_cell",
    "uncertainty",
    "uncertainty_line",
    "uncertainty_table",
    "unpack",
    "visible_under",
]
