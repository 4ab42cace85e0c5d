"""~/contact never outlives its evidence: no effort, stopped joint_states, stuck stamps.

A real node runs in-process in the harness (the Panda, contact detection on); the samples
of tests/simulation.py's push (test_estimator.push_run: the wrench on the tip from T_ON to
T_OFF) are handed to its joint_states callback one by one, so the test decides exactly
which messages the node got; ~/contact is heard over DDS (reliable, transient local) and
/diagnostics' contact entry is read from the node's own snapshot and status function.
"""

import time

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from manip_dynamics.ros import diagnostics
from manip_dynamics.ros.joint_states import CONTACT_STALE_AFTER
from ros_helpers import start_node
from test_estimator import BASE, GAIN, T_ON, TIP, arm, armature, push_run, threshold

STAMP0 = 100 * 10 ** 9  # ns of sample 0


def message(run, k, stamp=None, effort=True):
    """Sample k of ``run`` as a JointState; stamp [ns] (default: STAMP0 + t[k])."""
    msg = JointState(name=list(run.joint_names), position=run.q[k].tolist(),
                     velocity=run.qd[k].tolist())
    if effort:
        msg.effort = run.tau[k].tolist()
    stamp = STAMP0 + round(run.t[k] * 1e9) if stamp is None else stamp
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10 ** 9)
    return msg


def contact_node(harness, xml, model):
    """Start the node on the arm with contact detection on; return it once it has its model."""
    node = start_node(harness, robot_description=xml, base_link=BASE, tip_link=TIP,
                      actuator_inertia=armature(model).tolist(), observer_gain=GAIN,
                      contact_threshold=[threshold()])
    assert harness.spin_until(lambda: node.state.robot is not None, timeout=60.0)
    return node


@pytest.fixture
def pushed(harness):
    """(harness, node, run, heard ~/contact values) with the node in contact at T_ON + 0.2 s."""
    xml, model = arm()
    _, run = push_run()
    node = contact_node(harness, xml, model)
    heard = []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    harness.client.create_subscription(Bool, f"{node.get_fully_qualified_name()}/contact",
                                       lambda msg: heard.append(msg.data), latched)
    handler = node.joint_states
    in_contact = int(round((T_ON + 0.2) / (run.t[1] - run.t[0])))
    for k in range(in_contact):
        handler.on_joint_states(message(run, k))
    assert handler.contact is True
    harness.spin_until(lambda: heard[-1:] == [True], timeout=5.0)
    assert heard[-1:] == [True]
    return harness, node, run, heard, in_contact


def contact_status(node):
    """The node's /diagnostics contact entry and status now."""
    status = diagnostics.status(node.joint_states.snapshot(node.get_fully_qualified_name()))
    values = {kv.key: kv.value for kv in status.values}
    return values.get("contact"), status


def test_effort_gone_mid_contact_makes_contact_unknown(pushed):
    h, node, run, heard, k0 = pushed
    for k in range(k0, k0 + 50):  # still pushed, positions and velocities still sent
        node.joint_states.on_joint_states(message(run, k, effort=False))
    assert h.spin_until(lambda: heard[-1:] == [False], timeout=5.0), heard
    contact, status = contact_status(node)
    assert contact == "unknown: joint_states carry no efforts"
    assert status.level == diagnostics.WARN and "contact unknown" in status.message
    # Efforts again: estimated again, the contact back on fresh evidence (the debounce).
    for k in range(k0 + 50, k0 + 100):
        node.joint_states.on_joint_states(message(run, k))
    assert h.spin_until(lambda: heard[-1:] == [True], timeout=5.0), heard
    assert contact_status(node)[0] == "in contact"


def test_joint_states_stopping_mid_contact_make_contact_unknown(pushed):
    h, node, run, heard, k0 = pushed
    started = time.monotonic()
    assert h.spin_until(lambda: heard[-1:] == [False], timeout=5.0), heard  # the timer
    assert time.monotonic() - started >= CONTACT_STALE_AFTER
    contact, status = contact_status(node)
    assert contact == f"unknown: no estimate for more than {CONTACT_STALE_AFTER:g} s"
    assert status.level == diagnostics.WARN


def test_stuck_stamps_are_said_not_estimated_as_nothing(harness, pushed):
    h, node, run, heard, k0 = pushed
    for k in range(k0, k0 + 10):  # all-zero stamps, still pushed
        node.joint_states.on_joint_states(message(run, k, stamp=0))
    assert h.spin_until(lambda: heard[-1:] == [False], timeout=5.0), heard
    contact, status = contact_status(node)
    assert contact.startswith("unknown: joint_states stamps do not advance (4 or more in a "
                              "row at 0.000000000 s)"), contact
    assert status.level == diagnostics.WARN


def test_all_zero_stamps_from_the_start_are_said(harness, capfd):
    xml, model = arm()
    _, run = push_run()
    node = contact_node(harness, xml, model)
    for k in range(int(T_ON * 1000) + 300):  # through the push
        node.joint_states.on_joint_states(message(run, k, stamp=0))
    assert node.joint_states.contact is False
    contact, status = contact_status(node)
    assert contact.startswith("unknown: joint_states stamps do not advance"), contact
    assert status.level == diagnostics.WARN
    said = capfd.readouterr().err
    assert said.count("contact: unknown (joint_states stamps do not advance") == 1, said


@pytest.mark.parametrize("late", [0.05, -0.05])
def test_jittered_stamps_give_one_contact_in_the_node(harness, late):
    # Every tenth stamp 50 ms late or early: before the stamp rules, a restart every
    # 40 ms and about 25 contact flips during the push; now one on, one off.
    xml, model = arm()
    _, run = push_run()
    node = contact_node(harness, xml, model)
    changes = []
    handler = node.joint_states
    for k in range(len(run.t)):
        stamp = STAMP0 + round((run.t[k] + (late if k % 10 == 9 else 0.0)) * 1e9)
        before = handler.contact
        handler.on_joint_states(message(run, k, stamp=stamp))
        if handler.contact != before:
            changes.append((round(run.t[k], 3), handler.contact))
    assert [state for _, state in changes] == [False, True, False], changes
    assert handler.estimator.observer.restarts == 0
    assert handler.contact_unknown is None
