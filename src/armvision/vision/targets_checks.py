"""Checks of a target fit, what it sees, and each object's sigma and flag (step 5).

The target detector (:mod:`armvision.vision.targets` describes the method) takes a fit
of :class:`~armvision.vision.targets_model.TargetModel` only when no object in it sits
where a view shows background: an object contradicted by one view slides along the
other view's ray to where the first can hide it. An object is seen in a view when enough
silhouette points sit on its predicted outline there. Each found object gets a sigma
from the fit's covariance and the pixel noise of its own residuals, and a flag.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from armvision.vision import solver
from armvision.vision.segment import ColourFrame
from armvision.vision.targets_model import BOX, SPHERE, Fit, ObjectImages, TargetModel
from armvision.vision.targets_views import RING, background, filled

if TYPE_CHECKING:
    from armvision.vision.targets_settings import TargetSettings

Array = np.ndarray


def seen(fit: Fit, settings: TargetSettings) -> Array:
    """(object, view) bool: enough silhouette points on each predicted outline."""
    good = np.abs(fit.residuals) <= settings.seen_tolerance_px
    counts = np.bincount(fit.owner[good] * 2 + fit.view[good], minlength=4).reshape(2, 2)
    return counts >= settings.min_seen_points


def explains(fit: Fit, settings: TargetSettings) -> bool:
    """The fit is good enough to stop looking (see ``good_fit_px``)."""
    if not fit.residuals.size:
        return False
    good = np.abs(fit.residuals) <= settings.seen_tolerance_px
    return fit.rms_px <= settings.good_fit_px and bool(good.mean() >= settings.explained_fraction)


def _probes(image: ObjectImages, k: int, c: int, settings: TargetSettings) -> Array:
    """Points inside object ``k``'s predicted image in view ``c``, px."""
    fraction = settings.probe_fraction
    if k == SPHERE:
        assert image.sphere is not None
        centre = image.sphere.uv[c]
        return np.vstack([centre, centre + fraction * image.sphere.rho[c] * RING])
    assert image.box is not None
    corners = image.box.corners[c]
    start, end = image.box.hull[c]
    hull = corners[start]
    centre = hull.mean(axis=0)
    edges = 0.5 * (hull + corners[end])
    return centre + fraction * (np.vstack([centre, hull, edges]) - centre)


def _pulled_in(probes: Array, inset_px: float) -> Array:
    """``probes`` (N, 2; the first the centre) moved ``inset_px`` towards the centre."""
    d = probes - probes[0]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    scale = np.maximum(length - inset_px, 0.0) / np.maximum(length, 1e-9)
    return probes[0] + d * scale[:, None]


def _contradicted(
    fit: Fit, frames: tuple[ColourFrame, ColourFrame], settings: TargetSettings
) -> Array:
    """(object, view) bool: the object's predicted inside is background there."""
    out = np.zeros((2, 2), bool)
    for c, frame in enumerate(frames):
        ks = [k for k in (SPHERE, BOX) if fit.centres[k] is not None]
        if not ks:
            continue
        probes = [_probes(fit.image, k, c, settings) for k in ks]
        if frame.soft:
            # A blur rounds a small object's corners and thins its rim: probes that far
            # out would fall on the sky beside a box 11 px wide. Each moves in by
            # ``soft_probe_sigmas`` edge sigmas (not past its centre).
            probes = [_pulled_in(p, settings.soft_probe_sigmas * frame.edge_sigma) for p in probes]
        # Inside a predicted object: a denoised target's shaded side is not the sky.
        is_background = background(frame, np.vstack(probes), grey=True)
        first = 0
        for k, p in zip(ks, probes, strict=True):
            out[k, c] = not filled(is_background[first : first + len(p)], settings)
            first += len(p)
    return out


def contradicted(
    fit: Fit, frames: tuple[ColourFrame, ColourFrame], settings: TargetSettings
) -> Array:
    """(object, view) bool: the object's predicted inside is background there.

    More than ``max_background_probes`` of its probes (the centre and points 0.8 of the
    way to its outline; moved in on a soft view) on background.
    """
    return _contradicted(fit, frames, settings)


def checked(
    model: TargetModel,
    fit: Fit,
    points: Array,
    view: Array,
    frames: tuple[ColourFrame, ColourFrame],
    shift: Array | None = None,
) -> Fit | None:
    """The fit if no object in it sits where a view shows background.

    An object contradicted by one view slides along the other view's ray to where
    the first can hide it (:func:`_slide`); the fit is then redone from there and
    kept if nothing contradicts it, else the slid positions are. None when no
    position works.
    """
    settings = model.settings
    for p in fit.centres:
        if p is not None and not model.in_front(p):
            return None
    contradicted = _contradicted(fit, frames, settings)
    if not contradicted.any():
        return fit
    centres = list(fit.centres)
    for k in (SPHERE, BOX):
        if not contradicted[k].any():
            continue
        if contradicted[k].all():
            return None
        c = int(np.argmin(contradicted[k]))  # the view that agrees; the other must hide it
        slid = _slide(model, k, np.asarray(centres[k]), c, frames[1 - c])
        if slid is None:
            return None
        centres[k] = slid
    refit = model.fit(points, view, (centres[0], centres[1]), shift)
    if all(p is None or model.in_front(p) for p in refit.centres) and not (
        _contradicted(refit, frames, settings).any()
    ):
        return refit
    image = model.image((centres[0], centres[1]), shift=shift)
    r, rows, owner = model.residuals(points, view, image)
    return Fit(
        (centres[0], centres[1]),
        solver.huber_cost(r, settings.huber_px),
        r,
        owner,
        view,
        image,
        rows,
    )


#: The most distances :func:`_slide` tries (5000 steps of 2 cm over its range: an
#: object some 100 m from the camera; the world's are within 25 m).
MAX_SLIDE_STEPS = 5000


def _slide(model: TargetModel, k: int, p: Array, c: int, other: ColourFrame) -> Array | None:
    """Object ``k`` at ``p``, moved along camera ``c``'s ray to where the other view hides it.

    Distances from camera ``c`` between ``slide_range`` times the fitted one, in
    steps of ``slide_step_m``; at each, nine probes inside the object's image in the
    other view (its centre and eight round it, 0.8 of the way to the outline of its
    front: a circle for the sphere, a 0.4 x 0.8 rectangle for the box) must not be
    background. Of the runs of distances that pass, the one nearest the fitted
    distance, at its middle (the object is somewhere behind what hides it). None
    when no distance passes, or when the object was fitted absurdly far (more than
    :data:`MAX_SLIDE_STEPS` steps of range, some 100 m from the camera: noise can put
    a fit there).
    """
    stack, settings, geometry = model.stack, model.settings, model.geometry
    low, high = settings.slide_range
    o = 1 - c
    reach = (high - low) * float(np.linalg.norm(p - stack.centre[c])) / settings.slide_step_m
    if not np.isfinite(reach) or reach > MAX_SLIDE_STEPS:
        return None
    count = int(reach)
    scale = np.linspace(low, high, max(count, 1) + 1)
    centre, f = stack.centre, stack.f
    q = centre[c] + scale[:, None] * (p - centre[c])  # (K, 3), world
    x_all = stack.to_camera(q)  # (2, K, 3)
    ok = np.all(x_all[..., 2] > 1.0, axis=0)
    x = x_all[o]
    z = np.where(ok, x[:, 2], 1.0)[:, None]
    uv = f[o] * x[:, :2] / z + stack.principal[o]
    if k == SPHERE:
        half = np.full(2, geometry.sphere_radius)
    else:
        half = np.asarray(geometry.box_size)[[0, 2]] / 2
    pattern = 0.8 * np.vstack([[0.0, 0.0], RING[::2]])  # (9, 2)
    probes = uv[:, None, :] + (f[o] * half / z)[:, None, :] * pattern
    is_background = background(other, probes.reshape(-1, 2)).reshape(len(q), -1)
    passes = ok & (is_background.sum(axis=1) <= settings.max_background_probes)
    if not passes.any():
        return None
    bounds = np.flatnonzero(np.diff(np.concatenate([[0], passes.astype(int), [0]])))
    first, last = bounds[0::2], bounds[1::2] - 1  # each run's first and last index
    gap = np.maximum(scale[first] - 1.0, 0.0) + np.maximum(1.0 - scale[last], 0.0)
    run = int(np.argmin(gap))
    middle = 0.5 * (scale[first[run]] + scale[last[run]])
    return centre[c] + middle * (p - centre[c])


def trust(
    fit: Fit, seen: Array, settings: TargetSettings, min_noise_px: float | None = None
) -> tuple[Array, Array]:
    """Each object's sigma (m) and whether to flag it, (2,) each.

    The sigma is the RMS length of the centre's 3D error from the fit's covariance
    (its own points' residual Jacobian, ``inv(J^T J)``), scaled by the pixel noise
    measured from those points' residuals (1.4826 times their median absolute
    value, floored at ``min_noise_px``) and by ``correlation``, with the object's
    model-error floor (``sphere_floor_m``, ``box_floor_m``) added in quadrature. An
    object is flagged when it was not found, its points fit worse than
    ``max_object_residual_px`` RMS, or its sigma exceeds ``max_sigma_m`` (seen in
    one view only, its distance from that camera rests on its image size: sigma
    says so).

    Parameters
    ----------
    fit : Fit
    seen : ndarray, shape (2, 2), bool
        (object, view), as :func:`seen` says.
    settings : TargetSettings
    min_noise_px : float, optional
        The noise floor, px, in place of ``settings.min_noise_px``.
    """
    st = settings
    floor_px = st.min_noise_px if min_noise_px is None else min_noise_px
    sigma = np.full(2, np.inf)
    flagged = np.ones(2, bool)
    if not fit.residuals.size:
        return sigma, flagged
    # The fit's own residuals and gradients, at its image (what residuals gives).
    r, rows, owner = fit.residuals, fit.rows, fit.owner
    for k in (SPHERE, BOX):
        if fit.centres[k] is None or not seen[k].any():
            continue
        mine = owner == k
        if np.count_nonzero(mine) < 4:
            continue
        J, res = rows[mine], r[mine]
        noise = max(floor_px, 1.4826 * float(np.median(np.abs(res))))
        try:
            cov = np.linalg.inv(J.T @ J)
        except np.linalg.LinAlgError:
            continue
        floor = st.sphere_floor_m if k == SPHERE else st.box_floor_m
        var = float(np.trace(cov)) * (noise * st.correlation) ** 2 + floor**2
        if not np.isfinite(var) or var < 0:
            continue
        sigma[k] = float(np.sqrt(var))
        rms = float(np.sqrt(np.mean(res**2)))
        flagged[k] = not (rms <= st.max_object_residual_px and sigma[k] <= st.max_sigma_m)
    return sigma, flagged
