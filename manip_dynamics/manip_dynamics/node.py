"""The manip_dynamics ROS 2 node: a thin rclpy layer over the numpy library.

Subscribes ``joint_states`` (and ``robot_description`` while the parameter of
that name is empty); for every accepted joint state publishes, stamped with its
stamp, ``~/ee_pose``, ``~/ee_twist`` (base axes), ``~/ee_twist_tool`` (tip
axes), ``~/jacobian``, ``~/jacobian_tool`` and ``~/gravity_torques``; serves
``~/transform_differential_motion``, ``~/compute_jacobian``,
``~/twist_to_joint_velocities`` and ``~/inverse_dynamics``.

Every name is relative, so namespaces and remapping work. Outputs nobody
subscribes to are not computed. Every service request is answered; a bad one
with ``success = false`` and a message naming the field and the problem.

Robustness choices: joint_states stamps are not required to increase (bags are
replayed, clocks jump): every accepted message is used and its outputs carry
its own stamp. Positions outside the URDF limits are accepted, with one
warning per joint and model. A result that is not finite (finite but huge
inputs) is never published or returned: the message is skipped or the request
refused, saying so. A description from the topic is built off the executor
thread (a 10 MB URDF takes seconds), so services and joint_states keep being
served meanwhile; a parameter change is validated before it is accepted, so
the node is busy while it builds that model.

Run: ``ros2 run manip_dynamics manip_dynamics_node --ros-args --params-file
config/puma560.yaml`` (or the installed executable ``lib/manip_dynamics/
manip_dynamics_node`` where ``ros2`` is missing).
"""

import math
import threading
import time
from typing import NamedTuple

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from manip_dynamics_interfaces.msg import Jacobian
from manip_dynamics_interfaces.srv import (ComputeJacobian, InverseDynamics,
                                           TransformDifferentialMotion, TwistToJointVelocities)
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from msg_adapters.geometry import (fill_twist, fill_twist_stamped, motion_of, pose_msg,
                                   transform_of, vector_of, wrench_of)
from msg_adapters.jacobian import fill_jacobian_msg, jacobian_msg
from msg_adapters.joint_state import JointStateReader, is_empty, joint_state_msg

from . import differential, dynamics
from . import kinematics as kin
from .model import Model

DEFAULT_GRAVITY = [0.0, 0.0, -9.80665]

#: joint_states: best effort receives from reliable and best-effort publishers; keep the
#: newest only, so that under overload the node works on fresh data, never on a backlog.
JOINT_STATES_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                              reliability=ReliabilityPolicy.BEST_EFFORT,
                              durability=DurabilityPolicy.VOLATILE)
#: robot_description as robot_state_publisher publishes it.
DESCRIPTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Services: reliable like the default, but 100 requests deep instead of 10: requests wait
#: there while the node is busy (a flood, a model being built); with depth 10, 16 clients
#: calling back to back lost requests (never answered) here.
SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE)
#: The outputs, published under the node's private namespace (~/name).
OUTPUTS = {"jacobian": Jacobian, "jacobian_tool": Jacobian, "ee_twist": TwistStamped,
           "ee_twist_tool": TwistStamped, "ee_pose": PoseStamped, "gravity_torques": JointState}
WARN_PERIOD = 5.0  # s between repeats of the same joint_states warning
SUBSCRIBERS_PERIOD = 0.1  # s: the outputs' subscriber counts are asked at most this often
SHUTDOWN_POLL = 0.1  # s: main() sees a shutdown at most this late


class Robot(NamedTuple):
    """Everything that is replaced at once when the robot changes."""

    model: Model
    xml: str               # the description the model came from
    source: str            # "parameter" or "topic"
    reader: JointStateReader
    gravity: np.ndarray    # (3,) m/s^2 in base axes
    armature: np.ndarray   # (n,) actuator inertia
    outputs: dict          # topic name -> its reusable message, see _output_messages
    limits: list           # (name, lower, upper) per chain joint, Python floats


def _all_finite(array):
    """Return True if every value of ``array`` (an array or a number) is finite."""
    if isinstance(array, float):  # numpy's float64 too
        return math.isfinite(array)
    # Tested on Python floats: for the few values of one message, faster than numpy.
    return all(map(math.isfinite, np.ravel(array).tolist()))


def _finite(array, what):
    """Return ``array`` if all its values are finite, else raise ValueError naming ``what``."""
    if not _all_finite(array):
        raise ValueError(f"{what}: the result is not finite (an input is too large)")
    return array


class _DescriptionLoader:
    """Build the robot of each robot_description topic message off the executor thread.

    Only the newest description waits to be built. A finished build (robot or
    error) is handed back through a guard condition, so the node swaps its model
    on the executor thread, as one assignment.
    """

    def __init__(self, build, guard):
        """Start the worker; ``build(xml, values)`` returns a Robot or raises ValueError."""
        self._build, self._guard = build, guard
        self._condition = threading.Condition()
        self._request = None   # newest (xml, parameter values) not built yet
        self._result = None    # newest (xml, values, robot, error) not collected yet
        self._stopped = False
        threading.Thread(target=self._work, name="robot_description loader",
                         daemon=True).start()

    def submit(self, xml, values):
        """Build ``xml`` with the parameter ``values`` next, replacing any waiting request."""
        with self._condition:
            self._request = (xml, values)
            self._condition.notify()

    def collect(self):
        """Return the finished (xml, values, robot or None, error or None), or None."""
        with self._condition:
            result, self._result = self._result, None
        return result

    def stop(self):
        """Stop the worker; a build in progress finishes unseen (the thread is a daemon)."""
        with self._condition:
            self._stopped = True
            self._condition.notify()

    def _work(self):
        while True:
            with self._condition:
                while self._request is None and not self._stopped:
                    self._condition.wait()
                if self._stopped:
                    return
                (xml, values), self._request = self._request, None
            try:
                robot, error = self._build(xml, values), None
            except Exception as exc:  # ValueError: refused; anything else is reported
                robot, error = None, exc
            with self._condition:
                if self._stopped:
                    return
                self._result = (xml, values, robot, error)
                self._guard.trigger()


def _output_messages(model):
    """Return the output messages of ``model``, filled but for stamps and values.

    They are reused for every joint_states message (publish() serializes at once)
    and replaced with the model, so names and frames always match the model.
    """
    base, tip, names = model.base_link, model.tip_link, model.joint_names
    zero, origin = np.zeros((6, model.n)), (0.0, 0.0, 0.0)
    twist, twist_tool = TwistStamped(), TwistStamped()
    twist.header.frame_id, twist_tool.header.frame_id = base, tip
    pose = PoseStamped()
    pose.header.frame_id = base
    return {
        "jacobian": jacobian_msg(zero, names, base, tip, base, origin, 0.0, 0.0),
        "jacobian_tool": jacobian_msg(zero, names, base, tip, tip, origin, 0.0, 0.0),
        "ee_twist": twist,
        "ee_twist_tool": twist_tool,
        "ee_pose": pose,
        "gravity_torques": joint_state_msg(names),
    }


def _warm_up(model, gravity, armature):
    """Run every computation the node serves once, at q = 0, before the model goes live.

    The library's kernels are compiled on their first call (numba; cached on disk after
    the first process), which takes seconds: done here, no joint_states message or
    service request of the new model waits for it.
    """
    q = np.zeros(model.n)
    poses = kin.forward_kinematics(model, q)
    for axes in (model.base_link, model.tip_link):
        kin.condition_number(kin.jacobian(model, q, model.tip_link, axes, poses=poses))
    kin.joint_rates(kin.jacobian(model, q, model.tip_link, model.base_link, poses=poses),
                    np.zeros(6), damping=0.1)
    dynamics.gravity_term(model, q, gravity=gravity)
    dynamics.inverse_dynamics_terms(model, q, q, q, gravity=gravity, armature=armature,
                                    wrench=np.zeros(6), wrench_frame=model.tip_link,
                                    wrench_axes=model.base_link)


def _vector_parameter(values, name, length=None):
    """Return a parameter's double array as a finite numpy array or raise ValueError."""
    array = np.asarray(list(values), dtype=np.float64)
    if length is not None and array.shape != (length,):
        raise ValueError(f"{name}: expected {length} values, got {array.size}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: expected finite values, got {array.tolist()}")
    return array


class ManipDynamicsNode(Node):
    """Kinematics and dynamics of a robot arm over topics and services."""

    def __init__(self, **kwargs):
        """Declare parameters, build the model if a description is given, start I/O."""
        super().__init__("manip_dynamics", **kwargs)
        self._declare_parameters()
        self._robot = None
        self._model_error = "no robot_description yet (parameter empty, nothing on the topic)"
        self._latest = None            # last accepted joint_states message
        self._description_sub = None
        self._said = set()             # one-time log messages already said
        self._warned_limits = set()    # joints already said to be outside their limits
        self._loader = _DescriptionLoader(
            lambda xml, values: self._make_robot(xml, "topic", values),
            self.create_guard_condition(self._on_description_built))

        description = self.get_parameter("robot_description").value
        if description:
            try:
                self._robot = self._make_robot(description, "parameter", self._current())
            except ValueError as exc:
                self._model_error = f"robot_description parameter refused: {exc}"
                self.get_logger().error(self._model_error)
        else:
            self._subscribe_description()
        self.add_on_set_parameters_callback(self._on_set_parameters)

        # No QoS event handlers on the outputs: rclpy's default ones (a warning on an
        # incompatible subscriber) are waitables that every executor wait visits, which cost
        # more per joint_states than the outputs' arithmetic. The subscriber's own default
        # handler still says when it asks for QoS these publishers do not offer.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._pub = {name: self.create_publisher(kind, f"~/{name}", OUTPUT_QOS,
                                                 event_callbacks=quiet)
                     for name, kind in OUTPUTS.items()}
        self._subscribed = dict.fromkeys(OUTPUTS, False)  # see _subscribed_outputs
        self._subscribed_at = -math.inf
        self.create_subscription(JointState, "joint_states", self._on_joint_states,
                                 JOINT_STATES_QOS)
        for srv_type, name, handler in (
                (TransformDifferentialMotion, "~/transform_differential_motion",
                 self._transform_differential_motion),
                (ComputeJacobian, "~/compute_jacobian", self._compute_jacobian),
                (TwistToJointVelocities, "~/twist_to_joint_velocities",
                 self._twist_to_joint_velocities),
                (InverseDynamics, "~/inverse_dynamics", self._inverse_dynamics)):
            self.create_service(srv_type, name, self._serve(handler), qos_profile=SERVICE_QOS)
        if self._robot is not None:
            self._log_model()

    def destroy_node(self):
        """Stop the description loader, then destroy the node."""
        self._loader.stop()
        super().destroy_node()

    # ----------------------------------------------------------------- parameters

    def _declare_parameters(self):
        string = ParameterType.PARAMETER_STRING
        doubles = ParameterType.PARAMETER_DOUBLE_ARRAY
        declare = [
            ("robot_description", "", string,
             "URDF XML of the robot. Empty: take it from the robot_description topic."),
            ("base_link", "", string, "Chain base link. Empty: the URDF root."),
            ("tip_link", "", string,
             "Chain tip link (T6). Empty: the single leaf below base_link."),
            ("gravity", DEFAULT_GRAVITY, doubles,
             "Gravity vector [m/s^2] in base_link axes, 3 values."),
            ("actuator_inertia", [], doubles,
             "Actuator (rotor) inertia per chain joint [kg m^2 or kg], in chain order. "
             "Empty: zeros."),
        ]
        for name, default, kind, text in declare:
            descriptor = ParameterDescriptor(name=name, type=kind, description=text)
            if kind == doubles and not default:
                # rclpy would type an empty list as a byte array: declare the type, then
                # give the empty default unless an override already set a value.
                declared = self.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, descriptor)
                if declared.type_ == Parameter.Type.NOT_SET:
                    self.set_parameters([Parameter(name, Parameter.Type.DOUBLE_ARRAY, [])])
            else:
                self.declare_parameter(name, default, descriptor)

    def _current(self):
        """Return the current parameter values as a dict."""
        return {name: self.get_parameter(name).value for name in
                ("robot_description", "base_link", "tip_link", "gravity", "actuator_inertia")}

    def _make_robot(self, xml, source, values):
        """Build a Robot from XML and parameter values, or raise ValueError with the reason."""
        model = Model.from_urdf(xml, values["base_link"], values["tip_link"])
        if model.n == 0:
            raise ValueError(f"tip_link: the chain {model.base_link} -> {model.tip_link} has no "
                             f"moving joint; choose base_link and tip_link with joints between")
        gravity = _vector_parameter(values["gravity"], "gravity", 3)
        armature = _vector_parameter(values["actuator_inertia"], "actuator_inertia")
        if armature.size == 0:
            armature = np.zeros(model.n)
        elif armature.size != model.n:
            raise ValueError(f"actuator_inertia: expected {model.n} values (one per chain joint "
                             f"{list(model.joint_names)}) or none, got {armature.size}")
        if np.any(armature < 0.0):
            raise ValueError(f"actuator_inertia: expected values >= 0, got {armature.tolist()}")
        _warm_up(model, gravity, armature)
        limits = list(zip(model.joint_names, model.lower.tolist(), model.upper.tolist()))
        return Robot(model, xml, source, JointStateReader(model.joint_names), gravity, armature,
                     _output_messages(model), limits)

    def _on_set_parameters(self, parameters):
        """Validate a parameter change; apply it to the model atomically or refuse it."""
        values = self._current()
        values.update({p.name: p.value for p in parameters})
        changed = {p.name for p in parameters}
        try:
            if values["robot_description"]:
                xml, source = values["robot_description"], "parameter"
            elif self._robot is not None:
                xml, source = self._robot.xml, self._robot.source
            else:
                xml = None
            if xml is None:
                # No model yet: check what can be checked without one.
                _vector_parameter(values["gravity"], "gravity", 3)
                _vector_parameter(values["actuator_inertia"], "actuator_inertia")
                robot = None
            else:
                robot = self._make_robot(xml, source, values)
        except ValueError as exc:
            self.get_logger().warning(f"parameter change refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        if robot is not None:
            self._install(robot, new_model=bool(changed & {"robot_description", "base_link",
                                                           "tip_link"}))
        if "robot_description" in changed:
            if values["robot_description"]:
                self._unsubscribe_description()
            else:
                self._subscribe_description()
        return SetParametersResult(successful=True)

    # ------------------------------------------------------- robot_description topic

    def _subscribe_description(self):
        if self._description_sub is None:
            self._description_sub = self.create_subscription(
                String, "robot_description", self._on_description, DESCRIPTION_QOS)

    def _unsubscribe_description(self):
        if self._description_sub is not None:
            self.destroy_subscription(self._description_sub)
            self._description_sub = None

    def _on_description(self, msg):
        if self.get_parameter("robot_description").value:
            return  # the parameter wins
        self._loader.submit(msg.data, self._current())

    def _on_description_built(self):
        """Swap in (or refuse) the model the loader built from the topic."""
        result = self._loader.collect()
        if result is None or self.get_parameter("robot_description").value:
            return  # nothing new, or a description parameter came meanwhile: it wins
        xml, values, robot, error = result
        if values != self._current():
            self._loader.submit(xml, self._current())  # parameters changed meanwhile: again
            return
        if error is not None:
            reason = error if isinstance(error, ValueError) else \
                f"internal error: {type(error).__name__}: {error}"
            self._model_error = f"robot_description topic refused: {reason}"
            kept = "keeping the previous model" if self._robot is not None else "no model yet"
            self.get_logger().error(f"{self._model_error} ({kept})")
            return
        self._install(robot)

    def _install(self, robot, new_model=True):
        """Make ``robot`` the node's robot: one assignment, so each callback sees one model.

        The latest joint_states stays the services' default only if it fits the new model.
        """
        self._robot = robot
        if new_model:
            self._warned_limits = set()
            if self._latest is not None:
                try:
                    robot.reader.read(self._latest)
                except ValueError:
                    self._latest = None  # another robot's joints: not this model's state
            self._log_model()

    def _log_model(self):
        model = self._robot.model
        self.get_logger().info(
            f"model from {self._robot.source}: '{model.name}' {model.base_link} -> "
            f"{model.tip_link}, {model.n} joints {list(model.joint_names)}")

    # --------------------------------------------------------------- joint_states

    def _say_once(self, key, text):
        if key not in self._said:
            self._said.add(key)
            self.get_logger().info(text)

    def _on_joint_states(self, msg):
        robot = self._robot
        if robot is None:
            self.get_logger().warning(f"joint_states ignored: {self._model_error}",
                                      throttle_duration_sec=WARN_PERIOD)
            return
        try:
            q, qd = robot.reader.read(msg)
        except ValueError as exc:
            self.get_logger().warning(f"joint_states skipped: {exc}",
                                      throttle_duration_sec=WARN_PERIOD)
            return
        self._latest = msg
        self._warn_limits(robot, q)
        try:
            self._publish_outputs(robot, q, qd, msg.header.stamp)
        except ValueError as exc:
            self.get_logger().warning(f"joint_states: outputs not published: {exc}",
                                      throttle_duration_sec=WARN_PERIOD)
        except Exception as exc:  # never let one message take the node down
            self.get_logger().error(f"joint_states: outputs failed: {type(exc).__name__}: {exc}",
                                    throttle_duration_sec=WARN_PERIOD)

    def _warn_limits(self, robot, q):
        for value, (name, lower, upper) in zip(q.tolist(), robot.limits):
            if (value < lower or value > upper) and name not in self._warned_limits:
                self._warned_limits.add(name)
                self.get_logger().warning(
                    f"joint_states: joint '{name}' at {value:.6g} is outside its limits "
                    f"[{lower:.6g}, {upper:.6g}] (accepted; said once)")

    def _subscribed_outputs(self):
        """Return {output: has a subscriber}, asked at most every SUBSCRIBERS_PERIOD s.

        Six get_subscription_count calls per joint_states cost more than the Jacobian;
        a new subscriber waits at most that long (discovery itself takes longer).
        """
        now = time.monotonic()
        if now - self._subscribed_at >= SUBSCRIBERS_PERIOD:
            self._subscribed = {name: publisher.get_subscription_count() > 0
                                for name, publisher in self._pub.items()}
            self._subscribed_at = now
        return self._subscribed

    def _publish_outputs(self, robot, q, qd, stamp):
        """Compute the subscribed outputs, each published as soon as it is ready.

        ~/jacobian first (what controllers wait for), the gravity torques last. An output
        whose result is not finite is not published; the others still are. Raises
        ValueError naming the outputs that were not published and why.
        """
        model, outputs = robot.model, robot.outputs
        want = self._subscribed_outputs()
        if qd is None and (want["ee_twist"] or want["ee_twist_tool"]):
            self._say_once("no velocities", "joint_states carry no velocities: ee_twist and "
                           "ee_twist_tool are not published until they do")
            want = dict(want, ee_twist=False, ee_twist_tool=False)
        refused = []  # "output: reason"
        if (want["jacobian"] or want["jacobian_tool"] or want["ee_twist"]
                or want["ee_twist_tool"] or want["ee_pose"]):
            twists = want["ee_twist"] or want["ee_twist_tool"]
            tip = kin.tip_state(model, q, qd if twists else None)  # one call for the five
            for name, J in (("jacobian", tip.jacobian_base), ("jacobian_tool", tip.jacobian_tool)):
                # manipulability is NaN if J is not finite; condition_number is inf at a
                # singularity, by contract.
                if want[name] and self._ready(name, refused, tip.manipulability):
                    self._pub[name].publish(fill_jacobian_msg(
                        outputs[name], J, stamp, tip.manipulability, tip.condition_number))
            for name, twist in (("ee_twist", tip.twist_base), ("ee_twist_tool", tip.twist_tool)):
                if want[name] and self._ready(name, refused, twist):
                    self._pub[name].publish(fill_twist_stamped(outputs[name], twist, stamp))
            if want["ee_pose"] and self._ready("ee_pose", refused, tip.pose):
                msg = outputs["ee_pose"]
                msg.header.stamp = stamp
                pose_msg(tip.pose, msg.pose)
                self._pub["ee_pose"].publish(msg)
        if want["gravity_torques"]:
            torques = dynamics.gravity_term(model, q, gravity=robot.gravity)
            if self._ready("gravity_torques", refused, torques):
                msg = outputs["gravity_torques"]
                msg.header.stamp = stamp
                msg.effort = torques.tolist()
                self._pub["gravity_torques"].publish(msg)
        if refused:
            raise ValueError("; ".join(refused))

    @staticmethod
    def _ready(name, refused, result):
        """Return True if the result is finite; else add why output ``name`` is refused."""
        if _all_finite(result):
            return True
        refused.append(f"{name}: the result is not finite (an input is too large)")
        return False

    # ------------------------------------------------------------------ services

    def _serve(self, handler):
        """Wrap a handler so that every request gets an answer, never an exception."""
        def callback(request, response):
            robot = self._robot
            try:
                if robot is None:
                    raise ValueError(f"no model: {self._model_error}")
                handler(robot, request, response)
                response.success, response.message = True, ""
            except ValueError as exc:
                response.success, response.message = False, str(exc)
            except Exception as exc:  # a bug: answer, log, and keep serving
                response.success = False
                response.message = f"internal error: {type(exc).__name__}: {exc}"
                self.get_logger().error(f"{handler.__name__}: {response.message}")
            return response
        return callback

    def _state(self, robot, joint_state, what="joint_state"):
        """Return (q, qd or None, stamp) from a request's JointState or the latest one."""
        if is_empty(joint_state):
            latest = self._latest
            if latest is None:
                raise ValueError(f"{what}: empty, and no joint_states received yet")
            q, qd = robot.reader.read(latest, "latest joint_states")
            return q, qd, latest.header.stamp
        q, qd = robot.reader.read(joint_state, what)
        return q, qd, joint_state.header.stamp

    @staticmethod
    def _frame_name(model, name, what, default):
        name = name or default
        model.frame(name, what)
        return name

    def _transform_differential_motion(self, robot, request, response):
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
            model.frame(source, "source_frame")
            model.frame(target, "target_frame")
            # Rigidly connected frames need no joint positions.
            rigid = model.frames[source].body == model.frames[target].body
            q = None if rigid else self._state(robot, request.joint_state)[0]
            T = kin.pose_between(model, q, source, target)
        # Computed in the kernels: a huge transform overflows to inf, caught here.
        D_target, M = differential.transform_motion_and_matrix(D, T)
        _finite(D_target, "motion")  # not finite if any entry of M is not
        fill_twist(response.motion, D_target)
        deltas = differential.delta_matrix(np.stack([D, D_target]))
        response.delta_source, response.delta_target = deltas[0].ravel(), deltas[1].ravel()
        response.motion_transform = M.ravel()

    def _compute_jacobian(self, robot, request, response):
        model = robot.model
        q, _, stamp = self._state(robot, request.joint_state)
        tip = self._frame_name(model, request.tip_frame, "tip_frame", model.tip_link)
        axes = self._frame_name(model, request.reference_frame, "reference_frame",
                                model.base_link)
        point = vector_of(request.reference_point, "reference_point")
        state = kin.frame_state(model, q, tip, axes, point)
        # manipulability is NaN if J is not finite; condition_number is inf at a singularity,
        # by contract.
        jacobian_msg(state.jacobian_axes, model.joint_names, model.base_link, tip, axes, point,
                     _finite(state.manipulability, "jacobian"), state.condition_number, stamp,
                     response.jacobian)
        pose_msg(_finite(state.pose, "tip_pose"), response.tip_pose)

    def _twist_to_joint_velocities(self, robot, request, response):
        model = robot.model
        axes = self._frame_name(model, request.twist.header.frame_id, "twist.header.frame_id",
                                model.base_link)
        xdot = motion_of(request.twist.twist, "twist.twist")
        damping = float(request.damping)
        if not math.isfinite(damping) or damping < 0.0:
            raise ValueError(f"damping: expected a finite value >= 0, got {damping}")
        q, _, _ = self._state(robot, request.joint_state)
        J = kin.jacobian(model, q, model.tip_link, axes)
        result = kin.joint_rates(J, xdot, damping=damping)
        response.joint_names = list(model.joint_names)
        response.velocities = _finite(result.velocities, "velocities").tolist()
        response.manipulability = float(result.manipulability)
        response.near_singular = bool(result.near_singular)

    def _inverse_dynamics(self, robot, request, response):
        model = robot.model
        n = model.n
        order = model.joint_order(request.joint_names, "joint_names")
        names = list(request.joint_names) or list(model.joint_names)
        reordered = bool(len(request.joint_names))

        def chain_order(values, field):
            if len(values) != n:
                raise ValueError(f"{field}: expected {n} values (one per joint, in joint_names "
                                 f"order), got {len(values)}")
            array = np.asarray(values, dtype=np.float64)
            if not all(map(math.isfinite, values)):
                raise ValueError(f"{field}: expected finite values, got "
                                 f"{array[~np.isfinite(array)][0]}")
            return array[order] if reordered else array

        latest = None
        if not len(request.positions) or not len(request.velocities):
            latest = self._latest_state(robot, needed=not len(request.positions))
        q = chain_order(request.positions, "positions") if len(request.positions) else latest[0]
        if len(request.velocities):
            qd = chain_order(request.velocities, "velocities")
        else:
            qd = latest[1] if latest is not None and latest[1] is not None else np.zeros(n)
        qdd = (chain_order(request.accelerations, "accelerations")
               if len(request.accelerations) else np.zeros(n))
        frame = request.tip_wrench_frame
        if frame not in ("", model.tip_link):
            raise ValueError(f"tip_wrench_frame: expected '' (base axes) or the tip frame "
                             f"'{model.tip_link}', got '{frame}'")
        wrench = wrench_of(request.tip_wrench, "tip_wrench")
        terms = dynamics.inverse_dynamics_terms(
            model, q, qd, qdd, gravity=robot.gravity, armature=robot.armature, wrench=wrench,
            wrench_frame=model.tip_link, wrench_axes=frame or model.base_link)
        _finite(terms.total, "efforts")  # not finite if any entry of D(q) is not either
        D = terms.mass_matrix  # D(q) without I_a, as the reply's field says
        if reordered:  # back into the request's joint order
            inverse = np.argsort(order)
            terms = [values[inverse] for values in terms[:5]]
            D = D[np.ix_(inverse, inverse)]
        response.joint_names = names
        response.efforts = terms[0].tolist()
        response.inertial_efforts = terms[1].tolist()
        response.velocity_efforts = terms[2].tolist()
        response.gravity_efforts = terms[3].tolist()
        response.external_efforts = terms[4].tolist()
        response.mass_matrix = D.ravel().tolist()

    def _latest_state(self, robot, needed):
        """Return (q, qd) of the latest joint_states, or None if optional and absent."""
        if self._latest is None:
            if needed:
                raise ValueError("positions: empty, and no joint_states received yet")
            return None
        q, qd = robot.reader.read(self._latest, "latest joint_states")
        return q, qd


def main(args=None):
    """Run the node until Ctrl-C or SIGTERM; exit code 0, also when the signal comes early.

    rclpy's handlers turn SIGINT and SIGTERM into a shutdown of the context. The
    executor is made first, because made after such a shutdown it fails; a signal
    that arrives while the node is being built makes that construction fail, which
    is then no error. A timer wakes the executor every SHUTDOWN_POLL s, and spin()
    checks the context between waits, so the shutdown is seen even if the signal's
    wake-up of the wait is missed (seen here: a node with nothing else to do kept
    waiting 6 s). Not spin_once(timeout_sec=...) in a loop: rclpy makes a new timer
    for the timeout after every callback, which cost more than the outputs' math.
    """
    rclpy.init(args=args)
    executor = SingleThreadedExecutor()
    node = None
    try:
        node = ManipDynamicsNode()
        node.create_timer(SHUTDOWN_POLL, lambda: None)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise  # a real error, not a signal's shutdown reaching the start-up
    finally:
        if node is not None:
            node.destroy_node()
        executor.shutdown()
        try:
            rclpy.try_shutdown()
        except Exception:
            # rclpy's signal handler shuts the context down too; when it does so between
            # try_shutdown's check and its shutdown, rcl says "rcl_shutdown already called"
            # (seen once, SIGINT during start-up, in a clean-clone CI run). The context is
            # down: no error.
            if rclpy.ok():
                raise


if __name__ == "__main__":
    main()
