"""The static checks of make test: flake8, pydocstyle and mypy, each as a failing test.

Each tool runs as a subprocess from the package folder, where setup.cfg configures all
three (flake8: lines up to 100; pydocstyle: its PEP 257 defaults; mypy: the library under
disallow_untyped_defs, msg_adapters and the rest under check_untyped_defs, ros/ and the
client in mypy's default mode, the kernels not checked). A finding fails the test with the
tool's own output. The last test shows that each tool, so configured, does fail on a defect.
"""

import os
import subprocess
import sys
import textwrap

import pytest

PACKAGE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # has setup.cfg
LINTED = ["manip_dynamics", "msg_adapters", "tests", os.path.join("..", "scripts")]
TOOLS = {
    "flake8": ["-m", "flake8", *LINTED],
    "pydocstyle": ["-m", "pydocstyle", *LINTED],
    "mypy": ["-m", "mypy"],  # the files of setup.cfg's [mypy]
}


def run(arguments, cwd=PACKAGE):
    """Return (exit code, output) of ``python arguments`` in ``cwd``."""
    done = subprocess.run([sys.executable, *arguments], cwd=cwd, capture_output=True,
                          text=True, timeout=600)
    return done.returncode, (done.stdout + done.stderr).strip()


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_tree_passes(tool):
    code, output = run(TOOLS[tool])
    assert code == 0, f"{tool} found problems (exit {code}):\n{output}"


def test_each_tool_fails_on_a_defect(tmp_path):
    # A module with a line of 101 characters, a public function without a docstring and
    # an annotated function that returns the wrong type: each tool, with the package's
    # configuration, names its defect and exits non-zero.
    bad = tmp_path / "bad.py"
    bad.write_text(textwrap.dedent('''\
        """A module with one defect for each tool."""


        def undocumented(x: int) -> str:
            return x


        LONG = "%s"
        ''') % ("x" * 92))
    config = os.path.join(PACKAGE, "setup.cfg")
    expected = {"flake8": (["-m", "flake8", "--config", config, str(bad)], "E501"),
                "pydocstyle": (["-m", "pydocstyle", "--config", config, str(bad)], "D103"),
                "mypy": (["-m", "mypy", "--config-file", config, "--no-incremental", str(bad)],
                         "Incompatible return value type")}
    for tool, (arguments, finding) in expected.items():
        code, output = run(arguments, cwd=str(tmp_path))
        assert code != 0 and finding in output, f"{tool} (exit {code}):\n{output}"
