"""A Python client of the manip_dynamics node: one method per service, numpy in and out.

Usage (a script whose node nobody else spins)::

    import rclpy
    from manip_dynamics.client import ManipDynamicsClient

    rclpy.init()
    node = rclpy.create_node("my_controller")
    arm = ManipDynamicsClient(node, namespace="/arm", joint_names=[f"joint{i}" for i in
                                                                     range(1, 7)])
    result = arm.compute_jacobian(q, axes="tool0")  # result.J (6, n) in tool0 axes, .pose
    torques = arm.inverse_dynamics(q, qd, qdd)   # every part of τ and D(q)

Waiting. A blocking method sends its request and waits for the answer in one of two
ways, chosen per call (``spun_elsewhere=None``, the default) or fixed by the caller:

- the node is in an executor that no client spins (``node.executor`` holds it, e.g. a
  MultiThreadedExecutor spinning in a background thread): the client waits on a
  ``threading.Event`` set by the future's done callback. Calling a blocking method from
  a callback of a SingleThreadedExecutor that spins this node would wait for itself
  (and time out): there, use :meth:`ManipDynamicsClient.start`.
- otherwise (no executor, or an executor that clients spin: ``executor`` given to a
  client, or the private one): the client spins that executor itself with
  ``spin_once()`` until the answer is in or the deadline passes. The private executor
  is one SingleThreadedExecutor per node, shared by every client of that node that was
  given none (so two clients on one plain node, e.g. of arms in /left and /right, both
  spin it; it is shut down with the last of them). One thread at a time spins an
  executor; another client waiting meanwhile is woken after each callback and returns
  as soon as its own answer is in (or spins in turn when the first is done). One
  steady-clock timer per client, re-armed per call, wakes the wait at the deadline, so
  no timer is made per call.

Why not ``rclpy.spin_until_future_complete``: in rclpy 7.1.6 every pass of its loop
adds a done callback to the future; the response handler gives the future to the
executor, so those callbacks become executor tasks, of which the loop runs too few
before it returns. The executor's task list grows by about 3 per call and every wait
copies and scans it: measured here, the median call took 2 ms over the first 100 calls
on one executor, 19 ms over calls 500-599, and kept growing. ``spin_once(timeout_sec=t)``
with a changing ``t`` also builds a new rcl timer for every wait. In the client's own
spinning, a callback of the caller's node that raises propagates out of the call (as
with any ``spin_once``).

Errors: a refusal (``success`` false) raises :class:`ManipDynamicsError` carrying the
node's message; no answer in time raises :class:`ServiceTimeout` (a ``TimeoutError``)
naming the full service name; a service with no server raises
:class:`ServiceNotAvailable` (a :class:`ServiceTimeout`) after waiting ``timeout`` for it.

``client.start(client.<method>, ...)`` sends any method's request without waiting and
returns an rclpy ``Future`` whose result is the converted value (or whose ``result()``
raises); :meth:`ManipDynamicsClient.wait` waits for one. Readers of the node's outputs
(``latest_jacobian`` …) subscribe on first use, keep the newest message only and return
numpy with its frame and stamp.

The conversions (and their argument checks) are in :mod:`msg_adapters.client_messages`.
This module and :mod:`manip_dynamics.ros` are the only ones importing rclpy.
"""

import re
import threading
import time
import weakref
from typing import Any, Callable, Optional, Sequence

from numpy.typing import ArrayLike

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from manip_dynamics_interfaces import srv
from manip_dynamics_interfaces.msg import Jacobian, ModelInfo
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from .msg_adapters import client_messages as cm


def service_type(name: str) -> Any:
    """Return the srv type of service ``name``, its name in CamelCase (ComputeJacobian)."""
    found = getattr(srv, "".join(part.title() for part in name.split("_")), None)
    if found is None or not hasattr(found, "Request"):
        raise ValueError(f"service: expected one of {list(SERVICE_NAMES)}, got {name!r}")
    return found


def _snake(type_name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", type_name).lower()


#: Every service of the node: its srv types in snake_case, as the methods are named.
SERVICE_NAMES = tuple(sorted(_snake(name) for name in dir(srv)
                             if hasattr(getattr(srv, name), "Request")))


def _result(name: str) -> Callable[[Any], Any]:
    """Return the converter of service ``name``'s response: client_messages.<name>_result."""
    return getattr(cm, f"{name}_result")


_NEWEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: The outputs: topic under the node -> (type, QoS, message -> value converter).
OUTPUTS = {
    "jacobian": (Jacobian, _NEWEST, cm.jacobian_result),
    "jacobian_tool": (Jacobian, _NEWEST, cm.jacobian_result),
    "ee_pose": (PoseStamped, _NEWEST, cm.pose_stamped_reading),
    "ee_twist": (TwistStamped, _NEWEST, cm.twist_stamped_reading),
    "ee_twist_tool": (TwistStamped, _NEWEST, cm.twist_stamped_reading),
    "gravity_torques": (JointState, _NEWEST, cm.efforts_reading),
    "external_torques": (JointState, _NEWEST, cm.efforts_reading),
    "external_wrench": (WrenchStamped, _NEWEST, cm.wrench_stamped_reading),
    "external_wrench_tool": (WrenchStamped, _NEWEST, cm.wrench_stamped_reading),
    "contact": (Bool, _LATCHED, lambda msg: bool(msg.data)),
    "model": (ModelInfo, _LATCHED, lambda msg: cm.get_model_result(msg) if msg.success
              else None),
}

_SERVICE_POLL = 0.005  # s between checks for a service server that is not there yet
FIRST_RESEND = 0.05   # s before the first call to a service is sent again (then doubled)


class _Turns:
    """Whose turn it is to spin one executor: one spinning thread, the others woken.

    ``busy`` is True while a thread spins; the spinner notifies after every
    ``spin_once()``, so that a client waiting for its own answer re-checks it.
    """

    def __init__(self):
        self.condition = threading.Condition()
        self.busy = False


#: executor spun by clients -> its _Turns
_TURNS: "weakref.WeakKeyDictionary[Any, _Turns]" = weakref.WeakKeyDictionary()
#: node -> (weak reference to the private SingleThreadedExecutor its clients share, the ids
#: of the clients using it). Weak: the clients hold the executor, so a node whose clients
#: are gone without destroy() is not kept alive by this table.
_PRIVATE: "weakref.WeakKeyDictionary[Any, Any]" = weakref.WeakKeyDictionary()
_REGISTRY_LOCK = threading.Lock()


def _turns(executor):
    """Return the :class:`_Turns` of an executor that clients spin (made on first use)."""
    with _REGISTRY_LOCK:
        turns = _TURNS.get(executor)
        if turns is None:
            turns = _TURNS[executor] = _Turns()
        return turns


def _spun_by_clients(executor):
    """Whether ``executor`` is one that clients spin themselves (given or private)."""
    with _REGISTRY_LOCK:
        return executor in _TURNS


def send_until_answered(client, request, wait_any, deadline, resend_after=FIRST_RESEND):
    """Send ``request`` with the rclpy ``client``, again until one copy is answered.

    The first answer of a server discovered a moment ago can be lost: rmw_fastrtps drops it
    when the server's response writer is not yet matched to this client ("failed to send
    response (timeout)" in the server's log). Every service of the node answers a repeated
    request the same way, so it is sent again after ``resend_after`` s, then at doubling
    intervals, until ``deadline`` (time.monotonic()); ``resend_after`` None sends it once.
    ``wait_any(futures, until)`` waits, spinning as its caller does, until one of ``futures``
    is done or time.monotonic() reaches ``until``, and returns that future or None.

    Returns the answered future, or None at ``deadline``; the other requests are removed
    from ``client``'s pending ones.
    """
    futures = [client.call_async(request)]
    interval = resend_after
    while True:
        until = deadline if interval is None else min(deadline, time.monotonic() + interval)
        done = wait_any(futures, until)
        if done is not None or interval is None or time.monotonic() >= deadline:
            break
        futures.append(client.call_async(request))
        interval *= 2.0
    for future in futures:
        if future is not done:
            client.remove_pending_request(future)
    return done


class ManipDynamicsError(RuntimeError):
    """The node refused a request (``success`` false); ``message`` is the node's reason."""

    def __init__(self, service, message):
        """Keep the full service name and the node's message."""
        super().__init__(f"{service}: {message}")
        self.service = service
        self.message = message


class ServiceTimeout(TimeoutError):
    """No answer from ``service`` (its full name) within ``timeout`` seconds."""

    def __init__(self, service, timeout, text=None):
        """Keep the full service name and the timeout."""
        super().__init__(text or f"{service}: no answer within {timeout:g} s")
        self.service = service
        self.timeout = timeout


class ServiceNotAvailable(ServiceTimeout):
    """No server for ``service`` appeared within ``timeout`` seconds (is the node running?)."""

    def __init__(self, service, timeout, domain_id=None, namespace=None):
        """Say which service was missing, on which ROS domain and in which namespace."""
        where = ""
        if domain_id is not None or namespace is not None:
            parts = ([] if domain_id is None else [f"ROS_DOMAIN_ID {domain_id}"]) + \
                ([] if namespace is None else [f"namespace {namespace!r}"])
            where = f" (searched {', '.join(parts)})"
        super().__init__(service, timeout, f"{service}: service not available after "
                                           f"{timeout:g} s{where}: is the manip_dynamics node "
                                           f"running in that namespace, on that domain?")
        self.domain_id = domain_id
        self.namespace = namespace


class ManipDynamicsClient:
    """Call a manip_dynamics node's services and read its outputs through ``node``.

    Args:
        node: the caller's rclpy node; the client creates its service clients and
            subscriptions on it (in a reentrant callback group of their own).
        namespace: the manip_dynamics node's namespace: "" → the caller's own; "/arm"
            absolute; "arm" relative to the caller's.
        joint_names: the chain's joint names, the order of every ``q``, ``qd`` given to
            the methods. None: asked from the node once, when first needed (from its
            latest joint_states; the first ``q=None`` Jacobian also tells them).
        timeout: default seconds a blocking call waits (for the service, then the answer).
        executor: the executor the client spins while it waits, when it spins (default:
            a private SingleThreadedExecutor for the node's context, made on first use).
        spun_elsewhere: True: another thread spins the node's executor, wait on an
            event; False: always spin ``executor`` while waiting; None: decide per call
            (an executor other than the client's holds the node → True).
        node_name: the manip_dynamics node's name.
        qos_depth: request queue of the service clients (deep: see the README).

    """

    def __init__(self, node: Any, namespace: str = "", *,
                 joint_names: Optional[Sequence[str]] = None, timeout: float = 5.0,
                 executor: Any = None, spun_elsewhere: Optional[bool] = None,
                 node_name: str = "manip_dynamics", qos_depth: int = 100) -> None:
        """Prepare the client; nothing is created on ``node`` until first used."""
        self.node = node
        self.timeout = float(timeout)
        prefix = namespace.rstrip("/") + "/" if namespace.strip("/") else (
            "/" if namespace.startswith("/") else "")
        self.prefix = f"{prefix}{node_name}"
        self._fixed_names = None if joint_names is None else list(joint_names)
        self._sending = threading.local()  # .future: inside start(), send without waiting
        self._heard_names: Optional[list] = None  # of the last answer that named them
        self._executor = executor
        self._private_executor = False  # True while the client uses its node's private one
        if executor is not None:
            _turns(executor)  # an executor given to a client is spun by clients
        self._spun_elsewhere = spun_elsewhere
        self._group = ReentrantCallbackGroup()
        self._service_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=qos_depth,
                                       reliability=ReliabilityPolicy.RELIABLE,
                                       durability=DurabilityPolicy.VOLATILE)
        self._clients: dict[str, Any] = {}  # service name -> rclpy Client
        self._ready: set[str] = set()       # services seen ready
        self._answered: set[str] = set()    # services that have answered a blocking call
        self._subscriptions: dict[str, Any] = {}
        self._latest: dict[str, Any] = {}   # output -> newest message
        self._counts: dict[str, int] = {}   # output -> messages received
        self._received = threading.Condition()
        self._wake_timer = None
        self._spin_lock = threading.Lock()
        self._waited_on_event = False  # how the last call waited (for its timeout message)

    # -------------------------------------------------------------- plumbing

    def service_name(self, key: str) -> str:
        """Return the full name of the service behind method ``key`` (e.g. "jacobian")."""
        return self._client(key).service_name

    def _client(self, key):
        client = self._clients.get(key)
        if client is None:
            client = self.node.create_client(service_type(key), f"{self.prefix}/{key}",
                                             qos_profile=self._service_qos,
                                             callback_group=self._group)
            self._clients[key] = client
        return client

    def _spinning_executor(self):
        """Return the executor to spin while waiting, or None when another thread spins.

        Spun by the client: the executor given to it, else its node's private one (made
        by the first client of the node that needs it, shared by the others); also, with
        ``spun_elsewhere`` None, whatever executor holds the node if clients spin it.
        """
        if self._spun_elsewhere:
            return None
        if self._spun_elsewhere is None:
            current = self.node.executor
            if (current is not None and current is not self._executor
                    and self.node in current.get_nodes()):
                if not _spun_by_clients(current):
                    return None
                if self._executor is None and current is not self._node_private():
                    return current  # the executor given to another client: spin it too
        if self._executor is None:
            self._executor = self._share_private_executor()
        if self.node not in self._executor.get_nodes():
            self._executor.add_node(self.node)
        return self._executor

    def _node_private(self):
        """Return the private executor the clients of this node share, or None."""
        with _REGISTRY_LOCK:
            entry = _PRIVATE.get(self.node)
            return None if entry is None else entry[0]()

    def _share_private_executor(self):
        """Return the node's private executor, made on first use; count this client in."""
        with _REGISTRY_LOCK:
            entry = _PRIVATE.get(self.node)
            executor = None if entry is None else entry[0]()
            if executor is None:
                executor = SingleThreadedExecutor(context=self.node.context)
                entry = _PRIVATE[self.node] = (weakref.ref(executor), set())
            entry[1].add(id(self))
            self._private_executor = True
        _turns(executor)
        return executor

    def _release_private_executor(self):
        """Leave the node's private executor; the last client out shuts it down."""
        with _REGISTRY_LOCK:
            entry = _PRIVATE.get(self.node)
            last = entry is None or entry[1] <= {id(self)}
            if entry is not None:
                entry[1].discard(id(self))
                if last:
                    del _PRIVATE[self.node]
        if last:
            self._executor.remove_node(self.node)
            self._executor.shutdown(timeout_sec=1.0)
        self._executor, self._private_executor = None, False

    def _spin_until(self, executor, done, deadline):
        """Spin ``executor`` until ``done()`` or ``deadline`` (time.monotonic()).

        One thread at a time spins an executor (its :class:`_Turns`): another waits,
        woken after each callback the spinner runs, until its ``done()``, its deadline,
        or its turn to spin. spin_once() without a timeout reuses the executor's wait
        generator; the spinning client's one timer, armed for the time left, ends a wait
        at the deadline.
        """
        turns = _turns(executor)
        with turns.condition:
            while True:
                if done():
                    return True
                left = deadline - time.monotonic()
                if left <= 0.0:
                    return False
                if not turns.busy:
                    turns.busy = True
                    break
                turns.condition.wait(left)  # another thread spins: woken after each callback
        try:
            with self._spin_lock:
                if self._wake_timer is None:
                    self._wake_timer = self.node.create_timer(
                        3600.0, lambda: None, callback_group=self._group,
                        clock=Clock(clock_type=ClockType.STEADY_TIME), autostart=False)
                timer = self._wake_timer
            try:
                while not done():
                    left = deadline - time.monotonic()
                    if left <= 0.0:
                        break
                    timer.timer_period_ns = max(1, int(left * 1e9))
                    timer.reset()
                    executor.spin_once()
                    with turns.condition:
                        turns.condition.notify_all()
            finally:
                timer.cancel()
        finally:
            with turns.condition:
                turns.busy = False
                turns.condition.notify_all()
        return done()

    def _wait_any(self, futures, deadline):
        """Wait until one of ``futures`` is done or ``deadline``; return it, or None."""
        def first():
            return next((f for f in futures if f.done()), None)
        if first() is None and time.monotonic() < deadline:
            executor = self._spinning_executor()
            if executor is not None:
                self._spin_until(executor, lambda: first() is not None, deadline)
            else:
                self._waited_on_event = True
                event = threading.Event()
                for future in futures:
                    future.add_done_callback(lambda _: event.set())
                event.wait(max(0.0, deadline - time.monotonic()))
        return first()

    def _wait_for_service(self, key, client, deadline, timeout):
        if key in self._ready:
            return
        while not client.service_is_ready():
            if time.monotonic() >= deadline:
                raise ServiceNotAvailable(client.service_name, timeout,
                                          self.node.context.get_domain_id(),
                                          self._namespace_of(client.service_name))
            executor = self._spinning_executor()
            if executor is None:
                time.sleep(_SERVICE_POLL)
            else:  # keep the caller's other callbacks going meanwhile
                self._spin_until(executor, lambda: False,
                                 min(deadline, time.monotonic() + _SERVICE_POLL))
        self._ready.add(key)

    def _namespace_of(self, service_name):
        """Return the namespace of the manip_dynamics node a full service name is under."""
        node_path = service_name.rsplit("/", 1)[0]  # /left/manip_dynamics
        return node_path.rsplit("/", 1)[0] or "/"

    def _converted(self, key, client, response):
        if not response.success:
            raise ManipDynamicsError(client.service_name, response.message)
        result = _result(key)(response)
        names = getattr(result, "joint_names", None)
        if names:  # until ~/model is heard, the names of the last answer that had them
            self._heard_names = list(names)
        return result

    def call(self, key: str, request: Any, timeout: Optional[float] = None) -> Any:
        """Send ``request`` to the service of method ``key``, wait, return the converted answer.

        Raises:
            ServiceNotAvailable: no server within ``timeout`` s.
            ServiceTimeout: no answer within ``timeout`` s (the request is dropped).
            ManipDynamicsError: the node refused it; carries its message.

        """
        timeout = self.timeout if timeout is None else float(timeout)
        deadline = time.monotonic() + timeout
        self._waited_on_event = False
        client = self._client(key)
        self._wait_for_service(key, client, deadline, timeout)
        # Resent until the first answer of this service comes; later calls send once.
        done = send_until_answered(client, request, self._wait_any, deadline,
                                   None if key in self._answered else FIRST_RESEND)
        if done is None:
            hint = (" (waited for another thread to spin the node's executor; if nothing "
                    "spins it, give the client spun_elsewhere=False)"
                    if self._waited_on_event else "")
            raise ServiceTimeout(client.service_name, timeout,
                                 f"{client.service_name}: no answer within {timeout:g} s{hint}")
        self._answered.add(key)
        return self._converted(key, client, done.result())

    def call_async(self, key: str, request: Any) -> Future:
        """Send ``request``; return a Future whose result is the converted answer.

        The future's ``result()`` raises :class:`ManipDynamicsError` on a refusal. It
        completes only while something spins the node (or :meth:`wait` on it). The first
        async call of a service blocks until that service has answered once (see
        :meth:`connect`): a request sent before that can be lost.
        """
        client = self._client(key)
        if key not in self._answered:
            self.connect([key])
        raw = client.call_async(request)
        out = Future()
        out.service = client.service_name  # type: ignore[attr-defined]  # for wait()

        def convert(done):
            try:
                out.set_result(self._converted(key, client, done.result()))
            except Exception as exc:  # handed to the caller through the future
                out.set_exception(exc)
        raw.add_done_callback(convert)
        return out

    def connect(self, services: Optional[Sequence[str]] = None,
                timeout: Optional[float] = None) -> None:
        """Wait until each service (names; default all the node serves) has answered.

        Sends each an empty request (the node's latest joint_states or a refusal, both
        answers; resent while unanswered, see :meth:`call`); set_payload, whose empty
        request would remove the payload, is only waited for. Raises ServiceNotAvailable
        or ServiceTimeout like :meth:`call`.
        """
        timeout = self.timeout if timeout is None else float(timeout)
        for key in services or SERVICE_NAMES:
            if key in self._answered:
                continue
            if key == "set_payload":
                deadline = time.monotonic() + timeout
                self._wait_for_service(key, self._client(key), deadline, timeout)
                continue
            try:
                self.call(key, service_type(key).Request(), timeout)
            except ManipDynamicsError:
                pass  # refused: answered all the same

    def wait(self, future: Future, timeout: Optional[float] = None) -> Any:
        """Wait for a future of :meth:`start`; return its result (raises as the call would).

        Raises:
            ServiceTimeout: not done within ``timeout`` s (default: the client's).

        """
        timeout = self.timeout if timeout is None else float(timeout)
        if self._wait_any([future], time.monotonic() + timeout) is None:
            raise ServiceTimeout(getattr(future, "service", "future"), timeout)
        return future.result()

    @property
    def joint_names(self) -> Optional[list]:
        """The chain's joint names: as given to the client, else the node's ~/model, or None.

        Followed: after a change of the node's chain (tip_link, a new description) the
        names are the new model's as soon as the client has received its ~/model.
        """
        if self._fixed_names is not None:
            return self._fixed_names
        model = self.latest("model")
        return self._heard_names if model is None else model.joint_names

    @property
    def model(self) -> Optional[cm.ModelResult]:
        """Return the newest ModelResult of the node's ~/model topic, None before the first."""
        return self.latest("model")

    def _known_names(self) -> Optional[list]:
        names = self.joint_names
        return None if names is None else list(names)

    def _names(self) -> list:
        """Return the chain's joint names, asking the node (~/get_model) if none is known."""
        names = self.joint_names
        if names is None:
            try:
                names = self.get_model().joint_names
            except ManipDynamicsError as exc:
                raise ValueError(f"joint_names: unknown (give them to ManipDynamicsClient): "
                                 f"{exc}") from None
        return list(names)

    def _state_names(self, q):
        return None if q is None else self._names()

    def destroy(self) -> None:
        """Destroy what the client made on the node; leave the node itself."""
        for client in self._clients.values():
            self.node.destroy_client(client)
        for subscription in self._subscriptions.values():
            self.node.destroy_subscription(subscription)
        if self._wake_timer is not None:
            self.node.destroy_timer(self._wake_timer)
        self._clients, self._subscriptions, self._wake_timer = {}, {}, None
        if self._private_executor:  # the node's private one: the last client shuts it down
            self._release_private_executor()

    # -------------------------------------------------------------- services
    # One method per service of the node, named as the service; each builds its request and
    # reads its reply with the two functions of msg_adapters.client_messages named after it
    # (<service>_request, <service>_result). start(method, ...) sends without waiting.

    def transform_differential_motion(self, motion: ArrayLike, source_frame: str = "",
                                      target_frame: str = "",
                                      transform: Optional[ArrayLike] = None,
                                      q: Optional[ArrayLike] = None,
                                      timeout: Optional[float] = None) -> cm.MotionResult:
        """Return the differential motion (6,) given in ``source_frame`` seen in ``target_frame``.

        Either both frame names (placed by ``q``, None → latest joint_states) or
        ``transform`` (4, 4), the target frame's pose in the source frame. Returns a
        :class:`~msg_adapters.client_messages.MotionResult`: motion (6,) in the target
        frame, matrix M (6, 6) with D_target = M D_source, delta_source, delta_target (4, 4).
        """
        request = cm.transform_differential_motion_request(
            motion, source_frame, target_frame, transform, self._state_names(q), q)
        return self._send("transform_differential_motion", request, timeout)

    def compute_jacobian(self, q: Optional[ArrayLike] = None, tip_frame: str = "",
                         axes: str = "", point: Optional[ArrayLike] = None,
                         timeout: Optional[float] = None) -> cm.JacobianResult:
        """Return the :class:`~msg_adapters.client_messages.JacobianResult` at ``q``.

        Args:
            q: (n,) joint positions in ``joint_names`` order; None → the node's latest
                joint_states.
            tip_frame: frame whose motion J describes; "" → the node's tip_link.
            axes: frame whose axes the rows [dx dy dz δx δy δz] are in; "" → base frame;
                ``tip_frame`` gives the T6 (tool-axes) Jacobian.
            point: (3,) reference point fixed in tip_frame, in its coordinates [m].
            timeout: seconds to wait (default: the client's).

        Returns J (6, n), joint_names, frame (axes), base_frame, tip_frame, point,
        pose (4, 4) of tip_frame in the base frame, manipulability, condition_number.
        """
        return self._send("compute_jacobian", cm.compute_jacobian_request(
            self._state_names(q), q, tip_frame, axes, point), timeout)

    def twist_to_joint_velocities(self, twist: ArrayLike, axes: str = "",
                                  q: Optional[ArrayLike] = None, damping: float = 0.0,
                                  tip_frame: str = "", point: Optional[ArrayLike] = None,
                                  timeout: Optional[float] = None) -> cm.JointVelocitiesResult:
        """Return joint rates for the tip twist (6,) [v ω] given in ``axes`` axes.

        Damped least squares (``damping`` λ; 0 → pseudo-inverse) at ``q`` (None → latest
        joint_states); ``tip_frame`` ("" → tip_link) and ``point`` (3,) in its coordinates
        name the commanded point. Returns a
        :class:`~msg_adapters.client_messages.JointVelocitiesResult`.
        """
        return self._send("twist_to_joint_velocities", cm.twist_to_joint_velocities_request(
            twist, axes, self._state_names(q), q, damping, tip_frame, point), timeout)

    def inverse_dynamics(self, q: Optional[ArrayLike] = None, qd: Optional[ArrayLike] = None,
                         qdd: Optional[ArrayLike] = None,
                         joint_names: Optional[Sequence[str]] = None,
                         tip_wrench: Optional[ArrayLike] = None, tip_wrench_frame: str = "",
                         timeout: Optional[float] = None) -> cm.InverseDynamicsResult:
        """Return τ = (D + I_a) q̈ + h + g + Jᵀ F split into its parts, and D(q).

        Arrays (n,) in ``joint_names`` order (None → the client's ``joint_names`` if
        known, else chain order); q / qd None → the node's latest joint_states, qdd None
        → zeros. ``tip_wrench`` (6,) [f τ] the tip applies, axes ``tip_wrench_frame``
        ("" → base frame, or the tip frame). Returns an
        :class:`~msg_adapters.client_messages.InverseDynamicsResult`.
        """
        return self._send("inverse_dynamics", cm.inverse_dynamics_request(
            q, qd, qdd, joint_names or self._known_names(), tip_wrench, tip_wrench_frame),
            timeout)

    def set_payload(self, mass: float, com: ArrayLike = (0.0, 0.0, 0.0),
                    inertia: Optional[ArrayLike] = None, frame: str = "",
                    timeout: Optional[float] = None) -> str:
        """Fix a rigid load to ``frame`` ("" → tip_link); mass 0 removes it.

        ``mass`` [kg], ``com`` (3,) in frame coordinates [m], ``inertia`` (3, 3) about the
        com in frame axes [kg·m²] (None → a point mass). Returns the node's word on what
        the robot carries now.
        """
        return self._send("set_payload", cm.set_payload_request(mass, com, inertia, frame),
                          timeout)

    def check_trajectory(self, times: ArrayLike, positions: ArrayLike,
                         velocities: Optional[ArrayLike] = None,
                         accelerations: Optional[ArrayLike] = None,
                         joint_names: Optional[Sequence[str]] = None,
                         tip_wrench: Optional[ArrayLike] = None, tip_wrench_frame: str = "",
                         timeout: Optional[float] = None) -> cm.TrajectoryCheckResult:
        """Check a trajectory against the URDF limits; return a TrajectoryCheckResult.

        ``times`` (N,) [s], ``positions`` (N, n) (velocities and accelerations (N, n) or
        None) in ``joint_names`` order (None → the client's, else chain order).
        """
        return self._send("check_trajectory", cm.check_trajectory_request(
            times, positions, velocities, accelerations, joint_names or self._known_names(),
            tip_wrench, tip_wrench_frame), timeout)

    def compute_dynamics(self, q: Optional[ArrayLike] = None, qd: Optional[ArrayLike] = None,
                         tip_frame: str = "", reference_frame: str = "",
                         timeout: Optional[float] = None) -> cm.DynamicsResult:
        """Return the task-space dynamics at (q, qd) (None → latest joint_states).

        A :class:`~msg_adapters.client_messages.DynamicsResult`: D + I_a, C, h, g (joint
        space), J, J̇q̇ (6,), Λ (6, 6) of ``tip_frame`` in ``reference_frame`` axes, and
        the tip pose (4, 4) in base: everything one control cycle needs, in one call.
        """
        return self._send("compute_dynamics", cm.compute_dynamics_request(
            self._state_names(q), q, qd, tip_frame, reference_frame), timeout)

    def get_model(self, timeout: Optional[float] = None) -> cm.ModelResult:
        """Return the node's model now: a :class:`~msg_adapters.client_messages.ModelResult`.

        Its chain (joint names and types, limits, armature), frames, payload, source and
        generation. The client also follows ~/model, so :attr:`model` stays current.
        """
        return self._send("get_model", cm.get_model_request(), timeout)

    def retime_trajectory(self, positions: ArrayLike, times: Optional[ArrayLike] = None,
                          joint_names: Optional[Sequence[str]] = None,
                          velocity_scaling: float = 0.0, acceleration_scaling: float = 0.0,
                          effort_scaling: float = 0.0, tip_wrench: Optional[ArrayLike] = None,
                          tip_wrench_frame: str = "", sample_period: float = 0.0,
                          timeout: Optional[float] = None) -> cm.RetimeResult:
        """Return the path through the waypoints played as fast as the limits allow.

        ``positions`` (K, n) waypoints in ``joint_names`` order (None → the client's, else
        chain order); ``times`` (K,) their times if the path should be parametrized by
        them (else by joint-space distance). Scalings in (0, 1] of the velocity,
        acceleration (parameter acceleration_limits) and effort limits (0 → 1). Returns a
        :class:`~msg_adapters.client_messages.RetimeResult` sampled every
        ``sample_period`` s (0 → 0.01), at rest at both ends, within every limit.
        """
        return self._send("retime_trajectory", cm.retime_trajectory_request(
            positions, times, joint_names or self._known_names(), velocity_scaling,
            acceleration_scaling, effort_scaling, tip_wrench, tip_wrench_frame,
            sample_period), timeout)

    def identify_payload(self, frame: str = "", window: float = 0.0, inertia: bool = False,
                         friction: bool = False, apply: bool = False,
                         timeout: Optional[float] = None) -> cm.PayloadEstimateResult:
        """Identify the load fixed to ``frame`` from the node's buffered joint_states.

        ``window`` s of the newest samples (0 → all buffered); ``inertia`` also fits the
        inertia tensor, ``friction`` viscous and Coulomb friction per joint; ``apply`` sets
        the result as the payload. Returns a
        :class:`~msg_adapters.client_messages.PayloadEstimateResult`.
        """
        return self._send("identify_payload", cm.identify_payload_request(
            frame, window, inertia, friction, apply), timeout)

    def start(self, method: Callable[..., Any], *args: Any, **kwargs: Any) -> Future:
        """Send the request of service ``method`` (e.g. ``client.compute_jacobian``), no wait.

        Returns an rclpy Future whose result is what ``method`` returns (or whose
        ``result()`` raises as it would); it completes while something spins the node,
        or in :meth:`wait`. Example: ``future = arm.start(arm.compute_jacobian, q)``.
        """
        self._sending.future = True
        try:
            return method(*args, **kwargs)
        finally:
            self._sending.future = False

    def _send(self, name: str, request: Any, timeout: Optional[float]) -> Any:
        """Call service ``name`` (or, inside :meth:`start`, send it): what a method returns."""
        if getattr(self._sending, "future", False):
            return self.call_async(name, request)
        return self.call(name, request, timeout)

    # --------------------------------------------------------------- outputs

    def _subscribe(self, output):
        if output not in self._subscriptions:
            msg_type, qos, _ = OUTPUTS[output]
            self._counts[output] = 0

            def received(msg):
                with self._received:
                    self._latest[output] = msg
                    self._counts[output] += 1
                    self._received.notify_all()
            self._subscriptions[output] = self.node.create_subscription(
                msg_type, f"{self.prefix}/{output}", received, qos,
                callback_group=self._group)

    def latest(self, output: str) -> Any:
        """Return the newest message of ``output`` (a key of OUTPUTS) converted, or None.

        The first call subscribes; until a message arrives (the node computes an output
        only once it has a subscriber) it returns None.
        """
        self._subscribe(output)
        msg = self._latest.get(output)
        return None if msg is None else OUTPUTS[output][2](msg)

    def wait_for(self, output: str, timeout: Optional[float] = None, new: bool = True) -> Any:
        """Wait for a message of ``output`` (one received after this call if ``new``).

        Returns the converted value. Raises ServiceTimeout (naming the topic) if none
        arrives within ``timeout`` s (default: the client's).
        """
        timeout = self.timeout if timeout is None else float(timeout)
        self._subscribe(output)
        start = self._counts[output] if new else 0

        def arrived():
            return self._counts[output] > start
        deadline = time.monotonic() + timeout
        executor = self._spinning_executor()
        if executor is not None:
            self._spin_until(executor, arrived, deadline)
        else:
            with self._received:
                self._received.wait_for(arrived, max(0.0, deadline - time.monotonic()))
        if not arrived():
            name = self._subscriptions[output].topic_name
            raise ServiceTimeout(name, timeout, f"{name}: no message within {timeout:g} s")
        return self.latest(output)

    def latest_jacobian(self, tool_axes: bool = False) -> Optional[cm.JacobianResult]:
        """Return the newest ~/jacobian (base axes) or ~/jacobian_tool as a JacobianResult."""
        return self.latest("jacobian_tool" if tool_axes else "jacobian")

    def wait_for_jacobian(self, timeout: Optional[float] = None,
                          tool_axes: bool = False) -> cm.JacobianResult:
        """Wait for the next ~/jacobian (or ~/jacobian_tool); return its JacobianResult."""
        return self.wait_for("jacobian_tool" if tool_axes else "jacobian", timeout)

    def latest_pose(self) -> Optional[cm.Stamped]:
        """Return the newest ~/ee_pose: Stamped(value=(4, 4) tip in base, frame, stamp_ns)."""
        return self.latest("ee_pose")

    def latest_twist(self, tool_axes: bool = False) -> Optional[cm.Stamped]:
        """Return the newest ~/ee_twist (base axes) or ~/ee_twist_tool: (6,) [v ω]."""
        return self.latest("ee_twist_tool" if tool_axes else "ee_twist")

    def latest_gravity_torques(self) -> Optional[cm.Stamped]:
        """Return the newest ~/gravity_torques: Stamped(value=g(q) (n,), joint_names=…)."""
        return self.latest("gravity_torques")

    def latest_external_torques(self) -> Optional[cm.Stamped]:
        """Return the newest ~/external_torques: Stamped(value=(n,), joint_names=…)."""
        return self.latest("external_torques")

    def latest_external_wrench(self, tool_axes: bool = False) -> Optional[cm.Stamped]:
        """Return the newest ~/external_wrench (base axes) or ~/external_wrench_tool (6,)."""
        return self.latest("external_wrench_tool" if tool_axes else "external_wrench")

    def latest_contact(self) -> Optional[bool]:
        """Return the newest ~/contact (bool), or None before the first."""
        return self.latest("contact")
