"""The node and a hostile .xacro: a parameter change is bounded by xacro_timeout.

The library side of the sandbox (user, limits, entities) is tested in
test_description.py; here the node's view: a macro bomb named by
``robot_description_file`` is refused within ``xacro_timeout`` plus a margin, the
refusal names the parameter, and the old model keeps serving after it.
"""

import time

import pytest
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
