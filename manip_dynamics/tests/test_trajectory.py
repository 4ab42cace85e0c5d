"""Tests of manip_dynamics.trajectory: efforts along a trajectory, limits, time scaling.

Oracles: Pinocchio's rnea per point (with external forces, armature and an appended payload
body) on real arms; the exact truncation error of the finite-difference formulas on a quintic
(derived below); the replay of a trajectory at k·t by rnea; time-scale intervals worked out by
hand.
"""

import math
import pathlib

import numpy as np
import pytest

from chains import ARMS, PinChain, assert_close, load_arm, random_chain
from manip_dynamics import dynamics, kinematics, trajectory
from manip_dynamics.model import Model

G = 9.80665
GRAVITY = np.array([0.4, -0.3, -G])
CONFIG_TWO_LINK = pathlib.Path(__file__).resolve().parents[1] / "config" / "two_link_planar.urdf"


# --- payload ---------------------------------------------------------------------------------

PAYLOAD_MASS = 1.7
PAYLOAD_COM = np.array([0.02, -0.03, 0.08])      # in the tip frame [m]
PAYLOAD_INERTIA = np.array([[0.011, 0.001, -0.002],  # about its com, tip axes [kg m²]
                            [0.001, 0.009, 0.0005],
                            [-0.002, 0.0005, 0.006]])


def with_payload(model):
    """Return a new Model with the payload rigidly added to the tip's body.

    Parallel-axis theorem, done here by hand: the com in the body frame c_b = R c + p (R, p
    the tip frame in its body), the inertia about the body origin
    R I_c Rᵀ + m (|c_b|² 1 - c_b c_bᵀ).
    """
    tip = model.frames[model.tip_link]
    R, p = tip.offset[:3, :3], tip.offset[:3, 3]
    c = R @ PAYLOAD_COM + p
    mass, first, inertia = (np.array(a) for a in (model.mass, model.first_moment,
                                                  model.inertia_origin))
    mass[tip.body] += PAYLOAD_MASS
    first[tip.body] += PAYLOAD_MASS * c
    inertia[tip.body] += R @ PAYLOAD_INERTIA @ R.T + PAYLOAD_MASS * (c @ c * np.eye(3)
                                                                     - np.outer(c, c))
    return model.replace_inertia(mass, first, inertia)


class PinEfforts:
    """Pinocchio's rnea per point on a Model's chain: gravity, armature, payload, tip wrench."""

    def __init__(self, xml, model, armature, payload):
        import pinocchio as pin

        self.pin, self.model = pin, model
        self.chain = PinChain(xml, model)
        pm = self.chain.pin_model
        base = self.chain.world_pose(np.zeros(model.n), model.base_link)
        pm.gravity.linear = base[:3, :3] @ GRAVITY
        moving_armature = np.zeros(pm.nv)
        moving_armature[self.chain.cols] = armature
        pm.armature = moving_armature
        self.tip = pm.frames[self.chain.frame_id(model.tip_link)]
        if payload:
            pm.appendBodyToJoint(self.tip.parentJoint,
                                 pin.Inertia(PAYLOAD_MASS, PAYLOAD_COM, PAYLOAD_INERTIA),
                                 self.tip.placement)
        self.data = pm.createData()

    def effort(self, q, qd, qdd, wrench=None, axes=None):
        """Return τ (n,): the tip applies ``wrench`` (base axes, or tip axes if axes given)."""
        pin, chain = self.pin, self.chain
        fext = [pin.Force.Zero() for _ in range(chain.pin_model.njoints)]
        if wrench is not None:
            if axes is None:
                R = kinematics.frame_pose(self.model, q, self.model.tip_link)[:3, :3]
                wrench = np.concatenate([R.T @ wrench[:3], R.T @ wrench[3:]])
            fext[self.tip.parentJoint] = self.tip.placement.act(
                pin.Force(-wrench[:3], -wrench[3:]))  # the body receives -F
        tau = pin.rnea(chain.pin_model, self.data, chain.q(q), chain.v(qd), chain.a(qdd), fext)
        return self.model.selection.T @ np.asarray(tau)[chain.moving_cols]


def smooth_trajectory(model, N=40, duration=2.0, amplitude=0.4, rate=2.0, seed=0):
    """Return t, q, qd, qdd (analytic) of a sum of sines about the middle of the ranges."""
    rng = np.random.default_rng(seed)
    limits = trajectory.joint_limits(model)
    bounded = np.isfinite(limits.lower) & np.isfinite(limits.upper)
    centre = np.zeros(model.n)
    centre[bounded] = 0.5 * (limits.lower[bounded] + limits.upper[bounded])
    phase = rng.uniform(0, 2 * np.pi, size=model.n)
    t = np.linspace(0.0, duration, N)
    angle = rate * t[:, None] + phase
    return (t, centre + amplitude * np.sin(angle), amplitude * rate * np.cos(angle),
            -amplitude * rate ** 2 * np.sin(angle))


CASES = {"plain": (False, None), "wrench_base": (False, "base"), "wrench_tip": (False, "tip"),
         "payload_wrench": (True, "base"), "payload": (True, None)}


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("name", sorted(ARMS))
def test_efforts_match_pinocchio(name, case):
    payload, axes = CASES[case]
    xml, model = load_arm(name)
    rng = np.random.default_rng(len(name) + len(case))
    armature = rng.uniform(0.0, 0.3, size=model.n)
    used = with_payload(model) if payload else model
    oracle = PinEfforts(xml, model, armature, payload)
    t, q, qd, qdd = smooth_trajectory(model, N=15, seed=len(case))
    F = None if axes is None else rng.uniform(-30.0, 30.0, size=6)
    wrench_axes = model.tip_link if axes == "tip" else None
    result = trajectory.check_trajectory(used, t, q, qd, qdd, GRAVITY, armature, F,
                                         wrench_axes=wrench_axes)
    expected = np.stack([oracle.effort(q[i], qd[i], qdd[i], F, wrench_axes)
                         for i in range(len(t))])
    assert_close(result.effort, expected, what=f"{name} {case} effort")
    # Exactly what InverseDynamics answers point by point.
    terms = dynamics.inverse_dynamics_terms(used, q, qd, qdd, GRAVITY, armature, F,
                                            wrench_axes=wrench_axes)
    assert_close(result.effort, terms.total, rtol=1e-12, what=f"{name} {case} vs terms")
    # The static part is the same with the motion removed.
    zero = np.zeros(model.n)
    static = np.stack([oracle.effort(q[i], zero, zero, F, wrench_axes) for i in range(len(t))])
    assert_close(result.static, static, what=f"{name} {case} static")
    if payload:  # the payload matters: without it the efforts differ
        plain = trajectory.check_trajectory(model, t, q, qd, qdd, GRAVITY, armature, F,
                                            wrench_axes=wrench_axes)
        assert np.abs(plain.effort - result.effort).max() > 0.1


@pytest.mark.parametrize("seed", range(4))
def test_random_chains_with_mimic_and_prismatic_joints(seed):
    # Mimic joints are no variables (limited through their masters); prismatic units in m.
    rng = np.random.default_rng(300 + seed)
    xml, model = random_chain(rng, 6)
    t, q, qd, qdd = smooth_trajectory(model, N=12, amplitude=0.3, seed=seed)
    F = rng.uniform(-5.0, 5.0, size=6)
    result = trajectory.check_trajectory(model, t, q, qd, qdd, GRAVITY, None, F)
    oracle = PinEfforts(xml, model, np.zeros(model.n), payload=False)
    expected = np.stack([oracle.effort(q[i], qd[i], qdd[i], F) for i in range(len(t))])
    assert_close(result.effort, expected, what=f"random chain {seed}")
    assert result.peak_velocity_ratio.shape == (model.n,)
    fast = trajectory.check_limits(model, q, 100.0 * qd, result.effort, t)
    j = int(np.argmax(np.abs(100.0 * qd[fast.first_violation]) / model.velocity_limit))
    unit = "m/s" if model.prismatic[model.moving_names.index(model.joint_names[j])] else "rad/s"
    assert f"joint '{model.joint_names[j]}' velocity" in fast.violation and unit in fast.violation


def test_payload_model_is_pinocchio_appended_body_in_the_mass_matrix():
    xml, model = load_arm("panda")
    oracle = PinEfforts(xml, model, np.zeros(7), payload=True)
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.6, -0.7])
    chain = oracle.chain
    M = oracle.pin.crba(chain.pin_model, oracle.data, chain.q(q))
    M = np.triu(M) + np.triu(M, 1).T
    assert_close(dynamics.mass_matrix(with_payload(model), q), M[np.ix_(chain.cols, chain.cols)],
                 what="payload D(q)")


# --- scaling in time ------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["panda", "ur5", "xarm7"])
def test_slowed_efforts_scale_exactly_by_one_over_k_squared(name):
    # τ(k) - b = (τ - b)/k² with τ(k) by rnea at q̇/k, q̈/k² (the same path at k·t).
    _, model = load_arm(name)
    rng = np.random.default_rng(5)
    t, q, qd, qdd = smooth_trajectory(model, N=25, rate=3.0)
    armature = rng.uniform(0.0, 0.3, size=model.n)
    F = rng.uniform(-20.0, 20.0, size=6)
    base = trajectory.trajectory_efforts(model, t, q, qd, qdd, GRAVITY, armature, F)
    for k in (1.5, 3.7):
        slowed = dynamics.rnea(model, q, qd / k, qdd / k ** 2, GRAVITY, armature, wrench=F)
        assert_close(slowed - base.static, (base.effort - base.static) / k ** 2,
                     rtol=1e-12, what=f"{name} k={k}")
        # The same from positions alone, times k·t: the differences scale exactly too.
        replay = trajectory.trajectory_efforts(model, k * t, q, None, None, GRAVITY, armature, F)
        derived = trajectory.trajectory_efforts(model, t, q, None, None, GRAVITY, armature, F)
        assert_close(replay.effort - replay.static, (derived.effort - derived.static) / k ** 2,
                     rtol=1e-11, what=f"{name} k={k} from positions")


def replay_ratio(model, t, q, qd, qdd, k, F, from_positions):
    """Return (velocity, effort) largest ratios of the path played k times slower, by rnea."""
    limits = trajectory.joint_limits(model)
    if from_positions:
        qd, qdd = trajectory.derivatives(k * t, q)
    else:
        qd, qdd = qd / k, qdd / k ** 2
    tau = dynamics.rnea(model, q, qd, qdd, GRAVITY, wrench=F)
    return (float(np.max(np.abs(qd) / limits.velocity)),
            float(np.max(np.abs(tau) / limits.effort)))


# (amplitude [rad], peak speed / smallest velocity limit or rate [rad/s], from positions)
BINDING = {"velocity": (1.2, "1.4 x limit", False), "effort": (0.08, 28.0, True)}


@pytest.mark.parametrize("binds", sorted(BINDING))
@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_time_scale_makes_the_binding_limit_exactly_one(name, binds):
    amplitude, rate, from_positions = BINDING[binds]
    _, model = load_arm(name)
    if binds == "velocity":
        rate = 1.4 * model.velocity_limit.min() / amplitude
    t, q, qd, qdd = smooth_trajectory(model, N=400, duration=3.0, amplitude=amplitude,
                                      rate=rate, seed=3)
    F = np.array([3.0, -2.0, 5.0, 0.2, 0.1, -0.3])
    given = (None, None) if from_positions else (qd, qdd)
    result = trajectory.check_trajectory(model, t, q, *given, GRAVITY, None, F)
    k = result.time_scale
    assert not result.within_limits and 1.0 < k < math.inf
    velocity, effort = replay_ratio(model, t, q, qd, qdd, k, F, from_positions)
    binding, other = (velocity, effort) if binds == "velocity" else (effort, velocity)
    if from_positions:  # the replay's headroom for nanosecond times (check_trajectory)
        assert 1.0 - 1e-4 < binding < 1.0 - trajectory.REPLAY_MARGIN, (velocity, effort)
    else:
        assert binding == pytest.approx(1.0, abs=1e-9), (velocity, effort)
    assert other < 1.0
    assert max(replay_ratio(model, t, q, qd, qdd, 0.99 * k, F, from_positions)) > 1.0
    # Played at k·t the check agrees: within limits (to rounding), scale 1.
    slowed = trajectory.check_trajectory(model, k * t, q, *(
        (None, None) if from_positions else (qd / k, qdd / k ** 2)), GRAVITY, None, F)
    assert slowed.time_scale == pytest.approx(1.0, abs=1e-9)


def test_tip_wrench_the_arm_cannot_hold_gives_inf_and_names_the_joint():
    _, model = load_arm("panda")
    q = np.tile([0.0, 0.3, 0.0, -1.8, 0.0, 2.0, 0.8], (5, 1))
    t = np.linspace(0.0, 1.0, 5)
    F = np.array([0.0, 0.0, 0.0, 0.0, 30.0, 0.0])  # 30 N·m about base y: more than joint 5-7 hold
    result = trajectory.check_trajectory(model, t, q, 0 * q, 0 * q, GRAVITY, None, F)
    assert result.time_scale == math.inf
    assert not result.within_limits and result.first_violation == 0
    over = np.flatnonzero(np.abs(result.static[0]) > trajectory.joint_limits(model).effort)
    assert over.size
    for j in over:
        assert f"joint '{model.joint_names[j]}' effort" in result.violation
    assert "exceeds its limit 12 N·m" in result.violation and "at point 0 (t = 0 s)" in \
        result.violation
    # Moving a little does not help either: b alone exceeds the limit at every speed.
    t2, q2, qd2, qdd2 = smooth_trajectory(model, N=20, amplitude=0.05, rate=1.0)
    assert trajectory.check_trajectory(model, t2, q2, qd2, qdd2, GRAVITY, None,
                                       F).time_scale == math.inf


def test_position_outside_its_limits_gives_inf():
    _, model = load_arm("panda")
    t, q, qd, qdd = smooth_trajectory(model, N=10, amplitude=0.1, rate=0.5)
    q = q.copy()
    q[6, 3] = model.upper[3] + 0.05
    result = trajectory.check_trajectory(model, t, q, qd, qdd)
    assert result.time_scale == math.inf and result.first_violation == 6
    assert result.violation.startswith(
        f"joint 'panda_joint4' position {q[6, 3]:.6g} rad exceeds its upper limit "
        f"{model.upper[3]:.6g} rad by 0.05 rad at point 6")


def test_time_scale_intervals_worked_by_hand():
    # One joint, effort limit L = 10, velocity limit 4; s = 1/k².
    model = Model.from_urdf(CONFIG_TWO_LINK.read_text())
    inf = np.full(2, np.inf)
    limits = trajectory.JointLimits(-inf, inf, np.array([4.0, np.inf]), np.array([10.0, np.inf]))
    q = np.zeros((1, 2))

    def k(qd, a, b):
        return trajectory.time_scale(model, q, np.array([[qd, 0.0]]), np.array([[a + b, 0.0]]),
                                     np.array([[b, 0.0]]), limits)

    # a = 14, b = 3: -13/14 <= s <= 7/14, so k = sqrt(2).
    assert k(0.0, 14.0, 3.0) == pytest.approx(math.sqrt(2.0), rel=1e-15)
    # Velocity 8 with limit 4: s <= 1/4, k = 2 (the effort allows s <= 1/2).
    assert k(8.0, 14.0, 3.0) == pytest.approx(2.0, rel=1e-15)
    # b = 12 > L, a = -4: the motion cancels part of it; 1/2 <= s <= 11/2: within at k = 1.
    assert k(0.0, -4.0, 12.0) == 1.0
    # b = 12, a = -1: 2 <= s <= 22, nothing in (0, 1]: inf. a = 0: inf.
    assert k(0.0, -1.0, 12.0) == math.inf
    assert k(0.0, 0.0, 12.0) == math.inf
    # b = 12, a = -4, but the velocity needs s <= 1/4 < 1/2: inf.
    assert k(8.0, -4.0, 12.0) == math.inf
    # b = -10 = -L exactly and a pushes outward: only s = 0 (k = inf).
    assert k(0.0, -3.0, -10.0) == math.inf
    # Within already: 1.
    assert k(1.0, 2.0, 1.0) == 1.0


# --- derivatives from positions -----------------------------------------------------------

QUINTIC = np.array([[0.3, -1.2, 0.8, 2.0, -1.5, 0.6],   # c0 … c5 of joint 0
                    [-0.5, 0.4, -2.2, 1.1, 0.9, -0.7]])  # joint 1


def quintic(t, order):
    """Return the order-th derivative (N, 2) of the quintic joints at times t."""
    out = np.zeros((len(t), 2))
    for p in range(order, 6):
        out += QUINTIC[:, p] * (math.factorial(p) / math.factorial(p - order)) * \
            t[:, None] ** (p - order)
    return out


def nonuniform_times(rng, N=200):
    steps = rng.uniform(0.004, 0.012, size=N - 1)  # neighbouring steps differ by O(h)
    return np.concatenate([[0.0], np.cumsum(steps)]) + 0.1


def test_derivatives_of_a_quintic_agree_to_the_schemes_order():
    # A quintic's Taylor series ends at q⁽⁵⁾, so a formula's error at t_i is exactly
    # Σ_p c_p q⁽ᵖ⁾(t_i), c_p = Σ_j w_j δ_j^p / p! over its stencil offsets δ_j.
    # Velocities (3-point central, h1 = t_i - t_(i-1), h2 = t_(i+1) - t_i), by hand:
    #   c3 = h1h2/6, c4 = h1h2(h2-h1)/24, c5 = h1h2(h1²-h1h2+h2²)/120: second order.
    # Accelerations (4 points t_(i-1) … t_(i+2), h3 = t_(i+2) - t_(i+1)): exact for cubics;
    # the interpolation error f⁽⁴⁾ω(x)/24 with ω = Π(x - t_k) gives c4 = -ω''(t_i)/24 =
    # -(h2² + h2h3 - 2h1h2 - h1h3)/12 (h²/12 on uniform steps): second order. c5 from the
    # weights solved here independently (Vandermonde moment conditions).
    # The tolerance is Σ |c_p q⁽ᵖ⁾(t_i)| plus rounding (1e-15 · Σ|w| · max|q|).
    rng = np.random.default_rng(2)
    t = nonuniform_times(rng)
    q = quintic(t, 0)
    qd, qdd = trajectory.derivatives(t, q)
    rounding = 1e-15 * np.abs(q).max()
    # Velocities at 1 … N-2.
    h1, h2 = (t[1:-1] - t[:-2])[:, None], (t[2:] - t[1:-1])[:, None]
    d = [quintic(t[1:-1], p) for p in range(6)]
    terms = [h1 * h2 / 6, h1 * h2 * (h2 - h1) / 24, h1 * h2 * (h1 ** 2 - h1 * h2 + h2 ** 2) / 120]
    error = qd[1:-1] - d[1]
    weight = 4.0 / np.minimum(h1, h2)
    bound = sum(np.abs(c * q_p) for c, q_p in zip(terms, d[3:])) + rounding * weight
    assert (np.abs(error) <= bound).all()
    np.testing.assert_allclose(error, sum(c * q_p for c, q_p in zip(terms, d[3:])),
                               atol=(rounding * weight).max())
    np.testing.assert_allclose(error / (h1 * h2), d[3] / 6, atol=0.01 * np.abs(d[3:]).max())
    # Accelerations at 1 … N-3.
    i = np.arange(1, len(t) - 2)
    offsets = t[i[:, None] + np.arange(-1, 3)] - t[i][:, None]
    moments = np.stack([offsets ** p / math.factorial(p) for p in range(4)], axis=1)
    w = np.linalg.solve(moments, np.broadcast_to([0.0, 0.0, 1.0, 0.0], (len(i), 4))[..., None])
    w = w[..., 0]
    c = {p: (w * offsets ** p).sum(axis=1, keepdims=True) / math.factorial(p) for p in (4, 5)}
    h1, h2, h3 = (offsets[:, k + 1:k + 2] - offsets[:, k:k + 1] for k in range(3))
    np.testing.assert_allclose(c[4], -(h2 ** 2 + h2 * h3 - 2 * h1 * h2 - h1 * h3) / 12,
                               rtol=1e-6, atol=1e-12)
    d = {p: quintic(t[i], p) for p in (2, 4, 5)}
    error = qdd[i] - d[2]
    weight = np.abs(w).sum(axis=1, keepdims=True)
    bound = np.abs(c[4] * d[4]) + np.abs(c[5] * d[5]) + rounding * weight
    assert (np.abs(error) <= bound).all()
    np.testing.assert_allclose(error, c[4] * d[4] + c[5] * d[5], atol=(rounding * weight).max())
    # And the order: the error over h² stays bounded by the derived constant.
    h = np.maximum(np.maximum(h1, h2), h3)
    assert (np.abs(error) <= h ** 2 * (np.abs(d[4]) / 3 + h * np.abs(d[5])) + rounding *
            weight).all()


def test_derivatives_exact_for_low_degree_including_the_ends():
    # Velocities: exact for quadratics everywhere (3-point; 4-point one-sided at the ends);
    # accelerations: exact for cubics everywhere (4 points).
    rng = np.random.default_rng(3)
    t = nonuniform_times(rng, N=30)
    quadratic = np.stack([1.0 - 2.0 * t + 3.0 * t ** 2, 0.5 * t ** 2], axis=1)
    qd, qdd = trajectory.derivatives(t, quadratic)
    np.testing.assert_allclose(qd, np.stack([-2.0 + 6.0 * t, t], axis=1), atol=1e-9)
    np.testing.assert_allclose(qdd, np.tile([6.0, 1.0], (30, 1)), atol=1e-6)
    cubic = np.stack([t ** 3, -2.0 * t ** 3 + t], axis=1)
    _, qdd = trajectory.derivatives(t, cubic)
    np.testing.assert_allclose(qdd, np.stack([6 * t, -12 * t], axis=1), atol=1e-6)
    # On uniform steps the 4-point weights are the 3-point central ones.
    uniform = np.linspace(0.0, 1.0, 9)
    wave = np.sin(3.0 * uniform)[:, None]
    _, qdd = trajectory.derivatives(uniform, wave)
    h = uniform[1]
    np.testing.assert_allclose(qdd[1:-2, 0], (wave[:-3, 0] - 2 * wave[1:-2, 0] + wave[2:-1, 0])
                               / h ** 2, rtol=1e-9)
    # Not zero at the ends for a trajectory that does not start at rest.
    assert abs(qd[0, 0] - (-2.0 + 6.0 * t[0])) < 1e-9 and abs(qd[0, 0]) > 1.0


def test_three_points_and_too_few():
    t = np.array([0.0, 0.1, 0.3])
    q = np.stack([t ** 2, 2 * t], axis=1)
    qd, qdd = trajectory.derivatives(t, q)
    np.testing.assert_allclose(qd, np.stack([2 * t, 2 + 0 * t], axis=1), atol=1e-12)
    np.testing.assert_allclose(qdd, np.tile([2.0, 0.0], (3, 1)), atol=1e-10)
    with pytest.raises(ValueError, match="at least 3 points, got 2"):
        trajectory.derivatives(t[:2], q[:2])


# --- limits ---------------------------------------------------------------------------------


def limits_urdf():
    joints = [("j1", "revolute", '<limit lower="-1" upper="2" effort="0" velocity="3"/>'),
              ("j2", "continuous", '<limit effort="5" velocity="0"/>'),
              ("j3", "revolute", '<limit effort="7" velocity="1.5"/>'),  # no lower/upper
              ("j4", "revolute", '<limit lower="0" upper="0" effort="4" velocity="2"/>'),
              ("j5", "prismatic", '<limit lower="0" upper="0.4" effort="50" velocity="0.2"/>'),
              ("j6", "revolute", '<limit lower="-3" upper="3" effort="9" velocity="4"/>'
                                 '<mimic joint="j5" multiplier="2"/>')]
    parts = ['<robot name="limits"><link name="l0"><inertial><mass value="1"/><inertia ixx="1" '
             'ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>']
    for k, (name, kind, limit) in enumerate(joints, start=1):
        parts.append(f'<joint name="{name}" type="{kind}"><parent link="l{k - 1}"/>'
                     f'<child link="l{k}"/><origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>{limit}'
                     f'</joint><link name="l{k}"><inertial><mass value="1"/><inertia ixx="0.1" '
                     f'ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>')
    return "".join(parts) + "</robot>"


def test_joint_limits_zero_or_absent_mean_none_and_mimics_use_their_master():
    model = Model.from_urdf(limits_urdf())
    assert model.joint_names == ("j1", "j2", "j3", "j4", "j5")  # j6 mimics j5: no variable
    limits = trajectory.joint_limits(model)
    inf = np.inf
    np.testing.assert_array_equal(limits.lower, [-1.0, -inf, -inf, -inf, 0.0])
    np.testing.assert_array_equal(limits.upper, [2.0, inf, inf, inf, 0.4])
    np.testing.assert_array_equal(limits.velocity, [3.0, inf, 1.5, 2.0, 0.2])
    np.testing.assert_array_equal(limits.effort, [inf, 5.0, 7.0, 4.0, 50.0])
    # Ratios are 0 where there is no limit; units follow the joint type.
    t = np.array([0.0, 0.5])
    q = np.array([[0.5, 9.0, 9.0, 9.0, 0.1], [0.5, 9.0, 9.0, 9.0, 0.1]])
    qd = np.array([[1.0, 100.0, 0.0, 0.0, 0.3], [0.0, 0.0, 0.0, 0.0, 0.0]])
    tau = np.array([[1e6, 1.0, 7.0, 0.0, 10.0], [0.0, 0.0, 0.0, 0.0, 0.0]])
    check = trajectory.check_limits(model, q, qd, tau, t)
    np.testing.assert_allclose(check.peak_effort_ratio, [0.0, 0.2, 1.0, 0.0, 0.2])
    np.testing.assert_allclose(check.peak_velocity_ratio, [1 / 3, 0.0, 0.0, 0.0, 1.5])
    assert (not check.within_limits and check.first_violation == 0 and check.violation ==
            "joint 'j5' velocity 0.3 m/s exceeds its limit 0.2 m/s by 50 % at point 0 "
            "(t = 0 s)")


def test_violation_message_example_and_within():
    _, model = load_arm("panda")
    t, q, qd, qdd = smooth_trajectory(model, N=30, amplitude=0.05, rate=0.5)
    result = trajectory.check_trajectory(model, t, q, qd, qdd, GRAVITY)
    assert result.within_limits and result.first_violation == -1 and result.violation == ""
    assert result.time_scale == 1.0
    tau = result.effort.copy()
    tau[17, 1] = 131.2
    check = trajectory.check_limits(model, q, qd, tau, t)
    assert check.violation == (f"joint 'panda_joint2' effort 131.2 N·m exceeds its limit "
                               f"87 N·m by 50.8 % at point 17 (t = {t[17]:.6g} s)")
    assert check.peak_effort_ratio[1] == pytest.approx(131.2 / 87)


# --- the message's points ----------------------------------------------------------------------


def points(model, N=5, order=None, velocities=True, accelerations=True):
    """Return the trajectory_arrays arguments of a small trajectory and its chain-order arrays."""
    t, q, qd, qdd = smooth_trajectory(model, N=N)
    order = np.arange(model.n) if order is None else np.asarray(order)
    names = [model.joint_names[j] for j in order]
    rows = [list(a[:, order]) for a in (q, qd, qdd)]
    empty = [[] for _ in range(N)]
    return (names, list(t), rows[0], rows[1] if velocities else empty,
            rows[2] if accelerations else empty), (t, q, qd, qdd)


def test_joint_order_shuffled_in_chain_order_out():
    _, model = load_arm("panda")
    shuffle = [3, 0, 6, 2, 5, 1, 4]
    args, (t, q, qd, qdd) = points(model, order=shuffle)
    t2, q2, qd2, qdd2 = trajectory.trajectory_arrays(model, *args)
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(qd2, qd)
    np.testing.assert_array_equal(qdd2, qdd)
    chain = trajectory.check_trajectory(model, t2, q2, qd2, qdd2)
    direct = trajectory.check_trajectory(model, t, q, qd, qdd)
    np.testing.assert_array_equal(chain.effort, direct.effort)
    # Empty names: chain order. No velocities or accelerations: None (computed later).
    args, _ = points(model, velocities=False, accelerations=False)
    _, q3, qd3, qdd3 = trajectory.trajectory_arrays(model, [], *args[1:])
    np.testing.assert_array_equal(q3, q)
    assert qd3 is None and qdd3 is None


def _refusal(model, change):
    args, _ = points(model)
    args = [list(a) for a in args]
    change(args)
    with pytest.raises(ValueError) as info:
        trajectory.trajectory_arrays(model, *args)
    return str(info.value)


def _set(field, i, value):
    def change(args):
        args[field][i] = value
    return change


def _nan_at(field, i, j):
    def change(args):
        row = list(args[field][i])
        row[j] = math.nan
        args[field][i] = row
    return change


def _no_points(args):
    for k in range(1, 5):
        args[k] = []


def _same_time(args):
    args[1][3] = args[1][2]


REFUSALS = {
    "no points": (_no_points, "trajectory.points: expected at least one point, got none"),
    "time equal": (_same_time, "trajectory.points[3].time_from_start: expected times strictly "
                   "increasing"),
    "time decreasing": (_set(1, 2, -1.0), "trajectory.points[2].time_from_start: expected times "
                        "strictly increasing, got -1.0 s after"),
    "time nan": (_set(1, 1, math.nan), "trajectory.points[1].time_from_start: expected a finite"),
    "short positions": (_set(2, 2, [0.0] * 6), "trajectory.points[2].positions: expected 7 "
                        "values (one per joint_names entry), got 6"),
    "no positions": (_set(2, 4, []), "trajectory.points[4].positions: expected 7 values"),
    "long velocities": (_set(3, 1, [0.0] * 8), "trajectory.points[1].velocities: expected 7 "
                        "values (one per joint_names entry), got 8"),
    "nan position": (_nan_at(2, 3, 2), "trajectory.points[3].positions[2] (joint "
                     "'panda_joint3'): expected a finite value, got nan"),
    "inf acceleration": (lambda a: a[4].__setitem__(0, [0.0] * 6 + [math.inf]),
                         "trajectory.points[0].accelerations[6] (joint 'panda_joint7'): "
                         "expected a finite value, got inf"),
    "velocities in some points": (_set(3, 2, []), "trajectory.points[2].velocities: expected "
                                  "velocities in every point or in none"),
    "accelerations in some points": (_set(4, 0, []), "trajectory.points[0].accelerations: "
                                     "expected accelerations in every point or in none"),
    "unknown joint": (lambda a: a[0].__setitem__(1, "elbow"), "trajectory.joint_names[1]: "
                      "unknown joint 'elbow'"),
    "repeated joint": (lambda a: a[0].__setitem__(1, "panda_joint1"), "trajectory.joint_names: "
                       "joint 'panda_joint1' appears twice"),
    "missing joint": (lambda a: a[0].pop(), "trajectory.joint_names: expected every chain "
                      "joint, missing ['panda_joint7']"),
}


@pytest.mark.parametrize("case", sorted(REFUSALS))
def test_refusals_name_the_field_point_and_joint(case):
    _, model = load_arm("panda")
    change, expected = REFUSALS[case]
    message = _refusal(model, change)
    assert expected in message, message


def test_array_refusals():
    _, model = load_arm("panda")
    t, q, qd, qdd = smooth_trajectory(model, N=6)
    with pytest.raises(ValueError, match=r"t\[2\]: expected times strictly increasing"):
        trajectory.check_trajectory(model, np.array([0, 1, 1, 2, 3, 4.0]), q)
    with pytest.raises(ValueError, match=r"q: expected shape \(6, 7\)"):
        trajectory.check_trajectory(model, t, q[:, :6])
    bad = qd.copy()
    bad[4, 5] = np.nan
    with pytest.raises(ValueError, match=r"qd\[4, 5\] \(point 4, joint 'panda_joint6'\): "
                                         r"expected a finite value, got nan"):
        trajectory.check_trajectory(model, t, q, bad, qdd)
    with pytest.raises(ValueError, match=r"t: expected shape \(N,\) with N >= 1"):
        trajectory.check_trajectory(model, np.zeros(0), q[:0])
    with pytest.raises(ValueError, match="at least 3 points, got 2"):
        trajectory.check_trajectory(model, t[:2], q[:2])
    # One point with its rates given is fine.
    one = trajectory.check_trajectory(model, t[:1], q[:1], qd[:1], qdd[:1])
    assert one.effort.shape == (1, 7)


# --- derivatives from positions: the stated accuracy, at the ends too ------------------------
#
# Stencils (trajectory.derivatives): q̇ from t_(i-1), t_i, t_(i+1) inside and the 4 nearest
# points at each end; q̈ from t_(i-1) … t_(i+2) inside (t_(i-2) … t_(i+1) at N - 2) and the 4
# nearest at each end. With ω(x) = Π (x - t_k) over a stencil of m points, the formula's
# error (estimate - q) at its point t_i is, for q a polynomial of degree m (q⁽ᵐ⁾ constant):
#     q̇: -ω'(t_i) q⁽ᵐ⁾ / m!        q̈: -ω''(t_i) q⁽ᵐ⁾ / m!
# (the error of interpolation is q[t_1 … t_m, x] ω(x), q[…] = q⁽ᵐ⁾/m! for such q).


def stencils(N):
    """Return the (first-derivative, second-derivative) stencil of every point (N lists)."""
    velocity = [list(range(4))] + [[i - 1, i, i + 1] for i in range(1, N - 1)] + \
        [list(range(N - 4, N))]
    acceleration = [list(range(4))] + [[i - 1, i, i + 1, i + 2] for i in range(1, N - 2)] + \
        [list(range(N - 4, N)), list(range(N - 4, N))]
    return velocity, acceleration


def omega_derivatives(nodes, x):
    """Return (ω'(x), ω''(x)) of ω = Π (x - nodes)."""
    omega = np.poly1d(np.poly(nodes))
    return omega.deriv(1)(x), omega.deriv(2)(x)


def test_derivative_error_on_a_polynomial_of_the_stencils_degree_is_the_stated_one():
    # On non-uniform steps, the error of each formula on a polynomial of degree m (m the
    # stencil's size) is exactly -ω'(t_i) q⁽ᵐ⁾/m! (q̇) or -ω''(t_i) q⁽ᵐ⁾/m! (q̈): below that
    # degree exact, at it the stated leading term. Cubics for the 3-point q̇, quartics for
    # the 4-point ones (q̇ at the ends, q̈ everywhere).
    rng = np.random.default_rng(7)
    t = nonuniform_times(rng, N=40)
    N = len(t)
    x = t - 0.15  # the polynomials in x, centred in the span
    cubic = 0.7 - 1.3 * x + 2.1 * x ** 2 - 4.0 * x ** 3
    quartic = cubic + 5.0 * x ** 4
    d_quartic = (-1.3 + 4.2 * x - 12.0 * x ** 2 + 20.0 * x ** 3, 4.2 - 24.0 * x + 60.0 * x ** 2)
    qd_cubic, qdd_cubic = trajectory.derivatives(t, cubic[:, None])
    qd, qdd = trajectory.derivatives(t, quartic[:, None])
    velocity, acceleration = stencils(N)
    for i in range(N):
        w1, _ = omega_derivatives(t[velocity[i]], t[i])
        m = len(velocity[i])
        q_m = 6 * -4.0 if m == 3 else 24 * 5.0  # q⁽ᵐ⁾ of the cubic (m = 3), quartic (m = 4)
        estimate = qd_cubic[i, 0] if m == 3 else qd[i, 0]
        truth = (-1.3 + 4.2 * x[i] - 12.0 * x[i] ** 2) if m == 3 else d_quartic[0][i]
        assert estimate - truth == pytest.approx(-w1 * q_m / math.factorial(m), rel=1e-6,
                                                 abs=1e-9), f"q̇ at point {i}"
        _, w2 = omega_derivatives(t[acceleration[i]], t[i])
        assert qdd[i, 0] - d_quartic[1][i] == pytest.approx(-w2 * 120.0 / 24.0, rel=1e-5,
                                                            abs=1e-6), f"q̈ at point {i}"
        assert qdd_cubic[i, 0] == pytest.approx(4.2 - 24.0 * x[i], abs=1e-6), f"q̈ cubic {i}"
    # The ends' q̇ is exact for cubics (4 points), the interior's is not (3 points).
    exact = -1.3 + 4.2 * x - 12.0 * x ** 2
    assert abs(qd_cubic[0, 0] - exact[0]) < 1e-9 and abs(qd_cubic[-1, 0] - exact[-1]) < 1e-9
    assert np.abs(qd_cubic[1:-1, 0] - exact[1:-1]).min() > 1e-5


def test_derivatives_of_a_sine_converge_at_the_stated_orders_with_the_stated_bounds():
    # q = A sin(ω t + φ): max|q⁽ᵖ⁾| = A ωᵖ. Measured order from halving h (uniform steps),
    # at the first and last point and at one interior time; and on non-uniform steps every
    # point within the docstring's bound |ω'|/m! max|q⁽ᵐ⁾| (q̇),
    # |ω''|/m! max|q⁽ᵐ⁾| + 2|ω'|/(m+1)! max|q⁽ᵐ⁺¹⁾| (q̈), plus rounding.
    A, w, phi = 0.8, 3.0, 0.4

    def q_p(t, p):  # p-th derivative
        return A * w ** p * np.sin(w * t + phi + p * np.pi / 2)

    errors = {}
    for h in (0.02, 0.01, 0.005):
        t = 0.3 + h * np.arange(int(round(1.0 / h)) + 1)
        qd, qdd = trajectory.derivatives(t, q_p(t, 0)[:, None])
        inside = int(round(0.5 / h))
        for where, i in (("first", 0), ("last", len(t) - 1), ("inside", inside)):
            errors.setdefault(("qd", where), []).append(abs(qd[i, 0] - q_p(t[i], 1)))
            errors.setdefault(("qdd", where), []).append(abs(qdd[i, 0] - q_p(t[i], 2)))
    expected = {("qd", "first"): 3, ("qd", "last"): 3, ("qd", "inside"): 2,
                ("qdd", "first"): 2, ("qdd", "last"): 2, ("qdd", "inside"): 2}
    for key, order in expected.items():
        e = errors[key]
        measured = [math.log2(e[k] / e[k + 1]) for k in range(2)]
        assert measured == pytest.approx([order, order], abs=0.15), (key, measured)
    # Non-uniform steps: the bound at every point.
    rng = np.random.default_rng(4)
    t = nonuniform_times(rng, N=120)
    qd, qdd = trajectory.derivatives(t, q_p(t, 0)[:, None])
    velocity, acceleration = stencils(len(t))
    for i in range(len(t)):
        w1, _ = omega_derivatives(t[velocity[i]], t[i])
        m = len(velocity[i])
        bound = abs(w1) / math.factorial(m) * A * w ** m + 1e-15 * 10 / 0.004
        assert abs(qd[i, 0] - q_p(t[i], 1)) <= bound, f"q̇ at point {i}"
        w1, w2 = omega_derivatives(t[acceleration[i]], t[i])
        bound = (abs(w2) / 24 * A * w ** 4 + 2 * abs(w1) / 120 * A * w ** 5
                 + 1e-15 * 20 / 0.004 ** 2)
        assert abs(qdd[i, 0] - q_p(t[i], 2)) <= bound, f"q̈ at point {i}"


def toppra_move(model, seed, speed=1.0, acceleration=8.0, step=0.01):
    """Return t, q, qd, qdd of a toppra (0.6) move through 3 random waypoints, sampled.

    Velocity limits ``speed`` x the URDF's, ``acceleration`` [rad/s²] on every joint, the
    default (cubic spline) parametrization; the trajectory's own derivatives.
    """
    import toppra
    import toppra.algorithm
    import toppra.constraint

    toppra.setup_logging("WARNING")
    limits = trajectory.joint_limits(model)
    rng = np.random.default_rng(seed)
    middle, span = 0.5 * (limits.lower + limits.upper), limits.upper - limits.lower
    waypoints = middle + rng.uniform(-0.3, 0.3, (3, model.n)) * span
    path = toppra.SplineInterpolator(np.linspace(0.0, 1.0, 3), waypoints)
    v = speed * limits.velocity
    a = np.full(model.n, acceleration)
    solver = toppra.algorithm.TOPPRA(
        [toppra.constraint.JointVelocityConstraint(np.stack([-v, v], axis=1)),
         toppra.constraint.JointAccelerationConstraint(np.stack([-a, a], axis=1))], path)
    move = solver.compute_trajectory()
    t = np.arange(0.0, move.duration, step)
    return t, move(t), move(t, 1), move(t, 2)


def ruckig_move(model, seed, speed=1.0, acceleration=4.0, jerk=40.0, step=0.001):
    """Return t, q, qd, qdd of a ruckig (0.19) move between two random positions, sampled.

    Maximum velocity ``speed`` x the URDF limits, ``acceleration`` [rad/s²] and ``jerk``
    [rad/s³] on every joint.
    """
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    limits = trajectory.joint_limits(model)
    rng = np.random.default_rng(seed)
    middle, span = 0.5 * (limits.lower + limits.upper), limits.upper - limits.lower
    request = InputParameter(model.n)
    request.current_position = list(middle + rng.uniform(-0.4, 0.4, model.n) * span)
    request.target_position = list(middle + rng.uniform(-0.4, 0.4, model.n) * span)
    request.max_velocity = list(speed * limits.velocity)
    request.max_acceleration = [acceleration] * model.n
    request.max_jerk = [jerk] * model.n
    move = Trajectory(model.n)
    assert Ruckig(model.n).calculate(request, move) == Result.Working
    t = np.arange(0.0, move.duration, step)
    samples = [move.at_time(time) for time in t]
    return (t,) + tuple(np.array([sample[k] for sample in samples]) for k in range(3))


@pytest.mark.parametrize("seed", [1, 2])
def test_toppra_accelerations_at_the_first_point_from_positions_are_the_trajectorys(seed):
    # A toppra move is a cubic spline in time; its first pieces span a few 10 ms steps. The
    # 4 nearest points give q̈ at point 0 within 2.2 % (seed 1) and 1e-12 (seed 2) of the
    # trajectory's own (a 5th point, reaching across the next knot: 20 % and 0.2 %; the
    # interior points, whose stencils cross knots too: up to 5 % and 12 %).
    _, model = load_arm("panda")
    t, q, qd, qdd = toppra_move(model, seed=seed, acceleration=100.0)
    fast = np.abs(qdd[0]).max()
    assert fast > 80.0  # an acceleration-limited start
    _, computed = trajectory.derivatives(t, q)
    assert np.abs(computed[0] - qdd[0]).max() < 0.03 * fast, (computed[0], qdd[0])


# --- limits with a tolerance; replays at the reported time scale -----------------------------


def test_ruckig_move_at_its_velocity_limit_is_within():
    # ruckig's cruise at max velocity = the URDF limit lands on 2.6100000000000003 for
    # 2.61 (one ulp over): within LIMIT_TOLERANCE, so within limits and time_scale 1.
    _, model = load_arm("panda")
    t, q, qd, qdd = ruckig_move(model, seed=2)
    over = np.abs(qd) / trajectory.joint_limits(model).velocity - 1.0
    assert 0.0 < over.max() < 1e-15  # over the limit by rounding only
    result = trajectory.check_trajectory(model, t, q, qd, qdd)
    assert result.within_limits, result.violation
    assert (result.violation, result.first_violation, result.time_scale) == ("", -1, 1.0)
    # Over by more than the tolerance is still outside.
    qd_over = qd * (1.0 + 3 * trajectory.LIMIT_TOLERANCE)
    outside = trajectory.check_trajectory(model, t, q, qd_over, qdd)
    assert not outside.within_limits and "exceeds its limit 2.61 rad/s by 3e-07 %" in \
        outside.violation
    assert 1.0 < outside.time_scale < 1.0 + 4 * trajectory.LIMIT_TOLERANCE


PLANS = {"toppra": (toppra_move, dict(speed=1.3, acceleration=60.0)),
         "ruckig": (ruckig_move, dict(speed=1.3, acceleration=40.0, jerk=1000.0))}


@pytest.mark.parametrize("planner", sorted(PLANS))
def test_too_fast_moves_replayed_at_their_time_scale_with_scaled_derivatives_are_within(planner):
    # 6 moves planned at 1.3 x the velocity limits (and accelerations the efforts cannot
    # follow), checked with their own derivatives, then played k times slower as the README
    # says (t·k, q̇/k, q̈/k²): each within, scale 1, the binding limit met to rounding.
    _, model = load_arm("panda")
    plan, options = PLANS[planner]
    outcomes = []
    for seed in range(6):
        t, q, qd, qdd = plan(model, seed=seed, **options)
        fast = trajectory.check_trajectory(model, t, q, qd, qdd, GRAVITY)
        k = fast.time_scale
        assert not fast.within_limits and 1.0 < k < math.inf, (seed, fast.violation)
        slow = trajectory.check_trajectory(model, k * t, q, qd / k, qdd / k ** 2, GRAVITY)
        peak = max(slow.peak_velocity_ratio.max(), slow.peak_effort_ratio.max())
        outcomes.append((seed, slow.within_limits, slow.time_scale, peak, slow.violation))
    assert all(within and scale == 1.0 for _, within, scale, _, _ in outcomes), outcomes
    assert all(abs(peak - 1.0) < 1e-12 for _, _, _, peak, _ in outcomes), outcomes


def message_times(seconds):
    """Return times as a Duration carries them: whole nanoseconds, read as sec + 1e-9 ns."""
    out = []
    for value in seconds:
        sec, nanosec = divmod(round(float(value) * 1e9), 1_000_000_000)
        out.append(sec + nanosec * 1e-9)
    return np.array(out)


@pytest.mark.parametrize("step", [0.01, 0.002])
def test_too_fast_moves_replayed_from_positions_with_nanosecond_times_are_within(step):
    # The README's replay: positions only, times_from_start = times·k sent as whole
    # nanoseconds. 8 random too-fast Panda moves (sums of sines about the middle of the
    # ranges, 3-12 rad/s, at 10 ms and 2 ms steps): each replay within limits.
    _, model = load_arm("panda")
    limits = trajectory.joint_limits(model)
    middle = 0.5 * (limits.lower + limits.upper)
    outcomes, peaks = [], []
    for seed in range(8):
        rng = np.random.default_rng(seed)
        times = np.arange(0.0, rng.uniform(0.3, 1.0), step) + rng.uniform(0.0, 1.0)
        rate, amplitude = rng.uniform(3.0, 12.0, model.n), rng.uniform(0.2, 0.6, model.n)
        q = middle + amplitude * np.sin(rate * times[:, None] + rng.uniform(0, 6, model.n))
        fast = trajectory.check_trajectory(model, message_times(times), q)
        k = fast.time_scale
        assert not fast.within_limits and 1.0 < k < math.inf, fast.violation
        replay = trajectory.check_trajectory(model, message_times(times * k), q)
        outcomes.append((seed, k, replay.within_limits, replay.violation))
        # At exact times k·t: the headroom, which is all the slowing beyond what is needed.
        exact = trajectory.check_trajectory(model, message_times(times) * k, q)
        peaks.append(max(exact.peak_velocity_ratio.max(), exact.peak_effort_ratio.max()))
    assert all(within for _, _, within, _ in outcomes), outcomes
    assert all(1.0 - 1e-3 < peak < 1.0 for peak in peaks), peaks
