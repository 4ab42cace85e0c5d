"""The notes' Lagrangian dynamics (after R. Paul), an independent reference for :mod:`.dynamics`.

Slow by nature (O(n⁴) traces of 4x4 matrices, one state at a time): it exists to teach and
to cross-check the recursive algorithms, never for a control loop.

The steps are those of the notes:

1. T_p (4x4), the pose of body p in base_link: T_p = A_1 A_2 ... A_p.
2. ∂T_p/∂q_j through the differential operator of joint j. A unit motion of joint j, seen in
   its own (child) frame, is the differential transformation Q_j = Δ(d, δ) with
   (d, δ) = (0, u_j) for a revolute joint and (u_j, 0) for a prismatic one (u_j the unit
   axis). With URDF joints, A_j(q) = origin_j · motion_j(q) and motion_j commutes with Q_j,
   so ∂A_j/∂q_j = A_j Q_j and

       ∂T_p/∂q_j = T_j Q_j ʲT_p = T_p · ᵖΔ_j,      ᵖΔ_j = (ʲT_p)⁻¹ Q_j ʲT_p    (j <= p),

   the notes' ∂T_i/∂q_j = T_i ᵀⁱΔ_j: joint j's motion seen from frame p. It is 0 for j > p.
3. Second derivatives, j <= k <= p: ∂²T_p/∂q_j∂q_k = T_j Q_j ʲT_k Q_k ᵏT_p = T_p ᵖΔ_j ᵖΔ_k.
4. The pseudo-inertia matrix of body p, J_p = ∫ r rᵀ dm (r = [x, y, z, 1] in body p):

       J_p = [[½ tr(I)·1 - I,  m c],
              [(m c)ᵀ,         m  ]]

   with I the 3x3 inertia tensor about the body origin (``model.inertia_origin``) and m c
   the first moment. Sign convention: the notes write the cross products I_xy = +∫xy dm,
   while the inertia tensor (and URDF's ixy) holds -∫xy dm; so the notes' J_p[0, 1] =
   I_xy(notes) = -I[0, 1](tensor). The diagonal is ∫x² dm = ½(-I_xx + I_yy + I_zz).
5. D_ij = Σ_p Tr(∂T_p/∂q_j J_p ∂T_pᵀ/∂q_i), D_ijk = Σ_p Tr(∂²T_p/∂q_j∂q_k J_p ∂T_pᵀ/∂q_i),
   D_i = Σ_p -m_p gᵀ ∂T_p/∂q_i r̄_p (g = [g; 0], m_p r̄_p = J_p's last column), and

       F_i = Σ_j D_ij q̈_j + I_ai q̈_i + Σ_jk D_ijk q̇_j q̇_k + D_i.

Mimic joints by the chain rule: with the moving joints at qm = S q + offset (S =
``model.selection``), D = Sᵀ D_m S, D_abc = Σ_ijk S_ia S_jb S_kc D_m,ijk, D_a = Σ_i S_ia D_m,i,
where the subscript m marks the coefficients per moving joint.

All functions take one state, q of shape (n,); results are per joint variable
(``model.joint_names``).
"""

import numpy as np

from . import kinematics
from .array_types import ArrayLike, FloatArray
from .checks import fixed_shape, joint_vector
from .differential import delta_matrix, rigid_inverse
from .model import Model

__all__ = [
    "pseudo_inertia", "joint_operators", "transform_derivatives", "inertia_coefficients",
    "velocity_coefficients", "gravity_coefficients", "coriolis_matrix", "torque",
]


def pseudo_inertia(model: Model) -> FloatArray:
    """Return the pseudo-inertia matrices J_p (n_moving + 1, 4, 4) of all bodies [kg, kg m, kg m²].

    Body 0 (the base) included; it never moves, so it never contributes.
    """
    J = np.zeros((model.n_moving + 1, 4, 4))
    tensor = model.inertia_origin
    trace = np.trace(tensor, axis1=1, axis2=2)
    J[:, :3, :3] = 0.5 * trace[:, None, None] * np.eye(3) - tensor  # ∫ r rᵀ dm
    J[:, :3, 3] = model.first_moment
    J[:, 3, :3] = model.first_moment
    J[:, 3, 3] = model.mass
    return J


def joint_operators(model: Model) -> FloatArray:
    """Return Q_j (n_moving, 4, 4): the Δ of a unit motion of each moving joint, in its frame.

    Revolute: d = 0, δ = axis; prismatic: d = axis, δ = 0 (the notes' ʲΔ_j).
    """
    motion = np.zeros((model.n_moving, 6))
    motion[model.prismatic, :3] = model.axes[model.prismatic]
    motion[model.revolute, 3:] = model.axes[model.revolute]
    return delta_matrix(motion)


def transform_derivatives(model: Model,
                          q: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return (T, dT, ddT): body poses and their derivatives per moving joint at q (n,).

    Returns:
        T: (n_moving + 1, 4, 4) T_p, pose of body p in base_link.
        dT: (n_moving + 1, n_moving, 4, 4) ∂T_p/∂qm_j = T_p ᵖΔ_j (0 for j > p).
        ddT: (n_moving + 1, n_moving, n_moving, 4, 4) ∂²T_p/∂qm_j∂qm_k = T_p ᵖΔ_j ᵖΔ_k for
            j <= k <= p, symmetric in (j, k).

    Derivatives are with respect to the moving joints' positions qm (mimics separate).
    """
    q = joint_vector(q, model.n, "q", allow_batch=False)
    T = kinematics.forward_kinematics(model, q).bodies
    Q = joint_operators(model)
    m = model.n_moving
    dT = np.zeros((m + 1, m, 4, 4))
    ddT = np.zeros((m + 1, m, m, 4, 4))
    for p in range(1, m + 1):
        # Body k (1-based) is the child of joint k - 1 (0-based): ʲT_p = T_(j+1)⁻¹ T_p.
        delta = []
        for j in range(p):
            j_T_p = rigid_inverse(T[j + 1]) @ T[p]  # body p seen from joint j's frame
            delta.append(rigid_inverse(j_T_p) @ Q[j] @ j_T_p)
        for j in range(p):
            dT[p, j] = T[p] @ delta[j]
            for k in range(j, p):
                ddT[p, j, k] = T[p] @ delta[j] @ delta[k]
                ddT[p, k, j] = ddT[p, j, k]
    return T, dT, ddT


def _moving_coefficients(model: Model, q: ArrayLike,
                         gravity: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return (D_m, D_mijk, D_mi) per moving joint at q: the notes' sums over bodies."""
    _, dT, ddT = transform_derivatives(model, q)
    J = pseudo_inertia(model)
    g = np.append(gravity, 0.0)
    m = model.n_moving
    D = np.zeros((m, m))
    Dijk = np.zeros((m, m, m))
    Di = np.zeros(m)
    for p in range(1, m + 1):
        for i in range(p):
            for j in range(p):
                D[i, j] += np.trace(dT[p, j] @ J[p] @ dT[p, i].T)
                for k in range(p):
                    Dijk[i, j, k] += np.trace(ddT[p, j, k] @ J[p] @ dT[p, i].T)
            Di[i] += -g @ dT[p, i] @ J[p][:, 3]
    return D, Dijk, Di


def _gravity(gravity: ArrayLike) -> FloatArray:
    return fixed_shape(gravity, (3,), "gravity")


def inertia_coefficients(model: Model, q: ArrayLike) -> FloatArray:
    """Return the notes' D_ij (n, n) at q (n,): the mass matrix, without armature."""
    S = model.selection
    D, _, _ = _moving_coefficients(model, q, np.zeros(3))
    return S.T @ D @ S


def velocity_coefficients(model: Model, q: ArrayLike) -> FloatArray:
    """Return the notes' D_ijk (n, n, n) at q (n,), symmetric in j and k.

    h_i = Σ_jk D_ijk q̇_j q̇_k are the centrifugal (j = k) and Coriolis (j != k) torques.
    """
    S = model.selection
    _, Dijk, _ = _moving_coefficients(model, q, np.zeros(3))
    return np.einsum("ia,jb,kc,ijk->abc", S, S, S, Dijk)


def gravity_coefficients(model: Model, q: ArrayLike, gravity: ArrayLike) -> FloatArray:
    """Return the notes' D_i (n,) at q (n,) for ``gravity`` (3,) [m/s²] in base_link axes."""
    _, _, Di = _moving_coefficients(model, q, _gravity(gravity))
    return model.selection.T @ Di


def coriolis_matrix(model: Model, q: ArrayLike, qd: ArrayLike) -> FloatArray:
    """Return C (n, n) with C_ij = Σ_k D_ijk q̇_k at q, q̇ (n,)."""
    qd = joint_vector(qd, model.n, "qd", allow_batch=False)
    return velocity_coefficients(model, q) @ qd


def torque(model: Model, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, gravity: ArrayLike,
           armature: ArrayLike | None = None) -> FloatArray:
    """Return F (n,) = D q̈ + I_a q̈ + Σ_jk D_ijk q̇_j q̇_k + D_i: the notes' Lagrange equation.

    Args:
        model: the chain.
        q, qd, qdd: (n,) joint positions, velocities and accelerations.
        gravity: (3,) gravity in base_link axes [m/s²].
        armature: (n,) armature (rotor inertia) I_a; None = zeros.

    """
    q = joint_vector(q, model.n, "q", allow_batch=False)
    qd = joint_vector(qd, model.n, "qd", allow_batch=False)
    qdd = joint_vector(qdd, model.n, "qdd", allow_batch=False)
    armature = np.zeros(model.n) if armature is None else \
        fixed_shape(armature, (model.n,), "armature")
    S = model.selection
    D_m, Dijk_m, Di_m = _moving_coefficients(model, q, _gravity(gravity))
    D = S.T @ D_m @ S
    Dijk = np.einsum("ia,jb,kc,ijk->abc", S, S, S, Dijk_m)
    return D @ qdd + armature * qdd + np.einsum("ijk,j,k->i", Dijk, qd, qd) + S.T @ Di_m
