"""Payload identification from the arm's own joint states: a linear least-squares fit.

A rigid load fixed to a frame F of the chain (the tip link by default) is identified from
stamped samples of q, q̇ and the measured efforts τ_meas (joint_states), by what it adds to
the BARE model's inverse dynamics (the model without any payload, armature and gravity as
given):

    τ_meas − τ_bare(q, q̇, q̈) = Y(q, q̇, q̈) φ + F_v q̇ + F_c tanh(q̇ / ε)          (n per sample)

with the load's inertial parameters in F (inertia about F's ORIGIN, F axes)

    φ = [m, m·cx, m·cy, m·cz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz],   h = m·c,
    I_o = I_c + m (|c|² 1 − c cᵀ)

and, optionally, per chain joint i a viscous coefficient F_v,i [N·m·s/rad] and a Coulomb
coefficient F_c,i [N·m] (N·s/m and N for prismatic joints). The sign of the Coulomb term is
smoothed as tanh(q̇/ε), ε = :data:`FRICTION_VELOCITY` = 0.01 rad/s: a sign() would make one
sample of noise around q̇ = 0 flip the whole term, and a simulator's or a gear's dry friction
also builds up over a small velocity band.

The regressor (:func:`load_regressor`). In F axes, with a the acceleration of F's origin
(classical, J̇ q̇ included), ω and α the angular velocity and acceleration of F, and g the
gravity, the wrench [f; n] (force, and moment about F's origin) the load needs is

    f = m (a − g) + α × h + ω × (ω × h)
    n = I_o α + ω × (I_o ω) + h × (a − g)

linear in φ:  [f; n] = A φ with the 6 × 10 matrix

    A = [ a − g   [α]× + [ω]×[ω]×    0                      ]
        [ 0       −[a − g]×          L(α) + [ω]× L(ω)        ]

where [x]× is the cross-product matrix and L(w) (3 × 6) gives I_o w = L(w) [Ixx Ixy Ixz Iyy
Iyz Izz]ᵀ: L(w) = [[wx, wy, wz, 0, 0, 0], [0, wx, 0, wy, wz, 0], [0, 0, wx, 0, wy, wz]].
The joints carry Y φ = J_Fᵀ A φ, J_F the Jacobian of F's origin with rows in F's axes
(:func:`~.kinematics.frame_state`); a, α from J q̈ + J̇ q̇ in base axes
(:func:`~.kinematics.jacobian_bias`) rotated into F. Y φ equals
``rnea(with_payload(model, F, ...)) − rnea(model)`` (tests/test_identification.py).

Accelerations: joint_states carry no q̈, so it is a derivative, made harmless by filtering
(not avoided: the momentum form would need an integral of the regressor, and the filtered
derivative is the textbook method that keeps the regressor and τ on the same samples). Per
segment of the data (:func:`filtered_rows`):

1. split at gaps (a step longer than :data:`GAP_FACTOR` × the median step and than
   0.1/f_c: a buffer with holes must not differentiate across a hole); drop segments
   shorter than 5/f_c;
2. resample each segment on a uniform grid at its median rate (linear interpolation: the
   stamps may be irregular);
3. low-pass q, q̇, τ_meas AND tanh(q̇/ε) with the same zero-phase filter (a 4th-order
   Butterworth at f_c = ``cutoff`` (default 10 Hz, at most a quarter of the sample rate),
   forward and backward: scipy.signal.sosfiltfilt), so that τ and the inputs of the
   regressor have the same phase (none) and the same gain; q̈ = the central difference of
   the filtered q̇. The rigid-body part of the regressor is evaluated on the filtered
   (smooth, band-limited) q, q̇, q̈; the friction columns are the filtered q̇ and the
   filtered tanh(q̇/ε) (the filter applied to the regressor's column itself: the Coulomb
   term jumps at each reversal, and the filtered τ holds exactly the filtered jump);
4. drop 1/f_c at each end of the segment (the filter's edge transients) and keep one sample
   every 1/(2.5 f_c) s: the filtered noise is then nearly uncorrelated from row to row (the
   standard deviations below assume it), and the fit is small.

The fit: the equations of all rows are stacked, W θ = y (θ: the fitted entries of φ, then
F_v, F_c). With friction, the equation of joint i at a row is used only while joint i slides
one way over the filter's window (|filtered tanh(q̇_i/ε)| ≥ :data:`SLIDING` = 0.95): near a
reversal, and while a joint sticks, the dry friction is anything up to F_c (and in a real
gear or a simulator's soft constraint, no tanh), and those equations would bias the load's
small inertial torques. Each column of W is multiplied by the size of its parameter for a
reference load (:data:`REFERENCE_MASS` 1 kg, :data:`REFERENCE_LENGTH` 0.1 m: m 1 kg, m·c 0.1
kg·m, inertia 0.01 kg·m², F_v 1 N·m·s/rad, F_c 1 N·m), and solved by the SVD of that
column-scaled matrix. Its condition number σ_max / σ_min says how unevenly the data
determine the parameters of such a load; above :data:`CONDITION_LIMIT` the fit is refused
and the message names the parameters of the weakest directions (the SVD's right singular
vectors of σ < σ_max / limit) and the joints whose motion would excite them most
(:func:`_exciting_joints`). The scaling is by physical sizes, not by the columns' norms, on
purpose: an arm that is still has inertia columns of pure rounding, which norm scaling would
blow up into a well-conditioned matrix.

Results: the standard deviations from the residual variance s² = |y − W θ|² / (E − p)
(E equations, p parameters) and s² (WᵀW)⁻¹, in the original units; the residual rms of the
filtered rows [N·m] (below the raw effort noise by about √(2 f_c / rate): it is the
low-passed residual); the mass, com = h/m and I_c = I_o − m (|c|² 1 − c cᵀ). A physically
impossible result (m ≤ 0; I_c not positive semi-definite or its principal moments breaking
the triangle inequality) is returned with ``physical=False`` and ``problem`` saying why,
never clipped. With ``inertia=False`` only m and m·c are fitted (4 parameters): I_o is
taken as 0 (its effect in still or slow motion is below the noise), its standard deviations
are 0 and the reported I_c is 0.

Refusals (ValueError, nothing computed further): no samples; no effort; an unknown frame or
one that does not move with the chain (:func:`~.payload.payload_frame`); too few samples
(fewer than :data:`SAMPLES_PER_PARAMETER` samples and filtered equations per parameter, or
less than :data:`MIN_DURATION` s of usable segments); a condition number above the limit.

:class:`SampleBuffer` keeps the most recent joint states for the fit (the node's buffer).
Units SI: s, rad, m, kg, N·m (N for prismatic joints); frames as named.
"""

import math
from typing import Iterable, List, NamedTuple, Optional, Sequence, Set, Tuple, Union

import numpy as np
import numpy.typing as npt

from . import dynamics, kinematics
from .checks import as_float_array, fixed_shape, require_finite
from .model import Model
from .payload import payload_frame

__all__ = ["PARAMETER_NAMES", "PayloadEstimate", "FilteredRows", "load_regressor",
           "filtered_rows", "identify_payload", "physical_problem", "SampleBuffer"]

Array = npt.NDArray[np.float64]

#: Names of the 10 inertial parameters φ (inertia about the frame origin, frame axes).
PARAMETER_NAMES = ("m", "m*cx", "m*cy", "m*cz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")
DEFAULT_CUTOFF = 10.0           #: [Hz] the low-pass of q, q̇ and τ
FILTER_ORDER = 4                #: of the Butterworth low-pass (applied forward and backward)
GAP_FACTOR = 5.0                #: a step longer than this × the median step splits segments
ROWS_PER_CUTOFF = 2.5           #: rows kept per second, per Hz of cutoff
FRICTION_VELOCITY = 0.01        #: [rad/s or m/s] ε of the smoothed sign tanh(q̇/ε)
SLIDING = 0.95                  #: with friction: |filtered tanh(q̇/ε)| at least this
SAMPLES_PER_PARAMETER = 10      #: at least this many samples, and equations, per parameter
MIN_DURATION = 1.0              #: [s] at least this much usable data
CONDITION_LIMIT = 1.0e4         #: refuse above this condition number (column-scaled W)
REFERENCE_MASS = 1.0            #: [kg] the reference load of the column scaling
REFERENCE_LENGTH = 0.1          #: [m] the reference load's size
_G0 = 9.80665


class PayloadEstimate(NamedTuple):
    """The result of :func:`identify_payload`: the load in ``frame``, with its quality.

    Arrays are float64; the com and inertia are in ``frame`` coordinates and axes.
    """

    frame: str                  #: the frame the load is fixed to
    mass: float                 #: m [kg]
    com: Array                  #: (3,) centre of mass c = h/m [m] (zeros if m = 0)
    inertia_about_com: Array    #: (3, 3) I_c [kg m²] about c (zeros with inertia=False)
    parameters: Array           #: (10,) φ [kg, kg m, kg m²] (inertia about the frame origin)
    standard_deviation: Array   #: (10,) of φ, 0 where not fitted
    residual_rms: float         #: [N·m] of the filtered rows, measured − model after the fit
    condition_number: float     #: of the column-scaled regressor
    samples: int                #: input samples in the segments used
    viscous: Array              #: (n,) F_v [N·m·s/rad] per chain joint, or (0,)
    coulomb: Array              #: (n,) F_c [N·m] per chain joint, or (0,)
    physical: bool              #: False if the result is physically impossible
    problem: str                #: why it is not physical ("" if it is)
    message: str                #: what was fitted from how many samples


class FilteredRows(NamedTuple):
    """The rows :func:`filtered_rows` makes of the samples: low-passed and decimated."""

    q: Array          #: (R, n) filtered positions
    qd: Array         #: (R, n) filtered velocities
    qdd: Array        #: (R, n) accelerations: derivative of the filtered velocities
    tau: Array        #: (R, n) filtered efforts
    coulomb: Array    #: (R, n) filtered tanh(q̇/ε): the Coulomb friction columns
    samples: int      #: input samples in the segments used
    segments: int     #: segments used
    duration: float   #: [s] total duration of the segments used
    cutoff: float     #: [Hz] the cutoff used (the smallest over the segments)


# --- the regressor ---------------------------------------------------------------------------


def _skew(v: Array) -> Array:
    """Return [v]× (..., 3, 3) for v (..., 3)."""
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    S[..., 1, 0], S[..., 2, 0], S[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return S


def _inertia_map(w: Array) -> Array:
    """Return L(w) (..., 3, 6) with I w = L(w) [Ixx Ixy Ixz Iyy Iyz Izz] for w (..., 3)."""
    L = np.zeros(w.shape[:-1] + (3, 6))
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    L[..., 0, 0], L[..., 0, 1], L[..., 0, 2] = x, y, z
    L[..., 1, 1], L[..., 1, 3], L[..., 1, 4] = x, y, z
    L[..., 2, 2], L[..., 2, 4], L[..., 2, 5] = x, y, z
    return L


def load_regressor(model: Model, q: Array, qd: Array, qdd: Array, frame: str,
                   gravity: npt.ArrayLike = dynamics.DEFAULT_GRAVITY) -> Array:
    """Return Y (N, n, 10): the joint torques of a load on ``frame`` are Y φ.

    Args:
        model: the chain (its own inertias do not enter).
        q, qd, qdd: (N, n) joint positions, velocities, accelerations.
        frame: the frame the load is fixed to (a frame of ``model``).
        gravity: (3,) [m/s²] in base_link axes.

    φ = [m, m·cx, m·cy, m·cz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] in ``frame`` (inertia about its
    origin, its axes); Y = J_Fᵀ A with A the load's 6 × 10 wrench regressor of the module
    docstring. Units: τ [N·m or N] for φ in kg, kg·m, kg·m².
    """
    model.frame(frame, "frame")
    gravity = fixed_shape(gravity, (3,), "gravity")
    state = kinematics.frame_state(model, q, frame, frame, qd=qd)
    if state.pose.ndim != 3:
        raise ValueError(f"q: expected shape (N, {model.n}), got {np.shape(q)}")
    R = state.pose[:, :3, :3]
    Rt = np.swapaxes(R, 1, 2)
    bias = kinematics.jacobian_bias(model, q, qd, frame, model.base_link, poses=state.poses)
    acceleration = (state.jacobian_base @ qdd[..., None])[..., 0] + bias   # base axes
    a = (Rt @ acceleration[:, :3, None])[..., 0]
    alpha = (Rt @ acceleration[:, 3:, None])[..., 0]
    assert state.twist_axes is not None  # given qd, frame_state returns the twists
    omega = state.twist_axes[:, 3:]
    b = a - (Rt @ gravity)                                                 # a − g in F
    W = _skew(omega)
    A = np.zeros((len(a), 6, 10))
    A[:, :3, 0] = b
    A[:, :3, 1:4] = _skew(alpha) + W @ W
    A[:, 3:, 1:4] = -_skew(b)
    A[:, 3:, 4:] = _inertia_map(alpha) + W @ _inertia_map(omega)
    return np.swapaxes(state.jacobian_axes, 1, 2) @ A


# --- filtering -------------------------------------------------------------------------------


def _segments(t: Array, cutoff: float) -> List[Tuple[int, int]]:
    """Return [(start, stop)] index ranges of ``t`` without gaps.

    A gap: a step longer than :data:`GAP_FACTOR` × the median step and than 0.1/``cutoff``
    (shorter holes are far below the filter's time scale: interpolated, they do no harm).
    """
    if len(t) < 2:
        return [(0, len(t))]
    dt = np.diff(t)
    breaks = np.flatnonzero(dt > max(GAP_FACTOR * np.median(dt), 0.1 / cutoff)) + 1
    edges = [0, *breaks.tolist(), len(t)]
    return list(zip(edges[:-1], edges[1:]))


def _resample(t: Array, X: Array, rate: float) -> Array:
    """Return X (N, k) linearly interpolated at t[0] + i/rate (i = 0, 1, ...)."""
    grid = t[0] + np.arange(int(math.floor((t[-1] - t[0]) * rate + 1e-9)) + 1) / rate
    right = np.clip(np.searchsorted(t, grid, side="right"), 1, len(t) - 1)
    left = right - 1
    w = ((grid - t[left]) / (t[right] - t[left]))[:, None]
    return X[left] * (1.0 - w) + X[right] * w


def filtered_rows(t: Array, q: Array, qd: Array, tau: Array,
                  cutoff: float = DEFAULT_CUTOFF) -> FilteredRows:
    """Return the :class:`FilteredRows` of stamped samples, as the module docstring says.

    Args:
        t: (N,) increasing stamps [s].
        q, qd, tau: (N, n) positions, velocities, efforts.
        cutoff: f_c [Hz] of the low-pass (lowered to a quarter of a segment's rate).

    Segments shorter than 5/f_c are not used. No segment usable gives R = 0 rows.
    """
    from scipy import signal  # here, not at import: 0.8 s of the node's start

    n = q.shape[1]
    X = np.concatenate([q, qd, tau, np.tanh(qd / FRICTION_VELOCITY)], axis=1)
    parts, samples, segments, duration, used_cutoff = [], 0, 0, 0.0, cutoff
    for start, stop in _segments(t, cutoff):
        ts = t[start:stop]
        if len(ts) < 8:
            continue
        rate = 1.0 / float(np.median(np.diff(ts)))
        fc = min(cutoff, 0.25 * rate)
        span = ts[-1] - ts[0]
        if span < 5.0 / fc:
            continue
        Xs = _resample(ts, X[start:stop], rate) if np.ptp(np.diff(ts)) > 1e-6 / rate \
            else X[start:stop]
        sos = signal.butter(FILTER_ORDER, fc, fs=rate, output="sos")
        Xf = signal.sosfiltfilt(sos, Xs, axis=0, padlen=min(len(Xs) - 1, int(3 * rate / fc)))
        qdd = np.gradient(Xf[:, n:2 * n], 1.0 / rate, axis=0)
        edge = int(math.ceil(rate / fc - 1e-6))
        step = max(1, int(rate / (ROWS_PER_CUTOFF * fc) + 1e-6))
        keep = slice(edge, len(Xf) - edge, step)
        parts.append(np.concatenate([Xf[keep], qdd[keep]], axis=1))
        samples += stop - start
        segments += 1
        duration += span
        used_cutoff = min(used_cutoff, fc)
    rows = np.concatenate(parts) if parts else np.zeros((0, 5 * n))
    return FilteredRows(rows[:, :n], rows[:, n:2 * n], rows[:, 4 * n:], rows[:, 2 * n:3 * n],
                        rows[:, 3 * n:4 * n], samples, segments, duration, used_cutoff)


# --- the fit ---------------------------------------------------------------------------------


def _names(model: Model, inertia: bool, friction: bool) -> List[str]:
    names = list(PARAMETER_NAMES[:10 if inertia else 4])
    if friction:
        names += [f"viscous friction of {j}" for j in model.joint_names]
        names += [f"Coulomb friction of {j}" for j in model.joint_names]
    return names


def _scales(model: Model, inertia: bool, friction: bool) -> Array:
    """Return the reference size of each fitted parameter (the column scaling)."""
    m, ell = REFERENCE_MASS, REFERENCE_LENGTH
    scales = [m] + [m * ell] * 3 + ([m * ell * ell] * 6 if inertia else [])
    if friction:
        scales += [m * _G0 * ell] * (2 * model.n)  # ≈ 1 N·m·s/rad and 1 N·m
    return np.array(scales)


def _equations(model: Model, frame: str, q: Array, qd: Array, qdd: Array,
               gravity: npt.ArrayLike, inertia: bool, friction: bool,
               coulomb: Optional[Array] = None) -> Array:
    """Return the regressor W (R·n, p) of the fitted parameters at the rows.

    ``coulomb`` (R, n): the Coulomb columns (the filtered smoothed signs); None =
    tanh(q̇/ε) of these q̇.
    """
    Y = load_regressor(model, q, qd, qdd, frame, gravity)[..., :10 if inertia else 4]
    if not friction:
        return Y.reshape(-1, Y.shape[-1])
    R, n = q.shape
    eye = np.eye(n)
    viscous = qd[:, :, None] * eye                   # (R, n, n): row joint i, column F_v,i
    if coulomb is None:
        coulomb = np.tanh(qd / FRICTION_VELOCITY)
    return np.concatenate([Y, viscous, coulomb[:, :, None] * eye], axis=2).reshape(R * n, -1)


def _joint_list(model: Model, joints: Iterable[int]) -> str:
    numbers = sorted(j + 1 for j in joints)
    if len(numbers) > 1 and numbers == list(range(numbers[0], numbers[-1] + 1)):
        text = f"joints {numbers[0]}-{numbers[-1]}"
    else:
        text = ("joint " if len(numbers) == 1 else "joints ") + ", ".join(map(str, numbers))
    return f"{text} ({', '.join(model.joint_names[j - 1] for j in numbers)})"


def _exciting_joints(model: Model, frame: str, q_mean: Array, direction: Array,
                     gravity: npt.ArrayLike, inertia: bool, friction: bool) -> List[int]:
    """Return the joints whose motion changes the torques of ``direction`` δθ the most.

    For each joint i: the change of W δθ from the data's mean pose at rest to joint i moved
    by 0.5 rad [m] at 1 rad/s and 1 rad/s² (the others still); the joints reaching at least
    half of the largest change.
    """
    n = model.n
    Q = np.repeat(q_mean[None], n + 1, axis=0)
    Q[1:] += 0.5 * np.eye(n)
    rates = np.vstack([np.zeros(n), np.eye(n)])
    W = _equations(model, frame, Q, rates, rates, gravity, inertia, friction)
    W = W.reshape(n + 1, n, -1)
    change = np.linalg.norm((W[1:] - W[0]) @ direction, axis=1)
    return [i for i in range(n) if change[i] >= 0.5 * change.max() > 0.0]


def _undetermined(model: Model, frame: str, names: Sequence[str], V: Array, S: Array,
                  scales: Array, q_mean: Array, gravity: npt.ArrayLike, inertia: bool,
                  friction: bool) -> str:
    """Return the refusal message for the weak directions (σ < σ_max / CONDITION_LIMIT)."""
    weak = [k for k in range(len(S)) if S[k] * CONDITION_LIMIT < S[0]]
    involved: Set[int] = set()
    joints: Set[int] = set()
    for k in weak:
        v = V[k]
        share = v * v
        involved.update(j for j in range(len(v)) if share[j] >= 0.1)
        joints.update(_exciting_joints(model, frame, q_mean, v * scales, gravity, inertia,
                                       friction))
    parts = []
    core = [names[j] for j in sorted(involved) if j < 4]
    rotational = [names[j] for j in sorted(involved) if 4 <= j < 10 and inertia]
    rubbing = sorted(involved - set(range(10 if inertia else 4)))
    if core:
        parts.append(f"the mass and centre of mass ({', '.join(core)})")
    if rotational:
        parts.append(f"the inertia ({', '.join(rotational)})")
    if rubbing:
        parts.append("the " + ", ".join(names[j] for j in rubbing))
    what = "; ".join(parts) or "a combination of all parameters"
    move = (f"; a motion of {_joint_list(model, joints)} would excite "
            f"{'them' if len(parts) != 1 or len(involved) > 1 else 'it'} (at the data's "
            f"mean pose)" if joints else "; no motion from the data's mean pose excites it")
    condition = S[0] / S[-1] if S[-1] > 0.0 else math.inf
    return (f"not determined by these samples (condition number {condition:.3g} > "
            f"{CONDITION_LIMIT:.3g}): {what} is not excited{move}")


def physical_problem(mass: float, inertia_about_com: Optional[Array] = None) -> str:
    """Return why (mass [kg], I_c (3, 3) [kg m²]) is not a rigid body, or "" if it is one.

    m ≤ 0; I_c not positive semi-definite or its principal moments breaking the triangle
    inequality (each at most the sum of the other two), with the tolerance 1e-9 of the
    trace that URDF inertias get (:func:`~.model.check_inertia`). ``inertia_about_com``
    None: the mass only.
    """
    if not mass > 0.0:
        return f"the mass {mass:.6g} kg is not positive"
    if inertia_about_com is None:
        return ""
    moments = np.linalg.eigvalsh(0.5 * (inertia_about_com + inertia_about_com.T))
    tolerance = 1e-9 * max(abs(float(np.trace(inertia_about_com))), 1e-300)
    listed = ", ".join(f"{x:.6g}" for x in moments)
    if moments[0] < -tolerance:
        return (f"the inertia about the centre of mass is not positive semi-definite "
                f"(principal moments {listed} kg m²)")
    if moments[0] + moments[1] < moments[2] - tolerance:
        return (f"the inertia about the centre of mass breaks the triangle inequality "
                f"(principal moments {listed} kg m²: {moments[0]:.6g} + {moments[1]:.6g} < "
                f"{moments[2]:.6g})")
    return ""


def _samples(model: Model, t: npt.ArrayLike, q: npt.ArrayLike, qd: npt.ArrayLike,
             tau: Optional[npt.ArrayLike]) -> Tuple[Array, Array, Array, Array]:
    """Check the samples; return them as float arrays (ValueError: the reason)."""
    t = as_float_array(t, "t")
    if t.ndim != 1:
        raise ValueError(f"t: expected shape (N,), got shape {t.shape}")
    if len(t) == 0:
        raise ValueError("no samples: t is empty")
    if tau is None or np.size(tau) == 0:
        raise ValueError(f"no effort: the {len(t)} samples carry no joint efforts (tau)")
    arrays = []
    for name, value in (("q", q), ("qd", qd), ("tau", tau)):
        array = as_float_array(value, name)
        if array.shape != (len(t), model.n):
            raise ValueError(f"{name}: expected shape ({len(t)}, {model.n}) like t, got "
                             f"shape {array.shape}")
        arrays.append(require_finite(array, name))
    require_finite(t, "t")
    if len(t) > 1 and not np.all(np.diff(t) > 0.0):
        raise ValueError("t: expected increasing stamps, got a step <= 0 at index "
                         f"{int(np.argmax(np.diff(t) <= 0.0)) + 1}")
    positions, velocities, efforts = arrays
    return t, positions, velocities, efforts


def identify_payload(model: Model, frame: Optional[str], t: npt.ArrayLike, q: npt.ArrayLike,
                     qd: npt.ArrayLike, tau: Optional[npt.ArrayLike], *, inertia: bool = False,
                     friction: bool = False,
                     gravity: npt.ArrayLike = dynamics.DEFAULT_GRAVITY,
                     armature: Optional[npt.ArrayLike] = None,
                     cutoff: float = DEFAULT_CUTOFF) -> PayloadEstimate:
    """Return the :class:`PayloadEstimate` of a load on ``frame`` from joint states.

    Args:
        model: the BARE model (without any payload): its inverse dynamics is subtracted.
        frame: the frame the load is fixed to; "" or None = ``model.tip_link``.
        t: (N,) increasing stamps [s] (irregular and with gaps is fine).
        q, qd, tau: (N, n) joint positions, velocities and measured efforts [rad, rad/s,
            N·m; m, m/s, N for prismatic joints], chain order.
        inertia: False: m and m·c only (4 parameters; still or slow motion suffices);
            True: all 10 (needs a motion that rotates the frame with some acceleration).
        friction: True: also F_v and F_c per chain joint (reported, not applied).
        gravity: (3,) [m/s²] in base_link axes; armature: (n,) or None, as
            :func:`~.dynamics.rnea` takes them (the bare model's inverse dynamics).
        cutoff: [Hz] the low-pass of q, q̇ and τ (see the module docstring).

    Raises:
        ValueError: the refusals of the module docstring, each with its reason.

    """
    name = frame or model.tip_link
    f = payload_frame(model, name)
    if f.body == 0:
        raise ValueError(f"frame: '{name}' is fixed to the base: a load there exerts no "
                         f"joint torques and cannot be identified")
    t, q, qd, tau = _samples(model, t, q, qd, tau)
    names = _names(model, inertia, friction)
    p = len(names)
    minimum = SAMPLES_PER_PARAMETER * p
    if len(t) < minimum:
        raise ValueError(f"too few samples: {len(t)} given, at least {minimum} needed for "
                         f"{p} parameters ({SAMPLES_PER_PARAMETER} per parameter)")
    rows = filtered_rows(t, q, qd, tau, cutoff)
    R = len(rows.q)
    if rows.duration < MIN_DURATION or rows.samples < minimum or R * model.n < minimum:
        raise ValueError(
            f"too few samples: {rows.samples} of {len(t)} samples in {rows.segments} usable "
            f"segment{'s' if rows.segments != 1 else ''} ({rows.duration:.3g} s without gaps, "
            f"each at least {5.0 / cutoff:.3g} s) give {R * model.n} equations after the "
            f"low-pass; at least {MIN_DURATION:g} s, {minimum} samples and {minimum} equations "
            f"({SAMPLES_PER_PARAMETER} per parameter) needed for {p} parameters")
    y = (rows.tau - dynamics.rnea(model, rows.q, rows.qd, rows.qdd, gravity,
                                  armature)).ravel()
    W = _equations(model, name, rows.q, rows.qd, rows.qdd, gravity, inertia, friction,
                   rows.coulomb)
    if friction:  # only the equations of joints that slide (see the module docstring)
        sliding = (np.abs(rows.coulomb) >= SLIDING).ravel()
        W, y = W[sliding], y[sliding]
        if len(y) < minimum:
            raise ValueError(
                f"too few samples: the joints slide (move one way at more than "
                f"{3 * FRICTION_VELOCITY:g} rad/s) in {len(y)} of the {R * model.n} equations "
                f"after the low-pass; at least {minimum} ({SAMPLES_PER_PARAMETER} per "
                f"parameter) needed to fit friction: move the joints")
    scales = _scales(model, inertia, friction)
    U, S, V = np.linalg.svd(W * scales, full_matrices=False)
    condition = S[0] / S[-1] if S[-1] > 0.0 else math.inf
    if not condition <= CONDITION_LIMIT:
        raise ValueError(_undetermined(model, name, names, V, S, scales, rows.q.mean(axis=0),
                                       gravity, inertia, friction))
    theta = scales * (V.T @ ((U.T @ y) / S))
    residual = y - W @ theta
    dof = max(len(y) - p, 1)
    variance = float(residual @ residual) / dof
    std = scales * np.sqrt(variance * ((V.T / S) ** 2).sum(axis=1))
    k = 10 if inertia else 4
    parameters, deviation = np.zeros(10), np.zeros(10)
    parameters[:k], deviation[:k] = theta[:k], std[:k]
    mass, h = float(parameters[0]), parameters[1:4]
    com = h / mass if mass != 0.0 else np.zeros(3)
    I_c = np.zeros((3, 3))
    if inertia:
        xx, xy, xz, yy, yz, zz = parameters[4:]
        I_o = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        I_c = I_o - mass * (float(com @ com) * np.eye(3) - np.outer(com, com))
    problem = physical_problem(mass, I_c if inertia else None)
    n = model.n
    viscous = theta[k:k + n] if friction else np.zeros(0)
    coulomb = theta[k + n:] if friction else np.zeros(0)
    fitted = "mass, centre of mass and inertia" if inertia else "mass and centre of mass"
    message = (f"fitted the {fitted} ({k} parameters)"
               + (f" and the friction of {n} joints ({2 * n})" if friction else "")
               + f" in '{name}' from {rows.samples} samples ({rows.segments} segment"
               f"{'s' if rows.segments != 1 else ''}, {rows.duration:.3g} s; {len(y)} "
               f"equations after a {rows.cutoff:.3g} Hz low-pass)")
    return PayloadEstimate(name, mass, com, I_c, parameters, deviation,
                           math.sqrt(float(residual @ residual) / len(y)), float(condition),
                           rows.samples, viscous, coulomb, not problem, problem, message)


# --- the node's buffer -----------------------------------------------------------------------


#: One sample's n values: a sequence (a message's field) or an array.
_Values = Union[Sequence[float], Array]


class SampleBuffer:
    """The most recent joint states (stamp, q, q̇, τ) for :func:`identify_payload`: a ring.

    Preallocated for ``seconds`` at up to :attr:`MAX_RATE` = 1 kHz: capacity =
    ceil(seconds × 1000) rows of 1 + 3n float64, i.e. 8 (1 + 3n) bytes a row (30 s of a
    7-joint arm: 30 000 rows, 5.28 MB; :attr:`nbytes`). At a higher rate it holds the most
    recent ``capacity`` samples (less than ``seconds``). :meth:`append` copies one sample
    into its row (no allocation). A stamp not after the last one: equal (a duplicate) is
    dropped; earlier (a bag replayed, a clock reset) clears the buffer, which restarts from
    that sample. ``seconds`` = 0 keeps nothing.
    """

    MAX_RATE = 1000.0  #: [Hz] the highest joint_states rate the capacity is made for

    def __init__(self, seconds: float, n: int) -> None:
        """Allocate the buffer for ``seconds`` [s] (>= 0) of ``n``-joint samples."""
        seconds = float(seconds)
        if not math.isfinite(seconds) or seconds < 0.0:
            raise ValueError(f"seconds: expected a finite value >= 0, got {seconds!r}")
        if int(n) != n or n < 1:
            raise ValueError(f"n: expected a number of joints >= 1, got {n!r}")
        self.seconds, self.n = seconds, int(n)
        self.capacity = int(math.ceil(seconds * self.MAX_RATE - 1e-9))
        # Not zeroed (a new buffer per payload change; 5 MB of zeros cost 0.2 ms): a row is
        # read only after append wrote it.
        self._t = np.empty(self.capacity)
        self._x = np.empty((self.capacity, 3 * self.n))
        self.clear()

    @property
    def nbytes(self) -> int:
        """The bytes of the buffer's arrays."""
        return self._t.nbytes + self._x.nbytes

    def __len__(self) -> int:
        """Return the number of samples held."""
        return self._count

    def clear(self) -> None:
        """Forget every sample (a new model or payload)."""
        self._count, self._next, self._last = 0, 0, -math.inf

    def append(self, stamp: float, q: _Values, qd: _Values, tau: _Values) -> None:
        """Add one sample: stamp [s], q, q̇, τ (n,) each, finite (the node has checked them)."""
        if len(q) != self.n or len(qd) != self.n or len(tau) != self.n:
            raise ValueError(f"q, qd, tau: expected {self.n} values each, got {len(q)}, "
                             f"{len(qd)}, {len(tau)}")
        if not stamp > self._last:  # also false for NaN
            if stamp == self._last or not math.isfinite(stamp):
                return
            self.clear()
        if self.capacity == 0:
            return
        i, n = self._next, self.n
        self._t[i] = stamp
        row = self._x[i]
        row[:n], row[n:2 * n], row[2 * n:] = q, qd, tau
        self._next = i + 1 if i + 1 < self.capacity else 0
        self._count = min(self._count + 1, self.capacity)
        self._last = stamp

    def window(self, seconds: float = 0.0) -> Tuple[Array, Array, Array, Array]:
        """Return copies (t (N,), q, qd, tau (N, n)) of the last ``seconds`` s, oldest first.

        ``seconds`` = 0: everything held; otherwise the samples stamped within ``seconds`` of
        the newest (t >= t_newest − seconds).
        """
        seconds = float(seconds)
        if not math.isfinite(seconds) or seconds < 0.0:
            raise ValueError(f"seconds: expected a finite value >= 0, got {seconds!r}")
        order = (np.arange(self._next - self._count, self._next)) % max(self.capacity, 1)
        t = self._t[order]
        if seconds > 0.0 and len(t):
            order = order[t >= t[-1] - seconds]
            t = self._t[order]
        x = self._x[order]
        n = self.n
        return t, x[:, :n].copy(), x[:, n:2 * n].copy(), x[:, 2 * n:].copy()
