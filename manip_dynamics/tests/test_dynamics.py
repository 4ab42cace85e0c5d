"""Tests of manip_dynamics.dynamics: RNEA, mass matrix, Coriolis, gravity, forward dynamics.

Oracles: closed forms derived here for the notes' two-link arm, the Lagrangian reference
(manip_dynamics.lagrange), Pinocchio (test oracle only) on real arms and random chains, and
identities that hold for any chain. Pinocchio agreement is judged relative to the size of
the reference: max |ours - pin| <= 1e-9 * max(1, max |pin|).
"""

import pathlib

import numpy as np
import pytest

from chains import ARMS, Agreement, PinChain, describe, load_arm, random_chain
from manip_dynamics import dynamics, kinematics, lagrange
from manip_dynamics.model import Model, ModelError

RTOL = 1e-9
G = 9.80665
CONFIG_TWO_LINK = pathlib.Path(__file__).resolve().parents[1] / "config" / "two_link_planar.urdf"


def relative_to_reference(ours, reference):
    """Return (ours, reference) divided by max(1, max |reference|): compared with atol=RTOL."""
    ours, reference = np.asarray(ours), np.asarray(reference)
    scale = max(1.0, float(np.max(np.abs(reference), initial=0.0)))
    return ours / scale, reference / scale


# --- the notes' two-link planar arm -----------------------------------------------------------


def two_link_urdf(d1, d2, m1, m2):
    """Return the notes' two-link arm: joints about z, point masses m1, m2 at the link ends.

    Angles are measured from base x; the notes measure them from the downward vertical, so
    the notes' gravity is g along +x here.
    """
    def link(name, d, m):
        return (f'<link name="{name}"><inertial><origin xyz="{d!r} 0 0"/><mass value="{m!r}"/>'
                f'<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>')

    return (f'<robot name="two_link"><link name="base_link"/>'
            f'<joint name="joint1" type="continuous"><parent link="base_link"/>'
            f'<child link="link1"/><axis xyz="0 0 1"/></joint>{link("link1", d1, m1)}'
            f'<joint name="joint2" type="continuous"><parent link="link1"/><child link="link2"/>'
            f'<origin xyz="{d1!r} 0 0"/><axis xyz="0 0 1"/></joint>{link("link2", d2, m2)}'
            f'<joint name="tool_joint" type="fixed"><parent link="link2"/><child link="tool"/>'
            f'<origin xyz="{d2!r} 0 0"/></joint><link name="tool"/></robot>')


def two_link_closed_forms(d1, d2, m1, m2, g, q):
    """Return (D (2, 2), D_ijk (2, 2, 2), D_i (2,)) of the two-link arm, derived here.

    From L = ½(m1+m2)d1²θ̇1² + ½m2d2²(θ̇1+θ̇2)² + m2d1d2 c2 θ̇1(θ̇1+θ̇2) + (m1+m2)g d1 c1
    + m2 g d2 c12, and D_ijk = ½(∂D_ij/∂q_k + ∂D_ik/∂q_j - ∂D_jk/∂q_i) (the notes' D_ijk,
    symmetric in j, k). With a = m2 d1 d2 s2 only ∂/∂θ2 is nonzero: ∂D11 = -2a, ∂D12 = -a.
    Where the notes differ (their slips):
    * D12 = D21 = m2 d2² + m2 d1 d2 c2 (the notes drop m2 d2²; their own T1 has it);
    * D211 = +a (the notes print -a; their T2 has +m2 d1 d2 s2 θ̇1²);
    * D212 = D221 = 0 (the notes print -a: the -a θ̇1θ̇2 of d/dt ∂L/∂θ̇2 cancels the
      +a θ̇1θ̇2 of -∂L/∂θ2);
    * D1 = (m1+m2) g d1 s1 + m2 g d2 s12 and D2 = m2 g d2 s12 (the notes write s2, the
      task's "θ2 that should be θ1 + θ2").
    """
    t1, t2 = q
    c2, s1, s2, s12 = np.cos(t2), np.sin(t1), np.sin(t2), np.sin(t1 + t2)
    a = m2 * d1 * d2 * s2
    D11 = (m1 + m2) * d1 ** 2 + m2 * d2 ** 2 + 2 * m2 * d1 * d2 * c2
    D12 = m2 * d2 ** 2 + m2 * d1 * d2 * c2
    D22 = m2 * d2 ** 2
    D = np.array([[D11, D12], [D12, D22]])
    Dijk = np.zeros((2, 2, 2))
    Dijk[0, 0, 0] = 0.0        # D111
    Dijk[0, 0, 1] = -a         # D112
    Dijk[0, 1, 0] = -a         # D121
    Dijk[0, 1, 1] = -a         # D122
    Dijk[1, 0, 0] = a          # D211 (notes: -a)
    Dijk[1, 0, 1] = 0.0        # D212 (notes: -a)
    Dijk[1, 1, 0] = 0.0        # D221 (notes: -a)
    Dijk[1, 1, 1] = 0.0        # D222
    Di = np.array([(m1 + m2) * g * d1 * s1 + m2 * g * d2 * s12, m2 * g * d2 * s12])
    return D, Dijk, Di


TWO_LINK_CASES = [(1.0, 1.0, 1.0, 1.0), (0.7, 0.4, 2.5, 1.3), (1.5, 0.3, 0.2, 4.0)]


@pytest.mark.parametrize("d1, d2, m1, m2", TWO_LINK_CASES)
def test_two_link_closed_forms_rnea_and_lagrange(d1, d2, m1, m2):
    model = Model.from_urdf(two_link_urdf(d1, d2, m1, m2))
    gravity = [G, 0.0, 0.0]  # the notes' "down" is +x of this URDF
    rng = np.random.default_rng(4)
    for q in rng.uniform(-np.pi, np.pi, size=(8, 2)):
        D, Dijk, Di = two_link_closed_forms(d1, d2, m1, m2, G, q)
        np.testing.assert_allclose(dynamics.mass_matrix(model, q), D, atol=1e-12)
        # C(q, e_k)[i, j] = D_ijk: the Coriolis matrix is linear in q̇.
        from_rnea = np.stack([dynamics.coriolis_matrix(model, q, e) for e in np.eye(2)], axis=-1)
        np.testing.assert_allclose(from_rnea, Dijk, atol=1e-12)
        np.testing.assert_allclose(dynamics.gravity_term(model, q, gravity), Di, atol=1e-12)
        np.testing.assert_allclose(lagrange.inertia_coefficients(model, q), D, atol=1e-12)
        np.testing.assert_allclose(lagrange.velocity_coefficients(model, q), Dijk, atol=1e-12)
        np.testing.assert_allclose(lagrange.gravity_coefficients(model, q, gravity), Di,
                                   atol=1e-12)
        # The notes' T1, T2 (corrected) against RNEA: τ = D q̈ + Σ D_ijk q̇_j q̇_k + D_i.
        qd, qdd = rng.uniform(-2.0, 2.0, size=(2, 2))
        a = m2 * d1 * d2 * np.sin(q[1])
        tau = D @ qdd + np.array([-a * qd[1] * (2 * qd[0] + qd[1]), a * qd[0] ** 2]) + Di
        np.testing.assert_allclose(dynamics.rnea(model, q, qd, qdd, gravity), tau, atol=1e-11)
        np.testing.assert_allclose(lagrange.torque(model, q, qd, qdd, gravity), tau, atol=1e-11)


def test_two_link_config_file_at_rest():
    # config/two_link_planar.urdf: l = 1, m = 1. At θ = 0: D11 = 2 + 1 + 2 = 5, D12 = 1 + 1 = 2.
    model = Model.from_urdf(CONFIG_TWO_LINK.read_text())
    np.testing.assert_allclose(dynamics.mass_matrix(model, [0.0, 0.0]), [[5.0, 2.0], [2.0, 1.0]],
                               atol=1e-14)
    # Notes' second example: D11 = m1 l² + 2 m2 l² (1 + c2), D22 = m2 l².
    q = [0.4, 1.1]
    np.testing.assert_allclose(dynamics.mass_matrix(model, q)[0, 0], 1 + 2 * (1 + np.cos(1.1)))


@pytest.mark.parametrize("d1, d2, m1, m2", TWO_LINK_CASES)
def test_two_link_locked_and_free_second_joint(d1, d2, m1, m2):
    # At rest (θ = 0, θ̇ = 0), no gravity. (i) joint 2 locked: τ1 = D11 θ̈1.
    # (ii) joint 2 free (τ2 = 0): θ̈2 = -D21/D22 θ̈1 and τ1 = (D11 - D12²/D22) θ̈1.
    model = Model.from_urdf(two_link_urdf(d1, d2, m1, m2))
    D, _, _ = two_link_closed_forms(d1, d2, m1, m2, G, [0.0, 0.0])
    zero, no_gravity = np.zeros(2), np.zeros(3)
    locked = dynamics.rnea(model, zero, zero, [1.0, 0.0], no_gravity)
    assert locked[0] == pytest.approx(D[0, 0], abs=1e-12)
    tau1 = 3.0
    qdd = dynamics.forward_dynamics(model, zero, zero, [tau1, 0.0], no_gravity)
    effective = D[0, 0] - D[0, 1] ** 2 / D[1, 1]
    assert effective < D[0, 0]
    assert qdd[0] == pytest.approx(tau1 / effective, rel=1e-12)
    assert qdd[1] == pytest.approx(-D[1, 0] / D[1, 1] * qdd[0], rel=1e-12)
    # d1 = d2 = 1, m1 = m2 = 1: effective inertia 5 - 4 = 1 = m1 d1² (the free point mass on
    # a radial rod cannot be pushed sideways).
    if (d1, d2, m1, m2) == (1.0, 1.0, 1.0, 1.0):
        assert effective == pytest.approx(1.0)


# --- Pinocchio ---------------------------------------------------------------------------------


class PinDynamics:
    """Pinocchio's dynamics of a Model's chain, per joint variable, gravity in base axes.

    Mimic joints are ordinary joints for Pinocchio; the coupling is applied through the
    selection S = dqm/dq: τ = Sᵀ τ_m, D = Sᵀ M S, C = Sᵀ C_m S. Armature sits on the joint
    variables' own columns (zero on mimic columns), so Sᵀ diag(armature_m) S = diag(armature).
    """

    def __init__(self, xml, model, gravity, armature):
        import pinocchio as pin

        self.pin, self.model = pin, model
        self.chain = PinChain(xml, model)
        base = self.chain.world_pose(np.zeros(model.n), model.base_link)
        self.chain.pin_model.gravity.linear = base[:3, :3] @ np.asarray(gravity)
        moving_armature = np.zeros(self.chain.pin_model.nv)
        moving_armature[self.chain.cols] = armature
        self.chain.pin_model.armature = moving_armature
        self.data = self.chain.pin_model.createData()
        self.S = model.selection
        self.cols = self.chain.moving_cols

    def _args(self, q, *rates):
        return (self.chain.pin_model, self.data, self.chain.q(q)) + tuple(
            self.chain.v(r) for r in rates)

    def _vector(self, x):
        return self.S.T @ np.asarray(x)[self.cols]

    def _matrix(self, M):
        M = np.asarray(M)
        return self.S.T @ M[np.ix_(self.cols, self.cols)] @ self.S

    def rnea(self, q, qd, qdd):
        return self._vector(self.pin.rnea(*self._args(q, qd, qdd)))

    def mass_matrix(self, q):
        M = self.pin.crba(*self._args(q))
        return self._matrix(np.triu(M) + np.triu(M, 1).T)  # Pinocchio fills the upper triangle

    def gravity(self, q):
        return self._vector(self.pin.computeGeneralizedGravity(*self._args(q)))

    def nle(self, q, qd):
        return self._vector(self.pin.nonLinearEffects(*self._args(q, qd)))

    def coriolis(self, q, qd):
        return self._matrix(self.pin.computeCoriolisMatrix(*self._args(q, qd)))

    def aba(self, q, qd, tau):
        if self.model.n == self.model.n_moving:
            pin_tau = np.zeros(self.chain.pin_model.nv)
            pin_tau[self.chain.cols] = tau
            return np.asarray(self.pin.aba(*self._args(q, qd), pin_tau))[self.chain.cols]
        # Mimic joints: Pinocchio's aba knows no coupling; solve with its M and nle instead.
        return np.linalg.solve(self.mass_matrix(q), tau - self.nle(q, qd))


QUANTITIES = ["rnea", "crba", "gravity", "nle", "coriolis", "aba"]


def compare_with_pinocchio(robot, xml, model, rng, quantity, states=20):
    """Compare one term with Pinocchio at random states; fail naming every state that differs.

    The states drawn do not depend on ``quantity``: each quantity's test sees the same ones.
    Agreement is judged relative to the reference (:func:`relative_to_reference`).
    """
    gravity = np.array([0.7, -1.3, -G])
    armature = rng.uniform(0.0, 0.3, size=model.n)
    oracle = PinDynamics(xml, model, gravity, armature)
    agreement = Agreement(robot, quantity)

    def check(name, state, q, compute):
        agreement.check(name, f"state {state}, q = {describe(q)}",
                        lambda: relative_to_reference(*compute()), atol=RTOL)

    for state in range(states):
        q = rng.uniform(-2.5, 2.5, size=model.n)
        qd, qdd, tau = rng.uniform(-2.0, 2.0, size=(3, model.n))
        check("rnea", state, q, lambda: (dynamics.rnea(model, q, qd, qdd, gravity, armature),
                                         oracle.rnea(q, qd, qdd)))
        check("crba", state, q, lambda: (dynamics.mass_matrix(model, q, armature),
                                         oracle.mass_matrix(q)))
        check("gravity", state, q, lambda: (dynamics.gravity_term(model, q, gravity),
                                            oracle.gravity(q)))
        check("nle", state, q, lambda: (dynamics.nonlinear_effects(model, q, qd, gravity),
                                        oracle.nle(q, qd)))
        check("coriolis", state, q, lambda: (dynamics.coriolis_matrix(model, q, qd),
                                             oracle.coriolis(q, qd)))
        check("aba", state, q, lambda: (dynamics.forward_dynamics(model, q, qd, tau, gravity,
                                                                  armature),
                                        oracle.aba(q, qd, tau)))
    agreement.verdict()


@pytest.mark.parametrize("quantity", QUANTITIES)
@pytest.mark.parametrize("name", sorted(ARMS))
def test_arms_match_pinocchio(name, quantity):
    xml, model = load_arm(name)
    assert model.mass[1:].sum() > 0.1
    compare_with_pinocchio(name, xml, model, np.random.default_rng(sum(map(ord, name))),
                           quantity)


@pytest.mark.parametrize("quantity", QUANTITIES)
@pytest.mark.parametrize("seed", range(8))
def test_random_chains_match_pinocchio(seed, quantity):
    # Prismatic, continuous, fixed joints, a fixed camera branch, mimic joints, rotated
    # inertial frames and non-unit axes.
    rng = np.random.default_rng(100 + seed)
    xml, model = random_chain(rng, int(rng.integers(2, 9)))
    compare_with_pinocchio(f"random chain {seed} ({model.n} joints)", xml, model, rng,
                           quantity, states=10)


def test_random_chains_cover_mimic_and_prismatic():
    # The seeds above must exercise what they claim to.
    kinds = {"mimic": 0, "prismatic": 0}
    for seed in range(8):
        rng = np.random.default_rng(100 + seed)
        _, model = random_chain(rng, int(rng.integers(2, 9)))
        kinds["mimic"] += model.n_moving > model.n
        kinds["prismatic"] += bool(model.prismatic.any())
    assert kinds["mimic"] >= 2 and kinds["prismatic"] >= 2, kinds


@pytest.mark.parametrize("quantity", ["rnea_with_wrench", "external_term"])
def test_external_wrench_matches_pinocchio_fext(quantity):
    # Pinocchio's rnea with fext (the force ON each joint's body, in the joint frame). The
    # wrench F the frame applies to the environment means the body receives -F. The external
    # term alone is Jᵀ F.
    import pinocchio as pin

    xml, model = load_arm("panda")
    chain = PinChain(xml, model)
    chain.pin_model.gravity.linear = np.zeros(3)
    data = chain.pin_model.createData()
    rng = np.random.default_rng(9)
    agreement = Agreement("panda", quantity)
    for frame in ("panda_hand", "panda_link5"):
        fid = chain.frame_id(frame)
        pin_frame = chain.pin_model.frames[fid]
        for axes in (model.base_link, frame):
            for _ in range(5):
                q = rng.uniform(-2.0, 2.0, size=model.n)
                F = rng.uniform(-20.0, 20.0, size=6)
                where = f"wrench {describe(F)} at {frame} in {axes} axes, q = {describe(q)}"

                def pinocchio_rnea():
                    pose = kinematics.frame_pose(model, q, frame)
                    in_frame = F if axes == frame else np.concatenate(
                        [pose[:3, :3].T @ F[:3], pose[:3, :3].T @ F[3:]])
                    fext = [pin.Force.Zero() for _ in range(chain.pin_model.njoints)]
                    fext[pin_frame.parentJoint] = pin_frame.placement.act(
                        pin.Force(-in_frame[:3], -in_frame[3:]))
                    zero = np.zeros(chain.pin_model.nv)
                    expected = pin.rnea(chain.pin_model, data, chain.q(q), zero, zero, fext)
                    ours = dynamics.rnea(model, q, np.zeros(7), np.zeros(7), np.zeros(3),
                                         wrench=F, wrench_frame=frame, wrench_axes=axes)
                    return relative_to_reference(ours, np.asarray(expected)[chain.cols])

                agreement.check("rnea_with_wrench", where, pinocchio_rnea, atol=RTOL)
                agreement.check("external_term", where, lambda: (
                    dynamics.external_term(model, q, F, frame, axes),
                    kinematics.jacobian(model, q, frame, axes).T @ F), atol=1e-12)
    agreement.verdict()


# --- fixed joints ------------------------------------------------------------------------------


def _arm_with_tool(tool_inertial, link2_inertial):
    return f"""<robot name="tooled">
      <link name="base_link"/>
      <joint name="j1" type="revolute"><parent link="base_link"/><child link="link1"/>
        <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/>
        <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="link1"><inertial><origin xyz="0 0 0.2" rpy="0 0 0"/><mass value="2.0"/>
        <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.01"/></inertial></link>
      <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
        <origin xyz="0 0 0.4" rpy="0 0 0"/><axis xyz="0 1 0"/>
        <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="link2">{link2_inertial}</link>
      <joint name="flange" type="fixed"><parent link="link2"/><child link="tool"/>
        <origin xyz="0.5 0.1 0.0" rpy="0.3 -0.4 1.2"/></joint>
      <link name="tool">{tool_inertial}</link>
    </robot>"""


def _inertial(mass, com, tensor, rpy=(0.0, 0.0, 0.0)):
    def text(*values):
        return " ".join(repr(float(v)) for v in values)

    i = tensor
    return (f'<inertial><origin xyz="{text(*com)}" rpy="{text(*rpy)}"/>'
            f'<mass value="{text(mass)}"/><inertia ixx="{text(i[0, 0])}" ixy="{text(i[0, 1])}" '
            f'ixz="{text(i[0, 2])}" iyy="{text(i[1, 1])}" iyz="{text(i[1, 2])}" '
            f'izz="{text(i[2, 2])}"/></inertial>')


def _rpy_matrix(r, p, y):
    def rot(axis, angle):
        c, s = np.cos(angle), np.sin(angle)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        R = np.eye(3)
        R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
        return R
    return rot(2, y) @ rot(1, p) @ rot(0, r)


def test_fixed_joint_tool_is_lumped_like_a_hand_merged_link():
    # A 5 kg tool on a fixed flange (rotated, offset) must give the same dynamics as the
    # same mass merged by hand into link2, and not the dynamics without it.
    link2 = (1.5, np.array([0.2, 0.0, 0.0]), np.diag([0.002, 0.02, 0.02]))
    tool = (5.0, np.array([0.05, -0.02, 0.1]), np.array([[0.04, 0.003, -0.002],
                                                         [0.003, 0.05, 0.001],
                                                         [-0.002, 0.001, 0.03]]))
    tool_rpy = (0.2, 0.5, -0.7)
    with_tool = Model.from_urdf(_arm_with_tool(_inertial(*tool, rpy=tool_rpy),
                                               _inertial(*link2)))
    # Merge by hand in link2's frame: the tool's com and inertia through the flange pose.
    flange_R, flange_p = _rpy_matrix(0.3, -0.4, 1.2), np.array([0.5, 0.1, 0.0])
    tool_com = flange_R @ tool[1] + flange_p
    tool_I = flange_R @ _rpy_matrix(*tool_rpy) @ tool[2] @ (flange_R @ _rpy_matrix(*tool_rpy)).T
    mass = link2[0] + tool[0]
    com = (link2[0] * link2[1] + tool[0] * tool_com) / mass

    def shifted(m, c):  # parallel axis: from the body's com to the merged com
        r = c - com
        return m * (r @ r * np.eye(3) - np.outer(r, r))

    merged_I = link2[2] + shifted(link2[0], link2[1]) + tool_I + shifted(tool[0], tool_com)
    merged = Model.from_urdf(_arm_with_tool("", _inertial(mass, com, merged_I)))
    bare = Model.from_urdf(_arm_with_tool("", _inertial(*link2)))
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, qd, qdd = rng.uniform(-2.0, 2.0, size=(3, 2))
        np.testing.assert_allclose(dynamics.rnea(with_tool, q, qd, qdd),
                                   dynamics.rnea(merged, q, qd, qdd), rtol=1e-12, atol=1e-12)
        D = dynamics.mass_matrix(with_tool, q)
        np.testing.assert_allclose(D, dynamics.mass_matrix(merged, q), rtol=1e-12, atol=1e-12)
        # The tool's com is ~0.5 m from joint 2's axis: D22 grows by about 5 kg · 0.25 m².
        assert D[1, 1] - dynamics.mass_matrix(bare, q)[1, 1] > 1.0
    # At q = 0 the tool hangs 0.5 m out horizontally: about 5 kg · g · 0.5 m more on joint 2.
    extra = dynamics.gravity_term(with_tool, [0.0, 0.0]) - dynamics.gravity_term(bare, [0.0, 0.0])
    assert abs(extra[1]) > 20.0
    assert with_tool.mass[2] == pytest.approx(6.5)


# --- identities on random chains ----------------------------------------------------------------


def _chains():
    rng = np.random.default_rng(77)
    found = [load_arm("panda"), load_arm("z1")]
    found += [random_chain(rng, n) for n in (1, 3, 5, 7)]
    return found


CHAINS = _chains()
CHAIN_IDS = [f"{m.name}-{m.n}/{m.n_moving}" for _, m in CHAINS]


@pytest.mark.parametrize("xml, model", CHAINS, ids=CHAIN_IDS)
def test_mass_matrix_symmetric_positive_definite_and_rnea_columns(xml, model):
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = rng.uniform(-2.5, 2.5, size=model.n)
        D = dynamics.mass_matrix(model, q)
        np.testing.assert_array_equal(D, D.T)
        assert np.linalg.eigvalsh(D)[0] > 0.0
        zero = np.zeros(model.n)
        for gravity in (np.zeros(3), [0.5, 2.0, -G]):
            rest = dynamics.rnea(model, q, zero, zero, gravity)
            columns = np.stack([dynamics.rnea(model, q, zero, e, gravity) - rest
                                for e in np.eye(model.n)], axis=-1)
            np.testing.assert_allclose(columns, D, atol=1e-12 * max(1.0, np.abs(D).max()))
        armature = rng.uniform(0.0, 1.0, size=model.n)
        np.testing.assert_allclose(dynamics.mass_matrix(model, q, armature), D + np.diag(armature),
                                   atol=1e-15)


@pytest.mark.parametrize("xml, model", CHAINS, ids=CHAIN_IDS)
def test_coriolis_matrix_christoffel_and_skew(xml, model):
    # Ḋ by central differences along q̇; C must satisfy h = C q̇, C + Cᵀ = Ḋ (so Ḋ - 2C is
    # skew and q̇ᵀ(Ḋ - 2C)q̇ = 0), and be the Christoffel one:
    # C_ij = Σ_k ½(∂_k D_ij + ∂_j D_ik - ∂_i D_jk) q̇_k, all derivatives by differences.
    rng = np.random.default_rng(12)
    eps = 1e-6
    for _ in range(3):
        q = rng.uniform(-2.5, 2.5, size=model.n)
        qd = rng.uniform(-2.0, 2.0, size=model.n)
        C = dynamics.coriolis_matrix(model, q, qd)
        scale = max(1.0, np.abs(C).max())
        np.testing.assert_allclose(C @ qd, dynamics.velocity_term(model, q, qd),
                                   atol=1e-12 * scale * np.abs(qd).max())
        D_dot = (dynamics.mass_matrix(model, q + eps * qd)
                 - dynamics.mass_matrix(model, q - eps * qd)) / (2 * eps)
        N = D_dot - 2.0 * C
        np.testing.assert_allclose(N, -N.T, atol=1e-6 * scale)
        assert abs(qd @ N @ qd) < 1e-6 * scale * (qd @ qd)
        dD = np.stack([(dynamics.mass_matrix(model, q + eps * e)
                        - dynamics.mass_matrix(model, q - eps * e)) / (2 * eps)
                       for e in np.eye(model.n)])  # dD[k, i, j] = ∂D_ij/∂q_k
        christoffel = 0.5 * (np.einsum("kij->ijk", dD) + np.einsum("jik->ijk", dD)
                             - np.einsum("ijk->ijk", dD))
        np.testing.assert_allclose(C, christoffel @ qd, atol=1e-6 * scale)


@pytest.mark.parametrize("xml, model", CHAINS, ids=CHAIN_IDS)
def test_forward_of_inverse_and_split_terms(xml, model):
    rng = np.random.default_rng(13)
    gravity = [0.3, -0.2, -G]
    for _ in range(5):
        q = rng.uniform(-2.5, 2.5, size=model.n)
        qd, qdd = rng.uniform(-2.0, 2.0, size=(2, model.n))
        F = rng.uniform(-10.0, 10.0, size=6)
        armature = rng.uniform(0.0, 0.5, size=model.n)
        args = dict(gravity=gravity, armature=armature, wrench=F, wrench_frame=model.tip_link,
                    wrench_axes=model.tip_link)
        tau = dynamics.rnea(model, q, qd, qdd, **args)
        np.testing.assert_allclose(dynamics.forward_dynamics(model, q, qd, tau, **args), qdd,
                                   atol=1e-8 * max(1.0, np.abs(qdd).max()))
        terms = dynamics.inverse_dynamics_terms(model, q, qd, qdd, **args)
        scale = max(1.0, np.abs(tau).max())
        np.testing.assert_allclose(terms.total, tau, atol=1e-12 * scale)
        D = dynamics.mass_matrix(model, q, armature)
        np.testing.assert_allclose(terms.inertia_matrix, D, atol=1e-14 * scale)
        np.testing.assert_allclose(terms.mass_matrix, dynamics.mass_matrix(model, q),
                                   atol=1e-14 * scale)
        np.testing.assert_allclose(terms.inertial, D @ qdd, atol=1e-12 * scale)
        np.testing.assert_allclose(terms.velocity, dynamics.velocity_term(model, q, qd),
                                   atol=1e-12 * scale)
        np.testing.assert_allclose(terms.gravity, dynamics.gravity_term(model, q, gravity),
                                   atol=1e-12 * scale)
        J = kinematics.jacobian(model, q, model.tip_link, model.tip_link)
        np.testing.assert_allclose(terms.external, J.T @ F, atol=1e-12 * scale)
        np.testing.assert_allclose(dynamics.nonlinear_effects(model, q, qd, gravity),
                                   terms.velocity + terms.gravity, atol=1e-12 * scale)
        # The wrench on another frame, in the axes of a third.
        frame, axes = list(model.frames)[len(model.frames) // 2], list(model.frames)[-1]
        other = dynamics.inverse_dynamics_terms(model, q, qd, qdd, gravity, armature, F,
                                                wrench_frame=frame, wrench_axes=axes)
        np.testing.assert_allclose(other.external,
                                   kinematics.jacobian(model, q, frame, axes).T @ F,
                                   atol=1e-12 * scale)
        np.testing.assert_allclose(other.total - other.external, terms.total - terms.external,
                                   atol=1e-12 * scale)
        # Against the Lagrangian reference (without the wrench, which it does not model).
        np.testing.assert_allclose(
            lagrange.torque(model, q, qd, qdd, gravity, armature),
            tau - terms.external, atol=1e-10 * scale)


@pytest.mark.parametrize("xml, model", [CHAINS[0], CHAINS[-1]], ids=[CHAIN_IDS[0], CHAIN_IDS[-1]])
def test_batch_equals_rows(xml, model):
    rng = np.random.default_rng(14)
    N = 6
    q = rng.uniform(-2.5, 2.5, size=(N, model.n))
    qd, qdd, tau = rng.uniform(-2.0, 2.0, size=(3, N, model.n))
    F = rng.uniform(-5.0, 5.0, size=(N, 6))
    armature = rng.uniform(0.0, 0.5, size=model.n)
    g = [0.1, 0.2, -G]
    wrench = dict(wrench_frame=model.tip_link, wrench_axes=model.base_link)
    batch = {
        "rnea": dynamics.rnea(model, q, qd, qdd, g, armature, wrench=F, **wrench),
        "mass": dynamics.mass_matrix(model, q, armature),
        "gravity": dynamics.gravity_term(model, q, g),
        "velocity": dynamics.velocity_term(model, q, qd),
        "nle": dynamics.nonlinear_effects(model, q, qd, g),
        "coriolis": dynamics.coriolis_matrix(model, q, qd),
        "forward": dynamics.forward_dynamics(model, q, qd, tau, g, armature, wrench=F, **wrench),
        "terms": dynamics.inverse_dynamics_terms(model, q, qd, qdd, g, armature, wrench=F,
                                                 **wrench),
    }
    for i in range(N):
        row = {
            "rnea": dynamics.rnea(model, q[i], qd[i], qdd[i], g, armature, wrench=F[i], **wrench),
            "mass": dynamics.mass_matrix(model, q[i], armature),
            "gravity": dynamics.gravity_term(model, q[i], g),
            "velocity": dynamics.velocity_term(model, q[i], qd[i]),
            "nle": dynamics.nonlinear_effects(model, q[i], qd[i], g),
            "coriolis": dynamics.coriolis_matrix(model, q[i], qd[i]),
            "forward": dynamics.forward_dynamics(model, q[i], qd[i], tau[i], g, armature,
                                                 wrench=F[i], **wrench),
            "terms": dynamics.inverse_dynamics_terms(model, q[i], qd[i], qdd[i], g, armature,
                                                     wrench=F[i], **wrench),
        }
        for name, value in row.items():
            if name == "terms":
                for got, want in zip(batch[name], value):
                    np.testing.assert_allclose(got[i], want, rtol=1e-12, atol=1e-12)
            else:
                np.testing.assert_allclose(batch[name][i], value, rtol=1e-12, atol=1e-12,
                                           err_msg=name)
    # A single wrench (6,) applies to every row.
    np.testing.assert_allclose(
        dynamics.rnea(model, q, qd, qdd, g, wrench=F[0], **wrench),
        dynamics.rnea(model, q, qd, qdd, g, wrench=np.tile(F[0], (N, 1)), **wrench), atol=1e-12)


def test_gravity_default_and_direction():
    # Default gravity is -9.80665 along base z; a joint about z feels none, and g(q) flips
    # with gravity.
    xml, model = load_arm("ur5")
    q = np.array([0.3, -1.0, 1.2, 0.4, 0.5, -0.6])
    g = dynamics.gravity_term(model, q)
    np.testing.assert_allclose(g, dynamics.gravity_term(model, q, [0.0, 0.0, -9.80665]))
    assert abs(g[0]) < 1e-12 and np.abs(g[1:3]).max() > 1.0
    np.testing.assert_allclose(dynamics.gravity_term(model, q, [0.0, 0.0, 9.80665]), -g,
                               atol=1e-12)
    zero = np.zeros(6)
    np.testing.assert_allclose(dynamics.rnea(model, q, zero, zero), g, atol=1e-12)
    assert dynamics.DEFAULT_GRAVITY.tolist() == [0.0, 0.0, -9.80665]


def test_singular_mass_matrix_refused_unless_armature():
    model = Model.from_urdf(two_link_urdf(1.0, 1.0, 0.0, 0.0))  # massless: D = 0
    with pytest.raises(ValueError, match="mass matrix: expected positive definite"):
        dynamics.forward_dynamics(model, [0.1, 0.2], [0.0, 0.0], [1.0, 0.0])
    qdd = dynamics.forward_dynamics(model, [0.1, 0.2], [0.0, 0.0], [1.0, 0.0],
                                    armature=[0.5, 0.25])
    np.testing.assert_allclose(qdd, [2.0, 0.0])


# --- bad inputs ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def panda():
    return load_arm("panda")[1]


Z7 = np.zeros(7)


@pytest.mark.parametrize("call, match", [
    (lambda m: dynamics.rnea(m, np.zeros(6), Z7, Z7), r"q: expected shape \(7,\) or \(N, 7\)"),
    (lambda m: dynamics.rnea(m, Z7, np.zeros(8), Z7), r"qd: expected shape \(7,\)"),
    (lambda m: dynamics.rnea(m, Z7, Z7, [np.nan] + [0.0] * 6), r"qdd: expected finite"),
    (lambda m: dynamics.rnea(m, np.zeros((3, 7)), np.zeros((2, 7)), np.zeros((3, 7))),
     r"qd: expected shape \(3, 7\) like q"),
    (lambda m: dynamics.rnea(m, Z7, Z7, Z7, gravity=[0.0, -9.8]),
     r"gravity: expected shape \(3,\)"),
    (lambda m: dynamics.gravity_term(m, Z7, gravity=[0.0, np.inf, 0.0]),
     r"gravity: expected finite"),
    (lambda m: dynamics.rnea(m, Z7, Z7, Z7, armature=np.zeros(6)),
     r"armature: expected shape \(7,\)"),
    (lambda m: dynamics.mass_matrix(m, Z7, armature=[0.1] * 6 + [-0.1]),
     r"armature: expected values >= 0"),
    (lambda m: dynamics.rnea(m, Z7, Z7, Z7, wrench=np.ones(6), wrench_frame="nope"),
     r"wrench_frame: expected a frame of the chain .*'nope'"),
    (lambda m: dynamics.rnea(m, Z7, Z7, Z7, wrench=np.ones(6), wrench_axes="world"),
     r"wrench_axes: expected a frame of the chain .*'world'"),
    (lambda m: dynamics.rnea(m, Z7, Z7, Z7, wrench=np.ones(5)), r"wrench: expected shape \(6,\)"),
    (lambda m: dynamics.rnea(m, Z7, Z7, Z7, wrench=[0, 0, np.nan, 0, 0, 0]),
     r"wrench: expected finite"),
    (lambda m: dynamics.rnea(m, Z7, Z7, Z7, wrench=np.ones((2, 6))),
     r"wrench: expected shape \(6,\) or one per state of q \(6,\), got shape \(2, 6\)"),
    (lambda m: dynamics.forward_dynamics(m, Z7, Z7, np.zeros(3)), r"tau: expected shape \(7,\)"),
    (lambda m: dynamics.coriolis_matrix(m, Z7, "fast"), r"qd: expected an array of numbers"),
    (lambda m: dynamics.mass_matrix(m, np.zeros((2, 3, 7))), r"q: expected shape"),
    (lambda m: lagrange.torque(m, np.zeros((2, 7)), Z7, Z7, [0, 0, -G]),
     r"q: expected shape \(7,\), got"),
    (lambda m: lagrange.gravity_coefficients(m, Z7, [0, 0]), r"gravity: expected shape \(3,\)"),
])
def test_bad_inputs_raise_value_error_naming_the_argument(panda, call, match):
    with pytest.raises(ValueError, match=match):
        call(panda)


# --- inertia refused by the model ------------------------------------------------------------


def _one_link(inertial):
    return (f'<robot name="r"><link name="base"/><joint name="j" type="revolute">'
            f'<parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>'
            f'<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
            f'<link name="arm"><inertial><mass value="{inertial[0]}"/>'
            f'<inertia ixx="{inertial[1]}" ixy="{inertial[2]}" ixz="0" iyy="{inertial[3]}" '
            f'iyz="0" izz="{inertial[4]}"/></inertial></link></robot>')


@pytest.mark.parametrize("inertial, match", [
    ((-1.0, 0.1, 0.0, 0.1, 0.1), r"link 'arm': expected a finite mass >= 0, got -1.0"),
    (("nan", 0.1, 0.0, 0.1, 0.1), r"link 'arm': expected a finite mass >= 0, got nan"),
    ((1.0, 0.1, 0.0, -0.1, 0.1), r"link 'arm': inertia tensor is not positive semi-definite"),
    ((1.0, 0.1, 0.2, 0.1, 0.15), r"link 'arm': inertia tensor is not positive semi-definite"),
    ((1.0, 0.1, 0.0, 0.1, 0.5), r"link 'arm': inertia violates the triangle inequality"),
    ((1.0, 0.1, 0.0, 0.1, "inf"), r"link 'arm': inertia has a non-finite value"),
])
def test_unphysical_inertia_refused_with_link_named(inertial, match):
    with pytest.raises(ModelError, match=match):
        Model.from_urdf(_one_link(inertial))


def test_physical_edge_inertias_accepted():
    # A thin rod (I1 = 0, I2 = I3) and a flat plate (I3 = I1 + I2) are on the boundary.
    for inertial in ((1.0, 0.0, 0.0, 0.1, 0.1), (1.0, 0.1, 0.0, 0.2, 0.3)):
        model = Model.from_urdf(_one_link(inertial))
        assert dynamics.mass_matrix(model, [0.0])[0, 0] == pytest.approx(inertial[4])
