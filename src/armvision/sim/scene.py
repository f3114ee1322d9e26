"""The MuJoCo scene, generated from the models that kinematics and vision use.

Everything comes from :mod:`armvision.robot`, :mod:`armvision.camera` and
:mod:`armvision.target_shapes`, so the simulated world cannot drift from them.

The arm is a body chain with one hinge per joint; the bodies' origins are J1, J2, J2
and J4. The target sphere and the box are mocap bodies that the world moves directly.
Rendering settings follow NOTES: no shadows, no multisampling.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from armvision.camera import Camera
from armvision.robot import BASE_IN_WORLD, Arm
from armvision.target_shapes import TARGETS, TargetGeometry

#: Body of each chain frame k (0 = the fixed world).
BODY_OF_FRAME = ("world", "link1", "link2", "link3", "link4")

SKY_GREY = 178 / 255
GROUND_GREY = 0.35
#: Half-size of the ground plane (the original's 100 x 100 m).
GROUND_HALF = 50.0
#: What the renderer draws for a colour of pure black. The sky is whatever no geom
#: covers: MuJoCo clears to (0, 0, 0) and :class:`~armvision.sim.world.World` paints
#: those pixels sky grey, which costs 0.3 ms where a skybox or sky walls cost 3-6 ms per
#: 800 x 800 image on a CPU renderer. So no geom may render exactly (0, 0, 0): black
#: parts get this dark grey and a little emission, and come out at 2-20 grey levels.
NEAR_BLACK = (0.03, 0.03, 0.03)
NEAR_BLACK_EMISSION = 0.25
MARKER_RGBA = (1.0, 0.0, 1.0, 1.0)


@dataclass(frozen=True)
class Lighting:
    """The scene's one directional light; the sweep scales its ambient part.

    ``ambient = ambient_gain * level`` with ``level`` the swept 0.1-0.7 of
    :mod:`armvision.sim.light`.
    """

    direction: tuple[float, float, float] = (-0.5, 0.3, -0.9)
    diffuse: float = 1.0
    specular: float = 0.15
    ambient_gain: float = 0.4

    def unit_direction(self) -> np.ndarray:
        """The direction the light travels, unit vector, world frame."""
        d = np.asarray(self.direction, dtype=float)
        return d / np.linalg.norm(d)


LIGHTING = Lighting()


def _f(values: object) -> str:
    """Numbers as an XML attribute, exactly (repr keeps every bit of a float)."""
    return " ".join(repr(float(v)) for v in np.ravel(np.asarray(values, dtype=float)))


def _look(rgba: tuple[float, ...]) -> str:
    """``rgba`` and ``material`` attributes of an arm part; pure black becomes NEAR_BLACK."""
    if max(rgba[:3]) == 0.0:
        return f'rgba="{_f(NEAR_BLACK + tuple(rgba[3:]))}" material="black"'
    return f'rgba="{_f(rgba)}" material="arm"'


def _anchor_height(arm: Arm, anchor: int, frame: int) -> float:
    """Height of joint point ``anchor`` above the origin of frame ``frame``'s body."""
    l1, l3, l4 = arm.link_lengths
    table = {
        (0, 0): float(BASE_IN_WORLD[2]),
        (0, 1): 0.0,
        (1, 1): l1,
        (1, 2): 0.0,
        (1, 3): 0.0,
        (2, 3): l3,
        (2, 4): 0.0,
        (3, 4): l4,
    }
    if (anchor, frame) not in table:
        raise ValueError(f"joint point {anchor} is not on the axis of frame {frame}'s body")
    return table[(anchor, frame)]


def build_xml(
    arm: Arm,
    cameras: tuple[Camera, ...],
    *,
    targets: TargetGeometry = TARGETS,
    lighting: Lighting = LIGHTING,
    markers_world: np.ndarray | None = None,
    marker_radius: float = 0.15,
) -> str:
    """MJCF for the coursework world.

    Parameters
    ----------
    arm : Arm
    cameras : tuple of Camera
        Each becomes a MuJoCo camera of the same name, pose and field of view.
    targets : TargetGeometry
    lighting : Lighting
    markers_world : ndarray, shape (N, 3), optional
        Small flat magenta spheres (camera-fidelity checks), world frame.
    marker_radius : float
        m.

    Returns
    -------
    str
    """
    l1, l3, l4 = arm.link_lengths
    width = max(c.width for c in cameras)
    height = max(c.height for c in cameras)

    by_body: dict[str, list[str]] = {name: [] for name in BODY_OF_FRAME}
    for link in arm.links:
        start = _anchor_height(arm, link.start, link.frame)
        by_body[BODY_OF_FRAME[link.frame]].append(
            f'<geom name="{link.name}" type="cylinder" size="{_f(link.radius)}" '
            f'fromto="0 0 {_f(start)} 0 0 {_f(start + link.length)}" {_look(arm.link_rgba)}/>'
        )
    for sphere in arm.spheres:
        z = _anchor_height(arm, sphere.anchor, sphere.frame) + sphere.offset
        by_body[BODY_OF_FRAME[sphere.frame]].append(
            f'<geom name="sphere_{sphere.name}" type="sphere" size="{_f(sphere.radius)}" '
            f'pos="0 0 {_f(z)}" {_look(sphere.rgba)}/>'
        )

    def joint(k: int, axis: str) -> str:
        return (
            f'<joint name="joint{k}" type="hinge" axis="{axis}" limited="true" '
            f'range="{_f([arm.lower[k - 1], arm.upper[k - 1]])}"/>'
        )

    def geoms(body: str) -> str:
        return "\n".join(by_body[body])

    camera_xml = []
    for cam in cameras:
        R = cam.R
        # MuJoCo cameras look along their -z with y up: x = right, y = -down.
        xyaxes = np.concatenate([R[0], -R[1]])
        centred = (cam.cx, cam.cy) == ((cam.width - 1) / 2, (cam.height - 1) / 2)
        if centred:
            lens = f'fovy="{_f(np.degrees(cam.fovy))}"'
        else:
            # MuJoCo's principalpixel is the principal point's offset from the image
            # centre, both axes negated (measured: +30 px moves the image 30 px left).
            offset = ((cam.width - 1) / 2 - cam.cx, (cam.height - 1) / 2 - cam.cy)
            lens = (
                f'focalpixel="{_f([cam.f, cam.f])}" principalpixel="{_f(offset)}" '
                f'resolution="{cam.width} {cam.height}" sensorsize="1 1"'
            )
        camera_xml.append(
            f'<camera name={quoteattr(cam.name)} pos="{_f(cam.C)}" xyaxes="{_f(xyaxes)}" {lens}/>'
        )

    marker_xml = []
    if markers_world is not None:
        for i, p in enumerate(np.asarray(markers_world, dtype=float).reshape(-1, 3)):
            marker_xml.append(
                f'<geom name="marker{i}" type="sphere" size="{_f(marker_radius)}" '
                f'pos="{_f(p)}" rgba="{_f(MARKER_RGBA)}" material="flat"/>'
            )

    half_box = np.asarray(targets.box_size) / 2
    light_dir = lighting.unit_direction()
    return f"""<mujoco model="armvision-{arm.variant}">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0"/>
  <statistic extent="10" center="0 0 4"/>
  <visual>
    <global offwidth="{width}" offheight="{height}"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0 0 0" diffuse="0 0 0" specular="0 0 0" active="0"/>
    <map znear="0.01" zfar="20"/>
  </visual>
  <asset>
    <material name="black" specular="{_f(lighting.specular)}" shininess="0.3"
              emission="{_f(NEAR_BLACK_EMISSION)}"/>
    <material name="arm" specular="{_f(lighting.specular)}" shininess="0.3"/>
    <material name="matte" specular="0" shininess="0"/>
    <material name="flat" emission="1" specular="0"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" castshadow="false" pos="0 0 40"
           dir="{_f(light_dir)}" diffuse="{_f([lighting.diffuse] * 3)}"
           specular="{_f([lighting.specular] * 3)}"
           ambient="{_f([lighting.ambient_gain * 0.4] * 3)}"/>
    <geom name="ground" type="plane" size="{_f([GROUND_HALF, GROUND_HALF, 2 * GROUND_HALF])}"
          rgba="{_f([GROUND_GREY] * 3 + [1])}" material="matte"/>
    <geom name="base" type="cylinder" size="{_f(arm.base_radius)}"
          fromto="0 0 0 0 0 {_f(arm.base_height)}" rgba="1 1 1 1" material="matte"/>
    {geoms("world")}
    <body name="link1" pos="{_f(BASE_IN_WORLD)}">
      {joint(1, "0 0 1")}
      {geoms("link1")}
      <body name="link2" pos="0 0 {_f(l1)}">
        {joint(2, "1 0 0")}
        {geoms("link2")}
        <body name="link3">
          {joint(3, "0 1 0")}
          {geoms("link3")}
          <body name="link4" pos="0 0 {_f(l3)}">
            {joint(4, "1 0 0")}
            {geoms("link4")}
            <site name="ee" pos="0 0 {_f(l4)}" size="0.05"/>
          </body>
        </body>
      </body>
    </body>
    <body name="target" mocap="true" pos="0 0 -10">
      <geom name="target" type="sphere" size="{_f(targets.sphere_radius)}"
            rgba="{_f(targets.rgba)}" material="arm"/>
    </body>
    <body name="box" mocap="true" pos="0 0 -10">
      <geom name="box" type="box" size="{_f(half_box)}" rgba="{_f(targets.rgba)}"
            material="arm"/>
    </body>
    {chr(10).join(marker_xml)}
    {chr(10).join(camera_xml)}
  </worldbody>
</mujoco>
"""
