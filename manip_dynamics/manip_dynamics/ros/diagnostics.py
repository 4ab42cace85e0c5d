"""The node's /diagnostics status, built by a plain function: testable without DDS.

The node counts on its hot path only (integers per accepted and refused joint_states and
per published output, and the monotonic time of the last accepted one); once a second
:func:`status` turns a :class:`Snapshot` of those counts and the latest accepted state into
one diagnostic_msgs/DiagnosticStatus named after the node's full name:

* ERROR while there is no model (with the reason), or while every joint_states of the
  last period was refused (with the last refusal);
* WARN when no joint_states was accepted for ``STALE_AFTER`` s (or none yet), when the
  tip Jacobian is near a singularity (σ_min / σ_max below the ``singularity_warning``
  parameter: relative, so the same arm drawn at another size warns at the same poses),
  or when some |g_i(q)| / effort limit or |q̇_i| / velocity limit exceeds ``RATIO_WARNING``,
  or when the contact is "unknown: <why>" (the estimator cannot run: no effort, stale or
  refused joint_states, stamps that do not advance);
* OK otherwise.

Its key-values: the model (name, joints, source), the payload and the contact estimate
(hooks: whatever the node holds, "none" while it holds nothing), the rates of accepted and
refused joint_states and of published outputs [1/s], the age of the last joint_states [s],
σ_min and the condition number of the tip Jacobian (6 rows, base axes; the condition
number is the same in any axes), and the largest |g_i| / effort limit and |q̇_i| /
velocity limit with their joint.
"""

import math
from typing import Any, NamedTuple, Optional

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .. import dynamics
from .. import kinematics as kin
from ..trajectory import joint_limits

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
STALE_AFTER = 1.0     # s without an accepted joint_states before WARN
RATIO_WARNING = 0.9   # |g_i| / effort limit or |q̇_i| / velocity limit above which WARN
PERIOD = 1.0          # s between two statuses


class Snapshot(NamedTuple):
    """What :func:`status` reads: the node's state at one tick of its 1 Hz timer."""

    name: str                      # the node's full name (the status's name)
    robot: Any                     # manip_dynamics.ros.robot.Robot, or None (no model)
    model_error: str               # why there is no model (used while robot is None)
    q: Optional[np.ndarray]        # (n,) latest accepted positions, chain order; None: none
    qd: Optional[np.ndarray]       # (n,) its velocities; None where it had none
    accepted: float                # joint_states accepted per second over the last period
    refused: float                 # joint_states refused per second
    published: float               # outputs published per second
    age: float                     # s since the last accepted joint_states; inf: none yet
    refusal: str                   # the last refusal's reason ("" if none)
    payload: Any = None            # the robot's payload (robot.payload), None for none
    contact: Any = None            # "in contact" / "no contact" / "unknown: <why>" (detecting)


def _value(x):
    return f"{x:.6g}" if isinstance(x, float) else str(x)


def _payload_text(payload):
    """Return the payload as text: "none", or "<m> kg on <frame>, com [x, y, z] m"."""
    if payload is None:
        return "none"
    mass, frame, com = (getattr(payload, name, None) for name in ("mass", "frame", "com"))
    if mass is None or frame is None:
        return str(payload)
    where = "" if com is None else f", com [{', '.join(f'{c:.4g}' for c in com)}] m"
    return f"{float(mass):.6g} kg on {frame}{where}"


def status(snapshot):
    """Return the DiagnosticStatus of ``snapshot`` (see the module docstring)."""
    s = snapshot
    level, problems = OK, []
    values = {}
    robot = s.robot
    if robot is None:
        return _status(s.name, ERROR, f"no model: {s.model_error}", {"model": "none"}, "")
    model = robot.model
    values.update({"model": model.name, "joints": ", ".join(model.joint_names),
                   "source": robot.source,
                   "payload": _payload_text(s.payload)})
    if s.contact is not None:
        values["contact"] = str(s.contact)
        if str(s.contact).startswith("unknown"):
            level = WARN
            problems.append(f"contact {s.contact}")
    values.update({"joint_states per second": s.accepted,
                   "joint_states refused per second": s.refused,
                   "outputs published per second": s.published,
                   "age of the last joint_states [s]": s.age})
    if s.refused > 0.0 and s.accepted == 0.0:
        level = ERROR
        problems.append(f"every joint_states refused: {s.refusal}")
    elif not math.isfinite(s.age):
        level = WARN
        problems.append("no joint_states accepted yet")
    elif s.age > STALE_AFTER:
        level = WARN
        problems.append(f"joint_states stale: the last one {s.age:.3g} s ago")
    if s.q is not None:
        level = max(level, _state_values(robot, s.q, s.qd, values, problems), key=ord)
    return _status(s.name, level, "; ".join(problems) or "OK", values, model.name)


def _state_values(robot, q, qd, values, problems):
    """Add the latest state's Jacobian and limit ratios to ``values``; return the level."""
    model = robot.model
    level = OK
    J = kin.jacobian(model, q, model.tip_link, model.base_link)
    sigma = np.linalg.svd(J, compute_uv=False)
    smallest = float(sigma[-1]) if model.n >= 6 else 0.0  # fewer joints: rank < 6 rows
    largest = float(sigma[0])
    relative = smallest / largest if largest > 0.0 else 0.0
    values["smallest singular value of the tip Jacobian"] = smallest
    values["condition number of the tip Jacobian"] = (largest / smallest if smallest > 0.0
                                                      else math.inf)
    threshold = robot.parameters["singularity_warning"]
    if relative < threshold:
        level = WARN
        problems.append(f"tip Jacobian near a singularity: σ_min/σ_max = {relative:.3g} < "
                        f"singularity_warning {threshold:.3g}")
    limits = joint_limits(model)
    g = dynamics.gravity_term(model, q, robot.parameters["gravity"])
    checks = [("gravity effort", g, limits.effort)]
    if qd is None:
        values["largest |qd_i| / velocity limit"] = "none (joint_states without velocities)"
    else:
        checks.append(("velocity", qd, limits.velocity))
    for what, x, limit in checks:
        ratio = np.where(np.isfinite(limit), np.abs(x) / limit, 0.0)
        j = int(np.argmax(ratio))
        key = "largest |g_i| / effort limit" if what == "gravity effort" else \
            "largest |qd_i| / velocity limit"
        values[key] = f"{float(ratio[j]):.3g} (joint '{model.joint_names[j]}')"
        if ratio[j] > RATIO_WARNING:
            level = WARN
            problems.append(f"joint '{model.joint_names[j]}' {what} at {float(ratio[j]):.3g} "
                            f"of its limit (> {RATIO_WARNING})")
    return level


def _status(name, level, message, values, hardware_id):
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=_value(v)) for k, v in values.items()])


def diagnostic_array(status_msg, stamp):
    """Return a DiagnosticArray holding one status, stamped."""
    array = DiagnosticArray(status=[status_msg])
    array.header.stamp = stamp
    return array


def status_array(snapshot: Snapshot, stamp: Any) -> DiagnosticArray:
    """Return the DiagnosticArray of :func:`status`; an error in it is reported, not raised."""
    try:
        status_msg = status(snapshot)
    except Exception as exc:  # never let the status take the node down
        status_msg = DiagnosticStatus(level=ERROR, name=snapshot.name,
                                      message=f"internal error: {type(exc).__name__}: {exc}")
    return diagnostic_array(status_msg, stamp)
