"""~/identify_payload through the node: MuJoCo's joint states streamed on joint_states.

The data of tests/identification_data.py (MuJoCo from the Panda's URDF carrying a 1.5 kg box;
efforts = applied torques + 0.05 N·m noise, 1 kHz stamps) is published message by message to
a node in this process, which buffers it (identification_buffer) and fits on request. Then
the fitted load is applied and the same data replayed: the external-torque estimate, which
would read the load's gravity torque without it, is below 1 % of it.
"""

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from identification_data import LOAD_COM, LOAD_MASS, arm, held_poses, still
from manip_dynamics import dynamics
from manip_dynamics.payload import with_payload
from manip_dynamics_interfaces.srv import GetModel, IdentifyPayload
from ros_helpers import start_node

STAMP0 = 1_000  # s: the data's t = 0 on the stamps


def panda_node(harness, **parameters):
    xml, model, tip = arm("panda")
    node = start_node(harness, robot_description=xml, base_link="panda_link0", tip_link=tip,
                      **parameters)
    return node, model, tip


def stream(harness, node, samples, model, on_each=None):
    """Publish every sample as a joint_states message and let the node take each one."""
    publisher = harness.client.create_publisher(JointState, "joint_states", 10)
    names = list(model.joint_names)
    handler = node.joint_states
    for k in range(len(samples.t)):
        ns = int(round((STAMP0 + samples.t[k]) * 1e9))
        msg = JointState(name=names, position=samples.q[k].tolist(),
                         velocity=samples.qd[k].tolist(), effort=samples.tau[k].tolist())
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        before = handler.accepted
        publisher.publish(msg)
        assert harness.spin_until(lambda: handler.accepted > before, 2.0), f"sample {k} lost"
        if on_each is not None:
            on_each(k)


def identify(harness, **fields):
    return harness.call(IdentifyPayload, "manip_dynamics/identify_payload",
                        IdentifyPayload.Request(**fields), timeout=20.0)


def test_mass_and_centre_of_mass_from_held_poses_then_applied(harness):
    node, model, tip = panda_node(harness, observer_gain=50.0)
    data = held_poses("panda")
    stream(harness, node, data, model)
    assert len(node.state.robot.samples) == len(data.t)
    response = identify(harness, apply=True)
    assert response.success, response.message
    com = np.array([response.inertia.com.x, response.inertia.com.y, response.inertia.com.z])
    assert abs(response.inertia.m - LOAD_MASS) < 0.01 * LOAD_MASS, response.inertia.m
    assert np.linalg.norm(com - LOAD_COM) < 0.003, com
    assert response.applied and response.samples > 0.9 * len(data.t)
    assert list(response.standard_deviation[4:]) == [0.0] * 6  # the inertia: not fitted
    assert "fitted the mass and centre of mass" in response.message
    info = harness.call(GetModel, "manip_dynamics/get_model", GetModel.Request())
    assert info.payload_frame == tip and info.payload.m == response.inertia.m
    assert len(node.state.robot.samples) == 0  # a new payload: the buffer starts again

    # The same data again: with the load applied, the external torques read (almost) nothing.
    loaded = with_payload(model, tip, LOAD_MASS, LOAD_COM, np.zeros((3, 3)))
    load_torque = np.abs(dynamics.gravity_term(loaded, data.q)
                         - dynamics.gravity_term(model, data.q)).max()
    external = []
    handler = node.joint_states
    handler.estimates_wanted = (True, False, False)  # as if ~/external_torques had a reader
    handler.planned_at = float("inf")                # keep it so (no subscriber count)

    def keep(k):
        if (data.t[k] % 1.5) > 0.3:  # 0.3 s into each pose: the observer has settled
            external.append(handler.external[2])
    stream(harness, node, data, model, keep)
    worst = np.abs(np.array(external)).max()
    assert worst < 0.01 * load_torque, (worst, load_torque)


def test_a_still_arm_does_not_determine_the_inertia(harness):
    node, model, _ = panda_node(harness)
    stream(harness, node, still("panda"), model)
    response = identify(harness, inertia=True, apply=True)
    assert not response.success and not response.applied
    assert "inertia" in response.message and "not excited" in response.message, \
        response.message
    assert node.state.robot.payload is None  # nothing changed


def test_refusals_name_the_reason_and_change_nothing(harness):
    node, model, _ = panda_node(harness)
    response = identify(harness)
    assert not response.success and "no buffered joint_states" in response.message
    response = identify(harness, frame="no_such_frame")
    assert not response.success
    response = identify(harness, window=-1.0)
    assert not response.success and response.message.startswith("window:"), response.message
    stream(harness, node, held_poses("panda", poses=1, hold=0.02), model)
    response = identify(harness, frame="panda_link0")
    assert not response.success and "fixed to the base" in response.message, response.message
    assert node.state.robot.payload is None


@pytest.mark.parametrize("seconds", [0.0])
def test_no_buffer_when_it_is_off(harness, seconds):
    node, model, _ = panda_node(harness, identification_buffer=seconds)
    assert node.state.robot.samples is None
    response = identify(harness)
    assert not response.success and response.message.startswith("identification_buffer: 0")
