"""The parts of a URDF's ``<link>`` and ``<joint>`` elements that the model is built from.

:func:`read_link` and :func:`read_joint` turn one lxml element into plain dataclasses:
names, the inertial (origin, mass, inertia), the joint's type, parent, child, origin, axis,
limits and mimic. Visuals, collisions, materials, transmissions and Gazebo tags are not
read: no geometry is ever loaded, and no mesh library is imported (reading a URDF with
yourdfpy imported trimesh, scipy and networkx: 1 s of the node's start).

The elements reach these readers after :mod:`manip_dynamics.model`'s checks (names
present, every number attribute holding the right count of numbers), which refuse what a
URDF parser would misread; here the values are taken as the URDF specification states,
with its defaults: a missing ``<origin>`` or ``<axis>`` is None (identity, axis x), a
missing ``xyz`` / ``rpy`` is zeros, a missing limit attribute is None (unbounded), a
``<mimic>`` without multiplier or offset is 1 and 0.

Poses are (4, 4) homogeneous transforms of the child frame in the parent frame, with
``rpy`` the fixed-axis roll, pitch, yaw of the URDF: R = Rz(yaw) Ry(pitch) Rx(roll).
"""

from dataclasses import dataclass, field
from typing import Any, List, Optional, Sequence, overload

import numpy as np
import numpy.typing as npt

__all__ = ["Robot", "Link", "Inertial", "Joint", "Limit", "Mimic", "read_link", "read_joint",
           "origin_matrix"]


@dataclass
class Inertial:
    """A link's ``<inertial>``: where its centre of mass is, its mass and inertia.

    ``origin`` (4, 4) is the centre-of-mass frame in the link frame (None: identity),
    ``mass`` [kg], ``inertia`` (3, 3) about the centre of mass in that frame's axes
    [kg m^2]; None when the element is missing.
    """

    origin: Optional[npt.NDArray[np.float64]] = None
    mass: Optional[float] = None
    inertia: Optional[npt.NDArray[np.float64]] = None


@dataclass
class Link:
    """A ``<link>``: its name and inertial (None: massless)."""

    name: str
    inertial: Optional[Inertial] = None


@dataclass
class Limit:
    """A joint's ``<limit>``; None where the attribute is missing.

    ``lower``, ``upper`` [rad or m], ``velocity`` [rad/s or m/s], ``effort`` [N m or N].
    """

    lower: Optional[float] = None
    upper: Optional[float] = None
    velocity: Optional[float] = None
    effort: Optional[float] = None


@dataclass
class Mimic:
    """A joint's ``<mimic>``: it follows ``joint`` as q = multiplier * q_joint + offset."""

    joint: Optional[str]
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass
class Joint:
    """A ``<joint>``: what connects a parent link to a child link, and how it moves.

    ``type`` is None when missing; ``parent``, ``child`` are link names; ``origin`` (4, 4)
    is the joint frame in the parent link frame (None: identity); ``axis`` (3,) is in the
    joint frame, not normalised; ``limit`` and ``mimic`` are None when missing.
    """

    name: str
    type: Optional[str]
    parent: str
    child: str
    origin: Optional[npt.NDArray[np.float64]] = None
    axis: npt.NDArray[np.float64] = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    limit: Optional[Limit] = None
    mimic: Optional[Mimic] = None


@dataclass
class Robot:
    """The links and joints of a ``<robot>``, in document order."""

    name: str
    links: List[Link] = field(default_factory=list)
    joints: List[Joint] = field(default_factory=list)


def _numbers(element: Any, attribute: str, default: Sequence[float]) -> npt.NDArray[np.float64]:
    """Return the attribute's space-separated numbers as a float64 array, or ``default``."""
    text = element.get(attribute)
    if text is None:
        return np.array(default, dtype=np.float64)
    return np.array([float(v) for v in text.split()], dtype=np.float64)


@overload
def _number(element: Any, attribute: str, default: float) -> float: ...


@overload
def _number(element: Any, attribute: str, default: None = None) -> Optional[float]: ...


def _number(element: Any, attribute: str, default: Optional[float] = None) -> Optional[float]:
    """Return the attribute as a float, or ``default`` when it is missing."""
    text = element.get(attribute)
    return default if text is None else float(text)


def origin_matrix(xyz: npt.ArrayLike, rpy: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Return the (4, 4) pose with translation ``xyz`` (3,) [m], rotation Rz(y) Ry(p) Rx(r).

    ``rpy`` (3,) = (roll r, pitch p, yaw y) [rad] about the fixed parent axes x, y, z.
    """
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    matrix = np.eye(4)
    matrix[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                      [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                      [-sp, cp * sr, cp * cr]]
    matrix[:3, 3] = xyz
    return matrix


def _origin(element: Any) -> Optional[npt.NDArray[np.float64]]:
    """Return the (4, 4) pose of an ``<origin>`` element, or None when it is missing."""
    if element is None:
        return None
    return origin_matrix(_numbers(element, "xyz", [0.0, 0.0, 0.0]),
                         _numbers(element, "rpy", [0.0, 0.0, 0.0]))


def _inertia(element: Any) -> Optional[npt.NDArray[np.float64]]:
    """Return the symmetric (3, 3) tensor of an ``<inertia>`` element (None when missing)."""
    if element is None:
        return None
    xx, xy, xz, yy, yz, zz = (_number(element, key, 0.0)
                              for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], dtype=np.float64)


def read_link(element: Any) -> Link:
    """Return the :class:`Link` of an lxml ``<link>`` element (its name and inertial)."""
    link = Link(name=element.get("name"))
    inertial = element.find("inertial")
    if inertial is not None:
        mass = inertial.find("mass")
        link.inertial = Inertial(origin=_origin(inertial.find("origin")),
                                 mass=None if mass is None else _number(mass, "value", 0.0),
                                 inertia=_inertia(inertial.find("inertia")))
    return link


def read_joint(element: Any) -> Joint:
    """Return the :class:`Joint` of an lxml ``<joint>`` element."""
    joint = Joint(name=element.get("name"), type=element.get("type"),
                  parent=element.find("parent").get("link"),
                  child=element.find("child").get("link"),
                  origin=_origin(element.find("origin")))
    axis = element.find("axis")
    if axis is not None:
        joint.axis = _numbers(axis, "xyz", [1.0, 0.0, 0.0])
    limit = element.find("limit")
    if limit is not None:
        joint.limit = Limit(*(_number(limit, key)
                              for key in ("lower", "upper", "velocity", "effort")))
    mimic = element.find("mimic")
    if mimic is not None:
        joint.mimic = Mimic(mimic.get("joint"), _number(mimic, "multiplier", 1.0),
                            _number(mimic, "offset", 0.0))
    return joint
