"""The black arm's silhouette model: its image in both cameras, and outline residuals.

Step 2 of the black-arm estimator (:mod:`armvision.vision.black`, whose docstring gives
the geometry): the arm at the fit's parameters (the free joints, then an image offset
per camera) seen by both cameras as a union of tapered segments, spheres as circles and
links as bands of their exact half-widths (:class:`ModelImage`); the signed distances of
the observed outline points (:class:`Observations`) to that union, which are the fit's
residuals, with their Jacobian; and which spheres' own outlines the images show.
:class:`~armvision.vision.black.BlackJointEstimator` is a :class:`BlackArmModel` that
fits itself to the images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armvision import kinematics
from armvision.camera import Camera, CameraStack
from armvision.robot import BASE_IN_WORLD, Arm
from armvision.vision.dark import BACKGROUND, DARK, DarkFrame

Array = np.ndarray

#: Rows of the 3D point table of the model: joint points, then sphere centres.
_J1, _J2, _J4, _EE, _YELLOW, _BLUE, _GREEN, _RED = range(8)
#: Sphere rows in SPHERES order, and (start, end) rows of link1, link3 and link4.
SPHERE_ROWS = np.array([_YELLOW, _BLUE, _GREEN, _RED])
LINK_ROWS = np.array([[_J1, _J2], [_J2, _J4], [_J4, _EE]])
#: Joint i turns about column _AXIS_COLUMN[i] of R_{_AXIS_FRAME[i]}: z0, x1, y2, x3.
_AXIS_FRAME = np.array([0, 1, 2, 3])
_AXIS_COLUMN = np.array([2, 0, 1, 0])


@dataclass(frozen=True)
class Observations:
    """Silhouette points of both views.

    Attributes
    ----------
    points : ndarray, shape (N, 2), px
    camera : ndarray, shape (N,), int
        0 or 1.
    paths : ndarray, shape (N, S, 3), m, world frame
        Points along each pixel's ray from where it first meets the base or ground to
        where it meets the ground (NaN for rays that rise).
    static_cut : ndarray, shape (N,), bool
        Points on a cut of the fixed yellow sphere or link 1 by the base.
    """

    points: Array
    camera: Array
    paths: Array
    static_cut: Array
    #: How far back each camera's image shows q, (2, 4) rad (its lag times the tracked
    #: velocity); None: both show q.
    shift: Array | None = None

    def subset(self, keep: Array) -> Observations:
        """The points ``keep`` selects ((N,) bool or indices), with the same shift."""
        return Observations(
            self.points[keep],
            self.camera[keep],
            self.paths[keep],
            self.static_cut[keep],
            self.shift,
        )


@dataclass(frozen=True)
class ModelImage:
    """The model's image in both cameras at some parameters.

    Every part is a tapered segment: the set of pixels within ``w(t)`` of the segment
    from ``a`` to ``b``, ``w`` varying linearly from ``wa`` to ``wb``. A sphere is a
    segment of length zero (its image circle); a link's ``wa``, ``wb`` are its exact
    half-widths at the projected end points (from the cylinder's contour lines).
    Shapes: C cameras, 7 parts (:data:`SPHERES` order, then link1, link3, link4),
    P parameters.
    """

    a: Array  # (C, 7, 2) px
    b: Array  # (C, 7, 2) px
    wa: Array  # (C, 7) px
    wb: Array  # (C, 7) px
    a_jac: Array  # (C, 7, 2, P) d a / d params
    b_jac: Array  # (C, 7, 2, P)
    wa_jac: Array  # (C, 7, P)
    wb_jac: Array  # (C, 7, P)


class BlackArmModel:
    """The black arm's image in both cameras as a function of the fit's parameters.

    The parameters are the free joints (q2..q4, or q1..q4 when q1 is free), then, with
    ``estimate_offset``, an image offset (u, v) per camera, px.

    Parameters
    ----------
    arm : Arm
        The black variant.
    cameras : tuple of Camera
        Nominal camera models (camera 1, camera 2).
    fixed_q1 : float or None
        Hold q1 at this value; None makes it a parameter.
    estimate_offset : bool
        An image offset per camera among the parameters.
    boundary_inset_px : float
        Boundary pixel centres lie this far inside the true outline.
    """

    def __init__(
        self,
        arm: Arm,
        cameras: tuple[Camera, ...],
        *,
        fixed_q1: float | None,
        estimate_offset: bool,
        boundary_inset_px: float,
    ) -> None:
        self.arm = arm
        if fixed_q1 is not None and not np.isfinite(fixed_q1):
            raise ValueError(f"fixed_q1 must be finite or None, got {fixed_q1}")
        self.fixed_q1 = (
            None if fixed_q1 is None else float(kinematics.wrap_angle(np.array(fixed_q1)))
        )
        self.cameras = cameras
        self.estimate_offset = estimate_offset
        self.boundary_inset_px = boundary_inset_px
        self.free = np.arange(1, 4) if fixed_q1 is not None else np.arange(4)
        self.n_q = len(self.free)
        self.n_params = self.n_q + (4 if estimate_offset else 0)
        self.radii = np.array([s.radius for s in self.arm.spheres])
        self.link_radius = np.array([link.radius for link in self.arm.links])
        # Points as combinations of the frames' z axes: J2 = l1 z1, J4 = J2 + l3 z3, ...
        l1, l3, l4 = self.arm.link_lengths
        joint_weights = np.array(
            [[0, 0, 0, 0, 0], [0, l1, 0, 0, 0], [0, l1, 0, l3, 0], [0, l1, 0, l3, l4]], float
        )
        sphere_weights = [
            joint_weights[s.anchor] + s.offset * np.eye(5)[s.frame] for s in self.arm.spheres
        ]
        self._point_weights = np.vstack([joint_weights, sphere_weights])
        self._pivot_weights = joint_weights[[0, 1, 1, 2]]  # joints 1..4 turn about J1, J2, J2, J4
        moved_by = np.array([0, 1, 3, 4] + [s.frame for s in self.arm.spheres])
        self._moves = (np.arange(4)[None] < moved_by[:, None]).astype(float)  # (8, 4)
        self._stack = CameraStack.of(cameras)

    def _capsules(self, P_world: Array, parts: tuple[int, ...]) -> tuple[Array, Array]:
        """Parts as capsules for :class:`BlackScene`: ends (K, 2, 3), radii (K,).

        ``parts`` index the seven parts (spheres in SPHERES order, then the links);
        ``P_world`` (8, 3) are the model points.
        """
        ends = np.array(
            [P_world[[SPHERE_ROWS[p]] * 2] if p < 4 else P_world[LINK_ROWS[p - 4]] for p in parts]
        )
        radius = np.array([self.radii[p] if p < 4 else self.link_radius[p - 4] for p in parts])
        return ends, radius

    def _chain(self, q: Array) -> tuple[Array, Array]:
        """Model points (J1, J2, J4, EE, sphere centres), base frame, and d/dq.

        Every point is a fixed combination of the frames' z axes (``_point_weights``);
        column i of its Jacobian is ``axis_i x (p - pivot_i)`` for the joints that move
        it. Returns (8, 3) m and (8, 3, 4) m/rad.
        """
        R = kinematics.rotations(q)
        Z = R[:, :, 2]  # (5, 3)
        P = self._point_weights @ Z
        axes = R[_AXIS_FRAME, :, _AXIS_COLUMN]  # (4, 3): z0, x1, y2, x3
        lever = P[:, None, :] - (self._pivot_weights @ Z)[None]  # (8, 4, 3)
        cols = kinematics.cross(axes, lever) * self._moves[..., None]
        return P, cols.transpose(0, 2, 1)

    def _q_of(self, params: Array) -> Array:
        q = np.empty(4)
        if self.fixed_q1 is not None:
            q[0] = self.fixed_q1
        q[self.free] = params[: self.n_q]
        return q

    def _offsets_of(self, params: Array) -> Array:
        if not self.estimate_offset:
            return np.zeros((2, 2))
        return params[self.n_q :].reshape(2, 2)

    def _params(self, q: Array, offsets: Array) -> Array:
        parts = [np.asarray(q, dtype=float)[self.free]]
        if self.estimate_offset:
            parts.append(np.asarray(offsets, dtype=float).reshape(4))
        return np.concatenate(parts)

    def _model(self, params: Array, shift: Array | None = None) -> ModelImage:
        """The arm's image in both cameras at ``params`` (see :class:`ModelImage`).

        ``shift`` (2, 4) rad: camera c's image is of q moved back by ``shift[c]``.
        """
        if shift is None:
            return self._model_at(params)
        parts = []
        for c in range(2):
            moved = params.copy()
            moved[: self.n_q] -= shift[c][self.free]
            parts.append(self._model_at(moved))
        fields = ("a", "b", "wa", "wb", "a_jac", "b_jac", "wa_jac", "wb_jac")
        return ModelImage(*(np.stack([getattr(parts[c], f)[c] for c in range(2)]) for f in fields))

    def _model_at(self, params: Array) -> ModelImage:
        """:meth:`_model` with both cameras at the same instant."""
        q = self._q_of(params)
        offsets = self._offsets_of(params)
        P, jac = self._chain(q)
        jac = jac[..., self.free]  # (8, 3, nq)
        x = self._stack.to_camera(P + BASE_IN_WORLD)  # (2, 8, 3)
        z = x[..., 2]
        uv = self._stack.pixels(x) + offsets[:, None, :]
        duv_dp = self._stack.pixel_jacobian(x)  # (2, 8, 2, 3)
        n_p, n_q = self.n_params, self.n_q
        uv_jac = np.zeros((2, 8, 2, n_p))
        uv_jac[..., :n_q] = duv_dp @ jac[None]
        z_jac = np.zeros((2, 8, n_p))
        z_jac[..., :n_q] = np.einsum("cj,kjp->ckp", self._stack.R[:, 2, :], jac)
        if self.estimate_offset:
            for c in range(2):
                uv_jac[c, :, 0, n_q + 2 * c] = 1.0
                uv_jac[c, :, 1, n_q + 2 * c + 1] = 1.0
        # Spheres: the exact ellipse centre, the equal-area radius.
        centre, rho = self._stack.sphere_image(x[:, SPHERE_ROWS], self.radii)
        centre += offsets[:, None, :]
        rho_jac = -(rho / z[:, SPHERE_ROWS])[..., None] * z_jac[:, SPHERE_ROWS]
        # Links: half-widths at the projected ends from the two planes through the
        # optical centre tangent to the cylinder, n . X = 0 with n . axis point = r.
        A, B = x[:, LINK_ROWS[:, 0]], x[:, LINK_ROWS[:, 1]]  # (2, 3, 3)
        d = B - A
        d /= np.sqrt(np.sum(d * d, axis=-1, keepdims=True))
        perp = A - np.sum(A * d, axis=-1, keepdims=True) * d
        rho_axis = np.sqrt(np.sum(perp * perp, axis=-1, keepdims=True))
        a1 = perp / rho_axis
        a2 = kinematics.cross(d, a1)
        k = np.minimum(self.link_radius[None, :, None] / rho_axis, 0.999)
        s = np.sqrt(1 - k * k)
        n = np.stack([k * a1 + s * a2, k * a1 - s * a2], axis=2)  # (2, 3, 2 lines, 3)
        # Pixel distance of a projected end m = X / z to line n: f |n . m| / |n_xy|.
        n_xy = np.sqrt(n[..., 0] ** 2 + n[..., 1] ** 2)
        fl = self._stack.f[:, None, None]
        width_a = fl * np.einsum("clij,clj->cli", n, A / A[..., 2:]) / n_xy
        width_b = fl * np.einsum("clij,clj->cli", n, B / B[..., 2:]) / n_xy
        wa_link, wb_link = width_a.mean(axis=-1), width_b.mean(axis=-1)
        za, zb = z[:, LINK_ROWS[:, 0]], z[:, LINK_ROWS[:, 1]]
        rows_a = np.concatenate([SPHERE_ROWS, LINK_ROWS[:, 0]])
        rows_b = np.concatenate([SPHERE_ROWS, LINK_ROWS[:, 1]])
        a = uv[:, rows_a].copy()
        b = uv[:, rows_b].copy()
        a[:, :4] = centre
        b[:, :4] = centre
        wa = np.concatenate([rho, wa_link], axis=1)
        wb = np.concatenate([rho, wb_link], axis=1)
        wa_jac = np.concatenate(
            [rho_jac, -(wa_link / za)[..., None] * z_jac[:, LINK_ROWS[:, 0]]], axis=1
        )
        wb_jac = np.concatenate(
            [rho_jac, -(wb_link / zb)[..., None] * z_jac[:, LINK_ROWS[:, 1]]], axis=1
        )
        return ModelImage(a, b, wa, wb, uv_jac[:, rows_a], uv_jac[:, rows_b], wa_jac, wb_jac)

    @staticmethod
    def _distances(model: ModelImage, points: Array, camera: Array) -> tuple[Array, Array, Array]:
        """Signed distance of every point to every part (px, positive outside).

        Returns
        -------
        sdf : (N, 7)
        t : (N, 7) where along each part's segment the nearest point lies, 0-1
        foot : (N, 7, 2) that nearest point on the segment, px
        """
        a, b = model.a[camera], model.b[camera]  # (N, 7, 2)
        ab = b - a
        ap = points[:, None, :] - a
        length2 = np.maximum(ab[..., 0] ** 2 + ab[..., 1] ** 2, 1e-12)
        t = np.clip((ap[..., 0] * ab[..., 0] + ap[..., 1] * ab[..., 1]) / length2, 0.0, 1.0)
        foot = a + t[..., None] * ab
        diff = points[:, None, :] - foot
        dist = np.sqrt(diff[..., 0] ** 2 + diff[..., 1] ** 2)
        width = model.wa[camera] + t * (model.wb[camera] - model.wa[camera])
        return dist - width, t, foot

    def _residuals(self, params: Array, obs: Observations) -> tuple[Array, Array, ModelImage]:
        """Image residuals (N,), px, their Jacobian d r / d params (N, P), the model.

        A point's residual is its signed distance to the nearest part (the union's
        outline) plus the boundary inset. Its derivative: moving the part's nearest
        segment point by d and widening it by dw changes the distance by ``-n . d - dw``
        (``n`` the unit vector from the segment to the point), with the nearest part and
        ``t`` held. The residuals are exact; the Jacobian, which only steers the
        Gauss-Newton steps, is approximate in three ways: a sphere's image moves with its
        projected centre (:meth:`~armvision.camera.CameraStack.sphere_images`); a
        link's half-widths change with ``1 / z`` at its ends, not with the turning of
        its axis; and holding ``t`` leaves out the taper's share, ``(wb - wa) dt``. Each
        column is within about 5 % of central differences (the offsets' within 7 %, all
        of it the taper's; ``tests/vision/test_jacobians.py``).
        """
        model = self._model(params, obs.shift)
        sdf, t_all, foot_all = self._distances(model, obs.points, obs.camera)
        part = np.argmin(sdf, axis=1)
        rows_n = np.arange(len(part))
        res = sdf[rows_n, part] + self.boundary_inset_px
        cam = obs.camera
        t = t_all[rows_n, part]
        diff = obs.points - foot_all[rows_n, part]
        normal = diff / np.maximum(np.sqrt(np.sum(diff * diff, axis=1)), 1e-9)[:, None]
        t1 = t[:, None, None]
        G = (1 - t1) * model.a_jac[cam, part] + t1 * model.b_jac[cam, part]  # (N, 2, P)
        dw = (1 - t)[:, None] * model.wa_jac[cam, part] + t[:, None] * model.wb_jac[cam, part]
        rows = -(normal[:, 0, None] * G[:, 0] + normal[:, 1, None] * G[:, 1]) - dw
        return res, rows, model

    def _visible(
        self,
        frames: tuple[DarkFrame, DarkFrame],
        model: ModelImage,
        seen: list[bool],
        samples: int = 24,
        min_samples: int = 3,
    ) -> Array:
        """Each sphere's visibility per camera, (4, 2) bool, as the fitted model says.

        A sphere counts as seen in a view when at least ``min_samples`` of ``samples``
        points on its predicted outline lie on the observed outline: not inside another
        part of the model, dark just inside and background just outside.
        """
        angle = np.linspace(0, 2 * np.pi, samples, endpoint=False)
        ring = np.column_stack([np.cos(angle), np.sin(angle)])
        visible = np.zeros((4, 2), bool)
        for c, frame in enumerate(frames):
            if not seen[c]:
                continue
            centre, radius = model.a[c, :4], model.wa[c, :4]  # (4, 2), (4,)
            outline = (centre[:, None] + radius[:, None, None] * ring).reshape(-1, 2)
            sdf = self._distances(model, outline, np.full(len(outline), c))[0]
            sdf = sdf.reshape(4, samples, 7)
            sdf[np.arange(4), :, np.arange(4)] = np.inf  # a sphere does not hide itself
            exposed = sdf.min(axis=2) > 1.0
            inner = centre[:, None] + (radius[:, None, None] - 1.5) * ring
            outer = centre[:, None] + (radius[:, None, None] + 2.0) * ring
            classes = frame.classes_at(np.concatenate([inner, outer]).reshape(-1, 2))
            inside = (classes[: 4 * samples] == DARK).reshape(4, samples)
            outside = (classes[4 * samples :] == BACKGROUND).reshape(4, samples)
            visible[:, c] = np.count_nonzero(exposed & inside & outside, axis=1) >= min_samples
        return visible
