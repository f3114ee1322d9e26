"""The arm as frozen data: the single source of truth for sim, kinematics and vision.

Numbers from SPEC section 1. The chain, with ``Rk`` the orientation after joint k::

    R1 = Rz(q1), R2 = R1 Rx(q2), R3 = R2 Ry(q3), R4 = R3 Rx(q4)
    J1 = 0,  J2 = J1 + R1 (0, 0, 2.5),  J4 = J2 + R3 (0, 0, 3.5),  EE = J4 + R4 (0, 0, 3)

(base frame). Each marker sphere sits a little along a link axis from its joint:
``centre = anchor + offset * Rk z`` with the anchor and k of the :class:`Sphere`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Variant = Literal["colour", "black"]
VARIANTS: tuple[Variant, ...] = ("colour", "black")

#: Names of the joint points, in the order every ``(..., 4, 3)`` joint array uses.
JOINTS = ("j1", "j2", "j4", "ee")
#: Names of the marker spheres, in the order every ``(..., 4, 3)`` sphere array uses.
SPHERES = ("yellow", "blue", "green", "red")

#: The base frame (DH frame 0) in the world frame: ``p_world = p_base + BASE_IN_WORLD``.
BASE_IN_WORLD = np.array([0.0, 0.0, 0.5])
BASE_IN_WORLD.setflags(write=False)


@dataclass(frozen=True)
class DHRow:
    """One row of a standard Denavit-Hartenberg table (theta = q + theta_offset)."""

    alpha: float
    a: float
    d: float
    theta_offset: float


@dataclass(frozen=True)
class Sphere:
    """A marker sphere: ``centre = JOINTS[anchor] + offset * R_frame z``.

    Attributes
    ----------
    name : str
        One of :data:`SPHERES`.
    radius : float
        m.
    anchor : int
        Index into :data:`JOINTS` of the joint point the sphere is offset from.
    frame : int
        k of the rotation ``Rk`` whose z axis the offset runs along (0 = base).
    offset : float
        m, along that axis.
    rgba : tuple of float
        Material colour in the simulator.
    """

    name: str
    radius: float
    anchor: int
    frame: int
    offset: float
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class Link:
    """A black cylinder from joint point ``start`` along ``R_frame z`` for ``length``."""

    name: str
    start: int
    frame: int
    length: float
    radius: float


@dataclass(frozen=True)
class Arm:
    """The 4-DOF arm of the coursework, one variant. Holds no joint state.

    Attributes
    ----------
    variant : {"colour", "black"}
    dh : tuple of DHRow
        Standard DH rows, base frame at J1; exact for the chain in the module docstring.
    lower, upper : tuple of float, shape (4,)
        Joint limits, rad.
    link_lengths : tuple of float
        (J1-J2, J2-J4, J4-EE) = (2.5, 3.5, 3.0), m.
    spheres : tuple of Sphere
        In :data:`SPHERES` order.
    links : tuple of Link
        The rendered black cylinders.
    base_radius, base_height : float
        The white base cylinder, world z from 0 to ``base_height``.
    max_joint_speed : float
        Slew limit of a position command, rad/s.
    link_rgba : tuple of float
        Colour of the links (black).
    """

    variant: Variant
    dh: tuple[DHRow, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    link_lengths: tuple[float, float, float]
    spheres: tuple[Sphere, ...]
    links: tuple[Link, ...]
    base_radius: float
    base_height: float
    max_joint_speed: float
    link_rgba: tuple[float, float, float, float]

    @property
    def lower_array(self) -> np.ndarray:
        """Lower joint limits as an array, shape (4,), rad."""
        return np.array(self.lower)

    @property
    def upper_array(self) -> np.ndarray:
        """Upper joint limits as an array, shape (4,), rad."""
        return np.array(self.upper)

    def sphere(self, name: str) -> Sphere:
        """The sphere called ``name`` (one of :data:`SPHERES`)."""
        return self.spheres[SPHERES.index(name)]

    def within_limits(self, q: np.ndarray, atol: float = 1e-9) -> np.ndarray:
        """True where every joint of ``q`` (shape (..., 4)) lies within its limits."""
        q = np.asarray(q, dtype=float)
        return np.all((q >= self.lower_array - atol) & (q <= self.upper_array + atol), axis=-1)

    def clip(self, q: np.ndarray) -> np.ndarray:
        """``q`` clipped to the joint limits, shape (..., 4)."""
        return np.clip(np.asarray(q, dtype=float), self.lower_array, self.upper_array)


_HALF_PI = float(np.pi / 2)
_DH = (
    DHRow(alpha=_HALF_PI, a=0.0, d=2.5, theta_offset=_HALF_PI),
    DHRow(alpha=_HALF_PI, a=0.0, d=0.0, theta_offset=_HALF_PI),
    DHRow(alpha=-_HALF_PI, a=3.5, d=0.0, theta_offset=0.0),
    DHRow(alpha=0.0, a=3.0, d=0.0, theta_offset=0.0),
)
_LINKS = (
    Link("link1", start=0, frame=1, length=2.5, radius=0.35),
    Link("link3", start=1, frame=3, length=3.5, radius=0.2),
    Link("link4", start=2, frame=4, length=3.0, radius=0.1),
)
_BLACK = (0.0, 0.0, 0.0, 1.0)


def _spheres(variant: Variant) -> tuple[Sphere, ...]:
    if variant == "colour":
        return (
            Sphere("yellow", 0.7, anchor=0, frame=0, offset=0.35, rgba=(1.0, 1.0, 0.0, 1.0)),
            Sphere("blue", 0.6, anchor=1, frame=2, offset=0.3, rgba=(0.0, 0.0, 1.0, 1.0)),
            Sphere("green", 0.4, anchor=2, frame=4, offset=0.2, rgba=(0.0, 1.0, 0.0, 1.0)),
            Sphere("red", 0.3, anchor=3, frame=4, offset=0.15, rgba=(1.0, 0.0, 0.0, 1.0)),
        )
    return (
        Sphere("yellow", 0.5, anchor=0, frame=0, offset=0.25, rgba=_BLACK),
        Sphere("blue", 0.5, anchor=1, frame=2, offset=0.25, rgba=_BLACK),
        Sphere("green", 0.3, anchor=2, frame=4, offset=0.15, rgba=_BLACK),
        Sphere("red", 0.3, anchor=3, frame=4, offset=0.15, rgba=_BLACK),
    )


def make_arm(variant: Variant = "colour") -> Arm:
    """The arm of the coursework in one of its two variants.

    Parameters
    ----------
    variant : {"colour", "black"}
        ``"colour"``: yellow, blue, green and red joint spheres (tasks 2-4.2);
        ``"black"``: every sphere and link black, smaller spheres (task 4.3).

    Examples
    --------
    >>> make_arm("black").sphere("yellow").radius
    0.5
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown arm variant {variant!r}: expected one of {VARIANTS}")
    return Arm(
        variant=variant,
        dh=_DH,
        lower=(-np.pi, -_HALF_PI, -_HALF_PI, -_HALF_PI),
        upper=(np.pi, _HALF_PI, _HALF_PI, _HALF_PI),
        link_lengths=(2.5, 3.5, 3.0),
        spheres=_spheres(variant),
        links=_LINKS,
        base_radius=1.5,
        base_height=float(BASE_IN_WORLD[2]),
        max_joint_speed=5.0,
        link_rgba=_BLACK,
    )
