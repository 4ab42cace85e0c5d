"""The stop's state, shared by the executable (bin/manip_dynamics_node) and the node's main().

The executable's signal handler never raises: an exception raised asynchronously, wherever
the main thread is, breaks C and C++ code that calls back into Python (an abort:
terminate() on a nanobind::python_error when it landed in manifold3d's module init,
imported by trimesh; an unrelated RuntimeError from rclpy's take_message under a
joint_states flood). Instead the stages below say what a stop does (docs/design.md).
Standard library only.
"""

import threading

#: Set by main() just before rclpy.init(). A stop signal before it needs no teardown: the
#: executable exits at once.
ROS_STARTING = threading.Event()
#: Set by the executable when SIGINT or SIGTERM arrives. Until SPINNING, the start-up stops
#: at its next step (:func:`stop_if_signalled`); rclpy's handler has shut the context down.
SIGNALLED = threading.Event()
#: Set by main() just before the executor spins: from then on rclpy's own signal handler
#: shuts the context down and spin() returns between two callbacks.
SPINNING = threading.Event()
#: Set once main() has taken a stop (signal or shutdown) and tears down. Until then the
#: executable shuts rclpy down again (a signal before rclpy.init() installed its handler)
#: and, before SPINNING, ends the process if a start-up step outlasts its grace period.
STOPPING = threading.Event()


class StoppedWhileStarting(Exception):
    """A stop signal came while the node was starting: main() tears down, exit code 0."""


def stop_if_signalled() -> None:
    """Raise StoppedWhileStarting if a stop signal came and the executor does not spin yet.

    Called between the start-up's steps (the model's build and warm-up); a no-op once the
    node spins (a model built then, for a parameter change, is the executor's callback and
    the executor itself stops after it).
    """
    if SIGNALLED.is_set() and not SPINNING.is_set():
        raise StoppedWhileStarting("stop signal during the start-up")
