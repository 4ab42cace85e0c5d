#!/usr/bin/env python3
"""Long run and overload of the manip_dynamics node: RSS and service latency over time.

Starts the installed node on the PUMA 560 as its own process (as ``ros2 run``
would), a joint_states publisher as a second process, and in this process
``--clients`` service clients that call the node's four services in turn.
Every output topic is subscribed, so the node computes everything. Each
second it samples the node's resident memory (VmRSS of /proc/<pid>/status);
it prints a per-minute table (RSS, calls, latency percentiles, output rate)
and a summary, and exits non-zero when a criterion fails.

    make soak                                   # 10 min at 1 kHz, services once a second,
                                                # and the mixed load (--mixed)
    scripts/in-env python scripts/soak.py --duration 30
    scripts/in-env python scripts/soak.py --duration 30 --rate 0 --clients 8 --period 0
                                                # overload: flood + 8 clients back to back

Round trips are measured from ``call_async`` until the reply is seen, spinning
with ``spin_once(timeout_sec=...)``: the wait returns as soon as the reply
arrives (measured here: no slower than a ``timeout_sec=0`` busy loop, and it
leaves the CPU to the node; ``spin_until_future_complete`` adds ~4 ms).

Clients use a service QoS 100 deep (``--client-depth``): a client's response
reader receives the responses to every client of that service, and with the ROS
default of 10 a stall of this process (seen when the joint_states publisher
process exits under the flood) evicted its own response: 6 of 8 calls in flight
were never answered although the node had sent every response.

``--mixed`` adds, in turn every ``--mixed-period`` s, every other kind of work
a user gives the node: set_payload (a load, then none), check_trajectory of
10 000 points, retime_trajectory of 100 waypoints, identify_payload,
get_model, a parameter change (observer_gain) and a model change (the
robot_description parameter replaced by an equivalent text, so the model is
rebuilt); and the publisher sends every fifth joint_states malformed (a joint
missing), a flood of refusals. inverse_dynamics is then checked against the
model with and without the load (a call may cross a set_payload).

Criteria: every call answered and successful (compute_jacobian and
inverse_dynamics also checked against the library), RSS after warm-up within
``--rss-limit`` MB (its spread) and its slope (least squares over the samples
after warm-up) within ``--slope-limit`` MB per 10 minutes, no Traceback or ERROR in the
node's log, a clean exit of the node on SIGINT. ``--json`` writes every
figure for a test to read.
"""

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

JOINTS = [f"joint{i}" for i in range(1, 7)]
SERVICES = ("compute_jacobian", "inverse_dynamics", "twist_to_joint_velocities",
            "transform_differential_motion")
OUTPUTS = ("ee_pose", "ee_twist", "ee_twist_tool", "jacobian", "jacobian_tool",
           "gravity_torques")
ANSWER_TIMEOUT = 10.0  # s: a call not answered within this counts as unanswered


def parse_args(argv=None):
    """Return the command line options (see --help)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=600.0,
                        help="seconds of traffic (default 600)")
    parser.add_argument("--rate", type=float, default=1000.0,
                        help="joint_states per second; 0 = as fast as the publisher can go")
    parser.add_argument("--clients", type=int, default=1, help="concurrent service clients")
    parser.add_argument("--period", type=float, default=1.0,
                        help="seconds between a client's calls; 0 = back to back")
    parser.add_argument("--client-depth", type=int, default=100,
                        help="history depth of the clients' service QoS (ROS default 10: "
                             "see the note in the docstring)")
    parser.add_argument("--warmup", type=float, default=None,
                        help="seconds before RSS is taken as the reference "
                             "(default: min(60, duration / 6))")
    parser.add_argument("--rss-limit", type=float, default=None,
                        help="allowed RSS spread after warm-up [MB] (default 5; 15 with "
                             "--mixed, whose 10 000-point requests hold about 10 MB while "
                             "they run)")
    parser.add_argument("--slope-limit", type=float, default=1.0,
                        help="allowed RSS slope after warm-up [MB per 10 min] (default 1)")
    parser.add_argument("--mixed", action="store_true",
                        help="add the mixed load: payload, long trajectories, retiming, "
                             "identification, parameter and model changes, malformed "
                             "joint_states")
    parser.add_argument("--mixed-period", type=float, default=2.0,
                        help="seconds between the mixed load's calls (default 2)")
    parser.add_argument("--garbage", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--publisher-seconds", type=float, default=None,
                        help="stop the joint_states publisher after this many seconds "
                             "(default: it runs as long as the calls)")
    parser.add_argument("--namespace", default=f"/soak{os.getpid()}")
    parser.add_argument("--json", help="write the results to this file")
    parser.add_argument("--publisher", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.warmup is None:
        args.warmup = min(60.0, args.duration / 6.0)
    if args.rss_limit is None:
        args.rss_limit = 15.0 if args.mixed else 5.0
    return args


# ------------------------------------------------------------------ shared pieces


def trajectory(t):
    """Return (q, qd) (6,) of a smooth PUMA motion at time t [s], inside the joint limits."""
    phase = np.arange(6)
    amplitude = np.array([0.8, 0.5, 0.5, 1.0, 0.6, 1.5])
    centre = np.array([0.0, 0.6, -0.6, 0.0, 0.7, 0.0])
    w = 2 * math.pi * 0.2
    return (centre + amplitude * np.sin(w * t + phase),
            amplitude * w * np.cos(w * t + phase))


def joint_state_msg(q, qd=(), stamp=None):
    """Return a PUMA JointState with positions ``q``, velocities ``qd`` and ``stamp``."""
    from sensor_msgs.msg import JointState

    msg = JointState()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.name = list(JOINTS)
    msg.position = [float(v) for v in q]
    msg.velocity = [float(v) for v in qd]
    return msg


def rss_mb(pid):
    """Return the resident set size of process ``pid`` [MB] (VmRSS), or None if it is gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def percentiles(values_ms):
    """Return {"n", "p50", "p99", "max"} of a list of latencies [ms]."""
    if not values_ms:
        return {"n": 0, "p50": None, "p99": None, "max": None}
    a = np.asarray(values_ms)
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)),
            "p99": float(np.percentile(a, 99)), "max": float(a.max())}


# ---------------------------------------------------------------- the publisher


def run_publisher(args):
    """Publish joint_states at ``args.rate`` (0: flat out) for ``args.duration`` s or to SIGINT."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("soak_joint_states", namespace=args.namespace)
    publisher = node.create_publisher(JointState, "joint_states", 10)
    count = 0
    start = time.monotonic()
    try:
        slot_zero, slots = start, 0   # schedule: message k is due at slot_zero + k / rate
        while True:
            now = time.monotonic()
            if now - start >= args.duration:
                break
            q, qd = trajectory(now - start)
            msg = joint_state_msg(q, qd, node.get_clock().now().to_msg())
            if args.garbage and count % args.garbage == 0:  # malformed: joint6 missing
                msg.name, msg.position, msg.velocity = JOINTS[:5], list(q[:5]), list(qd[:5])
            publisher.publish(msg)
            count += 1
            slots += 1
            if args.rate > 0:
                delay = slot_zero + slots / args.rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -0.1:  # fell behind by 100 ms: restart the schedule, no burst
                    slot_zero, slots = time.monotonic(), 0
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        print(json.dumps({"published": count, "seconds": time.monotonic() - start}), flush=True)
        node.destroy_node()
        rclpy.try_shutdown()


# ---------------------------------------------------------------- the clients


class ServiceLoop:
    """One client calling the four services in turn, one request in flight at a time."""

    def __init__(self, node, model, period, rng, depth):
        """Make the four clients on ``node``, with a service QoS ``depth`` deep."""
        from manip_dynamics_interfaces.srv import (ComputeJacobian, InverseDynamics,
                                                   TransformDifferentialMotion,
                                                   TwistToJointVelocities)

        from rclpy.qos import QoSProfile

        self.types = dict(zip(SERVICES, (ComputeJacobian, InverseDynamics,
                                         TwistToJointVelocities, TransformDifferentialMotion)))

        qos = QoSProfile(depth=depth)  # reliable, volatile, keep last: the services' default
        self.clients = {name: node.create_client(kind, f"manip_dynamics/{name}",
                                                 qos_profile=qos)
                        for name, kind in self.types.items()}
        self.model, self.period, self.rng = model, period, rng
        self.models = [model]  # inverse_dynamics may match any (a payload set or not)
        self.turn = 0
        self.pending = None         # (service name, future, sent time, check)
        self.next_call = 0.0
        self.latencies = []         # (time sent, service, ms)
        self.failures = []          # (service, message)

    def ready(self):
        """Return True once all four services are available."""
        return all(c.service_is_ready() for c in self.clients.values())

    def _request(self, name):
        """Return (request, check) for service ``name``; check(response) -> error or None."""
        from manip_dynamics import dynamics
        from manip_dynamics import kinematics as kin

        request = self.types[name].Request()
        q = self.rng.uniform(-1.0, 1.0, 6)
        model = self.model
        if name == "compute_jacobian":
            request.joint_state = joint_state_msg(q)
            expected = kin.jacobian(model, q, model.tip_link, model.base_link)

            def check(response):
                J = np.array(response.jacobian.data).reshape(6, 6)
                return None if np.allclose(J, expected, atol=1e-9) else "Jacobian differs"
        elif name == "inverse_dynamics":
            qd, qdd = self.rng.uniform(-1, 1, 6), self.rng.uniform(-1, 1, 6)
            request.positions, request.velocities = q.tolist(), qd.tolist()
            request.accelerations = qdd.tolist()
            expected = [dynamics.inverse_dynamics_terms(m, q, qd, qdd).velocity
                        for m in self.models]

            def check(response):
                ok = any(np.allclose(response.velocity_efforts, e, atol=1e-9)
                         for e in expected)
                return None if ok else "velocity_efforts differ"
        elif name == "twist_to_joint_velocities":
            request.twist.twist.linear.x = 0.01  # at the latest joint_states
            request.damping = 0.01

            def check(response):
                ok = len(response.velocities) == 6 and np.all(np.isfinite(response.velocities))
                return None if ok else "velocities not 6 finite values"
        else:
            request.source_frame, request.target_frame = "camera_link", "tool0"
            request.motion.angular.z = 0.1

            def check(response):
                return None if np.isfinite(response.motion.linear.x) else "motion not finite"
        return request, check

    def step(self, now):
        """Collect a finished call, start the next one when due; return True if one finished."""
        finished = False
        if self.pending is not None:
            name, future, sent, check = self.pending
            if future.done():
                elapsed = time.monotonic() - sent
                self.latencies.append((sent, name, elapsed * 1e3))
                response = future.result()
                problem = response.message if not response.success else check(response)
                if problem:
                    self.failures.append((name, problem))
                self.pending, finished = None, True
                self.next_call = sent + self.period
            elif now - sent > ANSWER_TIMEOUT:
                self.failures.append((name, f"no answer within {ANSWER_TIMEOUT} s (call "
                                            f"{self.turn} of this client)"))
                self.clients[name].remove_pending_request(future)
                self.pending = None
        if self.pending is None and now >= self.next_call:
            name = SERVICES[self.turn % len(SERVICES)]
            self.turn += 1
            request, check = self._request(name)
            sent = time.monotonic()
            self.pending = (name, self.clients[name].call_async(request), sent, check)
        return finished


class MixedLoop:
    """Every other kind of work, in turn, one call in flight, one every ``period`` s.

    The package client's methods (set_payload, check_trajectory, retime_trajectory,
    identify_payload, get_model) through ``client.start``, and parameter changes through
    rclpy's AsyncParameterClient. Every call must succeed (identify_payload may find the
    buffer unfit and say so: that answer counts as answered).
    """

    PAYLOAD = {"mass": 1.5, "com": (0.0, 0.0, 0.05)}

    def __init__(self, node, executor, namespace, model, urdf, period):
        """Make the client and the parameter client on ``node`` for the node in ``namespace``.

        ``executor`` spins ``node``: the client spins it when it connects (once per service).
        """
        from rclpy.parameter_client import AsyncParameterClient

        from manip_dynamics.client import ManipDynamicsClient
        from manip_dynamics.payload import with_payload

        self.client = ManipDynamicsClient(node, namespace=namespace, joint_names=JOINTS,
                                          executor=executor, spun_elsewhere=False)
        self.parameters = AsyncParameterClient(node, f"{namespace}/manip_dynamics")
        self.loaded = with_payload(model, "", self.PAYLOAD["mass"], self.PAYLOAD["com"],
                                   np.zeros((3, 3)))
        self.urdf, self.period = urdf, period
        t = np.linspace(0.0, 20.0, 10_000)
        self.long_times = t
        self.long_positions = np.array([trajectory(0.25 * x)[0] for x in t])
        self.waypoints = np.array([trajectory(0.05 * k)[0] for k in range(100)])
        self.turn = 0
        self.pending = None  # (kind, future, sent)
        self.next_call = 0.0
        self.latencies = []  # (time sent, kind, ms)
        self.failures = []   # (kind, message)

    def _start(self, kind):
        from rclpy.parameter import Parameter

        client = self.client
        if kind == "set_payload":
            return client.start(client.set_payload, **self.PAYLOAD)
        if kind == "remove_payload":
            return client.start(client.set_payload, 0.0)
        if kind == "check_trajectory":
            return client.start(client.check_trajectory, self.long_times, self.long_positions)
        if kind == "retime_trajectory":
            return client.start(client.retime_trajectory, self.waypoints)
        if kind == "identify_payload":
            return client.start(client.identify_payload)
        if kind == "get_model":
            return client.start(client.get_model)
        if kind == "observer_gain":
            gain = 20.0 + 5.0 * (self.turn % 2)
            return self.parameters.set_parameters([Parameter("observer_gain", value=gain)])
        # model change: the same robot, another text, so that the model is rebuilt
        text = self.urdf + f"\n<!-- soak {self.turn} -->\n"
        return self.parameters.set_parameters([Parameter("robot_description", value=text)])

    KINDS = ("set_payload", "check_trajectory", "retime_trajectory", "identify_payload",
             "remove_payload", "get_model", "observer_gain", "robot_description")

    def step(self, now):
        """Collect a finished call, start the next one when due."""
        if self.pending is not None:
            kind, future, sent = self.pending
            if future.done():
                self.latencies.append((sent, kind, (time.monotonic() - sent) * 1e3))
                problem = None
                try:
                    result = future.result()
                    if kind in ("observer_gain", "robot_description"):
                        bad = [r.reason for r in result.results if not r.successful]
                        problem = bad[0] if bad else None
                except Exception as exc:  # the client raises on a refusal
                    from manip_dynamics.client import ManipDynamicsError

                    # identify_payload may refuse the buffer of a smooth swing with no
                    # load (not exciting, or no load found): an answer all the same.
                    if kind != "identify_payload" or not isinstance(exc, ManipDynamicsError):
                        problem = f"{type(exc).__name__}: {exc}"
                if problem:
                    self.failures.append((kind, problem))
                self.pending = None
                self.next_call = sent + self.period
            elif now - sent > ANSWER_TIMEOUT:
                self.failures.append((kind, f"no answer within {ANSWER_TIMEOUT} s"))
                self.pending = None
        if self.pending is None and now >= self.next_call:
            kind = self.KINDS[self.turn % len(self.KINDS)]
            self.turn += 1
            self.pending = (kind, self._start(kind), time.monotonic())


def rss_slope(samples, warmup, start):
    """Return the least-squares slope of RSS after warm-up [MB per 10 min], or None."""
    after = [(t, rss) for t, rss in samples if t - start >= warmup]
    if len(after) < 10:
        return None
    t, rss = np.array(after).T
    return float(np.polyfit(t - t[0], rss, 1)[0] * 600.0)


def minute_table(samples, calls, outputs, warmup, start):
    """Return the per-minute rows: RSS, calls, latency percentiles, outputs per second."""
    end = max([t for t, _ in samples] + [start + 1.0])
    rows = []
    reference = next((rss for t, rss in samples if t - start >= warmup), None)
    for minute in range(int(math.ceil((end - start) / 60.0))):
        lo, hi = start + 60.0 * minute, start + 60.0 * (minute + 1)
        rss = [r for t, r in samples if lo <= t < hi]
        lat = [ms for sent, _, ms in calls if lo <= sent < hi]
        got = sum(1 for t in outputs if lo <= t < hi)
        span = min(hi, end) - lo
        row = {"minute": minute + 1, "rss_mb": rss[-1] if rss else None,
               "rss_delta_mb": (rss[-1] - reference) if rss and reference else None,
               **percentiles(lat), "outputs_per_s": got / span if span > 0 else 0.0}
        rows.append(row)
    return rows


def print_table(rows):
    """Print the per-minute rows of :func:`minute_table`."""
    print(f"{'min':>4} {'RSS MB':>8} {'dRSS':>7} {'calls':>6} {'p50 ms':>8} {'p99 ms':>8} "
          f"{'max ms':>8} {'ee_pose/s':>10}")
    for r in rows:
        def f(v, w=8, d=2):
            return f"{v:{w}.{d}f}" if v is not None else f"{'-':>{w}}"
        print(f"{r['minute']:>4} {f(r['rss_mb'], 8, 1)} {f(r['rss_delta_mb'], 7, 2)} "
              f"{r['n']:>6} {f(r['p50'])} {f(r['p99'])} {f(r['max'])} "
              f"{r['outputs_per_s']:>10.1f}")


def node_command(namespace, workdir):
    """Return the command line of the installed node on the PUMA 560, parameters in a file."""
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    executable = os.path.join(get_package_prefix("manip_dynamics"), "lib", "manip_dynamics",
                              "manip_dynamics_node")
    config = os.path.join(get_package_share_directory("manip_dynamics"), "config")
    with open(os.path.join(config, "puma560.urdf")) as f:
        urdf = f.read()
    indented = "\n".join("      " + line for line in urdf.splitlines())
    description = os.path.join(workdir, "description.yaml")
    with open(description, "w") as f:
        f.write(f"/**:\n  ros__parameters:\n    robot_description: |\n{indented}\n")
    return [executable, "--ros-args", "-r", f"__ns:={namespace}",
            "--params-file", os.path.join(config, "puma560.yaml"),
            "--params-file", description], urdf


def stop(process, timeout=10.0):
    """SIGINT ``process``; return (exit code or None if it had to be killed, seconds taken)."""
    start = time.monotonic()
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        return None, time.monotonic() - start
    return process.returncode, time.monotonic() - start


def run(args):
    """Start the node and the traffic, measure, stop everything; return the results dict."""
    import rclpy
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from manip_dynamics_interfaces.msg import Jacobian
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from manip_dynamics.model import Model

    workdir = tempfile.mkdtemp(prefix="manip_dynamics_soak_")
    command, urdf = node_command(args.namespace, workdir)
    model = Model.from_urdf(urdf, tip_link="tool0")
    log_path = os.path.join(workdir, "node.log")
    log = open(log_path, "w")
    node_process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    rclpy.init()
    executor = SingleThreadedExecutor()
    client_node = rclpy.create_node("soak_client", namespace=args.namespace)
    executor.add_node(client_node)
    rng = np.random.default_rng(7)
    loops = [ServiceLoop(client_node, model, args.period, rng, args.client_depth)
             for _ in range(args.clients)]
    mixed = None
    if args.mixed:
        mixed = MixedLoop(client_node, executor, args.namespace, model, urdf, args.mixed_period)
        for loop in loops:
            loop.models.append(mixed.loaded)
    outputs = []
    kinds = dict(zip(OUTPUTS, (PoseStamped, TwistStamped, TwistStamped, Jacobian, Jacobian,
                               JointState)))
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    for topic, kind in kinds.items():
        if topic == "ee_pose":
            callback = (lambda msg: outputs.append(time.monotonic()))
        else:
            callback = (lambda msg: None)
        client_node.create_subscription(kind, f"manip_dynamics/{topic}", callback, best_effort)
    publisher_process = None
    samples = []
    results = {"ok": False}
    try:
        deadline = time.monotonic() + 60.0
        while not all(loop.ready() for loop in loops):
            if time.monotonic() > deadline or node_process.poll() is not None:
                raise RuntimeError(f"the node's services did not appear; log: {log_path}")
            executor.spin_once(timeout_sec=0.1)
        # The node warms up its less used services in a thread once it serves (their scipy
        # imports are tens of MB): memory is measured from the end of that start.
        while "warmed up the remaining services" not in open(log_path).read():
            if time.monotonic() > deadline or node_process.poll() is not None:
                raise RuntimeError(f"the node's start did not end; log: {log_path}")
            executor.spin_once(timeout_sec=0.1)
        publisher_started = time.monotonic()
        publisher_process = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), "--publisher",
             "--namespace", args.namespace, "--rate", str(args.rate),
             "--garbage", "5" if args.mixed else "0",
             "--duration", str(args.duration + 60.0 if args.publisher_seconds is None
                               else args.publisher_seconds)],
            stdout=subprocess.PIPE, text=True)
        # The first joint_states must have arrived before the "latest" services succeed.
        while not outputs and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        start = time.monotonic()
        next_sample, next_report = start, start + 60.0
        print(f"soak: node pid {node_process.pid}, {args.duration:.0f} s, joint_states "
              f"{'flat out' if args.rate <= 0 else f'{args.rate:.0f} Hz'}, {args.clients} "
              f"client(s), period {args.period} s; log {log_path}", flush=True)
        while True:
            now = time.monotonic()
            if now - start >= args.duration:
                break
            if now >= next_sample:
                rss = rss_mb(node_process.pid)
                if rss is None:
                    raise RuntimeError(f"the node died; log: {log_path}")
                samples.append((now, rss))
                next_sample += 1.0
            if now >= next_report:
                print(f"  {now - start:5.0f} s  RSS {samples[-1][1]:.1f} MB  "
                      f"{sum(len(loop.latencies) for loop in loops)} calls", flush=True)
                next_report += 60.0
            for loop in loops:
                loop.step(now)
            if mixed is not None:
                mixed.step(now)
            idle = [loop.next_call for loop in loops if loop.pending is None]
            if mixed is not None and mixed.pending is None:
                idle.append(mixed.next_call)
            next_due = min([next_sample] + idle)
            executor.spin_once(timeout_sec=min(0.05, max(0.0, next_due - time.monotonic())))
        # Let the calls in flight finish.
        finish = time.monotonic() + ANSWER_TIMEOUT
        for loop in loops:
            loop.period = math.inf
        everything = loops + ([mixed] if mixed is not None else [])
        for loop in everything:
            loop.period = math.inf
            loop.next_call = math.inf
        while any(loop.pending is not None for loop in everything) \
                and time.monotonic() < finish:
            executor.spin_once(timeout_sec=0.05)
            for loop in everything:
                loop.step(time.monotonic())
        # The publisher runs until told to stop: the traffic lasts as long as the calls.
        publisher_process.send_signal(signal.SIGINT)
        report = json.loads(publisher_process.communicate(timeout=30)[0].strip().splitlines()[-1])
        calls = [c for loop in loops for c in loop.latencies]
        failures = [f for loop in everything for f in loop.failures]
        mixed_calls = [] if mixed is None else mixed.latencies
        unanswered = sum(1 for _, m in failures if m.startswith("no answer"))
        rows = minute_table(samples, calls, outputs, args.warmup, start)
        publishing_until = (math.inf if args.publisher_seconds is None
                            else publisher_started + args.publisher_seconds)
        while_publishing = [c for c in calls if c[0] < publishing_until]
        after = [rss for t, rss in samples if t - start >= args.warmup]
        results = {
            "duration_s": args.duration, "rate_hz": args.rate, "clients": args.clients,
            "period_s": args.period, "warmup_s": args.warmup,
            "published": report["published"],
            "published_per_s": report["published"] / report["seconds"],
            "ee_pose_received": len(outputs),
            "calls": len(calls), "failures": failures[:20], "n_failures": len(failures),
            "unanswered": unanswered,
            "latency_ms": {"all": percentiles([ms for _, _, ms in calls]),
                           **{name: percentiles([ms for _, s, ms in calls if s == name])
                              for name in SERVICES}},
            "latency_ms_while_publishing": {
                "all": percentiles([ms for _, _, ms in while_publishing]),
                **{name: percentiles([ms for _, s, ms in while_publishing if s == name])
                   for name in SERVICES}},
            "rss_start_mb": samples[0][1], "rss_warm_mb": after[0] if after else None,
            "rss_end_mb": samples[-1][1],
            "rss_growth_mb": (max(after) - after[0]) if after else None,
            "rss_spread_after_warmup_mb": (max(after) - min(after)) if after else None,
            "rss_slope_mb_per_10min": rss_slope(samples, args.warmup, start),
            "mixed": args.mixed,
            "mixed_latency_ms": {kind: percentiles([ms for _, k, ms in mixed_calls if k == kind])
                                 for kind in MixedLoop.KINDS} if mixed is not None else {},
            "minutes": rows,
        }
    finally:
        if publisher_process is not None and publisher_process.poll() is None:
            stop(publisher_process)
        code, seconds = stop(node_process)
        executor.shutdown(timeout_sec=1.0)
        client_node.destroy_node()
        rclpy.try_shutdown()
        log.close()
    with open(log_path) as f:
        node_log = f.read()
    bad_lines = [line for line in node_log.splitlines()
                 if "Traceback" in line or "[ERROR]" in line or "internal error" in line]
    results.update({"node_exit_code": code, "node_stop_s": seconds, "node_log": log_path,
                    "node_log_problems": bad_lines[:20]})
    return results


def verdict(results, rss_limit, slope_limit=math.inf):
    """Return the list of failed criteria (empty: all passed)."""
    failed = []
    slope = results["rss_slope_mb_per_10min"]
    if slope is not None and slope > slope_limit:
        failed.append(f"RSS grew {slope:.2f} MB per 10 min after warm-up "
                      f"(limit {slope_limit} MB)")
    if results["unanswered"]:
        failed.append(f"{results['unanswered']} calls not answered")
    if results["n_failures"]:
        failed.append(f"{results['n_failures']} calls failed: {results['failures'][:3]}")
    if results["rss_spread_after_warmup_mb"] is None:
        failed.append("no RSS sample after warm-up")
    elif results["rss_spread_after_warmup_mb"] > rss_limit:
        failed.append(f"RSS moved {results['rss_spread_after_warmup_mb']:.2f} MB after "
                      f"warm-up (limit {rss_limit} MB)")
    if results["node_log_problems"]:
        failed.append(f"node log: {results['node_log_problems'][:3]}")
    if results["node_exit_code"] != 0:
        failed.append(f"node exit code {results['node_exit_code']} on SIGINT")
    return failed


def main(argv=None):
    """Run the publisher (hidden --publisher) or the whole measurement; return the exit code."""
    args = parse_args(argv)
    if args.publisher:
        run_publisher(args)
        return 0
    results = run(args)
    print()
    print_table(results["minutes"])
    print(f"\njoint_states published: {results['published']} "
          f"({results['published_per_s']:.0f}/s); ee_pose received: "
          f"{results['ee_pose_received']}")
    tables = [("all calls", results["latency_ms"])]
    if args.publisher_seconds is not None:
        tables.append(("while joint_states were published", results[
            "latency_ms_while_publishing"]))
    for title, table in tables:
        print(f"{title}:\n{'service':>30} {'calls':>6} {'p50 ms':>8} {'p99 ms':>8} "
              f"{'max ms':>8}")
        for name, p in table.items():
            if p["n"]:
                print(f"{name:>30} {p['n']:>6} {p['p50']:8.2f} {p['p99']:8.2f} "
                      f"{p['max']:8.2f}")
    if results["mixed_latency_ms"]:
        print(f"mixed load:\n{'call':>30} {'calls':>6} {'p50 ms':>8} {'p99 ms':>8} "
              f"{'max ms':>8}")
        for name, p in results["mixed_latency_ms"].items():
            if p["n"]:
                print(f"{name:>30} {p['n']:>6} {p['p50']:8.2f} {p['p99']:8.2f} "
                      f"{p['max']:8.2f}")
    slope = results["rss_slope_mb_per_10min"]
    print(f"RSS: start {results['rss_start_mb']:.1f} MB, after warm-up "
          f"{results['rss_warm_mb']:.1f} MB, end {results['rss_end_mb']:.1f} MB, spread after "
          f"warm-up {results['rss_spread_after_warmup_mb']:.2f} MB, slope "
          f"{'-' if slope is None else f'{slope:.2f}'} MB per 10 min")
    print(f"node stopped on SIGINT in {results['node_stop_s']:.2f} s, exit code "
          f"{results['node_exit_code']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    failed = verdict(results, args.rss_limit, args.slope_limit)
    print("soak: PASS" if not failed else "soak: FAIL\n  " + "\n  ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
