"""Shared set-up of the manip_dynamics test suite.

Run the suite with ``make test``; it builds everything first and sources the environment.
"""

import os
import sys

import pytest

# Before any ROS import. DDS discovery stays on loopback: these machines may send nothing off
# the host. Generated message classes check field types (read when their module is imported),
# so that an int or numpy.float32 in a float64 field fails loudly instead of sending garbage.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_PYTHON_CHECK_FIELDS', '1')

# make test runs the suite in pytest-xdist workers (gw0, gw1, ...): each on a ROS_DOMAIN_ID of
# its own, the run's plus the worker's number, so that no worker hears another's nodes (the
# namespaces keep one worker's tests apart; /diagnostics and the graph are domain-wide). The
# node processes a test starts inherit it.
_WORKER = os.environ.get('PYTEST_XDIST_WORKER', '')
if _WORKER.startswith('gw'):
    _RUN_DOMAIN = int(os.environ.get('ROS_DOMAIN_ID', '0'))
    os.environ['ROS_DOMAIN_ID'] = str(_RUN_DOMAIN + int(_WORKER[2:]))

# The package's own modules (manip_dynamics, msg_adapters) from the source tree, so the pure
# numpy library imports the same with or without the colcon overlay.
PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if PACKAGE_ROOT not in sys.path:
    sys.path.insert(0, PACKAGE_ROOT)


@pytest.fixture
def ros_context():
    """Yield an initialised rclpy context of its own, shut down after the test."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


@pytest.fixture
def harness():
    """Yield a :class:`ros_helpers.Harness` (private context, executor, client), closed after."""
    from ros_helpers import Harness

    h = Harness()
    try:
        yield h
    finally:
        h.close()


@pytest.fixture
def readable_dir():
    """Yield a fresh directory xacro's user can read (pytest's tmp_path is root's alone, 0700).

    The xacro child runs as ``nobody`` when the tests run as root, and opens the files as
    that user.
    """
    import pathlib
    import shutil
    import tempfile

    path = pathlib.Path(tempfile.mkdtemp(prefix="manip_dynamics_test_"))
    path.chmod(0o755)
    try:
        yield path
    finally:
        shutil.rmtree(path)
