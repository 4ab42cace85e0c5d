"""trajectory.retime: time-optimal under velocity, acceleration and effort limits, within them.

The acceptance tests of the retiming (manip_dynamics.retiming):

* time-optimal: on the same spline, limits and inverse dynamics, no more than 1 % longer
  than toppra 0.6.10 (TOPPRA, 1000 uniform grid points), on the Panda, the UR5 and the
  PUMA 560, with and without a payload and acceleration limits;
* within the limits at every output point (trajectory.check_trajectory, which recomputes
  the efforts) where toppra's own output, sampled at 10 ms, is not;
* the output on the scipy not-a-knot spline to 1e-12, at rest at both ends, its timing
  consistent (velocities and accelerations those of the positions);
* refusals naming the field, the infeasible path naming waypoint and joint;
* played in MuJoCo (its own URDF parser and dynamics) with the efforts as feed-forward and
  a light PD: torques within the effort limits + 1 %, tip within 1 mm of the reference.

Run with -s to see the numbers (durations, ratios, tracking error).
"""

import functools
import os
import time

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import CubicSpline

from chains import ARMS, load_arm
from manip_dynamics import dynamics, kinematics, payload, trajectory
from manip_dynamics.model import Model

HERE = os.path.dirname(os.path.abspath(__file__))
PUMA_URDF = os.path.join(HERE, "..", "config", "puma560.urdf")
#: The PUMA 560's rotor inertias, config/puma560.yaml's actuator_inertia [kg m²].
PUMA_ARMATURE = np.array([0.7840, 2.3248, 0.5769, 0.1908, 0.1707, 0.1941])


@functools.lru_cache(maxsize=None)
def arm(name):
    """Return (xml, model, armature or None) of 'panda', 'ur5' or 'puma'."""
    if name == "puma":
        with open(PUMA_URDF) as f:
            xml = f.read()
        return xml, Model.from_urdf(xml, "base_link", "tool0"), PUMA_ARMATURE
    assert name in ARMS
    xml, model = load_arm(name)
    return xml, model, None


def with_load(model):
    """Return ``model`` with a 2 kg payload 8 cm beyond its tip."""
    return payload.with_payload(model, model.tip_link, 2.0, [0.0, 0.0, 0.08],
                                np.diag([0.004, 0.004, 0.002]))


def waypoints(model, K, seed=0):
    """Return K waypoints (K, n) that sweep every joint over the middle of its range."""
    limits = trajectory.joint_limits(model)
    lower, upper = np.maximum(limits.lower, -2.5), np.minimum(limits.upper, 2.5)
    middle, half = (lower + upper) / 2, (upper - lower) / 2
    phase = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, model.n)
    s = np.linspace(0.0, 2.5, K)[:, None]
    return middle + 0.6 * half * np.sin(s * np.linspace(1.0, 2.0, model.n) + phase)


def distance_parameter(w):
    """Return the cumulative joint-space distance of waypoints w (K, n)."""
    return np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))))


def toppra_timing(model, s, w, velocity, acceleration, effort, armature=None, wrench=None):
    """Return (duration, seconds, check at 10 ms, acceleration ratio) of toppra's timing.

    toppra 0.6.10 on its own not-a-knot spline through (s, w), TOPPRA with 1000 uniform grid
    points, the library's inverse dynamics as JointTorqueConstraint's inv_dyn; its output
    sampled every 10 ms (and at the end) and checked by trajectory.check_trajectory.
    """
    import toppra
    import toppra.algorithm as algorithm
    import toppra.constraint as constraint

    path = toppra.SplineInterpolator(s, w)

    def inverse_dynamics(q, qd, qdd):
        return dynamics.rnea(model, q, qd, qdd, dynamics.DEFAULT_GRAVITY, armature, wrench)

    constraints = [constraint.JointVelocityConstraint(np.stack([-velocity, velocity], 1)),
                   constraint.JointTorqueConstraint(inverse_dynamics,
                                                    np.stack([-effort, effort], 1),
                                                    np.zeros(model.n))]
    if acceleration is not None:
        constraints.append(constraint.JointAccelerationConstraint(
            np.stack([-acceleration, acceleration], 1)))
    start = time.perf_counter()
    instance = algorithm.TOPPRA(constraints, path, gridpoints=np.linspace(s[0], s[-1], 1000))
    timed = instance.compute_trajectory(0.0, 0.0)
    seconds = time.perf_counter() - start
    t = np.append(np.arange(0.0, timed.duration, 0.01), timed.duration)
    qdd = timed(t, 2)
    check = trajectory.check_trajectory(model, t, timed(t), timed(t, 1), qdd,
                                        armature=armature, wrench=wrench)
    acceleration_ratio = (np.abs(qdd).max(axis=0) / acceleration).max() \
        if acceleration is not None else 0.0
    return timed.duration, seconds, check, acceleration_ratio


def assert_within(model, result, armature=None, wrench=None, wrench_axes=None,
                  velocity_scaling=1.0, effort_scaling=1.0, acceleration=None):
    """Check a Retimed: check_trajectory within limits, its efforts, every ratio <= 1."""
    check = trajectory.check_trajectory(model, result.t, result.q, result.qd, result.qdd,
                                        armature=armature, wrench=wrench,
                                        wrench_axes=wrench_axes)
    assert check.within_limits, check.violation
    assert np.array_equal(check.effort, result.effort)  # the very efforts reported
    limits = trajectory.joint_limits(model)
    for values, limit, reported in (
            (result.effort, effort_scaling * limits.effort, result.peak_effort_ratio),
            (result.qd, velocity_scaling * limits.velocity, result.peak_velocity_ratio),
            (result.qdd, acceleration, result.peak_acceleration_ratio)):
        if limit is None:
            assert reported.shape == (0,)
            continue
        ratio = np.abs(values).max(axis=0) / limit
        np.testing.assert_allclose(reported, ratio, rtol=1e-12, atol=0.0)
        assert (ratio <= 1.0).all(), ratio
    return check


# --- time-optimal and within the limits, against toppra --------------------------------------

CASES = [(name, load, accelerated) for name in ("panda", "ur5", "puma")
         for load in (False, True) for accelerated in (False, True)]


@pytest.mark.parametrize("name,load,accelerated", CASES)
def test_as_fast_as_toppra_and_within_limits(name, load, accelerated):
    """Duration <= 1.01 x toppra's on the same problem; every output point within limits."""
    _, bare, armature = arm(name)
    model = with_load(bare) if load else bare
    w = waypoints(model, 8)
    effort_scaling = 0.8  # effort limits bind somewhere on every arm
    acceleration = np.full(model.n, 6.0) if accelerated else None
    result = trajectory.retime(model, w, acceleration_limits=acceleration,
                               effort_scaling=effort_scaling, armature=armature)
    np.testing.assert_array_equal(result.path_parameter, distance_parameter(w))
    limits = trajectory.joint_limits(model)
    duration, seconds, toppra_check, toppra_acceleration = toppra_timing(
        model, result.path_parameter, w, limits.velocity, acceleration,
        effort_scaling * limits.effort, armature)
    toppra_effort = toppra_check.peak_effort_ratio.max() / effort_scaling
    print(f"\n{name} payload={load} acceleration limits={accelerated}: duration "
          f"{result.duration:.4f} s vs toppra {duration:.4f} s ({result.duration / duration:.5f})"
          f", {result.iterations} passes; worst ratios effort / velocity / acceleration: "
          f"ours {result.peak_effort_ratio.max():.6f} / {result.peak_velocity_ratio.max():.6f}"
          f" / {result.peak_acceleration_ratio.max() if accelerated else 0.0:.6f}, toppra "
          f"{toppra_effort:.4f} / {toppra_check.peak_velocity_ratio.max():.4f} / "
          f"{toppra_acceleration:.4f}")
    assert result.duration <= 1.01 * duration
    assert_within(model, result, armature, effort_scaling=effort_scaling,
                  acceleration=None if acceleration is None else acceleration)
    # Time-optimal means some limit binds nearly everywhere (bang-bang, the switches
    # between limits aside): check it is so.
    assert sum(1 for b in result.binding if b) >= 0.8 * len(result.binding)


def test_toppra_exceeds_the_effort_limit_where_retime_does_not():
    """The PUMA with a payload: toppra's 10 ms samples exceed an effort limit, ours do not."""
    _, bare, armature = arm("puma")
    model = with_load(bare)
    w = waypoints(model, 8)
    result = trajectory.retime(model, w, armature=armature)
    limits = trajectory.joint_limits(model)
    _, _, toppra_check, _ = toppra_timing(model, result.path_parameter, w, limits.velocity,
                                          None, limits.effort, armature)
    print(f"\nPUMA + payload: toppra's worst effort ratio "
          f"{toppra_check.peak_effort_ratio.max():.4f} ({toppra_check.violation[:120]}); "
          f"ours {result.peak_effort_ratio.max():.9f}")
    assert not toppra_check.within_limits
    assert toppra_check.peak_effort_ratio.max() > 1.005
    assert_within(model, result, armature)


def test_controllable_sets_are_the_x_ranges_a_linear_program_finds():
    """Each stage's K_i of the kernel = [min x, max x] of its polygon by scipy's HiGHS LP.

    The rows of a Panda path with a payload (effort, velocity, acceleration limits); each
    stage i is solved on its own, given the kernel's K_(i+1): variables (u, x), the rows of
    point i at (u, x), of point i+1 at (u, x + 2Δu), and x + 2Δu ∈ K_(i+1).
    """
    from scipy.optimize import linprog

    from manip_dynamics import kernels, retiming

    _, bare, _ = arm("panda")
    model = with_load(bare)
    w = waypoints(model, 6, seed=6)
    s_way = distance_parameter(w)
    spline = CubicSpline(s_way, w)
    grid = retiming._grid(s_way, 200)
    qp, qpp = spline(grid, 1), spline(grid, 2)
    a, b, c = retiming._dynamics_coefficients(model, spline(grid), qp, qpp,
                                              dynamics.DEFAULT_GRAVITY, None, None, None)
    limits = trajectory.joint_limits(model)
    rows = retiming._rows(a, b, c, qp, qpp, limits.velocity, np.full(model.n, 5.0),
                          0.8 * limits.effort)
    x_lo, x_hi = np.empty(grid.shape), np.empty(grid.shape)
    assert kernels.controllable_sets(grid, *rows, x_lo, x_hi) == -1
    # Not only the velocity bounds (x <= V² / q'², the rows without u): the pairs of u-rows
    # set x_hi on part of the path.
    direct = np.min(limits.velocity ** 2 / np.maximum(qp * qp, 1e-300), axis=1)
    assert (x_hi[:-1] < 0.99 * direct[:-1]).mean() > 0.2
    for i in range(0, grid.shape[0] - 1, 7):
        twice = 2.0 * (grid[i + 1] - grid[i])
        A, h = [], []
        for point, shift in ((i, 0.0), (i + 1, twice)):
            for r in range(rows.alpha.shape[1]):
                row = [rows.alpha[point, r] + shift * rows.beta[point, r], rows.beta[point, r]]
                if np.isfinite(rows.upper[point, r]):
                    A.append(row), h.append(rows.upper[point, r])
                if np.isfinite(rows.lower[point, r]):
                    A.append([-row[0], -row[1]]), h.append(-rows.lower[point, r])
        A += [[twice, 1.0], [-twice, -1.0]]
        h += [x_hi[i + 1], -x_lo[i + 1]]
        ends = [linprog([0.0, sign], A_ub=np.array(A), b_ub=np.array(h),
                        bounds=[(None, None), (0.0, None)], method="highs") for sign in (1, -1)]
        assert all(end.status == 0 for end in ends)
        scale = max(1.0, x_hi[i])
        assert abs(ends[0].x[1] - x_lo[i]) <= 1e-7 * scale, (i, ends[0].x[1], x_lo[i])
        assert abs(ends[1].x[1] - x_hi[i]) <= 1e-7 * scale, (i, ends[1].x[1], x_hi[i])


# --- the output: on the spline, at rest at the ends, a consistent timing ---------------------


def test_output_lies_on_the_not_a_knot_spline_and_starts_and_ends_at_rest():
    """Positions on scipy's spline through (distance, waypoints) to 1e-12; q̇ = 0 at the ends."""
    _, model, _ = arm("ur5")
    w = waypoints(model, 12, seed=3)
    result = trajectory.retime(model, w, sample_period=0.005)
    s = distance_parameter(w)
    np.testing.assert_allclose(result.path_parameter, s, rtol=0, atol=1e-12)
    spline = CubicSpline(s, w)  # not-a-knot: scipy's default
    np.testing.assert_allclose(result.q, spline(result.s), rtol=0, atol=1e-12)
    assert (np.diff(result.s) >= 0.0).all()
    assert result.s[0] == s[0] and result.s[-1] == s[-1]
    np.testing.assert_array_equal(result.q[[0, -1]], w[[0, -1]])
    np.testing.assert_array_equal(result.qd[[0, -1]], 0.0)
    steps = np.diff(result.t)
    np.testing.assert_allclose(steps[:-1], 0.005, rtol=0, atol=1e-12)
    assert 0.0 < steps[-1] <= 0.005 + 1e-12
    assert result.t[-1] == result.duration
    # The velocities are those of the positions: q_0 + ∫ q̇ dt (trapezoids on the output
    # points) stays on q. Measured: 6e-4 rad at most over the 3 rad this path moves (the
    # trapezoids miss the switches of the bang-bang accelerations), against 3e-2 rad for a
    # timing off by 1 % (t -> 1.01 t).
    integrated = result.q[0] + cumulative_trapezoid(result.qd, result.t, axis=0, initial=0.0)
    assert np.abs(integrated - result.q).max() < 3e-3


def test_times_as_the_path_parameter_and_two_waypoints_a_straight_line():
    """Strictly increasing times are the parameter; else the distance; 2 waypoints: a line."""
    _, model, _ = arm("panda")
    w = waypoints(model, 6, seed=1)
    times = np.array([0.0, 0.3, 1.1, 1.5, 2.0, 3.2])
    result = trajectory.retime(model, w, times=times)
    np.testing.assert_array_equal(result.path_parameter, times)
    np.testing.assert_allclose(result.q, CubicSpline(times, w)(result.s), rtol=0, atol=1e-12)
    repeated = trajectory.retime(model, w, times=[0.0, 0.3, 0.3, 1.5, 2.0, 3.2])
    np.testing.assert_array_equal(repeated.path_parameter, distance_parameter(w))
    line = trajectory.retime(model, w[[0, 3]])
    direction = (w[3] - w[0]) / np.linalg.norm(w[3] - w[0])
    offsets = line.q - w[0]
    along = offsets @ direction
    np.testing.assert_allclose(offsets, along[:, None] * direction, rtol=0, atol=1e-12)
    assert_within(model, line)


def test_repeated_waypoints_are_dropped_when_the_distance_is_the_parameter():
    """A waypoint equal to the one before it adds nothing: the same result without it."""
    _, model, _ = arm("panda")
    w = waypoints(model, 5, seed=2)
    doubled = np.insert(w, 2, w[2], axis=0)
    a, b = trajectory.retime(model, w), trajectory.retime(model, doubled)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.duration == b.duration
    np.testing.assert_array_equal(b.kept, [0, 1, 2, 4, 5])
    with pytest.raises(ValueError, match=r"trajectory\.points: expected at least 2 distinct"):
        trajectory.retime(model, np.repeat(w[:1], 3, axis=0))


def test_tip_wrench_in_tool_axes_and_scalings():
    """A 20 N push along the tool's z axis, scaled limits: within every scaled limit."""
    _, bare, _ = arm("panda")
    model = with_load(bare)
    w = waypoints(model, 6, seed=4)
    wrench = np.array([0.0, 0.0, 20.0, 0.0, 0.0, 0.0])
    acceleration = np.full(model.n, 10.0)
    result = trajectory.retime(model, w, wrench=wrench, wrench_axes=model.tip_link,
                               velocity_scaling=0.6, effort_scaling=0.8,
                               acceleration_limits=acceleration, acceleration_scaling=0.8)
    check = assert_within(model, result, wrench=wrench, wrench_axes=model.tip_link,
                          velocity_scaling=0.6, effort_scaling=0.8,
                          acceleration=0.8 * acceleration)
    held = dynamics.external_term(model, result.q, wrench, model.tip_link, model.tip_link)
    assert np.abs(held).max() > 1.0  # the wrench counts in the efforts
    np.testing.assert_allclose(check.static, dynamics.gravity_term(model, result.q) + held)
    for k, name in enumerate(result.binding):
        if name:
            kind, joint = name.split()
            j = model.joint_names.index(joint)
            value, limit = {"effort": (result.effort, 0.8 * trajectory.joint_limits(
                model).effort), "velocity": (result.qd, 0.6 * trajectory.joint_limits(
                    model).velocity), "acceleration": (result.qdd, 0.8 * acceleration)}[kind]
            assert abs(value[k, j]) >= 0.995 * limit[j]


def test_a_joint_without_a_limit_in_the_urdf_is_not_limited_on_it():
    """The Panda with joint 1's velocity and effort limits removed: joint 1 goes beyond them."""
    xml, _, _ = arm("panda")
    given = '<limit effort="87.0" lower="-2.8973" upper="2.8973" velocity="2.175"/>'
    assert xml.count(given) == 2  # joints 1 and 2 share it; replace the first (joint 1)
    _, base, tip = ARMS["panda"]
    free = Model.from_urdf(xml.replace(given, '<limit lower="-2.8973" upper="2.8973"/>', 1),
                           base, tip)
    limits = trajectory.joint_limits(free)
    assert limits.velocity[0] == np.inf and limits.effort[0] == np.inf
    w = np.zeros((2, free.n))
    w[:, 3] = -1.5
    w[1, 0] = 2.5  # joint 1 alone: only its own limits could bind
    result = trajectory.retime(free, w, acceleration_limits=np.full(free.n, 20.0))
    assert np.abs(result.qd[:, 0]).max() > 2.175  # beyond the removed velocity limit
    assert result.peak_velocity_ratio[0] == 0.0 and result.peak_effort_ratio[0] == 0.0
    assert result.peak_acceleration_ratio[0] == pytest.approx(1.0, abs=1e-6)
    assert_within(free, result, acceleration=np.full(free.n, 20.0))


# --- refusals --------------------------------------------------------------------------------


@pytest.mark.parametrize("options,field", [
    ({"velocity_scaling": 0.0}, "velocity_scaling"),
    ({"velocity_scaling": 1.5}, "velocity_scaling"),
    ({"acceleration_scaling": -0.1}, "acceleration_scaling"),
    ({"effort_scaling": float("nan")}, "effort_scaling"),
    ({"sample_period": 0.0}, "sample_period"),
    ({"sample_period": -0.01}, "sample_period"),
    ({"acceleration_limits": [1.0] * 6 + [0.0]}, r"acceleration_limits\[6\]"),
    ({"acceleration_limits": [1.0] * 3}, "acceleration_limits"),
    ({"wrench": [1.0, 2.0]}, "wrench"),
    ({"wrench": [0.0] * 5 + [float("inf")]}, "wrench"),
    ({"wrench_axes": "no_such_frame"}, "wrench_axes"),
    ({"times": [0.0, 1.0, float("nan"), 3.0]}, r"trajectory\.points\[2\]\.time_from_start"),
    ({"max_points": 3}, r"trajectory\.points: expected at most max_points = 3"),
    ({"max_points": 50}, "sample_period"),
    ({"sample_period": 1e-6}, "sample_period"),
])
def test_bad_input_is_refused_naming_the_field(options, field):
    """Each bad argument raises ValueError naming it."""
    _, model, _ = arm("panda")
    w = waypoints(model, 4)
    with pytest.raises(ValueError, match=f"^{field}"):
        trajectory.retime(model, w, **options)


def test_bad_waypoints_are_refused_naming_the_point():
    """Fewer than two waypoints, a wrong width, a non-finite position: named."""
    _, model, _ = arm("panda")
    w = waypoints(model, 4)
    with pytest.raises(ValueError, match=r"^trajectory\.points: expected at least 2"):
        trajectory.retime(model, w[:1])
    with pytest.raises(ValueError, match=r"^trajectory\.points: expected positions of shape"):
        trajectory.retime(model, w[:, :3])
    w[2, 4] = np.nan
    with pytest.raises(ValueError, match=r"^trajectory\.points\[2\]\.positions\[4\] "
                                         r"\(joint 'panda_joint5'\)"):
        trajectory.retime(model, w)
    w[2, 4] = 1e300  # finite, but the joint-space distance overflows: named, not scipy's words
    with pytest.raises(ValueError, match=r"^trajectory\.points\[2\]\.positions: the "
                                         r"joint-space distance to it overflows float64"):
        trajectory.retime(model, w)


def test_a_wrench_the_arm_cannot_hold_is_refused_at_the_first_waypoint():
    """2 kN down at the UR5's tool: no timing helps; the first waypoint and joint named."""
    _, model, _ = arm("ur5")
    w = waypoints(model, 5)
    wrench = np.array([0.0, 0.0, -2000.0, 0.0, 0.0, 0.0])
    static = dynamics.gravity_term(model, w[0]) + dynamics.external_term(model, w[0], wrench)
    ratio = np.abs(static) / trajectory.joint_limits(model).effort
    assert ratio.max() > 1.0
    joint = model.joint_names[int(np.argmax(ratio))]
    with pytest.raises(ValueError, match=rf"^trajectory\.points\[0\]: joint '{joint}' cannot "
                                         r"hold the path even at rest: static effort"):
        trajectory.retime(model, w, wrench=wrench)


def test_gravity_beyond_a_limit_on_the_way_is_refused_between_the_waypoints():
    """PUMA shoulder from up to horizontal at 16 % of its effort: refused where it fails.

    The upper arm from upright (q2 = 1.3 rad, gravity torque ~0) down towards horizontal:
    within 16 % of the limits at waypoints 0 to 2, and gravity on joint 2 exceeds them
    before waypoint 3: the message names the two waypoints around the first failing point
    of the grid and the joint.
    """
    _, model, armature = arm("puma")
    w = np.zeros((4, model.n))
    w[:, 1] = [1.3, 1.0, 0.6, 0.2]
    effort = 0.16 * trajectory.joint_limits(model).effort
    g = np.abs(dynamics.gravity_term(model, w))
    assert (g[:3] <= effort).all() and (g[3, 1] > effort[1])
    with pytest.raises(ValueError, match=r"^trajectory\.points\[2\] to \[3\] \(at path "
                                         r"parameter s = [0-9.]+\): joint 'joint2' cannot "
                                         r"hold the path even at rest: static effort "
                                         r"[0-9.]+ N·m exceeds its limit 30\.4 N·m"):
        trajectory.retime(model, w, effort_scaling=0.16, armature=armature)


def test_a_path_outside_a_position_range_is_refused():
    """Waypoints beyond the Panda's joint 4 range: no timing changes the path."""
    _, model, _ = arm("panda")
    w = waypoints(model, 4)
    w[1, 3] = trajectory.joint_limits(model).upper[3] + 0.2
    with pytest.raises(ValueError, match=r"^trajectory\.points\[.*joint 'panda_joint4' "
                                         r"position .* outside its limits"):
        trajectory.retime(model, w)


# --- played in MuJoCo ------------------------------------------------------------------------


def test_panda_in_mujoco_tracks_within_a_millimetre_and_the_effort_limits():
    """The efforts as feed-forward plus a light PD in MuJoCo: tip within 1 mm, τ <= 1.01 L.

    Full effort limits, no acceleration limits: the feed-forward itself reaches the effort
    limits (measured: 1.0000 of a limit, the PD adds 0.15 %, the tip stays within 0.55 mm).
    """
    from mujoco_sim import MujocoArm

    xml, bare, _ = arm("panda")
    mass, com, inertia = 2.0, [0.0, 0.0, 0.08], np.diag([0.004, 0.004, 0.002])
    model = payload.with_payload(bare, bare.tip_link, mass, com, inertia)
    w = waypoints(model, 6, seed=5)
    # Sampled at the simulator's step: the bang-bang accelerations switch every few ms, and
    # 10 ms samples, interpolated linearly, would smear the feed-forward over the switches.
    result = trajectory.retime(model, w, sample_period=0.001)
    sim = MujocoArm(xml, model, payload=(model.tip_link, mass, com, inertia))
    # A light PD of bandwidth 30 rad/s on each joint's smallest effective inertia along the
    # path, 1 / (D⁻¹)_jj (larger gains would make MuJoCo's explicit step unstable).
    inertia_seen = (1.0 / np.diagonal(np.linalg.inv(dynamics.mass_matrix(model, result.q)),
                                      axis1=1, axis2=2)).min(axis=0)
    omega = 30.0
    kp, kd = omega ** 2 * inertia_seen, 2.0 * omega * inertia_seen
    run = sim.track(result.t, result.q, result.qd, result.effort, kp, kd)
    limits = trajectory.joint_limits(model).effort
    torque_ratio = (np.abs(run.tau) / limits).max()
    every = slice(None, None, 5)  # MuJoCo's own body position at every 5th step's state
    tip = []
    for q in run.q[every]:
        sim.set_state(q)
        tip.append(sim.tip_position(model.tip_link))
    reference = kinematics.forward_kinematics(model, run.q_ref[every]).tip[:, :3, 3]
    error = np.linalg.norm(np.array(tip) - reference, axis=1).max()
    feed_forward = result.peak_effort_ratio.max()
    print(f"\nPanda in MuJoCo: duration {result.duration:.3f} s, tip error {1e3 * error:.3f} mm,"
          f" worst |τ| / limit {torque_ratio:.4f} (feed-forward {feed_forward:.4f})")
    assert error < 1e-3
    assert torque_ratio <= 1.01
