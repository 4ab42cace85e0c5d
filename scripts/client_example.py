#!/usr/bin/env python3
"""Use a running manip_dynamics node from Python: every service and the Jacobian topic.

Run it against the node on the PUMA 560 (the demo's robot), e.g. ``make run`` in one shell
and ``scripts/in-env python scripts/client_example.py`` in another, or

    scripts/in-env install/manip_dynamics/lib/manip_dynamics/manip_dynamics_node \
        --ros-args -r __ns:=/arm \
        --params-file install/manip_dynamics/share/manip_dynamics/config/puma560.yaml &
    scripts/in-env python scripts/client_example.py --namespace /arm

``--description FILE`` publishes a URDF on the node's ``robot_description`` topic first, as
robot_state_publisher would, for a node that waits on the topic (puma560.yaml names the
shipped URDF, so the node above has its robot already).

The README's client example is this file; a test runs it against a started node.
"""

import argparse
import math
import time

import numpy as np
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from manip_dynamics.client import ManipDynamicsClient, ManipDynamicsError

JOINTS = [f"joint{i}" for i in range(1, 7)]


def topic(namespace, name):
    """Return the name of the node's input topic ``name`` (in its namespace)."""
    return f"{namespace.rstrip('/')}/{name}" if namespace.strip("/") else name


def publish_description(node, name, path, arm, timeout=60.0):
    """Publish the URDF at ``path`` on ``name`` (latched); wait until the node uses it."""
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with open(path) as f:
        node.create_publisher(String, name, latched).publish(String(data=f.read()))
    deadline = time.monotonic() + timeout
    while True:
        try:
            arm.compute_jacobian(np.zeros(len(JOINTS)))
            return
        except ManipDynamicsError:  # "no model: ..." until the node has built it
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def main():
    """Connect to the node, call its services and print what they answer."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--namespace", default="", help="the manip_dynamics node's namespace")
    parser.add_argument("--description", help="a URDF file to publish on robot_description")
    args = parser.parse_args()
    np.set_printoptions(precision=4, suppress=True)

    rclpy.init()
    node = rclpy.create_node("client_example")
    try:
        # Nobody else spins `node`: the client spins it while it waits for an answer.
        arm = ManipDynamicsClient(node, namespace=args.namespace, joint_names=JOINTS,
                                  timeout=10.0)
        q = np.array([0.0, math.pi / 4, -math.pi, 0.0, math.pi / 4, 0.0])
        if args.description:
            publish_description(node, topic(args.namespace, "robot_description"),
                                args.description, arm)

        base = arm.compute_jacobian(q)                # rows in base_link axes
        tool = arm.compute_jacobian(q, axes="tool0")  # the T6 Jacobian: rows in tool0 axes
        print(f"tool0 at {base.pose[:3, 3]} m in {base.base_frame}")
        print(f"J in {base.frame} axes, {base.J.shape}, manipulability "
              f"{base.manipulability:.5f}:\n{base.J}")
        print(f"J in {tool.frame} axes:\n{tool.J}")

        # The notes' camera example: a correction seen by the camera, in tool0's frame.
        seen = arm.transform_differential_motion(
            [-0.01, 0.01, 0.0, 0.0, 0.0, 0.1], source_frame="camera_link",
            target_frame="tool0", q=[0.0, math.pi / 4, -math.pi / 4, 0.0, math.pi / 4,
                                     math.pi / 2])
        print(f"camera motion in tool0: {seen.motion}")

        rates = arm.twist_to_joint_velocities([0.05, 0.0, 0.0, 0.0, 0.0, 0.0], q=q,
                                              damping=0.01)
        print(f"q̇ for 5 cm/s along base x: {rates.velocities} rad/s "
              f"(near singular: {rates.near_singular})")

        qd, qdd = np.full(6, 0.2), np.full(6, 0.5)
        tau = arm.inverse_dynamics(q, qd, qdd, tip_wrench=[0.0, 0.0, -20.0, 0.0, 0.0, 0.0])
        print(f"τ = {tau.efforts} N·m, of which gravity "
              f"{tau.gravity}; D(q) is {tau.mass_matrix.shape}")

        try:
            arm.compute_jacobian(q, tip_frame="no_such_frame")
        except ManipDynamicsError as refusal:  # the node's own message
            print(f"refused by {refusal.service}: {refusal.message}")

        future = arm.start(arm.inverse_dynamics, q)  # completes while something spins `node`
        print(f"async gravity torques: {arm.wait(future).gravity}")

        # The outputs: publish joint_states, read the node's latest Jacobian.
        joint_states = node.create_publisher(JointState, topic(args.namespace, "joint_states"),
                                             10)
        msg = JointState(name=JOINTS, position=q.tolist())
        latest = None
        for _ in range(100):  # the node publishes once it has seen this subscriber
            msg.header.stamp = node.get_clock().now().to_msg()
            joint_states.publish(msg)
            try:
                latest = arm.wait_for_jacobian(timeout=0.1)
                break
            except TimeoutError:
                continue
        if latest is None:
            raise RuntimeError("no ~/jacobian from the node")
        print(f"~/jacobian: {latest.J.shape} in {latest.frame} axes, stamp "
              f"{latest.stamp_ns} ns, equal to the service's: "
              f"{np.allclose(latest.J, base.J, atol=1e-12)}")
        arm.destroy()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
