"""Every estimator's residual Jacobian against central differences.

The observations are synthetic: points scattered about each model's own predicted
outline at random parameters, so no rendering is needed. Where a Jacobian is an
approximation (the docstrings say which and why) it is held to the tolerance that
approximation earns, measured here with a margin, and shown not to be exact; exact
parts are held to float precision.
"""

import numpy as np
import pytest

from armvision import kinematics
from armvision.robot import BASE_IN_WORLD
from armvision.vision.black import BlackJointEstimator
from armvision.vision.black_model import Observations as BlackObservations
from armvision.vision.joints import JointEstimator
from armvision.vision.joints_observations import Observations as ColourObservations
from armvision.vision.targets import BOX, SPHERE, TargetDetector

TRIALS = 12


def central_difference(f, x, h=1e-6):
    """d f / d x (N, P) by central differences."""
    cols = []
    for i in range(len(x)):
        e = np.zeros(len(x))
        e[i] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.stack(cols, axis=1)


def column_errors(analytic, numeric):
    """Largest error per column over that column's largest numeric entry."""
    return np.abs(analytic - numeric).max(axis=0) / np.abs(numeric).max(axis=0)


def ring(rng, centre, radius, n, spread):
    angle = rng.uniform(0, 2 * np.pi, n)
    r = radius + rng.normal(0, spread, n)
    return centre + r[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])


# -- colour joints --------------------------------------------------------------------------


def colour_case(estimator, rng):
    q = rng.uniform(estimator.arm.lower, estimator.arm.upper)
    centres = kinematics.sphere_centres(estimator.arm, q) + BASE_IN_WORLD
    uv, rho, _, _ = estimator._stack.sphere_images(centres, estimator.radii)
    points, camera, sphere = [], [], []
    for c in range(2):
        for s in (1, 2, 3):
            points.append(ring(rng, uv[c, s], rho[c, s], 12, 1.0))
            camera.append(np.full(12, c))
            sphere.append(np.full(12, s))
    obs = ColourObservations(
        np.concatenate(points), np.concatenate(camera), np.concatenate(sphere), None, None
    )
    return q, obs


def test_colour_joint_residual_jacobian(rng):
    estimator = JointEstimator()
    worst = np.zeros(4)
    for _ in range(TRIALS):
        q, obs = colour_case(estimator, rng)
        _, analytic, _ = estimator._residuals(q, obs)
        numeric = central_difference(lambda x, obs=obs: estimator._residuals(x, obs)[0], q)
        worst = np.maximum(worst, column_errors(analytic, numeric))
    # Approximate only through CameraStack.sphere_images (measured over 200 cases: up
    # to 4e-3 of a column's largest entry).
    assert worst.max() < 1e-2
    assert worst.max() > 1e-5


# -- black arm ------------------------------------------------------------------------------


def black_case(estimator, rng):
    q = rng.uniform(estimator.arm.lower, estimator.arm.upper)
    if estimator.fixed_q1 is not None:
        q[0] = estimator.fixed_q1
    params = estimator._params(q, rng.normal(0, 2, (2, 2)))
    model = estimator._model(params)
    points, camera = [], []
    for c in range(2):
        for part in range(7):
            t = rng.uniform(0, 1, 10)
            foot = model.a[c, part] + t[:, None] * (model.b[c, part] - model.a[c, part])
            width = model.wa[c, part] + t * (model.wb[c, part] - model.wa[c, part])
            angle = rng.uniform(0, 2 * np.pi, 10)
            radial = width + rng.normal(0, 0.7, 10)
            points.append(foot + radial[:, None] * np.column_stack([np.cos(angle), np.sin(angle)]))
            camera.append(np.full(10, c))
    points, camera = np.concatenate(points), np.concatenate(camera)
    # Away from the residual's kinks: where the nearest part changes, and on a part's
    # axis (where the direction to it flips).
    sdf, t, foot = estimator._distances(model, points, camera)
    part = np.argmin(sdf, axis=1)
    to_axis = np.linalg.norm(points - foot[np.arange(len(part)), part], axis=1)
    ranked = np.sort(sdf, axis=1)
    keep = (ranked[:, 1] - ranked[:, 0] > 0.05) & (to_axis > 0.5)
    n = int(keep.sum())
    obs = BlackObservations(points[keep], camera[keep], np.zeros((n, 1, 3)), np.zeros(n, bool))
    return params, obs


def taper_share(estimator, model, obs):
    """The part of d r / d offsets that holding ``t`` leaves out, (N, 4).

    An offset moves a part's segment by d, so the nearest point's ``t`` moves by
    ``-d . ab / |ab|^2`` (inside the segment), and the width there by ``(wb - wa)`` times
    that.
    """
    sdf, t, _ = estimator._distances(model, obs.points, obs.camera)
    part = np.argmin(sdf, axis=1)
    n = np.arange(len(part))
    c = obs.camera
    ab = model.b[c, part] - model.a[c, part]
    length2 = np.sum(ab * ab, axis=1)
    taper = model.wb[c, part] - model.wa[c, part]
    inside = (t[n, part] > 0) & (t[n, part] < 1) & (length2 > 1e-12)
    share = np.zeros((len(part), 4))
    for k in range(2):
        column = 2 * c + k
        share[n, column] = np.where(inside, taper * ab[:, k] / np.maximum(length2, 1e-12), 0)
    return share


@pytest.mark.parametrize("fixed_q1", [0.0, None], ids=["q1 fixed", "q1 free"])
def test_black_arm_residual_jacobian(rng, fixed_q1):
    estimator = BlackJointEstimator(fixed_q1=fixed_q1)
    n_q = estimator.n_q
    assert estimator.n_params == n_q + 4
    worst = np.zeros(estimator.n_params)
    worst_offsets_with_taper = 0.0
    for _ in range(TRIALS):
        params, obs = black_case(estimator, rng)
        _, analytic, model = estimator._residuals(params, obs)
        numeric = central_difference(lambda x, obs=obs: estimator._residuals(x, obs)[0], params)
        worst = np.maximum(worst, column_errors(analytic, numeric))
        exact = analytic[:, n_q:] + taper_share(estimator, model, obs)
        worst_offsets_with_taper = max(
            worst_offsets_with_taper, column_errors(exact, numeric[:, n_q:]).max()
        )
    # The joints: approximate (spheres as in sphere_images, link widths with 1/z at the
    # ends, the taper's share left out; measured over 200 cases: up to 5 % of a column's
    # largest entry).
    assert 1e-4 < worst[:n_q].max() < 0.1
    # The image offsets move every part one to one: only the taper's share is missing
    # (measured: up to 7 %), and with it added the offsets' columns are exact.
    assert 1e-4 < worst[n_q:].max() < 0.12
    assert worst_offsets_with_taper < 1e-6


# -- targets --------------------------------------------------------------------------------


def target_case(detector, rng):
    sphere = rng.uniform([-3, -3, 1], [3, 3, 5]) + BASE_IN_WORLD
    box = rng.uniform([-3, -3, 1], [3, 3, 5]) + BASE_IN_WORLD
    image = detector._model.image((sphere, box))
    hull = image.box.hull
    points, view = [], []
    for c in range(2):
        on_sphere = ring(rng, image.sphere.uv[c], image.sphere.rho[c], 20, 0.5)
        corners = image.box.corners[c]
        start, end = corners[hull[c, 0]], corners[hull[c, 1]]
        edge, t = rng.integers(0, hull.shape[2], 20), rng.uniform(0, 1, 20)
        on_box = start[edge] + t[:, None] * (end[edge] - start[edge])
        points += [on_sphere, on_box + rng.normal(0, 0.5, (20, 2))]
        view.append(np.full(40, c))
    points, view = np.concatenate(points), np.concatenate(view)
    # Away from the residual's kinks: where the owner changes, and at the box's corners
    # (where the nearest edge changes).
    keep = np.ones(len(points), bool)
    for c in range(2):
        mine = view == c
        edges = np.unique(hull[c].T, axis=0, return_index=True)[1]  # the padding's copies out
        box_d = np.sort(points[mine] @ image.box.normals[c, edges].T - image.box.offsets[c, edges])
        sphere_d = np.linalg.norm(points[mine] - image.sphere.uv[c], axis=1) - image.sphere.rho[c]
        keep[mine] = (box_d[:, -1] - box_d[:, -2] > 0.05) & (np.abs(box_d[:, -1] - sphere_d) > 0.05)
    return np.concatenate([sphere, box]), hull, points[keep], view[keep]


def test_target_residual_jacobian(rng):
    detector = TargetDetector()
    worst = {SPHERE: 0.0, BOX: 0.0}
    for _ in range(TRIALS):
        x, hull, points, view = target_case(detector, rng)

        def residuals(x, hull=hull, points=points, view=view):
            model = detector._model
            return model.residuals(points, view, model.image((x[:3], x[3:]), hull))

        r, rows, owner = residuals(x)
        numeric = central_difference(lambda x: residuals(x)[0], x)
        for k, block in ((SPHERE, slice(0, 3)), (BOX, slice(3, 6))):
            own = owner == k
            assert own.sum() > 10
            assert np.abs(numeric[own][:, 3 - block.start : 6 - block.start]).max() < 1e-6
            error = column_errors(rows[own], numeric[own][:, block]).max()
            worst[k] = max(worst[k], error)
    # The sphere: as in sphere_images (measured over 200 cases: up to 4e-3). The box: its
    # edges move with the box centre's image, not their own corners' (up to 4.5 %).
    assert worst[SPHERE] < 1e-2 and worst[BOX] < 0.08
    assert worst[SPHERE] > 1e-5 and worst[BOX] > 1e-3
