"""What a person sees first: make setup's output and make run's domain.

setup.sh prints only its own lines (what it does, how long it takes); colcon's warning
about the venv's missing local_setup files is gone (checked on a tiny package built with
the same environment, scripts/venv-colcon, in a temporary folder: seconds, not the
minutes of a first build of the real packages). make run uses the shell's ROS_DOMAIN_ID,
else ROS's default, so that a client from another shell finds it.
"""

import os
import signal
import subprocess

import numpy as np
import rclpy

from manip_dynamics.client import ManipDynamicsClient

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
COLCON_WARNING = "doesn't contain any 'local_setup."
NODE_COMPILING_WARNING = "compiling the kernels (about"
PUMA_JOINTS = [f"joint{i}" for i in range(1, 7)]


def test_setup_when_nothing_changed_prints_only_its_own_lines():
    """Run twice: the first brings the build up to date (make test has, usually), the second
    finds nothing changed. Neither gives colcon's venv warning or the node's "compiling the
    kernels" warning; the second prints nothing but setup's own lines."""
    for _ in range(2):
        run = subprocess.run(["bash", os.path.join(ROOT, "scripts", "setup.sh")], cwd=ROOT,
                             capture_output=True, text=True, timeout=900)
        output = run.stdout + run.stderr
        assert run.returncode == 0, output
        assert COLCON_WARNING not in output and NODE_COMPILING_WARNING not in output, output
    for line in output.splitlines():
        assert not line.strip() or line.startswith(("setup: ", "fill_kernel_cache: ")), line


def _tiny_package(folder):
    """Write an ament_python package 'tiny_pkg' under ``folder``; return its parent."""
    package = folder / "src" / "tiny_pkg"
    (package / "tiny_pkg").mkdir(parents=True)
    (package / "resource").mkdir()
    (package / "tiny_pkg" / "__init__.py").write_text("")
    (package / "resource" / "tiny_pkg").write_text("")
    (package / "package.xml").write_text(
        '<?xml version="1.0"?>\n<package format="3"><name>tiny_pkg</name>'
        '<version>0.0.0</version><description>a test package</description>'
        '<maintainer email="test@example.com">test</maintainer><license>MIT</license>'
        '<export><build_type>ament_python</build_type></export></package>\n')
    (package / "setup.py").write_text(
        "from setuptools import setup\n"
        "setup(name='tiny_pkg', version='0.0.0', packages=['tiny_pkg'], data_files=[\n"
        "    ('share/ament_index/resource_index/packages', ['resource/tiny_pkg']),\n"
        "    ('share/tiny_pkg', ['package.xml'])])\n")
    return folder / "src"


def test_colcon_in_the_setup_environment_gives_no_venv_warning(tmp_path):
    """setup.sh's colcon (scripts/venv-colcon) builds a package without the venv warning.

    The same colcon in the plain venv environment (AMENT_PREFIX_PATH the venv, as the
    wheels need) says it: so this test sees the warning if venv-colcon stops hiding it.
    """
    source = _tiny_package(tmp_path)
    command = ["build", "--base-paths", str(source), "--build-base", str(tmp_path / "build"),
               "--install-base", str(tmp_path / "install")]
    env = {k: v for k, v in os.environ.items() if k != "COLCON_EXTENSION_BLOCKLIST"}
    run = subprocess.run([os.path.join(ROOT, "scripts", "venv-colcon"), "--log-base",
                          str(tmp_path / "log")] + command, cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    assert COLCON_WARNING not in run.stdout + run.stderr, run.stdout + run.stderr
    assert (tmp_path / "install" / "tiny_pkg" / "share" / "tiny_pkg" / "package.xml").is_file()
    venv = os.path.join(ROOT, ".venv")
    plain = dict(env, AMENT_PREFIX_PATH=venv, PATH=os.path.join(venv, "bin") + os.pathsep +
                 env.get("PATH", ""))
    run = subprocess.run([os.path.join(venv, "bin", "colcon"), "--log-base",
                          str(tmp_path / "log2")] + command, cwd=tmp_path, env=plain,
                         capture_output=True, text=True, timeout=300)
    assert COLCON_WARNING in run.stdout + run.stderr  # what the test would see


def test_make_run_sets_no_domain_of_its_own():
    """With ROS_DOMAIN_ID unset, make run's commands leave it unset: ROS's default domain."""
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    run = subprocess.run(["make", "-n", "run"], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    recipe = run.stdout  # setup's command, then the run recipe's
    assert "manip_dynamics_node" in recipe, recipe
    assert "ROS_DOMAIN_ID=$domain" not in recipe and "% 100" not in recipe, recipe
    assert "ROS's default domain 0" in recipe, recipe


def test_make_run_is_found_on_the_shells_domain(ros_context):
    """make run on this shell's ROS_DOMAIN_ID: says so, and a client on it gets answers."""
    domain = ros_context.get_domain_id()
    process = subprocess.Popen(["make", "--no-print-directory", "run"], cwd=ROOT,
                               env=dict(os.environ, ROS_DOMAIN_ID=str(domain)),
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               start_new_session=True)
    node = rclpy.create_node("make_run_caller", context=ros_context)
    client = ManipDynamicsClient(node, "/", joint_names=PUMA_JOINTS, timeout=60.0)
    try:
        result = client.compute_jacobian(np.zeros(6))
        assert result.J.shape == (6, 6) and result.tip_frame == "tool0"
    finally:
        client.destroy()
        node.destroy_node()
        os.killpg(process.pid, signal.SIGINT)  # Ctrl-C in make run's terminal
        try:
            output, _ = process.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            output, _ = process.communicate()
    assert f"on ROS_DOMAIN_ID={domain} (the shell's)" in output, output
    assert "  scripts/in-env python scripts/client_example.py" in output, output
