"""Differential motion between frames, after R. Paul (Robot Manipulators, 1981).

A small motion of a frame is a differential translation d = [dx, dy, dz] and
a differential rotation delta = [δx, δy, δz] (about the axes of the frame the
motion is expressed in). Stacked, they form the differential motion vector

    D = [dx, dy, dz, δx, δy, δz]       (linear first, then angular; m and rad)

and, as a matrix, the differential transformation

        [  0   -δz   δy   dx ]
    Δ = [  δz   0   -δx   dy ]
        [ -δy   δx   0    dz ]
        [  0    0    0    0  ]

A motion Δ given in base axes changes a frame A by dA = Δ·A. The same motion
seen from a frame T (T given in the axes Δ is expressed in) is

    ᵀΔ = T⁻¹ Δ T,     equivalently   ᵀD = M(T) · D,

with M(T) the 6x6 matrix whose rows are built from the columns n, o, a and
the position p of T:

    ᵀdx = n·(δ × p + d),  ᵀdy = o·(δ × p + d),  ᵀdz = a·(δ × p + d),
    ᵀδx = n·δ,            ᵀδy = o·δ,            ᵀδz = a·δ.

Example (the notes' first worked example)::

    >>> import numpy as np
    >>> from manip_dynamics.differential import transform_motion
    >>> A = np.array([[0, 0, 1, 10], [1, 0, 0, 5], [0, 1, 0, 0], [0, 0, 0, 1.0]])
    >>> transform_motion([1, 0, 0.5, 0, 0.1, 0], A).round(12).tolist()
    [0.0, -0.5, 1.0, 0.1, 0.0, 0.0]

All functions accept a leading batch shape: D of shape (..., 6), Δ and T of
shape (..., 4, 4), broadcast against each other. The rigid inverse, the relative pose,
the motion transform and Δ are computed by :mod:`.kernels` (one state at a time in
compiled loops: no numpy overhead per call, and no floating-point warnings, an overflow
just gives inf).
"""

import numpy as np

from . import kernels
from .array_types import ArrayLike, FloatArray
from .checks import as_float_array, homogeneous, require_finite, run_batched

__all__ = [
    "cross_matrix", "rigid_inverse", "relative_pose", "delta_matrix", "motion_vector",
    "transform_delta", "motion_transform", "transform_motion", "transform_motion_and_matrix",
    "differential_change", "moved_frame",
]


# [v]x = v · _SKEW, reshaped: entry (i, j) of [v]x is Σ_k v_k _SKEW[k, 3i + j].
_SKEW = np.zeros((3, 9))
_SKEW[2, 1], _SKEW[1, 2], _SKEW[2, 3], _SKEW[0, 5], _SKEW[1, 6], _SKEW[0, 7] = \
    -1.0, 1.0, 1.0, -1.0, -1.0, 1.0


def cross_matrix(v: ArrayLike) -> FloatArray:
    """Return the skew matrices [v]x (..., 3, 3) of v (..., 3), so that [v]x @ w == v x w."""
    v = np.asarray(v, dtype=np.float64)
    return (v @ _SKEW).reshape(v.shape[:-1] + (3, 3))


def rigid_inverse(T: ArrayLike) -> FloatArray:
    """Return the inverse of rigid transforms T (..., 4, 4) without a general inverse.

    T⁻¹ = [[Rᵀ, -Rᵀp], [0, 1]], the notes' [n o a -p·n; ...] form.
    """
    return _rigid_inverse(_transform(T))


def _rigid_inverse(T: FloatArray) -> FloatArray:
    """rigid_inverse of an already checked T: T⁻¹ = T⁻¹·1."""
    return _relative(T, np.eye(4))


def _relative(A: FloatArray, B: FloatArray) -> FloatArray:
    """relative_pose of already checked A, B (:func:`.kernels.relative_pose_batch`)."""
    shape = np.broadcast_shapes(A.shape[:-2], B.shape[:-2])
    return run_batched(kernels.relative_pose_batch, shape, [(4, 4)], (A, 2), (B, 2))[0]


def relative_pose(T_ref_a: ArrayLike, T_ref_b: ArrayLike) -> FloatArray:
    """Return the pose of frame b in frame a, given both in a common reference: a⁻¹·b.

    Example: with CAM and A6 both given in T5 (the notes' camera on link 5),
    ``relative_pose(CAM, A6)`` is CAM⁻¹·A6, the T6 frame seen from the camera.
    """
    return _relative(_transform(T_ref_a, "T_ref_a"), _transform(T_ref_b, "T_ref_b"))


def _motion(D: ArrayLike, name: str = "D") -> FloatArray:
    D = require_finite(as_float_array(D, name), name)
    if D.shape[-1:] != (6,):
        raise ValueError(f"{name}: expected shape (6,) or (..., 6) [dx dy dz δx δy δz], "
                         f"got shape {D.shape}")
    return D


def _transform(T: ArrayLike, name: str = "T") -> FloatArray:
    T = as_float_array(T, name)
    if T.ndim == 2:
        return homogeneous(T, name)
    if T.shape[-2:] != (4, 4):
        raise ValueError(f"{name}: expected shape (4, 4) or (..., 4, 4), got shape {T.shape}")
    return require_finite(T, name)


def delta_matrix(D: ArrayLike) -> FloatArray:
    """Return the differential transformation Δ (..., 4, 4) of motion vectors D (..., 6)."""
    D = _motion(D)
    return run_batched(kernels.delta_matrix_batch, D.shape[:-1], [(4, 4)], (D, 1))[0]


def motion_vector(Delta: ArrayLike, tol: float = 1e-9) -> FloatArray:
    """Return D (..., 6) of differential transformations Δ (..., 4, 4).

    Raises:
        ValueError: Δ is not of the differential form (skew-symmetric upper-left
            3x3 and a zero last row) to within ``tol``.

    """
    Delta = require_finite(as_float_array(Delta, "Delta"), "Delta")
    if Delta.shape[-2:] != (4, 4):
        raise ValueError(f"Delta: expected shape (4, 4) or (..., 4, 4), got shape "
                         f"{Delta.shape}")
    block = Delta[..., :3, :3]
    if (not np.allclose(block, -np.swapaxes(block, -1, -2), atol=tol)
            or not np.allclose(Delta[..., 3, :], 0.0, atol=tol)):
        raise ValueError("Delta: expected a differential transformation (skew-symmetric "
                         "rotation block, zero last row), got another matrix")
    return np.stack([Delta[..., 0, 3], Delta[..., 1, 3], Delta[..., 2, 3],
                     Delta[..., 2, 1], Delta[..., 0, 2], Delta[..., 1, 0]], axis=-1)


def transform_delta(Delta: ArrayLike, T: ArrayLike) -> FloatArray:
    """Return ᵀΔ = T⁻¹·Δ·T: the motion Δ as seen from frame T.

    Args:
        Delta: (..., 4, 4) differential transformation, in the axes of the
            reference frame in which T is given.
        T: (..., 4, 4) pose of the new frame in that reference.

    """
    T = _transform(T)
    Delta = require_finite(as_float_array(Delta, "Delta"), "Delta")
    if Delta.shape[-2:] != (4, 4):
        raise ValueError(f"Delta: expected shape (4, 4) or (..., 4, 4), got shape {Delta.shape}")
    return _rigid_inverse(T) @ Delta @ T


def motion_transform(T: ArrayLike) -> FloatArray:
    """Return the 6x6 matrix M(T) with ᵀD = M·D (the notes' n, o, a, p×n, p×o, p×a rows).

    Args:
        T: (..., 4, 4) pose of the new frame in the frame D is expressed in.

    Returns:
        (..., 6, 6) ``[[Rᵀ, (p×R)ᵀ], [0, Rᵀ]]``: row i of the upper right block
        is (p × column i of R)ᵀ, so that ᵀdx = n·d + (p×n)·δ = n·(δ×p + d).

    """
    T = _transform(T)
    return run_batched(kernels.motion_transform_batch, T.shape[:-2], [(6, 6)], (T, 2))[0]


def transform_motion(D: ArrayLike, T: ArrayLike) -> FloatArray:
    """Return ᵀD = M(T)·D: the motion vector D (..., 6) seen from frame T (..., 4, 4)."""
    return transform_motion_and_matrix(D, T)[0]


def transform_motion_and_matrix(D: ArrayLike, T: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Return (ᵀD (..., 6), M(T) (..., 6, 6)): :func:`transform_motion` and the matrix used."""
    D, T = _motion(D), _transform(T)
    shape = np.broadcast_shapes(D.shape[:-1], T.shape[:-2])
    M, moved = run_batched(kernels.transform_motion_batch, shape, [(6, 6), (6,)], (T, 2), (D, 1))
    return moved, M


def differential_change(D: ArrayLike, A: ArrayLike) -> FloatArray:
    """Return dA = Δ·A (..., 4, 4): the change of frame A for a motion D in base axes."""
    A = _transform(A, "A")
    return delta_matrix(D) @ A


def moved_frame(A: ArrayLike, D: ArrayLike) -> FloatArray:
    """Return A + dA = (I + Δ)·A: frame A after the small motion D (base axes).

    This is the first-order result of the notes; it is not exactly a rigid
    transform (its rotation is orthonormal only to first order in δ).
    """
    A = _transform(A, "A")
    return A + differential_change(D, A)
