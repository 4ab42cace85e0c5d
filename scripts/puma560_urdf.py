#!/usr/bin/env python3
"""Write manip_dynamics/config/puma560.urdf and .urdf.xacro from the PUMA 560's parameters.

Kept for transparency: every number of the shipped URDF comes from the tables
below, with its source. The URDF and its xacro version (the same arm as a macro
with an argument ``tool_length``, default TOOL_Z: the length of tool0 along z6)
are committed too; re-run this script after changing a table (the test suite
checks that the committed files are what this script writes, and that the xacro
expands to the URDF's model):

    python3 scripts/puma560_urdf.py                  # writes both shipped files
    python3 scripts/puma560_urdf.py out.urdf         # writes the URDF somewhere else
    python3 scripts/puma560_urdf.py out.urdf.xacro   # writes the xacro somewhere else

Only the Python standard library is used.

Sources
-------
* Kinematics: the standard (distal) Denavit-Hartenberg table of the Unimation
  PUMA 560 as used by R. Paul and by P. Corke's Robotics Toolbox (mdl_puma560,
  "params of 8/95"; d3 = 150.05 mm after Lee and Armstrong et al.).
* Inertia: B. Armstrong, O. Khatib, J. Burdick, "The explicit dynamic model and
  inertial parameters of the PUMA 560 arm", IEEE ICRA 1986, as re-expressed in
  the standard DH link frames by Corke's mdl_puma560 (see also P. Corke,
  B. Armstrong-Helouvry, "A search for consensus among model parameters
  reported for the PUMA 560 robot", IEEE ICRA 1994).
* Joint ranges: the toolbox's qlim, from Wang & Chen, IEEE Trans. Robotics and
  Automation 7(4), 1991.

Frames (lengths in m, angles in rad)
------------------------------------
Standard DH: frame i sits on joint i+1's axis and
``T_i = T_{i-1} · Rot_z(q_i) · Trans_z(d_i) · Trans_x(a_i) · Rot_x(alpha_i)``,
with T_0 = base_link (the shoulder: the point where the axes of joints 1 and 2
meet, z up along joint 1). In a URDF a revolute joint turns its child link
about an axis through the child's origin, so a link frame must lie on its own
joint's axis. DH frame i does when a_i = 0 (links 1, 4, 5, 6), not for links
2 and 3. Hence the one rule used for every link:

    URDF frame of link i = T_i · Trans_x(-a_i)

i.e. the DH frame itself for links 1, 4, 5, 6 (so T6 = link6, and camera_link
is fixed to the DH frame 5), and for links 2 and 3 the DH frame's axes with the
origin moved back by a_i along x_i onto the joint axis. Because Trans_x and
Rot_x commute, joint i then has

    origin xyz = (a_{i-1}, 0, d_i), rpy = (alpha_i, 0, 0),
    axis = (0, sin alpha_i, cos alpha_i)    (z_{i-1} seen from link i),

and a centre of mass r_i given in DH frame i is at r_i + (a_i, 0, 0) in the
URDF link frame (same axes, so the inertia tensor is unchanged).

Extra frames (ours, chosen for the demo):

* tool0, fixed to link6: T6 · Trans_z(0.08). A 0.08 m tool along the approach
  axis z6.
* camera_link, fixed to link5 (DH frame 5, which does not turn with joint 6):
  position (0.05, 0, 0.10) and rotation columns x = -z5, y = -y5, z = -x5.
  A wrist camera 5 cm to the side of the tool axis and 10 cm out along it,
  looking across the axis (optical convention: z is the viewing direction,
  x right, y down in the image) at a point 2 cm beyond the tool tip. This is
  the lecture notes' camera-on-link-5 example in centimetres: CAM has the
  notes' rotation and p = (5, 0, 10) cm, and at q6 = pi/2 the pose of tool0
  in link5 is the notes' A6 (Rot_z(90 deg), p_z = 8 cm).

The tree has two leaves (tool0 and camera_link), so whoever loads it names the
tip: ``Model.from_urdf(xml, tip_link="tool0")``; the node's config sets
tip_link: tool0.
"""

import math
import os
import sys

PI = math.pi
HALF_PI = math.pi / 2

# --- Standard DH table (Corke's mdl_puma560) ----------------------------------------
#: link twist alpha_i [rad]
ALPHA = [HALF_PI, 0.0, -HALF_PI, HALF_PI, -HALF_PI, 0.0]
#: link length a_i [m]
A = [0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0]
#: link offset d_i [m]
D = [0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0]

# --- Inertial parameters (Armstrong, Khatib, Burdick 1986, as tabulated by Corke) ----
# All in the DH link frame i: mass [kg], centre of mass r [m], and the inertia about the
# centre of mass in DH-frame axes [kg m^2], principal (no products of inertia).
#: link mass m_i [kg]. Link 1 has none in the source: its centre of mass is on joint 1's axis,
#: so its mass enters no joint torque.
MASS = [0.0, 17.4, 4.8, 0.82, 0.34, 0.09]
#: centre of mass r_i in DH frame i [m]
COM = [
    (0.0, 0.0, 0.0),
    (-0.3638, 0.006, 0.2275),
    (-0.0203, -0.0141, 0.070),
    (0.0, 0.019, 0.0),
    (0.0, 0.0, 0.0),
    (0.0, 0.0, 0.032),
]
#: principal moments (Ixx, Iyy, Izz) about the centre of mass, DH frame i axes [kg m^2].
#: Two changes from the table, both needed for a physically possible body (a URDF loader
#: that checks inertias refuses the table's values):
#: * link 1: the table gives only Iyy = 0.35 (y1 is joint 1's axis; Ixx = Izz = 0), which
#:   breaks the triangle inequality Iyy <= Ixx + Izz. Link 1 only ever turns about y1, a
#:   principal axis, so Ixx and Izz enter no joint torque; a flat disc Ixx = Izz = 0.175
#:   keeps 0.35 about the axis.
#: * link 3: the table's (0.066, 0.086, 0.0125) breaks Iyy <= Ixx + Izz by 0.0075. Iyy
#:   (about joints 2 and 3) and Ixx are kept; Izz, the small moment about the forearm's own
#:   axis, is raised to 0.020, the smallest value that satisfies the inequality (a body
#:   flat in its x-z plane).
INERTIA = [
    (0.175, 0.35, 0.175),
    (0.13, 0.524, 0.539),
    (0.066, 0.086, 0.020),
    (1.8e-3, 1.3e-3, 1.8e-3),
    (0.3e-3, 0.4e-3, 0.3e-3),
    (0.15e-3, 0.15e-3, 0.04e-3),
]

# --- Joint ranges [deg] (the toolbox's qlim) --------------------------------------------
LIMITS_DEG = [(-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266)]
# URDF needs effort [N m] and velocity [rad/s] limits. They are NOT in the sources above and
# the library uses them as limits only, never in the dynamics: nominal round values, the
# effort well above the gravity torques (about 32 N m at joint 2) of the bare arm.
EFFORT = [100.0, 190.0, 90.0, 25.0, 20.0, 20.0]
VELOCITY = [4.0, 4.0, 4.0, 6.0, 6.0, 6.0]

# --- Motor rotor inertia reflected to the joint, for the node's actuator_inertia ---------
# Jm [kg m^2] and gear ratio G from the same toolbox model; Jm*G^2 is not written into the
# URDF (a URDF has no place for it) but printed in a comment for the parameter YAML.
ROTOR_JM = [200e-6, 200e-6, 200e-6, 33e-6, 33e-6, 33e-6]
GEAR = [-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686]

# --- Frames of our own (see the module docstring) ---------------------------------------
TOOL_Z = 0.08
CAMERA_XYZ = (0.05, 0.0, 0.10)
CAMERA_RPY = (0.0, HALF_PI, PI)  # columns x = -z5, y = -y5, z = -x5

OUTPUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir,
                      "manip_dynamics", "config", "puma560.urdf")
XACRO_OUTPUT = OUTPUT + ".xacro"


def _num(value):
    """Format a float exactly (shortest repr), without a trailing '.0' for integers.

    A string (a xacro expression such as ``${tool_length}``) is written as it is.
    """
    if isinstance(value, str):
        return value
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


def _vec(values):
    return " ".join(_num(v) for v in values)


def _axis(alpha):
    """Return joint i's axis (0, sin alpha_i, cos alpha_i), exact for multiples of pi/2."""
    return (0.0, round(math.sin(alpha), 15) + 0.0, round(math.cos(alpha), 15) + 0.0)


def _cylinder(radius, length, xyz, rpy=(0.0, 0.0, 0.0), material="grey"):
    return (f'    <visual>\n'
            f'      <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>\n'
            f'      <geometry><cylinder radius="{_num(radius)}" length="{_num(length)}"/>'
            f'</geometry>\n'
            f'      <material name="{material}"/>\n'
            f'    </visual>\n')


# Simple visuals only (no meshes): a cylinder along each link, in the URDF link frame.
_ALONG_X = (0.0, HALF_PI, 0.0)
_ALONG_Y = (HALF_PI, 0.0, 0.0)
VISUALS = {
    "base_link": _cylinder(0.09, 0.60, (0.0, 0.0, -0.30), material="dark"),
    "link1": _cylinder(0.08, 0.20, (0.0, 0.0, D[2] / 2)),
    "link2": _cylinder(0.06, A[1], (A[1] / 2, 0.0, D[2]), _ALONG_X),
    "link3": _cylinder(0.04, D[3], (A[2], 0.0, D[3] / 2)),
    "link4": _cylinder(0.035, 0.08, (0.0, 0.0, 0.0), _ALONG_Y),
    "link5": _cylinder(0.03, 0.06, (0.0, 0.0, 0.0)),
}


def _tool_visual(length, half_length):
    """Link6's visual: the tool, a cylinder from T6 to tool0 (numbers or xacro expressions)."""
    return _cylinder(0.02, length, (0.0, 0.0, half_length), material="orange")


def _inertial(i):
    """Return the <inertial> of link i+1 (0-based i): the DH-frame com shifted by a_i along x."""
    com = (COM[i][0] + A[i], COM[i][1], COM[i][2])
    ixx, iyy, izz = INERTIA[i]
    return (f'    <inertial>\n'
            f'      <origin xyz="{_vec(com)}" rpy="0 0 0"/>\n'
            f'      <mass value="{_num(MASS[i])}"/>\n'
            f'      <inertia ixx="{_num(ixx)}" ixy="0" ixz="0" iyy="{_num(iyy)}" iyz="0" '
            f'izz="{_num(izz)}"/>\n'
            f'    </inertial>\n')


def _link(name, body=""):
    return f'  <link name="{name}">\n{body}  </link>\n' if body else f'  <link name="{name}"/>\n'


def _revolute(i):
    """Return the <joint> of joint i+1 (0-based i), from link i (base_link for i = 0)."""
    parent = "base_link" if i == 0 else f"link{i}"
    xyz = (A[i - 1] if i > 0 else 0.0, 0.0, D[i])
    lower, upper = (math.radians(v) for v in LIMITS_DEG[i])
    return (f'  <joint name="joint{i + 1}" type="revolute">\n'
            f'    <parent link="{parent}"/>\n'
            f'    <child link="link{i + 1}"/>\n'
            f'    <origin xyz="{_vec(xyz)}" rpy="{_vec((ALPHA[i], 0.0, 0.0))}"/>\n'
            f'    <axis xyz="{_vec(_axis(ALPHA[i]))}"/>\n'
            f'    <limit lower="{_num(lower)}" upper="{_num(upper)}" '
            f'effort="{_num(EFFORT[i])}" velocity="{_num(VELOCITY[i])}"/>\n'
            f'  </joint>\n')


def _fixed(name, parent, child, xyz, rpy):
    return (f'  <joint name="{name}" type="fixed">\n'
            f'    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n'
            f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>\n'
            f'  </joint>\n')


def rotor_inertia():
    """Return the six rotor inertias reflected to the joints, Jm*G^2 [kg m^2]."""
    return [jm * g * g for jm, g in zip(ROTOR_JM, GEAR)]


def _comment_lines():
    """Return the shipped files' header comment after its first line (sources, frames)."""
    rotor = ", ".join(f"{v:.4f}" for v in rotor_inertia())
    return (
        '     this file. Kinematics: standard DH table of P. Corke\'s Robotics Toolbox\n'
        '     (mdl_puma560). Inertia: Armstrong, Khatib and Burdick (1986) as tabulated there;\n'
        '     link 1 and link 3 inertias made physically possible (see the script).\n'
        '     Link frames: link i = DH frame i moved by -a_i along its x (DH frame i itself\n'
        '     for links 1, 4, 5, 6; link6 = T6). base_link = DH frame 0 at the shoulder.\n'
        f'     tool0 = T6 * Trans_z({{tool}}). camera_link is fixed to link5 (DH frame 5) at\n'
        '     (0.05, 0, 0.10), axes x = -z5, y = -y5, z = -x5 (optical: z = view direction).\n'
        '     Two leaves (tool0, camera_link): set tip_link to tool0.\n'
        f'     Rotor inertia at the joints, Jm*G^2 (same toolbox model), for actuator_inertia:\n'
        f'     [{rotor}] kg m^2. -->\n')


_MATERIALS = (
    '  <material name="grey"><color rgba="0.7 0.7 0.72 1"/></material>\n'
    '  <material name="dark"><color rgba="0.25 0.25 0.28 1"/></material>\n'
    '  <material name="orange"><color rgba="0.95 0.5 0.1 1"/></material>\n')


def _arm(tool, half_tool):
    """Return the links and joints, tool0 at ``tool`` along z6 (a number or an expression)."""
    visuals = dict(VISUALS, link6=_tool_visual(tool, half_tool))
    parts = [_link("base_link", visuals["base_link"])]
    for i in range(6):
        name = f"link{i + 1}"
        parts.append(_revolute(i))
        parts.append(_link(name, visuals[name] + _inertial(i)))
    parts.append(_fixed("tool0_joint", "link6", "tool0", (0.0, 0.0, tool), (0.0, 0.0, 0.0)))
    parts.append(_link("tool0"))
    parts.append(_fixed("camera_joint", "link5", "camera_link", CAMERA_XYZ, CAMERA_RPY))
    camera_visual = (
        '    <visual>\n'
        '      <origin xyz="0 0 -0.015" rpy="0 0 0"/>\n'
        '      <geometry><box size="0.03 0.03 0.03"/></geometry>\n'
        '      <material name="dark"/>\n'
        '    </visual>\n')
    parts.append(_link("camera_link", camera_visual))
    return "".join(parts)


def urdf_text():
    """Return the URDF of the PUMA 560 as a string (what main() writes)."""
    header = (
        '<?xml version="1.0"?>\n'
        '<!-- Unimation PUMA 560, generated by scripts/puma560_urdf.py: edit that script, not\n'
        + _comment_lines().format(tool=_num(TOOL_Z))
        + '<robot name="puma560">\n' + _MATERIALS)
    return header + _arm(TOOL_Z, TOOL_Z / 2) + "</robot>\n"


def xacro_text():
    """Return the xacro version of the URDF: the arm as a macro, argument tool_length [m].

    With the default argument it expands to the URDF's model (the test suite checks it).
    """
    header = (
        '<?xml version="1.0"?>\n'
        '<!-- Unimation PUMA 560 as a xacro macro, generated by scripts/puma560_urdf.py with\n'
        '     config/puma560.urdf from the same tables: edit that script, not\n'
        + _comment_lines().format(tool="tool_length")
        + '<!-- Argument tool_length [m]: tool0 along z6 from T6 (default the URDF\'s '
        + f'{_num(TOOL_Z)}).\n'
        '     xacro puma560.urdf.xacro tool_length:=0.1 -->\n'
        '<robot name="puma560" xmlns:xacro="http://www.ros.org/wiki/xacro">\n'
        f'  <xacro:arg name="tool_length" default="{_num(TOOL_Z)}"/>\n' + _MATERIALS
        + '  <xacro:macro name="puma560" params="tool_length">\n')
    arm = "".join("  " + line if line.strip() else line
                  for line in _arm("${tool_length}", "${tool_length / 2}").splitlines(True))
    return (header + arm + '  </xacro:macro>\n'
            '  <xacro:puma560 tool_length="$(arg tool_length)"/>\n</robot>\n')


def main(argv):
    """Write the URDF (or the xacro, for a name ending in .xacro) to argv[1], or both shipped."""
    if len(argv) > 1:
        outputs = [(argv[1], xacro_text if argv[1].endswith(".xacro") else urdf_text)]
    else:
        outputs = [(os.path.normpath(OUTPUT), urdf_text),
                   (os.path.normpath(XACRO_OUTPUT), xacro_text)]
    for path, text in outputs:
        with open(path, "w", encoding="utf-8") as out:
            out.write(text())
        print(f"wrote {path}")


if __name__ == "__main__":
    main(sys.argv)
