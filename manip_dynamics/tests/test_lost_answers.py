"""Answers rclpy could not deliver (issue 26, item 13): the node sends them again, up to 1 s.

The node in this process (the harness's context and executor; its long services spun by
their own thread), a plain client in a context of its own that calls once, real DDS. The
loss rmw_fastrtps causes now and then (a reply to a client whose reply reader is not matched
yet) is made deterministic by this suite's one narrow failure injection: the real service
handle of one service is wrapped (:class:`LosingSends`) so that its first sends do what
rclpy's ``service_send_response`` does when rmw gives up, issue the RuntimeWarning "failed to
send response (timeout): client will not receive response" and send nothing. Everything
else, the later sends included, is real.
"""

import time
import warnings

import numpy as np
import pytest
import rclpy
from manip_dynamics_interfaces.srv import CheckTrajectory, ComputeJacobian
from rclpy.executors import SingleThreadedExecutor
from trajectory_msgs.msg import JointTrajectoryPoint

from manip_dynamics import kinematics as kin
from manip_dynamics.ros.answers import NOT_SENT
from ros_helpers import start_node
from test_robustness import PUMA, PUMA_JOINTS, PUMA_MODEL, jacobian_request

Q = [0.1, 0.7, -0.4, 0.3, 0.5, 0.2]
RMW_SAYS = f"{NOT_SENT}: client will not receive response"


class LosingSends:
    """A real service handle whose first ``losses`` sends are lost as rmw_fastrtps loses them.

    Everything else (the wait set, taking requests, the later sends) goes to the real handle.
    """

    def __init__(self, handle, losses):
        """Wrap ``handle`` (an rclpy Service's own ``_rclpy.Service``)."""
        self._handle, self.losses, self.sends = handle, losses, 0

    def __getattr__(self, name):
        return getattr(self._handle, name)

    def __enter__(self):
        return self._handle.__enter__()

    def __exit__(self, *exc):
        return self._handle.__exit__(*exc)

    def service_send_response(self, response, header):
        """Lose the first ``losses`` answers (rclpy's warning, nothing sent), send the rest."""
        self.sends += 1
        if self.sends <= self.losses:
            warnings.warn(RMW_SAYS, RuntimeWarning)
            return
        self._handle.service_send_response(response, header)


def lose_answers(node, name, losses):
    """Make the first ``losses`` answers of service ``name`` of ``node`` lost; return the wrap."""
    service = next(s for s in node.services if s.srv_name.endswith(f"/{name}"))
    losing = LosingSends(service.handle, losses)
    service._Service__service = losing  # rclpy's Service keeps its handle in this one attribute
    return losing


class PlainClient:
    """A client node in a context and executor of its own, calling once, no resend."""

    def __init__(self, harness):
        """Make it in the harness's namespace; the harness's executor is spun beside it."""
        self.harness = harness
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("plain_client", namespace=harness.namespace,
                                      context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout):
        """Spin both executors until ``predicate()`` or ``timeout`` s; return its last value."""
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            self.harness.executor.spin_once(timeout_sec=0.002)
            self.executor.spin_once(timeout_sec=0.002)
        return predicate()

    def call_once(self, srv_type, name, request, timeout=5.0):
        """Call once as soon as the service is ready; return the future (done or not)."""
        client = self.node.create_client(srv_type, name)
        assert self.spin_until(client.service_is_ready, 10.0), f"{name} not ready"
        future = client.call_async(request)
        self.spin_until(future.done, timeout)
        return future

    def close(self):
        """Destroy the node, shut its context down."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def plain_client(harness):
    """Yield a :class:`PlainClient` beside the harness, closed after."""
    client = PlainClient(harness)
    try:
        yield client
    finally:
        client.close()


def check_request():
    """Return a 3-point check_trajectory request on the PUMA."""
    request = CheckTrajectory.Request()
    request.trajectory.points = [JointTrajectoryPoint(positions=Q) for _ in range(3)]
    for k, point in enumerate(request.trajectory.points):
        point.time_from_start.nanosec = 100_000_000 * k
    return request


@pytest.mark.parametrize("name", ["compute_jacobian", "check_trajectory"])
def test_a_lost_first_answer_is_sent_again(harness, plain_client, capfd, name):
    """The first answer is lost; the client, calling once, gets it anyway, within 1 s."""
    node = start_node(harness, robot_description=PUMA, tip_link="tool0")
    owner = node._long.node if name == "check_trajectory" else node  # its thread's node
    losing = lose_answers(owner, name, 1)
    srv_type, request = ((ComputeJacobian, jacobian_request(PUMA_JOINTS, Q))
                         if name == "compute_jacobian" else (CheckTrajectory, check_request()))
    sent = time.monotonic()
    future = plain_client.call_once(srv_type, f"manip_dynamics/{name}", request, timeout=3.0)
    waited = time.monotonic() - sent
    log = ""
    deadline = time.monotonic() + 2.0  # the line is written once the send returned: later
    while "was delivered" not in log and time.monotonic() < deadline:
        plain_client.spin_until(lambda: False, 0.02)
        log += capfd.readouterr().err
    assert future.done(), f"the lost answer was not sent again (sends: {losing.sends}); {log}"
    assert losing.sends == 2
    assert waited < 1.0, f"answered after {waited:.2f} s"
    response = future.result()
    assert response.success, response.message
    if name == "compute_jacobian":
        np.testing.assert_allclose(np.reshape(response.jacobian.data, (6, 6)),
                                   kin.jacobian(PUMA_MODEL, np.array(Q), "tool0", "base_link"),
                                   atol=1e-12)
    assert "was delivered" in log and RMW_SAYS.split(": ")[1] in log, log
    assert NOT_SENT not in log.replace(f"({RMW_SAYS})", ""), log  # said once, by the node


def test_an_answer_never_delivered_is_given_up_after_a_second_with_one_error(
        harness, plain_client, capfd):
    """Every send lost: tried again for 1 s, then one error line; the node serves on."""
    node = start_node(harness, robot_description=PUMA, tip_link="tool0")
    losing = lose_answers(node, "compute_jacobian", 1000)
    future = plain_client.call_once(ComputeJacobian, "manip_dynamics/compute_jacobian",
                                    jacobian_request(PUMA_JOINTS, Q), timeout=2.0)
    assert not future.done()
    log = capfd.readouterr().err
    tries = losing.sends
    plain_client.spin_until(lambda: False, 0.5)  # nothing more is tried
    assert losing.sends == tries
    errors = [line for line in log.splitlines() if "could not be delivered" in line]
    assert len(errors) == 1, log
    assert "compute_jacobian" in errors[0] and "client will not receive response" in errors[0]
    assert 3 <= tries <= 10, tries
    reply = plain_client.call_once(CheckTrajectory, "manip_dynamics/check_trajectory",
                                   check_request())
    assert reply.done() and reply.result().success
