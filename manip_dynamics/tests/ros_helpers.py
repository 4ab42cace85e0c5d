"""Launch-free rclpy test harness: a private Context and executor per test.

Every wait has a timeout and every test asserts that what it waited for
happened. Each harness works in a namespace of its own, so tests in one
process never hear each other's topics.
"""

import itertools
import os
import signal
import subprocess
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from manip_dynamics.client import FIRST_RESEND, send_until_answered

CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config")
_COUNTER = itertools.count()


def config_text(name):
    """Return the text of a file shipped in config/."""
    with open(os.path.join(CONFIG, name)) as f:
        return f.read()


def unique_namespace(prefix="t"):
    """Return a namespace no other test of this run uses."""
    return f"/{prefix}{os.getpid()}_{next(_COUNTER)}"


def start_node(harness, **parameters):
    """Start a manip_dynamics node with these parameter values in ``harness``; return it."""
    from rclpy.parameter import Parameter

    from manip_dynamics.ros.node import ManipDynamicsNode

    overrides = [Parameter(name, value=value) for name, value in parameters.items()]
    return harness.add(ManipDynamicsNode(context=harness.context, namespace=harness.namespace,
                                         parameter_overrides=overrides))


class Harness:
    """A private rclpy context with an executor, the node under test and a client node."""

    def __init__(self, namespace=None):
        """Initialise a context of its own; add nodes with :meth:`add`."""
        self.namespace = namespace or unique_namespace()
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.client = rclpy.create_node("test_client", namespace=self.namespace,
                                        context=self.context)
        self.executor.add_node(self.client)
        self.nodes = [self.client]
        self._clients = {}  # (service type, name) -> the client call() uses
        self._answered = set()  # keys of _clients that have had an answer

    def add(self, node):
        """Spin ``node`` in this harness's executor; return it."""
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def close(self):
        """Destroy every node and shut the context down."""
        self.executor.shutdown(timeout_sec=1.0)
        for node in self.nodes:
            node.destroy_node()
        self.context.try_shutdown()

    def spin_until(self, predicate, timeout=5.0):
        """Spin until ``predicate()`` is true or ``timeout`` s pass; return its last value."""
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def call(self, srv_type, name, request, timeout=5.0):
        """Call service ``name`` and return the response; fail the test on a timeout.

        One client per service, kept: a new client per call made the node's server wait
        for each new client's discovery, and a server's first answer to a client it has not
        matched yet is lost (rmw_fastrtps: "failed to send response (timeout): client will
        not receive response", seen in the node's log of a failed clean-clone run). So an
        unanswered request is sent again at growing intervals, by the package client's own
        :func:`manip_dynamics.client.send_until_answered`: from 0.05 s on a client's first
        call, from 0.5 s later on (a node restarted in this namespace is a new server to it).

        Except a parameter change (a service named ``*set_parameters*``): it is not
        idempotent in time — a copy of "set A" that arrives after a later "set B" (a 10 MB
        copy overtaken by a small request) undoes B. Its client's first call is an empty
        request (no parameter: changes nothing), sent until answered, so that the server has
        matched the client; then the real request is sent once.
        """
        key = (srv_type, name)
        client = self._clients.get(key)
        if client is None:
            client = self._clients[key] = self.client.create_client(srv_type, name)
        assert self.spin_until(client.service_is_ready, timeout), f"service {name} not ready"

        def wait_any(futures, until):
            self.spin_until(lambda: any(f.done() for f in futures),
                            max(0.0, until - time.monotonic()))
            return next((f for f in futures if f.done()), None)
        resend = 0.5 if key in self._answered else FIRST_RESEND
        if "set_parameters" in name.rsplit("/", 1)[-1]:
            if key not in self._answered:
                assert send_until_answered(client, srv_type.Request(), wait_any,
                                           time.monotonic() + timeout, resend) is not None, \
                    f"no answer from {name} to an empty request within {timeout} s"
                self._answered.add(key)
            resend = None
        done = send_until_answered(client, request, wait_any, time.monotonic() + timeout,
                                   resend)
        assert done is not None, \
            f"no answer from {name} within {timeout} s (resent at growing intervals)"
        self._answered.add(key)
        return done.result()

    def listen(self, msg_type, topic, qos=10):
        """Subscribe ``topic``; return the list that received messages are appended to."""
        received = []
        self.client.create_subscription(msg_type, topic, received.append, qos)
        return received

    def publish_description(self, xml, topic="robot_description"):
        """Publish a robot description as robot_state_publisher does (transient local)."""
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        publisher = self.client.create_publisher(String, topic, qos)
        publisher.publish(String(data=xml))
        return publisher


def interrupt(process, timeout=10.0):
    """SIGINT a node process started with piped output; return (output, stopped in time).

    A process still running after ``timeout`` s is killed (then ``stopped`` is False).
    """
    process.send_signal(signal.SIGINT)
    try:
        output, _ = process.communicate(timeout=timeout)
        return output, True
    except subprocess.TimeoutExpired:
        process.kill()
        output, _ = process.communicate()
        return output, False
