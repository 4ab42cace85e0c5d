"""Reading robot descriptions: what the URDF checks and the parser see, size, files, xacro.

The first half is :func:`manip_dynamics.model.Model.from_urdf`'s reading of XML text
(issue 17 items 1, 2 and 5, issue 12's messages); the second half
:func:`manip_dynamics.description.read_description` (files, ``package://`` and ``file://``
URIs, xacro with arguments) and the shipped ``config/puma560.urdf.xacro``.
"""

import pathlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from manip_dynamics.model import Model, ModelError

PACKAGE = pathlib.Path(__file__).resolve().parents[1]
CONFIG = PACKAGE / "config"
PUMA = (CONFIG / "puma560.urdf").read_text()
PUMA_MODEL = Model.from_urdf(PUMA, tip_link="tool0")

LINK2_INERTIA = '<inertia ixx="0.13" ixy="0" ixz="0" iyy="0.524" iyz="0" izz="0.539"/>'
LINK2_MASS = '<mass value="17.4"/>'


def edit(xml, old, new):
    """Return ``xml`` with the one ``old`` replaced by ``new`` (``old`` must be there once)."""
    assert xml.count(old) == 1, old
    return xml.replace(old, new)


def with_doctype(xml, subset):
    """Return ``xml`` with ``<!DOCTYPE robot [subset]>`` after its XML declaration."""
    declaration, rest = xml.split("\n", 1)
    assert declaration.startswith("<?xml")
    return f"{declaration}\n<!DOCTYPE robot [{subset}]>\n{rest}"


# ============================================================ entities (issue 17.1)

@pytest.mark.parametrize("entity, old, value", [
    ("inr", LINK2_INERTIA, '<inertia ixx="0.13"/>'),   # an <inertia> without its products
    ("m", LINK2_MASS, "<mass/>"),                        # a <mass> without a value
], ids=["inertia_entity", "mass_entity"])
def test_a_doctype_declaring_entities_is_refused(entity, old, value):
    """Issue 17.1: yourdfpy expanded these and filled in defaults the checks never saw."""
    xml = with_doctype(edit(PUMA, old, f"&{entity};"), f"<!ENTITY {entity} '{value}'>")
    with pytest.raises(ModelError) as raised:
        Model.from_urdf(xml, tip_link="tool0")
    message = str(raised.value)
    assert message.startswith("robot_description: the DOCTYPE declares XML entities "
                              f"(['{entity}'])"), message
    assert "URDF needs no DTD" in message


def test_the_same_edits_without_an_entity_are_refused_naming_the_link():
    with pytest.raises(ModelError, match=r"link 'link2': <inertia> has no 'ixy'"):
        Model.from_urdf(edit(PUMA, LINK2_INERTIA, '<inertia ixx="0.13"/>'), tip_link="tool0")
    with pytest.raises(ModelError, match=r"link 'link2': <mass> has no 'value'"):
        Model.from_urdf(edit(PUMA, LINK2_MASS, "<mass/>"), tip_link="tool0")


def test_an_unused_entity_declaration_is_refused_too():
    xml = with_doctype(PUMA, '<!ENTITY unused "0.13">')
    with pytest.raises(ModelError, match=r"DOCTYPE declares XML entities \(\['unused'\]\)"):
        Model.from_urdf(xml, tip_link="tool0")


def test_an_entity_in_an_attribute_is_refused():
    xml = with_doctype(edit(PUMA, 'ixx="0.13"', 'ixx="&v;"'), '<!ENTITY v "1.13">')
    with pytest.raises(ModelError, match=r"DOCTYPE declares XML entities \(\['v'\]\)"):
        Model.from_urdf(xml, tip_link="tool0")


def test_a_doctype_without_entities_is_accepted():
    for xml in (with_doctype(PUMA, ""), PUMA.replace("<robot", "<!DOCTYPE robot>\n<robot", 1)):
        model = Model.from_urdf(xml, tip_link="tool0")
        np.testing.assert_array_equal(model.inertia_origin, PUMA_MODEL.inertia_origin)


def test_what_the_checks_pass_the_parser_reads_the_same():
    """A comment too big for a default parser once made yourdfpy re-read in recover mode."""
    big = edit(PUMA, "</robot>", "<!-- " + "x" * (11 * 2 ** 20) + " --></robot>")
    model = Model.from_urdf(big, tip_link="tool0")
    np.testing.assert_array_equal(model.mass, PUMA_MODEL.mass)
    np.testing.assert_array_equal(model.origins, PUMA_MODEL.origins)


# ====================================================== inertial without mass (17.2)

def test_an_inertial_without_mass_is_refused_naming_the_link():
    with pytest.raises(ModelError) as raised:
        Model.from_urdf(edit(PUMA, LINK2_MASS, ""), tip_link="tool0")
    assert str(raised.value).startswith("link 'link2': <inertial> has no <mass> (line 56)")


def test_an_inertial_with_only_a_mass_is_accepted_as_a_point_mass():
    """A missing <inertia> is zero moments about the centre of mass (unchanged)."""
    xml = edit(PUMA, LINK2_INERTIA, "")
    model = Model.from_urdf(xml, tip_link="tool0")
    assert model.mass[2] == PUMA_MODEL.mass[2]


def test_an_inertial_with_two_masses_is_refused():
    with pytest.raises(ModelError, match=r"link 'link2': <inertial> has 2 <mass> elements"):
        Model.from_urdf(edit(PUMA, LINK2_MASS, LINK2_MASS * 2), tip_link="tool0")


# ========================================================= issue 12: the messages

def test_leading_whitespace_before_the_xml_declaration_is_accepted():
    for prefix in ("\n", "  \n\t", "\r\n"):
        model = Model.from_urdf(prefix + PUMA, tip_link="tool0")
        np.testing.assert_array_equal(model.origins, PUMA_MODEL.origins)
    model = Model.from_urdf((" \n" + PUMA).encode(), tip_link="tool0")
    assert model.joint_names == PUMA_MODEL.joint_names


@pytest.mark.parametrize("text", [
    "/opt/ros/jazzy/share/robot/urdf/robot.urdf",
    "  config/puma560.urdf\n",
    "package://manip_dynamics/config/puma560.urdf",
    "file:///tmp/robot.urdf.xacro",
    "robot.urdf",
])
def test_a_file_path_where_xml_is_expected_is_named_as_such(text):
    with pytest.raises(ModelError) as raised:
        Model.from_urdf(text)
    assert str(raised.value) == (
        f"robot_description: expected URDF XML, got {text.strip()!r}, which looks like a file "
        f"path: use robot_description_file")


def test_text_that_is_neither_xml_nor_a_path_is_still_not_well_formed():
    with pytest.raises(ModelError, match="not well-formed XML: Start tag expected"):
        Model.from_urdf("this is not xml")


# ============================================================ size (issue 17.5)

def test_a_description_above_the_limit_is_refused_with_size_limit_and_parameter():
    from manip_dynamics.model import MAX_DESCRIPTION_BYTES

    assert MAX_DESCRIPTION_BYTES == 32 * 2 ** 20
    limit = len(PUMA.encode()) - 1
    with pytest.raises(ModelError) as raised:
        Model.from_urdf(PUMA, tip_link="tool0", max_bytes=limit)
    assert str(raised.value) == (
        f"robot_description: {len(PUMA.encode())} bytes, above the limit of {limit} bytes "
        f"(raise the parameter max_description_bytes to accept it)")
    assert Model.from_urdf(PUMA, tip_link="tool0", max_bytes=limit + 1).n == 6


def test_the_default_limit_refuses_a_description_above_32_mib():
    from manip_dynamics.model import MAX_DESCRIPTION_BYTES

    big = "<!--" + " " * MAX_DESCRIPTION_BYTES + "-->"
    with pytest.raises(ModelError, match=rf"robot_description: {len(big)} bytes, above the "
                       rf"limit of {MAX_DESCRIPTION_BYTES} bytes"):
        Model.from_urdf(big)


def test_the_limit_counts_utf8_bytes_not_characters():
    xml = edit(PUMA, "</robot>", "<!-- " + "é" * 100 + " --></robot>")
    size = len(xml.encode())
    with pytest.raises(ModelError, match=rf"robot_description: {size} bytes"):
        Model.from_urdf(xml, tip_link="tool0", max_bytes=size - 50)


@pytest.mark.parametrize("bad", [0, -1, 1.5, "big", None, True])
def test_a_bad_limit_is_refused(bad):
    with pytest.raises(ValueError, match=r"max_bytes: expected a positive integer"):
        Model.from_urdf(PUMA, tip_link="tool0", max_bytes=bad)


MEMORY_PROBE = textwrap.dedent("""
    import gc, sys
    sys.path.insert(0, sys.argv[1])
    from manip_dynamics.model import Model, ModelError

    def status_mb(key):
        with open("/proc/self/status") as f:
            return next(int(l.split()[1]) for l in f if l.startswith(key)) / 1024

    puma = open(sys.argv[2]).read()
    piece = ('<link name="x{k}"><inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" '
             'ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial></link><joint name="x{k}_j" '
             'type="fixed"><parent link="link3"/><child link="x{k}"/>'
             '<origin xyz="0 0 0.1" rpy="0 0 0"/></joint>')
    pieces, size = [], 0
    while size < int(sys.argv[3]) * 2 ** 20:
        pieces.append(piece.format(k=len(pieces)))
        size += len(pieces[-1])
    # Malformed at the very end: the whole document is read before the refusal.
    xml = puma.replace("</robot>", "".join(pieces) + "<link name='open'></robot>")
    del pieces
    Model.from_urdf(puma, tip_link="tool0")   # imports and first-use allocations
    gc.collect()
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # resets the peak (VmHWM) to the current RSS
    before = status_mb("VmRSS")
    try:
        Model.from_urdf(xml, tip_link="tool0")
    except ModelError as exc:
        assert "not well-formed XML" in str(exc), exc
    else:
        raise AssertionError("accepted")
    gc.collect()
    print(len(xml.encode()) / 2 ** 20, before, status_mb("VmHWM"), status_mb("VmRSS"))
""")


def test_reading_a_malformed_description_costs_a_small_multiple_of_its_size():
    """Fresh process, 20 MB of small links malformed at the end: peak RSS < 3x the input.

    Before, the whole document was one lxml tree (about 16x the input, and glibc kept it).
    """
    out = subprocess.run([sys.executable, "-c", MEMORY_PROBE, str(PACKAGE),
                          str(CONFIG / "puma560.urdf"), "20"], capture_output=True, text=True,
                         timeout=300, check=True).stdout
    size, before, peak, after = (float(v) for v in out.split())
    what = f"{size:.0f} MB: RSS {before:.0f} MB, peak {peak:.0f} MB, after {after:.0f} MB"
    assert peak - before < 3 * size, what
    assert after - before < size, what
