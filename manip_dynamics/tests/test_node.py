"""Integration tests of the manip_dynamics node: real rclpy, real DDS, no launch.

The node runs in-process in a private context and executor (and once as the
installed executable in a subprocess); a client node publishes joint_states
and calls every service. Values are checked against the library and, for the
notes' examples, against numbers derived by hand.
"""

import math
import os
import re
import subprocess
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, TwistStamped
from manip_dynamics_interfaces.msg import Jacobian
from manip_dynamics_interfaces.srv import (ComputeJacobian, InverseDynamics,
                                           TransformDifferentialMotion, TwistToJointVelocities)
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from manip_dynamics import differential
from manip_dynamics import kinematics as kin
from manip_dynamics.client import ManipDynamicsClient, ManipDynamicsError
from manip_dynamics.model import Model
from manip_dynamics.ros import parameters
from manip_dynamics.ros.node import ManipDynamicsNode
from ros_helpers import Harness, config_text, interrupt, start_node

G = 9.80665
TWO_LINK = config_text("two_link_planar.urdf")
TWO_LINK_MODEL = Model.from_urdf(TWO_LINK)


def longer_two_link(length):
    """Return the two-link URDF with link length ``length``: the tip is at 2·length at q = 0."""
    return TWO_LINK.replace('xyz="1 0 0"', f'xyz="{length} 0 0"')


def joint_state(names, positions, velocities=(), stamp_sec=0):
    msg = JointState()
    msg.header.stamp.sec = stamp_sec
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    msg.velocity = [float(v) for v in velocities]
    return msg


def publish_until(h, msg, received_lists, timeout=10.0, topic="joint_states", qos=10):
    """Publish ``msg`` repeatedly until every list in ``received_lists`` got something."""
    publisher = h.client.create_publisher(JointState, topic, qos)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not all(received_lists):
        publisher.publish(msg)
        h.spin_until(lambda: all(received_lists), timeout=0.05)
    h.client.destroy_publisher(publisher)
    assert all(received_lists), f"outputs missing: {[len(r) for r in received_lists]}"


def array(msg_list):
    return np.array(msg_list, dtype=float)


def arm_of(h, joints=("joint1", "joint2")):
    """The Python client of the node under test; it spins the harness's executor to wait."""
    return ManipDynamicsClient(h.client, joint_names=list(joints), executor=h.executor,
                               spun_elsewhere=False, timeout=5.0)


# ------------------------------------------------------------------ topics


def test_outputs_for_every_accepted_joint_state(harness):
    start_node(harness, robot_description=TWO_LINK, gravity=[0.0, -G, 0.0])
    topics = {"ee_pose": PoseStamped, "ee_twist": TwistStamped, "ee_twist_tool": TwistStamped,
              "jacobian": Jacobian, "jacobian_tool": Jacobian, "gravity_torques": JointState}
    got = {name: harness.listen(kind, f"manip_dynamics/{name}") for name, kind in topics.items()}
    q = np.array([0.3, -0.7])
    qd = np.array([0.5, 0.25])
    # Extra joints are ignored, order does not matter.
    msg = joint_state(["gripper", "joint2", "joint1"], [9.0, q[1], q[0]],
                      [1.0, qd[1], qd[0]], stamp_sec=42)
    publish_until(harness, msg, list(got.values()))

    poses = kin.forward_kinematics(TWO_LINK_MODEL, q)
    pose = got["ee_pose"][-1]
    assert pose.header.frame_id == "base_link" and pose.header.stamp.sec == 42
    p = pose.pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], poses.tip[:3, 3], atol=1e-12)
    # Two-link closed form: tip at l(c1 + c12), l(s1 + s12).
    np.testing.assert_allclose([p.x, p.y], [math.cos(q[0]) + math.cos(q.sum()),
                                            math.sin(q[0]) + math.sin(q.sum())], atol=1e-12)
    o = pose.pose.orientation
    np.testing.assert_allclose([o.x, o.y, o.z, o.w], [0, 0, math.sin(q.sum() / 2),
                                                      math.cos(q.sum() / 2)], atol=1e-12)

    J = kin.jacobian(TWO_LINK_MODEL, q, "tool", "base_link")
    J_tool = kin.jacobian(TWO_LINK_MODEL, q, "tool", "tool")
    for name, expected, axes in (("jacobian", J, "base_link"), ("jacobian_tool", J_tool, "tool")):
        m = got[name][-1]
        assert m.header.frame_id == axes and m.header.stamp.sec == 42
        assert (m.base_frame, m.tip_frame, list(m.joint_names)) == ("base_link", "tool",
                                                                    ["joint1", "joint2"])
        np.testing.assert_allclose(array(m.data).reshape(6, 2), expected, atol=1e-12)
        np.testing.assert_allclose(m.manipulability, np.prod(np.linalg.svd(J, compute_uv=False)))
    # The notes' 2x2 position Jacobian is the (x, y) rows of the base one.
    np.testing.assert_allclose(J[:2], [[-(math.sin(q[0]) + math.sin(q.sum())), -math.sin(q.sum())],
                                       [math.cos(q[0]) + math.cos(q.sum()), math.cos(q.sum())]],
                               atol=1e-12)
    for name, expected, frame in (("ee_twist", J @ qd, "base_link"),
                                  ("ee_twist_tool", J_tool @ qd, "tool")):
        t = got[name][-1]
        assert t.header.frame_id == frame and t.header.stamp.sec == 42
        lin, ang = t.twist.linear, t.twist.angular
        np.testing.assert_allclose([lin.x, lin.y, lin.z, ang.x, ang.y, ang.z], expected,
                                   atol=1e-12)
    torques = got["gravity_torques"][-1]
    assert list(torques.name) == ["joint1", "joint2"] and torques.header.stamp.sec == 42
    # Gravity along -y in the arm's plane, point masses 1 kg at the link ends, l = 1 m:
    # P = g (y1 + y2) = g (2 s1 + s12)  =>  g(q) = dP/dq = g [2 c1 + c12, c12].
    np.testing.assert_allclose(torques.effort, [G * (2 * math.cos(q[0]) + math.cos(q.sum())),
                                                G * math.cos(q.sum())], atol=1e-9)


def test_best_effort_publisher_and_no_velocities(harness):
    start_node(harness, robot_description=TWO_LINK)
    poses = harness.listen(PoseStamped, "manip_dynamics/ee_pose")
    twists = harness.listen(TwistStamped, "manip_dynamics/ee_twist")
    best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    publish_until(harness, joint_state(["joint1", "joint2"], [0.1, 0.2]), [poses],
                  qos=best_effort)
    harness.spin_until(lambda: False, timeout=0.2)
    assert twists == []  # no velocities: no twist


@pytest.mark.parametrize("bad, problem", [
    (joint_state(["joint1"], [0.1]), "missing \\['joint2'\\]"),
    (joint_state(["joint1", "joint2"], [0.1]), "position: expected 2 values"),
    (joint_state(["joint1", "joint2"], [0.1, 0.2], [1.0]), "velocity: expected 0 or 2"),
    (joint_state(["joint1", "joint2"], [0.1, float("nan")]), "joint 'joint2'"),
    (joint_state(["joint1", "joint2", "joint1"], [0.1, 0.2, 0.3]), "appears twice"),
])
def test_bad_joint_states_are_skipped(harness, capfd, bad, problem):
    start_node(harness, robot_description=TWO_LINK)
    poses = harness.listen(PoseStamped, "manip_dynamics/ee_pose")
    publisher = harness.client.create_publisher(JointState, "joint_states", 10)
    harness.spin_until(lambda: publisher.get_subscription_count() > 0)
    log = ""
    for _ in range(20):
        publisher.publish(bad)
        harness.spin_until(lambda: False, timeout=0.05)
        log += capfd.readouterr().err
        if "joint_states skipped" in log:
            break
    assert poses == []
    # What the user reads in the log names the field and the problem.
    assert "joint_states skipped" in log, log
    assert re.search(problem, log), log
    # The node is alive and answers good input afterwards.
    publish_until(harness, joint_state(["joint1", "joint2"], [0.1, 0.2]), [poses])


# ----------------------------------------------------------------- services


def call_jacobian(h, positions=None, **fields):
    request = ComputeJacobian.Request()
    if positions is not None:
        request.joint_state = joint_state(["joint1", "joint2"], positions)
    for name, value in fields.items():
        setattr(request, name, value)
    return h.call(ComputeJacobian, "manip_dynamics/compute_jacobian", request)


def test_compute_jacobian(harness):
    start_node(harness, robot_description=TWO_LINK)
    arm = arm_of(harness)
    q = [0.4, 1.1]
    result = arm.compute_jacobian(q)
    J = kin.jacobian(TWO_LINK_MODEL, np.array(q), "tool", "base_link")
    np.testing.assert_allclose(result.J, J, atol=1e-12)
    assert result.frame == "base_link"
    np.testing.assert_allclose(result.pose[:2, 3], [math.cos(0.4) + math.cos(1.5),
                                                    math.sin(0.4) + math.sin(1.5)], atol=1e-12)
    # Another frame, rows in yet another frame's axes, with a reference point.
    result = arm.compute_jacobian(q, tip_frame="link2", axes="link1", point=[0.5, 0.0, 0.0])
    expected = kin.jacobian(TWO_LINK_MODEL, np.array(q), "link2", "link1", point=[0.5, 0, 0])
    np.testing.assert_allclose(result.J, expected, atol=1e-12)
    assert result.tip_frame == "link2" and result.frame == "link1"
    assert list(result.point) == [0.5, 0.0, 0.0]


def cam_to_t6_transform():
    """The notes' T = CAM⁻¹·A6 (pose of T6 in the camera frame), A6 with p_z = 8."""
    cam = np.array([[0, 0, -1, 5], [0, -1, 0, 0], [-1, 0, 0, 10], [0, 0, 0, 1.0]])
    a6 = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 8], [0, 0, 0, 1.0]])
    return differential.relative_pose(cam, a6)


def test_transform_differential_motion_notes_camera_example(harness):
    start_node(harness, robot_description=TWO_LINK)
    T = cam_to_t6_transform()
    np.testing.assert_allclose(T[:3, 3], [2, 0, 5])  # as in the notes
    seen = arm_of(harness).transform_differential_motion([-1.0, 1.0, 0.0, 0.0, 0.0, 0.1],
                                                         transform=T)
    # Derived by hand: δ×p = (0, 0.2, 0), δ×p + d = (-1, 1.2, 0); n = (0,-1,0), o = (0,0,1),
    # a = (-1,0,0): ᵀ⁶d = (-1.2, 0, 1), ᵀ⁶δ = (0, 0.1, 0). The notes print ᵀ⁶dx = -0.2: a slip.
    np.testing.assert_allclose(seen.motion, [-1.2, 0, 1, 0, 0.1, 0], atol=1e-12)
    np.testing.assert_allclose(seen.delta_target, [[0, 0, 0.1, -1.2], [0, 0, 0, 0],
                                                   [-0.1, 0, 0, 1], [0, 0, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(np.linalg.inv(T) @ seen.delta_source @ T, seen.delta_target,
                               atol=1e-12)
    np.testing.assert_allclose(seen.matrix @ [-1, 1, 0, 0, 0, 0.1], [-1.2, 0, 1, 0, 0.1, 0],
                               atol=1e-12)


def test_transform_differential_motion_by_frame_names(harness):
    start_node(harness, robot_description=TWO_LINK)
    arm = arm_of(harness)
    motion = [0.01, 0.0, 0.0, 0.0, 0.0, 0.02]
    # Same body: no joint state needed.
    seen = arm.transform_differential_motion(motion, source_frame="link2", target_frame="tool")
    # tool = link2 shifted 1 m along x: ᵀd = δ×p + d = (0.01, 0.02, 0), ᵀδ = δ.
    assert tuple(seen.motion[:2]) == pytest.approx((0.01, 0.02))
    # Different bodies: needs a joint state (latest or given).
    with pytest.raises(ManipDynamicsError, match="no joint_states received yet"):
        arm.transform_differential_motion(motion, source_frame="link1", target_frame="tool")
    seen = arm.transform_differential_motion(motion, source_frame="link1", target_frame="tool",
                                             q=[0.3, 0.5])
    poses = kin.forward_kinematics(TWO_LINK_MODEL, np.array([0.3, 0.5]))
    expected = differential.transform_motion(motion,
                                             differential.relative_pose(poses["link1"],
                                                                        poses["tool"]))
    np.testing.assert_allclose(seen.motion, expected, atol=1e-12)


def test_twist_to_joint_velocities_notes_two_link_example(harness):
    start_node(harness, robot_description=TWO_LINK)
    t1, t2 = math.pi / 4, -math.pi / 2   # the notes' position 2: tip at x = sqrt(2) l
    xdot, ydot = 0.3, -0.2
    # The notes' inverse: [θ̇1, θ̇2] = 1/(l² s2) [[l c12, l s12], [-l(c1+c12), -l(s1+s12)]] [ẋ, ẏ]
    s2, c12, s12 = math.sin(t2), math.cos(t1 + t2), math.sin(t1 + t2)
    rate1 = (c12 * xdot + s12 * ydot) / s2
    rate2 = (-(math.cos(t1) + c12) * xdot - (math.sin(t1) + s12) * ydot) / s2
    arm = arm_of(harness)
    rates = arm.twist_to_joint_velocities([xdot, ydot, 0.0, 0.0, 0.0, rate1 + rate2],  # planar
                                          q=[t1, t2])
    assert list(rates.joint_names) == ["joint1", "joint2"]
    np.testing.assert_allclose(rates.velocities, [rate1, rate2], atol=1e-12)
    assert not rates.near_singular
    # Position 3, arm stretched (θ = 0): the notes' 2x2 position Jacobian is singular there,
    # but the full 6x2 Jacobian keeps rank 2 (v_y and ω_z stay independent), so the service,
    # which works on the 6 rows, does not flag it; asking for v_x (impossible there) with
    # damping still gives a finite answer.
    J = kin.jacobian(TWO_LINK_MODEL, np.zeros(2), "tool", "base_link")
    assert kin.joint_rates(J[:2], [xdot, ydot]).near_singular
    rates = arm.twist_to_joint_velocities([xdot, ydot, 0.0, 0.0, 0.0, 0.0], q=[0.0, 0.0],
                                          damping=0.1)
    assert not rates.near_singular
    np.testing.assert_allclose(rates.velocities,
                               kin.joint_rates(J, [xdot, ydot, 0, 0, 0, 0], 0.1).velocities)


def test_inverse_dynamics_split_and_order(harness):
    start_node(harness, robot_description=TWO_LINK, gravity=[0.0, -G, 0.0],
               actuator_inertia=[0.1, 0.2])
    q, qd, qdd = np.array([0.3, 0.9]), np.array([0.4, -0.6]), np.array([1.5, -0.5])
    arm = arm_of(harness)
    wrench = [0.0, 2.0, 0.0, 0.0, 0.0, 0.0]
    # Reversed joint order: arrays and reply in this order.
    tau = arm.inverse_dynamics(q[::-1], qd[::-1], qdd[::-1], joint_names=["joint2", "joint1"],
                               tip_wrench=wrench)
    assert list(tau.joint_names) == ["joint2", "joint1"]
    # Closed forms for l = m = 1 (angles from x, gravity along -y):
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    D = np.array([[3 + 2 * c2, 1 + c2], [1 + c2, 1.0]])
    h = np.array([-s2 * (2 * qd[0] * qd[1] + qd[1] ** 2), s2 * qd[0] ** 2])
    g = G * np.array([2 * math.cos(q[0]) + math.cos(q.sum()), math.cos(q.sum())])
    J = kin.jacobian(TWO_LINK_MODEL, q, "tool", "base_link")
    external = J.T @ [0, 2.0, 0, 0, 0, 0]
    inertial = D @ qdd + np.array([0.1, 0.2]) * qdd
    rev = [1, 0]
    np.testing.assert_allclose(tau.inertial, inertial[rev], atol=1e-9)
    np.testing.assert_allclose(tau.velocity, h[rev], atol=1e-9)
    np.testing.assert_allclose(tau.gravity, g[rev], atol=1e-9)
    np.testing.assert_allclose(tau.external, external[rev], atol=1e-9)
    np.testing.assert_allclose(tau.efforts, (inertial + h + g + external)[rev], atol=1e-9)
    np.testing.assert_allclose(tau.mass_matrix, D[np.ix_(rev, rev)], atol=1e-9)
    # The same wrench given in tip axes.
    R = kin.forward_kinematics(TWO_LINK_MODEL, q).tip[:3, :3]
    force_tip = R.T @ [0, 2.0, 0]
    tau = arm.inverse_dynamics(q[::-1], qd[::-1], qdd[::-1], joint_names=["joint2", "joint1"],
                               tip_wrench=[*force_tip, 0.0, 0.0, 0.0], tip_wrench_frame="tool")
    np.testing.assert_allclose(tau.external, external[rev], atol=1e-9)


def test_services_use_the_latest_joint_states(harness):
    start_node(harness, robot_description=TWO_LINK, gravity=[0.0, -G, 0.0])
    arm = arm_of(harness)
    with pytest.raises(ManipDynamicsError, match="no joint_states received yet"):
        arm.inverse_dynamics()
    poses = harness.listen(PoseStamped, "manip_dynamics/ee_pose")
    publish_until(harness, joint_state(["joint1", "joint2"], [0.2, 0.4], [0.0, 0.0]), [poses])
    np.testing.assert_allclose(arm.inverse_dynamics().gravity,
                               G * np.array([2 * math.cos(0.2) + math.cos(0.6), math.cos(0.6)]),
                               atol=1e-9)
    np.testing.assert_allclose(arm.compute_jacobian().J,
                               kin.jacobian(TWO_LINK_MODEL, np.array([0.2, 0.4]), "tool",
                                            "base_link"), atol=1e-12)


def _bad_requests():
    """(service type, name, request builder, expected words in the message)."""
    def jac(**fields):
        def build():
            request = ComputeJacobian.Request()
            request.joint_state = joint_state(["joint1", "joint2"], [0.1, 0.2])
            for key, value in fields.items():
                if key == "joint_state":
                    request.joint_state = value
                else:
                    setattr(request, key, value)
            return request
        return build

    def idyn(**fields):
        def build():
            request = InverseDynamics.Request()
            request.positions = [0.1, 0.2]
            for key, value in fields.items():
                setattr(request, key, value)
            return request
        return build

    def tdm(**fields):
        def build():
            request = TransformDifferentialMotion.Request()
            for key, value in fields.items():
                if key == "quaternion_w":
                    request.transform.rotation.w = value
                elif key == "nan_motion":
                    request.motion.angular.y = float("nan")
                else:
                    setattr(request, key, value)
            return request
        return build

    def twist(frame="", damping=0.0):
        def build():
            request = TwistToJointVelocities.Request()
            request.joint_state = joint_state(["joint1", "joint2"], [0.1, 0.2])
            request.twist.header.frame_id = frame
            request.damping = damping
            return request
        return build

    cj, idn = (ComputeJacobian, "compute_jacobian"), (InverseDynamics, "inverse_dynamics")
    td = (TransformDifferentialMotion, "transform_differential_motion")
    tw = (TwistToJointVelocities, "twist_to_joint_velocities")
    return [
        (*cj, jac(tip_frame="nowhere"), "tip_frame: expected a frame"),
        (*cj, jac(reference_frame="nowhere"), "reference_frame: expected a frame"),
        (*cj, jac(joint_state=joint_state(["joint1"], [0.1])), "missing ['joint2']"),
        (*cj, jac(joint_state=joint_state(["joint1", "joint2"], [0.1, math.inf])),
         "joint_state.position: expected finite values"),
        (*idn, idyn(positions=[0.1]), "positions: expected 2 values"),
        (*idn, idyn(velocities=[0.1, float("nan")]), "velocities: expected finite values"),
        (*idn, idyn(accelerations=[1.0, 2.0, 3.0]), "accelerations: expected 2 values"),
        (*idn, idyn(joint_names=["joint1", "elbow"]), "joint_names[1]: unknown joint 'elbow'"),
        (*idn, idyn(joint_names=["joint1", "joint1"]), "appears twice"),
        (*idn, idyn(tip_wrench_frame="link1"), "tip_wrench_frame: expected ''"),
        (*td, tdm(source_frame="link1"), "target_frame: empty"),
        (*td, tdm(source_frame="nowhere", target_frame="tool"), "source_frame: expected a frame"),
        (*td, tdm(quaternion_w=0.5), "transform.rotation: expected a unit quaternion"),
        (*td, tdm(nan_motion=True), "motion.angular: expected finite values"),
        (*tw, twist(frame="nowhere"), "twist.header.frame_id: expected a frame"),
        (*tw, twist(damping=-1.0), "damping: expected a finite value >= 0"),
    ]


def test_every_bad_request_is_answered_and_the_node_keeps_working(harness):
    start_node(harness, robot_description=TWO_LINK)
    for srv_type, name, build, words in _bad_requests():
        response = harness.call(srv_type, f"manip_dynamics/{name}", build())
        assert not response.success, (name, words)
        assert words in response.message, (name, words, response.message)
    response = call_jacobian(harness, [0.1, 0.2])
    assert response.success, response.message


def test_no_model_yet_then_description_from_topic(harness):
    start_node(harness)  # robot_description parameter empty: listen to the topic
    response = call_jacobian(harness, [0.1, 0.2])
    assert not response.success and response.message.startswith("no model")
    harness.publish_description(TWO_LINK)
    assert harness.spin_until(lambda: call_jacobian(harness, [0.1, 0.2]).success, timeout=10)
    # An invalid description on the topic is refused; the old model stays.
    harness.publish_description("<robot name='broken'><link name='a'/>")
    harness.spin_until(lambda: False, timeout=0.5)
    assert call_jacobian(harness, [0.1, 0.2]).success
    # A new valid one replaces the model.
    harness.publish_description(longer_two_link(2.0))

    def moved():
        response = call_jacobian(harness, [0.0, 0.0])
        return response.success and response.tip_pose.position.x == pytest.approx(4.0)
    assert harness.spin_until(moved, timeout=10)


def set_parameters(h, **values):
    request = SetParameters.Request()
    for name, value in values.items():
        parameter = Parameter(name, value=value)
        request.parameters.append(parameter.to_parameter_msg())
    response = h.call(SetParameters, "manip_dynamics/set_parameters", request)
    return response.results


def test_parameter_reload_applies_or_refuses_with_reason(harness):
    start_node(harness, robot_description=TWO_LINK)
    [result] = set_parameters(harness, robot_description=longer_two_link(2.0))
    assert result.successful
    assert call_jacobian(harness, [0.0, 0.0]).tip_pose.position.x == pytest.approx(4.0)
    [result] = set_parameters(harness, robot_description="<robot name='x'>")
    assert not result.successful and "not well-formed XML" in result.reason
    [result] = set_parameters(harness, tip_link="nowhere")
    assert not result.successful and "tip_link" in result.reason
    [result] = set_parameters(harness, gravity=[0.0, 1.0])
    assert not result.successful and "gravity: expected 3 values" in result.reason
    [result] = set_parameters(harness, actuator_inertia=[1.0, 2.0, 3.0])
    assert not result.successful and "actuator_inertia: expected 2 values" in result.reason
    # Every refusal left the model as it was.
    assert call_jacobian(harness, [0.0, 0.0]).tip_pose.position.x == pytest.approx(4.0)
    [result] = set_parameters(harness, tip_link="link2")
    assert result.successful
    assert call_jacobian(harness, [0.0, 0.0]).tip_pose.position.x == pytest.approx(2.0)


def test_two_namespaced_nodes_serve_their_own_robot():
    first, second = Harness(), Harness()
    try:
        start_node(first, robot_description=TWO_LINK)
        start_node(second, robot_description=longer_two_link(3.0))
        assert call_jacobian(first, [0.0, 0.0]).tip_pose.position.x == pytest.approx(2.0)
        assert call_jacobian(second, [0.0, 0.0]).tip_pose.position.x == pytest.approx(6.0)
    finally:
        first.close()
        second.close()


def _installed_executable():
    from ament_index_python.packages import get_package_prefix

    path = os.path.join(get_package_prefix("manip_dynamics"), "lib", "manip_dynamics",
                        "manip_dynamics_node")
    assert os.access(path, os.X_OK), f"not installed: {path} (run make test, it builds)"
    return path


def test_installed_executable_in_a_subprocess(harness, tmp_path):
    params = tmp_path / "params.yaml"
    indented = "\n".join("      " + line for line in TWO_LINK.splitlines())
    params.write_text("/**:\n  ros__parameters:\n    robot_description: |\n"
                      f"{indented}\n    gravity: [0.0, -9.80665, 0.0]\n")
    process = subprocess.Popen(
        [_installed_executable(), "--ros-args", "-r", f"__ns:={harness.namespace}",
         "--params-file", str(params)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        gravity = harness.listen(JointState, "manip_dynamics/gravity_torques")
        publish_until(harness, joint_state(["joint1", "joint2"], [0.0, 0.0]), [gravity],
                      timeout=30)
        np.testing.assert_allclose(gravity[-1].effort, [3 * G, G], atol=1e-9)
        response = call_jacobian(harness, [0.5, 0.5])
        assert response.success, response.message
    finally:
        output, stopped = interrupt(process)
        if not stopped:
            pytest.fail(f"node did not stop on SIGINT:\n{output}")
    assert process.returncode == 0, output
    assert "Traceback" not in output, output


# ------------------------------------------------------- the shipped PUMA 560

PUMA = config_text("puma560.urdf")
PUMA_JOINTS = [f"joint{i}" for i in range(1, 7)]


def test_notes_camera_on_link5_to_t6_by_frame_names_on_the_puma(harness):
    start_node(harness, robot_description=PUMA, tip_link="tool0")
    # At q6 = π/2 the PUMA's camera_link and tool0, seen from link5, stand as the notes' CAM and
    # A6 (with its p_z = 8), in m instead of cm: T = CAM⁻¹·A6 has p = (0.02, 0, 0.05).
    q = [0.1, 0.7, -0.4, 0.3, 0.5, math.pi / 2]
    seen = arm_of(harness, PUMA_JOINTS).transform_differential_motion(
        [-0.01, 0.01, 0.0, 0.0, 0.0, 0.1], source_frame="camera_link", target_frame="tool0", q=q)
    # By hand (see the explicit-transform test): ᵀ⁶d = (-1.2, 0, 1) cm, ᵀ⁶δ = (0, 0.1, 0).
    np.testing.assert_allclose(seen.motion, [-0.012, 0, 0.01, 0, 0.1, 0], atol=1e-12)


def test_near_singular_flag_at_the_puma_wrist_singularity(harness):
    start_node(harness, robot_description=PUMA, tip_link="tool0")
    arm = arm_of(harness, PUMA_JOINTS)
    twist = [0.05, 0.0, 0.0, 0.0, 0.0, 0.0]
    rates = arm.twist_to_joint_velocities(twist, q=[0.3, 0.8, -0.8, 0.2, 0.6, 0.1], damping=0.01)
    assert not rates.near_singular
    # q5 = 0 lines up the axes of joints 4 and 6: J loses rank.
    rates = arm.twist_to_joint_velocities(twist, q=[0.3, 0.8, -0.8, 0.2, 0.0, 0.1], damping=0.01)
    assert rates.near_singular
    assert rates.manipulability == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.isfinite(rates.velocities))


def test_commanding_the_camera_twist_on_the_puma(harness):
    """The camera's own twist, about a point in front of it: J_camera q̇ = the twist."""
    start_node(harness, robot_description=PUMA, tip_link="tool0")
    model = Model.from_urdf(PUMA, tip_link="tool0")
    q, point = np.array([0.3, 0.8, -0.8, 0.2, 0.6, 0.1]), np.array([0.0, 0.0, 0.1])
    J = kin.jacobian(model, q, "camera_link", "camera_link", point)
    twist = J @ [0.1, -0.2, 0.3, 0.1, 0.2, 0.0]  # one the camera (on link 5) can make
    rates = arm_of(harness, PUMA_JOINTS).twist_to_joint_velocities(
        twist, axes="camera_link", q=q, tip_frame="camera_link", point=point)
    np.testing.assert_allclose(J @ rates.velocities, twist, atol=1e-9)


@pytest.mark.parametrize("name", ["manip_dynamics.yaml", "puma560.yaml"])
def test_shipped_parameter_files_load(name):
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, args=["--ros-args", "--params-file",
                                      os.path.join(os.path.dirname(os.path.dirname(
                                          os.path.abspath(__file__))), "config", name)])
    try:
        node = ManipDynamicsNode(context=context)
        values = {p: node.get_parameter(p).value for p in parameters.NAMES}
        node.destroy_node()
    finally:
        context.try_shutdown()
    assert list(values["gravity"]) == [0.0, 0.0, -9.80665]
    if name == "puma560.yaml":
        assert values["tip_link"] == "tool0"
        # The PUMA by itself: the shipped URDF, found through the ament index.
        assert values["robot_description_file"] == "package://manip_dynamics/config/puma560.urdf"
        assert list(values["actuator_inertia"]) == [0.7840, 2.3248, 0.5769, 0.1908, 0.1707,
                                                    0.1941]
        Model.from_urdf(PUMA, values["base_link"], values["tip_link"])  # the pair fits
    else:
        assert values["tip_link"] == "" and list(values["actuator_inertia"]) == []
    # Every declared parameter is documented in the generic file.
    assert all(p in config_text("manip_dynamics.yaml") for p in values)


# ------------------------------------------- robot_description_file, xacro, start-up


def tip_x(h):
    response = call_jacobian(h, [0.0, 0.0])
    assert response.success, response.message
    return response.tip_pose.position.x


def test_start_up_says_where_the_model_comes_from_or_what_it_waits_on(harness, capfd):
    start_node(harness)
    err = capfd.readouterr().err
    assert f"waiting for a URDF on {harness.namespace}/robot_description" in err, err
    assert "robot_description_file" in err, err  # the parameter that would give one
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config",
                        "two_link_planar.urdf")
    second = Harness()
    try:
        start_node(second, robot_description_file=path)
        err = capfd.readouterr().err
        assert f"model from file '{path}' ({path}): 'two_link_planar'" in err, err
    finally:
        second.close()


def test_description_file_precedence_reload_and_refusals(harness, tmp_path):
    first = tmp_path / "two_link.urdf"
    first.write_text(TWO_LINK)
    longer = tmp_path / "longer.urdf"
    longer.write_text(longer_two_link(2.0))
    start_node(harness, robot_description_file=str(first))
    assert tip_x(harness) == pytest.approx(2.0)
    # The file wins over the topic.
    harness.publish_description(longer_two_link(3.0))
    harness.spin_until(lambda: False, timeout=0.5)
    assert tip_x(harness) == pytest.approx(2.0)
    # A changed location (a file:// URI) reloads.
    [result] = set_parameters(harness, robot_description_file=longer.as_uri())
    assert result.successful, result.reason
    assert tip_x(harness) == pytest.approx(4.0)
    # Missing, unreadable, not a URDF: refused with the path and the reason; the model stays.
    unreadable = tmp_path / "locked.urdf"
    unreadable.write_text(TWO_LINK)
    unreadable.chmod(0)
    for location, words in [
            ("/no/such/arm.urdf", "'/no/such/arm.urdf': cannot read it: No such file or "
                                  "directory"),
            (str(tmp_path), "Is a directory"),
            (str(unreadable), "cannot read it: Permission denied"),
            ("package://manip_dynamics/config/puma560.yaml", "puma560.yaml"),
    ]:
        if "Permission" in words and os.access(unreadable, os.R_OK):
            continue  # running as root: every file is readable
        [result] = set_parameters(harness, robot_description_file=location)
        assert not result.successful and "robot_description_file" in result.reason, location
        assert words in result.reason, result.reason
        assert tip_x(harness) == pytest.approx(4.0)
    # The XML parameter wins over the file.
    [result] = set_parameters(harness, robot_description=TWO_LINK)
    assert result.successful, result.reason
    assert tip_x(harness) == pytest.approx(2.0)
    # A file path where XML is expected is named as such.
    [result] = set_parameters(harness, robot_description=str(longer))
    assert not result.successful
    assert "looks like a file path: use robot_description_file" in result.reason
    # Emptying the XML goes back to the file (it is read again).
    [result] = set_parameters(harness, robot_description="")
    assert result.successful, result.reason
    assert tip_x(harness) == pytest.approx(4.0)
    # Emptying the file too: the node listens to the topic again and takes its description.
    [result] = set_parameters(harness, robot_description_file="")
    assert result.successful, result.reason
    assert harness.spin_until(lambda: tip_x(harness) == pytest.approx(6.0), timeout=10)


def test_xacro_file_and_arguments_reload_atomically(harness):
    start_node(harness, robot_description_file="package://manip_dynamics/config/"
                                               "puma560.urdf.xacro",
               xacro_arguments=["tool_length:=0.1"], tip_link="tool0")

    def tool_z():
        request = ComputeJacobian.Request(joint_state=joint_state(PUMA_JOINTS, [0.0] * 6))
        response = harness.call(ComputeJacobian, "manip_dynamics/compute_jacobian", request)
        assert response.success, response.message
        return response.tip_pose.position.z

    model = Model.from_urdf(PUMA, tip_link="tool0")  # tool_length 0.08
    shipped = kin.forward_kinematics(model, np.zeros(6)).tip[2, 3]
    assert tool_z() == pytest.approx(shipped + 0.02, abs=1e-12)  # tool0 along z at q = 0
    [result] = set_parameters(harness, xacro_arguments=["tool_length:=0.2"])
    assert result.successful, result.reason
    assert tool_z() == pytest.approx(shipped + 0.12, abs=1e-12)
    [result] = set_parameters(harness, xacro_arguments=["tool_length"])
    assert not result.successful
    assert "xacro_arguments[0]: expected 'name:=value'" in result.reason
    [result] = set_parameters(harness, xacro_arguments=["tool_length:=${nowhere}"])
    assert not result.successful and "xacro" in result.reason, result.reason
    assert "puma560.urdf.xacro" in result.reason, result.reason
    assert tool_z() == pytest.approx(shipped + 0.12, abs=1e-12)


def test_a_shorter_chain_with_actuator_inertia_says_how(harness):
    start_node(harness, robot_description=PUMA, tip_link="tool0",
               actuator_inertia=[0.7840, 2.3248, 0.5769, 0.1908, 0.1707, 0.1941])
    [result] = set_parameters(harness, tip_link="camera_link")  # 5 joints
    assert not result.successful
    assert "actuator_inertia: expected 5 values" in result.reason, result.reason
    assert "in one set_parameters_atomically call, or set actuator_inertia to [] first" \
        in result.reason, result.reason
    # As the message says: both in one atomic call ...
    request = SetParametersAtomically.Request(parameters=[
        Parameter("tip_link", value="camera_link").to_parameter_msg(),
        Parameter("actuator_inertia", value=[0.7840, 2.3248, 0.5769, 0.1908, 0.1707])
        .to_parameter_msg()])
    response = harness.call(SetParametersAtomically, "manip_dynamics/set_parameters_atomically",
                            request)
    assert response.result.successful, response.result.reason
    assert call_puma_jacobian(harness).jacobian.tip_frame == "camera_link"
    # ... or an empty actuator_inertia first (typed: a bare [] would be a byte array).
    empty = Parameter("actuator_inertia", Parameter.Type.DOUBLE_ARRAY, [])
    request = SetParameters.Request(parameters=[
        empty.to_parameter_msg(), Parameter("tip_link", value="tool0").to_parameter_msg()])
    results = harness.call(SetParameters, "manip_dynamics/set_parameters", request).results
    assert all(r.successful for r in results), [r.reason for r in results]
    assert call_puma_jacobian(harness).jacobian.tip_frame == "tool0"


def call_puma_jacobian(h):
    request = ComputeJacobian.Request(joint_state=joint_state(PUMA_JOINTS, [0.1] * 6))
    response = h.call(ComputeJacobian, "manip_dynamics/compute_jacobian", request)
    assert response.success, response.message
    return response


def test_joint_states_warnings_are_throttled_per_reason(harness, capfd):
    start_node(harness, robot_description=TWO_LINK)
    publisher = harness.client.create_publisher(JointState, "joint_states", 10)
    assert harness.spin_until(lambda: publisher.get_subscription_count() > 0)
    bad = [joint_state(["joint1", "joint2"], [0.1, float("nan")]),
           joint_state(["joint1", "joint2"], [0.1, 0.2], [1.0]),
           joint_state(["joint1", "joint2", "joint1"], [0.1, 0.2, 0.3])]
    wanted = ["got nan for joint 'joint2' (index 1)", "velocity: expected 0 or 2",
              "'joint1' appears twice"]
    log = ""
    for _ in range(20):
        for msg in bad:
            publisher.publish(msg)
            harness.spin_until(lambda: False, timeout=0.05)
        log += capfd.readouterr().err
        if all(words in log for words in wanted):
            break
    assert all(words in log for words in wanted), log
    # Each reason once in the period, however often it came.
    assert all(log.count(words) == 1 for words in wanted), log


def test_a_refused_parameter_is_named_first_with_a_file_sourced_model(harness):
    """Issue item 8: a refusal names the parameter it is about first, whatever the source.

    With the model from robot_description_file, observer_gain -1 was refused with a long
    "robot_description_file '...' (...): " prefix before "observer_gain".
    """
    start_node(harness, robot_description_file="package://manip_dynamics/config/puma560.urdf",
               tip_link="tool0")
    [result] = set_parameters(harness, observer_gain=-1.0)
    assert not result.successful
    assert result.reason.startswith("observer_gain"), result.reason
