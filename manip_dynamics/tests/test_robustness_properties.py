"""Property-based robustness of the library (hypothesis): never a crash, results finite.

* Random chains (chains.random_chain_urdf: random axes, origins, joint types, fixed joints,
  mimics, inertias) at random states of moderate size: every result is finite and the
  identities that tie the results together hold.
* Random garbage in every argument of every public function: a ValueError whose message
  starts with the argument's name, or a finite result; never another exception.
* Random damage to URDF text: ModelError, or a model whose results are finite.

The inputs that once escaped as another exception (found here, fixed in the library) stay
as explicit regression examples below, named after what they check. A vector attribute of
the wrong length in a URDF (once numpy's bare ValueError) must now give a ModelError: any
other exception fails the damaged-URDF test.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from builders import config_text
from chains import RANDOM_TIP, random_chain, random_chain_urdf
from manip_dynamics import differential, dynamics
from manip_dynamics import kinematics as kin
from manip_dynamics.model import Model, ModelError

SETTINGS = dict(deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
TWO_LINK = Model.from_urdf(config_text("two_link_planar.urdf"))


def finite(value):
    return bool(np.all(np.isfinite(value)))


# ========================================================= random chains, random states


chains = st.builds(dict, seed=st.integers(0, 2 ** 32 - 1), n_joints=st.integers(1, 7),
                   prismatic=st.booleans(), fixed=st.booleans(), mimic=st.booleans(),
                   inertia=st.booleans())


def state(data, n, bound, name):
    values = data.draw(st.lists(st.floats(-bound, bound, allow_nan=False), min_size=n,
                                max_size=n), label=name)
    return np.array(values, dtype=float)


@settings(max_examples=150, **SETTINGS)
@given(chain=chains, data=st.data())
def test_random_chains_at_random_states_give_finite_consistent_results(chain, data):
    model = random_chain(np.random.default_rng(chain.pop("seed")), **chain)[1]
    n = model.n
    q, qd, qdd = (state(data, n, 10.0, ("q",)), state(data, n, 10.0, "qd"),
                  state(data, n, 10.0, "qdd"))
    frame = data.draw(st.sampled_from(sorted(model.frames)), label="frame")
    axes = data.draw(st.sampled_from(sorted(model.frames)), label="axes")
    point = state(data, 3, 2.0, "point")

    poses = kin.forward_kinematics(model, q)
    assert finite(poses.bodies)
    np.testing.assert_allclose(poses.tip[:3, :3] @ poses.tip[:3, :3].T, np.eye(3), atol=1e-9)
    J = kin.jacobian(model, q, frame, axes, point=point)
    assert J.shape == (6, n) and finite(J)
    twist = kin.twist(model, q, qd, frame, axes, point=point)
    np.testing.assert_allclose(twist, J @ qd, atol=1e-9 * (1 + np.abs(J).sum() * 10))
    assert finite(kin.jacobian_derivative(model, q, qd, frame, axes, point=point))
    w, c = kin.manipulability(J), kin.condition_number(J)
    assert finite(w) and w >= 0 and (c >= 1 - 1e-9 or c == math.inf)
    # Damping 0 or >= 1e-6 here; a damping whose square underflows at an exactly singular J
    # has its own regression test (test_tiny_damping_at_a_zero_jacobian_gives_finite_rates).
    damping = data.draw(st.one_of(st.just(0.0), st.floats(1e-6, 10.0)), label="damping")
    rates = kin.joint_rates(J, state(data, 6, 1.0, "xdot"), damping=damping)
    assert finite(rates.velocities) and rates.velocities.shape == (n,)

    gravity = state(data, 3, 20.0, "gravity")
    D = dynamics.mass_matrix(model, q)
    assert finite(D)
    np.testing.assert_allclose(D, D.T, atol=1e-9 * (1 + np.abs(D).max()))
    terms = dynamics.inverse_dynamics_terms(model, q, qd, qdd, gravity=gravity,
                                            wrench=state(data, 6, 10.0, "wrench"))
    assert all(finite(t) for t in terms)
    scale = 1 + max(np.abs(t).max(initial=0.0) for t in terms)
    np.testing.assert_allclose(terms.total, terms.inertial + terms.velocity + terms.gravity
                               + terms.external, atol=1e-9 * scale)
    np.testing.assert_allclose(terms.total, dynamics.rnea(model, q, qd, qdd, gravity=gravity)
                               + terms.external, rtol=1e-7,
                               atol=1e-7 * (1 + np.abs(terms.total).max()))
    if chain["inertia"] and np.linalg.cond(D) < 1e8:
        # Forward dynamics inverts the inverse dynamics.
        tau = dynamics.rnea(model, q, qd, qdd, gravity=gravity)
        qdd_back = dynamics.forward_dynamics(model, q, qd, tau, gravity=gravity)
        np.testing.assert_allclose(qdd_back, qdd, rtol=1e-5, atol=1e-5 * (1 + np.abs(qdd).max()))


@settings(max_examples=60, **SETTINGS)
@given(chain=chains, data=st.data(), scale=st.sampled_from([1e3, 1e6, 1e150, 1e300]))
def test_random_chains_at_huge_states_raise_nothing_but_value_errors(chain, data, scale):
    """Finite but huge inputs: a result (it may overflow to inf) or a ValueError, no crash.

    The node refuses results that are not finite (test_robustness.py); the library
    returns what floating point gives.
    """
    model = random_chain(np.random.default_rng(chain.pop("seed")), **chain)[1]
    q, qd, qdd = (state(data, model.n, scale, name) for name in ("q", "qd", "qdd"))
    with np.errstate(all="ignore"):
        try:
            poses = kin.forward_kinematics(model, q)
            J = kin.jacobian(model, q, RANDOM_TIP, model.base_link, poses=poses)
            kin.twist(model, q, qd, RANDOM_TIP, model.base_link, poses=poses)
            if finite(J):
                kin.manipulability(J)
                kin.condition_number(J)
                kin.joint_rates(J, np.ones(6), damping=0.1)
            dynamics.inverse_dynamics_terms(model, q, qd, qdd)
        except ValueError as exc:
            assert str(exc), "an empty error message"


# ============================================================= garbage in every argument


def garbage():
    """Values a caller might pass by mistake: wrong types, shapes, NaN, inf, ragged lists."""
    floats = st.floats(allow_nan=True, allow_infinity=True)
    return st.one_of(
        st.none(), st.booleans(), st.text(max_size=8), st.binary(max_size=8),
        st.integers(-10 ** 6, 10 ** 6), floats, st.complex_numbers(max_magnitude=10),
        st.lists(floats, max_size=8), st.lists(st.lists(floats, max_size=4), max_size=4),
        st.lists(st.one_of(st.none(), st.text(max_size=3), floats), max_size=6),
        st.dictionaries(st.text(max_size=3), floats, max_size=3),
        st.builds(lambda shape, fill: np.full(shape, fill),
                  st.lists(st.integers(0, 7), max_size=3), floats),
    )


Q = np.array([0.3, -0.2])
J_GOOD = kin.jacobian(TWO_LINK, Q, "tool", "base_link")
T_GOOD = kin.forward_kinematics(TWO_LINK, Q).tip

# target -> (callable of the garbage value, the argument names its error may start with)
TARGETS = {
    "forward_kinematics.q": (lambda g: kin.forward_kinematics(TWO_LINK, g), ("q",)),
    "jacobian.q": (lambda g: kin.jacobian(TWO_LINK, g, "tool", "base_link"), ("q",)),
    "jacobian.frame": (lambda g: kin.jacobian(TWO_LINK, Q, g, "base_link"), ("frame",)),
    "jacobian.axes": (lambda g: kin.jacobian(TWO_LINK, Q, "tool", g), ("axes",)),
    "jacobian.point": (lambda g: kin.jacobian(TWO_LINK, Q, "tool", "tool", point=g),
                       ("point",)),
    "twist.qd": (lambda g: kin.twist(TWO_LINK, Q, g, "tool", "base_link"), ("qd",)),
    "frame_state.q": (lambda g: kin.frame_state(TWO_LINK, g, "tool", "base_link"), ("q",)),
    "frame_state.frame": (lambda g: kin.frame_state(TWO_LINK, Q, g, "base_link"), ("frame",)),
    "frame_state.axes": (lambda g: kin.frame_state(TWO_LINK, Q, "tool", g), ("axes",)),
    "frame_state.point": (lambda g: kin.frame_state(TWO_LINK, Q, "tool", "tool", point=g),
                          ("point",)),
    "tip_state.qd": (lambda g: kin.tip_state(TWO_LINK, Q, g), ("qd",)),
    "jacobian_derivative.qd": (lambda g: kin.jacobian_derivative(TWO_LINK, Q, g, "tool",
                                                                 "base_link"), ("qd",)),
    "manipulability.J": (lambda g: kin.manipulability(g), ("J",)),
    "condition_number.J": (lambda g: kin.condition_number(g), ("J",)),
    "joint_rates.J": (lambda g: kin.joint_rates(g, np.ones(6)), ("J", "xdot")),
    "joint_rates.xdot": (lambda g: kin.joint_rates(J_GOOD, g), ("xdot",)),
    "joint_rates.damping": (lambda g: kin.joint_rates(J_GOOD, np.ones(6), damping=g),
                            ("damping",)),
    "gravity_term.q": (lambda g: dynamics.gravity_term(TWO_LINK, g), ("q",)),
    "gravity_term.gravity": (lambda g: dynamics.gravity_term(TWO_LINK, Q, gravity=g),
                             ("gravity",)),
    "mass_matrix.armature": (lambda g: dynamics.mass_matrix(TWO_LINK, Q, armature=g),
                             ("armature",)),
    "rnea.qdd": (lambda g: dynamics.rnea(TWO_LINK, Q, Q, g), ("qdd",)),
    "rnea.wrench": (lambda g: dynamics.rnea(TWO_LINK, Q, Q, Q, wrench=g), ("wrench",)),
    "inverse_dynamics_terms.wrench_frame": (lambda g: dynamics.inverse_dynamics_terms(
        TWO_LINK, Q, Q, Q, wrench=np.ones(6), wrench_frame=g), ("wrench_frame",)),
    "forward_dynamics.tau": (lambda g: dynamics.forward_dynamics(TWO_LINK, Q, Q, g), ("tau",)),
    "coriolis_matrix.qd": (lambda g: dynamics.coriolis_matrix(TWO_LINK, Q, g), ("qd",)),
    "delta_matrix.D": (lambda g: differential.delta_matrix(g), ("D",)),
    "motion_vector.Delta": (lambda g: differential.motion_vector(g), ("Delta",)),
    "motion_transform.T": (lambda g: differential.motion_transform(g), ("T",)),
    "transform_delta.Delta": (lambda g: differential.transform_delta(g, T_GOOD), ("Delta",)),
    "transform_motion.D": (lambda g: differential.transform_motion(g, T_GOOD), ("D",)),
    "transform_motion.T": (lambda g: differential.transform_motion(np.ones(6), g), ("T",)),
    "differential_change.D": (lambda g: differential.differential_change(g, T_GOOD), ("D",)),
    "moved_frame.A": (lambda g: differential.moved_frame(g, np.zeros(6)), ("A",)),
    "relative_pose.T": (lambda g: differential.relative_pose(T_GOOD, g), ("T_ref_b",)),
    "rigid_inverse.T": (lambda g: differential.rigid_inverse(g), ("T",)),
    "model.frame": (lambda g: TWO_LINK.frame(g), ("frame",)),
}

# These targets once raised something other than a clear ValueError for some garbage
# (issue 6, fixed): they keep a test of their own, which checks the kind of exception only
# (a condition number is inf at a singularity by contract).
EXCEPTION_ONLY = {"manipulability.J", "condition_number.J", "joint_rates.damping"}


def _clear_error(target, exc):
    """True if ``exc`` is the ValueError the library promises: it starts with the argument."""
    if not isinstance(exc, ValueError):
        return False
    return any(str(exc).startswith(f"{name}:") for name in TARGETS[target][1])


@pytest.mark.parametrize("target", sorted(set(TARGETS) - EXCEPTION_ONLY))
@settings(max_examples=80, **SETTINGS)
@given(value=garbage())
def test_garbage_gives_a_clear_value_error_or_a_finite_result(target, value):
    call, name = TARGETS[target]
    with np.errstate(all="ignore"):
        try:
            result = call(value)
        except Exception as exc:  # noqa: BLE001 - the property is about the exception type
            assert _clear_error(target, exc), f"{type(exc).__name__}: {exc}"
            return
    if hasattr(result, "_fields"):  # a NamedTuple: a condition number is inf when singular
        parts = [v for field, v in zip(result._fields, result) if field != "condition_number"]
    else:
        parts = result if isinstance(result, tuple) else (result,)
    arrays = [r for r in parts  # not FrameState.axes, a frame name
              if isinstance(r, np.ndarray) or (np.isscalar(r) and not isinstance(r, str))]
    for array in arrays:
        if target == "condition_number.J":
            continue  # inf when singular, by contract
        assert finite(np.asarray(array, dtype=float)), (target, value, result)


@pytest.mark.parametrize("target", sorted(EXCEPTION_ONLY))
@settings(max_examples=80, **SETTINGS)
@given(value=garbage())
def test_garbage_in_matrix_measures_and_damping_gives_only_clear_value_errors(target, value):
    call, _ = TARGETS[target]
    with np.errstate(all="ignore"):
        try:
            call(value)
        except Exception as exc:  # noqa: BLE001
            assert _clear_error(target, exc), f"{type(exc).__name__}: {exc}"


@pytest.mark.parametrize("call, name", [
    (lambda: kin.forward_kinematics(TWO_LINK, [10 ** 400, 0]), "q"),    # OverflowError
    (lambda: kin.manipulability({"J": 1}), "J"),                         # TypeError
    (lambda: kin.condition_number([[1j, 0.0]]), "J"),                    # TypeError
    (lambda: kin.joint_rates(J_GOOD, np.ones(6), damping=None), "damping"),  # TypeError
], ids=["huge_int", "manipulability_dict", "condition_number_complex", "damping_none"])
def test_huge_ints_dicts_complex_and_none_raise_a_value_error_naming_the_argument(call, name):
    """Regression: these escaped as OverflowError or TypeError (issue 6)."""
    with pytest.raises(ValueError) as raised:
        call()
    assert str(raised.value).startswith(f"{name}:"), str(raised.value)


@pytest.mark.parametrize("call, name", [
    (lambda: kin.jacobian(TWO_LINK, Q, np.zeros(0), "base_link"), "frame"),
    (lambda: differential.rigid_inverse(None), "T"),
    (lambda: differential.relative_pose(np.eye(4), [1.0]), "T_ref_b"),
    (lambda: differential.transform_delta(np.zeros(3), np.eye(4)), "Delta"),
], ids=["frame_array", "rigid_inverse_none", "relative_pose_shape", "transform_delta_shape"])
def test_arguments_of_the_wrong_kind_raise_a_clear_value_error(call, name):
    with pytest.raises(ValueError) as raised:
        call()
    assert str(raised.value).startswith(f"{name}:"), str(raised.value)


def test_condition_number_without_columns_is_inf():
    # A 6x0 Jacobian (a chain without joint variables): once an IndexError, now inf by contract.
    assert kin.condition_number(np.zeros((6, 0))) == np.inf


@pytest.mark.parametrize("call", [
    # J = 0 (e.g. the base frame's Jacobian) and a damping whose square underflows: 0/0 = NaN.
    lambda: kin.joint_rates(np.zeros((6, 2)), np.ones(6), damping=1e-170).velocities,
], ids=["tiny_damping_at_zero_jacobian"])
def test_tiny_damping_at_a_zero_jacobian_gives_finite_rates(call):
    """Regression: this gave NaN; a finite result (or a clear ValueError) is the contract."""
    try:
        result = call()
    except ValueError:
        return
    assert finite(result), result


# ============================================================ damaged URDF text

GARBAGE_TEXT = ["nan", "inf", "-inf", "", "abc", "1e400", "-1", "0", "0 0 0", "${x}",
                "1,2,3", "  ", "1 2 3", "-0", "1e-320"]


@settings(max_examples=300, **SETTINGS)
@given(seed=st.integers(0, 2 ** 32 - 1), n_joints=st.integers(1, 5), data=st.data())
def test_damaged_urdf_gives_model_error_or_a_working_model(seed, n_joints, data):
    from lxml import etree

    xml = random_chain_urdf(np.random.default_rng(seed), n_joints)
    root = etree.fromstring(xml)
    elements = [e for e in root.iter() if e.attrib]
    element = data.draw(st.sampled_from(elements), label="element")
    attribute = data.draw(st.sampled_from(sorted(element.attrib)), label="attribute")
    action = data.draw(st.sampled_from(["replace", "delete_attribute", "delete_element",
                                        "duplicate_element", "vector_count"]), label="action")
    if action == "replace":
        element.set(attribute, data.draw(st.sampled_from(GARBAGE_TEXT), label="value"))
    elif action == "delete_attribute":
        del element.attrib[attribute]
    elif action == "delete_element":
        assume(element.getparent() is not None)
        element.getparent().remove(element)
    elif action == "duplicate_element":
        assume(element.getparent() is not None)
        element.getparent().append(etree.fromstring(etree.tostring(element)))
    else:
        element.set(attribute, data.draw(st.sampled_from(["1 2", "1 2 3 4"]), label="value"))
    damaged = etree.tostring(root, encoding="unicode")
    with np.errstate(all="ignore"):
        try:
            model = Model.from_urdf(damaged, tip_link=RANDOM_TIP)
        except ModelError as exc:
            assert str(exc)
            return
        if model.n == 0:
            return
        q = np.full(model.n, 0.3)
        assert finite(kin.forward_kinematics(model, q).bodies)
        assert finite(kin.jacobian(model, q, RANDOM_TIP, model.base_link))
        assert finite(dynamics.inverse_dynamics_terms(model, q, q, q).total)
