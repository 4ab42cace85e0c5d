"""The long requests: check_trajectory and retime_trajectory, served off the executor's thread.

A request of 100 000 points takes seconds of this process: rclpy reads it into Python
messages (about 1.2 s on the executor thread that takes it, before any callback runs), the
library computes (0.3 s to check, 2 s to retime) and rclpy writes the reply (0.2 s). On the
node's own SingleThreadedExecutor that stalled everything meanwhile: joint_states, every
other service, the timers. So the services whose table entry says ``long``
(:data:`.services.SERVICES`) are served by a second node, ``<name>_long_requests`` in the
node's namespace, under the node's own service names (``~/check_trajectory`` of the node),
spun by an executor of its own in a thread of its own (:class:`LongRequests`). rclpy's
deserialization, the computation and the reply then run in that thread, and the node's
thread goes on; both share the GIL, so:

- while that thread runs a request, the interpreter's switch interval is
  :data:`SWITCH_INTERVAL` (instead of 5 ms), so that the node's thread, woken by a
  joint_states message, gets the GIL within that time;
- the garbage collector is off while it runs a request (on again after): reading 100 000
  points makes half a million objects, and the full collections that their count triggers
  held the GIL for 150-230 ms each;
- the library's long passes release the GIL or are cut into short calls (the kernels'
  ``nogil`` passes, :data:`manip_dynamics.dynamics.CHUNK`).

One request at a time: the long requests wait in their services' queues (depth 100 each,
the node's SERVICE_QOS) and are answered in turn; a short check_trajectory waits behind a
long one. Each is computed on the Robot current when its computation starts (an immutable
snapshot): a set_payload or a new model meanwhile is answered at once by the node's thread
and applies to the next request. A long service never changes the robot (the node's thread
alone does). At the node's stop a request still running is not waited for: its thread ends
with the process (or, in a process that goes on, once the request's computation ends; its
answer is then not sent).
"""

import gc
import os
import sys
import threading
from contextlib import contextmanager

from rclpy.executors import Executor, ShutdownException, TimeoutException
from rclpy.node import Node
from rclpy.parameter import Parameter

from .answers import AnswerSender

#: s: the interpreter's switch interval while a long request runs (Python's default 5 ms
#: let the node's thread have the GIL at most every 5 ms: 200 joint_states a second).
SWITCH_INTERVAL = 0.0002
#: The thread's nice value (Linux: per thread): when the node's thread and this one want more
#: CPU than the machine has, the node's thread (joint_states at up to 1 kHz) gets it first.
NICENESS = 10
JOIN_TIMEOUT = 0.2  # s the stop waits for the thread (a request running is not waited for)


@contextmanager
def long_request_mode():
    """Within: the garbage collector off and the switch interval SWITCH_INTERVAL."""
    interval, collecting = sys.getswitchinterval(), gc.isenabled()
    sys.setswitchinterval(SWITCH_INTERVAL)
    gc.disable()
    try:
        yield
    finally:
        if collecting:
            gc.enable()
        sys.setswitchinterval(interval)


class LongRequestExecutor(Executor):
    """A single-threaded executor that runs each callback in :func:`long_request_mode`.

    The custom executor of ros2/examples (rclpy/executors): ``spin_once`` waits for one
    ready callback and runs it here; the mode covers rclpy's reading of the request, the
    callback and the reply, and not the wait between requests.
    """

    def spin_once(self, timeout_sec=None):
        """Wait for one ready callback (at most ``timeout_sec`` s) and run it."""
        try:
            handler, _, _ = self.wait_for_ready_callbacks(timeout_sec=timeout_sec)
        except (TimeoutException, ShutdownException):
            return
        with long_request_mode():
            handler()
        handler.result()  # what the callback raised, raised here


class LongRequests:
    """The node's long services on a node and an executor of their own, in their own thread.

    Args:
        node: the node whose services these are (its context, namespace and logger).
        entries: the :class:`.services.Service` entries to serve.
        serve: ``serve(entry)`` returns the callback of an entry (the node's own).
        qos: the services' QoS profile.

    """

    def __init__(self, node, entries, serve, qos):
        """Make the second node and its services; :meth:`start` spins them."""
        self.log = node.get_logger()
        # Its own arguments only: the process's remappings (a __node:= rename) would give it
        # the node's own name; its services get the node's resolved names.
        self.node = Node(f"{node.get_name()}_long_requests", namespace=node.get_namespace(),
                         context=node.context, use_global_arguments=False,
                         start_parameter_services=False, enable_rosout=False,
                         parameter_overrides=[Parameter("start_type_description_service",
                                                        value=False)])
        self.services = [self.node.create_service(
            entry.type, node.resolve_service_name(f"~/{entry.name}"), serve(entry),
            qos_profile=qos) for entry in entries]
        sender = AnswerSender(self.node, self.log)  # its timer runs in this node's thread
        for service in self.services:
            sender.wrap(service)
        self.executor = LongRequestExecutor(context=node.context)
        self.executor.add_node(self.node)
        self._stopping = False
        self._thread = threading.Thread(target=self._spin, name="long_requests", daemon=True)

    def start(self):
        """Start serving (the thread)."""
        self._thread.start()

    def _spin(self):
        try:  # the CPU to the node's thread first, where the two want more than there is
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), NICENESS)
        except (AttributeError, OSError):  # not Linux (a process-wide priority), or refused
            pass
        try:
            self.executor.spin()
        except Exception as exc:  # the context shut down, or a reply to a destroyed service
            if not self._stopping and self.node.context.ok():
                self.log.error(f"long requests: {type(exc).__name__}: {exc}; no longer "
                               f"served")

    def stop(self):
        """Stop serving: the executor shut down, the node destroyed; not waiting for a request."""
        self._stopping = True
        self.executor.shutdown(timeout_sec=0.0)
        if self._thread.is_alive():
            self._thread.join(timeout=JOIN_TIMEOUT)
        self.node.destroy_node()
