"""The target sphere and the box in 3D from the two camera images (task 2.2).

Both objects are the same orange (SPEC section 3): colour finds them, shape tells them
apart. The method, in five steps:

1. **Front end** (:mod:`armvision.vision.segment`): the orange class's boundary pixels in
   each view and which of them lie next to the background. Only those are the objects'
   true silhouette; boundary beside a black link, a coloured sphere or the image edge may
   be where something hides them.
2. **The sphere in each view**: circles through triples of silhouette points along the
   contour (deterministic, no sampling); the ones most points agree with are refined and
   kept when their disc is not background inside (a box's corners lie on a circle too,
   but the disc round them is sky at its sides). Two circles, one per view, are the
   sphere when the triangulated sphere predicts both, centres and radii. The orange
   boundary outside the sphere's disc is the box's.
3. **Start in 3D**: that triangulated centre (pinhole geometry of :mod:`armvision.camera`)
   and the box's from its points' centroids; with one view, the ray at the distance the
   image size implies. With a previous estimate, its positions are tried first, and the
   images alone decide whether the fit from there explains them.
4. **Model fit**: the two centres that best explain every silhouette point of both
   views. What a camera sees is the union of the two objects' images (the same colour,
   so which is in front does not matter): a point's residual is its signed distance to
   the nearer of the sphere's image (the perspective ellipse of
   :func:`~armvision.camera.project_sphere`, as its area-equivalent circle) and the
   box's (the convex hull of its eight projected corners). Gauss-Newton with Levenberg
   damping and a Huber loss. Perspective is in the model, so no estimate is biased by a
   blob centre that is not the projection of the 3D centre.
5. **Checks and flags**: a fit that puts an object where a view shows background is
   rejected (an object seen in one view only slides along that view's ray to where the
   other view can hide it). An object is seen in a view when enough silhouette points
   sit on its predicted outline there; an object seen in neither view is not found
   (None), never a silent guess.

Harder cases (gated: a clean render never reaches them, its estimates are unchanged):

- **Orange that is neither target** (or a target cut off from its blob): when the fit
  over every orange point is not trusted, the blobs one by one
  (:class:`~armvision.vision.targets_crowded.BlobSearch`).
- **An object lost** though in view: a shape of the sky's grey over part of it, or a
  denoised target's shaded side, is background inside it. A second look for it with the
  background tests relaxed (:class:`~armvision.vision.targets_occluded.OccludedSearch`);
  what it finds is flagged. Last, an object seen in one view is put along that view's
  ray where the other view shows its outline (an orange bar cutting the sphere, a
  denoised sphere's cap: its image size alone puts it metres off). The blob-by-blob
  search's guesses get the same second look: an object it saw in one view only, and a
  box whose image centre lies inside the sphere's (fitted to the sphere's outline).
- **A blurred image** (soft edges): the probes inside a predicted object move in by two
  edge sigmas (a blur rounds the box's corners onto the sky).
- **A motion blur's streak** moves the whole image, targets included, by 2 to 11 px: it
  is measured on the fixed yellow sphere (its offset less the robot's own,
  ``robot_offset_px``) and the views fitted with it (:meth:`TargetDetector.blur_shifts`).
- **A blurred view's outline** (edges 1.3 px wide or more) is read at its ramps' half
  levels, and the sphere's remaining shrink (the blur's curvature) measured and taken
  out (:mod:`~armvision.vision.targets_soft`).
- **Pixelation** moves the whole image by up to half a pixel (where the down- and the
  up-sampler round) and warps it within its blocks: the grid read off the image
  (:mod:`~armvision.vision.block_grid`), the views fitted with its shift
  (:meth:`TargetDetector.block_shifts`) and their silhouette points moved block by
  block to where the scene's outline was (``block_unwarp``).

The targets carry no calibration offset (but for a blur's or pixelation's shift, above): only the
robot's spheres appear shifted in the original frames (SPEC section 2). The box's
axis-aligned edges fall on whole pixels (no anti-aliasing), so its centre is known to
about a quarter of a pixel per axis (about 1 cm), the sphere's to a few millimetres.

The seed team's method is :mod:`armvision.vision.baseline.targets`.

The steps live in modules beside this one: the per-view front end (steps 1-2) in
:mod:`~armvision.vision.targets_views`, the fresh starts (step 3) in
:mod:`~armvision.vision.targets_start`, the model and its fit (step 4) in
:mod:`~armvision.vision.targets_model`, the checks, sigmas and flags (step 5) in
:mod:`~armvision.vision.targets_checks`, the blob-by-blob search in
:mod:`~armvision.vision.targets_crowded`, the second look for a lost object in
:mod:`~armvision.vision.targets_occluded`, the settings in
:mod:`~armvision.vision.targets_settings`; tracking is here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from armvision.camera import CAMERAS, Camera, CameraStack
from armvision.io import check_image
from armvision.robot import BASE_IN_WORLD, make_arm
from armvision.target_shapes import TARGETS, TargetGeometry
from armvision.vision import targets_checks as checks
from armvision.vision import timing
from armvision.vision.estimates import TargetEstimate
from armvision.vision.fitting import fit_circle
from armvision.vision.joints import FitSettings
from armvision.vision.joints_observations import SphereViews
from armvision.vision.segment import ColourFrame
from armvision.vision.targets_crowded import BlobSearch
from armvision.vision.targets_model import BOX, SPHERE, Centres, Fit, ObjectImages, TargetModel
from armvision.vision.targets_occluded import OccludedSearch
from armvision.vision.targets_settings import TargetSettings
from armvision.vision.targets_soft import grown, sphere_shrink
from armvision.vision.targets_start import FreshStarts
from armvision.vision.targets_views import (
    View,
    circles_through,
    half_levels,
    view_of,
)

__all__ = [
    "BOX",
    "SPHERE",
    "TargetDetector",
    "TargetEstimate",
    "TargetSettings",
    "circles_through",
    "fit_circle",
]

Array = np.ndarray


def _one_view_flagged(estimate: TargetEstimate) -> TargetEstimate:
    """``estimate`` with an object found but seen in one view only flagged.

    Its distance from that camera rests on its image size, and a shape of the
    background's colour over part of it (which no view can tell from background) shrinks
    that image without a trace in its residual: a box under a sky-grey bar, 0.9 m off
    with a sigma of 22 mm, was the one such estimate left unflagged in 165 (the
    benchmark's every family and severity, two pose seeds).
    """
    sphere = estimate.target_base is not None and int(np.sum(estimate.target_seen)) < 2
    box = estimate.box_base is not None and int(np.sum(estimate.box_seen)) < 2
    if not (sphere and not estimate.target_flagged) and not (box and not estimate.box_flagged):
        return estimate
    return dataclasses.replace(
        estimate,
        target_flagged=estimate.target_flagged or sphere,
        box_flagged=estimate.box_flagged or box,
    )


def _both_trusted(estimate: TargetEstimate, settings: TargetSettings) -> bool:
    """Both objects seen in both views and the fit as good as an object's may be.

    (The flags aside: a soft image flags every estimate, a good one too.)
    """
    return (
        estimate.target_base is not None
        and estimate.box_base is not None
        and bool(estimate.target_seen.all())
        and bool(estimate.box_seen.all())
        and estimate.residual_px <= settings.max_object_residual_px
    )


def _inside(image: ObjectImages, k: int, uv: Array) -> Array:
    """(2,) bool: the points ``uv`` (2, 2), one per view, inside object ``k``'s image there."""
    if k == SPHERE:
        assert image.sphere is not None
        return np.hypot(*(uv - image.sphere.uv).T) <= image.sphere.rho
    assert image.box is not None
    return np.all(np.einsum("cej,cj->ce", image.box.normals, uv) <= image.box.offsets, axis=1)


def _better(new: TargetEstimate, old: TargetEstimate) -> bool:
    """``new`` finds more of the two objects than ``old``, or as many unflagged."""

    def score(e: TargetEstimate) -> tuple[int, int]:
        found = (e.target_base is not None) + (e.box_base is not None)
        trusted = (e.target_base is not None and not e.target_flagged) + (
            e.box_base is not None and not e.box_flagged
        )
        return found, trusted

    return score(new) > score(old)


@dataclass(frozen=True)
class _When:
    """One pair's timing (:func:`~armvision.vision.timing.pair_timing`), previous estimate."""

    pair: timing.PairTiming
    prev: TargetEstimate | None


class TargetDetector:
    """Finds the target sphere and the box in the two coursework cameras.

    Parameters
    ----------
    cameras : tuple of Camera
        Camera 1 and camera 2 (nominal models: the targets have no calibration offset).
    settings : TargetSettings
    geometry : TargetGeometry
        Sphere radius and box size.
    time_settings : TimeSettings
        How stamps and the tracked velocity are used (:mod:`armvision.vision.timing`).

    Examples
    --------
    >>> from armvision.sim.snapshot import snapshot   # any two BGR (800, 800, 3) images
    >>> shot = snapshot([0.0, 0.5, -0.3, 0.4], t=2.0)
    >>> estimate = TargetDetector().estimate(*shot.images)
    >>> error = np.linalg.norm(estimate.target_base - shot.truth.target_base)
    >>> bool(error < 0.02), estimate.target_seen.tolist()
    (True, [True, True])
    """

    def __init__(
        self,
        cameras: tuple[Camera, ...] = CAMERAS,
        settings: TargetSettings = TargetSettings(),
        geometry: TargetGeometry = TARGETS,
        time_settings: timing.TimeSettings = timing.TIME,
    ) -> None:
        self.time_settings = time_settings
        if len(cameras) != 2:
            raise ValueError(f"the detector needs two cameras, got {len(cameras)}")
        self.cameras = cameras
        self.settings = settings
        self.geometry = geometry
        self._stack = CameraStack.of(cameras)
        self._model = TargetModel(self._stack, settings, geometry)
        self._fresh = FreshStarts(cameras, self._stack, geometry, settings, self._model)
        self._blob_search = BlobSearch(self._fresh)
        self._occluded_search = OccludedSearch(self._fresh)
        self._yellow: SphereViews | None = None

    # -- public -----------------------------------------------------------------------------

    def estimate(
        self,
        image1: Array,
        image2: Array,
        prev: TargetEstimate | None = None,
        *,
        stamps: tuple[float, float] | Array | None = None,
    ) -> TargetEstimate:
        """Find both objects in camera 1 and camera 2 images (BGR uint8, 800 x 800).

        Parameters
        ----------
        image1, image2 : ndarray, shape (800, 800, 3), uint8
        prev : TargetEstimate, optional
            The previous frame's estimate: the fit starts from it (keeping its
            identities) and is taken when it explains the images; otherwise, and without
            it, a fresh search.
        stamps : pair of float, s, optional
            When each image was taken. With them and a tracked previous estimate, an
            older image is fitted with the objects moved back by their tracked velocity
            times its lag (:mod:`armvision.vision.timing`); a repeated, blank or
            not-advanced image makes the estimate ``stale``.

        Two identical images are not the two cameras' views: nothing is found in them.

        Raises
        ------
        InputError
            An image is not an (800, 800, 3) uint8 array.
        """
        check_image(image1, "camera 1 image")
        check_image(image2, "camera 2 image")
        frames = (ColourFrame(image1), ColourFrame(image2))
        return self.estimate_frames(frames, prev, stamps=stamps)

    def estimate_frames(
        self,
        frames: tuple[ColourFrame, ColourFrame],
        prev: TargetEstimate | None = None,
        *,
        stamps: tuple[float, float] | Array | None = None,
    ) -> TargetEstimate:
        """:meth:`estimate` on frames already converted (shared with the joint estimator)."""
        if len(frames) != 2:
            raise ValueError(f"estimate_frames needs two frames, got {len(frames)}")
        pair = timing.pair_timing(
            (frames[0].image, frames[1].image),
            stamps,
            prev,
            None if prev is None else prev.velocity_base,
            self.time_settings,
        )
        shift = None if pair.shift is None else pair.shift.reshape(2, 2, 3)
        when = _When(pair, prev)
        prints = pair.times.fingerprints
        if prints[0] == prints[1] and np.array_equal(frames[0].image, frames[1].image):
            # One image twice is not the two cameras' views: any sphere "seen" in both
            # would be triangulated from one view (metres off). Nothing is found.
            return self._timed(TargetEstimate.nothing(), when)
        # Soft colour edges (blur, JPEG, pixelation): a motion blur's streak shifts the
        # whole image, measured on the fixed yellow sphere (:meth:`blur_shifts`) and fitted
        # with; the robot's own offset in another world is a setting (and the shift a
        # hypothesis), so the estimate stays flagged.
        soft = any(frame.soft for frame in frames)
        shifts = self.blur_shifts(frames) if soft and self.settings.blur_shift else None
        # A pixelated view's shift is read off its block grid (:meth:`block_shifts`):
        # measured, not a hypothesis, and without the yellow sphere's uncertainty.
        blocks = self.block_shifts(frames) if soft and self.settings.block_shift else None
        grid = np.zeros(2, bool) if blocks is None else np.isfinite(blocks[:, 0])
        if blocks is not None:
            shifts = np.zeros((2, 2)) if shifts is None else shifts.copy()
            shifts[grid] = blocks[grid]
        if shifts is not None and np.any(shifts):
            # The shift is a hypothesis (JPEG's blocks move the yellow outline too): it is
            # taken when the edges are spread as only a blur spreads them, or else when
            # the targets' silhouettes fit better with it than without.
            moved = self._shifted(shifts)._find(frames, prev, shift, soft)
            found = moved.target_base is not None or moved.box_base is not None
            shifted = [c for c in range(2) if np.any(shifts[c])]
            if not all(grid[c] for c in shifted):
                moved = self._with_shift_sigma(moved, shifts)
            blurred = all(
                grid[c] or frames[c].edge_sigma >= self.settings.streak_sigma_px for c in shifted
            )
            if found and blurred:
                return self._timed(moved, when)
            plain = self._find(frames, prev, shift, soft)
            if found and not plain.residual_px <= moved.residual_px:
                return self._timed(moved, when)
            return self._timed(plain, when)
        return self._timed(self._find(frames, prev, shift, soft), when)

    def _find(
        self,
        frames: tuple[ColourFrame, ColourFrame],
        prev: TargetEstimate | None,
        shift: Array | None,
        soft: bool,
    ) -> TargetEstimate:
        """Both objects with this detector's cameras (no timing fields).

        The fit over every orange point, then, when that is not trusted, the blobs one
        by one.
        """
        best = self._search(frames, prev, shift, soft)
        if not _both_trusted(best, self.settings):
            # Orange that is neither target (or a target split off): the blobs one by one.
            crowded = self._crowded(frames, prev, shift, soft)
            if crowded is not None and _better(crowded, best):
                best = self._second_look(frames, crowded, prev, shift, soft)
        if best.target_base is None or best.box_base is None:
            # An object lost: a second look with the background tests relaxed.
            occluded = self._occluded(frames, best, prev, shift, soft)
            if occluded is not None and _better(occluded, best):
                best = occluded
        return _one_view_flagged(best)

    def blur_shifts(self, frames: tuple[ColourFrame, ColourFrame]) -> Array | None:
        """Each soft view's whole-image shift, px, (2, 2); None if neither is measured.

        A motion blur's one-sided streak moves everything it blurs (ImageNet-C's kernel:
        2 to 11 px by severity). The yellow sphere never moves: its image offset
        (:meth:`~armvision.vision.joints_observations.SphereViews.offset`, the colour
        joint estimator's) less the robot's own offset (``robot_offset_px``) is the
        shift the targets share. Sharp views, and views without the yellow sphere, get 0.
        """
        if self._yellow is None:
            self._yellow = SphereViews(make_arm("colour"), self.cameras, FitSettings())
        out = np.zeros((2, 2))
        measured = False
        for c, frame in enumerate(frames):
            if not frame.soft:
                continue
            offset = self._yellow.offset(frame, c)
            if offset is None:
                continue
            shift = offset - np.asarray(self.settings.robot_offset_px[c])
            if np.hypot(*shift) >= self.settings.min_blur_shift_px:
                out[c] = shift
                measured = True
        return out if measured else None

    def block_shifts(self, frames: tuple[ColourFrame, ColourFrame]) -> Array | None:
        """Each pixelated view's shift off its block grid, px, (2, 2); None if neither is.

        :attr:`~armvision.vision.block_grid.BlockGrid.shift` of the view's grid
        (:meth:`~armvision.vision.segment.ColourFrame.block_grid`): OpenCV's
        pixelation puts the image 0 to 1/3 px right of and below the scene, PIL's
        (ImageNet-C's) 0, or 1/2 px left and up for cells 5/2 px wide. Rows of views
        that are not pixelated (or not soft) are NaN.
        """
        out = np.full((2, 2), np.nan)
        for c, frame in enumerate(frames):
            grid = frame.block_grid()
            if grid is not None:
                out[c] = grid.shift
        return None if np.isnan(out).all() else out

    def _shifted(self, shifts: Array) -> TargetDetector:
        """The same detector with each camera's principal point moved by ``shifts`` (2, 2) px."""
        cameras = tuple(
            cam.shifted(float(du), float(dv))
            for cam, (du, dv) in zip(self.cameras, shifts, strict=True)
        )
        return TargetDetector(cameras, self.settings, self.geometry, self.time_settings)

    def _with_shift_sigma(self, estimate: TargetEstimate, shifts: Array) -> TargetEstimate:
        """``estimate`` with the measured shifts' uncertainty added to its sigmas.

        ``shift_sigma_px`` per axis in each view moves a triangulated centre by about
        sqrt(2.5) times that many pixels at its distance (two coordinates from one view
        each, the height from both).
        """
        sigma: list[float | None] = []
        for p, s in (
            (estimate.target_base, estimate.target_sigma_m),
            (estimate.box_base, estimate.box_sigma_m),
        ):
            if p is None or s is None or not np.isfinite(s):
                sigma.append(s)
                continue
            depth = self._stack.to_camera(p + BASE_IN_WORLD)[:, 2]
            add = (
                self.settings.shift_sigma_px * np.sqrt(2.5) * float(np.mean(depth / self._stack.f))
            )
            sigma.append(float(np.hypot(s, add)))
        return dataclasses.replace(estimate, target_sigma_m=sigma[0], box_sigma_m=sigma[1])

    def _search(
        self,
        frames: tuple[ColourFrame, ColourFrame],
        prev: TargetEstimate | None,
        shift: Array | None,
        soft: bool,
    ) -> TargetEstimate:
        """Both objects in the frames with this detector's cameras (no timing fields)."""
        views = [view_of(frame, self.settings) for frame in frames]
        if not any(len(v.points) for v in views):
            return TargetEstimate.nothing()
        points = np.concatenate([v.points for v in views])
        view = np.repeat([0, 1], [len(v.points) for v in views])
        fits: list[tuple[Fit, bool]] = []
        for start, tracked in self._all_starts(views, prev):
            fitted = self._model.fit(points, view, start, shift)
            fit = checks.checked(self._model, fitted, points, view, frames, shift)
            if fit is None:
                continue
            if checks.explains(fit, self.settings):
                fit, floor = self._unshrunk(fit, points, frames, shift)
                return self._result(fit, tracked=tracked, prev=prev, soft=soft, noise_px=floor)
            fits.append((fit, tracked))
        if not fits:
            return TargetEstimate.nothing()
        best, tracked = min(fits, key=lambda ft: ft[0].cost)
        best, floor = self._unshrunk(best, points, frames, shift)
        return self._result(best, tracked=tracked, prev=prev, soft=soft, noise_px=floor)

    def _unshrunk(
        self,
        fit: Fit,
        points: Array,
        frames: tuple[ColourFrame, ColourFrame],
        shift: Array | None,
    ) -> tuple[Fit, float | None]:
        """``fit`` redone with a blurred sphere's measured shrink taken out (soft views only).

        :mod:`~armvision.vision.targets_soft`: in the views read at their half levels, the
        sphere's points are moved out by how far inside its fitted image they lie, and the
        fit is redone from ``fit``; kept when the checks pass, else ``fit``. With it, the
        floor of the pixel noise for the sigmas (``soft_min_noise_px``; None: the usual
        ``min_noise_px``).
        """
        refined = np.array([half_levels(frame, self.settings) for frame in frames])
        if not refined.any():
            return fit, None
        floor = self.settings.soft_min_noise_px
        if fit.centres[SPHERE] is None:
            return fit, floor
        shrink = sphere_shrink(fit, points, refined, self.settings)
        if not np.any(shrink > 0):
            return fit, floor
        moved = grown(fit, points, shrink, self.settings)
        again = self._model.fit(moved, fit.view, fit.centres, shift)
        redone = checks.checked(self._model, again, moved, fit.view, frames, shift)
        return (fit if redone is None else redone), floor

    def _timed(self, estimate: TargetEstimate, when: _When) -> TargetEstimate:
        """``estimate`` with its stamps, tracked velocity, fingerprints and staleness."""
        pair, prev = when.pair, when.prev
        velocity, count = np.full(6, np.nan), 0
        both = estimate.target_base is not None and estimate.box_base is not None
        if both and prev is not None and prev.target_base is not None and prev.box_base is not None:
            velocity, count = timing.next_rate(
                pair, estimate.step_base.reshape(6), prev, self.time_settings
            )
        times = pair.times
        return dataclasses.replace(
            estimate,
            stamps=times.stamps,
            velocity_base=velocity.reshape(2, 3),
            rate_frames=count,
            fingerprints=times.fingerprints,
            stale=pair.stale,
        )

    # -- orange that is neither target ------------------------------------------------------

    def _crowded(
        self,
        frames: tuple[ColourFrame, ColourFrame],
        prev: TargetEstimate | None,
        shift: Array | None,
        soft: bool,
    ) -> TargetEstimate | None:
        """Both objects among the orange blobs one by one (:class:`BlobSearch`), or None."""
        fit = self._blob_search.fit(frames, shift)
        return None if fit is None else self._blob_result(fit, frames, prev, soft)

    def _blob_result(
        self,
        fit: Fit,
        frames: tuple[ColourFrame, ColourFrame],
        prev: TargetEstimate | None,
        soft: bool,
    ) -> TargetEstimate:
        """The estimate from a fit on the blobs' own points, flagged in a denoised image.

        A denoised image's blobs are cut unevenly by the noise filter (a target's shaded
        side drops out): their centres are off by more than the trimmed points'
        residuals say (sphere errors up to 50 mm with sigmas under 10, Gaussian noise
        1-2).
        """
        denoised = any(frame.conditioning.passes for frame in frames)
        return self._result(fit, tracked=False, prev=prev, soft=soft or denoised)

    def _second_look(
        self,
        frames: tuple[ColourFrame, ColourFrame],
        crowded: TargetEstimate,
        prev: TargetEstimate | None,
        shift: Array | None,
        soft: bool,
    ) -> TargetEstimate:
        """``crowded`` (the blobs one by one), or a second look for an object it only guessed.

        An object of the blob-by-blob search seen in one view only rests on its image
        size there (a denoised sphere's cap, a third too small, put it 17 m off), and a
        box whose image centre lies inside the sphere's in a view was fitted to the
        sphere's outline there (the box's own blob merged with an orange disc): each is
        looked for again as lost (:meth:`_occluded`). The look's estimate is taken when
        it sees that object in both views and, in each view that showed it (seen, and
        not inside the sphere), with its image centre inside the image it had there: the
        look places it along that view's ray, it does not swap it for other orange
        (orange bars seen in both views as a box, 6-12 m off, measured).
        """
        sphere, box = crowded.target_base, crowded.box_base
        if sphere is None and box is None:
            return crowded
        before = self._model.image(
            tuple(None if p is None else p + BASE_IN_WORLD for p in (sphere, box))  # type: ignore[arg-type]
        )
        shown = [crowded.target_seen.copy(), crowded.box_seen.copy()]
        drop = [sphere is not None and shown[SPHERE].sum() == 1, box is not None]
        drop[BOX] = drop[BOX] and shown[BOX].sum() == 1
        if before.sphere is not None and before.box is not None and not any(drop):
            inside = _inside(before, SPHERE, before.box.corners.mean(axis=1))
            shown[BOX] &= ~inside
            drop[BOX] = bool(inside.any())
        if not any(drop):
            return crowded
        kept = dataclasses.replace(
            crowded,
            target_base=None if drop[SPHERE] else sphere,
            box_base=None if drop[BOX] else box,
        )
        again = self._occluded(frames, kept, prev, shift, soft)
        if again is None or again.target_base is None or again.box_base is None:
            return crowded
        after = self._model.image(
            (again.target_base + BASE_IN_WORLD, again.box_base + BASE_IN_WORLD)
        )
        assert after.sphere is not None and after.box is not None
        centres = (after.sphere.uv, after.box.corners.mean(axis=1))
        seen = (again.target_seen, again.box_seen)
        for k in (SPHERE, BOX):
            if not drop[k]:
                continue
            if not seen[k].all() or not np.all(_inside(before, k, centres[k])[shown[k]]):
                return crowded
        return again

    def _occluded(
        self,
        frames: tuple[ColourFrame, ColourFrame],
        found: TargetEstimate,
        prev: TargetEstimate | None,
        shift: Array | None,
        soft: bool,
    ) -> TargetEstimate | None:
        """The objects ``found`` lacks, partly hidden by sky-coloured things, or None.

        :class:`~armvision.vision.targets_occluded.OccludedSearch`; an object it finds
        is flagged (how much of it is hidden is not known), the other as the fit says
        (both in a denoised image: :meth:`_blob_result`).
        """
        sphere, box = (
            None if p is None else p + BASE_IN_WORLD for p in (found.target_base, found.box_base)
        )
        fit = self._occluded_search.fit(frames, (sphere, box), shift)
        if fit is None:
            return None
        estimate = self._blob_result(fit, frames, prev, soft)
        return dataclasses.replace(
            estimate,
            target_flagged=estimate.target_flagged or found.target_base is None,
            box_flagged=estimate.box_flagged or found.box_base is None,
        )

    # -- starts -----------------------------------------------------------------------------

    def _all_starts(
        self, views: list[View], prev: TargetEstimate | None
    ) -> Iterator[tuple[Centres, bool]]:
        """The previous positions moved on by their steps (tracked), then fresh starts."""
        if prev is not None and (prev.target_base is not None or prev.box_base is not None):
            moved = [
                None if p is None else p + step + BASE_IN_WORLD
                for p, step in zip((prev.target_base, prev.box_base), prev.step_base, strict=True)
            ]
            yield (moved[0], moved[1]), True
        for start in self._fresh.starts(views):
            yield start, False

    # -- the estimate -----------------------------------------------------------------------

    def _result(
        self,
        fit: Fit,
        *,
        tracked: bool,
        prev: TargetEstimate | None,
        soft: bool = False,
        noise_px: float | None = None,
    ) -> TargetEstimate:
        """The estimate from a checked fit: what it sees, steps, sigmas and flags.

        ``noise_px``: the pixel noise's floor for the sigmas (None: ``min_noise_px``).
        """
        seen = checks.seen(fit, self.settings)
        base: list[Array | None] = []
        for k in (SPHERE, BOX):
            p = fit.centres[k]
            base.append(None if p is None or not seen[k].any() else p - BASE_IN_WORLD)
        found = [p is not None for p in base]
        step = np.zeros((2, 3))
        if prev is not None:
            for k, before in enumerate((prev.target_base, prev.box_base)):
                now = base[k]
                if now is not None and before is not None:
                    step[k] = now - before
        sigma, flagged = checks.trust(fit, seen, self.settings, noise_px)
        return TargetEstimate(
            target_base=base[SPHERE],
            box_base=base[BOX],
            target_seen=seen[SPHERE] & found[SPHERE],
            box_seen=seen[BOX] & found[BOX],
            residual_px=fit.rms_px,
            tracked=tracked,
            step_base=step,
            target_flagged=bool(flagged[SPHERE]) or not found[SPHERE] or soft,
            target_sigma_m=float(sigma[SPHERE]),
            box_flagged=bool(flagged[BOX]) or not found[BOX] or soft,
            box_sigma_m=float(sigma[BOX]),
        )
