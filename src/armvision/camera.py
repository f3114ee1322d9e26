"""Pinhole cameras: project, back-project, triangulate. Pure numpy.

A :class:`Camera` holds intrinsics and its pose in the world frame. The camera frame is
OpenCV's (x right, y down, z forward), so for a world point ``p_world``::

    p_cam = R_world_to_cam @ (p_world - centre_world)
    u = cx + f * x_cam / z_cam,   v = cy + f * y_cam / z_cam

with pixel coordinates as in :mod:`armvision` (origin at the top-left pixel's centre).
The two cameras of the coursework (SPEC section 2) are :data:`CAMERA1` and
:data:`CAMERA2`; both look at the robot from 18 m, 6 m above the ground.
:class:`CameraStack` projects points into several cameras at once, with the Jacobian
the model-fitting estimators need.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

Array = np.ndarray


@dataclass(frozen=True)
class Camera:
    """A distortion-free pinhole camera.

    Attributes
    ----------
    name : str
    width, height : int
        Image size, px.
    f : float
        Focal length, px (square pixels).
    cx, cy : float
        Principal point, px, 0-based pixel-centre coordinates.
    centre_world : tuple of float, shape (3,)
        Optical centre, m, world frame.
    R_world_to_cam : tuple of tuple of float, shape (3, 3)
        Rows are the camera's x (right), y (down) and z (forward) axes in world
        coordinates.
    """

    name: str
    width: int
    height: int
    f: float
    cx: float
    cy: float
    centre_world: tuple[float, float, float]
    R_world_to_cam: tuple[tuple[float, float, float], ...]

    @property
    def K(self) -> Array:
        """Intrinsic matrix, shape (3, 3)."""
        return np.array([[self.f, 0.0, self.cx], [0.0, self.f, self.cy], [0.0, 0.0, 1.0]])

    @property
    def R(self) -> Array:
        """``R_world_to_cam`` as an array, shape (3, 3)."""
        return np.array(self.R_world_to_cam, dtype=float)

    @property
    def C(self) -> Array:
        """``centre_world`` as an array, shape (3,)."""
        return np.array(self.centre_world, dtype=float)

    @property
    def fovy(self) -> float:
        """Vertical field of view, rad."""
        return 2.0 * math.atan(self.height / 2.0 / self.f)

    @property
    def P(self) -> Array:
        """Projection matrix ``K [R | -R C]``, shape (3, 4), world frame."""
        R = self.R
        return self.K @ np.hstack([R, -(R @ self.C)[:, None]])

    def shifted(self, du: float = 0.0, dv: float = 0.0) -> Camera:
        """The same camera with its principal point moved by ``(du, dv)`` px."""
        return replace(self, cx=self.cx + du, cy=self.cy + dv)


def _coursework_camera(
    name: str, centre: tuple[float, float, float], R: tuple[tuple[float, ...], ...]
) -> Camera:
    size = 800
    fovy = 1.3962634  # 80 deg, SPEC section 2
    f = size / 2.0 / math.tan(fovy / 2.0)
    c = (size - 1) / 2.0
    return Camera(name, size, size, f, c, c, centre, R)  # type: ignore[arg-type]


#: Camera 1: at (18, 0, 6) looking along -x; image right is +y, image down is -z.
CAMERA1 = _coursework_camera("camera1", (18.0, 0.0, 6.0), ((0, 1, 0), (0, 0, -1), (-1, 0, 0)))
#: Camera 2: at (0, -18, 6) looking along +y; image right is +x, image down is -z.
CAMERA2 = _coursework_camera("camera2", (0.0, -18.0, 6.0), ((1, 0, 0), (0, 0, -1), (0, 1, 0)))
#: Both coursework cameras, camera 1 first.
CAMERAS = (CAMERA1, CAMERA2)


def to_camera(cam: Camera, p_world: Array) -> Array:
    """World points in the camera frame, shape (..., 3), m."""
    return (np.asarray(p_world, dtype=float) - cam.C) @ cam.R.T


def project(cam: Camera, p_world: Array) -> Array:
    """Pixel coordinates of world points.

    Parameters
    ----------
    cam : Camera
    p_world : ndarray, shape (..., 3), m

    Returns
    -------
    ndarray, shape (..., 2), px
        ``(u, v)``; NaN for points on or behind the camera plane.
    """
    p = to_camera(cam, p_world)
    z = p[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(z > 0, z, np.nan)
        return np.stack([cam.cx + cam.f * p[..., 0] / z, cam.cy + cam.f * p[..., 1] / z], -1)


def depth(cam: Camera, p_world: Array) -> Array:
    """Distance of world points along the optical axis, shape (...,), m."""
    return to_camera(cam, p_world)[..., 2]


def back_project(cam: Camera, uv: Array) -> tuple[Array, Array]:
    """The rays through pixels: ``p_world = origin + s * direction``, s >= 0.

    Parameters
    ----------
    cam : Camera
    uv : ndarray, shape (..., 2), px

    Returns
    -------
    origin : ndarray, shape (3,)
        The optical centre, world frame.
    direction : ndarray, shape (..., 3)
        Unit vectors, world frame.
    """
    uv = np.asarray(uv, dtype=float)
    d_cam = np.stack(
        [(uv[..., 0] - cam.cx) / cam.f, (uv[..., 1] - cam.cy) / cam.f, np.ones(uv.shape[:-1])],
        axis=-1,
    )
    d_world = d_cam @ cam.R
    return cam.C, d_world / np.linalg.norm(d_world, axis=-1, keepdims=True)


@dataclass(frozen=True)
class Triangulation:
    """Points triangulated from several views.

    Attributes
    ----------
    p_world : ndarray, shape (..., 3), m
    residual_px : ndarray, shape (...,), px
        Root-mean-square reprojection error over the views.
    """

    p_world: Array
    residual_px: Array


def triangulate(cams: tuple[Camera, ...], uvs: tuple[Array, ...]) -> Triangulation:
    """Triangulate points from their pixels in two or more cameras (linear DLT).

    Each view gives two linear equations ``(u P3 - P1) X = 0``, ``(v P3 - P2) X = 0`` in
    the homogeneous point X; the solution is the right singular vector of the stacked
    system with the smallest singular value. Exact pixels give the exact point.

    Parameters
    ----------
    cams : tuple of Camera
    uvs : tuple of ndarray, each shape (..., 2), px
        The pixels of the same points in each camera, in ``cams`` order.

    Returns
    -------
    Triangulation
    """
    if len(cams) != len(uvs) or len(cams) < 2:
        raise ValueError("triangulate needs the same number (>= 2) of cameras and pixel sets")
    uvs_arr = [np.asarray(uv, dtype=float) for uv in uvs]
    rows = []
    for cam, uv in zip(cams, uvs_arr, strict=True):
        P = cam.P
        # Normalise pixels to keep the system well conditioned.
        u = (uv[..., 0] - cam.cx) / cam.f
        v = (uv[..., 1] - cam.cy) / cam.f
        Pn = np.linalg.inv(cam.K) @ P
        rows.append(u[..., None] * Pn[2] - Pn[0])
        rows.append(v[..., None] * Pn[2] - Pn[1])
    A = np.stack(rows, axis=-2)
    _, _, vt = np.linalg.svd(A)
    X = vt[..., -1, :]
    p_world = X[..., :3] / X[..., 3:4]
    return Triangulation(p_world, reprojection_error(cams, uvs_arr, p_world))


def reprojection_error(
    cams: tuple[Camera, ...], uvs: tuple[Array, ...] | list[Array], p_world: Array
) -> Array:
    """Root-mean-square pixel distance between observed and projected points.

    Returns
    -------
    ndarray, shape (...,), px
    """
    sq = [
        np.sum((project(c, p_world) - np.asarray(uv)) ** 2, axis=-1)
        for c, uv in zip(cams, uvs, strict=True)
    ]
    return np.sqrt(np.mean(sq, axis=0))


def project_sphere(cam: Camera, centre_world: Array, radius: float | Array) -> tuple[Array, Array]:
    """Centre and mean radius of a sphere's image (an ellipse), px.

    Under perspective the image of a sphere is an ellipse whose centre is *not* the
    projection of the sphere's centre (it is pushed away from the principal point). With
    the centre ``c`` in camera coordinates, a normalised image point ``m = (x, y, 1)`` is
    on the outline when ``(m . c)^2 = |m|^2 (|c|^2 - r^2)``, the conic
    ``M = c c^T - (|c|^2 - r^2) I``; its centre solves ``M[:2, :2] x = -M[:2, 2]``.

    Parameters
    ----------
    cam : Camera
    centre_world : ndarray, shape (..., 3), m
    radius : float or ndarray, shape (...,), m

    Returns
    -------
    uv : ndarray, shape (..., 2), px
        Centre of the ellipse (its area centroid).
    radius_px : ndarray, shape (...,), px
        Radius of the circle with the ellipse's area.
    """
    return sphere_image(cam.f, cam.cx, cam.cy, to_camera(cam, centre_world), radius)


def _sphere_conic(c: Array, radius: float | Array) -> tuple[Array, ...]:
    """The image conic of a sphere at camera coordinates ``c`` (..., 3), normalised image.

    Returns ``a, b, d`` (its quadratic part ``S = [[a, b], [b, d]]``), ``det S``, the
    centre ``x0, y0`` and the conic's value there ``f_c``: the outline is
    ``(m - m0)^T S (m - m0) = -f_c``. Where ``det <= 0`` the centre is inf or NaN (no
    ellipse), without a warning.
    """
    r = np.asarray(radius, dtype=float)
    x, y, z = c[..., 0], c[..., 1], c[..., 2]
    k = x * x + y * y + z * z - r * r
    a, b, d = x * x - k, x * y, y * y - k
    e, g = x * z, y * z
    det = a * d - b * b
    with np.errstate(invalid="ignore", divide="ignore"):
        x0 = -(d * e - b * g) / det
        y0 = -(a * g - b * e) / det
        f_c = z * z - k + e * x0 + g * y0
    return a, b, d, det, x0, y0, f_c


def sphere_image(
    f: float | Array, cx: float | Array, cy: float | Array, c: Array, radius: float | Array
) -> tuple[Array, Array]:
    """:func:`project_sphere` from the centre in camera coordinates ``c`` (..., 3).

    ``f``, ``cx``, ``cy`` may be arrays broadcasting against ``c[..., 0]`` (several
    cameras at once). The radius is NaN where the sphere is not wholly in front of the
    camera (its image is then no ellipse).
    """
    _, _, _, det, x0, y0, f_c = _sphere_conic(c, radius)
    # With S = M[:2, :2] and F' the conic's value at its centre, area = pi |F'| / sqrt(det S).
    # det <= 0: the sphere is not wholly in front of the camera, its image no ellipse
    # (a fit's trial step can put it there): NaN, which the solvers reject as a step.
    with np.errstate(invalid="ignore", divide="ignore"):
        radius_px = f * np.sqrt(np.abs(f_c) / np.sqrt(det))
    uv = np.empty(x0.shape + (2,))
    uv[..., 0] = cx + f * x0
    uv[..., 1] = cy + f * y0
    return uv, radius_px


def sphere_image_radius(
    f: float | Array, c: Array, radius: float | Array, direction: Array
) -> Array:
    """How far a sphere's image reaches from its centre towards ``direction``, px.

    The image is an ellipse, stretched along the line from the principal point by about
    ``1 / cos`` of the centre's angle off the optical axis (4 % at 17 deg: a third of a
    pixel on the coursework's spheres), so the equal-area radius of :func:`sphere_image`
    is this only on average around the outline.

    Parameters
    ----------
    f : float or ndarray broadcasting against ``c[..., 0]``, px
    c : ndarray, shape (..., 3), m
        The sphere's centre in camera coordinates.
    radius : float or ndarray, m
    direction : ndarray, shape (..., 2)
        Unit vectors in the image, from the ellipse's centre.

    Returns
    -------
    ndarray, shape (...), px
        NaN where the sphere is not wholly in front of the camera.
    """
    a, b, d, det, _, _, f_c = _sphere_conic(c, radius)
    with np.errstate(invalid="ignore", divide="ignore"):
        ux, uy = direction[..., 0], direction[..., 1]
        along = a * ux * ux + 2 * b * ux * uy + d * uy * uy
        out = f * np.sqrt(np.abs(f_c) / np.abs(along))
    return np.where(det > 0, out, np.nan)


@dataclass(frozen=True, eq=False)
class CameraStack:
    """Several cameras' parameters stacked, for projecting into all of them at once.

    Shapes: C cameras; points ``p_world`` (..., 3) come back per camera, camera axis
    first: camera coordinates (C, ..., 3), pixels (C, ..., 2).

    Attributes
    ----------
    R : ndarray, shape (C, 3, 3)
        ``R_world_to_cam`` of each camera.
    centre : ndarray, shape (C, 3), m
        Optical centres, world frame.
    f : ndarray, shape (C,), px
    principal : ndarray, shape (C, 2), px
        ``(cx, cy)`` of each camera.
    """

    R: Array
    centre: Array
    f: Array
    principal: Array
    _shaped: dict[tuple[str, int], Array] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    @classmethod
    def of(cls, cams: Sequence[Camera]) -> CameraStack:
        """The stack of ``cams``, in their order."""
        arrays = (
            np.array([c.R for c in cams]),
            np.array([c.C for c in cams]),
            np.array([c.f for c in cams]),
            np.array([[c.cx, c.cy] for c in cams]),
        )
        for a in arrays:
            a.setflags(write=False)
        return cls(*arrays)

    def __len__(self) -> int:
        return len(self.f)

    def _per_camera(self, name: str, point_axes: int) -> Array:
        """Attribute ``name`` (C, ...) shaped to broadcast against (C, <point_axes>, ...).

        ``name`` is one of R, RT (R transposed), R01 (rows x, y of R), R2 (row z),
        centre, f, cx, cy, principal; each shape is made once.
        """
        key = (name, point_axes)
        shaped = self._shaped.get(key)
        if shaped is None:
            a = {
                "RT": self.R.transpose(0, 2, 1),
                "R01": self.R[:, :2, :],
                "R2": self.R[:, 2, :],
                "cx": self.principal[:, 0],
                "cy": self.principal[:, 1],
            }.get(name)
            a = getattr(self, name) if a is None else a
            shaped = a.reshape(a.shape[:1] + (1,) * point_axes + a.shape[1:])
            self._shaped[key] = shaped
        return shaped

    def to_camera(self, p_world: Array) -> Array:
        """World points in every camera's frame: (..., 3) -> (C, ..., 3), m.

        ``x_c = (p - centre_c) R_c^T``, as :func:`to_camera` computes it for one camera.
        """
        p = np.asarray(p_world, dtype=float)
        d = (p[None] - self._per_camera("centre", p.ndim - 1)).reshape(len(self.f), -1, 3)
        return (d @ self._per_camera("RT", 0)).reshape((len(self.f),) + p.shape)

    def pixels(self, x: Array) -> Array:
        """Pixels (C, ..., 2) of points in camera coordinates ``x`` (C, ..., 3).

        ``uv = principal + f (x, y) / z``; no check that z > 0 (callers keep points in
        front of the cameras).
        """
        k = x.ndim - 2
        f = self._per_camera("f", k + 1)
        return f * x[..., :2] / x[..., 2:] + self._per_camera("principal", k)

    def pixel_jacobian(self, x: Array) -> Array:
        """d uv / d p_world (C, ..., 2, 3) at points in camera coordinates ``x`` (C, ..., 3).

        ``d uv / d p = f / z (R[:2] - (x, y) / z outer R[2])``, px/m (exact).
        """
        k = x.ndim - 2
        z = x[..., 2]
        R01 = self._per_camera("R01", k)  # (C, 1.., 2, 3)
        R2 = self._per_camera("R2", k)  # (C, 1.., 3)
        xy_z = x[..., :2] / z[..., None]
        f_z = self._per_camera("f", k) / z
        return f_z[..., None, None] * (R01 - xy_z[..., :, None] * R2[..., None, :])

    def project_points(self, p_world: Array) -> tuple[Array, Array]:
        """Pixels of world points in every camera and their Jacobian.

        Parameters
        ----------
        p_world : ndarray, shape (..., 3), m

        Returns
        -------
        uv : ndarray, shape (C, ..., 2), px
        duv_dp : ndarray, shape (C, ..., 2, 3), px/m
        """
        x = self.to_camera(p_world)
        return self.pixels(x), self.pixel_jacobian(x)

    def sphere_image(self, x: Array, radius: float | Array) -> tuple[Array, Array]:
        """:func:`sphere_image` of spheres at camera coordinates ``x`` (C, ..., 3).

        Returns the ellipse centres (C, ..., 2) and equal-area radii (C, ...), px.
        """
        k = x.ndim - 2
        f, cx, cy = (self._per_camera(name, k) for name in ("f", "cx", "cy"))
        return sphere_image(f, cx, cy, x, radius)

    def sphere_images(
        self, centre_world: Array, radius: float | Array
    ) -> tuple[Array, Array, Array, Array]:
        """Spheres' images in every camera and their (approximate) Jacobian.

        Parameters
        ----------
        centre_world : ndarray, shape (..., 3), m
        radius : float or ndarray broadcasting against ``centre_world[..., 0]``, m

        Returns
        -------
        uv : ndarray, shape (C, ..., 2), px
            Ellipse centres (:func:`sphere_image`).
        rho : ndarray, shape (C, ...), px
            Equal-area radii.
        duv_dp : ndarray, shape (C, ..., 2, 3), px/m
            The Jacobian of the projected sphere centre, standing for the ellipse
            centre's: they differ by the derivative of the centre's shift under
            perspective, at most about ``1.5 (1 + t^2) (r / z)^2 f / z``, with ``t`` the
            tangent of the centre's angle off the optical axis (1e-3 of ``f / z`` for
            the coursework's spheres at 18 m).
        drho_dp : ndarray, shape (C, ..., 3), px/m
            ``-rho / z R[2]``, the derivative of ``f r / z``: it leaves out how the
            ellipse grows off the optical axis, at most about
            ``(t / 2 + 2 (r / z)^2) rho / z`` (a few percent of it near the axis, 20 %
            at the coursework images' corners).

        Notes
        -----
        Approximate because the estimators' Gauss-Newton steps need no more: the fitted
        positions come from the residuals, which are exact; ``tests/test_camera.py``
        holds the approximation to these bounds against central differences.
        """
        x = self.to_camera(centre_world)
        uv, rho = self.sphere_image(x, radius)
        R2 = self._per_camera("R2", x.ndim - 2)
        drho_dp = -(rho / x[..., 2])[..., None] * R2
        return uv, rho, self.pixel_jacobian(x), drho_dp
