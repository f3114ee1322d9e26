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
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from armvision.vision import targets_checks as checks
from armvision.vision.segment import ColourFrame
from armvision.vision.targets_crowded import BlobSearch
from armvision.vision.targets_model import BOX, SPHERE, Centres, Fit, ObjectImages, TargetModel
from armvision.vision.targets_start import FreshStarts
from armvision.vision.targets_views import view_of

if TYPE_CHECKING:
    from armvision.vision.targets import TargetSettings

Array = np.ndarray


class OccludedSearch:
    """An object the detector lost, found again with the background tests relaxed.

    Parameters
    ----------
    starts : FreshStarts
        The detector's fresh starts (its cameras, geometry, settings and model). Of the
        settings: ``occluded_background_probes``, ``occluded_max_move_m``, ``trim_px``,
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

        The fresh starts of the relaxed views (circles whose disc is up to about half
        background), each with the found object where it was; a start's fit (on the
        points within ``trim_px`` of its outlines) is taken when no object's inside is
        more than ``occluded_background_probes`` background in both views, each lost
        object is seen in a view that does not contradict it (the other may hide all
        but a sliver of it: its distance then rests on its image size in the one view),
        a found one moved no more than ``occluded_max_move_m``, and neither object's
        image centre lies inside the other's image (a box's corners lie on a circle).
        None when no start gives one.
        """
        st = self.settings
        lost = [k for k in (SPHERE, BOX) if found[k] is None]
        if not lost:
            return None
        views = [view_of(frame, st) for frame in frames]
        points = np.concatenate([v.points for v in views])
        view = np.repeat([0, 1], [len(v.points) for v in views])
        if not len(points):
            return None
        for start in self._starts.starts(views):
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
            if self._accepts(fit, frames, found):
                return fit
        return None

    def _accepts(self, fit: Fit, frames: tuple[ColourFrame, ColourFrame], found: Centres) -> bool:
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
        against = checks.contradicted(fit, frames, st)
        if against.all(axis=1).any():
            return False
        seen = checks.seen(fit, st) & ~against
        if any(found[k] is None and not seen[k].any() for k in (SPHERE, BOX)):
            return False
        return not _overlap(fit.image)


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
