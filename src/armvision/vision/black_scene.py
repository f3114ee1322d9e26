"""The fixed scene round the black arm: the base and the ground, where they cut its outline.

The black arm's estimator (:mod:`armvision.vision.black`) fits the arm's outline; where the
ground or the base hides part of the arm, the dark shape ends on a cut, not an outline.
This module knows the scene, not the arm: the base's image in each camera (where its
shaded side may look as dark as the arm, and the box round it), the fixed link 1's pixels
(the arm is in an image only if they are dark), and the test of a boundary pixel against
parts of the arm given as capsules (segments with a radius, a sphere one of length zero).
"""

from __future__ import annotations

import cv2
import numpy as np

from armvision import camera as cam_mod
from armvision.camera import Camera
from armvision.robot import BASE_IN_WORLD, Arm

Array = np.ndarray


class BlackScene:
    """The base and the ground in the coursework cameras, for the black arm.

    Parameters
    ----------
    arm : Arm
    cameras : tuple of Camera
    margin_m : float
        A boundary pixel whose ray meets the ground or base this close to a part of the
        arm is a cut by the scene, not an outline.
    offset_px : float
        The largest image offset (calibration error) the estimator allows, px.

    Attributes
    ----------
    unknown : tuple of ndarray, each shape (H, W), uint8
        Per camera, where the base's side may be seen: dark there is unknown.
    link1_probe : tuple of ndarray, each shape (S, 2), px
        Per camera, pixels on link 1's axis between the yellow and blue spheres.
    base_box : tuple of ndarray, each shape (2, 2), px
        Per camera, a pixel box round the base and the yellow sphere (min, max corners).
    """

    def __init__(
        self, arm: Arm, cameras: tuple[Camera, ...], margin_m: float, offset_px: float
    ) -> None:
        self.arm = arm
        self.cameras = cameras
        self.margin_m = margin_m
        self.offset_px = offset_px
        self.unknown = tuple(self._base_side_mask(c) for c in cameras)
        self.link1_probe = tuple(self._static_probe(c) for c in cameras)
        self.base_box = tuple(self._base_box_of(c) for c in cameras)

    def _base_side_mask(self, cam: Camera, margin_px: int = 4) -> Array:
        """Pixels where the base's side may be seen, uint8 (H, W): dark there is unknown.

        The white base's shaded side is as dark as the arm at the lowest light. The
        region is the base's image below its top face, grown by ``margin_px`` (a few px
        of calibration error); grown from the face's front edge it stays well below the
        yellow sphere, which stands in the middle of the face.
        """
        angle = np.linspace(0, 2 * np.pi, 180, endpoint=False)
        ring = np.column_stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
        ring *= self.arm.base_radius
        bottom = cam_mod.project(cam, ring)
        top = cam_mod.project(cam, ring + [0.0, 0.0, self.arm.base_height])
        hull = cv2.convexHull(np.rint(np.vstack([bottom, top])).astype(np.int32))
        mask = np.zeros((cam.height, cam.width), np.uint8)
        cv2.fillConvexPoly(mask, hull, 255)
        cv2.fillConvexPoly(mask, np.rint(top).astype(np.int32), 0)
        # The camera looks down on the base: its side shows below the face's middle only.
        mask[: int(np.ceil(top[:, 1].mean()))] = 0
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin_px + 1,) * 2)
        return cv2.dilate(mask, kernel)

    def _base_box_of(self, cam: Camera, margin_px: float = 20.0) -> Array:
        """Pixel box (2, 2) around the base and the yellow sphere: where their cuts lie."""
        angle = np.linspace(0, 2 * np.pi, 72, endpoint=False)
        ring = np.column_stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
        ring *= self.arm.base_radius
        top = self.arm.spheres[0].offset + self.arm.spheres[0].radius + BASE_IN_WORLD[2]
        uv = cam_mod.project(cam, np.vstack([ring, ring + [0.0, 0.0, top]]))
        return np.array([uv.min(axis=0) - margin_px, uv.max(axis=0) + margin_px])

    def _static_probe(self, cam: Camera, samples: int = 12) -> Array:
        """Pixels on link 1's axis between the yellow and blue spheres, (S, 2).

        Link 1 never moves (it turns about its own axis), so the arm is in an image
        only if these are dark.
        """
        l1 = self.arm.link_lengths[0]
        yellow, blue = self.arm.spheres[0], self.arm.spheres[1]
        z = np.linspace(
            yellow.offset + yellow.radius + 0.1, l1 - blue.radius + blue.offset - 0.1, samples
        )
        p_world = np.column_stack([np.zeros(samples), np.zeros(samples), z]) + BASE_IN_WORLD
        return cam_mod.project(cam, p_world)

    def paths(self, c: int, uv: Array, samples: int = 5) -> Array:
        """Points along each pixel's ray from its first base or ground hit to the ground.

        Returns (N, samples, 3), world frame; NaN where the ray rises (meets neither).
        """
        origin, d = cam_mod.back_project(self.cameras[c], uv)
        R, h = self.arm.base_radius, self.arm.base_height
        dz = d[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            s_ground = np.where(dz < 0, -origin[2] / dz, np.nan)
            s_top = (h - origin[2]) / dz
            top = origin + s_top[:, None] * d
            on_top = (dz < 0) & (np.hypot(top[:, 0], top[:, 1]) <= R)
            # The side: |o_xy + s d_xy| = R, the nearer root, at a height within the base.
            a = d[:, 0] ** 2 + d[:, 1] ** 2
            b = 2 * (origin[0] * d[:, 0] + origin[1] * d[:, 1])
            cc = origin[0] ** 2 + origin[1] ** 2 - R * R
            disc = b * b - 4 * a * cc
            s_side = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
            z_side = origin[2] + s_side * dz
            on_side = (disc >= 0) & (s_side > 0) & (z_side >= 0) & (z_side <= h) & ~on_top
        s_first = np.where(on_top, s_top, np.where(on_side, s_side, s_ground))
        lam = np.linspace(0.0, 1.0, samples)
        s = s_first[:, None] + lam[None] * (s_ground - s_first)[:, None]
        return origin + s[..., None] * d[:, None, :]

    def near(self, paths: Array, ends: Array, radius: Array) -> Array:
        """Which paths (N, S, 3) pass within ``margin_m`` of any of the capsules, (N,) bool.

        ``ends`` (K, 2, 3) are the capsules' end points, world frame (a sphere's twice
        its centre), ``radius`` (K,) their radii, m.
        """
        near = np.zeros(len(paths), bool)
        valid = np.isfinite(paths[:, 0, 0])
        for (a, b), r in zip(ends, radius, strict=True):
            ab = b - a
            t = np.clip(((paths - a) @ ab) / max(ab @ ab, 1e-12), 0, 1)
            diff = paths - (a + t[..., None] * ab)
            close = np.einsum("msk,msk->ms", diff, diff) < max(r + self.margin_m, 0.0) ** 2
            near |= valid & close.any(axis=1)
        return near

    def cut(
        self,
        points: Array,
        camera: Array,
        paths: Array,
        static_cut: Array,
        ends: Array,
        radius: Array,
    ) -> Array:
        """Which boundary points lie on a cut by the ground or base, (N,) bool.

        A point is on a cut when its ray, between where it first meets the base or
        ground and where it meets the ground (``paths``, from :meth:`paths`), passes
        within ``margin_m`` of a part of the arm. That path lies at or below the base's
        top, so besides the fixed parts' cuts (``static_cut``) only the moving parts
        (capsules ``ends`` (K, 2, 3), ``radius`` (K,), world frame) reaching that low
        are tested, and only at points near their images (``points`` (N, 2) px in
        cameras ``camera`` (N,)).
        """
        floor = self.arm.base_height + self.margin_m
        low = ends[:, :, 2].min(axis=1) - radius <= floor
        if not low.any() or len(points) == 0:
            return static_cut
        ends, radius = ends[low], radius[low]
        candidate = np.zeros(len(points), bool)
        for c, cam in enumerate(self.cameras):
            mine = np.flatnonzero(camera == c)
            if mine.size == 0:
                continue
            uv = cam_mod.project(cam, ends)
            depth = cam_mod.depth(cam, ends).min(axis=1)
            reach = cam.f * (radius + self.margin_m) / np.maximum(depth, 1e-3)
            reach += self.offset_px
            for k in range(len(ends)):
                inside = segment_distance(points[mine], uv[k, 0], uv[k, 1]) < reach[k]
                candidate[mine[inside]] = True
        cut = static_cut.copy()
        index = np.flatnonzero(candidate)
        if index.size:
            cut[index] |= self.near(paths[index], ends, radius)
        return cut


def segment_distance(points: Array, a: Array, b: Array) -> Array:
    """Distance of points (N, 2) to the segment from a to b (2,), px."""
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    diff = points - (a + t[:, None] * ab)
    return np.sqrt(np.einsum("ij,ij->i", diff, diff))
