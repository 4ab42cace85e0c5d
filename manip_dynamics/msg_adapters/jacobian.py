"""manip_dynamics_interfaces/Jacobian ↔ numpy."""

import numpy as np
from manip_dynamics_interfaces.msg import Jacobian


def jacobian_msg(J, joint_names, base_frame, tip_frame, axes_frame, point,
                 manipulability, condition_number, stamp=None, msg=None):
    """Fill (or make) a Jacobian message.

    Args:
        J: (6, n) rows [dx dy dz δx δy δz], columns in ``joint_names`` order.
        joint_names: the column names.
        base_frame, tip_frame: the chain base and the link whose motion J describes.
        axes_frame: the frame whose axes the rows are in (header.frame_id).
        point: (3,) reference point in ``tip_frame`` coordinates.
        manipulability, condition_number: of J.
        stamp: builtin_interfaces/Time for the header, if any.

    """
    msg = Jacobian() if msg is None else msg
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = axes_frame
    msg.base_frame = base_frame
    msg.tip_frame = tip_frame
    p = msg.reference_point
    p.x, p.y, p.z = float(point[0]), float(point[1]), float(point[2])
    msg.joint_names = list(joint_names)
    msg.data = np.ascontiguousarray(J, dtype=np.float64).ravel().tolist()
    msg.manipulability = float(manipulability)
    msg.condition_number = float(condition_number)
    return msg


def fill_jacobian_msg(msg, J, stamp, manipulability, condition_number):
    """Set the stamp, data and measures of a Jacobian message made by :func:`jacobian_msg`.

    Its frames and joint names stay: the node keeps one message per model and output.
    """
    msg.header.stamp = stamp
    msg.data = np.ascontiguousarray(J, dtype=np.float64).ravel().tolist()
    msg.manipulability = float(manipulability)
    msg.condition_number = float(condition_number)
    return msg
