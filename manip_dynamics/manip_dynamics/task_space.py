"""Joint-space and task-space dynamics of one state, and manipulability ellipsoids.

:func:`task_dynamics` gives, from one consistent state (q, q̇), everything a task-space
(operational-space) controller needs: the inertia matrix D(q) + I_a, the Coriolis matrix
C(q, q̇) (Christoffel form, Ḋ = C + Cᵀ), h = C q̇, g(q), the Jacobian J of a frame's origin,
its bias acceleration J̇q̇ and the task-space inertia Λ = (J (D + I_a)⁻¹ Jᵀ)⁻¹, all with
their rows in one frame's axes. :func:`manipulability_ellipsoids` gives the velocity and force
ellipsoids of the linear rows of a Jacobian, as plain numpy for RViz markers.

Rows [dx dy dz δx δy δz] (linear, then angular) as everywhere in the library; lengths in m,
angles in rad, masses in kg.
"""

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from . import dynamics, kernels, kinematics
from .array_types import ArrayLike, FloatArray
from .checks import as_float_array, for_kernel, joint_vector, require_finite
from .model import Model

__all__ = ["TaskDynamics", "task_dynamics", "Ellipsoids", "manipulability_ellipsoids",
           "DEFAULT_SINGULAR_THRESHOLD"]

#: σ_min / σ_max of the dynamically weighted Jacobian below which Λ is damped.
DEFAULT_SINGULAR_THRESHOLD = 1e-3


class TaskDynamics(NamedTuple):
    """Result of :func:`task_dynamics`, all at one (q, q̇); ``axes`` rows in the axes asked."""

    joint_names: tuple[str, ...]  #: the chain's joint variables, order of every n axis
    mass_matrix: FloatArray       #: (n, n) D(q) + diag(I_a), payload included [kg m², kg m, kg]
    coriolis_matrix: FloatArray   #: (n, n) C(q, q̇), Christoffel form: Ḋ = C + Cᵀ
    velocity_efforts: FloatArray  #: (n,) h = C(q, q̇) q̇ [N·m or N]
    gravity_efforts: FloatArray   #: (n,) g(q) [N·m or N]
    jacobian: FloatArray          #: (6, n) of the frame's origin, rows in ``axes`` axes
    bias_acceleration: FloatArray  #: (6,) J̇q̇: origin's [p̈; ω̇] at q̈ = 0, ``axes`` axes
    task_inertia: FloatArray      #: (6, 6) Λ [kg, kg m, kg m²], symmetric, ``axes`` axes
    singular_values: FloatArray   #: (6,) of J L⁻ᵀ (D + I_a = L Lᵀ), descending, 0-padded
    rank: int                     #: numerical rank of J (σ > 1e-12 σ_max)
    damped: bool                  #: Λ is the damped inverse (rank < 6 or near singular)
    damping: float                #: λ used (0 when not damped), units of σ [kg^-1/2 ...]
    reason: str                   #: why Λ was damped, for the service message; "" if not
    pose: FloatArray              #: (4, 4) the frame in base_link
    frame: str                    #: the frame whose origin J describes
    axes: str                     #: the frame whose axes the task-space rows are in


def task_dynamics(model: Model, q: ArrayLike, qd: ArrayLike, frame: str | None = None,
                  axes: str | None = None, gravity: ArrayLike = dynamics.DEFAULT_GRAVITY,
                  armature: ArrayLike | None = None,
                  singular_threshold: float = DEFAULT_SINGULAR_THRESHOLD) -> TaskDynamics:
    """Return the :class:`TaskDynamics` of ``frame``'s origin at one state (q, q̇).

    Args:
        model: the chain (a payload model if a payload is set).
        q, qd: (n,) joint positions and velocities, chain order.
        frame: the frame whose origin J, J̇q̇ and Λ describe; None = tip_link.
        axes: the frame whose axes the rows are in; None = base_link (then J is the
            LOCAL_WORLD_ALIGNED Jacobian at the frame origin), ``frame`` itself for tool axes.
        gravity: (3,) [m/s²] in base axes; armature: (n,) actuator inertia I_a or None.
        singular_threshold: σ_min/σ_max below which Λ is damped (see below).

    Joint space: D + I_a, h and g by :func:`.dynamics.inverse_dynamics_terms` at q̈ = 0 (the
    same as :func:`.dynamics.mass_matrix`, :func:`.dynamics.velocity_term` and
    :func:`.dynamics.gravity_term`, in one pass), C by :func:`.dynamics.coriolis_matrix`.

    Bias acceleration: ẍ = J q̈ + J̇q̇; J̇q̇ is :func:`.kinematics.jacobian_bias` in base
    axes, then rotated into ``axes``: R_aᵀ [p̈; ω̇] with R_a the axes frame in base_link.
    It is the origin's classical acceleration seen in those axes at this instant (Pinocchio's
    classical frame acceleration, LOCAL for the frame's own axes), not the derivative of
    the rotating-axes Jacobian (that one has an extra -ω × v in its linear rows).

    Task inertia (:func:`.kernels.svd.task_inertia`): with the Cholesky factor D + I_a = L Lᵀ
    (no inverse of D) and X = L⁻¹ Jᵀ (n, 6, by forward substitution),
    J (D + I_a)⁻¹ Jᵀ = Xᵀ X. With the SVD X = W Σ Vᵀ (V 6x6 by one-sided Jacobi, σ_i
    zero-padded to 6, the singular values of the dynamically weighted Jacobian J L⁻ᵀ):

        Λ = V diag(1 / (σ_i² + λ²)) Vᵀ

    λ = 0 when σ_min >= ε = singular_threshold·σ_max (then Λ is the exact inverse).
    Otherwise, fewer than 6 joints, a singular J or one near it, the damping grows
    smoothly as σ_min falls below ε (Maciejewski and Klein's rule):
    λ² = (1 - (σ_min / ε)²) ε², so that λ = ε at rank < 6; Λ then stays finite, with
    eigenvalues at most 1/ε² along the directions the arm cannot move or accelerate,
    and ``damped`` is True with the reason. Note σ mixes m and rad rows: the threshold
    is relative and unit-dependent, like any singularity measure of a 6-row J.

    Raises:
        ValueError: bad shapes, non-finite values, unknown frames, a mass matrix that is
            not positive definite (a joint that moves no mass: give it an armature).

    """
    q = joint_vector(q, model.n, "q", allow_batch=False)
    qd = joint_vector(qd, model.n, "qd", allow_batch=False)
    frame = model.tip_link if frame is None else frame
    axes = model.base_link if axes is None else axes
    model.frame(frame, "frame")
    model.frame(axes, "axes")
    threshold = float(singular_threshold)
    if not (0.0 < threshold < 1.0):
        raise ValueError(f"singular_threshold: expected a value in (0, 1), got {threshold}")
    # D + I_a, h and g from one pass (inverse dynamics at q̈ = 0: the inertial part is 0).
    terms = dynamics.inverse_dynamics_terms(model, q, qd, np.zeros(model.n), gravity, armature)
    M, h, g = terms.inertia_matrix, terms.velocity, terms.gravity
    C = dynamics.coriolis_matrix(model, q, qd)
    poses = kinematics.forward_kinematics(model, q)
    J = kinematics.jacobian(model, q, frame, axes, poses=poses)
    bias = kinematics.jacobian_bias(model, q, qd, frame, model.base_link, poses=poses)
    if axes != model.base_link:
        R = poses[axes][:3, :3]
        bias = np.concatenate([R.T @ bias[:3], R.T @ bias[3:]])
    Lambda, sigma, rank, damping, reason = _task_inertia(M, J, threshold)
    return TaskDynamics(model.joint_names, M, C, h, g, J, bias, Lambda, sigma, rank,
                        damping > 0.0, damping, reason, poses[frame], frame, axes)


def _task_inertia(M: FloatArray, J: FloatArray,
                  threshold: float) -> tuple[FloatArray, FloatArray, int, float, str]:
    """Return (Λ, σ (6,), rank, λ, reason) of :func:`task_dynamics` for M (n, n), J (6, n).

    One compiled call (:func:`.kernels.svd.task_inertia`): Cholesky, forward substitution
    and one-sided Jacobi. The numpy version (cholesky, solve, svd and the products) cost
    93 µs a call, warm; most of it the calls' own overhead.
    """
    n = M.shape[0]
    Lambda, sigma = np.empty((6, 6)), np.empty(6)
    ok, rank, damping = kernels.task_inertia(for_kernel(M), for_kernel(J), float(threshold),
                                             Lambda, sigma)
    if not ok:
        raise ValueError("mass_matrix: D(q) + diag(armature) is not positive definite "
                         "(a joint that moves no mass needs an armature)")
    reason = ""
    if damping > 0.0:
        largest, smallest = float(sigma[0]), float(sigma[5])
        if n < 6:
            cause = f"the chain has {n} joints, fewer than the 6 task-space rows"
        elif rank < 6:
            cause = f"the Jacobian has rank {rank} < 6 (a singular configuration)"
        else:
            cause = (f"the configuration is near a singularity (σ_min/σ_max = "
                     f"{smallest / largest:.3g} < {threshold:.3g})")
        reason = (f"task_inertia: damped inverse (J M⁻¹ Jᵀ + λ² I)⁻¹ with λ = {damping:.3g}: "
                  f"{cause}")
    return Lambda, sigma, int(rank), float(damping), reason


# --- ellipsoids ------------------------------------------------------------------------------


class Ellipsoids(NamedTuple):
    """Result of :func:`manipulability_ellipsoids`; axes in the axes of J's rows."""

    rotation: FloatArray          #: (3, 3) columns the principal axes (U), det +1
    velocity_lengths: FloatArray  #: (3,) semi-axes σ_i [m/s per unit joint rate], descending
    force_lengths: FloatArray     #: (3,) semi-axes 1/σ_i, capped [N per unit joint effort]
    singular_values: FloatArray   #: (3,) σ_i of J_linear, zero-padded
    capped: npt.NDArray[np.bool_]  #: (3,) bool, where the force length is the cap


def manipulability_ellipsoids(J_linear: ArrayLike, force_cap_ratio: float = 1e3) -> Ellipsoids:
    """Return the velocity and force :class:`Ellipsoids` of the linear rows J_linear (3, n).

    SVD J_linear = U Σ Vᵀ. The velocity ellipsoid {J q̇ : |q̇| <= 1} has principal axes the
    columns of U and semi-axes σ_i; the force ellipsoid {F : |Jᵀ F| <= 1} the same axes and
    semi-axes 1/σ_i. Missing singular values (n < 3) are 0. Where σ_i -> 0 the force
    semi-axis is capped at ``force_cap_ratio`` / σ_max (so 1/σ_i for σ_i >= σ_max /
    force_cap_ratio), and at ``force_cap_ratio`` itself when J_linear = 0; ``capped`` says
    where. U's columns are signed so that det U = +1 (a singular vector's sign is free):
    ``rotation`` is a proper rotation, e.g. for a marker's orientation.

    Raises:
        ValueError: J_linear not (3, n) or not finite; force_cap_ratio not > 1.

    """
    J = as_float_array(J_linear, "J_linear")
    if J.ndim != 2 or J.shape[0] != 3:
        raise ValueError(f"J_linear: expected shape (3, n) (the linear rows of a Jacobian), "
                         f"got shape {J.shape}")
    require_finite(J, "J_linear")
    ratio = float(force_cap_ratio)
    if not (math.isfinite(ratio) and ratio > 1.0):
        raise ValueError(f"force_cap_ratio: expected a finite value > 1, got {ratio}")
    if J.shape[1]:
        U, s, _ = np.linalg.svd(J, full_matrices=True)
    else:
        U, s = np.eye(3), np.zeros(0)
    sigma = np.zeros(3)
    sigma[:s.size] = s
    if np.linalg.det(U) < 0.0:
        U = U.copy()
        U[:, 2] = -U[:, 2]
    cap = ratio / sigma[0] if sigma[0] > 0.0 else ratio
    with np.errstate(divide="ignore"):
        inverse = np.where(sigma > 0.0, 1.0 / sigma, np.inf)
    capped = inverse > cap
    return Ellipsoids(U, sigma.copy(), np.minimum(inverse, cap), sigma, capped)
