"""The client's side of the node's services and outputs: requests from numpy, replies to numpy.

:mod:`manip_dynamics.client` calls these; they use no rclpy, so they are tested on
message objects alone. A request builder checks each argument's shape and
finiteness and raises ``ValueError`` "<argument>: expected …, got …"; every float
put into a message is a Python float. A reply converter turns arrays into numpy
with their shapes (row-major matrices reshaped) and keeps every frame name.

Conventions of the node: motion, twist and Jacobian rows are ``[dx dy dz δx δy δz]``
(linear, then angular); wrenches are ``[fx fy fz τx τy τz]``; an empty joint state
means "the node's latest joint_states"; an empty frame name means the node's
default (base frame for axes, ``tip_link`` for the tip).
"""

import math
from typing import NamedTuple, Optional

import numpy as np
from geometry_msgs.msg import Transform
from manip_dynamics_interfaces.srv import (CheckTrajectory, ComputeDynamics, ComputeJacobian,
                                           GetModel, IdentifyPayload, InverseDynamics,
                                           RetimeTrajectory, SetPayload,
                                           TransformDifferentialMotion, TwistToJointVelocities)
from trajectory_msgs.msg import JointTrajectoryPoint

from manip_dynamics.checks import fixed_shape, homogeneous, joint_vector, require_finite
from manip_dynamics.checks import as_float_array
from manip_dynamics.rotations import pose_matrix, quaternion_from_matrix

from .geometry import fill_twist
from .trajectory import point_rows, set_point_rows


# ------------------------------------------------------------------ results


class JacobianResult(NamedTuple):
    """A Jacobian with everything that says what it is.

    ``J`` (6, n): rows ``[dx dy dz δx δy δz]`` in the axes of ``frame``, columns in
    ``joint_names`` order; the linear rows are the velocity of ``point`` (3,), fixed in
    ``tip_frame``, in ``tip_frame`` coordinates [m]. ``pose`` (4, 4): ``tip_frame`` in
    ``base_frame`` (from compute_jacobian; None for a ~/jacobian message).
    ``stamp_ns``: the stamp [ns] of the joint state it was computed at (0 if none).
    """

    J: np.ndarray
    joint_names: list
    frame: str
    base_frame: str
    tip_frame: str
    point: np.ndarray
    pose: Optional[np.ndarray]
    manipulability: float
    condition_number: float
    stamp_ns: int


class MotionResult(NamedTuple):
    """A differential motion seen in the target frame (``ᵀΔ = T⁻¹ΔT``).

    ``motion`` (6,) ``[dx dy dz δx δy δz]`` in the target frame [m, rad];
    ``matrix`` (6, 6): M with ``D_target = M @ D_source``; ``delta_source`` and
    ``delta_target`` (4, 4): Δ in each frame.
    """

    motion: np.ndarray
    matrix: np.ndarray
    delta_source: np.ndarray
    delta_target: np.ndarray


class JointVelocitiesResult(NamedTuple):
    """Joint rates (n,) [rad/s or m/s] in ``joint_names`` order, from damped least squares."""

    velocities: np.ndarray
    joint_names: list
    manipulability: float
    near_singular: bool


class InverseDynamicsResult(NamedTuple):
    """τ = (D(q) + I_a) q̈ + h(q, q̇) + g(q) + Jᵀ F, each part (n,) [N·m or N].

    In ``joint_names`` order (the request's, else the chain's); ``mass_matrix`` (n, n)
    is D(q) without the actuator inertia I_a.
    """

    efforts: np.ndarray
    inertial: np.ndarray
    velocity: np.ndarray
    gravity: np.ndarray
    external: np.ndarray
    mass_matrix: np.ndarray
    joint_names: list


class TrajectoryCheckResult(NamedTuple):
    """check_trajectory's answer, chain order.

    ``times`` (N,) [s]; ``positions``, ``velocities``, ``accelerations``, ``efforts``
    (N, n); ``peak_effort_ratio`` and ``peak_velocity_ratio`` (n,): max |τ| / limit and
    max |q̇| / limit (0 where the URDF has no limit); ``first_violation``: point index
    or -1; ``time_scale``: smallest k ≥ 1 that brings the path within the limits when
    played k times slower (inf if none does).
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    efforts: np.ndarray
    joint_names: list
    peak_effort_ratio: np.ndarray
    peak_velocity_ratio: np.ndarray
    within_limits: bool
    first_violation: int
    violation: str
    time_scale: float
    message: str


class DynamicsResult(NamedTuple):
    """Task-space dynamics of one state (compute_dynamics).

    ``mass_matrix`` (n, n) D(q) + I_a (payload included); ``coriolis_matrix`` (n, n)
    C(q, q̇), Christoffel form; ``velocity`` (n,) h = C q̇; ``gravity`` (n,) g(q);
    ``jacobian`` of the tip origin, rows in the ``jacobian.frame`` axes;
    ``bias_acceleration`` (6,) J̇q̇ in the same axes; ``task_inertia`` (6, 6)
    Λ = (J (D + I_a)⁻¹ Jᵀ)⁻¹. ``message``: the node's note (e.g. a damped inverse).
    """

    mass_matrix: np.ndarray
    coriolis_matrix: np.ndarray
    velocity: np.ndarray
    gravity: np.ndarray
    jacobian: JacobianResult
    bias_acceleration: np.ndarray
    task_inertia: np.ndarray
    joint_names: list
    message: str
    tip_pose: np.ndarray = np.eye(4)  # (4, 4) tip frame in base_link at the same state


class ModelResult(NamedTuple):
    """The node's model (get_model, ~/model): chain, limits (±inf: none), frames, payload.

    Arrays (n,) in ``joint_names`` (chain) order; ``payload`` None or (frame, mass [kg],
    com (3,) [m], inertia about the com (3, 3) [kg m²]); ``generation`` +1 with every
    model or payload change.
    """

    robot_name: str
    base_link: str
    tip_link: str
    joint_names: list
    joint_types: list
    position_lower: np.ndarray
    position_upper: np.ndarray
    velocity_limits: np.ndarray
    effort_limits: np.ndarray
    acceleration_limits: np.ndarray
    armature: np.ndarray
    frames: list
    payload: Optional[tuple]
    total_mass: float
    source: str
    generation: int


class RetimeResult(NamedTuple):
    """A retimed trajectory (retime_trajectory): N points at the sample period, chain order.

    ``times`` (N,) [s]; ``positions``, ``velocities``, ``accelerations``, ``efforts``
    (N, n); ``duration`` [s]; peak ratios (n,) of |value| / its (scaled) limit over the
    points (``peak_acceleration_ratio`` empty without acceleration limits); ``binding``
    per point the limit within 0.5 % of its bound, '' where none.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    efforts: np.ndarray
    joint_names: list
    duration: float
    peak_effort_ratio: np.ndarray
    peak_velocity_ratio: np.ndarray
    peak_acceleration_ratio: np.ndarray
    binding: list
    message: str


class PayloadEstimateResult(NamedTuple):
    """An identified payload (identify_payload).

    ``mass`` [kg], ``com`` (3,) [m] in ``frame`` coordinates, ``inertia`` (3, 3) about
    the com in frame axes [kg m²]; ``standard_deviation`` (10,) of [m, m c, I about the
    frame origin]; ``viscous_friction``, ``coulomb_friction`` (n,) when fitted, else
    empty; ``applied``: set as the node's payload.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    standard_deviation: np.ndarray
    residual_rms: float
    condition_number: float
    samples: int
    viscous_friction: np.ndarray
    coulomb_friction: np.ndarray
    applied: bool
    message: str


class Stamped(NamedTuple):
    """An output topic's value as numpy, with its frame and stamp [ns].

    ``value``: (4, 4) pose of ``frame``'s child in ``frame`` (~/ee_pose); (6,) twist
    ``[v ω]`` or wrench ``[f τ]`` in ``frame`` axes; (n,) efforts in ``joint_names``
    order (then ``frame`` is empty).
    """

    value: np.ndarray
    frame: str
    stamp_ns: int
    joint_names: Optional[list] = None


# ----------------------------------------------------------- small helpers


def stamp_ns(stamp):
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _floats(array):
    return np.ascontiguousarray(array, dtype=np.float64).ravel().tolist()


def _matrix(values, rows, cols, name):
    if len(values) != rows * cols:
        raise ValueError(f"{name}: expected {rows * cols} values ({rows} x {cols} row-major), "
                         f"got {len(values)}")
    return np.array(values, dtype=np.float64).reshape(rows, cols)


def _vector3(value, name):
    return fixed_shape(value, (3,), name).tolist()


def _set_xyz(msg, values):
    msg.x, msg.y, msg.z = float(values[0]), float(values[1]), float(values[2])


def _fill_wrench(msg, wrench, name):
    F = fixed_shape(wrench, (6,), name).tolist()
    _set_xyz(msg.force, F[:3])
    _set_xyz(msg.torque, F[3:])


def fill_joint_state(msg, joint_names, q=None, qd=None, name="q"):
    """Fill a request's JointState with ``q`` (n,) (and ``qd`` (n,)) named ``joint_names``.

    ``q`` None leaves it empty: the node then uses its latest joint_states (and ``qd``
    must be None too). Returns ``msg``.
    """
    if q is None:
        if qd is not None:
            raise ValueError("qd: given without q (an empty joint state means the node's "
                             "latest joint_states, velocities included)")
        return msg
    if joint_names is None:
        raise ValueError(f"{name}: given, but the chain's joint names are unknown")
    n = len(joint_names)
    msg.name = list(joint_names)
    msg.position = joint_vector(q, n, name, allow_batch=False).tolist()
    if qd is not None:
        msg.velocity = joint_vector(qd, n, "qd", allow_batch=False).tolist()
    return msg


def transform_msg(T, msg=None):
    """Fill (or make) a geometry_msgs/Transform from a 4x4 rigid transform."""
    msg = Transform() if msg is None else msg
    T = homogeneous(T, "transform")
    _set_xyz(msg.translation, T[:3, 3].tolist())
    r = msg.rotation
    r.x, r.y, r.z, r.w = quaternion_from_matrix(T[:3, :3]).tolist()
    return msg


def pose_of(pose, name="pose"):
    """Return the 4x4 transform of a geometry_msgs/Pose."""
    p, o = pose.position, pose.orientation
    return pose_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w], name)


def _twist6(twist):
    return np.array([twist.linear.x, twist.linear.y, twist.linear.z,
                     twist.angular.x, twist.angular.y, twist.angular.z])


# ----------------------------------------------------- compute_jacobian


def jacobian_result(msg, pose=None):
    """Return a :class:`JacobianResult` of a manip_dynamics_interfaces/Jacobian message."""
    names = list(msg.joint_names)
    J = _matrix(msg.data, 6, len(names), "jacobian.data")
    p = msg.reference_point
    return JacobianResult(J, names, msg.header.frame_id, msg.base_frame, msg.tip_frame,
                          np.array([p.x, p.y, p.z]), pose, float(msg.manipulability),
                          float(msg.condition_number), stamp_ns(msg.header.stamp))


def compute_jacobian_request(joint_names=None, q=None, tip_frame="", axes="", point=None):
    """Return a ComputeJacobian request.

    Args:
        joint_names: order of ``q``; needed only with ``q``.
        q: (n,) joint positions, or None for the node's latest joint_states.
        tip_frame: the frame whose motion J describes; "" → the node's tip_link.
        axes: frame whose axes the rows are in; "" → base frame; tip_frame → T6 Jacobian.
        point: (3,) point fixed in tip_frame, in its coordinates [m]; None → its origin.

    """
    request = ComputeJacobian.Request(tip_frame=tip_frame, reference_frame=axes)
    fill_joint_state(request.joint_state, joint_names, q)
    if point is not None:
        _set_xyz(request.reference_point, _vector3(point, "point"))
    return request


def compute_jacobian_result(response):
    """Return the :class:`JacobianResult` of a ComputeJacobian response (pose included)."""
    return jacobian_result(response.jacobian, pose_of(response.tip_pose, "tip_pose"))


# ------------------------------------------- transform_differential_motion


def transform_differential_motion_request(motion, source_frame="", target_frame="",
                                          transform=None, joint_names=None, q=None):
    """Return a TransformDifferentialMotion request.

    Args:
        motion: (6,) D = [dx dy dz δx δy δz] in ``source_frame`` [m, rad].
        source_frame, target_frame: model frames; both or neither.
        transform: (4, 4) pose of the target frame in the source frame, used when both
            frame names are empty.
        joint_names, q: the configuration placing the frames (None → latest joint_states).

    """
    D = fixed_shape(motion, (6,), "motion")
    if bool(source_frame) != bool(target_frame):
        raise ValueError("source_frame, target_frame: name both frames or neither (then "
                         "transform is used)")
    if not source_frame and transform is None:
        raise ValueError("transform: expected a 4x4 transform when no frames are named, "
                         "got None")
    if source_frame and transform is not None:
        raise ValueError("transform: given together with frame names; give one or the other")
    request = TransformDifferentialMotion.Request(source_frame=source_frame,
                                                  target_frame=target_frame)
    fill_twist(request.motion, D)
    if transform is not None:
        transform_msg(transform, request.transform)
    fill_joint_state(request.joint_state, joint_names, q)
    return request


def transform_differential_motion_result(response):
    """Return the :class:`MotionResult` of a TransformDifferentialMotion response."""
    return MotionResult(_twist6(response.motion),
                        _matrix(response.motion_transform, 6, 6, "motion_transform"),
                        _matrix(response.delta_source, 4, 4, "delta_source"),
                        _matrix(response.delta_target, 4, 4, "delta_target"))


# --------------------------------------------- twist_to_joint_velocities


def twist_to_joint_velocities_request(twist, axes="", joint_names=None, q=None,
                                      damping=0.0, tip_frame="", point=None):
    """Return a TwistToJointVelocities request.

    Args:
        twist: (6,) desired [v ω] of ``tip_frame`` [m/s, rad/s] in ``axes`` axes.
        axes: "" → base frame.
        joint_names, q: configuration (None → latest joint_states).
        damping: λ ≥ 0 of the damped least squares; 0 → pseudo-inverse.
        tip_frame: the commanded frame, "" → tip_link.
        point: (3,) point of tip_frame whose velocity ``v`` is, in its coordinates.

    """
    damping = float(damping)
    if not math.isfinite(damping) or damping < 0.0:
        raise ValueError(f"damping: expected a finite value >= 0, got {damping}")
    request = TwistToJointVelocities.Request(damping=damping, tip_frame=tip_frame)
    request.twist.header.frame_id = axes
    fill_twist(request.twist.twist, fixed_shape(twist, (6,), "twist"))
    fill_joint_state(request.joint_state, joint_names, q)
    if point is not None:
        _set_xyz(request.reference_point, _vector3(point, "point"))
    return request


def twist_to_joint_velocities_result(response):
    """Return the :class:`JointVelocitiesResult` of a TwistToJointVelocities response."""
    return JointVelocitiesResult(np.array(response.velocities, dtype=np.float64),
                                 list(response.joint_names), float(response.manipulability),
                                 bool(response.near_singular))


# ------------------------------------------------------ inverse_dynamics


def _optional_joints(value, n, name):
    """Return ``value`` as a finite float list, or [] for None; n None: any length."""
    if value is None:
        return []
    array = as_float_array(value, name)
    if array.ndim != 1 or (n is not None and array.shape[0] != n):
        expected = f"({n},)" if n is not None else "(n,)"
        raise ValueError(f"{name}: expected shape {expected}, got shape {array.shape}")
    return require_finite(array, name).tolist()


def inverse_dynamics_request(q=None, qd=None, qdd=None, joint_names=None, tip_wrench=None,
                             tip_wrench_frame=""):
    """Return an InverseDynamics request.

    Args:
        q, qd, qdd: (n,) positions, velocities, accelerations in ``joint_names`` order
            (None: q and qd from the node's latest joint_states, qd zeros if it had none;
            qdd zeros).
        joint_names: order of the arrays and of the reply; None → chain order.
        tip_wrench: (6,) [f τ] the tip applies to the environment, at the tip origin [N, N·m].
        tip_wrench_frame: axes of tip_wrench, "" → base frame, or the tip frame.

    """
    n = len(joint_names) if joint_names is not None else None
    arrays = [_optional_joints(v, n, name) for v, name in ((q, "q"), (qd, "qd"), (qdd, "qdd"))]
    lengths = {len(a) for a in arrays if a}
    if len(lengths) > 1:
        raise ValueError(f"q, qd, qdd: expected the same length, got "
                         f"{[len(a) for a in arrays]}")
    request = InverseDynamics.Request(joint_names=list(joint_names or []),
                                      positions=arrays[0], velocities=arrays[1],
                                      accelerations=arrays[2],
                                      tip_wrench_frame=tip_wrench_frame)
    if tip_wrench is not None:
        _fill_wrench(request.tip_wrench, tip_wrench, "tip_wrench")
    return request


def inverse_dynamics_result(response):
    """Return the :class:`InverseDynamicsResult` of an InverseDynamics response."""
    names = list(response.joint_names)
    n = len(names)
    efforts, inertial, velocity, gravity, external = (
        np.array(values, dtype=np.float64) for values in (
            response.efforts, response.inertial_efforts, response.velocity_efforts,
            response.gravity_efforts, response.external_efforts))
    return InverseDynamicsResult(efforts, inertial, velocity, gravity, external,
                                 _matrix(response.mass_matrix, n, n, "mass_matrix"), names)


# ----------------------------------------------------------- set_payload


def set_payload_request(mass, com=(0.0, 0.0, 0.0), inertia=None, frame=""):
    """Return a SetPayload request: a rigid load fixed to ``frame`` ("" → tip_link).

    Args:
        mass: m ≥ 0 [kg]; 0 removes the payload.
        com: (3,) centre of mass in ``frame`` coordinates [m].
        inertia: (3, 3) symmetric inertia about the com, in ``frame`` axes [kg·m²];
            None → zeros (a point mass).

    """
    mass = float(mass)
    if not math.isfinite(mass) or mass < 0.0:
        raise ValueError(f"mass: expected a finite value >= 0, got {mass}")
    M = np.zeros((3, 3)) if inertia is None else fixed_shape(inertia, (3, 3), "inertia")
    if not np.allclose(M, M.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(M).max()))):
        raise ValueError(f"inertia: expected a symmetric 3x3 matrix, got {M.tolist()}")
    request = SetPayload.Request(frame=frame)
    msg = request.inertia
    msg.m = mass
    _set_xyz(msg.com, _vector3(com, "com"))
    msg.ixx, msg.ixy, msg.ixz = float(M[0, 0]), float(M[0, 1]), float(M[0, 2])
    msg.iyy, msg.iyz, msg.izz = float(M[1, 1]), float(M[1, 2]), float(M[2, 2])
    return request


# ------------------------------------------------------ check_trajectory


def _duration(msg, seconds):
    nanoseconds = round(seconds * 1e9)
    msg.sec, msg.nanosec = divmod(nanoseconds, 1_000_000_000)


def check_trajectory_request(times, positions, velocities=None, accelerations=None,
                             joint_names=None, tip_wrench=None, tip_wrench_frame=""):
    """Return a CheckTrajectory request.

    Args:
        times: (N,) time_from_start of each point [s], increasing, ≥ 0.
        positions: (N, n) joint positions per point, in ``joint_names`` order.
        velocities, accelerations: (N, n) or None (then the node derives them from the
            positions and times); velocities without accelerations is allowed.
        joint_names: column order; None → chain order (n must be the chain's).
        tip_wrench: (6,) [f τ] constant wrench the tip applies [N, N·m]; None → zero.
        tip_wrench_frame: axes of tip_wrench, "" → base frame, or the tip frame.

    """
    t = as_float_array(times, "times")
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"times: expected shape (N,) with N >= 1, got shape {t.shape}")
    require_finite(t, "times")
    if np.any(t < 0.0) or np.any(np.diff(t) <= 0.0):
        raise ValueError(f"times: expected increasing values >= 0, got {t.tolist()}")
    N = t.size
    P = as_float_array(positions, "positions")
    if joint_names is None and P.ndim != 2:
        raise ValueError(f"positions: expected shape (N, n), got shape {P.shape}")
    n = len(joint_names) if joint_names is not None else P.shape[1]
    P = fixed_shape(P, (N, n), "positions")
    V = None if velocities is None else fixed_shape(velocities, (N, n), "velocities")
    A = None if accelerations is None else fixed_shape(accelerations, (N, n), "accelerations")
    request = CheckTrajectory.Request(tip_wrench_frame=tip_wrench_frame)
    trajectory = request.trajectory
    trajectory.joint_names = list(joint_names or [])
    points = [JointTrajectoryPoint() for _ in range(N)]
    for field, values in (("positions", P), ("velocities", V), ("accelerations", A)):
        if values is not None:  # rows as slices of one array.array: no per-point numpy call
            set_point_rows(points, field, values)
    for point, seconds in zip(points, t.tolist()):
        _duration(point.time_from_start, seconds)
    trajectory.points = points
    if tip_wrench is not None:
        _fill_wrench(request.tip_wrench, tip_wrench, "tip_wrench")
    return request


_Rows = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list]


def _trajectory_rows(trajectory) -> _Rows:
    """Return (times (N,), positions, velocities, accelerations, efforts (N, n), names).

    Of a reply's trajectory_msgs/JointTrajectory whose every point carries every field.
    """
    names = list(trajectory.joint_names)
    n = len(names)
    points = trajectory.points

    def stacked(field):
        rows = point_rows(points, field)  # (N, m) from the rows' bytes when all of one length
        if isinstance(rows, np.ndarray) and rows.shape[1] == n:
            return rows.copy()  # writable (the joined bytes are not)
        for k, row in enumerate(rows):
            if len(row) != n:
                raise ValueError(f"trajectory.points[{k}].{field}: expected {n} values, "
                                 f"got {len(row)}")
        return np.array(rows, dtype=np.float64).reshape(len(points), n)

    times = np.array([d.sec + d.nanosec * 1e-9 for d in (p.time_from_start for p in points)])
    return (times, stacked("positions"), stacked("velocities"), stacked("accelerations"),
            stacked("effort"), names)


def check_trajectory_result(response):
    """Return the :class:`TrajectoryCheckResult` of a CheckTrajectory response."""
    return TrajectoryCheckResult(
        *_trajectory_rows(response.trajectory),
        np.array(response.peak_effort_ratio, dtype=np.float64),
        np.array(response.peak_velocity_ratio, dtype=np.float64), bool(response.within_limits),
        int(response.first_violation), response.violation, float(response.time_scale),
        response.message)


# ------------------------------------------------------ compute_dynamics


def compute_dynamics_request(joint_names=None, q=None, qd=None, tip_frame="",
                             reference_frame=""):
    """Return a ComputeDynamics request.

    Args:
        joint_names, q, qd: the state ((n,) each); q None → the node's latest joint_states.
        tip_frame: "" → tip_link.
        reference_frame: axes of the task-space quantities; "" → base frame.

    """
    request = ComputeDynamics.Request(tip_frame=tip_frame, reference_frame=reference_frame)
    fill_joint_state(request.joint_state, joint_names, q, qd)
    return request


def compute_dynamics_result(response):
    """Return the :class:`DynamicsResult` of a ComputeDynamics response."""
    names = list(response.joint_names)
    n = len(names)
    return DynamicsResult(
        _matrix(response.mass_matrix, n, n, "mass_matrix"),
        _matrix(response.coriolis_matrix, n, n, "coriolis_matrix"),
        np.array(response.velocity_efforts, dtype=np.float64),
        np.array(response.gravity_efforts, dtype=np.float64),
        jacobian_result(response.jacobian), np.array(response.bias_acceleration,
                                                     dtype=np.float64),
        _matrix(response.task_inertia, 6, 6, "task_inertia"), names, response.message,
        pose_of(response.tip_pose, "tip_pose"))


# ------------------------------------------------------ set_payload, get_model


def set_payload_result(response):
    """Return the node's word on what the robot carries now (a set_payload response)."""
    return response.message


def get_model_request():
    """Return a GetModel request (it has no fields)."""
    return GetModel.Request()


def get_model_result(response):
    """Return the :class:`ModelResult` of a GetModel response or a ModelInfo message."""
    def array(values):
        return np.array(values, dtype=np.float64)
    i = response.payload
    payload = None if not response.payload_frame else (
        response.payload_frame, float(i.m), np.array([i.com.x, i.com.y, i.com.z]),
        np.array([[i.ixx, i.ixy, i.ixz], [i.ixy, i.iyy, i.iyz], [i.ixz, i.iyz, i.izz]]))
    return ModelResult(
        response.robot_name, response.base_link, response.tip_link,
        list(response.joint_names), list(response.joint_types),
        array(response.position_lower), array(response.position_upper),
        array(response.velocity_limits), array(response.effort_limits),
        array(response.acceleration_limits), array(response.armature), list(response.frames),
        payload, float(response.total_mass), response.source, int(response.generation))


# ------------------------------------------------------ retime_trajectory


def _scaling(value, name):
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name}: expected a value in (0, 1] (0 means 1), got {value}")
    return value


def retime_trajectory_request(positions, times=None, joint_names=None, velocity_scaling=0.0,
                              acceleration_scaling=0.0, effort_scaling=0.0, tip_wrench=None,
                              tip_wrench_frame="", sample_period=0.0):
    """Return a RetimeTrajectory request: the path through the waypoints ``positions``.

    Args:
        positions: (K, n) waypoints, K >= 2, in ``joint_names`` order.
        times: (K,) their time_from_start [s] or None (zeros: the path parameter is then
            the joint-space distance; increasing times are used as the path parameter).
        joint_names: column order; None → chain order.
        velocity_scaling, acceleration_scaling, effort_scaling: fractions of the limits in
            (0, 1]; 0 → 1.
        tip_wrench: (6,) [f τ] constant wrench the tip applies [N, N·m]; None → zero.
        tip_wrench_frame: axes of tip_wrench, "" → base frame, or the tip frame.
        sample_period: seconds between the reply's points; 0 → 0.01.

    """
    P = as_float_array(positions, "positions")
    if P.ndim != 2 or P.shape[0] < 2:
        raise ValueError(f"positions: expected shape (K, n) with K >= 2, got shape {P.shape}")
    require_finite(P, "positions")
    if joint_names is not None:
        P = fixed_shape(P, (P.shape[0], len(joint_names)), "positions")
    K = P.shape[0]
    if times is not None:
        t = fixed_shape(times, (K,), "times")
        if np.any(t < 0.0):
            raise ValueError(f"times: expected values >= 0, got {t.tolist()}")
    period = float(sample_period)
    if not math.isfinite(period) or period < 0.0:
        raise ValueError(f"sample_period: expected a finite value >= 0, got {period}")
    request = RetimeTrajectory.Request(
        velocity_scaling=_scaling(velocity_scaling, "velocity_scaling"),
        acceleration_scaling=_scaling(acceleration_scaling, "acceleration_scaling"),
        effort_scaling=_scaling(effort_scaling, "effort_scaling"),
        tip_wrench_frame=tip_wrench_frame, sample_period=period)
    request.trajectory.joint_names = list(joint_names or [])
    points = [JointTrajectoryPoint() for _ in range(K)]
    set_point_rows(points, "positions", P)
    if times is not None:
        for point, seconds in zip(points, t.tolist()):
            _duration(point.time_from_start, seconds)
    request.trajectory.points = points
    if tip_wrench is not None:
        _fill_wrench(request.tip_wrench, tip_wrench, "tip_wrench")
    return request


def retime_trajectory_result(response):
    """Return the :class:`RetimeResult` of a RetimeTrajectory response."""
    return RetimeResult(
        *_trajectory_rows(response.trajectory), float(response.duration),
        np.array(response.peak_effort_ratio, dtype=np.float64),
        np.array(response.peak_velocity_ratio, dtype=np.float64),
        np.array(response.peak_acceleration_ratio, dtype=np.float64), list(response.binding),
        response.message)


# ------------------------------------------------------ identify_payload


def identify_payload_request(frame="", window=0.0, inertia=False, friction=False, apply=False):
    """Return an IdentifyPayload request.

    Args:
        frame: the frame the load is fixed to; "" → tip_link.
        window: seconds of the newest buffered joint_states to fit; 0 → all buffered.
        inertia: also fit the inertia tensor (needs an exciting motion).
        friction: also fit viscous and Coulomb friction per joint (reported only).
        apply: on success, set the result as the node's payload.

    """
    window = float(window)
    if not math.isfinite(window) or window < 0.0:
        raise ValueError(f"window: expected a finite value >= 0 [s], got {window}")
    return IdentifyPayload.Request(frame=frame, window=window, inertia=bool(inertia),
                                   friction=bool(friction), apply=bool(apply))


def identify_payload_result(response):
    """Return the :class:`PayloadEstimateResult` of an IdentifyPayload response."""
    i = response.inertia
    return PayloadEstimateResult(
        float(i.m), np.array([i.com.x, i.com.y, i.com.z]),
        np.array([[i.ixx, i.ixy, i.ixz], [i.ixy, i.iyy, i.iyz], [i.ixz, i.iyz, i.izz]]),
        np.array(response.standard_deviation, dtype=np.float64), float(response.residual_rms),
        float(response.condition_number), int(response.samples),
        np.array(response.viscous_friction, dtype=np.float64),
        np.array(response.coulomb_friction, dtype=np.float64), bool(response.applied),
        response.message)


# ------------------------------------------------------------- outputs


def pose_stamped_reading(msg):
    """Return ~/ee_pose as :class:`Stamped`: the 4x4 tip pose in ``frame`` (base)."""
    return Stamped(pose_of(msg.pose), msg.header.frame_id, stamp_ns(msg.header.stamp))


def twist_stamped_reading(msg):
    """Return a TwistStamped as :class:`Stamped`: [v ω] (6,) in ``frame`` axes."""
    return Stamped(_twist6(msg.twist), msg.header.frame_id, stamp_ns(msg.header.stamp))


def wrench_stamped_reading(msg):
    """Return a WrenchStamped as :class:`Stamped`: [f τ] (6,) in ``frame`` axes."""
    f, t = msg.wrench.force, msg.wrench.torque
    return Stamped(np.array([f.x, f.y, f.z, t.x, t.y, t.z]), msg.header.frame_id,
                   stamp_ns(msg.header.stamp))


def efforts_reading(msg):
    """Return a JointState's efforts (n,) as :class:`Stamped` with its joint names."""
    return Stamped(np.array(msg.effort, dtype=np.float64), msg.header.frame_id,
                   stamp_ns(msg.header.stamp), list(msg.name))
