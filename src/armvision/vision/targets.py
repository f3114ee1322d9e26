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

The targets carry no calibration offset: only the robot's spheres appear shifted in the
original frames (SPEC section 2). The box's axis-aligned edges fall on whole pixels
(no anti-aliasing), so its centre is known to about a quarter of a pixel per axis
(about 1 cm), the sphere's to a few millimetres.

The seed team's method is :mod:`armvision.vision.baseline.targets`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import cv2
import numpy as np

from armvision.camera import CAMERAS, Camera, CameraStack, back_project, triangulate
from armvision.io import check_image
from armvision.robot import BASE_IN_WORLD
from armvision.target_shapes import TARGETS, TargetGeometry
from armvision.vision import solver, timing
from armvision.vision.estimates import TargetEstimate
from armvision.vision.fitting import fit_circle
from armvision.vision.segment import Colour, ColourFrame

Array = np.ndarray
#: Starting positions of the sphere and the box (world frame); None: not in the model.
_Centres = tuple[Array | None, Array | None]

SPHERE, BOX = 0, 1
#: The eight corners of a box about its centre, in units of its half-size, (8, 3).
_CORNER_SIGNS = np.array(
    [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float
)
#: Unit directions of a ring of probes, (16, 2).
_RING = np.column_stack([np.cos(np.arange(16) * np.pi / 8), np.sin(np.arange(16) * np.pi / 8)])
#: Edges of a box silhouette, padded to this many (a hull of 8 corners has at most 8).
_MAX_EDGES = 8


@dataclass(frozen=True)
class TargetSettings:
    """Settings of the target detector.

    Attributes
    ----------
    outline_points : int or None
        Orange boundary points kept per view (evenly spaced; None keeps all).
    min_area_px : int
        Orange blobs smaller than this (px^2) are ignored.
    radius_px : tuple of float
        Image radii a sphere candidate may have, px (about 10.6 at 18 m).
    circle_tolerance_px : float
        A point within this of a candidate circle agrees with it.
    min_circle_points : int
        A circle needs at least this many agreeing silhouette points.
    triple_spacings : tuple of int
        Index steps along the contour between the three points of a trial circle.
    circle_candidates : int
        Distinct circles refined and checked per view, most agreed-with first.
    pair_tolerance_px : float
        Two circles (one per view) are one sphere when the triangulated sphere predicts
        both, centres and radii, within this (RMS, px).
    probe_fraction : float
        Probes inside a shape sit this fraction of the way from its centre to its outline.
    max_background_probes : int
        A shape with more of its probes (17 for a disc) on background than this is not
        there.
    boundary_inset_px : float
        Boundary pixel centres lie this far inside an object's true outline on average.
    huber_px : float
        Residuals beyond this (px) count linearly, not quadratically.
    max_iterations : int
    step_tolerance_m : float
        The fit stops when no centre moves more than this.
    seen_tolerance_px : float
        A silhouette point this close to an object's predicted outline is one of its
        points.
    min_seen_points : int
        An object is seen in a view with at least this many points on its outline.
    good_fit_px : float
        A fit is taken without trying further starts when its RMS residual is below this
        ...
    explained_fraction : float
        ... and at least this fraction of the silhouette points are on an outline.
    slide_range : tuple of float
        An object seen in one view only may slide along that view's ray between these
        multiples of its distance to find where the other view hides it ...
    slide_step_m : float
        ... in steps of this, m.
    min_noise_px : float
        Floor of the pixel noise measured from an object's own residuals (robust sigma),
        px, for its sigma.
    correlation : float
        Factor on the sigma for neighbouring boundary points that are not independent.
    max_object_residual_px : float
        An object whose own points' RMS residual exceeds this is flagged, px.
    max_sigma_m : float
        An object whose sigma exceeds this is flagged, m.
    sphere_floor_m, box_floor_m : float
        Model-error floor of each object's sigma, added in quadrature to the fit's own,
        m: the RMS centre error that clean renders show beyond what the fit's
        covariance knows (``benchmarks/sigma_calibration.py``, 200 clean poses of its
        own stream, none of the robustness benchmark's: the sphere's fit sigma already
        covers its error, RMS 3.0 mm against 5.8; the box's is 12.3 mm RMS against
        4.9, its outline's model error, so its floor is
        sqrt(12.3^2 - 4.9^2) = 11 mm).
    """

    outline_points: int | None = 128
    min_area_px: int = 4
    radius_px: tuple[float, float] = (4.0, 40.0)
    circle_tolerance_px: float = 1.0
    min_circle_points: int = 8
    triple_spacings: tuple[int, ...] = (5, 9, 14)
    circle_candidates: int = 3
    pair_tolerance_px: float = 2.5
    probe_fraction: float = 0.8
    max_background_probes: int = 1
    boundary_inset_px: float = 0.5
    huber_px: float = 1.0
    max_iterations: int = 10
    step_tolerance_m: float = 5e-4
    seen_tolerance_px: float = 1.5
    min_seen_points: int = 5
    good_fit_px: float = 0.8
    explained_fraction: float = 0.95
    slide_range: tuple[float, float] = (0.6, 1.6)
    slide_step_m: float = 0.02
    min_noise_px: float = 0.25
    correlation: float = 1.5
    max_object_residual_px: float = 0.8
    max_sigma_m: float = 0.05
    sphere_floor_m: float = 0.0
    box_floor_m: float = 0.011


# -- plane geometry ---------------------------------------------------------------------------


def circles_through(a: Array, b: Array, c: Array) -> tuple[Array, Array]:
    """Circumcircles of the triangles ``a``, ``b``, ``c`` (each (N, 2)).

    Returns
    -------
    centre : ndarray, shape (N, 2)
    radius : ndarray, shape (N,)
        ``inf`` for collinear points.
    """
    bx, by = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    cx, cy = c[:, 0] - a[:, 0], c[:, 1] - a[:, 1]
    d = 2.0 * (bx * cy - by * cx)
    b2, c2 = bx * bx + by * by, cx * cx + cy * cy
    flat = np.abs(d) < 1e-9
    d = np.where(flat, 1.0, d)
    ux = (cy * b2 - by * c2) / d
    uy = (bx * c2 - cx * b2) / d
    radius = np.where(flat, np.inf, np.sqrt(ux * ux + uy * uy))
    return np.column_stack([ux + a[:, 0], uy + a[:, 1]]), radius


def _arc_coverage(offsets: Array, bins: int = 36) -> float:
    """Fraction of the directions round a circle's centre that ``offsets`` (N, 2) cover."""
    angle = np.arctan2(offsets[:, 1], offsets[:, 0])
    index = ((angle + np.pi) * (bins / (2 * np.pi))).astype(np.intp) % bins
    return np.count_nonzero(np.bincount(index, minlength=bins)) / bins


def _hull(corners: Array) -> Array:
    """Edges (start, end corner index) of the convex hull of ``corners`` (8, 2), in order.

    Returns
    -------
    ndarray, shape (2, _MAX_EDGES), int
        Padded with copies of the first edge (the signed distance to a convex polygon is
        the largest over its edges, which copies do not change).
    """
    index = cv2.convexHull(corners.astype(np.float32), returnPoints=False).ravel()
    edges = np.stack([index, np.roll(index, -1)])
    return np.concatenate([edges, np.repeat(edges[:, :1], _MAX_EDGES - len(index), 1)], 1)


def _background(frame: ColourFrame, uv: Array) -> Array:
    """Which pixels ``uv`` (N, 2) are background, anywhere in the image.

    :meth:`~armvision.vision.segment.ColourFrame.is_background` inside the frame's
    region of interest; outside it nothing is saturated, so a pixel there is background
    when it is bright. Pixels off the image are not (an object may be there, unseen).
    """
    uv = np.rint(uv).astype(np.intp)
    local = uv - frame.origin
    in_roi = np.all((local >= 0) & (local < frame.labels.shape[::-1]), axis=1)
    if in_roi.all():
        return frame.is_background(uv)
    out = np.zeros(len(uv), bool)
    if in_roi.any():
        out[in_roi] = frame.is_background(uv[in_roi])
    h, w = frame.shape
    rest = ~in_roi & np.all((uv >= 0) & (uv < (w, h)), axis=1)
    if rest.any():
        pixels = frame.image[uv[rest, 1], uv[rest, 0]]
        out[rest] = pixels.max(axis=1) >= frame.thresholds.background_min_value
    return out


# -- what the detector works with ---------------------------------------------------------


@dataclass(frozen=True)
class _Circle:
    """A sphere candidate in one view.

    Attributes
    ----------
    centre : ndarray, shape (2,), px
    radius : float, px
    cover : float
        Fraction of its circumference that silhouette points cover.
    """

    centre: Array
    radius: float
    cover: float


@dataclass
class _View:
    """What one image says about the orange objects.

    Attributes
    ----------
    points : ndarray, shape (N, 2)
        Silhouette points of the orange class (next to background), px.
    boundary : ndarray, shape (M, 2)
        Every orange boundary point kept, px.
    find_circles : callable
        Finds the sphere candidates (on first use of :attr:`circles`: a tracked fit
        that explains the images never needs them).
    """

    points: Array
    boundary: Array
    find_circles: Callable[[Array], list[_Circle]] = field(repr=False)
    _circles: list[_Circle] | None = field(default=None, repr=False)

    @property
    def circles(self) -> list[_Circle]:
        """Sphere candidates, best covered first."""
        if self._circles is None:
            self._circles = self.find_circles(self.points) if len(self.points) else []
        return self._circles

    def box_points(self, circle: _Circle | None, margin_px: float = 1.5) -> Array:
        """The boundary outside ``circle``'s disc (the box's, if it is the sphere)."""
        if circle is None:
            return self.boundary
        d = self.boundary - circle.centre
        outside = np.einsum("ij,ij->i", d, d) > (circle.radius + margin_px) ** 2
        return self.boundary[outside]


@dataclass(frozen=True)
class _SphereImage:
    """The sphere's predicted image in both views, with its derivatives.

    Attributes
    ----------
    uv : ndarray, shape (2, 2)
        Centre per view, px.
    rho : ndarray, shape (2,)
        Radius per view, px.
    duv, drho : ndarray, shapes (2, 2, 3) and (2, 3)
        Their derivatives by the sphere's centre, px/m.
    """

    uv: Array
    rho: Array
    duv: Array
    drho: Array


@dataclass(frozen=True)
class _BoxImage:
    """The box's predicted silhouette in both views, with its derivatives.

    Attributes
    ----------
    corners : ndarray, shape (2, 8, 2)
        Projected corners, px.
    hull : ndarray, shape (2, 2, _MAX_EDGES), int
        Per view, the start and end corners of each silhouette edge.
    normals : ndarray, shape (2, _MAX_EDGES, 2)
        Outward unit normals of the edges.
    offsets : ndarray, shape (2, _MAX_EDGES)
        A point p is inside when ``normals @ p <= offsets``.
    grad : ndarray, shape (2, _MAX_EDGES, 3)
        Derivative of each offset by the box centre, px/m.
    """

    corners: Array
    hull: Array
    normals: Array
    offsets: Array
    grad: Array


@dataclass(frozen=True)
class _Image:
    """Both objects' predicted images (None: the object is not in the model)."""

    sphere: _SphereImage | None
    box: _BoxImage | None


@dataclass(frozen=True)
class _Fit:
    """A fit: centres (world frame; None = not in the model), cost and residuals."""

    centres: _Centres
    cost: float
    residuals: Array
    owner: Array
    view: Array
    image: _Image
    rows: Array  # each residual's gradient by its owner's centre, (N, 3)

    @property
    def rms_px(self) -> float:
        if not self.residuals.size:
            return float("nan")
        return float(np.sqrt(np.mean(self.residuals**2)))


@dataclass(frozen=True)
class _When:
    """One pair's timing (:func:`~armvision.vision.timing.pair_timing`), previous estimate."""

    pair: timing.PairTiming
    prev: TargetEstimate | None


def _stack_views(first: Any, second: Any) -> Any:
    """One object's predicted image: view 0's from ``first``, view 1's from ``second``."""
    if first is None or second is None:
        return None
    fields = [f.name for f in dataclasses.fields(first)]
    return type(first)(*(np.stack([getattr(first, f)[0], getattr(second, f)[1]]) for f in fields))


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
        # A small damped step is still tried; no gain test (the step size stops the fit).
        self._solver = solver.SolverSettings(
            huber_px=settings.huber_px,
            max_iterations=settings.max_iterations,
            step_tolerance=settings.step_tolerance_m,
            initial_damping=1e-3,
            damping_tries=8,
            diagonal_floor=1e-6,
            converged_damping=1e-2,
            gain_tolerance=0.0,
        )
        self._corners = _CORNER_SIGNS * (np.asarray(geometry.box_size) / 2)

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
        views = [self._view(frame) for frame in frames]
        # Soft colour edges (blur, JPEG, pixelation): a motion blur's streak shifts what
        # it blurs and nothing here measures that shift, so the estimate is flagged.
        soft = any(frame.soft for frame in frames)
        if not any(len(v.points) for v in views):
            return self._timed(TargetEstimate.nothing(), when)
        points = np.concatenate([v.points for v in views])
        view = np.repeat([0, 1], [len(v.points) for v in views])
        fits: list[tuple[_Fit, bool]] = []
        for start, tracked in self._all_starts(views, prev):
            fit = self._checked(self._fit(points, view, start, shift), points, view, frames, shift)
            if fit is None:
                continue
            if self._explains(fit):
                return self._timed(
                    self._result(fit, points, view, tracked=tracked, prev=prev, soft=soft), when
                )
            fits.append((fit, tracked))
        if not fits:
            return self._timed(TargetEstimate.nothing(), when)
        best, tracked = min(fits, key=lambda ft: ft[0].cost)
        return self._timed(
            self._result(best, points, view, tracked=tracked, prev=prev, soft=soft), when
        )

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

    # -- one view ---------------------------------------------------------------------------

    def _view(self, frame: ColourFrame) -> _View:
        outline = frame.outline(
            Colour.ORANGE,
            max_points=self.settings.outline_points,
            min_area=self.settings.min_area_px,
        )
        if outline is None:
            empty = np.zeros((0, 2))
            return _View(empty, empty, lambda points: [])
        return _View(
            outline.points[outline.silhouette],
            outline.points,
            lambda points: self._circles(points, frame),
        )

    def _circles(self, points: Array, frame: ColourFrame) -> list[_Circle]:
        """Sphere candidates among one view's silhouette points, best covered first.

        Every triple of points (``triple_spacings`` apart along the contour) votes for
        its circle; the circles with most votes (binned by 2 px in centre and radius) are
        refined on the points that agree with them and kept when their disc is filled.
        """
        s = self.settings
        n = len(points)
        spacings = [k for k in s.triple_spacings if 2 * k < n]
        if n < s.min_circle_points or not spacings:
            return []
        first = np.tile(np.arange(0, n, 2), len(spacings))
        step = np.repeat(spacings, len(first) // len(spacings))
        centres, radii = circles_through(
            points[first], points[(first + step) % n], points[(first + 2 * step) % n]
        )
        low, high = s.radius_px
        ok = (radii >= low) & (radii <= high)
        if not ok.any():
            return []
        centres, radii = centres[ok], radii[ok]
        # One integer per 2 px bin of (u, v, radius): u, v < 4096 px, radius < 1024 px.
        bins = np.rint(np.column_stack([centres + 2048.0, radii]) / 2.0).astype(np.int64)
        key = (bins[:, 0] * 2048 + bins[:, 1]) * 512 + bins[:, 2]
        _, inverse, votes = np.unique(key, return_inverse=True, return_counts=True)
        found: list[_Circle] = []
        for b in np.argsort(-votes)[: 2 * s.circle_candidates]:
            if len(found) == s.circle_candidates:
                break
            members = inverse == b
            centre = centres[members].mean(axis=0)
            if any(np.sum((c.centre - centre) ** 2) < (0.5 * c.radius) ** 2 for c in found):
                continue  # the same circle as one found already
            refined = self._refine_circle(points, centre, float(radii[members].mean()))
            if refined is None:
                continue
            centre, radius, inliers = refined
            if low <= radius <= high and self._disc_is_filled(frame, centre, radius):
                found.append(_Circle(centre, radius, _arc_coverage(inliers - centre)))
        return sorted(found, key=lambda c: -c.cover)

    def _refine_circle(
        self, points: Array, centre: Array, radius: float
    ) -> tuple[Array, float, Array] | None:
        """The least-squares circle through the points that agree with a rough one.

        Twice: select the points within ``circle_tolerance_px``, fit. Returns the circle
        and its points, or None with fewer than ``min_circle_points``.
        """
        tol = self.settings.circle_tolerance_px
        inliers = points
        for _ in range(2):
            d = points - centre
            inliers = points[np.abs(np.sqrt(np.einsum("ij,ij->i", d, d)) - radius) <= tol]
            if len(inliers) < self.settings.min_circle_points:
                return None
            centre, radius = fit_circle(inliers)
        return centre, radius, inliers

    def _disc_is_filled(self, frame: ColourFrame, centre: Array, radius: float) -> bool:
        """True when the disc is not background inside (a sphere, or what hides one)."""
        probes = np.vstack([centre, centre + self.settings.probe_fraction * radius * _RING])
        return self._filled(_background(frame, probes))

    def _filled(self, background: Array) -> bool:
        return int(np.count_nonzero(background)) <= self.settings.max_background_probes

    # -- starts -----------------------------------------------------------------------------

    def _all_starts(
        self, views: list[_View], prev: TargetEstimate | None
    ) -> Iterator[tuple[_Centres, bool]]:
        """The previous positions moved on by their steps (tracked), then fresh starts."""
        if prev is not None and (prev.target_base is not None or prev.box_base is not None):
            moved = [
                None if p is None else p + step + BASE_IN_WORLD
                for p, step in zip((prev.target_base, prev.box_base), prev.step_base, strict=True)
            ]
            yield (moved[0], moved[1]), True
        for start in self._starts(views):
            yield start, False

    def _starts(self, views: list[_View]) -> Iterator[_Centres]:
        """Fresh starting positions (world frame), most plausible first.

        The pairs of circles (one per view) that make one sphere; then no sphere at all
        (the box alone); then each of the two best-covered circles alone (the sphere
        hidden in the other view). The box from the boundary outside the circles.
        """
        yield from self._circle_pairs(views)
        box = self._box_start(views, (None, None))
        if box is not None:
            yield None, box
        singles = sorted(
            ((circle, c) for c, v in enumerate(views) for circle in v.circles[:2]),
            key=lambda cc: -cc[0].cover,
        )
        for circle, c in singles[:2]:
            circles = (circle, None) if c == 0 else (None, circle)
            origin, direction = back_project(self.cameras[c], circle.centre)
            distance = self._stack.f[c] * self.geometry.sphere_radius / circle.radius
            yield origin + direction * distance, self._box_start(views, circles)

    def _circle_pairs(self, views: list[_View]) -> list[tuple[Array, Array | None]]:
        """Sphere and box starts (world) from the circle pairs one sphere explains, best first.

        All the pairs' sphere centres, and the box centroids outside their circles, are
        triangulated together.
        """
        pairs = [(a, b) for a in views[0].circles for b in views[1].circles]
        if not pairs:
            return []
        boxes = [[v.box_points(c) for v, c in zip(views, pair, strict=True)] for pair in pairs]
        enough = [min(len(p) for p in box) >= self.settings.min_seen_points for box in boxes]
        box_uv = [[p.mean(axis=0) if len(p) else np.zeros(2) for p in box] for box in boxes]
        uv1 = np.array([a.centre for a, _ in pairs] + [uv[0] for uv in box_uv])
        uv2 = np.array([b.centre for _, b in pairs] + [uv[1] for uv in box_uv])
        p_all = triangulate(self.cameras, (uv1, uv2)).p_world
        k = len(pairs)
        p, p_box = p_all[:k], p_all[k:]
        x = self._stack.to_camera(p)  # (2, K, 3)
        uv, rho = self._stack.sphere_image(x, self.geometry.sphere_radius)
        uv, rho = uv.transpose(1, 0, 2), rho.T  # (K, 2, 2), (K, 2)
        measured = np.stack([uv1[:k], uv2[:k]], axis=1)
        radius = np.array([[a.radius, b.radius] for a, b in pairs])
        error = np.sqrt(np.mean(np.sum((uv - measured) ** 2, axis=-1) + (rho - radius) ** 2, 1))
        error[~(x[..., 2] > 0.5).all(axis=0)] = np.inf
        out = []
        for j in np.argsort(error)[:2]:
            if error[j] > self.settings.pair_tolerance_px:
                break
            if enough[j] and self._in_front(p_box[j]):
                out.append((p[j], p_box[j]))
            else:
                out.append((p[j], self._box_start(views, pairs[j])))
        return out

    def _box_start(
        self, views: list[_View], circles: tuple[_Circle | None, _Circle | None]
    ) -> Array | None:
        """The box's start from the boundary outside the sphere's circles (world).

        Triangulated from the two views' centroids, or with enough points in one view
        only, on its ray at the distance the points' height gives (0.8 m tall).
        """
        points = [v.box_points(circle) for v, circle in zip(views, circles, strict=True)]
        enough = [len(p) >= self.settings.min_seen_points for p in points]
        if not any(enough):
            return None
        if all(enough):
            p = triangulate(self.cameras, (points[0].mean(axis=0), points[1].mean(axis=0)))
            if self._in_front(p.p_world):
                return p.p_world
        c = int(np.argmax([len(p) for p in points]))
        height = float(np.ptp(points[c][:, 1])) + 1.0
        origin, direction = back_project(self.cameras[c], points[c].mean(axis=0))
        return origin + direction * self._stack.f[c] * self.geometry.box_size[2] / height

    def _in_front(self, p_world: Array, margin_m: float = 1.0) -> bool:
        """True when ``p_world`` is in front of both cameras (by more than the margin)."""
        return bool(np.all(self._stack.to_camera(p_world)[:, 2] > margin_m))

    # -- the model --------------------------------------------------------------------------

    def _image(
        self, centres: _Centres, hull: Array | None = None, shift: Array | None = None
    ) -> _Image:
        """Predicted images of the objects at ``centres`` (world) in both views.

        ``hull`` (2, 2, _MAX_EDGES) fixes which corners outline the box (else the hull of
        its projected corners). ``shift`` (2, 2, 3) m: view c shows object k at its
        centre less ``shift[c, k]`` (an older image; None: both at the centres).
        """
        if shift is not None:
            views = [
                self._image(
                    tuple(None if p is None else p - shift[c, k] for k, p in enumerate(centres)),  # type: ignore[arg-type]
                    hull,
                )
                for c in range(2)
            ]
            return _Image(
                _stack_views(views[0].sphere, views[1].sphere),
                _stack_views(views[0].box, views[1].box),
            )
        s, b = centres
        sphere = box = None
        if s is not None:
            sphere = _SphereImage(*self._stack.sphere_images(s, self.geometry.sphere_radius))
        if b is not None:
            corners = self._stack.pixels(self._stack.to_camera(b + self._corners))  # (2, 8, 2)
            if hull is None:
                hull = np.array([_hull(corners[c]) for c in range(2)])
            rows = np.arange(2)[:, None]
            a = corners[rows, hull[:, 0]]
            e = corners[rows, hull[:, 1]] - a
            normals = np.stack([e[..., 1], -e[..., 0]], axis=-1)
            normals /= np.maximum(np.sqrt(np.sum(normals**2, axis=-1, keepdims=True)), 1e-12)
            inward = np.sum(normals * (a - corners.mean(axis=1, keepdims=True)), axis=-1) < 0
            normals[inward] *= -1
            # Every edge moves with the box centre's image (the corners' own motions differ
            # from it by the box's size over its distance, 3 to 5 %; only the steps feel
            # it, tests/vision/test_jacobians.py holds it to that).
            duv = self._stack.pixel_jacobian(self._stack.to_camera(b))
            grad = np.einsum("vki,vij->vkj", normals, duv)
            box = _BoxImage(corners, hull, normals, np.sum(normals * a, axis=-1), grad)
        return _Image(sphere, box)

    def _residuals(self, points: Array, view: Array, image: _Image) -> tuple[Array, Array, Array]:
        """Residual of each point (px), its gradient by its object's centre (N, 3), owner.

        The gradient is approximate (exact residuals, Gauss-Newton steps that need no
        more): the sphere's as :meth:`~armvision.camera.CameraStack.sphere_images`
        says, within 1e-2; the box's edges move with the image of its centre, not of
        their corners, within about 5 %.

        A point's residual is its signed distance, less the inset, to the nearer of the
        two predicted outlines: the distance to the union of the two images. ``points``
        come camera 1's first (``view`` says which are whose).
        """
        inset = self.settings.boundary_inset_px
        n = len(points)
        n1 = int(np.count_nonzero(view == 0))
        blocks = (slice(0, n1), slice(n1, n))
        distance = np.full((n, 2), np.inf)
        rows = np.empty((n, 3))
        sphere, box = image.sphere, image.box
        if sphere is not None:
            d = points - sphere.uv[view]
            dist = np.sqrt(np.einsum("ij,ij->i", d, d))
            distance[:, SPHERE] = dist - sphere.rho[view] + inset
        if box is not None:
            edge = np.empty(n, np.intp)
            for c, block in enumerate(blocks):
                D = points[block] @ box.normals[c].T - box.offsets[c]
                edge[block] = np.argmax(D, axis=1)
                distance[block, BOX] = D[np.arange(len(D)), edge[block]] + inset
        owner = (distance[:, BOX] < distance[:, SPHERE]).astype(np.intp)
        r = np.where(owner == BOX, distance[:, BOX], distance[:, SPHERE])
        for c, block in enumerate(blocks):
            own = owner[block]
            if sphere is not None:
                m = own == SPHERE
                unit = d[block][m] / np.maximum(dist[block][m], 1e-9)[:, None]
                rows[block][m] = -(unit @ sphere.duv[c] + sphere.drho[c])
            if box is not None:
                m = own == BOX
                rows[block][m] = -box.grad[c][edge[block][m]]
        return r, rows, owner

    def _fit(self, points: Array, view: Array, start: _Centres, shift: Array | None = None) -> _Fit:
        """The Huber least-squares fit from ``start`` (world frame).

        The parameters are the centres in the model (3 or 6); each point's residual
        depends on its owner's centre only. The box's silhouette corners are held during
        the fit (:func:`~armvision.vision.solver.solve`), and the fit redone once if they
        changed.
        """
        present = [k for k in (SPHERE, BOX) if start[k] is not None]

        def centres_of(x: Array) -> _Centres:
            out: list[Array | None] = [None, None]
            for i, k in enumerate(present):
                out[k] = x[3 * i : 3 * i + 3]
            return out[0], out[1]

        def model(
            x: Array, hull: Array | None, start: tuple[Array, _Image]
        ) -> tuple[Array, Array, tuple[_Image, Array, Array]]:
            same = np.array_equal(x, start[0])
            image = start[1] if same else self._image(centres_of(x), hull, shift)
            r, rows, owner = self._residuals(points, view, image)
            if len(present) == 1:
                return r, rows, (image, owner, rows)  # every point is the one object's
            J = np.zeros((len(r), 2, 3))
            J[np.arange(len(r)), owner] = rows  # sphere columns, then the box's
            return r, J.reshape(len(r), 6), (image, owner, rows)

        x = np.concatenate([np.asarray(start[k], dtype=float) for k in present])
        hull = None
        for _ in range(2):
            image = self._image(centres_of(x), hull, shift)  # the start's; its hull is held
            hull = None if image.box is None else image.box.hull
            fit = solver.solve(partial(model, hull=hull, start=(x, image)), x, self._solver)
            x, (image, owner, rows) = fit.x, fit.extra
            if image.box is None or hull is None:
                break
            if np.array_equal(np.array([_hull(image.box.corners[c]) for c in range(2)]), hull):
                break
            hull = None
        return _Fit(centres_of(x), fit.cost, fit.residuals, owner, view, image, rows)

    # -- checks -----------------------------------------------------------------------------

    def _seen(self, fit: _Fit) -> Array:
        """(object, view) bool: enough silhouette points on each predicted outline."""
        good = np.abs(fit.residuals) <= self.settings.seen_tolerance_px
        counts = np.bincount(fit.owner[good] * 2 + fit.view[good], minlength=4).reshape(2, 2)
        return counts >= self.settings.min_seen_points

    def _explains(self, fit: _Fit) -> bool:
        """The fit is good enough to stop looking (see ``good_fit_px``)."""
        if not fit.residuals.size:
            return False
        good = np.abs(fit.residuals) <= self.settings.seen_tolerance_px
        return fit.rms_px <= self.settings.good_fit_px and bool(
            good.mean() >= self.settings.explained_fraction
        )

    def _probes(self, image: _Image, k: int, c: int) -> Array:
        """Points inside object ``k``'s predicted image in view ``c``, px."""
        fraction = self.settings.probe_fraction
        if k == SPHERE:
            assert image.sphere is not None
            centre = image.sphere.uv[c]
            return np.vstack([centre, centre + fraction * image.sphere.rho[c] * _RING])
        assert image.box is not None
        corners = image.box.corners[c]
        start, end = image.box.hull[c]
        hull = corners[start]
        centre = hull.mean(axis=0)
        edges = 0.5 * (hull + corners[end])
        return centre + fraction * (np.vstack([centre, hull, edges]) - centre)

    def _contradicted(self, fit: _Fit, frames: tuple[ColourFrame, ColourFrame]) -> Array:
        """(object, view) bool: the object's predicted inside is background there."""
        out = np.zeros((2, 2), bool)
        for c, frame in enumerate(frames):
            ks = [k for k in (SPHERE, BOX) if fit.centres[k] is not None]
            if not ks:
                continue
            probes = [self._probes(fit.image, k, c) for k in ks]
            background = _background(frame, np.vstack(probes))
            first = 0
            for k, p in zip(ks, probes, strict=True):
                out[k, c] = not self._filled(background[first : first + len(p)])
                first += len(p)
        return out

    def _checked(
        self,
        fit: _Fit,
        points: Array,
        view: Array,
        frames: tuple[ColourFrame, ColourFrame],
        shift: Array | None = None,
    ) -> _Fit | None:
        """The fit if no object in it sits where a view shows background.

        An object contradicted by one view slides along the other view's ray to where
        the first can hide it (:meth:`_slide`); the fit is then redone from there and
        kept if nothing contradicts it, else the slid positions are. None when no
        position works.
        """
        for p in fit.centres:
            if p is not None and not self._in_front(p):
                return None
        contradicted = self._contradicted(fit, frames)
        if not contradicted.any():
            return fit
        centres = list(fit.centres)
        for k in (SPHERE, BOX):
            if not contradicted[k].any():
                continue
            if contradicted[k].all():
                return None
            c = int(np.argmin(contradicted[k]))  # the view that agrees; the other must hide it
            slid = self._slide(k, np.asarray(centres[k]), c, frames[1 - c])
            if slid is None:
                return None
            centres[k] = slid
        refit = self._fit(points, view, (centres[0], centres[1]), shift)
        if all(p is None or self._in_front(p) for p in refit.centres) and not (
            self._contradicted(refit, frames).any()
        ):
            return refit
        image = self._image((centres[0], centres[1]), shift=shift)
        r, rows, owner = self._residuals(points, view, image)
        return _Fit(
            (centres[0], centres[1]),
            solver.huber_cost(r, self.settings.huber_px),
            r,
            owner,
            view,
            image,
            rows,
        )

    def _slide(self, k: int, p: Array, c: int, other: ColourFrame) -> Array | None:
        """Object ``k`` at ``p``, moved along camera ``c``'s ray to where the other view hides it.

        Distances from camera ``c`` between ``slide_range`` times the fitted one, in
        steps of ``slide_step_m``; at each, nine probes inside the object's image in the
        other view (its centre and eight round it, 0.8 of the way to the outline of its
        front: a circle for the sphere, a 0.4 x 0.8 rectangle for the box) must not be
        background. Of the runs of distances that pass, the one nearest the fitted
        distance, at its middle (the object is somewhere behind what hides it). None
        when no distance passes.
        """
        low, high = self.settings.slide_range
        o = 1 - c
        count = int(
            (high - low) * np.linalg.norm(p - self._stack.centre[c]) / self.settings.slide_step_m
        )
        scale = np.linspace(low, high, max(count, 1) + 1)
        centre, f = self._stack.centre, self._stack.f
        q = centre[c] + scale[:, None] * (p - centre[c])  # (K, 3), world
        x_all = self._stack.to_camera(q)  # (2, K, 3)
        ok = np.all(x_all[..., 2] > 1.0, axis=0)
        x = x_all[o]
        z = np.where(ok, x[:, 2], 1.0)[:, None]
        uv = f[o] * x[:, :2] / z + self._stack.principal[o]
        if k == SPHERE:
            half = np.full(2, self.geometry.sphere_radius)
        else:
            half = np.asarray(self.geometry.box_size)[[0, 2]] / 2
        pattern = 0.8 * np.vstack([[0.0, 0.0], _RING[::2]])  # (9, 2)
        probes = uv[:, None, :] + (f[o] * half / z)[:, None, :] * pattern
        background = _background(other, probes.reshape(-1, 2)).reshape(len(q), -1)
        passes = ok & (background.sum(axis=1) <= self.settings.max_background_probes)
        if not passes.any():
            return None
        bounds = np.flatnonzero(np.diff(np.concatenate([[0], passes.astype(int), [0]])))
        first, last = bounds[0::2], bounds[1::2] - 1  # each run's first and last index
        gap = np.maximum(scale[first] - 1.0, 0.0) + np.maximum(1.0 - scale[last], 0.0)
        run = int(np.argmin(gap))
        middle = 0.5 * (scale[first[run]] + scale[last[run]])
        return centre[c] + middle * (p - centre[c])

    def _trust(self, fit: _Fit, points: Array, view: Array, seen: Array) -> tuple[Array, Array]:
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
        """
        st = self.settings
        sigma = np.full(2, np.inf)
        flagged = np.ones(2, bool)
        if not fit.residuals.size:
            return sigma, flagged
        # The fit's own residuals and gradients, at its image (what _residuals gives).
        r, rows, owner = fit.residuals, fit.rows, fit.owner
        for k in (SPHERE, BOX):
            if fit.centres[k] is None or not seen[k].any():
                continue
            mine = owner == k
            if np.count_nonzero(mine) < 4:
                continue
            J, res = rows[mine], r[mine]
            noise = max(st.min_noise_px, 1.4826 * float(np.median(np.abs(res))))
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

    def _result(
        self,
        fit: _Fit,
        points: Array,
        view: Array,
        *,
        tracked: bool,
        prev: TargetEstimate | None,
        soft: bool = False,
    ) -> TargetEstimate:
        seen = self._seen(fit)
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
        sigma, flagged = self._trust(fit, points, view, seen)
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
