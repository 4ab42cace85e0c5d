"""Rotation matrices and unit quaternions (x, y, z, w), as ROS orders them."""

import math

import numpy as np

from .array_types import ArrayLike, FloatArray
from .checks import fixed_shape

__all__ = ["quaternion_from_matrix", "matrix_from_quaternion", "pose_matrix"]


def quaternion_from_matrix(R: ArrayLike) -> FloatArray:
    """Return the unit quaternion [x, y, z, w] (w >= 0) of a 3x3 rotation matrix R.

    Uses the largest of the four diagonal combinations (Shepperd's method), so
    it is accurate for every rotation, including half turns.
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(R, dtype=np.float64).tolist()
    # On Python floats: for one 3x3, a dozen numpy calls cost more than the arithmetic.
    trace = r00 + r11 + r22
    k = max(range(4), key=(trace, r00, r11, r22).__getitem__)
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = ((r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s, s / 4)
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        q = (s / 4, (r01 + r10) / s, (r02 + r20) / s, (r21 - r12) / s)
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 - r00 + r11 - r22)
        q = ((r01 + r10) / s, s / 4, (r12 + r21) / s, (r02 - r20) / s)
    else:
        s = 2.0 * math.sqrt(1.0 - r00 - r11 + r22)
        q = ((r02 + r20) / s, (r12 + r21) / s, s / 4, (r10 - r01) / s)
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[3] < 0.0:
        norm = -norm
    return np.array([q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm])


def matrix_from_quaternion(q: ArrayLike, name: str = "quaternion",
                           tol: float = 1e-6) -> FloatArray:
    """Return the 3x3 rotation matrix of a unit quaternion q = [x, y, z, w].

    Raises:
        ValueError: q is not finite or its norm differs from 1 by more than ``tol``.

    """
    x, y, z, w = fixed_shape(q, (4,), name).tolist()  # Python floats: inf on overflow, no warning
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if abs(norm - 1.0) > tol:
        raise ValueError(f"{name}: expected a unit quaternion, got norm {norm:.9g}")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def pose_matrix(position: ArrayLike, quaternion: ArrayLike, name: str = "pose") -> FloatArray:
    """Return the 4x4 transform of a position (3,) [m] and unit quaternion [x, y, z, w]."""
    T = np.eye(4)
    T[:3, :3] = matrix_from_quaternion(quaternion, f"{name}.rotation")
    T[:3, 3] = fixed_shape(position, (3,), f"{name}.translation")
    return T
