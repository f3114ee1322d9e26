"""The static part of a recording: the base, the cameras, every entity's style.

The base frame and cylinder, the cameras' poses and pinholes, and the colours, line
widths, fill modes and series names of every entity, logged once when a recording starts.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from types import ModuleType

import numpy as np

from armvision.camera import Camera
from armvision.robot import BASE_IN_WORLD, Arm

Array = np.ndarray

_TRUE_LINK = (40, 40, 40, 255)
_EST_LINK = (0, 200, 255, 255)
_TARGET = (255, 120, 0, 255)
_BOX = (170, 90, 20, 255)
_OVERLAY_ARM = (255, 255, 255, 255)
_OVERLAY_SPHERE = (0, 255, 255, 255)  # cyan
_OVERLAY_TARGET = (255, 0, 255, 255)  # magenta
_OVERLAY_BOX = (255, 255, 0, 255)  # yellow
_CLEARANCE = (255, 40, 40, 255)
_TRUE_SERIES = [(40, 40, 40), (110, 110, 110), (160, 160, 160), (200, 200, 200)]
_EST_SERIES = [(0, 150, 255), (0, 200, 120), (255, 140, 0), (220, 0, 120)]
_CMD_SERIES = [(0, 90, 160), (0, 120, 70), (160, 90, 0), (130, 0, 70)]


def _rgba(rgba: Sequence[float]) -> tuple[int, int, int, int]:
    return tuple(int(round(255 * c)) for c in rgba)  # type: ignore[return-value]


def pinhole_matrix(cam: Camera) -> Array:
    """``cam``'s K in Rerun's pixel convention (origin at the top-left pixel's corner).

    armvision's pixel coordinates put the origin at the top-left pixel's centre
    (:mod:`armvision.camera`), Rerun's at its corner: half a pixel apart.
    """
    K = cam.K.copy()
    K[0, 2] += 0.5
    K[1, 2] += 0.5
    return K


def log_scene(
    log: Callable[..., None],
    rr: ModuleType,
    arm: Arm,
    cameras: Sequence[Camera],
    *,
    chase: bool,
    clearance: bool,
) -> None:
    """Log what does not change from frame to frame, static.

    ``log(entity, *archetypes, static=True)`` sends one entity; ``chase`` and
    ``clearance`` add the styles of their series (see :class:`~armvision.rerun_log.RerunLogger`).
    """
    log("base", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    h = arm.base_height
    log(
        "base/ground/base_cylinder",
        rr.Cylinders3D(
            lengths=[h],
            radii=[arm.base_radius],
            centers=[[0.0, 0.0, -h / 2]],
            colors=[(230, 230, 230, 255)],
        ),
        static=True,
    )
    for cam in cameras:
        log(
            f"base/{cam.name}",
            rr.Transform3D(
                translation=cam.C - BASE_IN_WORLD,
                mat3x3=cam.R.T,  # the camera's axes (x right, y down, z forward) in base
            ),
            rr.Pinhole(
                image_from_camera=pinhole_matrix(cam),
                resolution=[cam.width, cam.height],
                camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=2.0,
            ),
            static=True,
        )
    # What does not change from frame to frame: colours, line widths, fill modes.
    sphere_colours = [_rgba(s.rgba) for s in arm.spheres]
    for who, solid in (("true", True), ("estimated", False)):
        fill = "solid" if solid else "majorwireframe"
        link = _TRUE_LINK if solid else _EST_LINK
        log(
            f"base/arm/{who}/links",
            rr.LineStrips3D.from_fields(radii=[0.05 if solid else 0.03], colors=[link]),
            static=True,
        )
        log(
            f"base/arm/{who}/spheres",
            rr.Ellipsoids3D.from_fields(colors=sphere_colours, fill_mode=fill),
            static=True,
        )
        log(
            f"base/target/{who}",
            rr.Ellipsoids3D.from_fields(colors=[_TARGET], fill_mode=fill),
            static=True,
        )
        log(
            f"base/box/{who}",
            rr.Boxes3D.from_fields(colors=[_BOX], fill_mode=fill),
            static=True,
        )
    log("base/goal", rr.Points3D.from_fields(radii=[0.08], colors=[_TARGET]), static=True)
    log(
        "base/clearance",
        rr.LineStrips3D.from_fields(radii=[0.03], colors=[_CLEARANCE]),
        static=True,
    )
    for cam in cameras:
        root = f"base/{cam.name}/overlay"
        log(f"{root}/skeleton", rr.LineStrips2D.from_fields(colors=[_OVERLAY_ARM]), static=True)
        for part, colour in (("spheres", _OVERLAY_SPHERE), ("target", _OVERLAY_TARGET)):
            log(f"{root}/{part}", rr.Ellipses2D.from_fields(colors=[colour]), static=True)
        log(f"{root}/box", rr.Boxes2D.from_fields(colors=[_OVERLAY_BOX]), static=True)
    series = {
        "series/joints/true": ([f"q{j} true" for j in range(1, 5)], _TRUE_SERIES),
        "series/joints/estimated": ([f"q{j} estimated" for j in range(1, 5)], _EST_SERIES),
        "series/joints/command": ([f"q{j} command" for j in range(1, 5)], _CMD_SERIES),
        "series/residual_px/joints": (["joint fit residual"], _EST_SERIES[:1]),
        "series/residual_px/targets": (["target fit residual"], [(255, 0, 255)]),
    }
    if chase:
        series["series/ee_to_sphere/true"] = (["EE to sphere (true)"], [(40, 40, 40)])
        series["series/ee_to_sphere/estimated"] = (
            ["EE to sphere (estimated)"],
            [(0, 150, 255)],
        )
        series["series/ee_to_sphere/reach_bound"] = (["reach bound"], [(200, 0, 0)])
    if clearance:
        series["series/clearance/true"] = (["clearance (true)"], [(40, 40, 40)])
        series["series/clearance/estimated"] = (["clearance (estimated)"], [(0, 150, 255)])
    for entity, (names, colours) in series.items():
        log(entity, rr.SeriesLines(names=names, colors=colours), static=True)
    flags = {
        "series/flags/held": [f"q{j} held" for j in range(1, 5)],
        "series/flags/target_seen": ["target seen cam1", "target seen cam2"],
        "series/flags/box_seen": ["box seen cam1", "box seen cam2"],
        "series/flags/target_tracked": ["target tracked"],
    }
    for entity, names in flags.items():
        log(entity, rr.SeriesPoints(names=names, marker_sizes=[1.5]), static=True)
