#!/usr/bin/env python3
"""Node benchmark: manip_dynamics against the floor any rclpy node with its contract has.

The floor (scripts/bench_floor.py) publishes the same outputs pre-filled and
answers the same services with pre-filled replies of the same sizes. Both
targets run at once, each in a namespace of its own (/floor, /node), so that
their runs can alternate: every figure is measured in rounds, floor, node,
floor, ..., floor, and each case's runs are taken together (latencies pooled;
drops and CPU the median of the runs). The spread of the floor's runs shows the
drift of the machine; alternating keeps it out of the ratios. Only the target
under test is fed: the other waits, idle. The floor publishes only what is
subscribed, so with six, eight or one output subscribed it is the floor that
publishes those six, eight or one messages.

Measured, for a 7-joint arm (the Panda from example-robot-data), with the
numbering of issue 16 (targets in brackets):
  1. joint_states from another process at 500 Hz and 1 kHz, the six outputs
     subscribed: drops, latency publish -> receipt of ~/jacobian (p50, p99), CPU
     of the target's process [1 kHz: drops <= floor + 0.5 pp, p50 <= 1.2x,
     p99 <= 2x, CPU <= 1.3x; 500 Hz: p50 <= 1.2x, CPU <= 1.3x];
  2. the estimator: joint_states with position, velocity and effort (effort = the
     arm's inverse dynamics along the motion: no external force), at 1 kHz, with
     ~/external_torques and ~/external_wrench subscribed on top of the six [CPU <=
     1.3x the floor publishing the same eight]; and its cost when nobody subscribes
     to its outputs: the node with the six subscribed, fed with effort against fed
     without, beside the floor's same pair [the difference within the floor's
     run-to-run spread: nothing measurable];
  3. ~/markers and /diagnostics subscribed on top of the six at 1 kHz [node CPU at
     most 5 % of a core above the node's runs without them];
  4. the round trip of every service (p50, p99; calls in blocks alternating floor
     and node) [p50 <= 1.3x], check_trajectory with 1, 100 and 10 000 points
     [10 000: node - floor <= 10 ms]; requests per second with 8 concurrent clients;
  L. (issue 26, item 10) compute_jacobian (at 100 Hz) and ~/jacobian at 500 Hz
     joint_states while a 100 000-point check_trajectory, then a 100 000-waypoint
     retime_trajectory, runs, beside the same without one [p99 <= 50 ms, ~/jacobian >=
     0.9x the 500 Hz input];
  F. (issue 12) the first call of each service after a new model went live (a
     robot_description parameter change, which the node builds and installs before
     it answers; --first-calls times per service, the median judged) against its
     steady p50 [<= 2x], beside a call after 0.2 s idle with the same model (what
     idleness alone costs) and the floor's first calls after the same parameter
     change (what a single call after another costs on the machine: the method);
  and from earlier issues: only ~/jacobian subscribed at 500 Hz against the floor
  publishing one message [CPU <= 1.3x]; under overload (joint_states as fast as
  one publisher goes) the latency at the start and at the end of the run.

A service or topic the node does not offer prints MISSING (every wait is
bounded), so the suite runs on a node without those features. `--node floor`
runs a second floor as the node: the ratios then show the method's own noise.

Everything runs on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), bounded
in count and time. The joint_states publisher is one process of its own for the
whole run (started once, fed commands on stdin).

    bench_node.py [--duration 5] [--rounds 3] [--rates 500 1000] [--calls 1000]
                  [--first-calls 5] [--concurrent-seconds 2]
                  [--node EXECUTABLE|floor] [--node-param NAME:=VALUE ...]
    bench_node.py --duration 1 --rounds 1 --calls 100 --first-calls 1   (a smoke run, ~1.5 min)
"""

import argparse
import json
import os
import select
import struct
import subprocess
import sys
import tempfile
import time
from typing import NamedTuple

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from manip_dynamics_interfaces.msg import Jacobian
from manip_dynamics_interfaces.srv import (CheckTrajectory, ComputeDynamics, ComputeJacobian,
                                           GetModel, InverseDynamics, SetPayload,
                                           TransformDifferentialMotion, TwistToJointVelocities)
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import MarkerArray

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "manip_dynamics", "tests"))
sys.path.insert(0, os.path.join(ROOT, "manip_dynamics"))
NODE = os.path.join(ROOT, "install", "manip_dynamics", "lib", "manip_dynamics",
                    "manip_dynamics_node")
ARM = "panda"
EXTRA_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")  # in joint_states, not the chain
CLOCK_TICK = os.sysconf("SC_CLK_TCK")
SIX = ("jacobian", "jacobian_tool", "ee_pose", "ee_twist", "ee_twist_tool", "gravity_torques")
ESTIMATOR = ("external_torques", "external_wrench")
EIGHT = SIX + ESTIMATOR
VIEW = ("markers", "diagnostics")
TOPIC_TYPES = {"jacobian": Jacobian, "jacobian_tool": Jacobian, "ee_pose": PoseStamped,
               "ee_twist": TwistStamped, "ee_twist_tool": TwistStamped,
               "gravity_torques": JointState, "external_torques": JointState,
               "external_wrench": WrenchStamped, "markers": MarkerArray,
               "diagnostics": DiagnosticArray}
FAST_RATE = 1000.0  # Hz: items 1 (1 kHz), 2 and 3 share one alternating sequence
LEAN_RATE = 500.0   # Hz: only ~/jacobian subscribed
RUN_OVERHEAD = 1.0  # s per stream run besides its duration (discovery, first message, drain)
WAIT = 5.0          # s: longest wait for a service or topic of a target that is up


def arm():
    """Return (xml, model) of the benchmark arm."""
    from chains import load_arm  # the tests' loader of example-robot-data arms
    return load_arm(ARM)


def verdict(ok):
    """MET, MISSED, or n/a where a figure could not be measured (None or NaN)."""
    if ok is None:
        return "n/a"
    return "MET" if ok else "MISSED"


def ratio(a, b):
    """Return a / b, inf where b is 0."""
    return a / b if b else float("inf")


def spread(values, digits=1):
    """Return the values as a comma-separated string (the runs behind a median)."""
    return ", ".join(f"{v:.{digits}f}" for v in values)


def percentile(values, p):
    """Return the p-th percentile of ``values``, NaN if there are none."""
    return float(np.percentile(values, p)) if len(values) else float("nan")


# ------------------------------------------------------------- the publisher


def motion(model, phase):
    """Return (q, q̇, q̈) of the benchmark motion at ``phase`` (..., n) [rad]: within limits.

    q = c + 0.3 sin(phase), c the middle of each joint's range (0 where a limit is not
    finite), so that the arm stays inside its position and velocity limits.
    """
    lower, upper = np.asarray(model.lower, float), np.asarray(model.upper, float)
    centre = np.where(np.isfinite(lower) & np.isfinite(upper), 0.5 * (lower + upper), 0.0)
    return centre + 0.3 * np.sin(phase), 0.3 * np.cos(phase), -0.3 * np.sin(phase)


def joint_motion(model, seconds):
    """Return (names, positions, velocities, efforts): lists per 1 ms step over ``seconds``.

    q_i(t) = c_i + 0.3 sin(t + 0.5 i) on the chain, c_i the middle of joint i's range (see
    :func:`motion`), the fingers still; effort is the arm's
    inverse dynamics along that motion with the node's default gravity and no payload,
    so an estimator of external torques sees none.
    """
    from manip_dynamics import dynamics
    t = np.arange(int(seconds * 1000) + 1)[:, None] * 1e-3
    phase = t + 0.5 * np.arange(model.n)[None, :]
    q, qd, qdd = motion(model, phase)
    tau = dynamics.rnea(model, q, qd, qdd, gravity=[0.0, 0.0, -9.80665])
    extra = len(EXTRA_JOINTS)
    pad = np.zeros((len(t), extra))
    names = list(model.joint_names) + list(EXTRA_JOINTS)
    return (names, np.hstack([q, pad + 0.02]).tolist(), np.hstack([qd, pad]).tolist(),
            np.hstack([tau, pad]).tolist())


def publisher_server(topics):
    """Serve publish commands (JSON lines on stdin) until stdin closes.

    A command {"topic", "rate" (Hz, 0 = flat out), "duration" (s), "effort" (bool)}
    publishes joint_states (stamp = send time) on one of ``topics``; the answer is one
    JSON line {"sent", "seconds"}.
    """
    _, model = arm()
    names, positions, velocities, efforts = joint_motion(model, 2.0)
    rclpy.init()
    node = rclpy.create_node("bench_joint_states")
    publishers = {topic: node.create_publisher(JointState, topic, 10) for topic in topics}
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        command = json.loads(line)
        if command["duration"] + 1.0 > len(positions) / 1000.0:
            names, positions, velocities, efforts = joint_motion(model,
                                                                 command["duration"] + 1.0)
        publisher = publishers[command["topic"]]
        deadline = time.monotonic() + 10.0
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        msg = JointState(name=names)
        if not command["effort"]:
            msg.effort = []
        sent, start = 0, time.monotonic()
        end, last = start + command["duration"], len(positions) - 1
        period = 1.0 / command["rate"] if command["rate"] else 0.0
        while True:
            now = time.monotonic()
            if now >= end:
                break
            k = min(int((now - start) * 1000.0), last)
            msg.position, msg.velocity = positions[k], velocities[k]
            if command["effort"]:
                msg.effort = efforts[k]
            stamp = time.time_ns()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            publisher.publish(msg)
            sent += 1
            if period:
                pause = start + sent * period - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
        print(json.dumps({"sent": sent, "seconds": time.monotonic() - start}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


class PublisherServer:
    """The joint_states publisher: a process of its own, started once, fed commands."""

    def __init__(self, topics):
        """Start it with a publisher on each of ``topics``; wait until it is ready."""
        self.process = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), "--publisher-server", ",".join(topics)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)
        self._answer = None
        if not self._wait(60.0):
            raise RuntimeError("the joint_states publisher did not start")

    def _wait(self, timeout):
        ready, _, _ = select.select([self.process.stdout], [], [], timeout)
        if not ready:
            return False
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError("the joint_states publisher died")
        self._answer = json.loads(line)
        return True

    def start(self, topic, rate, duration, effort):
        """Start publishing; poll() says when it is done."""
        self._answer = None
        self.process.stdin.write(json.dumps({"topic": topic, "rate": rate,
                                             "duration": duration, "effort": effort}) + "\n")
        self.process.stdin.flush()

    def poll(self):
        """Return the answer {"sent", "seconds"} if the run is over, else None."""
        if self._answer is None:
            self._wait(0.0)
        return self._answer

    def stop(self):
        """Close its stdin (it then ends) and wait for it, bounded."""
        try:
            self.process.stdin.close()
            self.process.wait(timeout=5)
        except (subprocess.TimeoutExpired, BrokenPipeError):
            self.process.kill()
            self.process.wait()


# --------------------------------------------------------------- the targets


class Target:
    """A node under test (the real node or a floor) in a process and namespace of its own."""

    def __init__(self, kind, namespace, xml, model, node_executable=NODE, node_params=()):
        """Start it; ``kind`` is "node" or "floor"; its names are under /``namespace``."""
        self.kind, self.namespace = kind, namespace
        self.topics = {}   # output -> the absolute topic name it is published on
        self.wrong = {}    # output -> the type it is published with, when not the contract's
        remap = ["-r", f"__ns:=/{namespace}"]
        self.params = None
        if kind == "node":
            params = tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False)
            indented = "\n".join("      " + line for line in xml.splitlines())
            extra = "".join(f"    {name}: {value}\n" for name, value in node_params)
            params.write(f"/**:\n  ros__parameters:\n    base_link: {model.base_link}\n"
                         f"    tip_link: {model.tip_link}\n{extra}    robot_description: |\n"
                         f"{indented}\n")
            params.close()
            self.params = params.name
            command = [node_executable, "--ros-args", "--params-file", params.name] + remap
            if node_executable.endswith(".py"):
                command = [sys.executable] + command
        else:
            command = [sys.executable, os.path.join(HERE, "bench_floor.py"), "--joints",
                       str(model.n), "--ros-args"] + remap
        self.log = tempfile.TemporaryFile("w+")  # a pipe would block a chatty node
        self.process = subprocess.Popen(command, stdout=self.log, stderr=subprocess.STDOUT,
                                        text=True)

    def name(self, relative):
        """Return the absolute name of the target's topic or service ``relative``."""
        return f"/{self.namespace}/manip_dynamics/{relative}"

    def find_topics(self, driver, timeout=WAIT):
        """Find which outputs the target publishes (bounded wait); fill self.topics."""
        candidates = {topic: [self.name(topic)] for topic in TOPIC_TYPES}
        candidates["diagnostics"] = ["/diagnostics", f"/{self.namespace}/diagnostics",
                                     self.name("diagnostics")]
        end = time.monotonic() + timeout
        while True:
            for topic, names in candidates.items():
                if topic in self.topics:
                    continue
                for name in names:
                    infos = [i for i in driver.node.get_publishers_info_by_topic(name)
                             if i.node_name == "manip_dynamics"
                             and i.node_namespace == f"/{self.namespace}"]
                    kind = TOPIC_TYPES[topic]
                    expected = f"{kind.__module__.split('.')[0]}/msg/{kind.__name__}"
                    if any(i.topic_type == expected for i in infos):
                        self.topics[topic] = name
                        self.wrong.pop(topic, None)
                        break
                    if infos:
                        self.wrong[topic] = infos[0].topic_type
            if len(self.topics) == len(candidates) or time.monotonic() >= end:
                return
            rclpy.spin_once(driver.node, timeout_sec=0.1)

    def offers(self, topics):
        """Return True if the target publishes every output of ``topics``."""
        return all(t in self.topics for t in topics)

    def missing(self, topics):
        """Say which of ``topics`` the target does not publish ("" if it publishes all)."""
        absent = [t for t in topics if t not in self.topics]
        said = [f"~/{t}" if t != "diagnostics" else "/diagnostics" for t in absent]
        wrong = [f" (~/{t} published as {self.wrong[t]})" for t in absent if t in self.wrong]
        return ("MISSING (not published: " + ", ".join(said) + ")" + "".join(wrong)
                if absent else "")

    def cpu_seconds(self):
        """Return the user + system CPU time used so far by the process [s]."""
        with open(f"/proc/{self.process.pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLOCK_TICK

    def alive(self):
        """Return True while the target's process runs."""
        return self.process.poll() is None

    def stop(self):
        """Stop the process (SIGINT, then SIGKILL after 5 s); show a traceback it printed."""
        self.process.send_signal(2)
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.log.seek(0)
        output = self.log.read()
        self.log.close()
        if self.params:
            os.unlink(self.params)
        if "Traceback" in output:
            print(f"  !! {self.namespace} printed a traceback:\n{output[-4000:]}")
        if "node_costs:" in output:  # --node scripts/node_costs.py
            print("\n" + output[output.index("node_costs:"):])


class Driver:
    """The measuring client: receives the outputs, calls the services."""

    def __init__(self):
        """Make a node of its own in the default context."""
        self.node = rclpy.create_node("bench_driver")

    def spin_for(self, seconds):
        """Spin the driver's node for ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.005)

    def wait_ready(self, target, timeout=90.0):
        """Wait until ``target`` serves compute_jacobian (the node: its model is built)."""
        client = self.node.create_client(ComputeJacobian, target.name("compute_jacobian"))
        end = time.monotonic() + timeout
        while not client.service_is_ready() and time.monotonic() < end and target.alive():
            rclpy.spin_once(self.node, timeout_sec=0.05)
        ready = client.service_is_ready()
        self.node.destroy_client(client)
        if not ready:
            raise RuntimeError(f"{target.namespace} did not come up")


# --------------------------------------------------------------- the streams


class Case(NamedTuple):
    """One stream condition: which target, which outputs subscribed, effort or not."""

    label: str
    target: Target
    topics: tuple
    effort: bool


def stream_run(driver, server, case, rate, duration):
    """Feed ``case.target`` joint_states at ``rate`` for ``duration`` s; return raw figures."""
    target = case.target
    topics = [t for t in case.topics if t in target.topics]
    latencies, counts, subs = [], dict.fromkeys(topics, 0), []
    early, late = [], []
    t_start = [None]

    def on_jacobian(data):
        now = time.time_ns()
        sec, nanosec = struct.unpack_from("<iI" if data[1] & 1 else ">iI", data, 4)
        sent = sec * 1_000_000_000 + nanosec
        latency = (now - sent) * 1e-6
        latencies.append(latency)
        if t_start[0] is not None:
            elapsed = time.monotonic() - t_start[0]
            (early if elapsed < 1.5 else late if elapsed > duration - 0.5 else []).append(latency)
        counts["jacobian"] += 1

    def counter(topic):
        def count(_msg):
            counts[topic] += 1
        return count

    # Raw (serialized) messages: the driver does not deserialize what it only counts, and
    # reads ~/jacobian's stamp from the CDR bytes (after the 4-byte encapsulation header,
    # header.stamp.sec int32 and nanosec uint32 come first), so that it keeps up with any
    # target and takes less of the machine's CPU from it.
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    for topic in topics:
        callback = on_jacobian if topic == "jacobian" else counter(topic)
        subs.append(driver.node.create_subscription(TOPIC_TYPES[topic], target.topics[topic],
                                                    callback, qos, raw=True))
    end = time.monotonic() + WAIT  # discovery of the driver's subscriptions, both ways
    while (any(s.get_publisher_count() == 0 for s in subs) and time.monotonic() < end):
        rclpy.spin_once(driver.node, timeout_sec=0.01)
    driver.spin_for(0.3)  # the target asks its subscriber counts every 0.1 s
    server.start(f"/{target.namespace}/joint_states", rate, duration, case.effort)
    end = time.monotonic() + duration + 10.0
    while counts["jacobian"] == 0 and server.poll() is None and time.monotonic() < end:
        rclpy.spin_once(driver.node, timeout_sec=0.005)
    t_start[0] = time.monotonic()
    cpu0, wall0 = target.cpu_seconds(), time.monotonic()
    while server.poll() is None and time.monotonic() < end:
        rclpy.spin_once(driver.node, timeout_sec=0.005)
    cpu1, wall1 = target.cpu_seconds(), time.monotonic()
    if server.poll() is None:
        raise RuntimeError("the joint_states publisher did not answer")
    driver.spin_for(0.5)  # drain
    for sub in subs:
        driver.node.destroy_subscription(sub)
    return {"sent": server.poll()["sent"], "received": counts["jacobian"],
            "counts": counts, "latencies": latencies, "cpu": cpu1 - cpu0,
            "wall": max(wall1 - wall0, 1e-9), "early": early, "late": late}


def pooled(runs):
    """Return the figures of a case's runs taken together.

    Drops and CPU are the median over the runs (a hiccup of the machine in one run, seen
    here as a 0.3 s stall of any process, does not decide); latencies are pooled.
    """
    latencies = [x for r in runs for x in r["latencies"]]
    drops = [100.0 * (1.0 - r["received"] / r["sent"]) if r["sent"] else float("nan")
             for r in runs]
    cpu = [100.0 * r["cpu"] / r["wall"] for r in runs]
    sent = sum(r["sent"] for r in runs)
    return {
        "runs": len(runs), "sent": sent, "received": sum(r["received"] for r in runs),
        "out_pct": {t: 100.0 * sum(r["counts"].get(t, 0) for r in runs) / sent if sent else 0.0
                    for t in runs[0]["counts"]},
        "drops_pct": float(np.median(drops)), "drops_runs": drops,
        "p50_ms": percentile(latencies, 50), "p99_ms": percentile(latencies, 99),
        "cpu_pct": float(np.median(cpu)), "cpu_runs": cpu,
        "cpu_range": float(max(cpu) - min(cpu)),
        "early_p50_ms": percentile([x for r in runs for x in r["early"]], 50),
        "late_p50_ms": percentile([x for r in runs for x in r["late"]], 50),
    }


def alternated(per_round, rounds, closing):
    """Return the run order: ``per_round`` ``rounds`` times, then ``closing``.

    ``per_round`` mixes floor and node cases; ``closing`` is the floors once more, so
    that every node run has a floor run on each side.
    """
    return list(per_round) * rounds + list(closing)


def run_cases(driver, server, order, rate, duration):
    """Run the cases in ``order`` at ``rate``; return {label: pooled figures}."""
    runs = {}
    for case in order:
        runs.setdefault(case.label, []).append(stream_run(driver, server, case, rate,
                                                          duration))
    return {label: pooled(r) for label, r in runs.items()}


# ------------------------------------------------------------------ services


class Service(NamedTuple):
    """One service row: a request, how many calls, and its target."""

    label: str
    srv_type: type
    name: str
    request: object
    calls: int
    block: int
    warm_up: int
    timeout: float       # s per call
    limit_ms: float      # target on the node's p50 minus the floor's [ms]; 0: the ratio


class CallFailed(Exception):
    """A call got no answer in time, or an answer with success = false."""


def trajectory_request(model, points, dt):
    """Return a CheckTrajectory request: ``points`` points ``dt`` s apart of the motion."""
    msg = JointTrajectory(joint_names=list(model.joint_names))
    for k in range(points):
        phase = k * dt + 0.5 * np.arange(model.n)
        q, qd, qdd = motion(model, phase)
        point = JointTrajectoryPoint(positions=q.tolist(), velocities=qd.tolist(),
                                     accelerations=qdd.tolist())
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(
            round(k * dt * 1e9), 1_000_000_000)
        msg.points.append(point)
    return CheckTrajectory.Request(trajectory=msg)


def service_rows(model, calls):
    """Every service row; ``calls`` sequential calls per target of the quick services."""
    names = list(model.joint_names)
    state = JointState(name=names, position=[0.1 * (i + 1) for i in range(model.n)])
    moving = JointState(name=names, position=list(state.position), velocity=[0.2] * model.n)
    tdm = TransformDifferentialMotion.Request(source_frame=model.base_link,
                                              target_frame=model.tip_link, joint_state=state)
    tdm.motion.linear.x, tdm.motion.angular.z = 0.01, 0.02
    tw = TwistToJointVelocities.Request(joint_state=state, damping=0.01)
    tw.twist.twist.linear.x = 0.05
    idyn = InverseDynamics.Request(positions=list(state.position), velocities=[0.2] * model.n,
                                   accelerations=[0.5] * model.n)
    payload = SetPayload.Request()
    payload.inertia.m, payload.inertia.com.z = 0.5, 0.05
    payload.inertia.ixx = payload.inertia.iyy = payload.inertia.izz = 1e-3
    few = max(4, calls // 200)
    quick = dict(calls=calls, block=20, warm_up=50, timeout=5.0, limit_ms=0.0)
    return [
        Service("transform_differential_motion", TransformDifferentialMotion,
                "transform_differential_motion", tdm, **quick),
        Service("compute_jacobian", ComputeJacobian, "compute_jacobian",
                ComputeJacobian.Request(joint_state=state), **quick),
        Service("twist_to_joint_velocities", TwistToJointVelocities,
                "twist_to_joint_velocities", tw, **quick),
        Service("inverse_dynamics", InverseDynamics, "inverse_dynamics", idyn, **quick),
        Service("compute_dynamics", ComputeDynamics, "compute_dynamics",
                ComputeDynamics.Request(joint_state=moving), **quick),
        Service("get_model", GetModel, "get_model", GetModel.Request(), **quick),
        Service("set_payload", SetPayload, "set_payload", payload,
                **dict(quick, calls=max(20, calls // 2), warm_up=20)),
        Service("check_trajectory 1 point", CheckTrajectory, "check_trajectory",
                trajectory_request(model, 1, 0.01), **quick),
        Service("check_trajectory 100 points", CheckTrajectory, "check_trajectory",
                trajectory_request(model, 100, 0.01),
                **dict(quick, calls=max(10, calls * 3 // 10), block=10, warm_up=10)),
        Service("check_trajectory 10000 points", CheckTrajectory, "check_trajectory",
                trajectory_request(model, 10000, 0.001),
                calls=few, block=1, warm_up=1, timeout=30.0, limit_ms=10.0),
    ]


def call_once(driver, client, request, timeout):
    """Call once; return the round trip [ms] or raise CallFailed."""
    t0 = time.perf_counter()
    future = client.call_async(request)
    end = time.monotonic() + timeout
    while not future.done():
        rclpy.spin_once(driver.node, timeout_sec=0)
        if time.monotonic() > end:
            client.remove_pending_request(future)
            raise CallFailed(f"no answer in {timeout:.0f} s")
    elapsed = (time.perf_counter() - t0) * 1e3
    if not future.result().success:
        raise CallFailed(f"success = false: {future.result().message}")
    return elapsed


def make_clients(driver, targets, rows):
    """Return {(namespace, label): client or None (not served)}, waiting at most WAIT s."""
    clients = {(t.namespace, row.label): driver.node.create_client(row.srv_type,
                                                                   t.name(row.name))
               for t in targets for row in rows}
    end = time.monotonic() + WAIT
    while (not all(c.service_is_ready() for c in clients.values())
           and time.monotonic() < end):
        rclpy.spin_once(driver.node, timeout_sec=0.01)
    for key, client in clients.items():
        if not client.service_is_ready():
            driver.node.destroy_client(client)
            clients[key] = None
    # Ready means the request reaches the server; its reply reaches this client only once
    # the server has matched the client's reply reader too, which may take a little longer:
    # a reply sent before that is lost.
    driver.spin_for(1.0)
    return clients


def warm_up(driver, client, request, calls, timeout):
    """Call ``calls`` times, each retried twice if it gets no answer; else CallFailed.

    A reply lost while discovery finishes is not the target's fault.
    """
    for _ in range(calls):
        for attempt in range(3):
            try:
                call_once(driver, client, request,
                          max(2.0, timeout / 3) if attempt < 2 else timeout)
                break
            except CallFailed as exc:
                if attempt == 2 or "no answer" not in str(exc):
                    raise


def services(driver, rows, floor, node, clients):
    """Return {label: {namespace: (p50, p99) ms, or the reason it has none}}.

    Sequential calls of each service in blocks, alternating floor and node, ``row.calls``
    per target after ``row.warm_up``.
    """
    figures = {}
    for row in rows:
        figures[row.label] = result = {}
        pair = []
        for target in (floor, node):
            client = clients[(target.namespace, row.label)]
            if client is None:
                result[target.namespace] = "MISSING (not served)"
                continue
            try:
                warm_up(driver, client, row.request, row.warm_up, row.timeout)
                pair.append((target, client))
            except CallFailed as exc:
                result[target.namespace] = f"FAILED ({exc})"
        times = {target.namespace: [] for target, _ in pair}
        for _ in range(max(1, row.calls // row.block)):
            for target, client in list(pair):
                try:
                    for _ in range(row.block):
                        times[target.namespace].append(call_once(driver, client, row.request,
                                                                 row.timeout))
                except CallFailed as exc:
                    result[target.namespace] = f"FAILED ({exc})"
                    pair.remove((target, client))
        for target, _ in pair:
            t = times[target.namespace]
            result[target.namespace] = (percentile(t, 50), percentile(t, 99), len(t))
    return figures


def concurrent(driver, rows, floor, node, clients, seconds, rounds):
    """Return {namespace: [requests/s of each run]} with 8 concurrent clients.

    Two clients per service of the first four rows, each keeping one call in flight,
    ``seconds`` per run, in the order floor, node, floor, ...
    """
    pools = {}
    for target in (floor, node):
        pool = [(clients[(target.namespace, row.label)], row.request) for row in rows[:4]]
        pools[target.namespace] = [p for p in pool if p[0] is not None] * 2
    rates = {floor.namespace: [], node.namespace: []}
    for target in [floor, node] * rounds + [floor]:
        pool = pools[target.namespace]
        if not pool:
            continue
        futures = [client.call_async(request) for client, request in pool]
        done, end = 0, time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(driver.node, timeout_sec=0)
            for i, future in enumerate(futures):
                if future.done():
                    done += 1
                    client, request = pool[i]
                    futures[i] = client.call_async(request)
        end = time.monotonic() + WAIT
        while not all(f.done() for f in futures) and time.monotonic() < end:
            rclpy.spin_once(driver.node, timeout_sec=0.01)
        for (client, _), future in zip(pool, futures):
            if not future.done():
                client.remove_pending_request(future)
        rates[target.namespace].append(done / seconds)
    return rates


def new_model(driver, node, xml, k):
    """Make the node build and install a new model (robot_description changed): bounded."""
    client = driver.node.create_client(SetParameters, node.name("set_parameters"))
    end = time.monotonic() + WAIT
    while not client.service_is_ready() and time.monotonic() < end:
        rclpy.spin_once(driver.node, timeout_sec=0.01)
    if not client.service_is_ready():
        driver.node.destroy_client(client)
        raise CallFailed("set_parameters: not served")
    description = Parameter("robot_description", Parameter.Type.STRING,
                            f"{xml}\n<!-- bench: model {k} -->\n")
    future = client.call_async(SetParameters.Request(parameters=[description.to_parameter_msg()]))
    end = time.monotonic() + 120.0
    while not future.done() and time.monotonic() < end:
        rclpy.spin_once(driver.node, timeout_sec=0.001)
    driver.node.destroy_client(client)
    if not future.done():
        raise CallFailed("set_parameters: no answer in 120 s")
    result = future.result().results[0]
    if not result.successful:
        raise CallFailed(f"robot_description refused: {result.reason}")


def first_calls(driver, rows, targets, clients, xml, repeats, pause=0.2):
    """Return {label: {namespace: ([ms of each first call], [ms of each idle call])}}.

    First, ``repeats`` times for each service in turn and each target, back to back: a
    new model (a robot_description parameter change, which the node builds and installs
    before it answers; the floor only stores it) and at once one timed call, the first
    call of the new model. Then, as many times, ``pause`` s of nothing and one call (the
    idle call: the same model, caches as cold as idleness alone makes them). Apart,
    because on a busy machine a pause hands the cores to other work, which slows the
    calls that follow it. The floor's figures show what the method itself adds to a
    single call. A target that fails gets a reason string instead of its lists.
    """
    firsts = {row.label: {t.namespace: ([], []) for t in targets} for row in rows}
    k = 0
    for which in (0, 1):
        for _ in range(repeats):
            for row in rows:
                for target in targets:
                    if isinstance(firsts[row.label][target.namespace], str):
                        continue
                    client = clients[(target.namespace, row.label)]
                    try:
                        if which == 0:
                            k += 1
                            new_model(driver, target, xml, k)
                        else:
                            driver.spin_for(pause)
                        firsts[row.label][target.namespace][which].append(
                            call_once(driver, client, row.request, row.timeout))
                    except CallFailed as exc:
                        firsts[row.label][target.namespace] = f"FAILED ({exc})"
    return firsts


# ------------------------------------------------------------------- long requests


LONG_REQUEST = os.path.join(ROOT, "manip_dynamics", "tests", "long_request.py")
#: (label, service of the long request or None) of item L's rows
LONG_KINDS = (("no long request", None),
              ("check_trajectory 100 000 points", "check_trajectory"),
              ("retime_trajectory 100 000 waypoints", "retime_trajectory"))
LONG_P99_MS = 50.0  # item L: compute_jacobian's p99 while a long request runs
LONG_PACE = 0.9     # item L: ~/jacobian at least this share of the joint_states rate
LONG_PERIOD = 0.01  # s from one compute_jacobian call to the next (a client at 100 Hz)


def helper_lines(helper, lines, timeout=0.0):
    """Append the JSON lines the long-request helper has printed (wait up to ``timeout``)."""
    while select.select([helper.stdout], [], [], timeout)[0]:
        line = helper.stdout.readline()
        if not line:
            return
        lines.append(json.loads(line))
        timeout = 0.0


def said(lines, key):
    """Return the value of ``key`` in the first of ``lines`` that has it, else None."""
    return next((line[key] for line in lines if key in line), None)


def long_requests(driver, server, target, client, request, seconds):
    """Return {label: figures or the reason there are none} of item L (issue 26, item 10).

    For each of LONG_KINDS: joint_states at LEAN_RATE for ``seconds`` s, ~/jacobian
    subscribed and compute_jacobian called every LONG_PERIOD s (one call in flight). The long
    request comes from tests/long_request.py in a process of its own (its request built and
    serialized there); the figures are those of the calls sent while it was in flight and
    of the ~/jacobian messages received meanwhile (without one: the whole run).
    """
    results = {}
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    for label, service in LONG_KINDS:
        helper, lines = None, []
        if service:
            helper = subprocess.Popen(
                [sys.executable, LONG_REQUEST, "--namespace", f"/{target.namespace}",
                 "--service", service, "--arm", ARM, "--timeout", str(seconds)],
                stdout=subprocess.PIPE, text=True)
        arrivals = []
        sub = driver.node.create_subscription(Jacobian, target.topics["jacobian"],
                                              lambda _data: arrivals.append(time.monotonic()),
                                              qos, raw=True)
        try:
            end = time.monotonic() + 60.0
            while helper is not None and said(lines, "ready") is None and \
                    time.monotonic() < end and helper.poll() is None:
                helper_lines(helper, lines, 0.05)
            driver.spin_for(0.3)
            server.start(f"/{target.namespace}/joint_states", LEAN_RATE, seconds, False)
            calls, started = [], time.monotonic()
            while server.poll() is None:
                sent = time.monotonic()
                try:
                    calls.append((sent, call_once(driver, client, request, 10.0)))
                except CallFailed as exc:
                    calls.append((sent, float("inf")))
                    print(f"   compute_jacobian: {exc}")
                if helper is not None:
                    helper_lines(helper, lines)
                driver.spin_for(max(0.0, sent + LONG_PERIOD - time.monotonic()))
            ended = time.monotonic()
            if helper is not None:
                helper_lines(helper, lines, 5.0)
        finally:
            driver.node.destroy_subscription(sub)
            if helper is not None:
                if helper.poll() is None:
                    helper.kill()
                helper.wait()
        start, stop = (started + 0.5, ended) if helper is None else \
            (said(lines, "sent"), said(lines, "answered"))
        if start is None or stop is None:
            what = "not sent" if start is None else "not answered"
            results[label] = f"FAILED (the long request was {what} within the {seconds:g} s run)"
            continue
        trips = [ms for sent, ms in calls if start <= sent <= stop]
        received = sum(start <= t <= stop for t in arrivals)
        results[label] = {"seconds": stop - start, "calls": len(trips),
                          "p50_ms": percentile(trips, 50), "p99_ms": percentile(trips, 99),
                          "max_ms": max(trips, default=float("nan")),
                          "rate": received / (stop - start),
                          "answer": next((line for line in lines if "answered" in line), None)}
    return results


def report_long_requests(summary, results):
    """Print item L's table and add its targets to ``summary``."""
    print("| case | in flight s | calls | compute_jacobian p50 ms | p99 ms | max ms | "
          f"~/jacobian /s (joint_states {LEAN_RATE:.0f} Hz) | target |")
    print("|---|---|---|---|---|---|---|---|")
    for label, _ in LONG_KINDS:
        x = results[label]
        if isinstance(x, str):
            print(f"| {label} | {x} | | | | | | |")
            summary.missing("L", f"{label}: compute_jacobian p99", x)
            continue
        ok = x["p99_ms"] <= LONG_P99_MS and x["rate"] >= LONG_PACE * LEAN_RATE
        print(f"| {label} | {x['seconds']:.2f} | {x['calls']} | {x['p50_ms']:.2f} | "
              f"{x['p99_ms']:.2f} | {x['max_ms']:.1f} | {x['rate']:.0f} | "
              f"{verdict(ok)} (p99 <= {LONG_P99_MS:g} ms, >= {LONG_PACE * LEAN_RATE:.0f}/s) |",
              flush=True)
        summary.add("L", f"{label}: compute_jacobian p99 (p50)",
                    f"{x['p99_ms']:.2f} ms ({x['p50_ms']:.2f})", "",
                    f"max {x['max_ms']:.1f} ms, {x['calls']} calls in {x['seconds']:.1f} s",
                    f"<= {LONG_P99_MS:g} ms", x["p99_ms"] <= LONG_P99_MS)
        summary.add("L", f"{label}: ~/jacobian rate", f"{x['rate']:.0f}/s",
                    f"(joint_states {LEAN_RATE:.0f}/s)", f"{x['rate'] / LEAN_RATE:.2f}x",
                    f">= {LONG_PACE:g}x", x["rate"] >= LONG_PACE * LEAN_RATE)


# ------------------------------------------------------------------- the run


class Summary:
    """The rows of the closing table: one per target, MET or MISSED with its numbers."""

    def __init__(self):
        """Start an empty table."""
        self.rows = []

    def add(self, item, what, node, floor, measured, limit, ok):
        """Add a judged row; ``ok`` is True, False or None (not measurable)."""
        self.rows.append((item, what, node, floor, measured, limit, verdict(ok)))

    def missing(self, item, what, reason):
        """Add a row that could not be measured, saying why."""
        self.rows.append((item, what, reason, "", "", "", "MISSING"))

    def print(self):
        """Print the table (markdown) and the count of each verdict."""
        print("| # | target | node | floor | measured | limit | verdict |")
        print("|---|---|---|---|---|---|---|")
        for row in self.rows:
            print("| " + " | ".join(row) + " |")
        counts = {v: sum(1 for r in self.rows if r[-1] == v) for v in ("MET", "MISSED",
                                                                       "MISSING", "n/a")}
        print("   " + ", ".join(f"{n} {v}" for v, n in counts.items() if n))


def machine():
    """Return one line that says what machine and software the figures come from."""
    import platform
    cpu = "?"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith(
                "model name"))
    except (OSError, StopIteration):
        pass
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    rmw = os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp (default)")
    return (f"{time.strftime('%Y-%m-%d %H:%M')}, {cpu}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, numpy {np.__version__}, {rmw}; load average "
            f"{load} (1, 5, 15 min)")


def plan(args, rows):
    """Return [(section, estimated seconds)] of the whole run, from its arguments."""
    per_run = args.duration + RUN_OVERHEAD
    other_rates = [r for r in args.rates if r != FAST_RATE]
    fast_runs = 7 * args.rounds + 3
    service_ms = {"check_trajectory 10000 points": 1000.0, "set_payload": 5.0,
                  "check_trajectory 100 points": 5.0}
    calls = sum((row.calls + row.warm_up) * 2 * service_ms.get(row.label, 1.0) / 1e3
                for row in rows)
    return [
        ("start-up and warm-up", 25.0 + 2 * (2.0 + RUN_OVERHEAD)),
        (f"1 kHz sequence (items 1-3): {fast_runs} runs", fast_runs * per_run),
        (f"item 1 at {', '.join(f'{r:.0f}' for r in other_rates) or '-'} Hz: "
         f"{len(other_rates) * (2 * args.rounds + 1)} runs",
         len(other_rates) * (2 * args.rounds + 1) * per_run),
        (f"only ~/jacobian, overload: {2 * args.rounds + 4} runs",
         (2 * args.rounds + 1) * per_run + 3 * (min(args.duration, 5.0) + RUN_OVERHEAD)),
        ("services and concurrent clients",
         calls + (2 * args.rounds + 1) * args.concurrent_seconds),
        (f"first calls: {2 * args.first_calls * len(rows)} new models",
         args.first_calls * (len(rows) * 1.0 + 3.0)),
        ("long requests (item L)", len(LONG_KINDS) * (args.long_seconds + 4.0)
         if args.long_seconds > 0 else 0.0),
    ]


def main():
    """Run the benchmark (or, with --publisher-server, be the joint_states publisher)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--publisher-server", help=argparse.SUPPRESS)
    parser.add_argument("--duration", type=float, default=5.0, help="s per stream run")
    parser.add_argument("--rounds", type=int, default=3,
                        help="runs of the node per figure (the floor gets one more); also "
                        "the new models per service of the first-call row")
    parser.add_argument("--rates", type=float, nargs="+", default=[500, 1000],
                        help="rates of item 1 (1000 is always run: items 2 and 3 share it)")
    parser.add_argument("--calls", type=int, default=1000,
                        help="sequential calls per target of each quick service (set_payload "
                        "1/2 of it, check_trajectory 100 points 3/10, 10 000 points 1/200)")
    parser.add_argument("--concurrent-seconds", type=float, default=2.0)
    parser.add_argument("--first-calls", type=int, default=5,
                        help="new models per service for the first-call row (median judged)")
    parser.add_argument("--long-seconds", type=float, default=30.0,
                        help="s of each run of item L (a long request in flight); 0: skip it")
    parser.add_argument("--node", default=NODE,
                        help="the node's executable (scripts/node_costs.py: with its costs; "
                        "'floor': a second floor, to see the method's own noise)")
    parser.add_argument("--node-param", action="append", default=[], metavar="NAME:=VALUE",
                        help="an extra parameter of the node (YAML value), repeatable")
    args = parser.parse_args()
    if args.publisher_server is not None:
        publisher_server(args.publisher_server.split(","))
        return 0
    node_params = []
    for item in args.node_param:
        name, sep, value = item.partition(":=")
        if not sep or not name:
            parser.error(f"--node-param: expected NAME:=VALUE, got {item!r}")
        node_params.append((name, value))

    started = time.monotonic()
    xml, model = arm()
    rows = service_rows(model, args.calls)
    budget = plan(args, rows)
    total = sum(s for _, s in budget)
    print(f"Node benchmark: {ARM} ({model.n} joints); runs of {args.duration:g} s alternating "
          f"floor and node ({args.rounds} of each node case, {args.rounds + 1} of each floor "
          f"case); latencies pooled, drops and CPU the median of the runs")
    print(f"Machine: {machine()}")
    extra = ", ".join(f"{name} = {value}" for name, value in node_params) or "none"
    print(f"Node: {args.node}; parameters robot_description, base_link, tip_link; others at "
          f"their defaults but: {extra}")
    print("Budget (estimated): " + "; ".join(f"{what} ~{s:.0f} s" for what, s in budget)
          + f"\n  total ~{total:.0f} s (~{total / 60:.1f} min; with the library part's "
          f"~35 s, make bench ~{(total + 35) / 60:.1f} min of the 10 allowed)\n", flush=True)
    rclpy.init()
    driver = Driver()
    targets = [Target("floor", "floor", xml, model)]
    if args.node == "floor":
        targets.append(Target("floor", "node", xml, model))
    else:
        targets.append(Target("node", "node", xml, model, args.node, node_params))
    floor, node = targets
    server = None
    try:
        server = PublisherServer([f"/{t.namespace}/joint_states" for t in targets])
        for target in targets:
            driver.wait_ready(target)
        for target in targets:
            target.find_topics(driver)
        for target in targets:  # warm-up, not measured: first matches, caches
            stream_run(driver, server, Case("warm-up", target, SIX, False), 250, 2.0)
        timings = report(driver, server, xml, model, rows, floor, node, args)
    finally:
        for target in targets:
            target.stop()
        if server is not None:
            server.stop()
        driver.node.destroy_node()
        rclpy.try_shutdown()
    print("\nTime: " + "; ".join(f"{what} {s:.0f} s" for what, s in timings)
          + f"; node benchmark in all {time.monotonic() - started:.0f} s "
          f"(estimated {total:.0f} s)")
    return 0


def print_streams(rate, figures, labels):
    """Print one table row per case of ``labels`` that ``figures`` has."""
    for label in labels:
        x = figures.get(label)
        if x is None:
            continue
        outs = ", ".join(f"{t} {p:.0f}" for t, p in x["out_pct"].items() if t != "jacobian")
        print(f"| {rate:.0f} | {label} | {x['runs']} | {x['sent']} | {x['received']} | "
              f"{x['drops_pct']:.2f} ({spread(x['drops_runs'], 2)}) | {x['p50_ms']:.3f} | "
              f"{x['p99_ms']:.3f} | {x['cpu_pct']:.1f} ({spread(x['cpu_runs'])}) | "
              f"{outs} |", flush=True)


STREAM_HEADER = ("| rate Hz | case | runs | sent | received | drops % median (per run) | "
                 "p50 ms | p99 ms | CPU % median (per run) | other outputs received, % of "
                 "sent |\n|---|---|---|---|---|---|---|---|---|---|")


def judge_streams(summary, rate, f, n):
    """Add item 1's targets at ``rate`` (floor figures ``f``, node figures ``n``)."""
    hz = f"{rate:.0f} Hz" if rate != 1000 else "1 kHz"
    if rate == 1000:
        summary.add("1", f"{hz} drops", f"{n['drops_pct']:.2f} %", f"{f['drops_pct']:.2f} %",
                    f"{n['drops_pct'] - f['drops_pct']:+.2f} pp", "<= +0.5 pp",
                    n["drops_pct"] <= f["drops_pct"] + 0.5)
    limits = (("p50", "p50_ms", 1.2), ("p99", "p99_ms", 2.0)) if rate == 1000 else \
        (("p50", "p50_ms", 1.2),) if rate == 500 else ()
    for what, key, limit in limits:
        summary.add("1", f"{hz} {what} publish -> ~/jacobian", f"{n[key]:.3f} ms",
                    f"{f[key]:.3f} ms", f"{ratio(n[key], f[key]):.2f}x", f"<= {limit}x",
                    n[key] <= limit * f[key])
    if rate in (500, 1000):
        summary.add("1", f"{hz} CPU", f"{n['cpu_pct']:.1f} %", f"{f['cpu_pct']:.1f} %",
                    f"{ratio(n['cpu_pct'], f['cpu_pct']):.2f}x", "<= 1.3x",
                    n["cpu_pct"] <= 1.3 * f["cpu_pct"])


def report(driver, server, xml, model, rows, floor, node, args):
    """Run every case, print its table; the closing summary. Return the time per section."""
    summary, timings = Summary(), []
    clock = [time.monotonic()]

    def lap(what):
        now = time.monotonic()
        timings.append((what, now - clock[0]))
        clock[0] = now

    estimator, view = node.offers(ESTIMATOR), node.offers(VIEW)
    f6, n6 = Case("floor", floor, SIX, False), Case("node", node, SIX, False)
    f6e, n6e = Case("floor, effort", floor, SIX, True), Case("node, effort", node, SIX, True)
    f8, n8 = (Case("floor, eight", floor, EIGHT, True),
              Case("node, eight", node, EIGHT, True))
    nmd = Case("node, markers + diagnostics", node, SIX + VIEW, False)
    per_round, closing = [f6, n6], [f6]
    if view:
        per_round.append(nmd)
    if estimator:
        per_round += [f6e, n6e, f8, n8]
        closing += [f6e, f8]

    print("1-3. joint_states streams (six outputs subscribed unless the case says more; "
          "'effort': joint_states carry effort too)", flush=True)
    print(STREAM_HEADER)
    fast = {}
    for rate in sorted(set(args.rates) | {FAST_RATE}):
        if rate == FAST_RATE:
            fast = r = run_cases(driver, server, alternated(per_round, args.rounds, closing),
                                 rate, args.duration)
        else:
            r = run_cases(driver, server, alternated([f6, n6], args.rounds, [f6]), rate,
                          args.duration)
        print_streams(rate, r, [c.label for c in per_round])
        if rate in args.rates:
            judge_streams(summary, rate, r["floor"], r["node"])
    lap("streams at " + ", ".join(f"{r:.0f}" for r in sorted(set(args.rates) | {FAST_RATE}))
        + " Hz")

    if estimator:
        f, n = fast["floor, eight"], fast["node, eight"]
        summary.add("2", "1 kHz, eight outputs: CPU", f"{n['cpu_pct']:.1f} %",
                    f"{f['cpu_pct']:.1f} %", f"{ratio(n['cpu_pct'], f['cpu_pct']):.2f}x",
                    "<= 1.3x", n["cpu_pct"] <= 1.3 * f["cpu_pct"])
        node_extra = fast["node, effort"]["cpu_pct"] - fast["node"]["cpu_pct"]
        floor_extra = fast["floor, effort"]["cpu_pct"] - fast["floor"]["cpu_pct"]
        noise = max(fast["floor"]["cpu_range"], fast["floor, effort"]["cpu_range"])
        summary.add("2", "estimator unsubscribed costs nothing: CPU with effort - without",
                    f"{node_extra:+.1f} pp", f"{floor_extra:+.1f} pp",
                    f"{node_extra - floor_extra:+.1f} pp",
                    f"within the floor's spread {noise:.1f} pp",
                    abs(node_extra - floor_extra) <= noise)
    else:
        summary.missing("2", "estimator at 1 kHz (CPU <= 1.3x; unsubscribed costs nothing)",
                        node.missing(ESTIMATOR))
    if view:
        extra = fast["node, markers + diagnostics"]["cpu_pct"] - fast["node"]["cpu_pct"]
        summary.add("3", "1 kHz, ~/markers + /diagnostics subscribed: extra CPU",
                    f"{fast['node, markers + diagnostics']['cpu_pct']:.1f} %",
                    f"(node without: {fast['node']['cpu_pct']:.1f} %)",
                    f"{extra:+.1f} % of a core", "<= 5 % of a core", extra <= 5.0)
    else:
        summary.missing("3", "~/markers + /diagnostics at 1 kHz (<= 5 % of a core)",
                        node.missing(VIEW))

    print(f"\n   only ~/jacobian subscribed, {LEAN_RATE:.0f} Hz (the floor publishing one "
          "message)", flush=True)
    lean = run_cases(driver, server,
                     alternated([Case("floor, ~/jacobian only", floor, ("jacobian",), False),
                                 Case("node, ~/jacobian only", node, ("jacobian",), False)],
                                args.rounds, [Case("floor, ~/jacobian only", floor,
                                                   ("jacobian",), False)]),
                     LEAN_RATE, args.duration)
    print(STREAM_HEADER)
    print_streams(LEAN_RATE, lean, list(lean))
    f, n = lean["floor, ~/jacobian only"], lean["node, ~/jacobian only"]
    summary.add("-", "500 Hz, only ~/jacobian subscribed: CPU", f"{n['cpu_pct']:.1f} %",
                f"{f['cpu_pct']:.1f} %", f"{ratio(n['cpu_pct'], f['cpu_pct']):.2f}x",
                "<= 1.3x", n["cpu_pct"] <= 1.3 * f["cpu_pct"])

    print("\n   overload: joint_states as fast as one publisher goes, ~/jacobian only",
          flush=True)
    overload = run_cases(driver, server,
                         [Case("floor", floor, ("jacobian",), False),
                          Case("node", node, ("jacobian",), False),
                          Case("floor", floor, ("jacobian",), False)],
                         0, min(args.duration, 5.0))
    for label in ("floor", "node"):
        x = overload[label]
        print(f"   {label}: sent {x['sent']} in {x['runs']} runs, received {x['received']}, "
              f"latency p50 first second {x['early_p50_ms']:.3f} ms, last half second "
              f"{x['late_p50_ms']:.3f} ms, p99 {x['p99_ms']:.3f} ms")
    lap("only ~/jacobian and overload")

    print("\n4. service round trips (ms): sequential calls after a warm-up, in blocks "
          "alternating floor and node", flush=True)
    clients = make_clients(driver, (floor, node), rows)
    result = services(driver, rows, floor, node, clients)
    print("| service | calls | floor p50 | node p50 | ratio | floor p99 | node p99 | target |")
    print("|---|---|---|---|---|---|---|---|")
    steady = {}
    for row in rows:
        f, n = result[row.label][floor.namespace], result[row.label][node.namespace]
        if isinstance(f, str) or isinstance(n, str):
            reason = n if isinstance(n, str) else f"floor: {f}"
            print(f"| {row.label} | | {f if isinstance(f, str) else f'{f[0]:.3f}'} | "
                  f"{reason} | | | | |")
            summary.missing("4", f"{row.label} p50", reason)
            continue
        steady[row.label] = (n[0], f[0])
        r = ratio(n[0], f[0])
        if row.limit_ms:
            ok, limit = n[0] - f[0] <= row.limit_ms, f"node - floor <= {row.limit_ms:g} ms"
            print(f"| {row.label} | {n[2]} | {f[0]:.3f} | {n[0]:.3f} | {r:.2f} | {f[1]:.3f} | "
                  f"{n[1]:.3f} | {verdict(ok)} ({limit}: {n[0] - f[0]:.1f} ms) |")
            summary.add("4", f"{row.label} round trip p50", f"{n[0]:.1f} ms",
                        f"{f[0]:.1f} ms", f"node - floor {n[0] - f[0]:.1f} ms", limit, ok)
        else:
            print(f"| {row.label} | {n[2]} | {f[0]:.3f} | {n[0]:.3f} | {r:.2f} | {f[1]:.3f} | "
                  f"{n[1]:.3f} | {verdict(r <= 1.3)} (<= 1.3) |")
            summary.add("4", f"{row.label} p50 (p99)", f"{n[0]:.3f} ms ({n[1]:.2f})",
                        f"{f[0]:.3f} ms ({f[1]:.2f})", f"{r:.2f}x", "<= 1.3x", r <= 1.3)
    rates = concurrent(driver, rows, floor, node, clients, args.concurrent_seconds,
                       args.rounds)
    for target in (floor, node):
        runs = rates[target.namespace]
        print(f"   8 concurrent clients, {target.namespace}: "
              f"{np.mean(runs) if runs else float('nan'):.0f} requests/s (runs {spread(runs)})")
    lap("services")

    print(f"\nF. first call of each service after a new model went live (robot_description "
          f"changed; {args.first_calls} new models per service) against its steady p50; beside "
          "it a call after 0.2 s idle with the same model (what idleness alone costs) and the "
          "floor's calls after the same parameter change (what the method adds)", flush=True)
    firsts = first_calls(driver, [row for row in rows if row.label in steady], (floor, node),
                         clients, xml, args.first_calls)
    print("| service | node first calls ms (runs) | median | node idle call median | node "
          "steady p50 | first / steady | floor first call median (idle, steady p50) | "
          "target |")
    print("|---|---|---|---|---|---|---|---|")
    for row in rows:
        times = firsts.get(row.label, {}).get(node.namespace)
        if times is None or isinstance(times, str):
            reason = times if isinstance(times, str) else \
                "MISSING (not served)" if clients[(node.namespace, row.label)] is None else \
                "no steady p50 (failed in item 4)"
            print(f"| {row.label} | {reason} | | | | | | |")
            summary.missing("F", f"{row.label} first call", reason)
            continue
        first, idle = float(np.median(times[0])), float(np.median(times[1]))
        r = ratio(first, steady[row.label][0])
        f = firsts[row.label][floor.namespace]
        floor_said = f if isinstance(f, str) else \
            f"{np.median(f[0]):.3f} ({np.median(f[1]):.3f}, {steady[row.label][1]:.3f})"
        print(f"| {row.label} | {spread(times[0], 3)} | {first:.3f} | {idle:.3f} | "
              f"{steady[row.label][0]:.3f} | {r:.2f} | {floor_said} | "
              f"{verdict(r <= 2.0)} (<= 2x steady) |")
        against_floor = "" if isinstance(f, str) else \
            f"; {ratio(first, float(np.median(f[0]))):.2f}x the floor's first"
        summary.add("F", f"{row.label} first call after a new model", f"{first:.3f} ms",
                    f"first {floor_said.split(' (')[0]} ms" if not isinstance(f, str) else f,
                    f"{r:.2f}x steady {steady[row.label][0]:.3f} ms (idle call {idle:.3f} ms"
                    f"{against_floor})", "<= 2x steady", r <= 2.0)
    lap("first calls")

    if args.long_seconds > 0:
        print(f"\nL. (issue 26, item 10) compute_jacobian called at 100 Hz and ~/jacobian "
              f"at {LEAN_RATE:.0f} Hz joint_states while a long request runs (sent by a "
              f"process of its own), beside the same without one", flush=True)
        client = clients[(node.namespace, "compute_jacobian")]
        if client is None or "jacobian" not in node.topics:
            summary.missing("L", "compute_jacobian and ~/jacobian during a long request",
                            "MISSING (compute_jacobian or ~/jacobian)")
        else:
            row = next(row for row in rows if row.label == "compute_jacobian")
            report_long_requests(summary, long_requests(driver, server, node, client,
                                                        row.request, args.long_seconds))
        lap("long requests")
    for client in clients.values():
        if client is not None:
            driver.node.destroy_client(client)

    print("\nSummary (node against the floor measured in the same run; drops and CPU medians "
          f"of the runs, latencies pooled); at the end: {machine()}")
    summary.print()
    return timings


if __name__ == "__main__":
    sys.exit(main())
