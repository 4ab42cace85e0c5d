"""Forward kinematics, Jacobians, twists, J̇, manipulability and joint rates.

Three independent references:

* the notes' worked examples (two-link planar arm, the T6 Jacobian column formula), values
  derived by hand here;
* Pinocchio on real arms (example-robot-data) and on random chains, to 1e-9;
* finite differences of the forward kinematics (and of the Jacobian, for J̇) on real arms and
  random synthetic chains with prismatic, fixed and mimic joints.

Row order everywhere [dx dy dz δx δy δz]; "axes b" means both row blocks in the axes of frame b.
"""

import zlib

import numpy as np
import pytest

from builders import config_text
from chains import (ARMS, RANDOM_CAMERA, RANDOM_TIP, Agreement, PinChain, arm_xml, describe,
                    load_arm, random_chain)
from manip_dynamics import kinematics as kin
from manip_dynamics.differential import motion_transform, relative_pose
from manip_dynamics.model import Model

PIN_TOL = dict(rtol=0.0, atol=1e-9)
FD_TOL = dict(rtol=0.0, atol=1e-7)
N_CONFIGS = 25

TWO_LINK = "two_link_planar.urdf"


def seed_of(name):
    """Return a seed fixed for ``name`` (str hashes change from run to run)."""
    return zlib.crc32(name.encode())


def random_q(rng, model, count=None):
    """Return random joint positions within the limits (and within ±π), (n,) or (count, n)."""
    lower = np.maximum(model.lower, -np.pi)
    upper = np.minimum(model.upper, np.pi)
    shape = (model.n,) if count is None else (count, model.n)
    return rng.uniform(lower, upper, size=shape)


# --- chains under test -----------------------------------------------------------------

# The real arms, plus the panda's chain to its left finger (a prismatic last joint).
REAL_CHAINS = {name: ARMS[name] for name in ARMS}
REAL_CHAINS["panda_finger"] = (ARMS["panda"][0], "panda_link0", "panda_leftfinger")
# And a chain whose base is not the URDF root (Pinocchio locks joints 1-3 above it).
REAL_CHAINS["panda_mid"] = (ARMS["panda"][0], "panda_link3", "panda_hand")

_CACHE = {}


def real_chain(name):
    """Return (xml, model, PinChain) of a REAL_CHAINS entry, built once."""
    if name not in _CACHE:
        path, base, tip = REAL_CHAINS[name]
        xml = arm_xml("panda") if name.startswith("panda_") else load_arm(name)[0]
        model = Model.from_urdf(xml, base_link=base, tip_link=tip)
        _CACHE[name] = (xml, model, PinChain(xml, model))
    return _CACHE[name]


def synthetic(seed, n_joints=None, **kwargs):
    """Return (xml, model) of a random chain of seed ``seed`` (2 to 7 moving joints)."""
    rng = np.random.default_rng(1000 + seed)
    return random_chain(rng, n_joints or int(rng.integers(2, 8)), **kwargs)


def other_axes(model, frame):
    """Return a frame of the model other than ``frame`` and the base (a middle body)."""
    names = [name for name in model.frames if name not in (frame, model.base_link)]
    return names[len(names) // 2]


# --- numerical references --------------------------------------------------------------


def rotation_log(R):
    """Return the rotation vector θ·u (3,) of a rotation matrix R, for θ < π."""
    cos = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    return vee if angle < 1e-8 else vee * angle / np.sin(angle)


def fd_jacobian(model, q, frame, axes, point=None, h=1e-6):
    """Central differences of forward_kinematics: the (6, n) Jacobian of the point in axes.

    Linear rows: (p(q + h e_j) - p(q - h e_j)) / 2h; angular rows: log(R⁺ R⁻ᵀ) / 2h; both in base
    axes, then rotated into the axes of ``axes`` at q.
    """
    local = np.zeros(3) if point is None else np.asarray(point, dtype=float)
    steps = np.eye(model.n) * h
    plus = kin.forward_kinematics(model, q + steps)[frame]
    minus = kin.forward_kinematics(model, q - steps)[frame]
    J = np.zeros((6, model.n))
    for j in range(model.n):
        J[:3, j] = (plus[j, :3, :3] @ local + plus[j, :3, 3]
                    - minus[j, :3, :3] @ local - minus[j, :3, 3]) / (2 * h)
        J[3:, j] = rotation_log(plus[j, :3, :3] @ minus[j, :3, :3].T) / (2 * h)
    rotation_t = kin.frame_pose(model, q, axes)[:3, :3].T
    return np.vstack([rotation_t @ J[:3], rotation_t @ J[3:]])


def fd_jacobian_dot(model, q, qd, frame, axes, point=None, h=1e-6):
    """Central differences of jacobian along q̇: (J(q + h q̇) - J(q - h q̇)) / 2h."""
    plus = kin.jacobian(model, q + h * qd, frame, axes, point)
    minus = kin.jacobian(model, q - h * qd, frame, axes, point)
    return (plus - minus) / (2 * h)


def skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def pin_jacobian_dot(chain, q, qd, frame, axes, point=None):
    """d/dt of the Jacobian in ``axes`` from Pinocchio: R_bᵀ (J̇ - [ω_b]× J), J and J̇ in base.

    R_b is the pose of frame ``axes`` in base, ω_b its angular velocity in base axes.
    """
    base = chain.model.base_link
    J = chain.jacobian(q, frame, point)
    J_dot = chain.jacobian_dot(q, qd, frame, point)
    if axes == base:
        return J_dot
    omega = chain.twist(q, qd, axes)[3:]
    rotation_t = chain.pose(q, axes)[:3, :3].T
    spun = J_dot - np.vstack([skew(omega) @ J[:3], skew(omega) @ J[3:]])
    return np.vstack([rotation_t @ spun[:3], rotation_t @ spun[3:]])


# --- the notes' two-link planar arm ------------------------------------------------------

# Position ①: tip at x = 2l(√2 - 1) on the x axis: θ2 = -2θ1 (so y = l s1 + l sin(-θ1) = 0) and
# x = 2l cos θ1, so θ1 = acos(√2 - 1). Position ②: θ1 = 45°, θ2 = -90°, tip at x = √2 l.
# Position ③: θ1 = θ2 = 0, tip at x = 2l, the arm stretched out: singular.
THETA1 = np.arccos(np.sqrt(2.0) - 1.0)
POSITION_1 = np.array([THETA1, -2.0 * THETA1])
POSITION_2 = np.array([np.pi / 4, -np.pi / 2])
POSITION_3 = np.zeros(2)


@pytest.fixture(scope="module")
def two_link():
    return Model.from_urdf(config_text(TWO_LINK))


def planar_jacobian(q):
    """The notes' [ẋ ẏ] = [[-l(s1 + s12), -l s12], [l(c1 + c12), l c12]] [θ̇1 θ̇2], l = 1."""
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    return np.array([[-(s1 + s12), -s12], [c1 + c12, c12]])


def test_two_link_tip_positions(two_link):
    for q, x in ((POSITION_1, 2 * (np.sqrt(2) - 1)), (POSITION_2, np.sqrt(2)), (POSITION_3, 2)):
        tip = kin.forward_kinematics(two_link, q).tip
        np.testing.assert_allclose(tip[:3, 3], [x, 0.0, 0.0], atol=1e-12)
        # The tool's x axis points along link 2, at angle θ1 + θ2.
        angle = q[0] + q[1]
        np.testing.assert_allclose(tip[:3, 0], [np.cos(angle), np.sin(angle), 0], atol=1e-12)


def test_two_link_jacobian_is_the_notes_jacobian(two_link):
    rng = np.random.default_rng(3)
    for q in [POSITION_1, POSITION_2, POSITION_3] + list(rng.uniform(-3, 3, (5, 2))):
        J = kin.jacobian(two_link, q, "tool", two_link.base_link)
        np.testing.assert_allclose(J[:2], planar_jacobian(q), atol=1e-12)
        np.testing.assert_allclose(J[2:5], 0.0, atol=1e-12)
        np.testing.assert_allclose(J[5], [1.0, 1.0], atol=1e-12)


# Joint rates from Cartesian rates (ẋ, ẏ) by hand, l = 1.
# ①: c1 = √2 - 1, s1 = √(2√2 - 2), c12 = c1, s12 = -s1, so J = [[0, s1], [2c1, c1]] and
#    θ̇1 = -ẋ / (2 s1) + ẏ / (2 c1), θ̇2 = ẋ / s1.
# ②: J = [[0, 1/√2], [√2, 1/√2]], so θ̇1 = (ẏ - ẋ) / √2, θ̇2 = √2 ẋ.
S1 = np.sqrt(2 * np.sqrt(2) - 2)
C1 = np.sqrt(2) - 1


@pytest.mark.parametrize("q, rates", [
    (POSITION_1, lambda xd, yd: [-xd / (2 * S1) + yd / (2 * C1), xd / S1]),
    (POSITION_2, lambda xd, yd: [(yd - xd) / np.sqrt(2), np.sqrt(2) * xd]),
], ids=["position 1", "position 2"])
def test_two_link_joint_rates_from_cartesian_rates(two_link, q, rates):
    J = kin.jacobian(two_link, q, "tool", two_link.base_link)[:2]
    for xd, yd in ((1.0, 0.0), (0.0, 1.0), (0.3, -0.7)):
        result = kin.joint_rates(J, [xd, yd])
        np.testing.assert_allclose(result.velocities, rates(xd, yd), atol=1e-12)
        assert not result.near_singular
        # |det J| = l² |sin θ2|.
        assert result.manipulability == pytest.approx(abs(np.sin(q[1])), abs=1e-12)
        # The notes' inverse: 1 / (l² s2) [[c12, s12], [-(c1 + c12), -(s1 + s12)]].
        s1, c1 = np.sin(q[0]), np.cos(q[0])
        s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
        inverse = np.array([[c12, s12], [-(c1 + c12), -(s1 + s12)]]) / np.sin(q[1])
        np.testing.assert_allclose(result.velocities, inverse @ [xd, yd], atol=1e-12)


def test_two_link_condition_number_at_position_2(two_link):
    J = kin.jacobian(two_link, POSITION_2, "tool", two_link.base_link)[:2]
    # JᵀJ = [[2, 1], [1, 1]], eigenvalues (3 ± √5) / 2: κ = √((3 + √5) / (3 - √5)) = (3 + √5) / 2.
    assert kin.condition_number(J) == pytest.approx((3 + np.sqrt(5)) / 2, rel=1e-12)
    # All six rows, two joints (n < m): the product of the two singular values is
    # √det(JᵀJ) with JᵀJ = [[3, 2], [2, 2]] (ωz rows add 1 everywhere): √2.
    J6 = kin.jacobian(two_link, POSITION_2, "tool", two_link.base_link)
    assert kin.manipulability(J6) == pytest.approx(np.sqrt(2.0), rel=1e-12)


def test_two_link_stretched_out_is_singular(two_link):
    J = kin.jacobian(two_link, POSITION_3, "tool", two_link.base_link)[:2]
    np.testing.assert_allclose(J, [[0, 0], [2, 1]], atol=1e-15)
    assert kin.manipulability(J) == pytest.approx(0.0, abs=1e-15)
    assert kin.condition_number(J) == np.inf
    # λ = 0, pseudo-inverse: J = u σ vᵀ with u = (0, 1), v = (2, 1)/√5, σ = √5, so
    # q̇ = v uᵀ ẋ / σ = (2, 1) ẏ / 5; an ẋ (not reachable) gives no joint rate.
    result = kin.joint_rates(J, [0.0, 1.0])
    assert result.near_singular
    assert result.manipulability == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(result.velocities, [0.4, 0.2], atol=1e-12)
    np.testing.assert_allclose(kin.joint_rates(J, [1.0, 0.0]).velocities, [0, 0], atol=1e-12)
    # Damped, λ = 0.1: q̇ = v σ / (σ² + λ²) uᵀ ẋ = (2, 1) / 5.01.
    damped = kin.joint_rates(J, [0.0, 1.0], damping=0.1)
    np.testing.assert_allclose(damped.velocities, np.array([2.0, 1.0]) / 5.01, atol=1e-12)
    assert damped.near_singular
    np.testing.assert_allclose(result.singular_values, [np.sqrt(5.0), 0.0], atol=1e-12)


def test_near_singular_flag_follows_the_threshold(two_link):
    # Near ③: θ2 = ε; σ_min / σ_max ≈ ε / 5 for small ε... checked against the SVD here.
    J = kin.jacobian(two_link, np.array([0.0, 1e-2]), "tool", two_link.base_link)[:2]
    sigma = np.linalg.svd(J, compute_uv=False)
    ratio = sigma[-1] / sigma[0]
    assert 1e-4 < ratio < 1e-2
    assert kin.joint_rates(J, [0.0, 1.0], singular_threshold=ratio * 1.01).near_singular
    assert not kin.joint_rates(J, [0.0, 1.0], singular_threshold=ratio * 0.99).near_singular
    assert not kin.joint_rates(J, [0.0, 1.0]).near_singular  # default threshold 1e-3


# --- the notes' T6 Jacobian, column by column ---------------------------------------------


def rpy_matrix(r, p, y):
    """URDF rpy: R = Rz(y) Ry(p) Rx(r), written out independently of the library."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def homogeneous(rotation, position):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rotation, position
    return T


def test_t6_jacobian_columns_by_the_notes_formula():
    """Joints about (or along) z: for T = A_i…A_n (the tool seen from joint i) with columns
    n, o, a, p, the notes' column i is

        revolute:  ᵀ⁶d_i = (-n_x p_y + n_y p_x, -o_x p_y + o_y p_x, -a_x p_y + a_y p_x),
                   ᵀ⁶δ_i = (n_z, o_z, a_z);
        prismatic: ᵀ⁶d_i = (n_z, o_z, a_z), ᵀ⁶δ_i = 0.
    """
    rng = np.random.default_rng(11)
    kinds = ["revolute", "revolute", "prismatic", "revolute", "revolute", "revolute"]
    origins = [(rng.uniform(-0.5, 0.5, 3), rng.uniform(-np.pi, np.pi, 3)) for _ in range(7)]
    parts = ['<link name="l0"/>']
    for k, kind in enumerate(kinds, start=1):
        xyz, rpy = origins[k - 1]
        parts.append(f'<joint name="j{k}" type="{kind}"><parent link="l{k - 1}"/>'
                     f'<child link="l{k}"/><origin xyz="{" ".join(map(str, xyz))}" '
                     f'rpy="{" ".join(map(str, rpy))}"/><axis xyz="0 0 1"/>'
                     f'<limit lower="-2" upper="2" effort="1" velocity="1"/></joint>'
                     f'<link name="l{k}"/>')
    xyz, rpy = origins[6]
    parts.append(f'<joint name="tool_joint" type="fixed"><parent link="l6"/><child link="T6"/>'
                 f'<origin xyz="{" ".join(map(str, xyz))}" rpy="{" ".join(map(str, rpy))}"/>'
                 f'</joint><link name="T6"/>')
    model = Model.from_urdf('<robot name="six">' + "".join(parts) + "</robot>")
    for q in rng.uniform(-2, 2, (5, 6)):
        # A_k = origin_k · (Rot(z, q_k) or Trans(z, q_k)); the tool offset last.
        A = []
        for k, kind in enumerate(kinds):
            xyz, rpy = origins[k]
            motion = (homogeneous(np.eye(3), [0, 0, q[k]]) if kind == "prismatic" else
                      homogeneous(rpy_matrix(0, 0, q[k]), [0, 0, 0]))
            A.append(homogeneous(rpy_matrix(*rpy), xyz) @ motion)
        tool = homogeneous(rpy_matrix(*origins[6][1]), origins[6][0])
        expected = np.zeros((6, 6))
        for i, kind in enumerate(kinds):
            T = tool
            for k in range(5, i, -1):
                T = A[k] @ T  # joint i's axis is z of body i: T = A_(i+1)…A_6 · tool
            n, o, a, p = T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3]
            if kind == "revolute":
                expected[:3, i] = [-n[0] * p[1] + n[1] * p[0], -o[0] * p[1] + o[1] * p[0],
                                   -a[0] * p[1] + a[1] * p[0]]
                expected[3:, i] = [n[2], o[2], a[2]]
            else:
                expected[:3, i] = [n[2], o[2], a[2]]
        np.testing.assert_allclose(kin.jacobian_tool(model, q, "T6"), expected, atol=1e-12)
        np.testing.assert_allclose(kin.jacobian(model, q, "T6", "T6"), expected, atol=1e-12)
        # And T6 itself: A1…A6 · tool.
        T6 = np.linalg.multi_dot(A + [tool])
        np.testing.assert_allclose(kin.forward_kinematics(model, q).tip, T6, atol=1e-12)


def test_camera_on_link_5_moves_with_t6_by_the_motion_transform():
    """The notes' camera example on a chain: CAM fixed to link 5, A6 with p_z = 8 at q6 = 0.

    With joint 6 still, camera and T6 are one rigid body: a motion seen from the camera, D_cam,
    is seen from T6 as M(CAM⁻¹ A6) D_cam. So the T6 Jacobian (own axes) equals M(T) times the
    camera's Jacobian (own axes) in the columns of joints 1-5, with T = relative_pose(CAM, T6).
    """
    rng = np.random.default_rng(12)
    parts = ['<link name="l0"/>']
    for k in range(1, 7):
        origin = ('<origin xyz="0 0 8" rpy="0 0 1.5707963267948966"/>' if k == 6 else
                  f'<origin xyz="{" ".join(map(str, rng.uniform(-1, 1, 3)))}" '
                  f'rpy="{" ".join(map(str, rng.uniform(-3, 3, 3)))}"/>')
        parts.append(f'<joint name="j{k}" type="revolute"><parent link="l{k - 1}"/>'
                     f'<child link="l{k}"/>{origin}<axis xyz="0 0 1"/>'
                     f'<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>'
                     f'<link name="l{k}"/>')
    parts.append('<joint name="cam" type="fixed"><parent link="l5"/><child link="camera"/>'
                 '<origin xyz="5 0 10" rpy="0 1.5707963267948966 3.141592653589793"/></joint>'
                 '<link name="camera"/>')
    model = Model.from_urdf('<robot name="cam">' + "".join(parts) + "</robot>", tip_link="l6")
    for q in rng.uniform(-3, 3, (4, 6)):
        q[5] = 0.0
        poses = kin.forward_kinematics(model, q)
        T = relative_pose(poses["camera"], poses["l6"])
        np.testing.assert_allclose(poses.relative("camera", "l6"), T, rtol=0, atol=1e-15)
        # The notes' T = CAM⁻¹·A6 (p = (2, 0, 5)), whatever joints 1-5 do.
        expected_T = np.array([[0, 0, -1, 2], [-1, 0, 0, 0], [0, 1, 0, 5], [0, 0, 0, 1.0]])
        np.testing.assert_allclose(T, expected_T, atol=1e-12)
        J_cam = kin.jacobian(model, q, "camera", "camera")
        J_t6 = kin.jacobian(model, q, "l6", "l6")
        np.testing.assert_allclose(J_t6[:, :5], motion_transform(T) @ J_cam[:, :5], atol=1e-12)
        # The notes' numbers: a camera motion that joints 1-5 can make is seen from T6 as
        # (-1.2, 0, 1, 0, 0.1, 0) when it is (-1, 1, 0, 0, 0, 0.1) from the camera.
        np.testing.assert_allclose(motion_transform(T) @ [-1, 1, 0, 0, 0, 0.1],
                                   [-1.2, 0, 1, 0, 0.1, 0], atol=1e-12)


# --- Pinocchio on real arms ---------------------------------------------------------------
#
# Each comparison is parametrized per quantity: an Agreement (chains.py) records every
# configuration that differs and fails once naming robot, quantity and configurations.

REAL = sorted(REAL_CHAINS)


def at(k, q, *where):
    """Return the text of a configuration for a failure message: index, q, frame, axes ..."""
    return ", ".join([f"config {k}", f"q = {describe(q)}"] + [str(w) for w in where])


FK_QUANTITIES = ["frame_pose", "tip_pose", "tip_seen_from_frame", "frame_seen_from_tip"]


@pytest.mark.parametrize("quantity", FK_QUANTITIES)
@pytest.mark.parametrize("name", REAL)
def test_forward_kinematics_of_every_frame_vs_pinocchio(name, quantity):
    _, model, chain = real_chain(name)
    rng = np.random.default_rng(seed_of(name))
    qs = random_q(rng, model, N_CONFIGS)
    poses = kin.forward_kinematics(model, qs)
    # bodies: body 0 is the base itself.
    np.testing.assert_allclose(poses.bodies[:, 0], np.broadcast_to(np.eye(4), (N_CONFIGS, 4, 4)),
                               atol=0)
    check = Agreement(name, quantity, **PIN_TOL)
    tip = model.tip_link
    for k, q in enumerate(qs):
        for frame in model.frames:
            check.check("frame_pose", at(k, q, frame), lambda: (
                poses[frame][k], chain.pose(q, frame)))
            # every frame seen from the tip and the tip from every frame
            check.check("frame_seen_from_tip", at(k, q, frame), lambda: (
                poses.relative(tip, frame)[k],
                np.linalg.inv(chain.pose(q, tip)) @ chain.pose(q, frame)))
            check.check("tip_seen_from_frame", at(k, q, frame), lambda: (
                poses.relative(frame, tip)[k],
                np.linalg.inv(chain.pose(q, frame)) @ chain.pose(q, tip)))
        check.check("tip_pose", at(k, q), lambda: (poses.tip[k], chain.pose(q, tip)))
    check.verdict()


JACOBIAN_QUANTITIES = ["jacobian_base_axes", "jacobian_own_axes", "jacobian_other_axes",
                       "twist", "tip_jacobian_in_every_axes"]


@pytest.mark.parametrize("quantity", JACOBIAN_QUANTITIES)
@pytest.mark.parametrize("name", REAL)
def test_jacobians_vs_pinocchio(name, quantity):
    """Every frame: base axes, own axes (LOCAL), the axes of another frame, J·q̇ = twist."""
    _, model, chain = real_chain(name)
    rng = np.random.default_rng(1 + seed_of(name))
    base = model.base_link
    check = Agreement(name, quantity, **PIN_TOL)
    for k, q in enumerate(random_q(rng, model, N_CONFIGS)):
        qd = rng.normal(size=model.n)
        poses = kin.forward_kinematics(model, q)
        for frame in model.frames:
            check.check("jacobian_base_axes", at(k, q, frame), lambda: (
                kin.jacobian(model, q, frame, base), chain.jacobian(q, frame)))
            check.check("jacobian_base_axes", at(k, q, frame, "jacobian_base"), lambda: (
                kin.jacobian_base(model, q, frame), chain.jacobian(q, frame)))
            check.check("jacobian_own_axes", at(k, q, frame), lambda: (
                kin.jacobian(model, q, frame, frame), chain.jacobian_local(q, frame)))
            check.check("jacobian_own_axes", at(k, q, frame, "jacobian_tool"), lambda: (
                kin.jacobian_tool(model, q, frame, poses=poses), chain.jacobian_local(q, frame)))
            axes = other_axes(model, frame)
            check.check("jacobian_other_axes", at(k, q, f"{frame} in {axes}"), lambda: (
                kin.jacobian(model, q, frame, axes), chain.jacobian(q, frame, axes=axes)))
            for where in (base, frame, axes):
                check.check("twist", at(k, q, f"{frame} in {where}"), lambda: (
                    kin.twist(model, q, qd, frame, where),
                    chain.twist(q, qd, frame, axes=where)))
        # The tip in the axes of every frame, frames fixed to the base included.
        for axes in model.frames:
            check.check("tip_jacobian_in_every_axes", at(k, q, f"tip in {axes}"), lambda: (
                kin.jacobian(model, q, model.tip_link, axes),
                chain.jacobian(q, model.tip_link, axes=axes)))
    check.verdict()


TIP_STATE_QUANTITIES = ["twist_base", "twist_tool", "pose", "jacobian_base", "jacobian_tool",
                        "manipulability", "condition_number", "batch_equals_one_state"]


@pytest.mark.parametrize("quantity", TIP_STATE_QUANTITIES)
@pytest.mark.parametrize("name", REAL)
def test_tip_state_vs_pinocchio(name, quantity):
    """tip_state: the tip pose and both tip Jacobians of one call, one state and a batch."""
    _, model, chain = real_chain(name)
    rng = np.random.default_rng(7 + seed_of(name))
    qs = random_q(rng, model, N_CONFIGS)
    qds = rng.normal(size=qs.shape)
    batch = kin.tip_state(model, qs, qds)
    assert batch.jacobian_base.shape == (N_CONFIGS, 6, model.n)
    assert kin.tip_state(model, qs).twist_base is None
    tip = model.tip_link
    check = Agreement(name, quantity, **PIN_TOL)
    for k, (q, qd) in enumerate(zip(qs, qds)):
        one = kin.tip_state(model, q, qd)
        np.testing.assert_array_equal(one.poses.bodies, kin.forward_kinematics(model, q).bodies)
        check.check("twist_base", at(k, q), lambda: (one.twist_base, chain.twist(q, qd, tip)))
        check.check("twist_tool", at(k, q), lambda: (one.twist_tool,
                                                     chain.twist(q, qd, tip, axes=tip)))
        check.check("pose", at(k, q), lambda: (one.pose, chain.pose(q, tip)))
        check.check("jacobian_base", at(k, q), lambda: (one.jacobian_base,
                                                        chain.jacobian(q, tip)))
        check.check("jacobian_tool", at(k, q), lambda: (one.jacobian_tool,
                                                        chain.jacobian_local(q, tip)))
        sigma = np.linalg.svd(chain.jacobian(q, tip), compute_uv=False)
        check.check("manipulability", at(k, q), lambda: (one.manipulability, np.prod(sigma)),
                    rtol=1e-9, atol=1e-12)
        check.check("condition_number", at(k, q), lambda: (
            one.condition_number, sigma[0] / sigma[-1]), rtol=1e-9, atol=0.0)
        for field, got, want in zip(one._fields[:7], batch[:7], one[:7]):
            check.check("batch_equals_one_state", at(k, q, field), lambda: (got[k], want),
                        rtol=0, atol=1e-14)
    check.verdict()


POINT_QUANTITIES = ["jacobian_base_axes", "jacobian_own_axes", "jacobian_other_axes",
                    "twist_base_axes", "twist_own_axes", "frame_state"]


@pytest.mark.parametrize("quantity", POINT_QUANTITIES)
@pytest.mark.parametrize("name", REAL)
def test_jacobians_with_a_reference_point_vs_pinocchio(name, quantity):
    """A point given in the frame: Pinocchio's Jacobian of a frame moved to that point."""
    _, model, chain = real_chain(name)
    rng = np.random.default_rng(2 + seed_of(name))
    base, tip = model.base_link, model.tip_link
    frames = [tip, other_axes(model, tip)]
    points = {frame: rng.uniform(-0.3, 0.3, 3) for frame in frames}
    check = Agreement(name, quantity, **PIN_TOL)
    for k, q in enumerate(random_q(rng, model, N_CONFIGS)):
        qd = rng.normal(size=model.n)
        for frame in frames:
            point = points[frame]
            axes = other_axes(model, frame)
            where = at(k, q, frame, f"point {describe(point)}")
            check.check("jacobian_base_axes", where, lambda: (
                kin.jacobian(model, q, frame, base, point), chain.jacobian(q, frame, point)))
            check.check("jacobian_own_axes", where, lambda: (
                kin.jacobian(model, q, frame, frame, point),
                chain.jacobian_local(q, frame, point)))
            check.check("jacobian_other_axes", where + f", in {axes}", lambda: (
                kin.jacobian(model, q, frame, axes, point),
                chain.jacobian(q, frame, point, axes=axes)))
            check.check("twist_base_axes", where, lambda: (
                kin.twist(model, q, qd, frame, base, point), chain.twist(q, qd, frame, point)))
            check.check("twist_own_axes", where, lambda: (
                kin.twist(model, q, qd, frame, frame, point),
                chain.twist(q, qd, frame, point, axes=frame)))
            # frame_state: all of it from one call.
            state = kin.frame_state(model, q, frame, axes, point, qd)
            for field, reference in (
                    ("pose", lambda: chain.pose(q, frame)),
                    ("jacobian_base", lambda: chain.jacobian(q, frame, point)),
                    ("jacobian_axes", lambda: chain.jacobian(q, frame, point, axes=axes)),
                    ("twist_base", lambda: chain.twist(q, qd, frame, point)),
                    ("twist_axes", lambda: chain.twist(q, qd, frame, point, axes=axes))):
                check.check("frame_state", where + f", {field} in {axes}", lambda: (
                    getattr(state, field), reference()))
            check.check("frame_state", where + ", manipulability", lambda: (
                state.manipulability, kin.manipulability(chain.jacobian(q, frame, point))),
                rtol=1e-9, atol=1e-12)
    check.verdict()


DERIVATIVE_QUANTITIES = ["jacobian_derivative", "bias", "acceleration"]


@pytest.mark.parametrize("quantity", DERIVATIVE_QUANTITIES)
@pytest.mark.parametrize("name", REAL)
def test_jacobian_derivative_and_bias_vs_pinocchio(name, quantity):
    """J̇ against getFrameJacobianTimeVariation (LOCAL_WORLD_ALIGNED: the derivative of the
    classical, world-aligned Jacobian), J̇ q̇ against the classical acceleration at q̈ = 0, and
    J q̈ + J̇ q̇ against it at q̈ ≠ 0; in base, own and other axes, with and without a point.
    """
    _, model, chain = real_chain(name)
    rng = np.random.default_rng(3 + seed_of(name))
    base, tip = model.base_link, model.tip_link
    frames = [tip, other_axes(model, tip)]
    check = Agreement(name, quantity, **PIN_TOL)
    for k, q in enumerate(random_q(rng, model, N_CONFIGS)):
        qd, qdd = rng.normal(size=model.n), rng.normal(size=model.n)
        for frame in frames:
            for point in (None, rng.uniform(-0.3, 0.3, 3)):
                where = at(k, q, frame, f"point {point}")
                for axes in (base, frame, other_axes(model, frame)):
                    check.check("jacobian_derivative", where + f", in {axes}", lambda: (
                        kin.jacobian_derivative(model, q, qd, frame, axes, point),
                        pin_jacobian_dot(chain, q, qd, frame, axes, point)))
                bias = kin.jacobian_bias(model, q, qd, frame, base, point)
                check.check("bias", where, lambda: (
                    bias, chain.classical_acceleration(q, qd, frame, point)))
                check.check("acceleration", where, lambda: (
                    kin.jacobian(model, q, frame, base, point) @ qdd + bias,
                    chain.classical_acceleration(q, qd, frame, point, qdd)))
    check.verdict()


# --- Pinocchio on random chains (prismatic, continuous, fixed, mimic) ---------------------

RANDOM_QUANTITIES = ["frame_pose", "jacobian_base_axes", "jacobian_own_axes_at_a_point",
                     "jacobian_derivative", "bias", "tip_state"]


@pytest.mark.parametrize("quantity", RANDOM_QUANTITIES)
@pytest.mark.parametrize("seed", range(20))
def test_random_chains_vs_pinocchio(seed, quantity):
    xml, model = synthetic(seed)
    chain = PinChain(xml, model)
    rng = np.random.default_rng(seed)
    base = model.base_link
    point = rng.uniform(-0.5, 0.5, 3)
    check = Agreement(f"random chain {seed}", quantity, **PIN_TOL)
    for k, q in enumerate(random_q(rng, model, 4)):
        qd = rng.normal(size=model.n)
        for frame in model.frames:
            check.check("frame_pose", at(k, q, frame), lambda: (
                kin.frame_pose(model, q, frame), chain.pose(q, frame)))
            check.check("jacobian_base_axes", at(k, q, frame), lambda: (
                kin.jacobian(model, q, frame, base), chain.jacobian(q, frame)))
            check.check("jacobian_own_axes_at_a_point", at(k, q, frame), lambda: (
                kin.jacobian(model, q, frame, frame, point),
                chain.jacobian_local(q, frame, point)))
            check.check("jacobian_derivative", at(k, q, frame), lambda: (
                kin.jacobian_derivative(model, q, qd, frame, base, point),
                chain.jacobian_dot(q, qd, frame, point)))
            check.check("bias", at(k, q, frame), lambda: (
                kin.jacobian_bias(model, q, qd, frame, base),
                chain.classical_acceleration(q, qd, frame)))
        tip = kin.tip_state(model, q, qd)  # prismatic, fixed and mimic joints
        for field, reference in (
                ("twist", lambda: chain.twist(q, qd, model.tip_link, axes=model.tip_link)),
                ("pose", lambda: chain.pose(q, model.tip_link)),
                ("jacobian_base", lambda: chain.jacobian(q, model.tip_link)),
                ("jacobian", lambda: chain.jacobian_local(q, model.tip_link))):
            check.check("tip_state", at(k, q, field), lambda: (getattr(tip, field),
                                                               reference()))
    check.verdict()


def test_agreement_names_robot_quantity_and_every_failing_configuration():
    """The comparisons above can fail, and say where: every differing configuration, once."""
    check = Agreement("arm", "jacobian", atol=1e-9)
    for k in range(3):
        check.check("jacobian", f"config {k}", lambda: (np.full(2, float(k)), np.zeros(2)))
        check.check("pose", f"config {k}", lambda: 1 / 0)  # another quantity: not computed
    with pytest.raises(AssertionError) as raised:
        check.verdict()
    message = str(raised.value)
    assert message.startswith("arm jacobian: 2 of 3 comparisons differ:")
    assert "config 1: " in message and "config 2: " in message and "config 0" not in message
    with pytest.raises(AssertionError, match="arm typo: nothing was compared"):
        Agreement("arm", "typo").verdict()


HANDMADE = """<robot name="r"><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
<link name="e"/><link name="cam"/><link name="lens"/>
<joint name="m" type="revolute"><parent link="a"/><child link="b"/>
  <origin xyz="0.1 0.2 0.3" rpy="0.3 0.2 0.1"/><axis xyz="1 2 3"/>
  <limit lower="-3" upper="3" effort="1" velocity="1"/>
  <mimic joint="j" multiplier="-1.5" offset="0.2"/></joint>
<joint name="f" type="fixed"><parent link="b"/><child link="c"/>
  <origin xyz="0.3 0 0" rpy="1 0 0"/></joint>
<joint name="fc" type="fixed"><parent link="c"/><child link="cam"/>
  <origin xyz="0 0.3 0" rpy="0 1 0"/></joint>
<joint name="fl" type="fixed"><parent link="cam"/><child link="lens"/>
  <origin xyz="0 0 0.3" rpy="0 0 1"/></joint>
<joint name="j" type="prismatic"><parent link="c"/><child link="d"/>
  <origin xyz="0 0 0.4" rpy="0 0.5 0"/><axis xyz="0 1 1"/>
  <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
<joint name="k" type="continuous"><parent link="d"/><child link="e"/>
  <origin xyz="0 0.2 0.4" rpy="0 0.5 0"/><axis xyz="0 1 0"/></joint>
</robot>"""


@pytest.mark.parametrize("quantity", ["frame_pose", "jacobian", "jacobian_derivative", "bias"])
def test_mimic_before_its_master_and_frames_off_a_fixed_link_vs_pinocchio(quantity):
    """Joint m mimics the later prismatic j; cam and lens hang off c, a fixed link of the path."""
    model = Model.from_urdf(HANDMADE, "a", "e")
    assert model.joint_names == ("j", "k") and model.moving_names == ("m", "j", "k")
    chain = PinChain(HANDMADE, model)
    rng = np.random.default_rng(13)
    check = Agreement("handmade mimic chain", quantity, **PIN_TOL)
    for k, q in enumerate(rng.uniform(-2, 2, (5, 2))):
        qd = rng.normal(size=2)
        for frame in model.frames:
            check.check("frame_pose", at(k, q, frame), lambda: (
                kin.frame_pose(model, q, frame), chain.pose(q, frame)))
            for axes in ("a", frame, "lens"):
                check.check("jacobian", at(k, q, f"{frame} in {axes}"), lambda: (
                    kin.jacobian(model, q, frame, axes), chain.jacobian(q, frame, axes=axes)))
                check.check("jacobian_derivative", at(k, q, f"{frame} in {axes}"), lambda: (
                    kin.jacobian_derivative(model, q, qd, frame, axes),
                    pin_jacobian_dot(chain, q, qd, frame, axes)))
            check.check("bias", at(k, q, frame), lambda: (
                kin.jacobian_bias(model, q, qd, frame, "a"),
                chain.classical_acceleration(q, qd, frame)))
    check.verdict()


def test_random_chains_cover_every_joint_kind():
    """The synthetic chains used above really mix prismatic, continuous, fixed and mimic."""
    kinds = set()
    for seed in range(20):
        xml, model = synthetic(seed)
        kinds.update(f'type="{t}"' for t in ("prismatic", "continuous", "fixed")
                     if f'type="{t}"' in xml)
        if model.n < model.n_moving:
            kinds.add("mimic")
        if not np.allclose(model.multiplier, 1.0):
            kinds.add("multiplier")
    assert kinds == {'type="prismatic"', 'type="continuous"', 'type="fixed"', "mimic",
                     "multiplier"}


# --- finite differences ------------------------------------------------------------------


def fd_cases(model, frame):
    """(axes, point) pairs: base, own and another frame's axes, with and without a point."""
    rng = np.random.default_rng(len(frame))
    point = rng.uniform(-0.5, 0.5, 3)
    axes = other_axes(model, frame)
    return [(model.base_link, None), (frame, None), (axes, None),
            (model.base_link, point), (frame, point), (axes, point)]


def check_against_finite_differences(model, q, qd, frames):
    for frame in frames:
        for axes, point in fd_cases(model, frame):
            what = f"{frame} in {axes}, point {point}"
            np.testing.assert_allclose(kin.jacobian(model, q, frame, axes, point),
                                       fd_jacobian(model, q, frame, axes, point), **FD_TOL,
                                       err_msg="J of " + what)
            np.testing.assert_allclose(kin.jacobian_derivative(model, q, qd, frame, axes, point),
                                       fd_jacobian_dot(model, q, qd, frame, axes, point),
                                       **FD_TOL, err_msg="J̇ of " + what)


@pytest.mark.parametrize("name", REAL)
def test_real_arms_against_finite_differences(name):
    _, model, _ = real_chain(name)
    rng = np.random.default_rng(4 + seed_of(name))
    for q in random_q(rng, model, 3):
        check_against_finite_differences(model, q, rng.normal(size=model.n),
                                         [model.tip_link, other_axes(model, model.tip_link)])


@pytest.mark.parametrize("seed", range(40))
def test_random_chains_against_finite_differences(seed):
    _, model = synthetic(seed, prismatic=True, fixed=True, mimic=True, inertia=False)
    rng = np.random.default_rng(seed)
    for q in random_q(rng, model, 2):
        check_against_finite_differences(model, q, rng.normal(size=model.n),
                                         [RANDOM_TIP, RANDOM_CAMERA])


@pytest.mark.parametrize("options", [dict(prismatic=False), dict(fixed=False),
                                     dict(mimic=False), dict(prismatic=False, mimic=False)],
                         ids=str)
def test_random_chains_without_some_joint_kinds_against_finite_differences(options):
    for seed in range(4):
        _, model = synthetic(100 + seed, **options)
        rng = np.random.default_rng(seed)
        q = random_q(rng, model)
        frames = [RANDOM_TIP] + ([RANDOM_CAMERA] if RANDOM_CAMERA in model.frames else [])
        check_against_finite_differences(model, q, rng.normal(size=model.n), frames)


def test_finite_difference_reference_can_tell_a_wrong_jacobian():
    """The FD reference is sharp enough: a Jacobian off by 1e-6 in one entry fails it."""
    _, model, _ = real_chain("ur5")
    q = random_q(np.random.default_rng(0), model)
    J = kin.jacobian(model, q, model.tip_link, model.base_link)
    J[4, 2] += 1e-6
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(J, fd_jacobian(model, q, model.tip_link, model.base_link),
                                   **FD_TOL)


# --- batches -----------------------------------------------------------------------------


def every_result(model, q, qd, axes, point):
    """Return {name: value} of every function of the module at q, q̇ (single or batch)."""
    tip, base = model.tip_link, model.base_link
    poses = kin.forward_kinematics(model, q)
    J = kin.jacobian(model, q, tip, base)
    return {
        "fk": poses.bodies,
        "frames": np.stack([poses[f] for f in model.frames], axis=-3),
        "J base": kin.jacobian(model, q, tip, base, point),
        "J tool": kin.jacobian(model, q, tip, tip, point),
        "J axes": kin.jacobian(model, q, tip, axes, point),
        "J base fn": kin.jacobian_base(model, q, tip, point),
        "J tool fn": kin.jacobian_tool(model, q, tip, point),
        "twist": kin.twist(model, q, qd, tip, axes, point),
        "J dot": kin.jacobian_derivative(model, q, qd, tip, axes, point),
        "J dot base": kin.jacobian_derivative(model, q, qd, tip, base, point),
        "bias": kin.jacobian_bias(model, q, qd, tip, tip, point),
        "manipulability": kin.manipulability(J),
        "condition": kin.condition_number(J),
    }


@pytest.mark.parametrize("name", ["panda", "so100"])
def test_batches_equal_the_rows(name):
    _, model, _ = real_chain(name)
    rng = np.random.default_rng(6)
    qs, qds = random_q(rng, model, 6), rng.normal(size=(6, model.n))
    axes = other_axes(model, model.tip_link)
    point = np.array([0.01, -0.02, 0.1])
    batch = every_result(model, qs, qds, axes, point)
    assert batch["fk"].shape == (6, model.n_moving + 1, 4, 4)
    for k in range(6):
        for key, value in every_result(model, qs[k], qds[k], axes, point).items():
            assert batch[key][k].shape == np.shape(value), key
            np.testing.assert_allclose(batch[key][k], value, rtol=1e-13, atol=1e-13,
                                       err_msg=key)


def test_precomputed_poses_give_the_same_results():
    _, model, _ = real_chain("xarm7")
    rng = np.random.default_rng(8)
    q, qd = random_q(rng, model), rng.normal(size=model.n)
    poses = kin.forward_kinematics(model, q)
    tip, axes = model.tip_link, "link3"
    np.testing.assert_array_equal(kin.jacobian(model, q, tip, axes, poses=poses),
                                  kin.jacobian(model, q, tip, axes))
    np.testing.assert_array_equal(kin.jacobian_derivative(model, q, qd, tip, axes, poses=poses),
                                  kin.jacobian_derivative(model, q, qd, tip, axes))
    np.testing.assert_array_equal(kin.twist(model, q, qd, tip, tip, poses=poses),
                                  kin.twist(model, q, qd, tip, tip))
    assert set(poses.as_dict()) == set(model.frames)
    np.testing.assert_array_equal(poses.as_dict()[tip], poses.tip)


# --- manipulability, condition number, joint rates -----------------------------------------


def test_manipulability_and_condition_number_on_a_redundant_arm():
    _, model, _ = real_chain("panda")
    rng = np.random.default_rng(9)
    for q in random_q(rng, model, 5):
        J = kin.jacobian(model, q, model.tip_link, model.base_link)
        assert kin.manipulability(J) == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)),
                                                      rel=1e-9)
        translational = J[:3]
        assert kin.manipulability(translational) == pytest.approx(
            np.sqrt(np.linalg.det(translational @ translational.T)), rel=1e-9)
        assert kin.condition_number(J) == pytest.approx(np.linalg.cond(J), rel=1e-9)
        # Manipulability does not depend on the axes (a rotation of the rows).
        J_tool = kin.jacobian(model, q, model.tip_link, model.tip_link)
        assert kin.manipulability(J_tool[3:]) == pytest.approx(kin.manipulability(J[3:]),
                                                               rel=1e-9)


@pytest.mark.parametrize("shape", [(6, 7), (6, 6), (6, 2), (2, 6), (3, 7), (6, 30), (1, 1)])
def test_singular_values_against_lapack(shape):
    """The kernels' one-sided Jacobi against numpy's LAPACK SVD: full rank, rank deficient,
    badly scaled and zero matrices."""
    from manip_dynamics import kernels

    rng = np.random.default_rng(sum(shape))
    cases = [rng.normal(size=shape) for _ in range(10)]
    deficient = rng.normal(size=shape)
    deficient[..., -1] = 2.0 * deficient[..., 0]
    scaled = rng.normal(size=shape) * np.logspace(-6, 6, shape[1])
    cases += [deficient, scaled, 1e-8 * cases[0], 1e8 * cases[1], np.zeros(shape)]
    for J in cases:
        sigma = np.empty(min(shape))
        kernels.singular_values(J, sigma)
        expected = np.linalg.svd(J, compute_uv=False)
        np.testing.assert_allclose(sigma, expected, rtol=1e-12,
                                   atol=1e-14 * max(expected[0], 1e-300))


def test_joint_rates_on_square_and_redundant_arms():
    rng = np.random.default_rng(10)
    _, ur5, _ = real_chain("ur5")
    q = random_q(rng, ur5)
    J = kin.jacobian(ur5, q, ur5.tip_link, ur5.base_link)
    xdot = rng.normal(size=6)
    result = kin.joint_rates(J, xdot)
    np.testing.assert_allclose(result.velocities, np.linalg.solve(J, xdot), atol=1e-9)
    assert result.manipulability == pytest.approx(abs(np.linalg.det(J)), rel=1e-9)
    np.testing.assert_allclose(result.singular_values, np.linalg.svd(J, compute_uv=False),
                               rtol=1e-12)

    _, panda, _ = real_chain("panda")
    q = random_q(rng, panda)
    J = kin.jacobian(panda, q, panda.tip_link, panda.base_link)
    # λ = 0: the minimum-norm exact solution (Moore-Penrose).
    result = kin.joint_rates(J, xdot)
    np.testing.assert_allclose(result.velocities, np.linalg.pinv(J) @ xdot, atol=1e-9)
    np.testing.assert_allclose(J @ result.velocities, xdot, atol=1e-9)
    # λ > 0: q̇ = Jᵀ (J Jᵀ + λ² I)⁻¹ ẋ, smaller than the exact solution.
    damped = kin.joint_rates(J, xdot, damping=0.2)
    expected = J.T @ np.linalg.solve(J @ J.T + 0.04 * np.eye(6), xdot)
    np.testing.assert_allclose(damped.velocities, expected, atol=1e-12)
    assert np.linalg.norm(damped.velocities) < np.linalg.norm(result.velocities)


def test_plain_lists_are_accepted():
    model = Model.from_urdf(config_text(TWO_LINK))
    J = kin.jacobian(model, [0.5, -1.0], "tool", "base_link")
    np.testing.assert_allclose(J[:2], planar_jacobian([0.5, -1.0]), atol=1e-12)
    np.testing.assert_allclose(kin.twist(model, [0.5, -1.0], [1, 2], "tool", "base_link"),
                               J @ [1, 2], atol=1e-12)
    assert kin.joint_rates(J[:2].tolist(), [0.1, 0.2]).velocities.shape == (2,)


def test_chain_without_moving_joints():
    """tip fixed to base (panda_link8 -> panda_hand_tcp): no variables, constant pose.

    link8 -> hand: rpy (0, 0, -π/4); hand -> tcp: 0.1034 along z.
    """
    model = Model.from_urdf(arm_xml("panda"), "panda_link8", "panda_hand_tcp")
    assert model.n == 0 and model.n_moving == 0
    c = np.sqrt(0.5)
    tcp = np.array([[c, c, 0, 0], [-c, c, 0, 0], [0, 0, 1, 0.1034], [0, 0, 0, 1]])
    np.testing.assert_allclose(kin.forward_kinematics(model, []).tip, tcp, atol=1e-12)
    assert kin.forward_kinematics(model, np.zeros((3, 0))).tip.shape == (3, 4, 4)
    assert kin.jacobian(model, [], "panda_hand_tcp", "panda_hand").shape == (6, 0)
    assert kin.jacobian_derivative(model, [], [], "panda_hand_tcp", "panda_link8").shape == (6, 0)


def test_condition_number_of_a_jacobian_without_columns():
    assert kin.condition_number(np.zeros((6, 0))) == np.inf


def test_condition_number_of_a_zero_jacobian_is_inf_without_warnings():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert kin.condition_number(np.zeros((2, 2))) == np.inf


# --- bad input ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ur5():
    return real_chain("ur5")[1]


@pytest.mark.parametrize("q, pattern", [
    (np.zeros(5), r"q: expected shape \(6,\) or \(N, 6\), got shape \(5,\)"),
    (np.zeros((2, 7)), r"q: expected shape \(6,\) or \(N, 6\), got shape \(2, 7\)"),
    (np.zeros((2, 2, 6)), r"q: expected shape \(6,\) or \(N, 6\), got shape \(2, 2, 6\)"),
    (0.0, r"q: expected shape \(6,\) or \(N, 6\), got scalar"),
    ([0, 0, np.nan, 0, 0, 0], r"q: expected finite values, got .*nan.* at index \(2,\)"),
    ([[0] * 6, [0, 0, 0, 0, np.inf, 0]],
     r"q: expected finite values, got .*inf.* at index \(1, 4\)"),
    (["a"] * 6, r"q: expected an array of numbers"),
    (None, r"q: expected"),
], ids=["short", "long batch", "3-d", "scalar", "nan", "inf in batch", "text", "none"])
def test_bad_joint_positions(ur5, q, pattern):
    tip, base = ur5.tip_link, ur5.base_link
    calls = [
        lambda: kin.forward_kinematics(ur5, q),
        lambda: kin.frame_pose(ur5, q, tip),
        lambda: kin.jacobian(ur5, q, tip, base),
        lambda: kin.jacobian_tool(ur5, q, tip),
        lambda: kin.tip_state(ur5, q),
        lambda: kin.twist(ur5, q, np.zeros(6), tip, base),
        lambda: kin.jacobian_derivative(ur5, q, np.zeros(6), tip, base),
        lambda: kin.jacobian_bias(ur5, q, np.zeros(6), tip, base),
    ]
    for call in calls:
        with pytest.raises(ValueError, match=pattern):
            call()


def test_non_finite_message_shows_the_plain_value(ur5):
    with pytest.raises(ValueError, match=r"q: expected finite values, got nan at index"):
        kin.forward_kinematics(ur5, [0, 0, np.nan, 0, 0, 0])


@pytest.mark.parametrize("qd, pattern", [
    (np.zeros(7), r"qd: expected shape \(6,\) or \(N, 6\), got shape \(7,\)"),
    ([0, 0, 0, np.nan, 0, 0], r"qd: expected finite values"),
    (np.zeros((3, 6)), r"qd: expected shape \(6,\) like q, got \(3, 6\)"),
], ids=["short", "nan", "batch of another size"])
def test_bad_joint_velocities(ur5, qd, pattern):
    q = np.zeros(6)
    for call in (kin.twist, kin.jacobian_derivative, kin.jacobian_bias):
        with pytest.raises(ValueError, match=pattern):
            call(ur5, q, qd, ur5.tip_link, ur5.base_link)
    with pytest.raises(ValueError, match=pattern):
        kin.tip_state(ur5, q, qd)


def test_unknown_frames(ur5):
    q = np.zeros(6)
    known = r"known frames: \['base', 'base_link', 'ee_link'"
    with pytest.raises(ValueError, match=r"frame: expected a frame of the chain base_link -> "
                                         r"tool0 .*got 'flange'; " + known):
        kin.jacobian(ur5, q, "flange", "base_link")
    with pytest.raises(ValueError, match=r"axes: expected a frame .*got 'world'; " + known):
        kin.jacobian(ur5, q, "tool0", "world")  # the URDF root, above base_link
    with pytest.raises(ValueError, match=r"axes: expected a frame .*got 'nope'"):
        kin.jacobian_derivative(ur5, q, q, "tool0", "nope")
    with pytest.raises(ValueError, match=r"frame: expected a frame .*got 'nope'"):
        kin.forward_kinematics(ur5, q)["nope"]
    with pytest.raises(ValueError, match=r"frame: expected a frame .*got 'nope'"):
        kin.twist(ur5, q, q, "nope", "tool0")
    with pytest.raises(ValueError, match=r"frame: expected a frame .*got None"):
        kin.jacobian_tool(ur5, q, None)


def test_bad_reference_point_and_poses(ur5):
    q = np.zeros(6)
    with pytest.raises(ValueError, match=r"point: expected shape \(3,\), got shape \(2,\)"):
        kin.jacobian(ur5, q, "tool0", "base_link", point=[0.1, 0.2])
    with pytest.raises(ValueError, match=r"point: expected finite values"):
        kin.jacobian(ur5, q, "tool0", "tool0", point=[0.1, np.nan, 0.0])
    other = real_chain("ur10")[1]
    with pytest.raises(ValueError, match=r"poses: expected forward_kinematics of this model"):
        kin.jacobian(ur5, q, "tool0", "base_link", poses=kin.forward_kinematics(other, q))


@pytest.mark.parametrize("J, xdot, damping, pattern", [
    (np.zeros(6), np.zeros(6), 0.0, r"J: expected a matrix of shape \(m, n\)"),
    (np.full((2, 2), np.nan), np.zeros(2), 0.0, r"J: expected finite values"),
    (np.eye(2), np.zeros(3), 0.0, r"xdot: expected shape \(2,\), got shape \(3,\)"),
    (np.eye(2), [0.0, np.inf], 0.0, r"xdot: expected finite values"),
    (np.eye(2), np.zeros(2), -0.1, r"damping: expected a finite value >= 0, got -0.1"),
    (np.eye(2), np.zeros(2), np.nan, r"damping: expected a finite value >= 0, got nan"),
], ids=["vector J", "nan J", "xdot length", "inf xdot", "negative damping", "nan damping"])
def test_bad_joint_rate_requests(J, xdot, damping, pattern):
    with pytest.raises(ValueError, match=pattern):
        kin.joint_rates(J, xdot, damping=damping)


def test_bad_matrices_for_manipulability_and_condition_number():
    for function in (kin.manipulability, kin.condition_number):
        with pytest.raises(ValueError, match=r"J: expected a matrix \(\.\.\., m, n\)"):
            function(np.zeros(3))
        with pytest.raises(ValueError, match=r"J: expected finite values"):
            function(np.array([[1.0, np.nan]]))


def test_jacobian_measures_equal_the_two_functions(ur5):
    rng = np.random.default_rng(7)
    for q in rng.uniform(-2, 2, (10, 6)):
        J = kin.jacobian(ur5, q, "tool0", "base_link")
        m, c = kin.jacobian_measures(J)
        assert m == kin.manipulability(J) and c == kin.condition_number(J)
        # Tool axes: a rotation of the rows, same singular values.
        m_tool, c_tool = kin.jacobian_measures(kin.jacobian(ur5, q, "tool0", "tool0"))
        np.testing.assert_allclose([m_tool, c_tool], [m, c], rtol=1e-9)
    J = np.zeros((6, 0))
    assert kin.jacobian_measures(J) == (0.0, np.inf)
