"""Long requests (issue 26, item 10): a 100 000-point check or retime stalls nothing else.

The installed node in a process of its own on the PUMA 560; joint_states at 500 Hz from a
publisher process (scripts/soak.py's); the long request from a third process
(tests/long_request.py), so that building and serializing it costs this process nothing.
This process listens to joint_states and ~/jacobian (raw: nothing deserialized) and calls
compute_jacobian at 100 Hz meanwhile, one call in flight. What is asserted is the point
of the item, that nothing stalls while the long request is in flight: ~/jacobian keeps up
(against its own rate without a long request, same run) and compute_jacobian answers, with
bounds generous against the item's (P99_MS; the benchmark judges the item's). Everything on
loopback (the suite sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; the processes inherit it).
"""

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from manip_dynamics_interfaces.msg import Jacobian
from manip_dynamics_interfaces.srv import ComputeJacobian, SetPayload
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from long_request import motion
from manip_dynamics import dynamics
from manip_dynamics import payload as load
from test_robustness import (PUMA, PUMA_JOINTS, PUMA_MODEL, SOAK, NodeProcess, jacobian_request,
                             wait_ready)

HERE = os.path.dirname(os.path.abspath(__file__))
LONG_REQUEST = os.path.join(HERE, "long_request.py")
RATE = 500.0  # Hz of joint_states
#: Bounds of this test, generous against the item's (p99 <= 50 ms, ~/jacobian >= 0.9x, which
#: scripts/bench_node.py judges, item L): on a 2-core machine that others load as well, the
#: node alone dropped to 330/500 a second and single calls waited 50-250 ms now and then.
#: Today's code fails them by far: ~/jacobian 118/s of 500 during a check, compute_jacobian
#: unanswered for 5 s (check) and over 10 s (retime).
P99_MS = 100.0  # compute_jacobian's p99 while a long request runs
MAX_MS = 2000.0  # its slowest call
PACE = 0.35  # ~/jacobian's rate at least this share of its rate without a long request
#: (measured 0.49-1.1 with a retime, load average 5-7; today's code: 0.24 with a check)
PERIOD = 0.01  # s from one compute_jacobian call to the next (a client at 100 Hz)
Q = [0.1, 0.7, -0.4, 0.3, 0.5, 0.2]


class LongRequest:
    """tests/long_request.py in a process of its own; its JSON lines read by a thread."""

    def __init__(self, namespace, service, points=100_000):
        """Start it: it builds the request, waits for the service and sends it."""
        self.lines = []
        self.process = subprocess.Popen(
            [sys.executable, LONG_REQUEST, "--namespace", namespace, "--service", service,
             "--points", str(points)], stdout=subprocess.PIPE, text=True,
            preexec_fn=lambda: os.nice(10))  # the machine's other work: it yields the CPU
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.process.stdout:
            self.lines.append(json.loads(line))

    def said(self, key):
        """Return the value of ``key`` in the first line that has it, else None."""
        return next((line[key] for line in self.lines if key in line), None)

    def answer(self):
        """Return the line that reports the answer (or that there was none), else None."""
        return next((line for line in self.lines if "answered" in line or "unanswered" in line),
                    None)

    def stop(self):
        """Kill it if it still runs; wait for it."""
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()
        self._reader.join(timeout=5)


@contextlib.contextmanager
def long_request_sent(harness, tmp_path, service):
    """Yield (node process on the PUMA, LongRequest of ``service``) once it is sent; end both."""
    node = NodeProcess(harness.namespace, tmp_path, tip_link="tool0", robot_description=PUMA)
    long_request = None
    try:
        wait_ready(harness)
        long_request = LongRequest(harness.namespace, service)
        assert harness.spin_until(lambda: long_request.said("sent") is not None, timeout=60)
        yield node, long_request
    finally:
        node.kill()
        if long_request is not None:
            long_request.stop()


def publisher(namespace, seconds):
    """Start soak.py's joint_states publisher (PUMA joints) at RATE for ``seconds``."""
    return subprocess.Popen([sys.executable, SOAK, "--publisher", "--namespace", namespace,
                             "--rate", str(RATE), "--duration", str(seconds)],
                            stdout=subprocess.DEVNULL)


class Load:
    """This process's side: ~/jacobian and joint_states heard, compute_jacobian every PERIOD s."""

    def __init__(self, harness):
        """Subscribe both topics (raw: nothing deserialized) and make the client."""
        self.harness = harness
        self.arrivals = {"jacobian": [], "joint_states": []}
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic, name, kind in (("jacobian", "manip_dynamics/jacobian", Jacobian),
                                  ("joint_states", "joint_states", JointState)):
            harness.client.create_subscription(
                kind, name, lambda _data, topic=topic: self.arrivals[topic].append(
                    time.monotonic()), qos, raw=True)
        self.client = harness.client.create_client(ComputeJacobian,
                                                   "manip_dynamics/compute_jacobian")
        self.request = jacobian_request(PUMA_JOINTS, Q)
        self.calls = []  # (sent, round trip [ms])

    def run(self, until, timeout):
        """Call compute_jacobian every PERIOD s (one in flight) until ``until()`` or timeout."""
        deadline = time.monotonic() + timeout
        while not until() and time.monotonic() < deadline:
            sent = time.monotonic()
            future = self.client.call_async(self.request)
            self.harness.spin_until(future.done, timeout=10.0)
            assert future.done(), "compute_jacobian: no answer within 10 s"
            assert future.result().success, future.result().message
            self.calls.append((sent, 1e3 * (time.monotonic() - sent)))
            self.harness.spin_until(lambda: time.monotonic() >= sent + PERIOD, timeout=PERIOD)

    def figures(self, start, end):
        """Return {"seconds", "trips" [ms], "jacobian", "joint_states" (/s)} of [start, end]."""
        seconds = end - start
        rates = {topic: sum(start <= t <= end for t in times) / seconds
                 for topic, times in self.arrivals.items()}
        return dict(rates, seconds=seconds,
                    trips=[ms for sent, ms in self.calls if start <= sent <= end])


def said(x):
    """Return a one-line account of figures ``x`` of :meth:`Load.figures`."""
    trips = x["trips"]
    return (f"{x['seconds']:.2f} s: compute_jacobian {len(trips)} calls, p50 "
            f"{np.percentile(trips, 50):.1f} ms, p99 {np.percentile(trips, 99):.1f} ms, max "
            f"{max(trips):.1f} ms; ~/jacobian {x['jacobian']:.0f}/s, joint_states "
            f"{x['joint_states']:.0f}/s")


def payload_model(model, request):
    """Return ``model`` carrying the payload of a SetPayload ``request`` on its tip."""
    i = request.inertia
    return load.with_payload(model, model.tip_link, i.m, np.array([i.com.x, i.com.y, i.com.z]),
                             np.diag([i.ixx, i.iyy, i.izz]))


def long_request_motion(index):
    """Return (q, q̇, q̈) (6,) of point ``index`` of long_request.py's check on the PUMA."""
    return motion(PUMA_MODEL, index * 1e-3 + 0.5 * np.arange(6))


@pytest.mark.parametrize("service", ["check_trajectory", "retime_trajectory"])
def test_a_long_request_does_not_stall_the_control_rate_path(harness, tmp_path, service):
    """100 000 points (retime: waypoints) in flight: ~/jacobian keeps pace, p99 <= 50 ms."""
    node = NodeProcess(harness.namespace, tmp_path, tip_link="tool0", robot_description=PUMA)
    joint_states = long_request = None
    try:
        wait_ready(harness)
        joint_states = publisher(harness.namespace, 120)
        load = Load(harness)
        load.run(lambda: len(load.arrivals["jacobian"]) > 100, timeout=20)
        before = time.monotonic()
        load.run(lambda: time.monotonic() > before + 4.0, timeout=10)
        without = load.figures(before, time.monotonic())
        long_request = LongRequest(harness.namespace, service)
        load.run(lambda: long_request.answer() is not None, timeout=180)
        answer = long_request.answer()
        code, _, log = node.stop()
    finally:
        node.kill()
        for process in (joint_states, long_request):
            if process is not None:
                process.stop() if isinstance(process, LongRequest) else process.kill()
    assert answer is not None, "the long request was not answered"
    during = load.figures(long_request.said("sent"), answer.get("answered", math.inf))
    print(f"{service}, load average {os.getloadavg()[0]:.1f}: without a long request "
          f"{said(without)}; with one in flight {said(during)}")
    assert answer.get("success"), answer
    if service == "check_trajectory":
        assert answer["points"] == 100_000
    assert len(during["trips"]) >= 10, f"{len(during['trips'])} calls during the long request"
    assert during["joint_states"] >= 0.5 * RATE, "the publisher did not keep its rate"
    assert np.percentile(during["trips"], 99) <= P99_MS, said(during)
    assert max(during["trips"]) <= MAX_MS, said(during)
    # Keeps pace: ~/jacobian's rate against the 500 Hz input, at least PACE of what the node
    # keeps without a long request in the same run (a loaded machine lowers both).
    assert during["jacobian"] >= PACE * min(RATE, without["jacobian"]), \
        f"with: {said(during)}; without: {said(without)}"
    assert code == 0 and "Traceback" not in log, log


def test_a_payload_set_during_a_long_request_corrupts_neither_answer(harness, tmp_path):
    """set_payload while a 100 000-point check runs: answered at once, and right."""
    with long_request_sent(harness, tmp_path, "check_trajectory") as (node, long_request):
        harness.spin_until(lambda: False, timeout=0.5)  # the node is reading it
        payload = SetPayload.Request()
        payload.inertia.m, payload.inertia.com.z = 5.0, 0.1
        payload.inertia.ixx = payload.inertia.iyy = payload.inertia.izz = 0.01
        sent = time.monotonic()
        reply = harness.call(SetPayload, "manip_dynamics/set_payload", payload, timeout=30)
        payload_seconds = time.monotonic() - sent
        assert reply.success, reply.message
        assert harness.spin_until(lambda: long_request.answer() is not None, timeout=120)
        answer = long_request.answer()
        code, _, log = node.stop()
    print(f"set_payload answered in {payload_seconds * 1e3:.0f} ms; long answer "
          f"{ {k: v for k, v in answer.items() if k != 'efforts'} }")
    assert answer.get("success") and answer["points"] == 100_000, answer
    # Every point from one model: the bare arm's or the one carrying the payload, never a mix.
    carried = payload_model(PUMA_MODEL, payload)
    by_model = {"bare": PUMA_MODEL, "payload": carried}
    matches = set()
    for index, effort in answer["efforts"].items():
        q, qd, qdd = long_request_motion(int(index))
        same = {name for name, model in by_model.items() if np.allclose(
            effort, dynamics.rnea(model, q, qd, qdd), rtol=1e-9, atol=1e-9)}
        assert len(same) == 1, f"point {index}: effort {effort} is of neither model"
        matches |= same
    assert len(matches) == 1, f"points of both models in one answer: {matches}"
    assert answer["answered"] > sent + payload_seconds, "the check ended before set_payload"
    assert payload_seconds < 1.0, f"set_payload waited {payload_seconds:.2f} s for the check"
    assert code == 0 and "Traceback" not in log, log


def test_a_stop_with_a_long_request_in_flight_is_clean(harness, tmp_path):
    """SIGINT while a 100 000-waypoint retime runs: exit code 0 within a second, no traceback."""
    with long_request_sent(harness, tmp_path, "retime_trajectory") as (node, _):
        harness.spin_until(lambda: False, timeout=1.5)  # being read, then computed
        code, seconds, log = node.stop(signal.SIGINT)
    print(f"stopped in {seconds:.3f} s with a retime in flight")
    assert code == 0, log
    assert "Traceback" not in log and "Exception" not in log, log
    assert seconds < 1.0, f"the stop took {seconds:.2f} s"
