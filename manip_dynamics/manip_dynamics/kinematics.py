"""Forward kinematics, Jacobians, twists and joint rates of a :class:`~.model.Model`.

Every Jacobian here has 6 rows [dx dy dz δx δy δz] (linear, then angular: the
notes' differential motion vector D) and one column per joint variable
(``model.joint_names``). Two things are always explicit:

* which point: the linear rows give the velocity of a *reference point* fixed
  in ``frame``, given in ``frame`` coordinates (default: the frame origin);
* which axes: both row blocks are expressed in the axes of the frame named
  ``axes``. ``axes=model.base_link`` gives the base-axes ("world") Jacobian;
  ``axes=frame`` gives the Jacobian in the frame's own axes, for the tip the
  notes' T6 Jacobian ``ᵀ⁶D = J dq``.

All functions take q of shape (n,) or a batch (N, n) and return arrays with
that leading batch shape. Angles in rad, lengths in m.

Threads: every array returned is a fresh one (never a view of the model's workspace),
and the compiled kernels hold the GIL, so one Model may be used from several threads.

Example::

    >>> import numpy as np
    >>> from manip_dynamics.model import Model
    >>> from manip_dynamics import kinematics as kin
    >>> model = Model.from_urdf(open("config/two_link_planar.urdf").read())
    >>> q = np.array([np.pi / 4, -np.pi / 2])
    >>> J = kin.jacobian(model, q, "tool", axes=model.base_link)
    >>> J.shape
    (6, 2)
"""

import math
from typing import NamedTuple, cast

import numpy as np

from . import differential, kernels
from .array_types import ArrayLike, FloatArray
from .checks import (as_float_array, fixed_shape, for_kernel, joint_vector, nonnegative_number,
                     require_finite, run_batched, same_batch)
from .model import Model

__all__ = [
    "Poses", "forward_kinematics", "frame_pose", "jacobian", "jacobian_base", "jacobian_tool",
    "FrameState", "TipState", "frame_state", "tip_state", "twist", "jacobian_derivative",
    "jacobian_bias",
    "manipulability", "condition_number", "jacobian_measures",
    "JointRates", "joint_rates",
]

_FLOAT64 = np.dtype(np.float64)

# The reference point when none is given: the frame's origin. Kernels never write to it.
_ORIGIN = np.zeros(3)

# The kernels of the usual call (one state, :func:`.checks.kernel_vector`), undispatched.
_FORWARD_KINEMATICS = kernels.Entry(kernels.forward_kinematics_batch)
_JACOBIAN = kernels.Entry(kernels.jacobian_batch)


def states(q: FloatArray) -> FloatArray:
    """Return checked joint values q (n,) or (N, n) as the (N, n) array the kernels take.

    C-contiguous, writable float64 (a copy only when q is not already one), N = 1 for (n,).
    """
    q = for_kernel(q)
    return q[None] if q.ndim == 1 else q


def one_or_batch(q: FloatArray, out: FloatArray) -> FloatArray:
    """Return out (N, ...) as the caller's shape: out[0] for one state q (n,), else out."""
    return out[0] if q.ndim == 1 else out


def moving_positions(model: Model, q: FloatArray) -> FloatArray:
    """Return the positions (..., n_moving) of all moving joints, mimics included."""
    return q[..., model.q_index] * model.multiplier + model.offset


def joint_transforms(model: Model, q: ArrayLike) -> FloatArray:
    """Return A_k (..., n_moving, 4, 4): body k in body k-1 at positions q (..., n)."""
    q = joint_vector(q, model.n, "q")
    Q = states(q)
    A = np.empty((Q.shape[0], model.n_moving, 4, 4))
    kernels.joint_transforms_batch(model.kernel_model, Q, A)
    return one_or_batch(q, A)


class Poses:
    """Poses of every body and frame of a model at one q (or a batch of q).

    Attributes:
        model: the model.
        q: (..., n) the joint positions used.
        bodies: (..., n_moving + 1, 4, 4) pose of each body in base_link
            (body 0 is the base itself, the identity).

    """

    __slots__ = ("model", "q", "bodies")

    def __init__(self, model: Model, q: FloatArray, bodies: FloatArray) -> None:
        """Wrap precomputed body poses; use :func:`forward_kinematics`."""
        self.model, self.q, self.bodies = model, q, bodies

    def __getitem__(self, frame: str) -> FloatArray:
        """Return the (..., 4, 4) pose of the frame called ``frame`` in base_link."""
        f = self.model.frame(frame)
        return self.bodies[..., f.body, :, :] @ f.offset

    def relative(self, frame_a: str, frame_b: str) -> FloatArray:
        """Return the (..., 4, 4) pose of ``frame_b`` in ``frame_a``: T_a⁻¹ · T_b.

        :func:`.differential.relative_pose` of the two poses, without checking them again
        (they come from forward kinematics).
        """
        return differential._relative(self[frame_a], self[frame_b])

    @property
    def tip(self) -> FloatArray:
        """The (..., 4, 4) pose of tip_link in base_link (the notes' T6)."""
        return self[self.model.tip_link]

    def as_dict(self) -> dict[str, FloatArray]:
        """Return {frame name: (..., 4, 4) pose in base_link} for every frame."""
        return {name: self[name] for name in self.model.frames}


def forward_kinematics(model: Model, q: ArrayLike) -> Poses:
    """Return the :class:`Poses` of all bodies and frames in base_link at q (..., n).

    T_k = T_(k-1) · A_k with A_k the joint transform: the notes' T6 = A1·A2…A6
    (:mod:`.kernels.kinematics`).

    Raises:
        ValueError: q of the wrong length or not finite.

    """
    # The usual call, checks.kernel_vector written out (its call cost 10 % of this one); the
    # kernel checks that q is finite.
    if type(q) is np.ndarray and q.dtype is _FLOAT64 and q.shape == (model.n,) and \
            q.flags.carray:
        bodies = np.empty(model.bodies_shape)
        if _FORWARD_KINEMATICS.call(model.kernel_model, q, bodies):
            return Poses(model, q, bodies)
    q = joint_vector(q, model.n, "q")
    bodies = np.empty(q.shape[:-1] + model.bodies_shape)
    kernels.forward_kinematics_batch(model.kernel_model, for_kernel(q), bodies)
    return Poses(model, q, bodies)


def frame_pose(model: Model, q: ArrayLike, frame: str) -> FloatArray:
    """Return the (..., 4, 4) pose of ``frame`` in base_link at q."""
    return forward_kinematics(model, q)[frame]


def pose_between(model: Model, q: ArrayLike | None, frame_a: str, frame_b: str) -> FloatArray:
    """Return the (4, 4) pose of ``frame_b`` in ``frame_a`` at q: T_a⁻¹ · T_b.

    Where both frames are on the same body (rigidly connected), the joint positions
    do not matter and ``q`` may be None.

    Raises:
        ValueError: an unknown frame (named as ``frame_a`` / ``frame_b``), or q None
            for frames on different bodies, or q of the wrong length or not finite.

    """
    a, b = model.frame(frame_a, "frame_a"), model.frame(frame_b, "frame_b")
    if a.body == b.body:
        return differential.relative_pose(a.offset, b.offset)
    if q is None:
        raise ValueError(f"q: expected joint positions, got None ({frame_a!r} and {frame_b!r} "
                         f"are on different bodies)")
    return forward_kinematics(model, q).relative(frame_a, frame_b)


def _poses(model: Model, q: ArrayLike, poses: Poses | None) -> Poses:
    if poses is None:
        return forward_kinematics(model, q)
    _check_poses(model, poses)
    return poses


def _check_poses(model: Model, poses: Poses) -> None:
    if poses.model is not model:
        raise ValueError("poses: expected forward_kinematics of this model, got another model's")


def _checked_q(model: Model, q: ArrayLike, poses: Poses | None) -> FloatArray:
    """Return q checked, or as given when the poses at q are given (q is then not used)."""
    if poses is None:
        return joint_vector(q, model.n, "q")
    _check_poses(model, poses)
    return cast(FloatArray, q)  # not used: the poses are


_Reference = tuple[int, int, FloatArray]


def _reference(model: Model, frame: str, point: ArrayLike | None, axes: str) -> _Reference:
    """Return the kernels' (frame, axes, point) for a Jacobian: two frame indices, (3,).

    The rows go into the axes of the frame ``axes`` (base_link is frame 0, the identity).
    """
    model.frame(frame)  # raises for an unknown frame
    point = _ORIGIN if point is None else for_kernel(fixed_shape(point, (3,), "point"))
    return model.frame_index[frame], model.frame_index[axes], point


def _direct_jacobian(model: Model, q: ArrayLike, frame: str, axes: str,
                     point: ArrayLike | None, poses: Poses | None) -> FloatArray | None:
    """Return J (6, n) for the usual call, or None for the checked path to give it.

    The usual call: one state q as a float64 array, known frames, no point and no poses;
    the kernel checks that q is finite (None if not: the checked path raises).
    """
    # checks.kernel_vector written out (its call cost 8 % of the call)
    if not (type(q) is np.ndarray and q.dtype is _FLOAT64 and q.shape == (model.n,)
            and q.flags.carray) or poses is not None or point is not None:
        return None
    index = model.frame_index
    try:
        f, a = index.get(frame), index.get(axes)
    except TypeError:  # not a name
        return None
    if f is None or a is None:
        return None
    J = np.empty((6, model.n))
    if _JACOBIAN.call(model.kernel_model, model.workspace, q, f, a, _ORIGIN, J):
        return J
    return None


def _jacobian(model: Model, q: FloatArray, poses: Poses | None,
              reference: _Reference) -> FloatArray:
    """Return J (..., 6, n) from the checked q (poses None) or the given poses."""
    if poses is None:
        J = np.empty(q.shape[:-1] + (6, model.n))
        kernels.jacobian_batch(model.kernel_model, model.workspace, for_kernel(q), *reference, J)
        return J
    T = for_kernel(poses.bodies)
    batched = T.ndim == 4
    T = T if batched else T[None]
    J = np.empty((T.shape[0], 6, model.n))
    kernels.jacobian_batch_from_poses(model.kernel_model, model.workspace, T, *reference, J)
    return J if batched else J[0]


def jacobian_base(model: Model, q: ArrayLike, frame: str, point: ArrayLike | None = None,
                  poses: Poses | None = None) -> FloatArray:
    """Return the Jacobian (..., 6, n) of ``frame`` in base_link axes.

    Column j is the motion [v; ω] of the reference point for a unit rate of
    joint variable j: revolute [z × (p - o); z], prismatic [z; 0], with z the
    joint axis and o the joint origin in base axes (:mod:`.kernels.kinematics`).

    Args:
        model: the chain.
        q: (..., n) joint positions.
        frame: name of the frame whose motion J describes (e.g. model.tip_link).
        point: (3,) reference point in ``frame`` coordinates [m]; None = origin.
        poses: optional :func:`forward_kinematics` result at the same q.

    """
    J = _direct_jacobian(model, q, frame, model.base_link, point, poses)
    if J is not None:
        return J
    q = _checked_q(model, q, poses)
    return _jacobian(model, q, poses, _reference(model, frame, point, model.base_link))


def jacobian_tool(model: Model, q: ArrayLike, frame: str, point: ArrayLike | None = None,
                  poses: Poses | None = None) -> FloatArray:
    """Return the Jacobian (..., 6, n) of ``frame`` in the frame's own axes.

    For the tip this is the notes' T6 Jacobian. The notes build it column by
    column: for joint i let T = A_i…A_n (the reference point's frame seen from
    joint i's frame) with columns n, o, a and position p, and u the joint axis
    in joint i's frame (the notes take u = z). Then

        revolute:  ᵀ⁶d_i = [n·(u×p), o·(u×p), a·(u×p)],  ᵀ⁶δ_i = [n·u, o·u, a·u]
        prismatic: ᵀ⁶d_i = [n·u, o·u, a·u],              ᵀ⁶δ_i = 0

    Those dot products are the base-axes columns of :func:`jacobian_base` seen
    in the frame's axes (n·(u×p) = x_fᵀ (z × (p_f - o)) with every vector in
    base axes), which is how it is computed: J_tool = blockdiag(Rᵀ, Rᵀ) J_base,
    R the frame's rotation in base_link.

    Arguments as :func:`jacobian_base`; the reference point is the origin of T.
    """
    J = _direct_jacobian(model, q, frame, frame, point, poses)
    if J is not None:
        return J
    q = _checked_q(model, q, poses)
    return _jacobian(model, q, poses, _reference(model, frame, point, frame))


def jacobian(model: Model, q: ArrayLike, frame: str, axes: str, point: ArrayLike | None = None,
             poses: Poses | None = None) -> FloatArray:
    """Return the Jacobian (..., 6, n) of ``frame`` with its rows in the axes of ``axes``.

    Args:
        model: the chain.
        q: (..., n) joint positions.
        frame: the frame whose reference point's motion J describes.
        axes: the frame whose axes the rows are expressed in: ``model.base_link``
            (base axes), ``frame`` itself (its own axes, the notes' T6 Jacobian
            for the tip), or any other frame of the model. Only the axes change:
            the linear rows are always the velocity of the point on ``frame``.
        point: (3,) reference point in ``frame`` coordinates; None = its origin.
        poses: optional :func:`forward_kinematics` result at the same q.

    Raises:
        ValueError: unknown frame, wrong shapes, non-finite values.

    """
    J = _direct_jacobian(model, q, frame, axes, point, poses)
    if J is not None:
        return J
    q = _checked_q(model, q, poses)
    model.frame(axes, "axes")
    return _jacobian(model, q, poses, _reference(model, frame, point, axes))


class FrameState(NamedTuple):
    """A frame's pose, Jacobians and twists at one q (or a batch): see :func:`frame_state`."""

    pose: FloatArray             #: (..., 4, 4) the frame in base_link
    jacobian_base: FloatArray    #: (..., 6, n) at the reference point, rows in base_link axes
    jacobian_axes: FloatArray    #: (..., 6, n) the same, rows in the axes of frame ``axes``
    manipulability: FloatArray   #: (...,) of both Jacobians, see :func:`manipulability`
    condition_number: FloatArray  #: (...,) of both Jacobians, see :func:`condition_number`
    twist_base: FloatArray | None  #: (..., 6) jacobian_base q̇ [m/s, rad/s]; None without q̇
    twist_axes: FloatArray | None  #: (..., 6) jacobian_axes q̇, in ``axes`` axes; None without q̇
    poses: Poses                 #: the forward kinematics they came from
    axes: str                    #: the frame whose axes jacobian_axes and twist_axes are in


class TipState(NamedTuple):
    """The tip's pose, Jacobians and twists in base and in tool axes: see :func:`tip_state`."""

    pose: FloatArray             #: (..., 4, 4) tip_link in base_link (the notes' T6)
    jacobian_base: FloatArray    #: (..., 6, n) at the tip origin, rows in base_link axes
    jacobian_tool: FloatArray    #: (..., 6, n) the same, rows in tip axes (the T6 Jacobian)
    manipulability: FloatArray   #: (...,) of both Jacobians
    condition_number: FloatArray  #: (...,) of both Jacobians
    twist_base: FloatArray | None  #: (..., 6) jacobian_base q̇ [m/s, rad/s]; None without q̇
    twist_tool: FloatArray | None  #: (..., 6) jacobian_tool q̇, in tip axes; None without q̇
    poses: Poses                 #: the forward kinematics they came from


def frame_state(model: Model, q: ArrayLike, frame: str, axes: str,
                point: ArrayLike | None = None, qd: ArrayLike | None = None) -> FrameState:
    """Return the :class:`FrameState` of ``frame`` at q (..., n), in one compiled call.

    What a control loop needs every cycle, for the cost of one forward kinematics: the
    same as ``forward_kinematics(model, q)[frame]``, ``jacobian(model, q, frame,
    model.base_link, point)``, ``jacobian(model, q, frame, axes, point)``,
    :func:`jacobian_measures` of either and, given the joint velocities qd (..., n), the
    twists of the reference point in both axes (:func:`.kernels.kinematics.frame_batch`). The
    measures are NaN where a Jacobian is not finite (q finite but huge).

    Raises:
        ValueError: a ``point`` so far that the manipulability of the (finite) Jacobian
            overflows ("point: 1e+103 m from the origin of 'tool0' is too far: the
            Jacobian is finite but its manipulability and condition number overflow
            float64; give a point nearer the frame"). Otherwise (no point, or one within
            1e6 m: q is why) the measures are returned as computed (inf or NaN).

    """
    q = joint_vector(q, model.n, "q")
    model.frame(axes, "axes")  # _reference checks the frame
    reference = _reference(model, frame, point, axes)
    state = _frame_state(model, q, qd, reference, axes)
    if point is not None and _overflowed(state):
        p = reference[2]
        largest = float(np.max(np.abs(p)))
        distance = largest * float(np.linalg.norm(p / largest)) if largest else 0.0
        if distance > _FAR:  # else q (a prismatic joint far out) is why: returned as computed
            raise ValueError(f"point: {distance:.3g} m from the origin of '{frame}' is too "
                             f"far: the Jacobian is finite but its manipulability and "
                             f"condition number overflow float64; give a point nearer the "
                             f"frame")
    return state


#: m: a point farther than this from its frame is named when the measures overflow.
_FAR = 1.0e6


def _overflowed(state: FrameState) -> bool:
    """Return True if a finite Jacobian's manipulability is not finite (it overflowed).

    NaN where the Jacobian is not finite is the contract (q finite but huge).
    """
    bad = ~np.isfinite(state.manipulability)
    return bool(bad.any() and np.isfinite(state.jacobian_base[bad]).all())


def _frame_state(model: Model, q: FloatArray, qd: ArrayLike | None,
                 reference: _Reference, axes: str) -> FrameState:
    """Return :func:`frame_state` for a checked q and the kernels' frame (of _reference)."""
    Q = states(q)
    if qd is None:
        QD = np.zeros(Q.shape)
    else:
        qd = joint_vector(qd, model.n, "qd")
        same_batch([q, qd], ["q", "qd"])
        QD = states(qd)
    N, n = Q.shape
    bodies, pose = np.empty((N, model.n_moving + 1, 4, 4)), np.empty((N, 4, 4))
    J_base, J_axes = np.empty((N, 6, n)), np.empty((N, 6, n))
    manipulability_, condition = np.empty(N), np.empty(N)
    twist_base, twist_axes = np.empty((N, 6)), np.empty((N, 6))
    kernels.frame_batch(model.kernel_model, model.workspace, Q, QD, *reference, bodies, pose,
                        J_base, J_axes, manipulability_, condition, twist_base, twist_axes)
    if q.ndim == 1:
        bodies, pose, J_base, J_axes = bodies[0], pose[0], J_base[0], J_axes[0]
        manipulability_, condition = manipulability_[0], condition[0]
        twist_base, twist_axes = twist_base[0], twist_axes[0]
    given = qd is not None  # else no twists
    return FrameState(pose, J_base, J_axes, manipulability_, condition,
                      twist_base if given else None, twist_axes if given else None,
                      Poses(model, q, bodies), axes)


def tip_state(model: Model, q: ArrayLike, qd: ArrayLike | None = None) -> TipState:
    """Return the :class:`TipState` of the tip at q (..., n): base axes and tool axes.

    ``jacobian_tool`` is the notes' T6 (tool) Jacobian and ``twist_tool`` the tip's twist in
    tip axes, beside ``jacobian_base`` and ``twist_base`` in base_link axes; one compiled
    call, as :func:`frame_state` of the tip in its own axes.
    """
    tip = model.frame_index[model.tip_link]
    state = _frame_state(model, joint_vector(q, model.n, "q"), qd, (tip, tip, _ORIGIN),
                         model.tip_link)
    return TipState(state.pose, state.jacobian_base, state.jacobian_axes, state.manipulability,
                    state.condition_number, state.twist_base, state.twist_axes, state.poses)


def twist(model: Model, q: ArrayLike, qd: ArrayLike, frame: str, axes: str,
          point: ArrayLike | None = None, poses: Poses | None = None) -> FloatArray:
    """Return the (..., 6) twist [v; ω] = J·q̇ of ``frame``'s reference point, in ``axes``.

    qd: (..., n) joint velocities [rad/s or m/s]; other arguments as :func:`jacobian`.
    """
    qd = joint_vector(qd, model.n, "qd")
    J = jacobian(model, q, frame, axes, point, poses)
    same_batch([J[..., 0, :], qd], ["q", "qd"])
    return (J @ qd[..., None])[..., 0]


def jacobian_derivative(model: Model, q: ArrayLike, qd: ArrayLike, frame: str, axes: str,
                        point: ArrayLike | None = None,
                        poses: Poses | None = None) -> FloatArray:
    """Return J̇ (..., 6, n), the time derivative of :func:`jacobian` along q̇.

    With the same ``frame``, ``axes`` and ``point`` as :func:`jacobian`, the
    reference point's acceleration is ẍ = J q̈ + J̇ q̇ in those axes (for axes
    other than the base, the derivative includes the rotation of the axes);
    see :mod:`.kernels.kinematics`.
    """
    poses = _poses(model, q, poses)
    qd = joint_vector(qd, model.n, "qd")
    same_batch([poses.q, qd], ["q", "qd"])
    model.frame(frame)
    if point is not None:
        fixed_shape(point, (3,), "point")
    model.frame(axes, "axes")
    reference = _reference(model, frame, point, axes)
    T = for_kernel(poses.bodies)
    QD = states(qd)
    T = T if T.ndim == 4 else T[None]
    J_dot = np.empty((T.shape[0], 6, model.n))
    kernels.jacobian_derivative_batch(model.kernel_model, model.workspace, T, QD, *reference,
                                      J_dot)
    return one_or_batch(qd, J_dot)


def jacobian_bias(model: Model, q: ArrayLike, qd: ArrayLike, frame: str, axes: str,
                  point: ArrayLike | None = None, poses: Poses | None = None) -> FloatArray:
    """Return J̇·q̇ (..., 6): the acceleration of the reference point at q̈ = 0, in ``axes``.

    This is the velocity-product ("bias") term that operational-space and servo
    controllers need: ẍ = J q̈ + J̇ q̇.
    """
    J_dot = jacobian_derivative(model, q, qd, frame, axes, point, poses)
    return (J_dot @ np.asarray(qd, dtype=np.float64)[..., None])[..., 0]


def _measures(J: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Return (manipulability, condition number) (...,) of checked J (..., m, n), one SVD each.

    :mod:`.kernels.svd`.
    """
    J = as_float_array(J, "J")
    if J.ndim < 2:
        raise ValueError(f"J: expected a matrix (..., m, n), got shape {J.shape}")
    require_finite(J, "J")
    manipulability_, condition = run_batched(kernels.jacobian_measures_batch, J.shape[:-2],
                                             [(), ()], (J, 2))
    return manipulability_, condition


def manipulability(J: ArrayLike) -> FloatArray:
    """Return Yoshikawa's manipulability of J (..., m, n): the product of its singular values.

    For n >= m this equals sqrt(det(J Jᵀ)); for n < m (fewer joints than rows)
    it equals sqrt(det(Jᵀ J)), which is not zero. Select rows first (e.g.
    ``J[..., :3, :]``) for a translational measure. A J without rows or columns
    (min(m, n) = 0: no joint variables) has manipulability 0.
    """
    return _measures(J)[0]


def condition_number(J: ArrayLike) -> FloatArray:
    """Return σ_max / σ_min of J (..., m, n) over its min(m, n) singular values.

    inf where J is singular (σ_min <= 1e-15 σ_max, J = 0 included) or has no rows or
    columns (min(m, n) = 0), without a floating-point warning.
    """
    return _measures(J)[1]


def jacobian_measures(J: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Return (manipulability, condition_number) of J from one singular value decomposition.

    The same values as :func:`manipulability` and :func:`condition_number`; a base-axes
    and a tool-axes Jacobian of one frame share them (they differ by a rotation).
    """
    return _measures(J)


class JointRates(NamedTuple):
    """Result of :func:`joint_rates`."""

    velocities: FloatArray    #: (n,) joint rates [rad/s or m/s]
    manipulability: float     #: product of the singular values of J
    near_singular: bool       #: smallest / largest singular value below the threshold
    singular_values: FloatArray  #: of J, descending


def joint_rates(J: ArrayLike, xdot: ArrayLike, damping: float = 0.0,
                singular_threshold: float = 1e-3) -> JointRates:
    """Return the joint rates q̇ that best produce the twist ``xdot`` = J q̇.

    Damped least squares: q̇ = Jᵀ (J Jᵀ + λ² I)⁻¹ ẋ, computed through the SVD
    J = U Σ Vᵀ as q̇ = V diag(σ / (σ² + λ²)) Uᵀ ẋ (one-sided Jacobi,
    :mod:`.kernels.svd`). With λ = 0 it is the
    Moore-Penrose pseudo-inverse (singular values below 1e-12·σ_max dropped);
    for a square non-singular J this is J⁻¹ ẋ, the notes' two-link example.
    A J without rows or columns gives no rates and manipulability 0.

    Args:
        J: (m, n) Jacobian, rows in the same axes as ``xdot``.
        xdot: (m,) desired twist [v; ω] (or the rows of J you selected).
        damping: λ >= 0, in the units of J's entries.
        singular_threshold: ``near_singular`` is set when σ_min / σ_max is below it.

    """
    J = as_float_array(J, "J")
    if J.ndim != 2:
        raise ValueError(f"J: expected a matrix of shape (m, n), got shape {J.shape}")
    require_finite(J, "J")
    xdot = fixed_shape(xdot, (J.shape[0],), "xdot")
    damping = nonnegative_number(damping, "damping")
    velocities, sigma = np.empty(J.shape[1]), np.empty(min(J.shape))
    kernels.damped_least_squares(for_kernel(J), for_kernel(xdot), damping, velocities, sigma)
    s = sigma.tolist()
    ratio = s[-1] / s[0] if s and s[0] > 0.0 else 0.0
    product = math.prod(s) if s else 0.0
    return JointRates(velocities, product, bool(ratio < singular_threshold), sigma)
