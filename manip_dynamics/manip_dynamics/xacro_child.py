"""The child process that expands a xacro file: run as a script, never imported by the node.

A xacro file is code (xacro evaluates ``${...}`` as Python, and its name filter can be
bypassed), so :func:`manip_dynamics.description.read_description` runs xacro here, in a
fresh interpreter started by :mod:`subprocess` (no inherited descriptors, stdin from
/dev/null, a minimal environment), never in the node. The steps, in order:

1. import xacro and everything it imports lazily (yaml, ament_index_python, lxml): the
   interpreter and its standard library may sit where the unprivileged user cannot read
   (here under /root);
2. when started as root with a user given: ``setgroups([])``, ``setgid(gid)``,
   ``setuid(uid)`` (real, effective and saved ids: irrevocable), checked by trying to get
   root back;
3. resource limits, soft = hard: RLIMIT_CPU (seconds of CPU time: SIGXCPU kills it),
   RLIMIT_AS (bytes of address space: a MemoryError), RLIMIT_FSIZE = 0 (no byte written to
   any file: EFBIG, SIGXFSZ ignored), RLIMIT_NPROC = 0 (no new process, for a non-root
   user), RLIMIT_CORE = 0;
4. xacro's ``parse`` is wrapped so that every file it reads (the top file and each
   ``xacro:include``) is refused when its DTD declares entities, before expat sees it;
5. ``xacro.process_file``; the XML (``toprettyxml(indent="  ")``, UTF-8) goes to stdout.

Command line: ``python -s -B xacro_child.py PATH MAPPINGS_JSON CPU_SECONDS MEMORY_BYTES
UID GID`` (UID and GID -1: keep the user). stderr gets one JSON object at the end:
``{"error": str or null, "in": file or null, "entities": [names] or null, "warnings": str,
"limit": "memory" or null}``; the parent (:func:`manip_dynamics.description._run_child`)
caps what it reads of both streams and kills the process group at its wall-clock limit.
"""

import importlib
import io
import json
import os
import resource
import signal
import sys
from typing import Any


def _import_everything() -> None:
    """Import what xacro would import later, while the interpreter's files are readable."""
    import xml.dom.expatbuilder  # noqa: F401  (minidom.parse imports these on first use)
    import xml.dom.minidom  # noqa: F401
    import xml.dom.xmlbuilder  # noqa: F401
    import xml.parsers.expat  # noqa: F401

    import ament_index_python.packages  # noqa: F401
    import lxml.etree  # noqa: F401
    import xacro  # noqa: F401
    import xacro.substitution_args  # noqa: F401
    importlib.import_module("yaml")  # xacro.load_yaml imports it on first use


def _drop_privileges(uid: int, gid: int) -> None:
    """Become ``uid``:``gid`` with no supplementary groups, for good."""
    if uid < 0:
        return
    os.setgroups([])
    os.setgid(gid)
    os.setuid(uid)
    try:
        os.setuid(0)
    except PermissionError:
        return
    raise SystemExit("xacro_child: root could be regained after setuid")


def _limit(cpu_seconds: int, memory_bytes: int) -> None:
    """Set the resource limits (soft = hard) of this process."""
    limits = [(resource.RLIMIT_CPU, cpu_seconds), (resource.RLIMIT_AS, memory_bytes),
              (resource.RLIMIT_FSIZE, 0), (resource.RLIMIT_CORE, 0)]
    if os.getuid() != 0:  # root ignores RLIMIT_NPROC; for a user it forbids fork
        limits.append((resource.RLIMIT_NPROC, 0))
    for which, value in limits:
        resource.setrlimit(which, (value, value))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write to a file fails (EFBIG) instead


class EntityRefused(Exception):
    """A file xacro reads declares entities in its DTD: ``file`` and the entity ``names``."""

    def __init__(self, file: str, names: list[str]):
        """Keep the absolute path ``file`` and the entity ``names`` it declares."""
        super().__init__(file, names)
        self.file, self.names = file, names


def _declared_entities(data: bytes) -> list[str]:
    """Return the names of the entities the internal DTD of XML ``data`` declares."""
    from lxml import etree

    events = etree.iterparse(io.BytesIO(data), events=("start",), resolve_entities=False,
                             huge_tree=True, no_network=True, load_dtd=False)
    try:
        for _, root in events:
            dtd = root.getroottree().docinfo.internalDTD
            return [] if dtd is None else [entity.name for entity in dtd.iterentities()]
    except etree.XMLSyntaxError:
        pass  # expat, in xacro, says what is wrong
    return []


def _guard_parse(xacro: Any) -> None:
    """Wrap ``xacro.parse`` to refuse any file it reads whose DTD declares entities."""
    import xml.dom.minidom

    original = xacro.parse

    def parse(inp: Any, filename: Any = None) -> Any:
        if inp is not None:
            return original(inp, filename)
        name = os.path.join(xacro.root_dir, filename)
        try:
            with open(name, "rb") as f:
                data = f.read()
        except OSError:
            return original(inp, filename)  # xacro's own message for an unreadable file
        names = _declared_entities(data)
        if names:
            raise EntityRefused(os.path.abspath(name), names)
        return xml.dom.minidom.parseString(data)

    xacro.parse = parse


def _xacro_message(exc: BaseException) -> str:
    """Return xacro's message for ``exc`` once (its XacroException repeats a wrapped error)."""
    inner = getattr(exc, "exc", None)
    head = str(exc.args[0]) if exc.args and exc.args[0] is not None else ""
    if inner is None or not head or not (isinstance(inner, OSError) or str(inner) in head):
        return str(exc) or repr(exc)
    head = head.replace(str(type(inner)), type(inner).__name__)
    suffix = getattr(exc, "suffix", None)
    return f"{head} {suffix}" if suffix else head


def main(argv: list[str]) -> int:
    """Expand ``argv[1]`` with the mappings of ``argv[2]``, limited as ``argv[3:]`` say."""
    path, mappings = argv[1], json.loads(argv[2])
    cpu_seconds, memory_bytes, uid, gid = (int(a) for a in argv[3:7])
    _import_everything()
    _drop_privileges(uid, gid)
    _limit(cpu_seconds, memory_bytes)
    import xacro

    _guard_parse(xacro)
    report: dict[str, Any] = {"error": None, "in": None, "entities": None, "warnings": "",
                              "limit": None}
    captured, real_stderr = io.StringIO(), sys.stderr
    sys.stderr = captured
    status = 0
    try:
        xacro.root_dir = os.curdir
        doc = xacro.process_file(path, mappings=dict(mappings), verbosity=1)
        sys.stdout.buffer.write(doc.toprettyxml(indent="  ").encode("utf-8"))
        sys.stdout.flush()
    except MemoryError:
        report["limit"], status = "memory", 1
    except EntityRefused as exc:
        report["in"], report["entities"], status = exc.file, exc.names, 1
    except BaseException as exc:  # xacro raises its own, expat's and Python's errors
        report["error"], status = " ".join(_xacro_message(exc).split()), 1
        stack = [f for f in (xacro.filestack or []) if f]
        report["in"] = stack[-1] if stack else None
    finally:
        sys.stderr = real_stderr
    report["warnings"] = captured.getvalue().strip()
    real_stderr.write(json.dumps(report))
    real_stderr.flush()
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv))
