#!/usr/bin/env python3
"""The manip_dynamics demo: the node on the PUMA 560, driven along a trajectory.

Starts the installed node as its own process (as ``ros2 run`` would) with
config/puma560.yaml, which names the shipped URDF, drives the arm with a joint
trajectory on ``joint_states``, calls each service through
:class:`manip_dynamics.client.ManipDynamicsClient`, prints a readable account and
writes PNG plots of the torques and the manipulability along the trajectory. Run
it with ``make demo``; it ends by itself.

Everything here is an ordinary ROS client of the node: topics and services.
"""

import argparse
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped
from manip_dynamics_interfaces.msg import Jacobian
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from manip_dynamics.client import (ManipDynamicsClient, ManipDynamicsError,
                                   send_until_answered)
from manip_dynamics.rotations import quaternion_from_matrix

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, "manip_dynamics", "config")
NAMESPACE = "/demo"
JOINTS = [f"joint{i}" for i in range(1, 7)]
# From the PUMA's "ready" pose (wrist singular: q5 = 0) to a working pose, and on to the
# toolbox's nominal pose qn (q3 = -π, the same angle as π but inside the joint's range).
WAYPOINTS = np.array([
    [0.0, math.pi / 2, -math.pi / 2, 0.0, 0.0, 0.0],
    [0.3, math.pi / 4, -math.pi / 4, 0.2, math.pi / 4, math.pi / 2],
    [0.0, math.pi / 4, -math.pi, 0.0, math.pi / 4, 0.0],
])
SEGMENT_TIME = 2.5   # s per segment
RATE = 100.0         # Hz of joint_states


def trajectory():
    """Return (t, q, qd, qdd) of quintic segments through WAYPOINTS (rest at each)."""
    times, positions, velocities, accelerations = [], [], [], []
    steps = int(SEGMENT_TIME * RATE)
    for k in range(len(WAYPOINTS) - 1):
        start, goal = WAYPOINTS[k], WAYPOINTS[k + 1]
        for i in range(steps):
            s = i / steps
            shape = 10 * s**3 - 15 * s**4 + 6 * s**5
            rate = (30 * s**2 - 60 * s**3 + 30 * s**4) / SEGMENT_TIME
            accel = (60 * s - 180 * s**2 + 120 * s**3) / SEGMENT_TIME**2
            times.append(k * SEGMENT_TIME + i / RATE)
            positions.append(start + shape * (goal - start))
            velocities.append(rate * (goal - start))
            accelerations.append(accel * (goal - start))
    return (np.array(times), np.array(positions), np.array(velocities),
            np.array(accelerations))


class Client:
    """A plain rclpy client of the node, spinning without added delay."""

    def __init__(self):
        """Create the node, publishers and subscriptions."""
        self.node = rclpy.create_node("manip_dynamics_demo", namespace=NAMESPACE)
        self.joint_states = self.node.create_publisher(JointState, "joint_states", 10)
        self.received = {}
        for topic, kind in (("ee_pose", PoseStamped), ("ee_twist", TwistStamped),
                            ("jacobian", Jacobian), ("gravity_torques", JointState)):
            self.received[topic] = []
            self.node.create_subscription(kind, f"manip_dynamics/{topic}",
                                          self.received[topic].append, 100)
        # The services, numpy in and out; it spins self.node while it waits.
        self.arm = ManipDynamicsClient(self.node, joint_names=JOINTS, timeout=5.0)

    def spin_until(self, done, timeout):
        """Spin until ``done()`` is true or ``timeout`` s pass; return ``done()``."""
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.001)
        return done()

    def call(self, srv_type, name, request, timeout=5.0):
        """Call service ``name`` with a new client; return the response.

        A server's first answer to a client it discovered a moment ago can be lost in DDS,
        so the request is sent again at growing intervals until one is answered
        (send_until_answered, as ManipDynamicsClient does; the services used here answer a
        repeat the same way).
        """
        client = self.node.create_client(srv_type, f"manip_dynamics/{name}")
        try:
            if not self.spin_until(client.service_is_ready, 10.0):
                raise RuntimeError(f"service {name} did not appear")

            def wait_any(futures, until):
                self.spin_until(lambda: any(f.done() for f in futures),
                                max(0.0, until - time.monotonic()))
                return next((f for f in futures if f.done()), None)
            done = send_until_answered(client, request, wait_any, time.monotonic() + timeout)
            if done is None:
                raise RuntimeError(f"service {name} did not answer within {timeout} s")
            return done.result()
        finally:
            self.node.destroy_client(client)


def joint_state(q, qd=None, stamp=None):
    """Return a JointState of the PUMA's joints at ``q`` (and ``qd``), stamped ``stamp``."""
    msg = JointState()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.name = list(JOINTS)
    msg.position = [float(v) for v in q]
    msg.velocity = [] if qd is None else [float(v) for v in qd]
    return msg


def fmt(values, width=9, digits=4):
    """Return ``values`` as one line of fixed-width numbers."""
    return " ".join(f"{v:{width}.{digits}f}" for v in values)


def print_matrix(title, rows, labels):
    """Print ``rows`` under ``title``, each row after its label."""
    print(f"  {title}")
    for label, row in zip(labels, rows):
        print(f"    {label:>3} {fmt(row)}")


def account(client, q, qd, qdd):
    """Print what the node says at one state of the trajectory."""
    print("\n== At q =", fmt(q, 7, 3), "rad")
    base = client.arm.compute_jacobian(q)
    p, o = base.pose[:3, 3], quaternion_from_matrix(base.pose[:3, :3])
    print(f"  tool0 in base_link: position [{p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}] m, "
          f"quaternion [{o[0]:.4f}, {o[1]:.4f}, {o[2]:.4f}, {o[3]:.4f}]")
    J = base.J
    print_matrix("Jacobian, base axes (rows dx dy dz δx δy δz, columns joint1..6):", J,
                 ["dx", "dy", "dz", "δx", "δy", "δz"])
    print(f"  manipulability {base.manipulability:.5f}, condition number "
          f"{base.condition_number:.2f}")
    tool = client.arm.compute_jacobian(q, axes="tool0")
    print_matrix("Jacobian, tool axes (the notes' T6 Jacobian):", tool.J,
                 ["dx", "dy", "dz", "δx", "δy", "δz"])
    twist = J @ qd
    print(f"  twist of tool0 (base axes) for q̇ = [{fmt(qd, 6, 3)}]: v = [{fmt(twist[:3])}] m/s,"
          f" ω = [{fmt(twist[3:])}] rad/s")

    # The tool pushes down on the table with 20 N (force along base -z).
    tau = client.arm.inverse_dynamics(q, qd, qdd, tip_wrench=[0.0, 0.0, -20.0, 0.0, 0.0, 0.0])
    print("  joint torques [N·m] (tool pushing down with 20 N):")
    print(f"    {'':>10} " + " ".join(f"{name:>9}" for name in tau.joint_names))
    for label, values in (("inertial", tau.inertial), ("velocity", tau.velocity),
                          ("gravity", tau.gravity), ("external", tau.external),
                          ("total", tau.efforts)):
        print(f"    {label:>10} {fmt(values)}")


def camera_to_tool(client):
    """Print the notes' camera-on-link-5 example, by frame names on the shipped robot."""
    q = [0.0, math.pi / 4, -math.pi / 4, 0.0, math.pi / 4, math.pi / 2]
    # The notes' correction seen by the camera, in cm there, in m here.
    seen = client.arm.transform_differential_motion(
        [-0.01, 0.01, 0.0, 0.0, 0.0, 0.1], source_frame="camera_link", target_frame="tool0",
        q=q)
    m = seen.motion
    print("\n== Camera (fixed to link 5) -> tool frame, the notes' example, at q6 = π/2")
    print("  seen by the camera: d = [-0.0100, 0.0100, 0.0000] m, δ = [0, 0, 0.1] rad")
    print(f"  in tool0 axes:      d = [{m[0]:.4f}, {m[1]:.4f}, {m[2]:.4f}] m, "
          f"δ = [{m[3]:.4f}, {m[4]:.4f}, {m[5]:.4f}] rad")
    print("  (by hand: d = (-0.012, 0, 0.010), δ = (0, 0.1, 0); the notes print -0.2 cm for "
          "dx, an arithmetic slip)")
    print_matrix("Δ in tool0 (ᵀΔ = T⁻¹ΔT):", seen.delta_target, ["", "", "", ""])


def joint_rates(client):
    """Print the joint rates the node gives for 5 cm/s of the tool along base x."""
    q = [0.3, math.pi / 4, -math.pi / 4, 0.2, math.pi / 4, math.pi / 2]
    rates = client.arm.twist_to_joint_velocities([0.05, 0.0, 0.0, 0.0, 0.0, 0.0],  # 5 cm/s, x
                                                 q=q, damping=0.01)
    print("\n== Joint rates for 5 cm/s along base x (damped least squares, λ = 0.01)")
    print(f"  q̇ = [{fmt(rates.velocities)}] rad/s, manipulability "
          f"{rates.manipulability:.5f}, near singular: {rates.near_singular}")


def drive(client, out_dir):
    """Publish the trajectory and record the node's outputs; return (samples, torques)."""
    t, q, qd, qdd = trajectory()
    for received in client.received.values():
        received.clear()
    start = client.node.get_clock().now()
    sent = 0
    begin = time.monotonic()
    for k in range(len(t)):
        stamp = (start + rclpy.duration.Duration(seconds=float(t[k]))).to_msg()
        client.joint_states.publish(joint_state(q[k], qd[k], stamp))
        sent += 1
        target = begin + (k + 1) / RATE
        while time.monotonic() < target:
            rclpy.spin_once(client.node, timeout_sec=max(0.0, target - time.monotonic()))
    client.spin_until(lambda: len(client.received["jacobian"]) >= sent, 2.0)
    got = len(client.received["jacobian"])
    print(f"\n== Trajectory: {sent} joint_states at {RATE:.0f} Hz, {got} Jacobians back")

    # Inverse dynamics at every 10th sample through the service.
    samples = range(0, len(t), 10)
    split = {name: [] for name in ("inertial", "velocity", "gravity", "total")}
    for k in samples:
        tau = client.arm.inverse_dynamics(q[k], qd[k], qdd[k])
        split["inertial"].append(tau.inertial)
        split["velocity"].append(tau.velocity)
        split["gravity"].append(tau.gravity)
        split["total"].append(tau.efforts)
    plot(t, np.array(list(samples)), {k: np.array(v) for k, v in split.items()},
         client.received["jacobian"], start, out_dir)


def plot(t, samples, split, jacobians, start, out_dir):
    """Write the PNG plots of the recorded trajectory to ``out_dir``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(out_dir, exist_ok=True)
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for j, ax in enumerate(axes.flat):
        for name, style in (("total", "k-"), ("inertial", "C0--"), ("velocity", "C1--"),
                            ("gravity", "C2--")):
            ax.plot(t[samples], split[name][:, j], style, label=name, linewidth=1.2)
        ax.set_title(JOINTS[j])
        ax.set_ylabel("N·m")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("PUMA 560 joint torques along the trajectory (inverse_dynamics service)")
    fig.tight_layout()
    torque_png = os.path.join(out_dir, "torques.png")
    fig.savefig(torque_png, dpi=110)
    plt.close(fig)

    start_ns = start.nanoseconds
    times = [(m.header.stamp.sec * 1e9 + m.header.stamp.nanosec - start_ns) * 1e-9
             for m in jacobians]
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(times, [m.manipulability for m in jacobians], "C3-")
    ax.set_xlabel("t [s] (stamp of the joint_states)")
    ax.set_ylabel("sqrt(det(J Jᵀ))")
    ax.set_title("Manipulability of tool0 along the trajectory (~/jacobian): 0 at the "
                 "wrist-singular ready pose (q5 = 0),\nnear 0 again where the elbow passes the "
                 "stretched-arm singularity", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    manip_png = os.path.join(out_dir, "manipulability.png")
    fig.savefig(manip_png, dpi=110)
    plt.close(fig)
    print(f"  plots: {torque_png}, {manip_png}")


def puma_limits():
    """Return the PUMA's joint limits as its URDF gives them (trajectory.JointLimits)."""
    from manip_dynamics.model import Model
    from manip_dynamics.trajectory import joint_limits

    with open(os.path.join(CONFIG, "puma560.urdf")) as f:
        return joint_limits(Model.from_urdf(f.read(), tip_link="tool0"))


def plot_limit_ratios(runs, joint_names, path):
    """Plot |τ|/limit and |q̇|/limit per joint against time, one row per run; save ``path``.

    ``runs``: (title, times (N,), efforts (N, n), velocities (N, n)) each.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    limits = puma_limits()
    figure, axes = plt.subplots(len(runs), 2, figsize=(13, 3.5 * len(runs)), sharey=True)
    for row, (title, times, efforts, velocities) in zip(axes, runs):
        for ax, values, limit, what in ((row[0], efforts, limits.effort, "|τ| / effort limit"),
                                        (row[1], velocities, limits.velocity,
                                         "|q̇| / velocity limit")):
            ratio = np.abs(values) / limit
            for j, name in enumerate(joint_names):
                ax.plot(times, ratio[:, j], label=name)
            ax.axhline(1.0, color="k", linestyle="--", linewidth=1)
            ax.set_title(title, fontsize=10)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(what)
            ax.legend(ncol=3, fontsize=7)
    figure.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)
    print(f"  plot: {path}")


def trajectory_check(client, out_dir):
    """Check the trajectory played too fast, then at the reported time scale; plot |τ|/limit.

    Returns the check of the run at the time scale (for :func:`retime`).
    """
    t, q, qd, qdd = trajectory()
    fast = 6.0  # the demo's move, six times faster
    runs = []
    print(f"\n== check_trajectory: the move in {t[-1] / fast:.2f} s instead of {t[-1]:.2f} s")
    scale = fast
    for label in ("too fast", "at the time scale"):
        result = client.arm.check_trajectory(t / scale, q, qd * scale, qdd * scale ** 2,
                                             timeout=30.0)
        runs.append((label, result))
        print(f"  {label}: {len(result.times)} points in {result.times[-1]:.2f} s, within "
              f"limits: {result.within_limits}, time scale {result.time_scale:.4g}")
        print(f"    peak |τ|/limit {fmt(result.peak_effort_ratio, 6, 2)}, peak |q̇|/limit "
              f"{fmt(result.peak_velocity_ratio, 6, 2)}")
        if result.violation:
            print(f"    first violation: {result.violation.split('; ')[0]}")
        scale = fast / result.time_scale  # replay k times slower than this run
    plot_limit_ratios([(f"{label}: {r.times[-1]:.2f} s, time scale {r.time_scale:.3g}",
                        r.times, r.efforts, r.velocities) for label, r in runs],
                      runs[0][1].joint_names, os.path.join(out_dir, "trajectory_check.png"))
    return runs[-1][1]


def retime(client, out_dir, slow):
    """Retime the demo's move as fast as its limits allow, beside ``slow``: the time scale's."""
    t, q, _, _ = trajectory()
    # The same path: the move's waypoints every 0.1 s, parametrized by their times.
    every = slice(None, None, 10)
    timed = client.arm.retime_trajectory(q[every], times=t[every], timeout=30.0)
    print("\n== retime_trajectory: the move's path as fast as its limits allow")
    print(f"  uniform time scale (check_trajectory): {slow.times[-1]:.2f} s, within limits: "
          f"{slow.within_limits}")
    print(f"  retimed: {timed.duration:.2f} s ({len(timed.times)} points), peak |τ|/limit "
          f"{fmt(timed.peak_effort_ratio, 6, 3)}, peak |q̇|/limit "
          f"{fmt(timed.peak_velocity_ratio, 6, 3)}")
    bound = sorted({b for b in timed.binding if b})
    print(f"  limits that bind somewhere: {', '.join(bound) or 'none'}")
    check = client.arm.check_trajectory(timed.times, timed.positions, timed.velocities,
                                        timed.accelerations, timeout=30.0)
    print(f"  the retimed trajectory checked: within limits {check.within_limits}")
    plot_limit_ratios([(f"uniform time scale: {slow.times[-1]:.2f} s", slow.times,
                        slow.efforts, slow.velocities),
                       (f"retimed: {timed.duration:.2f} s", timed.times, timed.efforts,
                        timed.velocities)],
                      slow.joint_names, os.path.join(out_dir, "retime.png"))


def ellipsoids(client, out_dir, samples=10):
    """Read ~/markers at points along the trajectory; draw the velocity ellipsoids' shadows."""
    from visualization_msgs.msg import MarkerArray

    received = []
    client.node.create_subscription(MarkerArray, "manip_dynamics/markers", received.append, 10)
    t, q, _, _ = trajectory()
    picked = []  # (tip position (3,), ellipsoid matrix A = R diag(a²) Rᵀ) per sample
    for k, i in enumerate(np.linspace(0, len(t) - 1, samples).astype(int)):
        stamp = Time(sec=1000 + k)

        def arrived():
            return any(m.markers[0].header.stamp.sec == stamp.sec for m in received)
        deadline = time.monotonic() + 10.0
        while not arrived() and time.monotonic() < deadline:
            client.joint_states.publish(joint_state(q[i], stamp=stamp))
            client.spin_until(arrived, 0.05)
        if not arrived():
            raise RuntimeError("no ~/markers from the node")
        marker = next(m for m in received if m.markers[0].header.stamp.sec == stamp.sec)
        sphere = marker.markers[0]  # ns velocity_ellipsoid
        o, p, d = sphere.pose.orientation, sphere.pose.position, sphere.scale
        R = _rotation(o.x, o.y, o.z, o.w)
        semi = np.array([d.x, d.y, d.z]) / 2.0  # SPHERE scale is the diameter per axis
        picked.append((np.array([p.x, p.y, p.z]), R @ np.diag(semi ** 2) @ R.T))
    print(f"\n== ~/markers: the velocity ellipsoid at {samples} points of the trajectory")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    figure, axes = plt.subplots(1, 2, figsize=(11, 5.5))
    angle = np.linspace(0.0, 2.0 * np.pi, 100)
    circle = np.stack([np.cos(angle), np.sin(angle)])
    path = np.array([c for c, _ in picked])
    for ax, (a, b), title in zip(axes, ((0, 1), (0, 2)), ("top view (x-y)", "side view (x-z)")):
        ax.plot(path[:, a], path[:, b], "k.-", linewidth=0.8, label="tip path")
        for centre, A in picked:
            # The shadow of {x : xᵀ A⁻¹ x <= 1} on a coordinate plane is the ellipse of the
            # 2x2 block of A: its points are centre + L c, A_block = L Lᵀ, |c| = 1.
            L = np.linalg.cholesky(A[np.ix_([a, b], [a, b])] + 1e-12 * np.eye(2))
            shape = centre[[a, b], None] + L @ circle
            ax.fill(shape[0], shape[1], alpha=0.25, color="tab:blue")
            ax.plot(shape[0], shape[1], color="tab:blue", linewidth=0.8)
        ax.set_aspect("equal")
        ax.set_xlabel("xyz"[a] + " [m]")
        ax.set_ylabel("xyz"[b] + " [m]")
        ax.set_title(f"velocity ellipsoids along the tip path, {title}", fontsize=10)
        ax.legend(fontsize=8)
    figure.tight_layout()
    os.makedirs(out_dir, exist_ok=True)
    out = os.path.join(out_dir, "ellipsoids.png")
    figure.savefig(out, dpi=100)
    plt.close(figure)
    speeds = [float(np.sqrt(np.linalg.eigvalsh(A).max())) for _, A in picked]
    print(f"  largest semi-axis along the path [m/s]: {fmt(speeds, 6, 3)}")
    print(f"  plot: {out}")


def _rotation(x, y, z, w):
    """Return the rotation matrix of a unit quaternion (x, y, z, w)."""
    from manip_dynamics.rotations import matrix_from_quaternion
    return matrix_from_quaternion([x, y, z, w])


def payload_and_contact(client, out_dir):
    """Gravity torques with and without a payload on tool0; a contact episode, plotted.

    The episode is simulated physics (Pinocchio's forward dynamics of the same URDF, from
    manip_dynamics/tests/simulation.py: a tracking controller, a known push on the tool for
    0.4 s), replayed to the node as joint_states with 1 kHz stamps (position, velocity and the
    actuators' effort); the node's ~/external_torques are plotted against the simulator's
    true Jᵀ F and ~/contact is printed as it switches.
    """
    from manip_dynamics_interfaces.srv import SetPayload
    from rcl_interfaces.srv import SetParametersAtomically
    from rclpy.parameter import Parameter
    from std_msgs.msg import Bool

    sys.path.insert(0, os.path.join(ROOT, "manip_dynamics", "tests"))
    sys.path.insert(0, os.path.join(ROOT, "manip_dynamics"))
    from manip_dynamics.model import Model
    from simulation import ArmSimulation, sine_trajectory

    q = WAYPOINTS[1]

    def gravity():
        return client.arm.inverse_dynamics(q, np.zeros(6)).gravity

    def set_payload(mass, com=(0.0, 0.0, 0.0), moments=(0.0, 0.0, 0.0), frame="tool0"):
        request = SetPayload.Request(frame=frame)
        request.inertia.m = float(mass)
        request.inertia.com.x, request.inertia.com.y, request.inertia.com.z = map(float, com)
        request.inertia.ixx, request.inertia.iyy, request.inertia.izz = map(float, moments)
        return client.call(SetPayload, "set_payload", request)

    print("\n== Payload: gravity torques g(q) [N·m] at q = "
          f"[{fmt(q, 6, 3)}] (inverse_dynamics)")
    bare = gravity()
    response = set_payload(2.0, (0.0, 0.0, 0.1), (4e-3, 4e-3, 2e-3))
    assert response.success, response.message
    loaded = gravity()
    print(f"  without payload      [{fmt(bare)}]")
    print(f"  with 2 kg on tool0   [{fmt(loaded)}]   ({response.message})")
    print(f"  the payload's part   [{fmt(loaded - bare)}]")
    refused = set_payload(-1.0)
    print(f"  set_payload m = -1: refused, \"{refused.message}\"; kept: "
          f"{np.array_equal(gravity(), loaded)}")
    assert set_payload(0.0).success  # removed again

    with open(os.path.join(CONFIG, "puma560.urdf")) as f:
        xml = f.read()
    model = Model.from_urdf(xml, tip_link="tool0")
    rotor = np.array([0.7840, 2.3248, 0.5769, 0.1908, 0.1707, 0.1941])  # puma560.yaml
    sim = ArmSimulation(xml, model, armature=rotor)
    push = (0.4, 0.8, [30.0, 0.0, -40.0, 0.0, 0.0, 0.0])  # environment on tool0, base axes
    run = sim.run(1.2, q0=q, trajectory=sine_trajectory(q, 0.1, 0.5), wrench=[push])
    threshold = 5.0
    request = SetParametersAtomically.Request(parameters=[
        Parameter("contact_threshold", value=[threshold]).to_parameter_msg()])
    result = client.call(SetParametersAtomically, "set_parameters_atomically", request,
                         timeout=60.0).result
    assert result.successful, result.reason

    torques, switches, sent = {}, [], [-1]
    client.node.create_subscription(
        JointState, "manip_dynamics/external_torques",
        lambda m: torques.__setitem__(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                                      list(m.effort)), 100)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    client.node.create_subscription(Bool, "manip_dynamics/contact",
                                    lambda m: switches.append((sent[0], m.data)), latched)

    def message(k, stamp):
        msg = joint_state(run.q[k], run.qd[k])
        msg.effort = run.tau[k].tolist()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
        return msg

    start = client.node.get_clock().now().nanoseconds
    ready = start - 10**9  # one sample 1 s early until the node answers (discovery)
    if not client.spin_until(lambda: client.joint_states.publish(message(0, ready)) or
                             ready in torques, 30.0):
        raise RuntimeError("no ~/external_torques from the node")
    stamps = start + np.round(run.t * 1e9).astype(np.int64)
    for k, stamp in enumerate(stamps.tolist()):  # lockstep: the next once it has answered
        sent[0] = k
        client.joint_states.publish(message(k, stamp))
        client.spin_until(lambda: stamp in torques, 0.2)
    client.spin_until(lambda: False, 0.2)
    found = [k for k, stamp in enumerate(stamps.tolist()) if stamp in torques]
    estimate = np.array([torques[stamps[k]] for k in found])
    truth = run.tau_ext[found]
    on = (run.t[found] >= push[0] + 0.1) & (run.t[found] < push[1])
    error = np.abs(estimate[on] - truth[on]).max() / np.abs(truth).max()
    print(f"\n== Contact: the environment pushes tool0 with F = {push[2][:3]} N from "
          f"t = {push[0]} to {push[1]} s")
    print(f"  {len(run.t)} joint_states with 1 kHz stamps (simulated physics), "
          f"{len(found)} ~/external_torques back; 0.1 s after the push starts the estimate "
          f"is within {error:.1%} of the true Jᵀ F (peak)")
    for i, (k, state) in enumerate(switches):
        when = "as detection started" if i == 0 else f"at t = {run.t[k]:.3f} s"
        print(f"  ~/contact -> {str(state).lower():5} {when} (threshold {threshold} N·m)")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(out_dir, exist_ok=True)
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for j, ax in enumerate(axes.flat):
        ax.plot(run.t, run.tau_ext[:, j], "k-", label="true Jᵀ F (simulator)", linewidth=1.2)
        ax.plot(run.t[found], estimate[:, j], "C3--", label="~/external_torques",
                linewidth=1.2)
        ax.axvspan(push[0], push[1], color="C0", alpha=0.08)
        if np.abs(run.tau_ext[:, j]).max() < 1e-6:  # no torque on this joint: show it as 0
            ax.set_ylim(-1.0, 1.0)
        ax.set_title(JOINTS[j])
        ax.set_ylabel("N·m")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s] (stamp of the joint_states)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("PUMA 560: external joint torques estimated by the node (momentum "
                 "observer, K_O = 50/s) against the truth")
    fig.tight_layout()
    png = os.path.join(out_dir, "external_torques.png")
    fig.savefig(png, dpi=110)
    plt.close(fig)
    print(f"  plot: {png}")


def main():
    """Start the node, run the demo against it, stop it; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--executable", required=True, help="the installed manip_dynamics_node")
    parser.add_argument("--out", default=os.path.join(ROOT, "demo_output"),
                        help="folder for the PNG plots")
    args = parser.parse_args()

    node = subprocess.Popen(
        [args.executable, "--ros-args", "-r", f"__ns:={NAMESPACE}",
         "--params-file", os.path.join(CONFIG, "puma560.yaml")],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rclpy.init()
    try:
        client = Client()
        print("manip_dynamics demo: the node runs as its own process on the PUMA 560")
        try:  # the node reads the URDF named in puma560.yaml before it serves
            client.arm.compute_jacobian(np.zeros(6), timeout=90.0)
        except ManipDynamicsError as refusal:
            raise RuntimeError(f"the node has no robot: {refusal.message}") from None
        account(client, WAYPOINTS[1], np.array([0.2, -0.1, 0.3, 0.0, 0.5, -0.4]),
                np.array([1.0, 0.5, -0.5, 0.0, 0.0, 0.0]))
        camera_to_tool(client)
        joint_rates(client)
        drive(client, args.out)
        slow = trajectory_check(client, args.out)
        retime(client, args.out, slow)
        ellipsoids(client, args.out)
        payload_and_contact(client, args.out)
    finally:
        rclpy.try_shutdown()
        node.send_signal(signal.SIGINT)
        try:
            output, _ = node.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            node.kill()
            output, _ = node.communicate()
        print("\n== The node's log")
        print("\n".join("  " + line for line in output.strip().splitlines()))
        print(f"  node exit code {node.returncode}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
