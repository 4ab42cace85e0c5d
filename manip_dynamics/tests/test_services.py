"""The node's services and outputs as plain functions: real messages, no DDS, no node.

Each service function of manip_dynamics.ros.services is called on a robot built by
build_robot from a shipped URDF (the notes' two-link arm, the PUMA 560), with real
request and response messages: values against closed forms derived by hand (two-link)
or the library (PUMA), and every kind of refusal with its message.
"""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from manip_dynamics_interfaces.srv import (ComputeDynamics, ComputeJacobian, InverseDynamics,
                                           TransformDifferentialMotion, TwistToJointVelocities)
from sensor_msgs.msg import JointState

from manip_dynamics import differential
from manip_dynamics import kinematics as kin
from manip_dynamics.rotations import quaternion_from_matrix
from manip_dynamics.ros import outputs, parameters, services
from manip_dynamics.ros.model_state import (build_robot, description_source, read_file,
                                            with_warm_up_samples)
from ros_helpers import config_text

G = 9.80665
TWO_LINK = config_text("two_link_planar.urdf")
PUMA = config_text("puma560.urdf")
PUMA_JOINTS = [f"joint{i}" for i in range(1, 7)]
PUMA_INERTIA = [0.7840, 2.3248, 0.5769, 0.1908, 0.1707, 0.1941]  # as config/puma560.yaml


def robot_of(xml, **values):
    return build_robot(xml, "parameter", dict(parameters.defaults(), **values))


@pytest.fixture(scope="module")
def two_link():
    return robot_of(TWO_LINK, gravity=[0.0, -G, 0.0], actuator_inertia=[0.1, 0.2])


@pytest.fixture(scope="module")
def puma():
    return robot_of(PUMA, tip_link="tool0", actuator_inertia=PUMA_INERTIA)


def joint_state(names, positions, velocities=(), stamp_sec=0):
    msg = JointState(name=list(names), position=[float(v) for v in positions],
                     velocity=[float(v) for v in velocities])
    msg.header.stamp.sec = stamp_sec
    return msg


def call(function, robot, latest, request):
    """Return the response of a service function, answered as the node answers it."""
    srv_type = next(s.type for s in services.SERVICES if s.function is function)
    response = srv_type.Response()
    assert services.answer(function, robot, latest, request, response) is None
    return response


def refusal(function, robot, latest, request):
    response = call(function, robot, latest, request)
    assert not response.success
    return response.message


def motion(msg):
    return [msg.linear.x, msg.linear.y, msg.linear.z, msg.angular.x, msg.angular.y,
            msg.angular.z]


def two_link_jacobian(q1, q2):
    """6x2 base-axes Jacobian of the two-link tip, by hand: [z × (p - p_i); z] per joint."""
    c1, s1, c12, s12 = math.cos(q1), math.sin(q1), math.cos(q1 + q2), math.sin(q1 + q2)
    return np.array([[-(s1 + s12), -s12], [c1 + c12, c12], [0, 0], [0, 0], [0, 0], [1, 1]])


# ------------------------------------------------------------------ compute_jacobian


def test_compute_jacobian_two_link_by_hand(two_link):
    q1, q2 = 0.4, 1.1
    request = ComputeJacobian.Request(joint_state=joint_state(["joint2", "joint1"], [q2, q1],
                                                              stamp_sec=7))
    response = call(services.compute_jacobian, two_link, None, request)
    assert response.success, response.message
    J = np.reshape(response.jacobian.data, (6, 2))
    np.testing.assert_allclose(J, two_link_jacobian(q1, q2), atol=1e-12)
    assert response.jacobian.header.frame_id == "base_link"
    assert response.jacobian.header.stamp.sec == 7
    assert (response.jacobian.base_frame, response.jacobian.tip_frame) == ("base_link", "tool")
    assert list(response.jacobian.joint_names) == ["joint1", "joint2"]
    p = response.tip_pose.position
    assert (p.x, p.y, p.z) == pytest.approx((math.cos(q1) + math.cos(q1 + q2),
                                             math.sin(q1) + math.sin(q1 + q2), 0.0))
    # |det J_xy| = |sin q2| for unit links; the service's measure of the 6x2 J is finite.
    assert math.isfinite(response.jacobian.manipulability)


def test_compute_jacobian_tool_axes_and_point_on_the_puma(puma):
    q = np.array([0.1, 0.7, -0.4, 0.3, 0.5, 0.2])
    request = ComputeJacobian.Request(tip_frame="link5", reference_frame="tool0")
    request.reference_point.x = 0.05
    latest = joint_state(PUMA_JOINTS, q)
    response = call(services.compute_jacobian, puma, latest, request)  # the latest: empty state
    assert response.success, response.message
    np.testing.assert_allclose(np.reshape(response.jacobian.data, (6, 6)),
                               kin.jacobian(puma.model, q, "link5", "tool0", [0.05, 0, 0]),
                               atol=1e-12)
    assert response.jacobian.header.frame_id == "tool0"


@pytest.mark.parametrize("fields, latest, words", [
    ({}, None, "joint_state: empty, and no joint_states received yet"),
    ({"tip_frame": "nowhere"}, True, "tip_frame: expected a frame of the chain"),
    ({"reference_frame": "link9"}, True, "reference_frame: expected a frame of the chain"),
    ({"reference_point": {"y": math.nan}}, True,
     "reference_point: expected finite values, got nan at index (1,)"),
    ({"reference_point": {"x": 1e308, "y": 1e308, "z": 1e308}}, True,
     "reference_point: 1.73e+308 m from the origin of 'tool' is too far: the Jacobian is "
     "finite but its manipulability"),
    ({"joint_state": joint_state(["joint1"], [0.1])}, None,
     "joint_state.name: expected every chain joint, missing ['joint2']"),
], ids=["no_state", "tip_frame", "reference_frame", "nan_point", "huge_point", "missing_joint"])
def test_compute_jacobian_refusals(two_link, fields, latest, words):
    request = ComputeJacobian.Request()
    for name, value in fields.items():
        if name == "reference_point":
            for axis, v in value.items():
                setattr(request.reference_point, axis, v)
        else:
            setattr(request, name, value)
    latest = joint_state(["joint1", "joint2"], [0.1, 0.2]) if latest else None
    assert words in refusal(services.compute_jacobian, two_link, latest, request)


# ----------------------------------------------------- transform_differential_motion


def test_transform_differential_motion_notes_camera_example(two_link):
    cam = np.array([[0, 0, -1, 5], [0, -1, 0, 0], [-1, 0, 0, 10], [0, 0, 0, 1.0]])
    a6 = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 8], [0, 0, 0, 1.0]])
    T = differential.relative_pose(cam, a6)
    request = TransformDifferentialMotion.Request()
    request.motion.linear.x, request.motion.linear.y, request.motion.angular.z = -1.0, 1.0, 0.1
    t = request.transform
    t.translation.x, t.translation.y, t.translation.z = T[:3, 3].tolist()
    (t.rotation.x, t.rotation.y, t.rotation.z,
     t.rotation.w) = quaternion_from_matrix(T[:3, :3]).tolist()
    response = call(services.transform_differential_motion, two_link, None, request)
    assert response.success, response.message
    # By hand (test_node.py has the derivation): ᵀ⁶d = (-1.2, 0, 1), ᵀ⁶δ = (0, 0.1, 0).
    np.testing.assert_allclose(motion(response.motion), [-1.2, 0, 1, 0, 0.1, 0], atol=1e-12)
    np.testing.assert_allclose(np.reshape(response.delta_target, (4, 4)),
                               [[0, 0, 0.1, -1.2], [0, 0, 0, 0], [-0.1, 0, 0, 1], [0, 0, 0, 0]],
                               atol=1e-12)
    np.testing.assert_allclose(np.reshape(response.motion_transform, (6, 6))
                               @ [-1, 1, 0, 0, 0, 0.1], [-1.2, 0, 1, 0, 0.1, 0], atol=1e-12)


def test_transform_differential_motion_by_frame_names_on_the_puma(puma):
    q = np.array([0.2, -0.5, 0.9, 0.1, 0.6, -0.3])
    request = TransformDifferentialMotion.Request(source_frame="camera_link",
                                                  target_frame="tool0",
                                                  joint_state=joint_state(PUMA_JOINTS, q))
    request.motion.linear.y, request.motion.angular.x = 0.02, 0.1
    response = call(services.transform_differential_motion, puma, None, request)
    assert response.success, response.message
    T = kin.pose_between(puma.model, q, "camera_link", "tool0")
    np.testing.assert_allclose(motion(response.motion),
                               differential.transform_motion([0, 0.02, 0, 0.1, 0, 0], T),
                               atol=1e-12)


@pytest.mark.parametrize("fields, words", [
    ({"source_frame": "link1"}, "target_frame: empty while the other frame is named"),
    ({"target_frame": "link1"}, "source_frame: empty while the other frame is named"),
    ({"source_frame": "nowhere", "target_frame": "tool"}, "source_frame: expected a frame"),
    ({"source_frame": "link1", "target_frame": "tool"},
     "joint_state: empty, and no joint_states received yet"),
    ({"rotation_w": 0.5}, "transform.rotation: expected a unit quaternion, got norm 0.5"),
    ({"angular_y": math.nan}, "motion.angular: expected finite values"),
    ({"translation_x": 1e300, "angular_z": 1e300},
     "motion: the result is not finite (an input is too large)"),
], ids=["target_empty", "source_empty", "unknown_source", "no_state", "quaternion", "nan_motion",
        "huge"])
def test_transform_differential_motion_refusals(two_link, fields, words):
    request = TransformDifferentialMotion.Request()
    for name, value in fields.items():
        if name == "rotation_w":
            request.transform.rotation.w = value
        elif name == "translation_x":
            request.transform.translation.x = value
        elif name.startswith("angular_"):
            setattr(request.motion.angular, name[-1], value)
        else:
            setattr(request, name, value)
    assert words in refusal(services.transform_differential_motion, two_link, None, request)


def test_frame_names_and_an_explicit_transform_are_refused_as_ambiguous(two_link):
    request = TransformDifferentialMotion.Request(source_frame="link2", target_frame="tool")
    request.transform.translation.x = 1.0
    assert "transform: given (not the identity) while source_frame and target_frame are " \
        "named too, which is ambiguous" in refusal(services.transform_differential_motion,
                                                   two_link, None, request)
    request.transform.translation.x = 0.0  # the default transform with the names: the names
    assert call(services.transform_differential_motion, two_link, None, request).success


def test_rigidly_connected_frames_need_no_joint_state(two_link):
    request = TransformDifferentialMotion.Request(source_frame="link2", target_frame="tool")
    request.motion.linear.x, request.motion.angular.z = 0.01, 0.02
    response = call(services.transform_differential_motion, two_link, None, request)
    assert response.success, response.message
    # tool = link2 shifted 1 m along x: ᵀd = δ×p + d = (0.01, 0.02, 0), ᵀδ = δ.
    np.testing.assert_allclose(motion(response.motion), [0.01, 0.02, 0, 0, 0, 0.02],
                               atol=1e-15)


# ------------------------------------------------------------ twist_to_joint_velocities


def test_twist_to_joint_velocities_notes_inverse(two_link):
    t1, t2, xdot, ydot = math.pi / 4, -math.pi / 2, 0.3, -0.2
    s2, c12, s12 = math.sin(t2), math.cos(t1 + t2), math.sin(t1 + t2)
    rate1 = (c12 * xdot + s12 * ydot) / s2   # the notes' closed-form inverse
    rate2 = (-(math.cos(t1) + c12) * xdot - (math.sin(t1) + s12) * ydot) / s2
    request = TwistToJointVelocities.Request(joint_state=joint_state(["joint1", "joint2"],
                                                                     [t1, t2]))
    request.twist.twist.linear.x, request.twist.twist.linear.y = xdot, ydot
    request.twist.twist.angular.z = rate1 + rate2
    response = call(services.twist_to_joint_velocities, two_link, None, request)
    assert response.success, response.message
    assert list(response.joint_names) == ["joint1", "joint2"]
    np.testing.assert_allclose(response.velocities, [rate1, rate2], atol=1e-12)
    assert not response.near_singular


def test_twist_to_joint_velocities_flags_the_puma_wrist_singularity(puma):
    request = TwistToJointVelocities.Request(damping=0.01)
    request.twist.twist.linear.x = 0.1
    latest = joint_state(PUMA_JOINTS, [0.3, 0.8, -0.8, 0.2, 0.0, 0.1])  # q5 = 0
    response = call(services.twist_to_joint_velocities, puma, latest, request)
    assert response.success and response.near_singular
    assert response.manipulability == pytest.approx(0.0, abs=1e-12)


def test_twist_to_joint_velocities_commands_the_camera_on_the_puma(puma):
    """tip_frame camera_link, its own axes, about a point: J_camera q̇ = the twist asked."""
    q = np.array([0.3, 0.8, -0.8, 0.2, 0.6, 0.1])
    point = [0.0, 0.0, 0.1]
    request = TwistToJointVelocities.Request(joint_state=joint_state(PUMA_JOINTS, q),
                                             tip_frame="camera_link")
    request.twist.header.frame_id = "camera_link"
    request.reference_point.x, request.reference_point.y, request.reference_point.z = point
    # camera_link is fixed to link5: joint 6 does not move it, so J_camera (6x6) has rank 5
    # and damped least squares gives the minimum-norm q̇; the twist asked is reachable only
    # in J's range: ask one that is (J of a chosen q̇) and check J q̇ reproduces it.
    J = kin.jacobian(puma.model, q, "camera_link", "camera_link", np.array(point))
    reachable = J @ np.array([0.1, -0.2, 0.3, 0.1, 0.2, 0.0])
    (request.twist.twist.linear.x, request.twist.twist.linear.y, request.twist.twist.linear.z,
     request.twist.twist.angular.x, request.twist.twist.angular.y,
     request.twist.twist.angular.z) = reachable.tolist()
    response = call(services.twist_to_joint_velocities, puma, None, request)
    assert response.success, response.message
    np.testing.assert_allclose(J @ np.array(response.velocities), reachable, atol=1e-9)
    assert response.velocities[5] == pytest.approx(0.0, abs=1e-9)  # joint 6 moves no camera
    # The tool's twist from the same q̇ is not the camera's: the frame was really used.
    J_tool = kin.jacobian(puma.model, q, "tool0", "tool0")
    assert not np.allclose(J_tool @ np.array(response.velocities), reachable, atol=1e-3)


def test_twist_to_joint_velocities_unknown_tip_frame_is_named(puma):
    request = TwistToJointVelocities.Request(joint_state=joint_state(PUMA_JOINTS, [0.1] * 6),
                                             tip_frame="nowhere")
    assert "tip_frame: expected a frame of the chain" in refusal(
        services.twist_to_joint_velocities, puma, None, request)


@pytest.mark.parametrize("damping, frame, linear_x, words", [
    (-0.1, "", 0.0, "damping: expected a finite value >= 0, got -0.1"),
    (math.nan, "", 0.0, "damping: expected a finite value >= 0, got nan"),
    (0.0, "nowhere", 0.0, "twist.header.frame_id: expected a frame of the chain"),
    (0.0, "", math.inf, "twist.twist.linear: expected finite values"),
], ids=["negative_damping", "nan_damping", "unknown_frame", "inf_twist"])
def test_twist_to_joint_velocities_refusals(two_link, damping, frame, linear_x, words):
    request = TwistToJointVelocities.Request(damping=damping,
                                             joint_state=joint_state(["joint1", "joint2"],
                                                                     [0.1, 0.2]))
    request.twist.header.frame_id = frame
    request.twist.twist.linear.x = linear_x
    assert words in refusal(services.twist_to_joint_velocities, two_link, None, request)


# ------------------------------------------------------------------- inverse_dynamics


def two_link_dynamics(q, qd):
    """Closed forms for l = m = 1, gravity along -y: D(q), h(q, q̇), g(q)."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    D = np.array([[3 + 2 * c2, 1 + c2], [1 + c2, 1.0]])
    h = np.array([-s2 * (2 * qd[0] * qd[1] + qd[1] ** 2), s2 * qd[0] ** 2])
    g = G * np.array([2 * math.cos(q[0]) + math.cos(q.sum()), math.cos(q.sum())])
    return D, h, g


def test_inverse_dynamics_in_the_request_order(two_link):
    q, qd, qdd = np.array([0.3, 0.9]), np.array([0.4, -0.6]), np.array([1.5, -0.5])
    request = InverseDynamics.Request(joint_names=["joint2", "joint1"],
                                      positions=q[::-1].tolist(), velocities=qd[::-1].tolist(),
                                      accelerations=qdd[::-1].tolist())
    request.tip_wrench.force.y = 2.0
    response = call(services.inverse_dynamics, two_link, None, request)
    assert response.success, response.message
    D, h, g = two_link_dynamics(q, qd)
    external = two_link_jacobian(*q).T @ [0, 2.0, 0, 0, 0, 0]
    inertial = D @ qdd + np.array([0.1, 0.2]) * qdd  # actuator inertia of the parameters
    rev = [1, 0]
    assert list(response.joint_names) == ["joint2", "joint1"]
    np.testing.assert_allclose(response.inertial_efforts, inertial[rev], atol=1e-9)
    np.testing.assert_allclose(response.velocity_efforts, h[rev], atol=1e-9)
    np.testing.assert_allclose(response.gravity_efforts, g[rev], atol=1e-9)
    np.testing.assert_allclose(response.external_efforts, external[rev], atol=1e-9)
    np.testing.assert_allclose(response.efforts, (inertial + h + g + external)[rev], atol=1e-9)
    np.testing.assert_allclose(np.reshape(response.mass_matrix, (2, 2)), D[np.ix_(rev, rev)],
                               atol=1e-9)


def test_inverse_dynamics_takes_positions_and_velocities_from_the_latest(two_link):
    q, qd = np.array([0.2, 0.4]), np.array([0.5, -0.25])
    latest = joint_state(["joint1", "joint2"], q, qd)
    response = call(services.inverse_dynamics, two_link, latest, InverseDynamics.Request())
    assert response.success, response.message
    D, h, g = two_link_dynamics(q, qd)
    np.testing.assert_allclose(response.efforts, h + g, atol=1e-9)  # q̈ = 0, no wrench


@pytest.mark.parametrize("fields, words", [
    ({"positions": []}, "positions: empty, and no joint_states received yet"),
    ({"positions": [0.1]},
     "positions: expected 2 values (one per joint, in joint_names order), got 1"),
    ({"velocities": [0.1, math.nan]}, "velocities: expected finite values, got nan at index "
                                      "1 (joint 'joint2')"),
    ({"accelerations": [1.0, 2.0, 3.0]}, "accelerations: expected 2 values"),
    ({"joint_names": ["joint1", "elbow"]}, "joint_names[1]: unknown joint 'elbow'"),
    ({"joint_names": ["joint1", "joint1"]}, "joint_names: joint 'joint1' appears twice"),
    ({"tip_wrench_frame": "link1"},
     "tip_wrench_frame: expected '' (base axes) or the tip frame 'tool', got 'link1'"),
    ({"velocities": [1e200, 1e200]}, "efforts: the result is not finite"),
], ids=["no_state", "short", "nan", "long", "unknown_joint", "twice", "wrench_frame", "huge"])
def test_inverse_dynamics_refusals(two_link, fields, words):
    request = InverseDynamics.Request(positions=[0.1, 0.2])
    for name, value in fields.items():
        setattr(request, name, value)
    assert words in refusal(services.inverse_dynamics, two_link, None, request)


# -------------------------------------------------------------------- answer, outputs


def test_a_bug_is_answered_as_an_internal_error(two_link):
    # The wrong response type: not a refusal but a bug, answered and returned for the log.
    response = ComputeJacobian.Response()
    error = services.answer(services.inverse_dynamics, two_link, None,
                            InverseDynamics.Request(positions=[0.1, 0.2]), response)
    assert error is not None and error.startswith("internal error: AttributeError")
    assert not response.success and response.message == error


def test_outputs_of_a_joint_state_in_publishing_order(two_link):
    q, qd = np.array([0.3, -0.7]), np.array([0.5, 0.25])
    everything = outputs.plan(dict.fromkeys(outputs.OUTPUTS, True))
    refused = []
    got = list(outputs.compute(two_link, q, qd, Time(sec=42), everything, refused))
    assert [name for name, _ in got] == list(outputs.OUTPUTS) and refused == []
    assert [name for name, _ in got][0] == "jacobian"
    msgs = dict(got)
    assert all(msg.header.stamp.sec == 42 for msg in msgs.values())
    J = two_link_jacobian(*q)
    np.testing.assert_allclose(np.reshape(msgs["jacobian"].data, (6, 2)), J, atol=1e-12)
    assert msgs["jacobian_tool"].header.frame_id == "tool"
    np.testing.assert_allclose(motion(msgs["ee_twist"].twist), J @ qd, atol=1e-12)
    p = msgs["ee_pose"].pose.position
    assert (p.x, p.y) == pytest.approx((math.cos(0.3) + math.cos(-0.4),
                                        math.sin(0.3) + math.sin(-0.4)))
    np.testing.assert_allclose(msgs["gravity_torques"].effort, two_link_dynamics(q, qd)[2],
                               atol=1e-9)
    # Without velocities the twists are left out; unwanted outputs are not computed.
    names = [name for name, _ in outputs.compute(two_link, q, None, Time(), everything, [])]
    assert names == [n for n in outputs.OUTPUTS if n not in outputs.VELOCITY_OUTPUTS]
    only_pose = outputs.plan({name: name == "ee_pose" for name in outputs.OUTPUTS})
    assert [name for name, _ in outputs.compute(two_link, q, qd, Time(), only_pose, [])] == \
        ["ee_pose"]


def prismatic_two_link():
    """The two-link arm with joint2 prismatic along x: a finite q can be absurdly far out."""
    prismatic = TWO_LINK.replace('<joint name="joint2" type="revolute">',
                                 '<joint name="joint2" type="prismatic">').replace(
        '<axis xyz="0 0 1"/>\n    <limit lower="-3.14159" upper="3.14159" effort="50" '
        'velocity="3"/>\n  </joint>\n  <link name="link2">',
        '<axis xyz="1 0 0"/>\n    <limit lower="-3.14159" upper="3.14159" effort="50" '
        'velocity="3"/>\n  </joint>\n  <link name="link2">')
    return robot_of(prismatic, gravity=[0.0, -G, 0.0])


def test_an_output_that_is_not_finite_is_refused_the_others_still_go():
    # A prismatic joint at 1e308 m: finite input, infinite gravity torque.
    robot = prismatic_two_link()
    assert robot.model.joint_names == ("joint1", "joint2")
    refused = []
    plan = outputs.plan(dict.fromkeys(outputs.OUTPUTS, True))
    names = [name for name, _ in outputs.compute(robot, np.array([0.5, 1e308]), None, Time(),
                                                 plan, refused)]
    assert "ee_pose" in names and "gravity_torques" not in names
    assert "gravity_torques: the result is not finite (an input is too large)" in refused


def test_overflowing_measures_from_a_far_joint_are_not_blamed_on_the_reference_point():
    """A prismatic joint at 1e160 m, reference point at the tip: the Jacobian is finite, its
    manipulability overflows. q is why, so the reply names the result, not the point."""
    robot = prismatic_two_link()
    request = ComputeJacobian.Request(joint_state=JointState(name=["joint1", "joint2"],
                                                             position=[0.5, 1e160]))
    response = ComputeJacobian.Response()
    assert services.answer(services.compute_jacobian, robot, None, request, response) is None
    assert not response.success
    assert response.message == "jacobian: the result is not finite (an input is too large)"


# ------------------------------------------------------------------ parameters, robot


@pytest.mark.parametrize("values, words", [
    ({"gravity": [0.0, 1.0]}, "gravity: expected 3 values, got 2"),
    ({"gravity": [0.0, math.nan, 1.0]}, "gravity: expected finite values, got nan at index (1,)"),
    ({"actuator_inertia": [0.1, -0.2]}, "actuator_inertia: expected values >= 0, got -0.2"),
    ({"actuator_inertia": [0.1, 0.2, 0.3]}, "actuator_inertia: expected 2 values (one per chain "
                                            "joint ['joint1', 'joint2']) or none, got 3; to "
                                            "change the chain, set base_link/tip_link and "
                                            "actuator_inertia (2 values, or []) in one "
                                            "set_parameters_atomically call, or set "
                                            "actuator_inertia to [] first"),
    ({"max_description_bytes": 0}, "max_description_bytes: expected a positive integer"),
    ({"max_description_bytes": 100}, "robot_description: 1"),  # "...bytes, above the limit"
    ({"xacro_arguments": ["tool_length=0.1"]}, "xacro_arguments[0]: expected 'name:=value'"),
    ({"tip_link": "link1", "base_link": "link1"}, "tip_link: the chain link1 -> link1 has no "
                                                  "moving joint"),
], ids=["gravity_length", "gravity_nan", "inertia_negative", "inertia_length", "max_bytes_zero",
        "max_bytes_small", "xacro_argument", "no_joint"])
def test_parameters_refused_by_build_robot(values, words):
    with pytest.raises(ValueError) as refused:
        robot_of(TWO_LINK, **values)
    assert words in str(refused.value)


def test_parameters_validated_without_a_model():
    assert list(parameters.validate(parameters.defaults())["gravity"]) == [0.0, 0.0, -9.80665]
    # The length of actuator_inertia needs a model; its sign does not.
    parameters.validate(dict(parameters.defaults(), actuator_inertia=[1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="actuator_inertia: expected values >= 0"):
        parameters.validate(dict(parameters.defaults(), actuator_inertia=[-1.0]))


def test_description_source_precedence():
    values = parameters.defaults()
    assert description_source(values) == ("topic", None)
    values["robot_description_file"] = "package://manip_dynamics/config/puma560.urdf"
    assert description_source(values) == ("file", values["robot_description_file"])
    values["robot_description"] = TWO_LINK
    assert description_source(values) == ("parameter", TWO_LINK)


def test_a_xacro_file_with_arguments_builds_the_robot():
    values = dict(parameters.defaults(), tip_link="tool0",
                  robot_description_file="package://manip_dynamics/config/puma560.urdf.xacro")
    robots = {}
    for length in (0.08, 0.18):
        values["xacro_arguments"] = [f"tool_length:={length}"]
        xml, path = read_file(values)
        assert path.endswith("share/manip_dynamics/config/puma560.urdf.xacro")
        robots[length] = build_robot(xml, "file", values, path)
        assert robots[length].origin == path
    # The tool is 0.1 m longer along tool0's z, wherever the arm stands.
    q = np.array([0.3, 0.8, -0.8, 0.2, 0.6, 0.1])
    T0, T1 = (kin.forward_kinematics(robots[k].model, q).tip for k in (0.08, 0.18))
    np.testing.assert_allclose(T1[:3, 3] - T0[:3, 3], 0.1 * T0[:3, 2], atol=1e-12)


@pytest.mark.parametrize("values, words", [
    ({"robot_description_file": "/no/such/puma.urdf"},
     "robot_description_file '/no/such/puma.urdf': cannot read it: No such file or directory"),
    ({"robot_description_file": "package://no_such_package/robot.urdf"},
     "package 'no_such_package' is not in the ament index"),
    ({"robot_description_file": "package://manip_dynamics/config/puma560.urdf",
      "xacro_arguments": ["a:=1"]}, "xacro_arguments: given, but robot_description_file"),
    ({"robot_description_file": "package://manip_dynamics/config/puma560.urdf.xacro",
      "xacro_arguments": ["tool_length:=$(arg nowhere)"]}, "xacro"),
    ({"robot_description_file": "package://manip_dynamics/config/puma560.urdf",
      "max_description_bytes": 1000},
     "above the limit of 1000 bytes (raise the parameter max_description_bytes"),
], ids=["missing", "unknown_package", "arguments_not_xacro", "xacro_error", "too_big"])
def test_description_files_refused_with_the_reason(values, words):
    with pytest.raises(ValueError) as refused:
        read_file(dict(parameters.defaults(), **values))
    assert words in str(refused.value)


def test_robot_parameters_as_the_services_use_them(two_link):
    np.testing.assert_array_equal(two_link.parameters["gravity"], [0.0, -G, 0.0])
    np.testing.assert_array_equal(two_link.parameters["actuator_inertia"], [0.1, 0.2])
    # Empty actuator inertia: zeros, one per joint.
    np.testing.assert_array_equal(robot_of(TWO_LINK).parameters["actuator_inertia"], [0, 0])


# ------------------------------------------------------------------ check_trajectory


def puma_trajectory(N=12, duration=1.5, seed=3):
    """Return (t, q, qd, qdd) (N,), (N, 6): a smooth PUMA move, its exact derivatives."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, N)
    a, w = rng.uniform(0.2, 0.6, 6), rng.uniform(1.0, 3.0, 6)
    q = a * np.sin(w * t[:, None])
    return t, q, a * w * np.cos(w * t[:, None]), -a * w * w * np.sin(w * t[:, None])


def check_request(t, q, qd=None, qdd=None, names=None, wrench=None, frame=""):
    """A CheckTrajectory request as the client builds it (columns in ``names`` order)."""
    from manip_dynamics.msg_adapters.client_messages import check_trajectory_request
    return check_trajectory_request(t, q, qd, qdd, names, wrench, frame)


SHUFFLE = [4, 0, 5, 2, 1, 3]  # request column k holds chain joint SHUFFLE[k]


@pytest.mark.parametrize("frame", ["", "tool0"], ids=["wrench_base_axes", "wrench_tool_axes"])
def test_check_trajectory_efforts_are_inverse_dynamics_point_by_point(puma, frame):
    t, q, qd, qdd = puma_trajectory()
    wrench = [3.0, -2.0, 15.0, 0.4, -0.3, 0.2]
    names = [PUMA_JOINTS[j] for j in SHUFFLE]
    request = check_request(t, q[:, SHUFFLE], qd[:, SHUFFLE], qdd[:, SHUFFLE], names, wrench,
                            frame)
    stamps = [(p.time_from_start.sec, p.time_from_start.nanosec)
              for p in request.trajectory.points]
    response = call(services.check_trajectory, puma, None, request)
    assert response.success, response.message
    out = response.trajectory
    assert list(out.joint_names) == PUMA_JOINTS  # chain order out
    assert [(p.time_from_start.sec, p.time_from_start.nanosec) for p in out.points] == stamps
    for i in (0, 5, 11):
        point = out.points[i]
        np.testing.assert_allclose(point.positions, q[i], atol=1e-15)
        np.testing.assert_allclose(point.velocities, qd[i], atol=1e-15)
        np.testing.assert_allclose(point.accelerations, qdd[i], atol=1e-15)
        id_request = InverseDynamics.Request(
            positions=q[i].tolist(), velocities=qd[i].tolist(), accelerations=qdd[i].tolist(),
            tip_wrench_frame=frame)
        f, m = id_request.tip_wrench.force, id_request.tip_wrench.torque
        f.x, f.y, f.z, m.x, m.y, m.z = wrench
        expected = call(services.inverse_dynamics, puma, None, id_request)
        assert expected.success, expected.message
        np.testing.assert_allclose(point.effort, expected.efforts, rtol=1e-12, atol=1e-9,
                                   err_msg=f"point {i}")
    assert len(response.peak_effort_ratio) == len(response.peak_velocity_ratio) == 6


def test_check_trajectory_computes_velocities_and_accelerations_from_positions(puma):
    from manip_dynamics import trajectory
    t, q, _, _ = puma_trajectory(N=30)
    response = call(services.check_trajectory, puma, None, check_request(t, q))
    assert response.success, response.message
    points = response.trajectory.points
    t = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in points]  # as sent
    qd, qdd = trajectory.derivatives(t, q)
    got = np.array([p.velocities for p in response.trajectory.points])
    np.testing.assert_allclose(got, qd, atol=1e-12)
    got = np.array([p.accelerations for p in response.trajectory.points])
    np.testing.assert_allclose(got, qdd, atol=1e-9)


def test_check_trajectory_too_fast_then_replayed_at_its_time_scale(puma):
    """A fast move violates; played time_scale times slower it is within, one limit at 1."""
    t, q, qd, qdd = puma_trajectory(N=40, duration=0.6, seed=5)
    k0 = 12.0  # make it fast: t -> t/k0
    t, qd, qdd = t / k0, qd * k0, qdd * k0 * k0
    fast = call(services.check_trajectory, puma, None, check_request(t, q, qd, qdd))
    assert fast.success, fast.message
    assert not fast.within_limits and fast.first_violation >= 0 and fast.violation
    k = fast.time_scale
    assert 1.0 < k < math.inf
    slow = call(services.check_trajectory, puma, None,
                check_request(t * k, q, qd / k, qdd / k ** 2))
    assert slow.success, slow.message
    assert slow.within_limits, slow.violation
    assert slow.time_scale == pytest.approx(1.0)
    binding = max(max(slow.peak_effort_ratio), max(slow.peak_velocity_ratio))
    assert binding == pytest.approx(1.0, abs=1e-6)


def refusal_request(case):
    t, q, qd, qdd = puma_trajectory(N=6)
    names = None
    if case == "no_points":
        request = check_request(t, q)
        request.trajectory.points = []
        return request
    if case in ("unknown", "missing", "repeated"):
        names = {"unknown": PUMA_JOINTS[:5] + ["joint9"], "missing": PUMA_JOINTS[:5] + [],
                 "repeated": PUMA_JOINTS[:5] + ["joint1"]}[case]
        q, qd, qdd = q[:, :len(names)], None, None
    request = check_request(t, q, qd, qdd, names)
    points = request.trajectory.points
    if case == "times":
        points[3].time_from_start = points[2].time_from_start
    elif case == "length":
        points[2].positions = points[2].positions[:5]
    elif case == "nan":
        points[4].velocities[1] = math.nan
    elif case == "some_velocities":
        for point in points[3:]:
            point.velocities = []
    elif case == "frame":
        request.tip_wrench_frame = "link3"
    elif case == "wrench":
        request.tip_wrench.force.y = math.inf
    return request


@pytest.mark.parametrize("case, words", [
    ("no_points", "trajectory.points: expected at least one point, got none"),
    ("times", "trajectory.points[3].time_from_start: expected times strictly increasing"),
    ("length", "trajectory.points[2].positions: expected 6 values (one per joint_names entry), "
               "got 5"),
    ("nan", "trajectory.points[4].velocities[1] (joint 'joint2'): expected a finite value, "
            "got nan"),
    ("unknown", "trajectory.joint_names"),
    ("missing", "trajectory.joint_names"),
    ("repeated", "trajectory.joint_names"),
    ("some_velocities", "trajectory.points[3].velocities: expected velocities in every point or "
                        "in none"),
    ("frame", "tip_wrench_frame: expected '' (base axes) or the tip frame 'tool0', got 'link3'"),
    ("wrench", "tip_wrench"),
])
def test_check_trajectory_refusals(puma, case, words):
    message = refusal(services.check_trajectory, puma, None, refusal_request(case))
    assert words in message, message
    if case in ("unknown", "missing", "repeated"):
        assert {"unknown": "joint9", "missing": "joint6", "repeated": "joint1"}[case] in message


# ------------------------------------------------------------------ compute_dynamics


@pytest.mark.parametrize("frame, axes", [("", ""), ("", "tool0"), ("link4", ""),
                                         ("camera_link", "link2")],
                         ids=["tip_base", "tip_tool", "link4_base", "camera_in_link2"])
def test_compute_dynamics_is_task_dynamics(puma, frame, axes):
    from manip_dynamics import task_space
    q = np.array([0.3, -0.6, 0.9, 0.4, 0.7, -0.2])
    qd = np.array([0.5, -0.3, 0.8, -1.1, 0.6, 0.9])
    request = ComputeDynamics.Request(tip_frame=frame, reference_frame=axes,
                                      joint_state=joint_state(PUMA_JOINTS[::-1], q[::-1],
                                                              qd[::-1], stamp_sec=4))
    response = call(services.compute_dynamics, puma, None, request)
    assert response.success, response.message
    expected = task_space.task_dynamics(puma.model, q, qd, frame or "tool0",
                                        axes or "base_link", puma.parameters["gravity"],
                                        PUMA_INERTIA)
    assert list(response.joint_names) == PUMA_JOINTS
    for field, shape in (("mass_matrix", (6, 6)), ("coriolis_matrix", (6, 6)),
                         ("velocity_efforts", (6,)), ("gravity_efforts", (6,)),
                         ("bias_acceleration", (6,)), ("task_inertia", (6, 6))):
        np.testing.assert_allclose(np.reshape(getattr(response, field), shape),
                                   getattr(expected, field), rtol=1e-12, atol=1e-12,
                                   err_msg=field)
    J = response.jacobian
    np.testing.assert_allclose(np.reshape(J.data, (6, 6)), expected.jacobian, atol=1e-14)
    assert (J.header.frame_id, J.tip_frame, J.base_frame) == (
        axes or "base_link", frame or "tool0", "base_link")
    assert J.header.stamp.sec == 4 and list(J.joint_names) == PUMA_JOINTS
    assert (J.reference_point.x, J.reference_point.y, J.reference_point.z) == (0.0, 0.0, 0.0)
    manipulability, condition = kin.jacobian_measures(expected.jacobian)
    assert J.manipulability == pytest.approx(manipulability)
    assert J.condition_number == pytest.approx(condition)
    assert response.message == expected.reason


def test_compute_dynamics_damped_task_inertia_is_said_and_succeeds(two_link):
    """Two joints cannot span six task-space rows: Λ is damped, the message says so."""
    latest = joint_state(["joint1", "joint2"], [0.4, 1.1])  # no velocities: zeros
    response = call(services.compute_dynamics, two_link, latest, ComputeDynamics.Request())
    assert response.success
    assert "task_inertia: damped inverse" in response.message
    assert "the chain has 2 joints" in response.message
    assert list(response.velocity_efforts) == [0.0, 0.0]
    assert list(response.bias_acceleration) == [0.0] * 6


@pytest.mark.parametrize("fields, latest, words", [
    ({}, None, "joint_state: empty, and no joint_states received yet"),
    ({"tip_frame": "nowhere"}, True, "tip_frame: expected a frame of the chain"),
    ({"reference_frame": "link9"}, True, "reference_frame: expected a frame of the chain"),
    ({"joint_state": joint_state(["joint1"], [0.1])}, None,
     "joint_state.name: expected every chain joint, missing ['joint2']"),
    ({"joint_state": joint_state(["joint1", "joint2"], [0.1, math.nan])}, None,
     "joint_state.position: expected finite values"),
], ids=["no_state", "tip_frame", "reference_frame", "missing_joint", "nan"])
def test_compute_dynamics_refusals(two_link, fields, latest, words):
    request = ComputeDynamics.Request(**fields)
    latest = joint_state(["joint1", "joint2"], [0.1, 0.2]) if latest else None
    assert words in refusal(services.compute_dynamics, two_link, latest, request)


@pytest.mark.parametrize("robot_name", ["two_link", "puma"])
def test_check_trajectory_warm_up_request_runs_the_whole_check(robot_name, request):
    """warm_up's request passes every check, so the kernels behind it are compiled then."""
    robot = request.getfixturevalue(robot_name)
    (warm,) = services.BY_NAME["check_trajectory"].warm_up(robot.model, None)
    response = call(services.check_trajectory, robot, None, warm)
    assert response.success, response.message
    assert len(response.trajectory.points) == 3
    assert any(response.trajectory.points[0].effort)  # the wrench and gravity act


@pytest.mark.parametrize("robot_name", ["two_link", "puma"])
def test_every_service_has_a_warm_up_request_that_is_answered_with_success(robot_name, request):
    """The last warm-up request of every entry passes every check: it reaches the kernels."""
    robot = request.getfixturevalue(robot_name)
    n = robot.model.n
    latest = joint_state(list(robot.model.joint_names), [0.0] * n)
    latest.velocity = [0.0] * n
    latest.effort = [0.0] * n
    robot = with_warm_up_samples(robot)  # as warm_up runs them
    for service in services.SERVICES:
        requests = service.warm_up(robot.model, latest)
        assert requests, service.name
        response = service.type.Response()
        assert services.answer(service.function, robot, latest, requests[-1], response) is None
        if service.name == "identify_payload":  # no load: it ran to the fit, then refused
            assert response.message.startswith(("fitted the mass", "not determined by")), \
                response.message
            continue
        assert response.success, f"{service.name}: {response.message}"


def test_max_trajectory_points_refuses_longer_trajectories_by_name():
    """check_trajectory and retime_trajectory: more points than the parameter, refused."""
    from manip_dynamics_interfaces.srv import RetimeTrajectory

    robot = robot_of(TWO_LINK, max_trajectory_points=3)
    t = np.linspace(0.0, 1.0, 4)
    q = np.stack([0.1 * t, 0.2 * t], axis=1)
    words = "trajectory.points: 4 points, more than max_trajectory_points = 3"
    assert refusal(services.check_trajectory, robot, None, check_request(t, q)) == words
    retime = RetimeTrajectory.Request()
    retime.trajectory = check_request(t, q).trajectory
    assert refusal(services.retime_trajectory, robot, None, retime) == \
        "trajectory.points: 4 waypoints, more than max_trajectory_points = 3"
    # Within the limit both answer; the retimed reply's points count too.
    assert call(services.check_trajectory, robot, None, check_request(t[:3], q[:3])).success
    retime.trajectory.points = retime.trajectory.points[:3]
    assert "output points" in refusal(services.retime_trajectory, robot, None, retime)
