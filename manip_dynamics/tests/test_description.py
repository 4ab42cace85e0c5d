"""Reading robot descriptions: what the URDF checks and the parser see, size, files, xacro.

The first half is :func:`manip_dynamics.model.Model.from_urdf`'s reading of XML text
(issue 17 items 1, 2 and 5, issue 12's messages); the second half
:func:`manip_dynamics.description.read_description` (files, ``package://`` and ``file://``
URIs, xacro with arguments) and the shipped ``config/puma560.urdf.xacro``.
"""

import os
import pathlib
import subprocess
import sys
import textwrap
import time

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
    assert message.startswith("description: the DOCTYPE declares XML entities "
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
        f"description: expected URDF XML, got {text.strip()!r}, which looks like a file "
        f"path: read the file with manip_dynamics.description.read_description")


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
        f"description: {len(PUMA.encode())} bytes, above the limit of {limit} bytes "
        f"(raise max_bytes to accept it)")
    assert Model.from_urdf(PUMA, tip_link="tool0", max_bytes=limit + 1).n == 6


def test_the_default_limit_refuses_a_description_above_32_mib():
    from manip_dynamics.model import MAX_DESCRIPTION_BYTES

    big = "<!--" + " " * MAX_DESCRIPTION_BYTES + "-->"
    with pytest.raises(ModelError, match=rf"description: {len(big)} bytes, above the "
                       rf"limit of {MAX_DESCRIPTION_BYTES} bytes"):
        Model.from_urdf(big)


def test_the_limit_counts_utf8_bytes_not_characters():
    xml = edit(PUMA, "</robot>", "<!-- " + "é" * 100 + " --></robot>")
    size = len(xml.encode())
    with pytest.raises(ModelError, match=rf"description: {size} bytes"):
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


# ================================================= read_description (issues 12, 18)

XACRO = CONFIG / "puma560.urdf.xacro"
XACRO_NS = 'xmlns:xacro="http://www.ros.org/wiki/xacro"'


def share_directory():
    from ament_index_python.packages import get_package_share_directory

    return pathlib.Path(get_package_share_directory("manip_dynamics"))


@pytest.fixture
def tmp_path(readable_dir):
    """Every test here writes into conftest's ``readable_dir`` (xacro's user can read it)."""
    return readable_dir


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def arrays(model):
    """Every array and frame of a model, by name, for comparisons that name what differs."""
    out = {name: getattr(model, name) for name in (
        "origins", "axes", "prismatic", "q_index", "multiplier", "offset", "lower", "upper",
        "velocity_limit", "effort_limit", "mass", "first_moment", "inertia_origin")}
    out.update({f"frame {name}": (frame.body, frame.offset)
                for name, frame in model.frames.items()})
    return out


def assert_same_model(model, reference, but=()):
    assert model.joint_names == reference.joint_names
    assert sorted(model.frames) == sorted(reference.frames)
    mine, theirs = arrays(model), arrays(reference)
    for name in mine:
        if name in but:
            continue
        if name.startswith("frame "):
            assert mine[name][0] == theirs[name][0], name
            np.testing.assert_array_equal(mine[name][1], theirs[name][1], err_msg=name)
        else:
            np.testing.assert_array_equal(mine[name], theirs[name], err_msg=name)


@pytest.mark.parametrize("how", ["absolute", "relative", "file_uri", "package_uri"])
def test_a_urdf_file_is_read_by_path_and_by_uri(how, monkeypatch):
    from manip_dynamics.description import read_description

    path = CONFIG / "puma560.urdf"
    monkeypatch.chdir(PACKAGE)
    location = {"absolute": str(path), "relative": "config/puma560.urdf",
                "file_uri": path.as_uri(),
                "package_uri": "package://manip_dynamics/config/puma560.urdf"}[how]
    xml, resolved = read_description(location)
    assert xml == PUMA
    expected = share_directory() / "config" / "puma560.urdf" if how == "package_uri" else path
    assert resolved == str(expected)


def test_a_missing_file_is_refused_with_its_path_and_the_reason(tmp_path):
    from manip_dynamics.description import read_description

    missing = tmp_path / "nothing.urdf"
    with pytest.raises(ValueError) as raised:
        read_description(str(missing))
    assert str(raised.value) == (f"location {str(missing)!r}: cannot read it: "
                                 f"No such file or directory")
    with pytest.raises(ValueError, match=r"cannot read it: Is a directory"):
        read_description(str(tmp_path))
    with pytest.raises(ValueError, match=rf"{missing.as_uri()!r} \({missing}\): cannot read "
                       rf"it: No such file"):
        read_description(missing.as_uri())


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files whatever their mode")
def test_an_unreadable_file_is_refused(tmp_path):
    from manip_dynamics.description import read_description

    path = write(tmp_path, "locked.urdf", PUMA)
    path.chmod(0)
    with pytest.raises(ValueError, match=r"cannot read it: Permission denied"):
        read_description(str(path))


@pytest.mark.parametrize("location, words", [
    ("package://no_such_package/urdf/robot.urdf",
     "location 'package://no_such_package/urdf/robot.urdf': package "
     "'no_such_package' is not in the ament index"),
    ("package://manip_dynamics", "location: expected package://PACKAGE/path"),
    ("package://manip_dynamics/config/none.urdf", "cannot read it: No such file or directory"),
    ("http://example.com/robot.urdf",
     "location: expected a path, file:// or package:// URI, got "
     "'http://example.com/robot.urdf'"),
    ("file://otherhost/robot.urdf", "expected a file:// URI on this host"),
    ("", "location: expected a path, file:// or package:// URI, got ''"),
])
def test_bad_locations_are_refused_naming_them(location, words):
    from manip_dynamics.description import read_description

    with pytest.raises(ValueError) as raised:
        read_description(location)
    assert words in str(raised.value)


def test_a_file_above_the_limit_is_refused_before_it_is_read(tmp_path):
    """A sparse 64 GiB file: reading it would take minutes and all the memory."""
    from manip_dynamics.description import read_description

    path = tmp_path / "huge.urdf"
    with open(path, "wb") as f:
        f.truncate(64 * 2 ** 30)
    with pytest.raises(ValueError) as raised:
        read_description(str(path))
    assert str(raised.value) == (
        f"location {str(path)!r}: {64 * 2 ** 30} bytes, above the limit of "
        f"{32 * 2 ** 20} bytes (raise max_bytes to accept it)")
    small = write(tmp_path, "small.urdf", PUMA)
    with pytest.raises(ValueError, match=r"bytes, above the limit of 100 bytes"):
        read_description(str(small), max_bytes=100)


def test_a_file_that_is_not_utf8_is_refused(tmp_path):
    from manip_dynamics.description import read_description

    path = tmp_path / "latin1.urdf"
    path.write_bytes(PUMA.replace("Unimation", "Unimation \xe9").encode("latin-1"))
    with pytest.raises(ValueError, match=r"not UTF-8 text \(invalid continuation byte at "
                                         r"byte \d+\)"):
        read_description(str(path))


# --------------------------------------------------------------------------- xacro

def test_the_committed_xacro_is_what_the_generator_writes():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "puma560_urdf", PACKAGE.parent / "scripts" / "puma560_urdf.py")
    generator = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generator)
    assert generator.xacro_text() == XACRO.read_text(), "re-run scripts/puma560_urdf.py"


def test_the_xacro_with_default_arguments_is_the_urdf_model():
    from manip_dynamics.description import read_description

    xml, resolved = read_description(str(XACRO))
    assert resolved == str(XACRO)
    assert_same_model(Model.from_urdf(xml, tip_link="tool0"), PUMA_MODEL)


def test_the_xacro_tool_length_moves_tool0_only():
    from manip_dynamics.description import read_description

    xml, _ = read_description("package://manip_dynamics/config/puma560.urdf.xacro",
                              ["tool_length:=0.1"])
    model = Model.from_urdf(xml, tip_link="tool0")
    assert_same_model(model, PUMA_MODEL, but={"frame tool0"})
    offset = model.frames["tool0"].offset
    assert model.frames["tool0"].body == PUMA_MODEL.frames["tool0"].body == 6
    np.testing.assert_array_equal(offset[:3, :3], np.eye(3))
    np.testing.assert_allclose(offset[:3, 3], [0.0, 0.0, 0.1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(PUMA_MODEL.frames["tool0"].offset[:3, 3], [0.0, 0.0, 0.08],
                               rtol=0, atol=1e-15)


def test_repeated_expansions_are_independent():
    """xacro keeps module state (and writes defaults into the mapping it is given)."""
    from manip_dynamics.description import read_description

    def tool_z(arguments):
        xml, _ = read_description(str(XACRO), arguments)
        return Model.from_urdf(xml, tip_link="tool0").frames["tool0"].offset[2, 3]

    arguments = ["tool_length:=0.1"]
    assert tool_z(arguments) == 0.1
    assert tool_z(()) == 0.08
    assert arguments == ["tool_length:=0.1"]
    with pytest.raises(ValueError):
        read_description(str(XACRO), ["tool_length:=${1/0}"])
    assert tool_z(()) == 0.08
    assert tool_z(["tool_length:=0.25"]) == 0.25


def test_find_resolves_through_the_ament_index(tmp_path):
    from manip_dynamics.description import read_description

    path = write(tmp_path, "wrapped.urdf.xacro", (
        f'<robot name="puma560" {XACRO_NS}>'
        '<xacro:include filename="$(find manip_dynamics)/config/puma560.urdf.xacro"/>'
        '</robot>'))
    xml, _ = read_description(str(path), ["tool_length:=0.08"])
    assert_same_model(Model.from_urdf(xml, tip_link="tool0"), PUMA_MODEL)
    share = write(tmp_path, "share.urdf.xacro", (
        f'<robot name="r" {XACRO_NS}><link name="a"><visual><geometry>'
        '<mesh filename="file://$(find manip_dynamics)/meshes/a.stl"/></geometry></visual>'
        '</link></robot>'))
    xml, _ = read_description(str(share))
    assert f'"file://{share_directory()}/meshes/a.stl"' in xml


XACRO_ERRORS = [
    ("unknown_macro", f'<robot name="r" {XACRO_NS}><xacro:nomacro/></robot>', (),
     "xacro: unknown macro name: xacro:nomacro"),
    ("missing_argument", f'<robot name="r" {XACRO_NS}><link name="$(arg side)"/></robot>',
     (), "xacro: Undefined substitution argument side"),
    ("find_unknown_package", f'<robot name="r" {XACRO_NS}><link name="a"><visual><geometry>'
     '<mesh filename="$(find no_such_package)/a.stl"/></geometry></visual></link></robot>',
     (), "xacro: PackageNotFoundError: \"package 'no_such_package' not found, searching: "),
    ("not_well_formed", f'<robot name="r" {XACRO_NS}><link name="a"></robot>', (),
     "xacro: mismatched tag: line 1"),
    ("bad_expression", f'<robot name="r" {XACRO_NS}><link name="${{1/0}}"/></robot>', (),
     "xacro: division by zero when evaluating expression '1/0'"),
    ("missing_include", f'<robot name="r" {XACRO_NS}><xacro:include filename="nope.xacro"/>'
     '</robot>', (), "xacro: No such file or directory: "),
]


@pytest.mark.parametrize("name, text, arguments, words", XACRO_ERRORS,
                         ids=[case[0] for case in XACRO_ERRORS])
def test_xacro_errors_are_refused_with_the_file_and_xacros_message(
        tmp_path, capfd, name, text, arguments, words):
    from manip_dynamics.description import read_description

    path = write(tmp_path, f"{name}.urdf.xacro", text)
    with pytest.raises(ValueError) as raised:
        read_description(str(path), arguments)
    message = str(raised.value)
    assert message.startswith(f"location {str(path)!r}: xacro: "), message
    assert words in message
    out, err = capfd.readouterr()
    assert (out, err) == ("", "")


def test_xacro_warnings_go_to_the_callback_not_stderr(tmp_path, capfd):
    from manip_dynamics.description import read_description

    path = write(tmp_path, "warns.urdf.xacro", (
        f'<robot name="r" {XACRO_NS}><xacro:property name="pi" value="3"/>'
        '<link name="a"/></robot>'))
    warnings = []
    xml, _ = read_description(str(path), warn=warnings.append)
    assert Model.from_urdf(xml).n == 0
    assert len(warnings) == 1 and "redefining global symbol: pi" in warnings[0], warnings
    assert warnings[0].startswith(f"location {str(path)!r}: xacro: ")
    assert capfd.readouterr() == ("", "")


def test_an_entity_in_a_xacro_source_is_refused_before_xacro_expands_it(tmp_path):
    from manip_dynamics.description import read_description

    path = write(tmp_path, "entity.urdf.xacro", (
        "<?xml version='1.0'?><!DOCTYPE robot [<!ENTITY m '<mass/>'>]>"
        f'<robot name="r" {XACRO_NS}><link name="a"><inertial>&m;</inertial></link></robot>'))
    with pytest.raises(ValueError, match=r"entity.urdf.xacro': the DOCTYPE declares XML "
                                         r"entities \(\['m'\]\)"):
        read_description(str(path))


def test_an_expansion_above_the_limit_is_refused(tmp_path):
    from manip_dynamics.description import read_description

    path = write(tmp_path, "grows.urdf.xacro", (
        f'<robot name="r" {XACRO_NS}><xacro:macro name="links" params="n">'
        '<link name="l${n}"/><xacro:if value="${n > 0}"><xacro:links n="${n - 1}"/>'
        '</xacro:if></xacro:macro><xacro:links n="200"/></robot>'))
    size = path.stat().st_size
    xml, _ = read_description(str(path))
    assert len(xml) > 10 * size
    with pytest.raises(ValueError, match=rf"grows.urdf.xacro' expanded by xacro: more than "
                                         rf"{2 * size} bytes, the limit \(raise max_bytes"):
        read_description(str(path), max_bytes=2 * size)


@pytest.mark.parametrize("arguments, words", [
    (["tool_length=0.1"], "xacro_arguments[0]: expected 'name:=value' (a name without "
                          "spaces), got 'tool_length=0.1'"),
    (["a:=1", ":=2"], "xacro_arguments[1]: expected 'name:=value'"),
    (["a:=1", "tool length:=2"], "xacro_arguments[1]: expected 'name:=value'"),
    (["a:=1", 3], "xacro_arguments[1]: expected 'name:=value' (a name without spaces), got 3"),
    (["a:=1", "b:=2", "a:=3"], "xacro_arguments[2]: 'a' is given twice (also at index 0)"),
    ("tool_length:=0.1", "xacro_arguments: expected a list of 'name:=value' strings, got a "
                         "single str"),
])
def test_bad_xacro_arguments_are_refused_naming_the_index(arguments, words):
    from manip_dynamics.description import read_description

    with pytest.raises(ValueError) as raised:
        read_description(str(XACRO), arguments)
    assert str(raised.value) == words or str(raised.value).startswith(words)


def test_xacro_arguments_values_may_hold_anything_after_the_first_separator():
    from manip_dynamics.description import parse_xacro_arguments

    assert parse_xacro_arguments(["a:=", "b:=x:=y", "c:= 1 "]) == {
        "a": "", "b": "x:=y", "c": " 1 "}


def test_xacro_arguments_for_a_urdf_are_refused():
    from manip_dynamics.description import read_description

    with pytest.raises(ValueError, match=r"xacro_arguments: given, but location "
                                         r"'.*puma560.urdf' is not a .xacro file"):
        read_description(str(CONFIG / "puma560.urdf"), ["tool_length:=0.1"])


# ============================================ xacro runs code: the sandboxed child (issue)

AS_ROOT = pytest.mark.skipif(os.geteuid() != 0, reason="the child changes user only for root")
#: xacro's ${} reaches any class through object.__subclasses__ (its dunder filter sees
#: names, not strings), and a module's globals through a function's __globals__.
OBJECT = "python.type.mro(python.int)[-1]"
SUBCLASS = ("[c for c in python.vars(python.type)['__subclasses__'](" + OBJECT + ") "
            "if {name!r} in python.repr(c)][0]")
ESCAPE = (
    '<xacro:property name="ga" value="${python.vars(' + OBJECT + ")['__getattribute__']}\"/>"
    '<xacro:property name="popen" value="${' + SUBCLASS.format(name="subprocess.Popen")
    + '}"/><xacro:property name="wrap" value="${' + SUBCLASS.format(name="os._wrap_close")
    + '}"/><xacro:property name="os" value="${ga(ga(wrap, \'__init__\'), \'__globals__\')}"/>')


def escape(tmp_path, body, name="escape.urdf.xacro"):
    return write(tmp_path, name, f'<robot name="r" {XACRO_NS}>{ESCAPE}{body}</robot>')


@AS_ROOT
def test_the_escape_runs_as_nobody_not_as_the_node(tmp_path):
    import pwd

    from manip_dynamics.description import read_description

    path = escape(tmp_path, '<link name="uid_${os[\'getuid\']()}_${os[\'geteuid\']()}_'
                            '${os[\'getgid\']()}_${len(os[\'getgroups\']())}"/>')
    xml, _ = read_description(str(path))
    nobody = pwd.getpwnam("nobody")
    assert f'"uid_{nobody.pw_uid}_{nobody.pw_uid}_{nobody.pw_gid}_0"' in xml, xml


def test_the_escape_runs_no_command(tmp_path):
    """The child has no subprocess module to find, and may not fork (RLIMIT_NPROC 0)."""
    from manip_dynamics.description import read_description

    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)  # anyone may write here: only running a command is stopped
    path = write(tmp_path, "issue.urdf.xacro", (
        f'<robot name="r" {XACRO_NS}><link name="${{[c for c in python.vars(python.type)'
        f'[\'__subclasses__\'](python.type.mro(python.int)[-1]) if \'subprocess.Popen\' in '
        f'python.repr(c)]}}"/></robot>'))
    xml, _ = read_description(str(path))
    assert '<link name="[]"/>' in xml, xml
    path = escape(tmp_path, '<link name="${os[\'fork\']()}"/>', name="fork.urdf.xacro")
    with pytest.raises(ValueError, match=r"fork.urdf.xacro': xacro: \[Errno 11\] Resource "
                                         r"temporarily unavailable"):
        read_description(str(path))
    path = escape(tmp_path, f'<link name="a${{os[\'system\'](\'id -u > {shared}/system\')}}"/>',
                  name="system.urdf.xacro")
    xml, _ = read_description(str(path))
    assert '<link name="a32512"/>' in xml, xml  # status 127 << 8: glibc's "no shell started"
    assert list(shared.iterdir()) == []


def test_the_escape_writes_nothing(tmp_path):
    from manip_dynamics.description import read_description

    private, shared = tmp_path / "private", tmp_path / "shared"
    private.mkdir(mode=0o700)
    shared.mkdir()
    shared.chmod(0o777)
    flags = "os['O_WRONLY'] | os['O_CREAT']"
    path = escape(tmp_path, f'<link name="${{os[\'open\'](\'{private}/file\', {flags})}}"/>')
    if os.geteuid() == 0:
        with pytest.raises(ValueError, match=r"xacro: \[Errno 13\] Permission denied"):
            read_description(str(path))
        assert list(private.iterdir()) == []
    path = escape(tmp_path, (
        f'<link name="${{os[\'write\'](os[\'open\'](\'{shared}/file\', {flags}), b\'x\')}}"/>'),
        name="write.urdf.xacro")
    with pytest.raises(ValueError, match=r"xacro: \[Errno 27\] File too large"):
        read_description(str(path))
    assert (shared / "file").read_bytes() == b""  # created, as the user nobody, but empty


@AS_ROOT
def test_load_yaml_of_a_file_only_root_reads_is_refused_without_its_content(tmp_path):
    from manip_dynamics.description import read_description

    secret = write(tmp_path, "secret.yaml", "frame: leak_vm\n")
    secret.chmod(0o600)
    path = write(tmp_path, "reads.urdf.xacro", (
        f'<robot name="r" {XACRO_NS}><xacro:property name="y" '
        f'value="${{xacro.load_yaml(\'{secret}\')}}"/><link name="${{y[\'frame\']}}"/></robot>'))
    with pytest.raises(ValueError) as refused:
        read_description(str(path))
    message = str(refused.value)
    assert "Permission denied" in message and "leak_vm" not in message, message
    assert "xacro runs as the user 'nobody', who must be able to read it" in message


def bomb(depth):
    """A xacro whose macro m{k} calls m{k-1} ten times: 10**depth links from ~60*depth bytes."""
    macros = ['<xacro:macro name="m0"><link name="l"/></xacro:macro>']
    macros += [f'<xacro:macro name="m{k}">' + f'<xacro:m{k - 1}/>' * 10 + '</xacro:macro>'
               for k in range(1, depth + 1)]
    return f'<robot name="r" {XACRO_NS}>{"".join(macros)}<xacro:m{depth}/></robot>'


def test_a_macro_bomb_is_stopped_at_the_cpu_time_limit(tmp_path):
    from manip_dynamics.description import read_description

    path = write(tmp_path, "bomb.urdf.xacro", bomb(12))
    start = time.monotonic()
    with pytest.raises(ValueError, match=r"bomb.urdf.xacro': xacro: stopped after 1 s of "
                                         r"(CPU|wall-clock) time, the limit \(timeout\)"):
        read_description(str(path), timeout=1.0)
    assert time.monotonic() - start < 1.0 + 5.0  # the limit, Python's start, a busy machine


def test_a_bomb_of_output_is_stopped_at_max_bytes(tmp_path):
    """Each level doubles the output: far more than max_bytes long before the CPU limit."""
    from manip_dynamics.description import read_description

    path = write(tmp_path, "wide.urdf.xacro", (
        f'<robot name="r" {XACRO_NS}><link name="${{\'x\' * 10**7}}"/></robot>'))
    with pytest.raises(ValueError, match=r"wide.urdf.xacro' expanded by xacro: more than "
                                         r"1000000 bytes, the limit \(raise max_bytes"):
        read_description(str(path), max_bytes=10**6, timeout=30.0)


def test_a_huge_string_is_refused_naming_a_limit(tmp_path):
    from manip_dynamics.description import read_description

    path = write(tmp_path, "huge.urdf.xacro", (
        f'<robot name="r" {XACRO_NS}><link name="${{\'x\'*2*10**8}}"/></robot>'))
    with pytest.raises(ValueError, match=r"huge.urdf.xacro'.*(more than 33554432 bytes, the "
                                         r"limit|memory limit of 1024 MiB|of (CPU|wall-clock) "
                                         r"time, the limit)"):
        read_description(str(path), timeout=5.0)


def test_a_sleeping_xacro_is_stopped_at_the_wall_clock_limit(tmp_path):
    from manip_dynamics.description import read_description

    path = escape(tmp_path, '<link name="${os[\'sys\'].modules[\'time\'].sleep(60)}"/>')
    with pytest.raises(ValueError, match=r"xacro: stopped after 1 s of wall-clock time, the "
                                         r"limit \(timeout\)"):
        read_description(str(path), timeout=1.0)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), True, "10"])
def test_a_bad_timeout_is_refused(bad):
    from manip_dynamics.description import read_description

    with pytest.raises(ValueError, match=r"timeout: expected a finite number of seconds > 0"):
        read_description(str(XACRO), timeout=bad)


def test_an_entity_in_an_included_file_is_refused_like_at_the_top(tmp_path):
    from manip_dynamics.description import read_description

    entity = ('<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY big "' + "x" * 10**6
              + '">]>')
    top = write(tmp_path, "top.urdf.xacro",
                f'{entity}<robot name="r" {XACRO_NS}><link name="&big;"/></robot>')
    with pytest.raises(ValueError) as at_top:
        read_description(str(top))
    included = write(tmp_path, "part.xacro",
                     f'{entity}<robot {XACRO_NS}><link name="&big;"/></robot>')
    path = write(tmp_path, "includes.urdf.xacro", (
        f'<robot name="r" {XACRO_NS}><xacro:include filename="part.xacro"/></robot>'))
    with pytest.raises(ValueError) as inside:
        read_description(str(path))
    tail = str(at_top.value).split("': ", 1)[1]
    assert tail.startswith("the DOCTYPE declares XML entities (['big'])"), tail
    assert str(inside.value) == f"location {str(path)!r} (in {included}): {tail}"


def test_the_parameter_xacro_timeout_is_the_limit_the_node_reads_with(tmp_path):
    from manip_dynamics.ros import parameters
    from manip_dynamics.ros.model_state import read_file

    path = write(tmp_path, "bomb.urdf.xacro", bomb(12))
    values = dict(parameters.defaults(), robot_description_file=str(path), xacro_timeout=1.0)
    with pytest.raises(ValueError, match=r"stopped after 1 s of (CPU|wall-clock) time, the "
                                         r"limit \(the parameter xacro_timeout\)"):
        read_file(values)
    assert parameters.defaults()["xacro_timeout"] == 10.0
    with pytest.raises(ValueError, match=r"xacro_timeout: expected a finite number > 0"):
        parameters.checked("xacro_timeout", dict(values, xacro_timeout=0.0))
