#!/usr/bin/env python3
"""Benchmark rows of the trajectory services, each beside its reference in the same run.

~/check_trajectory round trips with the client (1, 100 and 10 000 points); the retime of 100
waypoints in the library against toppra on the same problem.

Starts the installed node on the Panda (7 joints, example-robot-data) as its own process
(loopback, bounded), calls it through ManipDynamicsClient.check_trajectory (request built
and reply converted by the client, as a user would) and prints p50 / min of the round trip
per size, with the time the same check takes in the library in this process, and the
client's own share (building the request and converting the reply, no DDS). Not a test.

    bench_trajectory.py [--calls 20] [--retime-only]

The retime rows (:func:`retime_rows`) need no node: trajectory.retime of a 100-waypoint
Panda path (velocity, acceleration and 80 % effort limits, 10 ms output) and toppra 0.6.10's
TOPPRA on the same spline and limits with the library's inverse dynamics (1000 grid points,
its constraint parameters included), medians in this process, and their ratio.
"""

import argparse
import os
import sys
import time

import numpy as np
import rclpy

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from bench_node import Target, arm  # noqa: E402  (the node benchmark's arm and process)

from manip_dynamics import trajectory  # noqa: E402
from manip_dynamics.client import ManipDynamicsClient  # noqa: E402
from manip_dynamics.msg_adapters import client_messages as cm  # noqa: E402
from manip_dynamics.ros import parameters, services  # noqa: E402
from manip_dynamics.ros.model_state import build_robot  # noqa: E402
from manip_dynamics_interfaces.srv import CheckTrajectory  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402


def move(model, N):
    """Return (t, q, q̇, q̈) of N points of a sine motion of every joint over 5 s."""
    t = np.linspace(0.0, 5.0, max(N, 1)) if N > 1 else np.zeros(1)
    a = np.linspace(0.2, 0.6, model.n)
    q = a * np.sin(t[:, None])
    return t, q, a * np.cos(t[:, None]), -a * np.sin(t[:, None])


def timed(f, calls):
    """Call ``f`` ``calls`` times; return its (median, fastest) time in ms."""
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return 1e3 * np.median(times), 1e3 * min(times)


def main():
    """Time check_trajectory in the library and over the node; print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20)
    parser.add_argument("--retime-only", action="store_true",
                        help="only the retime rows (no node)")
    args = parser.parse_args()
    xml, model = arm()
    toppra_ms = retime_rows(model, args.calls)
    if args.retime_only:
        return
    target = Target("node", "bench_trajectory", xml, model)
    rclpy.init()
    node = rclpy.create_node("bench_trajectory_client")
    try:
        client = ManipDynamicsClient(node, "/bench_trajectory",
                                     joint_names=list(model.joint_names), timeout=60.0)
        client.connect(["check_trajectory"], timeout=90.0)
        retime_service_row(node, client, model, toppra_ms, args.calls)
        print(f"check_trajectory, {model.name} ({model.n} joints), p50 of {args.calls} "
              f"calls [ms]")
        print("points | round trip | client: request, result | rclpy (de)serialization "
              "of request and reply, both sides | node's service function | library")
        robot = build_robot(xml, "parameter", dict(parameters.defaults(),
                                                   base_link=model.base_link,
                                                   tip_link=model.tip_link))
        for N in (1, 100, 10_000):
            t, q, qd, qdd = move(model, N)
            client.check_trajectory(t, q, qd, qdd)  # warm
            trip = timed(lambda: client.check_trajectory(t, q, qd, qdd), args.calls)
            request = cm.check_trajectory_request(t, q, qd, qdd)
            data = serialize_message(request)

            def service(times=None):
                # The request as the node gets it, deserialized outside the timing.
                received = deserialize_message(data, CheckTrajectory.Request)
                response = CheckTrajectory.Response()
                start = time.perf_counter()
                services.answer(services.check_trajectory, robot, None, received, response)
                if times is not None:
                    times.append(time.perf_counter() - start)
                return response
            reply = service()
            node_times = []
            for _ in range(args.calls):
                service(node_times)
            reply_data = serialize_message(reply)

            def serdes():
                deserialize_message(serialize_message(request), CheckTrajectory.Request)
                deserialize_message(serialize_message(reply), CheckTrajectory.Response)
            parts = [timed(lambda: cm.check_trajectory_request(t, q, qd, qdd), args.calls),
                     timed(lambda: cm.check_trajectory_result(
                         deserialize_message(reply_data, CheckTrajectory.Response)),
                         args.calls),
                     timed(serdes, args.calls), (1e3 * np.median(node_times), 0.0),
                     timed(lambda: trajectory.check_trajectory(model, t, q, qd, qdd),
                           args.calls)]
            print(f"{N:6d} | {trip[0]:.2f} | " + " | ".join(f"{p[0]:.2f}" for p in parts))
        print("(the result column includes deserializing the reply; the service function's "
              "is the node's callback on a deserialized request: adapter + library)")
        client.destroy()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        target.stop()


def retime_problem(model, K=100):
    """Return (waypoints (K, n), acceleration limits (n,), effort scaling) of the rows."""
    limits = trajectory.joint_limits(model)
    lower, upper = np.maximum(limits.lower, -2.5), np.minimum(limits.upper, 2.5)
    s = np.linspace(0.0, 2.5, K)[:, None]
    phase = np.linspace(0.0, 2.0, model.n)
    w = (lower + upper) / 2 + 0.3 * (upper - lower) * np.sin(
        s * np.linspace(1.0, 2.0, model.n) + phase)
    return w, np.full(model.n, 6.0), 0.8


def toppra_retime(model, s, w, acceleration, effort_scaling):
    """Return toppra's duration [s] for the problem (the function the row times)."""
    import toppra
    import toppra.algorithm as algorithm
    import toppra.constraint as constraint

    from manip_dynamics import dynamics

    limits = trajectory.joint_limits(model)
    velocity, effort = limits.velocity, effort_scaling * limits.effort
    path = toppra.SplineInterpolator(s, w)
    constraints = [
        constraint.JointVelocityConstraint(np.stack([-velocity, velocity], 1)),
        constraint.JointAccelerationConstraint(np.stack([-acceleration, acceleration], 1)),
        constraint.JointTorqueConstraint(lambda q, qd, qdd: dynamics.rnea(model, q, qd, qdd),
                                         np.stack([-effort, effort], 1), np.zeros(model.n))]
    instance = algorithm.TOPPRA(constraints, path, gridpoints=np.linspace(s[0], s[-1], 1000))
    return instance.compute_trajectory(0.0, 0.0).duration


def retime_rows(model, calls):
    """Print the retime row and the toppra reference row (medians in this process) [ms]."""
    import logging

    logging.getLogger("toppra").setLevel(logging.WARNING)
    w, acceleration, effort_scaling = retime_problem(model)

    def ours():
        return trajectory.retime(model, w, acceleration_limits=acceleration,
                                 effort_scaling=effort_scaling)
    result = ours()  # warm
    s = result.path_parameter
    duration = toppra_retime(model, s, w, acceleration, effort_scaling)
    mine = timed(ours, calls)
    theirs = timed(lambda: toppra_retime(model, s, w, acceleration, effort_scaling), calls)
    print(f"retime, {model.name} ({model.n} joints), p50 / fastest of {calls} calls [ms]")
    print(f"retime 100 waypoints (Panda) | {mine[0]:.2f} / {mine[1]:.2f} | "
          f"{mine[0] / theirs[0]:.3f} of toppra | duration {result.duration:.4f} s, "
          f"{len(result.t)} points, {result.iterations} passes")
    print(f"toppra same problem          | {theirs[0]:.2f} / {theirs[1]:.2f} | 1 | "
          f"duration {duration:.4f} s")
    return theirs[0]


def retime_service_row(node, client, model, toppra_ms, calls):
    """Print the ~/retime_trajectory round trip of the same problem against toppra's time."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    w, acceleration, effort_scaling = retime_problem(model)
    setter = node.create_client(SetParameters, f"{client.prefix}/set_parameters")
    request = SetParameters.Request(parameters=[Parameter(
        name="acceleration_limits", value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=acceleration.tolist()))])
    assert setter.wait_for_service(timeout_sec=30.0), "no set_parameters service"
    future = setter.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
    assert future.done() and future.result().results[0].successful, future.result()

    def trip():
        return client.retime_trajectory(w, effort_scaling=effort_scaling)
    result = trip()  # warm
    ms = timed(trip, calls)
    print(f"retime_trajectory service round trip (Panda, 100 waypoints) | {ms[0]:.2f} / "
          f"{ms[1]:.2f} | {ms[0] / toppra_ms:.3f} of toppra's compute | duration "
          f"{result.duration:.4f} s, {len(result.times)} points | target <= 1 (goal 0.2): "
          f"{'MET' if ms[0] <= toppra_ms else 'MISSED'}")


if __name__ == "__main__":
    main()
