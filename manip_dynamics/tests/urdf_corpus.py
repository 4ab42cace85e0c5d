"""The URDF corpus: every description the model must refuse, with the error it must give.

One place for the bad-URDF cases of the whole suite: test_model.py checks each against the
library (Model.from_urdf raises ModelError with the expected words), test_robustness.py
sends each through the node's robot_description parameter (refused with the library's
message word for word). Each case is ``pytest.param(xml, kwargs, expected, id=...)``:
kwargs for Model.from_urdf (base_link, tip_link), expected a plain substring of the
message, or a compiled regular expression searched in it.

Builders of small URDFs for other tests (link, joint, robot, serial; two_link, extra,
mimic on the shipped two-link arm) live here too.
"""

import re

import pytest

from builders import config_text

TWO_LINK = config_text("two_link_planar.urdf")
PUMA = config_text("puma560.urdf")


def edit(xml, old, new):
    """Return ``xml`` with the first ``old`` replaced by ``new`` (``old`` must be there)."""
    assert old in xml, old
    return xml.replace(old, new, 1)


# --- small URDFs written out -------------------------------------------------------------

def link(name, inertial=""):
    """Return a <link> element named ``name`` holding the ``inertial`` XML (none by default)."""
    return f'<link name="{name}">{inertial}</link>'


def joint(name, parent, child, kind="revolute", origin="", axis='<axis xyz="0 0 1"/>',
          extra=""):
    """Return a <joint> element parent -> child; revolute and prismatic get a ±1 limit."""
    limit = ('<limit lower="-1" upper="1" effort="1" velocity="1"/>'
             if kind in ("revolute", "prismatic") else "")
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/>{origin}{axis}{limit}{extra}</joint>')


def robot(*parts, name="r"):
    """Return a <robot> document of the given link and joint elements."""
    return f'<robot name="{name}">' + "".join(parts) + "</robot>"


def serial(n, kinds=None):
    """Links l0..ln and joints j1..jn, all revolute about z, unit x offsets."""
    kinds = kinds or ["revolute"] * n
    parts = [link("l0")]
    for k in range(1, n + 1):
        parts += [joint(f"j{k}", f"l{k - 1}", f"l{k}", kinds[k - 1],
                        origin='<origin xyz="1 0 0"/>'), link(f"l{k}")]
    return parts


# --- the two-link arm of config/, changed in one place ----------------------------------

# Pieces of the two-link URDF that the cases below change.
J1_AXIS = '<axis xyz="0 0 1"/>'
J2_ORIGIN = '<origin xyz="1 0 0" rpy="0 0 0"/>\n    <axis'
TOOL_ORIGIN = '<origin xyz="1 0 0" rpy="0 0 0"/>\n  </joint>'
L1_INERTIAL_ORIGIN = '<origin xyz="1 0 0" rpy="0 0 0"/>\n      <mass'
L1_MASS = '<mass value="1.0"/>'
L1_INERTIA = 'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"'
J1_LIMIT = '<limit lower="-3.14159" upper="3.14159" effort="50" velocity="3"/>'
J2_END = (J1_LIMIT + '\n  </joint>\n  <link name="link2">')
TOOL_LINK = '<link name="tool"/>'


def two_link(old, new):
    """Return the shipped two-link URDF with the first ``old`` replaced by ``new``."""
    return edit(TWO_LINK, old, new)


def mimic(attributes):
    """Return the two-link URDF with joint2 mimicking as ``<mimic attributes/>``."""
    return two_link(J2_END, J1_LIMIT + f'<mimic {attributes}/>\n  </joint>\n  <link name="link2">')


def extra(xml_fragment):
    """Return the two-link URDF with more XML after the tool link."""
    return two_link(TOOL_LINK, TOOL_LINK + xml_fragment)


FINGER = ('<joint name="finger_joint" type="prismatic"><parent link="link1"/>'
          '<child link="finger"/>{origin}<axis xyz="{axis}"/>'
          '<limit lower="0" upper="0.1" effort="1" velocity="1"/></joint><link name="finger"/>')


# --- corpus cases ----------------------------------------------------------------------


def bad(id, xml, words, **kwargs):
    """Return a case: Model.from_urdf(xml, **kwargs) raises ModelError containing ``words``."""
    return pytest.param(xml, kwargs, words, id=id)


def bad_match(id, xml, pattern, **kwargs):
    """Return a case whose ModelError message must match the regular expression ``pattern``."""
    return pytest.param(xml, kwargs, re.compile(pattern), id=id)


def message_fits(message, expected):
    """Return whether an error message holds ``expected`` (a substring or a compiled regex)."""
    if isinstance(expected, re.Pattern):
        return expected.search(message) is not None
    return expected in message


# --- the corpus ----------------------------------------------------------------------

ON_THE_TWO_LINK_ARM = [
    # not XML, not URDF, empty
    bad("not_xml", "this is not xml",
        "robot_description: not well-formed XML: Start tag expected"),
    bad("truncated", TWO_LINK[:400], "robot_description: not well-formed XML"),
    bad("empty", "", "robot_description: expected URDF XML, got an empty string"),
    bad("whitespace", " \n\t ", "robot_description: expected URDF XML, got an empty string"),
    bad("html", "<html><body/></html>",
        "robot_description: expected a <robot> root element, got <html>"),
    bad("sdf", "<sdf version='1.7'><model name='m'><link name='a'/></model></sdf>",
        "robot_description: expected a <robot> root element, got <sdf>"),
    bad("robot_without_name", "<robot><link name='a'/></robot>",
        "robot_description: the <robot> element has no 'name' attribute"),
    bad("external_entity", '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY e SYSTEM '
        '"file:///etc/passwd">]><robot name="r"><link name="&e;"/></robot>',
        "robot_description: not well-formed XML: Attribute references external entity 'e'"),
    bad("entity_bomb", '<?xml version="1.0"?><!DOCTYPE b [<!ENTITY a "aaaaaaaaaa">'
        + "".join(f'<!ENTITY {chr(98 + k)} "{("&" + chr(97 + k) + ";") * 10}">'
                  for k in range(8))
        + ']><robot name="r"><link name="&i;"/></robot>',
        "robot_description: not well-formed XML"),
    # topology
    bad("no_links", "<robot name='r'/>", "robot_description: the URDF has no <link>"),
    bad("joints_only", "<robot name='r'><joint name='j' type='fixed'><parent link='a'/>"
        "<child link='b'/></joint></robot>", "robot_description: the URDF has no <link>"),
    bad("two_roots", extra('<link name="stray"/>'),
        "robot_description: expected one root link, got 2: ['base_link', 'stray']"),
    bad("cycle_back_to_link1", extra('<joint name="back" type="fixed"><parent link="tool"/>'
                                     '<child link="link1"/></joint>'),
        "link 'link1' has two parent joints: 'joint1' and 'back'"),
    bad("cycle_without_root", "<robot name='r'><link name='a'/><link name='b'/>"
        "<joint name='ab' type='fixed'><parent link='a'/><child link='b'/></joint>"
        "<joint name='ba' type='fixed'><parent link='b'/><child link='a'/></joint></robot>",
        "robot_description: the joints form a cycle (no root link)"),
    bad("detached_cycle", extra(
        "<link name='a'/><link name='b'/>"
        "<joint name='ab' type='fixed'><parent link='a'/><child link='b'/></joint>"
        "<joint name='ba' type='fixed'><parent link='b'/><child link='a'/></joint>"),
        "robot_description: the joints form a cycle through ['a', 'b']"),
    bad("unknown_parent", two_link('<parent link="link1"/>', '<parent link="nolink"/>'),
        "joint 'joint2': parent link 'nolink' is not defined"),
    bad("unknown_child", two_link('<child link="tool"/>', '<child link="nolink"/>'),
        "joint 'tool_joint': child link 'nolink' is not defined"),
    bad("link_twice", extra(TOOL_LINK), "link 'tool' is defined twice"),
    bad("joint_twice", two_link('name="joint2"', 'name="joint1"'),
        "joint 'joint1' is defined twice"),
    bad("unknown_joint_type", two_link('type="fixed"', 'type="ball"'),
        "joint 'tool_joint': unknown type 'ball'"),
    # base and tip
    bad("base_not_in_model", TWO_LINK, "base_link: 'nobase' is not a link of the URDF",
        base_link="nobase"),
    bad("tip_not_in_model", TWO_LINK, "tip_link: 'notip' is not a link of the URDF",
        tip_link="notip"),
    bad("tip_above_base", TWO_LINK, "tip_link: 'link1' is not below base_link 'link2'",
        base_link="link2", tip_link="link1"),
    bad("tip_on_other_branch", extra('<joint name="cam" type="fixed"><parent link="link1"/>'
                                     '<child link="camera"/></joint><link name="camera"/>'),
        "tip_link: 'camera' is not below base_link 'link2'", base_link="link2",
        tip_link="camera"),
    bad("tip_ambiguous", PUMA, "tip_link: the tree below 'base_link' has 2 leaves, choose one: "
        "['camera_link', 'tool0']"),
    # joints in the chain
    bad("floating_in_chain", two_link('name="joint2" type="revolute"',
                                      'name="joint2" type="floating"'),
        "joint 'joint2': floating joints are not supported in the chain"),
    bad("planar_in_chain", two_link('name="joint2" type="revolute"',
                                    'name="joint2" type="planar"'),
        "joint 'joint2': planar joints are not supported in the chain"),
    bad("zero_axis", two_link(J1_AXIS, '<axis xyz="0 0 0"/>'),
        "joint 'joint1': expected a finite non-zero axis, got [0.0, 0.0, 0.0]"),
    bad("empty_axis", two_link(J1_AXIS, '<axis xyz=""/>'),
        "joint 'joint1': expected a finite non-zero axis of 3 numbers in <axis xyz=...>, got ''"),
    bad("nan_axis", two_link(J1_AXIS, '<axis xyz="0 nan 1"/>'),
        "joint 'joint1': expected a finite non-zero axis, got [0.0, nan, 1.0]"),
    bad("inf_axis", two_link(J1_AXIS, '<axis xyz="0 0 inf"/>'),
        "joint 'joint1': expected a finite non-zero axis, got [0.0, 0.0, inf]"),
    bad("off_chain_zero_axis", extra(FINGER.format(origin="", axis="0 0 0")),
        "joint 'finger_joint': expected a finite non-zero axis, got [0.0, 0.0, 0.0]",
        tip_link="tool"),
    # mass and inertia
    bad("negative_mass", two_link(L1_MASS, '<mass value="-1.0"/>'),
        "link 'link1': expected a finite mass >= 0, got -1.0"),
    bad("nan_mass", two_link(L1_MASS, '<mass value="nan"/>'),
        "link 'link1': expected a finite mass >= 0, got nan"),
    bad("inf_mass", two_link(L1_MASS, '<mass value="inf"/>'),
        "link 'link1': expected a finite mass >= 0, got inf"),
    bad("overflowing_mass", two_link(L1_MASS, '<mass value="1e400"/>'),
        "link 'link1': expected a finite mass >= 0, got inf"),
    bad("inertia_negative_moment", two_link(L1_INERTIA, 'ixx="-1" ixy="0" ixz="0" iyy="1" '
                                                        'iyz="0" izz="1"'),
        "link 'link1': inertia tensor is not positive semi-definite (principal moments "
        "[-1.0, 1.0, 1.0])"),
    bad("inertia_not_positive_definite", two_link(L1_INERTIA, 'ixx="1" ixy="2" ixz="0" '
                                                              'iyy="1" iyz="0" izz="1"'),
        "link 'link1': inertia tensor is not positive semi-definite"),
    bad("inertia_triangle_inequality", two_link(L1_INERTIA, 'ixx="1" ixy="0" ixz="0" iyy="1" '
                                                            'iyz="0" izz="3"'),
        "link 'link1': inertia violates the triangle inequality (principal moments "
        "[1.0, 1.0, 3.0]: 3 > 1 + 1)"),
    bad("nan_inertia", two_link(L1_INERTIA, 'ixx="nan" ixy="0" ixz="0" iyy="0" iyz="0" '
                                            'izz="0"'),
        "link 'link1': inertia has a non-finite value"),
    bad("inf_inertia", two_link(L1_INERTIA, 'ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" '
                                            'izz="inf"'),
        "link 'link1': inertia has a non-finite value"),
    # NaN or inf in every other number
    bad("nan_joint_xyz", two_link(J2_ORIGIN, '<origin xyz="1 nan 0" rpy="0 0 0"/>\n    <axis'),
        "joint 'joint2': origin has a non-finite value"),
    bad("inf_joint_rpy", two_link(J2_ORIGIN, '<origin xyz="1 0 0" rpy="0 inf 0"/>\n    <axis'),
        "joint 'joint2': origin has a non-finite value"),
    bad("nan_fixed_joint_xyz", two_link(TOOL_ORIGIN, '<origin xyz="nan 0 0" rpy="0 0 0"/>\n'
                                                     '  </joint>'),
        "joint 'tool_joint': origin has a non-finite value"),
    bad("nan_off_chain_joint_xyz", extra(FINGER.format(origin='<origin xyz="0 nan 0"/>',
                                                       axis="1 0 0")),
        "joint 'finger_joint': origin has a non-finite value", tip_link="tool"),
    bad("nan_inertial_xyz", two_link(L1_INERTIAL_ORIGIN, '<origin xyz="1 0 nan" rpy="0 0 0"/>'
                                                         '\n      <mass'),
        "link 'link1' inertial: origin has a non-finite value"),
    bad("inf_inertial_rpy", two_link(L1_INERTIAL_ORIGIN, '<origin xyz="1 0 0" rpy="-inf 0 0"/>'
                                                         '\n      <mass'),
        "link 'link1' inertial: origin has a non-finite value"),
    bad("nan_limit_lower", two_link('lower="-3.14159"', 'lower="nan"'),
        "joint 'joint1': limit lower is NaN"),
    bad("nan_limit_upper", two_link('upper="3.14159"', 'upper="nan"'),
        "joint 'joint1': limit upper is NaN"),
    bad("nan_limit_effort", two_link('effort="50"', 'effort="nan"'),
        "joint 'joint1': limit effort is NaN"),
    bad("nan_limit_velocity", two_link('velocity="3"', 'velocity="nan"'),
        "joint 'joint1': limit velocity is NaN"),
    bad("limits_crossed", two_link('lower="-3.14159" upper="3.14159"', 'lower="1" upper="-1"'),
        "joint 'joint1': limit lower 1.0 > upper -1.0"),
    bad("nan_mimic_multiplier", mimic('joint="joint1" multiplier="nan"'),
        "joint 'joint2': mimic multiplier and offset must be finite"),
    bad("inf_mimic_offset", mimic('joint="joint1" offset="inf"'),
        "joint 'joint2': mimic multiplier and offset must be finite"),
    # mimic
    bad("mimic_of_unknown_joint", mimic('joint="ghost"'),
        "joint 'joint2': mimics 'ghost', which is not a moving joint of the chain "
        "base_link -> tool"),
    bad("mimic_of_itself", mimic('joint="joint2"'),
        "joint 'joint2': mimics 'joint2', which is itself a mimic joint"),
    # unexpanded xacro
    bad("xacro_namespace", '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:property name="l" value="1"/><link name="a"/></robot>',
        "robot_description: unexpanded xacro at line 1 (<property>); run xacro first"),
    bad("xacro_expression", two_link(J2_ORIGIN, '<origin xyz="${l} 0 0" rpy="0 0 0"/>\n'
                                                '    <axis'),
        "robot_description: unexpanded xacro at line 25 (<origin>); run xacro first"),
    bad("xacro_substitution", two_link(TOOL_LINK, '<link name="$(arg tool)"/>'),
        "robot_description: unexpanded xacro at line 41 (<link>); run xacro first"),
]

# These once gave a bare numpy error or yourdfpy's text without the element at fault (or,
# for missing inertia or mass values, silently yourdfpy's defaults): now the link or joint.
MISREAD_BY_PARSERS = [
    bad("axis_with_two_numbers", two_link(J1_AXIS, '<axis xyz="0 1"/>'),
        "joint 'joint1': expected a finite non-zero axis"),
    bad("axis_with_four_numbers", two_link(J1_AXIS, '<axis xyz="0 1 0 1"/>'),
        "joint 'joint1': expected a finite non-zero axis"),
    bad("origin_with_two_numbers", two_link(J2_ORIGIN, '<origin xyz="1 0" rpy="0 0 0"/>\n'
                                                       '    <axis'), "joint 'joint2'"),
    bad("mass_not_a_number", two_link(L1_MASS, '<mass value="heavy"/>'), "link 'link1'"),
    bad("limit_not_a_number", two_link('lower="-3.14159"', 'lower="low"'), "joint 'joint1'"),
    bad("joint_without_parent", two_link('<parent link="link1"/>', ''), "joint 'joint2'"),
    bad("inertia_attributes_missing", two_link(L1_INERTIA, 'ixx="0.001"'), "link 'link1'"),
    bad("mass_without_value", two_link(L1_MASS, '<mass/>'), "link 'link1'"),
]

AB = [link("a"), link("b")]

# Small robots written out with link(), joint() and robot(): (label, xml, the expected
# message as a regular expression).
WRITTEN_OUT_CASES = [
    ("not text", 42, r"expected URDF XML text, got int"),
    ("empty", "", r"empty string"),
    ("blank", "  \n ", r"empty string"),
    ("malformed", '<robot name="r"><link name="a">', r"not well-formed XML"),
    ("not a robot", '<sdf version="1.6"><model name="m"/></sdf>',
     r"expected a <robot> root element, got <sdf>"),
    ("no robot name", "<robot>" + link("a") + "</robot>", r"no 'name' attribute"),
    ("no links", '<robot name="r"/>', r"has no <link>"),
    ("missing child link", robot(link("a"), joint("j", "a", "b")),
     r"joint 'j': child link 'b' is not defined"),
    ("missing parent link", robot(link("b"), joint("j", "a", "b")),
     r"joint 'j': parent link 'a' is not defined"),
    ("link twice", robot(link("a"), link("a")), r"link 'a' is defined twice"),
    ("joint twice", robot(*AB, joint("j", "a", "b"), joint("j", "a", "b")),
     r"joint 'j' is defined twice"),
    ("cycle without root", robot(*AB, joint("j", "a", "b"), joint("k", "b", "a")),
     r"cycle \(no root link\)"),
    ("cycle beside a root", robot(link("r"), *AB, joint("j", "a", "b"), joint("k", "b", "a")),
     r"cycle through \['a', 'b'\]"),
    ("two parents", robot(link("r"), *AB, joint("i", "r", "a"), joint("j", "a", "b"),
                          joint("k", "b", "a")),
     r"link 'a' has two parent joints: 'i' and 'k'"),
    ("two roots", robot(*AB), r"expected one root link, got 2: \['a', 'b'\]"),
    ("floating joint", robot(*AB, joint("j", "a", "b", "floating", axis="")),
     r"joint 'j': floating joints are not supported"),
    ("planar joint", robot(*AB, joint("j", "a", "b", "planar")),
     r"joint 'j': planar joints are not supported"),
    ("unknown joint type", robot(*AB, joint("j", "a", "b", "screw")), r"unknown type 'screw'"),
    ("zero axis", robot(*AB, joint("j", "a", "b", axis='<axis xyz="0 0 0"/>')),
     r"joint 'j': expected a finite non-zero axis"),
    ("NaN axis", robot(*AB, joint("j", "a", "b", axis='<axis xyz="nan 0 1"/>')),
     r"joint 'j': expected a finite non-zero axis"),
    ("NaN in origin xyz", robot(*AB, joint("j", "a", "b", origin='<origin xyz="0 nan 0"/>')),
     r"joint 'j': origin has a non-finite value"),
    ("inf in origin rpy", robot(*AB, joint("j", "a", "b", origin='<origin rpy="inf 0 0"/>')),
     r"joint 'j': origin has a non-finite value"),
    ("short origin", robot(*AB, joint("j", "a", "b", origin='<origin xyz="1 0"/>')),
     r"joint 'j': expected 3 numbers in <origin xyz=...>, got '1 0' \(line \d+\)"),
    ("xacro property", '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">'
     '<xacro:property name="l" value="1"/>' + link("a") + "</robot>",
     r"unexpanded xacro at line 1 \(<property>\); run xacro first"),
    ("xacro expression", robot(*AB, joint("j", "a", "b", origin='<origin xyz="${l} 0 0"/>')),
     r"unexpanded xacro .*\(<origin>\)"),
    ("mimic of an unknown joint", robot(*AB, joint("j", "a", "b",
                                                   extra='<mimic joint="nope"/>')),
     r"joint 'j': mimics 'nope', which is not a moving joint of the chain a -> b"),
    ("mimic of a mimic", robot(*serial(3)).replace(
        '<child link="l2"/>', '<child link="l2"/><mimic joint="j1"/>').replace(
        '<child link="l3"/>', '<child link="l3"/><mimic joint="j2"/>'),
     r"joint 'j3': mimics 'j2', which is itself a mimic joint"),
    ("limits reversed",
     robot(*AB, joint("j", "a", "b").replace('lower="-1" upper="1"', 'lower="1" upper="-1"')),
     r"joint 'j': limit lower 1.0 > upper -1.0"),
    ("negative mass", robot(link("a", '<inertial><mass value="-1"/></inertial>')),
     r"link 'a': expected a finite mass >= 0, got -1.0"),
    ("inertia not physical",
     robot(link("a", '<inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" '
                     'iyz="0" izz="3"/></inertial>')),
     r"link 'a': inertia violates the triangle inequality"),
    ("inertia not positive",
     robot(link("a", '<inertial><mass value="1"/><inertia ixx="-1" ixy="0" ixz="0" iyy="1" '
                     'iyz="0" izz="1"/></inertial>')),
     r"link 'a': inertia tensor is not positive semi-definite"),
    ("several leaves, no tip", robot(link("a"), link("b"), link("c"), joint("j", "a", "b"),
                                     joint("k", "a", "c")),
     r"tip_link: the tree below 'a' has 2 leaves, choose one: \['b', 'c'\]"),
]
WRITTEN_OUT = [bad_match("written_" + label.replace(" ", "_"), xml, pattern)
               for label, xml, pattern in WRITTEN_OUT_CASES]

#: Every case, in one list: what the library and the node are both checked against.
URDF_CORPUS = ON_THE_TWO_LINK_ARM + MISREAD_BY_PARSERS + WRITTEN_OUT
