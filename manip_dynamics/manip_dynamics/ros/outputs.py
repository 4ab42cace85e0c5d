"""The node's outputs: one message per accepted joint state, each on ~/name.

:data:`OUTPUTS` lists them in publishing order (``~/jacobian`` first: what
controllers wait for). Each entry gives its message type, the message made once
per model (:func:`messages`; frames and joint names filled, reused for every
joint state since publish() serializes at once) and ``fill``, which writes one
joint state's values into it. :func:`compute` yields the wanted ones, each as soon
as it is filled, so the node publishes it before the next is computed.

To add an output: write ``_make_x(model)`` and ``_fill_x(msg, robot, q, tip,
stamp)`` (return the message, or None if the result is not finite) and add an
entry. ``tip`` is the :func:`manip_dynamics.kinematics.tip_state` of q (shared by
every output with ``tip=True``; its twists only when an output with
``velocities=True`` is wanted), None for outputs with ``tip=False``.
"""

from typing import Callable, NamedTuple

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from manip_dynamics_interfaces.msg import Jacobian
from sensor_msgs.msg import JointState

from .. import dynamics
from .. import kinematics as kin
from ..checks import all_finite
from ..msg_adapters.geometry import fill_twist_stamped, pose_msg
from ..msg_adapters.jacobian import fill_jacobian_msg, jacobian_msg
from ..msg_adapters.joint_state import joint_state_msg


class Output(NamedTuple):
    """One output topic."""

    type: type             # its message class
    make: Callable         # make(model) -> the model's reusable message
    fill: Callable         # fill(msg, robot, q, tip, stamp) -> msg, or None if not finite
    tip: bool = True       # needs the tip state of q
    velocities: bool = False  # needs the joint velocities (not published without them)


def _make_jacobian(axes_of):
    def make(model):
        zero, origin = np.zeros((6, model.n)), (0.0, 0.0, 0.0)
        return jacobian_msg(zero, model.joint_names, model.base_link, model.tip_link,
                            axes_of(model), origin, 0.0, 0.0)
    return make


def _fill_jacobian(field):
    def fill(msg, robot, q, tip, stamp):
        # manipulability is NaN if J is not finite; condition_number is inf at a
        # singularity, by contract.
        if not all_finite(tip.manipulability):
            return None
        return fill_jacobian_msg(msg, getattr(tip, field), stamp, tip.manipulability,
                                 tip.condition_number)
    return fill


def _make_twist(axes_of):
    def make(model):
        msg = TwistStamped()
        msg.header.frame_id = axes_of(model)
        return msg
    return make


def _fill_twist(field):
    def fill(msg, robot, q, tip, stamp):
        twist = getattr(tip, field)
        return fill_twist_stamped(msg, twist, stamp) if all_finite(twist) else None
    return fill


def _make_pose(model):
    msg = PoseStamped()
    msg.header.frame_id = model.base_link
    return msg


def _fill_pose(msg, robot, q, tip, stamp):
    if not all_finite(tip.pose):
        return None
    msg.header.stamp = stamp
    pose_msg(tip.pose, msg.pose)
    return msg


def _make_gravity_torques(model):
    return joint_state_msg(model.joint_names)


def _fill_gravity_torques(msg, robot, q, tip, stamp):
    torques = dynamics.gravity_term(robot.model, q, gravity=robot.parameters["gravity"])
    if not all_finite(torques):
        return None
    msg.header.stamp = stamp
    msg.effort = torques.tolist()
    return msg


def _base(model):
    return model.base_link


def _tip(model):
    return model.tip_link


#: name -> Output, in publishing order.
OUTPUTS = {
    "jacobian": Output(Jacobian, _make_jacobian(_base), _fill_jacobian("jacobian_base")),
    "jacobian_tool": Output(Jacobian, _make_jacobian(_tip), _fill_jacobian("jacobian_tool")),
    "ee_twist": Output(TwistStamped, _make_twist(_base), _fill_twist("twist_base"),
                       velocities=True),
    "ee_twist_tool": Output(TwistStamped, _make_twist(_tip), _fill_twist("twist_tool"),
                            velocities=True),
    "ee_pose": Output(PoseStamped, _make_pose, _fill_pose),
    "gravity_torques": Output(JointState, _make_gravity_torques, _fill_gravity_torques,
                              tip=False),
}
VELOCITY_OUTPUTS = tuple(name for name, output in OUTPUTS.items() if output.velocities)


def messages(model):
    """Return {output name: its reusable message for ``model``}, filled but for values."""
    return {name: output.make(model) for name, output in OUTPUTS.items()}


class Plan(NamedTuple):
    """What to compute for each joint state, made when the subscriber counts change."""

    outputs: tuple         # (name, Output) of the wanted outputs, in publishing order
    tip: bool              # some wanted output needs the tip state
    velocities: bool       # some wanted output needs the joint velocities


def plan(wanted):
    """Return the Plan of the outputs for which ``wanted[name]`` is true."""
    chosen = tuple((name, output) for name, output in OUTPUTS.items() if wanted[name])
    return Plan(chosen, any(output.tip for _, output in chosen),
                any(output.velocities for _, output in chosen))


def compute(robot, q, qd, stamp, planned, refused, tip=None):
    """Yield (name, filled message) of each output of ``planned``, as soon as it is ready.

    ``q``, ``qd`` (or None: outputs that need velocities are left out): (n,) chain joint
    positions and velocities; ``stamp`` the joint state's. An output whose result is not
    finite is not yielded; "name: reason" is appended to ``refused`` instead. ``tip``: the
    tip state of q if the caller has it already (with twists if ``planned.velocities``).
    """
    if tip is None and planned.tip:  # one call for all of them
        tip = kin.tip_state(robot.model, q, qd if planned.velocities else None)
    messages = robot.outputs
    for name, output in planned.outputs:
        if output.velocities and qd is None:
            continue
        msg = output.fill(messages[name], robot, q, tip, stamp)
        if msg is None:
            refused.append(f"{name}: the result is not finite (an input is too large)")
        else:
            yield name, msg
