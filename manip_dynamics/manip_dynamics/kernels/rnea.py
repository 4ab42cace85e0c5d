"""Inverse dynamics by the recursive Newton–Euler algorithm, and the gravity torques alone.

RNEA of Luh, Walker and Paul in body frames: τ = (D(q) + diag(I_a)) q̈ + h(q, q̇) + g(q), I_a
the armature (rotor inertia, the node's parameter actuator_inertia). Every quantity of body b
is in b's own axes: ω_b, ω̇_b, and a_b the acceleration of its origin; a_0 = -g (accelerating
the base upward is the same as gravity pulling the arm down), g in base_link axes.

Outward, for joint k from body k to body k+1 = b, with A_b = [R p; 0 1], u = u_k:

    ω_b = Rᵀ ω_k (+ u q̇)                     (+ revolute only)
    ω̇_b = Rᵀ ω̇_k (+ u q̈ + Rᵀ ω_k × u q̇)
    a_b = Rᵀ (a_k + ω̇_k × p + ω_k × (ω_k × p)) (+ u q̈ + 2 ω_b × u q̇: prismatic only)

and the force and moment (about b's origin) that body b needs, with m, h = m·c and I the
inertia about its origin:

    f_b = m a_b + ω̇_b × h + ω_b × (ω_b × h)
    n_b = I ω̇_b + ω_b × (I ω_b) + h × a_b

Inward, from the tip, joint k carries body b and everything beyond it:

    F_b = f_b + R_(b+1) F_(b+1),  N_b = n_b + R_(b+1) N_(b+1) + p_(b+1) × R_(b+1) F_(b+1)
    τ_k = u · N_b (revolute) or u · F_b (prismatic),  τ += I_a q̈.

Gravity torques g(q) from masses and first moments only. In base axes, with h_b = R_b h_b' +
m_b p_b the first moment of body b about the base origin (h_b' = m·c in b's axes, T_b =
[R_b p_b]), and M_k, H_k the total mass and first moment of the bodies joint k carries:

    revolute  τ_k = -z_k · ((H_k - M_k o_k) × g)      prismatic τ_k = -z_k · (M_k g)

(the moment of the weights about the joint's origin o_k, and their total force).
Structures and work space: :mod:`.common`.
"""

from .common import (add, all_finite, cross, dot, inline, kernel, position, rotate,
                     rotate_back, scale, start, states_of, store, sub, vec)
from .kinematics import forward_kinematics, joint_transform


@inline
def rnea(chain, inertia, q, qd, qdd, gravity, armature, work, tau):
    """Set tau (n,) ← τ(q, q̇, q̈) for gravity (3,) [m/s²] and armature (n,).

    Work space: work.A, work.omega, work.omega_dot, work.accel, work.force, work.moment.
    """
    A, omega, omega_dot, accel = work.A, work.omega, work.omega_dot, work.accel
    force, moment = work.force, work.moment
    m = chain.origins.shape[0]
    omega[0, :] = 0.0
    omega_dot[0, :] = 0.0
    store(accel[0], scale(-1.0, gravity))
    for k in range(m):
        b = k + 1
        joint_transform(chain, q, k, A[k])
        Ab, u = A[k], vec(chain.axes[k])
        j, w_k = chain.q_index[k], chain.multiplier[k]
        rate, rate_dot = qd[j] * w_k, qdd[j] * w_k
        p = position(Ab)
        w_parent, wd_parent = vec(omega[k]), vec(omega_dot[k])
        w = rotate_back(Ab, w_parent)
        wd = rotate_back(Ab, wd_parent)
        a = rotate_back(Ab, add(add(vec(accel[k]), cross(wd_parent, p)),
                                cross(w_parent, cross(w_parent, p))))
        if chain.prismatic[k]:
            a = add(a, add(scale(rate_dot, u), scale(2.0 * rate, cross(w, u))))
        else:
            wd = add(wd, add(scale(rate_dot, u), scale(rate, cross(w, u))))
            w = add(w, scale(rate, u))
        store(omega[b], w)
        store(omega_dot[b], wd)
        store(accel[b], a)
        h = vec(inertia.first_moment[b])
        I_b = inertia.inertia_origin[b]
        store(force[k], add(add(scale(inertia.mass[b], a), cross(wd, h)), cross(w, cross(w, h))))
        store(moment[k], add(add(rotate(I_b, wd), cross(w, rotate(I_b, w))), cross(h, a)))
    for i in range(tau.shape[0]):
        tau[i] = armature[i] * qdd[i]
    for k in range(m - 1, -1, -1):
        if k + 1 < m:  # add what the next body passes back: its totals, in this body's axes
            child = A[k + 1]
            passed = rotate(child, vec(force[k + 1]))
            store(force[k], add(vec(force[k]), passed))
            store(moment[k], add(add(vec(moment[k]), rotate(child, vec(moment[k + 1]))),
                                 cross(position(child), passed)))
        carried = force[k] if chain.prismatic[k] else moment[k]
        tau[chain.q_index[k]] += chain.multiplier[k] * dot(chain.axes[k], carried)


@kernel
def rnea_batch(model, buffer, q, qd, qdd, gravity, armature, tau):
    """Set tau (..., n) ← :func:`rnea` at (q, qd, qdd), each (n,) or each (N, n).

    Return False, computing nothing, if an entry of q, qd or qdd is not finite.
    """
    chain, inertia, _, work, Q, finite = start(model, buffer, q)
    n = Q.shape[1]
    QD, QDD = states_of(qd, n), states_of(qdd, n)
    if not (finite and all_finite(QD) and all_finite(QDD)):
        return False
    TAU = states_of(tau, n)
    for i in range(Q.shape[0]):
        rnea(chain, inertia, Q[i], QD[i], QDD[i], gravity, armature, work, TAU[i])
    return True


@inline
def gravity_from_poses(chain, inertia, T, gravity, tau):
    """Set tau (n,) ← g(q) for gravity (3,) [m/s²] from the body poses T (m+1, 4, 4) at q."""
    tau[:] = 0.0
    total_mass, total_moment = 0.0, (0.0, 0.0, 0.0)
    for k in range(chain.origins.shape[0] - 1, -1, -1):
        b = k + 1
        mass_b = inertia.mass[b]
        total_mass += mass_b
        total_moment = add(total_moment, add(rotate(T[b], inertia.first_moment[b]),
                                             scale(mass_b, position(T[b]))))
        z = rotate(T[b], chain.axes[k])
        if chain.prismatic[k]:
            torque = -dot(z, scale(total_mass, gravity))
        else:
            lever = sub(total_moment, scale(total_mass, position(T[b])))
            torque = -dot(z, cross(lever, gravity))
        tau[chain.q_index[k]] += chain.multiplier[k] * torque


@kernel
def gravity_torques_batch(model, buffer, q, gravity, tau):
    """Set tau (..., n) ← g(q) at q (n,) or each state of q (N, n) (:func:`gravity_from_poses`).

    Return False, computing nothing, if an entry of q is not finite.
    """
    chain, inertia, _, work, Q, finite = start(model, buffer, q)
    if not finite:
        return False
    TAU = states_of(tau, Q.shape[1])
    for i in range(Q.shape[0]):
        forward_kinematics(chain, Q[i], work.T)
        gravity_from_poses(chain, inertia, work.T, gravity, TAU[i])
    return True
