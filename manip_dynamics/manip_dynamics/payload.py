"""A payload (a rigid load fixed to a frame of the chain), added to a :class:`~.model.Model`.

A payload is one rigid body of mass m [kg], centre of mass c [m] in the coordinates of the
frame it is fixed to, and rotational inertia I_c [kg·m²] about c in that frame's axes (what
geometry_msgs/Inertia holds). It moves with the body of the chain the frame is attached to
(``model.frames[frame].body``); :func:`with_payload` lumps it into that body by the
parallel-axis theorem. With the frame's pose in its body (R, p) = ``frame.offset``:

    c_b = R c + p                                   (centre of mass, body coordinates)
    h_b += m c_b                                    (first moment)
    I_o += R I_c Rᵀ + m (|c_b|² 1 − c_b c_bᵀ)       (inertia about the body origin, body axes)

Replacement, not accumulation: :func:`with_payload` takes the model WITHOUT payload (the
"bare" model built from the URDF) and returns a new one with exactly this payload, so
setting a second payload replaces the first. Keep the bare model and call it again on that;
never call it on a model that already carries a payload (the loads would add up).

A frame fixed to the base (body 0) is accepted and changes nothing dynamically (the base does
not move); a mass of 0 with zero inertia is the empty payload (the bare model's dynamics).
Models are never mutated: the result is a new Model (:meth:`~.model.Model.replace_inertia`).
"""

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .array_types import ArrayLike, FloatArray
from .model import Frame, Model, ModelError, check_inertia

__all__ = ["check_inertia_values", "with_payload"]

#: Field names as geometry_msgs/Inertia spells them, in the order check_inertia_values takes.
_FIELDS = ("m", "com.x", "com.y", "com.z", "ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def check_inertia_values(m: float, com: Any, ixx: float, ixy: float, ixz: float,
                         iyy: float, iyz: float, izz: float,
                         what: str = "inertia") -> tuple[float, FloatArray, FloatArray]:
    """Return (mass, com (3,), I_c (3, 3)) from geometry_msgs/Inertia values, checked.

    Args:
        m: mass [kg].
        com: (3,) centre of mass [m] in the load frame's coordinates.
        ixx, ixy, ixz, iyy, iyz, izz: inertia about the centre of mass [kg·m²], load frame
            axes (the upper triangle of the symmetric tensor).
        what: the prefix of field names in messages ("inertia" → "inertia.com.x").

    Refused (ValueError naming the field): a value that is not a finite number
    (``inertia.ixy: expected a finite number, got nan``), m < 0 (``inertia.m``), a tensor
    that is not positive semi-definite or breaks the triangle inequality of its principal
    moments (``inertia (ixx..izz)``, the moments listed; tolerance 1e-9 of the trace, as for
    URDF inertias, :func:`~.model.check_inertia`), and m = 0 with a non-zero tensor
    (a massless body has no inertia: ``inertia.m``). m = 0 with a zero tensor is the empty
    payload (com is then irrelevant but must still be finite).
    """
    try:
        com = [com[0], com[1], com[2]] if len(com) == 3 else None
    except TypeError:
        com = None
    if com is None:
        raise ValueError(f"{what}.com: expected 3 numbers (x, y, z)")
    values = []
    for name, value in zip(_FIELDS, [m, *com, ixx, ixy, ixz, iyy, iyz, izz]):
        try:
            number = float(value)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{what}.{name}: expected a number, got {value!r}") from None
        if not math.isfinite(number):
            raise ValueError(f"{what}.{name}: expected a finite number, got {number!r}")
        values.append(number)
    mass, cx, cy, cz, xx, xy, xz, yy, yz, zz = values
    if mass < 0.0:
        raise ValueError(f"{what}.m: expected a mass >= 0 [kg], got {mass!r}")
    tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    if mass == 0.0 and np.any(tensor != 0.0):
        raise ValueError(f"{what}.m: is 0 but the inertia (ixx..izz) is not zero; a massless "
                         f"body has no inertia (all zero removes the payload)")
    try:
        check_inertia(tensor, f"{what} (ixx..izz)")
    except ModelError as exc:
        raise ValueError(str(exc)) from None
    return mass, np.array([cx, cy, cz]), tensor


def with_payload(bare_model: Model, frame: str, mass: float, com: Sequence[float] | FloatArray,
                 inertia_about_com: ArrayLike, *, checked: bool = False) -> Model:
    """Return a new Model: ``bare_model`` with a rigid payload fixed to ``frame``.

    Args:
        bare_model: the model WITHOUT any payload (see the module docstring: this replaces,
            it does not accumulate).
        frame: the model frame the load is fixed to (a chain link or a link rigidly attached
            to one); "" or None = ``bare_model.tip_link``.
        mass: m >= 0 [kg].
        com: (3,) centre of mass [m] in ``frame`` coordinates.
        inertia_about_com: (3, 3) inertia about the centre of mass [kg·m²], ``frame`` axes.

    The values are checked as :func:`check_inertia_values` checks them (call that first to
    get messages with the message's field names), unless ``checked`` says they are that
    function's result already (mass a float, com (3,), a symmetric (3, 3) tensor: the node's
    path, where a second check doubled the cost of a set_payload). Returns a new Model with
    the same chain and frames; ``bare_model`` is not changed.

    Raises:
        ValueError: ``frame: expected a frame of the chain ...`` (the known frames listed)
            for a name that is no link of the URDF,
            ``frame: '...' does not move with the chain ...`` for a URDF link that is neither
            on the base → tip chain nor rigidly attached to one of its links (off the chain,
            or beyond a joint that is not a chain joint, such as a finger), and the value
            errors of :func:`check_inertia_values`.

    """
    name = frame or bare_model.tip_link
    f = payload_frame(bare_model, name)
    tensor = np.asarray(inertia_about_com, dtype=np.float64)
    if not checked:
        if tensor.shape != (3, 3):
            raise ValueError(f"inertia_about_com: expected shape (3, 3), got {tensor.shape}")
        scale = max(1.0, float(np.abs(tensor).max()))
        if float(np.abs(tensor - tensor.T).max()) > 1e-12 * scale:
            raise ValueError("inertia_about_com: expected a symmetric tensor")
        mass, com, tensor = check_inertia_values(mass, com, tensor[0, 0], tensor[0, 1],
                                                 tensor[0, 2], tensor[1, 1], tensor[1, 2],
                                                 tensor[2, 2])
    rotation, position = f.offset[:3, :3], f.offset[:3, 3]
    c_body = rotation @ com + position
    masses = np.array(bare_model.mass)
    first = np.array(bare_model.first_moment)
    inertia = np.array(bare_model.inertia_origin)
    masses[f.body] += mass
    first[f.body] += mass * c_body
    inertia[f.body] += rotation @ tensor @ rotation.T + mass * (
        (c_body @ c_body) * np.eye(3) - np.outer(c_body, c_body))
    return bare_model.replace_inertia(masses, first, inertia)


def payload_frame(model: Model, name: str, what: str = "frame") -> Frame:
    """Return the :class:`~.model.Frame` a payload may be fixed to, or raise ValueError.

    Distinguishes a name that is not a URDF link at all from a link that exists but does not
    move with the chain (``model.other_links``). A link rigidly fixed to the base but not
    below it (a 'world' root above base_link) is accepted as a frame on the base (body 0).
    """
    if name in model.frames:
        return model.frames[name]
    other = getattr(model, "other_links", {})
    if other.get(name):
        return Frame(name, 0, np.eye(4))  # on the base: its placement does not matter
    if name in other:
        raise ValueError(f"{what}: '{name}' does not move with the chain {model.base_link} -> "
                         f"{model.tip_link} (it is neither a chain link nor rigidly attached "
                         f"to one; a load must be fixed to a link that moves with the chain)")
    model.frame(name, what)  # raises, listing the known frames
    raise AssertionError("unreachable")  # pragma: no cover
