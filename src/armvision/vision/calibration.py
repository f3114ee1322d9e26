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

Uncertainty: ``(J^T J)^-1`` of the image rows scaled by the fit's own residual variance
(each silhouette point taken as independent: neighbouring points' errors are not, so the
sigmas are a lower bound). The frames determine the cameras when every sigma is within
:class:`CalibrationSettings`' limits; otherwise :class:`CalibrationError` says which is not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from armvision import kinematics
from armvision.camera import CAMERAS, Camera, back_project, sphere_image, sphere_image_radius
from armvision.robot import BASE_IN_WORLD, SPHERES, Arm, make_arm
from armvision.vision import solver
from armvision.vision.estimates import NoRobotError
from armvision.vision.joints import JointEstimator
from armvision.vision.segment import SPHERE_COLOUR, ColourFrame

Array = np.ndarray
#: Camera parameters per camera: dC (3, m), w (3, rad), s (1, relative focal change).
CAMERA_PARAMETERS = 7
#: Then one boundary inset (px) per camera and sphere: where the colour front end puts a
#: sphere's edge pixels, a nuisance parameter (a fixed inset biases the image radii, and
#: through them the scale, so the focal length and the distance to the arm).
INSETS = 8
#: Then the yellow sphere's image height offset (px) per camera, a nuisance parameter:
#: the base hides its lower outline and link 1 its top, and on the arcs left the
#: rasterised outline differs from the circle by up to 1 px (measured: 0.4 px in near
#: 45 deg, 1.0-1.4 px at the sides), the same in every frame for the fixed sphere, so
#: what it says about its height is biased. Its horizontal position (the rasterisation
#: is symmetric about its centre) and size still hold the cameras; the moving spheres,
#: about the fixed joint 2, give the height.
YELLOW_OFFSETS = 2
#: Columns before each frame's q.
LEAD = 2 * CAMERA_PARAMETERS + INSETS + YELLOW_OFFSETS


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
        outside each sphere (see :func:`_edge_points`), instead of to the boundary pixels'
        centres: the image's quantisation is then a constraint, not noise.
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


@dataclass(frozen=True)
class _Points:
    """Every frame's silhouette points, flattened.

    ``frame`` (N,) indexes the frames, ``camera`` (N,) is 0 or 1, ``sphere`` (N,) 0..3.
    """

    points: Array
    frame: Array
    camera: Array
    sphere: Array


def rotation_vector_matrix(w: Array) -> Array:
    """``Exp(w)``: the rotation by ``|w|`` rad about ``w``, shape (3, 3) (Rodrigues)."""
    w = np.asarray(w, dtype=float)
    theta = float(np.linalg.norm(w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if theta < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + np.sin(theta) / theta * K + (1 - np.cos(theta)) / theta**2 * (K @ K)


def rotation_angle(R_a: Array, R_b: Array) -> float:
    """The angle of the rotation between two orientations, rad."""
    c = (np.trace(np.asarray(R_a) @ np.asarray(R_b).T) - 1) / 2
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def moved_camera(cam: Camera, dC: Array, w: Array, s: float) -> Camera:
    """``cam`` moved by ``dC`` (m), turned by ``R0 Exp(w)`` and zoomed by ``1 + s``."""
    R = cam.R @ rotation_vector_matrix(w)
    C = cam.C + np.asarray(dC, dtype=float)
    return replace(
        cam,
        f=float(cam.f * (1 + s)),
        centre_world=(float(C[0]), float(C[1]), float(C[2])),
        R_world_to_cam=tuple((float(r[0]), float(r[1]), float(r[2])) for r in R),
    )


class _Problem:
    """The bundle adjustment's residuals and Jacobian around start cameras."""

    def __init__(self, arm: Arm, cams: tuple[Camera, Camera], pts: _Points):
        self.arm = arm
        self.cams = cams
        self.pts = pts
        self.n_frames = int(pts.frame.max()) + 1
        self.radii = np.array([s.radius for s in arm.spheres])
        self.R0 = np.array([c.R for c in cams])  # (2, 3, 3)
        self.C0 = np.array([c.C for c in cams])  # (2, 3)
        self.f0 = np.array([c.f for c in cams])  # (2,)
        self.principal = np.array([[c.cx, c.cy] for c in cams])  # (2, 2)
        self.n = LEAD + 4 * self.n_frames
        # Column of each point's q block, camera block and inset.
        self.q_cols = LEAD + 4 * pts.frame[:, None] + np.arange(4)
        self.inset_col = 2 * CAMERA_PARAMETERS + 4 * pts.camera + pts.sphere
        self.yellow = np.flatnonzero(pts.sphere == 0)
        self.yellow_col = 2 * CAMERA_PARAMETERS + INSETS + pts.camera[self.yellow]
        self.c_cols = CAMERA_PARAMETERS * pts.camera[:, None] + np.arange(CAMERA_PARAMETERS)

    def split(self, x: Array) -> tuple[Array, Array]:
        """Camera parameters (2, 7) and q (F, 4) of a parameter vector."""
        cams = x[: 2 * CAMERA_PARAMETERS].reshape(2, CAMERA_PARAMETERS)
        return cams, x[LEAD:].reshape(self.n_frames, 4)

    def insets(self, x: Array) -> Array:
        """The boundary insets (2, 4), px, (camera, sphere)."""
        return x[2 * CAMERA_PARAMETERS : 2 * CAMERA_PARAMETERS + INSETS].reshape(2, 4)

    def cameras(self, x: Array) -> tuple[Camera, Camera]:
        cam_x = self.split(x)[0]
        one, two = (
            moved_camera(c, p[:3], p[3:6], p[6]) for c, p in zip(self.cams, cam_x, strict=True)
        )
        return one, two

    def residuals(self, x: Array) -> tuple[Array, Array, None]:
        """Residuals (N,), px, and their Jacobian (N, P)."""
        cam_x, q = self.split(x)
        pts = self.pts
        R = np.array([self.R0[c] @ rotation_vector_matrix(cam_x[c, 3:6]) for c in range(2)])
        C = self.C0 + cam_x[:, :3]
        f = self.f0 * (1 + cam_x[:, 6])
        centres, jac = kinematics.sphere_jacobians(self.arm, q)  # (F, 4, 3), (F, 4, 3, 4)
        P = centres[pts.frame, pts.sphere] + BASE_IN_WORLD  # (N, 3), world
        dP_dq = jac[pts.frame, pts.sphere]  # (N, 3, 4)
        Rc = R[pts.camera]  # (N, 3, 3)
        v = P - C[pts.camera]
        xc = np.einsum("nij,nj->ni", Rc, v)  # camera coordinates (N, 3)
        fc = f[pts.camera]
        pp = self.principal[pts.camera]
        radii = self.radii[pts.sphere]
        uv, _ = sphere_image(fc, pp[:, 0], pp[:, 1], xc, radii)
        uv[self.yellow, 1] += x[self.yellow_col]
        d = pts.points - uv
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        nrm = d / np.maximum(dist, 1e-9)[:, None]
        # The outline is an ellipse: its reach towards each point, not the equal-area
        # radius (which leaves up to a third of a pixel of pattern round each sphere,
        # the same in every frame, for the cameras' parameters to absorb).
        reach = sphere_image_radius(fc, xc, radii, nrm)
        res = dist - reach + x[self.inset_col]
        # d reach / d xc (through the cone of rays) and / d the direction's angle, by
        # central differences of the closed form (exact to about 1e-8 of it).
        dreach_dx = np.empty_like(xc)
        for j in range(3):
            step = np.zeros(3)
            step[j] = 1e-5  # m
            dreach_dx[:, j] = (
                sphere_image_radius(fc, xc + step, radii, nrm)
                - sphere_image_radius(fc, xc - step, radii, nrm)
            ) / 2e-5
        t = np.stack([-nrm[:, 1], nrm[:, 0]], axis=-1)
        turn = 1e-5  # rad
        dreach_da = (
            sphere_image_radius(fc, xc, radii, nrm * np.cos(turn) + t * np.sin(turn))
            - sphere_image_radius(fc, xc, radii, nrm * np.cos(turn) - t * np.sin(turn))
        ) / (2 * turn)
        # The centre uv moves the distance (d dist / d uv = -nrm) and the direction
        # (d angle / d uv = -t / dist).
        dres_duv = -nrm + (dreach_da / np.maximum(dist, 1e-9))[:, None] * t
        # d res / d xc: through the projected centre (pinhole) and the reach.
        z = xc[:, 2]
        xy_z = xc[:, :2] / z[:, None]
        duv_dx = np.zeros((len(z), 2, 3))
        duv_dx[:, 0, 0] = duv_dx[:, 1, 1] = fc / z
        duv_dx[:, :, 2] = -(fc / z)[:, None] * xy_z
        dres_dx = np.einsum("ni,nij->nj", dres_duv, duv_dx) - dreach_dx
        # xc = R (P - C): d/dP = R, d/dC = -R, d/dw = -R [v]x.
        dres_dP = np.einsum("nj,nji->ni", dres_dx, Rc)
        J = np.zeros((len(res), self.n))
        rows = np.arange(len(res))[:, None]
        J[rows, self.q_cols] = np.einsum("ni,nik->nk", dres_dP, dP_dq)
        block = np.empty((len(res), CAMERA_PARAMETERS))
        block[:, :3] = -dres_dP
        block[:, 3:6] = np.cross(v, dres_dP)  # h . (-[v]x dw) = (v x h) . dw
        # d uv / d s = (uv - principal) f0 / f, d reach / d s = reach f0 / f.
        scale = self.f0[pts.camera] / fc
        block[:, 6] = (np.einsum("ni,ni->n", dres_duv, uv - pp) - reach) * scale
        J[rows, self.c_cols] = block
        J[np.arange(len(res)), self.inset_col] = 1.0
        J[self.yellow, self.yellow_col] = dres_duv[self.yellow, 1]
        return res, J, None


def against_base(arm: Arm, cam: Camera, uv: Array, margin_m: float = 0.1) -> Array:
    """Which pixels' rays, past the yellow sphere, meet the white base (N,) bool.

    The ray leaves the base's vertical cylinder (radius ``base_radius``) below its top
    (plus ``margin_m``): what lies behind the pixel is the base, not sky or ground. The
    colour front end puts the yellow sphere's edge about 0.5 px further in there than
    against the sky and ground (measured on rendered frames at the true cameras), so
    the calibration leaves those points out.
    """
    origin, d = back_project(cam, uv)
    # Far crossing of x^2 + y^2 = r^2 by origin + s d.
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (origin[0] * d[:, 0] + origin[1] * d[:, 1])
    c = origin[0] ** 2 + origin[1] ** 2 - arm.base_radius**2
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (-b + np.sqrt(disc)) / (2 * a)
    z = origin[2] + s * d[:, 2]
    return (disc > 0) & (z < arm.base_height + margin_m)


def _pair_points(
    estimator: JointEstimator, frames: Sequence[tuple[ColourFrame, ColourFrame]], q: Array
) -> _Points:
    points, frame, camera, sphere = [], [], [], []
    for k, pair in enumerate(frames):
        p, c, s = estimator.silhouettes(pair, q[k])
        drop = np.zeros(len(p), bool)
        for i, cam in enumerate(estimator.cameras):
            mine = (c == i) & (s == 0)
            drop[mine] = against_base(estimator.arm, cam, p[mine])
        p, c, s = p[~drop], c[~drop], s[~drop]
        points.append(p)
        frame.append(np.full(len(p), k))
        camera.append(c)
        sphere.append(s)
    return _Points(
        np.concatenate(points),
        np.concatenate(frame),
        np.concatenate(camera),
        np.concatenate(sphere),
    )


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
    pts = _pair_points(estimator, pairs, q)
    problem = _Problem(arm, cams, pts)
    lead = np.concatenate([np.zeros(2 * CAMERA_PARAMETERS), nuisance])

    def cost(qs: Array) -> Array:
        r = problem.residuals(np.concatenate([lead, qs.ravel()]))[0]
        a = np.abs(r)
        h = np.where(a <= huber_px, 0.5 * a * a, huber_px * (a - 0.5 * huber_px))
        return np.bincount(pts.frame, h, minlength=len(q))

    better = cost(fresh) < cost(q)
    return np.where(better[:, None], fresh, q)


#: Angular bins round each outline: a band pixel takes part where a silhouette point
#: lies in its bin or the next (not where another object hides the sphere).
_EDGE_BINS = 90


def _edge_points(
    problem: _Problem,
    x: Array,
    pairs: Sequence[tuple[ColourFrame, ColourFrame]],
    band_px: float,
) -> tuple[_Points, Array]:
    """Every pixel near each sphere view's predicted outline, and which side it is on.

    The renderer (and a camera's sensor, before blur) decides each pixel by whether its
    centre sees the sphere, so the outline passes outside every pixel of the sphere's
    colour and inside every background pixel next to it. Fitting boundary pixels'
    centres to the outline treats their up to one pixel of quantisation as noise (about
    0.27 px RMS, correlated along an outline and, for the fixed yellow sphere, the same
    in every frame); holding the outline between the two sets of pixels uses it as a
    constraint. Pixels within ``band_px`` of the outline ``x`` predicts, in the angular
    bins the silhouette points of ``problem`` cover, are kept when they are of the
    sphere's colour (side +1) or background (sky, ground, base: side -1); a pixel of
    another object says nothing about this sphere's edge.

    Returns
    -------
    points : _Points
        Pixel centres, with their frame, camera and sphere.
    side : ndarray, shape (N,)
        +1 inside the sphere's image, -1 outside.
    """
    cams = problem.cameras(x)
    q = problem.split(x)[1]
    pts = problem.pts
    centres = kinematics.sphere_jacobians(problem.arm, q)[0] + BASE_IN_WORLD  # (F, 4, 3)
    group = (pts.frame * 2 + pts.camera) * 4 + pts.sphere
    order = np.argsort(group, kind="stable")
    keys, starts = np.unique(group[order], return_index=True)
    ends = np.append(starts[1:], len(order))
    out: list[tuple[Array, Array, int, int, int]] = []
    for key, a, b in zip(keys, starts, ends, strict=True):
        k, c, s = int(key) // 8, (int(key) // 4) % 2, int(key) % 4
        sil = pts.points[order[a:b]]
        if len(sil) < 5:
            continue
        cam, frame = cams[c], pairs[k][c]
        xc = cam.R @ (centres[k, s] - cam.C)
        uv = sphere_image(cam.f, cam.cx, cam.cy, xc, problem.radii[s])[0]
        lo = np.floor(sil.min(axis=0) - band_px - 1).astype(int)
        hi = np.ceil(sil.max(axis=0) + band_px + 1).astype(int)
        uu, vv = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        grid = np.column_stack([uu.ravel(), vv.ravel()])
        d = grid - uv
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        nrm = d / np.maximum(dist, 1e-9)[:, None]
        reach = sphere_image_radius(cam.f, xc, problem.radii[s], nrm)
        near = np.abs(dist - reach) < band_px
        bins = lambda p: (  # noqa: E731
            np.floor((np.arctan2(p[:, 1], p[:, 0]) + np.pi) / (2 * np.pi) * _EDGE_BINS).astype(int)
            % _EDGE_BINS
        )
        covered = np.zeros(_EDGE_BINS, bool)
        covered[bins(sil - uv)] = True
        covered |= np.roll(covered, 1) | np.roll(covered, -1)
        near &= covered[bins(d)]
        grid = grid[near]
        local = grid - frame.origin
        h, w = frame.labels.shape
        inside = (local[:, 0] >= 0) & (local[:, 0] < w) & (local[:, 1] >= 0) & (local[:, 1] < h)
        grid, local = grid[inside], local[inside]
        mine = frame.mask(SPHERE_COLOUR[SPHERES[s]])[local[:, 1], local[:, 0]] > 0
        keep = mine | frame.is_background(grid)
        out.append((grid[keep].astype(float), np.where(mine[keep], 1.0, -1.0), k, c, s))
    if not out:
        return _Points(np.zeros((0, 2)), np.zeros(0, int), np.zeros(0, int), np.zeros(0, int)), (
            np.zeros(0)
        )
    counts = [len(o[1]) for o in out]
    return (
        _Points(
            np.concatenate([o[0] for o in out]),
            np.repeat([o[2] for o in out], counts),
            np.repeat([o[3] for o in out], counts),
            np.repeat([o[4] for o in out], counts),
        ),
        np.concatenate([o[1] for o in out]),
    )


def _edge_refine(
    problem: _Problem,
    x: Array,
    pairs: Sequence[tuple[ColourFrame, ColourFrame]],
    settings: CalibrationSettings,
    bounds: tuple[Array, Array],
    prior: solver.Prior,
) -> tuple[Array, int]:
    """The solution ``x`` refitted with each outline held between its pixels.

    A pixel's residual is the soft hinge ``w softplus(side e / w)`` of its signed
    distance ``e`` past the outline (``e`` as :class:`_Problem` measures it, the inset
    now the rendered outline's own shrink inside the sphere's true image, about 0.05 px
    for a tessellated sphere): nearly zero on the right side, linear beyond. Returns the
    refitted parameters and the pixels used.
    """
    points, side = _edge_points(problem, x, pairs, settings.edge_band_px)
    if len(side) == 0:
        return x, 0
    edges = _Problem(problem.arm, problem.cams, points)
    width = settings.edge_width_px

    def residuals(z: Array) -> tuple[Array, Array, None]:
        e, J, _ = edges.residuals(z)
        v = side * e / width
        r = width * np.logaddexp(0.0, v)
        slope = side * 0.5 * (1.0 + np.tanh(0.5 * v))  # side * sigmoid(v)
        return r, J * slope[:, None], None

    x0 = x.copy()
    x0[2 * CAMERA_PARAMETERS : 2 * CAMERA_PARAMETERS + INSETS] = 0.0
    centre = prior.centre.copy()
    centre[2 * CAMERA_PARAMETERS : 2 * CAMERA_PARAMETERS + INSETS] = 0.0
    solve = solver.SolverSettings(
        huber_px=10 * settings.edge_band_px,
        max_iterations=settings.max_iterations,
        step_tolerance=1e-8,
    )
    sol = solver.solve(residuals, x0, solve, bounds, solver.Prior(centre, prior.sigma))
    return sol.x, len(side)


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


def camera_change(start: Camera, cam: Camera) -> Array:
    """``cam``'s parameters from ``start``, shape (7,): dC (m), w (rad), s (relative).

    The inverse of :func:`moved_camera`: ``moved_camera(start, *split)`` is ``cam``.
    """
    from scipy.spatial.transform import Rotation

    w = Rotation.from_matrix(start.R.T @ cam.R).as_rotvec()
    return np.concatenate([cam.C - start.C, w, [cam.f / start.f - 1]])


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
    centre[2 * CAMERA_PARAMETERS : 2 * CAMERA_PARAMETERS + INSETS] = settings.boundary_inset_px
    prior_sigma = np.full(len(lower), np.inf)
    prior_sigma[2 * CAMERA_PARAMETERS : LEAD] = settings.nuisance_sigma_px
    position, rotation, focal = settings.camera_prior
    prior_sigma[: 2 * CAMERA_PARAMETERS] = np.tile([position] * 3 + [rotation] * 3 + [focal], 2)
    prior = solver.Prior(centre, prior_sigma)
    # Before: the start cameras held, each frame's q fitted to them.
    pts = _pair_points(estimator, pairs, q)
    problem = _Problem(arm, cams, pts)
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
        pts = _pair_points(JointEstimator(arm, cams, fixed_q1=fixed_q1), pairs, q)
        problem = _Problem(arm, cams, pts)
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
    edge_pixels = 0
    if settings.edge_refine:
        x_edge, edge_pixels = _edge_refine(
            problem, sol.x, pairs, settings, (lower_r, upper_r), prior
        )
        cams, q = problem.cameras(x_edge), problem.split(x_edge)[1]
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
    )
