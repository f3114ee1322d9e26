"""Camera calibration from the arm's own images: Jacobian, recovery, refusal."""

import numpy as np
import pytest

from armvision.camera import CAMERAS
from armvision.robot import make_arm
from armvision.sim import World
from armvision.sim.trajectories import task21
from armvision.vision import calibration as cal
from armvision.vision import edge_fit


def frames(cameras, times, q_of=task21):
    with World("colour", cameras=cameras) as world:
        out = []
        for t in times:
            world.set_time(float(t))
            world.set_q(q_of(t))
            out.append(world.render())
        return out


def test_jacobian_matches_central_differences(rng):
    arm = make_arm()
    n_frames, n = 3, 300
    q = rng.uniform(-1, 1, (n_frames, 4))
    pts = cal.Points(
        rng.uniform(300, 500, (n, 2)),
        rng.integers(0, n_frames, n),
        rng.integers(0, 2, n),
        rng.integers(0, 4, n),
    )
    problem = cal.Problem(arm, CAMERAS, pts)
    lead = rng.normal(0, 0.02, cal.LEAD)
    for c in range(2):  # rotations linearised at the start (each round rebases them)
        lead[c * cal.CAMERA_PARAMETERS + 3 : c * cal.CAMERA_PARAMETERS + 6] = 0.0
    x = np.concatenate([lead, q.ravel()])
    _, J, _ = problem.residuals(x)
    h = 1e-6
    numeric = np.empty_like(J)
    for j in range(len(x)):
        e = np.zeros(len(x))
        e[j] = h
        numeric[:, j] = (problem.residuals(x + e)[0] - problem.residuals(x - e)[0]) / (2 * h)
    scale = np.maximum(np.abs(numeric).max(axis=0), 1e-9)
    # Within the sphere-image approximation CameraStack.sphere_images states (about 1e-2).
    rel = np.abs(J - numeric).max(axis=0) / scale
    assert rel.max() < 0.01, rel.round(4)
    # And exact where it is exact: the insets and the yellow offsets.
    np.testing.assert_allclose(J[:, 14 : cal.LEAD], numeric[:, 14 : cal.LEAD], atol=1e-6)


def test_rotation_vector_matrix_is_rodrigues():
    w = np.array([0.1, -0.2, 0.3])
    R = cal.rotation_vector_matrix(w)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R @ w, w, atol=1e-12)  # the axis stays
    assert cal.rotation_angle(np.eye(3), R) == pytest.approx(np.linalg.norm(w))


@pytest.mark.slow
def test_calibration_recovers_a_moved_camera():
    moved = (
        CAMERAS[0],
        cal.moved_camera(CAMERAS[1], [0.12, -0.08, 0.05], np.radians([0.6, -0.5, 0.8]), 0.015),
    )
    pairs = frames(moved, np.linspace(0, 58, 16))
    result = cal.calibrate(pairs, CAMERAS, fixed_q1=0.0)
    for true, got in zip(moved, result.cameras, strict=True):
        assert np.linalg.norm(got.C - true.C) < 0.05
        assert np.degrees(cal.rotation_angle(true.R, got.R)) < 0.15
        assert abs(got.f / true.f - 1) < 0.004
    assert result.residual_px_before > 3 * result.residual_px_after
    assert result.residual_px_after < 0.5
    assert result.frames == 16
    # Camera 2's move is far beyond the fit's scatter.
    assert not result.kept[1]
    assert result.move_chi2[1] > 100 * result.move_chi2_bound[1]


def test_camera_change_inverts_moved_camera():
    dC, w, s = np.array([0.2, -0.1, 0.05]), np.radians([1.0, -2.0, 0.5]), 0.02
    x = cal.camera_change(CAMERAS[1], cal.moved_camera(CAMERAS[1], dC, w, s))
    np.testing.assert_allclose(x, np.concatenate([dC, w, [s]]), atol=1e-12)


def _cov(rng, n=14):
    A = rng.normal(size=(n, n))
    return A @ A.T * 1e-6 + 1e-6 * np.eye(n)


def test_a_move_within_the_fits_scatter_keeps_the_start(rng):
    cov = _cov(rng)
    sigma = np.sqrt(np.diag(cov))
    small = cal.moved_camera(CAMERAS[0], 0.3 * sigma[:3], 0.3 * sigma[3:6], 0.3 * sigma[6])
    large = cal.moved_camera(CAMERAS[1], 50 * sigma[7:10], 50 * sigma[10:13], 50 * sigma[13])
    cams, kept, d2, bound = cal._keep_unmoved(CAMERAS, (small, large), cov, 0.99)
    assert kept == (True, False)
    assert d2[0] < bound[0] < d2[1]
    assert cams[0] == CAMERAS[0]
    # The moved camera is corrected by the conditional mean given camera 1 at the start
    # (in the fit's parameters, which are taken at its solution).
    shift = -cov[7:, :7] @ np.linalg.solve(cov[:7, :7], cal.camera_change(CAMERAS[0], small))
    np.testing.assert_allclose(cal.camera_change(large, cams[1]), shift, atol=1e-12)
    # Both within the scatter: both kept; confidence 0: both move as fitted.
    assert cal._keep_unmoved(CAMERAS, (small, CAMERAS[1]), cov, 0.99)[0] == CAMERAS
    assert cal._keep_unmoved(CAMERAS, (small, large), cov, 0.0)[0] == (small, large)


def test_an_arm_that_does_not_move_cannot_calibrate():
    still = frames(CAMERAS, [0.0, 0.0, 0.0, 0.0], q_of=lambda t: np.array([0.0, 0.3, -0.2, 0.4]))
    with pytest.raises(cal.CalibrationError, match="do not determine"):
        cal.calibrate(still, CAMERAS, fixed_q1=0.0)


def test_too_few_frames_are_refused():
    with pytest.raises(cal.CalibrationError, match="at least 3"):
        cal.calibrate(frames(CAMERAS, [1.0, 9.0]), CAMERAS, fixed_q1=0.0)
    sky = np.full((800, 800, 3), 178, np.uint8)
    with pytest.raises(cal.CalibrationError, match="0 of 4 frames"):
        cal.calibrate([(sky, sky)] * 4, CAMERAS)


def nominal_problem(times):
    """The nominal cameras' frames at ``times``, their pixels and the true parameters."""
    from armvision.vision.joints import JointEstimator
    from armvision.vision.segment import ColourFrame

    arm = make_arm()
    q = np.array([task21(t) for t in times])
    pairs = [(ColourFrame(a), ColourFrame(b)) for a, b in frames(CAMERAS, times)]
    pts = cal.pair_points(JointEstimator(arm, CAMERAS, fixed_q1=0.0), pairs, q)
    problem = cal.Problem(arm, CAMERAS, pts)
    return problem, pairs, np.concatenate([np.zeros(cal.LEAD), q.ravel()])


def test_edge_pixels_lie_either_side_of_the_true_outline():
    # The premise of the edge refinement: a pixel is the sphere's when its centre sees
    # the sphere, so at the true cameras and q the sphere's pixels lie inside its true
    # outline and the background's outside it, but for the rendered sphere's
    # tessellation (its outline a polygon just inside the true one).
    problem, pairs, truth = nominal_problem([3.0, 21.0, 40.0])
    points, side = edge_fit.edge_points(problem, truth, pairs, 0.6)
    e = cal.Problem(problem.arm, CAMERAS, points).residuals(truth)[0]  # past the outline, px
    assert (side > 0).sum() > 300 and (side < 0).sum() > 300
    assert e[side > 0].max() < 0.02
    assert e[side < 0].min() > -0.25
    # Both sides reach the outline: the band straddles it.
    assert e[side > 0].max() > -0.1 and e[side < 0].min() < 0.1
    assert set(np.unique(points.sphere)) == {0, 1, 2, 3}


@pytest.mark.slow
def test_the_edge_refinement_beats_the_boundary_pixels_on_nominal_frames():
    pairs = frames(CAMERAS, np.linspace(0, 58.5, 40))
    error = {}
    for refine in (False, True):
        settings = cal.CalibrationSettings(keep_confidence=0.0, edge_refine=refine)
        result = cal.calibrate(pairs, CAMERAS, fixed_q1=0.0, settings=settings)
        assert (result.edge_pixels > 10000) == refine
        assert (result.edge_move_chi2 > 0) == refine
        moves = [np.linalg.norm(c.C - t.C) for t, c in zip(CAMERAS, result.cameras, strict=True)]
        error[refine] = max(moves)
    assert error[True] < 0.5 * error[False]
