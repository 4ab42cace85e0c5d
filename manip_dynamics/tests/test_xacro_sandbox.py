"""The node and a hostile .xacro: a parameter change is bounded by xacro_timeout.

The library side of the sandbox (user, limits, entities) is tested in
test_description.py; here the node's view: a macro bomb named by
``robot_description_file`` is refused within ``xacro_timeout`` plus a margin, the
refusal names the parameter, and the old model keeps serving after it.
"""

import time

import pytest
from geometry_msgs.msg import PoseStamped
from manip_dynamics_interfaces.srv import ComputeJacobian
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from ros_helpers import config_text, start_node
from test_description import bomb


def tip_x(harness):
    request = ComputeJacobian.Request()
    request.joint_state = JointState(name=["joint1", "joint2"], position=[0.0, 0.0])
    response = harness.call(ComputeJacobian, "manip_dynamics/compute_jacobian", request)
    assert response.success, response.message
    return response.tip_pose.position.x


def set_file(harness, location, timeout):
    request = SetParameters.Request()
    request.parameters.append(Parameter("robot_description_file",
                                        value=location).to_parameter_msg())
    return harness.call(SetParameters, "manip_dynamics/set_parameters", request,
                        timeout=timeout).results[0]


def test_a_macro_bomb_is_refused_within_xacro_timeout_and_the_old_model_serves(
        harness, readable_dir):
    urdf = readable_dir / "two_link.urdf"
    urdf.write_text(config_text("two_link_planar.urdf"))
    start_node(harness, robot_description_file=str(urdf), xacro_timeout=1.0)
    assert tip_x(harness) == pytest.approx(2.0)
    path = readable_dir / "bomb.urdf.xacro"
    path.write_text(bomb(12))  # in-process, xacro took 51 s of the executor on this one
    start = time.monotonic()
    result = set_file(harness, str(path), timeout=15.0)
    waited = time.monotonic() - start
    assert not result.successful
    assert "bomb.urdf.xacro" in result.reason and "the limit (the parameter xacro_timeout)" \
        in result.reason, result.reason
    assert waited < 1.0 + 8.0, waited  # the limit, Python's start, DDS, a busy machine
    assert tip_x(harness) == pytest.approx(2.0)  # the old model, still served


def test_the_node_serves_while_a_parameter_change_expands_a_xacro(harness, readable_dir):
    """Issue #26 item 2: the expansion runs off the executor thread; the old model serves.

    While a macro bomb named by robot_description_file expands (up to xacro_timeout = 3 s),
    compute_jacobian answers within a second each time and joint_states still gives
    ee_pose; then the set_parameters answer refuses it, naming the limit. Before, the
    node's executor was inside the parameter callback for the whole expansion: the first
    call meanwhile waited about 3 s.
    """
    urdf = readable_dir / "two_link.urdf"
    urdf.write_text(config_text("two_link_planar.urdf"))
    start_node(harness, robot_description_file=str(urdf), xacro_timeout=3.0)
    assert tip_x(harness) == pytest.approx(2.0)
    path = readable_dir / "bomb.urdf.xacro"
    path.write_text(bomb(12))
    set_file(harness, str(urdf), timeout=15.0)  # the client matched: the next is sent once
    client = harness._clients[(SetParameters, "manip_dynamics/set_parameters")]
    request = SetParameters.Request()
    request.parameters.append(Parameter("robot_description_file",
                                        value=str(path)).to_parameter_msg())
    poses = harness.listen(PoseStamped, "manip_dynamics/ee_pose")
    publisher = harness.client.create_publisher(JointState, "joint_states", 10)
    started = time.monotonic()
    future = client.call_async(request)
    latencies, posed = [], 0
    while not future.done() and time.monotonic() - started < 15.0:
        publisher.publish(JointState(name=["joint1", "joint2"], position=[0.1, 0.2]))
        sent = time.monotonic()
        assert tip_x(harness) == pytest.approx(2.0)
        latencies.append(time.monotonic() - sent)
        posed = len(poses)
    assert future.done(), "no answer to set_parameters within 15 s"
    [result] = future.result().results
    assert not result.successful
    assert "the limit (the parameter xacro_timeout)" in result.reason, result.reason
    assert time.monotonic() - started > 2.0  # it did expand meanwhile (3 s of CPU)
    assert len(latencies) >= 3 and max(latencies) < 1.0, latencies
    assert posed >= 3, posed  # joint_states' outputs went on during the expansion
    assert tip_x(harness) == pytest.approx(2.0)  # the old model, still served
