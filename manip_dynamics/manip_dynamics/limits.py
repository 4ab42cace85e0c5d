"""The limits of a Model's joint variables from its URDF, and their units.

``<limit lower upper velocity effort>`` of each joint variable; the Model keeps them for its
n variables only (a mimic joint is limited through its master). A continuous joint has no
position limit; a velocity or effort limit that is absent or 0 means none, and so does a
position range that is absent or lower = upper = 0. Used by :mod:`.trajectory` (the checks)
and :mod:`.retiming` (the timing).
"""

from typing import NamedTuple

import numpy as np

from .array_types import FloatArray
from .model import Model

__all__ = ["JointLimits", "joint_limits", "joint_units"]


class JointLimits(NamedTuple):
    """Per joint variable (n,), chain order; a limit that does not exist is ±inf."""

    lower: FloatArray     #: [rad or m], -inf where none
    upper: FloatArray     #: [rad or m], +inf where none
    velocity: FloatArray  #: > 0 [rad/s or m/s], +inf where none
    effort: FloatArray    #: > 0 [N·m or N], +inf where none


def joint_limits(model: Model) -> JointLimits:
    """Return the :class:`JointLimits` of ``model``'s joint variables, "none" as ±inf.

    From ``model.lower``, ``upper``, ``velocity_limit`` and ``effort_limit`` (the URDF
    values, ±inf where absent or for a continuous joint), with the URDF's "0 means none":
    a velocity or effort limit <= 0 becomes +inf, and a position range lower = upper = 0
    (what a URDF writer leaves when it gives only effort and velocity) becomes (-inf, inf).
    A one-sided range (e.g. lower 0, upper 2.97) is a real limit and is kept.
    """
    lower, upper = np.array(model.lower, dtype=float), np.array(model.upper, dtype=float)
    unset = (lower == 0.0) & (upper == 0.0)
    lower[unset], upper[unset] = -np.inf, np.inf
    velocity = np.array(model.velocity_limit, dtype=float)
    effort = np.array(model.effort_limit, dtype=float)
    velocity[velocity <= 0.0] = np.inf
    effort[effort <= 0.0] = np.inf
    return JointLimits(lower, upper, velocity, effort)


def joint_units(model: Model, j: int) -> tuple[str, str, str]:
    """Return (position, velocity, effort) unit names of joint variable j."""
    prismatic = bool(model.prismatic[model.moving_names.index(model.joint_names[j])])
    return ("m", "m/s", "N") if prismatic else ("rad", "rad/s", "N·m")
