"""Tests of manip_dynamics.payload: a rigid load added to a Model, and its checks.

Oracles: Pinocchio with the load appended as a body to the joint its frame moves with
(``pinocchio.appendBodyToJoint`` at the frame's placement) on real arms, on the tip and on a
mid-chain frame; the notes' two-link arm by hand (a point mass at the tool is a heavier
link 2); and the identities "a load on the base changes nothing", "no load is the bare arm".
"""

import math

import numpy as np
import pytest

from chains import PinChain, assert_close, load_arm, random_inertia
from manip_dynamics import dynamics, kernels
from manip_dynamics.model import Model
from manip_dynamics.payload import check_inertia_values, with_payload
from test_dynamics import G, two_link_closed_forms, two_link_urdf

GRAVITY = np.array([0.4, -0.9, -G])

#: (arm, frame): the tip, a frame fixed to the last link off its origin, a mid-chain link.
CASES = [("panda", "panda_hand"), ("panda", "panda_hand_tcp"), ("panda", "panda_link4"),
         ("ur5", "tool0"), ("ur5", "forearm_link"), ("xarm7", "link_eef"), ("xarm7", "link3")]


class PinWithLoad:
    """Pinocchio's chain with a body appended at ``frame`` (payload in frame coordinates)."""

    def __init__(self, xml, model, frame, mass, com, inertia):
        import pinocchio as pin

        self.pin = pin
        self.chain = PinChain(xml, model)
        pm = self.chain.pin_model
        base = self.chain.world_pose(np.zeros(model.n), model.base_link)
        pm.gravity.linear = base[:3, :3] @ GRAVITY
        placed = pm.frames[pm.getFrameId(frame, pin.FrameType.BODY)]
        pm.appendBodyToJoint(placed.parentJoint, pin.Inertia(mass, com, inertia),
                             placed.placement)
        self.data = pm.createData()
        self.cols = self.chain.cols

    def _args(self, q, *rates):
        return (self.chain.pin_model, self.data, self.chain.q(q)) + tuple(
            self.chain.v(r) for r in rates)

    def rnea(self, q, qd, qdd):
        return np.asarray(self.pin.rnea(*self._args(q, qd, qdd)))[self.cols]

    def mass_matrix(self, q):
        M = np.asarray(self.pin.crba(*self._args(q)))
        M = np.triu(M) + np.triu(M, 1).T
        return M[np.ix_(self.cols, self.cols)]

    def gravity(self, q):
        return np.asarray(self.pin.computeGeneralizedGravity(*self._args(q)))[self.cols]


@pytest.mark.parametrize("arm, frame", CASES)
def test_payload_matches_pinocchio_with_the_body_appended(arm, frame):
    xml, bare = load_arm(arm)
    rng = np.random.default_rng(sum(map(ord, arm + frame)))
    mass, com, inertia = random_inertia(rng)
    loaded = with_payload(bare, frame, mass, com, inertia)
    oracle = PinWithLoad(xml, bare, frame, mass, com, inertia)
    body = bare.frames[frame].body
    assert loaded.mass[body] == pytest.approx(bare.mass[body] + mass)
    moved = False
    for k in range(10):
        q = rng.uniform(-2.0, 2.0, size=bare.n)
        qd, qdd = rng.uniform(-2.0, 2.0, size=(2, bare.n))
        what = f"{arm} load on {frame} state {k}"
        assert_close(dynamics.mass_matrix(loaded, q), oracle.mass_matrix(q),
                     what=f"{what} mass matrix")
        assert_close(dynamics.rnea(loaded, q, qd, qdd, GRAVITY), oracle.rnea(q, qd, qdd),
                     what=f"{what} rnea")
        assert_close(dynamics.gravity_term(loaded, q, GRAVITY), oracle.gravity(q),
                     what=f"{what} gravity")
        # The load really changes the dynamics (so the comparison could fail).
        moved |= not np.allclose(dynamics.rnea(bare, q, qd, qdd, GRAVITY),
                                 oracle.rnea(q, qd, qdd), atol=1e-3)
    assert moved


def test_payload_on_the_two_link_arm_by_hand():
    # A point mass m at the tool (the end of link 2, where link 2's own mass sits) is a link 2
    # of mass m2 + m. A rotational inertia izz about the com adds izz to every entry of D
    # (both joints turn the load about z at rate θ̇1 + θ̇2: ½ izz (θ̇1 + θ̇2)²).
    d1, d2, m1, m2, m, izz = 0.7, 0.4, 2.5, 1.3, 0.8, 0.05
    bare = Model.from_urdf(two_link_urdf(d1, d2, m1, m2))
    point = with_payload(bare, "tool", m, [0.0, 0.0, 0.0], np.zeros((3, 3)))
    spinning = with_payload(bare, "", m, [0.0, 0.0, 0.0], np.diag([0.03, 0.04, izz]))
    gravity = [G, 0.0, 0.0]
    for q in np.random.default_rng(5).uniform(-np.pi, np.pi, size=(6, 2)):
        D, _, Di = two_link_closed_forms(d1, d2, m1, m2 + m, G, q)
        np.testing.assert_allclose(dynamics.mass_matrix(point, q), D, atol=1e-12)
        np.testing.assert_allclose(dynamics.gravity_term(point, q, gravity), Di, atol=1e-12)
        np.testing.assert_allclose(dynamics.mass_matrix(spinning, q), D + izz, atol=1e-12)


@pytest.mark.parametrize("arm, frame", [("ur5", "base_link"), ("ur5", "base"), ("ur5", "world"),
                                        ("panda", "panda_link0")])
def test_payload_on_the_base_changes_nothing(arm, frame):
    _, bare = load_arm(arm)
    loaded = with_payload(bare, frame, 3.0, [0.1, 0.2, 0.3], np.diag([0.1, 0.1, 0.1]))
    rng = np.random.default_rng(2)
    q, qd, qdd = rng.uniform(-2.0, 2.0, size=(3, bare.n))
    np.testing.assert_allclose(dynamics.rnea(loaded, q, qd, qdd), dynamics.rnea(bare, q, qd, qdd),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(dynamics.mass_matrix(loaded, q), dynamics.mass_matrix(bare, q),
                               rtol=0, atol=1e-12)


def test_payload_replaces_and_never_mutates():
    _, bare = load_arm("ur5")
    before = [np.array(a) for a in bare.body_inertia]
    first = with_payload(bare, "tool0", 2.0, [0.0, 0.0, 0.1], np.eye(3) * 0.01)
    second = with_payload(bare, "tool0", 0.5, [0.0, 0.0, 0.05], np.eye(3) * 0.001)
    for array, old in zip(bare.body_inertia, before):
        np.testing.assert_array_equal(array, old)
    assert first is not bare and second is not first
    assert second.mass[6] == pytest.approx(bare.mass[6] + 0.5)  # not 2.0 + 0.5
    empty = with_payload(bare, "tool0", 0.0, [0.0, 0.0, 0.0], np.zeros((3, 3)))
    q = np.linspace(-1.0, 1.0, bare.n)
    np.testing.assert_array_equal(dynamics.gravity_term(empty, q), dynamics.gravity_term(bare, q))
    assert not first.mass.flags.writeable


def test_checked_values_give_the_same_model_and_still_refuse_a_bad_frame():
    """checked=True (the node's path: the values come from check_inertia_values) skips the
    second check only: the same model, and a frame off the chain is still refused."""
    _, bare = load_arm("ur5")
    mass, com, tensor = check_inertia_values(1.2, [0.01, -0.02, 0.1], 0.02, 0.001, 0.0, 0.03,
                                             0.0, 0.04)
    checked = with_payload(bare, "tool0", mass, com, tensor, checked=True)
    unchecked = with_payload(bare, "tool0", mass, com, tensor)
    for a, b in zip(checked.body_inertia, unchecked.body_inertia):
        np.testing.assert_array_equal(a, b)
    # Only the inertia part of the kernels' packed model is rebuilt: it must be the packing
    # of the whole model with the new inertias.
    np.testing.assert_array_equal(checked.kernel_model, kernels.pack_model(
        checked.n, checked.chain, checked.body_inertia, checked.kernel_frames))
    assert not np.array_equal(checked.kernel_model, bare.kernel_model)
    with pytest.raises(ValueError, match="^frame: "):
        with_payload(bare, "no_such_link", mass, com, tensor, checked=True)


GOOD = dict(m=1.0, com=[0.0, 0.0, 0.1], ixx=0.02, ixy=0.0, ixz=0.0, iyy=0.03, iyz=0.0, izz=0.04)


def check(**changes):
    values = dict(GOOD, **changes)
    return check_inertia_values(values["m"], values["com"], *[values[k] for k in (
        "ixx", "ixy", "ixz", "iyy", "iyz", "izz")])


@pytest.mark.parametrize("field", ["m", "com.x", "com.y", "com.z", "ixx", "ixy", "ixz", "iyy",
                                   "iyz", "izz"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_field_is_refused_by_name(field, bad):
    if field.startswith("com."):
        com = list(GOOD["com"])
        com["xyz".index(field[-1])] = bad
        changes = {"com": com}
    else:
        changes = {field: bad}
    with pytest.raises(ValueError, match=rf"^inertia\.{field}: expected a finite number"):
        check(**changes)


@pytest.mark.parametrize("changes, message", [
    ({"m": -0.1}, r"^inertia\.m: expected a mass >= 0"),
    ({"ixx": -0.02}, r"^inertia \(ixx\.\.izz\): inertia tensor is not positive semi-definite"),
    ({"ixy": 0.5}, r"^inertia \(ixx\.\.izz\): inertia tensor is not positive semi-definite"),
    ({"izz": 0.06}, r"^inertia \(ixx\.\.izz\): inertia violates the triangle inequality"),
    ({"m": 0.0}, r"^inertia\.m: is 0 but the inertia \(ixx\.\.izz\) is not zero"),
    ({"com": [0.0, 0.0]}, r"^inertia\.com: expected 3 numbers"),
    ({"ixz": "x"}, r"^inertia\.ixz: expected a number"),
])
def test_unphysical_inertia_is_refused_by_name(changes, message):
    with pytest.raises(ValueError, match=message):
        check(**changes)


def test_good_values_pass_and_edge_cases():
    mass, com, tensor = check()
    assert mass == 1.0 and com.tolist() == [0.0, 0.0, 0.1]
    np.testing.assert_array_equal(tensor, np.diag([0.02, 0.03, 0.04]))
    check(izz=0.05)                   # a + b = c: a flat plate, allowed
    check(ixx=0.0, iyy=0.0, izz=0.0)  # a point mass
    check(m=0.0, ixx=0.0, iyy=0.0, izz=0.0)  # no payload


@pytest.mark.parametrize("arm, frame, message", [
    ("panda", "panda_leftfinger", r"^frame: 'panda_leftfinger' does not move with the chain"),
    ("so100", "jaw", r"^frame: 'jaw' does not move with the chain"),
    ("panda", "no_such_link", r"^frame: expected a frame of the chain .* got 'no_such_link'"),
])
def test_frame_that_does_not_move_with_the_chain_is_refused(arm, frame, message):
    _, bare = load_arm(arm)
    with pytest.raises(ValueError, match=message):
        with_payload(bare, frame, 1.0, [0.0, 0.0, 0.0], np.zeros((3, 3)))


def test_with_payload_checks_its_values_too():
    _, bare = load_arm("ur5")
    with pytest.raises(ValueError, match=r"^inertia\.m: expected a mass >= 0"):
        with_payload(bare, "tool0", -1.0, [0.0, 0.0, 0.0], np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"^inertia_about_com: expected a symmetric tensor"):
        with_payload(bare, "tool0", 1.0, [0.0, 0.0, 0.0], [[1, 0.1, 0], [0, 1, 0], [0, 0, 1]])
