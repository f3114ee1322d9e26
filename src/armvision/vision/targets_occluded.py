"""The target detector's second look for an object it lost: partly hidden by sky-coloured things.

The detector's checks (:mod:`armvision.vision.targets_checks`) reject any object whose
predicted inside shows background, and its sphere candidates must have a filled disc
(:func:`~armvision.vision.targets_views.find_circles`): what hides an object is taken
to be darker or more colourful than the sky. Two things break that:

- a shape of the sky's own grey over part of an object (a disc or bar in front of it)
  cuts it with an outline that looks like its true silhouette, and the part it hides is
  background;
- in a denoised image the shaded side of a target loses its colour's saturation and
  reads as background too (the sphere keeps its lit half, a cap).

Either way the object is still plainly there in the view: the remaining part's own
outline (an arc of the sphere's circle, the box's edges) lies where the object's
predicted image says. :class:`OccludedSearch` looks again, only for an object the search
lost, with the background tests relaxed (``occluded_background_probes`` of the probes
may be background, up to about half of a disc) and only on the points within
``trim_px`` of the outlines (the false outline that cuts the object is left out). The
object it finds is flagged: how much of it is hidden is not known.

Its starts put an object seen in one view on that view's ray, at the distance its image
size gives; a cut or merged image (a denoised sphere's cap, 25-30 % too small; an orange
bar across it) puts it 1-3 m off there, and the fit slides to other orange 20-30 px off
in the other view. So last, each such object is tried where, along its ray, the other
view's orange boundary lies on its predicted outline (:meth:`OccludedSearch._along_ray`):
a real target's remaining arcs or edges are where its known size says in both views, a
flat drawing's are not.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from itertools import chain
from typing import TYPE_CHECKING

import numpy as np

from armvision.vision import targets_checks as checks
from armvision.vision.segment import ColourFrame
from armvision.vision.targets_crowded import BlobSearch
from armvision.vision.targets_model import (
    BOX,
    CORNER_SIGNS,
    SPHERE,
    Centres,
    Fit,
    ObjectImages,
    TargetModel,
)
from armvision.vision.targets_start import FreshStarts
from armvision.vision.targets_views import RING, Blob, Circle, View, background, blobs_of, view_of

if TYPE_CHECKING:
    from armvision.vision.targets_settings import TargetSettings

Array = np.ndarray


class OccludedSearch:
    """An object the detector lost, found again with the background tests relaxed.

    Parameters
    ----------
    starts : FreshStarts
        The detector's fresh starts (its cameras, geometry, settings and model). Of the
        settings: ``occluded_background_probes``, ``occluded_hidden_probes``,
        ``occluded_outline_share``, ``occluded_max_move_m``, ``ray_step_m``, ``trim_px``,
        ``min_seen_points`` and what the starts and views read.
    """

    def __init__(self, starts: FreshStarts) -> None:
        st: TargetSettings = starts.settings
        self.settings = replace(st, max_background_probes=st.occluded_background_probes)
        self._model = TargetModel(starts.stack, self.settings, starts.geometry)
        self._starts = FreshStarts(
            starts.cameras, starts.stack, starts.geometry, self.settings, self._model
        )
        self._trim = BlobSearch(self._starts)

    def fit(
        self, frames: tuple[ColourFrame, ColourFrame], found: Centres, shift: Array | None
    ) -> Fit | None:
        """Both objects: those ``found`` (world; None: lost) kept, the lost found again.

        The starts (:meth:`_all_starts`, then :meth:`_ray_starts`), each with the found
        objects where they were; a start's fit, on the views' blob points within
        ``trim_px`` of its outlines, is taken when

        - no object's inside is more than ``occluded_background_probes`` background in
          both views, and each is seen in a view that does not contradict it (the other
          may hide all but a sliver of it: its distance then rests on its image in the
          one view);
        - a view that contradicts a lost object has no more than
          ``occluded_hidden_probes`` of its probes on background, and
          ``occluded_outline_share`` as many of its outline's points as the other view;
        - a lost object has some orange near its image in both views, and a lost
          sphere an image radius a target sphere may have (``blob_radius_px``);
        - a found object moved no more than ``occluded_max_move_m``;
        - neither object's image centre lies inside the other's (a box's corners lie
          on a circle);
        - and, from a start of :meth:`_ray_starts`, a lost object is seen in both views
          (it was placed where both show its outline; specks of noise by the robot's
          base made a box 7.8 m off, seen in one).

        None when no start gives one.
        """
        st = self.settings
        lost = [k for k in (SPHERE, BOX) if found[k] is None]
        if not lost:
            return None
        views = [view_of(frame, st) for frame in frames]
        blobs = [blobs_of(frame, st) for frame in frames]
        # Each blob's own points (``blob_points``): large orange shapes that are neither
        # target would take most of the view's ``outline_points``.
        pts = [np.concatenate([b.points for b in bs]) if bs else np.zeros((0, 2)) for bs in blobs]
        points = np.concatenate(pts)
        view = np.repeat([0, 1], [len(p) for p in pts])
        boundary = [
            np.concatenate([b.boundary for b in bs]) if bs else np.zeros((0, 2)) for bs in blobs
        ]
        if not len(points):
            return None
        starts = chain(
            ((start, False) for start in self._all_starts(views, blobs, found)),
            ((start, True) for start in self._ray_starts(views, blobs, found, frames, boundary)),
        )
        for start, both in starts:
            if any(start[k] is None for k in lost):
                continue
            centres = (
                start[SPHERE] if found[SPHERE] is None else found[SPHERE],
                start[BOX] if found[BOX] is None else found[BOX],
            )
            trimmed = self._trim.trimmed_fit(points, view, centres, shift)
            if trimmed is None:
                continue
            fit = trimmed[0]
            if both and not all(checks.seen(fit, st)[k].all() for k in lost):
                continue  # placed where both views show it, or not at all
            if self._accepts(fit, frames, found, boundary):
                return fit
        return None

    def _all_starts(
        self, views: list[View], blobs: list[list[Blob]], found: Centres
    ) -> Iterator[Centres]:
        """Starts for the lost objects, most plausible first.

        A lost box among the blobs one by one, outside the found sphere's image
        (:meth:`~armvision.vision.targets_crowded.BlobSearch.box_start`: specks of
        noise and orange shapes that are neither target would move the centroid of
        all the orange boundary); the fresh starts; every other circle of either view
        alone (orange that is neither target brings circles of its own, and the
        sphere's may come third or later), then every blob's.
        """
        if found[BOX] is None and found[SPHERE] is not None:
            image = self._model.image((found[SPHERE], None))
            assert image.sphere is not None
            held: list[Circle | None] = [
                Circle(image.sphere.uv[c], float(image.sphere.rho[c]), 1.0) for c in range(2)
            ]
            box = self._trim.box_start(blobs, held)
            if box is not None:
                yield found[SPHERE], box
        yield from self._starts.starts(views)
        singles = sorted(
            ((circle, c) for c, v in enumerate(views) for circle in v.circles),
            key=lambda cc: -cc[0].cover,
        )
        for circle, c in singles[2:]:
            yield self._starts.sphere_on_ray(c, circle), None
        # Large orange shapes take most of a view's points: each blob's own circles.
        for c, view_blobs in enumerate(blobs):
            for blob in view_blobs:
                for circle in blob.circles:
                    yield self._starts.sphere_on_ray(c, circle), None

    def _ray_starts(
        self,
        views: list[View],
        blobs: list[list[Blob]],
        found: Centres,
        frames: tuple[ColourFrame, ColourFrame],
        boundaries: list[Array],
    ) -> Iterator[Centres]:
        """Starts for the lost objects where both views show their outlines.

        Each circle of either view (and of its blobs), best covered first, as the lost
        sphere, and each blob as the lost box, at the distance along its ray where the
        other view's orange boundary lies on its predicted outline (:meth:`_along_ray`):
        the image size alone puts an object seen in one view 1-3 m off.
        """
        if found[SPHERE] is None:
            circles = sorted(
                [(circle, c) for c, v in enumerate(views) for circle in v.circles]
                + [(circle, c) for c, bs in enumerate(blobs) for b in bs for circle in b.circles],
                key=lambda cc: -cc[0].cover,
            )
            for circle, c in circles:
                start = self._starts.sphere_on_ray(c, circle)
                p = self._along_ray(SPHERE, c, start, frames, boundaries)
                if p is not None:
                    yield p, None
        if found[BOX] is None:
            for c, view_blobs in enumerate(blobs):
                for blob in view_blobs:
                    if len(blob.boundary) < self.settings.min_seen_points:
                        continue
                    start = self._starts.box_on_ray(c, blob.boundary)
                    p = self._along_ray(BOX, c, start, frames, boundaries)
                    if p is not None:
                        yield found[SPHERE], p

    def _along_ray(
        self,
        k: int,
        c: int,
        p: Array,
        frames: tuple[ColourFrame, ColourFrame],
        boundaries: list[Array],
    ) -> Array | None:
        """Object ``k`` on camera ``c``'s ray through ``p`` (world), where both views show it.

        Distances between ``slide_range`` times ``p``'s, in steps of ``ray_step_m``;
        at each, the object's predicted outline in both views (the sphere's circle, the
        box's bounding rectangle) and ``boundaries``' points (each view's orange) within
        ``seen_tolerance_px`` of it, counted. A distance counts when the other view has
        ``min_seen_points`` of them and neither view is background at more than
        ``occluded_background_probes`` of the probes inside the object (the centre and
        16 round it, ``probe_fraction`` of the way to its outline). The distance with
        the most, or None. A merged or cut blob (an orange shape over a target, a denoised target's
        lost side) still shows an arc or the edges of the object's true outline, where
        its known size says they are in both views.
        """
        st, stack, geometry = self.settings, self._model.stack, self._model.geometry
        low, high = st.slide_range
        count = int((high - low) * np.linalg.norm(p - stack.centre[c]) / st.ray_step_m)
        scale = np.linspace(low, high, max(count, 1) + 1)
        q = stack.centre[c] + scale[:, None] * (p - stack.centre[c])  # (K, 3), world
        x = stack.to_camera(q)  # (2, K, 3)
        ok = np.all(x[..., 2] > 1.0, axis=0)
        if not ok.any():
            return None
        q, x = q[ok], x[:, ok]
        if k == SPHERE:
            uv, rho = stack.sphere_image(x, geometry.sphere_radius)  # (2, K, 2), (2, K)
            half = np.stack([rho, rho], axis=-1)
        else:
            corners = stack.pixels(
                stack.to_camera(q[:, None, :] + CORNER_SIGNS * (np.asarray(geometry.box_size) / 2))
            )  # (2, K, 8, 2)
            lo, hi = corners.min(axis=2), corners.max(axis=2)
            uv, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        total = np.zeros(len(q), np.intp)
        other = np.zeros(len(q), np.intp)
        for v in range(2):
            near = _near_path(boundaries[v], uv[v], float(half[v].max()) + 2 * st.trim_px)
            if not len(near):
                continue
            d = near[None, :, :] - uv[v][:, None, :]  # (K, N, 2)
            if k == SPHERE:
                dist = np.sqrt(np.sum(d**2, axis=-1)) - rho[v][:, None]
            else:
                out = np.abs(d) - half[v][:, None, :]
                dist = np.where(
                    np.all(out <= 0, axis=-1),
                    out.max(axis=-1),
                    np.sqrt(np.sum(np.maximum(out, 0.0) ** 2, axis=-1)),
                )
            on = np.count_nonzero(np.abs(dist) <= st.seen_tolerance_px, axis=1)
            total += on
            if v != c:
                other = on
        # The probes only where the other view shows enough outline, most outline first.
        order = np.flatnonzero(other >= st.min_seen_points)
        if not len(order):
            return None
        order = order[np.argsort(-total[order], kind="stable")]
        empty = np.zeros(len(order), bool)
        pattern = st.probe_fraction * np.vstack([[0.0, 0.0], RING])  # (17, 2)
        for v, frame in enumerate(frames):
            probes = uv[v][order, None, :] + half[v][order, None, :] * pattern  # (K', 17, 2)
            bg = background(frame, probes.reshape(-1, 2), grey=True).reshape(len(order), -1)
            empty |= bg.sum(axis=1) > st.occluded_background_probes
        if empty.all():
            return None
        return q[order[int(np.argmin(empty))]]

    def _accepts(
        self,
        fit: Fit,
        frames: tuple[ColourFrame, ColourFrame],
        found: Centres,
        boundary: list[Array],
    ) -> bool:
        """The conditions of :meth:`fit` on one start's fit."""
        st = self.settings
        sphere, box = fit.centres
        if sphere is None or box is None:
            return False
        if not (self._model.in_front(sphere) and self._model.in_front(box)):
            return False
        for now, before in zip((sphere, box), found, strict=True):
            if before is not None and np.linalg.norm(now - before) > st.occluded_max_move_m:
                return False
        image = fit.image
        assert image.sphere is not None
        low, high = st.blob_radius_px
        if found[SPHERE] is None and not np.all(
            (image.sphere.rho >= low) & (image.sphere.rho <= high)
        ):
            return False  # nearer or farther than a target sphere is
        against = checks.contradicted(fit, frames, st)
        if against.all(axis=1).any():
            return False
        seen = checks.seen(fit, st)
        if not (seen & ~against).any(axis=1).all():
            return False
        # A view may hide most of a lost object, not all: some of its inside is not
        # background there, and its own outline shows (a sliver's, a cap's). Without
        # it the estimate is the other view's alone, and a circle of other orange there
        # (a disc beside the arm) passes every test: 10-13 m off, measured.
        hidden = replace(st, max_background_probes=st.occluded_hidden_probes)
        mostly = checks.contradicted(fit, frames, hidden)
        on_outline = np.abs(fit.residuals) <= st.seen_tolerance_px
        counts = np.bincount(fit.owner[on_outline] * 2 + fit.view[on_outline], minlength=4).reshape(
            2, 2
        )
        for k in (SPHERE, BOX):
            if found[k] is not None or not against[k].any():
                continue
            c = int(np.argmax(against[k]))
            if mostly[k, c] or counts[k, c] < st.occluded_outline_share * counts[k, 1 - c]:
                return False
        # A lost object shows some orange in both views (one view's circle alone may be
        # a disc of orange that is neither target, with sky where the other view puts it).
        for k in (SPHERE, BOX):
            if found[k] is None and not all(
                _near(fit.image, k, c, boundary[c], st.trim_px) >= st.min_seen_points
                for c in range(2)
            ):
                return False
        return not _overlap(fit.image)


def _near_path(points: Array, path: Array, margin_px: float) -> Array:
    """``points`` (N, 2) within ``margin_px`` of the segment from ``path[0]`` to ``path[-1]``.

    ``path`` (K, 2), px: an object's image centres along a ray, which lie on a line
    (the ray's image; one point in its own view).
    """
    a, b = path[0], path[-1]
    e = b - a
    t = np.clip((points - a) @ e / max(float(e @ e), 1e-12), 0.0, 1.0)
    d = points - (a + t[:, None] * e)
    return points[np.einsum("ij,ij->i", d, d) <= margin_px**2]


def _overlap(image: ObjectImages) -> bool:
    """True when either object's image centre lies inside the other's in a view."""
    sphere, box = image.sphere, image.box
    if sphere is None or box is None:
        return False
    for c in range(2):
        d = box.corners[c].mean(axis=0) - sphere.uv[c]
        if float(np.hypot(*d)) <= sphere.rho[c]:
            return True
        # Inside the box's hull: on the inner side of every edge (normals point out).
        if np.all(box.normals[c] @ sphere.uv[c] - box.offsets[c] <= 0):
            return True
    return False


def _near(image: ObjectImages, k: int, c: int, points: Array, margin_px: float) -> int:
    """How many of ``points`` (N, 2) lie within ``margin_px`` of object ``k``'s image in view ``c``.

    Inside it, or outside by at most the margin, px.
    """
    if k == SPHERE:
        assert image.sphere is not None
        d = points - image.sphere.uv[c]
        return int(
            np.count_nonzero(np.einsum("ij,ij->i", d, d) <= (image.sphere.rho[c] + margin_px) ** 2)
        )
    assert image.box is not None
    distance = (points @ image.box.normals[c].T - image.box.offsets[c]).max(axis=1)
    return int(np.count_nonzero(distance <= margin_px))
