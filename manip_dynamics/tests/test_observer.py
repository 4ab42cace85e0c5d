"""Tests of manip_dynamics.observer on simulated physics with a known answer.

The physics is Pinocchio's forward dynamics (tests/simulation.py: aba with the tip wrench as
``fext``, RK4 at 1 kHz) of real arms under a PD + gravity-compensation tracking controller;
the observer only sees the samples (stamp, q, q̇, applied τ), as it would from joint_states.
The truth is the simulator's Jᵀ F_env (Pinocchio's Jacobian) and F_env itself.
"""

import functools

import numpy as np
import pytest

from chains import load_arm
from manip_dynamics import dynamics, kinematics
from manip_dynamics.observer import DEFAULT_WRENCH_DAMPING, ContactDetector, MomentumObserver, \
    external_wrench, wrench_in_axes
from manip_dynamics.payload import with_payload
from simulation import ArmSimulation, hold, sine_trajectory

GAIN = 50.0
SETTLE = 5.0 / GAIN          # 0.1 s: e^-5 of a step is left
T_ON, T_OFF, T_END = 0.4, 0.9, 1.3
#: The wrench of the environment on the tip [N, N·m], base axes, for an arm of 18 kg (Panda).
WRENCH = np.array([6.0, -8.0, -10.0, 0.5, 0.3, -0.2])
ARMS_PUSHED = ["panda", "ur5", "so100"]
TOL = 0.03                   # "within a few percent"


def armature(model):
    return np.linspace(0.02, 0.08, model.n) * model.mass[1:].sum() / 18.0


def wrench_for(model):
    return WRENCH * model.mass[1:].sum() / 18.0


@functools.lru_cache(maxsize=None)
def arm(name):
    return load_arm(name)


@functools.lru_cache(maxsize=None)
def moving_push(name, amplitude=0.1, frequency=0.5):
    """A tracking run with the wrench on from T_ON to T_OFF: (model, run).

    Slow by default: a first-order estimate lags a changing Jᵀ F by about its rate / K_O,
    so "settles within a few percent" needs Jᵀ F to change by less than that in 1/K_O.
    """
    xml, model = arm(name)
    sim = ArmSimulation(xml, model, armature=armature(model))
    q0 = sim.start_pose()
    run = sim.run(T_END, q0=q0, trajectory=sine_trajectory(q0, amplitude, frequency),
                  wrench=[(T_ON, T_OFF, wrench_for(model))])
    return model, run


def low_pass(run, fed, gain=GAIN):
    """Return the truth Jᵀ F through ṙ = K_O (Jᵀ F − r): what an ideal observer reads."""
    out, y = np.zeros((len(fed), run.tau_ext.shape[1])), 0.0
    for i in range(1, len(fed)):
        a, b = fed[i - 1], fed[i]
        decay = np.exp(-gain * (run.t[b] - run.t[a]))
        y = decay * y + (1.0 - decay) * run.tau_ext[a]  # the wrench is held from t[a]
        out[i] = y
    return out


def observe(model, run, keep=None, gain=GAIN, observer=None):
    """Return (indices fed, r per fed sample (m, n))."""
    observer = observer or MomentumObserver(model, gain, armature=armature(model))
    fed = np.arange(len(run.t)) if keep is None else np.flatnonzero(keep)
    r = np.array([observer.update(run.t[k], run.q[k], run.qd[k], run.tau[k]) for k in fed])
    return fed, r


def windows(t):
    """Masks of the samples before the wrench, settled on it, and settled after it."""
    return {"before": t < T_ON, "on": (t >= T_ON + SETTLE) & (t < T_OFF),
            "after": t >= T_OFF + SETTLE}


def check_tracks_truth(model, run, fed, r, what):
    scale = np.abs(run.tau_ext).max()
    assert scale > 0.5 * np.abs(wrench_for(model)).max() * 0.01, "the wrench must matter"
    t = run.t[fed]
    for window, mask in windows(t).items():
        error = np.abs(r[mask] - run.tau_ext[fed][mask]).max() / scale
        assert error < TOL, f"{what} {window}: max |r - Jᵀ F| = {error:.2%} of max |Jᵀ F|"
    # The comparison can fail: during the push r is far from zero.
    assert np.abs(r[windows(t)["on"]]).max() > 0.5 * scale


@pytest.mark.parametrize("name", ARMS_PUSHED)
def test_settles_on_the_external_joint_torques_and_returns_to_zero(name):
    model, run = moving_push(name)
    assert np.abs(run.qd).max() > 0.2  # the arm moves
    fed, r = observe(model, run)
    check_tracks_truth(model, run, fed, r, f"{name} every sample")


@pytest.mark.parametrize("name", ARMS_PUSHED)
def test_fast_motion_reads_the_low_passed_truth(name):
    # Fast tracking (about 2 rad/s): D, C and g matter much; the estimate is Jᵀ F through
    # the observer's low pass, to well under a percent of Jᵀ F, and the free motion reads 0.
    model, run = moving_push(name, 0.3, 1.0)
    assert np.abs(run.qd).max() > 1.5
    fed, r = observe(model, run)
    scale = np.abs(run.tau_ext).max()
    error = np.abs(r - low_pass(run, fed)).max() / scale
    assert error < 0.005, f"{name}: max |r - low-passed Jᵀ F| = {error:.3%} of max |Jᵀ F|"
    # The velocity terms are large here (dropping Cᵀ q̇ fails this test by 50 % and more).
    assert np.abs(dynamics.velocity_term(model, run.q, run.qd)).max() > 0.05 * scale


@pytest.mark.parametrize("name", ARMS_PUSHED)
def test_dropped_messages_time_steps_from_stamps(name):
    # Every third sample lost: steps of 1 and 2 ms, taken from the stamps.
    model, run = moving_push(name)
    keep = np.arange(len(run.t)) % 3 != 2
    fed, r = observe(model, run, keep)
    check_tracks_truth(model, run, fed, r, f"{name} every third dropped")
    # While the arm moves fast, a fixed 1 ms step instead of the stamps would be far off.
    model, run = moving_push(name, 0.3, 1.0)
    fed, right = observe(model, run, keep)
    observer = MomentumObserver(model, GAIN, armature=armature(model))
    wrong = np.array([observer.update(i * 1e-3, run.q[k], run.qd[k], run.tau[k])
                      for i, k in enumerate(fed)])
    free = windows(run.t[fed])["before"]  # no wrench: the truth is zero, no lag
    errors = [np.abs(x[free]).max() for x in (right, wrong)]
    assert errors[1] > 3.0 * errors[0]


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_wrench_estimate_in_base_and_tip_axes(name):
    model, run = moving_push(name)
    fed, r = observe(model, run)
    F = wrench_for(model)
    for k in np.flatnonzero(windows(run.t)["on"])[::25]:
        state = kinematics.tip_state(model, run.q[k])
        estimate = external_wrench(state.jacobian_base, r[k])
        error = np.abs(estimate - F).max() / np.abs(F).max()
        assert error < TOL, f"{name} t={run.t[k]:.3f}: wrench off by {error:.2%}"
        tool = wrench_in_axes(estimate, state.pose[:3, :3])
        np.testing.assert_allclose(tool[:3], state.pose[:3, :3].T @ F[:3],
                                   atol=TOL * np.abs(F).max())
        # Power: the tip-axes wrench against the T6 Jacobian gives the same joint torques.
        np.testing.assert_allclose(state.jacobian_tool.T @ tool, state.jacobian_base.T @ estimate,
                                   atol=1e-9)


@pytest.mark.parametrize("name", ARMS_PUSHED)
def test_contact_switches_on_and_off(name):
    model, run = moving_push(name)
    fed, r = observe(model, run)
    threshold = 0.3 * np.abs(run.tau_ext).max()
    for thresholds in ([threshold], np.full(model.n, threshold)):
        detector = ContactDetector(thresholds, model.n)
        states, changes = zip(*(detector.update(x, t) for x, t in zip(r, run.t)))
        states, t = np.array(states), run.t
        assert not states[t < T_ON].any()
        assert states[(t >= T_ON + SETTLE) & (t < T_OFF)].all()  # the debounce: 20 ms
        assert not states[t >= T_OFF + SETTLE].any()
        assert sum(changes) == 2


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_sign_inverse_dynamics_with_minus_the_estimate_reproduces_the_efforts(name):
    # Quasi-static push: the arm holds a pose while the environment pushes with F; the
    # estimate reads F (environment on arm), and inverse dynamics with the tip applying
    # -estimate to the environment gives the efforts the actuators apply.
    xml, model = arm(name)
    sim = ArmSimulation(xml, model, armature=armature(model))
    F = wrench_for(model)
    run = sim.run(1.2, wrench=[(0.2, 10.0, F)])
    fed, r = observe(model, run)
    k = len(run.t) - 1
    assert np.abs(run.qd[k]).max() < 1e-3  # settled
    J = kinematics.jacobian(model, run.q[k], model.tip_link, model.base_link)
    estimate = external_wrench(J, r[k])
    np.testing.assert_allclose(estimate, F, atol=TOL * np.abs(F).max())
    zero = np.zeros(model.n)
    scale = np.abs(run.tau[k]).max()
    good = dynamics.rnea(model, run.q[k], run.qd[k], zero, wrench=-estimate)
    bad = dynamics.rnea(model, run.q[k], run.qd[k], zero, wrench=estimate)
    assert np.abs(good - run.tau[k]).max() < 0.01 * scale
    assert np.abs(bad - run.tau[k]).max() > 0.1 * scale


@functools.lru_cache(maxsize=None)
def loaded_runs(name):
    """Runs of the arm carrying a load on its tip: holding still, and tracking."""
    xml, model = arm(name)
    scale = model.mass[1:].sum() / 18.0
    load = (model.tip_link, 1.5 * scale, np.array([0.02, -0.01, 0.06]),
            np.diag([2e-3, 3e-3, 4e-3]) * scale)
    sim = ArmSimulation(xml, model, armature=armature(model), payload=load)
    q0 = sim.start_pose()
    still = sim.run(0.8, q0=q0)
    moving = sim.run(T_END, q0=q0, trajectory=sine_trajectory(q0, 0.2, 0.7))
    return model, sim, load, still, moving


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_unknown_payload_appears_as_external_torque(name):
    model, sim, _, still, _ = loaded_runs(name)
    fed, r = observe(model, still)
    k = len(still.t) - 1
    # The load's weight, as the environment's torque on the arm: g_bare - g_loaded.
    truth = sim.controller_gravity(still.q[k]) - sim.gravity_torques(still.q[k])
    assert np.abs(truth).max() > 0.5
    np.testing.assert_allclose(r[k], truth, atol=TOL * np.abs(truth).max())


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_told_payload_reads_about_zero(name):
    model, sim, load, still, moving = loaded_runs(name)
    loaded = with_payload(model, *load)
    effect = np.abs(sim.controller_gravity(still.q[-1]) - sim.gravity_torques(still.q[-1])).max()
    for run in (still, moving):
        fed, told = observe(loaded, run)
        assert np.abs(told).max() < TOL * effect
        _, unaware = observe(model, run)
        assert np.abs(unaware[len(run.t) // 2:]).max() > 0.5 * effect


def test_long_steps_stay_stable():
    # One sample in 50 (50 ms steps, K_O Δt = 2.5, where forward Euler would diverge) while
    # the arm holds a pose against a constant push: the estimate still settles on Jᵀ F.
    xml, model = arm("ur5")
    sim = ArmSimulation(xml, model, armature=armature(model))
    run = sim.run(1.5, wrench=[(0.0, 10.0, wrench_for(model))])
    keep = np.arange(len(run.t)) % 50 == 0
    fed, r = observe(model, run, keep)
    late = run.t[fed] > 1.0
    scale = np.abs(run.tau_ext).max()
    assert np.abs(r[late] - run.tau_ext[fed][late]).max() < TOL * scale


# --- restart rules -----------------------------------------------------------------------------


def feed(observer, run, indices, shift=0.0):
    return np.array([observer.update(run.t[k] + shift, run.q[k], run.qd[k], run.tau[k])
                     for k in indices])


def test_restart_on_stamp_backwards_and_on_gaps():
    model, run = moving_push("ur5")
    scale = np.abs(run.tau_ext).max()
    observer = MomentumObserver(model, GAIN, armature=armature(model))
    settled = 700  # T_ON + 0.3 s: on the wrench
    r = feed(observer, run, range(settled))
    assert np.abs(r[-1] - run.tau_ext[settled - 1]).max() < TOL * scale
    assert observer.restarts == 0
    # The same stamp again: nothing new, the last r.
    same = observer.update(run.t[settled - 1], run.q[settled], run.qd[settled], run.tau[settled])
    np.testing.assert_array_equal(same, r[-1])
    # Stamps that go backwards (and stay so): the first is held (the last r again), the
    # second confirms the jump: restart from it, then converge again from this p(0).
    back = feed(observer, run, range(settled, settled + 150), shift=-0.5)
    assert observer.restarts == 1 and observer.skipped == 0
    np.testing.assert_array_equal(back[0], r[-1])
    assert np.abs(back[1] - run.tau_ext[settled + 1]).max() > 0.5 * scale  # starts over
    assert np.abs(back[-1] - run.tau_ext[settled + 149]).max() < TOL * scale
    # A jump of more than 0.1 s: restart; a gap of 0.09 s: no restart.
    observer = MomentumObserver(model, GAIN, armature=armature(model))
    feed(observer, run, range(600))
    gapped = feed(observer, run, range(599 + 90, 800))
    assert observer.restarts == 0 and np.abs(gapped[1]).max() > 0.5 * scale
    jumped = feed(observer, run, range(799 + 101, 950))
    assert observer.restarts == 1
    np.testing.assert_array_equal(jumped[0], gapped[-1])  # held, then confirmed
    assert np.abs(gapped[-1]).max() > 0.5 * scale
    assert np.abs(jumped[1]).max() < 1e-3 * scale  # started over at 900 (one step from 0)


def test_reset_and_gain_zero():
    model, run = moving_push("ur5")
    observer = MomentumObserver(model, GAIN, armature=armature(model))
    r = feed(observer, run, range(700))
    assert np.abs(r[-1]).max() > 1.0
    observer.reset()
    assert observer.restarts == 1
    np.testing.assert_array_equal(feed(observer, run, [700])[0], np.zeros(model.n))
    assert observer.restarts == 1  # the message after a reset is its first: one restart
    assert np.abs(feed(observer, run, [701])[0]).max() > 0.0
    off = MomentumObserver(model, 0.0)
    assert not off.enabled
    assert not np.any(feed(off, run, range(500, 700)))


@pytest.mark.parametrize("kwargs, message", [
    ({"gain": -1.0}, r"^gain: expected a finite value >= 0, got -1.0"),
    ({"gain": float("nan")}, r"^gain: expected a finite value >= 0, got nan"),
    ({"max_gap": -0.1}, r"^max_gap: expected a finite value >= 0"),
    ({"gravity": [0.0, 0.0]}, r"^gravity: expected shape \(3,\)"),
    ({"armature": [0.1] * 5}, r"^armature: expected shape \(6,\)"),
    ({"armature": [-0.1] * 6}, r"^armature: expected values >= 0"),
])
def test_bad_observer_arguments_are_refused(kwargs, message):
    _, model = arm("ur5")
    with pytest.raises(ValueError, match=message):
        MomentumObserver(model, **kwargs)


def test_bad_update_is_refused_and_keeps_the_state():
    model, run = moving_push("ur5")
    observer = MomentumObserver(model, GAIN)
    last = feed(observer, run, range(10))[-1]
    k = 10
    for args, message in [((float("nan"), run.q[k], run.qd[k], run.tau[k]), r"^stamp"),
                          ((run.t[k], run.q[k][:5], run.qd[k], run.tau[k]), r"^q: expected"),
                          ((run.t[k], run.q[k], run.qd[k] * np.nan, run.tau[k]), r"^qd: "),
                          ((run.t[k], run.q[k], run.qd[k], [np.inf] * 6), r"^tau: ")]:
        with pytest.raises(ValueError, match=message):
            observer.update(*args)
        np.testing.assert_array_equal(observer.residual, last)


# --- wrench and contact helpers ----------------------------------------------------------------


def test_external_wrench_with_fewer_than_six_joints_is_the_minimum_norm_one():
    _, model = arm("so100")
    assert model.n == 5
    rng = np.random.default_rng(3)
    for q in rng.uniform(-1.0, 1.0, size=(5, model.n)):
        J = kinematics.jacobian(model, q, model.tip_link, model.base_link)
        r = rng.normal(size=model.n)
        F = external_wrench(J, r, damping=0.0)
        np.testing.assert_allclose(J.T @ F, r, atol=1e-9)  # reproduces r exactly
        np.testing.assert_allclose(F, np.linalg.pinv(J.T) @ r, atol=1e-9)  # minimum norm
        damped = external_wrench(J, r)
        sigma = np.linalg.svd(J, compute_uv=False)
        if sigma[-1] > 0.02:  # the default damping costs little away from singularities
            np.testing.assert_allclose(damped, F, atol=1e-2 * np.abs(F).max())
        else:  # and bounds the estimate near one: |F| <= |r| / (2 λ)
            assert np.linalg.norm(damped) <= np.linalg.norm(r) / (2 * DEFAULT_WRENCH_DAMPING)
            assert np.linalg.norm(damped) < 0.9 * np.linalg.norm(F)


def test_wrench_in_axes_by_hand():
    # Tip axes turned 90° about base z: base x is tip -y, base y is tip x.
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(wrench_in_axes([1, 2, 3, 4, 5, 6], R), [2, -1, 3, 5, -4, 6])


def test_external_wrench_refuses_bad_shapes():
    with pytest.raises(ValueError, match=r"^J_base: expected shape \(6, n\)"):
        external_wrench(np.zeros((5, 3)), np.zeros(3))
    with pytest.raises(ValueError, match=r"^r: expected shape \(3,\)"):
        external_wrench(np.ones((6, 3)), np.zeros(4))


def test_contact_detector_thresholds():
    off = ContactDetector([], 3)
    assert not off.enabled and off.update([100.0, 0.0, 0.0]) == (False, False)
    per_joint = ContactDetector([1.0, 2.0, 3.0], 3, samples=1, duration=0.0)
    assert per_joint.update([0.5, 1.9, 2.9]) == (False, False)
    assert per_joint.update([0.5, -2.1, 0.0]) == (True, True)
    assert per_joint.update([0.5, -2.1, 0.0]) == (True, False)
    assert per_joint.update([0.0, 0.0, 0.0]) == (False, True)
    at_once = ContactDetector(1.5, 3, samples=1, duration=0.0)
    assert at_once.update([0.0, 0.0, -1.6], 0.0) == (True, True)
    with pytest.raises(ValueError, match=r"^contact_threshold: expected no value, one value or "
                                         r"3 \(one per joint\), got 2"):
        ContactDetector([1.0, 2.0], 3)
    with pytest.raises(ValueError, match=r"^contact_threshold\[1\]: expected a finite value"):
        ContactDetector([1.0, -2.0, 1.0], 3)


def test_hold_trajectory_holds():
    xml, model = arm("so100")
    run = ArmSimulation(xml, model).run(1.0, trajectory=hold(np.full(model.n, 0.2)))
    assert np.abs(run.q[-1] - 0.2).max() < 0.05


def test_contact_detector_debounce_needs_samples_and_time():
    detector = ContactDetector(1.0, 2)  # defaults: 3 samples spanning 0.02 s
    assert (detector.samples, detector.duration) == (3, 0.02)
    over, under = [2.0, 0.0], [0.0, 0.5]
    assert detector.update(over, 0.000) == (False, False)
    assert detector.update(over, 0.001) == (False, False)
    assert detector.update(under, 0.002) == (False, False)  # the burst is forgotten
    assert [detector.update(over, t)[1] for t in (0.003, 0.013, 0.022)] == [False] * 3
    assert detector.update(over, 0.023) == (True, True)  # 3 samples, 0.02 s
    assert detector.update(under, 0.5) == (True, False)
    assert detector.update(under, 0.51) == (True, False)
    assert detector.update(under, 0.52) == (False, True)
    counted = ContactDetector(1.0, 2)  # no stamps: the 3 samples only
    assert [counted.update(over) for _ in range(3)] == [(False, False)] * 2 + [(True, True)]
    with pytest.raises(ValueError, match=r"^samples: expected an integer >= 1, got 0"):
        ContactDetector(1.0, 2, samples=0)


# --- stamp jitter (robustness issue item 7) ------------------------------------------------------


def jittered(run, every=10, by=0.05, irregular=False):
    """Return (indices fed, their stamps): every tenth stamp off by ``by``, or random steps."""
    if irregular:  # steps of 1 to 90 ms, the samples at those stamps (true stamps)
        steps = np.random.default_rng(1).integers(1, 91, len(run.t))
        fed = np.cumsum(steps)
        fed = fed[fed < len(run.t)]
        return fed, run.t[fed]
    t = run.t.copy()
    t[every - 1::every] += by
    return np.arange(len(t)), t


@pytest.mark.parametrize("name", ["panda", "ur5"])
@pytest.mark.parametrize("case", ["late", "early", "irregular"])
def test_stamp_jitter_neither_restarts_nor_flips_the_contact(name, case):
    model, run = moving_push(name)
    fed, stamps = jittered(run, by={"late": 0.05, "early": -0.05}.get(case, 0.0),
                           irregular=case == "irregular")
    observer = MomentumObserver(model, GAIN, armature=armature(model))
    threshold = 0.3 * np.abs(run.tau_ext).max()
    detector = ContactDetector(threshold, model.n)
    r, states, changes = [], [], 0
    for k, stamp in zip(fed, stamps):
        r.append(observer.update(stamp, run.q[k], run.qd[k], run.tau[k]))
        state, changed = detector.update(r[-1], stamp)
        states.append(state)
        changes += changed
    r, states, t = np.array(r), np.array(states), run.t[fed]
    assert observer.restarts == 0
    # Every tenth stamp dropped, but the last: held, no sample after it.
    assert observer.skipped == (0 if case == "irregular" else (len(run.t) - 1) // 10)
    free = (t < T_ON) | (t >= T_OFF + SETTLE)
    # Before these rules: |r| up to 4.79 N·m in free motion (restarts every 40 ms); long
    # steps cost accuracy (the trapezoid of β over 90 ms), never a contact.
    assert np.abs(r[free]).max() < (0.6 if case == "irregular" else 0.05) * threshold
    assert changes == 2 and not states[t < T_ON].any()
    assert states[(t >= T_ON + SETTLE) & (t < T_OFF)].all()
