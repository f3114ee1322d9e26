"""Joint angles of the all-black arm from the two camera images (task 4.3).

Every sphere and link is black, so colour masks merge the arm into one dark shape and
the spheres differ only in size and place. Rather than find and label circles, the
estimator fits the whole arm's outline:

1. **Dark front end** (:mod:`armvision.vision.dark`): the dark region's boundary pixels
   in each view, keeping only those next to the background (sky, ground, base), so a
   target in front of the arm or the image edge does not pull the fit.
2. **Silhouette model**: the arm at q, seen by a calibrated pinhole camera, is the union
   of its spheres' images (perspective ellipses, as circles of the ellipse's area centred
   on the ellipse's centre, :func:`armvision.camera.sphere_image`) and its links' images
   (a band along the projected axis whose half-width at each end is the exact one, from
   the two planes through the optical centre that touch the cylinder; the band's round
   ends lie inside the spheres). The signed distance of a pixel to that union is the
   smallest of its signed distances to the parts; a boundary pixel of the observed shape
   should be at distance zero (minus the half pixel its centre lies inside the outline).
   Self-occlusion needs no special case: a union of black parts is what the camera sees.
3. **Occlusion by the scene**: where the ground or the base hides part of the arm (the
   red sphere can dip below the ground, the yellow sphere sits in the base) the dark
   shape ends on a cut, not an outline; a boundary pixel whose ray reaches the ground or
   base close to the modelled arm is left out (:mod:`armvision.vision.black_scene`).
4. **Fit**: Gauss-Newton with Levenberg damping over q (q1 fixed or free) and an image
   offset per camera (a calibration error, SPEC section 2: the fixed base, link 1 and
   yellow sphere, and the blue sphere around the fixed joint 2, pin it down), Huber
   loss, joint limits, and a prior toward the previous estimate (continuity) or the zero
   pose (single frames).
5. **Start**: when tracking, the previous estimate moved on by its last step. Without
   one, or when that fit is poor, a coarse search: link 3's direction over a grid
   (its samples must lie on dark pixels in both views), then q4 (and q1 when it is free)
   for the best few, scored by how well the whole model explains the observed outline;
   the best few are refined by the fit.

With q1 free, the twin (q1 +- pi, -q2, -q3, -q4) explains the images equally well: the
one nearer the previous estimate wins, or without one, |q1| <= pi/2. q1 is seen through
the plane of links 3 and 4 and the blue sphere's small offset, so it is weak when
link 4 is nearly in line with link 3.

What ``visible`` can say: a sphere counts as seen in a view when the image shows part of
its own outline. A black sphere in front of another black part (the green sphere before
the blue one when link 3 points at the camera) has none, so it counts as not seen, and
one peeking out from behind another part counts as seen.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np

from armvision import camera as cam_mod
from armvision import kinematics
from armvision.camera import CAMERAS, Camera, CameraStack
from armvision.io import check_image
from armvision.robot import BASE_IN_WORLD, Arm, make_arm
from armvision.vision import solver, timing, trust
from armvision.vision.black_scene import BlackScene
from armvision.vision.dark import BACKGROUND, DARK, DARK_THRESHOLDS, DarkFrame, DarkThresholds
from armvision.vision.estimates import JointEstimate, NoRobotError
from armvision.vision.fitting import joint_distance, resolve_twin

Array = np.ndarray

#: Rows of the 3D point table of the model: joint points, then sphere centres.
_J1, _J2, _J4, _EE, _YELLOW, _BLUE, _GREEN, _RED = range(8)
#: Sphere rows in SPHERES order, and (start, end) rows of link1, link3 and link4.
_SPHERE_ROWS = np.array([_YELLOW, _BLUE, _GREEN, _RED])
_LINK_ROWS = np.array([[_J1, _J2], [_J2, _J4], [_J4, _EE]])
#: Joint i turns about column _AXIS_COLUMN[i] of R_{_AXIS_FRAME[i]}: z0, x1, y2, x3.
_AXIS_FRAME = np.array([0, 1, 2, 3])
_AXIS_COLUMN = np.array([2, 0, 1, 0])


@dataclass(frozen=True)
class BlackFitSettings:
    """Settings of the black-arm estimator.

    Attributes
    ----------
    huber_px : float
        Residuals beyond this (px) count linearly, not quadratically.
    prior_sigma_rad : float
        Continuity prior: a joint this far from the previous estimate costs as much as a
        1 px residual.
    single_frame_prior_sigma_rad : float
        The same toward the zero pose without a previous estimate: only a tie-break.
    estimate_offset : bool
        Fit an image offset per camera (a calibration error) along with q.
    offset_sigma_px : float
        Prior on the offset toward zero in a single frame, px.
    tracking_offset_sigma_px : float
        Prior on the offset toward the previous frame's (the cameras do not move), px.
    max_offset_px : float
        Bound on each offset component, px.
    max_iterations : int
    step_tolerance : float
        Stop when the largest parameter step is below this (rad or px).
    boundary_inset_px : float
        Boundary pixel centres lie this far inside the true outline.
    max_points : int
        Boundary points kept per view.
    scene_margin_m : float
        A boundary pixel whose ray meets the ground or base this close to the modelled
        arm is a cut by the scene, not an outline.
    good_fit_px : float
        A tracking fit whose RMS residual is below this is accepted without a search.
    held_sigma_rad : float
        A joint whose image-only uncertainty exceeds this is reported as held.
    min_points : int
        Fewer silhouette points than this in both views together: nothing to fit.
    outlier_gates_px : tuple of float
        When the best fit leaves a point further than the first gate (px) from the
        model, the outline holds something the arm does not explain (a dark occluder):
        every start is refitted on the points within each gate in turn (px, shrinking),
        and the fits are compared by their residuals truncated at the last gate.
    """

    huber_px: float = 1.0
    prior_sigma_rad: float = 0.1
    single_frame_prior_sigma_rad: float = 1.0
    estimate_offset: bool = True
    offset_sigma_px: float = 3.0
    tracking_offset_sigma_px: float = 0.3
    max_offset_px: float = 8.0
    max_iterations: int = 20
    step_tolerance: float = 5e-4
    boundary_inset_px: float = 0.5
    max_points: int = 200
    scene_margin_m: float = 0.15
    good_fit_px: float = 1.5
    held_sigma_rad: float = 0.05
    min_points: int = 20
    outlier_gates_px: tuple[float, ...] = (10.0, 5.0, 3.0)


@dataclass(frozen=True)
class _Observations:
    """Silhouette points of both views.

    Attributes
    ----------
    points : ndarray, shape (N, 2), px
    camera : ndarray, shape (N,), int
        0 or 1.
    paths : ndarray, shape (N, S, 3), m, world frame
        Points along each pixel's ray from where it first meets the base or ground to
        where it meets the ground (NaN for rays that rise).
    static_cut : ndarray, shape (N,), bool
        Points on a cut of the fixed yellow sphere or link 1 by the base.
    """

    points: Array
    camera: Array
    paths: Array
    static_cut: Array
    #: How far back each camera's image shows q, (2, 4) rad (its lag times the tracked
    #: velocity); None: both show q.
    shift: Array | None = None

    def subset(self, keep: Array) -> _Observations:
        return _Observations(
            self.points[keep],
            self.camera[keep],
            self.paths[keep],
            self.static_cut[keep],
            self.shift,
        )


@dataclass(frozen=True)
class _Model:
    """The model's image in both cameras at some parameters.

    Every part is a tapered segment: the set of pixels within ``w(t)`` of the segment
    from ``a`` to ``b``, ``w`` varying linearly from ``wa`` to ``wb``. A sphere is a
    segment of length zero (its image circle); a link's ``wa``, ``wb`` are its exact
    half-widths at the projected end points (from the cylinder's contour lines).
    Shapes: C cameras, 7 parts (:data:`SPHERES` order, then link1, link3, link4),
    P parameters.
    """

    a: Array  # (C, 7, 2) px
    b: Array  # (C, 7, 2) px
    wa: Array  # (C, 7) px
    wb: Array  # (C, 7) px
    a_jac: Array  # (C, 7, 2, P) d a / d params
    b_jac: Array  # (C, 7, 2, P)
    wa_jac: Array  # (C, 7, P)
    wb_jac: Array  # (C, 7, P)


#: A converged fit: the parameters (``x``), cost, image residuals and the model there
#: (``extra``).
_Fit = solver.Solution[_Model]


#: What a blank camera image is classified as (the sky's grey: nothing dark in it).
BLANK_STANDIN = 178


class BlackJointEstimator:
    """Estimates q of the black arm from the two coursework cameras.

    Parameters
    ----------
    arm : Arm
        The black variant.
    cameras : tuple of Camera
        Nominal camera models (camera 1, camera 2).
    fixed_q1 : float or None
        Hold q1 at this value (the coursework's task 4.3 has q1 = 0); None estimates it.
    settings : BlackFitSettings
    thresholds : DarkThresholds
    trust_settings : TrustSettings
        Thresholds of the estimate's flags and its sigma's noise model.
    time_settings : TimeSettings
        How stamps and the tracked velocity are used (:mod:`armvision.vision.timing`).

    Examples
    --------
    >>> from armvision.sim.snapshot import snapshot   # any two BGR (800, 800, 3) images
    >>> image1, image2 = snapshot([0.0, 0.5, -0.3, 0.4], variant="black").images
    >>> estimate = BlackJointEstimator(fixed_q1=0.0).estimate(image1, image2)
    >>> bool(np.allclose(estimate.q, [0.0, 0.5, -0.3, 0.4], atol=0.03))
    True
    """

    def __init__(
        self,
        arm: Arm | None = None,
        cameras: tuple[Camera, ...] = CAMERAS,
        *,
        fixed_q1: float | None = None,
        settings: BlackFitSettings = BlackFitSettings(),
        thresholds: DarkThresholds = DARK_THRESHOLDS,
        trust_settings: trust.TrustSettings = trust.BLACK_TRUST,
        time_settings: timing.TimeSettings = timing.TIME,
    ) -> None:
        self.time_settings = time_settings
        self.arm = make_arm("black") if arm is None else arm
        if fixed_q1 is not None and not np.isfinite(fixed_q1):
            raise ValueError(f"fixed_q1 must be finite or None, got {fixed_q1}")
        self.fixed_q1 = (
            None if fixed_q1 is None else float(kinematics.wrap_angle(np.array(fixed_q1)))
        )
        self.cameras = cameras
        self.settings = settings
        self.thresholds = thresholds
        self.trust_settings = trust_settings
        self.free = np.arange(1, 4) if fixed_q1 is not None else np.arange(4)
        self.n_q = len(self.free)
        self.n_params = self.n_q + (4 if settings.estimate_offset else 0)
        self.radii = np.array([s.radius for s in self.arm.spheres])
        self.link_radius = np.array([link.radius for link in self.arm.links])
        # Points as combinations of the frames' z axes: J2 = l1 z1, J4 = J2 + l3 z3, ...
        l1, l3, l4 = self.arm.link_lengths
        joint_weights = np.array(
            [[0, 0, 0, 0, 0], [0, l1, 0, 0, 0], [0, l1, 0, l3, 0], [0, l1, 0, l3, l4]], float
        )
        sphere_weights = [
            joint_weights[s.anchor] + s.offset * np.eye(5)[s.frame] for s in self.arm.spheres
        ]
        self._point_weights = np.vstack([joint_weights, sphere_weights])
        self._pivot_weights = joint_weights[[0, 1, 1, 2]]  # joints 1..4 turn about J1, J2, J2, J4
        moved_by = np.array([0, 1, 3, 4] + [s.frame for s in self.arm.spheres])
        self._moves = (np.arange(4)[None] < moved_by[:, None]).astype(float)  # (8, 4)
        self._stack = CameraStack.of(cameras)
        self._solver = solver.SolverSettings(
            huber_px=settings.huber_px,
            max_iterations=settings.max_iterations,
            step_tolerance=settings.step_tolerance,
        )
        self._bounds = self._box()
        self._angles = np.zeros(self.n_params, bool)
        self._angles[0] = fixed_q1 is None  # q1 wraps when it is a parameter
        self._scene = BlackScene(self.arm, cameras, settings.scene_margin_m, settings.max_offset_px)
        # The fixed yellow sphere and link 1.
        self._static_parts = self._capsules(self._chain(np.zeros(4))[0] + BASE_IN_WORLD, (0, 4))

    # -- the scene ----------------------------------------------------------------------

    def _capsules(self, P_world: Array, parts: tuple[int, ...]) -> tuple[Array, Array]:
        """Parts as capsules for :class:`BlackScene`: ends (K, 2, 3), radii (K,).

        ``parts`` index the seven parts (spheres in SPHERES order, then the links);
        ``P_world`` (8, 3) are the model points.
        """
        ends = np.array(
            [P_world[[_SPHERE_ROWS[p]] * 2] if p < 4 else P_world[_LINK_ROWS[p - 4]] for p in parts]
        )
        radius = np.array([self.radii[p] if p < 4 else self.link_radius[p - 4] for p in parts])
        return ends, radius

    def _cut_by_scene(self, obs: _Observations, q: Array) -> Array:
        """Which observed points lie on a cut by the ground or base, for the arm at q.

        See :meth:`BlackScene.cut`; the moving parts are the blue, green and red spheres
        and links 3 and 4.
        """
        P = self._chain(q)[0] + BASE_IN_WORLD
        ends, radius = self._capsules(P, (1, 2, 3, 5, 6))
        return self._scene.cut(obs.points, obs.camera, obs.paths, obs.static_cut, ends, radius)

    # -- the model ----------------------------------------------------------------------

    def _chain(self, q: Array) -> tuple[Array, Array]:
        """Model points (J1, J2, J4, EE, sphere centres), base frame, and d/dq.

        Every point is a fixed combination of the frames' z axes (``_point_weights``);
        column i of its Jacobian is ``axis_i x (p - pivot_i)`` for the joints that move
        it. Returns (8, 3) m and (8, 3, 4) m/rad.
        """
        R = kinematics.rotations(q)
        Z = R[:, :, 2]  # (5, 3)
        P = self._point_weights @ Z
        axes = R[_AXIS_FRAME, :, _AXIS_COLUMN]  # (4, 3): z0, x1, y2, x3
        lever = P[:, None, :] - (self._pivot_weights @ Z)[None]  # (8, 4, 3)
        cols = kinematics.cross(axes, lever) * self._moves[..., None]
        return P, cols.transpose(0, 2, 1)

    def _q_of(self, params: Array) -> Array:
        q = np.empty(4)
        if self.fixed_q1 is not None:
            q[0] = self.fixed_q1
        q[self.free] = params[: self.n_q]
        return q

    def _offsets_of(self, params: Array) -> Array:
        if not self.settings.estimate_offset:
            return np.zeros((2, 2))
        return params[self.n_q :].reshape(2, 2)

    def _params(self, q: Array, offsets: Array) -> Array:
        parts = [np.asarray(q, dtype=float)[self.free]]
        if self.settings.estimate_offset:
            parts.append(np.asarray(offsets, dtype=float).reshape(4))
        return np.concatenate(parts)

    def _model(self, params: Array, shift: Array | None = None) -> _Model:
        """The arm's image in both cameras at ``params`` (see :class:`_Model`).

        ``shift`` (2, 4) rad: camera c's image is of q moved back by ``shift[c]``.
        """
        if shift is None:
            return self._model_at(params)
        parts = []
        for c in range(2):
            moved = params.copy()
            moved[: self.n_q] -= shift[c][self.free]
            parts.append(self._model_at(moved))
        fields = ("a", "b", "wa", "wb", "a_jac", "b_jac", "wa_jac", "wb_jac")
        return _Model(*(np.stack([getattr(parts[c], f)[c] for c in range(2)]) for f in fields))

    def _model_at(self, params: Array) -> _Model:
        """:meth:`_model` with both cameras at the same instant."""
        q = self._q_of(params)
        offsets = self._offsets_of(params)
        P, jac = self._chain(q)
        jac = jac[..., self.free]  # (8, 3, nq)
        x = self._stack.to_camera(P + BASE_IN_WORLD)  # (2, 8, 3)
        z = x[..., 2]
        uv = self._stack.pixels(x) + offsets[:, None, :]
        duv_dp = self._stack.pixel_jacobian(x)  # (2, 8, 2, 3)
        n_p, n_q = self.n_params, self.n_q
        uv_jac = np.zeros((2, 8, 2, n_p))
        uv_jac[..., :n_q] = duv_dp @ jac[None]
        z_jac = np.zeros((2, 8, n_p))
        z_jac[..., :n_q] = np.einsum("cj,kjp->ckp", self._stack.R[:, 2, :], jac)
        if self.settings.estimate_offset:
            for c in range(2):
                uv_jac[c, :, 0, n_q + 2 * c] = 1.0
                uv_jac[c, :, 1, n_q + 2 * c + 1] = 1.0
        # Spheres: the exact ellipse centre, the equal-area radius.
        centre, rho = self._stack.sphere_image(x[:, _SPHERE_ROWS], self.radii)
        centre += offsets[:, None, :]
        rho_jac = -(rho / z[:, _SPHERE_ROWS])[..., None] * z_jac[:, _SPHERE_ROWS]
        # Links: half-widths at the projected ends from the two planes through the
        # optical centre tangent to the cylinder, n . X = 0 with n . axis point = r.
        A, B = x[:, _LINK_ROWS[:, 0]], x[:, _LINK_ROWS[:, 1]]  # (2, 3, 3)
        d = B - A
        d /= np.sqrt(np.sum(d * d, axis=-1, keepdims=True))
        perp = A - np.sum(A * d, axis=-1, keepdims=True) * d
        rho_axis = np.sqrt(np.sum(perp * perp, axis=-1, keepdims=True))
        a1 = perp / rho_axis
        a2 = kinematics.cross(d, a1)
        k = np.minimum(self.link_radius[None, :, None] / rho_axis, 0.999)
        s = np.sqrt(1 - k * k)
        n = np.stack([k * a1 + s * a2, k * a1 - s * a2], axis=2)  # (2, 3, 2 lines, 3)
        # Pixel distance of a projected end m = X / z to line n: f |n . m| / |n_xy|.
        n_xy = np.sqrt(n[..., 0] ** 2 + n[..., 1] ** 2)
        fl = self._stack.f[:, None, None]
        width_a = fl * np.einsum("clij,clj->cli", n, A / A[..., 2:]) / n_xy
        width_b = fl * np.einsum("clij,clj->cli", n, B / B[..., 2:]) / n_xy
        wa_link, wb_link = width_a.mean(axis=-1), width_b.mean(axis=-1)
        za, zb = z[:, _LINK_ROWS[:, 0]], z[:, _LINK_ROWS[:, 1]]
        rows_a = np.concatenate([_SPHERE_ROWS, _LINK_ROWS[:, 0]])
        rows_b = np.concatenate([_SPHERE_ROWS, _LINK_ROWS[:, 1]])
        a = uv[:, rows_a].copy()
        b = uv[:, rows_b].copy()
        a[:, :4] = centre
        b[:, :4] = centre
        wa = np.concatenate([rho, wa_link], axis=1)
        wb = np.concatenate([rho, wb_link], axis=1)
        wa_jac = np.concatenate(
            [rho_jac, -(wa_link / za)[..., None] * z_jac[:, _LINK_ROWS[:, 0]]], axis=1
        )
        wb_jac = np.concatenate(
            [rho_jac, -(wb_link / zb)[..., None] * z_jac[:, _LINK_ROWS[:, 1]]], axis=1
        )
        return _Model(a, b, wa, wb, uv_jac[:, rows_a], uv_jac[:, rows_b], wa_jac, wb_jac)

    @staticmethod
    def _distances(model: _Model, points: Array, camera: Array) -> tuple[Array, Array, Array]:
        """Signed distance of every point to every part (px, positive outside).

        Returns
        -------
        sdf : (N, 7)
        t : (N, 7) where along each part's segment the nearest point lies, 0-1
        foot : (N, 7, 2) that nearest point on the segment, px
        """
        a, b = model.a[camera], model.b[camera]  # (N, 7, 2)
        ab = b - a
        ap = points[:, None, :] - a
        length2 = np.maximum(ab[..., 0] ** 2 + ab[..., 1] ** 2, 1e-12)
        t = np.clip((ap[..., 0] * ab[..., 0] + ap[..., 1] * ab[..., 1]) / length2, 0.0, 1.0)
        foot = a + t[..., None] * ab
        diff = points[:, None, :] - foot
        dist = np.sqrt(diff[..., 0] ** 2 + diff[..., 1] ** 2)
        width = model.wa[camera] + t * (model.wb[camera] - model.wa[camera])
        return dist - width, t, foot

    def _residuals(self, params: Array, obs: _Observations) -> tuple[Array, Array, _Model]:
        """Image residuals (N,), px, their Jacobian d r / d params (N, P), the model.

        A point's residual is its signed distance to the nearest part (the union's
        outline) plus the boundary inset. Its derivative: moving the part's nearest
        segment point by d and widening it by dw changes the distance by ``-n . d - dw``
        (``n`` the unit vector from the segment to the point), with the nearest part and
        ``t`` held. The residuals are exact; the Jacobian, which only steers the
        Gauss-Newton steps, is approximate in three ways: a sphere's image moves with its
        projected centre (:meth:`~armvision.camera.CameraStack.sphere_images`); a
        link's half-widths change with ``1 / z`` at its ends, not with the turning of
        its axis; and holding ``t`` leaves out the taper's share, ``(wb - wa) dt``. Each
        column is within about 5 % of central differences (the offsets' within 7 %, all
        of it the taper's; ``tests/vision/test_jacobians.py``).
        """
        model = self._model(params, obs.shift)
        sdf, t_all, foot_all = self._distances(model, obs.points, obs.camera)
        part = np.argmin(sdf, axis=1)
        rows_n = np.arange(len(part))
        res = sdf[rows_n, part] + self.settings.boundary_inset_px
        cam = obs.camera
        t = t_all[rows_n, part]
        diff = obs.points - foot_all[rows_n, part]
        normal = diff / np.maximum(np.sqrt(np.sum(diff * diff, axis=1)), 1e-9)[:, None]
        t1 = t[:, None, None]
        G = (1 - t1) * model.a_jac[cam, part] + t1 * model.b_jac[cam, part]  # (N, 2, P)
        dw = (1 - t)[:, None] * model.wa_jac[cam, part] + t[:, None] * model.wb_jac[cam, part]
        rows = -(normal[:, 0, None] * G[:, 0] + normal[:, 1, None] * G[:, 1]) - dw
        return res, rows, model

    # -- the fit --------------------------------------------------------------------------

    def _box(self) -> tuple[Array, Array]:
        lower = self.arm.lower_array[self.free].copy()
        upper = self.arm.upper_array[self.free].copy()
        if self.fixed_q1 is None:
            lower[0], upper[0] = -np.inf, np.inf  # q1 wraps
        if self.settings.estimate_offset:
            bound = self.settings.max_offset_px
            lower = np.concatenate([lower, np.full(4, -bound)])
            upper = np.concatenate([upper, np.full(4, bound)])
        return lower, upper

    def _fit(self, start: Array, obs: _Observations, prior: solver.Prior) -> _Fit:
        """The bounded Huber least-squares fit (:func:`~armvision.vision.solver.solve`)."""
        residuals = partial(self._residuals, obs=obs)
        return solver.solve(residuals, start, self._solver, self._bounds, prior)

    def _robust_fit(
        self, start: Array, obs_all: _Observations, prior: solver.Prior
    ) -> tuple[_Fit, Array]:
        """Fit on the points within each of ``outlier_gates_px`` of the model in turn.

        Returns the last fit and which of ``obs_all``'s points it used (N,) bool.
        """
        x = start
        fit: _Fit | None = None
        use = np.ones(len(obs_all.points), bool)
        for gate in self.settings.outlier_gates_px:
            uncut = ~self._cut_by_scene(obs_all, self._q_of(x))
            r = self._residuals(x, obs_all)[0]
            near = uncut & (np.abs(r) <= gate)
            if np.count_nonzero(near) < self.settings.min_points:
                break
            use = near
            fit = self._fit(x, obs_all.subset(use), prior)
            x = fit.x
        if fit is None:
            return self._fit_with_scene(start, obs_all, prior), use
        r = self._residuals(x, obs_all)[0]
        uncut = ~self._cut_by_scene(obs_all, self._q_of(x))
        return fit, uncut & (np.abs(r) <= self.settings.outlier_gates_px[-1])

    def _trimmed_score(self, params: Array, obs_all: _Observations, gate: float) -> float:
        """Mean of the squared residuals truncated at ``gate`` (px) over the uncut points."""
        uncut = ~self._cut_by_scene(obs_all, self._q_of(params))
        r = self._residuals(params, obs_all.subset(uncut))[0]
        return float(np.mean(np.minimum(r * r, gate * gate))) if r.size else np.inf

    def _fit_with_scene(self, start: Array, obs_all: _Observations, prior: solver.Prior) -> _Fit:
        """Fit, leaving out the points the scene cuts; redo once if the cut changes."""
        cut = self._cut_by_scene(obs_all, self._q_of(start))
        fit = self._fit(start, obs_all.subset(~cut), prior)
        cut_fit = self._cut_by_scene(obs_all, self._q_of(fit.x))
        if cut_fit is not cut and np.any(cut_fit != cut):
            fit = self._fit(fit.x, obs_all.subset(~cut_fit), prior)
        return fit

    # -- starts ---------------------------------------------------------------------------

    def _search(
        self, frames: tuple[DarkFrame, DarkFrame], obs: _Observations, offsets: Array
    ) -> list[Array]:
        """A few plausible q for the images, best first (see the module docstring, 5)."""
        cap = 12.0
        l1, l3, _ = self.arm.link_lengths
        # Stage 1: link 3 alone over a grid of (q2, q3), u3 = Rz(q1) (s3, -s2 c3, c2 c3).
        grid = np.linspace(-np.pi / 2, np.pi / 2, 25)
        a, b = (g.ravel() for g in np.meshgrid(grid, grid, indexing="ij"))
        q1_stage1 = 0.0 if self.fixed_q1 is None else self.fixed_q1
        c1, s1 = np.cos(q1_stage1), np.sin(q1_stage1)
        v = np.column_stack([np.sin(b), -np.sin(a) * np.cos(b), np.cos(a) * np.cos(b)])
        u3 = np.column_stack([c1 * v[:, 0] - s1 * v[:, 1], s1 * v[:, 0] + c1 * v[:, 1], v[:, 2]])
        t = np.array([0.3, 0.45, 0.6, 0.75, 0.9, 1.0])
        j2 = np.array([0.0, 0.0, l1])
        cost1 = self._inside_cost(frames, j2 + l3 * t[None, :, None] * u3[:, None, :], offsets, cap)
        order = np.argsort(cost1)
        if self.fixed_q1 is not None:
            # Every good (q2, q3): near |q3| = pi/2 many q2 give one link 3 but not one link 4.
            best = order[:60]
            triples = np.column_stack([np.full(len(best), self.fixed_q1), a[best], b[best]])
            base_cost = cost1[best]
        else:
            # A few distinct directions of link 3, each with its twist about itself (which
            # turns link 4's plane): (q1, q2, q3) from R3 = Rz(q1) Rx(q2) Ry(q3).
            chosen: list[int] = []
            for i in order:
                if all(np.linalg.norm(u3[i] - u3[k]) * l3 > 0.6 for k in chosen):
                    chosen.append(int(i))
                if len(chosen) == 6:
                    break
            twist = np.linspace(0.0, np.pi, 24, endpoint=False)  # the twin covers the rest
            triples = np.concatenate([_twisted(u3[i], twist) for i in chosen])
            base_cost = np.repeat(cost1[chosen], len(twist))
        # Stage 2: q4 for each; link 4 and the red sphere must lie on dark pixels too.
        q4 = np.linspace(-np.pi / 2, np.pi / 2, 37)
        qs = np.column_stack([np.repeat(triples, len(q4), axis=0), np.tile(q4, len(triples))])
        qs = self.arm.clip(qs)
        joints = kinematics.joint_positions(self.arm, qs)  # (M, 4, 3)
        s_link = np.array([0.15, 0.3, 0.45, 0.6, 0.75, 0.9, 1.0, 1.05])
        link4 = joints[:, 2, None] + s_link[None, :, None] * (joints[:, 3] - joints[:, 2])[:, None]
        cost_in = np.repeat(base_cost, len(q4)) + self._inside_cost(frames, link4, offsets, cap)
        best = np.argsort(cost_in)[:100]
        score = cost_in[best] + self._explain_cost(qs[best], obs, offsets, cap)
        starts: list[Array] = []
        for i in best[np.argsort(score)]:
            if all(np.abs(qs[i] - other).max() > 0.2 for other in starts):
                starts.append(qs[i])
            if len(starts) == 3:
                break
        return starts

    def _inside_cost(
        self, frames: tuple[DarkFrame, DarkFrame], samples_base: Array, offsets: Array, cap: float
    ) -> Array:
        """Mean squared distance (capped) of model points to the dark pixels, per row."""
        total = np.zeros(samples_base.shape[0])
        for c, frame in enumerate(frames):
            uv = cam_mod.project(self.cameras[c], samples_base + BASE_IN_WORLD) + offsets[c]
            dist = frame.lookup_distance(uv, cap)
            total += np.mean(dist.astype(float) ** 2, axis=-1)
        return total

    def _explain_cost(self, qs: Array, obs: _Observations, offsets: Array, cap: float) -> Array:
        """Mean squared distance (capped) of observed outline points to a coarse model.

        Spheres as circles of radius f r / z, links as capsules of half-width f r / z.
        """
        if len(obs.points) == 0:
            return np.zeros(len(qs))
        joints = kinematics.joint_positions(self.arm, qs) + BASE_IN_WORLD  # (M, 4, 3)
        spheres = kinematics.sphere_centres(self.arm, qs) + BASE_IN_WORLD
        keep = np.arange(0, len(obs.points), max(1, len(obs.points) // 120))
        total = np.zeros(len(qs))
        for c, cam in enumerate(self.cameras):
            pts = obs.points[keep][obs.camera[keep] == c]
            if len(pts) == 0:
                continue
            best = np.full((len(qs), len(pts)), np.inf)
            zs = cam_mod.depth(cam, spheres)
            uvs = cam_mod.project(cam, spheres) + offsets[c]
            for k in range(4):
                r = cam.f * self.radii[k] / zs[:, k]
                dist = np.linalg.norm(pts[None] - uvs[:, k, None], axis=-1) - r[:, None]
                best = np.minimum(best, np.abs(dist))
            uvj = cam_mod.project(cam, joints) + offsets[c]
            zj = cam_mod.depth(cam, joints)
            for (ia, ib), radius in zip(_LINK_ROWS, self.link_radius, strict=True):
                a, b = uvj[:, ia, None], uvj[:, ib, None]
                ab = b - a
                t = np.clip(
                    np.sum((pts[None] - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-9), 0, 1
                )
                foot = a + t[..., None] * ab
                depth = (1 - t) * zj[:, ia, None] + t * zj[:, ib, None]
                dist = np.linalg.norm(pts[None] - foot, axis=-1) - cam.f * radius / depth
                best = np.minimum(best, np.abs(dist))
            total += np.mean(np.minimum(best, cap) ** 2, axis=1)
        return total

    # -- public ---------------------------------------------------------------------------

    def frames(self, image1: Array, image2: Array) -> tuple[DarkFrame, DarkFrame]:
        """The two images classified (with the base's shaded side marked unknown).

        A blank image (one value everywhere: a camera that sent nothing) beside a real
        one stands for a view with nothing dark in it, so the other camera still counts;
        the estimate is flagged ``stale``. Two blank images are refused as
        :class:`DarkFrame` refuses them.
        """
        check_image(image1, "camera 1 image")
        check_image(image2, "camera 2 image")
        images = [image1, image2]
        blank = [timing.is_blank(image) for image in images]
        if not all(blank):
            images = [
                np.full_like(image, BLANK_STANDIN) if b else image
                for image, b in zip(images, blank, strict=True)
            ]
        return (
            DarkFrame(images[0], unknown=self._scene.unknown[0], thresholds=self.thresholds),
            DarkFrame(images[1], unknown=self._scene.unknown[1], thresholds=self.thresholds),
        )

    def estimate(
        self,
        image1: Array,
        image2: Array,
        prev: JointEstimate | None = None,
        *,
        stamps: tuple[float, float] | Array | None = None,
    ) -> JointEstimate:
        """Estimate q from camera 1 and camera 2 images (BGR uint8, 800 x 800).

        Parameters
        ----------
        image1, image2 : ndarray, shape (800, 800, 3), uint8
        prev : JointEstimate, optional
            The previous frame's estimate: the start of the fit, continuity for the twin
            and the weak spots, and the cameras' offset. Without it, a search.
        stamps : pair of float, s, optional
            When each image was taken; as :meth:`JointEstimator.estimate
            <armvision.vision.joints.JointEstimator.estimate>` (lag modelled with the
            tracked velocity, repeated, blank or not-advanced images flagged ``stale``).

        Raises
        ------
        NoRobotError
            Neither image shows the arm (link 1 is not dark in either view).
        InputError
            An image is not a BGR uint8 800 x 800 array, or is dark nearly everywhere.
        """
        return self.estimate_frames(self.frames(image1, image2), prev, stamps=stamps)

    def estimate_frames(
        self,
        frames: tuple[DarkFrame, DarkFrame],
        prev: JointEstimate | None = None,
        *,
        stamps: tuple[float, float] | Array | None = None,
    ) -> JointEstimate:
        """:meth:`estimate` on frames already classified."""
        when = timing.pair_timing(
            (frames[0].image, frames[1].image),
            stamps,
            prev,
            None if prev is None else prev.rate,
            self.time_settings,
        )
        shift, stale = when.shift, when.stale
        seen = [self._shows_arm(frame, c) for c, frame in enumerate(frames)]
        if not any(seen):
            raise NoRobotError(
                "no arm in the images: the black arm's fixed link is not dark in either "
                "camera (are these the coursework's camera images of the black arm?)"
            )
        obs = self._observations(frames, seen)
        if shift is not None:
            obs = _Observations(obs.points, obs.camera, obs.paths, obs.static_cut, shift)
        settings = self.settings
        prev_offsets = np.zeros((2, 2)) if prev is None else np.asarray(prev.offset_px, float)
        q_prior = np.zeros(4) if prev is None else np.asarray(prev.q, float)
        if self.fixed_q1 is not None:
            q_prior = q_prior.copy()
            q_prior[0] = self.fixed_q1
        sigma_q = (
            settings.prior_sigma_rad if prev is not None else settings.single_frame_prior_sigma_rad
        )
        sigma_offset = (
            settings.tracking_offset_sigma_px if prev is not None else settings.offset_sigma_px
        )
        prior_centre = self._params(q_prior, prev_offsets)
        sigma = np.concatenate(
            [np.full(self.n_q, sigma_q)]
            + ([np.full(4, sigma_offset)] if settings.estimate_offset else [])
        )
        prior = solver.Prior(prior_centre, sigma, self._angles)
        if len(obs.points) < settings.min_points:
            if prev is None:
                raise NoRobotError(
                    f"no arm outline in the images: only {len(obs.points)} boundary points "
                    "of the dark arm border the background (is the arm hidden?)"
                )
            # Nothing to fit: hold the previous estimate, and say so.
            held = np.zeros(4, bool)
            held[self.free] = True
            points = np.bincount(obs.camera, minlength=2)
            reasons = trust.flags(
                self.trust_settings,
                points_per_camera=points,
                residual_px=float("nan"),
                camera_residual_px=np.full(2, np.nan),
                offset_px=prev_offsets,
                held=held,
                sigma_m=float("inf"),
                stale=stale,
            )
            return JointEstimate(
                q=q_prior,
                ee_base=kinematics.fk(self.arm, q_prior),
                spheres_base=kinematics.sphere_centres(self.arm, q_prior),
                visible=self._visible(frames, self._model(prior_centre), seen),
                residual_px=float("nan"),
                offset_px=prev_offsets.copy(),
                held=held,
                step=np.zeros(4),
                flagged=bool(reasons),
                ee_sigma_m=float("inf"),
                flags=reasons,
                silhouette_points=points,
                stamps=when.times.stamps,
                rate=np.asarray(prev.rate, float),
                fingerprints=when.times.fingerprints,
                rate_frames=prev.rate_frames,
            )
        fits: list[_Fit] = []
        starts: list[Array] = []
        if prev is not None:
            start_q = np.asarray(prev.q, float) + np.asarray(prev.step, float)
            starts.append(self._params(start_q, prev_offsets))
            fits.append(self._fit_with_scene(starts[-1], obs, prior))
        searched = not fits or fits[0].rms_px > settings.good_fit_px
        if searched:
            for q0 in self._search(frames, obs, prev_offsets):
                if prev is not None and self.fixed_q1 is None:
                    q0 = min((q0, kinematics.twin(q0)), key=lambda c: joint_distance(c, q_prior))
                starts.append(self._params(q0, prev_offsets))
                fits.append(self._fit_with_scene(starts[-1], obs, prior))
        fit = min(fits, key=lambda f: f.cost)
        inlier = np.ones(len(obs.points), bool)
        gates = settings.outlier_gates_px
        if gates and np.max(np.abs(fit.residuals), initial=0.0) > gates[0]:
            # Dark pixels the arm does not explain: refit every start on the points near
            # the model, and keep the fit that explains the most of the outline.
            if not searched:
                for q0 in self._search(frames, obs, prev_offsets):
                    if self.fixed_q1 is None:
                        q0 = min(
                            (q0, kinematics.twin(q0)), key=lambda c: joint_distance(c, q_prior)
                        )
                    starts.append(self._params(q0, prev_offsets))
            # From the starts: the plain fits may have been pulled off by the outliers.
            robust = [self._robust_fit(x0, obs, prior) for x0 in starts]
            fit, inlier = min(robust, key=lambda r: self._trimmed_score(r[0].x, obs, gates[-1]))
        q = self._q_of(fit.x)
        if self.fixed_q1 is None:
            q = resolve_twin(q, None if prev is None else np.asarray(prev.q, float))
        step = np.zeros(4) if prev is None else q - np.asarray(prev.q, float)
        step[0] = kinematics.wrap_angle(step[0])
        offsets = self._offsets_of(fit.x).copy()
        held = self._held(fit.jacobian)
        ts = self.trust_settings
        # The twin sees the same images with the same end effector: sigma at the fit.
        ee_sigma = trust.ee_sigma(
            self.arm, self._q_of(fit.x), fit.jacobian, fit.residuals, ts, self.free
        )
        # Each camera's residuals at the fit, with the scene's cut there.
        uncut = ~self._cut_by_scene(obs, self._q_of(fit.x))
        kept = obs.subset(uncut & inlier)
        camera = kept.camera
        points = np.bincount(camera, minlength=2)
        per_camera = trust.camera_rms(self._residuals(fit.x, kept)[0], camera)
        all_points = np.bincount(obs.camera[uncut], minlength=2)
        outlier_fraction = 1.0 - points / np.maximum(all_points, 1)
        reasons = trust.flags(
            ts,
            points_per_camera=points,
            residual_px=fit.rms_px,
            camera_residual_px=per_camera,
            offset_px=offsets,
            held=held,
            sigma_m=ee_sigma,
            lever_m=trust.levers(self.arm, q),
            stale=stale,
            outlier_fraction=outlier_fraction,
        )
        rate, rate_frames = timing.next_rate(when, step, prev, self.time_settings)
        return JointEstimate(
            q=q,
            ee_base=kinematics.fk(self.arm, q),
            spheres_base=kinematics.sphere_centres(self.arm, q),
            visible=self._visible(frames, fit.extra, seen),
            residual_px=fit.rms_px,
            offset_px=offsets,
            held=held,
            step=step,
            flagged=bool(reasons),
            ee_sigma_m=ee_sigma,
            flags=reasons,
            camera_residual_px=per_camera,
            silhouette_points=points,
            stamps=when.times.stamps,
            rate=rate,
            fingerprints=when.times.fingerprints,
            rate_frames=rate_frames,
        )

    def _shows_arm(self, frame: DarkFrame, c: int) -> bool:
        """True when link 1, which never moves, is dark in this view (allowing an offset)."""
        if frame.empty:
            return False
        probe = self._scene.link1_probe[c]
        dark = frame.classes_at(probe) == DARK
        return bool(dark.mean() >= 0.5)

    def _observations(self, frames: tuple[DarkFrame, DarkFrame], seen: list[bool]) -> _Observations:
        """Silhouette points of both views, with the fixed parts' cuts by the base."""
        points, camera, paths, static_cut = [], [], [], []
        for c, frame in enumerate(frames):
            if not seen[c]:
                continue
            sil = frame.silhouette(max_points=self.settings.max_points)
            pts = sil.points[sil.silhouette]
            path = self._scene.paths(c, pts)
            cut = np.zeros(len(pts), bool)
            (u0, v0), (u1, v1) = self._scene.base_box[c]
            near_base = np.flatnonzero(
                (pts[:, 0] >= u0) & (pts[:, 0] <= u1) & (pts[:, 1] >= v0) & (pts[:, 1] <= v1)
            )
            if near_base.size:
                cut[near_base] = self._scene.near(path[near_base], *self._static_parts)
            points.append(pts)
            camera.append(np.full(len(pts), c))
            paths.append(path)
            static_cut.append(cut)
        return _Observations(
            np.concatenate(points),
            np.concatenate(camera),
            np.concatenate(paths),
            np.concatenate(static_cut),
        )

    def _visible(
        self,
        frames: tuple[DarkFrame, DarkFrame],
        model: _Model,
        seen: list[bool],
        samples: int = 24,
        min_samples: int = 3,
    ) -> Array:
        """Each sphere's visibility per camera, (4, 2) bool, as the fitted model says.

        A sphere counts as seen in a view when at least ``min_samples`` of ``samples``
        points on its predicted outline lie on the observed outline: not inside another
        part of the model, dark just inside and background just outside.
        """
        angle = np.linspace(0, 2 * np.pi, samples, endpoint=False)
        ring = np.column_stack([np.cos(angle), np.sin(angle)])
        visible = np.zeros((4, 2), bool)
        for c, frame in enumerate(frames):
            if not seen[c]:
                continue
            centre, radius = model.a[c, :4], model.wa[c, :4]  # (4, 2), (4,)
            outline = (centre[:, None] + radius[:, None, None] * ring).reshape(-1, 2)
            sdf = self._distances(model, outline, np.full(len(outline), c))[0]
            sdf = sdf.reshape(4, samples, 7)
            sdf[np.arange(4), :, np.arange(4)] = np.inf  # a sphere does not hide itself
            exposed = sdf.min(axis=2) > 1.0
            inner = centre[:, None] + (radius[:, None, None] - 1.5) * ring
            outer = centre[:, None] + (radius[:, None, None] + 2.0) * ring
            classes = frame.classes_at(np.concatenate([inner, outer]).reshape(-1, 2))
            inside = (classes[: 4 * samples] == DARK).reshape(4, samples)
            outside = (classes[4 * samples :] == BACKGROUND).reshape(4, samples)
            visible[:, c] = np.count_nonzero(exposed & inside & outside, axis=1) >= min_samples
        return visible

    def _held(self, jacobian: Array) -> Array:
        """Joints the images leave (nearly) undetermined this frame (see JointEstimator)."""
        held = np.zeros(4, bool)
        sigma = solver.parameter_sigmas(jacobian)
        if sigma is None:
            held[self.free] = True
        else:
            held[self.free] = ~(sigma[: self.n_q] <= self.settings.held_sigma_rad)
        return held


def _twisted(z3: Array, twist: Array) -> Array:
    """(q1, q2, q3), (T, 3), with R3 z = ``z3`` (a unit vector, z3_z >= 0) at each twist.

    The twist turns R3's x axis about z3; from R3 = Rz(q1) Rx(q2) Ry(q3), whose columns
    are x3 = (c1 c3 - s1 s2 s3, ..., -c2 s3), y3 = (-s1 c2, c1 c2, s2), z3 = (..., c2 c3):
    q2 = asin(y3_z), q1 = atan2(-y3_x, y3_y), q3 = atan2(-x3_z, z3_z).
    """
    helper = np.array([1.0, 0.0, 0.0]) if abs(z3[2]) > 0.9 else np.array([0.0, 0.0, 1.0])
    e1 = np.cross(helper, z3)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(z3, e1)
    x3 = np.cos(twist)[:, None] * e1 + np.sin(twist)[:, None] * e2
    y3 = np.cross(z3, x3)
    q2 = np.arcsin(np.clip(y3[:, 2], -1.0, 1.0))
    q1 = np.arctan2(-y3[:, 0], y3[:, 1])
    q3 = np.arctan2(-x3[:, 2], np.full(len(twist), z3[2]))
    return np.column_stack([q1, q2, q3])
