"""Loading MuJoCo for offscreen rendering, with errors that say how to fix them.

MuJoCo picks its OpenGL platform from ``MUJOCO_GL`` when it is first imported, so this
module is the only place that imports it: :func:`load_mujoco` sets ``MUJOCO_GL=egl``
unless the user chose a platform, and turns every way that loading or making a GL
context can fail into one :class:`RenderUnavailable` with the fix in its message.
"""

from __future__ import annotations

import os
from types import ModuleType
from typing import Any

_PLATFORMS = ("egl", "osmesa", "glfw")
_PACKAGES = {
    "egl": "libegl1 libegl-mesa0 libgl1-mesa-dri",
    "osmesa": "libosmesa6",
    "glfw": "libglfw3 (and a display)",
}


class RenderUnavailable(RuntimeError):
    """No usable OpenGL for MuJoCo's offscreen renderer on this machine."""


def _advice(platform: str) -> str:
    return (
        f"set MUJOCO_GL=egl (or osmesa) and install the Debian package(s) "
        f"{_PACKAGES.get(platform, _PACKAGES['egl'])}"
    )


def load_mujoco() -> ModuleType:
    """Import MuJoCo with an offscreen GL platform chosen.

    Raises
    ------
    RenderUnavailable
        ``MUJOCO_GL`` names no known platform, or MuJoCo cannot be imported.
    """
    platform = os.environ.setdefault("MUJOCO_GL", "egl")
    if platform not in _PLATFORMS:
        raise RenderUnavailable(
            f"MUJOCO_GL={platform!r} is not an OpenGL platform MuJoCo knows: "
            f"use one of {', '.join(_PLATFORMS)} (egl works headless with Mesa)"
        )
    if platform == "egl":
        # Mesa's EGL needs a platform for a display-less context.
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    elif platform == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    try:
        import mujoco
    # PyOpenGL fails with AttributeError when the platform's GL library is missing.
    except (ImportError, RuntimeError, OSError, AttributeError) as error:
        raise RenderUnavailable(
            f"cannot load MuJoCo with MUJOCO_GL={platform}: {error}; {_advice(platform)}"
        ) from error
    return mujoco


def make_renderer(model: Any, height: int, width: int) -> Any:
    """A ``mujoco.Renderer`` for ``model``, or :class:`RenderUnavailable` saying why not."""
    mujoco = load_mujoco()
    platform = os.environ["MUJOCO_GL"]
    # PyOpenGL comes with MuJoCo's renderer (NOTES); its errors' base class.
    from OpenGL.error import Error as OpenGLError

    try:
        return mujoco.Renderer(model, height=height, width=width)
    # MuJoCo reports a missing GL in several shapes: PyOpenGL's ImportError or its
    # AttributeError on a None library, PyOpenGL's NullFunctionError when the platform's
    # library is absent (osmesa without libOSMesa), or mujoco.FatalError from
    # mjr_makeContext.
    except (
        ImportError,
        RuntimeError,
        AttributeError,
        OSError,
        OpenGLError,
        mujoco.FatalError,
    ) as error:
        first_line = str(error).strip().splitlines()[0] if str(error).strip() else type(error)
        raise RenderUnavailable(
            f"no usable OpenGL for offscreen rendering (MUJOCO_GL={platform}: {first_line}); "
            f"{_advice(platform)}"
        ) from error
