"""The target detector's fresh starts: where the sphere and the box may be, from the views.

Step 3 of :mod:`armvision.vision.targets`: the pairs of circles (one per view) that one
triangulated sphere explains, the box from the orange boundary outside them (triangulated,
or with one view, on its ray at the distance its height gives); then the box alone; then
each of the two best-covered circles alone (the sphere hidden in the other view).
:class:`~armvision.vision.targets.TargetDetector` tries them in that order after the
previous estimate's positions.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np

from armvision.camera import Camera, CameraStack, back_project, triangulate
from armvision.target_shapes import TargetGeometry
from armvision.vision.targets_model import Centres, TargetModel
from armvision.vision.targets_views import Circle, View

if TYPE_CHECKING:
    from armvision.vision.targets_settings import TargetSettings

Array = np.ndarray


class FreshStarts:
    """Starting positions of both targets from two views, without a previous estimate.

    Parameters
    ----------
    cameras : tuple of Camera
        Camera 1 and camera 2.
    stack : CameraStack
        The same cameras, stacked.
    geometry : TargetGeometry
    settings : TargetSettings
        Of these, ``pair_tolerance_px`` and ``min_seen_points``.
    model : TargetModel
        The detector's model (which positions lie in front of both cameras).
    """

    def __init__(
        self,
        cameras: tuple[Camera, ...],
        stack: CameraStack,
        geometry: TargetGeometry,
        settings: TargetSettings,
        model: TargetModel,
    ) -> None:
        self.cameras = cameras
        self.stack = stack
        self.geometry = geometry
        self.settings = settings
        self.model = model

    # -- where one view, or a pair of views, puts an object -------------------------------

    def sphere_on_ray(self, c: int, circle: Circle) -> Array:
        """The sphere's centre (world) on ``circle``'s ray in camera ``c``.

        At the distance the circle's radius gives.
        """
        origin, direction = back_project(self.cameras[c], circle.centre)
        distance = self.stack.f[c] * self.geometry.sphere_radius / circle.radius
        return origin + direction * distance

    def box_on_ray(self, c: int, points: Array) -> Array:
        """The box's centre (world) on the ray through the centroid of ``points`` (N, 2).

        In camera ``c``, at the distance the points' height gives (0.8 m tall).
        """
        height = float(np.ptp(points[:, 1])) + 1.0
        origin, direction = back_project(self.cameras[c], points.mean(axis=0))
        return origin + direction * self.stack.f[c] * self.geometry.box_size[2] / height

    def sphere_pair_error(self, p: Array, measured: Array, radius: Array) -> Array:
        """How well spheres at ``p`` (K, 3) (world) predict circle pairs: RMS px, (K,).

        ``measured`` (K, 2, 2) are each pair's circle centres and ``radius`` (K, 2) their
        radii, in camera 1 and camera 2; a centre behind either camera scores inf.
        """
        x = self.stack.to_camera(p)  # (2, K, 3)
        uv, rho = self.stack.sphere_image(x, self.geometry.sphere_radius)
        uv, rho = uv.transpose(1, 0, 2), rho.T  # (K, 2, 2), (K, 2)
        error = np.sqrt(np.mean(np.sum((uv - measured) ** 2, axis=-1) + (rho - radius) ** 2, 1))
        error[~(x[..., 2] > 0.5).all(axis=0)] = np.inf
        return error

    # -- the starts -----------------------------------------------------------------------

    def starts(self, views: list[View]) -> Iterator[Centres]:
        """Fresh starting positions (world frame), most plausible first.

        The pairs of circles (one per view) that make one sphere; then no sphere at all
        (the box alone); then each of the two best-covered circles alone (the sphere
        hidden in the other view). The box from the boundary outside the circles.
        """
        yield from self.circle_pairs(views)
        box = self.box_start(views, (None, None))
        if box is not None:
            yield None, box
        singles = sorted(
            ((circle, c) for c, v in enumerate(views) for circle in v.circles[:2]),
            key=lambda cc: -cc[0].cover,
        )
        for circle, c in singles[:2]:
            circles = (circle, None) if c == 0 else (None, circle)
            yield self.sphere_on_ray(c, circle), self.box_start(views, circles)

    def circle_pairs(self, views: list[View]) -> list[tuple[Array, Array | None]]:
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
        measured = np.stack([uv1[:k], uv2[:k]], axis=1)
        radius = np.array([[a.radius, b.radius] for a, b in pairs])
        error = self.sphere_pair_error(p, measured, radius)
        out = []
        for j in np.argsort(error)[:2]:
            if error[j] > self.settings.pair_tolerance_px:
                break
            if enough[j] and self.model.in_front(p_box[j]):
                out.append((p[j], p_box[j]))
            else:
                out.append((p[j], self.box_start(views, pairs[j])))
        return out

    def box_start(
        self, views: list[View], circles: tuple[Circle | None, Circle | None]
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
            if self.model.in_front(p.p_world):
                return p.p_world
        c = int(np.argmax([len(p) for p in points]))
        return self.box_on_ray(c, points[c])
