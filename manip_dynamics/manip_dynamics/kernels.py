"""Compiled kernels: the per-state algorithms of kinematics and dynamics, written once.

Each algorithm is one function over ONE state, in plain scalar loops the way a textbook
writes it, compiled by numba. A batch of N states runs that same function in a loop over N
inside compiled code (the small ``*_batch`` drivers below), so (n,) and (N, n) share one
implementation. ``@njit(cache=True)``: the machine code is cached on disk (in __pycache__
next to this file, or numba's user cache directory where that is read-only), so only the
first process after a change of this file pays the compile time (a few seconds a kernel).
Where neither is writable the kernels are compiled without a cache, in every process.

Speed notes (the figures are on a 7-joint arm). Helpers, and the one-state functions that
other kernels call, are inlined where they are used (``inline="always"``): a call from one
compiled function to another that passes array views costs tens of ns, which made the
kernels four times slower. Inside a function, values read from an array that is written
later are read into locals first, since the compiler must assume the write may change
them. And no slice copies between arrays (``A[:, :] = B``): explicit loops are faster.

Nothing here checks its arguments: :mod:`.kinematics` and :mod:`.dynamics` validate them
with :mod:`.checks` and pass C-contiguous float64 arrays (int and bool for the indices and
masks); no numba type leaves this module.

The chain is given by the constant arrays of its :class:`~.model.Model`, m = n_moving:

* origins (m, 4, 4): the frame of joint k in body k (its parent); at q = 0 body k+1 is
  that joint frame;
* axes (m, 3): the unit axis u_k of joint k in the joint (= child body k+1) frame;
* prismatic (m,): True where joint k slides along u_k, False where it turns about u_k;
* q_index, multiplier, offset (m,): moving joint k is at q[q_index[k]]·multiplier[k] +
  offset[k] (mimic joints; 1 and 0 for the others), its rate is q̇[q_index[k]]·multiplier[k]
  and its torque τ_k adds multiplier[k]·τ_k to τ[q_index[k]];
* mass (m+1,), first_moment (m+1, 3) = mass·centre of mass, inertia_origin (m+1, 3, 3):
  body b's inertia about its own origin, in its own axes (body 0, the base, never moves).

Numbering: joint k (0-based) moves body k+1; body 0 is base_link. 3-vectors are tuples
(cheap, no allocation) or rows of (m, 3) arrays; spatial 6-vectors are [linear; angular],
like the library's Jacobian rows. Units: rad, m, s, kg, N, N·m.
"""

import math
import warnings

import numpy as np
from numba import njit


def _cache_probe():
    """Compiled only to ask numba whether this file's machine code can be cached on disk."""


try:
    njit(cache=True)(_cache_probe)
    _CACHE = True
except RuntimeError:  # numba found no writable cache directory: it raises at decoration
    _CACHE = False
    warnings.warn("manip_dynamics.kernels: numba has no writable cache directory (read-only "
                  "install and no writable user cache); the kernels are compiled in every "
                  "process, several seconds at the first calls. Set NUMBA_CACHE_DIR to a "
                  "writable directory to cache them.", RuntimeWarning, stacklevel=2)

# --- 3-vectors (tuples or array rows in, tuples out) -----------------------------------------


@njit(cache=_CACHE, inline="always")
def _vec(a):
    """Return the 3-vector a (an array row or a tuple) as a tuple."""
    return (a[0], a[1], a[2])


@njit(cache=_CACHE, inline="always")
def _store(out, a):
    """Write the 3-vector a into the array row out."""
    out[0] = a[0]
    out[1] = a[1]
    out[2] = a[2]


@njit(cache=_CACHE, inline="always")
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(cache=_CACHE, inline="always")
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=_CACHE, inline="always")
def _scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@njit(cache=_CACHE, inline="always")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=_CACHE, inline="always")
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=_CACHE, inline="always")
def _rotate(T, v):
    """Return R v, R the upper-left 3x3 of T (a rotation or a 4x4 pose)."""
    return (T[0, 0] * v[0] + T[0, 1] * v[1] + T[0, 2] * v[2],
            T[1, 0] * v[0] + T[1, 1] * v[1] + T[1, 2] * v[2],
            T[2, 0] * v[0] + T[2, 1] * v[1] + T[2, 2] * v[2])


@njit(cache=_CACHE, inline="always")
def _rotate_back(T, v):
    """Return Rᵀ v, R the upper-left 3x3 of T: a base-axes vector seen in T's axes."""
    return (T[0, 0] * v[0] + T[1, 0] * v[1] + T[2, 0] * v[2],
            T[0, 1] * v[0] + T[1, 1] * v[1] + T[2, 1] * v[2],
            T[0, 2] * v[0] + T[1, 2] * v[1] + T[2, 2] * v[2])


@njit(cache=_CACHE, inline="always")
def _position(T):
    """Return the position column p of a 4x4 pose T."""
    return (T[0, 3], T[1, 3], T[2, 3])


# --- joint motion and forward kinematics -----------------------------------------------------


@njit(cache=_CACHE, inline="always")
def _joint_position(q, k, q_index, multiplier, offset):
    """Return the position of moving joint k (mimic joints follow their master)."""
    return q[q_index[k]] * multiplier[k] + offset[k]


@njit(cache=_CACHE, inline="always")
def _compose(a, b, out):
    """Set out = a · b for 4x4 rigid transforms (out is neither a nor b).

    b is read into locals first: the compiler cannot know that writing ``out`` leaves b
    unchanged, and would otherwise read b again after every write (several times slower).
    """
    b00, b01, b02, b03 = b[0, 0], b[0, 1], b[0, 2], b[0, 3]
    b10, b11, b12, b13 = b[1, 0], b[1, 1], b[1, 2], b[1, 3]
    b20, b21, b22, b23 = b[2, 0], b[2, 1], b[2, 2], b[2, 3]
    for i in range(3):
        a0, a1, a2, a3 = a[i, 0], a[i, 1], a[i, 2], a[i, 3]
        out[i, 0] = a0 * b00 + a1 * b10 + a2 * b20
        out[i, 1] = a0 * b01 + a1 * b11 + a2 * b21
        out[i, 2] = a0 * b02 + a1 * b12 + a2 * b22
        out[i, 3] = a0 * b03 + a1 * b13 + a2 * b23 + a3
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(cache=_CACHE, inline="always")
def _move_by_joint(T, axis, prismatic, position):
    """Set T ← T · Motion(axis, position), in place, for a 4x4 pose T of the joint frame.

    Revolute: Motion = Rot(u, q) = c·1 + s·[u]x + (1 - c)·u uᵀ (Rodrigues, c = cos q,
    s = sin q), so the rotation columns mix and the position stays. Prismatic: Motion =
    Trans(u q), so the position moves by R·u·q and the rotation stays.
    """
    ux, uy, uz = axis[0], axis[1], axis[2]
    if prismatic:
        for i in range(3):
            T[i, 3] += (T[i, 0] * ux + T[i, 1] * uy + T[i, 2] * uz) * position
        return
    c, s = math.cos(position), math.sin(position)
    v = 1.0 - c
    r00, r01, r02 = c + v * ux * ux, v * ux * uy - s * uz, v * ux * uz + s * uy
    r10, r11, r12 = v * ux * uy + s * uz, c + v * uy * uy, v * uy * uz - s * ux
    r20, r21, r22 = v * ux * uz - s * uy, v * uy * uz + s * ux, c + v * uz * uz
    for i in range(3):
        t0, t1, t2 = T[i, 0], T[i, 1], T[i, 2]
        T[i, 0] = t0 * r00 + t1 * r10 + t2 * r20
        T[i, 1] = t0 * r01 + t1 * r11 + t2 * r21
        T[i, 2] = t0 * r02 + t1 * r12 + t2 * r22


@njit(cache=_CACHE, inline="always")
def joint_transform(origins, axes, prismatic, q_index, multiplier, offset, q, k, A):
    """Set A (4, 4) ← A_(k+1)(q): body k+1 in body k, the joint origin moved by joint k."""
    origin = origins[k]
    for i in range(4):
        for j in range(4):
            A[i, j] = origin[i, j]
    _move_by_joint(A, axes[k], prismatic[k], _joint_position(q, k, q_index, multiplier, offset))


@njit(cache=_CACHE, inline="always")
def forward_kinematics(origins, axes, prismatic, q_index, multiplier, offset, q, T):
    """Set T (m+1, 4, 4) ← the pose of every body in base_link at q (n,).

    T_0 = 1 and T_(k+1) = T_k · O_k · Motion_k(q): the notes' T6 = A1·A2…A6.
    """
    T[0, :, :] = 0.0
    for i in range(4):
        T[0, i, i] = 1.0
    for k in range(origins.shape[0]):
        _compose(T[k], origins[k], T[k + 1])
        _move_by_joint(T[k + 1], axes[k], prismatic[k],
                       _joint_position(q, k, q_index, multiplier, offset))


@njit(cache=_CACHE)
def forward_kinematics_batch(origins, axes, prismatic, q_index, multiplier, offset, Q, T):
    """Set T (N, m+1, 4, 4) ← :func:`forward_kinematics` of each state of Q (N, n)."""
    for i in range(Q.shape[0]):
        forward_kinematics(origins, axes, prismatic, q_index, multiplier, offset, Q[i], T[i])


@njit(cache=_CACHE)
def joint_transforms_batch(origins, axes, prismatic, q_index, multiplier, offset, Q, A):
    """Set A (N, m, 4, 4) ← every joint transform A_(k+1) (body k+1 in body k) at each state."""
    for i in range(Q.shape[0]):
        for k in range(origins.shape[0]):
            joint_transform(origins, axes, prismatic, q_index, multiplier, offset, Q[i], k,
                            A[i, k])


# --- differential motion between frames (Paul): see differential.py -------------------------


@njit(cache=_CACHE)
def relative_pose_batch(A, B, out):
    """Set out (N, 4, 4) ← A⁻¹ B for rigid transforms A, B (N, 4, 4): B seen from A.

    A⁻¹ = [Rᵀ, -Rᵀp; 0 1] (the notes' [n o a; -p·n -p·o -p·a] rows), so A⁻¹ B =
    [R_aᵀ R_b, R_aᵀ (p_b - p_a); 0 1].
    """
    for i in range(A.shape[0]):
        a, b, o = A[i], B[i], out[i]
        for r in range(3):
            for c in range(4):
                total = 0.0
                for k in range(3):
                    total += a[k, r] * (b[k, c] - a[k, 3] if c == 3 else b[k, c])
                o[r, c] = total
        o[3, 0], o[3, 1], o[3, 2], o[3, 3] = 0.0, 0.0, 0.0, 1.0


@njit(cache=_CACHE)
def motion_transform_batch(T, M):
    """Set M (N, 6, 6) ← [[Rᵀ, -Rᵀ [p]x], [0, Rᵀ]] of each T = [R p; 0 1] (N, 4, 4).

    ᵀD = M D: row i of the upper right block is (p × column i of R)ᵀ, the notes'
    ᵀdx = n·(δ × p + d) with (δ × p)·n = δ·(p × n).
    """
    for i in range(T.shape[0]):
        t, m = T[i], M[i]
        p = _position(t)
        for r in range(6):
            for c in range(6):
                m[r, c] = 0.0
        for r in range(3):
            column = (t[0, r], t[1, r], t[2, r])
            p_cross = _cross(p, column)
            for c in range(3):
                m[r, c] = column[c]
                m[3 + r, 3 + c] = column[c]
                m[r, 3 + c] = p_cross[c]


@njit(cache=_CACHE)
def transform_motion_batch(T, D, M, out):
    """Set M (N, 6, 6) ← :func:`motion_transform_batch` of T and out (N, 6) ← M D (N, 6)."""
    motion_transform_batch(T, M)
    for i in range(T.shape[0]):
        for r in range(6):
            total = 0.0
            for c in range(6):
                total += M[i, r, c] * D[i, c]
            out[i, r] = total


@njit(cache=_CACHE)
def delta_matrix_batch(D, Delta):
    """Set Delta (N, 4, 4) ← the differential transformation of each D = [d; δ] (N, 6).

    Δ = [[0, -δz, δy, dx], [δz, 0, -δx, dy], [-δy, δx, 0, dz], [0, 0, 0, 0]].
    """
    for i in range(D.shape[0]):
        dx, dy, dz, rx, ry, rz = D[i, 0], D[i, 1], D[i, 2], D[i, 3], D[i, 4], D[i, 5]
        x = Delta[i]
        x[0, 0], x[0, 1], x[0, 2], x[0, 3] = 0.0, -rz, ry, dx
        x[1, 0], x[1, 1], x[1, 2], x[1, 3] = rz, 0.0, -rx, dy
        x[2, 0], x[2, 1], x[2, 2], x[2, 3] = -ry, rx, 0.0, dz
        x[3, 0], x[3, 1], x[3, 2], x[3, 3] = 0.0, 0.0, 0.0, 0.0


# --- Jacobian and its time derivative --------------------------------------------------------


@njit(cache=_CACHE, inline="always")
def _reference_point(T, body, frame_offset, point):
    """Return the reference point in base_link: T_body · frame_offset · [point; 1]."""
    in_body = _add(_rotate(frame_offset, point), _position(frame_offset))
    return _add(_rotate(T[body], in_body), _position(T[body]))


@njit(cache=_CACHE, inline="always")
def _axes_rotation(T, axes_body, axes_offset, R):
    """Set R (3, 3) ← the rotation in base_link of a frame at axes_offset on body axes_body."""
    for i in range(3):
        for j in range(3):
            R[i, j] = (T[axes_body, i, 0] * axes_offset[0, j] + T[axes_body, i, 1]
                       * axes_offset[1, j] + T[axes_body, i, 2] * axes_offset[2, j])


@njit(cache=_CACHE, inline="always")
def _rows_into_axes(R, J):
    """Set J (6, n) ← blockdiag(Rᵀ, Rᵀ) J: both row blocks from base axes into R's axes."""
    for c in range(J.shape[1]):
        linear = _rotate_back(R, (J[0, c], J[1, c], J[2, c]))
        angular = _rotate_back(R, (J[3, c], J[4, c], J[5, c]))
        for i in range(3):
            J[i, c] = linear[i]
            J[3 + i, c] = angular[i]


@njit(cache=_CACHE, inline="always")
def jacobian(T, axes, prismatic, q_index, multiplier, body, frame_offset, point,
             axes_body, axes_offset, R, J):
    """Set J (6, n) ← the Jacobian of a point on body ``body``, rows in the axes asked for.

    T (m+1, 4, 4): body poses (forward kinematics). The point is ``point`` (3,) in the
    frame at ``frame_offset`` (4, 4) on the body. Column k (joint k moves the point when
    k < body), with z_k = R_(k+1) u_k the axis and o_k the origin of joint k in base axes
    and p the point:

        revolute  [z_k × (p - o_k); z_k]        prismatic [z_k; 0]

    mimic joints add multiplier·column to their master's column. axes_body < 0: rows in
    base axes; else in the axes of the frame at axes_offset on body axes_body (R (3, 3) is
    work space): J ← blockdiag(Rᵀ, Rᵀ) J.
    """
    J[:, :] = 0.0
    p = _reference_point(T, body, frame_offset, point)
    for k in range(body):
        z = _rotate(T[k + 1], axes[k])
        if prismatic[k]:
            linear, angular = z, (0.0, 0.0, 0.0)
        else:
            linear, angular = _cross(z, _sub(p, _position(T[k + 1]))), z
        j, w = q_index[k], multiplier[k]
        for i in range(3):
            J[i, j] += w * linear[i]
            J[3 + i, j] += w * angular[i]
    if axes_body >= 0:
        _axes_rotation(T, axes_body, axes_offset, R)
        _rows_into_axes(R, J)


@njit(cache=_CACHE)
def jacobian_batch(origins, axes, prismatic, q_index, multiplier, offset, Q, body,
                   frame_offset, point, axes_body, axes_offset, J):
    """Set J (N, 6, n) ← :func:`jacobian` at each state of Q (N, n), with its kinematics."""
    T = np.empty((origins.shape[0] + 1, 4, 4))
    R = np.empty((3, 3))
    for i in range(Q.shape[0]):
        forward_kinematics(origins, axes, prismatic, q_index, multiplier, offset, Q[i], T)
        jacobian(T, axes, prismatic, q_index, multiplier, body, frame_offset, point,
                 axes_body, axes_offset, R, J[i])


@njit(cache=_CACHE)
def jacobian_batch_from_poses(T, axes, prismatic, q_index, multiplier, body, frame_offset,
                              point, axes_body, axes_offset, J):
    """Set J (N, 6, n) ← :func:`jacobian` at N states given by body poses T (N, m+1, 4, 4)."""
    R = np.empty((3, 3))
    for i in range(T.shape[0]):
        jacobian(T[i], axes, prismatic, q_index, multiplier, body, frame_offset, point,
                 axes_body, axes_offset, R, J[i])


@njit(cache=_CACHE)
def frame_batch(origins, axes, prismatic, q_index, multiplier, offset, Q, QD, body, frame_offset,
                point, axes_body, axes_offset, T, pose, J_base, J_axes, manipulability,
                condition, twist_base, twist_axes):
    """Set what a control loop needs of one frame at each state (Q, QD) (N, n).

    From one :func:`forward_kinematics`, for the frame at frame_offset on body ``body``:
    T (N, m+1, 4, 4) ← the body poses, pose (N, 4, 4) ← the frame's pose, J_base (N, 6, n)
    ← the :func:`jacobian` of ``point`` on it with rows in base axes, J_axes ← the same with
    rows in the axes of the frame at axes_offset on axes_body (base axes if < 0),
    manipulability, condition (N,) ← :func:`_measures` (the same for both Jacobians: they
    differ by a rotation), and twist_base, twist_axes (N, 6) ← J_base q̇ and J_axes q̇.
    """
    R = np.empty((3, 3))
    n = J_base.shape[2]
    for i in range(Q.shape[0]):
        forward_kinematics(origins, axes, prismatic, q_index, multiplier, offset, Q[i], T[i])
        _compose(T[i, body], frame_offset, pose[i])
        jacobian(T[i], axes, prismatic, q_index, multiplier, body, frame_offset, point, -1,
                 frame_offset, R, J_base[i])
        for r in range(6):
            for c in range(n):
                J_axes[i, r, c] = J_base[i, r, c]
        if axes_body >= 0:
            _axes_rotation(T[i], axes_body, axes_offset, R)
            _rows_into_axes(R, J_axes[i])
        manipulability[i], condition[i] = _measures(J_base[i])
        for r in range(6):
            base, other = 0.0, 0.0
            for c in range(n):
                base += J_base[i, r, c] * QD[i, c]
                other += J_axes[i, r, c] * QD[i, c]
            twist_base[i, r], twist_axes[i, r] = base, other


@njit(cache=_CACHE)
def _orthogonalize_rows(A, G):
    """Rotate the rows of A (k, L), k <= L, in pairs until they are orthogonal.

    The same rotations go to the rows of G (k, k) (start it at the identity: G A_0 = A).
    One-sided Jacobi (Hestenes; Demmel and Veselić): then A = Σ Vᵀ with the row norms the
    singular values σ of A_0 and Vᵀ's rows orthonormal, and A_0 = Gᵀ A. It keeps small
    singular values to high relative accuracy. Written here rather than calling LAPACK:
    for a 6 x n Jacobian LAPACK's gesdd cost three times as much (33 µs against 11 µs in
    a node process whose caches other work had emptied, which is how a node runs).
    """
    k, length = A.shape
    for _ in range(60):  # converges quadratically: ~6 sweeps for a 6 x 7 Jacobian
        rotated = False
        for i in range(k - 1):
            for j in range(i + 1, k):
                a, b, c = 0.0, 0.0, 0.0
                for t in range(length):
                    a += A[i, t] * A[i, t]
                    b += A[j, t] * A[j, t]
                    c += A[i, t] * A[j, t]
                if abs(c) <= 1e-15 * math.sqrt(a * b):
                    continue  # orthogonal to working precision (or a zero row)
                rotated = True
                zeta = (b - a) / (2.0 * c)
                tangent = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                cosine = 1.0 / math.sqrt(1.0 + tangent * tangent)
                sine = cosine * tangent
                for t in range(length):
                    x, y = A[i, t], A[j, t]
                    A[i, t] = cosine * x - sine * y
                    A[j, t] = sine * x + cosine * y
                for t in range(k):
                    x, y = G[i, t], G[j, t]
                    G[i, t] = cosine * x - sine * y
                    G[j, t] = sine * x + cosine * y
        if not rotated:
            return


@njit(cache=_CACHE, inline="always")
def _jacobi_svd(J):
    """Return (A, G, sigma, order) of :func:`_orthogonalize_rows` on J (m, n), or on Jᵀ.

    Jᵀ when m > n. sigma (k,): the row norms of A, k = min(m, n); order: their indices,
    descending.
    """
    m, n = J.shape
    k, length = min(m, n), max(m, n)
    A, G = np.empty((k, length)), np.zeros((k, k))
    for i in range(k):
        G[i, i] = 1.0
        for j in range(length):
            A[i, j] = J[i, j] if m <= n else J[j, i]
    _orthogonalize_rows(A, G)
    sigma = np.empty(k)
    for i in range(k):
        total = 0.0
        for t in range(length):
            total += A[i, t] * A[i, t]
        sigma[i] = math.sqrt(total)
    order = np.argsort(sigma)[::-1]
    return A, G, sigma, order


@njit(cache=_CACHE)
def singular_values(J, sigma):
    """Set sigma (k,) ← the singular values of J (m, n), descending, k = min(m, n)."""
    _, _, values, order = _jacobi_svd(J)
    for i in range(values.shape[0]):
        sigma[i] = values[order[i]]


@njit(cache=_CACHE)
def damped_least_squares(J, xdot, damping, qd, sigma):
    """Set qd (n,) ← Jᵀ (J Jᵀ + λ² 1)⁻¹ ẋ and sigma (k,) ← J's singular values, descending.

    With J = Σ σ_i u_i v_iᵀ: qd = Σ g_i (u_i · ẋ) v_i, g_i = σ_i / (σ_i² + λ²) written
    1 / (σ_i + λ (λ / σ_i)) (no 0/0 where σ² and λ² underflow), and g_i = 0 for σ_i = 0.
    λ = damping = 0: the Moore-Penrose pseudo-inverse, σ_i <= 1e-12 σ_max dropped.
    From :func:`_jacobi_svd`: for m <= n, u_i is row i of G and v_i = A_i / σ_i; for
    m > n (J's transpose was rotated), u_i = A_i / σ_i and v_i is row i of G.
    """
    m, n = J.shape
    A, G, values, order = _jacobi_svd(J)
    k = values.shape[0]
    for i in range(k):
        sigma[i] = values[order[i]]
    largest = sigma[0] if k else 0.0
    qd[:] = 0.0
    for i in range(k):
        s = values[i]
        if s <= 0.0:
            continue
        if damping > 0.0:
            gain = 1.0 / (s + damping * (damping / s))
        elif s > 1e-12 * max(largest, 1e-300):
            gain = 1.0 / s
        else:
            continue
        if m <= n:  # u_i = G_i (m,), v_i = A_i / σ_i (n,)
            projection = 0.0
            for t in range(m):
                projection += G[i, t] * xdot[t]
            for t in range(n):
                qd[t] += gain * projection * (A[i, t] / s)
        else:  # u_i = A_i / σ_i (m,), v_i = G_i (n,)
            projection = 0.0
            for t in range(m):
                projection += (A[i, t] / s) * xdot[t]
            for t in range(n):
                qd[t] += gain * projection * G[i, t]


@njit(cache=_CACHE, inline="always")
def _measures(J):
    """Return (manipulability, condition number) of J (m, n) from its singular values σ.

    Yoshikawa's manipulability Π σ, and σ_max / σ_min, inf where σ_min <= 1e-15 σ_max
    (J = 0 included) or J has no rows or columns (0 and inf then). NaN for both if J is
    not finite.
    """
    if J.shape[0] == 0 or J.shape[1] == 0:
        return 0.0, np.inf
    for r in range(J.shape[0]):
        for c in range(J.shape[1]):
            if not math.isfinite(J[r, c]):
                return np.nan, np.nan
    sigma = np.empty(min(J.shape[0], J.shape[1]))
    singular_values(J, sigma)
    product = 1.0
    for j in range(sigma.shape[0]):
        product *= sigma[j]
    largest, smallest = sigma[0], sigma[sigma.shape[0] - 1]
    return product, largest / smallest if smallest > 1e-15 * largest else np.inf


@njit(cache=_CACHE)
def jacobian_measures_batch(J, manipulability, condition):
    """Set manipulability (N,) and condition (N,) ← :func:`_measures` of each J (N, m, n)."""
    for i in range(J.shape[0]):
        manipulability[i], condition[i] = _measures(J[i])


@njit(cache=_CACHE, inline="always")
def body_velocities(T, axes, prismatic, q_index, multiplier, qd, omega, velocity):
    """Set omega, velocity (m+1, 3) ← angular velocity and origin velocity of every body.

    Base axes, at rates qd (n,), outward from the still base:
    ω_(k+1) = ω_k + z_k q̇_k (revolute), v_(k+1) = v_k + ω_k × (o_(k+1) - o_k) + z_k q̇_k
    (prismatic); o_k is body k's origin.
    """
    omega[0, :] = 0.0
    velocity[0, :] = 0.0
    for k in range(axes.shape[0]):
        rate = qd[q_index[k]] * multiplier[k]
        z = _rotate(T[k + 1], axes[k])
        w = _vec(omega[k])
        v = _add(_vec(velocity[k]), _cross(w, _sub(_position(T[k + 1]), _position(T[k]))))
        if prismatic[k]:
            v = _add(v, _scale(rate, z))
        else:
            w = _add(w, _scale(rate, z))
        _store(omega[k + 1], w)
        _store(velocity[k + 1], v)


@njit(cache=_CACHE)
def jacobian_derivative(T, axes, prismatic, q_index, multiplier, qd, body, frame_offset,
                        point, axes_body, axes_offset, omega, velocity, R, J, J_dot):
    """Set J_dot (6, n) ← dJ/dt along qd (n,) for :func:`jacobian` with the same arguments.

    J (6, n) is work space (it ends as the Jacobian in base axes); omega, velocity (m+1, 3)
    too. With ż_k = ω_(k+1) × z_k (the axis turns with its body) and ṗ, ȯ_k the
    velocities of the point and of joint k's origin, column k is

        revolute  [ż_k × (p - o_k) + z_k × (ṗ - ȯ_k); ż_k]      prismatic [ż_k; 0]

    Rows in another frame's axes (rotation R_a, angular velocity ω_a):
    d/dt (R_aᵀ J) = R_aᵀ (J̇ - [ω_a]x J), row block by row block.
    """
    body_velocities(T, axes, prismatic, q_index, multiplier, qd, omega, velocity)
    J[:, :] = 0.0
    J_dot[:, :] = 0.0
    p = _reference_point(T, body, frame_offset, point)
    # ṗ = v_body + ω_body × (p - o_body)
    p_dot = _add(_vec(velocity[body]), _cross(_vec(omega[body]), _sub(p, _position(T[body]))))
    for k in range(body):
        z = _rotate(T[k + 1], axes[k])
        z_dot = _cross(_vec(omega[k + 1]), z)
        if prismatic[k]:
            linear, angular = z, (0.0, 0.0, 0.0)
            linear_dot, angular_dot = z_dot, (0.0, 0.0, 0.0)
        else:
            arm = _sub(p, _position(T[k + 1]))
            linear, angular = _cross(z, arm), z
            linear_dot = _add(_cross(z_dot, arm), _cross(z, _sub(p_dot, _vec(velocity[k + 1]))))
            angular_dot = z_dot
        j, w = q_index[k], multiplier[k]
        for i in range(3):
            J[i, j] += w * linear[i]
            J[3 + i, j] += w * angular[i]
            J_dot[i, j] += w * linear_dot[i]
            J_dot[3 + i, j] += w * angular_dot[i]
    if axes_body >= 0:
        spin = _vec(omega[axes_body])
        for c in range(J.shape[1]):
            linear = _sub((J_dot[0, c], J_dot[1, c], J_dot[2, c]),
                          _cross(spin, (J[0, c], J[1, c], J[2, c])))
            angular = _sub((J_dot[3, c], J_dot[4, c], J_dot[5, c]),
                           _cross(spin, (J[3, c], J[4, c], J[5, c])))
            for i in range(3):
                J_dot[i, c] = linear[i]
                J_dot[3 + i, c] = angular[i]
        _axes_rotation(T, axes_body, axes_offset, R)
        _rows_into_axes(R, J_dot)


@njit(cache=_CACHE)
def jacobian_derivative_batch(T, axes, prismatic, q_index, multiplier, QD, body, frame_offset,
                              point, axes_body, axes_offset, J_dot):
    """Set J_dot (N, 6, n) ← :func:`jacobian_derivative` at poses T (N, m+1, 4, 4), rates QD."""
    m = axes.shape[0]
    omega, velocity = np.empty((m + 1, 3)), np.empty((m + 1, 3))
    R, J = np.empty((3, 3)), np.empty((6, QD.shape[1]))
    for i in range(T.shape[0]):
        jacobian_derivative(T[i], axes, prismatic, q_index, multiplier, QD[i], body,
                            frame_offset, point, axes_body, axes_offset, omega, velocity, R,
                            J, J_dot[i])


# --- inverse dynamics: recursive Newton-Euler --------------------------------------------------


@njit(cache=_CACHE)
def rnea(origins, axes, prismatic, q_index, multiplier, offset, mass, first_moment,
         inertia_origin, q, qd, qdd, gravity, armature, A, omega, omega_dot, accel, force,
         moment, tau):
    """Set tau (n,) ← τ = (D(q) + diag(armature)) q̈ + h(q, q̇) + g(q): RNEA in body frames.

    The recursive Newton-Euler algorithm of Luh, Walker and Paul. Every quantity of body b
    is in b's own axes: ω_b, ω̇_b, and a_b the acceleration of its origin. Work space:
    A (m, 4, 4) joint transforms, omega, omega_dot, accel (m+1, 3), force, moment (m, 3).
    Gravity (3,) [m/s²] is in base_link axes; a_0 = -gravity (accelerating the base upward
    is the same as gravity pulling the arm down).

    Outward, for joint k from body k to body k+1 = b, with A_b = [R p; 0 1], u = u_k:
        ω_b = Rᵀ ω_k (+ u q̇)                     (+ revolute only)
        ω̇_b = Rᵀ ω̇_k (+ u q̈ + Rᵀ ω_k × u q̇)
        a_b = Rᵀ (a_k + ω̇_k × p + ω_k × (ω_k × p)) (+ u q̈ + 2 ω_b × u q̇: prismatic only)
    and the force and moment (about b's origin) that body b needs, with m, h = m·c and I
    the inertia about its origin:
        f_b = m a_b + ω̇_b × h + ω_b × (ω_b × h)
        n_b = I ω̇_b + ω_b × (I ω_b) + h × a_b
    Inward, from the tip, joint k carries body b and everything beyond it:
        F_b = f_b + R_(b+1) F_(b+1),  N_b = n_b + R_(b+1) N_(b+1) + p_(b+1) × R_(b+1) F_(b+1)
        τ_k = u · N_b (revolute) or u · F_b (prismatic).
    """
    m = origins.shape[0]
    omega[0, :] = 0.0
    omega_dot[0, :] = 0.0
    _store(accel[0], _scale(-1.0, gravity))
    for k in range(m):
        b = k + 1
        joint_transform(origins, axes, prismatic, q_index, multiplier, offset, q, k, A[k])
        Ab, u = A[k], _vec(axes[k])
        rate, rate_dot = qd[q_index[k]] * multiplier[k], qdd[q_index[k]] * multiplier[k]
        p = _position(Ab)
        w_parent, wd_parent = _vec(omega[k]), _vec(omega_dot[k])
        w = _rotate_back(Ab, w_parent)
        wd = _rotate_back(Ab, wd_parent)
        a = _rotate_back(Ab, _add(_add(_vec(accel[k]), _cross(wd_parent, p)),
                                  _cross(w_parent, _cross(w_parent, p))))
        if prismatic[k]:
            a = _add(a, _add(_scale(rate_dot, u), _scale(2.0 * rate, _cross(w, u))))
        else:
            wd = _add(wd, _add(_scale(rate_dot, u), _scale(rate, _cross(w, u))))
            w = _add(w, _scale(rate, u))
        _store(omega[b], w)
        _store(omega_dot[b], wd)
        _store(accel[b], a)
        h = _vec(first_moment[b])
        inertia = inertia_origin[b]
        _store(force[k], _add(_add(_scale(mass[b], a), _cross(wd, h)), _cross(w, _cross(w, h))))
        _store(moment[k], _add(_add(_rotate(inertia, wd), _cross(w, _rotate(inertia, w))),
                               _cross(h, a)))
    for i in range(tau.shape[0]):
        tau[i] = armature[i] * qdd[i]
    for k in range(m - 1, -1, -1):
        if k + 1 < m:  # add what the next body passes back: its totals, in this body's axes
            child = A[k + 1]
            passed = _rotate(child, _vec(force[k + 1]))
            _store(force[k], _add(_vec(force[k]), passed))
            _store(moment[k], _add(_add(_vec(moment[k]), _rotate(child, _vec(moment[k + 1]))),
                                   _cross(_position(child), passed)))
        carried = force[k] if prismatic[k] else moment[k]
        tau[q_index[k]] += multiplier[k] * _dot(axes[k], carried)


@njit(cache=_CACHE)
def rnea_batch(origins, axes, prismatic, q_index, multiplier, offset, mass, first_moment,
               inertia_origin, Q, QD, QDD, gravity, armature, TAU):
    """Set TAU (N, n) ← :func:`rnea` at each state (Q, QD, QDD) (N, n)."""
    m = origins.shape[0]
    A = np.empty((m, 4, 4))
    omega, omega_dot, accel = np.empty((m + 1, 3)), np.empty((m + 1, 3)), np.empty((m + 1, 3))
    force, moment = np.empty((m, 3)), np.empty((m, 3))
    for i in range(Q.shape[0]):
        rnea(origins, axes, prismatic, q_index, multiplier, offset, mass, first_moment,
             inertia_origin, Q[i], QD[i], QDD[i], gravity, armature, A, omega, omega_dot,
             accel, force, moment, TAU[i])


@njit(cache=_CACHE)
def gravity_torques(origins, axes, prismatic, q_index, multiplier, offset, mass, first_moment,
                    q, gravity, T, tau):
    """Set tau (n,) ← g(q): the torques that hold the arm still against gravity (3,) [m/s²].

    Only masses and first moments count. In base axes, with h_b = R_b h_b' + m_b p_b the
    first moment of body b about the base origin (h_b' = m·c in b's axes, T_b = [R_b p_b]),
    and M_k, H_k the total mass and first moment of the bodies joint k carries (k+1..m):

        revolute  τ_k = -z_k · ((H_k - M_k o_k) × g)      prismatic τ_k = -z_k · (M_k g)

    (the moment of the weights about the joint's origin o_k, and their total force).
    T (m+1, 4, 4) is work space (forward kinematics).
    """
    forward_kinematics(origins, axes, prismatic, q_index, multiplier, offset, q, T)
    tau[:] = 0.0
    total_mass, total_moment = 0.0, (0.0, 0.0, 0.0)
    for k in range(origins.shape[0] - 1, -1, -1):
        b = k + 1
        total_mass += mass[b]
        total_moment = _add(total_moment, _add(_rotate(T[b], first_moment[b]),
                                               _scale(mass[b], _position(T[b]))))
        z = _rotate(T[b], axes[k])
        if prismatic[k]:
            torque = -_dot(z, _scale(total_mass, gravity))
        else:
            lever = _sub(total_moment, _scale(total_mass, _position(T[b])))
            torque = -_dot(z, _cross(lever, gravity))
        tau[q_index[k]] += multiplier[k] * torque


@njit(cache=_CACHE)
def gravity_torques_batch(origins, axes, prismatic, q_index, multiplier, offset, mass,
                          first_moment, Q, gravity, TAU):
    """Set TAU (N, n) ← :func:`gravity_torques` at each state of Q (N, n)."""
    T = np.empty((origins.shape[0] + 1, 4, 4))
    for i in range(Q.shape[0]):
        gravity_torques(origins, axes, prismatic, q_index, multiplier, offset, mass,
                        first_moment, Q[i], gravity, T, TAU[i])


# --- mass matrix and Coriolis matrix: spatial quantities in base axes ----------------------------


@njit(cache=_CACHE, inline="always")
def _put_skew(out, row, col, v, sign):
    """Set out[row:row+3, col:col+3] ← sign·[v]x, the cross-product matrix: [v]x u = v × u."""
    x, y, z = sign * v[0], sign * v[1], sign * v[2]
    out[row, col], out[row, col + 1], out[row, col + 2] = 0.0, -z, y
    out[row + 1, col], out[row + 1, col + 1], out[row + 1, col + 2] = z, 0.0, -x
    out[row + 2, col], out[row + 2, col + 1], out[row + 2, col + 2] = -y, x, 0.0


@njit(cache=_CACHE, inline="always")
def _inertia_in_base(T, mass, h_body, I_body, moment, inertia):
    """Set moment (3,), inertia (3, 3) ← a body's first moment and inertia about the BASE origin.

    Base axes, for the body at pose T = [R p; 0 1]. With h = R h' its first moment about its
    own origin and I_p = R I' Rᵀ its inertia about its origin (h', I' from the model, in
    its axes): c0 = h + m p and (parallel axis, first moment form)

        I0 = I_p + (m |p|² + 2 p·h) 1 - m p pᵀ - h pᵀ - p hᵀ.
    """
    p = _position(T)
    h = _rotate(T, h_body)
    _store(moment, _add(h, _scale(mass, p)))
    # I_p = R I' Rᵀ entry by entry: I_p[i, j] = r_j · (I' r_i), r_i row i of R (I' symmetric)
    rows = ((T[0, 0], T[0, 1], T[0, 2]), (T[1, 0], T[1, 1], T[1, 2]), (T[2, 0], T[2, 1], T[2, 2]))
    spread = (_rotate(I_body, rows[0]), _rotate(I_body, rows[1]), _rotate(I_body, rows[2]))
    diagonal = mass * _dot(p, p) + 2.0 * _dot(p, h)
    for i in range(3):
        for j in range(i, 3):
            inertia[i, j] = inertia[j, i] = (_dot(rows[j], spread[i]) - mass * p[i] * p[j]
                                             - h[i] * p[j] - p[i] * h[j])
        inertia[i, i] += diagonal


@njit(cache=_CACHE, inline="always")
def _joint_screw(T_child, axis, prismatic, S):
    """Set S (6,) ← joint motion per unit rate in base axes at the base origin.

    z = R u the axis and o the joint's origin (= the child body's origin) in base axes:
    revolute [o × z; z] (the base origin's velocity is ω × (0 - o)), prismatic [z; 0].
    """
    z = _rotate(T_child, axis)
    if prismatic:
        linear, angular = z, (0.0, 0.0, 0.0)
    else:
        linear, angular = _cross(_position(T_child), z), z
    for i in range(3):
        S[i] = linear[i]
        S[3 + i] = angular[i]


@njit(cache=_CACHE, inline="always")
def _bodies_in_base(origins, axes, prismatic, q_index, multiplier, offset, mass, first_moment,
                    inertia_origin, q, T, S, body_mass, body_moment, body_inertia):
    """Fill the base-axes quantities of the chain at q.

    T (m+1, 4, 4) the body poses, S (m, 6) the joint screws and, for bodies 1..m (index k
    for body k+1), body_mass (m,), body_moment (m, 3), body_inertia (m, 3, 3): mass, first
    moment and inertia about the base origin (:func:`_inertia_in_base`).
    """
    forward_kinematics(origins, axes, prismatic, q_index, multiplier, offset, q, T)
    for k in range(origins.shape[0]):
        _joint_screw(T[k + 1], axes[k], prismatic[k], S[k])
        body_mass[k] = mass[k + 1]
        _inertia_in_base(T[k + 1], mass[k + 1], first_moment[k + 1], inertia_origin[k + 1],
                         body_moment[k], body_inertia[k])


@njit(cache=_CACHE, inline="always")
def _momentum(mass, moment, inertia, V):
    """Return the momentum (linear, angular) of a rigid body (or a composite) moving with V.

    Spatial inertia: mass m, first moment c0 and inertia I0 (3 rows) about the base origin,
    base axes; V = [v; ω] (6,) the velocity of the base origin as a point of the body and
    its angular velocity. Momentum [m v - c0 × ω; I0 ω + c0 × v].
    """
    v, w = (V[0], V[1], V[2]), (V[3], V[4], V[5])
    spin = (_dot(inertia[0], w), _dot(inertia[1], w), _dot(inertia[2], w))
    return _sub(_scale(mass, v), _cross(moment, w)), _add(spin, _cross(moment, v))


@njit(cache=_CACHE, inline="always")
def _spatial_inertia_matrix(mass, moment, inertia, out):
    """Set out (6, 6) ← [[m 1, -[c0]x], [[c0]x, I0]], the matrix form of :func:`_momentum`."""
    for i in range(3):
        for j in range(3):
            out[i, j] = 0.0
            out[3 + i, 3 + j] = inertia[i, j]
        out[i, i] = mass
    _put_skew(out, 3, 0, moment, 1.0)
    _put_skew(out, 0, 3, moment, -1.0)


@njit(cache=_CACHE, inline="always")
def _suffix_sums(x):
    """Set x[k] ← Σ_(j>=k) x[j] along the first axis, in place: what joint k carries."""
    rows = x.reshape(x.shape[0], -1)
    for k in range(rows.shape[0] - 2, -1, -1):
        for i in range(rows.shape[1]):
            rows[k, i] += rows[k + 1, i]


@njit(cache=_CACHE, inline="always")
def _apply6(M, v, out):
    """Set out (6,) ← M (6, 6) v (6,)."""
    for i in range(6):
        total = 0.0
        for j in range(6):
            total += M[i, j] * v[j]
        out[i] = total


@njit(cache=_CACHE, inline="always")
def _matrix_to_variables(q_index, multiplier, moving, out):
    """Set out (n, n) ← Sᵀ moving S, S = selection: mimic joints add to their masters.

    Over the moving joints i, j: out[q_index[i], q_index[j]] += multiplier[i]·multiplier[j]·
    moving[i, j].
    """
    out[:, :] = 0.0
    m = moving.shape[0]
    for i in range(m):
        for j in range(m):
            out[q_index[i], q_index[j]] += multiplier[i] * multiplier[j] * moving[i, j]


@njit(cache=_CACHE, inline="always")
def mass_matrix(origins, axes, prismatic, q_index, multiplier, offset, mass, first_moment,
                inertia_origin, q, armature, T, S, body_mass, body_moment, body_inertia, D):
    """Set D (n, n) ← D(q) + diag(armature): composite rigid body algorithm, base axes.

    Every body's inertia is taken to base axes and the base origin, where the composite
    inertia Ic_j of bodies j+1..m (all that joint j carries) is a plain running sum from
    the tip: mass, first moment and inertia each summed. Then, for i <= j (every body that
    joint j moves, joint i moves too),

        D_ij = D_ji = S_iᵀ (Ic_j S_j)

    with S_k the joint screws in base axes and Ic_j S_j the momentum of joint j's load at
    unit rate (the kinetic energy ½ q̇ᵀ D q̇ of all bodies). Work space as in
    :func:`_bodies_in_base`.
    """
    _bodies_in_base(origins, axes, prismatic, q_index, multiplier, offset, mass, first_moment,
                    inertia_origin, q, T, S, body_mass, body_moment, body_inertia)
    n = D.shape[0]
    for i in range(n):
        for j in range(n):
            D[i, j] = 0.0
        D[i, i] = armature[i]
    zero = (0.0, 0.0, 0.0)
    composite_mass, composite_moment, composite_inertia = 0.0, zero, (zero, zero, zero)
    for j in range(origins.shape[0] - 1, -1, -1):
        composite_mass += body_mass[j]
        composite_moment = _add(composite_moment, body_moment[j])
        composite_inertia = (_add(composite_inertia[0], body_inertia[j, 0]),
                             _add(composite_inertia[1], body_inertia[j, 1]),
                             _add(composite_inertia[2], body_inertia[j, 2]))
        linear, angular = _momentum(composite_mass, composite_moment, composite_inertia, S[j])
        for i in range(j + 1):
            D_ij = (_dot((S[i, 0], S[i, 1], S[i, 2]), linear)
                    + _dot((S[i, 3], S[i, 4], S[i, 5]), angular))
            # into the variables, D = Sᵀ D_moving S: mimic joints add to their masters' entries.
            # Entries [a, b] and [b, a] get the same terms in the same order: D stays symmetric.
            a, b = q_index[i], q_index[j]
            D_ij *= multiplier[i] * multiplier[j]
            D[a, b] += D_ij
            if i != j:
                D[b, a] += D_ij


@njit(cache=_CACHE)
def mass_matrix_batch(origins, axes, prismatic, q_index, multiplier, offset, mass,
                      first_moment, inertia_origin, Q, armature, D):
    """Set D (N, n, n) ← :func:`mass_matrix` at each state of Q (N, n)."""
    m = origins.shape[0]
    T, S = np.empty((m + 1, 4, 4)), np.empty((m, 6))
    body_mass, body_moment, body_inertia = np.empty(m), np.empty((m, 3)), np.empty((m, 3, 3))
    for i in range(Q.shape[0]):
        mass_matrix(origins, axes, prismatic, q_index, multiplier, offset, mass, first_moment,
                    inertia_origin, Q[i], armature, T, S, body_mass, body_moment, body_inertia,
                    D[i])


@njit(cache=_CACHE)
def dynamics_terms_batch(origins, axes, prismatic, q_index, multiplier, offset, mass,
                         first_moment, inertia_origin, Q, QD, QDD, gravity, armature, W, body,
                         frame_offset, axes_body, axes_offset, D, inertial, velocity,
                         gravity_tau, external, total):
    """Set the split inverse dynamics at each state (Q, QD, QDD) (N, n).

    D (N, n, n) ← :func:`mass_matrix` (armature on the diagonal), inertial ← D q̈,
    velocity ← :func:`rnea` without gravity at q̈ = 0 (h(q, q̇)), gravity_tau ←
    :func:`gravity_torques`, external ← Jᵀ F with F = W[i] (6,) and J the :func:`jacobian`
    of the frame at frame_offset on ``body`` (origin), rows in the axes of the frame at
    axes_offset on axes_body (base axes if < 0); total ← their sum, :func:`rnea` with the
    wrench.
    """
    m, n = origins.shape[0], Q.shape[1]
    T, S, R = np.empty((m + 1, 4, 4)), np.empty((m, 6)), np.empty((3, 3))
    body_mass, body_moment, body_inertia = np.empty(m), np.empty((m, 3)), np.empty((m, 3, 3))
    A = np.empty((m, 4, 4))
    omega, omega_dot, accel = np.empty((m + 1, 3)), np.empty((m + 1, 3)), np.empty((m + 1, 3))
    force, moment = np.empty((m, 3)), np.empty((m, 3))
    no_gravity, at_rest, origin, J = np.zeros(3), np.zeros(n), np.zeros(3), np.empty((6, n))
    for i in range(Q.shape[0]):
        mass_matrix(origins, axes, prismatic, q_index, multiplier, offset, mass, first_moment,
                    inertia_origin, Q[i], armature, T, S, body_mass, body_moment, body_inertia,
                    D[i])
        for r in range(n):
            torque = 0.0
            for c in range(n):
                torque += D[i, r, c] * QDD[i, c]
            inertial[i, r] = torque
        rnea(origins, axes, prismatic, q_index, multiplier, offset, mass, first_moment,
             inertia_origin, Q[i], QD[i], at_rest, no_gravity, armature, A, omega, omega_dot,
             accel, force, moment, velocity[i])
        gravity_torques(origins, axes, prismatic, q_index, multiplier, offset, mass,
                        first_moment, Q[i], gravity, T, gravity_tau[i])
        jacobian(T, axes, prismatic, q_index, multiplier, body, frame_offset, origin,
                 axes_body, axes_offset, R, J)  # T: the poses gravity_torques left there
        for c in range(n):
            torque = 0.0
            for r in range(6):
                torque += J[r, c] * W[i, r]
            external[i, c] = torque
            total[i, c] = inertial[i, c] + velocity[i, c] + gravity_tau[i, c] + torque


@njit(cache=_CACHE, inline="always")
def _motion_cross_matrix(V, out):
    """Set out (6, 6) ← (V×) = [[[ω]x, [v]x], [0, [ω]x]], V = [v; ω]: (V×) X = V × X."""
    out[:, :] = 0.0
    linear, angular = (V[0], V[1], V[2]), (V[3], V[4], V[5])
    _put_skew(out, 0, 0, angular, 1.0)
    _put_skew(out, 0, 3, linear, 1.0)
    _put_skew(out, 3, 3, angular, 1.0)


@njit(cache=_CACHE, inline="always")
def _force_bar_matrix(F, out):
    """Set out (6, 6) ← (F×̄) = [[0, -[f]x], [-[f]x, -[n]x]] for a force F = [f; n].

    (F×̄) X = X ×* F = [ξ × f; ξ × n + x × f] for a motion X = [x; ξ].
    """
    out[:, :] = 0.0
    force, torque = (F[0], F[1], F[2]), (F[3], F[4], F[5])
    _put_skew(out, 0, 3, force, -1.0)
    _put_skew(out, 3, 0, force, -1.0)
    _put_skew(out, 3, 3, torque, -1.0)


@njit(cache=_CACHE)
def coriolis_matrix(origins, axes, prismatic, q_index, multiplier, offset, mass, first_moment,
                    inertia_origin, q, qd, T, S, body_mass, body_moment, body_inertia, inertia,
                    velocity, S_dot, B, cross, momentum, vector, moving, C):
    """Set C (n, n) ← the Christoffel-consistent Coriolis matrix, h = C q̇ (base axes).

    Body velocities V_b = Σ_(k<b) S_k q̇_k, joint screw rates Ṡ_k = V_(k+1) × S_k and per
    body B_b = ½ ((V_b×*) I_b - I_b (V_b×) + (I_b V_b)×̄), with (V×*) = -(V×)ᵀ. With Ic_k,
    Bc_k the sums over the bodies joint k carries (k+1..m):

        C_ij = S_iᵀ (Ic_k Ṡ_j + Bc_k S_j),  k = max(i, j)

    (C = Σ_b J_bᵀ (I_b J̇_b + B_b J_b); Echeandia & Wensing, 2021). Work space: T, S,
    body_mass, body_moment, body_inertia as in :func:`_bodies_in_base`, inertia (m, 6, 6),
    velocity, S_dot (m, 6), B (m, 6, 6), cross (6, 6), momentum, vector (6,), moving (m, m).
    """
    _bodies_in_base(origins, axes, prismatic, q_index, multiplier, offset, mass, first_moment,
                    inertia_origin, q, T, S, body_mass, body_moment, body_inertia)
    m = origins.shape[0]
    for k in range(m):
        _spatial_inertia_matrix(body_mass[k], body_moment[k], body_inertia[k], inertia[k])
        rate = qd[q_index[k]] * multiplier[k]
        for r in range(6):
            velocity[k, r] = (velocity[k - 1, r] if k > 0 else 0.0) + S[k, r] * rate
        _motion_cross_matrix(velocity[k], cross)
        _apply6(cross, S[k], S_dot[k])  # Ṡ_k = V_(k+1) × S_k
        # B_b = ½ (-(V×)ᵀ I - I (V×) + (I V)×̄), b = k+1
        _apply6(inertia[k], velocity[k], momentum)
        _force_bar_matrix(momentum, B[k])
        for i in range(6):
            for j in range(6):
                total = 0.0
                for r in range(6):
                    total -= cross[r, i] * inertia[k, r, j] + inertia[k, i, r] * cross[r, j]
                B[k, i, j] = 0.5 * (total + B[k, i, j])
    _suffix_sums(inertia)
    _suffix_sums(B)
    for i in range(m):
        for j in range(m):
            k = max(i, j)
            _apply6(inertia[k], S_dot[j], momentum)
            _apply6(B[k], S[j], vector)
            total = 0.0
            for r in range(6):
                total += S[i, r] * (momentum[r] + vector[r])
            moving[i, j] = total
    _matrix_to_variables(q_index, multiplier, moving, C)


@njit(cache=_CACHE)
def coriolis_matrix_batch(origins, axes, prismatic, q_index, multiplier, offset, mass,
                          first_moment, inertia_origin, Q, QD, C):
    """Set C (N, n, n) ← :func:`coriolis_matrix` at each state (Q, QD) (N, n)."""
    m = origins.shape[0]
    T, S, inertia = np.empty((m + 1, 4, 4)), np.empty((m, 6)), np.empty((m, 6, 6))
    body_mass, body_moment, body_inertia = np.empty(m), np.empty((m, 3)), np.empty((m, 3, 3))
    velocity, S_dot, B = np.empty((m, 6)), np.empty((m, 6)), np.empty((m, 6, 6))
    cross = np.empty((6, 6))
    momentum, vector, moving = np.empty(6), np.empty(6), np.empty((m, m))
    for i in range(Q.shape[0]):
        coriolis_matrix(origins, axes, prismatic, q_index, multiplier, offset, mass,
                        first_moment, inertia_origin, Q[i], QD[i], T, S, body_mass,
                        body_moment, body_inertia, inertia, velocity, S_dot, B, cross,
                        momentum, vector, moving, C[i])
