"""The chain model built from a URDF: structure, frames, mimic couplings, inertia, bad input."""

import numpy as np
import pytest
from lxml import etree

from builders import config_text
from chains import ARMS, Agreement, PinChain, arm_xml, load_arm, random_chain, RANDOM_CAMERA
from manip_dynamics.model import DescriptionNames, Model, ModelError
from urdf_corpus import AB, URDF_CORPUS, joint, link, message_fits, robot, serial

TWO_LINK = "two_link_planar.urdf"


# --- structure -------------------------------------------------------------------------


def test_two_link_planar():
    model = Model.from_urdf(config_text(TWO_LINK))
    assert (model.name, model.base_link, model.tip_link) == ("two_link_planar", "base_link",
                                                             "tool")
    assert model.joint_names == ("joint1", "joint2") == model.moving_names
    assert (model.n, model.n_moving) == (2, 2)
    np.testing.assert_array_equal(model.origins[0], np.eye(4))
    expected = np.eye(4)
    expected[0, 3] = 1.0
    np.testing.assert_array_equal(model.origins[1], expected)
    np.testing.assert_array_equal(model.axes, [[0, 0, 1], [0, 0, 1]])
    assert not model.prismatic.any() and model.revolute.all()
    np.testing.assert_array_equal(model.selection, np.eye(2))
    np.testing.assert_array_equal(model.lower, [-3.14159, -3.14159])
    np.testing.assert_array_equal(model.upper, [3.14159, 3.14159])
    np.testing.assert_array_equal(model.velocity_limit, [3.0, 3.0])
    np.testing.assert_array_equal(model.effort_limit, [50.0, 50.0])
    assert sorted(model.frames) == ["base_link", "link1", "link2", "tool"]
    tool = model.frames["tool"]
    assert tool.body == 2
    np.testing.assert_array_equal(tool.offset, expected)
    # Point masses of 1 kg at x = 1 of each link's frame: m c = (1, 0, 0) and, about the
    # body origin, I = m (|c|² 1 - c cᵀ) = diag(0, 1, 1).
    np.testing.assert_array_equal(model.mass, [0.0, 1.0, 1.0])
    np.testing.assert_array_equal(model.first_moment, [[0, 0, 0], [1, 0, 0], [1, 0, 0]])
    np.testing.assert_allclose(model.inertia_origin[1:], [np.diag([0.0, 1.0, 1.0])] * 2,
                               atol=1e-15)
    np.testing.assert_array_equal(model.inertia_origin[0], np.zeros((3, 3)))


def test_arrays_are_read_only():
    model = Model.from_urdf(config_text(TWO_LINK))
    for name in ("origins", "axes", "prismatic", "selection", "mass", "inertia_origin",
                 "first_moment", "multiplier", "offset", "q_index", "lower"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(model, name)[0] = 0


EXPECTED_JOINTS = {
    "panda": [f"panda_joint{k}" for k in range(1, 8)],
    "ur5": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
            "wrist_2_joint", "wrist_3_joint"],
    "ur10": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
             "wrist_2_joint", "wrist_3_joint"],
    "xarm7": [f"joint{k}" for k in range(1, 8)],
    "z1": [f"joint{k}" for k in range(1, 7)],
    "so100": ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"],
}


@pytest.mark.parametrize("name", sorted(ARMS))
def test_real_arms_load_without_their_meshes(name):
    xml, model = load_arm(name)
    assert "package://" in xml  # meshes that do not resolve here: never loaded
    assert list(model.joint_names) == EXPECTED_JOINTS[name]
    assert model.moving_names == model.joint_names
    _, base, tip = ARMS[name]
    assert (model.base_link, model.tip_link) == (base, tip)
    assert {base, tip} <= set(model.frames)
    assert np.all(model.mass[1:] > 0.0)
    assert np.allclose(np.linalg.norm(model.axes, axis=1), 1.0)


def test_frames_of_the_panda():
    _, model = load_arm("panda")
    # panda_link8, the hand and its tcp are fixed to link 7; the fingers move (off-chain).
    assert sorted(model.frames) == sorted([f"panda_link{k}" for k in range(8)]
                                          + ["panda_link8", "panda_hand", "panda_hand_tcp"])
    for name in ("panda_link8", "panda_hand", "panda_hand_tcp"):
        assert model.frames[name].body == 7
    # hand: link8 (z 0.107) then rpy (0, 0, -π/4); tcp 0.1034 further along the hand's z.
    c = np.sqrt(0.5)
    hand = np.array([[c, c, 0, 0], [-c, c, 0, 0], [0, 0, 1, 0.107], [0, 0, 0, 1]])
    np.testing.assert_allclose(model.frames["panda_hand"].offset, hand, atol=1e-12)
    tcp = hand.copy()
    tcp[2, 3] += 0.1034
    np.testing.assert_allclose(model.frames["panda_hand_tcp"].offset, tcp, atol=1e-12)


def test_frames_above_the_base_are_not_frames():
    _, model = load_arm("ur5")
    assert "world" not in model.frames  # the URDF root, above base_link
    assert model.frames["base"].body == 0  # fixed to base_link: usable


def test_sub_chain_between_inner_links():
    model = Model.from_urdf(arm_xml("panda"), "panda_link2", "panda_link5")
    assert model.joint_names == ("panda_joint3", "panda_joint4", "panda_joint5")
    assert model.mass.shape == (4,)


def test_chain_to_a_finger_has_the_prismatic_finger_joint():
    model = Model.from_urdf(arm_xml("panda"), "panda_link0", "panda_leftfinger")
    assert model.joint_names[-1] == "panda_finger_joint1"
    np.testing.assert_array_equal(model.prismatic, [False] * 7 + [True])
    np.testing.assert_array_equal(model.lower[-1:], [0.0])
    np.testing.assert_array_equal(model.upper[-1:], [0.04])


def test_defaults_are_root_and_single_leaf():
    model = Model.from_urdf(robot(*serial(3)))
    assert (model.base_link, model.tip_link) == ("l0", "l3")
    assert model.joint_names == ("j1", "j2", "j3")


def test_camera_fixed_to_link_5_is_a_frame():
    cam = '<origin xyz="5 0 10" rpy="0 1.5707963267948966 3.141592653589793"/>'
    parts = serial(6) + [joint("cam_joint", "l5", "camera_link", "fixed", origin=cam,
                               axis=""), link("camera_link"),
                         joint("lens_joint", "camera_link", "lens", "fixed",
                               origin='<origin xyz="0 0 0.1"/>', axis=""), link("lens")]
    model = Model.from_urdf(robot(*parts), tip_link="l6")
    camera = model.frames["camera_link"]
    assert camera.body == 5
    # rpy (0, π/2, π): Rz(π) Ry(π/2), the notes' CAM = [[0,0,-1],[0,-1,0],[-1,0,0]].
    expected = np.array([[0, 0, -1, 5], [0, -1, 0, 0], [-1, 0, 0, 10], [0, 0, 0, 1.0]])
    np.testing.assert_allclose(camera.offset, expected, atol=1e-12)
    # A fixed frame on a fixed frame: lens 0.1 along the camera's z = -x of link 5.
    assert model.frames["lens"].body == 5
    np.testing.assert_allclose(model.frames["lens"].offset[:3, 3], [4.9, 0, 10], atol=1e-12)


def test_fixed_joints_are_folded_into_the_next_origin():
    parts = [link("a"), joint("f1", "a", "b", "fixed", origin='<origin xyz="1 0 0"/>', axis=""),
             link("b"), joint("f2", "b", "c", "fixed",
                              origin='<origin rpy="0 0 1.5707963267948966"/>', axis=""),
             link("c"), joint("j", "c", "d", origin='<origin xyz="0 2 0"/>'), link("d")]
    model = Model.from_urdf(robot(*parts))
    assert model.n_moving == 1
    # Trans(1, 0, 0) · Rz(π/2) · Trans(0, 2, 0); Rz(π/2) maps (0, 2, 0) to (-2, 0, 0), so the
    # joint sits at (1 - 2, 0, 0) in a's axes, turned by π/2 about z.
    expected = np.array([[0, -1, 0, -1.0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    np.testing.assert_allclose(model.origins[0], expected, atol=1e-12)
    assert model.frames["b"].body == 0 and model.frames["c"].body == 0


def test_axes_are_normalised_and_default_to_x():
    parts = [link("a"), joint("j1", "a", "b", axis='<axis xyz="0 0 2"/>'), link("b"),
             joint("j2", "b", "c", axis='<axis xyz="1 1 0"/>'), link("c"),
             joint("j3", "c", "d", "continuous", axis=""), link("d")]
    model = Model.from_urdf(robot(*parts))
    np.testing.assert_allclose(model.axes, [[0, 0, 1], [np.sqrt(0.5), np.sqrt(0.5), 0],
                                            [1, 0, 0]], atol=1e-15)
    # Continuous: unbounded.
    assert model.lower[2] == -np.inf and model.upper[2] == np.inf


def test_mimic_joints_are_not_variables():
    parts = [link("a"), joint("j1", "a", "b"), link("b"),
             joint("m1", "b", "c", "prismatic",
                   extra='<mimic joint="j1" multiplier="-2.5" offset="0.25"/>'),
             link("c"), joint("j2", "c", "d", "continuous"), link("d"),
             joint("m2", "d", "e", extra='<mimic joint="j2"/>'), link("e"),
             # A mimic of a later joint is allowed too.
             joint("m3", "e", "f", extra='<mimic joint="j3" multiplier="3"/>'), link("f"),
             joint("j3", "f", "g"), link("g")]
    model = Model.from_urdf(robot(*parts))
    assert model.joint_names == ("j1", "j2", "j3")
    assert model.moving_names == ("j1", "m1", "j2", "m2", "m3", "j3")
    np.testing.assert_array_equal(model.q_index, [0, 0, 1, 1, 2, 2])
    np.testing.assert_array_equal(model.multiplier, [1, -2.5, 1, 1, 3, 1])
    np.testing.assert_array_equal(model.offset, [0, 0.25, 0, 0, 0, 0])
    np.testing.assert_array_equal(model.selection, [[1, 0, 0], [-2.5, 0, 0], [0, 1, 0],
                                                    [0, 1, 0], [0, 0, 3], [0, 0, 1]])
    np.testing.assert_array_equal(model.prismatic, [False, True, False, False, False, False])
    assert model.lower.shape == (3,)


# --- inertia -----------------------------------------------------------------------------


def link_masses(xml):
    """Return {link name: mass} of every link with an inertial, read from the XML directly."""
    root = etree.fromstring(xml.encode())
    masses = {}
    for element in root.findall("link"):
        mass = element.find("inertial/mass")
        masses[element.get("name")] = 0.0 if mass is None else float(mass.get("value"))
    return masses


def test_panda_hand_and_fingers_are_lumped_into_link_7():
    xml, model = load_arm("panda")
    masses = link_masses(xml)
    hand = sum(masses[n] for n in ("panda_link7", "panda_link8", "panda_hand",
                                   "panda_leftfinger", "panda_rightfinger"))
    assert model.mass[7] == pytest.approx(hand, rel=1e-14)
    assert model.mass.sum() == pytest.approx(sum(masses.values()), rel=1e-14)


def test_links_without_inertial_are_massless():
    model = Model.from_urdf(robot(*serial(3)))
    np.testing.assert_array_equal(model.mass, np.zeros(4))
    np.testing.assert_array_equal(model.first_moment, np.zeros((4, 3)))
    np.testing.assert_array_equal(model.inertia_origin, np.zeros((4, 3, 3)))
    # One link with a point mass 2 kg at (0, 0, 0.5) of l2 (no <inertia>: a point).
    parts = serial(3)
    parts[4] = link("l2", '<inertial><origin xyz="0 0 0.5"/><mass value="2"/></inertial>')
    model = Model.from_urdf(robot(*parts))
    np.testing.assert_array_equal(model.mass, [0, 0, 2, 0])
    np.testing.assert_allclose(model.first_moment[2], [0, 0, 1.0])
    np.testing.assert_allclose(model.inertia_origin[2], np.diag([0.5, 0.5, 0.0]), atol=1e-15)


def inertia_check_cases():
    cases = [(name, *load_arm(name)) for name in sorted(ARMS)]
    rng = np.random.default_rng(31)
    for k in range(8):
        cases.append((f"random{k}", *random_chain(rng, int(rng.integers(2, 7)))))
    return cases


@pytest.mark.parametrize("quantity", ["mass", "first_moment", "inertia_origin"])
@pytest.mark.parametrize("label, xml, model", inertia_check_cases(),
                         ids=lambda v: v if isinstance(v, str) and len(v) < 20 else "")
def test_lumped_inertia_matches_pinocchio(label, xml, model, quantity):
    """Pinocchio's joint inertias (fixed and locked links appended) equal ours per body."""
    chain = PinChain(xml, model)
    pin_model = chain.pin_model
    check = Agreement(label, quantity, rtol=0.0, atol=1e-12)
    for k, name in enumerate(model.moving_names, start=1):
        inertia = pin_model.inertias[pin_model.getJointId(chain.pin_name(name))]
        mass, com = inertia.mass, np.asarray(inertia.lever)
        about_origin = np.asarray(inertia.inertia) + mass * (com @ com * np.eye(3)
                                                             - np.outer(com, com))
        where = f"body {k} (joint {name})"
        check.check("mass", where, lambda: (model.mass[k], mass), rtol=1e-12)
        check.check("first_moment", where, lambda: (model.first_moment[k], mass * com))
        check.check("inertia_origin", where, lambda: (model.inertia_origin[k], about_origin))
    check.verdict()


def test_random_chains_have_a_camera_frame_and_physical_inertias():
    rng = np.random.default_rng(5)
    for _ in range(10):
        _, model = random_chain(rng, 5)
        assert RANDOM_CAMERA in model.frames
        assert np.all(model.mass > 0.0)
        for tensor in model.inertia_origin:
            assert np.linalg.eigvalsh(tensor).min() > 0.0


# --- bad input ---------------------------------------------------------------------------

def in_library_words(expected):
    """Return the corpus's expected words as the library says them.

    The corpus gives the node's words, which start a message about the document as a whole
    with its parameter's name, robot_description; the library says "description".
    """
    if isinstance(expected, str) and expected.startswith("robot_description:"):
        return "description:" + expected[len("robot_description:"):]
    return expected


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # inf rpy
@pytest.mark.parametrize("xml, kwargs, expected", URDF_CORPUS)
def test_bad_urdf(xml, kwargs, expected):
    """The URDF corpus (urdf_corpus.py): a ModelError whose message names what is wrong."""
    with pytest.raises(ModelError) as raised:
        Model.from_urdf(xml, **kwargs)
    assert message_fits(str(raised.value), in_library_words(expected)), str(raised.value)
    # With the node's names, the corpus's own words (what test_robustness.py sees).
    with pytest.raises(ModelError) as raised:
        Model.from_urdf(xml, names=DescriptionNames(description="robot_description"),
                        **kwargs)
    assert message_fits(str(raised.value), expected), str(raised.value)


def test_the_library_says_description_and_takes_the_callers_names():
    """No ROS name in the library's refusals; the caller's names (the node's) where given."""
    names = DescriptionNames(description="urdf_text", file="urdf_path", max_bytes="LIMIT",
                             path_hint="pass --urdf-path")
    cases = [("", {}, "description: expected URDF XML, got an empty string",
              "urdf_text: expected URDF XML, got an empty string"),
             ("robot.urdf", {}, "which looks like a file path: read the file with "
              "manip_dynamics.description.read_description",
              "urdf_text: expected URDF XML, got 'robot.urdf', which looks like a file path: "
              "pass --urdf-path"),
             (config_text("two_link_planar.urdf"), {"max_bytes": 100},
              "(raise max_bytes to accept it)", "(raise LIMIT to accept it)")]
    for xml, kwargs, library, named in cases:
        with pytest.raises(ModelError) as raised:
            Model.from_urdf(xml, **kwargs)
        assert library in str(raised.value) and "robot_description" not in str(raised.value)
        with pytest.raises(ModelError) as raised:
            Model.from_urdf(xml, names=names, **kwargs)
        assert named in str(raised.value), str(raised.value)


def test_model_error_is_a_value_error():
    assert issubclass(ModelError, ValueError)


def test_real_urdf_without_a_tip_lists_the_leaves():
    with pytest.raises(ModelError, match=r"has 3 leaves, choose one: \['panda_hand_tcp', "
                                         r"'panda_leftfinger', 'panda_rightfinger'\]"):
        Model.from_urdf(arm_xml("panda"))


@pytest.mark.parametrize("base, tip, pattern", [
    ("nope", "panda_hand", r"base_link: 'nope' is not a link of the URDF"),
    ("panda_link0", "nope", r"tip_link: 'nope' is not a link of the URDF"),
    ("panda_link5", "panda_link2", r"tip_link: 'panda_link2' is not below base_link "
                                   r"'panda_link5'"),
    ("panda_leftfinger", "panda_rightfinger", r"is not below base_link 'panda_leftfinger'"),
    # The chain to the right finger holds its mimic joint but not the master (left finger).
    ("panda_link0", "panda_rightfinger",
     r"joint 'panda_finger_joint2': mimics 'panda_finger_joint1', which is not a moving "
     r"joint of the chain panda_link0 -> panda_rightfinger"),
])
def test_bad_base_or_tip(base, tip, pattern):
    with pytest.raises(ModelError, match=pattern):
        Model.from_urdf(arm_xml("panda"), base_link=base, tip_link=tip)


def test_floating_joint_in_the_chain_of_a_bigger_tree():
    parts = serial(2) + [joint("free", "l2", "float_link", "floating", axis=""),
                         link("float_link"), joint("j3", "float_link", "l3"), link("l3")]
    with pytest.raises(ModelError, match=r"joint 'free': floating joints are not supported"):
        Model.from_urdf(robot(*parts), tip_link="l3")
    assert Model.from_urdf(robot(*parts), tip_link="l2").joint_names == ("j1", "j2")


def test_unknown_frame_lists_the_known_ones():
    model = Model.from_urdf(config_text(TWO_LINK))
    with pytest.raises(ValueError, match=r"frame: expected a frame of the chain base_link -> "
                                         r"tool .* got 'hand'; known frames: \['base_link', "
                                         r"'link1', 'link2', 'tool'\]"):
        model.frame("hand")


def test_unknown_frame_message_stays_short_for_huge_models():
    links = [link(f"extra{i}") for i in range(300)]
    joints = [joint(f"fix{i}", "b", f"extra{i}", kind="fixed") for i in range(300)]
    model = Model.from_urdf(robot(*AB, joint("j", "a", "b"), *links, *joints), tip_link="b")
    with pytest.raises(ValueError, match=r"known frames: \[.*\] and 282 more$") as raised:
        model.frame("nowhere")
    assert len(str(raised.value)) < 1000


def test_lumped_links_name_the_links_that_move_but_are_lumped_at_q0():
    """Issue item 8: the Panda's fingers (prismatic joints off the chain) are lumped at q = 0.

    Listed with the joint that would move them; a finger that is on the chain is a joint
    variable, not lumped; an arm without off-chain moving joints lumps nothing.
    """
    xml, panda = load_arm("panda")  # panda_link0 -> panda_hand
    assert panda.lumped_links == {"panda_leftfinger": "panda_finger_joint1",
                                  "panda_rightfinger": "panda_finger_joint2"}
    to_finger = Model.from_urdf(xml, base_link="panda_link0", tip_link="panda_leftfinger")
    assert to_finger.joint_names[-1] == "panda_finger_joint1"
    assert to_finger.lumped_links == {"panda_rightfinger": "panda_finger_joint2"}
    puma = Model.from_urdf(config_text("puma560.urdf"), tip_link="tool0")
    assert puma.lumped_links == {}  # camera_link is fixed to link5: a frame, not lumped
    # Below a moving joint, through a fixed one: still moved by that joint.
    gripper = config_text("two_link_planar.urdf").replace("</robot>", """
      <link name="finger"><inertial><mass value="0.1"/>
        <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
      <link name="pad"><inertial><mass value="0.01"/>
        <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial></link>
      <joint name="finger_joint" type="prismatic"><parent link="link1"/><child link="finger"/>
        <axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="10" velocity="0.1"/></joint>
      <joint name="pad_joint" type="fixed"><parent link="finger"/><child link="pad"/></joint>
    </robot>""")
    model = Model.from_urdf(gripper, tip_link="tool")
    assert model.lumped_links == {"finger": "finger_joint", "pad": "finger_joint"}
