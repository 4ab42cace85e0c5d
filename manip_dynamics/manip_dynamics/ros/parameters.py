"""The node's parameters, listed once: name, default, type, description and validation.

:data:`PARAMETERS` is the only list of them. The node declares them from it, a
parameter change is validated with :func:`validate` before it is accepted, and
:func:`manip_dynamics.ros.robot.build_robot` uses the validated values (a Robot's
``parameters``). Every parameter is also documented in config/manip_dynamics.yaml.

To add a parameter: add a row, with a ``check(value, model)`` that returns the
value as the node uses it or raises ValueError "<name>: expected ..., got ...";
``model`` is None while the node has no model (check then what can be checked
without one). Read it as ``robot.parameters["name"]``.
"""

from typing import Any, Callable, NamedTuple

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, ParameterType

from ..checks import nonnegative_number, nonnegative_values, number_vector
from ..description import XACRO_TIMEOUT, parse_xacro_arguments
from ..model import MAX_DESCRIPTION_BYTES, DescriptionNames

DEFAULT_GRAVITY = [0.0, 0.0, -9.80665]
MAX_BUFFER_SECONDS = 600.0  # identification_buffer's largest value [s]
#: The parameters that say where the description comes from and how large it may be.
DESCRIPTION_PARAMETER = "robot_description"
FILE_PARAMETER = "robot_description_file"
ARGUMENTS_PARAMETER = "xacro_arguments"
MAX_BYTES_PARAMETER = "max_description_bytes"
TIMEOUT_PARAMETER = "xacro_timeout"
#: What the library's refusals of a description call its parts: these parameters.
DESCRIPTION_NAMES = DescriptionNames(description=DESCRIPTION_PARAMETER, file=FILE_PARAMETER,
                                     max_bytes=f"the parameter {MAX_BYTES_PARAMETER}",
                                     path_hint=f"use {FILE_PARAMETER}")


class Spec(NamedTuple):
    """One parameter of the node."""

    name: str
    default: Any
    type: int                  # rcl_interfaces ParameterType
    description: str
    check: Callable            # check(value, model or None) -> the value as the node uses it


def _text(value, model):
    """Strings are checked where they are used (Model.from_urdf names the problem)."""
    return value


def _gravity(value, model):
    return number_vector(value, "gravity", 3)


def _actuator_inertia(value, model):
    armature = nonnegative_values(number_vector(value, "actuator_inertia"), "actuator_inertia")
    if model is None:
        return armature
    if armature.size == 0:
        return np.zeros(model.n)
    if armature.size != model.n:
        raise ValueError(f"actuator_inertia: expected {model.n} values (one per chain joint "
                         f"{list(model.joint_names)}) or none, got {armature.size}; to change "
                         f"the chain, set base_link/tip_link and actuator_inertia ({model.n} "
                         f"values, or []) in one set_parameters_atomically call, or set "
                         f"actuator_inertia to [] first")
    return armature


def _acceleration_limits(value, model):
    """Return the limits (n,) [rad/s² or m/s²], or an empty array (none), checked like armature."""
    limits = number_vector(value, "acceleration_limits")
    if limits.size and not np.all(limits > 0.0):
        i = int(np.argmin(limits > 0.0))
        raise ValueError(f"acceleration_limits: expected values > 0, got {limits[i]!r} at "
                         f"index {i}")
    if model is None or limits.size == 0:
        return limits
    if limits.size != model.n:
        raise ValueError(f"acceleration_limits: expected {model.n} values (one per chain joint "
                         f"{list(model.joint_names)}) or none, got {limits.size}; to change "
                         f"the chain, set base_link/tip_link and acceleration_limits in one "
                         f"set_parameters_atomically call, or set it to [] first")
    return limits


def _max_points(value, model):
    if isinstance(value, bool) or not isinstance(value, int) or value < 2:
        raise ValueError(f"max_trajectory_points: expected an integer >= 2, got {value!r}")
    return value


def _buffer_seconds(value, model):
    seconds = nonnegative_number(value, "identification_buffer")
    if seconds > MAX_BUFFER_SECONDS:
        raise ValueError(f"identification_buffer: expected at most {MAX_BUFFER_SECONDS:g} s, "
                         f"got {seconds:g}")
    return seconds


def _fraction(name):
    def check(value, model):
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not 0.0 < float(value) < 1.0:
            raise ValueError(f"{name}: expected a number in (0, 1), got {value!r}")
        return float(value)
    return check


def _positive(name):
    def check(value, model):
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not 0.0 < float(value) < float("inf"):
            raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
        return float(value)
    return check


def _xacro_arguments(value, model):
    """Check the ``name:=value`` strings now (the file is read where the model is built)."""
    parse_xacro_arguments(list(value))
    return list(value)


def _max_bytes(value, model):
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise ValueError(f"{MAX_BYTES_PARAMETER}: expected a positive integer [bytes], "
                         f"got {value!r}")
    return value


def _observer_gain(value, model):
    return nonnegative_number(value, "observer_gain")


def _contact_threshold(value, model):
    """Return the thresholds (n,) [N·m or N] of every chain joint, or an empty array (off)."""
    thresholds = nonnegative_values(number_vector(value, "contact_threshold"),
                                    "contact_threshold")
    if thresholds.size > 1 and model is not None and thresholds.size != model.n:
        raise ValueError(f"contact_threshold: expected one value (every joint) or {model.n} "
                         f"(one per chain joint {list(model.joint_names)}) or none, got "
                         f"{thresholds.size}")
    if model is not None and thresholds.size == 1:
        return np.full(model.n, thresholds[0])
    return thresholds


STRING = ParameterType.PARAMETER_STRING
DOUBLE = ParameterType.PARAMETER_DOUBLE
DOUBLES = ParameterType.PARAMETER_DOUBLE_ARRAY
STRINGS = ParameterType.PARAMETER_STRING_ARRAY
INTEGER = ParameterType.PARAMETER_INTEGER

#: Every parameter of the node, in declaration order.
PARAMETERS = (
    Spec("robot_description", "", STRING,
         "URDF XML of the robot. Empty: take it from the robot_description topic.", _text),
    Spec("base_link", "", STRING, "Chain base link. Empty: the URDF root.", _text),
    Spec("tip_link", "", STRING,
         "Chain tip link (T6). Empty: the single leaf below base_link.", _text),
    Spec("gravity", DEFAULT_GRAVITY, DOUBLES,
         "Gravity vector [m/s^2] in base_link axes, 3 values.", _gravity),
    Spec("actuator_inertia", [], DOUBLES,
         "Actuator (rotor) inertia per chain joint [kg m^2 or kg], in chain order. "
         "Empty: zeros.", _actuator_inertia),
    Spec("singularity_warning", 0.02, DOUBLE,
         "/diagnostics is WARN while sigma_min / sigma_max of the tip Jacobian is below this.",
         _fraction("singularity_warning")),
    Spec("marker_scale", 1.0, DOUBLE,
         "~/markers: metres drawn per m/s of the velocity ellipsoid's semi-axes.",
         _positive("marker_scale")),
    Spec("force_marker_scale", 0.1, DOUBLE,
         "~/markers: metres drawn per newton of the force ellipsoid and the force arrow.",
         _positive("force_marker_scale")),
    Spec(FILE_PARAMETER, "", STRING,
         "Robot description file: a path, a file:// or a package://PACKAGE/path URI; a "
         "name ending in .xacro is expanded by xacro. Used while robot_description is "
         "empty; both empty: the robot_description topic.", _text),
    Spec(ARGUMENTS_PARAMETER, [], STRINGS,
         "xacro arguments of a .xacro robot_description_file, each 'name:=value'.",
         _xacro_arguments),
    Spec(MAX_BYTES_PARAMETER, MAX_DESCRIPTION_BYTES, INTEGER,
         "Largest robot description accepted [bytes], from the parameter, a file (also "
         "after xacro) or the topic.", _max_bytes),
    Spec(TIMEOUT_PARAMETER, XACRO_TIMEOUT, DOUBLE,
         "Limit of one xacro expansion of robot_description_file [s]: CPU time of the "
         "xacro child process and wall-clock time; the node waits at most this long.",
         _positive(TIMEOUT_PARAMETER)),
    Spec("observer_gain", 50.0, DOUBLE,
         "Gain K_O [1/s] of the external-torque observer (time constant 1/K_O). "
         "0: the estimator is off.", _observer_gain),
    Spec("acceleration_limits", [], DOUBLES,
         "Acceleration limit per chain joint [rad/s^2 or m/s^2], in chain order (URDFs carry "
         "none): ~/retime_trajectory keeps |qdd| within them. Empty: none.",
         _acceleration_limits),
    Spec("max_trajectory_points", 100_000, INTEGER,
         "Most points a trajectory of ~/check_trajectory or ~/retime_trajectory may have "
         "(the request's waypoints and the reply's points).", _max_points),
    Spec("identification_buffer", 30.0, DOUBLE,
         "Seconds of joint_states (with position, velocity and effort) kept for "
         "~/identify_payload. 0: none kept.", _buffer_seconds),
    Spec("contact_threshold", [], DOUBLES,
         "Contact when any |external torque| exceeds it [N m or N]: one value for every "
         "chain joint, or one per joint. Empty: no contact detection.", _contact_threshold),
)
NAMES = tuple(spec.name for spec in PARAMETERS)
#: A change of one of these makes a new model (the others change a robot's values only).
MODEL_PARAMETERS = frozenset({"robot_description", "base_link", "tip_link", FILE_PARAMETER,
                              ARGUMENTS_PARAMETER, MAX_BYTES_PARAMETER})
#: A change of one of these reads the robot_description_file again.
FILE_PARAMETERS = frozenset({FILE_PARAMETER, ARGUMENTS_PARAMETER, MAX_BYTES_PARAMETER,
                             TIMEOUT_PARAMETER})


def defaults():
    """Return {name: default value} of every parameter (a new dict)."""
    return {spec.name: spec.default for spec in PARAMETERS}


def checked(name, values, model=None):
    """Return the value of parameter ``name`` in raw ``values`` as the node uses it (checked)."""
    return next(spec for spec in PARAMETERS if spec.name == name).check(values[name], model)


def validate(values, model=None):
    """Return {name: value as the node uses it} of the raw parameter ``values``.

    Raises:
        ValueError: the first refused value, naming the parameter and the problem.

    """
    return {spec.name: spec.check(values[spec.name], model) for spec in PARAMETERS}


def declare(node: Any) -> None:
    """Declare every parameter of :data:`PARAMETERS` on the rclpy ``node``, with its descriptor."""
    from rclpy.parameter import Parameter

    for spec in PARAMETERS:
        descriptor = ParameterDescriptor(name=spec.name, type=spec.type,
                                         description=spec.description)
        if spec.type in (DOUBLES, STRINGS) and not spec.default:
            # rclpy would type an empty list as a byte array: declare the type, then give
            # the empty default unless an override already set a value.
            array = Parameter.Type(spec.type)
            declared = node.declare_parameter(spec.name, array, descriptor)
            if declared.type_ == Parameter.Type.NOT_SET:
                node.set_parameters([Parameter(spec.name, array, [])])
        else:
            node.declare_parameter(spec.name, spec.default, descriptor)
