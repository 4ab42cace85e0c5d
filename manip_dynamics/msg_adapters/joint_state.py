"""sensor_msgs/JointState ↔ numpy, matched by joint name.

A JointState may list more joints than the chain, in any order; only the
chain's joints are read. Each problem raises ``ValueError`` with a message
that names the field and says what was expected, e.g.
``joint_states.position: expected 9 values (one per name), got 7``.
"""

import math

import numpy as np
from sensor_msgs.msg import JointState

from manip_dynamics.model import chain_indices


class JointStateReader:
    """Read the chain's joint positions and velocities out of JointState messages.

    The name → index lookup is cached per name list (a few at once: joint_states and
    service requests may list the joints differently), so while messages keep their
    ``name`` lists (the usual case) no dictionary is rebuilt.
    """

    _CACHED = 16  # name lists remembered; more are looked up again

    def __init__(self, joint_names):
        """Prepare to read ``joint_names`` (the chain's joint variables, in order)."""
        self.joint_names = tuple(joint_names)
        self._indices = {}  # tuple of a message's names -> indices of the chain's joints in it

    def _lookup(self, names, what):
        key = tuple(names)
        index = self._indices.get(key)
        if index is not None:
            return index
        index = chain_indices(self.joint_names, key, f"{what}.name", others=True)
        if len(self._indices) >= self._CACHED:
            self._indices.clear()
        self._indices[key] = index
        return index

    def read(self, msg, what="joint_states"):
        """Return (q, qd) of the chain from ``msg``; qd is None if it has no velocities.

        Raises:
            ValueError: mismatched array lengths, a missing or duplicated chain
                joint, or a non-finite value of a chain joint.

        """
        names, position, velocity = msg.name, msg.position, msg.velocity
        if len(position) != len(names):
            raise ValueError(f"{what}.position: expected {len(names)} values (one per name), "
                             f"got {len(position)}")
        if len(velocity) not in (0, len(names)):
            raise ValueError(f"{what}.velocity: expected 0 or {len(names)} values (one per "
                             f"name), got {len(velocity)}")
        index = self._lookup(names, what)
        # Picked and checked as Python floats: two numpy calls in all, not eight (the
        # node does this for every message).
        q = self._values(position, index, what, "position")
        qd = self._values(velocity, index, what, "velocity") if len(velocity) else None
        return q, qd

    def efforts(self, msg, what="joint_states"):
        """Return the effort of each chain joint (n,) [N·m or N] in ``msg``, or None if none.

        Effort is the torque or force the actuator applies to the joint (as ros2_control
        drivers report it). Raises ValueError as :meth:`read` does (``what.effort: ...``).
        """
        effort, names = msg.effort, msg.name
        if not len(effort):
            return None
        if len(effort) != len(names):
            raise ValueError(f"{what}.effort: expected 0 or {len(names)} values (one per "
                             f"name), got {len(effort)}")
        return self._values(effort, self._lookup(names, what), what, "effort")

    def _values(self, values, index, what, field):
        picked = [float(values[i]) for i in index]
        if not all(map(math.isfinite, picked)):
            k = next(k for k, value in enumerate(picked) if not math.isfinite(value))
            raise ValueError(f"{what}.{field}: expected finite values, got {picked[k]} for "
                             f"joint '{self.joint_names[k]}' (index {index[k]})")
        return np.array(picked)


def is_empty(msg):
    """Return True if a JointState carries no joints (the services' "use the latest")."""
    return not len(msg.name) and not len(msg.position) and not len(msg.velocity)


def joint_state_msg(names, effort=None, position=None, msg=None):
    """Fill (or make) a JointState with names and float lists."""
    msg = JointState() if msg is None else msg
    msg.name = list(names)
    if position is not None:
        msg.position = [float(v) for v in position]
    if effort is not None:
        msg.effort = [float(v) for v in effort]
    return msg
