"""Mass matrix (composite rigid body algorithm), Coriolis matrix, and the split dynamics.

All spatial quantities here are in base axes at the base origin, where the composite inertia
of several bodies is a plain sum. Body b at pose T_b = [R p; 0 1] with mass m, first moment
h = R h' and inertia I_p = R I' Rᵀ about its own origin (h', I' from the model, in its axes)
has first moment and inertia about the base origin (parallel axis, first moment form)

    c0 = h + m p,   I0 = I_p + (m |p|² + 2 p·h) 1 - m p pᵀ - h pᵀ - p hᵀ

and spatial inertia [[m 1, -[c0]x], [[c0]x, I0]]: momentum [m v - c0 × ω; I0 ω + c0 × v]
for V = [v; ω], v the velocity of the base origin as a point of the body. Joint screws
(motion per unit rate): revolute S = [o × z; z], prismatic [z; 0], z = R u the axis and o the
joint's origin in base axes.

Mass matrix: with Ic_j the sum over the bodies joint j carries (j+1..m), for i <= j

    D_ij = D_ji = S_iᵀ (Ic_j S_j)        (+ armature on the diagonal)

(Ic_j S_j is the momentum of joint j's load at unit rate; ½ q̇ᵀ D q̇ the kinetic energy).

Coriolis matrix (Christoffel-consistent, h = C q̇; Echeandia & Wensing, 2021): body
velocities V_b = Σ_(k<b) S_k q̇_k, joint screw rates Ṡ_k = V_(k+1) × S_k and per body
B_b = ½ ((V_b×*) I_b - I_b (V_b×) + (I_b V_b)×̄), with (V×) = [[[ω]x, [v]x], [0, [ω]x]],
(V×*) = -(V×)ᵀ and (F×̄) = [[0, -[f]x], [-[f]x, -[n]x]] for F = [f; n]. With Ic_k, Bc_k the
sums over the bodies joint k carries:

    C_ij = S_iᵀ (Ic_k Ṡ_j + Bc_k S_j),  k = max(i, j)

(C = Σ_b J_bᵀ (I_b J̇_b + B_b J_b)). Mimic joints: matrices over the moving joints go to the
variables as Sᵀ M S, S the selection (entries [q_index[i], q_index[j]] += multiplier[i]·
multiplier[j]·M_ij). Structures and work space: :mod:`.common`.
"""

from .common import (add, batch_of, cross, dot, inline, kernel, model_of, position, rotate,
                     scale, start, store, sub, workspace_of)
from .kinematics import forward_kinematics, jacobian
from .rnea import gravity_from_poses, rnea


@inline
def _put_skew(out, row, col, v, sign):
    """Set out[row:row+3, col:col+3] ← sign·[v]x, the cross-product matrix: [v]x u = v × u."""
    x, y, z = sign * v[0], sign * v[1], sign * v[2]
    out[row, col], out[row, col + 1], out[row, col + 2] = 0.0, -z, y
    out[row + 1, col], out[row + 1, col + 1], out[row + 1, col + 2] = z, 0.0, -x
    out[row + 2, col], out[row + 2, col + 1], out[row + 2, col + 2] = -y, x, 0.0


@inline
def _inertia_in_base(T, mass, h_body, I_body, moment, inertia):
    """Set moment (3,), inertia (3, 3) ← c0 and I0 of a body at pose T (module docstring)."""
    p = position(T)
    h = rotate(T, h_body)
    store(moment, add(h, scale(mass, p)))
    # I_p = R I' Rᵀ entry by entry: I_p[i, j] = r_j · (I' r_i), r_i row i of R (I' symmetric)
    rows = ((T[0, 0], T[0, 1], T[0, 2]), (T[1, 0], T[1, 1], T[1, 2]), (T[2, 0], T[2, 1], T[2, 2]))
    spread = (rotate(I_body, rows[0]), rotate(I_body, rows[1]), rotate(I_body, rows[2]))
    diagonal = mass * dot(p, p) + 2.0 * dot(p, h)
    for i in range(3):
        for j in range(i, 3):
            inertia[i, j] = inertia[j, i] = (dot(rows[j], spread[i]) - mass * p[i] * p[j]
                                             - h[i] * p[j] - p[i] * h[j])
        inertia[i, i] += diagonal


@inline
def _joint_screw(T_child, axis, prismatic, S):
    """Set S (6,) ← the joint's motion per unit rate in base axes at the base origin."""
    z = rotate(T_child, axis)
    if prismatic:
        linear, angular = z, (0.0, 0.0, 0.0)
    else:
        linear, angular = cross(position(T_child), z), z
    for i in range(3):
        S[i] = linear[i]
        S[3 + i] = angular[i]


@inline
def _bodies_in_base(chain, inertia, T, work):
    """Fill work.S (joint screws) and work.body_mass, body_moment, body_inertia from poses T.

    Index k for body k+1: mass, first moment and inertia about the base origin.
    """
    for k in range(chain.origins.shape[0]):
        b = k + 1
        _joint_screw(T[b], chain.axes[k], chain.prismatic[k], work.S[k])
        work.body_mass[k] = inertia.mass[b]
        _inertia_in_base(T[b], inertia.mass[b], inertia.first_moment[b],
                         inertia.inertia_origin[b], work.body_moment[k], work.body_inertia[k])


@inline
def _momentum(mass, moment, inertia, V):
    """Return the momentum (linear, angular) of a body (or composite) with spatial velocity V."""
    v, w = (V[0], V[1], V[2]), (V[3], V[4], V[5])
    spin = (dot(inertia[0], w), dot(inertia[1], w), dot(inertia[2], w))
    return sub(scale(mass, v), cross(moment, w)), add(spin, cross(moment, v))


@inline
def _spatial_inertia_matrix(mass, moment, inertia, out):
    """Set out (6, 6) ← [[m 1, -[c0]x], [[c0]x, I0]], the matrix form of :func:`_momentum`."""
    for i in range(3):
        for j in range(3):
            out[i, j] = 0.0
            out[3 + i, 3 + j] = inertia[i, j]
        out[i, i] = mass
    _put_skew(out, 3, 0, moment, 1.0)
    _put_skew(out, 0, 3, moment, -1.0)


@inline
def _suffix_sums(x):
    """Set x[k] ← Σ_(j>=k) x[j] along the first axis, in place: what joint k carries."""
    rows = x.reshape(x.shape[0], -1)
    for k in range(rows.shape[0] - 2, -1, -1):
        for i in range(rows.shape[1]):
            rows[k, i] += rows[k + 1, i]


@inline
def _apply6(M, v, out):
    """Set out (6,) ← M (6, 6) v (6,)."""
    for i in range(6):
        total = 0.0
        for j in range(6):
            total += M[i, j] * v[j]
        out[i] = total


@inline
def mass_matrix_from_poses(chain, inertia, T, armature, work, D):
    """Set D (n, n) ← D(q) + diag(armature) from the body poses T (m+1, 4, 4) at q."""
    _bodies_in_base(chain, inertia, T, work)
    S = work.S
    n = D.shape[0]
    for i in range(n):
        for j in range(n):
            D[i, j] = 0.0
        D[i, i] = armature[i]
    zero = (0.0, 0.0, 0.0)
    composite_mass, composite_moment, composite_inertia = 0.0, zero, (zero, zero, zero)
    for j in range(chain.origins.shape[0] - 1, -1, -1):
        composite_mass += work.body_mass[j]
        composite_moment = add(composite_moment, work.body_moment[j])
        body_inertia = work.body_inertia[j]
        composite_inertia = (add(composite_inertia[0], body_inertia[0]),
                             add(composite_inertia[1], body_inertia[1]),
                             add(composite_inertia[2], body_inertia[2]))
        linear, angular = _momentum(composite_mass, composite_moment, composite_inertia, S[j])
        for i in range(j + 1):
            D_ij = (dot((S[i, 0], S[i, 1], S[i, 2]), linear)
                    + dot((S[i, 3], S[i, 4], S[i, 5]), angular))
            # into the variables, D = Sᵀ D_moving S: mimic joints add to their masters' entries.
            # Entries [a, b] and [b, a] get the same terms in the same order: D stays symmetric.
            a, b = chain.q_index[i], chain.q_index[j]
            D_ij *= chain.multiplier[i] * chain.multiplier[j]
            D[a, b] += D_ij
            if i != j:
                D[b, a] += D_ij


@kernel
def mass_matrix_batch(model, buffer, q, armature, D):
    """Set D (..., n, n) ← D(q) + diag(armature) at q (n,) or each state of q (N, n).

    Return False, computing nothing, if an entry of q is not finite.
    """
    chain, inertia, _, work, Q, finite = start(model, buffer, q)
    if not finite:
        return False
    out = batch_of(D, D.shape[-2:])
    for i in range(Q.shape[0]):
        forward_kinematics(chain, Q[i], work.T)
        mass_matrix_from_poses(chain, inertia, work.T, armature, work, out[i])
    return True


@kernel
def dynamics_terms_batch(model, buffer, Q, QD, QDD, gravity, armature, W, frame, axes,
                         D, inertial, velocity, gravity_tau, external, total):
    """Set the split inverse dynamics at each state (Q, QD, QDD) (N, n).

    From one forward kinematics: D (N, n, n) ← D(q) + diag(armature), inertial ← D q̈,
    velocity ← h(q, q̇) (RNEA at q̈ = 0 without gravity), gravity_tau ← g(q), external ← Jᵀ F
    with F = W[i] (6,) and J the Jacobian of the origin of frame ``frame``, rows in the axes
    of frame ``axes``; total ← their sum.
    """
    chain, inertia, frames, n = model_of(model)
    work = workspace_of(buffer, chain.origins.shape[0], n)
    T, zeros, J = work.T, work.zeros, work.J
    for i in range(Q.shape[0]):
        forward_kinematics(chain, Q[i], T)
        mass_matrix_from_poses(chain, inertia, T, armature, work, D[i])
        for r in range(n):
            torque = 0.0
            for c in range(n):
                torque += D[i, r, c] * QDD[i, c]
            inertial[i, r] = torque
        rnea(chain, inertia, Q[i], QD[i], zeros, zeros, armature, work, velocity[i])
        gravity_from_poses(chain, inertia, T, gravity, gravity_tau[i])
        jacobian(chain, frames, T, frame, zeros, axes, work.R, J)
        for c in range(n):
            torque = 0.0
            for r in range(6):
                torque += J[r, c] * W[i, r]
            external[i, c] = torque
            total[i, c] = inertial[i, c] + velocity[i, c] + gravity_tau[i, c] + torque


@inline
def _motion_cross_matrix(V, out):
    """Set out (6, 6) ← (V×) = [[[ω]x, [v]x], [0, [ω]x]], V = [v; ω]: (V×) X = V × X."""
    out[:, :] = 0.0
    linear, angular = (V[0], V[1], V[2]), (V[3], V[4], V[5])
    _put_skew(out, 0, 0, angular, 1.0)
    _put_skew(out, 0, 3, linear, 1.0)
    _put_skew(out, 3, 3, angular, 1.0)


@inline
def _force_bar_matrix(F, out):
    """Set out (6, 6) ← (F×̄) for a force F = [f; n]: (F×̄) X = X ×* F."""
    out[:, :] = 0.0
    force, torque = (F[0], F[1], F[2]), (F[3], F[4], F[5])
    _put_skew(out, 0, 3, force, -1.0)
    _put_skew(out, 3, 0, force, -1.0)
    _put_skew(out, 3, 3, torque, -1.0)


@inline
def _matrix_to_variables(chain, moving, out):
    """Set out (n, n) ← Sᵀ moving S over the moving joints: mimic joints add to masters."""
    out[:, :] = 0.0
    m = moving.shape[0]
    for i in range(m):
        for j in range(m):
            out[chain.q_index[i], chain.q_index[j]] += (chain.multiplier[i] * chain.multiplier[j]
                                                        * moving[i, j])


@inline
def coriolis_matrix(chain, inertia, q, qd, work, C):
    """Set C (n, n) ← the Christoffel-consistent Coriolis matrix at (q, q̇) (module docstring).

    Work space: work.T, S, body_*, spatial, twist, S_dot, B, cross, vector, moving.
    """
    forward_kinematics(chain, q, work.T)
    _bodies_in_base(chain, inertia, work.T, work)
    S, spatial, velocity, S_dot, B = work.S, work.spatial, work.twist, work.S_dot, work.B
    cross_matrix, momentum, vector = work.cross, work.vector[:6], work.vector[6:]
    m = chain.origins.shape[0]
    for k in range(m):
        _spatial_inertia_matrix(work.body_mass[k], work.body_moment[k], work.body_inertia[k],
                                spatial[k])
        rate = qd[chain.q_index[k]] * chain.multiplier[k]
        for r in range(6):
            velocity[k, r] = (velocity[k - 1, r] if k > 0 else 0.0) + S[k, r] * rate
        _motion_cross_matrix(velocity[k], cross_matrix)
        _apply6(cross_matrix, S[k], S_dot[k])  # Ṡ_k = V_(k+1) × S_k
        # B_b = ½ (-(V×)ᵀ I - I (V×) + (I V)×̄), b = k+1
        _apply6(spatial[k], velocity[k], momentum)
        _force_bar_matrix(momentum, B[k])
        for i in range(6):
            for j in range(6):
                total = 0.0
                for r in range(6):
                    total -= (cross_matrix[r, i] * spatial[k, r, j]
                              + spatial[k, i, r] * cross_matrix[r, j])
                B[k, i, j] = 0.5 * (total + B[k, i, j])
    _suffix_sums(spatial)
    _suffix_sums(B)
    for i in range(m):
        for j in range(m):
            k = max(i, j)
            _apply6(spatial[k], S_dot[j], momentum)
            _apply6(B[k], S[j], vector)
            total = 0.0
            for r in range(6):
                total += S[i, r] * (momentum[r] + vector[r])
            work.moving[i, j] = total
    _matrix_to_variables(chain, work.moving, C)


@kernel
def coriolis_matrix_batch(model, buffer, Q, QD, C):
    """Set C (N, n, n) ← :func:`coriolis_matrix` at each state (Q, QD) (N, n)."""
    chain, inertia, _, n = model_of(model)
    work = workspace_of(buffer, chain.origins.shape[0], n)
    for i in range(Q.shape[0]):
        coriolis_matrix(chain, inertia, Q[i], QD[i], work, C[i])
