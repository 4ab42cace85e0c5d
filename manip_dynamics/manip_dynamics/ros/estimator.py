"""The node's external-torque estimator: ~/external_torques, ~/external_wrench(_tool), ~/contact.

One :class:`Estimator` belongs to one :class:`~.robot.Robot` (its model with the payload,
gravity, actuator inertia, ``observer_gain`` and ``contact_threshold``). The rule is simple:
the node makes a new Estimator whenever its robot is another object (a new model, any
parameter change, a set_payload), so the observer restarts from zero on every such swap.
Within one robot the observer restarts by its own stamp rules (first message, a stamp
going backwards or jumping by more than 0.1 s once the next stamp confirms it; a single
outlying stamp is dropped: :class:`~manip_dynamics.observer.MomentumObserver`).

Stamps that do not advance (all zero, or constant, as simple publishers send them) give the
observer no time step: after :data:`STUCK_STAMPS` (4) messages in a row with one stamp,
:meth:`Estimator.update` refuses (ValueError saying so) until the stamps move again, so the
node says the contact is unknown instead of estimating nothing in silence.

Sign: r and the wrench are what the ENVIRONMENT exerts on the arm (a push on a table with
F reads −F). Friction is not modelled: joint friction shows up in r.
"""

import numpy as np
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from ..checks import all_finite
from ..msg_adapters.joint_state import joint_state_msg
from ..observer import DEFAULT_GAIN, ContactDetector, MomentumObserver, external_wrench

#: The estimator's topics with an ordinary output QoS, in publishing order.
TOPICS = ("external_torques", "external_wrench", "external_wrench_tool")
#: Each topic's message type (~/contact is published reliable and transient local).
TYPES = {"external_torques": JointState, "external_wrench": WrenchStamped,
         "external_wrench_tool": WrenchStamped, "contact": Bool}
#: This many joint_states in a row with one stamp: the estimator refuses them.
STUCK_STAMPS = 4


class Estimator:
    """The momentum observer, contact detector and reusable messages of one robot.

    Attributes:
        robot: the Robot it was made for (the node compares it with its current one).
        enabled: observer_gain > 0.
        detecting: enabled and contact_threshold is not empty.
        time: the last stamp taken [s], counted from the first one.

    """

    def __init__(self, robot):
        """Make the observer of ``robot`` (it starts at the first :meth:`update`)."""
        model, values = robot.model, robot.parameters
        self.robot = robot
        self.observer = MomentumObserver(model, values["observer_gain"], values["gravity"],
                                         values["actuator_inertia"])
        self.detector = ContactDetector(values["contact_threshold"], model.n)
        self.enabled = self.observer.enabled
        self.detecting = self.enabled and self.detector.enabled
        self._origin = None  # first stamp [ns]: times relative to it keep float64 precision
        self._last, self._repeats = None, 0  # the last stamp [ns], how many times in a row
        self.time = 0.0
        self.torques = joint_state_msg(model.joint_names)
        self.wrench_base, self.wrench_tool = WrenchStamped(), WrenchStamped()
        self.wrench_base.header.frame_id = model.base_link
        self.wrench_tool.header.frame_id = model.tip_link

    def update(self, stamp, q, qd, tau):
        """Take one joint state (stamp a builtin_interfaces/Time); return r (n,) [N·m or N].

        Raises ValueError from the STUCK_STAMPS-th message in a row with one stamp on, until
        a stamp differs (the observer is not fed those messages).
        """
        ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        self._repeats = self._repeats + 1 if ns == self._last else 1
        self._last = ns
        if self._repeats >= STUCK_STAMPS:
            raise ValueError(f"joint_states stamps do not advance ({STUCK_STAMPS} or more in a "
                             f"row at {stamp.sec}.{stamp.nanosec:09d} s): stamp "
                             "header.stamp with the sampling time")
        if self._origin is None:
            self._origin = ns
        self.time = (ns - self._origin) * 1e-9
        return self.observer.update(self.time, q, qd, tau)

    def torques_msg(self, stamp, r):
        """Fill ~/external_torques: effort = r, chain joint names."""
        msg = self.torques
        msg.header.stamp = stamp
        msg.effort = r.tolist()
        return msg

    def wrench_msgs(self, stamp, r, tip):
        """Fill (base axes, tip axes) ~/external_wrench messages from r and the tip state.

        F by damped least squares on Jᵀ (base axes, at the tip origin); in tip axes
        [Rᵀ f; Rᵀ m] with R the tip's rotation in base. None if F is not finite.
        """
        F = external_wrench(tip.jacobian_base, r)
        if not all_finite(F):
            return None
        R = tip.pose[:3, :3]
        f, m = F[:3], F[3:]
        for msg, (force, torque) in ((self.wrench_base, (f, m)),
                                     (self.wrench_tool, (f @ R, m @ R))):
            msg.header.stamp = stamp
            w = msg.wrench
            w.force.x, w.force.y, w.force.z = force.tolist()
            w.torque.x, w.torque.y, w.torque.z = torque.tolist()
        return self.wrench_base, self.wrench_tool


def warm_up(robot):
    """Run the observer's kernels and the wrench's least squares once (compiles them)."""
    model = robot.model
    zeros = np.zeros(model.n)
    observer = MomentumObserver(model, DEFAULT_GAIN)
    for stamp in (0.0, 1e-3):
        observer.update(stamp, zeros, zeros, zeros)
    external_wrench(np.ones((6, model.n)), zeros)
