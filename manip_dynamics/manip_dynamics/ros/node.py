"""The manip_dynamics ROS 2 node: a thin rclpy layer over the numpy library.

Subscribes ``joint_states`` and ``robot_description`` (used while the parameters
``robot_description`` and ``robot_description_file`` are empty: the precedence
of :func:`.robot.description_source`; its latest description is kept, so that
emptying them goes back to it at once); for every accepted joint state
publishes, stamped with its stamp, ``~/ee_pose``, ``~/ee_twist`` (base axes),
``~/ee_twist_tool`` (tip axes), ``~/jacobian``, ``~/jacobian_tool`` and
``~/gravity_torques``; serves
``~/transform_differential_motion``, ``~/compute_jacobian``,
``~/twist_to_joint_velocities``, ``~/inverse_dynamics``, ``~/check_trajectory`` and
``~/compute_dynamics``; publishes ``/diagnostics`` at 1 Hz and, while subscribed, the
manipulability ellipsoids on ``~/markers`` at most 30 Hz. With effort in
joint_states: ``~/external_torques``, ``~/external_wrench`` (base axes),
``~/external_wrench_tool`` and ``~/contact`` (:mod:`.estimator`); ``~/set_payload``
swaps in a robot carrying a load.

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

This module is the wiring only: parameters are declared from the one table of
:mod:`.parameters`, the outputs of :mod:`.outputs` and the services of
:mod:`.services` (plain functions of the robot, the latest joint state, the
request and the response) are published and served, and :mod:`.robot` builds
the robot (model, validated parameters, warm-up; the loader thread).

Run: ``ros2 run manip_dynamics manip_dynamics_node --ros-args --params-file
install/manip_dynamics/share/manip_dynamics/config/puma560.yaml`` (the PUMA by
itself; or the installed executable ``lib/manip_dynamics/manip_dynamics_node``
where ``ros2`` is missing; ``make run`` does that).
"""

import math
import re
import threading
import time

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from . import diagnostics, estimator, markers, outputs, parameters, services
from .. import kinematics as kin
from .parameters import FILE_PARAMETER
from .robot import (DescriptionLoader, build_robot, description_source, read_file,
                    same_payload, topic_sources, with_payload)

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
#: ~/contact: a state, latched for late subscribers.
CONTACT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
WARN_PERIOD = 5.0  # s between repeats of the same joint_states warning
SUBSCRIBERS_PERIOD = 0.1  # s: the outputs' subscriber counts are asked at most this often
SHUTDOWN_POLL = 0.1  # s: main() sees a shutdown at most this late
# The stop's state, shared with the executable (bin/manip_dynamics_node), whose signal
# handler never raises: an exception raised asynchronously, wherever the main thread is,
# breaks C and C++ code that calls back into Python (an abort: terminate() on a
# nanobind::python_error when it landed in manifold3d's module init, imported by trimesh;
# an unrelated RuntimeError from rclpy's take_message under a joint_states flood).

#: Set by main() just before rclpy.init(). A stop signal before it needs no teardown: the
#: executable exits at once.
ROS_STARTING = threading.Event()
#: Set by the executable when SIGINT or SIGTERM arrives. Until SPINNING, the start-up stops
#: at its next step (:func:`stop_if_signalled`); rclpy's handler has shut the context down.
SIGNALLED = threading.Event()
#: Set by main() just before the executor spins: from then on rclpy's own signal handler
#: shuts the context down and spin() returns between two callbacks.
SPINNING = threading.Event()
#: Set once main() has taken a stop (signal or shutdown) and tears down. Until then the
#: executable shuts rclpy down again (a signal before rclpy.init() installed its handler)
#: and, before SPINNING, ends the process if a start-up step outlasts its grace period.
STOPPING = threading.Event()


class StoppedWhileStarting(Exception):
    """A stop signal came while the node was starting: main() tears down, exit code 0."""


def stop_if_signalled():
    """Raise StoppedWhileStarting if a stop signal came and the executor does not spin yet.

    Called between the start-up's steps (the model's build and warm-up); a no-op once the
    node spins (a model built then, for a parameter change, is the executor's callback and
    the executor itself stops after it).
    """
    if SIGNALLED.is_set() and not SPINNING.is_set():
        raise StoppedWhileStarting("stop signal during the start-up")


NAME_CHECK_DELAY = 1.5  # s between looks for another node of the same full name
NAME_CHECKS = 4  # looks, then no more (a duplicate is warned about once)
#: What a warning's text says besides its reason: quoted names, lists, numbers.
_VALUES = re.compile(r"'[^']*'|\[[^\]]*\]|\([^)]*\)|[-+]?(?:\d[\d.e+-]*|nan|inf)")
_REASONS_KEPT = 1000  # distinct warning reasons remembered (then forgotten at once)


class ManipDynamicsNode(Node):
    """Kinematics and dynamics of a robot arm over topics and services."""

    def __init__(self, **kwargs):
        """Declare parameters, build the model if a description is given, start I/O.

        Raises:
            StoppedWhileStarting: a stop signal came meanwhile (the node is destroyed).

        """
        super().__init__("manip_dynamics", **kwargs)
        try:
            self._set_up()
        except BaseException:
            self.destroy_node()  # its handles, now: main() has no node to destroy
            raise

    def _set_up(self):
        self._declare_parameters()
        self._robot = None
        self._model_error = "no robot_description yet (parameter empty, nothing on the topic)"
        self._latest = None            # last accepted joint_states message
        self._estimator = None         # estimator.Estimator of self._robot, made when needed
        self._contact = None           # last ~/contact published (None: detection off)
        self._estimates_wanted = (False, False, False)  # estimator.TOPICS subscribed
        self._description_sub = None
        self._topic_xml = None         # latest description heard on the topic, or None
        self._said = set()             # one-time log messages already said
        self._warned_limits = set()    # joints already said to be outside their limits
        self._loader = DescriptionLoader(
            lambda xml, values: build_robot(xml, "topic", values),
            self.create_guard_condition(self._on_description_built))

        self._warned_at = {}           # joint_states warning reason -> time.monotonic() said
        values = self._current()
        kind, _ = description_source(values)
        if kind != "topic":
            try:
                self._robot = self._build(values, set(parameters.NAMES))
            except ValueError as exc:
                name = "robot_description" if kind == "parameter" else FILE_PARAMETER
                self._model_error = f"{name} parameter refused: {exc}"
                self.get_logger().error(f"{self._model_error} (no model)")
        # Always listening, keeping the latest description: the way back from a description
        # parameter to the topic (emptying it) is judged at once on what the topic says.
        self._subscribe_description()
        self.add_on_set_parameters_callback(self._on_set_parameters)

        # No QoS event handlers on the outputs: rclpy's default ones (a warning on an
        # incompatible subscriber) are waitables that every executor wait visits, which cost
        # more per joint_states than the outputs' arithmetic. The subscriber's own default
        # handler still says when it asks for QoS these publishers do not offer.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._pub = {name: self.create_publisher(output.type, f"~/{name}", OUTPUT_QOS,
                                                 event_callbacks=quiet)
                     for name, output in outputs.OUTPUTS.items()}
        self._plan = outputs.plan(dict.fromkeys(outputs.OUTPUTS, False))  # see _planned
        self._estimate_pub = {name: self.create_publisher(estimator.TYPES[name], f"~/{name}",
                                                          OUTPUT_QOS, event_callbacks=quiet)
                              for name in estimator.TOPICS}
        self._contact_pub = self.create_publisher(estimator.TYPES["contact"], "~/contact",
                                                  CONTACT_QOS, event_callbacks=quiet)
        self._planned_at = -math.inf
        self.create_subscription(JointState, "joint_states", self._on_joint_states,
                                 JOINT_STATES_QOS)
        for srv_type, function in services.SERVICES:
            self.create_service(srv_type, f"~/{function.__name__}", self._serve(function),
                                qos_profile=SERVICE_QOS)
        self._start_diagnostics_and_markers(quiet)
        for srv_type, function in services.ROBOT_SERVICES:
            self.create_service(srv_type, f"~/{function.__name__}",
                                self._serve_robot_change(function), qos_profile=SERVICE_QOS)
        if self._robot is not None:
            self._log_model()
        elif kind == "topic":
            topic = self._description_sub.topic_name
            self._model_error = f"no robot_description yet: waiting for a URDF on {topic}"
            self.get_logger().info(
                f"no model: {self._model_error} (std_msgs/String, reliable, transient "
                f"local, as robot_state_publisher publishes it), or set the parameter "
                f"robot_description (the URDF XML) or {FILE_PARAMETER} (a path, file:// or "
                f"package:// URI, e.g. package://manip_dynamics/config/puma560.urdf)")
        self._name_checks = 0
        self._name_check = self.create_timer(NAME_CHECK_DELAY, self._check_name)

    def _check_name(self):
        """Warn, once, when another node of this full name is on the graph (discovery done).

        ROS allows it, but both then answer the same services and one set_parameters
        changes both.
        """
        self._name_checks += 1
        me = (self.get_name(), self.get_namespace())
        found = self.get_node_names_and_namespaces().count(me) > 1
        if found or self._name_checks >= NAME_CHECKS:
            # Discovery may take longer than one period on a busy machine: look a few times.
            self.destroy_timer(self._name_check)
        if found:
            self.get_logger().warning(
                f"another node named {self.get_fully_qualified_name()} is already on the "
                f"graph: both serve the same topics and services, and one set_parameters "
                f"changes both; give each its own namespace (or name)")

    def destroy_node(self):
        """Stop the description loader, then destroy the node."""
        loader = getattr(self, "_loader", None)  # None: __init__ failed before making it
        if loader is not None:
            loader.stop()
        super().destroy_node()

    # ----------------------------------------------------------------- parameters

    def _declare_parameters(self):
        """Declare every parameter of parameters.PARAMETERS."""
        for spec in parameters.PARAMETERS:
            descriptor = ParameterDescriptor(name=spec.name, type=spec.type,
                                             description=spec.description)
            if spec.type in (parameters.DOUBLES, parameters.STRINGS) and not spec.default:
                # rclpy would type an empty list as a byte array: declare the type, then
                # give the empty default unless an override already set a value.
                array = Parameter.Type(spec.type)
                declared = self.declare_parameter(spec.name, array, descriptor)
                if declared.type_ == Parameter.Type.NOT_SET:
                    self.set_parameters([Parameter(spec.name, array, [])])
            else:
                self.declare_parameter(spec.name, spec.default, descriptor)

    def _current(self):
        """Return the current (raw) parameter values as a dict."""
        return {name: self.get_parameter(name).value for name in parameters.NAMES}

    def _on_set_parameters(self, changes):
        """Validate a parameter change; apply it to the model atomically or refuse it."""
        values = self._current()
        values.update({p.name: p.value for p in changes})
        changed = {p.name for p in changes}
        # Emptying the description parameters withdraws their model: the way back to the
        # topic always succeeds; its latest description is judged with these values.
        withdrawn = (description_source(values)[0] == "topic"
                     and description_source(self._current())[0] != "topic")
        try:
            robot = self._build(values, changed)
        except ValueError as exc:
            if not withdrawn:
                self.get_logger().warning(f"parameter change refused: {exc}")
                return SetParametersResult(successful=False, reason=str(exc))
            robot = None
            self._model_error = (f"robot_description parameter emptied; the topic's "
                                 f"description is refused with these parameters: {exc}")
        if robot is not None:
            self._install(robot, new_model=bool(changed & parameters.MODEL_PARAMETERS)
                          or self._robot is None or robot.xml != self._robot.xml)
        elif withdrawn:
            if self._topic_xml is None:
                self._model_error = ("robot_description parameter emptied; nothing on the "
                                     "robot_description topic yet")
            self._robot = None  # never serve a model whose source was withdrawn
            self.get_logger().error(f"no model: {self._model_error}")
        return SetParametersResult(successful=True)

    def _build(self, values, changed):
        """Return the Robot of raw parameter ``values``, or None while there is no description.

        The source is robot.description_source's: the robot_description parameter, the
        robot_description_file (read again if ``changed`` names one of
        parameters.FILE_PARAMETERS, else the file's text of the current robot is reused),
        or the topic: its latest description, else that of the current robot if it came
        from the topic (robot.topic_sources; None before the first), never a withdrawn
        parameter's or file's description.

        Raises:
            ValueError: the description or a parameter is refused, saying why.

        """
        kind, value = description_source(values)
        robot = self._robot
        if kind == "parameter":
            return build_robot(value, "parameter", values, check=stop_if_signalled)
        if kind == "file":
            if robot is not None and robot.source == "file" \
                    and not changed & parameters.FILE_PARAMETERS:
                xml, origin = robot.xml, robot.origin
            else:
                xml, origin = read_file(values, warn=self.get_logger().warning)
            try:
                return build_robot(xml, "file", values, origin, check=stop_if_signalled)
            except ValueError as exc:
                raise ValueError(f"{FILE_PARAMETER} {value!r} ({origin}): {exc}") from None
        sources = topic_sources(self._topic_xml, robot)
        if not sources:
            parameters.validate(values)  # no model yet: what can be checked without one
            return None
        refusals = []
        for xml, source, origin in sources:
            try:
                return build_robot(xml, source, values, origin,
                                   check=stop_if_signalled)
            except ValueError as exc:
                refusals.append(exc)
        raise refusals[0]  # the preferred source's

    # ------------------------------------------------------- robot_description topic

    def _subscribe_description(self):
        if self._description_sub is None:
            self._description_sub = self.create_subscription(
                String, "robot_description", self._on_description, DESCRIPTION_QOS)

    def _on_description(self, msg):
        self._topic_xml = msg.data
        if description_source(self._current())[0] != "topic":
            return  # a description parameter wins (kept for the way back)
        self._loader.submit(msg.data, self._current())

    def _on_description_built(self):
        """Swap in (or refuse) the model the loader built from the topic."""
        result = self._loader.collect()
        if result is None or description_source(self._current())[0] != "topic":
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
        The payload is carried over onto the new robot (:meth:`_carry_payload`).
        """
        self._robot = self._carry_payload(robot)
        if new_model:
            self._warned_limits = set()
            if self._latest is not None:
                try:
                    robot.reader.read(self._latest)
                except ValueError:
                    self._latest = None  # another robot's joints: not this model's state
            self._log_model()

    def _carry_payload(self, robot):
        """Return ``robot`` with the current payload, or without it (logged) if it cannot be.

        A payload is kept across parameter changes and model reloads while its frame is a
        frame of the new model that moves with the chain; otherwise it is dropped.
        """
        payload = self._robot.payload if self._robot is not None else None
        if payload is None:
            return robot
        try:
            return with_payload(robot, payload)
        except ValueError as exc:
            self.get_logger().warning(f"payload of {payload.mass:g} kg on '{payload.frame}' "
                                      f"dropped: the new model refuses it ({exc})")
            return robot

    def _log_model(self):
        robot = self._robot
        model, source = robot.model, robot.source
        if source == "file":
            source = f"file {robot.parameters[FILE_PARAMETER]!r} ({robot.origin})"
        elif source == "topic" and self._description_sub is not None:
            source = f"topic {self._description_sub.topic_name}"
        self.get_logger().info(
            f"model from {source}: '{model.name}' {model.base_link} -> "
            f"{model.tip_link}, {model.n} joints {list(model.joint_names)}")

    # --------------------------------------------------------------- joint_states

    def _say_once(self, key, text):
        if key not in self._said:
            self._said.add(key)
            self.get_logger().info(text)

    def _on_joint_states(self, msg):
        robot = self._robot
        if robot is None:
            self._warn(f"joint_states ignored: {self._model_error}")
            return
        try:
            q, qd = robot.reader.read(msg)
        except ValueError as exc:
            self._refused += 1
            self._refusal = exc
            self._warn(f"joint_states skipped: {exc}")
            return
        self._accepted += 1
        self._accepted_at = time.monotonic()
        self._latest = msg
        self._warn_limits(robot, q)
        tip = None
        try:
            tip = self._publish_outputs(robot, q, qd, msg.header.stamp)
        except ValueError as exc:
            self._warn(f"joint_states: outputs not published: {exc}")
        except Exception as exc:  # never let one message take the node down
            self.get_logger().error(f"joint_states: outputs failed: {type(exc).__name__}: {exc}",
                                    throttle_duration_sec=WARN_PERIOD)
        try:  # on every accepted message while needed: the observer integrates
            self._estimate(robot, msg, q, qd, tip)
        except ValueError as exc:
            self.get_logger().warning(f"joint_states: external torques not estimated: {exc}",
                                      throttle_duration_sec=WARN_PERIOD)
        except Exception as exc:
            self.get_logger().error(f"joint_states: estimator failed: {type(exc).__name__}: "
                                    f"{exc}", throttle_duration_sec=WARN_PERIOD)

    def _warn(self, text):
        """Log a joint_states warning, each reason at most once every WARN_PERIOD s.

        The reason is the text without its values (names, numbers), so a NaN, a short
        velocity array and a duplicated name in a row are all said, and a flood of one
        of them once per period (rclpy's own throttle is one per call site).
        """
        reason = _VALUES.sub("", text)
        now = time.monotonic()
        if now - self._warned_at.get(reason, -math.inf) < WARN_PERIOD:
            return
        if len(self._warned_at) >= _REASONS_KEPT:
            self._warned_at.clear()
        self._warned_at[reason] = now
        self.get_logger().warning(text)

    def _warn_limits(self, robot, q):
        for value, (name, lower, upper) in zip(q.tolist(), robot.limits):
            if (value < lower or value > upper) and name not in self._warned_limits:
                self._warned_limits.add(name)
                self.get_logger().warning(
                    f"joint_states: joint '{name}' at {value:.6g} is outside its limits "
                    f"[{lower:.6g}, {upper:.6g}] (accepted; said once)")

    def _planned(self):
        """Return the outputs.Plan of the subscribed outputs, asked at most every 0.1 s.

        Six get_subscription_count calls per joint_states cost more than the Jacobian;
        a new subscriber waits at most SUBSCRIBERS_PERIOD (discovery itself takes longer).
        """
        now = time.monotonic()
        if now - self._planned_at >= SUBSCRIBERS_PERIOD:
            self._plan = outputs.plan({name: publisher.get_subscription_count() > 0
                                       for name, publisher in self._pub.items()})
            self._markers_wanted = self._markers_pub.get_subscription_count() > 0
            self._estimates_wanted = tuple(self._estimate_pub[name].get_subscription_count() > 0
                                           for name in estimator.TOPICS)
            self._planned_at = now
        return self._plan

    def _publish_outputs(self, robot, q, qd, stamp):
        """Publish each subscribed output as soon as outputs.compute has it ready.

        ~/jacobian first, the gravity torques last. An output whose result is not
        finite is not published, and said; the others still are.
        """
        plan = self._planned()
        if qd is None and plan.velocities:
            self._say_once("no velocities", "joint_states carry no velocities: "
                           f"{' and '.join(outputs.VELOCITY_OUTPUTS)} are not published "
                           "until they do")
        refused = []  # "output: reason"
        publishers = self._pub
        tip = None
        if plan.tip or any(self._estimates_wanted[1:]):  # one tip state, shared
            tip = kin.tip_state(robot.model, q, qd if plan.velocities else None)
        for name, msg in outputs.compute(robot, q, qd, stamp, plan, refused, tip):
            publishers[name].publish(msg)
            self._published += 1
        if self._markers_wanted:
            self._publish_markers(robot, q, stamp)
        if refused:
            self._warn(f"joint_states: outputs not published: {'; '.join(refused)}")
        return tip

    def _estimate(self, robot, msg, q, qd, tip):
        """Run the external-torque estimator on one joint state, if anything needs it.

        Needed while one of its topics has a subscriber or contact detection is on (and
        observer_gain > 0). Its Estimator is made anew whenever the robot is another one.
        """
        est = self._estimator
        if est is None or est.robot is not robot:
            est = self._estimator = estimator.Estimator(robot)
            if not est.detecting and self._contact is not None:
                self._publish_contact(None)  # detection stopped
        torques, wrench, wrench_tool = self._estimates_wanted
        if not est.enabled or not (est.detecting or torques or wrench or wrench_tool):
            return
        tau = robot.reader.efforts(msg)
        if qd is None or tau is None:
            self._say_once("no effort", "joint_states carry no velocities or no efforts: "
                           "the external torques, wrench and contact are not published "
                           "until they carry both")
            return
        stamp = msg.header.stamp
        r = est.update(stamp, q, qd, tau)
        if not all(map(math.isfinite, r.tolist())):
            raise ValueError("the external torques are not finite (an input is too large)")
        self._external = (time.monotonic(), robot, r)  # for ~/markers' force arrow
        if torques:
            self._estimate_pub["external_torques"].publish(est.torques_msg(stamp, r))
        if wrench or wrench_tool:
            if tip is None:
                tip = kin.tip_state(robot.model, q)
            msgs = est.wrench_msgs(stamp, r, tip)
            if msgs is None:
                raise ValueError("the external wrench is not finite (an input is too large)")
            if wrench:
                self._estimate_pub["external_wrench"].publish(msgs[0])
            if wrench_tool:
                self._estimate_pub["external_wrench_tool"].publish(msgs[1])
        if est.detecting:
            in_contact, _ = est.detector.update(r)
            if in_contact != self._contact:
                self._publish_contact(in_contact)

    def _publish_contact(self, in_contact):
        """Publish ~/contact on a change (None: detection stopped, published false)."""
        self._contact = in_contact
        self._contact_pub.publish(estimator.TYPES["contact"](data=bool(in_contact)))
        if in_contact is not None:
            self.get_logger().info(f"contact: {'on' if in_contact else 'off'}")

    # --------------------------------------------------- /diagnostics and ~/markers

    def _start_diagnostics_and_markers(self, event_callbacks):
        """Create the publishers, the 1 Hz diagnostics timer and the hot path's counters."""
        self._accepted = self._refused = self._published = 0  # joint_states, outputs
        self._accepted_at = -math.inf  # time.monotonic() of the last accepted joint_states
        self._refusal = ""             # the last joint_states refusal
        self._counted = (0, 0, 0, time.monotonic())  # the counters at the last status
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._markers_pub = self.create_publisher(MarkerArray, "~/markers", OUTPUT_QOS,
                                                  event_callbacks=event_callbacks)
        self._markers_wanted = False   # asked with the outputs' subscriber counts
        self._markers_at = -math.inf
        self._markers_msg = (None, None)  # (model, its reusable MarkerArray)
        self.create_timer(diagnostics.PERIOD, self._publish_diagnostics)

    def _contact_hooks(self, robot):
        """Return (payload, contact, r) for diagnostics and markers; None where there is none.

        The robot's payload; "in contact" / "no contact" while contact detection is on; the
        estimator's latest external joint torques r (n,) if it ran for this robot within
        markers.LIFETIME s (for the force arrow).
        """
        contact = None if self._contact is None else \
            ("in contact" if self._contact else "no contact")
        external = getattr(self, "_external", None)
        r = None
        if external is not None and external[1] is robot and \
                time.monotonic() - external[0] < markers.LIFETIME:
            r = external[2]
        return getattr(robot, "payload", None), contact, r

    def _publish_markers(self, robot, q, stamp):
        """Publish ~/markers of q, at most markers.MAX_RATE times a second."""
        now = time.monotonic()
        if now - self._markers_at < 1.0 / markers.MAX_RATE:
            return
        self._markers_at = now
        model, msg = self._markers_msg
        if model is not robot.model:
            self._markers_msg = (robot.model, markers.make_markers(robot.model))
            msg = self._markers_msg[1]
        msg = markers.markers(msg, robot, q, stamp, self._contact_hooks(robot)[2])
        if msg is not None:
            self._markers_pub.publish(msg)
            self._published += 1

    def _publish_diagnostics(self):
        """Publish the 1 Hz /diagnostics status from the counters and the latest state."""
        now = time.monotonic()
        counts = (self._accepted, self._refused, self._published)
        *before, then = self._counted
        self._counted = (*counts, now)
        period = max(now - then, 1e-9)
        rates = [(c - b) / period for c, b in zip(counts, before)]
        robot, latest, q, qd = self._robot, self._latest, None, None
        if robot is not None and latest is not None:
            try:
                q, qd = robot.reader.read(latest)
            except ValueError:
                pass
        payload, contact, _ = self._contact_hooks(robot)
        snapshot = diagnostics.Snapshot(
            self.get_fully_qualified_name(), robot, self._model_error, q, qd, *rates,
            now - self._accepted_at, str(self._refusal), payload, contact)
        try:
            status = diagnostics.status(snapshot)
        except Exception as exc:  # never let the status take the node down
            status = diagnostics.DiagnosticStatus(
                level=diagnostics.ERROR, name=snapshot.name,
                message=f"internal error: {type(exc).__name__}: {exc}")
        self._diagnostics_pub.publish(
            diagnostics.diagnostic_array(status, self.get_clock().now().to_msg()))

    # ------------------------------------------------------------------ services

    def _serve_robot_change(self, function):
        """Return the callback of a service that replaces the robot (set_payload).

        A refusal keeps the robot; an accepted request swaps the new one in, one assignment.
        The log says when the payload changes; the same payload set again is not logged
        again (a driver that re-sends its load every cycle would flood the log, and
        rclpy's logger costs 0.5-0.65 ms a line here, most of it inspect.getframeinfo).
        """
        def callback(request, response):
            robot = self._robot
            if robot is None:
                response.success, response.message = False, f"no model: {self._model_error}"
                return response
            changed = []  # (new robot, what it says)

            def change(*args):
                changed.append((function(*args), response.message))
            error = services.answer(change, robot, self._latest, request, response)
            if error is not None:
                self.get_logger().error(f"{function.__name__}: {error}")
            elif changed:
                self._robot, response.message = changed[0]
                if not same_payload(robot.payload, self._robot.payload):
                    self.get_logger().info(f"{function.__name__}: {response.message}")
            return response
        return callback

    def _serve(self, function):
        """Return the service callback of ``function``: every request gets an answer."""
        def callback(request, response):
            robot = self._robot
            if robot is None:
                response.success, response.message = False, f"no model: {self._model_error}"
                return response
            error = services.answer(function, robot, self._latest, request, response)
            if error is not None:
                self.get_logger().error(f"{function.__name__}: {error}")
            return response
        return callback


def main(args=None):
    """Run the node until Ctrl-C or SIGTERM; exit code 0, also when the signal comes early.

    rclpy's handlers turn SIGINT and SIGTERM into a shutdown of the context. The
    executor is made first, because made after such a shutdown it fails; a signal
    that arrives while the node is being built makes that construction fail, which
    is then no error: the next rclpy call raises, or the next step of the model's
    build (StoppedWhileStarting, with the executable's SIGNALLED). A timer wakes the
    executor every SHUTDOWN_POLL s, and spin() checks the context between waits, so
    the shutdown is seen even if the signal's wake-up of the wait is missed (seen
    here: a node with nothing else to do kept waiting 6 s). Not
    spin_once(timeout_sec=...) in a loop: rclpy makes a new timer for the timeout
    after every callback, which cost more than the outputs' math.
    Any error after a stop signal (SIGNALLED) is part of the stop, not a failure.
    """
    ROS_STARTING.set()
    rclpy.init(args=args)
    executor = SingleThreadedExecutor()
    node = None
    try:
        node = ManipDynamicsNode()
        node.create_timer(SHUTDOWN_POLL, lambda: None)
        executor.add_node(node)
        stop_if_signalled()
        SPINNING.set()
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException, StoppedWhileStarting):
        pass
    except Exception:
        if rclpy.ok() and not SIGNALLED.is_set():
            raise  # a real error, not a signal's interrupt or shutdown reaching the start-up
    finally:
        STOPPING.set()
        stopping = time.monotonic()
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
        rclpy.logging.get_logger("manip_dynamics").info(
            f"stopped: teardown took {time.monotonic() - stopping:.3f} s")


if __name__ == "__main__":
    main()
