"""The node's payload (~/set_payload) and external-torque estimator, end to end over DDS.

The physics is Pinocchio's forward dynamics of the Panda (tests/simulation.py: RK4 at 1 kHz,
a PD + gravity-compensation tracking controller, a known wrench on the tip for a while, or
a load the controller does not know). Its samples (stamp, q, q̇, applied τ) go as
joint_states with 1 kHz stamps to the installed node, running as its own process; the
node's ~/external_torques, ~/external_wrench(_tool) and ~/contact are compared at matching
stamps with the simulator's truth Jᵀ F and F. The samples are sent in lockstep (the next
once the node has answered the previous, or after a short timeout): joint_states is best
effort, keep-last-1, and the observer takes its time steps from the stamps anyway.

The payload's dynamics are checked against Pinocchio with the body appended (the
simulator's model); the library's with_payload is checked on more arms in test_payload.py.
The first section runs the service and estimator functions without DDS.
"""

import functools
import signal
import subprocess
import threading

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from manip_dynamics_interfaces.srv import InverseDynamics, SetPayload
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from chains import load_arm
from manip_dynamics import dynamics
from manip_dynamics.client import ManipDynamicsClient, ManipDynamicsError
from manip_dynamics.model import Model
from manip_dynamics.ros import parameters, services
from manip_dynamics.ros.estimator import Estimator
from manip_dynamics.ros.model_state import build_robot
from ros_helpers import Harness, unique_namespace
from simulation import ArmSimulation, sine_trajectory
from test_client import installed_executable

GAIN = 50.0
SETTLE = 5.0 / GAIN                      # 0.1 s: e^-5 of a step is left
T_ON, T_OFF, T_END = 0.4, 0.9, 1.3       # the push on the tip [s]
WRENCH = np.array([6.0, -8.0, -10.0, 0.5, 0.3, -0.2])  # environment on tip, base axes
TOL = 0.03                               # "within a few percent"
BASE, TIP = "panda_link0", "panda_hand"
LOAD = (TIP, 1.5, np.array([0.02, -0.01, 0.06]), np.diag([2e-3, 3e-3, 4e-3]))
MID_LOAD = ("panda_link4", 2.0, np.array([0.05, 0.02, -0.03]), np.diag([4e-3, 5e-3, 6e-3]))
STAMP0 = 100 * 10 ** 9                   # ns of the first sample of a replay
TIMEOUT = 10.0


@functools.lru_cache(maxsize=None)
def arm():
    return load_arm("panda")


def armature(model):
    return np.linspace(0.02, 0.08, model.n)


@functools.lru_cache(maxsize=None)
def push_run():
    """The Panda tracking a slow sine while WRENCH acts on its tip from T_ON to T_OFF."""
    xml, model = arm()
    sim = ArmSimulation(xml, model, armature=armature(model))
    q0 = sim.start_pose()
    run = sim.run(T_END, q0=q0, trajectory=sine_trajectory(q0, 0.1, 0.5),
                  wrench=[(T_ON, T_OFF, WRENCH)])
    return sim, run


@functools.lru_cache(maxsize=None)
def loaded_run():
    """The Panda holding its start pose with LOAD on its tip (the controller ignores it)."""
    xml, model = arm()
    sim = ArmSimulation(xml, model, armature=armature(model), payload=LOAD)
    return sim, sim.run(0.5)


def threshold():
    return 0.3 * np.abs(push_run()[1].tau_ext).max()


def robot_of(**values):
    xml, _ = arm()
    defaults = dict(parameters.defaults(), base_link=BASE, tip_link=TIP,
                    actuator_inertia=armature(arm()[1]).tolist())
    return build_robot(xml, "parameter", dict(defaults, **values))


def payload_request(frame="", m=1.0, com=(0.0, 0.0, 0.0), moments=(1e-3, 1e-3, 1e-3),
                    products=(0.0, 0.0, 0.0)):
    request = SetPayload.Request(frame=frame)
    i = request.inertia
    i.m = float(m)
    i.com.x, i.com.y, i.com.z = (float(v) for v in com)
    i.ixx, i.iyy, i.izz = (float(v) for v in moments)
    i.ixy, i.ixz, i.iyz = (float(v) for v in products)
    return request


NAN, INF = float("nan"), float("inf")
#: (what, request arguments, the start of the refusal) of every kind of bad SetPayload.
BAD_PAYLOADS = [
    ("mass nan", dict(m=NAN), "inertia.m: expected a finite number, got nan"),
    ("mass negative", dict(m=-1.0), "inertia.m: expected a mass >= 0 [kg], got -1.0"),
    ("com inf", dict(com=(0.0, INF, 0.0)), "inertia.com.y: expected a finite number, got inf"),
    ("ixx nan", dict(moments=(NAN, 1e-3, 1e-3)), "inertia.ixx: expected a finite number"),
    ("iyz inf", dict(products=(0.0, 0.0, INF)), "inertia.iyz: expected a finite number"),
    ("not positive semidefinite", dict(moments=(-1e-3, 1e-3, 1e-3)), "inertia (ixx..izz)"),
    ("triangle inequality", dict(moments=(1e-3, 1e-3, 3e-3)), "inertia (ixx..izz)"),
    ("products too large", dict(products=(2e-3, 0.0, 0.0)), "inertia (ixx..izz)"),
    ("massless with inertia", dict(m=0.0), "inertia.m: is 0 but the inertia"),
    ("unknown frame", dict(frame="no_such_link"), "frame: expected a frame of the chain"),
    ("frame off the chain", dict(frame="panda_leftfinger"),
     "frame: 'panda_leftfinger' does not move with the chain"),
]
#: Finite values whose model overflows or leaves no float64 headroom (robustness item 9):
#: before the probe, com.x = 1e200 gave ~/gravity_torques ~1e201 and m = 1e300 an
#: inverse_dynamics success of 4.7e300.
HEADROOM = "expected a value whose model stays within |g_i|, |D_ij| <= 1e+150"
BAD_PAYLOADS += [
    ("com.x overflows", dict(com=(1e200, 0.0, 0.0)), f"inertia.com.x: {HEADROOM}"),
    ("mass overflows", dict(m=1e300), f"inertia.m: {HEADROOM}"),
    ("com.z beyond headroom", dict(com=(0.0, 0.0, -1e80)), f"inertia.com.z: {HEADROOM}"),
    ("moments beyond headroom", dict(moments=(1e151, 1e151, 1e151)), f"inertia.ixx: {HEADROOM}"),
]


# ---------------------------------------------------------------- without DDS


@pytest.mark.parametrize("what, arguments, message", BAD_PAYLOADS,
                         ids=[case[0] for case in BAD_PAYLOADS])
def test_set_payload_function_refuses_naming_the_field(what, arguments, message):
    robot = robot_of()
    response = SetPayload.Response()
    with pytest.raises(ValueError) as refused:
        services.set_payload(robot, None, payload_request(**arguments), response)
    assert str(refused.value).startswith(message), f"{what}: {refused.value}"


def test_set_payload_function_applies_to_the_bare_model_and_replaces():
    robot = robot_of()
    response = SetPayload.Response()
    first = services.set_payload(robot, None, payload_request(m=2.0), response)
    assert response.message.startswith("payload 2 kg on 'panda_hand'")
    assert first.payload.frame == TIP and first.bare_model is robot.model
    second = services.set_payload(first, None, payload_request(m=1.0), response)
    np.testing.assert_allclose(second.model.mass.sum(), robot.model.mass.sum() + 1.0)
    removed = services.set_payload(second, None, payload_request(m=0.0, moments=(0, 0, 0)),
                                   response)
    assert removed.payload is None and removed.model is robot.model
    assert response.message == "no payload"
    # A frame fixed to the base: accepted, no dynamic effect.
    based = services.set_payload(robot, None, payload_request(frame=BASE, m=5.0), response)
    q = push_run()[1].q[100]
    np.testing.assert_allclose(dynamics.gravity_term(based.model, q),
                               dynamics.gravity_term(robot.model, q), atol=1e-12)


def test_estimator_parameters_are_checked():
    assert robot_of().parameters["observer_gain"] == GAIN
    assert robot_of().parameters["contact_threshold"].size == 0
    np.testing.assert_array_equal(robot_of(contact_threshold=[2.0]).parameters[
        "contact_threshold"], np.full(7, 2.0))
    for values, message in [({"observer_gain": -1.0}, "observer_gain: expected a finite"),
                            ({"observer_gain": NAN}, "observer_gain: expected a finite"),
                            ({"contact_threshold": [1.0, 2.0]},
                             "contact_threshold: expected one value (every joint) or 7"),
                            ({"contact_threshold": [1.0, -1.0]},
                             "contact_threshold: expected values >= 0, got -1.0 at index 1")]:
        with pytest.raises(ValueError) as refused:
            robot_of(**values)
        assert str(refused.value).startswith(message)
    # Without a model: what can be checked without one.
    with pytest.raises(ValueError, match="^contact_threshold: expected values >= 0"):
        parameters.validate(dict(parameters.defaults(), contact_threshold=[-1.0]))
    assert parameters.validate(dict(parameters.defaults(), contact_threshold=[1.0, 2.0]))


def test_estimator_follows_its_robot_and_gain_zero_turns_it_off():
    robot = robot_of(contact_threshold=[1.0])
    estimator = Estimator(robot)
    assert estimator.robot is robot and estimator.enabled and estimator.detecting
    off = Estimator(robot_of(observer_gain=0.0, contact_threshold=[1.0]))
    assert not off.enabled and not off.detecting
    assert not Estimator(robot_of()).detecting  # no thresholds: no contact detection


def test_estimator_times_from_stamps_keep_their_precision():
    # Stamps near today's epoch (1.8e9 s) as float seconds lose 0.2 µs; the estimator
    # takes them relative to its first stamp, so a 1 ms step stays 1 ms exactly.
    from builtin_interfaces.msg import Time

    estimator = Estimator(robot_of())
    sim, run = push_run()
    for k in range(3):
        ns = 1_800_000_000 * 10 ** 9 + k * 10 ** 6
        estimator.update(Time(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9), run.q[k], run.qd[k],
                         run.tau[k])
    assert estimator.observer._stamp == 2e-3


# ---------------------------------------------------------------- the node over DDS


class NodeProcess:
    """The installed node on the Panda in a namespace of its own; its log lines collected."""

    def __init__(self, tmp_path):
        """Start it with a params file (URDF, chain, actuator inertia, contact threshold)."""
        xml, model = arm()
        self.ns = unique_namespace("estimator")
        params = tmp_path / "params.yaml"
        urdf = "\n".join("      " + line for line in xml.splitlines())
        params.write_text("/**:\n  ros__parameters:\n    robot_description: |\n"
                          f"{urdf}\n    base_link: {BASE}\n    tip_link: {TIP}\n"
                          f"    actuator_inertia: {armature(model).tolist()}\n"
                          f"    observer_gain: {GAIN}\n"
                          f"    contact_threshold: [{threshold()}]\n")
        self.process = subprocess.Popen(
            [installed_executable(), "--ros-args", "-r", f"__ns:={self.ns}",
             "--params-file", str(params)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.process.stdout:
            self.lines.append(line)

    def said(self, text):
        return any(text in line for line in self.lines)

    def stop(self):
        self.process.send_signal(signal.SIGINT)
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        return self.process.returncode


@pytest.fixture(scope="module")
def node(tmp_path_factory):
    push_run(), loaded_run()  # the physics first: its threshold goes into the parameters
    process = NodeProcess(tmp_path_factory.mktemp("estimator"))
    try:
        yield process
    finally:
        code = process.stop()
        assert code == 0, "".join(process.lines)


class Replay:
    """A private context: joint_states publisher, the estimator's topics, the client."""

    def __init__(self, node):
        """Subscribe the node's outputs and wait until it serves."""
        self.harness = Harness(node.ns)
        self.node_name = f"{node.ns}/manip_dynamics"
        client = self.harness.client
        self.publisher = client.create_publisher(JointState, f"{node.ns}/joint_states", 10)
        self.torques, self.wrench, self.tool, self.contact = {}, {}, {}, []
        self.sent = -1  # index of the last sample sent

        def keep(store):
            return lambda msg: store.__setitem__(stamp_ns(msg.header.stamp), msg)
        client.create_subscription(JointState, f"{self.node_name}/external_torques",
                                   keep(self.torques), 10)
        client.create_subscription(WrenchStamped, f"{self.node_name}/external_wrench",
                                   keep(self.wrench), 10)
        client.create_subscription(WrenchStamped, f"{self.node_name}/external_wrench_tool",
                                   keep(self.tool), 10)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        client.create_subscription(Bool, f"{self.node_name}/contact",
                                   lambda msg: self.contact.append((self.sent, msg.data)),
                                   latched)
        self.gravity = self.harness.listen(JointState, f"{self.node_name}/gravity_torques")
        self.client = ManipDynamicsClient(client, node.ns, joint_names=arm()[1].joint_names,
                                          timeout=TIMEOUT, executor=self.harness.executor)
        self.client.connect(["inverse_dynamics"], timeout=90.0)

    def close(self):
        self.client.destroy()
        self.harness.close()

    def send(self, run, k, stamp, effort=True):
        msg = JointState(name=list(run.joint_names), position=run.q[k].tolist(),
                         velocity=run.qd[k].tolist())
        if effort:
            msg.effort = run.tau[k].tolist()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10 ** 9)
        self.publisher.publish(msg)

    def wait_outputs(self, run, stamp):
        """Send sample 0 (at ``stamp``) until every estimator topic has answered once."""
        def answered():
            self.send(run, 0, stamp)
            return all(stamp in store for store in (self.torques, self.wrench, self.tool))
        assert self.harness.spin_until(answered, timeout=30.0), "no estimator outputs"

    def replay(self, run, start=STAMP0, wait=0.2):
        """Send every sample at start + t[k] in lockstep; return the stamps [ns] sent."""
        stamps = start + np.round(run.t * 1e9).astype(np.int64)
        for k, stamp in enumerate(stamps.tolist()):
            self.sent = k
            self.send(run, k, stamp)
            self.harness.spin_until(lambda: stamp in self.torques, timeout=wait)
        self.harness.spin_until(lambda: False, timeout=0.2)  # the last ones in flight
        return stamps

    def received(self, store, stamps, read):
        """Return (indices of the samples answered, their values (m, ...))."""
        found = [k for k, stamp in enumerate(stamps.tolist()) if stamp in store]
        return np.array(found), np.array([read(store[stamps[k]]) for k in found])

    def set_parameters(self, **values):
        request = SetParametersAtomically.Request(parameters=[
            Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
        response = self.harness.call(SetParametersAtomically,
                                     f"{self.node_name}/set_parameters_atomically", request,
                                     timeout=60.0)
        assert response.result.successful, response.result.reason

    def gravity_efforts(self, q):
        request = InverseDynamics.Request(positions=[float(v) for v in q])
        response = self.harness.call(InverseDynamics, f"{self.node_name}/inverse_dynamics",
                                     request)
        assert response.success, response.message
        return np.array(response.gravity_efforts)


def stamp_ns(stamp):
    return stamp.sec * 10 ** 9 + stamp.nanosec


def wrench_values(msg):
    f, m = msg.wrench.force, msg.wrench.torque
    return [f.x, f.y, f.z, m.x, m.y, m.z]


@pytest.fixture
def replay(node):
    session = Replay(node)
    try:
        yield session
    finally:
        session.close()


@functools.lru_cache(maxsize=None)
def push_replayed(node):
    """Replay the push once for the module's tests: (sim, run, stamps, replay results)."""
    session = Replay(node)
    try:
        sim, run = push_run()
        session.wait_outputs(run, STAMP0 - 10 ** 9)  # 1 s before: the replay restarts it
        stamps = session.replay(run)
        results = {
            "torques": session.received(session.torques, stamps, lambda m: list(m.effort)),
            "wrench": session.received(session.wrench, stamps, wrench_values),
            "tool": session.received(session.tool, stamps, wrench_values),
            "contact": list(session.contact),
            "frames": (next(iter(session.wrench.values())).header.frame_id,
                       next(iter(session.tool.values())).header.frame_id,
                       list(next(iter(session.torques.values())).name)),
        }
        # inverse_dynamics at settled samples of the push, with ∓ the estimate.
        k = int(np.searchsorted(run.t, T_OFF - 0.05))
        stamp = int(stamps[k])
        estimate = np.array(wrench_values(session.wrench[stamp]))
        results["sign"] = (k, [session.client.inverse_dynamics(
            run.q[k], run.qd[k], run.qdd[k], tip_wrench=sign * estimate).efforts
            for sign in (-1.0, 1.0)])
        return sim, run, stamps, results
    finally:
        session.close()


def windows(t):
    return {"before": t < T_ON, "on": (t >= T_ON + SETTLE) & (t < T_OFF),
            "after": t >= T_OFF + SETTLE}


def test_external_torques_settle_on_the_truth_and_return_to_zero(node):
    sim, run, stamps, results = push_replayed(node)
    found, r = results["torques"]
    assert len(found) > 0.95 * len(run.t), f"only {len(found)} of {len(run.t)} answered"
    assert results["frames"][2] == list(run.joint_names)
    scale = np.abs(run.tau_ext).max()
    truth = run.tau_ext[found]
    for window, mask in windows(run.t[found]).items():
        error = np.abs(r[mask] - truth[mask]).max() / scale
        assert error < TOL, f"panda {window}: max |r - Jᵀ F| = {error:.2%} of max |Jᵀ F|"
    assert np.abs(r[windows(run.t[found])["on"]]).max() > 0.5 * scale  # it can fail


def test_external_wrench_in_base_and_tip_axes(node):
    sim, run, stamps, results = push_replayed(node)
    assert results["frames"][:2] == (BASE, TIP)
    scale = np.abs(WRENCH).max()
    for key in ("wrench", "tool"):
        found, F = results[key]
        assert len(found) > 0.95 * len(run.t)
        truth = run.wrench[found]
        if key == "tool":  # the same wrench in tip axes: [Rᵀ f; Rᵀ m], R from Pinocchio
            for i, k in enumerate(found):
                R = sim.chain.pose(run.q[k], TIP)[:3, :3]
                truth[i] = np.concatenate([R.T @ truth[i, :3], R.T @ truth[i, 3:]])
        for window, mask in windows(run.t[found]).items():
            error = np.abs(F[mask] - truth[mask]).max() / scale
            assert error < TOL, f"panda {key} {window}: off by {error:.2%} of max |F|"


def test_contact_switches_on_and_off(node):
    sim, run, stamps, results = push_replayed(node)
    heard = results["contact"]
    # Latched: the False of detection's start (heard before or as the replay starts),
    # then on shortly after T_ON and off shortly after T_OFF; nothing else.
    assert [state for _, state in heard] == [False, True, False], heard
    (_, _), (k_on, _), (k_off, _) = heard
    assert T_ON <= run.t[k_on] <= T_ON + SETTLE, heard
    assert T_OFF <= run.t[k_off] <= T_OFF + SETTLE, heard


def test_inverse_dynamics_with_minus_the_estimate_reproduces_the_efforts(node):
    sim, run, stamps, results = push_replayed(node)
    k, (good, bad) = results["sign"]
    scale = np.abs(run.tau[k]).max()
    assert np.abs(good - run.tau[k]).max() < 0.02 * scale
    assert np.abs(bad - run.tau[k]).max() > 0.1 * scale


def test_no_effort_no_estimate(node, replay):
    sim, run = push_run()
    start = STAMP0 + 50 * 10 ** 9
    replay.wait_outputs(run, start)  # subscribed and served
    gravity = len(replay.gravity)
    later = start + 10 ** 9
    for k in range(50):
        replay.send(run, k, later + k * 10 ** 6, effort=False)
        replay.harness.spin_until(lambda: False, timeout=0.005)
    replay.harness.spin_until(lambda: False, timeout=0.3)
    assert len(replay.gravity) > gravity  # the node heard them
    assert not any(stamp >= later for stamp in replay.torques)
    assert node.said("no velocities or no efforts")


def test_payload_effect_until_told_then_about_zero(node, replay):
    sim, run = loaded_run()
    start = STAMP0 + 100 * 10 ** 9
    replay.wait_outputs(run, start - 10 ** 9)
    q = run.q[-1]
    effect = sim.controller_gravity(q) - sim.gravity_torques(q)  # the load's weight on the arm
    assert np.abs(effect).max() > 0.5
    stamps = replay.replay(run, start)
    found, unaware = replay.received(replay.torques, stamps, lambda m: list(m.effort))
    assert found[-1] == len(run.t) - 1
    np.testing.assert_allclose(unaware[-1], effect, atol=TOL * np.abs(effect).max())
    np.testing.assert_allclose(gravity_at(replay, stamps[-1]), sim.controller_gravity(q),
                               atol=1e-9)  # ~/gravity_torques of the bare arm
    try:
        replay.client.set_payload(LOAD[1], LOAD[2], LOAD[3], frame=LOAD[0])
        # Gravity and inverse dynamics now carry it: Pinocchio with the body appended.
        np.testing.assert_allclose(replay.gravity_efforts(q), sim.gravity_torques(q),
                                   atol=1e-9)
        stamps = replay.replay(run, start + 10 ** 9)
        found, told = replay.received(replay.torques, stamps, lambda m: list(m.effort))
        assert len(found) > 0.95 * len(run.t)
        error = np.abs(told).max() / np.abs(effect).max()
        assert error < TOL, f"told: max |r| = {error:.2%} of the payload's effect"
        np.testing.assert_allclose(gravity_at(replay, stamps[-1]), sim.gravity_torques(q),
                                   atol=1e-9)  # ~/gravity_torques carry the load too
    finally:
        replay.client.set_payload(0.0)


def gravity_at(replay, stamp):
    """Return the ~/gravity_torques efforts of the joint state stamped ``stamp`` [ns]."""
    assert replay.harness.spin_until(lambda: any(stamp_ns(m.header.stamp) == stamp
                                                 for m in replay.gravity), timeout=2.0)
    return next(np.array(m.effort) for m in replay.gravity
                if stamp_ns(m.header.stamp) == stamp)


def pinocchio_loaded(load):
    xml, model = arm()
    return ArmSimulation(xml, model, armature=armature(model), payload=load)


@pytest.mark.parametrize("load", [LOAD, MID_LOAD], ids=["tip", "mid-chain panda_link4"])
def test_payload_dynamics_against_pinocchio(node, replay, load):
    sim = pinocchio_loaded(load)
    rng = np.random.default_rng(7)
    try:
        replay.client.set_payload(load[1], load[2], load[3], frame=load[0])
        for q, qd, qdd in rng.uniform(-1.0, 1.0, size=(3, 3, 7)):
            result = replay.client.inverse_dynamics(q, qd, qdd)
            pm, data = sim.chain.pin_model, sim.data
            tau = np.asarray(sim.pin.rnea(pm, data, sim.chain.q(q), sim.chain.v(qd),
                                          sim.chain.v(np.zeros(7))))[sim.chain.cols]
            M = sim.mass_matrix(q) - np.diag(armature(arm()[1]))
            np.testing.assert_allclose(result.gravity, sim.gravity_torques(q), atol=1e-9)
            np.testing.assert_allclose(result.mass_matrix, M, atol=1e-9)
            np.testing.assert_allclose(result.velocity + result.gravity, tau, atol=1e-9)
            np.testing.assert_allclose(result.efforts, tau + (M + np.diag(armature(
                arm()[1]))) @ qdd, atol=1e-9)
    finally:
        replay.client.set_payload(0.0)


def test_bad_set_payload_refused_old_payload_kept(node, replay):
    sim = pinocchio_loaded(MID_LOAD)
    q = push_run()[1].q[0]
    try:
        replay.client.set_payload(MID_LOAD[1], MID_LOAD[2], MID_LOAD[3], frame=MID_LOAD[0])
        before = replay.gravity_efforts(q)
        np.testing.assert_allclose(before, sim.gravity_torques(q), atol=1e-9)
        for what, arguments, message in BAD_PAYLOADS:
            response = replay.harness.call(SetPayload, f"{replay.node_name}/set_payload",
                                           payload_request(**arguments))
            assert not response.success and response.message.startswith(message), \
                f"{what}: {response.message}"
            np.testing.assert_array_equal(replay.gravity_efforts(q), before, err_msg=what)
        with pytest.raises(ManipDynamicsError, match="frame: expected a frame"):
            replay.client.set_payload(1.0, frame="no_such_link")
    finally:
        replay.client.set_payload(0.0)


def test_the_log_says_each_payload_change_once(node, replay):
    """A payload set again, value for value, is applied but not logged again (each rclpy log
    line costs about 0.5 ms); another inertia with the same mass and com is a change."""
    def logged():
        return sum("set_payload: payload 0.75 kg" in line for line in node.lines)

    frame, _, com, inertia = MID_LOAD
    other = np.array(inertia) * 2.0
    try:
        before = logged()
        for _ in range(3):
            replay.client.set_payload(0.75, com, inertia, frame=frame)
        assert replay.harness.spin_until(lambda: logged() >= before + 1, timeout=5.0)
        replay.client.set_payload(0.75, com, other, frame=frame)
        assert replay.harness.spin_until(lambda: logged() >= before + 2, timeout=5.0)
        replay.harness.spin_until(lambda: False, timeout=0.5)  # any late line is in
        assert logged() == before + 2, "".join(node.lines[-20:])
    finally:
        replay.client.set_payload(0.0)


def test_same_payload_compares_value_for_value():
    from manip_dynamics.ros.robot import Payload, same_payload

    a = Payload("tool0", 1.0, np.array([0.0, 0.0, 0.1]), np.eye(3) * 0.01)
    assert same_payload(a, Payload(a.frame, 1.0, a.com.copy(), a.inertia.copy()))
    assert same_payload(None, None) and not same_payload(a, None) and not same_payload(None, a)
    for other in (a._replace(frame="link6"), a._replace(mass=1.5),
                  a._replace(com=np.array([0.0, 0.0, 0.2])), a._replace(inertia=np.eye(3))):
        assert not same_payload(a, other)


def test_payload_kept_across_parameter_changes_dropped_when_its_frame_goes(node, replay):
    sim = pinocchio_loaded(LOAD)
    _, model = arm()
    q = push_run()[1].q[0]
    rotor = armature(model).tolist()
    try:
        replay.client.set_payload(LOAD[1], LOAD[2], LOAD[3], frame=LOAD[0])
        replay.set_parameters(gravity=[0.0, 0.0, -2.0 * 9.80665])
        np.testing.assert_allclose(replay.gravity_efforts(q), 2.0 * sim.gravity_torques(q),
                                   atol=1e-9)
        replay.set_parameters(gravity=[0.0, 0.0, -9.80665], tip_link="panda_link7")
        # panda_hand is fixed to panda_link7: still carried, same gravity torques.
        np.testing.assert_allclose(replay.gravity_efforts(q), sim.gravity_torques(q),
                                   atol=1e-9)
        # panda_hand is beyond joints 6 and 7 of this chain: the payload is dropped.
        replay.set_parameters(tip_link="panda_link5", actuator_inertia=rotor[:5])
        xml, _ = arm()
        short = Model.from_urdf(xml, BASE, "panda_link5")
        np.testing.assert_allclose(replay.gravity_efforts(q[:5]),
                                   dynamics.gravity_term(short, q[:5]), atol=1e-9)
        assert replay.harness.spin_until(lambda: node.said("dropped"), timeout=5.0)
        replay.set_parameters(tip_link=TIP, actuator_inertia=rotor)  # dropped stays dropped
        np.testing.assert_allclose(replay.gravity_efforts(q), dynamics.gravity_term(
            model, q), atol=1e-9)
    finally:
        replay.set_parameters(tip_link=TIP, actuator_inertia=rotor,
                              gravity=[0.0, 0.0, -9.80665])
        replay.client.set_payload(0.0)


def test_payload_probe_limit_is_the_headroom_of_the_terms():
    # m = 1e140 kg at the tip: |g_i| ~ 1e140 · 9.81 · lever (< 1 m), within 1e150: taken;
    # the same mass with its centre of mass 1e10 m away: m·c² = 1e160 in D, refused. The
    # field named is the one whose replacement alone (m by 1 kg) fixes it.
    robot = robot_of()
    response = SetPayload.Response()
    carried = services.set_payload(robot, None, payload_request(m=1e140), response)
    D = dynamics.mass_matrix(carried.model, np.zeros(carried.model.n))
    assert np.isfinite(D).all() and 1e139 < np.abs(D).max() <= services.PROBE_LIMIT
    with pytest.raises(ValueError, match=r"^inertia\.m: expected a value whose model stays"):
        services.set_payload(robot, None, payload_request(m=1e140, com=(1e10, 0.0, 0.0)),
                             response)
    with pytest.raises(ValueError, match=r"^inertia\.com\.y: expected a value whose model "):
        services.set_payload(robot, None, payload_request(m=1.0, com=(0.0, 1e76, 0.0)),
                             response)


def test_identify_payload_apply_refuses_a_fit_without_headroom():
    # The efforts of the push run plus 1e160 times LOAD's gravity torques: the fit is a
    # mass of about 1.5e160 kg, "physical", answered; applying it is refused by the probe.
    from manip_dynamics.payload import with_payload
    from manip_dynamics_interfaces.srv import IdentifyPayload

    _, run = push_run()
    robot = robot_of(identification_buffer=30.0)
    gravity = robot.parameters["gravity"]
    extra = 1e160 * (dynamics.gravity_term(with_payload(robot.bare_model, *LOAD), run.q, gravity)
                     - dynamics.gravity_term(robot.bare_model, run.q, gravity))
    for k in range(len(run.t)):
        robot.samples.append(run.t[k], run.q[k], run.qd[k], run.tau[k] + extra[k])
    response = IdentifyPayload.Response()
    assert services.identify_payload(robot, None, IdentifyPayload.Request(), response) is None
    assert 1e160 < response.inertia.m < 2e160 and not response.applied
    response = IdentifyPayload.Response()
    with pytest.raises(ValueError, match=r"^inertia\.m: expected a value whose model stays"):
        services.identify_payload(robot, None, IdentifyPayload.Request(apply=True), response)
    assert not response.applied
