#!/usr/bin/env python3
"""Node benchmark: manip_dynamics against the floor any rclpy node with its contract has.

The floor (scripts/bench_floor.py) publishes the same outputs pre-filled and
answers the same services with pre-filled replies. All targets run at once, each
in a namespace of its own (/floor, /node, /floor1: a floor that publishes one
message), so that their runs can alternate: every figure is measured in rounds,
floor, node, floor, ..., floor, and each target's runs are taken together
(latencies pooled; drops and CPU the median of the runs). The spread
of the floor's runs shows the drift of the machine; alternating keeps it out of
the ratios. Only the target under test is fed: the others wait, idle.

Measured, for a 7-joint arm (the Panda from example-robot-data):
  3. joint_states from another process at 250, 500 and 1000 Hz (--duration s per
     run, --rounds runs of the node per rate): messages in and out (drops), latency
     publish -> receipt of ~/jacobian (p50, p99), CPU of the target's process;
  4. the round trip of each service (p50, p99; calls in blocks alternating floor
     and node), and requests per second with 8 concurrent clients; the client spins
     spin_once(timeout_sec=0) until the future is done, adding no delay of its own;
  5. only ~/jacobian subscribed: node CPU against the floor that publishes one
     message; and under overload (joint_states as fast as one publisher can go)
     the latency at the start and at the end of the run (no growing backlog).

Everything runs on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), bounded
in count and time.

    bench_node.py [--duration 5] [--rounds 3] [--rates 250 500 1000] [--node EXECUTABLE]
    bench_node.py --publish RATE --duration S --topic T   (the joint_states publisher)
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from manip_dynamics_interfaces.msg import Jacobian
from manip_dynamics_interfaces.srv import (ComputeJacobian, InverseDynamics,
                                           TransformDifferentialMotion, TwistToJointVelocities)
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "manip_dynamics", "tests"))
sys.path.insert(0, os.path.join(ROOT, "manip_dynamics"))
NODE = os.path.join(ROOT, "install", "manip_dynamics", "lib", "manip_dynamics",
                    "manip_dynamics_node")
ARM = "panda"
CLOCK_TICK = os.sysconf("SC_CLK_TCK")
OUTPUTS = {"jacobian": Jacobian, "jacobian_tool": Jacobian, "ee_pose": PoseStamped,
           "ee_twist": TwistStamped, "ee_twist_tool": TwistStamped,
           "gravity_torques": JointState}


def arm():
    """Return (xml, model) of the benchmark arm."""
    from chains import load_arm  # the tests' loader of example-robot-data arms
    return load_arm(ARM)


# ------------------------------------------------------------- the publisher


def publish(rate, duration, names, topic):
    """Publish joint_states (stamp = send time) at ``rate`` Hz (0 = flat out) for ``duration`` s."""
    rclpy.init()
    node = rclpy.create_node("bench_joint_states")
    publisher = node.create_publisher(JointState, topic, 10)
    deadline = time.monotonic() + 10.0
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.5)  # let discovery settle both ways
    msg = JointState(name=list(names))
    n = len(names)
    sent, start = 0, time.monotonic()
    end = start + duration
    period = 1.0 / rate if rate else 0.0
    while True:
        now = time.monotonic()
        if now >= end:
            break
        phase = now - start
        msg.position = [0.3 * math.sin(phase + 0.5 * i) for i in range(n)]
        msg.velocity = [0.3 * math.cos(phase + 0.5 * i) for i in range(n)]
        stamp = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        publisher.publish(msg)
        sent += 1
        if period:
            target = start + sent * period
            pause = target - time.monotonic()
            if pause > 0:
                time.sleep(pause)
    print(json.dumps({"sent": sent, "seconds": time.monotonic() - start}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


# --------------------------------------------------------------- the targets


class Target:
    """A node under test (the real node or a floor) in a process and namespace of its own."""

    def __init__(self, kind, namespace, xml, model, outputs=6, node_executable=NODE):
        """Start it; ``kind`` is "node" or "floor"; its names are under /``namespace``."""
        self.kind, self.namespace = kind, namespace
        remap = ["-r", f"__ns:=/{namespace}"]
        if kind == "node":
            params = tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False)
            indented = "\n".join("      " + line for line in xml.splitlines())
            params.write(f"/**:\n  ros__parameters:\n    base_link: {model.base_link}\n"
                         f"    tip_link: {model.tip_link}\n    robot_description: |\n"
                         f"{indented}\n")
            params.close()
            self.params = params.name
            command = [node_executable, "--ros-args", "--params-file", params.name] + remap
            if node_executable.endswith(".py"):
                command = [sys.executable] + command
        else:
            self.params = None
            command = [sys.executable, os.path.join(HERE, "bench_floor.py"), "--joints",
                       str(model.n), "--outputs", str(outputs), "--ros-args"] + remap
        self.process = subprocess.Popen(command, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True)

    def name(self, relative):
        """Return the absolute name of the target's topic or service ``relative``."""
        return f"/{self.namespace}/manip_dynamics/{relative}"

    def cpu_seconds(self):
        """Return the user + system CPU time used so far by the process [s]."""
        with open(f"/proc/{self.process.pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLOCK_TICK

    def stop(self):
        self.process.send_signal(2)
        try:
            output, _ = self.process.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            self.process.kill()
            output, _ = self.process.communicate()
        if self.params:
            os.unlink(self.params)
        if "Traceback" in output:
            print(f"  !! {self.kind} printed a traceback:\n{output}")
        if "node_costs:" in output:  # --node scripts/node_costs.py
            print("\n" + output[output.index("node_costs:"):])


class Driver:
    """The measuring client: feeds joint_states, receives the outputs, calls the services."""

    def __init__(self):
        """A node of its own in the default context."""
        self.node = rclpy.create_node("bench_driver")

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.005)

    def wait_ready(self, target, timeout=60.0):
        """Wait until ``target`` serves compute_jacobian (the node: its model is built)."""
        client = self.node.create_client(ComputeJacobian, target.name("compute_jacobian"))
        end = time.monotonic() + timeout
        while not client.service_is_ready() and time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.05)
        self.node.destroy_client(client)
        if time.monotonic() >= end:
            raise RuntimeError(f"{target.namespace} did not come up")


def percentile(values, p):
    return float(np.percentile(values, p)) if len(values) else float("nan")


def stream_run(target, driver, rate, duration, names, topics):
    """Feed ``target`` joint_states at ``rate`` for ``duration`` s; return the raw figures."""
    latencies, counts, subs = [], {t: 0 for t in topics}, []
    early, late = [], []
    t_start = [None]

    def on_jacobian(msg):
        now = time.time_ns()
        sent = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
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

    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    for topic in topics:
        callback = on_jacobian if topic == "jacobian" else counter(topic)
        subs.append(driver.node.create_subscription(OUTPUTS[topic], target.name(topic),
                                                    callback, qos))
    driver.spin_for(1.0)  # discovery of the driver's subscriptions
    publisher = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--publish",
                                  str(rate), "--duration", str(duration), "--names",
                                  ",".join(names), "--topic", f"/{target.namespace}/joint_states"],
                                 stdout=subprocess.PIPE, text=True)
    # The publisher waits for the target and 0.5 s more before it starts.
    while counts["jacobian"] == 0 and publisher.poll() is None:
        rclpy.spin_once(driver.node, timeout_sec=0.005)
    t_start[0] = time.monotonic()
    cpu0, wall0 = target.cpu_seconds(), time.monotonic()
    while publisher.poll() is None:
        rclpy.spin_once(driver.node, timeout_sec=0.005)
    cpu1, wall1 = target.cpu_seconds(), time.monotonic()
    driver.spin_for(0.5)  # drain
    sent = json.loads(publisher.stdout.read().strip().splitlines()[-1])["sent"]
    for sub in subs:
        driver.node.destroy_subscription(sub)
    return {"sent": sent, "received": counts["jacobian"], "latencies": latencies,
            "cpu": cpu1 - cpu0, "wall": wall1 - wall0, "early": early, "late": late}


def pooled(runs):
    """Return the figures of a target's runs taken together.

    Drops and CPU are the median over the runs (a hiccup of the machine in one run, seen
    here as a 0.3 s stall of any process, does not decide); latencies are pooled.
    """
    latencies = [x for r in runs for x in r["latencies"]]
    drops = [100.0 * (1.0 - r["received"] / r["sent"]) if r["sent"] else float("nan")
             for r in runs]
    cpu = [100.0 * r["cpu"] / r["wall"] for r in runs]
    return {
        "runs": len(runs), "sent": sum(r["sent"] for r in runs),
        "received": sum(r["received"] for r in runs),
        "drops_pct": float(np.median(drops)), "drops_runs": drops,
        "p50_ms": percentile(latencies, 50), "p99_ms": percentile(latencies, 99),
        "cpu_pct": float(np.median(cpu)), "cpu_runs": cpu,
        "early_p50_ms": percentile([x for r in runs for x in r["early"]], 50),
        "late_p50_ms": percentile([x for r in runs for x in r["late"]], 50),
    }


def alternate(floor, node, rounds):
    """Return the run order floor, node, floor, ..., floor: ``rounds`` runs of the node."""
    return [floor, node] * rounds + [floor]


def streams(driver, order, rate, duration, names, topics):
    """Run the targets in ``order`` at ``rate``; return {namespace: pooled figures}."""
    runs = {}
    for target in order:
        runs.setdefault(target.namespace, []).append(
            stream_run(target, driver, rate, duration, names, topics))
    return {namespace: pooled(r) for namespace, r in runs.items()}


def requests(model):
    """One valid request of each service type for the benchmark arm."""
    names = list(model.joint_names)
    state = JointState(name=names, position=[0.1 * (i + 1) for i in range(model.n)])
    tdm = TransformDifferentialMotion.Request(source_frame=model.base_link,
                                              target_frame=model.tip_link, joint_state=state)
    tdm.motion.linear.x, tdm.motion.angular.z = 0.01, 0.02
    cj = ComputeJacobian.Request(joint_state=state)
    tw = TwistToJointVelocities.Request(joint_state=state, damping=0.01)
    tw.twist.twist.linear.x = 0.05
    idyn = InverseDynamics.Request(positions=list(state.position), velocities=[0.2] * model.n,
                                   accelerations=[0.5] * model.n)
    return [(TransformDifferentialMotion, "transform_differential_motion", tdm),
            (ComputeJacobian, "compute_jacobian", cj),
            (TwistToJointVelocities, "twist_to_joint_velocities", tw),
            (InverseDynamics, "inverse_dynamics", idyn)]


def call_block(driver, client, request, calls, name):
    """Call ``calls`` times, one at a time; return the round trips [ms]."""
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        future = client.call_async(request)
        while not future.done():
            rclpy.spin_once(driver.node, timeout_sec=0)
        times.append((time.perf_counter() - t0) * 1e3)
        if not future.result().success:
            raise RuntimeError(f"{name}: {future.result().message}")
    return times


def services(driver, model, floor, node, calls=1000, block=20, warm_up=50,
             concurrent_seconds=2.0, rounds=2):
    """Return {namespace: ({service: (p50, p99) ms}, [requests/s of each concurrent run])}.

    Sequential calls of each service in blocks of ``block``, alternating floor and node,
    ``calls`` per target after ``warm_up``; then 8 concurrent clients (two per service
    type, each keeping one call in flight) for ``concurrent_seconds``, in the order
    floor, node, floor, ... (``rounds`` runs of the node).
    """
    figures = {floor.namespace: {}, node.namespace: {}}
    clients = {floor.namespace: [], node.namespace: []}
    for srv_type, name, request in requests(model):
        pair = []
        for target in (floor, node):
            client = driver.node.create_client(srv_type, target.name(name))
            while not client.service_is_ready():
                rclpy.spin_once(driver.node, timeout_sec=0.01)
            clients[target.namespace].append((client, request))
            call_block(driver, client, request, warm_up, name)
            pair.append((target, client))
        times = {floor.namespace: [], node.namespace: []}
        for _ in range(calls // block):
            for target, client in pair:
                times[target.namespace] += call_block(driver, client, request, block, name)
        for namespace, t in times.items():
            figures[namespace][name] = (percentile(t, 50), percentile(t, 99))
    rates = {floor.namespace: [], node.namespace: []}
    for target in alternate(floor, node, rounds):
        pool = clients[target.namespace] * 2
        futures = [client.call_async(request) for client, request in pool]
        done, end = 0, time.monotonic() + concurrent_seconds
        while time.monotonic() < end:
            rclpy.spin_once(driver.node, timeout_sec=0)
            for i, future in enumerate(futures):
                if future.done():
                    done += 1
                    client, request = pool[i]
                    futures[i] = client.call_async(request)
        while not all(f.done() for f in futures):
            rclpy.spin_once(driver.node, timeout_sec=0.01)
        rates[target.namespace].append(done / concurrent_seconds)
    for pairs in clients.values():
        for client, _ in pairs:
            driver.node.destroy_client(client)
    return {namespace: (figures[namespace], rates[namespace]) for namespace in figures}


def ratio(a, b):
    return a / b if b else float("inf")


def spread(values, digits=1):
    return ", ".join(f"{v:.{digits}f}" for v in values)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--publish", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--names", help=argparse.SUPPRESS)
    parser.add_argument("--topic", help=argparse.SUPPRESS)
    parser.add_argument("--duration", type=float, default=5.0, help="s per stream run")
    parser.add_argument("--rounds", type=int, default=3,
                        help="runs of the node per figure (the floor gets one more)")
    parser.add_argument("--rates", type=float, nargs="+", default=[250, 500, 1000])
    parser.add_argument("--node", default=NODE,
                        help="the node's executable (scripts/node_costs.py: with its costs)")
    args = parser.parse_args()
    if args.publish is not None:
        publish(args.publish, args.duration, args.names.split(","), args.topic)
        return 0

    xml, model = arm()
    rclpy.init()
    driver = Driver()
    names = list(model.joint_names) + ["panda_finger_joint1", "panda_finger_joint2"]
    print(f"Node benchmark: {ARM} ({model.n} joints); runs of {args.duration:.0f} s in the "
          f"order floor, node, floor, ... ({args.rounds} of the node, {args.rounds + 1} of "
          f"each floor); latencies pooled, drops and CPU the median of the runs\n", flush=True)
    floor = Target("floor", "floor", xml, model, outputs=6)
    node = Target("node", "node", xml, model, node_executable=args.node)
    floor1 = Target("floor", "floor1", xml, model, outputs=1)
    try:
        for target in (floor, node, floor1):
            driver.wait_ready(target)
        for target in (floor, node, floor1):  # warm-up, not measured: first matches, caches
            stream_run(target, driver, 250, 2.0, names, list(OUTPUTS))
        return report(driver, model, floor, node, floor1, names, args)
    finally:
        for target in (floor, node, floor1):
            target.stop()
        driver.node.destroy_node()
        rclpy.try_shutdown()


def report(driver, model, floor, node, floor1, names, args):
    """Run every case and print its table and the targets met or missed."""
    order = alternate(floor, node, args.rounds)
    print("3. joint_states streams, all six outputs subscribed", flush=True)
    print("| rate Hz | target | runs | sent | received | drops % median (per run) | p50 ms | "
          "p99 ms | CPU % median (per run) |")
    print("|---|---|---|---|---|---|---|---|---|")
    verdicts = []
    for rate in args.rates:
        r = streams(driver, order, rate, args.duration, names, list(OUTPUTS))
        for label in ("floor", "node"):
            x = r[label]
            print(f"| {rate:.0f} | {label} | {x['runs']} | {x['sent']} | {x['received']} | "
                  f"{x['drops_pct']:.2f} ({spread(x['drops_runs'], 2)}) | {x['p50_ms']:.3f} | "
                  f"{x['p99_ms']:.3f} | "
                  f"{x['cpu_pct']:.1f} ({spread(x['cpu_runs'])}) |", flush=True)
        f, n = r["floor"], r["node"]
        judged = rate <= 500
        verdict = (lambda ok: ("MET" if ok else "MISSED") if judged else "reported")
        verdicts.append(
            f"   {rate:.0f} Hz: drops {n['drops_pct']:.2f}% vs floor {f['drops_pct']:.2f}% "
            f"(+0.5 pp allowed) {verdict(n['drops_pct'] <= f['drops_pct'] + 0.5)}; "
            f"p50 ratio {ratio(n['p50_ms'], f['p50_ms']):.2f} (<= 1.3) "
            f"{verdict(n['p50_ms'] <= 1.3 * f['p50_ms'])}; CPU ratio "
            f"{ratio(n['cpu_pct'], f['cpu_pct']):.2f} (<= 1.5) "
            f"{verdict(n['cpu_pct'] <= 1.5 * f['cpu_pct'])}")
    print("\n   targets (node against the floor; drops and CPU: medians of the runs):")
    print("\n".join(verdicts))

    print("\n4. service round trips (ms): 1000 sequential calls per target after 50 warm-up, "
          "in blocks of 20 alternating floor and node", flush=True)
    result = services(driver, model, floor, node, rounds=args.rounds)
    print("| service | floor p50 | node p50 | ratio | floor p99 | node p99 | target |")
    print("|---|---|---|---|---|---|---|")
    for name in ("transform_differential_motion", "compute_jacobian",
                 "twist_to_joint_velocities", "inverse_dynamics"):
        f, n = result["floor"][0][name], result["node"][0][name]
        r = ratio(n[0], f[0])
        print(f"| {name} | {f[0]:.3f} | {n[0]:.3f} | {r:.2f} | {f[1]:.3f} | {n[1]:.3f} | "
              f"{'MET' if r <= 1.3 else 'MISSED'} (<= 1.3) |")
    for label in ("floor", "node"):
        rates = result[label][1]
        print(f"   8 concurrent clients, {label}: {np.mean(rates):.0f} requests/s "
              f"(runs {spread(rates)})")

    print("\n5. overload: joint_states as fast as one publisher goes, ~/jacobian only",
          flush=True)
    overload = streams(driver, alternate(floor, node, 1), 0, min(args.duration, 5.0), names,
                       ["jacobian"])
    for label in ("floor", "node"):
        x = overload[label]
        print(f"   {label}: sent {x['sent']} in {x['runs']} runs, received {x['received']}, "
              f"latency p50 first second {x['early_p50_ms']:.3f} ms, last half second "
              f"{x['late_p50_ms']:.3f} ms, p99 {x['p99_ms']:.3f} ms")

    print("\n5. only ~/jacobian subscribed, 500 Hz: node against the floor publishing one "
          "message", flush=True)
    lean = streams(driver, alternate(floor1, node, args.rounds), 500, args.duration, names,
                   ["jacobian"])
    f, n = lean["floor1"], lean["node"]
    print(f"   CPU median floor1 {f['cpu_pct']:.1f}% ({spread(f['cpu_runs'])}), node "
          f"{n['cpu_pct']:.1f}% ({spread(n['cpu_runs'])}): ratio "
          f"{ratio(n['cpu_pct'], f['cpu_pct']):.2f} (<= 1.3) "
          f"{'MET' if n['cpu_pct'] <= 1.3 * f['cpu_pct'] else 'MISSED'}; p50 latency floor1 "
          f"{f['p50_ms']:.3f} ms, node {n['p50_ms']:.3f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
