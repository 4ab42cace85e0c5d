#!/usr/bin/env python3
"""The floor of the node benchmark: a bare rclpy node with manip_dynamics' contract, no math.

For each joint_states message it publishes the same output messages as
manip_dynamics (pre-filled, only the header stamp copied from the input) to the
outputs that have a subscriber, and it serves the same service types with
pre-filled answers of the same sizes (check_trajectory: the whole trajectory
back, 7 joints x positions, velocities, accelerations and effort per point, one
pre-filled reply per size in --trajectory-sizes). Same node name, topic names
and QoS as the real node. No node with this contract can beat it: the real node
is judged against it.

Like the node, it asks its publishers' subscriber counts at most every 0.1 s
(asking six counts per message costs more than the node's Jacobian), so a
subscribed output is published and an unsubscribed one costs nothing.

Outputs (--outputs, comma-separated, default all): jacobian, jacobian_tool,
ee_pose, ee_twist, ee_twist_tool, gravity_torques (the six), external_torques,
external_wrench (the estimator's, with the six: the eight), external_wrench_tool,
contact (latched Bool, published once), markers (MarkerArray per joint_states)
and diagnostics (/diagnostics, 1 Hz).

    bench_floor.py --joints 7 [--outputs jacobian,ee_pose,...] [--trajectory-sizes 1 100 10000]
"""

import argparse
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, TwistStamped, WrenchStamped
from manip_dynamics_interfaces.msg import Jacobian
from manip_dynamics_interfaces.srv import (CheckTrajectory, ComputeDynamics, ComputeJacobian,
                                           GetModel, InverseDynamics, SetPayload,
                                           TransformDifferentialMotion, TwistToJointVelocities)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

# The real node's QoS, repeated here so the floor does not import the node under test.
JOINT_STATES_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                              reliability=ReliabilityPolicy.BEST_EFFORT,
                              durability=DurabilityPolicy.VOLATILE)
OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE)
CONTACT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
SUBSCRIBERS_PERIOD = 0.1  # s, as the node
#: Per joint_states, in the node's order of names; contact and diagnostics are not per message.
STREAMED = ("jacobian", "jacobian_tool", "ee_twist", "ee_twist_tool", "ee_pose",
            "gravity_torques", "external_torques", "external_wrench", "external_wrench_tool",
            "markers")
ALL_OUTPUTS = STREAMED + ("contact", "diagnostics")


def stream_messages(joints, names):
    """Return {output: (message type, pre-filled message)} of every per-message output."""
    jacobian = Jacobian(base_frame="base", tip_frame="tip", joint_names=names,
                        data=[0.1] * (6 * joints), manipulability=0.5, condition_number=2.0)
    jacobian.header.frame_id = "base"
    pose = PoseStamped()
    pose.header.frame_id = "base"
    twist = TwistStamped()
    twist.header.frame_id = "base"
    wrench = WrenchStamped()
    wrench.header.frame_id = "base"
    torques = JointState(name=names, effort=[1.0] * joints)
    return {"jacobian": (Jacobian, jacobian), "jacobian_tool": (Jacobian, jacobian),
            "ee_twist": (TwistStamped, twist), "ee_twist_tool": (TwistStamped, twist),
            "ee_pose": (PoseStamped, pose), "gravity_torques": (JointState, torques),
            "external_torques": (JointState, torques), "external_wrench": (WrenchStamped, wrench),
            "external_wrench_tool": (WrenchStamped, wrench),
            "markers": (MarkerArray, markers(joints))}


def markers(joints):
    """Return a MarkerArray of an arm's size: a sphere per joint and the tip, the chain, arrows."""
    array = MarkerArray()
    for i in range(joints + 1):
        array.markers.append(Marker(ns="joints", id=i, type=Marker.SPHERE, action=Marker.ADD))
    chain = Marker(ns="chain", id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
    chain.points = [Point(x=0.1 * i) for i in range(joints + 2)]
    array.markers.append(chain)
    for i, name in enumerate(("force", "torque")):
        arrow = Marker(ns="external_wrench", id=i, type=Marker.ARROW, action=Marker.ADD)
        arrow.points = [Point(), Point(z=0.1)]
        array.markers.append(arrow)
    for marker in array.markers:
        marker.header.frame_id = "base"
        marker.scale.x = marker.scale.y = marker.scale.z = 0.05
        marker.color.a = 1.0
    return array


def trajectory(joints, names, points):
    """Return a JointTrajectory of ``points`` points, every field filled (the reply)."""
    msg = JointTrajectory(joint_names=names)
    values = [0.1] * joints
    for k in range(points):
        point = JointTrajectoryPoint(positions=values, velocities=values,
                                     accelerations=values, effort=values)
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(k * 1_000_000,
                                                                          1_000_000_000)
        msg.points.append(point)
    return msg


def replies(joints, names, jacobian):
    """Return {service type: pre-filled reply} of every service but check_trajectory."""
    values = [0.0] * joints
    square = [0.0] * (joints * joints)
    tdm = TransformDifferentialMotion.Response(success=True)
    tdm.delta_source = [0.0] * 16
    tdm.delta_target = [0.0] * 16
    tdm.motion_transform = [0.0] * 36
    return {
        TransformDifferentialMotion: tdm,
        ComputeJacobian: ComputeJacobian.Response(success=True, jacobian=jacobian),
        TwistToJointVelocities: TwistToJointVelocities.Response(
            success=True, joint_names=names, velocities=values, manipulability=0.5),
        InverseDynamics: InverseDynamics.Response(
            success=True, joint_names=names, efforts=values, inertial_efforts=values,
            velocity_efforts=values, gravity_efforts=values, external_efforts=values,
            mass_matrix=square),
        ComputeDynamics: ComputeDynamics.Response(
            success=True, joint_names=names, mass_matrix=square, coriolis_matrix=square,
            velocity_efforts=values, gravity_efforts=values, jacobian=jacobian,
            bias_acceleration=[0.0] * 6, task_inertia=[0.0] * 36),
        SetPayload: SetPayload.Response(success=True),
        GetModel: GetModel.Response(
            success=True, robot_name="floor", base_link="base", tip_link="tip",
            joint_names=names, joint_types=["revolute"] * joints, position_lower=values,
            position_upper=values, velocity_limits=values, effort_limits=values,
            armature=values, frames=["base", "tip"] + names, source="parameter"),
    }


class Floor(Node):
    """Publishes pre-filled outputs per joint_states; answers pre-filled replies."""

    def __init__(self, joints, outputs, trajectory_sizes):
        """Pre-fill every message for a chain of ``joints`` joints; offer ``outputs``."""
        super().__init__("manip_dynamics")
        # Accepted and ignored: the benchmark changes it to make a node build a new model.
        self.declare_parameter("robot_description", "")
        self._joints = joints
        self._names = [f"joint{i + 1}" for i in range(joints)]
        made = stream_messages(joints, self._names)
        self._outputs = []  # (publisher, message, per-message list to stamp)
        for name in STREAMED:
            if name in outputs:
                kind, msg = made[name]
                stamped = msg.markers if kind is MarkerArray else [msg]
                self._outputs.append((self.create_publisher(kind, f"~/{name}", OUTPUT_QOS),
                                      msg, stamped))
        self._active, self._checked_at = [], -1.0
        if "contact" in outputs:
            self._contact = self.create_publisher(Bool, "~/contact", CONTACT_QOS)
            self._contact.publish(Bool(data=False))
        if "diagnostics" in outputs:
            self._diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            status = DiagnosticStatus(level=DiagnosticStatus.OK, name="manip_dynamics: model",
                                      message="ok", hardware_id="")
            status.values = [KeyValue(key=k, value="0") for k in
                             ("joints", "joint_states in /s", "outputs /s", "skipped",
                              "model", "payload")]
            self._diagnostic = DiagnosticArray(status=[status])
            self.create_timer(1.0, self._publish_diagnostics)
        self.create_subscription(JointState, "joint_states", self._on_joint_states,
                                 JOINT_STATES_QOS)

        jacobian = made["jacobian"][1]
        self._trajectories = {size: CheckTrajectory.Response(
            success=True, trajectory=trajectory(joints, self._names, size),
            peak_effort_ratio=[0.5] * joints, peak_velocity_ratio=[0.5] * joints,
            within_limits=True, first_violation=-1, time_scale=1.0)
            for size in trajectory_sizes}
        prefilled = replies(joints, self._names, jacobian)
        for kind, name in ((TransformDifferentialMotion, "~/transform_differential_motion"),
                           (ComputeJacobian, "~/compute_jacobian"),
                           (TwistToJointVelocities, "~/twist_to_joint_velocities"),
                           (InverseDynamics, "~/inverse_dynamics"),
                           (ComputeDynamics, "~/compute_dynamics"),
                           (SetPayload, "~/set_payload"),
                           (GetModel, "~/get_model")):
            self.create_service(kind, name, lambda request, response, r=prefilled[kind]: r,
                                qos_profile=SERVICE_QOS)
        self.create_service(CheckTrajectory, "~/check_trajectory", self._check_trajectory,
                            qos_profile=SERVICE_QOS)

    def _check_trajectory(self, request, response):
        size = len(request.trajectory.points)
        if size not in self._trajectories:  # a size not pre-filled: made once, then kept
            self._trajectories[size] = CheckTrajectory.Response(
                success=True, trajectory=trajectory(self._joints, self._names, size),
                peak_effort_ratio=[0.5] * self._joints,
                peak_velocity_ratio=[0.5] * self._joints, within_limits=True,
                first_violation=-1, time_scale=1.0)
        return self._trajectories[size]

    def _publish_diagnostics(self):
        self._diagnostic.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(self._diagnostic)

    def _on_joint_states(self, msg):
        now = time.monotonic()
        if now - self._checked_at >= SUBSCRIBERS_PERIOD:
            self._active = [o for o in self._outputs if o[0].get_subscription_count() > 0]
            self._checked_at = now
        stamp = msg.header.stamp
        for publisher, out, stamped in self._active:
            for m in stamped:
                m.header.stamp = stamp
            publisher.publish(out)


def main():
    """Run the floor until SIGINT."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--joints", type=int, default=7)
    parser.add_argument("--outputs", default=",".join(ALL_OUTPUTS),
                        help="comma-separated outputs offered (default: all): "
                        + ", ".join(ALL_OUTPUTS))
    parser.add_argument("--trajectory-sizes", type=int, nargs="*", default=[1, 100, 10000],
                        help="points of the pre-filled check_trajectory replies")
    args, ros_args = parser.parse_known_args()
    outputs = [o for o in args.outputs.split(",") if o]
    unknown = sorted(set(outputs) - set(ALL_OUTPUTS))
    if unknown:
        parser.error(f"--outputs: unknown {unknown}; expected some of {list(ALL_OUTPUTS)}")
    rclpy.init(args=ros_args)
    node = None
    try:
        node = Floor(args.joints, outputs, args.trajectory_sizes)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
