"""The manip_dynamics ROS 2 node: wiring between rclpy and the plain classes that do the work.

Subscribes ``joint_states`` (:class:`.joint_states.JointStatesHandler`: the outputs of
:mod:`.outputs`, the estimator, the markers) and ``robot_description``; serves every
entry of :data:`.services.SERVICES` as ``~/<name>`` (the long ones, check_trajectory and
retime_trajectory, from a thread of their own: :mod:`.long_requests`); publishes
``/diagnostics`` at 1 Hz. An answer rclpy could not deliver is sent again
(:mod:`.answers`).
Where the model comes from and when it changes is :class:`.model_state.ModelState`'s;
the parameters are declared from the one table of :mod:`.parameters`. docs/node.md
lists every parameter, topic and service; docs/design.md says why it is built this way.

Run: ``ros2 run manip_dynamics manip_dynamics_node --ros-args --params-file
install/manip_dynamics/share/manip_dynamics/config/puma560.yaml`` (or the installed
executable ``lib/manip_dynamics/manip_dynamics_node`` where ``ros2`` is missing).
"""

import gc
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from manip_dynamics_interfaces.msg import ModelInfo
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from . import diagnostics, estimator, outputs, parameters, services
from .answers import AnswerSender
from .joint_states import CONTACT_CHECK_PERIOD, JointStatesHandler
from .long_requests import LongRequests
from .model_state import DescriptionLoader, ModelState, build_robot, warm_up_rest
from .parameter_service import ParameterService
from .robot import Robot, same_payload
from .stop import (ROS_STARTING, SIGNALLED, SPINNING, STOPPING, StoppedWhileStarting,
                   stop_if_signalled)

#: joint_states: best effort receives from reliable and best-effort publishers; keep the
#: newest only, so that under overload the node works on fresh data, never on a backlog.
JOINT_STATES_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                              reliability=ReliabilityPolicy.BEST_EFFORT,
                              durability=DurabilityPolicy.VOLATILE)
#: robot_description as robot_state_publisher publishes it; ~/contact, a latched state.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Services: 100 requests deep instead of 10 (16 clients calling back to back lost requests).
SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE)
SHUTDOWN_POLL = 0.1  # s: main() sees a shutdown at most this late
NAME_CHECK_DELAY = 1.5  # s between looks for another node of the same full name
NAME_CHECKS = 4  # looks, then no more (a duplicate is warned about once)


class ManipDynamicsNode(Node):
    """Kinematics and dynamics of a robot arm over topics and services."""

    def __init__(self, **kwargs):
        """Declare parameters, build the model if a description is given, start I/O.

        Raises:
            StoppedWhileStarting: a stop signal came meanwhile (the node is destroyed).

        """
        # rclpy's parameter services would set parameters in the executor's thread; ours
        # build the change's model in a thread of their own (.parameter_service).
        super().__init__("manip_dynamics", start_parameter_services=False, **kwargs)
        self._loader = self._long = None
        try:
            self._set_up()
        except BaseException:
            self.destroy_node()  # its handles, now: main() has no node to destroy
            raise

    def _set_up(self):
        parameters.declare(self)
        log = self.get_logger()
        self.state = ModelState(log, self._current, self.resolve_topic_name("robot_description"),
                                check=stop_if_signalled)
        self._parameter_service = ParameterService(
            self, self.state.prepare, self.create_guard_condition(lambda: None).trigger)
        self._loader = self.state.loader = DescriptionLoader(
            lambda xml, values: build_robot(xml, "topic", values),
            self.create_guard_condition(self.state.model_built))
        self._model_pub = self.create_publisher(ModelInfo, "~/model", LATCHED_QOS)
        self.state.on_change = self._publish_model
        # Always listening, keeping the latest description: the way back from a description
        # parameter to the topic (emptying it) is judged at once on what the topic says.
        self.create_subscription(String, "robot_description",
                                 lambda msg: self.state.description_arrived(msg.data),
                                 LATCHED_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # No QoS event handlers on the outputs: rclpy's default ones are waitables that every
        # executor wait visits, which cost more per joint_states than the outputs' arithmetic.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)

        def publisher(msg_type, name, qos=OUTPUT_QOS):
            return self.create_publisher(msg_type, name, qos, event_callbacks=quiet)
        self.joint_states = JointStatesHandler(
            self.state, log,
            {name: publisher(output.type, f"~/{name}")
             for name, output in outputs.OUTPUTS.items()},
            {name: publisher(estimator.TYPES[name], f"~/{name}") for name in estimator.TOPICS},
            publisher(estimator.TYPES["contact"], "~/contact", LATCHED_QOS),
            publisher(MarkerArray, "~/markers"))
        self.create_subscription(JointState, "joint_states", self.joint_states.on_joint_states,
                                 JOINT_STATES_QOS)
        for service in services.SERVICES:
            if not service.long:
                self.create_service(service.type, f"~/{service.name}", self._serve(service),
                                    qos_profile=SERVICE_QOS)
        sender = AnswerSender(self, log)
        for service in self.services:  # rclpy's parameter services too
            sender.wrap(service)
        self._long = LongRequests(self, [s for s in services.SERVICES if s.long], self._serve,
                                  SERVICE_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(diagnostics.PERIOD, self._publish_diagnostics)
        self.create_timer(CONTACT_CHECK_PERIOD, self.joint_states.check_contact)
        self._name_checks = 0
        self._name_check = self.create_timer(NAME_CHECK_DELAY, self._check_name)
        # The first model last: every endpoint exists by now, so DDS discovery (in its own
        # threads) goes on while the model is built; a request that comes meanwhile waits
        # in its queue until the executor spins, and finds the model.
        self.state.start()
        self._publish_model()
        self._long.start()  # its thread serves at once: after the first model
        if self.state.warm_up_later:  # once the executor spins: the rest, in a thread
            self._later = self.create_timer(0.0, self._warm_up_rest)

    def _warm_up_rest(self):
        """Warm up the first model's remaining services in a thread (model_state.warm_up)."""
        self.destroy_timer(self._later)
        if self.state.robot is not None:
            threading.Thread(target=warm_up_rest, args=(self.state.robot, self.get_logger()),
                             daemon=True).start()

    def destroy_node(self):
        """Stop the long requests' thread and the description loader, then destroy the node."""
        if self._long is not None:
            self._long.stop()
        if self._loader is not None:
            self._loader.stop()
        super().destroy_node()

    # ----------------------------------------------------------------- parameters

    def _current(self):
        """Return the current (raw) parameter values as a dict."""
        return {name: self.get_parameter(name).value for name in parameters.NAMES}

    def _on_set_parameters(self, changes):
        """Validate a parameter change; apply it to the model atomically or refuse it."""
        reason = self.state.parameters_changed({p.name: p.value for p in changes})
        return SetParametersResult(successful=reason is None, reason=reason or "")

    # ------------------------------------------------------------------ services

    def _serve(self, service):
        """Return the callback of a service entry: every request gets an answer.

        A service function that returns a Robot (set_payload, identify_payload with apply)
        makes it current in one assignment; the log says when the payload changes (not
        when the same one is set again: a driver re-sending its load would flood the log).
        The long services' callbacks run in their own thread (:mod:`.long_requests`): they
        read the robot once, as every callback does, and never return one.
        """
        def callback(request, response):
            state = self.state
            robot = state.robot
            if robot is None:
                response.success, response.message = False, state.refusal()
                return response
            changed = []

            def run(*args):
                changed.append(service.function(*args))
                return changed[0]
            error = services.answer(run, robot, state.latest, request, response)
            if error is not None:
                self.get_logger().error(f"{service.name}: {error}")
            elif changed and isinstance(changed[0], Robot):  # set_payload, identify_payload
                state.set_robot(changed[0])
                if not same_payload(robot.payload, changed[0].payload):
                    self.get_logger().info(f"{service.name}: {response.message}")
            return response
        return callback

    def _publish_model(self):
        """Publish ~/model: the current model's ModelInfo, or success false and why none."""
        msg = ModelInfo()
        if self.state.robot is None:
            msg.success, msg.message = False, self.state.refusal()
            msg.generation = self.state.generation
        else:
            services.model_info(self.state.robot, msg)
            msg.success = True
        self._model_pub.publish(msg)

    # --------------------------------------------------------------------- timers

    def _publish_diagnostics(self):
        """Publish the 1 Hz /diagnostics status from the counters and the latest state."""
        snapshot = self.joint_states.snapshot(self.get_fully_qualified_name())
        self._diagnostics_pub.publish(
            diagnostics.status_array(snapshot, self.get_clock().now().to_msg()))

    def _check_name(self):
        """Warn, once, when another node of this full name is on the graph (discovery done)."""
        self._name_checks += 1
        me = (self.get_name(), self.get_namespace())
        found = self.get_node_names_and_namespaces().count(me) > 1
        if found or self._name_checks >= NAME_CHECKS:
            self.destroy_timer(self._name_check)  # discovery may take a few periods
        if found:
            self.get_logger().warning(
                f"another node named {self.get_fully_qualified_name()} is already on the "
                f"graph: both serve the same topics and services, and one set_parameters "
                f"changes both; give each its own namespace (or name)")


def main(args=None):
    """Run the node until Ctrl-C or SIGTERM; exit code 0, also when the signal comes early.

    The executor is made before the node (made after a signal's shutdown it fails); a
    signal while the node is built stops the build at its next step (:mod:`.stop`). A
    timer wakes the executor every SHUTDOWN_POLL s so that a missed wake-up cannot keep
    it waiting (not spin_once with a timeout: a new rcl timer per wait). Any error after
    a stop signal is part of the stop, not a failure (docs/design.md).
    """
    ROS_STARTING.set()
    rclpy.init(args=args)
    executor = SingleThreadedExecutor()
    node = None
    try:
        node = ManipDynamicsNode()
        node.create_timer(SHUTDOWN_POLL, lambda: None)
        executor.add_node(node)
        # Everything the start made (modules, numba's registries, the model: ~160 000
        # objects) to the permanent generation: a full collection, which a 10 000-point
        # request triggers, then scans only what came later (450 ms -> 150 ms measured).
        gc.freeze()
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
        except Exception:  # "rcl_shutdown already called": rclpy's handler was first
            if rclpy.ok():
                raise
        rclpy.logging.get_logger("manip_dynamics").info(
            f"stopped: teardown took {time.monotonic() - stopping:.3f} s")


if __name__ == "__main__":
    main()
