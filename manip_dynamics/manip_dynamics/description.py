"""Reading a robot description from a file: paths, URIs and xacro.

:func:`read_description` turns a file's location (a path, ``file://`` or ``package://``
URI) into URDF XML text, which then goes through
:meth:`manip_dynamics.model.Model.from_urdf` like any description (same checks, same
size limit). No ROS client library here; the ament index (``package://`` URIs and xacro's
``$(find pkg)``) is read through ``ament_index_python``, a plain Python package. Refusals
name the location as ``names.file`` (:class:`~manip_dynamics.model.DescriptionNames`:
"location" by default; the node passes its parameter's name).

Example::

    >>> from manip_dynamics.description import read_description
    >>> from manip_dynamics.model import Model
    >>> xml, path = read_description("package://manip_dynamics/config/puma560.urdf.xacro",
    ...                              ["tool_length:=0.1"])
    >>> model = Model.from_urdf(xml, tip_link="tool0")
"""

import contextlib
import io
import os
import threading
import urllib.parse
from collections.abc import Callable, Iterable

from .model import MAX_DESCRIPTION_BYTES, DescriptionNames, check_size, \
    refuse_declared_entities

__all__ = ["read_description", "resolve_location", "parse_xacro_arguments",
           "MAX_DESCRIPTION_BYTES"]

#: What refusals of the xacro arguments call them (read_description's argument).
ARGUMENTS = "xacro_arguments"

# xacro keeps its state in module globals: one expansion at a time in a process.
_XACRO_LOCK = threading.Lock()


def read_description(location: str, xacro_arguments: Iterable[str] = (),
                     max_bytes: int = MAX_DESCRIPTION_BYTES,
                     warn: Callable[[str], None] | None = None,
                     names: DescriptionNames = DescriptionNames()) -> tuple[str, str]:
    """Return ``(xml, resolved_path)`` of the robot description at ``location``.

    Args:
        location: a path (relative to the working directory), a ``file://`` URI or a
            ``package://PACKAGE/path`` URI (PACKAGE's share directory from the ament
            index). A name ending in ``.xacro`` is expanded with xacro's Python API.
        xacro_arguments: ``name:=value`` strings, xacro's ``$(arg name)`` values;
            only for a ``.xacro`` file.
        max_bytes: the largest file, and the largest expanded XML, accepted [bytes].
        warn: called with each warning xacro gives (e.g. a deprecated syntax), as one
            string; None drops them. xacro never writes to stderr from here.
        names: ``names.file`` names the location in refusals, ``names.max_bytes`` the
            limit (:class:`~manip_dynamics.model.DescriptionNames`).

    Returns:
        The XML text (str) and the absolute path of the file read.

    Raises:
        ValueError: naming ``names.file`` (with the location and the file), or
            ``xacro_arguments[i]``, and the reason: an unknown package, a file that is
            missing, unreadable, not UTF-8 or above ``max_bytes`` (refused before it is
            read), or xacro's own error message (unknown macro, missing argument,
            ``$(find)`` of a package that is not installed, bad XML). A description
            whose DTD declares entities is refused as by ``Model.from_urdf``.

    """
    mappings = parse_xacro_arguments(xacro_arguments)
    path = resolve_location(location, names.file)
    what = f"{names.file} {location!r}" + (f" ({path})" if path != location else "")
    xacro = path.endswith(".xacro")
    if mappings and not xacro:
        raise ValueError(f"{ARGUMENTS}: given, but {what} is not a .xacro file")
    try:
        size = os.stat(path).st_size
        check_size(size, max_bytes, what, names.max_bytes)
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise ValueError(f"{what}: cannot read it: {exc.strerror}") from None
    check_size(len(data), max_bytes, what, names.max_bytes)  # it grew while being read
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what}: not UTF-8 text ({exc.reason} at byte {exc.start})") \
            from None
    if xacro:
        _refuse_entities(data, what)
        text = _expand_xacro(path, mappings, what, warn)
        check_size(len(text.encode("utf-8")), max_bytes, f"{what} expanded by xacro",
                   names.max_bytes)
    return text, path


def resolve_location(location: str, what: str = "location") -> str:
    """Return the absolute path a path, ``file://`` or ``package://`` URI names.

    Raises:
        ValueError: an empty location, an unknown URI scheme, a package that is not in
            the ament index, naming ``what`` (the node: its parameter).

    """
    if not isinstance(location, str) or not location.strip():
        raise ValueError(f"{what}: expected a path, file:// or package:// URI, got "
                         f"{location!r}")
    if location.startswith("package://"):
        package, _, rest = location[len("package://"):].partition("/")
        if not package or not rest:
            raise ValueError(f"{what}: expected package://PACKAGE/path, got "
                             f"{location!r}")
        from ament_index_python.packages import (PackageNotFoundError,
                                                 get_package_share_directory)
        try:
            share = get_package_share_directory(package)
        except (PackageNotFoundError, ValueError) as exc:
            raise ValueError(f"{what} {location!r}: package {package!r} is not in "
                             f"the ament index ({exc})") from None
        return os.path.join(share, urllib.parse.unquote(rest))
    if location.startswith("file://"):
        parsed = urllib.parse.urlparse(location)
        if parsed.netloc not in ("", "localhost"):
            raise ValueError(f"{what}: expected a file:// URI on this host, got "
                             f"{location!r}")
        return urllib.parse.unquote(parsed.path)
    if "://" in location:
        raise ValueError(f"{what}: expected a path, file:// or package:// URI, got "
                         f"{location!r}")
    return os.path.abspath(os.path.expanduser(location))


def parse_xacro_arguments(arguments: Iterable[str]) -> dict[str, str]:
    """Return the dict {name: value} of a sequence of ``name:=value`` strings.

    Raises:
        ValueError: naming ``xacro_arguments[i]``: not a string, no ``:=``, an empty or
            blank-containing name, a name given twice.

    """
    if isinstance(arguments, (str, bytes)):
        raise ValueError(f"{ARGUMENTS}: expected a list of 'name:=value' strings, "
                         f"got a single {type(arguments).__name__}")
    mappings: dict[str, str] = {}
    index_of: dict[str, int] = {}
    for i, argument in enumerate(arguments):
        name, sep, value = argument.partition(":=") if isinstance(argument, str) else ("", "", "")
        if not sep or not name or name != name.strip() or any(c.isspace() for c in name):
            raise ValueError(f"{ARGUMENTS}[{i}]: expected 'name:=value' (a name "
                             f"without spaces), got {argument!r}")
        if name in mappings:
            raise ValueError(f"{ARGUMENTS}[{i}]: {name!r} is given twice (also at "
                             f"index {index_of[name]})")
        mappings[name], index_of[name] = value, i
    return mappings


def _refuse_entities(data: bytes, what: str) -> None:
    """Refuse a xacro source whose DTD declares entities (xacro's parser expands them)."""
    from lxml import etree

    events = etree.iterparse(io.BytesIO(data), events=("start",), resolve_entities=False,
                             huge_tree=True, no_network=True, load_dtd=False)
    try:
        for _, root in events:
            refuse_declared_entities(root, what)
            return
    except etree.XMLSyntaxError:
        return  # xacro's own parser says what is wrong, in its words


def _expand_xacro(path: str, mappings: dict[str, str], what: str,
                  warn: Callable[[str], None] | None) -> str:
    """Return xacro's expansion of the file ``path`` with ``$(arg)`` values ``mappings``.

    xacro's module state (argument values, file stack, includes seen) is set fresh for
    each call and put back after, under a lock, so expansions are independent; what it
    prints to stderr is captured and handed to ``warn``.
    """
    import xacro

    state = ("substitution_args_context", "filestack", "macrostack", "all_includes",
             "root_dir", "verbosity")
    with _XACRO_LOCK:
        saved = {name: getattr(xacro, name) for name in state}
        captured = io.StringIO()
        try:
            xacro.substitution_args_context = {}
            xacro.all_includes = []
            xacro.root_dir = os.curdir
            with contextlib.redirect_stderr(captured):
                doc = xacro.process_file(path, mappings=dict(mappings), verbosity=1)
                return doc.toprettyxml(indent="  ")
        except Exception as exc:  # xacro raises its own, expat's and Python's errors
            message = _xacro_message(exc)
            stack = [f for f in (xacro.filestack or []) if f]
            where = f" (in {stack[-1]})" if stack and stack[-1] != path else ""
            raise ValueError(f"{what}: xacro: {' '.join(message.split())}{where}") from None
        finally:
            for name, value in saved.items():
                setattr(xacro, name, value)
            if warn is not None and captured.getvalue().strip():
                warn(f"{what}: xacro: {captured.getvalue().strip()}")


def _xacro_message(exc: BaseException) -> str:
    """Return xacro's message for ``exc`` once (its XacroException repeats a wrapped error)."""
    inner, head = getattr(exc, "exc", None), str(exc.args[0]) if exc.args else ""
    if inner is None or not head or not (isinstance(inner, OSError) or str(inner) in head):
        return str(exc) or repr(exc)
    head = head.replace(str(type(inner)), type(inner).__name__)
    suffix = getattr(exc, "suffix", None)
    return f"{head} {suffix}" if suffix else head
