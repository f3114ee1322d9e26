"""Joint angles of the all-black arm from the two camera images (task 4.3).

Every sphere and link is black, so colour masks merge the arm into one dark shape and
the spheres differ only in size and place. Rather than find and label circles, the
estimator fits the whole arm's outline:

1. **Dark front end** (:mod:`armvision.vision.dark`): the dark region's boundary pixels
   in each view, keeping only those next to the background (sky, ground, base), so a
   target in front of the arm or the image edge does not pull the fit. A pixelated
   view's are read at their ramps' half levels and moved to where the scene's outline
   was (:meth:`~armvision.vision.dark.DarkFrame.pixelated_points`); its estimate is
   flagged ``soft``.
2. **Silhouette model**: the arm at q, seen by a calibrated pinhole camera, is the union
   of its spheres' images (perspective ellipses, as circles of the ellipse's area centred
   on the ellipse's centre, :func:`armvision.camera.sphere_image`) and its links' images
   (a band along the projected axis whose half-width at each end is the exact one, from
   the two planes through the optical centre that touch the cylinder; the band's round
   ends lie inside the spheres). The signed distance of a pixel to that union is the
   smallest of its signed distances to the parts; a boundary pixel of the observed shape
   should be at distance zero (minus the half pixel its centre lies inside the outline).
   Self-occlusion needs no special case: a union of black parts is what the camera sees
   (:mod:`armvision.vision.black_model`).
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
   the best few are refined by the fit (:mod:`armvision.vision.black_search`).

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

from armvision import kinematics
from armvision.camera import CAMERAS, Camera
from armvision.io import check_image
from armvision.robot import BASE_IN_WORLD, Arm, make_arm
from armvision.vision import solver, timing, trust
from armvision.vision.black_model import BlackArmModel, ModelImage, Observations
from armvision.vision.black_scene import BlackScene
from armvision.vision.black_search import search_starts
from armvision.vision.dark import DARK, DARK_THRESHOLDS, DarkFrame, DarkThresholds
from armvision.vision.estimates import JointEstimate, NoRobotError
from armvision.vision.fitting import joint_distance, resolve_twin

Array = np.ndarray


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


#: A converged fit: the parameters (``x``), cost, image residuals and the model there
#: (``extra``).
_Fit = solver.Solution[ModelImage]


#: What a blank camera image is classified as (the sky's grey: nothing dark in it).
BLANK_STANDIN = 178


class BlackJointEstimator(BlackArmModel):
    """Estimates q of the black arm from the two coursework cameras.

    A :class:`~armvision.vision.black_model.BlackArmModel` (the silhouette model, its
    residuals, which spheres it shows) that fits itself to the images: the scene's cuts,
    the fit and its refits, the starts, and the estimate's flags.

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
        super().__init__(
            make_arm("black") if arm is None else arm,
            cameras,
            fixed_q1=fixed_q1,
            estimate_offset=settings.estimate_offset,
            boundary_inset_px=settings.boundary_inset_px,
        )
        self.settings = settings
        self.thresholds = thresholds
        self.trust_settings = trust_settings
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

    def _cut_by_scene(self, obs: Observations, q: Array) -> Array:
        """Which observed points lie on a cut by the ground or base, for the arm at q.

        See :meth:`BlackScene.cut`; the moving parts are the blue, green and red spheres
        and links 3 and 4.
        """
        P = self._chain(q)[0] + BASE_IN_WORLD
        ends, radius = self._capsules(P, (1, 2, 3, 5, 6))
        return self._scene.cut(obs.points, obs.camera, obs.paths, obs.static_cut, ends, radius)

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

    def _fit(self, start: Array, obs: Observations, prior: solver.Prior) -> _Fit:
        """The bounded Huber least-squares fit (:func:`~armvision.vision.solver.solve`)."""
        residuals = partial(self._residuals, obs=obs)
        return solver.solve(residuals, start, self._solver, self._bounds, prior)

    def _robust_fit(
        self, start: Array, obs_all: Observations, prior: solver.Prior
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

    def _trimmed_score(self, params: Array, obs_all: Observations, gate: float) -> float:
        """Mean of the squared residuals truncated at ``gate`` (px) over the uncut points."""
        uncut = ~self._cut_by_scene(obs_all, self._q_of(params))
        r = self._residuals(params, obs_all.subset(uncut))[0]
        return float(np.mean(np.minimum(r * r, gate * gate))) if r.size else np.inf

    def _fit_with_scene(self, start: Array, obs_all: Observations, prior: solver.Prior) -> _Fit:
        """Fit, leaving out the points the scene cuts; redo once if the cut changes."""
        cut = self._cut_by_scene(obs_all, self._q_of(start))
        fit = self._fit(start, obs_all.subset(~cut), prior)
        cut_fit = self._cut_by_scene(obs_all, self._q_of(fit.x))
        if cut_fit is not cut and np.any(cut_fit != cut):
            fit = self._fit(fit.x, obs_all.subset(~cut_fit), prior)
        return fit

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
            obs = Observations(obs.points, obs.camera, obs.paths, obs.static_cut, shift)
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
            for q0 in search_starts(self, frames, obs, prev_offsets):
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
                for q0 in search_starts(self, frames, obs, prev_offsets):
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
            # A pixelated view, read at the half level: its outline is placed within a
            # cell, and the sigma does not know by how much (2-sigma coverage 75-95 %).
            soft=any(frame.grid is not None for frame in frames),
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

    def _observations(self, frames: tuple[DarkFrame, DarkFrame], seen: list[bool]) -> Observations:
        """Silhouette points of both views, with the fixed parts' cuts by the base."""
        points, camera, paths, static_cut = [], [], [], []
        for c, frame in enumerate(frames):
            if not seen[c]:
                continue
            sil = frame.silhouette(max_points=self.settings.max_points)
            pts = sil.points[sil.silhouette]
            if frame.grid is not None:
                # A pixelated view: each point where the scene's outline was (read at its
                # ramp's half level; the blocks show their cells up to a pixel off).
                pts = frame.pixelated_points(pts, sil.normals[sil.silhouette])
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
        return Observations(
            np.concatenate(points),
            np.concatenate(camera),
            np.concatenate(paths),
            np.concatenate(static_cut),
        )

    def _held(self, jacobian: Array) -> Array:
        """Joints the images leave (nearly) undetermined this frame (see JointEstimator)."""
        held = np.zeros(4, bool)
        sigma = solver.parameter_sigmas(jacobian)
        if sigma is None:
            held[self.free] = True
        else:
            held[self.free] = ~(sigma[: self.n_q] <= self.settings.held_sigma_rad)
        return held
