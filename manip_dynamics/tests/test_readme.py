"""Every command the README and the docs show in a ``sh`` block is run here, as written.

The documents are README.md and every docs/*.md. Their ``sh`` blocks are their commands
(output and diagrams are indented blocks, code is ``python``). Each command is either run by
a test below or listed in :data:`NOT_RUN` with the reason, and
:func:`test_every_documented_command_is_run_or_says_why` fails on a command that is neither,
so a new command in any document cannot go untested unnoticed. A command shown in two
documents is run once. ``ros2 run manip_dynamics manip_dynamics_node ARGS`` (ros2cli is not
in the venv) runs the installed executable it stands for with the same ARGS, through bash as
written. A node that keeps running is started, its "model from ..." log line awaited, then
stopped with SIGINT, as Ctrl-C would. Commands run from the repository's root, in the
test's own ROS_DOMAIN_ID. The documents' relative links must lead to a file and heading
that exist, and docs/node.md's services table must list every .srv of
manip_dynamics_interfaces, each with its section.
"""

import glob
import os
import re
import signal
import subprocess
import sys
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
README = os.path.join(ROOT, "README.md")
#: The documents whose commands are run: the README, then docs/*.md in name order.
DOCS = [README] + sorted(glob.glob(os.path.join(ROOT, "docs", "*.md")))
NODE_DOC = os.path.join(ROOT, "docs", "node.md")
LIBRARY_DOC = os.path.join(ROOT, "docs", "library.md")
ROS2_RUN = "ros2 run manip_dynamics manip_dynamics_node"

#: Commands not run here, by their start, and why.
NOT_RUN = {
    "make test": "the whole suite, this test among it (CI runs exactly make test)",
    "make bench": "about 6 minutes of benchmarks; not part of make test",
    "make soak": "10 minutes at 1 kHz; not part of make test",
    "make build": "rebuilds both packages from scratch (minutes) under the running tests; "
                  "make setup, which make run runs here, builds what changed",
    "make clean": "deletes install/, which the running tests use",
    "mkdir -p ~/ws/src": "a ROS 2 Jazzy machine's workspace (needs the network: git clone)",
    "cd ~/ws": "a ROS 2 Jazzy machine's workspace",
    "rosdep install": "needs a ROS 2 install and the network",
    "python3 -m pip install yourdfpy": "a ROS 2 machine's system Python, needs the network",
    "colcon build": "a ROS 2 machine's workspace build (here: make setup)",
    "source install/setup.bash": "a ROS 2 machine's workspace (here: scripts/in-env)",
}


def read(path):
    """Return the text of the file at ``path``."""
    with open(path) as f:
        return f.read()


def sh_blocks():
    """Return (document path relative to the root, block text) of every ``sh`` block."""
    return [(os.path.relpath(path, ROOT), block) for path in DOCS
            for block in re.findall(r"^```sh\n(.*?)^```", read(path), flags=re.S | re.M)]


def commands(block):
    """Return [(command, expected failure words or None)] of an ``sh`` block.

    Backslash-continued lines are joined; a trailing ``# comment`` is dropped; a comment
    line ``# fails: A ... B`` says the command before it must fail, printing A and B.
    """
    found = []
    for line in re.sub(r"\\\n\s*", "", block).splitlines():
        stripped = line.strip()
        if stripped.startswith("# fails:"):
            found[-1] = (found[-1][0], [w.strip() for w in stripped[8:].split("...")])
        elif stripped and not stripped.startswith("#"):
            found.append((re.sub(r"\s+#\s.*$", "", stripped), None))
    return found


def every_command():
    """Return [(command, expected failure words or None)] of every document, each once."""
    found = []
    for _, block in sh_blocks():
        found += [c for c in commands(block) if c not in found]
    return found


def not_run_reason(command):
    """Return why ``command`` is not run (:data:`NOT_RUN`), or None if it is."""
    return next((why for start, why in NOT_RUN.items() if command.startswith(start)), None)


def installed_executable():
    """Return the path of the installed node executable."""
    from ament_index_python.packages import get_package_prefix

    path = os.path.join(get_package_prefix("manip_dynamics"), "lib", "manip_dynamics",
                        "manip_dynamics_node")
    assert os.access(path, os.X_OK), f"not installed: {path} (run make test, it builds)"
    return path


def as_run_here(command):
    """Return ``command`` with ``ros2 run`` replaced by the installed executable."""
    return command.replace(ROS2_RUN, installed_executable()) if command.startswith(ROS2_RUN) \
        else command


def start(command):
    """Start ``command`` in bash, in a session of its own (its group gets the signals)."""
    return subprocess.Popen(["bash", "-c", command], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def wait_for_line(process, words, timeout):
    """Read ``process``'s output until a line holds ``words``; return what was read."""
    seen, deadline = [], time.monotonic() + timeout
    os.set_blocking(process.stdout.fileno(), False)
    while time.monotonic() < deadline and process.poll() is None:
        line = process.stdout.readline()
        if not line:
            time.sleep(0.05)
            continue
        seen.append(line)
        if words in line:
            return "".join(seen)
    seen.append(process.stdout.read() or "")
    pytest.fail(f"no line with {words!r} within {timeout} s (exit code {process.poll()}):\n"
                + "".join(seen))


def stop(process, timeout=15):
    """Send SIGINT to the process group, as Ctrl-C does; return the rest of the output."""
    os.killpg(process.pid, signal.SIGINT)
    try:
        os.set_blocking(process.stdout.fileno(), True)
        output, _ = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        output, _ = process.communicate()
        pytest.fail(f"did not stop on SIGINT within {timeout} s:\n{output}")
    return output


def test_every_documented_command_is_run_or_says_why():
    run_here = {"make setup", "make demo", "make run",
                "scripts/in-env python scripts/client_example.py"}
    unknown = [(doc, command) for doc, block in sh_blocks() for command, _ in commands(block)
               if not_run_reason(command) is None and command not in run_here
               and not command.startswith(ROS2_RUN) and command not in arm_block_commands()]
    assert not unknown, f"documented commands no test runs (add them here): {unknown}"
    listed = every_command()
    assert any(c.startswith(ROS2_RUN) for c, _ in listed)  # the extraction finds them
    # The docs are read too, not only the README: docs/node.md shows commands of its own.
    in_node_doc = {c for doc, block in sh_blocks() if doc == "docs/node.md"
                   for c, _ in commands(block)}
    assert any(c.startswith(ROS2_RUN) for c in in_node_doc), in_node_doc


def arm_block():
    """Return the documented block that starts a node in /arm and runs the client on it."""
    found = [block for _, block in sh_blocks() if "__ns:=/arm" in block]
    assert len(found) == 1, f"expected one block with a node in /arm, got {len(found)}"
    return found[0]


def arm_block_commands():
    """Return the commands of :func:`arm_block`."""
    return [command for command, _ in commands(arm_block())]


def first_hour_client_call():
    """Return the README's client call: the first python block of its first hour."""
    first_hour = read(README).split("## The first hour", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"^```python\n(.*?)^```", first_hour, flags=re.S | re.M)
    code, more = blocks[0], blocks[1]
    assert "ManipDynamicsClient" in code and "retime_trajectory" in more, blocks[:2]
    # The second block: the node of make run hears no joint_states, so identify_payload
    # refuses (no samples buffered) after retime_trajectory answered.
    indented = "".join("    " + line + "\n" for line in more.splitlines())
    return (code + "\nassert tool.J.shape == (6, 6) and tau.efforts.shape == (6,)\n"
            "from manip_dynamics.client import ManipDynamicsError\n"
            f"try:\n{indented}except ManipDynamicsError as refusal:\n"
            "    assert 'no buffered joint_states' in refusal.message, refusal.message\n"
            "assert fast.duration > 0 and fast.positions.shape[1] == 6\n")


def test_make_run_and_the_client_example_it_prints():
    process = start("make run")
    try:
        head = wait_for_line(process, "model from file 'package://manip_dynamics/config/"
                                      "puma560.urdf'", timeout=60)
        assert "stop it with Ctrl-C" in head, head
        # The call it prints, and the README's same command, against this node.
        printed = re.search(r"^\s+(?:ROS_DOMAIN_ID=\d+ )?(scripts/in-env python \S+)$", head, re.M)
        assert printed and (printed.group(1), None) in every_command(), head  # documented
        client = subprocess.run(["bash", "-c", printed.group(1)], cwd=ROOT, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=60)
        assert client.returncode == 0, client.stdout
        assert "camera motion in tool0: [-0.012  0.     0.01   0.     0.1    0.   ]" \
            in client.stdout, client.stdout
        # The README's own client call, against the same node.
        call = subprocess.run([sys.executable, "-c", first_hour_client_call()], cwd=ROOT,
                              text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              timeout=60)
        assert call.returncode == 0, call.stdout
    finally:
        output = stop(process)
    assert "Traceback" not in output, output


@pytest.mark.parametrize("command, fails", [c for c in every_command()
                                            if c[0].startswith(ROS2_RUN)],
                         ids=lambda value: value[:70] if isinstance(value, str) else "")
def test_ros2_run_lines_as_the_installed_executable(command, fails):
    process = start(as_run_here(command))
    if fails:
        try:
            output, _ = process.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            stop(process)
            pytest.fail(f"expected to fail, still running: {command}")
        assert process.returncode != 0, output
        assert all(words in output for words in fails), output
        return
    try:
        wait_for_line(process, "model from file", timeout=60)
    finally:
        output = stop(process)
    assert process.returncode == 0, output
    assert "Traceback" not in output, output


def test_the_block_with_a_node_in_its_own_namespace():
    process = start(arm_block())
    try:
        output, _ = process.communicate(timeout=90)
    except subprocess.TimeoutExpired:
        output = stop(process)
        pytest.fail(f"the block did not end within 90 s:\n{output}")
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 0, output
    assert "refused by /arm/manip_dynamics/compute_jacobian: tip_frame" in output, output


def test_the_library_example_runs():
    example = read(LIBRARY_DOC).split("## Example", 1)[1]
    code = re.search(r"^```python\n(.*?)^```", example, flags=re.S | re.M).group(1)
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=120)
    assert result.returncode == 0, result.stdout


def test_make_setup():
    result = subprocess.run(["make", "setup"], cwd=ROOT, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, timeout=300)
    assert result.returncode == 0, result.stdout


def test_make_demo():
    result = subprocess.run(["make", "demo"], cwd=ROOT, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, timeout=180)
    assert result.returncode == 0, result.stdout
    assert "Traceback" not in result.stdout, result.stdout


def heading_anchor(heading):
    """Return the anchor GitHub gives a markdown heading's text."""
    text = heading.strip().lower().replace("`", "")
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(path):
    """Return the anchors of the headings of the markdown file at ``path``."""
    text = re.sub(r"^```.*?^```", "", read(path), flags=re.S | re.M)  # no code blocks
    return {heading_anchor(h) for h in re.findall(r"^#+ (.*)$", text, flags=re.M)}


@pytest.mark.parametrize("doc", DOCS, ids=lambda path: os.path.relpath(path, ROOT))
def test_relative_links_lead_to_a_file_and_heading(doc):
    text = re.sub(r"^```.*?^```", "", read(doc), flags=re.S | re.M)
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+://", target):
            continue
        path, _, anchor = target.partition("#")
        path = os.path.normpath(os.path.join(os.path.dirname(doc), path)) if path else doc
        if not os.path.exists(path):
            broken.append(f"{target}: no file {os.path.relpath(path, ROOT)}")
        elif anchor and path.endswith(".md") and anchor not in anchors(path):
            broken.append(f"{target}: no heading #{anchor} in {os.path.relpath(path, ROOT)}")
    assert not broken, broken


def test_the_readme_lists_every_doc():
    readme = read(README)
    missing = [os.path.relpath(path, ROOT) for path in DOCS[1:]
               if f"]({os.path.relpath(path, ROOT)})" not in readme]
    assert not missing, f"README: docs not in its table of contents: {missing}"


def services_table():
    """Return {service name: srv type} of docs/node.md's services table (its first columns)."""
    section = read(NODE_DOC).split("\n## Services\n", 1)[1].split("\n## ", 1)[0]
    return dict(re.findall(r"^\| `~/(\w+)` \| `(\w+)` \|", section, flags=re.M))


def test_every_service_has_a_row_and_a_section_in_the_node_doc():
    srv_types = sorted(os.path.basename(path)[:-len(".srv")] for path in
                       glob.glob(os.path.join(ROOT, "manip_dynamics_interfaces", "srv", "*.srv")))
    table = services_table()
    assert srv_types and sorted(table.values()) == srv_types, \
        f"docs/node.md services table {sorted(table.values())}, srv files {srv_types}"
    headings = anchors(NODE_DOC)
    without = [name for name in table if heading_anchor(f"`~/{name}`") not in headings]
    assert not without, f"docs/node.md: services without a section: {without}"
    for name, srv_type in table.items():  # the type is the service name in CamelCase
        assert srv_type == "".join(w.capitalize() for w in name.split("_")), (name, srv_type)
