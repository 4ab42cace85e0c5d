"""Tests of manip_dynamics.client against the installed node running as its own process.

One node process on the shipped PUMA 560 serves the module (started once: it
compiles nothing after the first run, but DDS discovery takes a while); every
test makes its own rclpy Context and node. Answers are compared with the
library computed in this process on the same model. The services the node does
not serve yet (set_payload, check_trajectory, compute_dynamics) are tested on
message objects alone: request building and reply conversion.
"""

import math
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Duration
from manip_dynamics_interfaces.srv import (CheckTrajectory, ComputeDynamics, ComputeJacobian,
                                           InverseDynamics, SetPayload)
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from manip_dynamics import differential, dynamics
from manip_dynamics import kinematics as kin
from manip_dynamics.client import (ManipDynamicsClient, ManipDynamicsError, ServiceNotAvailable,
                                   ServiceTimeout)
from manip_dynamics.model import Model
from manip_dynamics.msg_adapters import client_messages as cm
from ros_helpers import config_text, interrupt, unique_namespace

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PUMA = config_text("puma560.urdf")
MODEL = Model.from_urdf(PUMA, base_link="base_link", tip_link="tool0")
JOINTS = list(MODEL.joint_names)
ROTOR = np.array([0.7840, 2.3248, 0.5769, 0.1908, 0.1707, 0.1941])  # config/puma560.yaml
GRAVITY = np.array([0.0, 0.0, -9.80665])
CONFIGS = {
    "nominal": np.array([0.0, math.pi / 4, -math.pi, 0.0, math.pi / 4, 0.0]),
    "general": np.array([0.3, -0.4, -1.2, 0.7, 0.9, -0.5]),
}
TIMEOUT = 10.0  # s for any answer the node should give


def installed_executable():
    from ament_index_python.packages import get_package_prefix

    path = os.path.join(get_package_prefix("manip_dynamics"), "lib", "manip_dynamics",
                        "manip_dynamics_node")
    assert os.access(path, os.X_OK), f"not installed: {path} (run make test, it builds)"
    return path


def start_node_process(ns, folder):
    """Start the installed node on the PUMA 560 in namespace ``ns``; return it once it answers.

    ``folder``: where its parameter file is written.
    """
    params = folder / "params.yaml"
    urdf = "\n".join("      " + line for line in PUMA.splitlines())
    params.write_text("/**:\n  ros__parameters:\n    robot_description: |\n"
                      f"{urdf}\n    base_link: base_link\n    tip_link: tool0\n"
                      f"    actuator_inertia: {ROTOR.tolist()}\n")
    process = subprocess.Popen([installed_executable(), "--ros-args", "-r", f"__ns:={ns}",
                                "--params-file", str(params)],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        ready = Session(ns)
        try:  # up (it compiles nothing after the first run, but this machine may be busy)
            ready.client.connect(["compute_jacobian"], timeout=90.0)
        finally:
            ready.close()
    except BaseException:
        interrupt(process)
        raise
    return process


@pytest.fixture(scope="module")
def namespace(tmp_path_factory):
    """Start the installed node on the PUMA 560 in a namespace of its own; yield it."""
    ns = unique_namespace("client")
    process = start_node_process(ns, tmp_path_factory.mktemp("client"))
    try:
        yield ns
    finally:
        output, _ = interrupt(process)
        assert process.returncode == 0, output


class Session:
    """A private rclpy context with one node and a client of the module's node."""

    def __init__(self, ns, **client_args):
        """Initialise the context, the caller's node and the client."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("client_test", namespace=ns, context=self.context)
        self.ns = ns
        client_args.setdefault("joint_names", JOINTS)
        client_args.setdefault("timeout", TIMEOUT)
        self.client = ManipDynamicsClient(self.node, ns, **client_args)
        self.executors = []

    def close(self):
        """Stop the executors, destroy the node and shut the context down."""
        for executor in self.executors:
            executor.shutdown(timeout_sec=2.0)
        self.client.destroy()
        self.node.destroy_node()
        self.context.try_shutdown()

    def spin_in_background(self, executor_type):
        """Spin the node in ``executor_type`` in a daemon thread; return the executor."""
        executor = executor_type(context=self.context)
        executor.add_node(self.node)
        self.executors.append(executor)
        threading.Thread(target=executor.spin, daemon=True).start()
        return executor

    def publish_joint_states(self, q, until, timeout=TIMEOUT, qd=None, stamp_sec=7):
        """Publish q (and qd) on the node's joint_states until ``until()`` is true."""
        publisher = self.node.create_publisher(JointState, f"{self.ns}/joint_states", 10)
        msg = JointState(name=JOINTS, position=[float(v) for v in q])
        if qd is not None:
            msg.velocity = [float(v) for v in qd]
        msg.header.stamp.sec = stamp_sec
        deadline = time.monotonic() + timeout
        try:
            while time.monotonic() < deadline:
                publisher.publish(msg)
                if until():
                    return True
            return False
        finally:
            self.node.destroy_publisher(publisher)


@pytest.fixture
def session(namespace):
    """Yield a :class:`Session` (own context, own spinning) on the module's node."""
    s = Session(namespace)
    try:
        yield s
    finally:
        s.close()


def assert_jacobian(result, q, tip, axes, point):
    tip_name, axes_name = tip or "tool0", axes or "base_link"
    expected = kin.jacobian(MODEL, q, tip_name, axes_name, point)
    np.testing.assert_allclose(result.J, expected, atol=1e-12)
    assert (result.frame, result.tip_frame, result.base_frame) == (axes_name, tip_name,
                                                                   "base_link")
    assert result.joint_names == JOINTS
    np.testing.assert_allclose(result.point, np.zeros(3) if point is None else point)
    np.testing.assert_allclose(result.pose, kin.forward_kinematics(MODEL, q)[tip_name],
                               atol=1e-12)
    np.testing.assert_allclose(result.manipulability, kin.manipulability(expected),
                               rtol=1e-9, atol=1e-15)


# ------------------------------------------------------ the four services

JACOBIAN_CASES = [(config, tip, axes, point)
                  for config in CONFIGS
                  for tip, axes, point in (("", "", None), ("", "tool0", None),
                                           ("tool0", "camera_link", [0.01, -0.02, 0.1]),
                                           ("link3", "link3", None),
                                           ("camera_link", "", [0.0, 0.0, 0.05]))]


@pytest.mark.parametrize("config, tip, axes, point", JACOBIAN_CASES,
                         ids=[f"{c}-tip_{t or 'default'}-axes_{a or 'base'}-"
                              f"{'point' if p else 'origin'}" for c, t, a, p in JACOBIAN_CASES])
def test_jacobian_equals_the_library(session, config, tip, axes, point):
    q = CONFIGS[config]
    assert_jacobian(session.client.compute_jacobian(q, tip_frame=tip, axes=axes, point=point),
                    q, tip, axes, point)


@pytest.mark.parametrize("config", CONFIGS)
def test_transform_motion_by_frames_and_by_transform(session, config):
    q = CONFIGS[config]
    D = np.array([-0.01, 0.01, 0.002, 0.003, -0.02, 0.1])
    by_frames = session.client.transform_differential_motion(D, "camera_link", "tool0", q=q)
    T = kin.pose_between(MODEL, q, "camera_link", "tool0")
    D_target, M = differential.transform_motion_and_matrix(D, T)
    np.testing.assert_allclose(by_frames.motion, D_target, atol=1e-12)
    np.testing.assert_allclose(by_frames.matrix, M, atol=1e-12)
    np.testing.assert_allclose(by_frames.delta_target, differential.delta_matrix(D_target),
                               atol=1e-12)
    np.testing.assert_allclose(by_frames.delta_source, differential.delta_matrix(D), atol=0)
    by_transform = session.client.transform_differential_motion(D, transform=T)
    np.testing.assert_allclose(by_transform.motion, D_target, atol=1e-12)
    np.testing.assert_allclose(by_transform.matrix, M, atol=1e-12)


@pytest.mark.parametrize("config", CONFIGS)
@pytest.mark.parametrize("axes, damping", [("", 0.0), ("tool0", 0.05)],
                         ids=["base-pinv", "tool-damped"])
def test_joint_velocities_equal_the_library(session, config, axes, damping):
    q = CONFIGS[config]
    twist = np.array([0.05, -0.02, 0.01, 0.0, 0.1, -0.05])
    result = session.client.twist_to_joint_velocities(twist, axes=axes, q=q, damping=damping)
    J = kin.jacobian(MODEL, q, "tool0", axes or "base_link")
    expected = kin.joint_rates(J, twist, damping=damping)
    np.testing.assert_allclose(result.velocities, expected.velocities, rtol=1e-9, atol=1e-12)
    assert result.joint_names == JOINTS
    assert result.near_singular == expected.near_singular
    np.testing.assert_allclose(result.manipulability, expected.manipulability, rtol=1e-9)


@pytest.mark.parametrize("config", CONFIGS)
@pytest.mark.parametrize("wrench_frame", ["", "tool0"], ids=["wrench_base", "wrench_tool"])
@pytest.mark.parametrize("order", ["chain", "reversed"])
def test_inverse_dynamics_equals_the_library(session, config, wrench_frame, order):
    q = CONFIGS[config]
    qd = np.array([0.2, -0.3, 0.5, 0.1, -0.4, 0.6])
    qdd = np.array([1.0, 0.5, -0.7, 2.0, -1.5, 0.3])
    F = np.array([1.0, -2.0, -20.0, 0.1, 0.2, -0.3])
    terms = dynamics.inverse_dynamics_terms(MODEL, q, qd, qdd, gravity=GRAVITY, armature=ROTOR,
                                            wrench=F, wrench_frame="tool0",
                                            wrench_axes=wrench_frame or "base_link")
    index = np.arange(6) if order == "chain" else np.arange(6)[::-1]
    names = [JOINTS[i] for i in index]
    result = session.client.inverse_dynamics(q[index], qd[index], qdd[index], joint_names=names,
                                             tip_wrench=F, tip_wrench_frame=wrench_frame)
    assert result.joint_names == names
    for part, expected in (("efforts", terms.total), ("inertial", terms.inertial),
                           ("velocity", terms.velocity), ("gravity", terms.gravity),
                           ("external", terms.external)):
        np.testing.assert_allclose(getattr(result, part), expected[index], atol=1e-9,
                                   err_msg=part)
    np.testing.assert_allclose(result.mass_matrix, terms.mass_matrix[np.ix_(index, index)],
                               atol=1e-12)
    np.testing.assert_allclose(terms.total, dynamics.rnea(
        MODEL, q, qd, qdd, gravity=GRAVITY, armature=ROTOR, wrench=F, wrench_frame="tool0",
        wrench_axes=wrench_frame or "base_link"), atol=1e-9)


def test_latest_joint_states_and_joint_names_learned(namespace):
    s = Session(namespace, joint_names=None)
    try:
        q = CONFIGS["general"]
        assert s.publish_joint_states(q, lambda: _answers(s.client, q))
        assert s.client.joint_names == JOINTS  # told by the first q=None Jacobian
        result = s.client.compute_jacobian(axes="tool0")
        assert_jacobian(result, q, "", "tool0", None)
        assert result.stamp_ns == 7 * 10**9  # the joint_states' stamp
        gravity = s.client.inverse_dynamics().gravity  # q and qd from the latest too
        np.testing.assert_allclose(gravity, dynamics.gravity_term(MODEL, q, gravity=GRAVITY),
                                   atol=1e-9)
    finally:
        s.close()


def _answers(client, q):
    """Return True once the node's latest joint_states is ``q`` (asked with q=None)."""
    try:
        result = client.compute_jacobian(timeout=1.0)
    except (ManipDynamicsError, ServiceNotAvailable):  # no joint_states yet, or discovery
        return False
    return np.allclose(result.pose, kin.forward_kinematics(MODEL, q).tip, atol=1e-12)


# ---------------------------------------------------------- failures


def test_refusal_raises_with_the_nodes_message(session):
    q = CONFIGS["nominal"]
    with pytest.raises(ManipDynamicsError) as refused:
        session.client.compute_jacobian(q, tip_frame="no_such_frame")
    assert refused.value.service == f"{session.ns}/manip_dynamics/compute_jacobian"
    assert refused.value.message.startswith("tip_frame: expected a frame of the chain")
    assert "'no_such_frame'" in refused.value.message
    with pytest.raises(ManipDynamicsError, match="tip_wrench_frame: expected '' .* got 'link3'"):
        session.client.inverse_dynamics(q, tip_wrench_frame="link3")
    with pytest.raises(ManipDynamicsError, match=r"joint_names: expected every chain joint, "
                                                 r"missing \['joint6'\]"):
        session.client.inverse_dynamics(q[:5], joint_names=JOINTS[:5])
    with pytest.raises(ManipDynamicsError, match=r"positions: expected 6 values .* got 5"):
        session.client.call("inverse_dynamics", InverseDynamics.Request(positions=[0.0] * 5))
    # Checked in the client before anything is sent: the argument is named.
    with pytest.raises(ValueError, match=r"q: expected shape \(6,\), got shape \(5,\)"):
        session.client.compute_jacobian(q[:5])
    with pytest.raises(ValueError, match="twist: expected shape"):
        session.client.twist_to_joint_velocities(np.zeros(3), q=q)
    # The client still works after refusals.
    assert_jacobian(session.client.compute_jacobian(q), q, "", "", None)


def test_no_node_raises_service_not_available_after_the_timeout(ros_context):
    node = rclpy.create_node("lonely", context=ros_context)
    client = ManipDynamicsClient(node, unique_namespace("nobody"), joint_names=JOINTS)
    start = time.monotonic()
    with pytest.raises(ServiceNotAvailable, match="compute_jacobian: service not available"
                                                  r" after 0.5 s") as error:
        client.compute_jacobian(np.zeros(6), timeout=0.5)
    elapsed = time.monotonic() - start
    assert isinstance(error.value, TimeoutError)
    assert error.value.service.endswith("/manip_dynamics/compute_jacobian")
    assert 0.5 <= elapsed < 1.5, elapsed
    node.destroy_node()


@pytest.mark.parametrize("relative", [False, True])
def test_service_not_available_names_the_domain_and_namespace_searched(ros_context, relative):
    """Issue item 2: a node on another ROS_DOMAIN_ID looks like no node: the message says
    where the client looked (domain and namespace), so the mismatch shows."""
    nobody = unique_namespace("nobody")
    node = rclpy.create_node("lonely", namespace="/caller", context=ros_context)
    client = ManipDynamicsClient(node, nobody.lstrip("/") if relative else nobody,
                                 joint_names=JOINTS)
    searched = f"/caller{nobody}" if relative else nobody
    domain = ros_context.get_domain_id()
    with pytest.raises(ServiceNotAvailable) as error:
        client.compute_jacobian(np.zeros(6), timeout=0.3)
    message = str(error.value)
    assert f"ROS_DOMAIN_ID {domain}" in message, message
    assert f"namespace '{searched}'" in message, message
    assert message.startswith(f"{searched}/manip_dynamics/compute_jacobian: service not "
                              f"available after 0.3 s"), message
    assert (error.value.domain_id, error.value.namespace) == (domain, searched)
    node.destroy_node()


def test_a_server_that_never_answers_raises_service_timeout(ros_context):
    ns = unique_namespace("silent")
    # A server in a context nobody spins: discovered, never answering.
    silent_context = rclpy.Context()
    rclpy.init(context=silent_context)
    server = rclpy.create_node("manip_dynamics", namespace=ns, context=silent_context)
    server.create_service(ComputeJacobian, "~/compute_jacobian", lambda req, res: res)
    node = rclpy.create_node("caller", namespace=ns, context=ros_context)
    client = ManipDynamicsClient(node, ns, joint_names=JOINTS)
    try:
        deadline = time.monotonic() + TIMEOUT
        ready = client._client("compute_jacobian")
        while not ready.service_is_ready() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert ready.service_is_ready()
        for _ in range(2):  # the first call (with its resends) and a later one
            start = time.monotonic()
            with pytest.raises(ServiceTimeout, match="compute_jacobian: no answer within 0.4 s"):
                client.compute_jacobian(np.zeros(6), timeout=0.4)
            elapsed = time.monotonic() - start
            assert 0.4 <= elapsed < 1.2, elapsed
        assert not ready._pending_requests  # every request dropped
        # In an executor nobody spins, the client waits for another thread: the error says so.
        idle = SingleThreadedExecutor(context=ros_context)
        idle.add_node(node)
        with pytest.raises(ServiceTimeout, match="waited for another thread to spin"):
            client.compute_jacobian(np.zeros(6), timeout=0.3)
        idle.shutdown()
    finally:
        node.destroy_node()
        server.destroy_node()
        silent_context.try_shutdown()


# ----------------------------------------------------- waiting modes and async


@pytest.mark.parametrize("executor_type", [SingleThreadedExecutor, MultiThreadedExecutor])
def test_node_spun_in_a_background_thread(namespace, executor_type):
    s = Session(namespace)
    try:
        executor = s.spin_in_background(executor_type)
        for config, q in CONFIGS.items():
            assert_jacobian(s.client.compute_jacobian(q, axes="tool0"), q, "", "tool0", None)
            gravity = s.client.inverse_dynamics(q).gravity
            np.testing.assert_allclose(gravity, dynamics.gravity_term(MODEL, q, gravity=GRAVITY),
                                       atol=1e-9, err_msg=config)
        with pytest.raises(ManipDynamicsError, match="tip_frame"):
            s.client.compute_jacobian(CONFIGS["nominal"], tip_frame="nowhere")
        assert s.node.executor is executor  # waited on an event: the node was left alone
        assert s.client._executor is None    # no private executor was made
    finally:
        s.close()


def test_own_spinning_keeps_the_callers_callbacks_going(session):
    heard = []
    session.node.create_subscription(JointState, f"{session.ns}/joint_states", heard.append, 10)
    q = CONFIGS["nominal"]
    assert session.publish_joint_states(q, lambda: session.client.compute_jacobian(q) and heard)
    assert session.node.executor is session.client._executor  # the private one


def test_explicit_executor_is_spun(namespace):
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("explicit", namespace=namespace, context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        client = ManipDynamicsClient(node, namespace, joint_names=JOINTS, executor=executor,
                                     timeout=TIMEOUT)
        q = CONFIGS["general"]
        assert_jacobian(client.compute_jacobian(q), q, "", "", None)
        assert node in executor.get_nodes()
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def test_async_variants(session):
    q = CONFIGS["general"]
    c = session.client
    futures = [c.start(c.compute_jacobian, q, axes="tool0"),
               c.start(c.inverse_dynamics, q),
               c.start(c.twist_to_joint_velocities, [0.05, 0, 0, 0, 0, 0], q=q),
               c.start(c.transform_differential_motion, [0.01, 0, 0, 0, 0, 0.1],
                       "camera_link", "tool0", q=q),
               c.start(c.compute_jacobian, q, tip_frame="nowhere")]
    assert_jacobian(session.client.wait(futures[0]), q, "", "tool0", None)
    # Any way of spinning completes them, e.g. the executor the client spins.
    executor = session.client._executor
    for future in futures[1:]:
        executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
        assert future.done()
    np.testing.assert_allclose(futures[1].result().gravity,
                               dynamics.gravity_term(MODEL, q, gravity=GRAVITY), atol=1e-9)
    assert futures[2].result().joint_names == JOINTS
    assert futures[3].result().motion.shape == (6,)
    with pytest.raises(ManipDynamicsError, match="tip_frame: .*'nowhere'"):
        futures[4].result()


def test_async_in_a_background_thread(namespace):
    s = Session(namespace)
    try:
        s.spin_in_background(MultiThreadedExecutor)
        q = CONFIGS["nominal"]
        done = threading.Event()
        future = s.client.start(s.client.compute_jacobian, q)
        future.add_done_callback(lambda _: done.set())
        assert done.wait(TIMEOUT)
        assert_jacobian(future.result(), q, "", "", None)
    finally:
        s.close()


# ----------------------------------------------------------------- outputs


def test_readers_give_the_latest_outputs_as_numpy(session):
    q = CONFIGS["general"]
    qd = np.array([0.2, -0.3, 0.5, 0.1, -0.4, 0.6])
    client = session.client
    assert client.latest_jacobian() is None  # subscribes; nothing yet
    assert client.latest_jacobian(tool_axes=True) is None
    assert client.latest_pose() is None and client.latest_twist() is None
    assert client.latest_gravity_torques() is None

    def all_in():
        try:
            client.wait_for("gravity_torques", timeout=0.02)  # spins the node meanwhile
        except TimeoutError:
            pass
        return all(value is not None for value in (
            client.latest_jacobian(), client.latest_jacobian(tool_axes=True),
            client.latest_pose(), client.latest_twist(), client.latest_gravity_torques()))
    assert session.publish_joint_states(q, all_in, qd=qd, stamp_sec=11)
    for tool_axes, axes in ((False, "base_link"), (True, "tool0")):
        latest = client.latest_jacobian(tool_axes=tool_axes)
        np.testing.assert_allclose(latest.J, kin.jacobian(MODEL, q, "tool0", axes), atol=1e-12)
        assert latest.frame == axes and latest.stamp_ns == 11 * 10**9 and latest.pose is None
    pose = client.latest_pose()
    np.testing.assert_allclose(pose.value, kin.forward_kinematics(MODEL, q).tip, atol=1e-9)
    assert pose.frame == "base_link"
    twist = client.latest_twist()
    np.testing.assert_allclose(twist.value, kin.jacobian(MODEL, q, "tool0", "base_link") @ qd,
                               atol=1e-12)
    torques = client.latest_gravity_torques()
    np.testing.assert_allclose(torques.value, dynamics.gravity_term(MODEL, q, gravity=GRAVITY),
                               atol=1e-9)
    assert torques.joint_names == JOINTS
    with pytest.raises(TimeoutError, match="jacobian_tool: no message within 0.2 s"):
        client.wait_for_jacobian(timeout=0.2, tool_axes=True)  # nothing new is published


def test_wait_for_jacobian_from_a_background_thread(namespace):
    s = Session(namespace)
    try:
        s.spin_in_background(MultiThreadedExecutor)
        q = CONFIGS["nominal"]
        got = []

        def heard():
            try:
                got.append(s.client.wait_for_jacobian(timeout=0.05))
            except TimeoutError:
                return False
            return True
        assert s.publish_joint_states(q, heard)
        np.testing.assert_allclose(got[-1].J, kin.jacobian(MODEL, q, "tool0", "base_link"),
                                   atol=1e-12)
    finally:
        s.close()


def test_the_readme_example_runs(namespace):
    run = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "client_example.py"),
                          "--namespace", namespace], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "refused by " in run.stdout and "'no_such_frame'" in run.stdout
    assert "camera motion in tool0: [-0.012  0.     0.01   0.     0.1    0.   ]" in run.stdout
    assert "equal to the service's: True" in run.stdout


# --------------------------------- requests and replies of the coming services (no DDS)


def test_set_payload_request():
    inertia = np.array([[0.01, 0.001, 0.0], [0.001, 0.02, 0.0], [0.0, 0.0, 0.03]])
    request = cm.set_payload_request(1.5, [0.0, 0.01, 0.08], inertia, frame="link6")
    assert isinstance(request, SetPayload.Request) and request.frame == "link6"
    m = request.inertia
    assert (m.m, m.com.x, m.com.y, m.com.z) == (1.5, 0.0, 0.01, 0.08)
    assert (m.ixx, m.ixy, m.ixz, m.iyy, m.iyz, m.izz) == (0.01, 0.001, 0.0, 0.02, 0.0, 0.03)
    point = cm.set_payload_request(2)  # a point mass at the tip_link's origin
    assert point.frame == "" and point.inertia.m == 2.0 and point.inertia.izz == 0.0
    with pytest.raises(ValueError, match="mass: expected a finite value >= 0, got -1.0"):
        cm.set_payload_request(-1.0)
    with pytest.raises(ValueError, match="inertia: expected a symmetric 3x3"):
        cm.set_payload_request(1.0, inertia=[[1, 2, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match=r"com: expected shape \(3,\)"):
        cm.set_payload_request(1.0, com=[0.0, 0.0])


def test_check_trajectory_request_and_result():
    times = np.array([0.0, 0.5, 1.25])
    P = np.arange(18, dtype=float).reshape(3, 6) * 0.1
    V = P * 0.5
    request = cm.check_trajectory_request(times, P, velocities=V, joint_names=JOINTS,
                                          tip_wrench=[0, 0, -10, 0, 0, 1],
                                          tip_wrench_frame="tool0")
    assert isinstance(request, CheckTrajectory.Request)
    trajectory = request.trajectory
    assert list(trajectory.joint_names) == JOINTS and len(trajectory.points) == 3
    assert [(p.time_from_start.sec, p.time_from_start.nanosec) for p in trajectory.points] == \
        [(0, 0), (0, 500_000_000), (1, 250_000_000)]
    np.testing.assert_array_equal([p.positions for p in trajectory.points], P)
    np.testing.assert_array_equal([p.velocities for p in trajectory.points], V)
    assert all(len(p.accelerations) == 0 for p in trajectory.points)
    assert request.tip_wrench.force.z == -10.0 and request.tip_wrench.torque.z == 1.0
    assert request.tip_wrench_frame == "tool0"
    assert list(cm.check_trajectory_request(times, P).trajectory.joint_names) == []
    with pytest.raises(ValueError, match="times: expected increasing values"):
        cm.check_trajectory_request([0.0, 0.5, 0.5], P)
    with pytest.raises(ValueError, match=r"positions: expected shape \(3, 6\)"):
        cm.check_trajectory_request(times, P[:, :5], joint_names=JOINTS)
    with pytest.raises(ValueError, match=r"velocities: expected shape \(3, 6\)"):
        cm.check_trajectory_request(times, P, velocities=V[:2])

    response = CheckTrajectory.Response(success=True, within_limits=False, first_violation=2,
                                        violation="joint3: effort 1.2x its limit",
                                        time_scale=1.1, peak_effort_ratio=[0.5] * 6,
                                        peak_velocity_ratio=[0.25] * 6)
    response.trajectory.joint_names = JOINTS
    response.trajectory.points = [JointTrajectoryPoint(
        positions=P[k].tolist(), velocities=V[k].tolist(), accelerations=(V[k] * 2).tolist(),
        effort=(P[k] * 3).tolist(), time_from_start=Duration(sec=k, nanosec=5))
        for k in range(3)]
    result = cm.check_trajectory_result(response)
    np.testing.assert_allclose(result.times, [5e-9, 1 + 5e-9, 2 + 5e-9])
    np.testing.assert_array_equal(result.positions, P)
    np.testing.assert_array_equal(result.accelerations, V * 2)
    np.testing.assert_array_equal(result.efforts, P * 3)
    assert result.efforts.shape == (3, 6) and result.joint_names == JOINTS
    assert (result.within_limits, result.first_violation, result.time_scale) == (False, 2, 1.1)
    assert result.violation.startswith("joint3")
    np.testing.assert_array_equal(result.peak_effort_ratio, [0.5] * 6)


def test_compute_dynamics_request_and_result():
    q, qd = CONFIGS["general"], np.linspace(-0.3, 0.3, 6)
    request = cm.compute_dynamics_request(JOINTS, q, qd, tip_frame="link6",
                                          reference_frame="tool0")
    assert isinstance(request, ComputeDynamics.Request)
    assert list(request.joint_state.name) == JOINTS
    np.testing.assert_array_equal(request.joint_state.position, q)
    np.testing.assert_array_equal(request.joint_state.velocity, qd)
    assert (request.tip_frame, request.reference_frame) == ("link6", "tool0")
    latest = cm.compute_dynamics_request()
    assert not latest.joint_state.name and not latest.joint_state.position
    with pytest.raises(ValueError, match="qd: given without q"):
        cm.compute_dynamics_request(JOINTS, None, qd)

    # A reply filled with the library's numbers converts back to them.
    D = dynamics.mass_matrix(MODEL, q, armature=ROTOR)
    C = dynamics.coriolis_matrix(MODEL, q, qd)
    J = kin.jacobian(MODEL, q, "tool0", "tool0")
    Lambda = np.linalg.inv(J @ np.linalg.solve(D, J.T))
    bias = kin.jacobian_bias(MODEL, q, qd, "tool0", "tool0")
    response = ComputeDynamics.Response(
        success=True, joint_names=JOINTS, mass_matrix=D.ravel().tolist(),
        coriolis_matrix=C.ravel().tolist(), velocity_efforts=(C @ qd).tolist(),
        gravity_efforts=dynamics.gravity_term(MODEL, q).tolist(),
        bias_acceleration=bias.tolist(), task_inertia=Lambda.ravel().tolist())
    response.jacobian.header.frame_id = "tool0"
    response.jacobian.tip_frame = "tool0"
    response.jacobian.joint_names = JOINTS
    response.jacobian.data = J.ravel().tolist()
    result = cm.compute_dynamics_result(response)
    np.testing.assert_array_equal(result.mass_matrix, D)
    np.testing.assert_array_equal(result.coriolis_matrix, C)
    np.testing.assert_array_equal(result.velocity, C @ qd)
    np.testing.assert_array_equal(result.jacobian.J, J)
    assert result.jacobian.frame == "tool0" and result.jacobian.pose is None
    np.testing.assert_array_equal(result.bias_acceleration, bias)
    np.testing.assert_array_equal(result.task_inertia, Lambda)
    assert result.task_inertia.shape == (6, 6) and result.joint_names == JOINTS


def test_request_builders_of_the_existing_services():
    request = cm.compute_jacobian_request(JOINTS, CONFIGS["nominal"], "link5", "tool0",
                                          [0.0, 0.0, 0.1])
    assert (request.tip_frame, request.reference_frame) == ("link5", "tool0")
    assert request.reference_point.z == 0.1 and list(request.joint_state.name) == JOINTS
    T = kin.pose_between(MODEL, CONFIGS["general"], "camera_link", "tool0")
    request = cm.transform_differential_motion_request(np.arange(6.0), transform=T)
    back = cm.transform_msg(T)
    assert request.transform == back and request.motion.angular.z == 5.0
    from manip_dynamics.msg_adapters.geometry import transform_of
    np.testing.assert_allclose(transform_of(request.transform), T, atol=1e-12)
    with pytest.raises(ValueError, match="name both frames or neither"):
        cm.transform_differential_motion_request(np.zeros(6), source_frame="camera_link")
    with pytest.raises(ValueError, match="transform: expected a proper rotation"):
        cm.transform_differential_motion_request(np.zeros(6),
                                                 transform=np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="damping: expected a finite value >= 0, got nan"):
        cm.twist_to_joint_velocities_request(np.zeros(6), damping=float("nan"))
    with pytest.raises(ValueError, match=r"q, qd, qdd: expected the same length"):
        cm.inverse_dynamics_request(np.zeros(6), np.zeros(5))
    with pytest.raises(ValueError, match="qd: expected finite values"):
        cm.inverse_dynamics_request(np.zeros(6), [0.0, math.inf, 0, 0, 0, 0])


# ------------------------------------------- several clients on one node (issue item 1)


@pytest.fixture(scope="module")
def two_arms(tmp_path_factory):
    """Start two node processes, arms in a /left… and a /right… namespace; yield both."""
    left, right = unique_namespace("left"), unique_namespace("right")
    processes = [start_node_process(left, tmp_path_factory.mktemp("left"))]
    try:
        processes.append(start_node_process(right, tmp_path_factory.mktemp("right")))
        yield left, right
    finally:
        for process in processes:
            output, _ = interrupt(process)
            assert process.returncode == 0, output


def test_two_clients_on_one_plain_node_both_answer(two_arms):
    """Two clients (left and right arm) on one node nobody spins: every call answers.

    They share the node's private executor (the first made it, the second spins it too);
    it stays usable for the other after one is destroyed.
    """
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("two_arms", context=context)
    left, right = (ManipDynamicsClient(node, ns, joint_names=JOINTS, timeout=TIMEOUT)
                   for ns in two_arms)
    try:
        for i, q in enumerate(CONFIGS.values()):  # alternating, the first call of each too
            for client in (left, right) if i % 2 == 0 else (right, left):
                start = time.monotonic()
                assert_jacobian(client.compute_jacobian(q), q, "", "", None)
                gravity = client.inverse_dynamics(q).gravity
                np.testing.assert_allclose(
                    gravity, dynamics.gravity_term(MODEL, q, gravity=GRAVITY), atol=1e-9)
                assert time.monotonic() - start < TIMEOUT / 2  # answered, not timed out
        assert left._executor is right._executor is node.executor  # one, shared
        left.destroy()
        q = CONFIGS["general"]
        assert_jacobian(right.compute_jacobian(q), q, "", "", None)  # the executor is still up
    finally:
        right.destroy()
        node.destroy_node()
        context.try_shutdown()


def test_two_clients_on_one_plain_node_called_from_two_threads(two_arms):
    """Two threads, each calling its own arm's client on one plain node: all answered.

    One thread spins the shared executor at a time; the other, woken after each callback,
    returns as soon as its own answer is in.
    """
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("two_threads", context=context)
    clients = [ManipDynamicsClient(node, ns, joint_names=JOINTS, timeout=TIMEOUT)
               for ns in two_arms]
    results, errors = {0: [], 1: []}, []

    def calls(i):
        try:
            for q in list(CONFIGS.values()) * 5:
                results[i].append((q, clients[i].compute_jacobian(q)))
        except Exception as exc:  # handed to the test's thread
            errors.append(exc)
    try:
        threads = [threading.Thread(target=calls, args=(i,)) for i in (0, 1)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=4 * TIMEOUT)
        assert not any(thread.is_alive() for thread in threads)
        assert not errors, errors
        for i in (0, 1):
            assert len(results[i]) == 2 * 5
            for q, result in results[i]:
                assert_jacobian(result, q, "", "", None)
    finally:
        for client in clients:
            client.destroy()
        node.destroy_node()
        context.try_shutdown()


# ------------------------------------------------------ the model, retiming, identification


def test_get_model_tells_a_client_that_knows_nothing(namespace):
    s = Session(namespace, joint_names=None)
    try:
        model = s.client.get_model()
        assert model.joint_names == JOINTS and model.joint_types == ["revolute"] * 6
        assert (model.robot_name, model.base_link, model.tip_link) == ("puma560", "base_link",
                                                                       "tool0")
        np.testing.assert_array_equal(model.velocity_limits, MODEL.velocity_limit)
        np.testing.assert_array_equal(model.effort_limits, MODEL.effort_limit)
        np.testing.assert_allclose(model.armature, ROTOR)
        assert model.acceleration_limits.size == 0 and model.payload is None
        assert "camera_link" in model.frames and model.source == "parameter"
        assert model.total_mass == pytest.approx(float(MODEL.mass[1:].sum()))
        # Told nothing, a call with q takes the joint names from the node.
        result = s.client.compute_jacobian(CONFIGS["general"])
        assert result.joint_names == JOINTS
        s.client.wait_for("model", new=False)  # ~/model, latched: heard once subscribed
        assert s.client.joint_names == JOINTS and s.client.model.generation == model.generation
    finally:
        s.close()


def test_retime_trajectory_round_trip_within_every_limit(session):
    rng = np.random.default_rng(5)
    waypoints = np.clip(CONFIGS["general"] + rng.uniform(-0.4, 0.4, (6, 6)),
                        MODEL.lower + 0.3, MODEL.upper - 0.3)
    result = session.client.retime_trajectory(waypoints[:, SHUFFLE_COLUMNS],
                                              joint_names=[JOINTS[j] for j in SHUFFLE_COLUMNS],
                                              effort_scaling=0.8, sample_period=0.005)
    assert result.joint_names == JOINTS  # the reply is in chain order
    np.testing.assert_allclose(result.positions[0], waypoints[0], atol=1e-12)
    np.testing.assert_allclose(result.positions[-1], waypoints[-1], atol=1e-12)
    assert result.duration == pytest.approx(result.times[-1])
    np.testing.assert_allclose(np.diff(result.times)[:-1], 0.005, atol=1e-9)
    assert np.all(result.velocities[[0, -1]] == 0.0)  # from rest to rest
    assert result.peak_effort_ratio.max() <= 1.0 and len(result.binding) == len(result.times)
    check = session.client.check_trajectory(result.times, result.positions, result.velocities,
                                            result.accelerations)
    assert check.within_limits, check.violation
    np.testing.assert_allclose(check.efforts, result.efforts, rtol=1e-12, atol=1e-9)
    # Its effort limit at 80 %: the peak ratios are of 0.8 * limit.
    np.testing.assert_allclose(result.peak_effort_ratio,
                               np.abs(check.efforts).max(axis=0) / (0.8 * MODEL.effort_limit),
                               rtol=1e-9)
    with pytest.raises(ManipDynamicsError, match=r"trajectory.points: expected at least 2"):
        session.client.call("retime_trajectory", _one_point_request(waypoints[0]))
    with pytest.raises(ValueError, match=r"effort_scaling: expected a value in \(0, 1\]"):
        session.client.retime_trajectory(waypoints, effort_scaling=1.5)


SHUFFLE_COLUMNS = [3, 5, 0, 2, 4, 1]


def _one_point_request(q):
    from manip_dynamics_interfaces.srv import RetimeTrajectory

    request = RetimeTrajectory.Request()
    request.trajectory.points = [JointTrajectoryPoint(positions=[float(v) for v in q])]
    return request


def test_retime_refusals_name_the_field(session):
    from manip_dynamics_interfaces.srv import RetimeTrajectory

    def refused(**fields):
        request = RetimeTrajectory.Request(**{k: v for k, v in fields.items()
                                              if k != "points"})
        request.trajectory.points = fields.get("points", [
            JointTrajectoryPoint(positions=[0.0] * 6),
            JointTrajectoryPoint(positions=[0.1] * 6)])
        with pytest.raises(ManipDynamicsError) as caught:
            session.client.call("retime_trajectory", request)
        return caught.value.message

    assert refused(velocity_scaling=1.5).startswith("velocity_scaling")
    assert refused(acceleration_scaling=-0.5).startswith("acceleration_scaling")
    assert refused(sample_period=-0.01).startswith("sample_period")
    assert refused(tip_wrench_frame="camera_link").startswith("tip_wrench_frame")
    assert "points[1].positions" in refused(points=[JointTrajectoryPoint(positions=[0.0] * 6),
                                                    JointTrajectoryPoint(positions=[0.1] * 5)])
    assert "finite" in refused(points=[JointTrajectoryPoint(positions=[0.0] * 6),
                                       JointTrajectoryPoint(positions=[math.nan] * 6)])


def test_identify_payload_needs_samples_with_effort(session):
    with pytest.raises(ManipDynamicsError, match="no buffered joint_states"):
        session.client.identify_payload()
    with pytest.raises(ValueError, match="window: expected a finite value >= 0"):
        session.client.identify_payload(window=-1.0)


def test_a_client_told_nothing_follows_a_change_of_the_chain(harness):
    """tip_link tool0 -> camera_link (6 -> 5 joints): the client's names follow ~/model."""
    from rclpy.parameter import Parameter

    from ros_helpers import start_node

    node = start_node(harness, robot_description=PUMA, tip_link="tool0")
    client = ManipDynamicsClient(harness.client, harness.namespace, executor=harness.executor,
                                 timeout=TIMEOUT)
    try:
        assert client.compute_jacobian(np.zeros(6)).J.shape == (6, 6)
        generation = client.wait_for("model", new=False).generation
        [result] = node.set_parameters([Parameter("tip_link", value="camera_link")])
        assert result.successful, result.reason
        model = client.wait_for("model")  # the change, published at once
        assert model.generation == generation + 1 and model.tip_link == "camera_link"
        assert client.joint_names == JOINTS[:5]
        jacobian = client.compute_jacobian(np.zeros(5))
        assert jacobian.J.shape == (6, 5) and jacobian.joint_names == JOINTS[:5]
        with pytest.raises(ValueError, match=r"q: expected shape \(5,\)"):
            client.compute_jacobian(np.zeros(6))  # named against the new chain
    finally:
        client.destroy()
