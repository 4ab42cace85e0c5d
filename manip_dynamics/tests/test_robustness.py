"""Robustness: a bad-input corpus, live reload under traffic, big descriptions, shutdown.

Every bad input is checked for the exact error the user sees: the library's
exception type and message, the node's ``success = false`` and message (or the
parameter's refusal reason, or the log line for joint_states). After each, the
node is alive and answers good input as the library does.

The bad URDFs are one corpus, urdf_corpus.py: its library errors are checked in
test_model.py, here the node's refusals of the same descriptions.

The overload figures (flood + 8 clients) are in test_robustness_overload.py, the
property-based tests of the library in test_robustness_properties.py, the long
run in scripts/soak.py (make soak).
"""

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from manip_dynamics_interfaces.msg import Jacobian
from manip_dynamics_interfaces.srv import (ComputeJacobian, InverseDynamics,
                                           TransformDifferentialMotion, TwistToJointVelocities)
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from builders import joint_state
from chains import arm_xml
from manip_dynamics import differential, dynamics
from manip_dynamics import kinematics as kin
from manip_dynamics.model import Model, ModelError
from manip_dynamics.ros.parameters import DESCRIPTION_NAMES
from ros_helpers import start_node
from urdf_corpus import PUMA, TWO_LINK, URDF_CORPUS, edit, extra, two_link

G = 9.80665
PUMA_MODEL = Model.from_urdf(PUMA, tip_link="tool0")
PUMA_JOINTS = list(PUMA_MODEL.joint_names)
SOAK = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(
    __file__)))), "scripts", "soak.py")
HUNDRED_K = 100_000


def panda_tool0():
    """Return the Panda URDF with its hand link renamed tool0, so tip_link=tool0 fits it too."""
    return arm_xml("panda").replace('"panda_hand"', '"tool0"')


PANDA = panda_tool0()
PANDA_MODEL = Model.from_urdf(PANDA, tip_link="tool0")
PANDA_JOINTS = list(PANDA_MODEL.joint_names)


# ===================================================================== URDF corpus

# The bad descriptions are in urdf_corpus.py (one corpus for the library and the node,
# checked against the library in test_model.py); the good ones here.

MESHES = extra('<joint name="deco" type="fixed"><parent link="link2"/><child link="shell"/>'
               '</joint><link name="shell"><visual><geometry><mesh filename='
               '"package://nowhere/meshes/shell.stl"/></geometry></visual><collision>'
               '<geometry><mesh filename="file:///no/such/file.dae"/></geometry></collision>'
               '</link>')


@pytest.mark.parametrize("xml, tip, joints", [
    (TWO_LINK, "", 2),                   # links without inertia (base_link, tool)
    (MESHES, "tool", 2),                 # meshes that do not resolve, a link with no inertial
    (PUMA, "tool0", 6),
    (arm_xml("panda"), "panda_hand", 7),  # package:// meshes, off-chain finger joints
    (arm_xml("ur5"), "tool0", 6),
    (arm_xml("z1"), "gripperStator", 6),
    (two_link('effort="50"', 'effort="inf"'), "", 2),       # inf = unbounded
    (two_link('lower="-3.14159"', 'lower="-inf"'), "", 2),
])
def test_real_urdfs_load(xml, tip, joints):
    model = Model.from_urdf(xml, tip_link=tip)
    assert model.n == joints
    assert np.all(np.isfinite(model.mass)) and np.all(np.isfinite(model.inertia_origin))


def ten_megabytes_of_comment(xml):
    """Return ``xml`` with a comment inside <robot> that makes it 10 MB."""
    return edit(xml, "</robot>", "<!-- " + "x" * (10 * 2 ** 20) + " --></robot>")


def ten_megabytes_of_links(xml, parent):
    """Return ``xml`` with small fixed links on ``parent`` up to 10 MB, and its equivalent.

    The equivalent URDF has one link instead, with the summed mass and inertia at the same
    place: the same model, rigid attachments being lumped.
    """
    def link(name, count):
        return (f'<link name="{name}"><inertial><mass value="{0.001 * count!r}"/><inertia '
                f'ixx="{1e-6 * count!r}" ixy="0" ixz="0" iyy="{1e-6 * count!r}" iyz="0" '
                f'izz="{1e-6 * count!r}"/></inertial></link><joint name="{name}_joint" '
                f'type="fixed"><parent link="{parent}"/><child link="{name}"/>'
                f'<origin xyz="0 0 0.1" rpy="0 0 0"/></joint>')
    pieces, size = [], len(xml)
    while size < 10 * 2 ** 20:
        pieces.append(link(f"extra{len(pieces)}", 1))
        size += len(pieces[-1])
    return (edit(xml, "</robot>", "".join(pieces) + "</robot>"),
            edit(xml, "</robot>", link("lumped", len(pieces)) + "</robot>"))


def test_ten_megabyte_comment_loads_as_the_plain_arm():
    big = ten_megabytes_of_comment(PANDA)
    assert len(big) > 10 * 2 ** 20
    model = Model.from_urdf(big, tip_link="tool0")
    assert model.joint_names == PANDA_MODEL.joint_names
    np.testing.assert_array_equal(model.mass, PANDA_MODEL.mass)
    np.testing.assert_array_equal(model.origins, PANDA_MODEL.origins)


# ======================================================================= node helpers


def set_parameter(h, name, value):
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    [result] = h.call(SetParameters, "manip_dynamics/set_parameters", request, timeout=60).results
    return result


def call(h, srv_type, request, timeout=5.0):
    name = {ComputeJacobian: "compute_jacobian", InverseDynamics: "inverse_dynamics",
            TwistToJointVelocities: "twist_to_joint_velocities",
            TransformDifferentialMotion: "transform_differential_motion"}[srv_type]
    return h.call(srv_type, f"manip_dynamics/{name}", request, timeout)


def jacobian_request(names, q, **fields):
    request = ComputeJacobian.Request(joint_state=joint_state(names, q), **fields)
    return request


def assert_puma_answers(h, q=(0.1, 0.7, -0.4, 0.3, 0.5, 0.2)):
    """The node answers a good Jacobian request on the PUMA exactly as the library does."""
    response = call(h, ComputeJacobian, jacobian_request(PUMA_JOINTS, q))
    assert response.success, response.message
    np.testing.assert_allclose(np.reshape(response.jacobian.data, (6, 6)),
                               kin.jacobian(PUMA_MODEL, np.array(q), "tool0", "base_link"),
                               atol=1e-12)


def set_parameters_atomically(h, **values):
    request = SetParametersAtomically.Request(parameters=[
        Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
    return h.call(SetParametersAtomically, "manip_dynamics/set_parameters_atomically",
                  request, timeout=60).result


def test_urdf_corpus_through_the_parameter_and_topic(harness, capfd):
    start_node(harness, robot_description=PUMA, tip_link="tool0")
    differing = []  # every case that differs, not just the first
    for case in URDF_CORPUS:
        xml, kwargs, _ = case.values
        if not isinstance(xml, str) or not xml:
            continue  # not a string parameter; empty = "take the topic's": that one is below
        # The node passes its parameters' names (robot_description, ...) to the library.
        expected = pytest.raises(ModelError, Model.from_urdf, xml, names=DESCRIPTION_NAMES,
                                 **kwargs).value
        result = set_parameters_atomically(harness, robot_description=xml,
                                           base_link=kwargs.get("base_link", ""),
                                           tip_link=kwargs.get("tip_link", ""))
        # Refused, and the reason is the library's message word for word.
        if result.successful or result.reason != str(expected):
            differing.append(f"{case.id}: successful={result.successful}, reason "
                             f"{result.reason!r}, library {str(expected)!r}")
    assert not differing, "\n".join(differing)
    assert_puma_answers(harness)
    # A chain without joints loads in the library but is refused by the node.
    result = set_parameter(harness, "tip_link", "base_link")
    assert not result.successful
    assert result.reason == ("tip_link: the chain base_link -> base_link has no moving joint; "
                             "choose base_link and tip_link with joints between")
    assert_puma_answers(harness)
    # Bad descriptions on the topic: refused with a log line, the model stays. Emptying the
    # parameter goes to the topic's description (the PUMA), never keeps the parameter's.
    good = harness.publish_description(PUMA)
    harness.spin_until(lambda: False, timeout=0.5)  # heard, kept for the way back
    assert set_parameter(harness, "robot_description", "").successful
    assert_puma_answers(harness)
    harness.client.destroy_publisher(good)
    capfd.readouterr()
    for xml in ("", "this is not xml", edit(PUMA, "</robot>", '<link name="stray"/></robot>'),
                edit(PUMA, "</robot>", '<link name="${name}"/></robot>'),
                edit(PUMA, '<axis xyz="0 0 1"/>', '<axis xyz="0 0 nan"/>')):
        expected = pytest.raises(ModelError, Model.from_urdf, xml, tip_link="tool0",
                                 names=DESCRIPTION_NAMES).value
        line = f"robot_description topic refused: {expected} (keeping the previous model)"
        publisher = harness.publish_description(xml)
        log = ""
        deadline = time.monotonic() + 10
        while line not in log and time.monotonic() < deadline:
            harness.spin_until(lambda: False, timeout=0.05)
            log += capfd.readouterr().err
        harness.client.destroy_publisher(publisher)
        assert line in log, log
        assert_puma_answers(harness)


def test_ten_megabyte_descriptions_load_and_the_node_stays_responsive(harness):
    """10 MB by parameter (comment) and by topic (37 000 links): services answer meanwhile."""
    start_node(harness, robot_description=PUMA, tip_link="tool0")
    started = time.monotonic()
    result = set_parameter(harness, "robot_description", ten_megabytes_of_comment(PANDA))
    print(f"10 MB (comment) by parameter: accepted in {time.monotonic() - started:.2f} s")
    assert result.successful, result.reason
    response = call(harness, ComputeJacobian, jacobian_request(PANDA_JOINTS, np.zeros(7)))
    assert response.success and list(response.jacobian.joint_names) == PANDA_JOINTS
    # Back to PUMA through the topic, then a 10 MB Panda on the topic: built off the
    # executor thread, so the PUMA keeps answering until the Panda is in.
    assert set_parameter(harness, "robot_description", "").successful
    puma_publisher = harness.publish_description(PUMA)
    assert harness.spin_until(lambda: call(harness, ComputeJacobian, jacobian_request(
        PUMA_JOINTS, np.zeros(6))).success, timeout=10)
    harness.client.destroy_publisher(puma_publisher)
    big, equivalent = ten_megabytes_of_links(PANDA, "panda_link3")
    started = time.monotonic()
    harness.publish_description(big)
    both = PUMA_JOINTS + PANDA_JOINTS
    latencies, answered_by = [], []
    while time.monotonic() - started < 120:
        sent = time.monotonic()
        response = call(harness, ComputeJacobian, jacobian_request(both, np.zeros(13)))
        latencies.append(time.monotonic() - sent)
        assert response.success, response.message
        answered_by.append(len(response.jacobian.joint_names))
        if answered_by[-1] == 7:
            break
        harness.spin_until(lambda: False, timeout=0.02)  # a client every 20 ms, not flat out
    print(f"10 MB ({len(big) / 2 ** 20:.1f} MB, links) by topic: in after "
          f"{time.monotonic() - started:.1f} s; {len(latencies)} calls meanwhile, max "
          f"{max(latencies) * 1e3:.0f} ms")
    assert answered_by[-1] == 7, "the 10 MB description never replaced the model"
    assert 6 in answered_by  # calls were answered by the PUMA while the Panda was built
    # The 37 000 links of 1 g are lumped into panda_link3's body, as one 37 kg link would be.
    q = [0.3, -0.5, 0.2, -1.8, 0.1, 1.2, 0.4]
    response = call(harness, InverseDynamics, InverseDynamics.Request(positions=q))
    assert response.success, response.message
    lumped = Model.from_urdf(equivalent, tip_link="tool0")
    np.testing.assert_allclose(response.gravity_efforts,
                               dynamics.gravity_term(lumped, np.array(q), gravity=[0, 0, -G]),
                               rtol=1e-9, atol=1e-9)
    assert not np.allclose(response.gravity_efforts, dynamics.gravity_term(
        PANDA_MODEL, np.array(q), gravity=[0, 0, -G]), atol=1.0)  # the extra mass counts


# ================================================================= service corpus


def nan_motion():
    return TransformDifferentialMotion.Request(source_frame="camera_link", target_frame="tool0")


def service_corpus():
    """(id, service type, request, words in the message), on the PUMA 560."""
    q = [0.1, 0.7, -0.4, 0.3, 0.5, 0.2]
    nan, inf = math.nan, math.inf
    big = [0.1] * HUNDRED_K
    many_names = [f"extra{k}" for k in range(HUNDRED_K)]

    def js(names=PUMA_JOINTS, positions=q, velocities=()):
        return joint_state(names, positions, velocities)

    def cj(**fields):
        fields.setdefault("joint_state", js())
        return ComputeJacobian, ComputeJacobian.Request(**fields)

    def point(x=0.0, y=0.0, z=0.0):
        request = ComputeJacobian.Request().reference_point
        request.x, request.y, request.z = x, y, z
        return request

    def idyn(**fields):
        fields.setdefault("positions", q)
        return InverseDynamics, InverseDynamics.Request(**fields)

    def wrench(**values):
        request = InverseDynamics.Request()
        for key, value in values.items():
            part, axis = key.split("_")
            setattr(getattr(request.tip_wrench, part), axis, value)
        return request.tip_wrench

    def tw(frame="", damping=0.0, joint_state=None, **twist):
        request = TwistToJointVelocities.Request(damping=damping)
        request.twist.header.frame_id = frame
        request.joint_state = js() if joint_state is None else joint_state
        for key, value in twist.items():
            part, axis = key.split("_")
            setattr(getattr(request.twist.twist, part), axis, value)
        return TwistToJointVelocities, request

    def tdm(source="camera_link", target="tool0", joint_state=None, transform=None, **motion):
        request = TransformDifferentialMotion.Request(source_frame=source, target_frame=target)
        request.joint_state = js() if joint_state is None else joint_state
        if transform:
            for key, value in transform.items():
                part, axis = key.split("_")
                setattr(getattr(request.transform, part), axis, value)
        for key, value in motion.items():
            part, axis = key.split("_")
            setattr(getattr(request.motion, part), axis, value)
        return TransformDifferentialMotion, request

    cases = []
    # joint_state fields, the same reader for the three services that take one
    for label, make in (("compute_jacobian", lambda s: cj(joint_state=s)),
                        ("twist", lambda s: tw(joint_state=s)),
                        ("transform", lambda s: tdm(source="link1", joint_state=s))):
        for case_id, state, words in (
                ("missing_joint", js(PUMA_JOINTS[:5], q[:5]),
                 "joint_state.name: expected every chain joint, missing ['joint6']"),
                ("duplicate_name", js(PUMA_JOINTS + ["joint3"], q + [0.0]),
                 "joint_state.name: joint 'joint3' appears twice (indices 2 and 6)"),
                ("short_position", js(PUMA_JOINTS, q[:5]),
                 "joint_state.position: expected 6 values (one per name), got 5"),
                ("long_velocity", js(PUMA_JOINTS, q, [0.0] * 7),
                 "joint_state.velocity: expected 0 or 6 values (one per name), got 7"),
                ("nan_position", js(PUMA_JOINTS, q[:5] + [nan]),
                 "joint_state.position: expected finite values, got nan for joint 'joint6'"),
                ("inf_position", js(PUMA_JOINTS, [-inf] + q[1:]),
                 "joint_state.position: expected finite values, got -inf for joint 'joint1'"),
                ("nan_velocity", js(PUMA_JOINTS, q, [0.0, nan, 0, 0, 0, 0]),
                 "joint_state.velocity: expected finite values, got nan for joint 'joint2'"),
                ("position_100k", js(PUMA_JOINTS, big),
                 "joint_state.position: expected 6 values (one per name), got 100000"),
                ("names_100k_no_chain_joint", js(many_names, big),
                 "joint_state.name: expected every chain joint, missing ['joint1', 'joint2', "
                 "'joint3', 'joint4', 'joint5', 'joint6']"),
                ("names_100k_positions_6", js(many_names, q),
                 "joint_state.position: expected 100000 values (one per name), got 6")):
            cases.append((f"{label}.{case_id}", *make(state), words))
    cases += [
        # compute_jacobian
        ("compute_jacobian.unknown_tip_frame", *cj(tip_frame="nowhere"),
         "tip_frame: expected a frame of the chain base_link -> tool0"),
        ("compute_jacobian.unknown_reference_frame", *cj(reference_frame="link9"),
         "reference_frame: expected a frame of the chain base_link -> tool0"),
        ("compute_jacobian.tip_frame_100k_chars", *cj(tip_frame="x" * HUNDRED_K),
         "tip_frame: expected a frame of the chain"),
        ("compute_jacobian.nan_reference_point", *cj(reference_point=point(y=nan)),
         "reference_point: expected finite values, got nan at index (1,)"),
        ("compute_jacobian.inf_reference_point", *cj(reference_point=point(z=inf)),
         "reference_point: expected finite values, got inf at index (2,)"),
        ("compute_jacobian.huge_reference_point", *cj(reference_point=point(1e308, 1e308, 1e308)),
         "reference_point: 1.73e+308 m from the origin of 'tool0' is too far"),
        ("compute_jacobian.empty_joint_state_none_received",
         *cj(joint_state=JointState()), "joint_state: empty, and no joint_states received yet"),
        # inverse_dynamics
        ("inverse_dynamics.short_positions", *idyn(positions=q[:5]),
         "positions: expected 6 values (one per joint, in joint_names order), got 5"),
        ("inverse_dynamics.positions_100k", *idyn(positions=big),
         "positions: expected 6 values (one per joint, in joint_names order), got 100000"),
        ("inverse_dynamics.nan_positions", *idyn(positions=q[:3] + [nan] + q[4:]),
         "positions: expected finite values, got nan"),
        ("inverse_dynamics.long_velocities", *idyn(velocities=q + [0.0]),
         "velocities: expected 6 values (one per joint, in joint_names order), got 7"),
        ("inverse_dynamics.inf_velocities", *idyn(velocities=[inf] + q[1:]),
         "velocities: expected finite values, got inf"),
        ("inverse_dynamics.huge_velocities", *idyn(velocities=[1e200] * 6),
         "efforts: the result is not finite (an input is too large)"),
        ("inverse_dynamics.accelerations_100k", *idyn(accelerations=big),
         "accelerations: expected 6 values (one per joint, in joint_names order), got 100000"),
        ("inverse_dynamics.nan_accelerations", *idyn(accelerations=[nan] * 6),
         "accelerations: expected finite values, got nan"),
        ("inverse_dynamics.unknown_joint", *idyn(joint_names=PUMA_JOINTS[:5] + ["elbow"]),
         "joint_names[5]: unknown joint 'elbow'; the chain's joints are ['joint1'"),
        ("inverse_dynamics.duplicate_joint", *idyn(joint_names=PUMA_JOINTS[:5] + ["joint1"]),
         "joint_names: joint 'joint1' appears twice"),
        ("inverse_dynamics.missing_joint", *idyn(joint_names=PUMA_JOINTS[:5]),
         "joint_names: expected every chain joint, missing ['joint6']"),
        ("inverse_dynamics.joint_names_100k", *idyn(joint_names=many_names),
         "joint_names[0]: unknown joint 'extra0'"),
        ("inverse_dynamics.names_and_positions_disagree",
         *idyn(joint_names=PUMA_JOINTS, positions=q + [0.0]),
         "positions: expected 6 values (one per joint, in joint_names order), got 7"),
        ("inverse_dynamics.nan_force", *idyn(tip_wrench=wrench(force_y=nan)),
         "tip_wrench.force: expected finite values, got nan at index (1,)"),
        ("inverse_dynamics.inf_torque", *idyn(tip_wrench=wrench(torque_z=-inf)),
         "tip_wrench.torque: expected finite values, got -inf at index (2,)"),
        ("inverse_dynamics.unknown_wrench_frame", *idyn(tip_wrench_frame="camera_link"),
         "tip_wrench_frame: expected '' (base axes) or the tip frame 'tool0', got "
         "'camera_link'"),
        ("inverse_dynamics.empty_positions_none_received", *idyn(positions=[]),
         "positions: empty, and no joint_states received yet"),
        # twist_to_joint_velocities
        ("twist.unknown_frame", *tw(frame="nowhere"),
         "twist.header.frame_id: expected a frame of the chain base_link -> tool0"),
        ("twist.nan_linear", *tw(linear_x=nan), "twist.twist.linear: expected finite values"),
        ("twist.inf_angular", *tw(angular_z=inf), "twist.twist.angular: expected finite values"),
        ("twist.negative_damping", *tw(damping=-0.1),
         "damping: expected a finite value >= 0, got -0.1"),
        ("twist.nan_damping", *tw(damping=nan), "damping: expected a finite value >= 0, got nan"),
        ("twist.inf_damping", *tw(damping=inf), "damping: expected a finite value >= 0, got inf"),
        ("twist.empty_joint_state_none_received", *tw(joint_state=JointState()),
         "joint_state: empty, and no joint_states received yet"),
        # transform_differential_motion
        ("transform.unknown_source", *tdm(source="nowhere"),
         "source_frame: expected a frame of the chain base_link -> tool0"),
        ("transform.unknown_target", *tdm(target="nowhere"),
         "target_frame: expected a frame of the chain base_link -> tool0"),
        ("transform.target_empty", *tdm(target=""),
         "target_frame: empty while the other frame is named; name both frames or neither"),
        ("transform.source_empty", *tdm(source=""),
         "source_frame: empty while the other frame is named; name both frames or neither"),
        ("transform.nan_linear", *tdm(linear_x=nan), "motion.linear: expected finite values"),
        ("transform.inf_angular", *tdm(angular_y=inf), "motion.angular: expected finite values"),
        ("transform.huge_motion", *tdm(source="", target="", transform={"translation_x": 1e300,
                                                                        "rotation_w": 1.0},
                                       angular_z=1e300),
         "motion: the result is not finite (an input is too large)"),
        ("transform.zero_quaternion", *tdm(source="", target="", transform={"rotation_w": 0.0}),
         "transform.rotation: expected a unit quaternion, got norm 0"),
        ("transform.non_unit_quaternion",
         *tdm(source="", target="", transform={"rotation_w": 0.5}),
         "transform.rotation: expected a unit quaternion, got norm 0.5"),
        ("transform.nan_quaternion", *tdm(source="", target="", transform={"rotation_x": nan}),
         "transform.rotation: expected finite values"),
        ("transform.inf_translation",
         *tdm(source="", target="", transform={"translation_y": inf, "rotation_w": 1.0}),
         "transform.translation: expected finite values, got inf at index (1,)"),
        ("transform.empty_joint_state_none_received", *tdm(source="link1",
                                                           joint_state=JointState()),
         "joint_state: empty, and no joint_states received yet"),
    ]
    return cases


def test_every_bad_service_request_names_field_and_problem(harness):
    start_node(harness, robot_description=PUMA, tip_link="tool0")
    cases = service_corpus()
    assert len(cases) > 70
    for case_id, srv_type, request, words in cases:
        response = call(harness, srv_type, request)
        assert not response.success, case_id
        assert words in response.message, (case_id, response.message[:300])
        assert "internal error" not in response.message
    assert_puma_answers(harness)
    # Good requests with 100 000-element arrays are answered: extra joints are ignored.
    names = [f"extra{k}" for k in range(HUNDRED_K)] + PUMA_JOINTS
    q = np.array([0.2, 0.5, -0.3, 0.1, 0.4, -0.6])
    response = call(harness, ComputeJacobian,
                    jacobian_request(names, [0.0] * HUNDRED_K + q.tolist()))
    assert response.success, response.message
    np.testing.assert_allclose(np.reshape(response.jacobian.data, (6, 6)),
                               kin.jacobian(PUMA_MODEL, q, "tool0", "base_link"), atol=1e-12)
    # After all that, every service still agrees with the library.
    request = InverseDynamics.Request(positions=q.tolist(), velocities=[0.1] * 6,
                                      accelerations=[0.2] * 6)
    response = call(harness, InverseDynamics, request)
    assert response.success, response.message
    terms = dynamics.inverse_dynamics_terms(PUMA_MODEL, q, np.full(6, 0.1), np.full(6, 0.2),
                                            gravity=[0, 0, -G])
    np.testing.assert_allclose(response.efforts, terms.total, atol=1e-9)
    request = TransformDifferentialMotion.Request(source_frame="camera_link",
                                                  target_frame="tool0",
                                                  joint_state=joint_state(PUMA_JOINTS, q))
    request.motion.angular.z = 0.1
    response = call(harness, TransformDifferentialMotion, request)
    assert response.success, response.message
    poses = kin.forward_kinematics(PUMA_MODEL, q)
    expected = differential.transform_motion([0, 0, 0, 0, 0, 0.1], differential.relative_pose(
        poses["camera_link"], poses["tool0"]))
    m = response.motion
    np.testing.assert_allclose([m.linear.x, m.linear.y, m.linear.z, m.angular.x, m.angular.y,
                                m.angular.z], expected, atol=1e-12)
    request = TwistToJointVelocities.Request(joint_state=joint_state(PUMA_JOINTS, q),
                                             damping=0.01)
    request.twist.twist.linear.x = 0.05
    response = call(harness, TwistToJointVelocities, request)
    assert response.success, response.message
    J = kin.jacobian(PUMA_MODEL, q, "tool0", "base_link")
    np.testing.assert_allclose(response.velocities,
                               kin.joint_rates(J, [0.05, 0, 0, 0, 0, 0], 0.01).velocities,
                               atol=1e-12)


# ============================================================= joint_states corpus


def publish_and_read_log(h, capfd, messages, until, timeout=5.0):
    """Publish ``messages`` in turn until ``until(log)``; return the node's log."""
    publisher = h.client.create_publisher(JointState, "joint_states", 10)
    assert h.spin_until(lambda: publisher.get_subscription_count() > 0)
    log = ""
    deadline = time.monotonic() + timeout
    while not until(log) and time.monotonic() < deadline:
        for msg in messages:
            publisher.publish(msg)
            h.spin_until(lambda: False, timeout=0.02)
        log += capfd.readouterr().err
    h.client.destroy_publisher(publisher)
    return log


GOOD_Q = [0.1, 0.7, -0.4, 0.3, 0.5, 0.2]


@pytest.mark.parametrize("msg, words", [
    (JointState(), "joint_states.name: expected every chain joint, missing ['joint1', 'joint2', "
                   "'joint3', 'joint4', 'joint5', 'joint6']"),
    (joint_state(PUMA_JOINTS[1:], GOOD_Q[1:]),
     "joint_states.name: expected every chain joint, missing ['joint1']"),
    (joint_state(PUMA_JOINTS + ["joint2"], GOOD_Q + [0.0]),
     "joint_states.name: joint 'joint2' appears twice (indices 1 and 6)"),
    (joint_state(PUMA_JOINTS, GOOD_Q[:4]),
     "joint_states.position: expected 6 values (one per name), got 4"),
    (joint_state(PUMA_JOINTS, GOOD_Q, [0.0] * 3),
     "joint_states.velocity: expected 0 or 6 values (one per name), got 3"),
    (joint_state(PUMA_JOINTS, GOOD_Q[:5] + [math.nan]),
     "joint_states.position: expected finite values, got nan for joint 'joint6'"),
    (joint_state(PUMA_JOINTS, GOOD_Q, [0.0, 0.0, math.inf, 0.0, 0.0, 0.0]),
     "joint_states.velocity: expected finite values, got inf for joint 'joint3'"),
    (joint_state(PUMA_JOINTS, [0.1] * HUNDRED_K),
     "joint_states.position: expected 6 values (one per name), got 100000"),
    (joint_state([f"x{k}" for k in range(HUNDRED_K)], [0.1] * HUNDRED_K),
     "joint_states.name: expected every chain joint, missing ['joint1'"),
], ids=["empty", "missing_joint", "duplicate_name", "short_position", "short_velocity", "nan",
        "inf_velocity", "position_100k", "names_100k_without_chain"])
def test_bad_joint_states_are_skipped_with_a_log_line(harness, capfd, msg, words):
    start_node(harness, robot_description=PUMA, tip_link="tool0")
    poses = harness.listen(PoseStamped, "manip_dynamics/ee_pose")
    log = publish_and_read_log(harness, capfd, [msg], lambda log: "joint_states skipped" in log)
    assert f"joint_states skipped: {words}" in log, log
    assert poses == []
    assert "Traceback" not in log
    # Alive, and a good message is used (and so is a 100 000-joint one holding the chain).
    good = joint_state([f"x{k}" for k in range(HUNDRED_K)] + PUMA_JOINTS,
                       [0.0] * HUNDRED_K + GOOD_Q)
    gravity = harness.listen(JointState, "manip_dynamics/gravity_torques")
    publish_and_read_log(harness, capfd, [good], lambda log: bool(gravity))
    assert gravity, "no output for a good joint_states"
    np.testing.assert_allclose(gravity[-1].effort,
                               dynamics.gravity_term(PUMA_MODEL, np.array(GOOD_Q)), atol=1e-9)


def test_stamps_going_backwards_are_used_with_their_own_stamp(harness):
    """Bags are replayed and clocks jump: every message is used, outputs keep its stamp."""
    start_node(harness, robot_description=PUMA, tip_link="tool0")
    jacobians = harness.listen(Jacobian, "manip_dynamics/jacobian", qos=100)
    publisher = harness.client.create_publisher(JointState, "joint_states", 100)
    assert harness.spin_until(lambda: publisher.get_subscription_count() > 0)
    sent = {}
    for k, sec in enumerate([100, 90, 80, 1000, 5, 0, 50]):
        q = np.array(GOOD_Q) + 0.1 * k
        sent[sec] = q
        publisher.publish(joint_state(PUMA_JOINTS, q, stamp=(sec, 7)))
        assert harness.spin_until(lambda: len(jacobians) == k + 1), f"message {k} not used"
    assert [m.header.stamp.sec for m in jacobians] == [100, 90, 80, 1000, 5, 0, 50]
    for msg in jacobians:
        assert msg.header.stamp.nanosec == 7
        expected = kin.jacobian(PUMA_MODEL, sent[msg.header.stamp.sec], "tool0", "base_link")
        np.testing.assert_allclose(np.reshape(msg.data, (6, 6)), expected, atol=1e-12)


def test_positions_outside_limits_are_accepted_and_warned_once_per_joint(harness, capfd):
    start_node(harness, robot_description=PUMA, tip_link="tool0")
    gravity = harness.listen(JointState, "manip_dynamics/gravity_torques", qos=100)
    lower, upper = PUMA_MODEL.lower, PUMA_MODEL.upper
    outside_2 = list(GOOD_Q)
    outside_2[1] = float(upper[1] + 0.5)
    outside_2_and_5 = list(outside_2)
    outside_2_and_5[4] = float(lower[4] - 0.5)
    messages = [joint_state(PUMA_JOINTS, outside_2)] * 5 + \
        [joint_state(PUMA_JOINTS, outside_2_and_5)] * 5
    log = publish_and_read_log(harness, capfd, messages,
                               lambda log: len(gravity) >= 10 and "joint5" in log)
    assert log.count("outside its limits") == 2, log
    assert (f"joint_states: joint 'joint2' at {outside_2[1]:.6g} is outside its limits "
            f"[{lower[1]:.6g}, {upper[1]:.6g}] (accepted; said once)") in log
    assert "joint 'joint5'" in log
    np.testing.assert_allclose(gravity[-1].effort,
                               dynamics.gravity_term(PUMA_MODEL, np.array(outside_2_and_5)),
                               atol=1e-9)


def test_outputs_that_would_not_be_finite_are_not_published(harness, capfd):
    """A prismatic joint at 1e308 m: finite input, infinite gravity torque: skipped, said.

    Each output goes out as soon as it is computed, so the finite ones are still published.
    """
    prismatic = two_link('name="joint2" type="revolute"', 'name="joint2" type="prismatic"')
    start_node(harness, robot_description=prismatic, gravity=[0.0, -G, 0.0])
    gravity = harness.listen(JointState, "manip_dynamics/gravity_torques")
    poses = harness.listen(PoseStamped, "manip_dynamics/ee_pose")
    log = publish_and_read_log(harness, capfd,
                               [joint_state(["joint1", "joint2"], [0.5, 1e308])],
                               lambda log: "outputs not published" in log and bool(poses))
    assert ("joint_states: outputs not published: gravity_torques: the result is not finite "
            "(an input is too large)") in log, log
    assert gravity == []
    # Finite: still published (once per message sent: the loop may have sent it twice).
    assert poses and all(p.pose.position.z == 1e308 for p in poses)
    publish_and_read_log(harness, capfd, [joint_state(["joint1", "joint2"], [0.5, 0.25])],
                         lambda log: bool(gravity))
    assert gravity and np.all(np.isfinite(gravity[-1].effort))


# ====================================================== node as its own process


def installed_executable():
    from ament_index_python.packages import get_package_prefix

    return os.path.join(get_package_prefix("manip_dynamics"), "lib", "manip_dynamics",
                        "manip_dynamics_node")


class NodeProcess:
    """The installed node in a subprocess, parameters from a YAML file; log captured."""

    def __init__(self, namespace, tmp_path, env=None, **parameters):
        """Write the parameter file and start the executable (``env``: added to os.environ)."""
        lines = ["/**:", "  ros__parameters:"]
        for name, value in parameters.items():
            if isinstance(value, str) and "\n" in value:
                lines.append(f"    {name}: |")
                lines += ["      " + line for line in value.splitlines()]
            else:
                lines.append(f"    {name}: {value!r}" if not isinstance(value, str)
                             else f'    {name}: "{value}"')
        params = tmp_path / f"params_{time.monotonic_ns()}.yaml"
        params.write_text("\n".join(lines) + "\n")
        self.log_path = tmp_path / f"node_{time.monotonic_ns()}.log"
        self._log = open(self.log_path, "w")
        self.process = subprocess.Popen(
            [installed_executable(), "--ros-args", "-r", f"__ns:={namespace}",
             "--params-file", str(params)], stdout=self._log, stderr=subprocess.STDOUT,
            env=None if env is None else dict(os.environ, **env))

    def wait(self, timeout=60.0):
        """Wait for the process to end by itself; return (exit code or None, log text)."""
        return self._ended(timeout), self._log_text()

    def stop(self, sig=signal.SIGINT, timeout=10.0):
        """Send ``sig``; return (exit code, seconds to exit, log text)."""
        started = time.monotonic()
        self.process.send_signal(sig)
        code = self._ended(timeout)
        return code, time.monotonic() - started, self._log_text()

    def _ended(self, timeout):
        """Return the exit code once the process ends; None if killed after ``timeout`` s."""
        try:
            return self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return None

    def _log_text(self):
        self._log.close()
        return self.log_path.read_text()

    def kill(self):
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        self._log.close()


def wait_ready(h, timeout=30.0):
    """Wait until the node's services answer (with anything)."""
    def answered():
        client = h.client.create_client(ComputeJacobian, "manip_dynamics/compute_jacobian")
        try:
            return client.service_is_ready()
        finally:
            h.client.destroy_client(client)
    assert h.spin_until(answered, timeout), "the node did not come up"


def flood(namespace, seconds):
    """Start soak.py's joint_states publisher flat out (PUMA joints) for ``seconds``."""
    return subprocess.Popen([sys.executable, SOAK, "--publisher", "--namespace", namespace,
                             "--rate", "0", "--duration", str(seconds)],
                            stdout=subprocess.DEVNULL)


SHUTDOWN_CASES = [(sig, load) for load in ("starting", "idle", "flood", "loading 10 MB")
                  for sig in (signal.SIGINT, signal.SIGTERM)]


@pytest.mark.parametrize("sig, load", SHUTDOWN_CASES,
                         ids=[f"{s.name}-{load.replace(' ', '_')}" for s, load in SHUTDOWN_CASES])
def test_signal_ends_the_node_within_a_second(harness, tmp_path, sig, load):
    node = NodeProcess(harness.namespace, tmp_path, tip_link="tool0",
                       robot_description=PUMA if load != "loading 10 MB" else "")
    publisher = None
    try:
        wait_ready(harness)  # services exist: the node may not be spinning yet
        if load != "starting":
            assert harness.spin_until(lambda: call(harness, ComputeJacobian, jacobian_request(
                PUMA_JOINTS, GOOD_Q)).success if load != "loading 10 MB" else True)
        if load == "flood":
            publisher = flood(harness.namespace, 10)
            gravity = harness.listen(JointState, "manip_dynamics/gravity_torques")
            assert harness.spin_until(lambda: len(gravity) > 10, timeout=10)
        elif load == "loading 10 MB":
            big, _ = ten_megabytes_of_links(PANDA, "panda_link3")
            harness.publish_description(big)
            harness.spin_until(lambda: False, timeout=1.5)  # received, being built
        code, seconds, log = node.stop(sig)
    finally:
        node.kill()
        if publisher is not None:
            publisher.kill()
            publisher.wait()
    print(f"{sig.name} ({load}): exit code {code} after {seconds:.3f} s")
    assert code == 0, log
    assert "Traceback" not in log and "Exception" not in log, log
    assert seconds < 1.0, f"{sig.name} took {seconds:.2f} s"


# ========================================================== reload under traffic


def traffic_q(counter, n):
    """The joint positions the reload test sends in message ``counter`` for an n-joint arm."""
    return 0.5 * np.sin(0.01 * counter + np.arange(n))


def test_reload_under_traffic_never_mixes_models(harness, tmp_path):
    """PUMA (6 joints) and Panda (7) swapped by topic and parameter while everything flows.

    joint_states for both arms are published (stamp.sec = counter, nanosec = arm), the
    outputs and service calls are checked against the library of the model their names
    say: sizes, names and values all from one model, never a mix.
    """
    arms = {0: (PUMA_JOINTS, PUMA_MODEL), 1: (PANDA_JOINTS, PANDA_MODEL)}
    by_names = {tuple(names): model for names, model in arms.values()}
    node = NodeProcess(harness.namespace, tmp_path, tip_link="tool0", robot_description="")
    try:
        wait_ready(harness)
        jacobians = harness.listen(Jacobian, "manip_dynamics/jacobian", qos=1000)
        gravity = harness.listen(JointState, "manip_dynamics/gravity_torques", qos=1000)
        best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        publisher = harness.client.create_publisher(JointState, "joint_states", best_effort)
        counter = [0]

        def publish_both():
            for arm, (names, model) in arms.items():
                counter[0] += 1
                publisher.publish(joint_state(names, traffic_q(counter[0], model.n),
                                              stamp=(counter[0], arm)))
        harness.client.create_timer(0.002, publish_both)
        descriptions = []
        swaps = [("topic", PUMA), ("topic", PANDA), ("topic", PUMA), ("parameter", PANDA),
                 ("parameter", PUMA), ("parameter", PANDA), ("topic", PUMA), ("topic", PANDA),
                 ("parameter", PUMA), ("topic", PANDA)]
        replies = []
        q_all = np.concatenate([traffic_q(3, 6), traffic_q(3, 7)])
        both = PUMA_JOINTS + PANDA_JOINTS
        for how, xml in swaps:
            if how == "topic":
                if descriptions:
                    harness.client.destroy_publisher(descriptions.pop())
                assert set_parameter(harness, "robot_description", "").successful
                descriptions.append(harness.publish_description(xml))
            else:
                assert set_parameter(harness, "robot_description", xml).successful
            # Calls during (and right after) the swap.
            expected_n = 6 if xml is PUMA else 7
            swapped, heard = time.monotonic(), (len(jacobians), len(gravity))
            deadline = swapped + 15
            while time.monotonic() < deadline:
                jac = call(harness, ComputeJacobian, jacobian_request(both, q_all))
                idyn = call(harness, InverseDynamics,
                            InverseDynamics.Request(positions=traffic_q(5, 6).tolist()))
                replies.append((jac, idyn))
                harness.spin_until(lambda: False, timeout=0.02)  # calls paced, traffic flows
                # Swapped, and traffic flowed a while: 100 of each output per swap (the
                # 1000 checked below), however long a loaded machine takes for them.
                if jac.success and len(jac.jacobian.joint_names) == expected_n and \
                        sum(len(g.name) == expected_n for g in gravity[-5:]) >= 3 and \
                        time.monotonic() - swapped > 0.5 and \
                        len(jacobians) - heard[0] >= 100 and len(gravity) - heard[1] >= 100:
                    break
            assert len(replies[-1][0].jacobian.joint_names) == expected_n, f"{how} swap stuck"
        if descriptions:
            harness.client.destroy_publisher(descriptions.pop())
        code, seconds, log = node.stop(signal.SIGINT)
    finally:
        node.kill()
    # Service replies: each one coherent with one model; "no model" only before the first.
    no_model = "no model: no robot_description yet"
    while replies and replies[0][0].message.startswith(no_model):
        replies.pop(0)
    seen = set()
    for jac, idyn in replies:
        assert jac.success, jac.message
        names = tuple(jac.jacobian.joint_names)
        model = by_names[names]
        seen.add(len(names))
        q = q_all[:6] if model is PUMA_MODEL else q_all[6:]
        np.testing.assert_allclose(np.reshape(jac.jacobian.data, (6, len(names))),
                                   kin.jacobian(model, q, "tool0", model.base_link), atol=1e-12)
        if idyn.success:
            assert list(idyn.joint_names) == PUMA_JOINTS and len(idyn.efforts) == 6
            np.testing.assert_allclose(idyn.gravity_efforts, dynamics.gravity_term(
                PUMA_MODEL, traffic_q(5, 6)), atol=1e-9)
        elif not (idyn is replies[0][1] and idyn.message.startswith(no_model)):
            assert idyn.message == ("positions: expected 7 values (one per joint, in "
                                    "joint_names order), got 6"), idyn.message
    assert seen == {6, 7}
    # Outputs: sizes, names and values from the model their names say, at the q of their stamp.
    assert len(jacobians) > 1000 and len(gravity) > 1000
    for msg in jacobians:
        names = tuple(msg.joint_names)
        model = by_names[names]
        assert len(msg.data) == 6 * len(names)
        assert arms[msg.header.stamp.nanosec][1] is model  # the arm whose joint_states it is
        q = traffic_q(msg.header.stamp.sec, model.n)
        np.testing.assert_allclose(np.reshape(msg.data, (6, model.n)),
                                   kin.jacobian(model, q, "tool0", model.base_link), atol=1e-9)
    for msg in gravity[::5]:
        model = by_names[tuple(msg.name)]
        assert len(msg.effort) == len(msg.name)
        assert arms[msg.header.stamp.nanosec][1] is model
        np.testing.assert_allclose(msg.effort, dynamics.gravity_term(
            model, traffic_q(msg.header.stamp.sec, model.n)), atol=1e-9)
    print(f"reload: {len(swaps)} swaps, {len(replies)} call pairs, {len(jacobians)} Jacobians, "
          f"{len(gravity)} gravity_torques checked")
    assert code == 0 and "Traceback" not in log, log
