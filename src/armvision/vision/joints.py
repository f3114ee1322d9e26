"""Joint angles of the colour arm from the two camera images (tasks 2.1, 3.1, 4.1).

The method, in four steps:

1. **Colour front end** (:mod:`armvision.vision.segment`): hue classes, and for each
   sphere in each view the boundary pixels that lie on its true silhouette (next to the
   background), so links, other spheres, the targets and the image edge that hide part of
   a sphere do not pull its estimate. In a blurred, JPEG or pixelated frame each of
   those points is moved onto its edge's ramp, where the ramp crosses its half level
   (:mod:`armvision.vision.soft_edges`), and of a moving sphere's blobs only those the
   two views triangulate consistently are kept (JPEG turns parts of the orange targets
   red).
2. **Calibration offset**: the yellow sphere never moves, so the shift between where the
   camera model puts it and where it is seen is a measured image offset of the robot in
   that camera (SPEC section 2: about 3.4 px in the original frames); every robot
   observation is corrected by it. In a soft frame with narrow edges the offsets are
   refitted with q from every sphere's points (the yellow arc alone is short).
3. **Start**: the three moving spheres are triangulated (pinhole geometry of
   :mod:`armvision.camera`, not an orthographic merge) and inverted in closed form with
   the sphere offsets of SPEC section 1 modelled, so sphere centres are never taken for
   joints. Without them (a sphere hidden in one view), the previous estimate or a few
   fixed starts are used.
4. **Model fit**: the q that best explains every silhouette point of every visible
   sphere in both views: the residual of a point is its distance to the predicted image
   circle of its sphere (centre and radius from the perspective model). Gauss-Newton
   with Levenberg damping, a Huber loss and joint limits; a weak prior toward the
   previous estimate carries what the images do not determine (q2 near |q3| = pi/2,
   q1 with the arm upright). The twin (q1 +- pi, -q2, -q3, -q4) explains the images
   equally well: the one nearer the previous estimate wins, or without one, |q1| <= pi/2.

Steps 1 and 2 live in :mod:`~armvision.vision.joints_observations`, step 3 in
:mod:`~armvision.vision.joints_start`; the fit, its trust and the estimator are here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from armvision import kinematics
from armvision.camera import CAMERAS, Camera, CameraStack
from armvision.robot import BASE_IN_WORLD, Arm, make_arm
from armvision.vision import solver, timing, trust
from armvision.vision.estimates import JointEstimate, NoRobotError
from armvision.vision.fitting import fit_circle, joint_distance, resolve_twin
from armvision.vision.joints_observations import Observations, SphereViews, fit_circle_shift
from armvision.vision.joints_start import FALLBACK_STARTS, MOVING, closed_form, inverse_kinematics
from armvision.vision.segment import ColourFrame

__all__ = [
    "MOVING",
    "FitSettings",
    "JointEstimate",
    "JointEstimator",
    "NoRobotError",
    "fit_circle",
    "fit_circle_shift",
    "inverse_kinematics",
]

Array = np.ndarray

#: Only q1 wraps: its prior difference is an angle, its range unbounded.
_ANGLES = np.array([True, False, False, False])


@dataclass(frozen=True)
class FitSettings:
    """Settings of the model fit.

    Attributes
    ----------
    huber_px : float
        Residuals beyond this (px) count linearly, not quadratically.
    prior_sigma_rad : float
        Strength of the continuity prior: a joint this far from the previous estimate
        costs as much as a 1 px residual. Strong enough to hold a joint the images do
        not see (q1 with the arm upright), far weaker than the images where they see it.
        It is the growth per frame: a joint's prior is the previous fit's uncertainty of
        it (its ``q_sigma_rad``: images and prior) widened by this, in quadrature, up to
        ``single_frame_prior_sigma_rad``. A joint the images saw well stays tied at
        about this; one they did not see is held only as firmly as its last guess
        deserves, so the images take it as soon as they see it. From the upright start
        of task 2.1 under ImageNet-C's pixelation 3, q1 first guessed near 1 rad and held
        at 0.1 rad took 8 frames to come back, q2 and q3 sharing the tilt (q3 0.054 rad
        off). A frame after one that held a joint is also fitted from the closed form,
        the lower cost winning (:meth:`JointEstimator._best_fit`): from a singular start
        the loosely tied joint can slide into another basin.
    single_frame_prior_sigma_rad : float
        The same without a previous estimate, toward the zero pose: only a tie-break.
    max_iterations : int
    step_tolerance_rad : float
        Stop when the largest joint step is below this.
    boundary_inset_px : float
        Boundary pixel centres lie this far inside a sphere's true image circle.
    min_silhouette_points : int
        A sphere view with fewer silhouette points than this is not used in the fit.
    min_area_px : int
        A sphere with fewer pixels than this in a view counts as not visible there.
    good_fit_px : float
        A fit whose RMS residual is below this is accepted without trying other starts.
    held_sigma_rad : float
        A joint whose image-only uncertainty exceeds this is reported as held.
    ground_margin_m : float
        Spheres whose bottom comes this close to the ground are checked for the part the
        ground hides.
    noisy_offset_band_px : float
        In a denoised or level-stretched frame (:mod:`armvision.vision.condition`: its
        ``Conditioning.changed``) only yellow points within this of the nominal outline
        measure the offset, px: twice the largest offset the estimate trusts
        (``max_offset_px`` of the colour trust), so nothing trusted is cut, while what
        noise leaves yellow on the ground and the targets (100-200 px away, measured) is,
        and what a stretched low contrast labels yellow beside the links (60-120 px).
    noisy_min_blob : float
        In a denoised frame, a colour's blobs under this share of its largest are no
        part of its sphere (what the median filter leaves of the noise).
    refit_max_sigma_px : float
        In a refined soft frame (:mod:`armvision.vision.soft_edges`) whose edges are at
        most this wide (``edge_sigma``, px; every refined frame's), the cameras' image
        offsets are refitted with q from the yellow and the moving spheres' points
        together (:meth:`JointEstimator._offset_corrections`): JPEG's yellow arc, short
        and ringing beside link 1, leaves the offset 0.3-1 px off alone (JPEG quality
        18, 20 poses: EE median 34 mm from the labels, 11.5 mm refined and refitted). A
        wider blur biases the moving spheres' outlines beside the links (up to 1 px
        within two sigma) more than the yellow's (defocus severity 3: EE p95 19.5 mm
        with the yellow's offset, 30.7 refitted).
    refit_noise : float
        In a denoised frame whose residual noise (``Conditioning.residual_noise`` of
        :mod:`armvision.vision.condition`, grey levels) is above this, the offsets are
        refitted with q too: the median filter leaves Gaussian and shot noise's 2-4
        grey levels, and the short yellow arc's offset scatters 0.5-1 px (Gaussian noise
        severity 1, the benchmark's 6 poses: EE median / p95 10.1 / 34 -> 8.7 / 15.7
        mm); impulse noise's denoised frames (0.07 left) keep the yellow's offset.
    offset_prior_px : float
        The refit's weak tie of each offset correction to 0, px (1 px of residual at
        this far).
    refit_min_streak : float
        A frame blurred wider than ``refit_max_sigma_px`` has its offsets refitted too
        when its blur is a streak: :func:`~armvision.vision.soft_edges.streak` above this
        (motion blur 0.2-0.5, defocus under 0.1, JPEG and pixelation under 0.2, measured
        at severities 1 to 3 over 10 poses). A one-sided streak's ramps place the yellow's
        short arc and the small moving spheres differently (the moving spheres' centres
        0.2-0.3 px off the yellow's offset along the streak: motion blur severity 3, 20
        poses, EE median / p95 14.2 / 27.2 -> 11.6 / 19.5 mm refitted); a defocus's do not
        (refitted, its curvature on ``edge_sigma``: 8.4 / 18.2 -> 10.8 / 21.9 mm).
    soft_curvature : float
        In a soft image (:attr:`~armvision.vision.segment.ColourFrame.soft`) a blurred
        disc's half level lies about ``soft_curvature sigma^2 / radius`` inside its edge
        (a Gaussian blur's 1/2; sigma the frame's measured ``edge_sigma``): the inset
        grows by that.
    block_unwarp : bool
        A pixelated frame's refined outlines (its block grid read,
        :meth:`~armvision.vision.segment.ColourFrame.block_grid`) are moved block by
        block to where the scene's edges would be, the whole-image shift with them
        (:meth:`~armvision.vision.block_grid.BlockGrid.unwarp`).
    """

    huber_px: float = 1.0
    prior_sigma_rad: float = 0.1
    single_frame_prior_sigma_rad: float = 1.0
    max_iterations: int = 20
    step_tolerance_rad: float = 1e-5
    boundary_inset_px: float = 0.5
    min_silhouette_points: int = 4
    min_area_px: int = 6
    good_fit_px: float = 1.5
    held_sigma_rad: float = 0.05
    ground_margin_m: float = 0.4
    noisy_offset_band_px: float = 10.0
    noisy_min_blob: float = 0.3
    soft_curvature: float = 0.5
    refit_max_sigma_px: float = 2.0
    refit_noise: float = 1.0
    offset_prior_px: float = 100.0
    refit_min_streak: float = 0.15
    block_unwarp: bool = True


#: A converged fit: q (``x``), its cost, the image residuals (px) and Jacobian there.
_Fit = solver.Solution[None]


class JointEstimator:
    """Estimates q of the colour arm from the two coursework cameras.

    Parameters
    ----------
    arm : Arm
        The colour variant.
    cameras : tuple of Camera
        Nominal camera models (camera 1, camera 2).
    settings : FitSettings
    fixed_q1 : float or None, rad
        Hold q1 at this angle (task 2.1 has q1 = 0) and fit q2..q4 alone; the twin,
        which needs q1 + pi, is then not considered. None: estimate q1.
    trust_settings : TrustSettings
        Thresholds of the estimate's flags and its sigma's noise model.
    time_settings : TimeSettings
        How stamps and the tracked velocity are used (:mod:`armvision.vision.timing`).

    Examples
    --------
    >>> from armvision.sim.snapshot import snapshot   # any two BGR (800, 800, 3) images
    >>> image1, image2 = snapshot([0.0, 0.5, -0.3, 0.4]).images
    >>> estimate = JointEstimator().estimate(image1, image2)
    >>> bool(np.allclose(estimate.q, [0.0, 0.5, -0.3, 0.4], atol=0.03))
    True
    >>> estimate.visible.shape, bool(estimate.visible.all())  # (sphere, camera): all seen
    ((4, 2), True)
    """

    def __init__(
        self,
        arm: Arm | None = None,
        cameras: tuple[Camera, ...] = CAMERAS,
        settings: FitSettings = FitSettings(),
        *,
        fixed_q1: float | None = None,
        trust_settings: trust.TrustSettings = trust.COLOUR_TRUST,
        time_settings: timing.TimeSettings = timing.TIME,
    ) -> None:
        self.time_settings = time_settings
        if fixed_q1 is not None and not np.isfinite(fixed_q1):
            raise ValueError(f"fixed_q1 must be finite or None, got {fixed_q1}")
        self.fixed_q1 = (
            None if fixed_q1 is None else float(kinematics.wrap_angle(np.array(fixed_q1)))
        )
        self.arm = make_arm("colour") if arm is None else arm
        self.cameras = cameras
        self.settings = settings
        self.trust_settings = trust_settings
        self._views = SphereViews(self.arm, cameras, settings)
        self.radii = self._views.radii
        self._stack = CameraStack.of(cameras)
        self._solver = solver.SolverSettings(
            huber_px=settings.huber_px,
            max_iterations=settings.max_iterations,
            step_tolerance=settings.step_tolerance_rad,
        )
        lower, upper = self.arm.lower_array.copy(), self.arm.upper_array.copy()
        lower[0], upper[0] = -np.inf, np.inf  # q1 wraps
        if self.fixed_q1 is not None:
            lower[0] = upper[0] = self.fixed_q1  # held: an active bound from the start
        self._bounds = (lower, upper)

    # -- observations ---------------------------------------------------------------------

    def silhouettes(
        self, frames: tuple[ColourFrame, ColourFrame], q: Array
    ) -> tuple[Array, Array, Array]:
        """Every sphere's silhouette points in both views, with no offset correction.

        What the camera calibration fits (:mod:`armvision.vision.calibration`): the
        moving spheres' points as the fit uses them (the part the ground hides, judged at
        ``q``, left out) and the fixed yellow sphere's where the base and link 1 never
        hide it (judged with this estimator's cameras).

        Parameters
        ----------
        frames : (ColourFrame, ColourFrame)
        q : ndarray, shape (4,), rad
            The pose the ground's occlusion is judged at.

        Returns
        -------
        points : ndarray, shape (N, 2), px
        camera : ndarray, shape (N,), int
            0 or 1.
        sphere : ndarray, shape (N,), int
            Index into SPHERES (0 is the yellow sphere).
        """
        centres = kinematics.sphere_jacobians(self.arm, np.asarray(q, dtype=float))[0]
        obs, _ = self._views.observations(frames, [np.zeros(2), np.zeros(2)], centres)
        points, camera, sphere = [obs.points], [obs.camera], [obs.sphere]
        for c, frame in enumerate(frames):
            yellow = self._views.yellow_points(frame, c)
            if yellow is not None:
                points.append(yellow)
                camera.append(np.full(len(yellow), c))
                sphere.append(np.zeros(len(yellow), int))
        return np.concatenate(points), np.concatenate(camera), np.concatenate(sphere)

    # -- the fit --------------------------------------------------------------------------

    def _residuals(self, q: Array, obs: Observations) -> tuple[Array, Array, None]:
        """Image residuals (N,), px, and their Jacobian d r / d q (N, 4).

        A point's residual is its distance to its sphere's predicted image circle, less
        the circle's radius and the boundary inset. The Jacobian is the chain rule
        through :meth:`~armvision.camera.CameraStack.sphere_images`, approximate as
        that says: within 1e-2 of each column's largest entry of central differences
        (``tests/vision/test_jacobians.py``), which the Gauss-Newton steps do not feel.
        """
        if obs.shift is None:
            centres, jac = kinematics.sphere_jacobians(self.arm, q)
            uv, rho, duv_dp, drho_dp = self._stack.sphere_images(
                centres + BASE_IN_WORLD, self.radii
            )
            A = duv_dp @ jac[None]  # (2, 4, 2, 4)
            b = np.einsum("csj,sjk->csk", drho_dp, jac)  # (2, 4, 4)
        else:
            # Each camera's image at its own instant: q moved back by its shift.
            parts = []
            for c in range(2):
                centres, jac = kinematics.sphere_jacobians(self.arm, q - obs.shift[c])
                images = self._stack.sphere_images(centres + BASE_IN_WORLD, self.radii)
                uv_c, rho_c, duv_c, drho_c = (x[c] for x in images)
                parts.append((uv_c, rho_c, duv_c @ jac, np.einsum("sj,sjk->sk", drho_c, jac)))
            uv, rho, A, b = (np.stack([p[i] for p in parts]) for i in range(4))
        group = obs.group  # camera * 4 + sphere, per point
        d = obs.points - uv.reshape(-1, 2)[group]
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        radius = rho.reshape(-1)[group]
        inset = self.settings.boundary_inset_px
        if obs.curvature is not None:
            base = inset if obs.inset is None else obs.inset[obs.camera]
            inset = base + obs.curvature[obs.camera] / np.maximum(radius, 1.0)
        elif obs.inset is not None:
            inset = obs.inset[obs.camera]
        res = dist - (radius - inset)
        n = d / np.maximum(dist, 1e-9)[:, None]
        A = A.reshape(-1, 2, 4)
        rows = -(n[:, :1] * A[group, 0] + n[:, 1:] * A[group, 1] + b.reshape(-1, 4)[group])
        return res, rows, None

    def _fit(self, q0: Array, obs: Observations, prior: solver.Prior) -> _Fit:
        """The bounded Huber least-squares fit (:func:`~armvision.vision.solver.solve`)."""
        return solver.solve(
            partial(self._residuals, obs=obs), q0, self._solver, self._bounds, prior
        )

    # -- public ---------------------------------------------------------------------------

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
            The previous frame's estimate: continuity for the twin, the weak spots and
            any sphere hidden in both views. Without it, the zero pose is the prior.
        stamps : pair of float, s, optional
            When each image was taken (any common clock). With them and a tracked
            previous estimate, an older image is fitted at q moved back by its lag
            (:mod:`armvision.vision.timing`); a repeated, blank or not-advanced image
            flags the estimate ``stale`` (repeats are told by the images alone too).

        Raises
        ------
        NoRobotError
            Neither image shows any sphere of the arm.
        InputError
            An image is not an (800, 800, 3) uint8 array, or the stamps are not two
            finite numbers.
        """
        frames = (ColourFrame(image1), ColourFrame(image2))
        return self.estimate_frames(frames, prev, stamps=stamps)

    def estimate_frames(
        self,
        frames: tuple[ColourFrame, ColourFrame],
        prev: JointEstimate | None = None,
        *,
        stamps: tuple[float, float] | Array | None = None,
    ) -> JointEstimate:
        """:meth:`estimate` on frames already converted (shared with target detection)."""
        when = timing.pair_timing(
            (frames[0].image, frames[1].image),
            stamps,
            prev,
            None if prev is None else prev.rate,
            self.time_settings,
        )
        shift = when.shift
        offsets = []
        for i, frame in enumerate(frames):
            measured = self._views.offset(frame, i)
            if measured is None:
                measured = prev.offset_px[i] if prev is not None else np.zeros(2)
            offsets.append(measured)
        prior = self._prior(prev)
        centre = prior.centre
        prior_centres = kinematics.sphere_jacobians(self.arm, centre)[0]
        obs, visible = self._views.observations(frames, offsets, prior_centres, shift)
        if not visible.any():
            raise NoRobotError(
                "no arm in the images: none of the yellow, blue, green or red spheres is "
                "visible in either camera (are these the coursework's camera images?)"
            )
        joint: _Fit | None = None  # the fit with the offsets refitted, if they were
        if np.count_nonzero(obs.used) < 2:
            # Nothing to fit: hold the prior, and say so.
            q, residual, held = prior.centre.copy(), float("nan"), np.ones(4, bool)
            if self.fixed_q1 is not None:
                q[0] = self.fixed_q1
            fit = None
        else:
            start = None if prev is None else prev.q + prev.step
            fit = self._best_fit(
                obs, prior, start, wary=prev is not None and bool(np.any(prev.held))
            )
            fit_centres = kinematics.sphere_jacobians(self.arm, fit.x)[0]
            near_ground = self._views.near_ground
            ground = prior_centres  # where the ground's occlusion is judged
            if np.any(near_ground(fit_centres) & ~near_ground(prior_centres)):
                # The fit put a sphere near the ground the guess did not: redo the
                # ground's occlusion from the fit and refine.
                ground = fit_centres
                obs, visible = self._views.observations(frames, offsets, ground, shift)
                fit = self._fit(fit.x, obs, prior)
            refined = [
                frame.edge_sigma for frame in frames if self._views.soft_edges.refines(frame)
            ]
            noisy = any(
                f.conditioning.passes and f.conditioning.residual_noise > self.settings.refit_noise
                for f in frames
            )
            narrow = bool(refined) and max(refined) <= self.settings.refit_max_sigma_px
            if narrow or noisy or any(self._views.streaked(f) for f in frames):
                got = self._offset_corrections(fit.x, obs, frames, offsets, prior)
                jpeg = any(self._views.jpegged(f) for f in frames)
                if jpeg and got is not None:
                    got = self._best_offsets(got, obs, frames, offsets, prior, start)
                if got is not None:
                    moved, joint = got
                    offsets = [o + d for o, d in zip(offsets, moved, strict=True)]
                    obs, visible = self._views.observations(frames, offsets, ground, shift)
                    # A JPEG pair's basin is the refit's (:meth:`_best_offsets`).
                    fit = self._fit(joint.x[:4] if jpeg else fit.x, obs, prior)
            q, residual, held = fit.x, fit.rms_px, self._held(fit.jacobian)
        q_sigma = prior.sigma if fit is None else solver.posterior_sigmas(fit.jacobian, prior)
        if self.fixed_q1 is None:
            q = resolve_twin(q, None if prev is None else prev.q)
        step = np.zeros(4) if prev is None else q - prev.q
        step[0] = kinematics.wrap_angle(step[0])
        rate, rate_frames = timing.next_rate(when, step, prev, self.time_settings)
        ts = self.trust_settings
        points = np.bincount(obs.camera, minlength=2)
        if fit is None:
            sigma, per_camera, shifts = float("inf"), np.full(2, np.nan), None
        else:
            # The twin sees the same images with the same end effector: sigma at fit.x;
            # with the offsets refitted, from that fit's Jacobian (q and the offsets,
            # these nuisance parameters), so their uncertainty is in it.
            if joint is None:
                sigma = trust.ee_sigma(self.arm, fit.x, fit.jacobian, fit.residuals, ts)
            else:
                sigma = trust.ee_sigma(self.arm, fit.x, joint.jacobian, joint.residuals, ts)
            per_camera = trust.camera_rms(fit.residuals, obs.camera)
            shifts = trust.view_shifts(fit.residuals, self._normals(fit.x, obs), obs.group)
        reasons = trust.flags(
            ts,
            points_per_camera=points,
            residual_px=residual,
            camera_residual_px=per_camera,
            offset_px=np.array(offsets),
            held=held,
            sigma_m=sigma,
            lever_m=trust.levers(self.arm, q),
            view_shift_px=shifts,
            stale=when.stale,
            soft=any(frame.soft for frame in frames),
        )
        return JointEstimate(
            q=q,
            ee_base=kinematics.fk(self.arm, q),
            spheres_base=kinematics.sphere_jacobians(self.arm, q)[0],
            visible=visible,
            residual_px=residual,
            offset_px=np.array(offsets),
            held=held,
            step=step,
            flagged=bool(reasons),
            ee_sigma_m=sigma,
            flags=reasons,
            camera_residual_px=per_camera,
            silhouette_points=points,
            view_shift_px=float(shifts.max()) if shifts is not None and shifts.size else np.nan,
            stamps=when.times.stamps,
            rate=rate,
            fingerprints=when.times.fingerprints,
            rate_frames=rate_frames,
            q_sigma_rad=q_sigma,
        )

    def _prior(self, prev: JointEstimate | None) -> solver.Prior:
        """The fit's prior, toward ``prev.q`` (the zero pose without it).

        Each joint as firmly as the last fit knew it, widened by ``prior_sigma_rad``.
        """
        s = self.settings
        if prev is None:
            return solver.Prior(np.zeros(4), np.full(4, s.single_frame_prior_sigma_rad), _ANGLES)
        known = np.nan_to_num(np.asarray(prev.q_sigma_rad, float), nan=0.0)
        sigma = np.minimum(np.hypot(known, s.prior_sigma_rad), s.single_frame_prior_sigma_rad)
        return solver.Prior(prev.q, sigma, _ANGLES)

    def _offset_corrections(
        self,
        q0: Array,
        obs: Observations,
        frames: tuple[ColourFrame, ColourFrame],
        offsets: list[Array],
        prior: solver.Prior,
    ) -> tuple[list[Array], _Fit] | None:
        """Corrections (2 per camera, px) of the image offsets, fitted with q, and that fit.

        The fit's x is q and the corrections (8,), its Jacobian's columns likewise.

        The yellow sphere's points and every moving sphere's, the offsets free: what the
        yellow arc alone leaves loose (its visible arc is short, and beside link 1 a soft
        frame's outline is least certain) the moving spheres fix. None without yellow
        points in either camera.
        """
        yellow, camera = [], []
        for c, frame in enumerate(frames):
            points = self._views.yellow_points(frame, c)
            if points is not None:
                yellow.append(points - offsets[c])
                camera.append(np.full(len(points), c))
        if not yellow:
            return None
        y_points, y_camera = np.concatenate(yellow), np.concatenate(camera)
        centre = np.array([self._views._yellow[c][0] for c in range(2)])
        radius = np.array([float(self._views._yellow[c][1]) for c in range(2)])
        inset = np.array([self._views.inset(f) for f in frames])
        inset += np.array([self._views.curvature(f) for f in frames]) / radius
        y_target = (radius - inset)[y_camera]

        def residuals(x: Array) -> tuple[Array, Array, None]:
            q, d = x[:4], x[4:].reshape(2, 2)
            moved = replace(obs, points=obs.points - d[obs.camera])
            r, rows_q, _ = self._residuals(q, moved)
            n = self._normals(q, moved)
            rows_d = np.zeros((len(r), 4))
            for c in range(2):
                at = obs.camera == c
                rows_d[at, 2 * c : 2 * c + 2] = -n[at]
            dy = y_points - d[y_camera] - centre[y_camera]
            dist = np.sqrt(np.einsum("ij,ij->i", dy, dy))
            ny = dy / np.maximum(dist, 1e-9)[:, None]
            ry = dist - y_target
            rows_y = np.zeros((len(ry), 8))
            for c in range(2):
                at = y_camera == c
                rows_y[at, 4 + 2 * c : 6 + 2 * c] = -ny[at]
            return (
                np.concatenate([r, ry]),
                np.vstack([np.hstack([rows_q, rows_d]), rows_y]),
                None,
            )

        lower, upper = self._bounds
        # A camera without yellow points keeps its offset (the correction held at 0).
        seen = np.isin(np.arange(2), y_camera)
        free = np.repeat(np.where(seen, np.inf, 0.0), 2)
        bounds = (np.r_[lower, -free], np.r_[upper, free])
        wide = np.full(4, self.settings.offset_prior_px)
        joint_prior = solver.Prior(
            np.r_[prior.centre, np.zeros(4)],
            np.r_[prior.sigma, wide],
            np.r_[_ANGLES, np.zeros(4, bool)],
        )
        x0 = np.r_[q0, np.zeros(4)]
        got = solver.solve(residuals, x0, self._solver, bounds, joint_prior)
        d = got.x[4:].reshape(2, 2)
        return [d[0], d[1]], got

    def _best_offsets(
        self,
        got: tuple[list[Array], _Fit],
        obs: Observations,
        frames: tuple[ColourFrame, ColourFrame],
        offsets: list[Array],
        prior: solver.Prior,
        start: Array | None,
    ) -> tuple[list[Array], _Fit]:
        """A JPEG pair's offset corrections, the basin chosen after they are refitted.

        ``got`` is :meth:`_offset_corrections` from the first fit. JPEG's short, ringing
        yellow arc can put the offsets 1-3 px off, and then the first fit's lowest cost
        may be in another basin, which the refit from it keeps (task 2.1 under JPEG
        quality 15, frame 4: yellow offsets 1.8 and 3.0 px off, the first fit q2 / q4
        0.20 / -0.42 rad off, refitted 0.19 / -0.37 at 1.42 px; from the closed form's
        start 0.00 / 0.00 at 0.83 px). So the refit is also run from the fits of the
        other starts (the closed forms', the tracking start), and the lowest cost of
        the refits wins.
        """
        starts = [closed_form(self.arm, self.cameras, obs)]
        starts.append(closed_form(self.arm, self.cameras, obs, circles=False))
        if start is not None:
            starts.append(start)
        best = got
        for q0 in starts:
            if q0 is None:
                continue
            other = self._offset_corrections(
                self._fit(q0, obs, prior).x, obs, frames, offsets, prior
            )
            if other is not None and other[1].cost < best[1].cost:
                best = other
        return best

    def _normals(self, q: Array, obs: Observations) -> Array:
        """Unit vectors from each point's predicted circle centre to the point, (N, 2)."""
        if obs.shift is None:
            centres = kinematics.sphere_jacobians(self.arm, q)[0]
            uv = self._stack.sphere_images(centres + BASE_IN_WORLD, self.radii)[0]
        else:
            uv = np.stack(
                [
                    self._stack.sphere_images(
                        kinematics.sphere_jacobians(self.arm, q - obs.shift[c])[0] + BASE_IN_WORLD,
                        self.radii,
                    )[0][c]
                    for c in range(2)
                ]
            )
        d = obs.points - uv.reshape(-1, 2)[obs.group]
        return d / np.maximum(np.linalg.norm(d, axis=1), 1e-9)[:, None]

    def _best_fit(
        self, obs: Observations, prior: solver.Prior, start: Array | None, *, wary: bool = False
    ) -> _Fit:
        """The best of a few fits: lowest cost wins.

        From ``start`` (the previous estimate moved on by its last step) when tracking;
        from the closed form (or, failing that, fixed starts) otherwise, when tracking
        fits badly, or when ``wary`` (the last frame held a joint: its prior is loose).
        """
        good = self.settings.good_fit_px
        tracking = start is not None
        fits: list[_Fit] = []
        if start is not None:
            fits.append(self._fit(start, obs, prior))
            # A joint tied only loosely to the last frame (held there) lets a fit from a
            # singular start slide into another basin that still fits well enough (a
            # clean replay from upright: q1 0.49 rad off at 1.05 px, where the closed
            # form's start finds 0.28 px): then the closed form is tried too.
            if fits[-1].rms_px <= good and not wary:
                return fits[-1]
        # A soft frame's (JPEG, blur) few points of a small sphere on a short arc can put
        # its fitted circle off and the fit in another basin (JPEG quality 15, 20 poses:
        # q4 0.15 rad off at 0.75 px where the centroids' start finds 0.65 px): there the
        # blobs' centroids are a second start, and the lower cost wins.
        soft = obs.curvature is not None
        first = len(fits)  # the closed-form starts' fits follow
        starts = [closed_form(self.arm, self.cameras, obs)]
        if soft and starts[0] is not None:
            starts.append(closed_form(self.arm, self.cameras, obs, circles=False))
        for closed in starts:
            if closed is None:
                continue
            if tracking:
                closed = min(
                    (closed, kinematics.twin(closed)), key=lambda c: joint_distance(c, prior.centre)
                )
            fits.append(self._fit(closed, obs, prior))
        if any(f.rms_px <= good for f in fits[first:]):
            return min(fits, key=lambda fit: fit.cost)
        fits.extend(self._fit(start, obs, prior) for start in FALLBACK_STARTS)
        return min(fits, key=lambda fit: fit.cost)

    def _held(self, jacobian: Array) -> Array:
        """Joints the images leave (nearly) undetermined this frame.

        From the image-only Jacobian at the fit: a joint whose standard deviation, with
        1 px of noise per silhouette point, exceeds ``held_sigma_rad``.
        """
        sigma = solver.parameter_sigmas(jacobian)
        if sigma is None:
            return np.ones(4, bool)
        return ~(sigma <= self.settings.held_sigma_rad)
