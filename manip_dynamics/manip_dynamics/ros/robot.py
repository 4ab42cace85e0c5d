"""The node's robot: a model with its validated parameters, built once, replaced at once.

:func:`build_robot` makes a :class:`Robot` from a description and parameter
values and runs every service and output once on it (:func:`warm_up`) before it
goes live; :class:`DescriptionLoader` does that off the executor thread for the
descriptions of the robot_description topic.
"""

import threading
from typing import NamedTuple

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

from . import estimator, outputs, parameters, services
from .. import payload as load
from ..description import read_description
from ..kernels import cache as kernel_cache
from ..model import Model
from .parameters import DESCRIPTION_NAMES, FILE_PARAMETER, MAX_BYTES_PARAMETER
from ..msg_adapters.joint_state import JointStateReader


class Payload(NamedTuple):
    """A rigid load fixed to a model frame (what ~/set_payload sets)."""

    frame: str             # the model frame it is fixed to (tip_link resolved at set time)
    mass: float            # m [kg], > 0
    com: np.ndarray        # (3,) centre of mass [m], frame coordinates
    inertia: np.ndarray    # (3, 3) inertia about the com [kg m^2], frame axes


class Robot(NamedTuple):
    """Everything that is replaced at once when the robot, a parameter or the payload changes.

    ``model`` is what every computation uses: ``bare_model`` (the URDF's) with ``payload``
    added (:func:`with_payload`), or ``bare_model`` itself without a payload.
    """

    model: Model
    xml: str               # the description the model came from
    source: str            # "parameter", "file" or "topic"
    reader: JointStateReader
    parameters: dict       # name -> validated value (parameters.validate), e.g. gravity (3,)
    outputs: dict          # output name -> its reusable message (outputs.messages)
    limits: list           # (name, lower, upper) per chain joint, Python floats
    bare_model: Model = None   # the model of the URDF alone (build_robot: same as model)
    payload: Payload = None    # the load carried, None for none
    origin: str = ""           # source "file": the path read (resolved); else ""


def same_payload(a, b):
    """Return True when Payloads ``a`` and ``b`` (or None) are the same load, value for value."""
    if a is None or b is None:
        return a is b
    return (a.frame == b.frame and a.mass == b.mass and np.array_equal(a.com, b.com)
            and np.array_equal(a.inertia, b.inertia))


def with_payload(robot, payload):
    """Return a new Robot: ``robot`` carrying ``payload`` (a :class:`Payload` or None).

    Always applied to ``robot.bare_model`` (a payload replaces the previous one). The
    reusable output messages are shared (same chain, frames and joint names). A Payload's
    values were checked when it was set (set_payload): they are not checked again.

    Raises:
        ValueError: the payload's frame is no frame of the model that moves with the chain
            (``frame: ...``; a reload may have removed or moved it).

    """
    bare = robot.bare_model
    if payload is None:
        return robot._replace(model=bare, payload=None)
    model = load.with_payload(bare, payload.frame, payload.mass, payload.com, payload.inertia,
                              checked=True)
    return robot._replace(model=model, payload=payload)


def description_source(values):
    """Return where raw parameter ``values`` say the description comes from.

    The precedence of the description parameters, in one place: ``robot_description``
    (the XML) over ``robot_description_file`` over the ``robot_description`` topic.

    Returns:
        ``("parameter", xml)``, ``("file", location)`` or ``("topic", None)``.

    """
    if values["robot_description"]:
        return "parameter", values["robot_description"]
    if values[FILE_PARAMETER]:
        return "file", values[FILE_PARAMETER]
    return "topic", None


def read_file(values, warn=None):
    """Return ``(xml, resolved path)`` of the robot_description_file of raw ``values``.

    The file (expanded by xacro with ``xacro_arguments`` if it is a .xacro) is read
    with the limit ``max_description_bytes``; ``warn(text)`` gets xacro's warnings.

    Raises:
        ValueError: naming the parameter, the location and the reason (see
            :func:`manip_dynamics.description.read_description`).

    """
    max_bytes = parameters.checked(MAX_BYTES_PARAMETER, values)
    return read_description(values[FILE_PARAMETER], list(values["xacro_arguments"]),
                            max_bytes=max_bytes, warn=warn, names=DESCRIPTION_NAMES)


def build_robot(xml, source, values, origin="", check=None):
    """Return the Robot of description ``xml`` with the raw parameter ``values``, warmed up.

    ``origin``: the resolved path of a description read from a file (``source`` "file").
    ``check()``, if given, is called after the model's build and between the warm-up's
    steps; it may raise to abandon the build (the node's stop during its start-up).

    Raises:
        ValueError: the description or a parameter is refused; the message says why.

    """
    max_bytes = parameters.checked(MAX_BYTES_PARAMETER, values)
    model = Model.from_urdf(xml, values["base_link"], values["tip_link"], max_bytes=max_bytes,
                            names=DESCRIPTION_NAMES)
    if model.n == 0:
        raise ValueError(f"tip_link: the chain {model.base_link} -> {model.tip_link} has no "
                         f"moving joint; choose base_link and tip_link with joints between")
    limits = list(zip(model.joint_names, model.lower.tolist(), model.upper.tolist()))
    say_if_compiling()
    robot = Robot(model, xml, source, JointStateReader(model.joint_names),
                  parameters.validate(values, model), outputs.messages(model), limits,
                  bare_model=model, origin=origin)
    warm_up(robot, check)
    return robot


def topic_sources(topic_xml, robot):
    """Return the (xml, source, origin) a topic-sourced model is built from, preferred first.

    For parameter values whose description_source is the topic: its latest description
    (``topic_xml``, None if nothing was heard), then the description of the current
    ``robot`` if it came from the topic and differs (a newer topic description may have
    been refused: a parameter change still applies to the model in use); never a
    withdrawn parameter's or file's description. Empty: nothing to build from.
    """
    sources = [] if topic_xml is None else [(topic_xml, "topic", "")]
    if robot is not None and robot.source == "topic" and robot.xml != topic_xml:
        sources.append((robot.xml, "topic", robot.origin))
    return sources


def say_if_compiling(log=None):
    """Say (once per process) that the kernels will be compiled, when the cache is not filled.

    ``log(text)`` defaults to the manip_dynamics logger's warning.
    """
    if _said_compiling or kernel_cache.is_filled():
        return
    _said_compiling.append(True)
    text = (f"compiling the kernels (about {kernel_cache.COMPILE_SECONDS} s, once per install; "
            f"scripts/setup.sh does it at install time)")
    if log is None:
        import rclpy.logging

        rclpy.logging.get_logger("manip_dynamics").warning(text)
    else:
        log(text)


_said_compiling = []


def warm_up(robot, check=None):
    """Run every output and every service once, at q = 0, before the robot goes live.

    The library's kernels are compiled on their first call (numba; cached on disk after
    the first process), which takes seconds: done here, no joint_states message or
    service request of the new model waits for it. Services get their default request
    with a latest joint state at q = 0 (a refusal is fine: what ran is compiled).
    ``check()``, if given, is called before each step (a step loads or compiles a few
    kernels: 10-100 ms with the cache filled); it may raise to abandon the warm-up.
    """
    check = check or (lambda: None)
    model = robot.model
    zeros = np.zeros(model.n)
    everything = outputs.plan(dict.fromkeys(outputs.OUTPUTS, True))
    for qd in (zeros, None):
        check()
        for _ in outputs.compute(robot, zeros, qd, Time(), everything, []):
            pass
    latest = JointState(name=list(model.joint_names), position=zeros.tolist(),
                        velocity=zeros.tolist())
    for srv_type, function in services.SERVICES:
        make = getattr(function, "warm_up_request", None)  # where the default is refused early
        first = srv_type.Request() if make is None else make(model)
        for request in [first] + _branch_requests(function, model, latest):
            check()
            try:
                function(robot, latest, request, srv_type.Response())
            except ValueError:
                pass
    check()
    estimator.warm_up(robot)


def _branch_requests(function, model, latest):
    """Return requests of service ``function`` that reach what its default request does not.

    The default request of transform_differential_motion takes the explicit transform:
    by frame names on different bodies it computes a relative pose (a kernel of its own,
    about 8 ms to load from the cache in a fresh process); compute_jacobian in other axes
    about another point; inverse_dynamics with every field given, reordered and a wrench.
    """
    srv_type = next(t for t, f in services.SERVICES if f is function)
    request = srv_type.Request()
    name = function.__name__
    if name == "transform_differential_motion":
        request.source_frame, request.target_frame = model.base_link, model.tip_link
        request.joint_state = latest
    elif name == "compute_jacobian":
        request.tip_frame = request.reference_frame = model.tip_link
        request.reference_point.x = 0.1
        request.joint_state = latest
    elif name == "inverse_dynamics":
        request.joint_names = list(reversed(model.joint_names))
        request.tip_wrench_frame = model.tip_link
        request.positions = request.velocities = request.accelerations = [0.1] * model.n
        request.tip_wrench.force.x = 1.0
    elif name == "twist_to_joint_velocities":
        request.damping = 0.01
        request.twist.twist.linear.x = 0.1
        request.joint_state = latest
    else:
        return []
    return [request]


class DescriptionLoader:
    """Build the robot of each robot_description topic message off the executor thread.

    Only the newest description waits to be built. A finished build (robot or
    error) is handed back through a guard condition, so the node swaps its model
    on the executor thread, as one assignment.
    """

    def __init__(self, build, guard):
        """Start the worker; ``build(xml, values)`` returns a Robot or raises ValueError."""
        self._build, self._guard = build, guard
        self._condition = threading.Condition()
        self._request = None   # newest (xml, parameter values) not built yet
        self._result = None    # newest (xml, values, robot, error) not collected yet
        self._stopped = False
        threading.Thread(target=self._work, name="robot_description loader",
                         daemon=True).start()

    def submit(self, xml, values):
        """Build ``xml`` with the parameter ``values`` next, replacing any waiting request."""
        with self._condition:
            self._request = (xml, values)
            self._condition.notify()

    def collect(self):
        """Return the finished (xml, values, robot or None, error or None), or None."""
        with self._condition:
            result, self._result = self._result, None
        return result

    def stop(self):
        """Stop the worker; a build in progress finishes unseen (the thread is a daemon)."""
        with self._condition:
            self._stopped = True
            self._condition.notify()

    def _work(self):
        while True:
            with self._condition:
                while self._request is None and not self._stopped:
                    self._condition.wait()
                if self._stopped:
                    return
                (xml, values), self._request = self._request, None
            try:
                robot, error = self._build(xml, values), None
            except Exception as exc:  # ValueError: refused; anything else is reported
                robot, error = None, exc
            with self._condition:
                if self._stopped:
                    return
                self._result = (xml, values, robot, error)
                self._guard.trigger()
