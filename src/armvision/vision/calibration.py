"""Both cameras' poses and focal lengths from images of the arm alone (no pattern).

The arm is its own calibration target: the fixed base and yellow sphere pin the world's
origin, joint 1's axis its vertical, the known link lengths and sphere radii its scale.
A bundle adjustment fits, jointly,

- per camera: the optical centre ``C = C0 + dC`` (m), the orientation
  ``R = R0 Exp(w)`` (``w`` a rotation vector, rad, in world coordinates) and the focal
  length ``f = f0 (1 + s)``; the principal point stays where the start puts it;
- per frame: the arm's q,

to every silhouette point of every sphere in both views of every frame: a point's
residual is its distance to its sphere's predicted image circle (perspective centre and
radius, :func:`armvision.camera.sphere_image`), less the circle's radius and the boundary
inset, as the joint estimator's fit (:mod:`armvision.vision.joints`) measures it, but
without its yellow-sphere offset correction: the yellow sphere is an observation here.
The solver is the project's bounded Huber Levenberg-Marquardt
(:mod:`armvision.vision.solver`); the Jacobian is the chain rule through the pinhole
model (the sphere image's centre and radius differentiated as
:meth:`~armvision.camera.CameraStack.sphere_images` does, so within its stated bounds;
``tests/vision/test_calibration.py`` holds it to central differences).

Gauge: with q1 free, turning both cameras about joint 1's axis and every q1 back by the
same angle leaves every image as it was (nothing the cameras see marks q1 = 0), so camera
1's turn about the world's z axis is held at the start. With q1 known (``fixed_q1``: the
2.1 trajectory has q1 = 0), every q1 is held instead and every camera parameter is free.

After the rounds, the edge refinement (:mod:`armvision.vision.edge_fit`) refits the
same parameters with each outline held between the sphere's pixels and the background's
beside it (``CalibrationSettings.edge_refine``): on the benchmark's frames it takes the
cameras from 10-25 mm to 0-13 mm of the truth (``benchmarks/bench_calibrate.py``).

Uncertainty: ``(J^T J)^-1`` of the image rows scaled by the fit's own residual variance
(each silhouette point taken as independent: neighbouring points' errors are not), of
the boundary-pixel fit; in the benchmark the refined cameras' errors were within 2.5 of
the largest of these sigmas (position 0.8-1.2, rotation 0.6-2.4, focal length 0.5-1.0).
The frames determine the cameras when every sigma is within :class:`CalibrationSettings`'
limits; otherwise :class:`CalibrationError` says which is not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from armvision.camera import CAMERAS, Camera
from armvision.robot import Arm, make_arm
from armvision.vision import solver
from armvision.vision.bundle import (
    CAMERA_PARAMETERS,
    INSET_COLUMNS,
    INSETS,
    LEAD,
    YELLOW_OFFSETS,
    Points,
    Problem,
    against_base,
    camera_change,
    moved_camera,
    pair_points,
    rotation_angle,
    rotation_vector_matrix,
)
from armvision.vision.edge_fit import edge_refine
from armvision.vision.estimates import NoRobotError
from armvision.vision.joints import JointEstimator
from armvision.vision.segment import ColourFrame

Array = np.ndarray

__all__ = [
    "CAMERA_PARAMETERS",
    "INSETS",
    "LEAD",
    "YELLOW_OFFSETS",
    "Calibration",
    "CalibrationError",
    "CalibrationSettings",
    "CameraSigma",
    "Points",
    "Problem",
    "against_base",
    "calibrate",
    "camera_change",
    "moved_camera",
    "pair_points",
    "rotation_angle",
    "rotation_vector_matrix",
]


class CalibrationError(ValueError):
    """The frames cannot determine the cameras (the message says why and what to do)."""


@dataclass(frozen=True)
class CalibrationSettings:
    """Settings of the calibration.

    Attributes
    ----------
    huber_px : float
        Residuals beyond this (px) count linearly.
    rounds : int
        Bundle adjustments at most; between them the silhouettes are re-selected (the
        yellow sphere's visible arc, the ground's occlusion) with the new cameras and q.
    max_iterations : int
        Solver iterations per round.
    round_tolerance : float
        Stop the rounds when no camera moves more than this, m (and this in rad).
    min_frames : int
        Frames with silhouette points needed at the least.
    max_position_sigma_m : float
        The frames determine a camera's position when each coordinate's sigma is below
        this, m.
    max_rotation_sigma_rad : float
        ... and each rotation component's, rad.
    max_focal_sigma : float
        ... and the focal length's, relative.
    max_residual_px : float
        A fit whose RMS residual is above this does not explain the images: refused.
    boundary_inset_px : float
        Where the fit starts each sphere view's boundary inset (boundary pixel centres
        lie about this far inside a sphere's true image circle), px; fitted.
    nuisance_sigma_px : float
        The prior's sigma of the insets and the yellow sphere's offsets, px.
    camera_prior : (float, float, float)
        The prior's sigma of each camera's move from the start: position (m), rotation
        (rad) and relative focal length; inf: none (the offline default). Online
        refinement (:mod:`armvision.vision.refine`) gives one, so that what a short
        window of frames barely determines (a camera's distance against its focal
        length) stays at the start instead of following the noise.
    keep_confidence : float
        A camera whose fitted move from the start is not significant at this confidence
        (the move's chi-square under the fit's covariance of that camera's parameters)
        stays at the start: the frames do not show that it moved, and the fit's scatter
        (about a sigma) is not moved into good cameras. 0: every fitted camera moves.
    edge_refine : bool
        After the rounds, refit to every pixel along the outlines, inside and just
        outside each sphere (:mod:`armvision.vision.edge_fit`), instead of to the
        boundary pixels' centres: the image's quantisation is then a constraint, not
        noise.
    edge_width_px : float
        The soft hinge's width in that refit, px (violations much smaller than this cost
        almost nothing; larger ones cost linearly).
    edge_band_px : float
        Pixels within this of the outline the rounds left take part in that refit, px
        (those rounds leave it within about 0.1 px; pixels further off stay on their
        side and cost nothing).
    """

    huber_px: float = 1.0
    rounds: int = 4
    max_iterations: int = 30
    round_tolerance: float = 1e-4
    min_frames: int = 3
    max_position_sigma_m: float = 0.05
    max_rotation_sigma_rad: float = float(np.radians(0.2))
    max_focal_sigma: float = 0.005
    max_residual_px: float = 2.0
    boundary_inset_px: float = 0.5
    nuisance_sigma_px: float = 0.5
    camera_prior: tuple[float, float, float] = (np.inf, np.inf, np.inf)
    keep_confidence: float = 0.99
    edge_refine: bool = True
    edge_width_px: float = 0.05
    edge_band_px: float = 0.6


@dataclass(frozen=True)
class CameraSigma:
    """One camera's standard deviations.

    Attributes
    ----------
    position_m : ndarray, shape (3,), m
        Of the optical centre's x, y, z (world frame).
    rotation_rad : ndarray, shape (3,), rad
        Of the orientation's turns about the world's x, y, z axes.
    focal : float
        Of the focal length, relative (0.001 is 0.1 %).
    """

    position_m: Array
    rotation_rad: Array
    focal: float


@dataclass(frozen=True)
class Calibration:
    """The calibrated cameras and how well the frames determine them.

    Attributes
    ----------
    cameras : (Camera, Camera)
        Camera 1 and camera 2, named as the start's.
    sigma : (CameraSigma, CameraSigma)
    q : ndarray, shape (F, 4), rad
        Each frame's fitted q.
    residual_px_before : float
        RMS residual with the start cameras (each frame's q fitted to them), px.
    residual_px_after : float
        RMS residual at the solution, px.
    frames : int
        Frames used.
    points : int
        Silhouette points fitted.
    rounds : int
        Bundle adjustments run.
    gauge : str
        What holds the gauge: ``"q1 fixed"`` or ``"camera 1 yaw held"``.
    kept : (bool, bool)
        Which cameras were left at the start because their fitted move was not
        significant (``CalibrationSettings.keep_confidence``) or they were held.
    move_chi2 : (float, float)
        Each camera's fitted move from the start as a chi-square under the fit's
        covariance of its parameters (0 for a held camera).
    move_chi2_bound : (float, float)
        The chi-square a move must reach to count (that many parameters, at
        ``keep_confidence``).
    edge_pixels : int
        Pixels the edge refinement held the outlines between (0: not run).
    edge_move_chi2 : float
        The edge refinement's move of both cameras from the boundary-pixel fit, as a
        chi-square under that fit's covariance of their parameters (0: not run).
    """

    cameras: tuple[Camera, Camera]
    sigma: tuple[CameraSigma, CameraSigma]
    q: Array
    residual_px_before: float
    residual_px_after: float
    frames: int
    points: int
    rounds: int
    gauge: str
    kept: tuple[bool, bool] = (False, False)
    move_chi2: tuple[float, float] = (0.0, 0.0)
    move_chi2_bound: tuple[float, float] = (0.0, 0.0)
    edge_pixels: int = 0
    edge_move_chi2: float = 0.0


def _reseed(
    arm: Arm,
    cams: tuple[Camera, Camera],
    pairs: Sequence[tuple[ColourFrame, ColourFrame]],
    q: Array,
    nuisance: Array,
    fixed_q1: float | None,
    huber_px: float,
) -> Array:
    """Each frame's q, or the joint estimator's with the new cameras where it fits better.

    A frame whose start was far off (the start cameras misled its single-frame estimate)
    can hold the adjustment in a local minimum; re-estimated with the cameras of the last
    round it usually is not.
    """
    estimator = JointEstimator(arm, cams, fixed_q1=fixed_q1)
    fresh = q.copy()
    for k, pair in enumerate(pairs):
        try:
            fresh[k] = estimator.estimate_frames(pair).q
        except NoRobotError:
            continue
    pts = pair_points(estimator, pairs, q)
    problem = Problem(arm, cams, pts)
    lead = np.concatenate([np.zeros(2 * CAMERA_PARAMETERS), nuisance])

    def cost(qs: Array) -> Array:
        r = problem.residuals(np.concatenate([lead, qs.ravel()]))[0]
        a = np.abs(r)
        h = np.where(a <= huber_px, 0.5 * a * a, huber_px * (a - 0.5 * huber_px))
        return np.bincount(pts.frame, h, minlength=len(q))

    better = cost(fresh) < cost(q)
    return np.where(better[:, None], fresh, q)


def _covariance(J: Array, res: Array, free: Array) -> Array | None:
    """The parameters' covariance (P, P), the residuals' variance as the noise.

    Zero rows and columns for held parameters; None if singular.
    """
    Jf = J[:, free]
    dof = max(len(res) - int(free.sum()), 1)
    s2 = float(res @ res) / dof  # the prior's rows (past len(res)) are not noise
    cov = solver.image_covariance(Jf)
    if cov is None or not np.all(np.isfinite(cov)):
        return None
    full = np.zeros((J.shape[1], J.shape[1]))
    full[np.ix_(free, free)] = cov * s2
    return full


def _move_chi2(dx: Array, cov: Array) -> float:
    """A move ``dx`` of the parameters (P,) as a chi-square over both cameras' fitted ones."""
    idx = np.flatnonzero(np.diag(cov)[: 2 * CAMERA_PARAMETERS] > 0)
    if not len(idx):
        return 0.0
    d = dx[idx]
    return float(d @ np.linalg.solve(cov[np.ix_(idx, idx)], d))


def _keep_unmoved(
    start: tuple[Camera, Camera], cams: tuple[Camera, Camera], cov: Array, confidence: float
) -> tuple[tuple[Camera, Camera], tuple[bool, bool], tuple[float, float], tuple[float, float]]:
    """Put back at the start each camera whose move is not significant.

    See ``CalibrationSettings.keep_confidence``. A camera that moves is corrected for the
    other's return by the fit's correlation between them (the Gaussian conditional mean,
    the linearised refit with that camera held). Returns the cameras, which were kept,
    the moves' chi-squares and their bounds.
    """
    from scipy.stats import chi2

    n = CAMERA_PARAMETERS
    idx = [c * n + np.flatnonzero(np.diag(cov)[c * n : (c + 1) * n] > 0) for c in range(2)]
    change = [camera_change(s, c) for s, c in zip(start, cams, strict=True)]
    d2, bound, kept = [0.0, 0.0], [0.0, 0.0], [True, True]
    for c in range(2):
        if len(idx[c]):
            d = change[c][idx[c] - c * n]
            d2[c] = float(d @ np.linalg.solve(cov[np.ix_(idx[c], idx[c])], d))
            bound[c] = float(chi2.ppf(confidence, len(idx[c])))
            kept[c] = d2[c] < bound[c]
    out = list(cams)
    for c in range(2):
        if kept[c]:
            out[c] = start[c]
    if kept[0] != kept[1]:
        k, o = (0, 1) if kept[0] else (1, 0)
        if len(idx[k]):
            dk = change[k][idx[k] - k * n]
            shift = -cov[np.ix_(idx[o], idx[k])] @ np.linalg.solve(cov[np.ix_(idx[k], idx[k])], dk)
            x = np.zeros(n)
            x[idx[o] - o * n] = shift
            out[o] = moved_camera(cams[o], x[:3], x[3:6], float(x[6]))
    return (
        (out[0], out[1]),
        (kept[0], kept[1]),
        (d2[0], d2[1]),
        (bound[0], bound[1]),
    )


def calibrate(
    images: Sequence[tuple[Array, Array]],
    start: tuple[Camera, ...] = CAMERAS,
    *,
    fixed_q1: float | None = None,
    settings: CalibrationSettings = CalibrationSettings(),
    arm: Arm | None = None,
    free: tuple[bool, bool] = (True, True),
) -> Calibration:
    """Calibrate both cameras from image pairs of the colour arm (see the module).

    Parameters
    ----------
    images : sequence of (ndarray, ndarray), each (800, 800, 3) uint8 BGR
        Camera 1's and camera 2's image of each frame, the arm in any poses.
    start : (Camera, Camera)
        Where the fit starts (default the nominal cameras of SPEC section 2).
    fixed_q1 : float or None, rad
        q1 of every frame when it is known (the 2.1 trajectory: 0); None: fitted.
    settings : CalibrationSettings
    arm : Arm, optional
        The colour variant (default).
    free : (bool, bool)
        Which cameras are fitted; a held one stays at the start (and holds the gauge,
        so camera 1's turn about z is then free). A single camera is determined by far
        fewer frames than both (the other camera and the arm pin it).

    Returns
    -------
    Calibration

    Raises
    ------
    CalibrationError
        Too few frames with the arm in view, or the frames do not determine the cameras
        (a sigma above its limit: too few, or the arm barely moving), or the fit does not
        explain the images.
    """
    arm = make_arm("colour") if arm is None else arm
    cams: tuple[Camera, Camera] = (start[0], start[1])
    estimator = JointEstimator(arm, cams, fixed_q1=fixed_q1)
    pairs, q_start = [], []
    for image1, image2 in images:
        pair = (ColourFrame(image1), ColourFrame(image2))
        try:
            estimate = estimator.estimate_frames(pair)
        except NoRobotError:
            continue
        if not np.isfinite(estimate.residual_px):
            continue
        pairs.append(pair)
        q_start.append(estimate.q)
    if len(pairs) < settings.min_frames:
        raise CalibrationError(
            f"{len(pairs)} of {len(images)} frames show the arm's spheres; calibration needs "
            f"at least {settings.min_frames} (give more frames, the arm in different poses)"
        )
    q = np.array(q_start)
    lower = np.concatenate([np.full(LEAD, -np.inf), np.tile(arm.lower_array, len(q))])
    upper = np.concatenate([np.full(LEAD, np.inf), np.tile(arm.upper_array, len(q))])
    q1_cols = LEAD + 4 * np.arange(len(q))
    if not any(free):
        raise ValueError("calibrate: at least one camera must be free")
    held_cameras = [
        CAMERA_PARAMETERS * c + k for c in range(2) if not free[c] for k in range(CAMERA_PARAMETERS)
    ]
    if fixed_q1 is None:
        lower[q1_cols], upper[q1_cols] = -np.inf, np.inf  # q1 wraps
        if all(free):
            held = [5]  # camera 1's turn about world z: the gauge
            gauge = "camera 1 yaw held"
        else:
            held = held_cameras
            gauge = f"camera {free.index(False) + 1} held"
    else:
        lower[q1_cols] = upper[q1_cols] = fixed_q1
        held = held_cameras
        gauge = "q1 fixed"
    lower[held], upper[held] = 0.0, 0.0
    solve = solver.SolverSettings(
        huber_px=settings.huber_px, max_iterations=settings.max_iterations, step_tolerance=1e-7
    )
    # The nuisance parameters' prior: an inset of boundary_inset_px and no yellow offset,
    # each give or take nuisance_sigma_px (an arc too short to fix a circle's radius and
    # centre apart, as the base and link 1 can leave of the yellow sphere, is then held).
    centre = np.zeros(len(lower))
    centre[INSET_COLUMNS] = settings.boundary_inset_px
    prior_sigma = np.full(len(lower), np.inf)
    prior_sigma[2 * CAMERA_PARAMETERS : LEAD] = settings.nuisance_sigma_px
    position, rotation, focal = settings.camera_prior
    prior_sigma[: 2 * CAMERA_PARAMETERS] = np.tile([position] * 3 + [rotation] * 3 + [focal], 2)
    prior = solver.Prior(centre, prior_sigma)
    # Before: the start cameras held, each frame's q fitted to them.
    pts = pair_points(estimator, pairs, q)
    problem = Problem(arm, cams, pts)
    cam_lower, cam_upper = lower.copy(), upper.copy()
    cam_lower[: 2 * CAMERA_PARAMETERS] = cam_upper[: 2 * CAMERA_PARAMETERS] = 0.0
    insets = np.concatenate([np.full(INSETS, settings.boundary_inset_px), np.zeros(YELLOW_OFFSETS)])
    x0 = np.concatenate([np.zeros(2 * CAMERA_PARAMETERS), insets, q.ravel()])
    before = solver.solve(problem.residuals, x0, solve, (cam_lower, cam_upper), prior)
    residual_before = before.rms_px
    q = problem.split(before.x)[1]
    rounds = 0
    sol = before
    for round_index in range(1, settings.rounds + 1):
        rounds = round_index
        pts = pair_points(JointEstimator(arm, cams, fixed_q1=fixed_q1), pairs, q)
        problem = Problem(arm, cams, pts)
        x0 = np.concatenate([np.zeros(2 * CAMERA_PARAMETERS), insets, q.ravel()])
        lower_r, upper_r = lower.copy(), upper.copy()
        unseen = 2 * CAMERA_PARAMETERS + np.flatnonzero(
            np.bincount(4 * pts.camera + pts.sphere, minlength=INSETS) == 0
        )
        no_yellow = np.bincount(pts.camera[pts.sphere == 0], minlength=2) == 0
        unseen = np.concatenate(
            [unseen, 2 * CAMERA_PARAMETERS + INSETS + np.flatnonzero(no_yellow)]
        )
        lower_r[unseen], upper_r[unseen] = x0[unseen], x0[unseen]  # no points: held
        sol = solver.solve(problem.residuals, x0, solve, (lower_r, upper_r), prior)
        cam_x, q = problem.split(sol.x)
        insets = sol.x[2 * CAMERA_PARAMETERS : LEAD].copy()
        cams = problem.cameras(sol.x)
        if np.abs(cam_x).max() < settings.round_tolerance:
            break
        if round_index < settings.rounds:
            q = _reseed(arm, cams, pairs, q, insets, fixed_q1, settings.huber_px)
    # Uncertainty at the solution (cameras rebased: x = 0 for them).
    res, J, _ = problem.residuals(sol.x)
    fitted = lower_r < upper_r
    cov = _covariance(np.concatenate([J, np.diag(1 / prior_sigma)]), res, fitted)
    residual_after = float(np.sqrt(np.mean(res**2)))
    if cov is None:
        raise CalibrationError(
            f"the {len(pairs)} frames do not determine the cameras (the fit's normal matrix "
            "is singular): give more frames, the arm in different poses"
        )
    sigma = np.sqrt(np.abs(np.diag(cov)))
    per_camera = sigma[: 2 * CAMERA_PARAMETERS].reshape(2, CAMERA_PARAMETERS)
    sigmas = tuple(CameraSigma(s[:3].copy(), s[3:6].copy(), float(s[6])) for s in per_camera)
    for name, s in zip(("camera 1", "camera 2"), sigmas, strict=True):
        worst = []
        if s.position_m.max() > settings.max_position_sigma_m:
            worst.append(f"position sigma {1000 * s.position_m.max():.0f} mm")
        if s.rotation_rad.max() > settings.max_rotation_sigma_rad:
            worst.append(f"rotation sigma {np.degrees(s.rotation_rad.max()):.3f} deg")
        if s.focal > settings.max_focal_sigma:
            worst.append(f"focal sigma {100 * s.focal:.2f} %")
        if worst:
            raise CalibrationError(
                f"the {len(pairs)} frames do not determine {name} ({', '.join(worst)}; limits "
                f"{1000 * settings.max_position_sigma_m:.0f} mm, "
                f"{np.degrees(settings.max_rotation_sigma_rad):.3f} deg, "
                f"{100 * settings.max_focal_sigma:.2f} %): give more frames, the arm in "
                "different poses across its reach"
            )
    if residual_after > settings.max_residual_px:
        raise CalibrationError(
            f"the fit leaves {residual_after:.2f} px RMS (limit {settings.max_residual_px:g}): "
            "the images are not of the colour arm as the start cameras roughly see it "
            "(give a --start camera file nearer the truth)"
        )
    edge_pixels, edge_move_chi2 = 0, 0.0
    if settings.edge_refine:
        x_edge, edge_pixels = edge_refine(
            problem,
            sol.x,
            pairs,
            (lower_r, upper_r),
            prior,
            width_px=settings.edge_width_px,
            band_px=settings.edge_band_px,
            max_iterations=settings.max_iterations,
        )
        cams, q = problem.cameras(x_edge), problem.split(x_edge)[1]
        edge_move_chi2 = _move_chi2(x_edge - sol.x, cov)
    cams, kept, move_chi2, move_bound = _keep_unmoved(
        (start[0], start[1]), cams, cov, settings.keep_confidence
    )
    return Calibration(
        cameras=(cams[0], cams[1]),
        sigma=(sigmas[0], sigmas[1]),
        q=q.copy(),
        residual_px_before=residual_before,
        residual_px_after=residual_after,
        frames=len(pairs),
        points=len(res),
        rounds=rounds,
        gauge=gauge,
        kept=kept,
        move_chi2=move_chi2,
        move_chi2_bound=move_bound,
        edge_pixels=edge_pixels,
        edge_move_chi2=edge_move_chi2,
    )
