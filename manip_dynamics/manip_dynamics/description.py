"""Reading a robot description from a file: paths, URIs and xacro.

:func:`read_description` turns a file's location (a path, ``file://`` or ``package://``
URI) into URDF XML text, which then goes through
:meth:`manip_dynamics.model.Model.from_urdf` like any description (same checks, same
size limit). No ROS client library here; the ament index (``package://`` URIs and xacro's
``$(find pkg)``) is read through ``ament_index_python``, a plain Python package. Refusals
name the location as ``names.file`` (:class:`~manip_dynamics.model.DescriptionNames`:
"location" by default; the node passes its parameter's name).

A ``.xacro`` is code (xacro evaluates ``${...}`` as Python): it is expanded in a child
process, :mod:`manip_dynamics.xacro_child`, never in this one, as the user ``nobody``
when this process is root, with limits of CPU and wall-clock time (``timeout``), memory,
output (``max_bytes``), file writes and new processes; who may choose the file may run
code as that user.

Example::

    >>> from manip_dynamics.description import read_description
    >>> from manip_dynamics.model import Model
    >>> xml, path = read_description("package://manip_dynamics/config/puma560.urdf.xacro",
    ...                              ["tool_length:=0.1"])
    >>> model = Model.from_urdf(xml, tip_link="tool0")
"""

import contextlib
import io
import json
import math
import os
import pwd
import selectors
import signal
import subprocess
import sys
import time
import urllib.parse
from collections.abc import Callable, Iterable

from .model import MAX_DESCRIPTION_BYTES, DescriptionNames, check_size, \
    refuse_declared_entities

__all__ = ["read_description", "resolve_location", "parse_xacro_arguments",
           "MAX_DESCRIPTION_BYTES", "XACRO_TIMEOUT", "XACRO_MEMORY_BYTES", "XACRO_USER"]

#: What refusals of the xacro arguments call them (read_description's argument).
ARGUMENTS = "xacro_arguments"

#: Default limit of one xacro expansion [s]: CPU time of the child and wall-clock time.
XACRO_TIMEOUT = 10.0
#: Address space of the xacro child [bytes], 1 GiB (8 max_bytes if that is larger).
XACRO_MEMORY_BYTES = 1 << 30
#: The user xacro runs as when this process is root.
XACRO_USER = "nobody"
#: The script the child runs (next to this module; it imports nothing of this package).
_CHILD = os.path.join(os.path.dirname(os.path.abspath(__file__)), "xacro_child.py")
#: The environment variables the child keeps (xacro's $(find) reads the ament index).
_CHILD_ENVIRONMENT = ("AMENT_PREFIX_PATH", "PYTHONPATH", "PATH", "LANG", "LC_ALL")
#: Most bytes of the child's report (stderr) read [bytes].
_REPORT_BYTES = 1 << 20


def read_description(location: str, xacro_arguments: Iterable[str] = (),
                     max_bytes: int = MAX_DESCRIPTION_BYTES,
                     warn: Callable[[str], None] | None = None,
                     names: DescriptionNames = DescriptionNames(),
                     timeout: float = XACRO_TIMEOUT,
                     timeout_name: str = "timeout") -> tuple[str, str]:
    """Return ``(xml, resolved_path)`` of the robot description at ``location``.

    Args:
        location: a path (relative to the working directory), a ``file://`` URI or a
            ``package://PACKAGE/path`` URI (PACKAGE's share directory from the ament
            index). A name ending in ``.xacro`` is expanded by xacro in a child process.
        xacro_arguments: ``name:=value`` strings, xacro's ``$(arg name)`` values;
            only for a ``.xacro`` file.
        max_bytes: the largest file, and the largest expanded XML, accepted [bytes].
        warn: called with each warning xacro gives (e.g. a deprecated syntax), as one
            string; None drops them. xacro never writes to stderr from here.
        names: ``names.file`` names the location in refusals, ``names.max_bytes`` the
            limit (:class:`~manip_dynamics.model.DescriptionNames`).
        timeout: the limit of a xacro expansion [s, > 0], CPU and wall-clock time.
        timeout_name: what refusals call ``timeout`` (the node: its parameter).

    Returns:
        The XML text (str) and the absolute path of the file read.

    Raises:
        ValueError: naming ``names.file`` (with the location and the file), or
            ``xacro_arguments[i]``, and the reason: an unknown package, a file that is
            missing, unreadable, not UTF-8 or above ``max_bytes`` (refused before it is
            read), or xacro's own error message (unknown macro, missing argument,
            ``$(find)`` of a package that is not installed, bad XML). A description
            whose DTD declares entities is refused as by ``Model.from_urdf``, and so is
            every file xacro includes. An expansion above a limit is stopped and refused
            naming it: ``timeout`` (``timeout_name``), ``max_bytes`` of output, memory.

    A xacro file is code: xacro evaluates ``${...}`` as Python. It is expanded in a child
    process (:mod:`manip_dynamics.xacro_child`) with no inherited descriptors, a minimal
    environment, resource limits and, when this process is root, the user
    :data:`XACRO_USER`, who must be able to read every file it includes. ``timeout``
    [s, > 0] bounds both its CPU time (whole seconds, rounded up) and the wall-clock time
    this call waits for it. The sandbox protects this process; what the code may still
    do as that user (read world-readable files, use the network) is the caller's trust.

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
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) \
                or not 0.0 < timeout < float("inf"):
            raise ValueError(f"{timeout_name}: expected a finite number of seconds > 0, "
                             f"got {timeout!r}")
        text = _expand_xacro(path, mappings, what, warn, max_bytes, float(timeout), names,
                             timeout_name)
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
                  warn: Callable[[str], None] | None, max_bytes: int, timeout: float,
                  names: DescriptionNames, timeout_name: str) -> str:
    """Return xacro's expansion of the file ``path``, run in a limited child process.

    The child (:mod:`manip_dynamics.xacro_child`, its docstring says how it limits
    itself) runs as :data:`XACRO_USER` when this process is root, with ``timeout``
    seconds of CPU time and a :data:`XACRO_MEMORY_BYTES` (or 8 ``max_bytes``) address
    space; this process reads at most ``max_bytes`` of its output and kills its process
    group after ``timeout`` seconds of wall-clock time. Each refusal names the limit.
    """
    memory = max(XACRO_MEMORY_BYTES, 8 * max_bytes)
    uid = gid = -1
    if os.geteuid() == 0:
        try:
            entry = pwd.getpwnam(XACRO_USER)
        except KeyError:
            raise ValueError(f"{what}: xacro: no user {XACRO_USER!r} to run it as (this "
                             f"process is root and never runs xacro as root)") from None
        uid, gid = entry.pw_uid, entry.pw_gid
    env = {name: os.environ[name] for name in _CHILD_ENVIRONMENT if name in os.environ}
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    command = [sys.executable, "-s", "-B", _CHILD, path, json.dumps(mappings),
               str(max(1, math.ceil(timeout))), str(memory), str(uid), str(gid)]
    try:
        out, report, stopped, status = _run_child(command, env, timeout, max_bytes)
    except ValueError as exc:  # it could not start
        raise ValueError(f"{what}: xacro: {exc}") from None
    if stopped == "output":
        raise ValueError(f"{what} expanded by xacro: more than {max_bytes} bytes, the limit "
                         f"(raise {names.max_bytes} to accept it); xacro was stopped there")
    if stopped == "wall":
        raise ValueError(f"{what}: xacro: stopped after {timeout:g} s of wall-clock time, "
                         f"the limit ({timeout_name})")
    if stopped == "report":
        raise ValueError(f"{what}: xacro: more than {_REPORT_BYTES} bytes of messages; "
                         f"xacro was stopped there")
    if status in (-signal.SIGXCPU, -signal.SIGKILL):
        raise ValueError(f"{what}: xacro: stopped after {max(1, math.ceil(timeout))} s of "
                         f"CPU time, the limit ({timeout_name})")
    try:
        told = json.loads(report.decode("utf-8", "replace"))
        if not isinstance(told, dict):
            raise ValueError
    except ValueError:
        told = {"error": " ".join(report.decode("utf-8", "replace").split()[-40:])
                or f"the xacro process ended with status {status}"}
    if warn is not None and told.get("warnings"):
        warn(f"{what}: xacro: {told['warnings']}")
    where = told.get("in")
    if told.get("limit") == "memory":
        raise ValueError(f"{what}: xacro: ran out of its memory limit of "
                         f"{memory / 2**20:.0f} MiB")
    if told.get("entities"):
        inside = f" (in {where})" if where and where != path else ""
        raise ValueError(f"{what}{inside}: the DOCTYPE declares XML entities "
                         f"({told['entities']}); URDF needs no DTD and ROS's URDF parser "
                         f"does not expand custom entities: write their text out in place")
    if status != 0 or told.get("error"):
        message = told.get("error") or f"the xacro process ended with status {status}"
        inside = f" (in {where})" if where and where != path else ""
        if uid >= 0 and "Permission denied" in message:
            inside += f" (xacro runs as the user {XACRO_USER!r}, who must be able to read it)"
        raise ValueError(f"{what}: xacro: {message}{inside}")
    return out.decode("utf-8")


def _run_child(command: list[str], env: dict[str, str], timeout: float,
               max_bytes: int) -> tuple[bytes, bytes, str | None, int]:
    """Run ``command``; return ``(stdout, stderr, stopped, returncode)``.

    ``stopped`` is "output" when stdout went above ``max_bytes``, "report" when stderr went
    above :data:`_REPORT_BYTES`, "wall" after ``timeout`` seconds, else None; the child's
    process group is then killed (SIGKILL). Both pipes are read as they fill.
    """
    try:
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, close_fds=True, cwd="/", env=env,
                                   process_group=0)
    except OSError as exc:
        raise ValueError(f"cannot start the xacro process {command[0]!r}: {exc}") from None
    try:
        return _read_child(process, command, timeout, max_bytes)
    finally:
        if process.returncode is None:  # an exception here (e.g. KeyboardInterrupt)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def _read_child(process: "subprocess.Popen[bytes]", command: list[str], timeout: float,
                max_bytes: int) -> tuple[bytes, bytes, str | None, int]:
    """Read the pipes of ``process`` as :func:`_run_child` says, and reap it."""
    assert process.stdout is not None and process.stderr is not None
    out, err = process.stdout, process.stderr
    deadline = time.monotonic() + timeout
    chunks: dict[int, list[bytes]] = {out.fileno(): [], err.fileno(): []}
    sizes = {out.fileno(): 0, err.fileno(): 0}
    caps = {out.fileno(): max_bytes, err.fileno(): _REPORT_BYTES}
    stopped = None
    with selectors.DefaultSelector() as selector:
        for fd in chunks:
            selector.register(fd, selectors.EVENT_READ)
        while selector.get_map() and stopped is None:
            left = deadline - time.monotonic()
            if left <= 0:
                stopped = "wall"
                break
            for key, _ in selector.select(left):
                data = os.read(key.fd, 1 << 16)
                if not data:
                    selector.unregister(key.fd)
                    continue
                chunks[key.fd].append(data)
                sizes[key.fd] += len(data)
                if sizes[key.fd] > caps[key.fd]:
                    stopped = "output" if key.fd == out.fileno() else "report"
    try:
        if stopped is None:
            status = process.wait(max(0.0, deadline - time.monotonic()))
        else:
            raise subprocess.TimeoutExpired(command, timeout)
    except subprocess.TimeoutExpired:
        stopped = stopped or "wall"
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        status = process.wait()
    finally:
        stdout, stderr = b"".join(chunks[out.fileno()]), b"".join(chunks[err.fileno()])
        out.close()
        err.close()
    return stdout, stderr, stopped, status
