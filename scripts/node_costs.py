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
import time

import rclpy.publisher

import manip_dynamics.node as node

TOTAL = collections.defaultdict(int)   # label -> ns
CALLS = collections.Counter()


def count(owner, name, label=None):
    """Replace owner.name by a wrapper that adds its thread CPU time to ``label``."""
    label = label or name
    original = getattr(owner, name)

    def counted(*args, **kwargs):
        start = time.thread_time_ns()
        try:
            return original(*args, **kwargs)
        finally:
            TOTAL[label] += time.thread_time_ns() - start
            CALLS[label] += 1

    setattr(owner, name, counted)


def report():
    lines = [f"  {label:32s} {CALLS[label]:8d} calls {TOTAL[label] / CALLS[label] / 1e3:9.1f} µs"
             for label in sorted(TOTAL, key=TOTAL.get, reverse=True)]
    print("node_costs: thread CPU per call (mean)\n" + "\n".join(lines), flush=True)


for method in ("_on_joint_states", "_publish_outputs", "_warn_limits",
               "_transform_differential_motion", "_compute_jacobian",
               "_twist_to_joint_velocities", "_inverse_dynamics"):
    count(node.ManipDynamicsNode, method)
count(node.JointStateReader, "read", "JointStateReader.read")
count(rclpy.publisher.Publisher, "publish", "Publisher.publish")
for function in ("tip_state", "frame_state", "forward_kinematics", "jacobian", "joint_rates"):
    count(node.kin, function, f"kinematics.{function}")
count(node.dynamics, "inverse_dynamics_terms", "dynamics.inverse_dynamics_terms")
count(node.dynamics, "gravity_term", "dynamics.gravity_term")
for function in ("transform_motion_and_matrix", "delta_matrix", "relative_pose"):
    count(node.differential, function, f"differential.{function}")
for function in ("fill_jacobian_msg", "jacobian_msg", "pose_msg", "fill_twist_stamped"):
    count(node, function, function)

if __name__ == "__main__":
    atexit.register(report)
    node.main()
