"""Joint trajectories checked against the URDF limits: efforts, peak ratios, time scaling.

A trajectory is N points of a :class:`~.model.Model`'s chain: times t (N,) [s] strictly
increasing, positions q (N, n) [rad or m] in chain order (``model.joint_names``) and, given or
computed from the positions (:func:`derivatives`), velocities q̇ and accelerations q̈ (N, n).

Efforts (:func:`trajectory_efforts`) are inverse dynamics point by point, exactly as
:func:`.dynamics.rnea` answers one state:

    τ = (D(q) + I_a) q̈ + h(q, q̇) + g(q) + Jᵀ F

with I_a the actuator inertia (armature), F the constant wrench the tip APPLIES TO THE
ENVIRONMENT (see :func:`.dynamics.external_term`) and a payload, if any, already in the
model's body inertias (:meth:`.model.Model.replace_inertia`). The *static* part
b = g(q) + Jᵀ F is what remains when the trajectory is played infinitely slowly.

Time scaling (:func:`time_scale`): played k times slower (t -> k·t) the same path has
q̇ -> q̇/k and q̈ -> q̈/k²; h is quadratic in q̇ (h(q, q̇/k) = h(q, q̇)/k²), so

    τ(k) = (τ - b)/k² + b.

Limits (:func:`joint_limits`) come from the URDF ``<limit lower upper velocity effort>`` of
each joint variable. The Model keeps limits for its n joint variables only (a mimic joint is
not a variable: it is limited through its master, its own ``<limit>`` is not kept). A
continuous joint has no position limit; a velocity or effort limit that is absent or 0 means
none, and so does a position range that is absent or lower = upper = 0. A limit is met
within the relative tolerance :data:`LIMIT_TOLERANCE` = 1e-9 (:func:`check_limits`).

Example::

    >>> import numpy as np
    >>> from manip_dynamics.model import Model
    >>> from manip_dynamics import trajectory
    >>> model = Model.from_urdf(open("config/two_link_planar.urdf").read())
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> q = np.stack([np.sin(t), np.cos(t)], axis=1)
    >>> result = trajectory.check_trajectory(model, t, q)
    >>> result.effort.shape
    (11, 2)
"""

import math
from collections.abc import Sequence
from typing import NamedTuple, Union, cast

import numpy as np

from . import dynamics, kernels
from .array_types import ArrayLike, FloatArray
from .checks import as_float_array, for_kernel, require_finite
from .limits import JointLimits, joint_limits, joint_units
from .model import Model
from .retiming import Retimed, retime

#: A trajectory field as :func:`trajectory_arrays` takes it: one (N, m) array, or N rows.
Rows = Union[FloatArray, Sequence[Sequence[float]]]
#: The loads of a replay: (gravity, armature, wrench, wrench_frame, wrench_axes).
Loads = tuple[ArrayLike, Union[ArrayLike, None], Union[ArrayLike, None], Union[str, None],
              Union[str, None]]

__all__ = [
    "JointLimits", "joint_limits", "derivatives", "TrajectoryEfforts", "trajectory_efforts",
    "LimitCheck", "check_limits", "time_scale", "TrajectoryCheck", "check_trajectory",
    "trajectory_arrays", "Retimed", "retime",
]


# --- limits: manip_dynamics.limits (joint_limits, JointLimits re-exported here) --------------


# --- derivatives from positions --------------------------------------------------------------


def _weights(nodes: FloatArray, x0: FloatArray, order: int) -> FloatArray:
    """Return Lagrange differentiation weights (P, m) for nodes (P, m) at x0 (P,).

    Σ_j w_j q(nodes_j) is the ``order``-th derivative at x0 of the polynomial of degree
    m - 1 through the m points, so it is exact for such polynomials. With
    d_k = x0 - nodes_k, the basis polynomial ℓ_j(x) = Π_(k≠j) (x - nodes_k) /
    Π_(k≠j) (nodes_j - nodes_k) has r-th derivative at x0 equal to
    r! e_(m-1-r)(d_k, k ≠ j) / Π_(k≠j) (nodes_j - nodes_k), e_p the elementary symmetric
    polynomials (e_1 = Σ d_k, e_2 = Σ_(k<l) d_k d_l, …).
    """
    P, m = nodes.shape
    d = x0[:, None] - nodes
    weights = np.empty((P, m))
    for j in range(m):
        others = [k for k in range(m) if k != j]
        e = [np.ones(P)] + [np.zeros(P)] * (m - 1)  # e_0 … e_(m-1) of the d_k, k ≠ j
        for k in others:
            e = [e[0]] + [e[p] + d[:, k] * e[p - 1] for p in range(1, m)]
        denominator = np.prod([nodes[:, j] - nodes[:, k] for k in others], axis=0)
        weights[:, j] = math.factorial(order) * e[m - 1 - order] / denominator
    return weights


def derivatives(t: ArrayLike, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Return (q̇, q̈) (N, n) of positions q (N, n) sampled at times t (N,), N >= 3.

    Finite differences on the (possibly non-uniform) times: at t_i, the derivative of the
    polynomial of degree m - 1 through m neighbouring points t_k (:func:`_weights`), exact
    for polynomials of that degree. Stencils:

    * velocities: interior 3 points t_(i-1), t_i, t_(i+1), with h1 = t_i - t_(i-1),
      h2 = t_(i+1) - t_i: q̇_i = [-h2² q_(i-1) + (h2² - h1²) q_i + h1² q_(i+1)] /
      (h1 h2 (h1 + h2)); first and last point: the 4 nearest points (one-sided; exact
      for cubics, one order above the interior);
    * accelerations: 4 points, exact for cubics: t_(i-1) … t_(i+2) in the interior
      (t_(i-2) … t_(i+1) at the last interior point), the 4 nearest at the first and last
      point. The 3-point central formula would be only first order where neighbouring steps
      differ; on uniform steps the 4-point weights reduce to it (the fourth weight is 0).

    Every formula is at least second order, the ends included. With N = 3 the 3 points are
    all there is (q̇ at the ends then second order, q̈ first order).

    Accuracy (q smooth on the stencil's span; ω(x) = Π_k (x - t_k) over the stencil's m
    points, max over that span). The interpolation error is q[t_1 … t_m, x] ω(x), and
    q[t_1 … t_m, x] = q⁽ᵐ⁾(ξ)/m!, so at a sample point (ω(t_i) = 0):

        |q̇ error| <= |ω'(t_i)| / m! · max |q⁽ᵐ⁾|
        |q̈ error| <= |ω''(t_i)| / m! · max |q⁽ᵐ⁾| + 2 |ω'(t_i)| / (m+1)! · max |q⁽ᵐ⁺¹⁾|

    On uniform steps h (ω'(t_i) = -h² for the 3 interior points; ω'(t_i) = 2h³,
    ω''(t_i) = -2h² for the 4 interior ones; ω'(t_0) = -6h³, ω''(t_0) = 22h² for the 4
    nearest to the first point):

    ===============================  =====  =========================================
    formula                          order  error bound
    ===============================  =====  =========================================
    q̇ interior (3 points)            2      h²/6 max|q⁽³⁾|
    q̇ first and last (4 points)      3      h³/4 max|q⁽⁴⁾|
    q̈ interior (4 points)            2      h²/12 max|q⁽⁴⁾| + h³/30 max|q⁽⁵⁾|
    q̈ first and last (4 points)      2      11h²/12 max|q⁽⁴⁾| + h³/10 max|q⁽⁵⁾|
    ===============================  =====  =========================================

    On non-uniform steps the orders are the same, h the largest step of the stencil.
    Rounding adds about 1e-16 max|q| Σ|w| (Σ|w| = 20/3h for q̇, 12/h² for q̈ at the ends).

    Why q̈ at the ends is not made third order with a fifth point: a trajectory made of
    cubic pieces (a cubic spline in time, e.g. toppra's default; ruckig's jerk-limited
    phases) is differentiated exactly by a 4-point stencil that lies in one piece, and the
    first piece is often a few steps long; a wider stencil reaches across the next knot.
    Two Panda toppra moves sampled at 10 ms (tests/test_trajectory.py) give q̈ at point 0
    within 2.1 % and 1e-12 of their own from 4 points, 20 % and 0.2 % from 5. Where q̈
    itself jumps between samples (toppra's constant-acceleration parametrization,
    bang-bang profiles), a stencil across the jump sees it, at the ends as inside, and the
    error is a fraction of the jump whatever the order: give
    velocities and accelerations then.

    Raises:
        ValueError: fewer than 3 points, times not strictly increasing, bad shapes.

    """
    t, q = _times(t), as_float_array(q, "q")
    if q.ndim != 2 or q.shape[0] != t.shape[0]:
        raise ValueError(f"q: expected shape ({t.shape[0]}, n) (one row per time), "
                         f"got shape {q.shape}")
    N = t.shape[0]
    if N < 3:
        raise ValueError(f"t: computing velocities and accelerations from positions needs at "
                         f"least 3 points, got {N}; give velocities and accelerations")
    h1, h2 = (t[1:-1] - t[:-2])[:, None], (t[2:] - t[1:-1])[:, None]
    qd = np.empty_like(q)
    qd[1:-1] = (h1 * h1 * q[2:] - h2 * h2 * q[:-2] + (h2 * h2 - h1 * h1) * q[1:-1]) / (
        h1 * h2 * (h1 + h2))
    points = np.arange(N)
    first = np.clip(points - 1, 0, max(N - 4, 0))  # stencil first..first+3 holds the point
    stencil = first[:, None] + np.arange(min(N, 4))
    qdd = np.einsum("pm,pmj->pj", _weights(t[stencil], t, 2), q[stencil])
    for out, order, m in ((qd, 1, min(N, 4)), (qdd, 2, min(N, 4))):
        ends = np.array([np.arange(m), N - 1 - np.arange(m)])  # the m nearest to each end
        out[[0, N - 1]] = np.einsum("pm,pmj->pj", _weights(t[ends], t[[0, N - 1]], order),
                                    q[ends])
    return qd, qdd


def _times(t: ArrayLike) -> FloatArray:
    t = as_float_array(t, "t")
    if t.ndim != 1 or t.shape[0] == 0:
        raise ValueError(f"t: expected shape (N,) with N >= 1 times [s], got shape {t.shape}")
    require_finite(t, "t")
    steps = np.diff(t)
    if steps.size and not (steps > 0.0).all():
        i = int(np.argmax(~(steps > 0.0))) + 1
        raise ValueError(f"t[{i}]: expected times strictly increasing, got {t[i]!r} s after "
                         f"{t[i - 1]!r} s")
    return t


def _joint_array(model: Model, value: ArrayLike, name: str, N: int) -> FloatArray:
    array = as_float_array(value, name)
    if array.shape != (N, model.n):
        raise ValueError(f"{name}: expected shape ({N}, {model.n}) (points x joints, chain "
                         f"order), got shape {array.shape}")
    if not np.isfinite(array).all():
        i, j = (int(k) for k in np.argwhere(~np.isfinite(array))[0])
        raise ValueError(f"{name}[{i}, {j}] (point {i}, joint {model.joint_names[j]!r}): "
                         f"expected a finite value, got {float(array[i, j])!r}")
    return array


# --- efforts ---------------------------------------------------------------------------------


class TrajectoryEfforts(NamedTuple):
    """Result of :func:`trajectory_efforts`, every array (N, n) in chain order."""

    qd: FloatArray      #: velocities used (given or computed) [rad/s or m/s]
    qdd: FloatArray     #: accelerations used [rad/s² or m/s²]
    effort: FloatArray  #: τ = (D + I_a) q̈ + h + g + Jᵀ F [N·m or N]
    static: FloatArray  #: b = g(q) + Jᵀ F, the part that does not scale with time


def trajectory_efforts(model: Model, t: ArrayLike, q: ArrayLike, qd: ArrayLike | None = None,
                       qdd: ArrayLike | None = None,
                       gravity: ArrayLike = dynamics.DEFAULT_GRAVITY,
                       armature: ArrayLike | None = None, wrench: ArrayLike | None = None,
                       wrench_frame: str | None = None,
                       wrench_axes: str | None = None) -> TrajectoryEfforts:
    """Return the :class:`TrajectoryEfforts` of a trajectory, one inverse dynamics per point.

    Args:
        model: the chain (a payload model if a payload is set).
        t: (N,) times [s], strictly increasing.
        q: (N, n) positions, chain order.
        qd, qdd: (N, n) velocities and accelerations; either None: computed from q and t
            by :func:`derivatives` (then N >= 3).
        gravity: (3,) [m/s²] in base axes; armature: (n,) actuator inertia or None.
        wrench: (6,) constant [f; m] that ``wrench_frame`` (None = tip_link) applies to the
            environment, in ``wrench_axes`` axes (None = base_link, or the tip frame for
            tool axes); None = no wrench. See :func:`.dynamics.external_term`.

    τ is :func:`.dynamics.rnea` without the wrench, plus Jᵀ F; b = g(q) + Jᵀ F with
    :func:`.dynamics.gravity_term` and :func:`.dynamics.external_term` (all batched).

    Raises:
        ValueError: bad shapes, non-finite values, times not increasing; the message names
            the argument and, for arrays, the point and joint.

    """
    t = _times(t)
    N = t.shape[0]
    q = _joint_array(model, q, "q", N)
    if qd is None or qdd is None:
        computed = derivatives(t, q)
    qd = computed[0] if qd is None else _joint_array(model, qd, "qd", N)
    qdd = computed[1] if qdd is None else _joint_array(model, qdd, "qdd", N)
    tau = dynamics.rnea(model, q, qd, qdd, gravity, armature)
    static = dynamics.gravity_term(model, q, gravity)
    if wrench is not None:
        external = dynamics.external_term(model, q, wrench, wrench_frame, wrench_axes)
        tau, static = tau + external, static + external
    return TrajectoryEfforts(qd, qdd, tau, static)


# --- limits along a trajectory ---------------------------------------------------------------


class LimitCheck(NamedTuple):
    """Result of :func:`check_limits`."""

    peak_effort_ratio: FloatArray    #: (n,) max over points of |τ| / effort limit, 0 if none
    peak_velocity_ratio: FloatArray  #: (n,) max over points of |q̇| / velocity limit, 0 if none
    within_limits: bool              #: every point within position, velocity, effort limits
    first_violation: int             #: index of the first point outside a limit, -1 if none
    violation: str                   #: what is violated at that point; "" if none


#: Relative tolerance of every limit check: |q̇| <= V (1 + ε), |τ| <= L (1 + ε) and
#: lower - ε max(1, |lower|) <= q <= upper + ε max(1, |upper|) are within. ε = 1e-9 is far
#: above float rounding (1e-16 relative; a replay at the time scale meets its binding limit
#: to about 1e-15) and far below anything a joint notices.
LIMIT_TOLERANCE = 1e-9

#: Smallest relative headroom, 1e-6, of a positions-only replay at the reported time scale
#: (see :func:`check_trajectory`): its limit ratios are at most 1 - μ with μ the larger of
#: this and 10 times the largest change that whole-nanosecond times make to a ratio.
REPLAY_MARGIN = 1e-6


def check_limits(model: Model, q: FloatArray, qd: FloatArray, tau: FloatArray,
                 t: FloatArray | None = None, limits: JointLimits | None = None,
                 tolerance: float = LIMIT_TOLERANCE) -> LimitCheck:
    """Return the :class:`LimitCheck` of positions, velocities and efforts (N, n).

    A point is within limits when lower <= q <= upper, |q̇| <= velocity limit and
    |τ| <= effort limit for every joint, each to the relative ``tolerance`` ε
    (:data:`LIMIT_TOLERANCE`, 1e-9: |τ| <= L (1 + ε), q >= lower - ε max(1, |lower|), …),
    so that a limit met to rounding is met. ``violation`` lists every limit exceeded at the
    first violating point, e.g. "joint 'joint2' effort 131.2 N·m exceeds its limit 100 N·m
    by 31.2 % at point 17 (t = 0.42 s)"; position limits say by how much in rad or m.
    ``t`` (N,) [s], if given, adds the time; ``limits`` defaults to :func:`joint_limits`.
    The arrays are taken as checked (see :func:`check_trajectory`). Ratios and the first
    point outside: :func:`.kernels.limits.limit_ratios_batch`.
    """
    limits = joint_limits(model) if limits is None else limits
    q, qd, tau = for_kernel(q), for_kernel(qd), for_kernel(tau)
    shape = q.shape
    effort_ratio, velocity_ratio = np.empty(shape), np.empty(shape)
    peak_effort, peak_velocity = np.empty(model.n), np.empty(model.n)
    i = kernels.limit_ratios_batch(q, qd, tau, *(for_kernel(limit) for limit in limits),
                                   float(tolerance), velocity_ratio, effort_ratio,
                                   peak_velocity, peak_effort)
    if i < 0:
        return LimitCheck(peak_effort, peak_velocity, True, -1, "")
    when = f"point {i}" + ("" if t is None else f" (t = {float(t[i]):.6g} s)")
    parts = []
    for j, name in enumerate(model.joint_names):
        pos, vel, eff = joint_units(model, j)
        lower, upper = limits.lower[j], limits.upper[j]
        below = q[i, j] < lower - tolerance * max(1.0, abs(lower))
        above = q[i, j] > upper + tolerance * max(1.0, abs(upper))
        if below or above:
            if below:
                side, bound, verb = "lower", lower, "is below"
            else:
                side, bound, verb = "upper", upper, "exceeds"
            parts.append(f"joint {name!r} position {q[i, j]:.6g} {pos} {verb} its {side} limit "
                         f"{bound:.6g} {pos} by {abs(q[i, j] - bound):.3g} {pos} at {when}")
        for what, value, ratio, limit, unit in (
                ("velocity", qd[i, j], velocity_ratio[i, j], limits.velocity[j], vel),
                ("effort", tau[i, j], effort_ratio[i, j], limits.effort[j], eff)):
            if ratio > 1.0 + tolerance:
                parts.append(f"joint {name!r} {what} {value:.6g} {unit} exceeds its limit "
                             f"{limit:.6g} {unit} by {100.0 * (ratio - 1.0):.3g} % at {when}")
    return LimitCheck(peak_effort, peak_velocity, False, i, "; ".join(parts))


def time_scale(model: Model, q: FloatArray, qd: FloatArray, tau: FloatArray,
               static: FloatArray, limits: JointLimits | None = None,
               tolerance: float = LIMIT_TOLERANCE) -> float:
    """Return the smallest k >= 1 such that the path played k times slower is within limits.

    Exact, not searched (:func:`.kernels.limits.time_scale_batch`): with t -> k·t and
    s = 1/k² ∈ (0, 1], velocities scale as q̇·sqrt(s) and efforts as τ(s) = a·s + b, with
    a = τ - b the dynamic part and b = ``static`` = g(q) + Jᵀ F (see the module docstring).
    Every point and joint gives one constraint on s:

    * velocity, limit V: |q̇| sqrt(s) <= V, i.e. s <= (V / |q̇|)² (none if q̇ = 0);
    * effort, limit L: -L <= a s + b <= L. Dividing by a ≠ 0 (which flips both
      inequalities for a < 0), with β = sign(a)·b this is
      (-L - β)/|a| <= s <= (L - β)/|a|: an interval. For a = 0 it holds for
      every s when |b| <= L and for none otherwise. Where |b| <= L the interval contains
      s = 0; where |b| > L it lies away from 0 and may still meet (0, 1] (the motion
      cancels part of the static load).

    The intervals intersect in [s_lo, s_hi] (with s_lo >= 0, s_hi <= 1); the largest
    admissible s is s_hi, so k = 1/sqrt(s_hi) (the fastest admissible replay), provided
    s_hi >= s_lo and s_hi > 0. Otherwise no k helps and the result is inf: an effort that
    b alone pushes past a limit with nothing to cancel it (e.g. a tip wrench the arm cannot
    hold), or a position outside its limits (time scaling does not move the path).
    1.0 if the trajectory is already within the limits to the relative ``tolerance``
    (:data:`LIMIT_TOLERANCE`, as :func:`check_limits` judges). Limits are judged at the
    given points only.

    k is computed on the exact limits: replayed at k with the derivatives scaled
    (q̇/k, q̈/k²), the binding limit is met to rounding (about 1e-15 relative), well inside
    the tolerance, so :func:`check_limits` finds the replay within. A replay from
    positions alone recomputes the derivatives from the new times; :func:`check_trajectory`
    makes its time scale hold for that too.

    Args:
        model: the chain.
        q, qd, tau, static: (N, n) positions, velocities, efforts τ and static part b.
        limits: :class:`JointLimits`; default :func:`joint_limits`.
        tolerance: relative tolerance ε >= 0 of "already within".

    Returns:
        float k in [1, inf].

    """
    limits = joint_limits(model) if limits is None else limits
    return float(kernels.time_scale_batch(
        for_kernel(q), for_kernel(qd), for_kernel(tau), for_kernel(static),
        *(for_kernel(limit) for limit in limits), float(tolerance)))


def nanosecond_times(t: ArrayLike) -> FloatArray:
    """Return times t (N,) [s] as a builtin_interfaces/Duration carries them, in seconds.

    Rounded to whole nanoseconds (as the client writes time_from_start), then read back as
    sec + 1e-9 nanosec (as :func:`manip_dynamics.msg_adapters.trajectory.trajectory_fields`
    reads it). Times >= 0.
    """
    nanoseconds = np.round(np.asarray(t, dtype=np.float64) * 1e9)
    sec = np.floor(nanoseconds / 1e9)
    result: FloatArray = sec + 1e-9 * (nanoseconds - 1e9 * sec)
    return result


# --- all of it -------------------------------------------------------------------------------


class TrajectoryCheck(NamedTuple):
    """Result of :func:`check_trajectory`: arrays (N, n) in chain order, ratios (n,)."""

    t: FloatArray                    #: (N,) times [s]
    q: FloatArray                    #: positions
    qd: FloatArray                   #: velocities (given or computed)
    qdd: FloatArray                  #: accelerations (given or computed)
    effort: FloatArray               #: τ per point, see :func:`trajectory_efforts`
    static: FloatArray               #: b = g(q) + Jᵀ F per point
    peak_effort_ratio: FloatArray    #: (n,) see :class:`LimitCheck`
    peak_velocity_ratio: FloatArray  #: (n,)
    within_limits: bool
    first_violation: int             #: -1 if none
    violation: str                   #: "" if none
    time_scale: float                #: 1 within, inf if no k helps; see check_trajectory


def check_trajectory(model: Model, t: ArrayLike, q: ArrayLike, qd: ArrayLike | None = None,
                     qdd: ArrayLike | None = None,
                     gravity: ArrayLike = dynamics.DEFAULT_GRAVITY,
                     armature: ArrayLike | None = None, wrench: ArrayLike | None = None,
                     wrench_frame: str | None = None,
                     wrench_axes: str | None = None) -> TrajectoryCheck:
    """Return the :class:`TrajectoryCheck` of a trajectory: efforts, limits and time scale.

    :func:`trajectory_efforts` (arguments as there), then :func:`check_limits` and
    :func:`time_scale` against :func:`joint_limits`. What the CheckTrajectory service
    answers (after :func:`trajectory_arrays` has put the message's points in chain order).

    The time scale k holds for the replay as a user sends it: times k·t (rounded to whole
    nanoseconds by the message), the derivatives that were given scaled (q̇/k, q̈/k²), the
    others computed again from the positions at the new times. With both derivatives given
    the replay is an exact scaling and :func:`time_scale` is returned as it is. From
    positions, the recomputed derivatives scale as 1/k and 1/k² only up to the nanosecond
    rounding of the times (a time off by δ changes q̈ by about δ Σ|w| |q̇|, Σ|w| ~ 12/h²:
    1e-9 s·12/(0.01 s)² ≈ 1e-4 |q̇| at 10 ms steps), which may push the binding limit over
    by 1e-8 to 1e-6 relative. There k is iterated and verified (:func:`_replay_time_scale`):
    the replay at the reported k, times rounded to nanoseconds and derivatives from
    positions, has every velocity and effort ratio at most 1 - μ, with μ the larger of
    :data:`REPLAY_MARGIN` and 10 times the change the rounding makes to a ratio (measured
    at the exact k): headroom for a user whose times round differently.
    """
    efforts = trajectory_efforts(model, t, q, qd, qdd, gravity, armature, wrench,
                                 wrench_frame, wrench_axes)
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    limits = joint_limits(model)
    check = check_limits(model, q, efforts.qd, efforts.effort, t, limits)
    k = time_scale(model, q, efforts.qd, efforts.effort, efforts.static, limits)
    if 1.0 < k < math.inf and (qd is None or qdd is None):
        given = (None if qd is None else efforts.qd, None if qdd is None else efforts.qdd)
        loads = (gravity, armature, wrench, wrench_frame, wrench_axes)
        k = _replay_time_scale(model, t, q, given, efforts, k, limits, loads)
    return TrajectoryCheck(t, q, efforts.qd, efforts.qdd, efforts.effort, efforts.static,
                           check.peak_effort_ratio, check.peak_velocity_ratio,
                           check.within_limits, check.first_violation, check.violation, k)


def _replay(model: Model, t: FloatArray, q: FloatArray,
            given: tuple[FloatArray | None, FloatArray | None], k: float,
            loads: Loads) -> TrajectoryEfforts:
    """Return the :class:`TrajectoryEfforts` of the path replayed k times slower, as sent.

    Times k·t rounded as :func:`nanosecond_times`; ``given`` (qd, qdd), each None (computed
    from the positions at the new times) or scaled by 1/k, 1/k².
    """
    qd, qdd = given
    return trajectory_efforts(model, nanosecond_times(k * t), q,
                              None if qd is None else qd / k,
                              None if qdd is None else qdd / (k * k), *loads)


def _scaled(efforts: TrajectoryEfforts, k: float) -> TrajectoryEfforts:
    """Return the efforts of the path played exactly k times slower (times k·t, not rounded).

    q̇/k, q̈/k², τ(k) = (τ - b)/k² + b: what positions-only derivatives at k·t give too (the
    finite-difference weights scale exactly), without computing them again.
    """
    qd, qdd, tau, static = efforts
    return TrajectoryEfforts(qd / k, qdd / (k * k), (tau - static) / (k * k) + static, static)


def _ratio_change(a: TrajectoryEfforts, b: TrajectoryEfforts, limits: JointLimits) -> float:
    """Return the largest change of a velocity or effort ratio between two replays."""
    velocity = np.abs(a.qd - b.qd) / limits.velocity  # 0 where no limit (inf)
    effort = np.abs(a.effort - b.effort) / limits.effort
    return float(max(velocity.max(initial=0.0), effort.max(initial=0.0)))


def _shrunk(limits: JointLimits, factor: float) -> JointLimits:
    """Return ``limits`` with the velocity and effort limits multiplied by ``factor``."""
    return limits._replace(velocity=limits.velocity * factor, effort=limits.effort * factor)


def _replay_time_scale(model: Model, t: FloatArray, q: FloatArray,
                       given: tuple[FloatArray | None, FloatArray | None],
                       efforts: TrajectoryEfforts, k: float, limits: JointLimits,
                       loads: Loads) -> float:
    """Return a time scale >= k whose replay from positions, ns times, is within 1 - μ.

    Iterate and verify, from the exact time scale k of ``efforts`` (the checked
    trajectory's). μ = max(REPLAY_MARGIN, 10 e), e the largest change whole-nanosecond
    times make to a ratio: measured between the replay as sent (:func:`_replay`, ns times,
    derivatives from positions) and the exact one (:func:`_scaled`) at the same k. First
    k grows to where the exact replay's binding ratio is 1 - 2 REPLAY_MARGIN (no replay
    needed); then, at each k: the replay as sent is accepted if every ratio is at most
    1 - μ, else k grows by that replay's exact time scale against the limits times
    (1 - 2μ). Each step puts the binding ratio near 1 - 2μ with an error about
    e <= μ/10, so the first or second replay is accepted as a rule (in the tests always);
    after 8 the last k is returned unverified. Positions are judged with
    :data:`LIMIT_TOLERANCE`, as the check judged them.
    """
    exact = _scaled(efforts, k)
    aim = _shrunk(limits, 1.0 - 2.0 * REPLAY_MARGIN)
    k *= time_scale(model, q, exact.qd, exact.effort, exact.static, aim)
    for _ in range(8):
        sent = _replay(model, t, q, given, k, loads)
        margin = max(REPLAY_MARGIN, 10.0 * _ratio_change(sent, _scaled(efforts, k), limits))
        accept, aim = _shrunk(limits, 1.0 - margin), _shrunk(limits, 1.0 - 2.0 * margin)
        if time_scale(model, q, sent.qd, sent.effort, sent.static, accept) == 1.0:
            return k
        step = time_scale(model, q, sent.qd, sent.effort, sent.static, aim)
        if not math.isfinite(step):
            return math.inf
        k *= step
    return k


def trajectory_arrays(model: Model, joint_names: Sequence[str],
                      times: Sequence[float] | FloatArray,
                      positions: Rows, velocities: Rows, accelerations: Rows,
                      what: str = "trajectory") -> tuple[FloatArray, FloatArray,
                                                         FloatArray | None, FloatArray | None]:
    """Return (t, q, qd, qdd) in chain order from a trajectory's points, checked.

    The plain-Python shape of a trajectory_msgs/JointTrajectory (the message adapter makes
    it): ``joint_names`` chain joints in any order (empty = chain order); per point i
    ``times[i]`` [s] (time_from_start), ``positions[i]``, ``velocities[i]`` and
    ``accelerations[i]`` (sequences, one value per name; an empty sequence means not given
    in that point). Velocities and accelerations must each be given in every point or in
    none; qd and qdd are None where not given. A field may also be one (N, len(names))
    array, every point given, or (N, 0), given in none (the message adapter's fast path: no
    loop over the points).

    Returns:
        t (N,), q (N, n) and qd, qdd (N, n) or None, columns in ``model.joint_names`` order.

    Raises:
        ValueError: no points, times not strictly increasing, wrong lengths, non-finite
            values, unknown, missing or repeated joint names, velocities or accelerations in
            some points only; the message names the field, the point index and the joint,
            e.g. "trajectory.points[3].velocities[1] (joint 'joint2'): expected a finite
            value, got nan".

    """
    names = list(joint_names)
    order = model.joint_order(names, f"{what}.joint_names")
    listed = names if names else list(model.joint_names)
    N = len(positions)
    if N == 0:
        raise ValueError(f"{what}.points: expected at least one point, got none")
    for field, values in (("time_from_start", times), ("velocities", velocities),
                          ("accelerations", accelerations)):
        if len(values) != N:
            raise ValueError(f"{what}.points: expected {N} {field} (one per point), got "
                             f"{len(values)}")
    t = np.array(times, dtype=float).reshape(N)  # checked at once, the first fault named
    if not np.isfinite(t).all():
        i = int(np.argmax(~np.isfinite(t)))
        raise ValueError(f"{what}.points[{i}].time_from_start: expected a finite time, "
                         f"got {float(t[i])!r}")
    if N > 1 and not (np.diff(t) > 0.0).all():
        i = int(np.argmax(~(np.diff(t) > 0.0))) + 1
        raise ValueError(f"{what}.points[{i}].time_from_start: expected times strictly "
                         f"increasing, got {float(t[i])!r} s after {float(t[i - 1])!r} s at "
                         f"point {i - 1}")
    arrays: dict[str, FloatArray | None] = {}
    for field, rows in (("positions", positions), ("velocities", velocities),
                        ("accelerations", accelerations)):
        if isinstance(rows, np.ndarray) and rows.ndim == 2 and rows.shape[1] == 0:
            if field == "positions":
                raise ValueError(f"{what}.points[0].positions: expected {len(listed)} values "
                                 f"(one per joint_names entry), got none")
            arrays[field] = None  # given in no point
            continue
        if isinstance(rows, np.ndarray) and rows.ndim == 2 and rows.shape[1] == len(listed):
            array = np.asarray(rows, dtype=float)  # every point given, all of one length
        else:
            read = _rows(rows, N, listed, field, what)
            if read is None:
                arrays[field] = None
                continue
            array = read
        if not np.isfinite(array).all():
            i, j = (int(k) for k in np.argwhere(~np.isfinite(array))[0])
            raise ValueError(f"{what}.points[{i}].{field}[{j}] (joint {listed[j]!r}): "
                             f"expected a finite value, got {float(array[i, j])!r}")
        arrays[field] = array[:, order]
    positions_ = cast(FloatArray, arrays["positions"])  # never None: refused above
    return t, positions_, arrays["velocities"], arrays["accelerations"]


def _rows(rows: Rows, N: int, listed: list[str], field: str, what: str) -> FloatArray | None:
    """Return one field's rows as an (N, len(listed)) array, None if given in no point."""
    given = [len(row) > 0 for row in rows]
    if field == "positions" and not all(given):
        i = given.index(False)
        raise ValueError(f"{what}.points[{i}].positions: expected {len(listed)} values "
                         f"(one per joint_names entry), got none")
    if not any(given):
        return None
    if not all(given):
        i = given.index(False)
        raise ValueError(f"{what}.points[{i}].{field}: expected {field} in every point or "
                         f"in none, got them in point {given.index(True)} but not in point "
                         f"{given.index(False)}")
    array = np.empty((N, len(listed)))
    for i, row in enumerate(rows):
        if len(row) != len(listed):
            raise ValueError(f"{what}.points[{i}].{field}: expected {len(listed)} values "
                             f"(one per joint_names entry), got {len(row)}")
        array[i] = as_float_array(row, f"{what}.points[{i}].{field}")
    return array
