"""manip_dynamics_interfaces/ModelInfo and the ~/get_model response ↔ the model's values.

Both carry the same fields (the response mirrors the message field for field), so one
function fills either.
"""

from typing import Any, Optional, Sequence

import numpy as np


def _floats(values: Any) -> list:
    return [float(v) for v in np.asarray(values, dtype=float).ravel()]


def fill_model_info(msg: Any, *, robot_name: str, base_link: str, tip_link: str,
                    joint_names: Sequence[str], joint_types: Sequence[str], lower: Any,
                    upper: Any, velocity_limits: Any, effort_limits: Any,
                    acceleration_limits: Any, armature: Any, frames: Sequence[str],
                    payload: Optional[tuple], total_mass: float, source: str,
                    generation: int) -> Any:
    """Fill a ModelInfo message or GetModel response; return it.

    ``payload``: None, or (frame, mass [kg], com (3,) [m] in frame coordinates, inertia
    about the com (3, 3) [kg m²] in frame axes). Limits (n,), ±inf where none (a URDF
    without that limit). success and message are the caller's.
    """
    msg.robot_name, msg.base_link, msg.tip_link = robot_name, base_link, tip_link
    msg.joint_names, msg.joint_types = list(joint_names), list(joint_types)
    msg.position_lower, msg.position_upper = _floats(lower), _floats(upper)
    msg.velocity_limits, msg.effort_limits = _floats(velocity_limits), _floats(effort_limits)
    msg.acceleration_limits = _floats(acceleration_limits)
    msg.armature = _floats(armature)
    msg.frames = list(frames)
    inertia = msg.payload
    if payload is None:
        msg.payload_frame = ""
        inertia.m = 0.0
        inertia.com.x = inertia.com.y = inertia.com.z = 0.0
        inertia.ixx = inertia.ixy = inertia.ixz = inertia.iyy = inertia.iyz = inertia.izz = 0.0
    else:
        frame, mass, com, tensor = payload
        msg.payload_frame = frame
        inertia.m = float(mass)
        inertia.com.x, inertia.com.y, inertia.com.z = _floats(com)
        t = np.asarray(tensor, dtype=float)
        inertia.ixx, inertia.ixy, inertia.ixz = float(t[0, 0]), float(t[0, 1]), float(t[0, 2])
        inertia.iyy, inertia.iyz, inertia.izz = float(t[1, 1]), float(t[1, 2]), float(t[2, 2])
    msg.total_mass = float(total_mass)
    msg.source = source
    msg.generation = int(generation)
    return msg
