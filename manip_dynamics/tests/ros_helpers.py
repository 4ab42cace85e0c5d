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

        Each call makes a new client, and the first answer of a server to a client it
        discovered a moment ago can be lost: rmw_fastrtps waits a moment for its response
        writer to match the new client, then drops the answer ("failed to send response
        (timeout): client will not receive response", seen in the node's log of a failed
        clean-clone run). As the package's client does (manip_dynamics.client), the request
        is sent again at growing intervals until one is answered: every service of the node
        answers the same request the same way.
        """
        client = self.client.create_client(srv_type, name)
        try:
            assert self.spin_until(client.service_is_ready, timeout), f"service {name} not ready"
            deadline = time.monotonic() + timeout
            futures, interval = [client.call_async(request)], 0.05
            while time.monotonic() < deadline:
                self.spin_until(lambda: any(f.done() for f in futures),
                                min(interval, deadline - time.monotonic()))
                if any(f.done() for f in futures):
                    return next(f for f in futures if f.done()).result()
                futures.append(client.call_async(request))
                interval *= 2.0
            raise AssertionError(f"no answer from {name} within {timeout} s "
                                 f"({len(futures)} requests sent)")
        finally:
            self.client.destroy_client(client)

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
