"""The target sphere's and the box's predicted images and the fit of their centres.

Step 4 of the target detector (:mod:`armvision.vision.targets` describes the method).
What a camera sees is the union of the two objects' images: a silhouette point's
residual is its signed distance to the nearer of the sphere's image (the perspective
ellipse of :func:`~armvision.camera.project_sphere`, as its area-equivalent circle) and
the box's (the convex hull of its eight projected corners). :class:`TargetModel` predicts
both images in both views, with their derivatives by the centres, and fits the centres
that best explain the points (Gauss-Newton with Levenberg damping and a Huber loss,
:func:`~armvision.vision.solver.solve`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from armvision.camera import CameraStack
from armvision.target_shapes import TargetGeometry
from armvision.vision import solver

if TYPE_CHECKING:
    from armvision.vision.targets_settings import TargetSettings

Array = np.ndarray
#: Starting positions of the sphere and the box (world frame); None: not in the model.
Centres = tuple[Array | None, Array | None]

SPHERE, BOX = 0, 1
#: The eight corners of a box about its centre, in units of its half-size, (8, 3).
CORNER_SIGNS = np.array(
    [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float
)
#: Edges of a box silhouette, padded to this many (a hull of 8 corners has at most 8).
MAX_EDGES = 8


def hull_edges(corners: Array) -> Array:
    """Edges (start, end corner index) of the convex hull of ``corners`` (8, 2), in order.

    Returns
    -------
    ndarray, shape (2, MAX_EDGES), int
        Padded with copies of the first edge (the signed distance to a convex polygon is
        the largest over its edges, which copies do not change).
    """
    index = cv2.convexHull(corners.astype(np.float32), returnPoints=False).ravel()
    edges = np.stack([index, np.roll(index, -1)])
    return np.concatenate([edges, np.repeat(edges[:, :1], MAX_EDGES - len(index), 1)], 1)


@dataclass(frozen=True)
class SphereImage:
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
class BoxImage:
    """The box's predicted silhouette in both views, with its derivatives.

    Attributes
    ----------
    corners : ndarray, shape (2, 8, 2)
        Projected corners, px.
    hull : ndarray, shape (2, 2, MAX_EDGES), int
        Per view, the start and end corners of each silhouette edge.
    normals : ndarray, shape (2, MAX_EDGES, 2)
        Outward unit normals of the edges.
    offsets : ndarray, shape (2, MAX_EDGES)
        A point p is inside when ``normals @ p <= offsets``.
    grad : ndarray, shape (2, MAX_EDGES, 3)
        Derivative of each offset by the box centre, px/m.
    """

    corners: Array
    hull: Array
    normals: Array
    offsets: Array
    grad: Array


@dataclass(frozen=True)
class ObjectImages:
    """Both objects' predicted images (None: the object is not in the model)."""

    sphere: SphereImage | None
    box: BoxImage | None


@dataclass(frozen=True)
class Fit:
    """A fit: centres (world frame; None = not in the model), cost and residuals."""

    centres: Centres
    cost: float
    residuals: Array
    owner: Array
    view: Array
    image: ObjectImages
    rows: Array  # each residual's gradient by its owner's centre, (N, 3)

    @property
    def rms_px(self) -> float:
        """RMS of the residuals, px (NaN: no points)."""
        if not self.residuals.size:
            return float("nan")
        return float(np.sqrt(np.mean(self.residuals**2)))


def stack_views(first: Any, second: Any) -> Any:
    """One object's predicted image: view 0's from ``first``, view 1's from ``second``."""
    if first is None or second is None:
        return None
    fields = [f.name for f in dataclasses.fields(first)]
    return type(first)(*(np.stack([getattr(first, f)[0], getattr(second, f)[1]]) for f in fields))


class TargetModel:
    """The two objects' predicted images in both views, and the fit of their centres.

    Parameters
    ----------
    stack : CameraStack
        The two cameras (nominal models: the targets have no calibration offset).
    settings : TargetSettings
        Of these, ``boundary_inset_px``, ``huber_px``, ``max_iterations`` and
        ``step_tolerance_m``.
    geometry : TargetGeometry
        Sphere radius and box size.
    """

    def __init__(
        self, stack: CameraStack, settings: TargetSettings, geometry: TargetGeometry
    ) -> None:
        self.stack = stack
        self.settings = settings
        self.geometry = geometry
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
        self._corners = CORNER_SIGNS * (np.asarray(geometry.box_size) / 2)

    def in_front(self, p_world: Array, margin_m: float = 1.0) -> bool:
        """True when ``p_world`` is in front of both cameras (by more than the margin)."""
        return bool(np.all(self.stack.to_camera(p_world)[:, 2] > margin_m))

    def image(
        self, centres: Centres, hull: Array | None = None, shift: Array | None = None
    ) -> ObjectImages:
        """Predicted images of the objects at ``centres`` (world) in both views.

        ``hull`` (2, 2, MAX_EDGES) fixes which corners outline the box (else the hull of
        its projected corners). ``shift`` (2, 2, 3) m: view c shows object k at its
        centre less ``shift[c, k]`` (an older image; None: both at the centres).
        """
        if shift is not None:
            views = [
                self.image(
                    tuple(None if p is None else p - shift[c, k] for k, p in enumerate(centres)),  # type: ignore[arg-type]
                    hull,
                )
                for c in range(2)
            ]
            return ObjectImages(
                stack_views(views[0].sphere, views[1].sphere),
                stack_views(views[0].box, views[1].box),
            )
        s, b = centres
        sphere = box = None
        if s is not None:
            sphere = SphereImage(*self.stack.sphere_images(s, self.geometry.sphere_radius))
        if b is not None:
            corners = self.stack.pixels(self.stack.to_camera(b + self._corners))  # (2, 8, 2)
            if hull is None:
                hull = np.array([hull_edges(corners[c]) for c in range(2)])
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
            duv = self.stack.pixel_jacobian(self.stack.to_camera(b))
            grad = np.einsum("vki,vij->vkj", normals, duv)
            box = BoxImage(corners, hull, normals, np.sum(normals * a, axis=-1), grad)
        return ObjectImages(sphere, box)

    def residuals(
        self, points: Array, view: Array, image: ObjectImages
    ) -> tuple[Array, Array, Array]:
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

    def fit(self, points: Array, view: Array, start: Centres, shift: Array | None = None) -> Fit:
        """The Huber least-squares fit from ``start`` (world frame).

        The parameters are the centres in the model (3 or 6); each point's residual
        depends on its owner's centre only. The box's silhouette corners are held during
        the fit (:func:`~armvision.vision.solver.solve`), and the fit redone once if they
        changed.
        """
        present = [k for k in (SPHERE, BOX) if start[k] is not None]

        def centres_of(x: Array) -> Centres:
            out: list[Array | None] = [None, None]
            for i, k in enumerate(present):
                out[k] = x[3 * i : 3 * i + 3]
            return out[0], out[1]

        def model(
            x: Array, hull: Array | None, start: tuple[Array, ObjectImages]
        ) -> tuple[Array, Array, tuple[ObjectImages, Array, Array]]:
            same = np.array_equal(x, start[0])
            image = start[1] if same else self.image(centres_of(x), hull, shift)
            r, rows, owner = self.residuals(points, view, image)
            if len(present) == 1:
                return r, rows, (image, owner, rows)  # every point is the one object's
            J = np.zeros((len(r), 2, 3))
            J[np.arange(len(r)), owner] = rows  # sphere columns, then the box's
            return r, J.reshape(len(r), 6), (image, owner, rows)

        x = np.concatenate([np.asarray(start[k], dtype=float) for k in present])
        hull = None
        for _ in range(2):
            image = self.image(centres_of(x), hull, shift)  # the start's; its hull is held
            hull = None if image.box is None else image.box.hull
            fit = solver.solve(partial(model, hull=hull, start=(x, image)), x, self._solver)
            x, (image, owner, rows) = fit.x, fit.extra
            if image.box is None or hull is None:
                break
            if np.array_equal(np.array([hull_edges(image.box.corners[c]) for c in range(2)]), hull):
                break
            hull = None
        return Fit(centres_of(x), fit.cost, fit.residuals, owner, view, image, rows)
