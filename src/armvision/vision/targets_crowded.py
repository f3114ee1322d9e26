"""The target detector's search among orange blobs taken one by one.

When the fit over every orange point of the two views is not trusted (orange that is
neither target, or a target cut off from its blob), :class:`BlobSearch` looks at the
views' blobs one at a time (:func:`~armvision.vision.targets_views.blobs_of`, each with
its own silhouette points and circles): the sphere is the circle pair one triangulated
sphere predicts in both views, the box the blob pair whose triangulated box predicts both
centroids and extents, either possibly seen in one view only, and the fit uses only their
blobs' points, less those more than ``trim_px`` off (orange touching them).
:class:`~armvision.vision.targets.TargetDetector` calls it and makes the estimate.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from armvision.camera import triangulate
from armvision.vision import targets_checks as checks
from armvision.vision.segment import ColourFrame
from armvision.vision.targets_model import Centres, Fit
from armvision.vision.targets_start import FreshStarts
from armvision.vision.targets_views import Blob, Circle, blobs_of

if TYPE_CHECKING:
    pass

Array = np.ndarray


class BlobSearch:
    """Both targets among the orange blobs of two views, one blob at a time.

    Parameters
    ----------
    starts : FreshStarts
        The detector's fresh starts: its cameras, geometry, settings (of these
        ``pair_tolerance_px``, ``box_pair_tolerance_px``, ``trim_px``,
        ``min_seen_points`` and what :func:`blobs_of` reads) and model, and where one
        view or a pair of views puts each object.
    """

    def __init__(self, starts: FreshStarts) -> None:
        self.starts = starts
        self.settings = starts.settings
        self._model = starts.model

    def fit(self, frames: tuple[ColourFrame, ColourFrame], shift: Array | None) -> Fit | None:
        """Both objects among the views' orange blobs taken one by one (None: not found).

        Each blob keeps its own silhouette points (:func:`blobs_of`). The sphere is the
        pair of circles, one per view, that one triangulated sphere predicts (centres and
        radii, ``pair_tolerance_px``); the box the pair of blobs, one per view, whose
        centroids triangulate to a box predicting both blobs' extents
        (``box_pair_tolerance_px``). The fit uses only those blobs' points, less any
        more than ``trim_px`` off the fitted outlines (orange that touches them), then
        the usual checks (:func:`~armvision.vision.targets_checks.checked`).
        """
        st = self.settings
        blobs = [blobs_of(frame, st) for frame in frames]
        if min(len(b) for b in blobs) < 1:
            return None
        circles = [[(c, i) for i, b in enumerate(bs) for c in b.circles] for bs in blobs]
        sphere = self._sphere_pair(circles)
        taken: list[set[int]] = [set(), set()]
        start_sphere = None
        held: list[Circle | None] = [None, None]
        if sphere is not None:
            start_sphere, (a, b) = sphere
            held = [a[0], b[0]]
            taken = [{a[1]}, {b[1]}]
        parts = self._box_parts(blobs, held)
        start_box = None
        box = self._box_pair(parts)
        if box is not None:
            start_box, (i, j) = box
            taken[0].add(i)
            taken[1].add(j)
        else:
            box_single = self._box_single(parts)
            if box_single is not None:
                start_box, c, i = box_single
                taken[c].add(i)
        if sphere is None:
            # Seen in one view only (merged with other orange, or hidden, in the other):
            # its best-covered circle, at the distance its size gives; never one on the
            # box's blob (a box alone must not grow a sphere behind it).
            others = [
                [ci for ci in cs if ci[1] not in t] for cs, t in zip(circles, taken, strict=True)
            ]
            single = self._sphere_single(others)
            if single is not None:
                start_sphere, c, (circle, i) = single
                taken[c].add(i)
        if start_sphere is None and start_box is None:
            return None
        pts = [
            np.concatenate([bs[k].points for k in sorted(t)]) if t else np.zeros((0, 2))
            for bs, t in zip(blobs, taken, strict=True)
        ]
        points = np.concatenate(pts)
        view = np.repeat([0, 1], [len(p) for p in pts])
        if not len(points):
            return None
        start: Centres = (start_sphere, start_box)
        tries = [start]
        if start_sphere is not None and start_box is not None:
            # One of them where no position works (a background-grey shape over part of
            # it gives it a false outline): the other alone.
            tries += [(start_sphere, None), (None, start_box)]
        for centres in tries:
            fit = self.trimmed_fit(points, view, centres, shift)
            if fit is None:
                continue
            checked = checks.checked(self._model, fit[0], fit[1], fit[2], frames, shift)
            if checked is not None:
                return checked
        return None

    def trimmed_fit(
        self, points: Array, view: Array, centres: Centres, shift: Array | None
    ) -> tuple[Fit, Array, Array] | None:
        """The fit from ``centres`` on the points within ``trim_px`` of their outlines.

        The starts are within a pixel or two: points farther off are other orange
        (touching a target's blob), left out before the fit and again after it. Returns
        the fit and the points and views it used; None with too few left.
        """
        st = self.settings
        fit = None
        for _ in range(2):
            r, _, _ = self._model.residuals(points, view, self._model.image(centres, shift=shift))
            keep = np.abs(r) <= st.trim_px
            if keep.sum() < 2 * st.min_seen_points:
                return None
            points, view = points[keep], view[keep]
            fit = self._model.fit(points, view, centres, shift)
            centres = fit.centres
        assert fit is not None
        return fit, points, view

    def box_start(self, blobs: list[list[Blob]], held: list[Circle | None]) -> Array | None:
        """The box's start (world) among the views' ``blobs``, outside the ``held`` circles.

        The blob pair whose triangulated box predicts both centroids and extents, else
        the one blob whose box on its ray predicts its own (:meth:`fit`'s box); None
        without one.
        """
        parts = self._box_parts(blobs, held)
        pair = self._box_pair(parts)
        if pair is not None:
            return pair[0]
        single = self._box_single(parts)
        return None if single is None else single[0]

    def _sphere_pair(
        self, circles: list[list[tuple[Circle, int]]]
    ) -> tuple[Array, tuple[tuple[Circle, int], tuple[Circle, int]]] | None:
        """The sphere's centre (world) and its circle pair (with blob indices), or None."""
        pairs = [(a, b) for a in circles[0] for b in circles[1]]
        if not pairs:
            return None
        uv1 = np.array([a[0].centre for a, _ in pairs])
        uv2 = np.array([b[0].centre for _, b in pairs])
        p = triangulate(self.starts.cameras, (uv1, uv2)).p_world
        radius = np.array([[a[0].radius, b[0].radius] for a, b in pairs])
        error = self.starts.sphere_pair_error(p, np.stack([uv1, uv2], axis=1), radius)
        j = int(np.argmin(error))
        if error[j] > self.settings.pair_tolerance_px:
            return None
        return p[j], pairs[j]

    def _sphere_single(
        self, circles: list[list[tuple[Circle, int]]]
    ) -> tuple[Array, int, tuple[Circle, int]] | None:
        """The best-covered circle of either view (at least half covered) as the sphere.

        Returns its centre (world) on the circle's ray at the distance its radius gives,
        the view and the circle with its blob; None without one.
        """
        best: tuple[int, Circle, int] | None = None
        for c, view_circles in enumerate(circles):
            for circle, i in view_circles:
                if circle.cover >= 0.5 and (best is None or circle.cover > best[1].cover):
                    best = (c, circle, i)
        if best is None:
            return None
        c, circle, i = best
        return self.starts.sphere_on_ray(c, circle), c, (circle, i)

    def _box_single(self, parts: list[list[tuple[int, Array]]]) -> tuple[Array, int, int] | None:
        """The box in one view only (the other's merged with other orange), or None.

        The blob whose box, at the distance its height gives, predicts its centroid and
        extent best (within ``box_pair_tolerance_px``). Returns the centre (world), the
        view and the blob; None without one.
        """
        best, best_error = None, self.settings.box_pair_tolerance_px
        for c, view_parts in enumerate(parts):
            for i, part in view_parts:
                centroid = part.mean(axis=0)
                p = self.starts.box_on_ray(c, part)
                if not self._model.in_front(p):
                    continue
                image = self._model.image((None, p))
                assert image.box is not None
                corners = image.box.corners[c]
                error = np.concatenate(
                    [
                        corners.mean(axis=0) - centroid,
                        np.ptp(part, axis=0) + 1.0 - np.ptp(corners, axis=0),
                    ]
                )
                rms = float(np.sqrt(np.mean(error**2)))
                if rms < best_error:
                    best, best_error = (p, c, i), rms
        return best

    def _box_parts(
        self, blobs: list[list[Blob]], held: list[Circle | None]
    ) -> list[list[tuple[int, Array]]]:
        """Per view, each blob's boundary outside the sphere's circle, with its index."""
        st = self.settings
        parts: list[list[tuple[int, Array]]] = []
        for bs, circle in zip(blobs, held, strict=True):
            view_parts = []
            for i, blob in enumerate(bs):
                boundary = blob.boundary
                if circle is not None:
                    d = boundary - circle.centre
                    boundary = boundary[np.einsum("ij,ij->i", d, d) > (circle.radius + 1.5) ** 2]
                if len(boundary) >= st.min_seen_points:
                    view_parts.append((i, boundary))
            parts.append(view_parts)
        return parts

    def _box_pair(
        self, parts: list[list[tuple[int, Array]]]
    ) -> tuple[Array, tuple[int, int]] | None:
        """The box's centre (world) and its blob pair, or None.

        Pairs of blobs' boundaries (:meth:`_box_parts`), one per view, scored by how
        well the box at their triangulated centroids predicts both centroids and both
        extents (RMS, px).
        """
        st = self.settings
        pairs = [(a, b) for a in parts[0] for b in parts[1]]
        if not pairs:
            return None
        uv1 = np.array([a[1].mean(axis=0) for a, _ in pairs])
        uv2 = np.array([b[1].mean(axis=0) for _, b in pairs])
        p = triangulate(self.starts.cameras, (uv1, uv2)).p_world
        best, best_error = None, st.box_pair_tolerance_px
        for k, (a, b) in enumerate(pairs):
            if not self._model.in_front(p[k]):
                continue
            image = self._model.image((None, p[k]))
            assert image.box is not None
            corners = image.box.corners  # (2, 8, 2)
            error = []
            for c, (uv, part) in enumerate(((uv1[k], a[1]), (uv2[k], b[1]))):
                predicted = corners[c].mean(axis=0)
                extent = np.ptp(corners[c], axis=0)
                error.extend(predicted - uv)
                error.extend(np.ptp(part, axis=0) + 1.0 - extent)
            rms = float(np.sqrt(np.mean(np.square(error))))
            if rms < best_error:
                best, best_error = (p[k], (a[0], b[0])), rms
        return best
