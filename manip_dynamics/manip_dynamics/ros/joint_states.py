"""What the node does with each joint_states message: outputs, estimator, markers, counters.

:class:`JointStatesHandler` reads a message with the current robot's reader, keeps it
as the latest state (:class:`.model_state.ModelState`), publishes the subscribed outputs
(:mod:`.outputs`), runs the external-torque estimator (:mod:`.estimator`) while one of
its topics is subscribed or contact detection is on, publishes ``~/markers`` at most
:data:`.markers.MAX_RATE` a second, and counts what it accepted, refused and published
for ``/diagnostics`` (:meth:`JointStatesHandler.snapshot`).

The contact never outlives its evidence: while detection is on and the estimator cannot
run (joint_states without efforts or velocities, no estimate for CONTACT_STALE_AFTER s,
stamps that do not advance), the contact is *unknown*: ~/contact is published false (once),
the reason is logged once and /diagnostics says ``unknown: <why>`` (WARN) until an estimate
is made again (:meth:`JointStatesHandler.contact_lost`, :meth:`~JointStatesHandler.
check_contact`, which the node's timer calls every CONTACT_CHECK_PERIOD s).

It imports no rclpy: the node gives it its publishers (anything with ``publish`` and
``get_subscription_count``) and its logger.
"""

import math
import re
import time
from typing import Any, Optional

import numpy as np

from . import diagnostics, estimator, markers, outputs
from .model_state import ModelState
from .. import kinematics as kin

WARN_PERIOD = 5.0  # s between repeats of the same joint_states warning
#: s without an estimate (joint_states stopped or refused) after which contact is unknown.
CONTACT_STALE_AFTER = 0.5
#: s between two staleness checks (the node's timer calls check_contact).
CONTACT_CHECK_PERIOD = 0.1
SUBSCRIBERS_PERIOD = 0.1  # s: the outputs' subscriber counts are asked at most this often
#: What a warning's text says besides its reason: quoted names, lists, numbers.
_VALUES = re.compile(r"'[^']*'|\[[^\]]*\]|\([^)]*\)|[-+]?(?:\d[\d.e+-]*|nan|inf)")
_REASONS_KEPT = 1000  # distinct warning reasons remembered (then forgotten at once)


class JointStatesHandler:
    """Everything computed and published per accepted joint_states message.

    Args:
        state: the node's ModelState (its robot is read once per message).
        log: the node's logger (info, warning, error with ``throttle_duration_sec``).
        publishers: output name -> publisher, for :data:`.outputs.OUTPUTS`.
        estimate_publishers: topic -> publisher, for :data:`.estimator.TOPICS`.
        contact_publisher, markers_publisher: ~/contact and ~/markers.

    """

    def __init__(self, state: ModelState, log: Any, publishers: dict, estimate_publishers: dict,
                 contact_publisher: Any, markers_publisher: Any):
        """Keep the publishers; nothing is computed until the first message."""
        self.state, self.log = state, log
        self.publishers, self.estimate_publishers = publishers, estimate_publishers
        self.contact_publisher, self.markers_publisher = contact_publisher, markers_publisher
        self.plan = outputs.plan(dict.fromkeys(outputs.OUTPUTS, False))
        self.planned_at = -math.inf
        self.markers_wanted = False
        self.estimates_wanted = (False, False, False)  # estimator.TOPICS subscribed
        self.markers_at = -math.inf
        self.markers_msg: tuple = (None, None)   # (model, its reusable MarkerArray)
        self.estimator: Optional[estimator.Estimator] = None  # of the current robot
        self.contact: Optional[bool] = None      # last ~/contact published (None: off)
        self.contact_unknown: Optional[str] = None  # why the contact is not known now
        self.estimated_at = -math.inf            # time.monotonic() of the last estimate
        self.external: Optional[tuple] = None    # (time, robot, r) of the last estimate
        self.samples_origin: tuple = (None, 0)   # (buffer, first stamp [ns] kept in it)
        self.said: set[str] = set()              # one-time log messages already said
        self.warned_at: dict[str, float] = {}    # warning reason -> time.monotonic() said
        self.accepted = self.refused = self.published = 0
        self.accepted_at = -math.inf             # time.monotonic() of the last accepted
        self.refusal = ""                        # the last refusal's reason
        self.counted = (0, 0, 0, time.monotonic())  # the counters at the last snapshot

    # ------------------------------------------------------------------ per message

    def on_joint_states(self, msg: Any) -> None:
        """Take one sensor_msgs/JointState: read it, publish what is subscribed, estimate."""
        state = self.state
        robot = state.robot
        if robot is None:
            self.warn(f"joint_states ignored: {state.error}")
            return
        try:
            q, qd = robot.reader.read(msg)
        except ValueError as exc:
            self.refused += 1
            self.refusal = str(exc)
            self.warn(f"joint_states skipped: {exc}")
            return
        self.accepted += 1
        self.accepted_at = time.monotonic()
        state.latest = msg
        self.warn_limits(robot, q)
        tip = None
        try:
            tip = self.publish_outputs(robot, q, qd, msg.header.stamp)
        except ValueError as exc:
            self.warn(f"joint_states: outputs not published: {exc}")
        except Exception as exc:  # never let one message take the node down
            self.log.error(f"joint_states: outputs failed: {type(exc).__name__}: {exc}",
                           throttle_duration_sec=WARN_PERIOD)
        tau = None
        try:
            tau = robot.reader.efforts(msg)
        except ValueError as exc:
            self.log.warning(f"joint_states: external torques not estimated: {exc}",
                             throttle_duration_sec=WARN_PERIOD)
        if robot.samples is not None and qd is not None and tau is not None:
            self.keep_sample(robot, msg.header.stamp, q, qd, tau)
        try:  # on every accepted message while needed: the observer integrates
            self.estimate(robot, msg, q, qd, tau, tip)
        except ValueError as exc:
            self.log.warning(f"joint_states: external torques not estimated: {exc}",
                             throttle_duration_sec=WARN_PERIOD)
        except Exception as exc:
            self.log.error(f"joint_states: estimator failed: {type(exc).__name__}: {exc}",
                           throttle_duration_sec=WARN_PERIOD)

    def warn(self, text: str) -> None:
        """Log a joint_states warning, each reason at most once every WARN_PERIOD s.

        The reason is the text without its values (names, numbers), so a NaN, a short
        velocity array and a duplicated name in a row are all said, and a flood of one
        of them once per period (rclpy's own throttle is one per call site).
        """
        reason = _VALUES.sub("", text)
        now = time.monotonic()
        if now - self.warned_at.get(reason, -math.inf) < WARN_PERIOD:
            return
        if len(self.warned_at) >= _REASONS_KEPT:
            self.warned_at.clear()
        self.warned_at[reason] = now
        self.log.warning(text)

    def say_once(self, key: str, text: str) -> None:
        """Log ``text`` at info level the first time ``key`` is said."""
        if key not in self.said:
            self.said.add(key)
            self.log.info(text)

    def warn_limits(self, robot: Any, q: np.ndarray) -> None:
        """Say once per joint and model that a position is outside its URDF limits."""
        warned = self.state.warned_limits
        for value, (name, lower, upper) in zip(q.tolist(), robot.limits):
            if (value < lower or value > upper) and name not in warned:
                warned.add(name)
                self.log.warning(
                    f"joint_states: joint '{name}' at {value:.6g} is outside its limits "
                    f"[{lower:.6g}, {upper:.6g}] (accepted; said once)")

    def planned(self) -> outputs.Plan:
        """Return the outputs.Plan of the subscribed outputs, asked at most every 0.1 s.

        Six get_subscription_count calls per joint_states cost more than the Jacobian;
        a new subscriber waits at most SUBSCRIBERS_PERIOD (discovery itself takes longer).
        """
        now = time.monotonic()
        if now - self.planned_at >= SUBSCRIBERS_PERIOD:
            self.plan = outputs.plan({name: publisher.get_subscription_count() > 0
                                      for name, publisher in self.publishers.items()})
            self.markers_wanted = self.markers_publisher.get_subscription_count() > 0
            self.estimates_wanted = tuple(
                self.estimate_publishers[name].get_subscription_count() > 0
                for name in estimator.TOPICS)
            self.planned_at = now
        return self.plan

    def publish_outputs(self, robot: Any, q: np.ndarray, qd: Optional[np.ndarray],
                        stamp: Any) -> Any:
        """Publish each subscribed output as soon as outputs.compute has it ready.

        ~/jacobian first, the gravity torques last. An output whose result is not finite
        is not published, and said; the others still are. Returns the tip state, if made.
        """
        plan = self.planned()
        if qd is None and plan.velocities:
            self.say_once("no velocities", "joint_states carry no velocities: "
                          f"{' and '.join(outputs.VELOCITY_OUTPUTS)} are not published "
                          "until they do")
        refused: list[str] = []  # "output: reason"
        publishers = self.publishers
        tip = None
        if plan.tip or any(self.estimates_wanted[1:]):  # one tip state, shared
            tip = kin.tip_state(robot.model, q, qd if plan.velocities else None)
        for name, msg in outputs.compute(robot, q, qd, stamp, plan, refused, tip):
            publishers[name].publish(msg)
            self.published += 1
        if self.markers_wanted:
            self.publish_markers(robot, q, stamp)
        if refused:
            self.warn(f"joint_states: outputs not published: {'; '.join(refused)}")
        return tip

    def keep_sample(self, robot: Any, stamp: Any, q: np.ndarray, qd: np.ndarray,
                    tau: np.ndarray) -> None:
        """Keep one sample in the robot's identification buffer, its stamp in seconds.

        Stamps are counted from the first sample kept for this robot (float64 keeps
        nanoseconds then); the buffer drops repeated stamps and restarts when they go back.
        """
        ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        if self.samples_origin[0] is not robot.samples:
            self.samples_origin = (robot.samples, ns)
        robot.samples.append((ns - self.samples_origin[1]) * 1e-9, q, qd, tau)

    def estimate(self, robot: Any, msg: Any, q: np.ndarray, qd: Optional[np.ndarray],
                 tau: Optional[np.ndarray], tip: Any) -> None:
        """Run the external-torque estimator on one joint state, if anything needs it.

        Needed while one of its topics has a subscriber or contact detection is on (and
        observer_gain > 0). Its Estimator is made anew whenever the robot is another one.
        """
        est = self.estimator
        if est is None or est.robot is not robot:
            est = self.estimator = estimator.Estimator(robot)
            if not est.detecting:
                self.contact_unknown = None
                if self.contact is not None:
                    self.publish_contact(None)  # detection stopped
        torques, wrench, wrench_tool = self.estimates_wanted
        if not est.enabled or not (est.detecting or torques or wrench or wrench_tool):
            return
        if qd is None or tau is None:
            self.say_once("no effort", "joint_states carry no velocities or no efforts: the "
                          "external torques, wrench and contact are not published until "
                          "they carry both")
            if est.detecting:
                self.contact_lost("joint_states carry no "
                                  f"{'velocities' if qd is None else 'efforts'}")
            return
        stamp = msg.header.stamp
        try:
            r = est.update(stamp, q, qd, tau)
        except ValueError as exc:
            if est.detecting:
                self.contact_lost(str(exc))
            raise
        if not all(map(math.isfinite, r.tolist())):
            raise ValueError("the external torques are not finite (an input is too large)")
        self.estimated_at = time.monotonic()
        self.external = (self.estimated_at, robot, r)  # for ~/markers' force arrow
        if torques:
            self.estimate_publishers["external_torques"].publish(est.torques_msg(stamp, r))
        if wrench or wrench_tool:
            if tip is None:
                tip = kin.tip_state(robot.model, q)
            msgs = est.wrench_msgs(stamp, r, tip)
            if msgs is None:
                raise ValueError("the external wrench is not finite (an input is too large)")
            if wrench:
                self.estimate_publishers["external_wrench"].publish(msgs[0])
            if wrench_tool:
                self.estimate_publishers["external_wrench_tool"].publish(msgs[1])
        if est.detecting:
            if self.contact_unknown is not None:
                self.contact_unknown = None
                self.log.info("contact: estimated again")
            in_contact, _ = est.detector.update(r, est.time)
            if in_contact != self.contact:
                self.publish_contact(in_contact)

    def contact_lost(self, reason: str) -> None:
        """Make the contact unknown: ~/contact false (if it was not), said, kept for diagnostics.

        The detector starts again out of contact, so a contact is only published again on
        new evidence (its debounce) once the estimator runs.
        """
        if self.contact_unknown == reason:
            return
        self.contact_unknown = reason
        est = self.estimator
        if est is not None:
            est.detector.reset()
        self.log.warning(f"contact: unknown ({reason}); ~/contact is false until the "
                         "estimator runs again")
        if self.contact is not False:
            self.publish_contact(False, quiet=True)

    def check_contact(self) -> None:
        """Make the contact unknown if the last estimate is older than CONTACT_STALE_AFTER s.

        Called by the node's timer every CONTACT_CHECK_PERIOD s (and by :meth:`snapshot`).
        """
        est = self.estimator
        if est is None or not est.detecting or self.contact_unknown is not None or \
                not math.isfinite(self.estimated_at):
            return
        age = time.monotonic() - self.estimated_at
        if age > CONTACT_STALE_AFTER:
            self.contact_lost(f"no estimate for more than {CONTACT_STALE_AFTER:g} s")

    def publish_contact(self, in_contact: Optional[bool], quiet: bool = False) -> None:
        """Publish ~/contact on a change (None: detection stopped, published false)."""
        self.contact = in_contact
        self.contact_publisher.publish(estimator.TYPES["contact"](data=bool(in_contact)))
        if in_contact is not None and not quiet:
            self.log.info(f"contact: {'on' if in_contact else 'off'}")

    def publish_markers(self, robot: Any, q: np.ndarray, stamp: Any) -> None:
        """Publish ~/markers of q, at most markers.MAX_RATE times a second."""
        now = time.monotonic()
        if now - self.markers_at < 1.0 / markers.MAX_RATE:
            return
        self.markers_at = now
        model, msg = self.markers_msg
        if model is not robot.model:
            self.markers_msg = (robot.model, markers.make_markers(robot.model))
            msg = self.markers_msg[1]
        msg = markers.markers(msg, robot, q, stamp, self.recent_external(robot))
        if msg is not None:
            self.markers_publisher.publish(msg)
            self.published += 1

    # ------------------------------------------------------------------ for /diagnostics

    def recent_external(self, robot: Any) -> Optional[np.ndarray]:
        """Return the latest external joint torques r (n,) of ``robot``, if recent enough.

        Estimated for this robot within markers.LIFETIME s (the force arrow), else None.
        """
        external = self.external
        if external is not None and external[1] is robot and \
                time.monotonic() - external[0] < markers.LIFETIME:
            return external[2]
        return None

    def snapshot(self, name: str) -> diagnostics.Snapshot:
        """Return the diagnostics Snapshot now: rates since the last one, the latest state."""
        now = time.monotonic()
        counts = (self.accepted, self.refused, self.published)
        *before, then = self.counted
        self.counted = (*counts, now)
        period = max(now - then, 1e-9)
        rates = [(c - b) / period for c, b in zip(counts, before)]
        robot, latest, q, qd = self.state.robot, self.state.latest, None, None
        if robot is not None and latest is not None:
            try:
                q, qd = robot.reader.read(latest)
            except ValueError:
                pass
        self.check_contact()
        contact = None if self.contact is None else \
            f"unknown: {self.contact_unknown}" if self.contact_unknown is not None else \
            ("in contact" if self.contact else "no contact")
        payload = None if robot is None else robot.payload
        return diagnostics.Snapshot(name, robot, self.state.error, q, qd, rates[0], rates[1],
                                    rates[2], now - self.accepted_at, self.refusal, payload,
                                    contact)
