"""The simulated world: arm, targets, light and two cameras, stepped in time.

The original's joint controllers applied a position command almost at once, clipped to
the joint limits and slew-limited to 5 rad/s; the targets moved the same way at 5 m/s.
The world reproduces exactly that, kinematically: each :meth:`World.step` moves the
joints (and any commanded target) toward their commands by at most ``speed * dt`` and
lets MuJoCo place every body. MuJoCo renders the two cameras and is the source of the
ground truth (its own body and geom poses, not :mod:`armvision.kinematics`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from armvision.camera import CAMERAS, Camera
from armvision.robot import BASE_IN_WORLD, JOINTS, SPHERES, Arm, Variant, make_arm
from armvision.sim import light
from armvision.sim._gl import load_mujoco, make_renderer
from armvision.sim.scene import LIGHTING, SKY_GREY, Lighting, build_xml
from armvision.target_paths import box_path_world, sphere_path_world

Array = np.ndarray

#: Slew limit of a target command, m/s.
TARGET_SPEED = 5.0
#: Objects whose visibility :meth:`World.visible_fractions` measures, in its row order.
VISIBILITY_OBJECTS = (*SPHERES, "target", "box")


def _ball_points(n: int = 64) -> Array:
    """A fixed, even spread of ``n`` points inside the unit ball (no randomness)."""
    i = np.arange(n) + 0.5
    radius = np.cbrt(i / n)
    polar = np.arccos(1 - 2 * ((i * 0.618033988749895) % 1.0))
    azimuth = np.pi * (1 + 5**0.5) * i
    return radius[:, None] * np.column_stack(
        [np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)]
    )


_BALL = _ball_points()


@dataclass(frozen=True)
class Truth:
    """Ground truth of one instant. Positions in the base frame, m.

    Attributes
    ----------
    t : float
        s.
    q : ndarray, shape (4,)
        rad.
    joints_base : ndarray, shape (4, 3)
        J1, J2, J4, EE (:data:`armvision.robot.JOINTS` order).
    spheres_base : ndarray, shape (4, 3)
        Sphere centres (:data:`armvision.robot.SPHERES` order).
    target_base, box_base : ndarray, shape (3,), or None
        None when the world has no targets.
    light : float
        The ambient level (0.1 to 0.7).
    """

    t: float
    q: Array
    joints_base: Array
    spheres_base: Array
    target_base: Array | None
    box_base: Array | None
    light: float

    def as_dict(self, variant: str) -> dict[str, Any]:
        """JSON-ready form, with named joints and spheres."""

        def vec(p: Array | None) -> list[float] | None:
            return None if p is None else [float(x) for x in p]

        return {
            "t": self.t,
            "variant": variant,
            "q": vec(self.q),
            "joints_base": {n: vec(p) for n, p in zip(JOINTS, self.joints_base, strict=True)},
            "spheres_base": {n: vec(p) for n, p in zip(SPHERES, self.spheres_base, strict=True)},
            "target_base": vec(self.target_base),
            "box_base": vec(self.box_base),
            "light": self.light,
        }


class _Mover:
    """A point that follows a path, or a command at a bounded speed."""

    def __init__(self, path: Any) -> None:
        self.path = path
        self.command: Array | None = None
        self.position = path(0.0)

    def step(self, t: float, dt: float) -> None:
        if self.command is None:
            self.position = self.path(t)
        else:
            delta = self.command - self.position
            dist = float(np.linalg.norm(delta))
            limit = TARGET_SPEED * dt
            self.position = self.position + (delta if dist <= limit else delta * limit / dist)


def _finite_vector(value: Array, size: int, what: str) -> Array:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise ValueError(f"{what} must have {size} values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite, got {arr.tolist()}")
    return arr


class World:
    """The coursework world in MuJoCo.

    Parameters
    ----------
    variant : {"colour", "black"}
    light_sweep : bool
        Sweep the ambient light as the original did (SPEC section 4); otherwise hold it
        at :data:`armvision.sim.light.STEADY`.
    targets : bool
        Show the target sphere and the box (moving on S(t) and B(t) until commanded).
    cameras : tuple of Camera
        Defaults to the coursework's two.
    markers_world : ndarray, shape (N, 3), optional
        Small flat magenta spheres, for camera-fidelity checks.
    frame_rate : float
        Hz; the default step is ``1 / frame_rate``.

    Examples
    --------
    >>> with World() as world:
    ...     _ = world.set_joint_command([0.0, 0.5, 0.0, 0.0])  # the command, clipped
    ...     world.step()
    ...     image1, image2 = world.render()           # BGR, (800, 800, 3) uint8
    >>> image1.shape, image1.dtype.name
    ((800, 800, 3), 'uint8')
    """

    def __init__(
        self,
        variant: Variant = "colour",
        *,
        light_sweep: bool = True,
        targets: bool = True,
        cameras: tuple[Camera, ...] = CAMERAS,
        markers_world: Array | None = None,
        frame_rate: float = 30.0,
        lighting: Lighting = LIGHTING,
    ) -> None:
        self.arm: Arm = make_arm(variant)
        self.cameras = cameras
        self.light_sweep = light_sweep
        self.has_targets = targets
        self.frame_rate = frame_rate
        self.lighting = lighting
        mujoco = load_mujoco()
        self._mj = mujoco
        self.xml = build_xml(self.arm, cameras, lighting=lighting, markers_world=markers_world)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self._renderer: Any = None
        self._qadr = [self.model.joint(f"joint{k}").qposadr[0] for k in range(1, 5)]
        self._joint_bodies = [self.model.body(n).id for n in ("link1", "link2", "link4")]
        self._ee_site = self.model.site("ee").id
        self._sphere_geoms = [self.model.geom(f"sphere_{n}").id for n in SPHERES]
        self._target_mocap = self.model.body("target").mocapid[0]
        self._box_mocap = self.model.body("box").mocapid[0]
        if not targets:
            for name in ("target", "box"):
                self.model.geom_rgba[self.model.geom(name).id, 3] = 0.0
        self._sky = np.full(
            (cameras[0].height, cameras[0].width, 3), round(SKY_GREY * 255), np.uint8
        )
        self._target = _Mover(sphere_path_world)
        self._box = _Mover(box_path_world)
        self.t = 0.0
        self._q = np.zeros(4)
        self._q_command = np.zeros(4)
        self._update()

    # -- state -------------------------------------------------------------------------

    @property
    def q(self) -> Array:
        """The true joint angles, shape (4,), rad."""
        return self._q.copy()

    @property
    def q_command(self) -> Array:
        """The current joint command after clipping, shape (4,), rad."""
        return self._q_command.copy()

    def set_joint_command(self, q: Array) -> Array:
        """Command the four joints, as the position controllers of the original did.

        The command is clipped to the joint limits; the joints move toward it at up to
        ``arm.max_joint_speed`` as time advances.

        Returns
        -------
        ndarray, shape (4,)
            The clipped command.
        """
        self._q_command = self.arm.clip(_finite_vector(q, 4, "joint command"))
        return self.q_command

    def set_q(self, q: Array) -> None:
        """Put the arm at ``q`` at once (and command it to stay there).

        Raises
        ------
        ValueError
            ``q`` is not 4 finite angles within the joint limits.
        """
        q = _finite_vector(q, 4, "q")
        if not self.arm.within_limits(q):
            raise ValueError(
                f"q = {q.tolist()} is outside the joint limits "
                f"(q1 in [-pi, pi], q2..q4 in [-pi/2, pi/2])"
            )
        self._q = self.arm.clip(q)
        self._q_command = self._q.copy()
        self._update()

    def set_time(self, t: float) -> None:
        """Jump to time ``t`` (s): the light and the targets' paths follow."""
        if not np.isfinite(t) or t < 0:
            raise ValueError(f"time must be finite and >= 0, got {t}")
        self.t = float(t)
        self._target.step(self.t, 0.0)
        self._box.step(self.t, 0.0)
        self._update()

    def set_target_command(self, p_base: Array) -> None:
        """Command the target sphere's centre (base frame); it moves there at 5 m/s."""
        self._target.command = _finite_vector(p_base, 3, "target command") + BASE_IN_WORLD

    def set_box_command(self, p_base: Array) -> None:
        """Command the box's centre (base frame); it moves there at 5 m/s."""
        self._box.command = _finite_vector(p_base, 3, "box command") + BASE_IN_WORLD

    def place_targets(
        self, target_base: Array | None = None, box_base: Array | None = None
    ) -> None:
        """Put the sphere and/or the box at a position at once (and keep them there)."""
        for mover, p, what in ((self._target, target_base, "target"), (self._box, box_base, "box")):
            if p is not None:
                mover.command = _finite_vector(p, 3, f"{what} position") + BASE_IN_WORLD
                mover.position = mover.command.copy()
        self._update()

    def follow_paths(self) -> None:
        """Send the sphere and the box back to S(t) and B(t)."""
        self._target.command = None
        self._box.command = None
        self.set_time(self.t)

    def step(self, dt: float | None = None) -> None:
        """Advance time by ``dt`` (default one frame) and move joints and targets."""
        dt = 1.0 / self.frame_rate if dt is None else float(dt)
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        self.t += dt
        limit = self.arm.max_joint_speed * dt
        self._q = self._q + np.clip(self._q_command - self._q, -limit, limit)
        self._target.step(self.t, dt)
        self._box.step(self.t, dt)
        self._update()

    def _update(self) -> None:
        self.data.qpos[self._qadr] = self._q
        self.data.mocap_pos[self._target_mocap] = self._target.position
        self.data.mocap_pos[self._box_mocap] = self._box.position
        self.data.time = self.t
        self._mj.mj_kinematics(self.model, self.data)
        self._mj.mj_camlight(self.model, self.data)

    @property
    def light_level(self) -> float:
        """The ambient level now (0.1 to 0.7)."""
        if not self.light_sweep:
            return light.STEADY
        return float(light.ambient_level(light.frame_index(self.t)))

    # -- outputs -----------------------------------------------------------------------

    def truth(self) -> Truth:
        """Ground truth read from MuJoCo's own poses, base frame."""
        d = self.data
        joints = np.vstack([d.xpos[self._joint_bodies], d.site_xpos[self._ee_site]])
        return Truth(
            t=self.t,
            q=self.q,
            joints_base=joints - BASE_IN_WORLD,
            spheres_base=d.geom_xpos[self._sphere_geoms] - BASE_IN_WORLD,
            target_base=(d.mocap_pos[self._target_mocap] - BASE_IN_WORLD)
            if self.has_targets
            else None,
            box_base=(d.mocap_pos[self._box_mocap] - BASE_IN_WORLD) if self.has_targets else None,
            light=self.light_level,
        )

    def visible_fractions(self) -> Array:
        """How much of each object each camera sees, from MuJoCo's ray casting.

        Rays from each camera's centre toward 64 fixed points inside each object; the
        fraction that meet that object first (not a link, another sphere, the ground).
        Ground truth for evaluation: which spheres were hidden, and how much.

        Returns
        -------
        ndarray, shape (6, n_cameras)
            Rows in :data:`VISIBILITY_OBJECTS` order (yellow, blue, green, red, target,
            box); 0 for the targets when the world has none.
        """
        return self.visible_points()[1].mean(axis=-1)

    def visible_points(self) -> tuple[Array, Array]:
        """The points :meth:`visible_fractions` casts rays to, and which rays meet them.

        Returns
        -------
        points : ndarray, shape (6, 64, 3), world frame, m
            64 fixed points inside each object, rows in :data:`VISIBILITY_OBJECTS` order.
        seen : ndarray of bool, shape (6, n_cameras, 64)
            Whether each camera's ray toward a point meets that object first (all False
            for the targets when the world has none).
        """
        mj, m, d = self._mj, self.model, self.data
        geoms = self._sphere_geoms + [m.geom("target").id, m.geom("box").id]
        extents = [np.full(3, 0.9 * m.geom_size[g, 0]) for g in geoms[:5]]
        extents.append(0.9 * m.geom_size[geoms[5]])
        n = len(_BALL)
        points = np.stack([d.geom_xpos[g] + _BALL * e for g, e in zip(geoms, extents, strict=True)])
        seen = np.zeros((len(geoms), len(self.cameras), n), dtype=bool)
        geomid = np.empty(n, np.int32)
        dist = np.empty(n)
        for row, g in enumerate(geoms):
            if row >= 4 and not self.has_targets:
                continue
            for c, cam in enumerate(self.cameras):
                vec = points[row] - cam.C
                vec /= np.linalg.norm(vec, axis=1, keepdims=True)
                mj.mj_multiRay(m, d, cam.C, vec.ravel(), None, 1, -1, geomid, dist, None, n, 1e3)
                seen[row, c] = geomid == g
        return points, seen

    def render(self) -> tuple[Array, ...]:
        """Both camera images now, each ``(H, W, 3) uint8`` in BGR order."""
        return tuple(self.render_camera(i) for i in range(len(self.cameras)))

    def render_camera(self, index: int, *, segmentation: bool = False) -> Array:
        """One camera's image.

        Returns BGR ``uint8`` (H, W, 3), or with ``segmentation`` the ``(H, W)`` int array
        of geom ids (-1 for the sky).
        """
        cam = self.cameras[index]
        if self._renderer is None:
            self._renderer = make_renderer(self.model, cam.height, cam.width)
        renderer = self._renderer
        level = self.light_level
        self.model.light_ambient[0] = self.lighting.ambient_gain * level
        renderer.update_scene(self.data, camera=cam.name)
        if segmentation:
            renderer.enable_segmentation_rendering()
            try:
                seg = renderer.render()
            finally:
                renderer.disable_segmentation_rendering()
            ids = seg[..., 0].astype(np.int32)
            return np.where(seg[..., 1] == self._mj.mjtObj.mjOBJ_GEOM, ids, -1)
        image = cv2.cvtColor(renderer.render(), cv2.COLOR_RGB2BGR)
        # The sky: every pixel no geom covered (see armvision.sim.scene.NEAR_BLACK).
        cv2.copyTo(self._sky, cv2.inRange(image, (0, 0, 0), (0, 0, 0)), image)
        return image

    def close(self) -> None:
        """Free the renderer's GL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
