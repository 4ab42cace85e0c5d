"""The node's robot: a model with its validated parameters, replaced at once, never changed.

A :class:`Robot` is what every callback of the node reads in one assignment: the model
(with the payload, if any), the description it came from, the validated parameter values
and the messages reused for its outputs. :func:`make_robot` builds one from a description;
:meth:`Robot.carrying` gives the same robot with another payload. Where a robot comes from
and when it is replaced is :mod:`.model_state`'s business.
"""

from typing import Any, NamedTuple, Optional

import numpy as np
from numpy.typing import NDArray

from . import outputs, parameters
from .. import payload as load
from ..identification import SampleBuffer
from ..model import Model
from ..msg_adapters.joint_state import JointStateReader


class Payload(NamedTuple):
    """A rigid load fixed to a model frame (what ~/set_payload sets)."""

    frame: str                  # the model frame it is fixed to (tip_link resolved at set time)
    mass: float                 # m [kg], > 0
    com: NDArray[np.float64]    # (3,) centre of mass [m], frame coordinates
    inertia: NDArray[np.float64]  # (3, 3) inertia about the com [kg m^2], frame axes


class Robot(NamedTuple):
    """Everything that is replaced at once when the robot, a parameter or the payload changes.

    ``model`` is what every computation uses: ``bare_model`` (the URDF's) with ``payload``
    added (:meth:`carrying`), or ``bare_model`` itself without a payload.
    """

    model: Model
    xml: str               # the description the model came from
    source: str            # "parameter", "file" or "topic"
    reader: JointStateReader
    parameters: dict       # name -> validated value (parameters.validate), e.g. gravity (3,)
    outputs: dict          # output name -> its reusable message (outputs.messages)
    limits: list           # (name, lower, upper) per chain joint, Python floats
    bare_model: Model      # the model of the URDF alone
    payload: Optional[Payload] = None  # the load carried, None for none
    origin: str = ""       # source "file": the path read (resolved); else ""
    generation: int = 0    # set by ModelState: +1 with every model or payload change
    samples: Optional[SampleBuffer] = None  # joint_states kept for ~/identify_payload

    def carrying(self, payload: Optional[Payload]) -> "Robot":
        """Return this robot carrying ``payload`` (None: none) on its bare model.

        A payload replaces the previous one. The reusable output messages are shared
        (same chain, frames and joint names). A Payload's values were checked when it was
        set (set_payload): they are not checked again.

        Raises:
            ValueError: the payload's frame is no frame of the model that moves with the
                chain (``frame: ...``; a reload may have removed or moved it).

        """
        samples = _samples(self.parameters, self.bare_model)  # a new payload: a new buffer
        if payload is None:
            return self._replace(model=self.bare_model, payload=None, samples=samples)
        model = load.with_payload(self.bare_model, payload.frame, payload.mass, payload.com,
                                  payload.inertia, checked=True)
        return self._replace(model=model, payload=payload, samples=samples)


def same_payload(a: Optional[Payload], b: Optional[Payload]) -> bool:
    """Return True when Payloads ``a`` and ``b`` (or None) are the same load, value for value."""
    if a is None or b is None:
        return a is b
    return (a.frame == b.frame and a.mass == b.mass and np.array_equal(a.com, b.com)
            and np.array_equal(a.inertia, b.inertia))


def make_robot(xml: str, source: str, values: dict[str, Any], origin: str = "") -> Robot:
    """Return the Robot of description ``xml`` with the raw parameter ``values`` (not warmed up).

    ``origin``: the resolved path of a description read from a file (``source`` "file").

    Raises:
        ValueError: the description or a parameter is refused; the message says why.

    """
    max_bytes = parameters.checked(parameters.MAX_BYTES_PARAMETER, values)
    model = Model.from_urdf(xml, values["base_link"], values["tip_link"], max_bytes=max_bytes,
                            names=parameters.DESCRIPTION_NAMES)
    if model.n == 0:
        raise ValueError(f"tip_link: the chain {model.base_link} -> {model.tip_link} has no "
                         f"moving joint; choose base_link and tip_link with joints between")
    limits = list(zip(model.joint_names, model.lower.tolist(), model.upper.tolist()))
    checked = parameters.validate(values, model)
    return Robot(model, xml, source, JointStateReader(model.joint_names), checked,
                 outputs.messages(model), limits, bare_model=model, origin=origin,
                 samples=_samples(checked, model))


def _samples(checked: dict[str, Any], model: Model) -> Optional[SampleBuffer]:
    """Return a new, empty buffer of ``identification_buffer`` seconds, or None if 0."""
    seconds = checked["identification_buffer"]
    return SampleBuffer(seconds, model.n) if seconds > 0.0 else None
