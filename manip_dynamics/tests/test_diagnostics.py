"""/diagnostics and ~/markers: the status function and the marker geometry, then over DDS.

The status is walked through its levels directly (no model → ERROR, model → OK,
near-singular pose → WARN, stale joint_states → WARN, refused joint_states → ERROR) and
once through a real node whose /diagnostics the test subscribes. The markers' ellipsoid
axes are checked against the singular vectors of the tip Jacobian computed here.
"""

import math
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from visualization_msgs.msg import Marker, MarkerArray

from builders import joint_state
from manip_dynamics import kinematics as kin
from manip_dynamics.ros import diagnostics, markers, parameters
from manip_dynamics.ros.model_state import build_robot
from manip_dynamics.rotations import matrix_from_quaternion
from ros_helpers import config_text, start_node

PUMA = config_text("puma560.urdf")
JOINTS = [f"joint{i}" for i in range(1, 7)]
GOOD = np.array([0.0, -0.6, 0.9, 0.3, 0.8, 0.2])      # σ_min/σ_max ≈ 0.085, g ≤ 0.16 limit
WRIST_SINGULAR = np.array([0.0, -0.6, 0.9, 0.3, 0.0, 0.2])  # q5 = 0: axes 4 and 6 aligned
NAME = "/ns/manip_dynamics"


@pytest.fixture(scope="module")
def puma():
    return build_robot(PUMA, "parameter", dict(parameters.defaults(), tip_link="tool0"))


def snapshot(robot, q=GOOD, qd=None, accepted=100.0, refused=0.0, age=0.01, **extra):
    return diagnostics.Snapshot(NAME, robot, "no robot_description yet", q, qd, accepted,
                                refused, 6 * accepted, age, extra.pop("refusal", ""), **extra)


def values_of(status):
    return {kv.key: kv.value for kv in status.values}


# ------------------------------------------------------------------ status, directly


def test_no_model_is_error_with_the_reason():
    status = diagnostics.status(snapshot(None, q=None))
    assert (status.level, status.name) == (diagnostics.ERROR, NAME)
    assert status.message == "no model: no robot_description yet"


def test_model_at_a_good_pose_is_ok_with_every_key(puma):
    status = diagnostics.status(snapshot(puma, qd=np.full(6, 0.4)))
    assert status.level == diagnostics.OK, status.message
    values = values_of(status)
    assert values["model"] == "puma560" and values["source"] == "parameter"
    assert values["joints"] == ", ".join(JOINTS)
    assert values["payload"] == "none" and "contact" not in values
    assert float(values["joint_states per second"]) == 100.0
    assert float(values["outputs published per second"]) == 600.0
    assert float(values["age of the last joint_states [s]"]) == 0.01
    J = kin.jacobian(puma.model, GOOD, "tool0", "base_link")
    sigma = np.linalg.svd(J, compute_uv=False)
    assert float(values["smallest singular value of the tip Jacobian"]) == pytest.approx(
        sigma[-1], rel=1e-5)
    assert float(values["condition number of the tip Jacobian"]) == pytest.approx(
        sigma[0] / sigma[-1], rel=1e-5)
    # Velocity ratio by hand: 0.4 rad/s against 4 rad/s (joints 1-3) and 6 rad/s (4-6).
    assert values["largest |qd_i| / velocity limit"] == "0.1 (joint 'joint1')"
    assert values["largest |g_i| / effort limit"].endswith("(joint 'joint2')")


def test_near_singular_pose_warns(puma):
    status = diagnostics.status(snapshot(puma, q=WRIST_SINGULAR))
    assert status.level == diagnostics.WARN
    assert "tip Jacobian near a singularity" in status.message
    assert "singularity_warning 0.02" in status.message


def test_stale_and_missing_joint_states_warn(puma):
    status = diagnostics.status(snapshot(puma, age=2.5))
    assert status.level == diagnostics.WARN
    assert status.message == "joint_states stale: the last one 2.5 s ago"
    status = diagnostics.status(snapshot(puma, q=None, accepted=0.0, age=math.inf))
    assert (status.level, status.message) == (diagnostics.WARN, "no joint_states accepted yet")


def test_every_joint_states_refused_is_error_with_the_reason(puma):
    status = diagnostics.status(snapshot(puma, accepted=0.0, refused=50.0, age=3.0,
                                         refusal="joint_states.name: missing ['joint6']"))
    assert status.level == diagnostics.ERROR
    assert status.message.startswith(
        "every joint_states refused: joint_states.name: missing ['joint6']")
    # Some refused, some accepted: not an error.
    assert diagnostics.status(snapshot(puma, refused=5.0)).level == diagnostics.OK


def test_limit_ratios_above_point_nine_warn(puma):
    status = diagnostics.status(snapshot(puma, qd=np.array([0, 0, 0, 0, 5.6, 0.0])))
    assert status.level == diagnostics.WARN
    assert "joint 'joint5' velocity at 0.933 of its limit" in status.message


def test_payload_and_contact_are_shown(puma):
    from manip_dynamics.ros.robot import Payload
    load = Payload("tool0", 1.5, np.array([0.0, 0.01, 0.08]), np.eye(3) * 1e-3)
    values = values_of(diagnostics.status(snapshot(puma, payload=load, contact="no contact")))
    assert values["payload"] == "1.5 kg on tool0, com [0, 0.01, 0.08] m"
    assert values["contact"] == "no contact"


# ------------------------------------------------------------------ marker geometry


@pytest.mark.parametrize("q", [GOOD, np.array([0.4, 0.3, -0.8, 1.2, -0.5, 0.7]),
                               WRIST_SINGULAR], ids=["good", "other", "wrist_singular"])
def test_ellipsoid_axes_are_the_singular_vectors_lengths_the_singular_values(q):
    robot = build_robot(PUMA, "parameter", dict(parameters.defaults(), tip_link="tool0",
                                                marker_scale=0.5, force_marker_scale=0.05))
    array = markers.markers(markers.make_markers(robot.model), robot, q, Time())
    velocity, force, arrow = array.markers
    J_v = kin.jacobian(robot.model, q, "tool0", "base_link")[:3]
    U, sigma, _ = np.linalg.svd(J_v)
    for marker in (velocity, force):
        assert marker.type == Marker.SPHERE and marker.action == Marker.ADD
        assert marker.header.frame_id == "base_link"
        o = marker.pose.orientation
        R = matrix_from_quaternion([o.x, o.y, o.z, o.w])
        for i in range(3):  # the marker's i-th axis is ± the i-th left singular vector
            assert abs(R[:, i] @ U[:, i]) == pytest.approx(1.0, abs=1e-9), (marker.ns, i)
        tip = kin.forward_kinematics(robot.model, q).tip[:3, 3]
        p = marker.pose.position
        np.testing.assert_allclose([p.x, p.y, p.z], tip, atol=1e-12)
    diameters = np.array([velocity.scale.x, velocity.scale.y, velocity.scale.z])
    np.testing.assert_allclose(diameters, 2 * 0.5 * sigma, atol=1e-12)
    forces = np.array([force.scale.x, force.scale.y, force.scale.z])
    inverse = np.minimum(1 / np.maximum(sigma, 1e-300), markers.FORCE_CAP_RATIO / sigma[0])
    np.testing.assert_allclose(forces, 2 * 0.05 * inverse, rtol=1e-9)
    assert arrow.type == Marker.ARROW and arrow.action == Marker.DELETE  # no estimator


def test_force_arrow_from_the_tip_along_the_estimated_force(puma):
    """External joint torques r = Jᵀ F of a known push F: the arrow is F, drawn from the tip."""
    F = np.array([10.0, 0.0, -20.0, 0.0, 0.0, 0.0])  # the environment on the tip, base axes
    r = kin.jacobian(puma.model, GOOD, "tool0", "base_link").T @ F
    array = markers.markers(markers.make_markers(puma.model), puma, GOOD, Time(),
                            external_torques=r)
    arrow = array.markers[2]
    assert arrow.action == Marker.ADD
    start, end = ([p.x, p.y, p.z] for p in arrow.points)
    np.testing.assert_allclose(start, kin.forward_kinematics(puma.model, GOOD).tip[:3, 3],
                               atol=1e-12)
    np.testing.assert_allclose(np.subtract(end, start), 0.1 * F[:3], atol=1e-3)


# ------------------------------------------------------------------ over DDS


def statuses_of(received, name):
    return [s for array in received for s in array.status if s.name == name]


def wait_status(h, received, name, predicate, timeout=8.0, publish=None):
    """Spin (publishing ``publish`` every 10 ms) until a status of ``name`` fits."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if publish is not None:
            publish()
        h.spin_until(lambda: False, timeout=0.01)
        found = [s for s in statuses_of(received, name) if predicate(s)]
        if found:
            return found[-1]
    seen = [(s.level, s.message) for s in statuses_of(received, name)[-3:]]
    raise AssertionError(f"no fitting status of {name} within {timeout} s; last: {seen}")


def test_diagnostics_walked_through_over_dds(harness):
    h = harness
    received = h.listen(DiagnosticArray, "/diagnostics")
    node = start_node(h, tip_link="tool0")
    name = node.get_fully_qualified_name()
    status = wait_status(h, received, name, lambda s: True)
    assert status.level == diagnostics.ERROR and status.message.startswith("no model:")
    h.publish_description(PUMA)
    status = wait_status(h, received, name, lambda s: s.level != diagnostics.ERROR)
    assert (status.level, status.message) == (diagnostics.WARN, "no joint_states accepted yet")
    publisher = h.client.create_publisher(type(joint_state(JOINTS, GOOD)), "joint_states", 10)
    received.clear()
    good = joint_state(JOINTS, GOOD, np.zeros(6))
    status = wait_status(h, received, name, lambda s: s.level == diagnostics.OK,
                         publish=lambda: publisher.publish(good))
    assert float(values_of(status)["joint_states per second"]) > 0.0
    singular = joint_state(JOINTS, WRIST_SINGULAR)
    received.clear()
    status = wait_status(h, received, name, lambda s: "singularity" in s.message,
                         publish=lambda: publisher.publish(singular))
    assert status.level == diagnostics.WARN
    received.clear()
    status = wait_status(h, received, name, lambda s: "stale" in s.message)  # nothing sent
    assert status.level == diagnostics.WARN
    refused = joint_state(JOINTS[:5], GOOD[:5])
    received.clear()
    status = wait_status(h, received, name, lambda s: s.level == diagnostics.ERROR,
                         publish=lambda: publisher.publish(refused))
    assert "every joint_states refused: joint_states.name: expected every chain joint, " \
        "missing ['joint6']" in status.message


def test_markers_only_while_subscribed_and_at_most_30_hz(harness):
    h = harness
    node = start_node(h, robot_description=PUMA, tip_link="tool0")
    publisher = h.client.create_publisher(type(joint_state(JOINTS, GOOD)), "joint_states", 10)
    msg = joint_state(JOINTS, GOOD, stamp=(7, 0))
    for _ in range(20):  # nobody subscribes: nothing computed
        publisher.publish(msg)
        h.spin_until(lambda: False, timeout=0.01)
    assert node.joint_states.published == 0 and node.joint_states.markers_at == -math.inf
    received = h.listen(MarkerArray, "manip_dynamics/markers")
    deadline = time.monotonic() + 8.0
    while not received and time.monotonic() < deadline:
        publisher.publish(msg)
        h.spin_until(lambda: bool(received), timeout=0.002)
    assert received, "no ~/markers within 8 s"
    first = time.monotonic()
    sent = 0
    while time.monotonic() - first < 1.0:  # ~500 joint_states in a second
        publisher.publish(msg)
        sent += 1
        h.spin_until(lambda: False, timeout=0.002)
    h.spin_until(lambda: False, timeout=0.1)
    count = len(received) - 1
    assert count <= 1.1 * 30 + 2, f"{count} marker arrays for {sent} joint_states in 1 s"
    assert count >= 5, f"only {count} marker arrays for {sent} joint_states in 1 s"
    velocity = received[-1].markers[0]
    assert (velocity.ns, velocity.header.frame_id, velocity.header.stamp.sec) == (
        "velocity_ellipsoid", "base_link", 7)
