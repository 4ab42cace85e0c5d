"""Forward kinematics, Jacobians and their time derivative, one state at a time.

Forward kinematics (the notes' T6 = A1·A2…A6): T_0 = 1 and

    T_(k+1) = T_k · O_k · Motion_k(q_k)

with O_k the constant origin of joint k in body k and Motion_k = Rot(u, q) = c·1 + s·[u]x +
(1 - c)·u uᵀ (Rodrigues, c = cos q, s = sin q) for a revolute joint, Trans(u q) for a
prismatic one (u = u_k its axis).

Jacobian of a point p fixed on body b, column k for every joint k < b, with z_k = R_(k+1) u_k
the axis and o_k the origin of joint k in base axes:

    revolute  [z_k × (p - o_k); z_k]        prismatic [z_k; 0]

mimic joints add multiplier·column to their master's column. Rows in the axes of a frame
with rotation R in base_link: J ← blockdiag(Rᵀ, Rᵀ) J (skipped when R = 1, the base axes).

Time derivative along q̇, with ω_b, v_b the angular velocity and origin velocity of body b
(outward from the still base: ω_(k+1) = ω_k + z_k q̇_k revolute, v_(k+1) = v_k + ω_k ×
(o_(k+1) - o_k) + z_k q̇_k prismatic), ż_k = ω_(k+1) × z_k and ṗ, ȯ_k the velocities of the
point and of joint k's origin:

    revolute  [ż_k × (p - o_k) + z_k × (ṗ - ȯ_k); ż_k]      prismatic [ż_k; 0]

and for rows in another frame's axes (rotation R_a, angular velocity ω_a):
d/dt (R_aᵀ J) = R_aᵀ (J̇ - [ω_a]x J), row block by row block.

Frames are given by their index f into the model's :class:`.common.Frames`: the frame at the
4x4 ``offset[f]`` on body ``body[f]``; the base axes are the base link's frame (f = 0: body 0,
offset 1). Structures and work space: :mod:`.common`.
"""

import math

from .common import (add, all_finite, batch_of, cross, inline, kernel, model_of, position,
                     rotate, rotate_back, scale, start, states_of, store, sub, vec,
                     workspace_of)
from .svd import measures


@inline
def joint_position(chain, q, k):
    """Return the position of moving joint k (mimic joints follow their master)."""
    return q[chain.q_index[k]] * chain.multiplier[k] + chain.offset[k]


@inline
def compose(a, b, out):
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


@inline
def move_by_joint(T, axis, prismatic, amount):
    """Set T ← T · Motion(axis, amount), in place, for a 4x4 pose T of the joint frame.

    Revolute: the rotation columns mix by Rot(u, q) and the position stays. Prismatic: the
    position moves by R·u·q and the rotation stays.
    """
    ux, uy, uz = axis[0], axis[1], axis[2]
    if prismatic:
        for i in range(3):
            T[i, 3] += (T[i, 0] * ux + T[i, 1] * uy + T[i, 2] * uz) * amount
        return
    c, s = math.cos(amount), math.sin(amount)
    v = 1.0 - c
    r00, r01, r02 = c + v * ux * ux, v * ux * uy - s * uz, v * ux * uz + s * uy
    r10, r11, r12 = v * ux * uy + s * uz, c + v * uy * uy, v * uy * uz - s * ux
    r20, r21, r22 = v * ux * uz - s * uy, v * uy * uz + s * ux, c + v * uz * uz
    for i in range(3):
        t0, t1, t2 = T[i, 0], T[i, 1], T[i, 2]
        T[i, 0] = t0 * r00 + t1 * r10 + t2 * r20
        T[i, 1] = t0 * r01 + t1 * r11 + t2 * r21
        T[i, 2] = t0 * r02 + t1 * r12 + t2 * r22


@inline
def joint_transform(chain, q, k, A):
    """Set A (4, 4) ← A_(k+1)(q): body k+1 in body k, the joint origin moved by joint k."""
    origin = chain.origins[k]
    for i in range(4):
        for j in range(4):
            A[i, j] = origin[i, j]
    move_by_joint(A, chain.axes[k], chain.prismatic[k], joint_position(chain, q, k))


@inline
def forward_kinematics(chain, q, T):
    """Set T (m+1, 4, 4) ← the pose of every body in base_link at q (n,)."""
    T[0, :, :] = 0.0
    for i in range(4):
        T[0, i, i] = 1.0
    for k in range(chain.origins.shape[0]):
        compose(T[k], chain.origins[k], T[k + 1])
        move_by_joint(T[k + 1], chain.axes[k], chain.prismatic[k], joint_position(chain, q, k))


@kernel
def forward_kinematics_batch(model, q, T):
    """Set T (..., m+1, 4, 4) ← :func:`forward_kinematics` at q (n,) or each state of q (N, n).

    Return False, computing nothing, if an entry of q is not finite.
    """
    chain, _, _, n = model_of(model)
    Q = states_of(q, n)
    if not all_finite(Q):
        return False
    bodies = batch_of(T, (chain.origins.shape[0] + 1, 4, 4))
    for i in range(Q.shape[0]):
        forward_kinematics(chain, Q[i], bodies[i])
    return True


@kernel
def joint_transforms_batch(model, Q, A):
    """Set A (N, m, 4, 4) ← every joint transform A_(k+1) (body k+1 in body k) at each state."""
    chain, _, _, _ = model_of(model)
    for i in range(Q.shape[0]):
        for k in range(chain.origins.shape[0]):
            joint_transform(chain, Q[i], k, A[i, k])


@inline
def reference_point(T, body, frame_offset, point):
    """Return the reference point in base_link: T_body · frame_offset · [point; 1]."""
    in_body = add(rotate(frame_offset, point), position(frame_offset))
    return add(rotate(T[body], in_body), position(T[body]))


@inline
def axes_rotation(T, axes_body, axes_offset, R):
    """Set R (3, 3) ← the rotation in base_link of the frame at axes_offset on axes_body.

    Return whether R is the identity (the base axes): rows already in those axes.
    """
    identity = True
    for i in range(3):
        for j in range(3):
            R[i, j] = (T[axes_body, i, 0] * axes_offset[0, j] + T[axes_body, i, 1]
                       * axes_offset[1, j] + T[axes_body, i, 2] * axes_offset[2, j])
            identity = identity and R[i, j] == (1.0 if i == j else 0.0)
    return identity


@inline
def rows_into_axes(R, J):
    """Set J (6, n) ← blockdiag(Rᵀ, Rᵀ) J: both row blocks from base axes into R's axes."""
    for c in range(J.shape[1]):
        linear = rotate_back(R, (J[0, c], J[1, c], J[2, c]))
        angular = rotate_back(R, (J[3, c], J[4, c], J[5, c]))
        for i in range(3):
            J[i, c] = linear[i]
            J[3 + i, c] = angular[i]


@inline
def jacobian_in_base(chain, T, body, frame_offset, point, J):
    """Set J (6, n) ← the base-axes Jacobian of ``point`` (3,) in the frame on ``body``.

    T (m+1, 4, 4): the body poses (:func:`forward_kinematics`).
    """
    J[:, :] = 0.0
    p = reference_point(T, body, frame_offset, point)
    for k in range(body):
        z = rotate(T[k + 1], chain.axes[k])
        if chain.prismatic[k]:
            linear, angular = z, (0.0, 0.0, 0.0)
        else:
            linear, angular = cross(z, sub(p, position(T[k + 1]))), z
        j, w = chain.q_index[k], chain.multiplier[k]
        for i in range(3):
            J[i, j] += w * linear[i]
            J[3 + i, j] += w * angular[i]


@inline
def jacobian(chain, frames, T, frame, point, axes, R, J):
    """Set J (6, n) ← the Jacobian of ``point`` on frame ``frame``, rows in the axes of ``axes``.

    R (3, 3) is work space.
    """
    jacobian_in_base(chain, T, frames.body[frame], frames.offset[frame], point, J)
    if not axes_rotation(T, frames.body[axes], frames.offset[axes], R):
        rows_into_axes(R, J)


@kernel
def jacobian_batch(model, buffer, q, frame, axes, point, J):
    """Set J (..., 6, n) ← :func:`jacobian` at q (n,) or each state of q (N, n), with its FK.

    Return False, computing nothing, if an entry of q is not finite.
    """
    chain, _, frames, work, Q, finite = start(model, buffer, q)
    if not finite:
        return False
    out = batch_of(J, J.shape[-2:])
    for i in range(Q.shape[0]):
        forward_kinematics(chain, Q[i], work.T)
        jacobian(chain, frames, work.T, frame, point, axes, work.R, out[i])
    return True


@kernel
def jacobian_batch_from_poses(model, buffer, T, frame, axes, point, J):
    """Set J (N, 6, n) ← :func:`jacobian` at N states given by body poses T (N, m+1, 4, 4)."""
    chain, _, frames, n = model_of(model)
    work = workspace_of(buffer, chain.origins.shape[0], n)
    for i in range(T.shape[0]):
        jacobian(chain, frames, T[i], frame, point, axes, work.R, J[i])


@kernel
def frame_batch(model, buffer, Q, QD, frame, axes, point,
                T, pose, J_base, J_axes, manipulability, condition, twist_base, twist_axes):
    """Set what a control loop needs of one frame at each state (Q, QD) (N, n).

    From one :func:`forward_kinematics`, for the frame ``frame``: T (N, m+1, 4, 4) ← the body
    poses, pose (N, 4, 4) ← the frame's pose, J_base (N, 6, n) ← the Jacobian of ``point`` on
    it with rows in base axes, J_axes ← the same with rows in the axes of frame ``axes``,
    manipulability, condition (N,) ← :func:`.svd.measures` (the same for both Jacobians:
    they differ by a rotation), and twist_base, twist_axes (N, 6) ← J_base q̇ and J_axes q̇.
    """
    chain, _, frames, n = model_of(model)
    work = workspace_of(buffer, chain.origins.shape[0], n)
    body, frame_offset = frames.body[frame], frames.offset[frame]
    for i in range(Q.shape[0]):
        forward_kinematics(chain, Q[i], T[i])
        compose(T[i, body], frame_offset, pose[i])
        jacobian_in_base(chain, T[i], body, frame_offset, point, J_base[i])
        for r in range(6):
            for c in range(n):
                J_axes[i, r, c] = J_base[i, r, c]
        if not axes_rotation(T[i], frames.body[axes], frames.offset[axes], work.R):
            rows_into_axes(work.R, J_axes[i])
        manipulability[i], condition[i] = measures(J_base[i])
        for r in range(6):
            base, other = 0.0, 0.0
            for c in range(n):
                base += J_base[i, r, c] * QD[i, c]
                other += J_axes[i, r, c] * QD[i, c]
            twist_base[i, r], twist_axes[i, r] = base, other


@inline
def body_velocities(chain, T, qd, omega, velocity):
    """Set omega, velocity (m+1, 3) ← angular and origin velocity of every body, base axes."""
    omega[0, :] = 0.0
    velocity[0, :] = 0.0
    for k in range(chain.axes.shape[0]):
        rate = qd[chain.q_index[k]] * chain.multiplier[k]
        z = rotate(T[k + 1], chain.axes[k])
        w = vec(omega[k])
        v = add(vec(velocity[k]), cross(w, sub(position(T[k + 1]), position(T[k]))))
        if chain.prismatic[k]:
            v = add(v, scale(rate, z))
        else:
            w = add(w, scale(rate, z))
        store(omega[k + 1], w)
        store(velocity[k + 1], v)


@inline
def jacobian_derivative(chain, T, qd, body, frame_offset, point, axes_body, axes_offset, work,
                        J_dot):
    """Set J_dot (6, n) ← dJ/dt along qd (n,) for :func:`jacobian` with the same arguments.

    Work space: work.J (it ends as the Jacobian in base axes), work.omega, work.accel (the
    bodies' origin velocities here), work.R.
    """
    omega, velocity, J = work.omega, work.accel, work.J
    body_velocities(chain, T, qd, omega, velocity)
    J[:, :] = 0.0
    J_dot[:, :] = 0.0
    p = reference_point(T, body, frame_offset, point)
    # ṗ = v_body + ω_body × (p - o_body)
    p_dot = add(vec(velocity[body]), cross(vec(omega[body]), sub(p, position(T[body]))))
    for k in range(body):
        z = rotate(T[k + 1], chain.axes[k])
        z_dot = cross(vec(omega[k + 1]), z)
        if chain.prismatic[k]:
            linear, angular = z, (0.0, 0.0, 0.0)
            linear_dot, angular_dot = z_dot, (0.0, 0.0, 0.0)
        else:
            arm = sub(p, position(T[k + 1]))
            linear, angular = cross(z, arm), z
            linear_dot = add(cross(z_dot, arm), cross(z, sub(p_dot, vec(velocity[k + 1]))))
            angular_dot = z_dot
        j, w = chain.q_index[k], chain.multiplier[k]
        for i in range(3):
            J[i, j] += w * linear[i]
            J[3 + i, j] += w * angular[i]
            J_dot[i, j] += w * linear_dot[i]
            J_dot[3 + i, j] += w * angular_dot[i]
    spin = vec(omega[axes_body])  # zero for axes on the base (body 0): no change then
    if axes_body > 0:
        for c in range(J.shape[1]):
            linear = sub((J_dot[0, c], J_dot[1, c], J_dot[2, c]),
                         cross(spin, (J[0, c], J[1, c], J[2, c])))
            angular = sub((J_dot[3, c], J_dot[4, c], J_dot[5, c]),
                          cross(spin, (J[3, c], J[4, c], J[5, c])))
            for i in range(3):
                J_dot[i, c] = linear[i]
                J_dot[3 + i, c] = angular[i]
    if not axes_rotation(T, axes_body, axes_offset, work.R):
        rows_into_axes(work.R, J_dot)


@kernel
def jacobian_derivative_batch(model, buffer, T, QD, frame, axes, point, J_dot):
    """Set J_dot (N, 6, n) ← :func:`jacobian_derivative` at poses T (N, m+1, 4, 4), rates QD."""
    chain, _, frames, n = model_of(model)
    work = workspace_of(buffer, chain.origins.shape[0], n)
    for i in range(T.shape[0]):
        jacobian_derivative(chain, T[i], QD[i], frames.body[frame], frames.offset[frame], point,
                            frames.body[axes], frames.offset[axes], work, J_dot[i])
