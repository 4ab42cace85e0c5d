#!/usr/bin/env python3
"""One long request to a manip_dynamics node, from a process of its own: JSON lines on stdout.

Used by tests/test_long_requests.py and scripts/bench_node.py. A process of its own, so that
building and serializing the request (about 2 s for 100 000 points) and reading the reply
take no time from the process that measures the node meanwhile.

    long_request.py --namespace /ns --service check_trajectory --points 100000 [--arm puma]

Prints ``{"ready": t}`` once the service has answered a small request of the same kind,
``{"sent": t}`` once the long request is written, then ``{"answered": t, "success": ...,
"message": ..., "points": N, "round_trip": s, "efforts": {index: effort}}`` (the
first, middle and last point's) (or ``{"unanswered": t}`` after
``--timeout`` s); ``t`` is time.monotonic() (CLOCK_MONOTONIC: comparable across processes).
check_trajectory: ``--points`` points 1 ms apart (positions, velocities, accelerations) of
a motion inside the joint limits; retime_trajectory: ``--points`` waypoints of that motion
(positions only), sampled at 10 ms.
"""

import argparse
import array
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))


def arm(name):
    """Return the Model of ``name``: "puma" (config/puma560.urdf, tool0) or an ARMS name."""
    from manip_dynamics.model import Model

    if name == "puma":
        from ros_helpers import config_text

        return Model.from_urdf(config_text("puma560.urdf"), tip_link="tool0")
    from chains import load_arm

    return load_arm(name)[1]


def motion(model, phase):
    """Return (q, q̇, q̈) (..., n) at ``phase``: c + 0.3 sin(phase), c the joints' mid-range."""
    lower, upper = np.asarray(model.lower, float), np.asarray(model.upper, float)
    centre = np.where(np.isfinite(lower) & np.isfinite(upper), 0.5 * (lower + upper), 0.0)
    return centre + 0.3 * np.sin(phase), 0.3 * np.cos(phase), -0.3 * np.sin(phase)


def request(model, service, points):
    """Return the request of ``service`` with ``points`` points (module docstring)."""
    from manip_dynamics_interfaces.srv import CheckTrajectory, RetimeTrajectory
    from trajectory_msgs.msg import JointTrajectoryPoint

    n = model.n
    if service == "check_trajectory":
        k = np.arange(points)[:, None]
        q, qd, qdd = motion(model, k * 1e-3 + 0.5 * np.arange(n))
        message = CheckTrajectory.Request()
        message.trajectory.joint_names = list(model.joint_names)
        rows = [array.array("d", a.ravel().tolist()) for a in (q, qd, qdd)]
        made = []
        for i in range(points):
            point = JointTrajectoryPoint()
            point.positions, point.velocities, point.accelerations = (
                row[i * n:(i + 1) * n] for row in rows)
            point.time_from_start.sec, point.time_from_start.nanosec = divmod(i, 1000)
            point.time_from_start.nanosec *= 1_000_000
            made.append(point)
        message.trajectory.points = made
        return message
    q = motion(model, np.arange(points)[:, None] * 0.02 + 0.5 * np.arange(n))[0]
    message = RetimeTrajectory.Request(sample_period=0.01)
    message.trajectory.joint_names = list(model.joint_names)
    flat = array.array("d", q.ravel().tolist())
    message.trajectory.points = [JointTrajectoryPoint(positions=flat[i * n:(i + 1) * n])
                                 for i in range(points)]
    return message


def say(**fields):
    """Print one JSON line, flushed."""
    print(json.dumps(fields), flush=True)


def main():
    """Build the request, wait for the service, send it, report when it is answered."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--namespace", required=True)
    parser.add_argument("--service", choices=("check_trajectory", "retime_trajectory"),
                        default="check_trajectory")
    parser.add_argument("--points", type=int, default=100_000)
    parser.add_argument("--arm", default="puma")
    parser.add_argument("--timeout", type=float, default=120.0, help="s for the answer")
    args = parser.parse_args()
    import rclpy
    from manip_dynamics_interfaces.srv import CheckTrajectory, RetimeTrajectory

    model = arm(args.arm)
    srv_type = CheckTrajectory if args.service == "check_trajectory" else RetimeTrajectory
    long_request = request(model, args.service, args.points)
    rclpy.init()
    node = rclpy.create_node("long_request", namespace=args.namespace)
    client = node.create_client(srv_type, f"manip_dynamics/{args.service}")

    def call(message, timeout):
        future = client.call_async(message)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.01)
        if not future.done():
            client.remove_pending_request(future)
            return None
        return future.result()
    try:
        deadline = time.monotonic() + 30.0
        while not client.service_is_ready() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        small = request(model, args.service, 3)
        # A first answer may be lost while discovery finishes: sent again until answered.
        while call(small, 1.0) is None and time.monotonic() < deadline:
            pass
        say(ready=time.monotonic())
        started = time.monotonic()
        future = client.call_async(long_request)
        say(sent=time.monotonic())
        deadline = time.monotonic() + args.timeout
        while not future.done() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.01)
        if not future.done():
            say(unanswered=time.monotonic())
            return 1
        reply = future.result()
        points = reply.trajectory.points
        shown = sorted({0, len(points) // 2, len(points) - 1}) if points else []
        say(answered=time.monotonic(), success=reply.success, message=reply.message,
            points=len(points), round_trip=time.monotonic() - started,
            efforts={i: list(points[i].effort) for i in shown})
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
