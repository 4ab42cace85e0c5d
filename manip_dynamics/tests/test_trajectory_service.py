"""~/check_trajectory and ~/compute_dynamics end to end: the installed node as its own process.

The node runs on the PUMA 560 (actuator inertia as config/puma560.yaml) in a namespace of
its own (test_client's fixture); the test process calls it through
:class:`manip_dynamics.client.ManipDynamicsClient` over DDS and compares with the node's
inverse_dynamics answers and with the library computed here.
"""

import math
import re

import numpy as np
import pytest

from manip_dynamics import dynamics, task_space, trajectory
from manip_dynamics import kinematics as kin
from manip_dynamics.client import ManipDynamicsError
from manip_dynamics.msg_adapters import client_messages as cm
import test_client
from test_client import GRAVITY, JOINTS, MODEL, ROOT, ROTOR

namespace, session = test_client.namespace, test_client.session  # its node, its sessions

SHUFFLE = [3, 5, 0, 2, 4, 1]  # request column k holds chain joint SHUFFLE[k]
WRENCH = np.array([4.0, -3.0, 20.0, 0.5, -0.2, 0.3])


def move(N=25, duration=1.2, seed=11):
    """Return (t, q, qd, qdd): a smooth PUMA move with its exact derivatives."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, N)
    a, w = rng.uniform(0.2, 0.5, 6), rng.uniform(1.0, 3.0, 6)
    return (t, a * np.sin(w * t[:, None]), a * w * np.cos(w * t[:, None]),
            -a * w * w * np.sin(w * t[:, None]))


@pytest.mark.parametrize("frame", ["", "tool0"], ids=["wrench_base_axes", "wrench_tool_axes"])
def test_efforts_per_point_are_the_inverse_dynamics_answers(session, frame):
    t, q, qd, qdd = move()
    names = [JOINTS[j] for j in SHUFFLE]
    result = session.client.check_trajectory(t, q[:, SHUFFLE], qd[:, SHUFFLE], qdd[:, SHUFFLE],
                                             joint_names=names, tip_wrench=WRENCH,
                                             tip_wrench_frame=frame)
    assert result.joint_names == JOINTS  # chain order out
    np.testing.assert_allclose(result.times, t, atol=1e-9)
    np.testing.assert_allclose(result.positions, q, atol=1e-15)
    np.testing.assert_allclose(result.velocities, qd, atol=1e-15)
    for i in (0, 9, 24):
        answer = session.client.inverse_dynamics(q[i], qd[i], qdd[i], joint_names=JOINTS,
                                                 tip_wrench=WRENCH, tip_wrench_frame=frame)
        np.testing.assert_allclose(result.efforts[i], answer.efforts, rtol=1e-12, atol=1e-9,
                                   err_msg=f"point {i}")
    # And the library here, every point.
    expected = trajectory.trajectory_efforts(MODEL, t, q, qd, qdd, GRAVITY, ROTOR, WRENCH,
                                             "tool0", frame or "base_link")
    np.testing.assert_allclose(result.efforts, expected.effort, rtol=1e-12, atol=1e-9)


def test_velocities_and_accelerations_computed_when_not_given(session):
    t, q, _, _ = move(N=60)
    result = session.client.check_trajectory(t, q)
    qd, qdd = trajectory.derivatives(result.times, q)
    np.testing.assert_allclose(result.velocities, qd, atol=1e-10)
    np.testing.assert_allclose(result.accelerations, qdd, atol=1e-7)


def test_too_fast_then_replayed_at_the_time_scale(session):
    t, q, qd, qdd = move(N=80, duration=0.8, seed=2)
    k0 = 10.0  # the move, ten times faster
    fast = session.client.check_trajectory(t / k0, q, qd * k0, qdd * k0 ** 2)
    assert not fast.within_limits and fast.first_violation >= 0
    assert "exceeds its limit" in fast.violation
    k = fast.time_scale
    assert 1.0 < k < math.inf
    slow = session.client.check_trajectory(t / k0 * k, q, qd * k0 / k, qdd * (k0 / k) ** 2)
    assert slow.within_limits, slow.violation
    assert slow.first_violation == -1 and slow.violation == ""
    assert slow.time_scale == pytest.approx(1.0)
    peak = max(slow.peak_effort_ratio.max(), slow.peak_velocity_ratio.max())
    assert peak == pytest.approx(1.0, abs=1e-6)  # the binding limit is met exactly
    # τ(k) = (τ - b)/k² + b, b = g(q): the replay's efforts from the fast ones.
    b = dynamics.gravity_term(MODEL, q, GRAVITY)
    np.testing.assert_allclose(slow.efforts, (fast.efforts - b) / k ** 2 + b, rtol=1e-9,
                               atol=1e-8)


def test_refusals_name_the_field(session):
    t, q, qd, _ = move(N=5)
    cases = [
        (dict(times=t, positions=q, velocities=qd, joint_names=JOINTS[:5] + ["joint1"]),
         "trajectory.joint_names"),
        (dict(times=t, positions=q, tip_wrench_frame="link2"),
         "tip_wrench_frame: expected '' (base axes) or the tip frame 'tool0', got 'link2'"),
    ]
    for arguments, words in cases:
        with pytest.raises(ManipDynamicsError, match=re.escape(words)):
            session.client.check_trajectory(**arguments)
    # The client refuses a NaN itself; a raw request carries it to the node.
    request = cm.check_trajectory_request(t, q)
    request.trajectory.points[3].positions[2] = math.nan
    with pytest.raises(ManipDynamicsError, match=re.escape(
            "trajectory.points[3].positions[2] (joint 'joint3'): expected a finite value, "
            "got nan")):
        session.client.call("check_trajectory", request)
    # Two points cannot give accelerations by differences: the library says so.
    with pytest.raises(ManipDynamicsError, match="at least 3 points"):
        session.client.check_trajectory(t[:2], q[:2])


# ------------------------------------------------------------------ compute_dynamics

STATE_Q = np.array([0.3, -0.6, 0.9, 0.4, 0.7, -0.2])
STATE_QD = np.array([0.5, -0.3, 0.8, -1.1, 0.6, 0.9])


@pytest.mark.parametrize("frame, axes", [("", ""), ("", "tool0"), ("link3", "link3"),
                                         ("camera_link", "")],
                         ids=["tip_base", "tip_tool_axes", "link3_own_axes", "camera_base"])
def test_compute_dynamics_equals_task_dynamics(session, frame, axes):
    result = session.client.compute_dynamics(STATE_Q, STATE_QD, tip_frame=frame,
                                             reference_frame=axes)
    expected = task_space.task_dynamics(MODEL, STATE_Q, STATE_QD, frame or "tool0",
                                        axes or "base_link", GRAVITY, ROTOR)
    for got, field in ((result.mass_matrix, "mass_matrix"),
                       (result.coriolis_matrix, "coriolis_matrix"),
                       (result.velocity, "velocity_efforts"), (result.gravity, "gravity_efforts"),
                       (result.bias_acceleration, "bias_acceleration"),
                       (result.task_inertia, "task_inertia"), (result.jacobian.J, "jacobian")):
        np.testing.assert_allclose(got, getattr(expected, field), rtol=1e-12, atol=1e-12,
                                   err_msg=field)
    assert (result.jacobian.frame, result.jacobian.tip_frame) == (axes or "base_link",
                                                                  frame or "tool0")
    assert result.joint_names == JOINTS


def test_compute_dynamics_refusals(session):
    with pytest.raises(ManipDynamicsError, match="tip_frame: expected a frame of the chain"):
        session.client.compute_dynamics(STATE_Q, STATE_QD, tip_frame="nowhere")
    with pytest.raises(ManipDynamicsError, match="reference_frame: expected a frame"):
        session.client.compute_dynamics(STATE_Q, STATE_QD, reference_frame="link99")


def readme_sketch():
    """Return docs/node.md's operational-space sketch (the python block after its marker)."""
    with open(f"{ROOT}/docs/node.md") as f:
        text = f.read()
    marker = "<!-- operational-space sketch -->"
    assert marker in text, "docs/node.md: the operational-space sketch is gone"
    block = text.split(marker, 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    return compile(block, "docs/node.md (operational-space sketch)", "exec")


def test_operational_space_sketch_runs_against_the_node(session):
    scope = {}
    exec(readme_sketch(), scope)
    osc_torques = scope["osc_torques"]
    here = kin.frame_pose(MODEL, STATE_Q, MODEL.tip_link)
    # At rest on the desired pose F = 0: τ = g(q).
    tau = osc_torques(session.client, STATE_Q, np.zeros(6), here)
    np.testing.assert_allclose(tau, dynamics.gravity_term(MODEL, STATE_Q, GRAVITY), atol=1e-9)
    # Moving, with a pose error: τ = Jᵀ Λ (Kp e - Kd J q̇ - J̇q̇) + N (-Kn q̇) + h + g.
    desired = here.copy()
    desired[:3, 3] += [0.01, -0.02, 0.005]
    tau = osc_torques(session.client, STATE_Q, STATE_QD, desired)
    d = task_space.task_dynamics(MODEL, STATE_Q, STATE_QD, gravity=GRAVITY, armature=ROTOR)
    J = d.jacobian
    error = np.concatenate([desired[:3, 3] - here[:3, 3], np.zeros(3)])
    F = d.task_inertia @ (scope["KP"] * error - scope["KD"] * (J @ STATE_QD)
                          - d.bias_acceleration)
    J_bar = np.linalg.solve(d.mass_matrix, J.T @ d.task_inertia)
    null = np.eye(6) - J.T @ J_bar.T
    np.testing.assert_allclose(tau, J.T @ F + null @ (-scope["KN"] * STATE_QD)
                               + d.velocity_efforts + d.gravity_efforts, rtol=1e-9, atol=1e-9)


def _hold_in_mujoco(harness, kn, seconds=1.5):
    """Run the sketch on a MuJoCo Panda knocked at its ready pose; return (qd, tip errors)."""
    from chains import load_arm
    from mujoco_sim import MujocoArm
    from ros_helpers import start_node

    from manip_dynamics.client import ManipDynamicsClient

    scope = {}
    exec(readme_sketch(), scope)
    xml, model = load_arm("panda")
    start_node(harness, robot_description=xml, base_link="panda_link0", tip_link="panda_hand")
    client = ManipDynamicsClient(harness.client, harness.namespace, executor=harness.executor,
                                 joint_names=list(model.joint_names), timeout=10.0)
    sim = MujocoArm(xml, model)
    home = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    desired = kin.frame_pose(model, home, model.tip_link)
    sim.set_state(home, np.full(7, 0.3))  # knocked: every joint moving at 0.3 rad/s
    scope["KN"] = kn
    speeds, errors = [], []
    for _ in range(int(seconds / sim.m.opt.timestep)):
        q, qd = sim.state()
        sim.step(scope["osc_torques"](client, q, qd, desired))
        speeds.append(np.abs(qd).max())
        errors.append(np.linalg.norm(kin.frame_pose(model, q, model.tip_link)[:3, 3]
                                     - desired[:3, 3]))
    client.destroy()
    return np.array(speeds), np.array(errors)


def test_the_sketch_settles_a_redundant_arm_in_mujoco(harness):
    """Panda (7 joints, 6-D task), knocked: with the null-space damping every joint settles."""
    speeds, errors = _hold_in_mujoco(harness, kn=2.0)
    assert speeds[-100:].max() < 1e-3, speeds[-100:].max()   # the joints have settled
    assert errors[-100:].max() < 1e-3, errors[-100:].max()   # the tip is back on its pose


def test_without_the_null_space_term_the_joints_keep_drifting(harness):
    """The control case: the task alone holds the tip, the self-motion is not damped."""
    speeds, errors = _hold_in_mujoco(harness, kn=0.0)
    assert errors[-100:].max() < 1e-2, errors[-100:].max()
    assert speeds[-100:].min() > 1e-2, speeds[-100:].min()   # still moving after 1.5 s


# ------------------------------------------------------------------ time_from_start, no DDS


def test_time_from_start_not_a_normalized_nonnegative_duration_is_refused_by_point():
    # The service function itself (as tests/test_services.py calls them): a negative sec or
    # a nanosec >= 1e9 is refused, naming the point and the field; the good request passes.
    from manip_dynamics_interfaces.srv import CheckTrajectory

    from manip_dynamics.ros import parameters, services
    from manip_dynamics.ros.model_state import build_robot

    robot = build_robot(test_client.PUMA, "parameter",
                        dict(parameters.defaults(), tip_link="tool0"))
    t, q, _, _ = move(N=6)

    def answer(change=None):
        request = cm.check_trajectory_request(t, q)
        if change is not None:
            change(request.trajectory.points)
        response = CheckTrajectory.Response()
        assert services.answer(services.check_trajectory, robot, None, request, response) is None
        return response

    assert answer().success
    cases = [
        (lambda points: setattr(points[4].time_from_start, "nanosec", 1_500_000_000),
         "trajectory.points[4].time_from_start.nanosec: expected < 1e9, got 1500000000"),
        (lambda points: setattr(points[0].time_from_start, "sec", -1),
         "trajectory.points[0].time_from_start.sec: expected >= 0, got -1"),
        (lambda points: setattr(points[5].time_from_start, "nanosec", 1_000_000_000),
         "trajectory.points[5].time_from_start.nanosec: expected < 1e9, got 1000000000"),
    ]
    for change, message in cases:
        response = answer(change)
        assert not response.success and response.message == message, response.message
