"""The node's services: each a plain function and one entry of :data:`SERVICES`.

``function(robot, latest, request, response)``: ``robot`` a
:class:`manip_dynamics.ros.robot.Robot`, ``latest`` the latest accepted
sensor_msgs/JointState (or None), ``request``/``response`` the service's
messages. The function fills ``response`` and returns nothing (or a note for
``message``, e.g. that a result was damped; success stays true), or raises
ValueError whose message names the field and the problem; :func:`answer` turns
that into ``success``/``message`` (every request is answered). A result that is
not finite (finite but huge inputs) is refused, never returned. A function that
changes the robot returns the new Robot instead (set_payload; identify_payload
with ``apply``), which the node makes current in one assignment.

To add a service (``tests/test_interfaces.py`` checks each step for every .srv):

1. its .srv in manip_dynamics_interfaces/srv and its line in that package's
   CMakeLists.txt; the service's name is the type's name in snake_case
   (ComputeJacobian -> compute_jacobian);
2. its function here and one :class:`Service` entry in :data:`SERVICES` (name, type,
   function, the warm-up requests that reach each of its kernels at q = 0);
3. the client's method of the same name in :mod:`manip_dynamics.client`, its
   conversions in :mod:`manip_dynamics.msg_adapters.client_messages`
   (``<name>_request``, ``<name>_result``);
4. its row and section in docs/node.md, and its test.
"""

import math
from typing import Any, Callable, NamedTuple

import numpy as np
from geometry_msgs.msg import Transform
from manip_dynamics_interfaces.srv import (CheckTrajectory, ComputeDynamics, ComputeJacobian,
                                           GetModel, IdentifyPayload, InverseDynamics,
                                           RetimeTrajectory, SetPayload,
                                           TransformDifferentialMotion, TwistToJointVelocities)
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from .. import differential, dynamics, identification, task_space, trajectory
from .. import payload as load
from .. import kinematics as kin
from ..checks import finite_result, number_vector
from ..model import Model
from ..msg_adapters.geometry import (fill_twist, motion_of, pose_msg, transform_of, vector_of,
                                     wrench_of)
from ..msg_adapters.jacobian import jacobian_msg
from ..msg_adapters.joint_state import is_empty
from ..msg_adapters.model_info import fill_model_info
from ..msg_adapters.trajectory import fill_trajectory, trajectory_fields, trajectory_msg
from .robot import Payload


def answer(function, robot, latest, request, response):
    """Run a service function; set ``response.success`` and ``.message``; return the error.

    Returns None, or the text of an unexpected exception (a bug: answered as "internal
    error: ...", for the caller to log). A ValueError is a refusal, not an error.
    """
    try:
        note = function(robot, latest, request, response)  # a note, None, or a new Robot
        response.success = True
        response.message = note if isinstance(note, str) else response.message or ""
    except ValueError as exc:
        response.success, response.message = False, str(exc)
    except Exception as exc:  # a bug: answer, and keep serving
        response.success = False
        response.message = f"internal error: {type(exc).__name__}: {exc}"
        return response.message
    return None


def _state(robot, latest, joint_state, what="joint_state"):
    """Return (q, qd or None, stamp) from a request's JointState, or the latest if empty."""
    if is_empty(joint_state):
        if latest is None:
            raise ValueError(f"{what}: empty, and no joint_states received yet")
        q, qd = robot.reader.read(latest, "latest joint_states")
        return q, qd, latest.header.stamp
    q, qd = robot.reader.read(joint_state, what)
    return q, qd, joint_state.header.stamp


def _frame_name(model, name, what, default):
    """Return ``name`` (or ``default`` if empty), checked to be a frame of the model."""
    name = name or default
    model.frame(name, what)
    return name


def transform_differential_motion(robot, latest, request, response):
    """Answer a motion D given in one frame as seen in another: ᵀD = M(T) D, and both Δ."""
    model = robot.model
    D = motion_of(request.motion, "motion")
    source, target = request.source_frame, request.target_frame
    if not source and not target:
        T = transform_of(request.transform, "transform")
    elif not source or not target:
        empty = "source_frame" if not source else "target_frame"
        raise ValueError(f"{empty}: empty while the other frame is named; name both frames "
                         f"or neither (then transform is used)")
    else:
        if request.transform != Transform():
            raise ValueError("transform: given (not the identity) while source_frame and "
                             "target_frame are named too, which is ambiguous; name both "
                             "frames or give the transform with both frame names empty")
        model.frame(source, "source_frame")
        model.frame(target, "target_frame")
        # Rigidly connected frames need no joint positions.
        rigid = model.frames[source].body == model.frames[target].body
        q = None if rigid else _state(robot, latest, request.joint_state)[0]
        T = kin.pose_between(model, q, source, target)
    # Computed in the kernels: a huge transform overflows to inf, caught here.
    D_target, M = differential.transform_motion_and_matrix(D, T)
    finite_result(D_target, "motion")  # not finite if any entry of M is not
    fill_twist(response.motion, D_target)
    deltas = differential.delta_matrix(np.stack([D, D_target]))
    response.delta_source, response.delta_target = deltas[0].ravel(), deltas[1].ravel()
    response.motion_transform = M.ravel()


def compute_jacobian(robot, latest, request, response):
    """Answer the Jacobian of any frame, rows in any frame's axes, about any point."""
    model = robot.model
    q, _, stamp = _state(robot, latest, request.joint_state)
    tip = _frame_name(model, request.tip_frame, "tip_frame", model.tip_link)
    axes = _frame_name(model, request.reference_frame, "reference_frame", model.base_link)
    point = vector_of(request.reference_point, "reference_point")
    try:
        state = kin.frame_state(model, q, tip, axes, point)
    except ValueError as exc:  # the library names its argument point: the request's field
        if str(exc).startswith("point:"):
            raise ValueError(f"reference_{exc}") from None
        raise
    # manipulability is NaN if J is not finite; condition_number is inf at a singularity,
    # by contract.
    jacobian_msg(state.jacobian_axes, model.joint_names, model.base_link, tip, axes, point,
                 finite_result(state.manipulability, "jacobian"), state.condition_number,
                 stamp, response.jacobian)
    pose_msg(finite_result(state.pose, "tip_pose"), response.tip_pose)


def twist_to_joint_velocities(robot, latest, request, response):
    """Answer the joint rates q̇ with J q̇ = twist by damped least squares (joint_rates checks λ).

    J is the Jacobian of ``tip_frame`` (empty: tip_link) about ``reference_point`` (in
    tip_frame coordinates), rows in the axes of ``twist.header.frame_id`` (empty: base).
    """
    model = robot.model
    tip = _frame_name(model, request.tip_frame, "tip_frame", model.tip_link)
    axes = _frame_name(model, request.twist.header.frame_id, "twist.header.frame_id",
                       model.base_link)
    point = vector_of(request.reference_point, "reference_point")
    xdot = motion_of(request.twist.twist, "twist.twist")
    q, _, _ = _state(robot, latest, request.joint_state)
    J = kin.jacobian(model, q, tip, axes, point)
    result = kin.joint_rates(J, xdot, damping=request.damping)
    response.joint_names = list(model.joint_names)
    response.velocities = finite_result(result.velocities, "velocities").tolist()
    response.manipulability = float(result.manipulability)
    response.near_singular = bool(result.near_singular)


def inverse_dynamics(robot, latest, request, response):
    """Answer τ = (D(q) + I_a) q̈ + h(q, q̇) + g(q) + Jᵀ F, its parts and D(q), in given order."""
    model = robot.model
    n = model.n
    order = model.joint_order(request.joint_names, "joint_names")
    names = list(request.joint_names) or list(model.joint_names)
    reordered = bool(len(request.joint_names))
    each = " (one per joint, in joint_names order)"

    def chain_order(values, field):
        if len(values) == n and not all(map(math.isfinite, values)):
            i = next(i for i, value in enumerate(values) if not math.isfinite(value))
            raise ValueError(f"{field}: expected finite values, got {values[i]} at index {i} "
                             f"(joint '{names[i]}')")
        array = number_vector(values, field, n, each)
        return array[order] if reordered else array

    state = None
    if not len(request.positions) or not len(request.velocities):
        if latest is not None:
            state = robot.reader.read(latest, "latest joint_states")
        elif not len(request.positions):
            raise ValueError("positions: empty, and no joint_states received yet")
    q = chain_order(request.positions, "positions") if len(request.positions) else state[0]
    if len(request.velocities):
        qd = chain_order(request.velocities, "velocities")
    else:
        qd = state[1] if state is not None and state[1] is not None else np.zeros(n)
    qdd = (chain_order(request.accelerations, "accelerations")
           if len(request.accelerations) else np.zeros(n))
    frame = request.tip_wrench_frame
    _tip_wrench_axes(model, frame)
    wrench = wrench_of(request.tip_wrench, "tip_wrench")
    terms = dynamics.inverse_dynamics_terms(
        model, q, qd, qdd, gravity=robot.parameters["gravity"],
        armature=robot.parameters["actuator_inertia"], wrench=wrench,
        wrench_frame=model.tip_link, wrench_axes=frame or model.base_link)
    finite_result(terms.total, "efforts")  # not finite if any entry of D(q) is not either
    mass = terms.mass_matrix  # D(q) without I_a, as the reply's field says
    if reordered:  # back into the request's joint order
        inverse = np.argsort(order)
        terms = [values[inverse] for values in terms[:5]]
        mass = mass[np.ix_(inverse, inverse)]
    response.joint_names = names
    response.efforts = terms[0].tolist()
    response.inertial_efforts = terms[1].tolist()
    response.velocity_efforts = terms[2].tolist()
    response.gravity_efforts = terms[3].tolist()
    response.external_efforts = terms[4].tolist()
    response.mass_matrix = mass.ravel().tolist()


def _tip_wrench_axes(model, frame):
    """Return the axes of a request's tip_wrench: '' → base_link, or the tip frame."""
    if frame not in ("", model.tip_link):
        raise ValueError(f"tip_wrench_frame: expected '' (base axes) or the tip frame "
                         f"'{model.tip_link}', got '{frame}'")
    return frame or model.base_link


def check_trajectory(robot, latest, request, response):
    """Answer τ per point of a trajectory (as inverse_dynamics would), its limits, time scale.

    The reply's trajectory is the request's own message, joint_names in chain order and
    each point's positions, velocities, accelerations (given or computed) and effort in
    that order; time_from_start unchanged.
    """
    model = robot.model
    axes = _tip_wrench_axes(model, request.tip_wrench_frame)
    wrench = wrench_of(request.tip_wrench, "tip_wrench")
    msg = request.trajectory
    most = robot.parameters["max_trajectory_points"]
    if len(msg.points) > most:
        raise ValueError(f"trajectory.points: {len(msg.points)} points, more than "
                         f"max_trajectory_points = {most}")
    names, times, positions, velocities, accelerations = trajectory_fields(msg)
    t, q, qd, qdd = trajectory.trajectory_arrays(model, names, times, positions, velocities,
                                                 accelerations, "trajectory")
    result = trajectory.check_trajectory(
        model, t, q, qd, qdd, gravity=robot.parameters["gravity"],
        armature=robot.parameters["actuator_inertia"],
        wrench=wrench if wrench.any() else None, wrench_frame=model.tip_link, wrench_axes=axes)
    finite_result(result.effort, "trajectory.points.effort")
    in_order = not names or names == list(model.joint_names)
    keep = [field for field, given in (("positions", True), ("velocities", qd is not None),
                                       ("accelerations", qdd is not None)) if given and in_order]
    response.trajectory = fill_trajectory(msg, model.joint_names, result.q, result.qd,
                                          result.qdd, result.effort, keep)
    response.peak_effort_ratio = result.peak_effort_ratio.tolist()
    response.peak_velocity_ratio = result.peak_velocity_ratio.tolist()
    response.within_limits = bool(result.within_limits)
    response.first_violation = int(result.first_violation)
    response.violation = result.violation
    response.time_scale = float(result.time_scale)


def compute_dynamics(robot, latest, request, response):
    """Answer the joint- and task-space dynamics of one state (task_space.task_dynamics).

    Velocities absent from the state (a request or latest joint_states without them) are
    zeros: C, h and J̇q̇ are then those of the arm at rest. Returns the damping note of Λ.
    """
    model = robot.model
    q, qd, stamp = _state(robot, latest, request.joint_state)
    qd = np.zeros(model.n) if qd is None else qd
    frame = _frame_name(model, request.tip_frame, "tip_frame", model.tip_link)
    axes = _frame_name(model, request.reference_frame, "reference_frame", model.base_link)
    result = task_space.task_dynamics(model, q, qd, frame, axes, robot.parameters["gravity"],
                                      robot.parameters["actuator_inertia"])
    for field in ("mass_matrix", "coriolis_matrix", "velocity_efforts", "gravity_efforts",
                  "jacobian", "bias_acceleration", "task_inertia"):
        finite_result(getattr(result, field), field)
    manipulability, condition = kin.jacobian_measures(result.jacobian)
    response.joint_names = list(model.joint_names)
    response.mass_matrix = result.mass_matrix.ravel().tolist()
    response.coriolis_matrix = result.coriolis_matrix.ravel().tolist()
    response.velocity_efforts = result.velocity_efforts.tolist()
    response.gravity_efforts = result.gravity_efforts.tolist()
    jacobian_msg(result.jacobian, model.joint_names, model.base_link, frame, axes,
                 (0.0, 0.0, 0.0), manipulability, condition, stamp, response.jacobian)
    response.bias_acceleration = result.bias_acceleration.tolist()
    response.task_inertia = result.task_inertia.ravel().tolist()
    pose_msg(finite_result(result.pose, "tip_pose"), response.tip_pose)
    return result.reason


#: Largest |g_i| or |D_ij| a payload's model may have at a probe state: about the square
#: root of the float64 maximum (1.8e308), so that a product of two such terms (D q̈ at
#: large rates, Dᵀ D in a fit, m·c² of a far centre of mass) stays finite.
PROBE_LIMIT = 1e150
#: The payload fields in geometry_msgs/Inertia order, and the value each is probed with
#: when it is the suspect (a 1 kg mass, a centre of mass at the frame, no inertia term).
_PROBE_FIELDS = (("m", 1.0), ("com.x", 0.0), ("com.y", 0.0), ("com.z", 0.0), ("ixx", 0.0),
                 ("ixy", 0.0), ("ixz", 0.0), ("iyy", 0.0), ("iyz", 0.0), ("izz", 0.0))


def _probe_states(robot, latest):
    """Return the probe positions (k, n): q = 0, and the latest joint_states' if readable."""
    states = [np.zeros(robot.bare_model.n)]
    if latest is not None:
        try:
            states.append(robot.reader.read(latest)[0])
        except ValueError:
            pass
    return np.array(states)


def _worst_term(robot, payload, states, model=None):
    """Return the largest |g_i| and |D_ij| of ``robot`` carrying ``payload`` at ``states``.

    ``model``: that model if already made. inf when a term is not finite (or the model
    cannot be made: an overflow).
    """
    with np.errstate(all="ignore"):
        try:
            if model is None:
                model = load.with_payload(robot.bare_model, payload.frame, payload.mass,
                                          payload.com, payload.inertia, checked=True)
            g = dynamics.gravity_term(model, states, robot.parameters["gravity"])
            D = dynamics.mass_matrix(model, states,
                                     np.asarray(robot.parameters["actuator_inertia"], float))
        except (ValueError, FloatingPointError, OverflowError):
            return math.inf
        worst = max(float(np.abs(g).max(initial=0.0)), float(np.abs(D).max(initial=0.0)))
    return worst if math.isfinite(worst) else math.inf


def carrying_checked(robot, latest, payload, what="inertia"):
    """Return ``robot`` carrying ``payload``, refused as :func:`check_payload_model` says.

    The model is made once: the probe runs on the carried robot's own model.
    """
    with np.errstate(all="ignore"):  # an absurd payload may overflow: the probe names it
        try:
            carried = robot.carrying(payload)
        except ValueError:
            carried = None
    check_payload_model(robot, latest, payload, what,
                        model=None if carried is None else carried.model)
    return carried if carried is not None else robot.carrying(payload)


def check_payload_model(robot, latest, payload, what="inertia", model=None):
    """Refuse ``payload`` if the model carrying it leaves float64 headroom at a probe state.

    Finite, physical values can still make a model that overflows or is absurd (m = 1e300,
    com.x = 1e200): every gravity torque and mass-matrix entry (the parameters' gravity and
    actuator inertia) at q = 0 and at the latest joint_states' positions must be finite and
    at most PROBE_LIMIT. Otherwise the field named is the one whose replacement alone (m by
    1 kg, any other by 0) brings the terms within the limit, trying the fields from the
    largest |value| down; if no single field does, the largest |value|. ``model``: the
    model carrying ``payload`` if already made (:func:`carrying_checked`).

    Raises:
        ValueError: ``inertia.<field>: expected a value whose model stays within ...``.

    """
    states = _probe_states(robot, latest)
    worst = _worst_term(robot, payload, states, model)
    if worst <= PROBE_LIMIT:
        return
    c, t = payload.com, payload.inertia
    values = [float(v) for v in (payload.mass, *c, t[0, 0], t[0, 1], t[0, 2], t[1, 1],
                                 t[1, 2], t[2, 2])]
    order = sorted(range(len(values)), key=lambda k: -abs(values[k]))
    named = order[0]
    for k in order:
        probe = list(values)
        probe[k] = _PROBE_FIELDS[k][1]
        tensor = np.array([[probe[4], probe[5], probe[6]], [probe[5], probe[7], probe[8]],
                           [probe[6], probe[8], probe[9]]])
        trial = Payload(payload.frame, probe[0], np.array(probe[1:4]), tensor)
        if _worst_term(robot, trial, states) <= PROBE_LIMIT:
            named = k
            break
    raise ValueError(f"{what}.{_PROBE_FIELDS[named][0]}: expected a value whose model stays "
                     f"within |g_i|, |D_ij| <= {PROBE_LIMIT:g} at q = 0 and the latest "
                     f"joint_states, got {values[named]!r} (largest term {worst:.3g})")


def set_payload(robot, latest, request, response):
    """Return the Robot carrying the request's payload (the node swaps it in at once).

    Checked in this order, the first problem refused naming its field: the values
    (:func:`manip_dynamics.payload.check_inertia_values`: ``inertia.m``, ``inertia.com.x``,
    ``inertia.ixx`` ..., ``inertia (ixx..izz)``), then the frame (``frame``: unknown, or not
    moving with the chain), then the model it makes (:func:`check_payload_model`: finite
    and within float64 headroom at q = 0 and the latest state, else the field that makes it
    overflow). Mass 0 (with a zero tensor) removes the payload. Applied to the
    bare model of the URDF: a payload replaces the previous one. ``response.message`` says
    what the robot carries now.
    """
    i = request.inertia
    mass, com, tensor = load.check_inertia_values(i.m, (i.com.x, i.com.y, i.com.z), i.ixx,
                                                  i.ixy, i.ixz, i.iyy, i.iyz, i.izz)
    bare = robot.bare_model
    frame = request.frame or bare.tip_link
    if mass == 0.0:
        load.payload_frame(bare, frame)  # refuses a bad frame
        response.message = "no payload"
        return robot.carrying(None)
    load.payload_frame(bare, frame)  # refuses a bad frame
    carried = carrying_checked(robot, latest, Payload(frame, mass, com, tensor))
    response.message = f"payload {mass:g} kg on '{frame}', com {com.tolist()} m"
    return carried


def get_model(robot, latest, request, response):
    """Answer what the node's model is: its chain, limits, frames, payload and generation.

    The same fields as ~/model publishes (:func:`model_info`).
    """
    model_info(robot, response)


def model_info(robot, msg):
    """Fill a ModelInfo message (or GetModel response) with ``robot``'s values; return it.

    joint_types: "prismatic", "continuous" (revolute without position limits) or
    "revolute", of each joint variable. total_mass: of the chain's moving links, the
    payload included. source: "parameter", the file's resolved path, or "topic".
    """
    model = robot.model
    master = [int(np.flatnonzero(model.q_index == k)[0]) for k in range(model.n)]
    types = ["prismatic" if model.prismatic[k] else
             "continuous" if np.isinf(model.lower[j]) and np.isinf(model.upper[j]) else
             "revolute" for j, k in enumerate(master)]
    payload = None if robot.payload is None else tuple(robot.payload)
    source = robot.origin if robot.source == "file" else robot.source
    return fill_model_info(
        msg, robot_name=model.name, base_link=model.base_link, tip_link=model.tip_link,
        joint_names=model.joint_names, joint_types=types, lower=model.lower,
        upper=model.upper, velocity_limits=model.velocity_limit,
        effort_limits=model.effort_limit,
        acceleration_limits=robot.parameters["acceleration_limits"],
        armature=robot.parameters["actuator_inertia"], frames=sorted(model.frames),
        payload=payload, total_mass=float(np.sum(model.mass[1:])), source=source,
        generation=robot.generation)


def identify_payload(robot, latest, request, response):
    """Answer the load on ``frame`` fitted to the buffered joint_states; apply it if asked.

    :func:`manip_dynamics.identification.identify_payload` on the bare model (the current
    payload excluded: the answer replaces it), gravity and armature of the parameters, over
    the newest ``window`` s of ``robot.samples``. A physically impossible result is
    reported (its values filled, success false, the reason), never applied. With ``apply``
    a result is set exactly as ~/set_payload would set it (its model probed by
    :func:`check_payload_model`): returns the new Robot.
    """
    if robot.samples is None:
        raise ValueError("identification_buffer: 0, so no joint_states are kept; set it to "
                         "the seconds to keep (e.g. 30) and move the arm")
    if not math.isfinite(request.window) or request.window < 0.0:
        raise ValueError(f"window: expected a finite value >= 0 [s], got {request.window}")
    t, q, qd, tau = robot.samples.window(request.window)
    if not len(t):
        raise ValueError("no buffered joint_states with position, velocity and effort of "
                         "every chain joint yet (a new model or payload empties the buffer)")
    bare = robot.bare_model
    frame = request.frame or bare.tip_link
    estimate = identification.identify_payload(
        bare, frame, t, q, qd, tau, inertia=request.inertia, friction=request.friction,
        gravity=robot.parameters["gravity"], armature=robot.parameters["actuator_inertia"])
    i = response.inertia
    i.m = float(estimate.mass)
    i.com.x, i.com.y, i.com.z = estimate.com.tolist()
    c = estimate.inertia_about_com
    i.ixx, i.ixy, i.ixz = float(c[0, 0]), float(c[0, 1]), float(c[0, 2])
    i.iyy, i.iyz, i.izz = float(c[1, 1]), float(c[1, 2]), float(c[2, 2])
    response.standard_deviation = estimate.standard_deviation.tolist()
    response.residual_rms = float(estimate.residual_rms)
    response.condition_number = float(estimate.condition_number)
    response.samples = int(estimate.samples)
    response.viscous_friction = estimate.viscous.tolist()
    response.coulomb_friction = estimate.coulomb.tolist()
    response.applied = False
    if not estimate.physical:
        raise ValueError(f"{estimate.message}, but the result is physically impossible "
                         f"({estimate.problem}): not applied")
    response.message = estimate.message
    if not request.apply:
        return None
    mass, com, tensor = load.check_inertia_values(
        i.m, (i.com.x, i.com.y, i.com.z), i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz)
    carried = carrying_checked(robot, latest, Payload(frame, mass, com, tensor))
    response.applied = True
    response.message += f"; applied: payload {mass:g} kg on '{frame}', com {com.tolist()} m"
    return carried


# --- warm-up requests: what the warm-up (model_state.warm_up) runs of each service -------------


def _default(srv_type):
    def requests(model: Model, latest: JointState) -> list:
        return [srv_type.Request()]
    return requests


def _transform_warm_up(model, latest):
    """Return the explicit transform, and frame names on different bodies (a relative pose)."""
    by_frames = TransformDifferentialMotion.Request()
    by_frames.source_frame, by_frames.target_frame = model.base_link, model.tip_link
    by_frames.joint_state = latest
    return [TransformDifferentialMotion.Request(), by_frames]


def _jacobian_warm_up(model, latest):
    """Return the latest state, and other axes about another point."""
    other = ComputeJacobian.Request()
    other.tip_frame = other.reference_frame = model.tip_link
    other.reference_point.x = 0.1
    other.joint_state = latest
    return [ComputeJacobian.Request(), other]


def _joint_velocities_warm_up(model, latest):
    """Return damped least squares of a twist at the latest state."""
    request = TwistToJointVelocities.Request()
    request.damping = 0.01
    request.twist.twist.linear.x = 0.1
    request.joint_state = latest
    return [TwistToJointVelocities.Request(), request]


def _inverse_dynamics_warm_up(model, latest):
    """Return every field given, reordered, with a wrench in tip axes."""
    request = InverseDynamics.Request()
    request.joint_names = list(reversed(model.joint_names))
    request.tip_wrench_frame = model.tip_link
    request.positions = request.velocities = request.accelerations = [0.1] * model.n
    request.tip_wrench.force.x = 1.0
    return [InverseDynamics.Request(), request]


def retime_trajectory(robot, latest, request, response):
    """Answer the path through the request's waypoints played as fast as the limits allow.

    :func:`manip_dynamics.trajectory.retime` with the URDF's velocity and effort limits, the
    parameter ``acceleration_limits``, the scalings (0 means 1), the tip wrench, gravity and
    armature of the parameters and the payload in the model: τ exactly as inverse_dynamics
    answers it. The waypoints' time_from_start is the path parameter where strictly
    increasing (else the joint-space distance). The reply's trajectory is in chain order,
    sampled every ``sample_period`` s (0 means 0.01), every point within every limit.
    """
    model = robot.model
    most = robot.parameters["max_trajectory_points"]
    msg = request.trajectory
    if len(msg.points) > most:
        raise ValueError(f"trajectory.points: {len(msg.points)} waypoints, more than "
                         f"max_trajectory_points = {most}")
    axes = _tip_wrench_axes(model, request.tip_wrench_frame)
    wrench = wrench_of(request.tip_wrench, "tip_wrench")
    names, times, positions, _, _ = trajectory_fields(msg)
    N = len(times)
    if N < 2:
        raise ValueError(f"trajectory.points: expected at least 2 waypoints, got {N}")
    none = np.empty((N, 0))  # positions only: checked, in chain order, by trajectory_arrays
    _, q, _, _ = trajectory.trajectory_arrays(model, names, np.arange(N, dtype=float),
                                              positions, none, none, "trajectory")
    for field in ("velocity_scaling", "acceleration_scaling", "effort_scaling",
                  "sample_period"):
        if not math.isfinite(getattr(request, field)):
            raise ValueError(f"{field}: expected a finite value, got {getattr(request, field)}")
    limits = robot.parameters["acceleration_limits"]
    result = trajectory.retime(
        model, q, times=times if np.all(np.isfinite(times)) else None,
        velocity_scaling=request.velocity_scaling or 1.0,
        acceleration_limits=limits if limits.size else None,
        acceleration_scaling=request.acceleration_scaling or 1.0,
        effort_scaling=request.effort_scaling or 1.0, gravity=robot.parameters["gravity"],
        armature=robot.parameters["actuator_inertia"],
        wrench=wrench if wrench.any() else None, wrench_axes=axes,
        sample_period=request.sample_period or 0.01, max_points=most)
    finite_result(result.effort, "trajectory.points.effort")
    response.trajectory = trajectory_msg(model.joint_names, result.t, result.q, result.qd,
                                         result.qdd, result.effort)
    response.duration = float(result.duration)
    response.peak_effort_ratio = result.peak_effort_ratio.tolist()
    response.peak_velocity_ratio = result.peak_velocity_ratio.tolist()
    response.peak_acceleration_ratio = result.peak_acceleration_ratio.tolist()
    response.binding = list(result.binding)
    return (f"{len(result.t)} points over {result.duration:.4g} s"
            + (f" ({len(result.kept)} of {N} waypoints kept: repeats dropped)"
               if len(result.kept) != N else ""))


def _retime_warm_up(model, latest):
    """Return a 3-waypoint path with a tip wrench in tip axes, every scaling given."""
    request = RetimeTrajectory.Request(velocity_scaling=0.9, acceleration_scaling=0.9,
                                       effort_scaling=0.9, tip_wrench_frame=model.tip_link)
    middle = np.where(np.isfinite(model.lower) & np.isfinite(model.upper),
                      0.5 * (model.lower + model.upper), 0.0)
    request.trajectory.points = [JointTrajectoryPoint(positions=(middle + d).tolist())
                                 for d in (0.0, 0.05, 0.1)]
    request.tip_wrench.force.z = 1.0
    return [request]


def _check_trajectory_warm_up(model, latest):
    """Return a 3-point trajectory at q = 0 with a tip wrench (the default is refused early)."""
    request = CheckTrajectory.Request()
    request.trajectory.points = [JointTrajectoryPoint(positions=[0.0] * model.n)
                                 for _ in range(3)]
    for k, point in enumerate(request.trajectory.points):
        point.time_from_start.nanosec = 100_000_000 * k
    request.tip_wrench.force.z = 1.0
    return [request]


def _set_payload_warm_up(model, latest):
    """Return a payload on the tip: the inertia part of the kernels' model is rebuilt."""
    request = SetPayload.Request()
    request.inertia.m = 1.0
    return [request]


def _identify_warm_up(model, latest):
    """Return both fits, 4 and 10 parameters with friction (warm_up's robot has samples)."""
    return [IdentifyPayload.Request(), IdentifyPayload.Request(inertia=True, friction=True)]


class Service(NamedTuple):
    """One service of the node: what serves it, warms it up and names it for the client."""

    name: str                 # served as ~/<name>; the client's method has this name
    type: Any                 # its srv type (manip_dynamics_interfaces.srv)
    function: Callable        # function(robot, latest, request, response), see the module
    warm_up: Callable[[Model, JointState], list]  # requests that load each of its kernels
    at_start: bool = True  # warmed up with the first model (False: once the node serves)
    long: bool = False  # served off the executor's thread (long_requests); never a new Robot


#: Every service of the node, served as ~/<name> in this order.
SERVICES = (
    Service("transform_differential_motion", TransformDifferentialMotion,
            transform_differential_motion, _transform_warm_up, at_start=False),
    Service("compute_jacobian", ComputeJacobian, compute_jacobian, _jacobian_warm_up),
    Service("twist_to_joint_velocities", TwistToJointVelocities, twist_to_joint_velocities,
            _joint_velocities_warm_up, at_start=False),
    Service("inverse_dynamics", InverseDynamics, inverse_dynamics, _inverse_dynamics_warm_up,
            at_start=False),
    Service("check_trajectory", CheckTrajectory, check_trajectory, _check_trajectory_warm_up,
            at_start=False, long=True),
    Service("retime_trajectory", RetimeTrajectory, retime_trajectory, _retime_warm_up,
            at_start=False, long=True),
    Service("compute_dynamics", ComputeDynamics, compute_dynamics, _default(ComputeDynamics),
            at_start=False),
    Service("set_payload", SetPayload, set_payload, _set_payload_warm_up, at_start=False),
    Service("get_model", GetModel, get_model, _default(GetModel)),
    Service("identify_payload", IdentifyPayload, identify_payload, _identify_warm_up,
            at_start=False),
)
BY_NAME = {service.name: service for service in SERVICES}
