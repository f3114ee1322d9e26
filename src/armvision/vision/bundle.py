"""The camera calibration's bundle adjustment: its parameters, points and residuals.

What :mod:`armvision.vision.calibration` fits, laid out: per camera a move from its start
(``dC``, a rotation vector ``w``, a relative focal change ``s``: :func:`moved_camera`,
:func:`camera_change`), then the nuisance parameters (each sphere view's boundary inset,
the yellow sphere's height offsets), then every frame's q; the silhouette points it fits
(:func:`pair_points`) and their residuals to the spheres' predicted outlines with the
Jacobian (:class:`Problem`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from armvision import kinematics
from armvision.camera import Camera, back_project, sphere_image, sphere_image_radius
from armvision.robot import BASE_IN_WORLD, Arm
from armvision.vision.joints import JointEstimator
from armvision.vision.segment import ColourFrame

Array = np.ndarray
#: Camera parameters per camera: dC (3, m), w (3, rad), s (1, relative focal change).
CAMERA_PARAMETERS = 7
#: Then one boundary inset (px) per camera and sphere: where the colour front end puts a
#: sphere's edge pixels, a nuisance parameter (a fixed inset biases the image radii, and
#: through them the scale, so the focal length and the distance to the arm).
INSETS = 8
#: Then the yellow sphere's image height offset (px) per camera, a nuisance parameter:
#: the base hides its lower outline and link 1 its top, and on the arcs left the
#: rasterised outline differs from the circle by up to 1 px (measured: 0.4 px in near
#: 45 deg, 1.0-1.4 px at the sides), the same in every frame for the fixed sphere, so
#: what it says about its height is biased. Its horizontal position (the rasterisation
#: is symmetric about its centre) and size still hold the cameras; the moving spheres,
#: about the fixed joint 2, give the height.
YELLOW_OFFSETS = 2
#: Columns before each frame's q.
LEAD = 2 * CAMERA_PARAMETERS + INSETS + YELLOW_OFFSETS
#: The insets' columns.
INSET_COLUMNS = slice(2 * CAMERA_PARAMETERS, 2 * CAMERA_PARAMETERS + INSETS)


@dataclass(frozen=True)
class Points:
    """Every frame's silhouette points, flattened.

    ``frame`` (N,) indexes the frames, ``camera`` (N,) is 0 or 1, ``sphere`` (N,) 0..3.
    """

    points: Array
    frame: Array
    camera: Array
    sphere: Array


def rotation_vector_matrix(w: Array) -> Array:
    """``Exp(w)``: the rotation by ``|w|`` rad about ``w``, shape (3, 3) (Rodrigues)."""
    w = np.asarray(w, dtype=float)
    theta = float(np.linalg.norm(w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if theta < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + np.sin(theta) / theta * K + (1 - np.cos(theta)) / theta**2 * (K @ K)


def rotation_angle(R_a: Array, R_b: Array) -> float:
    """The angle of the rotation between two orientations, rad."""
    c = (np.trace(np.asarray(R_a) @ np.asarray(R_b).T) - 1) / 2
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def moved_camera(cam: Camera, dC: Array, w: Array, s: float) -> Camera:
    """``cam`` moved by ``dC`` (m), turned by ``R0 Exp(w)`` and zoomed by ``1 + s``."""
    R = cam.R @ rotation_vector_matrix(w)
    C = cam.C + np.asarray(dC, dtype=float)
    return replace(
        cam,
        f=float(cam.f * (1 + s)),
        centre_world=(float(C[0]), float(C[1]), float(C[2])),
        R_world_to_cam=tuple((float(r[0]), float(r[1]), float(r[2])) for r in R),
    )


class Problem:
    """The bundle adjustment's residuals and Jacobian around start cameras."""

    def __init__(self, arm: Arm, cams: tuple[Camera, Camera], pts: Points):
        self.arm = arm
        self.cams = cams
        self.pts = pts
        self.n_frames = int(pts.frame.max()) + 1
        self.radii = np.array([s.radius for s in arm.spheres])
        self.R0 = np.array([c.R for c in cams])  # (2, 3, 3)
        self.C0 = np.array([c.C for c in cams])  # (2, 3)
        self.f0 = np.array([c.f for c in cams])  # (2,)
        self.principal = np.array([[c.cx, c.cy] for c in cams])  # (2, 2)
        self.n = LEAD + 4 * self.n_frames
        # Column of each point's q block, camera block and inset.
        self.q_cols = LEAD + 4 * pts.frame[:, None] + np.arange(4)
        self.inset_col = 2 * CAMERA_PARAMETERS + 4 * pts.camera + pts.sphere
        self.yellow = np.flatnonzero(pts.sphere == 0)
        self.yellow_col = 2 * CAMERA_PARAMETERS + INSETS + pts.camera[self.yellow]
        self.c_cols = CAMERA_PARAMETERS * pts.camera[:, None] + np.arange(CAMERA_PARAMETERS)

    def split(self, x: Array) -> tuple[Array, Array]:
        """Camera parameters (2, 7) and q (F, 4) of a parameter vector."""
        cams = x[: 2 * CAMERA_PARAMETERS].reshape(2, CAMERA_PARAMETERS)
        return cams, x[LEAD:].reshape(self.n_frames, 4)

    def insets(self, x: Array) -> Array:
        """The boundary insets (2, 4), px, (camera, sphere)."""
        return x[INSET_COLUMNS].reshape(2, 4)

    def cameras(self, x: Array) -> tuple[Camera, Camera]:
        """The start cameras moved by the camera parameters of ``x``."""
        cam_x = self.split(x)[0]
        one, two = (
            moved_camera(c, p[:3], p[3:6], p[6]) for c, p in zip(self.cams, cam_x, strict=True)
        )
        return one, two

    def residuals(self, x: Array) -> tuple[Array, Array, None]:
        """Residuals (N,), px, and their Jacobian (N, P)."""
        cam_x, q = self.split(x)
        pts = self.pts
        R = np.array([self.R0[c] @ rotation_vector_matrix(cam_x[c, 3:6]) for c in range(2)])
        C = self.C0 + cam_x[:, :3]
        f = self.f0 * (1 + cam_x[:, 6])
        centres, jac = kinematics.sphere_jacobians(self.arm, q)  # (F, 4, 3), (F, 4, 3, 4)
        P = centres[pts.frame, pts.sphere] + BASE_IN_WORLD  # (N, 3), world
        dP_dq = jac[pts.frame, pts.sphere]  # (N, 3, 4)
        Rc = R[pts.camera]  # (N, 3, 3)
        v = P - C[pts.camera]
        xc = np.einsum("nij,nj->ni", Rc, v)  # camera coordinates (N, 3)
        fc = f[pts.camera]
        pp = self.principal[pts.camera]
        radii = self.radii[pts.sphere]
        uv, _ = sphere_image(fc, pp[:, 0], pp[:, 1], xc, radii)
        uv[self.yellow, 1] += x[self.yellow_col]
        d = pts.points - uv
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        nrm = d / np.maximum(dist, 1e-9)[:, None]
        # The outline is an ellipse: its reach towards each point, not the equal-area
        # radius (which leaves up to a third of a pixel of pattern round each sphere,
        # the same in every frame, for the cameras' parameters to absorb).
        reach = sphere_image_radius(fc, xc, radii, nrm)
        res = dist - reach + x[self.inset_col]
        # d reach / d xc (through the cone of rays) and / d the direction's angle, by
        # central differences of the closed form (exact to about 1e-8 of it).
        dreach_dx = np.empty_like(xc)
        for j in range(3):
            step = np.zeros(3)
            step[j] = 1e-5  # m
            dreach_dx[:, j] = (
                sphere_image_radius(fc, xc + step, radii, nrm)
                - sphere_image_radius(fc, xc - step, radii, nrm)
            ) / 2e-5
        t = np.stack([-nrm[:, 1], nrm[:, 0]], axis=-1)
        turn = 1e-5  # rad
        dreach_da = (
            sphere_image_radius(fc, xc, radii, nrm * np.cos(turn) + t * np.sin(turn))
            - sphere_image_radius(fc, xc, radii, nrm * np.cos(turn) - t * np.sin(turn))
        ) / (2 * turn)
        # The centre uv moves the distance (d dist / d uv = -nrm) and the direction
        # (d angle / d uv = -t / dist).
        dres_duv = -nrm + (dreach_da / np.maximum(dist, 1e-9))[:, None] * t
        # d res / d xc: through the projected centre (pinhole) and the reach.
        z = xc[:, 2]
        xy_z = xc[:, :2] / z[:, None]
        duv_dx = np.zeros((len(z), 2, 3))
        duv_dx[:, 0, 0] = duv_dx[:, 1, 1] = fc / z
        duv_dx[:, :, 2] = -(fc / z)[:, None] * xy_z
        dres_dx = np.einsum("ni,nij->nj", dres_duv, duv_dx) - dreach_dx
        # xc = R (P - C): d/dP = R, d/dC = -R, d/dw = -R [v]x.
        dres_dP = np.einsum("nj,nji->ni", dres_dx, Rc)
        J = np.zeros((len(res), self.n))
        rows = np.arange(len(res))[:, None]
        J[rows, self.q_cols] = np.einsum("ni,nik->nk", dres_dP, dP_dq)
        block = np.empty((len(res), CAMERA_PARAMETERS))
        block[:, :3] = -dres_dP
        block[:, 3:6] = np.cross(v, dres_dP)  # h . (-[v]x dw) = (v x h) . dw
        # d uv / d s = (uv - principal) f0 / f, d reach / d s = reach f0 / f.
        scale = self.f0[pts.camera] / fc
        block[:, 6] = (np.einsum("ni,ni->n", dres_duv, uv - pp) - reach) * scale
        J[rows, self.c_cols] = block
        J[np.arange(len(res)), self.inset_col] = 1.0
        J[self.yellow, self.yellow_col] = dres_duv[self.yellow, 1]
        return res, J, None


def against_base(arm: Arm, cam: Camera, uv: Array, margin_m: float = 0.1) -> Array:
    """Which pixels' rays, past the yellow sphere, meet the white base (N,) bool.

    The ray leaves the base's vertical cylinder (radius ``base_radius``) below its top
    (plus ``margin_m``): what lies behind the pixel is the base, not sky or ground. The
    colour front end puts the yellow sphere's edge about 0.5 px further in there than
    against the sky and ground (measured on rendered frames at the true cameras), so
    the calibration leaves those points out.
    """
    origin, d = back_project(cam, uv)
    # Far crossing of x^2 + y^2 = r^2 by origin + s d.
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (origin[0] * d[:, 0] + origin[1] * d[:, 1])
    c = origin[0] ** 2 + origin[1] ** 2 - arm.base_radius**2
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (-b + np.sqrt(disc)) / (2 * a)
    z = origin[2] + s * d[:, 2]
    return (disc > 0) & (z < arm.base_height + margin_m)


def pair_points(
    estimator: JointEstimator, frames: Sequence[tuple[ColourFrame, ColourFrame]], q: Array
) -> Points:
    """Every frame's silhouette points at ``q`` (F, 4).

    The yellow sphere's points in front of the base are left out (:func:`against_base`).
    """
    points, frame, camera, sphere = [], [], [], []
    for k, pair in enumerate(frames):
        p, c, s = estimator.silhouettes(pair, q[k])
        drop = np.zeros(len(p), bool)
        for i, cam in enumerate(estimator.cameras):
            mine = (c == i) & (s == 0)
            drop[mine] = against_base(estimator.arm, cam, p[mine])
        p, c, s = p[~drop], c[~drop], s[~drop]
        points.append(p)
        frame.append(np.full(len(p), k))
        camera.append(c)
        sphere.append(s)
    return Points(
        np.concatenate(points),
        np.concatenate(frame),
        np.concatenate(camera),
        np.concatenate(sphere),
    )


def camera_change(start: Camera, cam: Camera) -> Array:
    """``cam``'s parameters from ``start``, shape (7,): dC (m), w (rad), s (relative).

    The inverse of :func:`moved_camera`: ``moved_camera(start, *split)`` is ``cam``.
    """
    from scipy.spatial.transform import Rotation

    w = Rotation.from_matrix(start.R.T @ cam.R).as_rotvec()
    return np.concatenate([cam.C - start.C, w, [cam.f / start.f - 1]])
