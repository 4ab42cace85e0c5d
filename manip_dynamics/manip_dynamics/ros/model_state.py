"""The model's life in the node: where it comes from, when it is replaced, what it carries.

:class:`ModelState` holds the node's current :class:`~.robot.Robot` (or None and why), the
latest accepted joint state, the latest description heard on the topic and the payload
the user set, and decides every change of them:

- :meth:`ModelState.start`: the first model, from the parameters;
- :meth:`ModelState.parameters_changed`: a parameter change, accepted (the model rebuilt
  or its values changed) or refused with a reason;
- :meth:`ModelState.description_arrived` / :meth:`ModelState.model_built`: a description
  on the robot_description topic, built off the executor thread by a
  :class:`DescriptionLoader`, then swapped in;
- :meth:`ModelState.set_robot`: a service replaced the robot (set_payload).

The description's precedence is :func:`description_source`'s: the ``robot_description``
parameter over ``robot_description_file`` over the topic. The payload is carried over
every rebuild and reload while its frame still moves with the chain, and dropped with a
warning when it does not; every change of model or payload adds one to ``generation``.

It imports no rclpy: the node passes its logger and its parameter values, and a guard
condition for the loader; the tests drive it with plain objects.
"""

import gc
import threading
import time
from typing import Any, Callable, Optional, Protocol

from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

import numpy as np

from . import estimator, outputs, parameters, services
from .robot import Payload, Robot, make_robot, same_payload
from ..description import read_description
from ..identification import SampleBuffer
from ..kernels import cache as kernel_cache

Values = dict[str, Any]
#: Parameters whose refusal is the description's own: prefixed with where it came from.
_DESCRIBED = frozenset({"robot_description", parameters.FILE_PARAMETER})


def description_source(values: Values) -> tuple[str, Optional[str]]:
    """Return where raw parameter ``values`` say the description comes from.

    Returns ``("parameter", xml)``, ``("file", location)`` or ``("topic", None)``: the
    precedence robot_description > robot_description_file > the topic, in one place.
    """
    if values["robot_description"]:
        return "parameter", values["robot_description"]
    if values[parameters.FILE_PARAMETER]:
        return "file", values[parameters.FILE_PARAMETER]
    return "topic", None


def read_file(values: Values, warn: Optional[Callable[[str], None]] = None) -> tuple[str, str]:
    """Return ``(xml, resolved path)`` of the robot_description_file of raw ``values``.

    The file (expanded by xacro with ``xacro_arguments`` if it is a .xacro) is read with
    the limit ``max_description_bytes`` and, for xacro, ``xacro_timeout`` (the caller
    waits at most that long: on the executor thread for a parameter change);
    ``warn(text)`` gets xacro's warnings.

    Raises:
        ValueError: naming the location and the reason
            (:func:`manip_dynamics.description.read_description`).

    """
    max_bytes = parameters.checked(parameters.MAX_BYTES_PARAMETER, values)
    timeout = parameters.checked(parameters.TIMEOUT_PARAMETER, values)
    return read_description(values[parameters.FILE_PARAMETER],
                            list(values[parameters.ARGUMENTS_PARAMETER]),
                            max_bytes=max_bytes, warn=warn, names=parameters.DESCRIPTION_NAMES,
                            timeout=timeout,
                            timeout_name=f"the parameter {parameters.TIMEOUT_PARAMETER}")


def topic_sources(topic_xml: Optional[str], robot: Optional[Robot]) -> list[tuple[str, str, str]]:
    """Return the (xml, source, origin) a topic-sourced model is built from, preferred first.

    Its latest description (``topic_xml``, None if nothing was heard), then the
    description of the current ``robot`` if it came from the topic and differs (a newer
    topic description may have been refused: a parameter change still applies to the
    model in use); never a withdrawn parameter's or file's description.
    """
    sources = [] if topic_xml is None else [(topic_xml, "topic", "")]
    if robot is not None and robot.source == "topic" and robot.xml != topic_xml:
        sources.append((robot.xml, "topic", robot.origin))
    return sources


def build_robot(xml: str, source: str, values: Values, origin: str = "",
                check: Optional[Callable[[], None]] = None, first: bool = False) -> Robot:
    """Return the Robot of description ``xml`` with raw parameter ``values``, warmed up.

    :func:`.robot.make_robot`, then :func:`warm_up`. ``check()``, if given, is called
    after the model's build and between the warm-up's steps; it may raise to abandon the
    build (the node's stop during its start-up). ``first``: the node's first model, whose
    warm-up leaves the services not needed for a first answer to :func:`warm_up_rest`.

    Raises:
        ValueError: the description or a parameter is refused; the message says why.

    """
    robot = make_robot(xml, source, values, origin)
    say_if_compiling()
    warm_up(robot, check, first)
    gc.collect()  # the warm-up's garbage, now: not in the first request of the new model
    return robot


def say_if_compiling(log: Optional[Callable[[str], None]] = None) -> None:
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


_said_compiling: list[bool] = []


def warm_up(robot: Robot, check: Optional[Callable[[], None]] = None,
            first: bool = False) -> None:
    """Run every output and every service once, at q = 0, before the robot goes live.

    The library's kernels are compiled on their first call (numba; cached on disk after
    the first process): done here, so no joint_states message or service request of the
    new model waits for a kernel to load. Each service runs the requests of its table
    entry's ``warm_up`` (:data:`.services.SERVICES`; a refusal is fine: what ran is
    loaded). ``check()``, if given, is called before each step; it may raise to abandon it.
    ``first``: the node's first model: the services whose entry says ``at_start=False``
    (retime_trajectory and identify_payload, whose scipy imports alone cost about 1.4 s)
    are left out, for :func:`warm_up_rest` once the node serves.
    """
    check = check or (lambda: None)
    model = robot.model
    zeros = np.zeros(model.n)
    # The services that churn through the most memory (the fits of identify_payload and
    # retime_trajectory) first, the common ones and the outputs of joint_states last: what
    # runs next finds its code and data in the caches.
    chosen = [s for s in services.SERVICES if s.at_start or not first]
    _warm_up_services(robot, sorted(chosen, key=lambda s: s.at_start), check)
    if not first:
        check()
        estimator.warm_up(robot)
    everything = outputs.plan(dict.fromkeys(outputs.OUTPUTS, True))
    for qd in (None, zeros):
        check()
        for _ in outputs.compute(robot, zeros, qd, Time(), everything, []):
            pass


def warm_up_rest(robot: Robot, log: Optional[Any] = None) -> None:
    """Warm up the services the first model's warm-up left out (``at_start=False``).

    The node runs it in a thread of its own once it serves: the kernels hold the GIL, so
    the robot may be used by both threads; a request of such a service that comes first
    loads what it needs itself.
    """
    started = time.monotonic()
    _warm_up_services(robot, [s for s in services.SERVICES if not s.at_start], lambda: None)
    estimator.warm_up(robot)
    if log is not None:  # soak.py waits for this line before it measures memory
        log.info(f"warmed up the remaining services in {time.monotonic() - started:.2f} s")


def _warm_up_services(robot: Robot, chosen: list, check: Callable[[], None]) -> None:
    model = robot.model
    zeros = np.zeros(model.n)
    latest = JointState(name=list(model.joint_names), position=zeros.tolist(),
                        velocity=zeros.tolist(), effort=zeros.tolist())
    warm = with_warm_up_samples(robot)
    for service in chosen:
        for request in service.warm_up(model, latest):
            check()
            try:
                service.function(warm, latest, request, service.type.Response())
            except ValueError:
                pass


def with_warm_up_samples(robot: Robot) -> Robot:
    """Return a copy of ``robot`` whose sample buffer holds 4 s of a slow swing (warm-up only).

    Every joint swings 0.3 sin(2π f_j t) at its own frequency, efforts zero (1 kHz). The
    services warm up on it, so that identify_payload's fits run to their end (and find no
    load: a mass near zero, reported as impossible); the robot's own buffer stays empty.
    """
    n = robot.model.n
    t = np.arange(4000) * 1e-3
    w = 2.0 * np.pi * (0.4 + 0.1 * np.arange(n))
    q, qd, zeros = 0.3 * np.sin(np.outer(t, w)), 0.3 * w * np.cos(np.outer(t, w)), np.zeros(n)
    samples = SampleBuffer(4.0, n)
    for k in range(len(t)):
        samples.append(float(t[k]), q[k], qd[k], zeros)
    return robot._replace(samples=samples)


class Log(Protocol):
    """What ModelState says things to: the node's logger (or any test's) has these methods."""

    def info(self, text: str) -> Any:
        """Say what happened."""

    def warning(self, text: str) -> Any:
        """Say what was dropped or refused."""

    def error(self, text: str) -> Any:
        """Say why there is no model."""


class ModelState:
    """The node's current robot and everything that decides when it changes.

    Attributes:
        robot: the current Robot, or None (then ``error`` says why).
        error: why there is no robot (or why the last description was refused).
        latest: the latest accepted sensor_msgs/JointState of the current model, or None.
        topic_xml: the latest description heard on the topic, or None.
        payload: the payload the user set (carried over every new model while it can be).
        generation: +1 with every change of the model or the payload.
        warned_limits: joints already said to be outside their limits (per model).

    """

    def __init__(self, log: Log, current: Callable[[], Values], topic: str = "robot_description",
                 check: Optional[Callable[[], None]] = None):
        """Prepare; ``current()`` returns the node's raw parameter values (a dict).

        ``topic``: the description topic's full name (for messages); ``check``: passed to
        :func:`build_robot` (the node's stop during its start-up).
        """
        self.log, self.current, self.topic, self.check = log, current, topic, check
        self.robot: Optional[Robot] = None
        self.error = "no robot_description yet (parameter empty, nothing on the topic)"
        self.latest: Optional[JointState] = None
        self.topic_xml: Optional[str] = None
        self.payload: Optional[Payload] = None
        self.generation = 0
        self.warned_limits: set[str] = set()
        self.starting = False  # in start(): the first model's warm-up leaves some out
        self.warm_up_later = False  # start() built a model whose warm-up left some out
        self.loader: Optional[DescriptionLoader] = None
        self.on_change: Callable[[], None] = lambda: None  # after each change (~/model)
        # prepare()'s result: (values, changed, generation, robot or None, refusal or None)
        self._prepared: Optional[tuple] = None

    # ------------------------------------------------------------------ changes

    def start(self) -> None:
        """Build the first model from the parameters (a description parameter or file)."""
        values = self.current()
        kind, _ = description_source(values)
        if kind == "topic":
            self.error = f"no robot_description yet: waiting for a URDF on {self.topic}"
            self.log.info(
                f"no model: {self.error} (std_msgs/String, reliable, transient local, as "
                f"robot_state_publisher publishes it), or set the parameter robot_description "
                f"(the URDF XML) or {parameters.FILE_PARAMETER} (a path, file:// or "
                f"package:// URI, e.g. package://manip_dynamics/config/puma560.urdf)")
            return
        self.starting = True
        try:
            robot = self._build(values, set(parameters.NAMES))
        except ValueError as exc:
            name = "robot_description" if kind == "parameter" else parameters.FILE_PARAMETER
            self.error = f"{name} parameter refused: {exc}"
            self.log.error(f"{self.error} (no model)")
            return
        finally:
            self.starting = False
        if robot is not None:
            self.install(robot)
            self.warm_up_later = True  # the services left out: warm_up_rest, once serving

    def parameters_changed(self, changes: Values) -> Optional[str]:
        """Apply a parameter change (name -> new raw value); return None, or why it is refused.

        The model is rebuilt from the new values; a refusal changes nothing. Emptying the
        description parameters withdraws their model: the way back to the topic always
        succeeds, its latest description judged with the new values.
        """
        before = self.current()
        values = {**before, **changes}
        changed = set(changes)
        withdrawn = (description_source(values)[0] == "topic"
                     and description_source(before)[0] != "topic")
        try:
            prepared = self._take_prepared(values, changed)
            if prepared is None:
                robot = self._build(values, changed)
            elif prepared[1] is not None:
                raise prepared[1]
            else:
                robot = prepared[0]
        except ValueError as exc:
            if not withdrawn:
                self.log.warning(f"parameter change refused: {exc}")
                return str(exc)
            robot = None
            self.error = (f"robot_description parameter emptied; the topic's description is "
                          f"refused with these parameters: {exc}")
        if robot is not None:
            new_model = (bool(changed & parameters.MODEL_PARAMETERS) or self.robot is None
                         or robot.xml != self.robot.xml)
            self.install(robot, new_model)
        elif withdrawn:
            if self.topic_xml is None:
                self.error = ("robot_description parameter emptied; nothing on the "
                              "robot_description topic yet")
            self._withdraw()
        return None

    def prepare(self, changes: Values) -> None:
        """Build, in the calling thread, what :meth:`parameters_changed` of ``changes`` needs.

        Run off the executor thread by the node's parameter service (:mod:`.parameter_service`)
        just before the change is set: the file read (xacro), the model's build and warm-up.
        The result (a Robot, None, or the refusal) is kept for exactly these values, this
        model generation and this change; :meth:`parameters_changed` takes it if they still
        hold, else judges the change itself. Never raises.
        """
        values = {**self.current(), **changes}
        generation, changed = self.generation, set(changes)
        try:
            robot, refusal = self._build(values, changed), None
        except ValueError as exc:
            robot, refusal = None, exc
        except Exception:  # judged again by parameters_changed, which reports it
            return
        self._prepared = (values, changed, generation, robot, refusal)

    def _take_prepared(self, values: Values, changed: set[str]) -> Optional[tuple]:
        """Return (robot, refusal) prepared for exactly this change now, or None."""
        prepared, self._prepared = self._prepared, None
        if prepared is None or prepared[:3] != (values, changed, self.generation):
            return None
        return prepared[3:]

    def description_arrived(self, xml: str) -> None:
        """Keep a description heard on the topic; build it if the topic is the source."""
        self.topic_xml = xml
        if description_source(self.current())[0] == "topic" and self.loader is not None:
            self.loader.submit(xml, self.current())

    def model_built(self) -> None:
        """Swap in (or refuse) the model the loader built from the topic, if any is done."""
        result = None if self.loader is None else self.loader.collect()
        values = self.current()
        if result is None or description_source(values)[0] != "topic":
            return  # nothing new, or a description parameter came meanwhile: it wins
        xml, built_with, robot, error = result
        if built_with != values:
            assert self.loader is not None  # it gave the result
            self.loader.submit(xml, values)  # parameters changed meanwhile: again
            return
        if error is not None:
            reason = error if isinstance(error, ValueError) else \
                f"internal error: {type(error).__name__}: {error}"
            self.error = f"robot_description topic refused: {reason}"
            kept = "keeping the previous model" if self.robot is not None else "no model yet"
            self.log.error(f"{self.error} ({kept})")
            return
        self.install(robot)

    def set_robot(self, robot: Robot) -> None:
        """Make ``robot`` (the current one with another payload: set_payload) current."""
        if not same_payload(self.payload, robot.payload):
            self.payload = robot.payload
        self.generation += 1
        self.robot = robot._replace(generation=self.generation)
        self.on_change()

    def install(self, robot: Robot, new_model: bool = True) -> None:
        """Make ``robot`` the current one, carrying the payload: one assignment.

        The latest joint_states stays the services' default only if it fits the new model.
        """
        robot = self._carry_payload(robot)
        self.generation += 1
        self.robot = robot._replace(generation=self.generation)
        if new_model:
            self.warned_limits = set()
            if self.latest is not None:
                try:
                    robot.reader.read(self.latest)
                except ValueError:
                    self.latest = None  # another robot's joints: not this model's state
            self.log.info(self.describe())
        self.on_change()

    def _withdraw(self) -> None:
        self.robot = None  # never serve a model whose source was withdrawn
        self.generation += 1
        kept = (f" (the payload of {self.payload.mass:g} kg on '{self.payload.frame}' is kept "
                f"for the next model)" if self.payload is not None else "")
        self.log.error(f"no model: {self.error}{kept}")
        self.on_change()

    def _carry_payload(self, robot: Robot) -> Robot:
        """Return ``robot`` with the user's payload, or without it (said) if it cannot be."""
        payload = self.payload
        if payload is None:
            return robot
        try:
            return robot.carrying(payload)
        except ValueError as exc:
            self.payload = None
            self.log.warning(f"payload of {payload.mass:g} kg on '{payload.frame}' dropped: "
                             f"the new model refuses it ({exc})")
            return robot.carrying(None)

    def _build(self, values: Values, changed: set[str]) -> Optional[Robot]:
        """Return the Robot of raw parameter ``values``, or None while there is no description.

        The source is :func:`description_source`'s: the robot_description parameter, the
        robot_description_file (read again if ``changed`` names one of
        parameters.FILE_PARAMETERS, else the current robot's text is reused), or the topic
        (:func:`topic_sources`; None before the first description).

        Raises:
            ValueError: the description or a parameter is refused, saying why; a refused
                description names its source first, a refused parameter value its name.

        """
        kind, value = description_source(values)
        robot = self.robot
        if kind == "parameter":
            assert value is not None
            return self._built(value, "parameter", values, "", None)
        if kind == "file":
            if robot is not None and robot.source == "file" \
                    and not changed & parameters.FILE_PARAMETERS:
                xml, origin = robot.xml, robot.origin
            else:
                xml, origin = read_file(values, warn=self.log.warning)  # names the file
            return self._built(xml, "file", values, origin,
                               f"{parameters.FILE_PARAMETER} {value!r} ({origin})")
        sources = topic_sources(self.topic_xml, robot)
        if not sources:
            parameters.validate(values)  # no model yet: what can be checked without one
            return None
        refusals = []
        for xml, source, origin in sources:
            try:
                return self._built(xml, source, values, origin, None)
            except ValueError as exc:
                refusals.append(exc)
        raise refusals[0]  # the preferred source's

    def _built(self, xml: str, source: str, values: Values, origin: str,
               what: Optional[str]) -> Robot:
        """Build and warm up; a refused description read from a file says ``what`` it was.

        A refused parameter value (``observer_gain: ...``) is never prefixed: a refusal
        names the parameter it is about first.
        """
        try:
            return build_robot(xml, source, values, origin, check=self.check,
                               first=self.starting)
        except ValueError as exc:
            named = str(exc).split(":", 1)[0]
            if what is None or (named in parameters.NAMES and named not in _DESCRIBED):
                raise
            raise ValueError(f"{what}: {exc}") from None

    # ------------------------------------------------------------------ reading

    def describe(self) -> str:
        """Return the start-up log's line of the current model: source, chain, joints."""
        robot = self.robot
        if robot is None:
            return f"no model: {self.error}"
        model, source = robot.model, robot.source
        if source == "file":
            source = f"file {robot.parameters[parameters.FILE_PARAMETER]!r} ({robot.origin})"
        elif source == "topic":
            source = f"topic {self.topic}"
        text = (f"model from {source}: '{model.name}' {model.base_link} -> {model.tip_link}, "
                f"{model.n} joints {list(model.joint_names)}")
        if model.lumped_links:
            links = ", ".join(f"{link} ({joint})" for link, joint in model.lumped_links.items())
            text += f"; links lumped in rigidly at q = 0 (their joints are off the chain): {links}"
        return text

    def refusal(self) -> str:
        """Return the text of a request refused for want of a model."""
        return f"no model: {self.error}"


class DescriptionLoader:
    """Build the robot of each robot_description topic message off the executor thread.

    Only the newest description waits to be built. A finished build (robot or error) is
    handed back through ``guard.trigger()`` (the node's guard condition), so the node
    swaps its model on the executor thread (:meth:`ModelState.model_built`).
    """

    def __init__(self, build: Callable[[str, Values], Robot], guard: Any):
        """Start the worker; ``build(xml, values)`` returns a Robot or raises ValueError."""
        self._build, self._guard = build, guard
        self._condition = threading.Condition()
        self._request: Optional[tuple[str, Values]] = None   # newest not built yet
        self._result: Optional[tuple] = None  # newest (xml, values, robot, error) not collected
        self._stopped = False
        threading.Thread(target=self._work, name="robot_description loader",
                         daemon=True).start()

    def submit(self, xml: str, values: Values) -> None:
        """Build ``xml`` with the parameter ``values`` next, replacing any waiting request."""
        with self._condition:
            self._request = (xml, values)
            self._condition.notify()

    def collect(self) -> Optional[tuple]:
        """Return the finished (xml, values, robot or None, error or None), or None."""
        with self._condition:
            result, self._result = self._result, None
        return result

    def stop(self) -> None:
        """Stop the worker; a build in progress finishes unseen (the thread is a daemon)."""
        with self._condition:
            self._stopped = True
            self._condition.notify()

    def _work(self) -> None:
        while True:
            with self._condition:
                while self._request is None and not self._stopped:
                    self._condition.wait()
                if self._stopped:
                    return
                assert self._request is not None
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
