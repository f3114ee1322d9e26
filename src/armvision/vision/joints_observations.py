"""What the two images say about the colour arm's spheres (steps 1-2 of the joint estimator).

The joint estimator's front end (:mod:`armvision.vision.joints` describes the method):
for each moving sphere in each view, the boundary pixels on its true silhouette (next to
the background, from :mod:`armvision.vision.segment`), less those the ground hides; and
the robot's image offset in each camera, measured from where the fixed yellow sphere's
visible outline is seen against where the camera model puts it (SPEC section 2). Every
robot observation is corrected by that offset.

In a soft frame a colour can have blobs that are no part of its sphere: JPEG turns the
shaded side of the orange targets partly red (15-70 px blobs, 13-210 px from the red
sphere, in a quarter of the benchmark's JPEG pairs). Of a moving sphere's blobs, the
pair (one per camera) that triangulates consistently, and whose 3D centre lies at its
fixed distance from the joint it hangs on, is kept (:meth:`SphereViews.consistent_blobs`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from armvision import camera as cam_mod
from armvision import kinematics
from armvision.camera import Camera
from armvision.robot import BASE_IN_WORLD, JOINTS, SPHERES, Arm
from armvision.vision import denoised_edges
from armvision.vision.denoised_edges import DENOISED_EDGES, DenoisedEdgeSettings
from armvision.vision.fitting import fit_circle, fit_circle_shift
from armvision.vision.jpeg_synthesis import (
    JPEG_SYNTHESIS,
    JpegSynthesisSettings,
    block_region,
    centre_bias,
    darkest,
    frame_quality,
    horizon_row,
)
from armvision.vision.segment import SPHERE_COLOUR, Colour, ColourFrame, Outline
from armvision.vision.soft_edges import (
    SOFT_EDGES,
    Ramps,
    SoftEdgeSettings,
    Streak,
    image_half_level_points,
    ramp_levels,
    ramps,
    refine_outline,
    streak,
)

if TYPE_CHECKING:
    from armvision.vision.joints import FitSettings

Array = np.ndarray

#: Boundary points kept per sphere colour (more for the big fixed yellow reference).
OUTLINE_POINTS: dict[Colour, int | None] = {
    SPHERE_COLOUR["yellow"]: 96,
    SPHERE_COLOUR["blue"]: 48,
    SPHERE_COLOUR["green"]: 48,
    SPHERE_COLOUR["red"]: 48,
}
#: In a soft frame every boundary point is read (each is placed on its own ramp,
#: :mod:`armvision.vision.soft_edges`).
SOFT_OUTLINE_POINTS: dict[Colour, int | None] = {colour: None for colour in OUTLINE_POINTS}


@dataclass(frozen=True)
class Observations:
    """Silhouette points of the moving spheres in both cameras, offset-corrected.

    Attributes
    ----------
    points : ndarray, shape (N, 2), px
    camera : ndarray, shape (N,), int
        0 or 1.
    sphere : ndarray, shape (N,), int
        Index into SPHERES (1, 2 or 3).
    centres : ndarray, shape (2, 4, 2), px
        Blob centroid per camera and sphere, offset-corrected; NaN where unseen.
    used : ndarray, shape (4, 2), bool
        Which sphere views have points in the fit.
    shift : ndarray, shape (2, 4), rad, or None
        How far back each camera's image shows q (its lag times the tracked velocity,
        :func:`armvision.vision.timing.lag_shift`): camera c's points are fitted at
        ``q - shift[c]``. None: both show q.
    curvature : ndarray, shape (2,), px^2, or None
        Per camera, ``soft_curvature edge_sigma^2``: a point's inset grows by this over
        its circle's radius. None: sharp edges.
    inset : ndarray, shape (2,), px, or None
        Per camera, the points' constant inset: ``boundary_inset_px`` for boundary pixel
        centres, 0 for a soft frame's half-level crossings, a denoised frame's
        ``DenoisedEdgeSettings.inset_px``. None: ``boundary_inset_px`` in both.
    """

    points: Array
    camera: Array
    sphere: Array
    centres: Array
    used: Array
    shift: Array | None = None
    curvature: Array | None = None
    inset: Array | None = None

    @property
    def group(self) -> Array:
        """``camera * 4 + sphere`` per point: an index into flattened (2, 4) arrays."""
        return self.camera * 4 + self.sphere


class SphereViews:
    """The colour arm's sphere silhouettes in the two cameras, and the robot's image offset.

    Parameters
    ----------
    arm : Arm
        The colour variant.
    cameras : tuple of Camera
        Nominal camera models (camera 1, camera 2).
    settings : FitSettings
        Of these, ``boundary_inset_px``, ``min_silhouette_points``, ``min_area_px``,
        ``ground_margin_m`` and ``soft_curvature``.
    soft_edges : SoftEdgeSettings
        How a soft frame's outlines are placed on their ramps.
    denoised_edges : DenoisedEdgeSettings
        How a denoised frame's outlines are placed where the spheres' dark meets the
        background (:mod:`armvision.vision.denoised_edges`).
    jpeg : JpegSynthesisSettings
        Which spheres' outlines a JPEG frame has corrected, and how
        (:mod:`armvision.vision.jpeg_synthesis`).
    """

    def __init__(
        self,
        arm: Arm,
        cameras: tuple[Camera, ...],
        settings: FitSettings,
        soft_edges: SoftEdgeSettings = SOFT_EDGES,
        denoised_edges: DenoisedEdgeSettings = DENOISED_EDGES,
        jpeg: JpegSynthesisSettings = JPEG_SYNTHESIS,
    ) -> None:
        self.arm = arm
        self.cameras = cameras
        self.settings = settings
        self.soft_edges = soft_edges
        self.denoised_edges = denoised_edges
        self.jpeg = jpeg
        #: The last frames' refined soft outlines (the offset and the observations
        #: read them both), by frame.
        self._soft: list[tuple[ColourFrame, dict[Colour, Outline | None]]] = []
        #: The last frames' :meth:`ramps`, by frame.
        self._ramps: list[tuple[ColourFrame, Ramps]] = []
        #: The last frames whose streak was taken out of their outlines.
        self._unstreaked_frames: list[ColourFrame] = []
        #: The last frames whose JPEG quality was read (:meth:`_unjpegged`).
        self._jpeg_frames: list[ColourFrame] = []
        self.radii = np.array([s.radius for s in arm.spheres])
        yellow_base = kinematics.sphere_centres(arm, np.zeros(4))[0]
        self._yellow = [
            cam_mod.project_sphere(c, yellow_base + BASE_IN_WORLD, self.radii[0]) for c in cameras
        ]
        self._yellow_arcs = [self._visible_yellow_arc(c) for c in cameras]
        self._j2_world = (
            kinematics.joint_positions(arm, np.zeros(4))[JOINTS.index("j2")] + BASE_IN_WORLD
        )
        self._tethers = self._sphere_tethers()
        #: The cameras' shared principal point and focal length (px), which shape a sphere's
        #: image off the axis (:func:`~armvision.vision.jpeg_synthesis.stretch_of`); None
        #: when they differ (a frame's outline does not say which camera it is from).
        first = cameras[0]
        same = all((c.f, c.cx, c.cy) == (first.f, first.cx, first.cy) for c in cameras)
        self._intrinsics = (np.array([first.cx, first.cy]), first.f) if same else None

    # -- calibration offset ----------------------------------------------------------------

    def _visible_yellow_arc(self, cam: Camera, samples: int = 720, margin: float = 0.05) -> Array:
        """Image directions in which the fixed base and link 1 never hide the yellow outline.

        Angles, rad, about the yellow sphere's image centre.

        The outline is the ring of points where rays from the camera graze the sphere.
        The base (below ``base_height``) hides the ring's points beneath its top face and
        link 1 (radius r1, upright) those within r1 of the axis above the centre.
        """
        yellow = self.arm.spheres[0]
        centre_w = np.array([0.0, 0.0, yellow.offset]) + BASE_IN_WORLD
        to_centre = centre_w - cam.C
        d = np.linalg.norm(to_centre)
        axis = to_centre / d
        a = np.cross(axis, [0.0, 0.0, 1.0])
        a /= np.linalg.norm(a)
        b = np.cross(axis, a)
        phi = np.linspace(0, 2 * np.pi, samples, endpoint=False)
        # Tangent points: on the sphere, where the ray from the camera grazes it.
        cos_t = yellow.radius / d
        sin_t = np.sqrt(1 - cos_t**2)
        ring = np.outer(np.cos(phi), a) + np.outer(np.sin(phi), b)
        points = centre_w + yellow.radius * (-cos_t * axis + sin_t * ring)
        link1 = self.arm.links[0]
        hidden = points[:, 2] < self.arm.base_height + margin
        above = points[:, 2] > centre_w[2]
        hidden |= above & (np.hypot(points[:, 0], points[:, 1]) < link1.radius + margin)
        uv = cam_mod.project(cam, points)
        centre_uv = cam_mod.project(cam, centre_w)
        angles = np.arctan2(uv[:, 1] - centre_uv[1], uv[:, 0] - centre_uv[0])
        return np.sort(angles[~hidden])

    def outlines(self, frame: ColourFrame) -> dict[Colour, Outline | None]:
        """The sphere colours' outlines in ``frame``, as the fit reads them.

        A crisp frame's boundary pixels (:data:`OUTLINE_POINTS` of them); a blurred
        frame's (:meth:`SoftEdgeSettings.refines
        <armvision.vision.soft_edges.SoftEdgeSettings.refines>`) every boundary point,
        its silhouette placed on its ramp (:func:`~armvision.vision.soft_edges.refine_outline`);
        a denoised frame's every boundary point, placed where the sphere's dark meets the
        background (:func:`~armvision.vision.denoised_edges.refine_outline`); a streaked
        wide blur's with each point's modelled streak shift taken out (:meth:`_unstreaked`).
        """
        denoised = self.denoised_edges.refines(frame)
        if not denoised and not self.soft_edges.refines(frame):
            return self._labelled(frame)
        for seen, outlines in self._soft:
            if seen is frame:
                return outlines
        if denoised:
            raw = frame.outlines(SOFT_OUTLINE_POINTS, min_share=self.settings.noisy_min_blob)
            darkest = denoised_edges.darkest_channel(frame)
            refined = {
                colour: None
                if outline is None
                else denoised_edges.refine_outline(
                    frame, darkest, outline, self.denoised_edges, colour
                )
                for colour, outline in raw.items()
            }
        else:
            raw = frame.outlines(SOFT_OUTLINE_POINTS)
            refined = {
                colour: None if outline is None else refine_outline(frame, outline, self.soft_edges)
                for colour, outline in raw.items()
            }
            if not self.soft_edges.wide_blur(frame):
                refined = self._unjpegged(frame, raw, refined)
            refined = self._unblocked(frame, refined)
            if self.soft_edges.wide_blur(frame):
                value = ramps(
                    frame, [o for o in refined.values() if o is not None], self.soft_edges
                )
                self._ramps = [*self._ramps[-1:], (frame, value)]
                if value.streak > self.settings.refit_min_streak:
                    refined = self._unstreaked(frame, refined)
        self._soft = [*self._soft[-1:], (frame, refined)]
        return refined

    def _unblocked(
        self, frame: ColourFrame, refined: dict[Colour, Outline | None]
    ) -> dict[Colour, Outline | None]:
        """A pixelated frame's refined outlines where the scene's edges would be.

        Its blocks show their cells up to a pixel off (ImageNet-C's factor 0.4: cells
        of 2.5 px on blocks of 2 and 3, the image 1/2 px up and left), each edge by its
        own amount; the half-level crossings (edges, not boundary pixel centres) move
        block by block with :meth:`~armvision.vision.block_grid.BlockGrid.unwarp`.
        Frames without a block grid (never JPEG, a blur or a crisp one) as they are.
        """
        grid = frame.block_grid() if self.settings.block_unwarp else None
        if grid is None:
            return refined
        out: dict[Colour, Outline | None] = {}
        for colour, outline in refined.items():
            if outline is None or outline.normals is None or not len(outline.points):
                out[colour] = outline
                continue
            out[colour] = replace(outline, points=grid.unwarp_edges(outline.points))
        return out

    def _unjpegged(
        self,
        frame: ColourFrame,
        raw: dict[Colour, Outline | None],
        refined: dict[Colour, Outline | None],
    ) -> dict[Colour, Outline | None]:
        """A JPEG frame's refined outlines with each corrected sphere's JPEG shift taken out.

        The frame's quality is read off the blocks around the spheres
        (:func:`~armvision.vision.jpeg_synthesis.frame_quality`); a frame that is not
        JPEG (a blur, a pixelation) is left as it is. The silhouette crossings of each
        of ``jpeg.colours``' sphere (its largest blob's and those within twice its
        radius: JPEG's red blobs on the targets are not the red sphere) move back by the
        shift a model of the sphere shows through the same JPEG, read from the same
        labelled points along the same normals
        (:func:`~armvision.vision.jpeg_synthesis.centre_bias`; ``jpeg.background_colours``
        on their own scene around them). Before that, ``jpeg.horizon_colours``' points
        that read the horizon are dropped (:meth:`_off_horizon`).
        """
        js = self.jpeg
        todo: list[tuple[Colour, Outline, Array, Array]] = []
        wanted = (*js.colours, *js.horizon_colours)
        for colour in dict.fromkeys(wanted):
            out, before = refined.get(colour), raw.get(colour)
            if out is None or before is None or before.normals is None:
                continue
            at = out.silhouette.copy()
            if (
                out.blob is not None
                and out.blob_areas is not None
                and out.blob_centroids is not None
            ):
                k = int(np.argmax(out.blob_areas))
                reach = 2.0 * np.sqrt(out.blob_areas[k] / np.pi) + 1.0
                apart = np.linalg.norm(out.blob_centroids - out.blob_centroids[k], axis=1)
                at &= (apart <= reach)[out.blob]
            sil = np.flatnonzero(at)
            if len(sil) >= 8:
                todo.append((colour, out, sil, before.normals[sil]))
        if not todo:
            return refined
        regions = []
        for _, out, sil, _ in todo:
            centre, radius = fit_circle(out.points[sil])
            regions.append(
                block_region(frame.image.shape, centre, radius + js.margin_px, js.block_px)
            )
        quality = frame_quality(frame.image, regions, js)
        if quality is None:
            return refined
        self._jpeg_frames = [*self._jpeg_frames[-1:], frame]
        curvature = self.soft_edges.curvature * frame.edge_sigma**2
        result = dict(refined)
        for colour, out, sil, normals in todo:
            if colour in js.horizon_colours:
                keep = self._off_horizon(frame, raw[colour], out, sil)  # type: ignore[arg-type]
                if not keep.all():
                    silhouette = out.silhouette.copy()
                    silhouette[sil[~keep]] = False
                    out = replace(out, silhouette=silhouette)
                    result[colour] = out
                    sil, normals = sil[keep], normals[keep]
            if colour not in js.colours:
                continue
            labelled = raw[colour].points[sil]  # type: ignore[union-attr]

            def read(
                patch: Array, origin: Array, labelled: Array = labelled, normals: Array = normals
            ) -> tuple[Array, Array]:
                dark = darkest(patch, frame.thresholds.soft_smooth_sigma)
                return image_half_level_points(
                    dark, origin, frame.edge_sigma, labelled, normals, self.soft_edges
                )

            bias = centre_bias(
                frame.image,
                read,
                out.points[sil],
                quality,
                curvature,
                js,
                self._intrinsics,
                colour in js.background_colours,
            )
            if bias is None:
                continue
            points = out.points.copy()
            points[sil] -= bias
            result[colour] = replace(out, points=points)
        return result

    def _off_horizon(self, frame: ColourFrame, raw: Outline, out: Outline, sil: Array) -> Array:
        """Which of silhouette points ``sil`` of a JPEG frame's outline do not read the horizon.

        (len(sil),) bool. A labelled point on or below the horizon
        (:func:`~armvision.vision.jpeg_synthesis.horizon_row`), its profile reaching up
        into the sky: the outside is the ground's near the edge, the sky's further out,
        and the half level falls on the horizon. All True when no horizon is found near
        the sphere or fewer than 8 points would be left.
        """
        js = self.jpeg
        keep = np.ones(len(sil), bool)
        if raw.normals is None or len(sil) < 8:
            return keep
        centre, radius = fit_circle(out.points[sil])
        row = horizon_row(frame.image, centre, radius, js)
        if row is None:
            return keep
        v = raw.points[sil, 1]
        reach = self.soft_edges.reach_sigmas * frame.edge_sigma + self.soft_edges.reach_px
        top = v + reach * np.minimum(raw.normals[sil, 1], 0.0)
        near = (v > row - js.horizon_below_px) & (top < row + js.horizon_band_px)
        if np.count_nonzero(~near) < 8:
            return keep
        return ~near

    def _unstreaked(
        self,
        frame: ColourFrame,
        outlines: dict[Colour, Outline | None],
    ) -> dict[Colour, Outline | None]:
        """A streaked frame's refined outlines with each point's streak shift taken out.

        The streak (:func:`~armvision.vision.soft_edges.streak`) is read off the ramps;
        each silhouette point moves in along its normal by its disc's
        :meth:`~armvision.vision.soft_edges.Streak.crossing_shift` (the disc's radius
        the free circle through the outline's silhouette points), which leaves every
        sphere's points on its outline moved by the straight edges' common shift (the
        yellow's offset takes that out). The frame is marked: its curvature is then 0.
        """
        found = streak(frame, [o for o in outlines.values() if o is not None], self.soft_edges)
        if found is None:
            return outlines
        found = self._matched_sigma(frame, outlines, found)
        out: dict[Colour, Outline | None] = {}
        for colour, outline in outlines.items():
            if outline is None or outline.normals is None:
                out[colour] = outline
                continue
            sil = np.flatnonzero(outline.silhouette)
            if len(sil) < 8:
                out[colour] = outline
                continue
            radius = _free_circle_radius(outline.points[sil])
            shift, _ = found.crossing_shift(
                outline.normals[sil], radius, frame.edge_sigma, self.soft_edges
            )
            points = outline.points.copy()
            points[sil] -= shift[:, None] * outline.normals[sil]
            out[colour] = replace(outline, points=points)
        self._unstreaked_frames = [*self._unstreaked_frames[-1:], frame]
        return out

    def _matched_sigma(
        self, frame: ColourFrame, outlines: dict[Colour, Outline | None], found: Streak
    ) -> Streak:
        """``found`` with its sigma scaled so that its discs' ramps are as wide as seen.

        Each outline's silhouette ramp widths (a quarter to three quarters up) against
        those of its disc streaked by ``found`` (:meth:`Streak.crossing_shift`), fitted
        with one scale through the origin over every outline.
        """
        seen, model = [], []
        for outline in outlines.values():
            if outline is None or outline.normals is None or outline.silhouette.sum() < 8:
                continue
            pts, nrm = outline.points[outline.silhouette], outline.normals[outline.silhouette]
            levels = ramp_levels(frame.darkest, frame.origin, frame.edge_sigma, pts, nrm)
            _, width = found.crossing_shift(
                nrm, _free_circle_radius(pts), frame.edge_sigma, self.soft_edges
            )
            seen.append(levels[3] - levels[1])
            model.append(width)
        if not seen:
            return found
        w, m = np.concatenate(seen), np.concatenate(model)
        good = np.isfinite(m)
        scale = float(w[good] @ m[good]) / max(float(m[good] @ m[good]), 1e-9)
        return Streak(found.direction, found.sigma_px * float(np.clip(scale, 0.5, 2.0)))

    def ramps(self, frame: ColourFrame) -> Ramps | None:
        """A wide blur's (``wide_blur``) :func:`~armvision.vision.soft_edges.ramps`.

        None for any other frame.
        """
        if not self.soft_edges.wide_blur(frame):
            return None
        for seen, value in self._ramps:
            if seen is frame:
                return value
        found = [o for o in self.outlines(frame).values() if o is not None]
        for seen, value in self._ramps:
            if seen is frame:  # outlines() measured them
                return value
        value = ramps(frame, found, self.soft_edges)
        self._ramps = [*self._ramps[-1:], (frame, value)]
        return value

    def jpegged(self, frame: ColourFrame) -> bool:
        """Whether ``frame``'s JPEG quality was read off it (by its :meth:`outlines`)."""
        return any(seen is frame for seen in self._jpeg_frames)

    def streaked(self, frame: ColourFrame) -> bool:
        """Whether ``frame`` is blurred wide (``wide_blur``) and along one direction.

        Its :meth:`ramps`' streak above ``FitSettings.refit_min_streak`` (a motion
        streak's 0.2-0.5, a defocus's under 0.1, measured at severities 1 to 3).
        """
        found = self.ramps(frame)
        return found is not None and found.streak > self.settings.refit_min_streak

    def _labelled(self, frame: ColourFrame) -> dict[Colour, Outline | None]:
        """The labelled boundary pixels (:data:`OUTLINE_POINTS`) of ``frame``.

        In a denoised frame without the blobs under ``noisy_min_blob`` of their colour's
        largest (what the median filter leaves of the noise).
        """
        if frame.conditioning.passes:
            return frame.outlines(OUTLINE_POINTS, min_share=self.settings.noisy_min_blob)
        return frame.outlines(OUTLINE_POINTS)

    def inset(self, frame: ColourFrame) -> float:
        """How far inside the true outline the points lie before the blur's curvature, px.

        ``boundary_inset_px`` for boundary pixel centres; 0 for a refined frame's
        half-level crossings; a denoised frame's ``DenoisedEdgeSettings.inset_px``.
        """
        if self.denoised_edges.refines(frame):
            return self.denoised_edges.inset_px
        return 0.0 if self.soft_edges.refines(frame) else self.settings.boundary_inset_px

    def yellow_points(
        self, frame: ColourFrame, index: int, *, refined: bool | None = None
    ) -> Array | None:
        """The yellow sphere's silhouette points in camera ``index``, (N, 2) px.

        Only those in the directions where the fixed base and link 1 never hide its
        outline (refined, also clear of them by the blur's reach); None with fewer than 8.
        ``refined``: read the refined outline (None: where the frame is refined, soft or
        denoised), or the labelled boundary pixels.
        """
        if refined is None:
            refined = self.soft_edges.refines(frame) or self.denoised_edges.refines(frame)
        outlines = self.outlines(frame) if refined else self._labelled(frame)
        outline = outlines[SPHERE_COLOUR["yellow"]]
        if outline is None:
            return None
        centre, radius = self._yellow[index]
        points = outline.points[outline.silhouette]
        if len(points) < 8:
            return None
        angles = np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0])
        arc = self._yellow_arcs[index]

        def in_arc(a: Array) -> Array:
            # The direction lies in the visible arc (within one sample step).
            pos = np.clip(np.searchsorted(arc, a), 1, len(arc) - 1)
            near = np.minimum(np.abs(arc[pos] - a), np.abs(arc[pos - 1] - a))
            return near < 2 * np.pi / 180

        keep = in_arc(angles)
        if refined:
            e = self.soft_edges
            reach = e.yellow_clear_sigmas * frame.edge_sigma + e.yellow_clear_px
            reach /= max(float(radius), 1.0)
            for side in (-reach, reach):
                keep &= in_arc((angles + side + np.pi) % (2 * np.pi) - np.pi)
        points = points[keep]
        return points if len(points) >= 8 else None

    def offset(self, frame: ColourFrame, index: int) -> Array | None:
        """The robot's image offset in camera ``index`` from the yellow sphere, px."""
        centre, radius = self._yellow[index]
        curvature = self.curvature(frame) / max(float(radius), 1.0)
        if self.soft_edges.refines(frame):
            points = self.yellow_points(frame, index)
            if points is not None:
                return self._robust_offset(points, centre, float(radius) - curvature)
            # Too little of the refined outline is clear of the base and link 1: the
            # labelled boundary pixels (a blurred frame's offset can be several px).
        # A denoised frame's placed outline (its dark lower rim, which the labels lose);
        # otherwise the labelled boundary pixels.
        denoised = self.denoised_edges.refines(frame)
        points = self.yellow_points(frame, index, refined=denoised)
        if points is None:
            return None
        inset = float(radius) - self.inset(frame) - curvature
        if frame.conditioning.changed:
            # A denoised or level-stretched frame: what noise left of yellow elsewhere
            # (on the ground, on the orange targets) or a stretched low contrast labels
            # yellow (a black link's edge beside the green sphere: camera 1's offset
            # 81 px off at contrast severity 3) is no part of the outline, and far points
            # would carry the fit before any pass could drop them.
            near = np.abs(np.linalg.norm(points - centre, axis=1) - inset)
            points = points[near <= self.settings.noisy_offset_band_px]
            if len(points) < 8:
                return None
        delta = fit_circle_shift(points, centre, inset)
        # One robust pass: drop points more than 1.5 px off the shifted circle.
        dist = np.abs(np.linalg.norm(points - centre - delta, axis=1) - inset)
        inliers = dist < 1.5
        if not inliers.all() and np.count_nonzero(inliers) >= 8:
            delta = fit_circle_shift(points[inliers], centre, inset)
        return delta

    def _robust_offset(self, points: Array, centre: Array, radius: float) -> Array:
        """The offset from a refined frame's yellow points, robustly.

        :func:`fit_circle_shift` repeated (up to three times) on the points within
        ``max(0.5 px, 3 robust sigmas)`` of the last shifted circle: the ramps' stray
        crossings (JPEG's ringing, a link's blurred black) are few but far.
        """
        inliers = np.ones(len(points), bool)
        delta = np.zeros(2)
        for _ in range(3):
            delta = fit_circle_shift(points[inliers], centre, radius)
            dist = np.abs(np.linalg.norm(points - centre - delta, axis=1) - radius)
            spread = 1.4826 * float(np.median(dist[inliers]))
            new = dist < max(0.5, 3.0 * spread)
            if np.count_nonzero(new) < 8 or np.array_equal(new, inliers):
                break
            inliers = new
        return delta

    def curvature(self, frame: ColourFrame) -> float:
        """``soft_curvature edge_sigma^2`` of a frame, px^2 (0 for sharp edges).

        A refined frame's (its crossings') coefficient is the soft edges' ``curvature``; a
        wide blur's is ``wide_curvature`` on its :meth:`ramps`' sigma, or when streaked
        ``streak_curvature`` on ``edge_sigma``; 0 for a streaked frame whose points had
        their modelled streak shift taken out (:meth:`_unstreaked`).
        """
        found = self.ramps(frame)
        if found is not None:
            if any(seen is frame for seen in self._unstreaked_frames):
                return 0.0
            if found.streak > self.settings.refit_min_streak:
                return self.soft_edges.streak_curvature * frame.edge_sigma**2
            return self.soft_edges.wide_curvature * found.sigma_px**2
        if self.soft_edges.refines(frame):
            return self.soft_edges.curvature * frame.edge_sigma**2
        return self.settings.soft_curvature * frame.edge_sigma**2 if frame.soft else 0.0

    # -- which blobs are the sphere --------------------------------------------------------

    def _sphere_tethers(self) -> dict[int, tuple[int | None, float]]:
        """The moving spheres held at a fixed distance from something seen or fixed, m.

        Sphere index -> (the sphere it is measured from, or None for joint 2, which the
        base holds fixed; the distance): the blue sphere is ``offset`` from joint 2 along
        ``R2 z``, the red one ``l4`` less the offsets' difference from the green (both
        offsets run along link 4). Measured at the zero pose (the same at any pose,
        ``tests/vision/test_joints_jpeg.py``). The green sphere has no such tether (its
        distance from joint 2 changes with q4).
        """
        centres = kinematics.sphere_centres(self.arm, np.zeros(4)) + BASE_IN_WORLD
        return {
            1: (None, float(np.linalg.norm(centres[1] - self._j2_world))),
            3: (2, float(np.linalg.norm(centres[3] - centres[2]))),
        }

    def consistent_blobs(
        self, outlines: list[dict[Colour, Outline | None]], offsets: list[Array]
    ) -> list[dict[Colour, Outline | None]]:
        """Each moving sphere's outlines with only the blobs that are that sphere.

        Where a moving sphere's colour has more than one blob in either view (soft
        frames' outlines carry their blobs), every pair of blob centroids (one per
        camera, offset-corrected) is triangulated; the pair scored best by its
        reprojection error and, in px at its depth, how far its centre is from its
        tether's distance (:meth:`_sphere_tethers`, where it has one) is the sphere. In
        each view the blobs within twice the sphere's image radius of that pair's blob are kept (a
        sphere a link cuts in two), the others dropped. Outlines without blobs, or a
        sphere seen in one view only, are left as they are.

        Parameters
        ----------
        outlines : list of dict
            Per camera, colour to outline (not modified).
        offsets : list of ndarray, shape (2,), px
            The robot's image offset in each camera.

        Returns
        -------
        list of dict
        """
        out = [dict(o) for o in outlines]
        seen: dict[int, Array] = {}  # sphere -> its centre, world, where triangulated
        for s in (1, 2, 3):
            colour = SPHERE_COLOUR[SPHERES[s]]
            views = [out[c][colour] for c in range(2)]
            if any(v is None or v.blob_centroids is None for v in views):
                continue
            cands = [v.blob_centroids - offsets[c] for c, v in enumerate(views)]  # type: ignore[union-attr]
            n0, n1 = len(cands[0]), len(cands[1])
            tri = cam_mod.triangulate(
                self.cameras, (np.repeat(cands[0], n1, axis=0), np.tile(cands[1], (n0, 1)))
            )
            score = tri.residual_px
            anchor_sphere, length = self._tethers.get(s, (None, np.nan))
            anchor = self._j2_world if anchor_sphere is None else seen.get(anchor_sphere)
            if anchor is not None and np.isfinite(length):
                miss = np.abs(np.linalg.norm(tri.p_world - anchor, axis=1) - length)
                depth = np.linalg.norm(tri.p_world - self.cameras[0].C, axis=1)
                score = np.hypot(score, miss * self.cameras[0].f / np.maximum(depth, 1e-9))
            best = int(np.argmin(score))
            seen[s] = tri.p_world[best]
            if n0 == n1 == 1:
                continue
            for c, k in ((0, best // n1), (1, best % n1)):
                view = views[c]
                assert view is not None and view.blob_centroids is not None
                rho = float(cam_mod.project_sphere(self.cameras[c], seen[s], self.radii[s])[1])
                apart = np.linalg.norm(view.blob_centroids - view.blob_centroids[k], axis=1)
                out[c][colour] = view.blobs_only(apart <= 2.0 * rho + 1.0)
        return out

    # -- observations ---------------------------------------------------------------------

    def near_ground(self, centres_base: Array) -> Array:
        """Which spheres come within ``ground_margin_m`` of the ground, (4,) bool.

        ``centres_base`` (4, 3) are their centres, base frame.
        """
        z_world = centres_base[:, 2] + BASE_IN_WORLD[2]
        return z_world - self.radii < self.settings.ground_margin_m

    def _hidden_by_ground(self, c: int, points: Array, centre_world: Array, radius: float) -> Array:
        """Outline points where the ground, not the sphere's edge, bounds the blob.

        The ground plane hides whatever of a sphere dips below z = 0 (the red sphere can,
        with link 4 pointing down). Such a point's ray meets the ground inside the sphere
        (give or take a margin); a true silhouette ray grazes the sphere above it.
        """
        origin, direction = cam_mod.back_project(self.cameras[c], points)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -origin[2] / direction[:, 2]
        hit = origin + s[:, None] * direction
        inside = np.linalg.norm(hit - centre_world, axis=1) < radius + 0.15
        return inside & (s > 0)

    def observations(
        self,
        frames: tuple[ColourFrame, ColourFrame],
        offsets: list[Array],
        guess_base: Array,
        shift: Array | None = None,
    ) -> tuple[Observations, Array]:
        """Silhouette points of every sphere view.

        ``guess_base`` (4, 3) are the sphere centres the ground's occlusion is judged from;
        ``shift`` (2, 4) rad as :class:`Observations`.
        """
        guess_world = guess_base + BASE_IN_WORLD
        near_ground = self.near_ground(guess_base)
        points, camera, sphere = [], [], []
        centres = np.full((2, 4, 2), np.nan)
        used = np.zeros((4, 2), bool)
        visible = np.zeros((4, 2), bool)
        per_camera = [self.outlines(frame) for frame in frames]
        if any(self.soft_edges.refines(frame) for frame in frames):
            per_camera = self.consistent_blobs(per_camera, offsets)
        for c, (outlines, offset) in enumerate(zip(per_camera, offsets, strict=True)):
            for s in range(4):
                outline: Outline | None = outlines[SPHERE_COLOUR[SPHERES[s]]]
                if outline is None or outline.area < self.settings.min_area_px:
                    continue
                visible[s, c] = True
                if s == 0:
                    continue
                sil = outline.points[outline.silhouette] - offset
                if near_ground[s]:
                    sil = sil[~self._hidden_by_ground(c, sil, guess_world[s], self.radii[s])]
                if len(sil) < self.settings.min_silhouette_points:
                    continue
                used[s, c] = True
                points.append(sil)
                camera.append(np.full(len(sil), c))
                sphere.append(np.full(len(sil), s))
                centres[c, s] = outline.centroid - offset
        curvature = inset = None
        if any(frame.soft for frame in frames):
            curvature = np.array([self.curvature(frame) for frame in frames])
            inset = np.array([self.inset(frame) for frame in frames])
        elif any(self.denoised_edges.refines(frame) for frame in frames):
            inset = np.array([self.inset(frame) for frame in frames])
        if points:
            obs = Observations(
                np.concatenate(points),
                np.concatenate(camera),
                np.concatenate(sphere),
                centres,
                used,
                shift,
                curvature,
                inset,
            )
        else:
            empty = np.zeros(0, int)
            obs = Observations(
                np.zeros((0, 2)), empty, empty, centres, used, shift, curvature, inset
            )
        return obs, visible


def _free_circle_radius(points: Array) -> float:
    """The radius of the circle (free centre) through ``points`` (N, 2), px, at least 1.

    :func:`~armvision.vision.fitting.fit_circle`'s (Kasa's fit).
    """
    return max(fit_circle(points)[1], 1.0)
