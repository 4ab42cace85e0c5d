"""geometry_msgs ↔ numpy: poses, transforms, twists, wrenches, points.

Every float put into a message goes through ``float()``: rclpy's generated
classes do not check field types by default and would read a numpy float32 or
an int as garbage bits (see docs/ros-wheels.md, section 6).
"""

import math

import numpy as np
from geometry_msgs.msg import Pose

from manip_dynamics.checks import require_finite
from manip_dynamics.rotations import matrix_from_quaternion, quaternion_from_matrix


def _xyz(vector, name):
    """Return [x, y, z] of a Vector3 or Point field named ``name``, checked finite."""
    values = [vector.x, vector.y, vector.z]
    if not all(map(math.isfinite, values)):  # on Python floats: a few numpy calls cost more
        require_finite(np.array(values), name)  # raises, naming the bad value
    return values


def vector_of(vector3, name):
    """Return a finite (3,) array from a Vector3 or Point field named ``name``."""
    return np.array(_xyz(vector3, name))


def motion_of(twist, name="twist"):
    """Return D = [linear; angular] (6,) of a Twist (d [m] and δ [rad], or m/s and rad/s)."""
    return np.array(_xyz(twist.linear, f"{name}.linear") + _xyz(twist.angular, f"{name}.angular"))


def wrench_of(wrench, name="wrench"):
    """Return F = [force; torque] (6,) of a Wrench [N, N·m]."""
    return np.array(_xyz(wrench.force, f"{name}.force") + _xyz(wrench.torque, f"{name}.torque"))


def transform_of(transform, name="transform"):
    """Return the 4x4 matrix of a geometry_msgs/Transform (unit quaternion checked)."""
    T = np.eye(4)
    q = transform.rotation
    T[:3, :3] = matrix_from_quaternion([q.x, q.y, q.z, q.w], f"{name}.rotation")
    T[:3, 3] = vector_of(transform.translation, f"{name}.translation")
    return T


def fill_twist(msg, D):
    """Set a Twist (in place) to the 6-vector D = [linear; angular]; return it."""
    linear, angular = msg.linear, msg.angular
    linear.x, linear.y, linear.z, angular.x, angular.y, angular.z = \
        np.asarray(D, dtype=np.float64).tolist()
    return msg


def fill_twist_stamped(msg, D, stamp):
    """Set the stamp and the twist [linear; angular] (6,) of a TwistStamped; return it."""
    msg.header.stamp = stamp
    fill_twist(msg.twist, D)
    return msg


def pose_msg(T, pose=None):
    """Fill (or make) a Pose from a 4x4 transform."""
    pose = Pose() if pose is None else pose
    p, o = pose.position, pose.orientation
    p.x, p.y, p.z = np.asarray(T, dtype=np.float64)[:3, 3].tolist()
    o.x, o.y, o.z, o.w = quaternion_from_matrix(T[:3, :3]).tolist()
    return pose


__all__ = ["vector_of", "motion_of", "wrench_of", "transform_of", "fill_twist",
           "fill_twist_stamped", "pose_msg"]
