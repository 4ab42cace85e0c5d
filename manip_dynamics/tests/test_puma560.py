"""The shipped PUMA 560 (config/puma560.urdf) against its published parameters.

Checked independently of the URDF: forward kinematics against a standard DH product
written out here, the zero and ready poses by hand, the camera_link / tool0 placement
against the lecture notes' camera example, the gravity torques at the toolbox's nominal
pose against a centre-of-mass Jacobian computed from the DH table, against Pinocchio on
the same URDF and against the toolbox's printed values, the mass matrix at the nominal pose
against the values Robotics Toolbox for Python asserts in its tests, and our dynamics module
(gravity_term, mass_matrix, rnea) against all of these.

The tree has two leaves (tool0 and camera_link on link 5), so the tip is always named:
the node's parameter YAML sets tip_link: tool0 as well.
"""

import importlib.util
import pathlib

import numpy as np
import pytest

from chains import Agreement, describe
from manip_dynamics import kinematics as kin
from manip_dynamics.differential import relative_pose, transform_motion
from manip_dynamics.model import Model, ModelError

PACKAGE = pathlib.Path(__file__).resolve().parents[1]
URDF = PACKAGE / "config" / "puma560.urdf"
GENERATOR = PACKAGE.parent / "scripts" / "puma560_urdf.py"

# The published table, written out again here (standard DH, Corke's mdl_puma560):
# A_i = Rot_z(q_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i).
DH_A = np.array([0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0])
DH_D = np.array([0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0])
DH_ALPHA = np.array([np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0.0])
# Armstrong/Khatib/Burdick 1986 as tabulated by Corke: mass [kg], com in DH frame i [m].
MASS = np.array([0.0, 17.4, 4.8, 0.82, 0.34, 0.09])
COM_DH = np.array([[0.0, 0.0, 0.0], [-0.3638, 0.006, 0.2275], [-0.0203, -0.0141, 0.070],
                   [0.0, 0.019, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.032]])
# Principal inertias about the com in DH axes as shipped (the table's, except link 1's
# Ixx = Izz and link 3's Izz, changed to make the bodies physical: see the generator).
INERTIA_DH = np.array([[0.175, 0.35, 0.175], [0.13, 0.524, 0.539], [0.066, 0.086, 0.020],
                       [1.8e-3, 1.3e-3, 1.8e-3], [0.3e-3, 0.4e-3, 0.3e-3],
                       [0.15e-3, 0.15e-3, 0.04e-3]])
LIMITS_DEG = np.array([[-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100],
                       [-266, 266]])
# Rotor inertia reflected to the joints, Jm G^2 [kg m^2] (the toolbox's Jm and gear ratios G).
ROTOR = np.array([200e-6] * 3 + [33e-6] * 3) * np.array(
    [-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686]) ** 2
TOOL = 0.08  # tool0 = T6 Trans_z(0.08)
# camera_link in link5 (= DH frame 5): the notes' CAM, its centimetres converted to metres.
CAM = np.array([[0.0, 0.0, -1.0, 0.05], [0.0, -1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.10],
                [0.0, 0.0, 0.0, 1.0]])

QZ = np.zeros(6)
QR = np.array([0.0, np.pi / 2, -np.pi / 2, 0.0, 0.0, 0.0])  # toolbox's "ready": arm straight up
# Toolbox's nominal pose. q3 = pi lies outside joint 3's range [-225, 45] deg, but -pi (the same
# angle) is inside; nothing here clips to limits.
QN = np.array([0.0, np.pi / 4, np.pi, 0.0, np.pi / 4, 0.0])
G = 9.81  # the toolbox's gravity magnitude; gravity along -z of base_link


def _translation(x=0.0, y=0.0, z=0.0):
    T = np.eye(4)
    T[:3, 3] = x, y, z
    return T


def _rot_x(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def dh_frames(q):
    """Return [T_0, ..., T_6]: the DH frames in base_link at q (6,)."""
    frames = [np.eye(4)]
    for qi, d, a, alpha in zip(q, DH_D, DH_A, DH_ALPHA):
        frames.append(frames[-1] @ _rot_z(qi) @ _translation(z=d) @ _translation(x=a)
                      @ _rot_x(alpha))
    return frames


def dh_gravity(q):
    """Return g(q) (6,) [N m] from the DH table: g_j = sum_i m_i G (dc_i/dq_j)_z.

    Potential energy V = sum_i m_i G z(c_i); joint j (revolute about z_{j-1} through the
    origin o_{j-1} of DH frame j-1) moves the com c_i of every link i >= j with velocity
    z_{j-1} x (c_i - o_{j-1}) per unit joint rate.
    """
    frames = dh_frames(q)
    coms = [frames[i + 1] @ np.append(COM_DH[i], 1.0) for i in range(6)]
    torque = np.zeros(6)
    for j in range(6):
        axis, origin = frames[j][:3, 2], frames[j][:3, 3]
        for i in range(j, 6):
            torque[j] += MASS[i] * G * np.cross(axis, coms[i][:3] - origin)[2]
    return torque


@pytest.fixture(scope="module")
def xml():
    """Return the shipped URDF text."""
    return URDF.read_text()


@pytest.fixture(scope="module")
def model(xml):
    """Return the Model base_link -> tool0."""
    return Model.from_urdf(xml, tip_link="tool0")


@pytest.fixture(scope="module")
def pin_model(xml):
    """Return Pinocchio's model of the whole URDF (its world is base_link), gravity 9.81."""
    import pinocchio as pin

    full = pin.buildModelFromXML(xml)
    assert list(full.names)[1:] == [f"joint{k}" for k in range(1, 7)]
    full.gravity.linear = np.array([0.0, 0.0, -G])
    return full


def test_the_committed_urdf_is_what_the_generator_writes(xml):
    spec = importlib.util.spec_from_file_location("puma560_urdf", GENERATOR)
    generator = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generator)
    assert generator.urdf_text() == xml, "re-run scripts/puma560_urdf.py"


def test_two_leaves_so_the_tip_must_be_named(xml):
    with pytest.raises(ModelError, match=r"tip_link: .*2 leaves.*camera_link.*tool0"):
        Model.from_urdf(xml)


def test_chain_frames_and_limits(model):
    assert model.base_link == "base_link" and model.tip_link == "tool0"
    assert model.joint_names == tuple(f"joint{k}" for k in range(1, 7))
    assert model.revolute.all()
    assert model.frames["camera_link"].body == 5
    assert model.frames["tool0"].body == 6
    np.testing.assert_allclose(model.frames["camera_link"].offset, CAM, atol=1e-15)
    np.testing.assert_allclose(model.frames["tool0"].offset, _translation(z=TOOL), atol=1e-15)
    np.testing.assert_allclose(np.degrees(model.lower), LIMITS_DEG[:, 0], rtol=1e-14)
    np.testing.assert_allclose(np.degrees(model.upper), LIMITS_DEG[:, 1], rtol=1e-14)


def test_forward_kinematics_is_the_dh_product(model):
    """At random q: link i = T_i Trans_x(-a_i) (= T_i for links 1, 4, 5, 6), tool0, camera."""
    rng = np.random.default_rng(560)
    qs = rng.uniform(-np.pi, np.pi, size=(25, 6))
    poses = kin.forward_kinematics(model, qs)
    for k, q in enumerate(qs):
        frames = dh_frames(q)
        for i in range(1, 7):
            expected = frames[i] @ _translation(x=-DH_A[i - 1])
            np.testing.assert_allclose(poses.bodies[k, i], expected, atol=1e-12, rtol=0,
                                       err_msg=f"link{i} at q={q}")
        np.testing.assert_allclose(poses["tool0"][k], frames[6] @ _translation(z=TOOL),
                                   atol=1e-12, rtol=0)
        np.testing.assert_allclose(poses["camera_link"][k], frames[5] @ CAM, atol=1e-12,
                                   rtol=0)


def test_forward_kinematics_zero_and_ready_by_hand(model):
    """The classic T6 values, worked by hand from the table.

    q = 0: frame 1 turns x-z up (y1 = z0); a2 goes along x, d3 along z1 = -y0, a3 along x,
    d4 up along z3 = z0; every rotation cancels, T6 = [I | (a2 + a3, -d3, d4)] =
    (0.4521, -0.15005, 0.4318) (the toolbox prints 0.4521, -0.1500, 0.4318), and tool0 is
    0.08 higher. Ready pose (arm straight up): T6 = [I | (a3, -d3, a2 + d4)] =
    (0.0203, -0.15005, 0.8636).
    """
    zero = kin.forward_kinematics(model, QZ)
    np.testing.assert_allclose(zero.bodies[6], _translation(0.4521, -0.15005, 0.4318),
                               atol=1e-15)
    np.testing.assert_allclose(zero["tool0"], _translation(0.4521, -0.15005, 0.5118),
                               atol=1e-15)
    # camera at q = 0: T5 = T6, so 0.05 along x and 0.10 along z of the wrist centre.
    np.testing.assert_allclose(zero["camera_link"][:3, 3], [0.5021, -0.15005, 0.5318],
                               atol=1e-15)
    ready = kin.forward_kinematics(model, QR)
    np.testing.assert_allclose(ready.bodies[6], _translation(0.0203, -0.15005, 0.8636),
                               atol=1e-15)


def test_camera_to_tool_is_the_notes_example_in_centimetres(model):
    """At q6 = pi/2 tool0 in link5 is the notes' A6 (Rot_z 90 deg, p_z = 8 cm).

    Then T = CAM^-1 A6 has p = (2, 0, 5) cm, and the notes' camera motion d = (-1, 1, 0) cm,
    delta = (0, 0, 0.1) rad is, at the tool, d = (-1.2, 0, 1) cm, delta = (0, 0.1, 0) (the
    corrected values: the notes print -0.2 for dx).
    """
    rng = np.random.default_rng(5)
    q = np.append(rng.uniform(-1.0, 1.0, size=5), np.pi / 2)
    poses = kin.forward_kinematics(model, q)
    camera_to_tool = relative_pose(poses["camera_link"], poses["tool0"])
    expected = np.array([[0, 0, -1, 0.02], [-1, 0, 0, 0], [0, 1, 0, 0.05], [0, 0, 0, 1.0]])
    np.testing.assert_allclose(camera_to_tool, expected, atol=1e-12)
    motion = transform_motion([-0.01, 0.01, 0.0, 0.0, 0.0, 0.1], camera_to_tool)
    np.testing.assert_allclose(motion, [-0.012, 0.0, 0.01, 0.0, 0.1, 0.0], atol=1e-12)


def test_inertial_parameters_are_the_table(model):
    """Every body's mass and com, back in its DH frame, are the published ones."""
    np.testing.assert_allclose(model.mass, np.append(0.0, MASS), rtol=1e-15)
    for i in range(1, 7):
        if MASS[i - 1] > 0.0:
            com_link = model.first_moment[i] / model.mass[i]
            np.testing.assert_allclose(com_link - [DH_A[i - 1], 0.0, 0.0], COM_DH[i - 1],
                                       atol=1e-15)
        # Inertia about the com (parallel-axis theorem undone), DH axes = link axes.
        c = model.first_moment[i] / model.mass[i] if model.mass[i] else np.zeros(3)
        about_com = model.inertia_origin[i] - model.mass[i] * (c @ c * np.eye(3)
                                                               - np.outer(c, c))
        np.testing.assert_allclose(about_com, np.diag(INERTIA_DH[i - 1]), atol=1e-15)


def test_gravity_at_the_nominal_pose(pin_model, model):
    """g(qn) four ways: DH com Jacobian, Pinocchio, our gravity_term, the toolbox's print.

    Found: g(qn) = [0, 31.6399, 6.0351, 0, 0.0282528, 0] N m at 9.81 m/s^2 from the DH
    table, Pinocchio and dynamics.gravity_term (agreeing to 1e-12); the toolbox's gravload(qn)
    to all four printed decimals ([-0.0000, 31.6399, 6.0351, 0.0000, 0.0283, 0], the value
    Robotics Toolbox for Python's own tests assert) and the commonly quoted
    [0, 31.6, 6.0, 0, 0.028, 0]. Gravity depends on masses and coms only, and none of them
    differ from the table. By hand, joint 5: it turns about z4 through the wrist centre,
    where link 5's com is; link 6's com is 0.032 m out along z5. At qn the tool points
    horizontally (z5 = x0, z4 = -y0, z4 x z5 = z0), so g5 = 0.09 * 9.81 * 0.032 = 0.0282528.
    """
    import pinocchio as pin

    from manip_dynamics import dynamics

    data = pin_model.createData()
    ours = dh_gravity(QN)
    np.testing.assert_allclose(ours, pin.computeGeneralizedGravity(pin_model, data, QN),
                               atol=1e-12)
    np.testing.assert_allclose(dynamics.gravity_term(model, QN, gravity=[0.0, 0.0, -G]), ours,
                               atol=1e-12)
    np.testing.assert_allclose(ours, [0.0, 31.6399, 6.0351, 0.0, 0.0283, 0.0], atol=5e-5)
    np.testing.assert_allclose(ours, [0.0, 31.6, 6.0, 0.0, 0.028, 0.0], atol=0.05)
    assert ours[4] == pytest.approx(0.09 * G * 0.032, abs=1e-12)
    rng = np.random.default_rng(31)
    qs = rng.uniform(-np.pi, np.pi, size=(10, 6))
    batch = dynamics.gravity_term(model, qs, gravity=[0.0, 0.0, -G])
    by_hand_vs_pinocchio = Agreement("puma560", "gravity by DH vs Pinocchio", atol=1e-11)
    library_vs_by_hand = Agreement("puma560", "gravity_term vs by DH", atol=1e-11)
    for q, library in zip(qs, batch):
        where = f"q = {describe(q)}"
        by_hand_vs_pinocchio.check("gravity by DH vs Pinocchio", where, lambda: (
            dh_gravity(q), pin.computeGeneralizedGravity(pin_model, data, q)))
        library_vs_by_hand.check("gravity_term vs by DH", where, lambda: (library, dh_gravity(q)))
    by_hand_vs_pinocchio.verdict()
    library_vs_by_hand.verdict()


def test_mass_matrix_at_the_nominal_pose_against_the_toolbox(pin_model, model):
    """Pinocchio's D(qn) with the toolbox's own link-3 inertia and its rotor inertias.

    Robotics Toolbox for Python asserts (to 4 decimals) this D(qn), rotor inertia Jm G^2 on the
    diagonal included. With link 3's table Izz = 0.0125 put back, the URDF reproduces it
    (found: to 4.8e-5, inside the 5e-5 of the printed rounding). With the shipped Izz = 0.020
    only D11 changes, by 0.0075 (z3 . z0)^2: link 3 turns about z0 (joint 1) and about
    z1 (joints 2, 3), and z3 is perpendicular to z1.
    """
    import pinocchio as pin

    published = np.array([
        [3.6594, -0.4044, 0.1006, -0.0025, 0.0000, -0.0000],
        [-0.4044, 4.4137, 0.3509, 0.0000, 0.0024, 0.0000],
        [0.1006, 0.3509, 0.9378, 0.0000, 0.0015, 0.0000],
        [-0.0025, 0.0000, 0.0000, 0.1925, 0.0000, 0.0000],
        [0.0000, 0.0024, 0.0015, 0.0000, 0.1713, 0.0000],
        [-0.0000, 0.0000, 0.0000, 0.0000, 0.0000, 0.1941]])

    def mass_matrix(izz3):
        pm = pin_model.copy()
        link3 = pm.inertias[3]
        pm.inertias[3] = pin.Inertia(link3.mass, link3.lever, np.diag([0.066, 0.086, izz3]))
        pm.armature = ROTOR
        upper = pin.crba(pm, pm.createData(), QN)
        return np.triu(upper) + np.triu(upper, 1).T

    table = mass_matrix(0.0125)
    np.testing.assert_allclose(table, published, atol=5e-5)
    z3 = kin.forward_kinematics(model, QN).bodies[3, :3, 2]
    change = np.zeros((6, 6))
    change[0, 0] = 0.0075 * z3[2] ** 2
    np.testing.assert_allclose(mass_matrix(0.020) - table, change, atol=1e-12)

    from manip_dynamics import dynamics

    np.testing.assert_allclose(dynamics.mass_matrix(model, QN, armature=ROTOR),
                               mass_matrix(0.020), atol=1e-12)


def test_inverse_dynamics_against_pinocchio(pin_model, model):
    """Our rnea on the PUMA at random states, rotor inertia included, equals Pinocchio's."""
    import pinocchio as pin

    from manip_dynamics import dynamics

    pm = pin_model.copy()
    pm.armature = ROTOR
    data = pm.createData()
    rng = np.random.default_rng(1986)
    q, qd, qdd = (rng.uniform(-np.pi, np.pi, size=(10, 6)) for _ in range(3))
    tau = dynamics.rnea(model, q, qd, qdd, gravity=[0.0, 0.0, -G], armature=ROTOR)
    check = Agreement("puma560", "rnea with rotor inertia", atol=1e-10)
    for k in range(10):
        check.check("rnea with rotor inertia", f"state {k}, q = {describe(q[k])}", lambda: (
            tau[k], pin.rnea(pm, data, q[k], qd[k], qdd[k])))
    check.verdict()
