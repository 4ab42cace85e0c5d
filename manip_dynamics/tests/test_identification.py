"""Tests of manip_dynamics.identification: a payload (and friction) fitted from joint states.

Oracles: the regressor against the library's own RNEA with and without the load (two
independent routes: the load lumped into a body, then Newton–Euler, against the load's
wrench regressor through the frame's Jacobian); the fit against data from MuJoCo
(tests/identification_data.py: the same URDF with the load as a fixed link, simulated, never
the library's equations run backwards), with the load and friction the simulator was given.
"""

import math
import tracemalloc

import numpy as np
import pytest

import identification_data as data
from chains import load_arm, random_inertia
from manip_dynamics import dynamics
from manip_dynamics.identification import (CONDITION_LIMIT, SampleBuffer, identify_payload,
                                           load_regressor, physical_problem)
from manip_dynamics.payload import with_payload

ARMS = ["panda", "ur5"]


def _phi(mass, com, inertia_about_com):
    """Return φ (10,) of a body given about its com: inertia about the frame origin."""
    c = np.asarray(com, dtype=float)
    I_o = inertia_about_com + mass * ((c @ c) * np.eye(3) - np.outer(c, c))
    return np.array([mass, *(mass * c), I_o[0, 0], I_o[0, 1], I_o[0, 2], I_o[1, 1],
                     I_o[1, 2], I_o[2, 2]])


def _errors(estimate):
    """Return (mass error [relative], com error [m], inertia error [relative norm])."""
    truth = data.load_inertia()
    return (abs(estimate.mass / data.LOAD_MASS - 1.0),
            float(np.linalg.norm(estimate.com - data.LOAD_COM)),
            float(np.linalg.norm(estimate.inertia_about_com - truth) / np.linalg.norm(truth)))


# --- the regressor ---------------------------------------------------------------------------


@pytest.mark.parametrize("arm, frame", [("panda", "panda_hand"), ("panda", "panda_hand_tcp"),
                                        ("panda", "panda_link4"), ("ur5", "tool0"),
                                        ("ur5", "forearm_link")])
def test_regressor_times_parameters_is_the_loads_torques(arm, frame):
    _, model = load_arm(arm)
    rng = np.random.default_rng(7)
    gravity = np.array([0.3, -0.8, -9.7])
    armature = rng.uniform(0.0, 0.3, model.n)
    for _ in range(5):
        mass, com, inertia = random_inertia(rng)
        q = rng.uniform(-2.5, 2.5, (4, model.n))
        qd, qdd = rng.normal(0.0, 1.5, (2, 4, model.n))
        loaded = with_payload(model, frame, mass, com, inertia)
        expected = (dynamics.rnea(loaded, q, qd, qdd, gravity, armature)
                    - dynamics.rnea(model, q, qd, qdd, gravity, armature))
        Y = load_regressor(model, q, qd, qdd, frame, gravity)
        assert Y.shape == (4, model.n, 10)
        np.testing.assert_allclose(Y @ _phi(mass, com, inertia), expected, rtol=0, atol=1e-12)


# --- the fit on MuJoCo data ------------------------------------------------------------------


@pytest.mark.parametrize("arm", ARMS)
def test_held_poses_give_mass_and_centre_of_mass(arm):
    _, model, tip = data.arm(arm)
    samples = data.held_poses(arm)
    estimate = identify_payload(model, tip, *samples)
    mass_error, com_error, _ = _errors(estimate)
    assert mass_error < 0.01, estimate
    assert com_error < 0.003, estimate
    assert estimate.physical and estimate.problem == ""
    assert estimate.samples == len(samples.t) == 8000
    assert "8 segments" in estimate.message  # the holes between the poses split the data
    assert np.all(estimate.standard_deviation[:4] > 0.0)
    assert np.all(estimate.standard_deviation[4:] == 0.0)
    assert np.all(estimate.parameters[4:] == 0.0)
    assert np.all(estimate.inertia_about_com == 0.0)
    # the standard deviation is of the size of the error, not orders below it
    assert abs(estimate.mass - data.LOAD_MASS) < 6.0 * estimate.standard_deviation[0]
    assert 1.0 <= estimate.condition_number < CONDITION_LIMIT
    assert len(estimate.viscous) == len(estimate.coulomb) == 0
    assert 0.0 < estimate.residual_rms < data.EFFORT_NOISE


@pytest.mark.parametrize("arm", ARMS)
def test_exciting_motion_gives_inertia_and_friction(arm):
    _, model, tip = data.arm(arm)
    samples = data.excitation(arm)
    estimate = identify_payload(model, tip, *samples, inertia=True, friction=True)
    mass_error, com_error, inertia_error = _errors(estimate)
    assert mass_error < 0.02, estimate
    assert com_error < 0.005, estimate
    assert inertia_error < 0.15, estimate
    np.testing.assert_allclose(estimate.viscous, data.VISCOUS, rtol=0.2)
    np.testing.assert_allclose(estimate.coulomb, data.COULOMB, rtol=0.2)
    assert estimate.physical, estimate.problem
    assert np.all(estimate.standard_deviation > 0.0)
    assert estimate.condition_number < CONDITION_LIMIT
    assert estimate.samples == len(samples.t)


@pytest.mark.parametrize("arm", ARMS)
def test_still_arm_refuses_the_inertia(arm):
    _, model, tip = data.arm(arm)
    with pytest.raises(ValueError, match="not determined") as refused:
        identify_payload(model, tip, *data.still(arm), inertia=True)
    assert "the inertia (" in str(refused.value)
    assert "would excite" in str(refused.value)


def test_still_arm_gives_no_friction():
    _, model, tip = data.arm("panda")
    with pytest.raises(ValueError, match="slide"):
        identify_payload(model, tip, *data.still("panda"), friction=True)


def test_gaps_and_irregular_stamps():
    """A hole in the buffer splits the data; stamps with missing samples are resampled."""
    _, model, tip = data.arm("panda")
    samples = data.excitation("panda")
    keep = (samples.t < 3.0) | (samples.t > 5.0)  # a 2 s hole
    rng = np.random.default_rng(11)
    keep &= rng.random(len(samples.t)) < 0.7      # and 30 % of the samples lost
    holed = [array[keep] for array in samples]
    estimate = identify_payload(model, tip, *holed, inertia=True, friction=True)
    mass_error, com_error, inertia_error = _errors(estimate)
    assert "2 segments" in estimate.message
    assert mass_error < 0.02 and com_error < 0.005 and inertia_error < 0.3, estimate


def test_impossible_result_is_flagged_not_clipped():
    """The held-pose efforts mirrored about the bare arm's: a load of -1.5 kg."""
    _, model, tip = data.arm("panda")
    t, q, qd, tau = data.held_poses("panda")
    mirrored = 2.0 * dynamics.rnea(model, q, qd, np.zeros_like(q)) - tau
    estimate = identify_payload(model, tip, t, q, qd, mirrored)
    assert not estimate.physical
    assert "mass" in estimate.problem and "not positive" in estimate.problem
    assert estimate.mass == pytest.approx(-data.LOAD_MASS, rel=0.01)


def test_physical_problem():
    box = data.load_inertia()
    assert physical_problem(1.0, box) == ""
    assert physical_problem(1.0) == ""
    assert "not positive" in physical_problem(0.0)
    assert "not positive" in physical_problem(-0.1, box)
    assert "positive semi-definite" in physical_problem(1.0, np.diag([0.01, 0.01, -0.001]))
    assert "triangle" in physical_problem(1.0, np.diag([0.001, 0.001, 0.01]))


# --- refusals --------------------------------------------------------------------------------


def test_refusals():
    _, model, tip = data.arm("panda")
    t, q, qd, tau = data.held_poses("panda")
    with pytest.raises(ValueError, match="no samples"):
        identify_payload(model, tip, t[:0], q[:0], qd[:0], tau[:0])
    with pytest.raises(ValueError, match="no effort"):
        identify_payload(model, tip, t, q, qd, None)
    with pytest.raises(ValueError, match="no effort"):
        identify_payload(model, tip, t, q, qd, np.zeros((0, model.n)))
    with pytest.raises(ValueError, match="too few samples: 30 given, at least 40"):
        identify_payload(model, tip, t[:30], q[:30], qd[:30], tau[:30])
    with pytest.raises(ValueError, match=r"too few samples: 800 of 800 samples in 1 usable "
                       r"segment \(0.799 s without gaps"):  # one short pose
        identify_payload(model, tip, t[:800], q[:800], qd[:800], tau[:800])
    with pytest.raises(ValueError, match="frame: expected a frame of the chain"):
        identify_payload(model, "no_such_link", t, q, qd, tau)
    with pytest.raises(ValueError, match="does not move with the chain"):
        identify_payload(model, "panda_leftfinger", t, q, qd, tau)
    with pytest.raises(ValueError, match="fixed to the base"):
        identify_payload(model, model.base_link, t, q, qd, tau)
    with pytest.raises(ValueError, match=r"qd: expected shape \(8000, 7\)"):
        identify_payload(model, tip, t, q, qd[:, :6], tau)
    bad = tau.copy()
    bad[5, 2] = math.nan
    with pytest.raises(ValueError, match="tau: expected finite values"):
        identify_payload(model, tip, t, q, qd, bad)
    with pytest.raises(ValueError, match="t: expected increasing stamps"):
        identify_payload(model, tip, t[::-1], q, qd, tau)


def test_empty_frame_is_the_tip():
    _, model, tip = data.arm("ur5")
    estimate = identify_payload(model, "", *data.held_poses("ur5"))
    assert estimate.frame == tip == model.tip_link


# --- the sample buffer -----------------------------------------------------------------------


def test_sample_buffer_bound_and_window():
    buffer = SampleBuffer(2.0, 7)
    assert buffer.capacity == 2000
    assert buffer.nbytes == 2000 * 8 * (1 + 3 * 7)
    assert SampleBuffer(30.0, 7).nbytes == 5_280_000  # the node's default: 30 s, 7 joints
    for k in range(5000):  # 5 s at 1 kHz: only the last 2000 are kept
        row = np.full(7, float(k))
        buffer.append(k * 0.001, row, row + 0.5, row - 0.5)
    assert len(buffer) == 2000
    t, q, qd, tau = buffer.window(0.0)
    np.testing.assert_array_equal(t, np.arange(3000, 5000) * 0.001)
    np.testing.assert_array_equal(q[:, 3], np.arange(3000, 5000))
    np.testing.assert_array_equal(qd - q, 0.5)
    np.testing.assert_array_equal(tau - q, -0.5)
    t, q, _, _ = buffer.window(0.2495)
    np.testing.assert_array_equal(q[:, 0], np.arange(4750, 5000))
    assert buffer.window(100.0)[0].shape == (2000,)


def test_sample_buffer_stamps_going_back_and_duplicates():
    buffer = SampleBuffer(1.0, 2)
    for k in range(10):
        buffer.append(10.0 + k * 0.01, [k, k], [0.0, 0.0], [1.0, 1.0])
    buffer.append(10.09, [99.0, 99.0], [0.0, 0.0], [1.0, 1.0])  # a duplicate: dropped
    assert len(buffer) == 10 and buffer.window()[1][-1, 0] == 9.0
    buffer.append(3.0, [5.0, 5.0], [0.0, 0.0], [1.0, 1.0])  # a bag replayed: restart
    t, q, _, _ = buffer.window()
    assert t.tolist() == [3.0] and q.tolist() == [[5.0, 5.0]]
    buffer.clear()
    assert len(buffer) == 0 and buffer.window()[0].shape == (0,)
    with pytest.raises(ValueError, match="expected 2 values each"):
        buffer.append(4.0, [1.0], [0.0, 0.0], [1.0, 1.0])
    off = SampleBuffer(0.0, 2)
    off.append(1.0, [1.0, 1.0], [0.0, 0.0], [1.0, 1.0])
    assert len(off) == 0 and off.nbytes == 0


def test_sample_buffer_append_does_not_allocate():
    buffer = SampleBuffer(1.0, 7)
    q = np.zeros(7)
    for k in range(2000):  # wrap once before measuring
        buffer.append(k * 0.001, q, q, q)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for k in range(2000, 7000):
        buffer.append(k * 0.001, q, q, q)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert grown < 4096, grown


def test_buffer_feeds_the_fit():
    """The held poses streamed through the buffer give the same fit as the arrays."""
    _, model, tip = data.arm("panda")
    samples = data.held_poses("panda")
    buffer = SampleBuffer(30.0, model.n)
    for row in zip(*samples):
        buffer.append(*row)
    direct = identify_payload(model, tip, *samples)
    buffered = identify_payload(model, tip, *buffer.window(0.0))
    assert buffered.mass == direct.mass
    np.testing.assert_array_equal(buffered.parameters, direct.parameters)
    last = identify_payload(model, tip, *buffer.window(5.5))  # the last 4 poses
    assert last.samples == 4000 and "4 segments" in last.message
