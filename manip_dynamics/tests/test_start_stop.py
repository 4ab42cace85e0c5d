"""The node's source of truth, start and stop: the way back from the parameter to the topic,
signals at any time of the start, stops under a flood, a duplicate node name, huge inputs.

Real rclpy and DDS: the node in this process (a private context) where its parameters are
exercised, the installed executable as its own process where signals are.
"""

import contextlib
import os
import pathlib
import re
import signal
import time

import numpy as np
import pytest
from manip_dynamics_interfaces.srv import ComputeJacobian
from sensor_msgs.msg import JointState

from manip_dynamics import kinematics as kin
from manip_dynamics.ros.node import NAME_CHECK_DELAY, NAME_CHECKS
from ros_helpers import start_node
from test_robustness import (PUMA, PUMA_JOINTS, PUMA_MODEL, NodeProcess, call, flood,
                             jacobian_request, set_parameter, set_parameters_atomically,
                             wait_ready)
from urdf_corpus import TWO_LINK

Q = (0.1, 0.7, -0.4, 0.3, 0.5, 0.2)


def puma_jacobian(h):
    """Return the node's reply to a PUMA Jacobian request at Q."""
    return call(h, ComputeJacobian, jacobian_request(PUMA_JOINTS, Q))


def two_link_jacobian(h):
    return call(h, ComputeJacobian, jacobian_request(["joint1", "joint2"], [0.1, 0.2]))


def serves_puma(h):
    response = puma_jacobian(h)
    if not response.success:
        return False
    np.testing.assert_allclose(np.reshape(response.jacobian.data, (6, 6)),
                               kin.jacobian(PUMA_MODEL, np.array(Q), "tool0", "base_link"),
                               atol=1e-12)
    return True


# ============================================ the way back from the parameter to the topic


@pytest.mark.parametrize("started_with", ["topic", "parameter"])
def test_emptying_robot_description_goes_back_to_the_topic(harness, started_with):
    """Issue 17 item 3: parameter two-link (tip "tool") -> "" -> the topic's PUMA, judged then.

    Emptying robot_description withdraws the parameter's model: while the topic's description
    does not fit the parameters, the node has no model and says why; tip_link is judged
    against the topic's description, not the withdrawn XML.
    """
    if started_with == "topic":
        start_node(harness, tip_link="tool0")
    else:
        start_node(harness, robot_description=TWO_LINK, tip_link="tool")
    harness.publish_description(PUMA)
    if started_with == "topic":
        assert harness.spin_until(lambda: serves_puma(harness), timeout=30)
        result = set_parameters_atomically(harness, robot_description=TWO_LINK, tip_link="tool")
        assert result.successful, result.reason
    assert two_link_jacobian(harness).success
    harness.spin_until(lambda: False, timeout=0.5)  # the latched PUMA is heard meanwhile

    result = set_parameter(harness, "robot_description", "")
    assert result.successful, result.reason  # the way back always succeeds
    response = two_link_jacobian(harness)
    assert not response.success, "still serving the withdrawn two-link model"
    assert response.message.startswith("no model: robot_description parameter emptied; the "
                                       "topic's description is refused"), response.message
    assert "tip_link" in response.message and "tool" in response.message, response.message
    assert not puma_jacobian(harness).success

    # tip_link is judged against the topic's description: tool0 fits it.
    result = set_parameter(harness, "tip_link", "nowhere")
    assert not result.successful and "tip_link" in result.reason, result.reason
    result = set_parameter(harness, "tip_link", "tool0")
    assert result.successful, result.reason
    assert serves_puma(harness)


def test_emptying_with_fitting_parameters_in_the_same_call_switches_at_once(harness):
    start_node(harness, robot_description=TWO_LINK, tip_link="tool")
    harness.publish_description(PUMA)
    harness.spin_until(lambda: False, timeout=0.5)  # the latched PUMA is heard
    result = set_parameters_atomically(harness, robot_description="", tip_link="tool0")
    assert result.successful, result.reason
    assert serves_puma(harness)  # no wait: judged and installed within the call
    assert not two_link_jacobian(harness).success


def test_emptying_with_nothing_on_the_topic_says_so_until_it_comes(harness):
    start_node(harness, robot_description=TWO_LINK, tip_link="tool")
    assert two_link_jacobian(harness).success
    result = set_parameters_atomically(harness, robot_description="", tip_link="tool0")
    assert result.successful, result.reason
    response = two_link_jacobian(harness)
    assert response.message == ("no model: robot_description parameter emptied; nothing on "
                                "the robot_description topic yet"), response.message
    harness.publish_description(PUMA)
    assert harness.spin_until(lambda: serves_puma(harness), timeout=30)


# ============================================== compute_jacobian far from the frame (item 7)


@pytest.fixture(scope="module")
def puma_robot():
    from manip_dynamics.ros import parameters
    from manip_dynamics.ros.model_state import build_robot

    return build_robot(PUMA, "parameter", dict(parameters.defaults(), tip_link="tool0"))


def far_point_reply(robot, distance):
    from geometry_msgs.msg import Point

    from manip_dynamics.ros import services

    request = jacobian_request(PUMA_JOINTS, Q, reference_point=Point(x=distance))
    response = ComputeJacobian.Response()
    assert services.answer(services.compute_jacobian, robot, None, request, response) is None
    return response


@pytest.mark.parametrize("distance", [1e103, 1e200, 1e300])
def test_a_point_too_far_for_the_measures_is_refused_by_name(puma_robot, distance):
    """Issue 17 item 7: J is finite, its manipulability overflows: name reference_point."""
    response = far_point_reply(puma_robot, distance)
    assert not response.success
    assert response.message == (
        f"reference_point: {distance:.3g} m from the origin of 'tool0' is too far: the "
        f"Jacobian is finite but its manipulability and condition number overflow float64; "
        f"give a point nearer the frame"), response.message


@pytest.mark.parametrize("distance", [10.0, 1e20])
def test_a_far_point_whose_measures_are_finite_is_answered(puma_robot, distance):
    response = far_point_reply(puma_robot, distance)
    assert response.success, response.message
    point = np.array([distance, 0.0, 0.0])
    np.testing.assert_allclose(np.reshape(response.jacobian.data, (6, 6)),
                               kin.jacobian(PUMA_MODEL, np.array(Q), "tool0", "base_link",
                                            point=point), rtol=1e-12, atol=1e-12)
    assert np.isfinite(response.jacobian.manipulability)


# ==================================================== two nodes of one full name (item 6)


def test_a_second_node_of_the_same_full_name_warns(harness, tmp_path):
    first = NodeProcess(harness.namespace, tmp_path, tip_link="tool0", robot_description=PUMA)
    second = None
    try:
        wait_ready(harness)
        # The first one's own looks at the graph are over (it was alone then).
        harness.spin_until(lambda: False, timeout=NAME_CHECK_DELAY * NAME_CHECKS + 0.5)
        second = NodeProcess(harness.namespace, tmp_path, tip_link="tool0",
                             robot_description=PUMA)
        warning = f"another node named {harness.namespace}/manip_dynamics is already on the graph"
        deadline = time.monotonic() + 30
        while warning not in second.log_path.read_text() and time.monotonic() < deadline:
            time.sleep(0.1)
        second_code, _, second_log = second.stop()
        first_code, _, first_log = first.stop()
    finally:
        first.kill()
        if second is not None:
            second.kill()
    assert warning in second_log, second_log
    assert "another node named" not in first_log, first_log  # alone when it checked
    assert first_code == 0 and second_code == 0


# =========================================================== signals at any time (item 4)


SIGNAL_TIMES = [(sig, after) for after in (0.05, 0.3, 1.0)
                for sig in (signal.SIGINT, signal.SIGTERM)]


def catches_sigterm(pid):
    """Return True once process ``pid`` has a handler of its own for SIGTERM (Linux /proc).

    The executable installs its SIGINT handler, then its SIGTERM handler, on its first lines;
    before that no program can handle a signal (Python's defaults apply: SIGTERM kills, and
    SIGINT raises in Python's own start-up, whose SIGINT handler is already installed, so
    only the SIGTERM bit marks the moment both are the executable's).
    """
    try:
        with open(f"/proc/{pid}/status") as status:
            for line in status:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except FileNotFoundError:
        pass
    return False


@pytest.mark.parametrize("sig, after", SIGNAL_TIMES,
                         ids=[f"{s.name}-{t}s" for s, t in SIGNAL_TIMES])
def test_a_signal_early_in_the_start_exits_zero_without_traceback(harness, tmp_path, sig,
                                                                  after):
    """Issue 17 item 4: during the imports (0.05, 0.3 s) or the model's build (1 s).

    At ``after`` s from the start, or as soon as the handlers are installed where the
    interpreter's own start takes longer (a loaded machine: 0.05 s was once before the
    first line, and SIGTERM killed the process by Python's default).
    """
    started = time.monotonic()
    node = NodeProcess(harness.namespace, tmp_path, tip_link="tool0", robot_description=PUMA)
    try:
        while not catches_sigterm(node.process.pid):
            assert node.process.poll() is None and time.monotonic() - started < 30.0, \
                "the executable never installed its SIGTERM handler"
            time.sleep(0.001)
        time.sleep(max(0.0, started + after - time.monotonic()))
        delay = time.monotonic() - started
        code, seconds, output = node.stop(sig)
    finally:
        node.kill()
    assert code == 0, f"{sig.name} at {delay:.3f} s: exit code {code}\n{output}"
    assert "Traceback" not in output and "KeyboardInterrupt" not in output, output


#: The test instrument (tests/signal_injection/sitecustomize.py): the node's process sends
#: itself a signal from inside a chosen Python function, while its callers are on the stack.
INJECTION = pathlib.Path(__file__).parent / "signal_injection"
GRACE = 0.5  # s: bin/manip_dynamics_node's GRACE, a start-up step's time after a signal


def signalled_from_inside(harness, tmp_path, sig, inside, after_import="", **env):
    """Start the node with a signal sent from inside ``inside``; return (code, s, output).

    ``s``: from the signal to the process's end (both CLOCK_MONOTONIC). The test fails if the
    signal was never sent (the function was not called: the instrument no longer fits).
    """
    path = os.pathsep.join(p for p in (str(INJECTION), os.environ.get("PYTHONPATH")) if p)
    node = NodeProcess(harness.namespace, tmp_path, tip_link="tool0", robot_description=PUMA,
                       env=dict(env, PYTHONPATH=path, SIGNAL_INSIDE=inside,
                                SIGNAL_AFTER_IMPORT=after_import, SIGNAL_NAME=sig.name))
    try:
        code, output = node.wait(timeout=60.0)
        ended = time.monotonic()
    finally:
        node.kill()
    sent = re.search(r"\[signal_injection\] \w+ inside \S+ at ([\d.]+)", output)
    assert sent, f"the signal was never sent from inside {inside}:\n{output}"
    return code, ended - float(sent.group(1)), output


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_a_signal_while_an_extension_calls_back_into_python_exits_zero(
        harness, tmp_path, sig):
    """The CI failure of 2026-12-20: the signal inside an extension's module init.

    It was manifold3d's (nanobind; trimesh imported it, yourdfpy imported trimesh), whose C++
    init creates Python enums. The executable's handler used to raise KeyboardInterrupt
    wherever the main thread was: raised there, it crossed C++ code that cannot pass it on,
    terminate() aborted the process (exit code -6). The URDF reader no longer imports
    yourdfpy; lxml.etree's init (Cython, after it imported lxml._elementpath) creates
    Python enums the same way. A stop signal raises nothing; before rclpy.init() (this
    import is made before it), the process exits at once.
    """
    code, seconds, output = signalled_from_inside(harness, tmp_path, sig, "enum.py:__call__",
                                                  after_import="lxml._elementpath")
    assert code == 0, f"exit code {code}\n{output}"
    assert "Traceback" not in output and "terminate called" not in output, output
    assert "stopped before ROS" in output, output
    assert seconds < 1.0, (seconds, output)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_a_signal_during_the_first_models_warm_up_tears_down(harness, tmp_path, sig):
    """After rclpy.init(), the start-up stops at its next step, with the full teardown."""
    code, seconds, output = signalled_from_inside(harness, tmp_path, sig,
                                                  "ros/model_state.py:warm_up")
    assert code == 0, f"exit code {code}\n{output}"
    assert "Traceback" not in output and "without tearing down" not in output, output
    assert output.count("stopped: teardown took") == 1, output
    assert seconds < 1.5, (seconds, output)


def test_a_signal_while_the_kernels_compile_ends_the_process_within_the_grace(
        harness, tmp_path):
    """Compiling the kernels (an empty numba cache: a minute or more) is not waited for.

    The signal comes inside numba's compile_extra, on the first kernel the warm-up compiles;
    one step of the warm-up then lasts seconds, past GRACE: the process says so and ends
    with code 0, without the teardown it cannot reach.
    """
    cache = tmp_path / "numba_cache"
    cache.mkdir()
    code, seconds, output = signalled_from_inside(harness, tmp_path, signal.SIGINT,
                                                  "numba/core/compiler.py:compile_extra",
                                                  NUMBA_CACHE_DIR=str(cache))
    assert code == 0, f"exit code {code}\n{output}"
    assert "Traceback" not in output, output
    assert "SIGINT while starting: a start-up step" in output \
        and "stopped without tearing down" in output, output
    assert GRACE < seconds < GRACE + 1.5, (seconds, output)


# ================================================= every stop within 0.5 s, under a flood


@contextlib.contextmanager
def node_under_flood(harness, tmp_path):
    """Yield the installed node's NodeProcess on the PUMA, serving, under a joint_states flood."""
    node = NodeProcess(harness.namespace, tmp_path, tip_link="tool0", robot_description=PUMA)
    publisher = None
    try:
        wait_ready(harness)
        assert harness.spin_until(lambda: call(harness, ComputeJacobian, jacobian_request(
            PUMA_JOINTS, Q)).success)
        publisher = flood(harness.namespace, 15)
        gravity = harness.listen(JointState, "manip_dynamics/gravity_torques")
        assert harness.spin_until(lambda: len(gravity) > 10, timeout=10)
        yield node
    finally:
        node.kill()
        if publisher is not None:
            publisher.kill()
            publisher.wait()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_stops_under_a_joint_states_flood_take_well_under_a_second(harness, tmp_path, sig):
    """Issue 12: one SIGINT took 2.7 s. Three stops under a flood, all outputs computed.

    On a machine loaded by other jobs a single stop may take longer than its own work, so:
    the fastest of three within 0.5 s and every one within 1.5 s (2.7 s fails both).
    """
    seconds = []
    for _ in range(3):
        with node_under_flood(harness, tmp_path) as node:
            code, took, log = node.stop(sig)
        assert code == 0 and "Traceback" not in log and "stopped: teardown took" in log, log
        seconds.append(took)
    print(f"{sig.name} under a flood: {', '.join(f'{s:.3f}' for s in seconds)} s")
    assert min(seconds) < 0.5 and max(seconds) < 1.5, seconds


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_a_burst_of_signals_under_a_flood_stops_once_and_tears_down(harness, tmp_path, sig):
    """40 signals 3 ms apart (a user holding Ctrl-C, a supervisor repeating SIGTERM).

    The executable used to raise an interrupt for every signal: one that landed inside rclpy's
    executor came out as a RuntimeError from take_message or a half-built Task (about one
    stop in 40 under a flood, a failed CI run), and the later ones cut the teardown short
    (no "stopped" line, every time). Once spinning, a signal only shuts rclpy down.
    """
    with node_under_flood(harness, tmp_path) as node:
        for _ in range(40):
            if node.process.poll() is not None:
                break
            node.process.send_signal(sig)
            time.sleep(0.003)
        code, took, log = node.stop(sig)
    assert code == 0, log
    assert "Traceback" not in log and "Exception ignored" not in log, log
    assert log.count("stopped: teardown took") == 1, log
