#!/usr/bin/env python3
"""Run the manip_dynamics node with the thread CPU time of its main calls counted.

Where a node's time goes cannot be measured in a loop in one process: there the
caches stay warm, and a numpy call costs 1-2 µs that costs 10-20 µs in a node
whose caches the rest of the system empties between messages. This runs the real
node (its main()) with the callbacks and the library calls they make wrapped in
time.thread_time_ns(), and prints the mean per call of each when it stops
(SIGINT). Means include the first calls (kernel loading at model load).

    bench_node.py --node scripts/node_costs.py     (the node's costs under the benchmark)
    scripts/in-env python scripts/node_costs.py --ros-args --params-file ...
"""

import atexit
import collections
import functools
import time

import rclpy.publisher

from manip_dynamics import differential, dynamics
from manip_dynamics import kinematics as kin
from manip_dynamics.msg_adapters.joint_state import JointStateReader
from manip_dynamics.ros import node, outputs, services
from manip_dynamics.ros.joint_states import JointStatesHandler

TOTAL = collections.defaultdict(int)   # label -> ns
CALLS = collections.Counter()


def count(owner, name, label=None):
    """Replace owner.name by a wrapper that adds its thread CPU time to ``label``."""
    label = label or name
    original = getattr(owner, name)

    @functools.wraps(original)
    def counted(*args, **kwargs):
        start = time.thread_time_ns()
        try:
            return original(*args, **kwargs)
        finally:
            TOTAL[label] += time.thread_time_ns() - start
            CALLS[label] += 1

    setattr(owner, name, counted)


def report():
    """Print the mean thread CPU per call of every counted function."""
    lines = [f"  {label:32s} {CALLS[label]:8d} calls {TOTAL[label] / CALLS[label] / 1e3:9.1f} µs"
             for label in sorted(TOTAL, key=TOTAL.get, reverse=True)]
    print("node_costs: thread CPU per call (mean)\n" + "\n".join(lines), flush=True)


for method in ("on_joint_states", "publish_outputs", "warn_limits"):
    count(JointStatesHandler, method)
# The node serves the entries of services.SERVICES: wrap the functions there.
for service in services.SERVICES:
    count(services, service.function.__name__)
services.SERVICES = tuple(service._replace(function=getattr(services, service.function.__name__))
                          for service in services.SERVICES)
count(JointStateReader, "read", "JointStateReader.read")
count(rclpy.publisher.Publisher, "publish", "Publisher.publish")
# The library through its modules, the adapters where outputs and services imported them.
for function in ("tip_state", "frame_state", "jacobian", "joint_rates", "pose_between"):
    count(kin, function, f"kinematics.{function}")
for function in ("inverse_dynamics_terms", "gravity_term"):
    count(dynamics, function, f"dynamics.{function}")
for function in ("transform_motion_and_matrix", "delta_matrix"):
    count(differential, function, f"differential.{function}")
for module, function in ((outputs, "fill_jacobian_msg"), (outputs, "fill_twist_stamped"),
                         (outputs, "pose_msg"), (services, "jacobian_msg"),
                         (services, "pose_msg")):
    count(module, function, f"{module.__name__.rsplit('.', 1)[1]}: {function}")

if __name__ == "__main__":
    atexit.register(report)
    node.main()
