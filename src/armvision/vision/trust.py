"""Whether a joint estimate can be trusted: its end effector's sigma and its flags.

Pure numpy, shared by the colour and the black-arm estimators. Two things per fit:

- **ee_sigma_m**, the 1-sigma of the end effector's position: the image-only covariance
  of the fit (:func:`armvision.vision.solver.image_covariance`, 1 px per residual),
  scaled by the pixel noise measured from the fit's own residuals (1.4826 times their
  median absolute value, floored at ``min_noise_px``) and by ``correlation`` (neighbouring
  boundary points are not independent), then through the FK Jacobian ``d ee / d q``:
  ``sigma = sqrt(trace(J_ee C_q J_ee^T) + floor_m^2)``, the RMS of the 3D error's
  length (``floor_m``: a model-error floor, 0 for both estimators, whose fit sigma
  already covers their clean error: ``benchmarks/sigma_calibration.py``).
- **flags**, the reasons not to trust it (:data:`FLAG_REASONS`); ``flagged`` is any:
  ``few_points`` (fewer than ``min_points`` silhouette points in a camera, or nothing
  fitted), ``residual`` (RMS residual beyond what clean fits give), ``cameras_disagree``
  (one camera's RMS residual, or one sphere view's circle shift, beyond the clean
  range), ``offset`` (a camera's image offset longer than any calibration error),
  ``held`` (a joint the images leave undetermined that moves the end effector),
  ``sigma`` (ee_sigma_m beyond ``max_ee_sigma_m``), ``stale`` (a camera repeated its
  image, its stamp did not advance, it was blank, or it lags beyond what the tracked
  motion can bridge: :mod:`armvision.vision.timing`), ``outliers`` (more than
  ``max_outlier_fraction`` of a camera's outline left out of the fit as far from the
  model: something dark that is not the arm, the black arm's robust fit), ``soft`` (a
  camera's colour edges were soft, blur, JPEG or pixelation, and labelled at the half
  level (:class:`armvision.vision.segment.ColourFrame`; for the black arm, a pixelated
  view, :attr:`armvision.vision.dark.DarkFrame.grid`): a motion blur's one-sided
  streak shifts what it blurs, so such an estimate is not trusted however well it fits).

The thresholds of :class:`TrustSettings` were measured on clean renders and on
corrupted, swapped, duplicated and pure-noise pairs (``benchmarks/trust_calibration.py``;
the figures are in the README's robustness section).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armvision import kinematics
from armvision.robot import Arm
from armvision.vision import solver

Array = np.ndarray

#: Every reason an estimate can be flagged, in the order they are reported.
FLAG_REASONS = (
    "few_points",
    "residual",
    "cameras_disagree",
    "offset",
    "held",
    "sigma",
    "stale",
    "outliers",
    "soft",
)


@dataclass(frozen=True)
class TrustSettings:
    """Thresholds of the flags and the noise model of ee_sigma_m.

    Attributes
    ----------
    min_noise_px : float
        Floor of the pixel noise measured from the residuals, px.
    correlation : float
        Factor on the sigma for residuals that are not independent (dimensionless).
    max_residual_px : float
        RMS image residual above this: ``residual``, px.
    max_camera_residual_px : float
        Either camera's own RMS residual above this: ``cameras_disagree``, px.
    max_offset_px : float
        A camera's measured image offset longer than this: ``offset``, px.
    max_ee_sigma_m : float
        ee_sigma_m above this: ``sigma``, m.
    min_points : int
        Fewer silhouette points than this in either camera: ``few_points``.
    held_lever_m : float
        A held joint counts (``held``) when turning it moves the end effector at least
        this much per radian, m/rad (a held q1 with the arm upright moves nothing).
    max_view_shift_px : float
        A sphere view whose points the fitted circle misses by a shift longer than this:
        ``cameras_disagree``, px (inf: not judged).
    max_outlier_fraction : float
        More than this fraction of a camera's outline points left out of the fit as
        outliers: ``outliers``.
    floor_m : float
        Model-error floor of ee_sigma_m, added in quadrature to the fit's own sigma, m:
        the RMS end-effector error that clean renders show beyond what the fit's
        covariance knows (rendering, discretisation, model error).
    """

    min_noise_px: float = 0.25
    correlation: float = 3.0
    max_residual_px: float = 0.6
    max_camera_residual_px: float = 0.8
    max_offset_px: float = 8.0
    max_ee_sigma_m: float = 0.05
    min_points: int = 40
    held_lever_m: float = 0.5
    max_view_shift_px: float = np.inf
    max_outlier_fraction: float = 0.25
    floor_m: float = 0.0


def noise_px(residuals: Array, floor: float) -> float:
    """Pixel noise from a fit's image residuals (N,), px: robust sigma, floored."""
    if residuals.size == 0:
        return floor
    return max(floor, 1.4826 * float(np.median(np.abs(residuals))))


def levers(arm: Arm, q: Array) -> Array:
    """``|d ee / d q_j|`` per joint, shape (4,), m/rad."""
    return np.linalg.norm(kinematics.jacobian(arm, q), axis=0)


def ee_sigma(
    arm: Arm,
    q: Array,
    jacobian: Array,
    residuals: Array,
    settings: TrustSettings,
    free: Array | None = None,
) -> float:
    """1-sigma of the end effector's position, m (inf when the images do not fix q).

    Parameters
    ----------
    arm : Arm
    q : ndarray, shape (4,), rad
        The fitted joint angles.
    jacobian : ndarray, shape (N, P)
        Image residuals' Jacobian at the fit; its first ``len(free)`` columns are the
        free joints (the rest, e.g. image offsets, are nuisance parameters).
    residuals : ndarray, shape (N,), px
    settings : TrustSettings
    free : ndarray of int, optional
        Which joints the first columns are (default all four).
    """
    free = np.arange(4) if free is None else np.asarray(free)
    cov = solver.image_covariance(jacobian)
    if cov is None:
        return float("inf")
    n = len(free)
    scale = (noise_px(residuals, settings.min_noise_px) * settings.correlation) ** 2
    J_ee = kinematics.jacobian(arm, q)[:, free]
    var = float(np.trace(J_ee @ (scale * cov[:n, :n]) @ J_ee.T)) + settings.floor_m**2
    return float(np.sqrt(max(var, 0.0))) if np.isfinite(var) else float("inf")


def view_shifts(residuals: Array, normals: Array, group: Array, min_points: int = 8) -> Array:
    """Per sphere view, how far its fitted circle is shifted from its points, px.

    For each group (a sphere in a camera) with at least ``min_points`` points, the
    least-squares ``a`` (2,), ``b`` of ``r_i = n_i . a + b`` (``n_i`` the unit normal of
    point i, from the circle's centre): a circle moved by ``a`` and grown by ``b`` would
    fit. Returns ``|a|`` per group that has enough points, shape (G,).
    """
    out = []
    for g in np.unique(group):
        m = group == g
        if np.count_nonzero(m) < min_points:
            continue
        A = np.column_stack([normals[m], np.ones(np.count_nonzero(m))])
        sol, *_ = np.linalg.lstsq(A, residuals[m], rcond=None)
        out.append(float(np.hypot(sol[0], sol[1])))
    return np.array(out)


def camera_rms(residuals: Array, camera: Array) -> Array:
    """Each camera's RMS residual, shape (2,), px (NaN for a camera with none)."""
    out = np.full(2, np.nan)
    for c in range(2):
        r = residuals[camera == c]
        if r.size:
            out[c] = float(np.sqrt(np.mean(r**2)))
    return out


def flags(
    settings: TrustSettings,
    *,
    points_per_camera: Array,
    residual_px: float,
    camera_residual_px: Array,
    offset_px: Array,
    held: Array,
    sigma_m: float,
    lever_m: Array | None = None,
    view_shift_px: Array | None = None,
    stale: bool = False,
    outlier_fraction: Array | None = None,
    soft: bool = False,
) -> tuple[str, ...]:
    """The reasons (of :data:`FLAG_REASONS`) not to trust one estimate.

    Parameters
    ----------
    settings : TrustSettings
    points_per_camera : ndarray, shape (2,), int
        Silhouette points in the fit per camera.
    residual_px : float
        RMS residual (NaN: nothing fitted).
    camera_residual_px : ndarray, shape (2,), px
    offset_px : ndarray, shape (2, 2), px
    held : ndarray, shape (4,), bool
    sigma_m : float
    lever_m : ndarray, shape (4,), m/rad, optional
        ``|d ee / d q_j|`` per joint; None: every held joint counts.
    view_shift_px : ndarray, shape (G,), px, optional
        :func:`view_shifts` of the fit; None: not judged.
    stale : bool
        A camera's image is stale (:mod:`armvision.vision.timing`).
    outlier_fraction : ndarray, shape (2,), optional
        Per camera, the fraction of outline points the fit left out; None: not judged.
    soft : bool
        A camera's colour edges were soft (:attr:`ColourFrame.soft`).
    """
    out = []
    if np.min(points_per_camera) < settings.min_points or not np.isfinite(residual_px):
        out.append("few_points")
    if np.isfinite(residual_px) and residual_px > settings.max_residual_px:
        out.append("residual")
    cam = np.nan_to_num(np.asarray(camera_residual_px, float), nan=0.0)
    shift = np.zeros(0) if view_shift_px is None else np.asarray(view_shift_px, float)
    if np.any(cam > settings.max_camera_residual_px) or np.any(shift > settings.max_view_shift_px):
        out.append("cameras_disagree")
    if np.any(np.linalg.norm(np.asarray(offset_px, float), axis=1) > settings.max_offset_px):
        out.append("offset")
    held = np.asarray(held, bool)
    if lever_m is not None:
        held = held & (np.asarray(lever_m, float) >= settings.held_lever_m)
    if np.any(held):
        out.append("held")
    if not sigma_m <= settings.max_ee_sigma_m:
        out.append("sigma")
    if stale:
        out.append("stale")
    if outlier_fraction is not None and np.any(
        np.asarray(outlier_fraction, float) > settings.max_outlier_fraction
    ):
        out.append("outliers")
    if soft:
        out.append("soft")
    return tuple(out)


#: The colour estimator's thresholds (measured, see the module docstring). Its offset
#: limit is tighter than the default: a camera moved 0.3 m sideways shows the yellow
#: sphere 7.8 px off and, the offset absorbed as an image shift, leaves residuals as
#: clean as a true camera's while the EE is up to 0.09 m off (the robustness benchmark's
#: camera_pose family); the original Gazebo world's own offset is 3.4 px.
COLOUR_TRUST = TrustSettings(
    correlation=1.5,
    max_residual_px=0.45,
    max_camera_residual_px=0.5,
    max_view_shift_px=0.75,
    max_offset_px=5.0,
)
#: The black-arm estimator's.
BLACK_TRUST = TrustSettings(correlation=1.0, max_residual_px=0.40, max_camera_residual_px=0.45)
