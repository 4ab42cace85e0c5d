"""Rigid-body dynamics of a :class:`~.model.Model`: τ = (D(q) + I_a) q̈ + h(q, q̇) + g(q) + Jᵀ F.

The terms, in the notes' names (Paul's Lagrangian form, see :mod:`.lagrange`):

* D(q) (n, n): the mass matrix, the notes' D_ij (effective and coupling inertias);
* I_a (n,): the armature (rotor inertia, the parameter actuator_inertia) per joint variable,
  the notes' I_a q̈ term;
* h(q, q̇) = C(q, q̇) q̇ (n,): centrifugal and Coriolis torques, the notes' Σ D_ijk q̇_j q̇_k;
* g(q) (n,): gravity torques, the notes' D_i, for a gravity vector in base_link axes;
* Jᵀ F (n,): the torques that hold an external wrench F = [force; torque] that a frame
  *applies to the environment* (a tool pushing on a surface), at that frame's origin.

Units: τ in N·m (revolute) or N (prismatic), q̈ in rad/s² or m/s², gravity in m/s², F in N
and N·m. Every function takes q, q̇, q̈ of shape (n,) or a batch (N, n) and returns results
with that leading batch shape; one implementation serves both.

Threads: every array returned is a fresh one (never a view of the model's workspace),
and the compiled kernels hold the GIL, so one Model may be used from several threads. A
batch of more than :data:`CHUNK` states is computed in calls of CHUNK states: between them
another thread may run (a 100 000-state batch held the GIL for 80 ms in one call).

How it is computed: by the compiled kernels of :mod:`.kernels`, one state at a time (a
batch loops over its states inside the compiled code), each written the textbook way:

* τ: the recursive Newton–Euler algorithm of Luh, Walker and Paul in body frames
  (:mod:`.kernels.rnea`): outward the angular velocity and acceleration and the origin's
  acceleration of each body (starting from a_0 = -gravity: accelerating the base upwards
  is gravity), the force and moment each body needs, then inward what each joint carries;
* D(q): the composite rigid body algorithm with every spatial inertia in base axes at the
  base origin, where the composite inertias are plain sums (:mod:`.kernels.crba`);
* g(q): the weights' moments about each joint from the bodies' masses and first moments
  only (:mod:`.kernels.rnea`);
* C(q, q̇): the Christoffel-consistent composite form (:mod:`.kernels.crba`).

The body inertias come from the model (mass, first moment m·c and inertia about the body
origin, rigid attachments already lumped in). Mimic joints: moving joint k follows
q[q_index[k]]·multiplier[k] + offset[k]; its rates are S q̇ and S q̈ (``model.selection``)
and the torques map back as τ = Sᵀ τ_moving.

Example::

    >>> import numpy as np
    >>> from manip_dynamics.model import Model
    >>> from manip_dynamics import dynamics
    >>> model = Model.from_urdf(open("config/two_link_planar.urdf").read())
    >>> dynamics.mass_matrix(model, [0.0, 0.0]).tolist()   # (m1+m2)d1² + m2d2² + 2m2d1d2 ...
    [[5.0, 2.0], [2.0, 1.0]]
"""

from typing import Callable, NamedTuple

import numpy as np

from . import kernels, kinematics
from .array_types import ArrayLike, FloatArray
from .checks import as_float_array, fixed_shape, for_kernel, joint_vector, kernel_stack, \
    kernel_vector, plain_vectors, require_finite, same_batch
from .kinematics import Poses, one_or_batch, states
from .model import Model

__all__ = [
    "DEFAULT_GRAVITY", "rnea", "mass_matrix", "gravity_term", "velocity_term",
    "nonlinear_effects", "coriolis_matrix", "forward_dynamics", "DynamicsTerms",
    "inverse_dynamics_terms", "external_term",
]

#: Standard gravity [m/s²] in base_link axes, z up.
DEFAULT_GRAVITY = np.array([0.0, 0.0, -9.80665])
DEFAULT_GRAVITY.setflags(write=False)
#: States per kernel call of a long batch: a few ms of a 7-joint arm's RNEA (0.8 µs a state).
CHUNK = 4096


# --- the kernels on checked arrays -----------------------------------------------------------


def _in_chunks(kernel: Callable[..., object], model: Model, batches: tuple, constants: tuple,
               out: FloatArray) -> None:
    """Call ``kernel(model's arrays, workspace, *batches, *constants, out)``, CHUNK states a call.

    ``batches`` and ``out`` have the states along their first axis; a batch of at most
    CHUNK states is one call.
    """
    if len(out) <= CHUNK:
        kernel(model.kernel_model, model.workspace, *batches, *constants, out)
        return
    for start in range(0, len(out), CHUNK):
        rows = slice(start, start + CHUNK)
        kernel(model.kernel_model, model.workspace, *(batch[rows] for batch in batches),
               *constants, out[rows])


def _newton_euler(model: Model, q: FloatArray, qd: FloatArray | None, qdd: FloatArray | None,
                  gravity: FloatArray, armature: FloatArray) -> FloatArray:
    """Return τ (..., n) by :mod:`.kernels.rnea` for checked q, qd, qdd (..., n) of one shape.

    qd, qdd None mean zeros; gravity (3,) [m/s²] in base axes and armature (n,) as the
    kernels take them (:func:`_gravity`, :func:`_armature`).
    """
    zeros = None if qd is not None and qdd is not None else np.zeros(q.shape)
    QD = zeros if qd is None else for_kernel(qd)
    QDD = zeros if qdd is None else for_kernel(qdd)
    tau = np.empty(q.shape)
    _in_chunks(kernels.rnea_batch, model, (for_kernel(q), QD, QDD), (gravity, armature), tau)
    return tau


def _mass_matrix(model: Model, q: FloatArray, armature: FloatArray) -> FloatArray:
    """Return D(q) + diag(armature) (..., n, n) by :mod:`.kernels.crba`."""
    D = np.empty(q.shape + (model.n,))
    kernels.mass_matrix_batch(model.kernel_model, model.workspace, for_kernel(q), armature, D)
    return D


def _gravity_torques(model: Model, q: FloatArray, gravity: FloatArray) -> FloatArray:
    """Return g(q) (..., n) by :mod:`.kernels.rnea`."""
    tau = np.empty(q.shape)
    _in_chunks(kernels.gravity_torques_batch, model, (for_kernel(q),), (gravity,), tau)
    return tau


# --- argument checks -------------------------------------------------------------------------


def _state(model: Model, q: ArrayLike, *rates: tuple[str, ArrayLike]) -> list[FloatArray]:
    """Check q and the joint arrays (name, value) that go with it; return them as float arrays."""
    if getattr(q, "ndim", 0) == 1 and plain_vectors((q,) + tuple(v for _, v in rates), model.n):
        # One state, float64 ndarrays (plain_vectors checked them) and finite: as given.
        return [q] + [value for _, value in rates]  # type: ignore[return-value]
    arrays = [joint_vector(q, model.n, "q")]
    for name, value in rates:
        arrays.append(joint_vector(value, model.n, name))
    for array in arrays[1:]:
        if array.shape != arrays[0].shape:  # raise, naming the array
            same_batch(arrays, ("q",) + tuple(name for name, _ in rates))
    return arrays


# DEFAULT_GRAVITY as the kernels take it (writable; they never write to it).
_DEFAULT_GRAVITY = np.array(DEFAULT_GRAVITY)

# The kernels of the usual call (one state, :func:`.checks.kernel_vector`), undispatched.
_RNEA = kernels.Entry(kernels.rnea_batch)
_MASS_MATRIX = kernels.Entry(kernels.mass_matrix_batch)
_GRAVITY_TORQUES = kernels.Entry(kernels.gravity_torques_batch)


def _gravity(gravity: ArrayLike) -> FloatArray:
    """Return the checked gravity (3,) [m/s²] for the kernels."""
    if gravity is DEFAULT_GRAVITY:  # known good, and the usual case
        return _DEFAULT_GRAVITY
    return for_kernel(fixed_shape(gravity, (3,), "gravity"))


def _armature(model: Model, armature: ArrayLike | None) -> FloatArray:
    """Return the checked armature (n,) [kg m² or kg]; None means zeros."""
    if armature is None:
        return np.zeros(model.n)
    armature = fixed_shape(armature, (model.n,), "armature")
    if model.n and min(armature.tolist()) < 0.0:
        raise ValueError(f"armature: expected values >= 0 (rotor inertia), got "
                         f"{armature.tolist()}")
    return for_kernel(armature)


def external_term(model: Model, q: ArrayLike, wrench: ArrayLike, wrench_frame: str | None = None,
                  wrench_axes: str | None = None, poses: Poses | None = None) -> FloatArray:
    """Return Jᵀ F (..., n): the joint torques that hold an external wrench.

    Args:
        model: the chain.
        q: (..., n) joint positions.
        wrench: F = [fx, fy, fz, τx, τy, τz] (6,) or (..., 6) [N, N·m]: the wrench that
            ``wrench_frame`` APPLIES TO THE ENVIRONMENT (e.g. a tool pressing on a part),
            force at, and torque about, that frame's origin. The environment pushes back
            with -F; the joints must supply Jᵀ F to hold it.
        wrench_frame: the frame that applies it, any frame of the model; None = tip_link.
        wrench_axes: the frame whose axes F is given in, any frame of the model (normally
            ``model.base_link`` or ``wrench_frame`` itself); None = base_link.
        poses: optional forward kinematics at the same q.

    J is :func:`~.kinematics.jacobian` of ``wrench_frame`` at its origin with rows in
    ``wrench_axes`` axes, so Jᵀ F is the power-consistent map: F·(J q̇) = (Jᵀ F)·q̇.

    Raises:
        ValueError: unknown frame, wrench of the wrong shape or not finite.

    """
    frame = model.tip_link if wrench_frame is None else wrench_frame
    axes = model.base_link if wrench_axes is None else wrench_axes
    model.frame(frame, "wrench_frame")
    model.frame(axes, "wrench_axes")
    F = _wrench(wrench)
    J = kinematics.jacobian(model, q, frame, axes, poses=poses)
    if F.ndim > 1 and F.shape[:-1] != J.shape[:-2]:
        raise ValueError(f"wrench: expected shape (6,) or one per state of q "
                         f"{J.shape[:-2] + (6,)}, got shape {F.shape}")
    return (F[..., None, :] @ J)[..., 0, :]


def _wrench(wrench: ArrayLike) -> FloatArray:
    F = as_float_array(wrench, "wrench")
    if F.ndim not in (1, 2) or F.shape[-1] != 6:
        raise ValueError(f"wrench: expected shape (6,) or (N, 6) [fx fy fz τx τy τz], "
                         f"got shape {F.shape}")
    return require_finite(F, "wrench")


# --- public API ------------------------------------------------------------------------------


def rnea(model: Model, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike,
         gravity: ArrayLike = DEFAULT_GRAVITY, armature: ArrayLike | None = None,
         wrench: ArrayLike | None = None, wrench_frame: str | None = None,
         wrench_axes: str | None = None) -> FloatArray:
    """Return the joint torques τ (..., n) = (D + I_a) q̈ + h(q, q̇) + g(q) + Jᵀ F.

    Inverse dynamics by the recursive Newton–Euler algorithm, O(n) (:mod:`.kernels.rnea`).

    Args:
        model: the chain.
        q, qd, qdd: (n,) or (N, n) joint positions [rad, m], velocities and accelerations,
            all of the same shape.
        gravity: (3,) gravity acceleration in base_link axes [m/s²]; zeros for none.
        armature: (n,) armature I_a >= 0 (rotor inertia) per joint variable [kg m² or kg],
            adds I_a·q̈; None = zeros.
        wrench, wrench_frame, wrench_axes: an optional external wrench, see
            :func:`external_term`; None = no wrench.

    Raises:
        ValueError: an argument of the wrong shape, not finite, a negative armature or an
            unknown frame; the message names it.

    """
    n = model.n
    if gravity is DEFAULT_GRAVITY and armature is None and wrench is None and \
            kernel_vector(q, n) and kernel_vector(qd, n) and kernel_vector(qdd, n):
        # the usual call: the kernel checks that q, qd and qdd are finite
        tau = np.empty(n)
        if _RNEA.call(model.kernel_model, model.workspace, q, qd, qdd, _DEFAULT_GRAVITY,
                      model.no_armature, tau):
            return tau
    q, qd, qdd = _state(model, q, ("qd", qd), ("qdd", qdd))
    gravity = _gravity(gravity)
    armature = _armature(model, armature)
    tau = _newton_euler(model, q, qd, qdd, gravity, armature)
    if wrench is not None:
        tau = tau + external_term(model, q, wrench, wrench_frame, wrench_axes)
    return tau


def mass_matrix(model: Model, q: ArrayLike, armature: ArrayLike | None = None) -> FloatArray:
    """Return the mass matrix D(q) (..., n, n) [kg m², kg m or kg], symmetric.

    The notes' D_ij: kinetic energy ½ q̇ᵀ D q̇. By the composite rigid body algorithm
    (:mod:`.kernels.crba`). ``armature`` (n,) >= 0, if given, is added on the
    diagonal (D + diag(I_a)).
    """
    if armature is None and kernel_vector(q, model.n):  # the kernel checks that q is finite
        D = np.empty((model.n, model.n))
        if _MASS_MATRIX.call(model.kernel_model, model.workspace, q, model.no_armature, D):
            return D
    (q,) = _state(model, q)
    return _mass_matrix(model, q, _armature(model, armature))


def gravity_term(model: Model, q: ArrayLike, gravity: ArrayLike = DEFAULT_GRAVITY) -> FloatArray:
    """Return the gravity torques g(q) (..., n) [N·m or N], the notes' D_i.

    The torques that hold the arm still against ``gravity`` (3,) [m/s²] in base_link axes
    (:mod:`.kernels.rnea`: masses and first moments only).
    """
    if gravity is DEFAULT_GRAVITY and kernel_vector(q, model.n):  # the kernel checks q
        tau = np.empty(model.n)
        if _GRAVITY_TORQUES.call(model.kernel_model, model.workspace, q, _DEFAULT_GRAVITY, tau):
            return tau
    (q,) = _state(model, q)
    return _gravity_torques(model, q, _gravity(gravity))


def velocity_term(model: Model, q: ArrayLike, qd: ArrayLike) -> FloatArray:
    """Return h(q, q̇) (..., n) = C(q, q̇) q̇: centrifugal and Coriolis torques, no gravity.

    The notes' Σ_jk D_ijk q̇_j q̇_k.
    """
    q, qd = _state(model, q, ("qd", qd))
    return _newton_euler(model, q, qd, None, np.zeros(3), np.zeros(model.n))  # no gravity


def nonlinear_effects(model: Model, q: ArrayLike, qd: ArrayLike,
                      gravity: ArrayLike = DEFAULT_GRAVITY) -> FloatArray:
    """Return h(q, q̇) + g(q) (..., n): the torques at q̈ = 0 (Pinocchio's nonLinearEffects)."""
    q, qd = _state(model, q, ("qd", qd))
    gravity = _gravity(gravity)
    return _newton_euler(model, q, qd, None, gravity, np.zeros(model.n))


def coriolis_matrix(model: Model, q: ArrayLike, qd: ArrayLike) -> FloatArray:
    """Return the Coriolis matrix C(q, q̇) (..., n, n) with h = C q̇ and Ḋ - 2C skew-symmetric.

    Convention: the Christoffel symbols of the first kind, C_ij = Σ_k c_ijk q̇_k with
    c_ijk = ½(∂D_ij/∂q_k + ∂D_ik/∂q_j - ∂D_jk/∂q_i), symmetric in j and k. These are the
    notes' D_ijk (Σ_p Tr(∂²T_p/∂q_j∂q_k J_p ∂T_pᵀ/∂q_i) is exactly c_ijk), so C_ij =
    Σ_k D_ijk q̇_k; C is the unique factorization of h with coefficients symmetric in j, k.

    Computed in composite form (O(n²), :mod:`.kernels.crba`): with body
    velocities V_p, the joint screw derivatives Ṡ_j = V_j × S_j and, per body,
    B_p = ½(V_p×* I_p - I_p V_p× + (I_p V_p)×̄) (where (f)×̄ v = v ×* f),
    C_ij = S_iᵀ (Ic_k Ṡ_j + Bc_k S_j) for k = max(i, j) and Ic, Bc the sums over bodies
    k..m. This is C = Σ_p J_pᵀ (I_p J̇_p + B_p J_p), the Christoffel-consistent
    factorization (Echeandia & Wensing, 2021).
    """
    q, qd = _state(model, q, ("qd", qd))
    Q, QD = states(q), states(qd)
    C = np.empty((Q.shape[0], model.n, model.n))
    kernels.coriolis_matrix_batch(model.kernel_model, model.workspace, Q,
                                  QD, C)
    return one_or_batch(q, C)


def forward_dynamics(model: Model, q: ArrayLike, qd: ArrayLike, tau: ArrayLike,
                     gravity: ArrayLike = DEFAULT_GRAVITY, armature: ArrayLike | None = None,
                     wrench: ArrayLike | None = None, wrench_frame: str | None = None,
                     wrench_axes: str | None = None) -> FloatArray:
    """Return the joint accelerations q̈ (..., n) = (D + I_a)⁻¹ (τ - h - g - Jᵀ F).

    Arguments as :func:`rnea`, with ``tau`` (..., n) the applied joint torques [N·m or N].
    Solved with the Cholesky factor of D + diag(I_a) (two triangular solves), never an
    inverse.

    Raises:
        ValueError: bad arguments as in :func:`rnea`, or a mass matrix that is not positive
            definite (a joint that moves no mass: give it an armature).

    """
    q, qd, tau = _state(model, q, ("qd", qd), ("tau", tau))
    gravity = _gravity(gravity)
    armature = _armature(model, armature)
    bias = _newton_euler(model, q, qd, None, gravity, armature)
    if wrench is not None:
        bias = bias + external_term(model, q, wrench, wrench_frame, wrench_axes)
    D = _mass_matrix(model, q, armature)
    return _solve_spd(D, tau - bias)


def _solve_spd(D: FloatArray, b: FloatArray) -> FloatArray:
    """Return x (..., n) with D x = b for a symmetric positive definite D (..., n, n): Cholesky."""
    try:
        L = np.linalg.cholesky(D)
    except np.linalg.LinAlgError:
        raise ValueError("mass matrix: expected positive definite, got a singular or "
                         "indefinite D(q) + diag(armature); a joint moves no mass "
                         "(add an armature for it)") from None
    y = np.linalg.solve(L, b[..., None])
    return np.linalg.solve(np.swapaxes(L, -1, -2), y)[..., 0]


class DynamicsTerms(NamedTuple):
    """The split inverse dynamics τ = inertial + velocity + gravity + external (all (..., n))."""

    total: FloatArray       #: τ [N·m or N]
    inertial: FloatArray    #: (D(q) + diag(I_a)) q̈
    velocity: FloatArray    #: h(q, q̇) = C(q, q̇) q̇, centrifugal and Coriolis
    gravity: FloatArray     #: g(q)
    external: FloatArray    #: Jᵀ F (zeros without a wrench)
    mass_matrix: FloatArray  #: (..., n, n) D(q) of the rigid bodies (payload included), no I_a
    inertia_matrix: FloatArray  #: (..., n, n) D(q) + diag(I_a), the matrix that multiplies q̈


def inverse_dynamics_terms(model: Model, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike,
                           gravity: ArrayLike = DEFAULT_GRAVITY,
                           armature: ArrayLike | None = None, wrench: ArrayLike | None = None,
                           wrench_frame: str | None = None,
                           wrench_axes: str | None = None) -> DynamicsTerms:
    """Return the :class:`DynamicsTerms` of τ at (q, q̇, q̈), arguments as :func:`rnea`.

    ``total`` equals :func:`rnea` with the same arguments (to rounding).
    """
    q, qd, qdd = _state(model, q, ("qd", qd), ("qdd", qdd))
    gravity = _gravity(gravity)
    armature = _armature(model, armature)
    frame = model.tip_link if wrench_frame is None else wrench_frame
    axes = model.base_link if wrench_axes is None else wrench_axes
    model.frame(frame, "wrench_frame")
    model.frame(axes, "wrench_axes")
    Q, QD, QDD = states(q), states(qd), states(qdd)
    N, n = Q.shape
    if wrench is None:
        W = np.zeros((N, 6))
    else:
        F = _wrench(wrench)
        if F.ndim > 1 and F.shape[:-1] != q.shape[:-1]:
            raise ValueError(f"wrench: expected shape (6,) or one per state of q "
                             f"{q.shape[:-1] + (6,)}, got shape {F.shape}")
        W = kernel_stack(F, (N,), 1)
    D = np.empty((N, n, n))
    total, inertial, velocity = np.empty((N, n)), np.empty((N, n)), np.empty((N, n))
    gravity_torques, external = np.empty((N, n)), np.empty((N, n))
    kernels.dynamics_terms_batch(model.kernel_model, model.workspace, Q, QD, QDD, gravity,
                                 armature, W, model.frame_index[frame], model.frame_index[axes],
                                 D, inertial, velocity, gravity_torques, external, total)
    rigid = D.copy()
    rigid.reshape(N, n * n)[:, ::n + 1] -= armature
    if q.ndim == 1:
        return DynamicsTerms(total[0], inertial[0], velocity[0], gravity_torques[0],
                             external[0], rigid[0], D[0])
    return DynamicsTerms(total, inertial, velocity, gravity_torques, external, rigid, D)
