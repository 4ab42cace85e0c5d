"""The fixed model of a serial chain, built once from a URDF.

A :class:`Model` holds everything about the chain from ``base_link`` to
``tip_link`` that does not depend on the joint positions: the constant
transforms between moving joints (fixed joints folded in), the joint axes, the
mimic couplings, the frames that can be placed, and the inertia of every
moving body with rigidly attached links lumped in. The per-call algorithms in
:mod:`manip_dynamics.kinematics` and :mod:`manip_dynamics.dynamics` only read
it.

Conventions (URDF's): a joint's ``origin`` places the joint frame in the
parent link frame; at q = 0 the child link frame is the joint frame; a
revolute joint rotates the child about ``axis`` (in the joint frame) by q
[rad], a prismatic joint translates it along ``axis`` by q [m].

Bodies are numbered along the chain: body 0 is the base link, body k
(1 <= k <= n_moving) is the child link of the k-th moving joint. A *frame* is
any link whose path from the base uses only chain joints and fixed joints,
e.g. a ``camera_link`` fixed to link 5; it is stored as (body, offset).

Example::

    >>> from manip_dynamics.model import Model
    >>> model = Model.from_urdf(open("config/two_link_planar.urdf").read())
    >>> model.joint_names
    ('joint1', 'joint2')
"""

import copy
import io
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from . import kernels, urdf_elements
from .array_types import ArrayLike, FloatArray
from .differential import cross_matrix as _cross_matrix

__all__ = ["Model", "ModelError", "Frame", "DescriptionNames", "MAX_DESCRIPTION_BYTES",
           "check_size", "refuse_declared_entities"]

_MOVING = ("revolute", "continuous", "prismatic")
_REFUSED = ("floating", "planar")
_INERTIA_TOL = 1e-9

#: The largest description accepted by default [bytes of UTF-8]: 32 MiB, three times the
#: 10 MB descriptions the robustness tests load (real arms' URDFs are under 1 MB) and small
#: enough that reading one costs a few hundred MB at most.
MAX_DESCRIPTION_BYTES = 32 * 2 ** 20


class DescriptionNames(NamedTuple):
    """How refusals of a description name what the caller gave (the node: its parameters).

    Attributes:
        description: the XML text; starts the messages about the document as a whole.
        file: the location of a description file (:func:`.description.read_description`).
        max_bytes: the size limit, in "raise ... to accept it".
        path_hint: what to do when a file path is given where the XML is expected.

    """

    description: str = "description"
    file: str = "location"
    max_bytes: str = "max_bytes"
    path_hint: str = "read the file with manip_dynamics.description.read_description"


class ModelError(ValueError):
    """A URDF, or a choice of base and tip, from which no model can be built."""


@dataclass(frozen=True)
class Frame:
    """A frame rigidly attached to a body of the chain.

    Attributes:
        name: the URDF link name.
        body: index of the body it moves with (0 = base, k = child of moving joint k).
        offset: (4, 4) pose of the frame in the body frame, constant.

    """

    name: str
    body: int
    offset: FloatArray


def _frozen(array: ArrayLike) -> FloatArray:
    array = np.array(array, dtype=np.float64)
    array.setflags(write=False)
    return array


def _check_xml(xml: object, max_bytes: int, names: "DescriptionNames") -> bytes:
    """Return ``xml`` as UTF-8 bytes without leading whitespace, or raise ModelError.

    Refuses what is not text, an empty text, a text above ``max_bytes`` and a file path or
    URI given where XML is expected. Leading whitespace is dropped: an XML declaration
    must start the document, and a description pasted after a newline is still meant.
    """
    if not isinstance(xml, (str, bytes)):
        raise ModelError(f"{names.description}: expected URDF XML text, got "
                         f"{type(xml).__name__}")
    # characters <= UTF-8 bytes: refuse early, unencoded
    check_size(len(xml), max_bytes, names.description, names.max_bytes)
    data = xml.encode("utf-8") if isinstance(xml, str) else xml
    check_size(len(data), max_bytes, names.description, names.max_bytes)
    if data[:1].isspace():
        data = data.lstrip()
    if not data:
        raise ModelError(f"{names.description}: expected URDF XML, got an empty string")
    if _looks_like_a_path(data):
        raise ModelError(f"{names.description}: expected URDF XML, got "
                         f"{data.decode('utf-8', 'replace').strip()!r}, which looks like a file "
                         f"path: {names.path_hint}")
    return data


def _looks_like_a_path(data: bytes) -> bool:
    """Whether ``data`` (stripped of leading space) is one line naming a file, not XML."""
    text = data[:4097].decode("utf-8", "replace").strip()
    if len(data) > 4096 or not text or "<" in text or "\n" in text:
        return False
    return ("/" in text or "\\" in text or text.startswith(("package:", "file:"))
            or text.lower().endswith((".urdf", ".xacro", ".xml")))


def refuse_declared_entities(root: Any, what: str = "description") -> None:
    """Raise ModelError if the document of lxml element ``root`` declares entities in a DTD.

    ``what`` starts the message. URDF needs no DTD and ROS's URDF parser does not expand
    custom entities, while other parsers do (and then fill in defaults for what the
    entity left out): such a description would mean different robots to different readers.
    """
    dtd = root.getroottree().docinfo.internalDTD
    entities = [] if dtd is None else [entity.name for entity in dtd.iterentities()]
    if entities:
        raise ModelError(f"{what}: the DOCTYPE declares XML entities ({entities}); URDF needs "
                         f"no DTD and ROS's URDF parser does not expand custom entities: "
                         f"write their text out in place")


def _check_root(root: Any, what: str) -> None:
    """Refuse a document whose root is not a named <robot> or whose DTD declares entities."""
    from lxml import etree

    refuse_declared_entities(root, what)
    tag = etree.QName(root).localname if isinstance(root.tag, str) else str(root.tag)
    if tag != "robot":
        raise ModelError(f"{what}: expected a <robot> root element, got <{tag}>")
    if "name" not in root.attrib:
        raise ModelError(f"{what}: the <robot> element has no 'name' attribute")
    _check_expanded(root, what)


def _check_expanded(element: Any, what: str) -> None:
    """Refuse an element that xacro should have expanded."""
    from lxml import etree

    unexpanded = "xacro" in (etree.QName(element).namespace or "") or any(
        "${" in value or "$(" in value for value in element.attrib.values())
    if unexpanded:
        raise ModelError(f"{what}: unexpanded xacro at line {element.sourceline} "
                         f"(<{etree.QName(element).localname}>); run xacro first")


#: Numeric attributes the element readers (:mod:`.urdf_elements`) read, and how many
#: numbers each must hold.
_NUMBERS = {"origin": {"xyz": 3, "rpy": 3}, "axis": {"xyz": 3}, "mass": {"value": 1},
            "inertia": {key: 1 for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
            "limit": {"lower": 1, "upper": 1, "effort": 1, "velocity": 1},
            "mimic": {"multiplier": 1, "offset": 1}}
#: Attributes URDF parsers would silently default (yourdfpy: inertia 1, mass 0): required.
_REQUIRED = {"inertia": ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"), "mass": ("value",)}


def _owner(element: Any, what: str) -> str:
    """Return "link 'x'" or "joint 'y'" for the link or joint of an element, else ``what``."""
    while element is not None and element.tag not in ("link", "joint"):
        element = element.getparent()
    if element is None:
        return what
    return f"{element.tag} '{element.get('name')}'"


def _check_element(element: Any, what: str) -> None:
    """Raise ModelError for what a URDF parser would misread: missing names, bad numbers."""
    tag = element.tag
    if tag in ("link", "joint") and element.getparent() is not None and \
            element.getparent().tag == "robot":
        if not element.get("name"):
            raise ModelError(f"{what}: a <{tag}> has no name (line "
                             f"{element.sourceline})")
        if tag == "joint":
            for role in ("parent", "child"):
                found = element.find(role)
                if found is None or not found.get("link"):
                    raise ModelError(f"joint '{element.get('name')}': expected a <{role} "
                                     f"link=...> element (line {element.sourceline})")
    if tag == "inertial":
        for child in ("mass", "inertia"):
            count = len(element.findall(child))
            if count > 1:
                raise ModelError(f"{_owner(element, what)}: <inertial> has {count} <{child}> "
                                 f"elements (line {element.sourceline}); expected one")
        if element.find("mass") is None:
            raise ModelError(f"{_owner(element, what)}: <inertial> has no <mass> (line "
                             f"{element.sourceline}); URDF parsers would assume a value")
    for attr in _REQUIRED.get(tag, ()):
        if attr not in element.attrib:
            raise ModelError(f"{_owner(element, what)}: <{tag}> has no '{attr}' (line "
                             f"{element.sourceline}); URDF parsers would assume a value")
    for attr, count in _NUMBERS.get(tag, {}).items():
        text = element.get(attr)
        if text is None:
            continue
        try:
            values = [float(v) for v in text.split()]
        except ValueError:
            values = None
        if values is None or len(values) != count:
            expected = "a finite non-zero axis of 3 numbers" if tag == "axis" else \
                f"{count} number{'s' if count > 1 else ''}"
            raise ModelError(f"{_owner(element, what)}: expected {expected} in <{tag} "
                             f"{attr}=...>, got {text!r} (line {element.sourceline})")


def _load_robot(xml: object, max_bytes: int, names: "DescriptionNames") -> Any:
    """Check ``xml`` and return its :class:`.urdf_elements.Robot` (links and joints only).

    Two streaming passes, neither holding a tree of the whole document (that tree was
    about 16x the input, and glibc kept it after a refusal). The first checks that the XML
    is well-formed, with no tree and no Python call per element (0.4 s and almost no
    memory for 50 MB). In the second each top-level element (``<link>``, ``<joint>``,
    ...) is checked when it ends, handed to the reader for that element (so the checks and
    the reader see the same elements) and dropped from the tree: the peak is the input and
    the links' and joints' objects. Entities are never expanded: a DOCTYPE that declares
    any is refused before the first element is read. ``names`` (:class:`DescriptionNames`)
    say what the messages call the description and its limit.
    """
    from lxml import etree

    what = names.description
    data = _check_xml(xml, max_bytes, names)
    options = dict(resolve_entities=False, huge_tree=True, no_network=True, load_dtd=False)
    try:
        etree.fromstring(data, etree.XMLParser(target=_WellFormed(), **options))
    except etree.XMLSyntaxError as exc:
        raise ModelError(f"{what}: not well-formed XML: {exc}") from None
    readers = {"link": urdf_elements.read_link, "joint": urdf_elements.read_joint}
    urdf, root = None, None
    events = etree.iterparse(io.BytesIO(data), events=("start", "end"), remove_comments=True,
                             remove_pis=True, **options)
    try:
        for event, element in events:
            if root is None:
                root = element
                _check_root(root, what)
                urdf = urdf_elements.Robot(name=root.get("name"))
                continue
            if event != "end" or element.getparent() is not root:
                continue
            for inner in element.iter():
                if isinstance(inner.tag, str):
                    _check_expanded(inner, what)
                    _check_element(inner, what)
            read = readers.get(element.tag)
            if read is not None:
                try:
                    parsed = read(element)
                except (ValueError, TypeError, AttributeError) as exc:  # checks missed it
                    raise ModelError(f"{_owner(element, what)}: cannot read it: "
                                     f"{type(exc).__name__}: {exc} (line "
                                     f"{element.sourceline})") from None
                getattr(urdf, element.tag + "s").append(parsed)
            element.clear()
            while element.getprevious() is not None:
                del root[0]
    except etree.XMLSyntaxError as exc:
        raise ModelError(f"{what}: not well-formed XML: {exc}") from None
    finally:
        del events, root
    return urdf


class _WellFormed:
    """A parser target without element callbacks: lxml then only checks the syntax."""

    def close(self) -> None:
        """End of the document: nothing to return."""


def check_size(size: int, max_bytes: int, what: str = "description",
               max_bytes_name: str = "max_bytes") -> None:
    """Raise ModelError if a description of ``size`` bytes is above ``max_bytes``.

    ``what`` starts the message (the description, or the file); ``max_bytes_name`` is
    what the message says to raise. ValueError if ``max_bytes`` is not a positive integer.
    """
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, (int, np.integer)) \
            or max_bytes <= 0:
        raise ValueError(f"max_bytes: expected a positive integer, got {max_bytes!r}")
    if size > max_bytes:
        raise ModelError(f"{what}: {size} bytes, above the limit of {max_bytes} bytes "
                         f"(raise {max_bytes_name} to accept it)")


def _origin(matrix: ArrayLike | None, what: str) -> FloatArray:
    if matrix is None:
        return np.eye(4)
    matrix = np.asarray(matrix, dtype=np.float64)
    if not np.all(np.isfinite(matrix)):
        raise ModelError(f"{what}: origin has a non-finite value")
    return matrix


_Tree = tuple[dict[str, Any], dict[str, Any], dict[str, Any], dict[str, list[Any]], str]


def _check_tree(urdf: Any, description: str) -> _Tree:
    """Validate names and topology; return (links, joints, parent_joint_of, children_of, root)."""
    links = {}
    for link in urdf.links:
        if link.name in links:
            raise ModelError(f"link '{link.name}' is defined twice")
        links[link.name] = link
    if not links:
        raise ModelError(f"{description}: the URDF has no <link>")
    joints = {}
    parent_joint_of: dict[str, Any] = {}
    children_of: dict[str, list[Any]] = {name: [] for name in links}
    for joint in urdf.joints:
        what = f"joint '{joint.name}'"
        if joint.name in joints:
            raise ModelError(f"{what} is defined twice")
        if joint.type not in _MOVING + _REFUSED + ("fixed",):
            raise ModelError(f"{what}: unknown type {joint.type!r}")
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in links:
                raise ModelError(f"{what}: {role} link '{link}' is not defined")
        if joint.child in parent_joint_of:
            raise ModelError(f"link '{joint.child}' has two parent joints: "
                             f"'{parent_joint_of[joint.child].name}' and '{joint.name}'")
        joints[joint.name] = joint
        parent_joint_of[joint.child] = joint
        children_of[joint.parent].append(joint)
    roots = [name for name in links if name not in parent_joint_of]
    if not roots:
        raise ModelError(f"{description}: the joints form a cycle (no root link)")
    if len(roots) > 1:
        raise ModelError(f"{description}: expected one root link, got {len(roots)}: "
                         f"{sorted(roots)}")
    # Every link must be reachable from the root; the rest sit on a cycle.
    seen, stack = set(), [roots[0]]
    while stack:
        name = stack.pop()
        seen.add(name)
        stack.extend(j.child for j in children_of[name] if j.child not in seen)
    if len(seen) != len(links):
        stray = sorted(set(links) - seen)
        raise ModelError(f"{description}: the joints form a cycle through {stray}")
    return links, joints, parent_joint_of, children_of, roots[0]


def _leaves_below(name: str, children_of: dict[str, list[Any]]) -> list[str]:
    leaves, stack = [], [name]
    while stack:
        link = stack.pop()
        if children_of[link]:
            stack.extend(j.child for j in children_of[link])
        else:
            leaves.append(link)
    return sorted(leaves)


def _link_inertia(link: Any) -> tuple[float, FloatArray, FloatArray]:
    """Return (mass, first moment m*c, inertia about the link origin) in link axes."""
    inertial = link.inertial
    if inertial is None or inertial.mass is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    what = f"link '{link.name}'"
    mass = float(inertial.mass)
    if not np.isfinite(mass) or mass < 0.0:
        raise ModelError(f"{what}: expected a finite mass >= 0, got {mass}")
    origin = _origin(inertial.origin, f"{what} inertial")
    tensor = (np.zeros((3, 3)) if inertial.inertia is None
              else np.asarray(inertial.inertia, dtype=np.float64))
    if not np.all(np.isfinite(tensor)):
        raise ModelError(f"{what}: inertia has a non-finite value")
    check_inertia(tensor, what)
    rotation, com = origin[:3, :3], origin[:3, 3]
    about_com = rotation @ tensor @ rotation.T
    return mass, mass * com, about_com + mass * (com @ com * np.eye(3) - np.outer(com, com))


def check_inertia(tensor: FloatArray, what: str) -> None:
    """Raise ModelError unless ``tensor`` is a physical 3x3 rotational inertia.

    Physical means symmetric, positive semi-definite and, for the principal
    moments, I1 <= I2 + I3 (the triangle inequality), each to a tolerance of
    1e-9 of the trace.
    """
    tol = _INERTIA_TOL * max(1.0, float(np.trace(tensor)))
    if float(np.abs(tensor - tensor.T).max()) > tol:  # np.allclose costs 10x more
        raise ModelError(f"{what}: inertia tensor is not symmetric")
    moments = np.linalg.eigvalsh(tensor)
    if moments[0] < -tol:
        raise ModelError(f"{what}: inertia tensor is not positive semi-definite "
                         f"(principal moments {moments.tolist()})")
    if moments[2] > moments[0] + moments[1] + tol:
        raise ModelError(f"{what}: inertia violates the triangle inequality "
                         f"(principal moments {moments.tolist()}: "
                         f"{moments[2]:.6g} > {moments[0]:.6g} + {moments[1]:.6g})")


def chain_indices(chain: Sequence[str], names: Sequence[str], what: str,
                  others: bool = False) -> tuple[int, ...]:
    """Return, for each joint of ``chain`` in order, its index in ``names``.

    The one name → chain-order lookup: of a request's joint names (``others`` False: every
    name must be a chain joint) and of a joint_states message (``others`` True: other
    joints, e.g. a gripper's, are ignored).

    Raises:
        ValueError: a name given twice, a chain joint missing, or (``others`` False) a name
            that is no chain joint; the message starts with ``what``.

    """
    wanted = set(chain)
    found: dict[str, int] = {}
    for i, name in enumerate(names):
        if name not in wanted:
            if others:
                continue
            raise ValueError(f"{what}[{i}]: unknown joint {name!r}; the chain's joints are "
                             f"{list(chain)}")
        if name in found:
            raise ValueError(f"{what}: joint {name!r} appears twice (indices {found[name]} "
                             f"and {i})")
        found[name] = i
    missing = [name for name in chain if name not in found]
    if missing:
        raise ValueError(f"{what}: expected every chain joint, missing {missing}")
    return tuple(found[name] for name in chain)


class Model:
    """The serial chain from ``base_link`` to ``tip_link`` of a URDF, fixed.

    Build it with :meth:`from_urdf`. All arrays are read-only but ``workspace``.

    Joint variables (length ``n``, order ``joint_names``): the independent
    moving joints of the chain, base to tip. Mimic joints are not variables:
    moving joint k follows ``q[q_index[k]] * multiplier[k] + offset[k]``.

    Attributes:
        name: the URDF robot name.
        base_link, tip_link: the chain's end links.
        joint_names: tuple of the n joint-variable names.
        n: number of joint variables.
        moving_names: names of the n_moving moving joints, mimics included.
        n_moving: number of moving joints in the chain, mimic joints included.
        bodies_shape: (n_moving + 1, 4, 4), the shape of one state's body poses
            (:class:`.kinematics.Poses`).
        origins: (n_moving, 4, 4) joint frame in the previous body frame.
        axes: (n_moving, 3) unit joint axis in the joint (= child) frame.
        prismatic: (n_moving,) bool, True for prismatic joints.
        q_index, multiplier, offset: (n_moving,) mimic coupling.
        selection: (n_moving, n) d(moving joint)/dq, the multipliers.
        lower, upper, velocity_limit, effort_limit: (n,) URDF limits
            (+-inf for continuous joints or missing values).
        frames: dict link name -> :class:`Frame`.
        other_links: dict link name -> bool for every URDF link that is not a frame:
            True when it is rigidly fixed to the base (through fixed joints only, e.g. a
            'world' above base_link), False when it does not move with the chain.
        lumped_links: dict link name -> joint name, for every link that moves in the URDF
            but is lumped rigidly into a chain body at q = 0 (a gripper's fingers on
            prismatic joints off the chain): the joint that would move it (the nearest
            moving joint off the chain above it). Its inertia counts as fixed there.
        mass: (n_moving + 1,) body mass [kg], rigid attachments lumped.
        first_moment: (n_moving + 1, 3) mass * centre of mass [kg m], body frame.
        inertia_origin: (n_moving + 1, 3, 3) inertia about the body origin
            [kg m^2], body axes.
        chain: :class:`.kernels.Chain` (origins, axes, prismatic, q_index,
            multiplier, offset), the chain's constants by name.
        body_inertia: :class:`.kernels.BodyInertia` (mass, first_moment,
            inertia_origin).
        frame_index: dict frame name -> its index in the kernels' frame table
            (``kernel_frames``, :class:`.kernels.Frames`); base_link is 0.
        kernel_model: chain, body_inertia and kernel_frames packed into one
            float64 array, what the compiled kernels take
            (:func:`.kernels.pack_model`: one array to unbox per call).
        no_armature: (n,) zeros, the armature the kernels take when none is given.
        workspace: (:func:`.kernels.workspace_size`,) float64, the kernels'
            intermediates within one call (like pinocchio.Data); the only array
            of a Model that is written, by the kernels, never read across calls.

    """

    name: str
    base_link: str
    tip_link: str
    joint_names: tuple[str, ...]
    n: int
    moving_names: tuple[str, ...]
    n_moving: int
    bodies_shape: tuple[int, int, int]
    origins: FloatArray
    axes: FloatArray
    prismatic: npt.NDArray[np.bool_]
    revolute: npt.NDArray[np.bool_]
    q_index: npt.NDArray[np.intp]
    multiplier: FloatArray
    offset: FloatArray
    selection: FloatArray
    lower: FloatArray
    upper: FloatArray
    velocity_limit: FloatArray
    effort_limit: FloatArray
    frames: dict[str, Frame]
    frame_index: dict[str, int]
    kernel_frames: kernels.Frames
    no_armature: FloatArray
    other_links: dict[str, bool]
    mass: FloatArray
    first_moment: FloatArray
    inertia_origin: FloatArray
    chain: kernels.Chain
    body_inertia: kernels.BodyInertia
    kernel_model: FloatArray
    workspace: FloatArray

    def __init__(self) -> None:
        """Use :meth:`from_urdf`; the constructor makes an empty shell."""

    @classmethod
    def from_urdf(cls, xml: str | bytes, base_link: str = "", tip_link: str = "",
                  max_bytes: int = MAX_DESCRIPTION_BYTES,
                  names: DescriptionNames = DescriptionNames()) -> "Model":
        """Build the model of the chain base_link -> tip_link from URDF XML text.

        Args:
            xml: the URDF as a string; meshes are never loaded, so unresolved
                ``package://`` URIs are fine.
            base_link: chain base; "" means the URDF root.
            tip_link: chain tip; "" means the single leaf below the base.
            max_bytes: the largest description accepted, in UTF-8 bytes (default
                :data:`MAX_DESCRIPTION_BYTES`).
            names: what refusals call the description, its size limit and a file path
                given instead (:class:`DescriptionNames`; the node passes its parameter
                names).

        Leading whitespace is ignored. A DOCTYPE that declares entities is refused (URDF
        needs no DTD; ROS's parser does not expand them), so is an ``<inertial>`` without
        one ``<mass value=...>`` or an ``<inertia>`` without all six moments.

        Raises:
            ModelError: with a message naming the link, joint or field at fault.
            ValueError: ``max_bytes`` is not a positive integer.

        """
        urdf = _load_robot(xml, max_bytes, names)
        links, joints, parent_joint_of, children_of, root = _check_tree(urdf, names.description)
        base_link = base_link or root
        if base_link not in links:
            raise ModelError(f"base_link: '{base_link}' is not a link of the URDF")
        if not tip_link:
            leaves = _leaves_below(base_link, children_of)
            if len(leaves) != 1:
                raise ModelError(f"tip_link: the tree below '{base_link}' has {len(leaves)} "
                                 f"leaves, choose one: {leaves}")
            tip_link = leaves[0]
        if tip_link not in links:
            raise ModelError(f"tip_link: '{tip_link}' is not a link of the URDF")
        path = []
        link = tip_link
        while link != base_link:
            if link not in parent_joint_of:
                raise ModelError(f"tip_link: '{tip_link}' is not below base_link '{base_link}'")
            joint = parent_joint_of[link]
            path.append(joint)
            link = joint.parent
        path.reverse()

        model = cls()
        model.name = urdf.name
        model.base_link, model.tip_link = base_link, tip_link
        model._build_chain(path, links)
        model._build_frames(path, children_of)
        model._build_inertia(links, children_of, path)
        model.other_links = _other_links(model, links, parent_joint_of, children_of)
        return model

    def _build_chain(self, path: list[Any], links: dict[str, Any]) -> None:
        moving = [j for j in path if j.type != "fixed"]
        for joint in path:
            if joint.type in _REFUSED:
                raise ModelError(f"joint '{joint.name}': {joint.type} joints are not supported "
                                 f"in the chain")
        names = [j.name for j in moving]
        variables = [j for j in moving if j.mimic is None]
        self.joint_names = tuple(j.name for j in variables)
        self.n = len(variables)
        self.moving_names = tuple(names)
        self.n_moving = len(names)  # an attribute: read on every call of the library
        self.bodies_shape = (self.n_moving + 1, 4, 4)
        origins, axes, q_index, multiplier, offset = [], [], [], [], []
        lower: list[float] = []
        upper: list[float] = []
        velocity: list[float] = []
        effort: list[float] = []
        acc = np.eye(4)
        for joint in path:
            acc = acc @ _origin(joint.origin, f"joint '{joint.name}'")
            if joint.type == "fixed":
                continue
            origins.append(acc)
            acc = np.eye(4)
            axes.append(_unit_axis(joint))
            if joint.mimic is None:
                q_index.append(self.joint_names.index(joint.name))
                multiplier.append(1.0)
                offset.append(0.0)
                for values, value in zip((lower, upper, velocity, effort), _limits(joint)):
                    values.append(value)
            else:
                master = joint.mimic.joint
                if master not in names:
                    raise ModelError(f"joint '{joint.name}': mimics '{master}', which is not a "
                                     f"moving joint of the chain {self.base_link} -> "
                                     f"{self.tip_link}")
                if master not in self.joint_names:
                    raise ModelError(f"joint '{joint.name}': mimics '{master}', which is itself "
                                     f"a mimic joint")
                mult = 1.0 if joint.mimic.multiplier is None else float(joint.mimic.multiplier)
                off = 0.0 if joint.mimic.offset is None else float(joint.mimic.offset)
                if not (np.isfinite(mult) and np.isfinite(off)):
                    raise ModelError(f"joint '{joint.name}': mimic multiplier and offset must "
                                     f"be finite")
                q_index.append(self.joint_names.index(master))
                multiplier.append(mult)
                offset.append(off)
        self.origins = _frozen(np.reshape(origins, (len(moving), 4, 4)))
        self.axes = _frozen(np.reshape(axes, (len(moving), 3)))
        self.prismatic = np.array([j.type == "prismatic" for j in moving], dtype=bool)
        self.prismatic.setflags(write=False)
        self.q_index = np.array(q_index, dtype=np.intp)
        self.q_index.setflags(write=False)
        self.multiplier = _frozen(multiplier)
        self.offset = _frozen(offset)
        selection = np.zeros((len(moving), self.n))
        selection[np.arange(len(moving)), self.q_index] = self.multiplier
        self.selection = _frozen(selection)
        self.lower, self.upper = _frozen(lower), _frozen(upper)
        self.velocity_limit, self.effort_limit = _frozen(velocity), _frozen(effort)
        self.revolute = ~self.prismatic
        self.revolute.setflags(write=False)
        self.chain = kernels.Chain(self.origins, self.axes, self.prismatic, self.q_index,
                                   self.multiplier, self.offset)
        # The armature the kernels take when none is given (they never write it).
        self.no_armature = np.zeros(self.n)

    def _build_frames(self, path: list[Any], children_of: dict[str, list[Any]]) -> None:
        """Place every link reachable from the chain through fixed joints."""
        chain_children = {j.child for j in path}
        frames = {}
        body, acc = 0, np.eye(4)
        chain_links = [(self.base_link, 0, np.eye(4))]
        for joint in path:
            if joint.type == "fixed":
                acc = acc @ _origin(joint.origin, f"joint '{joint.name}'")
            else:
                body, acc = body + 1, np.eye(4)
            chain_links.append((joint.child, body, acc))
        for name, body, offset in chain_links:
            frames[name] = Frame(name, body, _frozen(offset))
            stack = [(j, body, offset) for j in children_of[name]
                     if j.type == "fixed" and j.child not in chain_children]
            while stack:
                joint, b, parent_offset = stack.pop()
                offset_child = parent_offset @ _origin(joint.origin, f"joint '{joint.name}'")
                frames[joint.child] = Frame(joint.child, b, _frozen(offset_child))
                stack.extend((j, b, offset_child) for j in children_of[joint.child]
                             if j.type == "fixed")
        self.frames = frames
        self.frame_index = {name: index for index, name in enumerate(frames)}  # base_link: 0
        self.kernel_frames = kernels.Frames(
            np.array([f.body for f in frames.values()], dtype=np.intp),
            np.reshape([f.offset for f in frames.values()], (len(frames), 4, 4)))

    def _build_inertia(self, links: dict[str, Any], children_of: dict[str, list[Any]],
                       path: list[Any]) -> None:
        """Lump every link's inertia into the chain body it moves with.

        Links on fixed joints join their parent's body. Links hanging off the
        chain by joints that are not chain joints (a gripper's fingers) are
        lumped rigidly at that joint's q = 0 (clamped into its limits); those
        whose path from the chain holds a moving joint are listed in
        ``lumped_links`` with the nearest such joint.
        """
        count = self.n_moving + 1
        mass, first, inertia = np.zeros(count), np.zeros((count, 3)), np.zeros((count, 3, 3))
        chain_children = {j.child for j in path}
        body_of_chain_link = {}
        body = 0
        body_of_chain_link[self.base_link] = 0
        for joint in path:
            body += joint.type != "fixed"
            body_of_chain_link[joint.child] = body
        lumped: dict[str, str] = {}
        for name, body in body_of_chain_link.items():
            offset = self.frames[name].offset
            stack = [(name, offset, None)]
            while stack:
                link_name, pose, mover = stack.pop()
                if mover is not None:
                    lumped[link_name] = mover
                m, h, i_o = _link_inertia(links[link_name])
                rot, pos = pose[:3, :3], pose[:3, 3]
                # Move (m, h, I about the link origin) into the body frame.
                h_b = rot @ h
                i_b = rot @ i_o @ rot.T
                i_b = i_b - m * (_cross_matrix(pos) @ _cross_matrix(pos)) \
                    - _cross_matrix(pos) @ _cross_matrix(h_b) - _cross_matrix(h_b) @ \
                    _cross_matrix(pos)
                mass[body] += m
                first[body] += h_b + m * pos
                inertia[body] += i_b
                for joint in children_of[link_name]:
                    if joint.child in chain_children:
                        continue
                    stack.append((joint.child, pose @ _rest_transform(joint),
                                  joint.name if joint.type in _MOVING else mover))
        self.lumped_links = dict(sorted(lumped.items()))
        self._set_inertia(mass, first, inertia)

    def _set_inertia(self, mass: ArrayLike, first_moment: ArrayLike, inertia_origin: ArrayLike,
                     packed: Any = None) -> None:
        """Set the body inertias (frozen copies), what the kernels take, and a new workspace.

        The workspace (:class:`.kernels.Workspace`) holds the kernels' intermediates of one
        call; every model gets its own, a replaced-inertia one too. ``packed``: the
        kernel_model of a model with the same chain, whose chain part is reused
        (:meth:`replace_inertia`); None packs it all.
        """
        self.mass, self.first_moment, self.inertia_origin = (
            _frozen(mass), _frozen(first_moment), _frozen(inertia_origin))
        self.body_inertia = kernels.BodyInertia(self.mass, self.first_moment,
                                                self.inertia_origin)
        if packed is None:
            self.kernel_model = kernels.pack_model(self.n, self.chain, self.body_inertia,
                                                   self.kernel_frames)
        else:
            self.kernel_model = kernels.with_inertia(packed, self.body_inertia)
        self.workspace = np.zeros(kernels.workspace_size(self.n_moving, self.n))

    def replace_inertia(self, mass: ArrayLike, first_moment: ArrayLike,
                        inertia_origin: ArrayLike) -> "Model":
        """Return a new Model with the same chain and frames and these body inertias.

        Args:
            mass: (n_moving + 1,) body masses [kg].
            first_moment: (n_moving + 1, 3) mass · centre of mass [kg m], body frames.
            inertia_origin: (n_moving + 1, 3, 3) inertia about each body origin
                [kg m^2], body axes.

        This model is not changed (a Model is never mutated; the node swaps models).
        The arrays are taken as they are: checking them is the caller's job.
        """
        count = self.n_moving + 1
        arrays = [np.asarray(a, dtype=np.float64) for a in (mass, first_moment, inertia_origin)]
        for array, name, shape in zip(arrays, ("mass", "first_moment", "inertia_origin"),
                                      ((count,), (count, 3), (count, 3, 3))):
            if array.shape != shape:
                raise ValueError(f"{name}: expected shape {shape}, got {array.shape}")
        model = copy.copy(self)
        model._set_inertia(arrays[0], arrays[1], arrays[2],
                           packed=self.kernel_model)  # copies the arrays
        return model

    def joint_order(self, names: Sequence[str], what: str = "joint_names") -> npt.NDArray[np.intp]:
        """Return the indices that map ``names`` (chain joints in any order) to chain order.

        ``values_in_chain_order = values[order]`` and, back,
        ``values = chain_values[np.argsort(order)]``. Empty ``names`` means chain order
        (then ``arange(n)``). :func:`chain_indices` with other joints refused.

        Raises:
            ValueError: an unknown, repeated or missing joint name, named with ``what``.

        """
        if not len(names):
            return np.arange(self.n)
        return np.array(chain_indices(self.joint_names, names, what), dtype=np.intp)

    def frame(self, name: str, what: str = "frame") -> Frame:
        """Return the :class:`Frame` called ``name`` or raise ``ValueError``.

        The message lists the frames that can be used (the first 20, and how many more).
        """
        try:
            return self.frames[name]
        except (KeyError, TypeError):
            known = sorted(self.frames)
            listed = f"{known[:20]}" + (f" and {len(known) - 20} more" if len(known) > 20
                                        else "")
            raise ValueError(f"{what}: expected a frame of the chain {self.base_link} -> "
                             f"{self.tip_link} (a chain link or a link fixed to one), got "
                             f"{name!r}; known frames: {listed}") from None

    def __repr__(self) -> str:
        """Summarise the chain."""
        return (f"Model({self.name!r}, {self.base_link} -> {self.tip_link}, "
                f"joints={list(self.joint_names)})")


def _other_links(model: Model, links: dict[str, Any], parent_joint_of: dict[str, Any],
                 children_of: dict[str, list[Any]]) -> dict[str, bool]:
    """Return {link: fixed to the base?} for the URDF links that are not model frames."""
    fixed, stack = {model.base_link}, [model.base_link]
    while stack:  # fixed joints in either direction from the base
        name = stack.pop()
        neighbours = [j.child for j in children_of[name] if j.type == "fixed"]
        up = parent_joint_of.get(name)
        if up is not None and up.type == "fixed":
            neighbours.append(up.parent)
        for neighbour in neighbours:
            if neighbour not in fixed:
                fixed.add(neighbour)
                stack.append(neighbour)
    return {name: name in fixed for name in links if name not in model.frames}


def _limits(joint: Any) -> list[float]:
    """Return (lower, upper, velocity, effort) of a joint; +-inf where unbounded."""
    limit = joint.limit
    values = []
    for attr, default in (("lower", -np.inf), ("upper", np.inf), ("velocity", np.inf),
                          ("effort", np.inf)):
        value = None if limit is None else getattr(limit, attr)
        if value is None or (joint.type == "continuous" and attr in ("lower", "upper")):
            value = default
        value = float(value)
        if np.isnan(value):
            raise ModelError(f"joint '{joint.name}': limit {attr} is NaN")
        values.append(value)
    if values[0] > values[1]:
        raise ModelError(f"joint '{joint.name}': limit lower {values[0]} > upper {values[1]}")
    return values


def _unit_axis(joint: Any) -> FloatArray:
    """Return a joint's axis (3,) normalised (URDF default x), or raise ModelError."""
    axis = np.array([1.0, 0.0, 0.0] if joint.axis is None else joint.axis, dtype=float)
    norm = np.linalg.norm(axis)
    if not np.all(np.isfinite(axis)) or norm < 1e-12:
        raise ModelError(f"joint '{joint.name}': expected a finite non-zero axis, "
                         f"got {axis.tolist()}")
    return axis / norm


def _rest_transform(joint: Any) -> FloatArray:
    """Pose of a joint's child in its parent at q = 0 (clamped into the limits)."""
    origin = _origin(joint.origin, f"joint '{joint.name}'")
    if joint.type not in _MOVING:
        return origin
    q = 0.0
    if joint.limit is not None and joint.type != "continuous":
        lo = -np.inf if joint.limit.lower is None else joint.limit.lower
        hi = np.inf if joint.limit.upper is None else joint.limit.upper
        q = float(np.clip(0.0, lo, hi)) if lo <= hi else 0.0
    axis = _unit_axis(joint)
    motion = np.eye(4)
    if joint.type == "prismatic":
        motion[:3, 3] = axis * q
    else:
        k = _cross_matrix(axis)
        motion[:3, :3] = np.eye(3) + np.sin(q) * k + (1.0 - np.cos(q)) * k @ k
    return origin @ motion
