"""Time-optimal retiming of a path through waypoints under velocity, acceleration, effort limits.

The path is the cubic spline q(s) with not-a-knot ends (scipy.interpolate.CubicSpline's
default) through the waypoints q_k at path parameters s_k: their times where those are
strictly increasing, else the cumulative joint-space distance s_k = Σ ||q_k - q_(k-1)||
(two waypoints: the straight line). It is played as fast as the limits allow, starting and
ending at rest: :func:`retime`.

Along the path, with q' = dq/ds and q'' = d²q/ds², a timing s(t) gives

    q̇ = q' ṡ,   q̈ = q' s̈ + q'' ṡ²,
    τ = (D + I_a) q̈ + h(q, q̇) + g + Jᵀ F = a(s) s̈ + b(s) ṡ² + c(s),

    a = (D + I_a) q'                = rnea(q, 0,  q',  gravity 0, armature),
    b = (D + I_a) q'' + h(q, q')     = rnea(q, q', q'', gravity 0, armature),
    c = g(q) + Jᵀ F                  = rnea(q, 0,  0,   gravity,   armature) + Jᵀ F,

since h is quadratic in the velocity (h(q, q' ṡ) = h(q, q') ṡ²). With x = ṡ² and u = s̈
every limit is linear in (u, x) at a given s:

* velocity |q̇_j| <= V_j:        x q'_j² <= V_j²;
* acceleration |q̈_j| <= A_j:    -A_j <= q'_j u + q''_j x <= A_j;
* effort |τ_j| <= L_j:           -L_j - c_j <= a_j u + b_j x <= L_j - c_j,

with V, A, L the URDF velocity limits, the given acceleration limits and the URDF effort
limits times their scalings (a limit that does not exist is not a row).

Algorithm (the formulas of each pass in :mod:`.kernels.retiming`):

1. A grid s_0 < ... < s_M: ``grid_points`` uniform steps, plus the waypoints' parameters
   (a uniform point closer than a quarter step to a waypoint is dropped). a, b, c at every
   grid point by the batched inverse dynamics.
2. Held at rest (ṡ = 0, s̈ = 0) the joints carry the static effort c alone; where
   |c_j| > L_j at a grid point the set of resting states there is empty and the path is
   refused (no timing helps: gravity alone or a wrench the arm cannot hold), naming the
   waypoint (or the waypoints around the point) and the joint. (Strictly, a point passed
   at speed could have the motion cancel part of c; such a path is refused all the same:
   it cannot be stopped on, and the rare case is not worth a path that fails on a stop.)
3. Reachability analysis on the grid, u constant per segment and every row enforced at both
   ends of each segment: the backward pass (controllable sets) and the greedy forward pass,
   time-optimal on that grid.
4. The timing is exact between grid points: on segment i, s̈ = u_i, so ṡ is linear and s
   quadratic in t; the segment lasts 2 Δ_i / (ṡ_i + ṡ_(i+1)). The output points
   t = 0, T_s, 2 T_s, ..., and the duration T itself, are evaluated there: s, ṡ, s̈ exactly
   on that timing, q = q(s) on the spline, q̇, q̈ as above, τ by :func:`.trajectory
   .trajectory_efforts` (what :func:`.trajectory.check_trajectory` recomputes).
5. Verify and refine: between grid points the rows vary with s (a(s), b(s), c(s), q'(s)
   are not linear), so an output point inside a segment can exceed a limit that holds at
   both ends (second order in the step: a few 1e-4 of a limit on 1000 steps). Every limit
   is checked at every output point; for each one exceeded, that row's bound is tightened at
   the two grid points around it by 1.5 times the excess, and steps 3-5 run again, until no
   output point exceeds a limit (:attr:`Retimed.iterations` counts the passes). The
   tightening is local and of the size of the excess, so the duration grows by far less
   than 0.1 % (measured: at most 0.0006 % on the Panda, UR5 and PUMA test paths at 10 and
   1 ms, in 2 or 3 passes). The bounds carry a margin of 1e-9 (relative) against rounding.

The result thus holds every limit at every output point by construction of the final check:
each ratio |q̇|/V, |q̈|/A, |τ|/L <= 1, τ the very efforts reported.

Repeated waypoints: with times as the parameter they are kept (the spline passes the same
positions at two times). With the distance as the parameter a waypoint at zero distance
from the one before it is dropped (it adds nothing to the path); fewer than two distinct
waypoints are refused.
"""

import math
from typing import Any, List, NamedTuple, Optional, Tuple

import numpy as np
import numpy.typing as npt

from . import dynamics, kernels
from .limits import joint_limits, joint_units
from .array_types import FloatArray
from .checks import as_float_array
from .model import Model


__all__ = ["Retimed", "retime"]

#: Indices (of waypoints, of grid segments).
IndexArray = npt.NDArray[np.intp]

#: Relative margin kept inside every bound against rounding.
MARGIN = 1e-9
#: How many times the bounds may be tightened (step 5) before giving up.
MAX_ITERATIONS = 50
#: A ratio at or above this marks its limit as binding at a point.
BINDING_RATIO = 0.995


class Retimed(NamedTuple):
    """Result of :func:`retime`: N output points, arrays in chain order."""

    t: npt.NDArray[np.float64]       #: (N,) times [s], 0 ... duration
    q: npt.NDArray[np.float64]       #: (N, n) positions on the spline [rad, m]
    qd: npt.NDArray[np.float64]      #: (N, n) velocities
    qdd: npt.NDArray[np.float64]     #: (N, n) accelerations
    effort: npt.NDArray[np.float64]  #: (N, n) τ = rnea(q, q̇, q̈) + Jᵀ F [N·m, N]
    duration: float                  #: [s], t[-1]
    peak_effort_ratio: npt.NDArray[np.float64]    #: (n,) max |τ| / (scaling · limit), 0: none
    peak_velocity_ratio: npt.NDArray[np.float64]  #: (n,) max |q̇| / (scaling · limit)
    peak_acceleration_ratio: npt.NDArray[np.float64]  #: (n,), (0,) without acceleration limits
    binding: List[str]               #: per point: e.g. 'effort joint2', '' where none
    s: npt.NDArray[np.float64]       #: (N,) the path parameter of each point
    s_dot: npt.NDArray[np.float64]   #: (N,) ṡ
    s_ddot: npt.NDArray[np.float64]  #: (N,) s̈ of the grid segment of the point
    path_parameter: npt.NDArray[np.float64]  #: (K',) s of the waypoints kept
    kept: npt.NDArray[np.intp]       #: (K',) indices of the waypoints kept (repeats dropped)
    iterations: int                  #: passes of steps 3-5 (1: no tightening was needed)


class _Rows(NamedTuple):
    """The limits at points of the path as rows lower <= alpha u + beta x <= upper (P, R)."""

    alpha: FloatArray
    beta: FloatArray
    lower: FloatArray
    upper: FloatArray


def _scaling(value: float, name: str) -> float:
    """Return ``value`` as a float in (0, 1] or raise ValueError naming it."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a fraction in (0, 1], got {value!r}") from None
    if not (0.0 < value <= 1.0):
        raise ValueError(f"{name}: expected a fraction in (0, 1], got {value!r}")
    return value


def _check_inputs(model: Model, waypoints: npt.ArrayLike, times: Optional[npt.ArrayLike],
                  acceleration_limits: Optional[npt.ArrayLike], sample_period: float,
                  max_points: int, what: str
                  ) -> Tuple[FloatArray, Optional[FloatArray], Optional[FloatArray]]:
    """Return (waypoints (K, n), times (K,) or None, acceleration limits (n,) or None)."""
    points = f"{what}.points"
    q = as_float_array(waypoints, points)
    if q.ndim != 2 or q.shape[1] != model.n:
        raise ValueError(f"{points}: expected positions of shape (K, {model.n}) (waypoints x "
                         f"joints, chain order), got shape {q.shape}")
    K = q.shape[0]
    if K < 2:
        raise ValueError(f"{points}: expected at least 2 waypoints, got {K}")
    if K > max_points:
        raise ValueError(f"{points}: expected at most max_points = {max_points} waypoints, "
                         f"got {K}")
    if not np.isfinite(q).all():
        i, j = (int(k) for k in np.argwhere(~np.isfinite(q))[0])
        raise ValueError(f"{points}[{i}].positions[{j}] (joint {model.joint_names[j]!r}): "
                         f"expected a finite value, got {float(q[i, j])!r}")
    if times is not None:
        times = as_float_array(times, f"{points}.time_from_start")
        if times.shape != (K,):
            raise ValueError(f"{points}.time_from_start: expected shape ({K},) (one per "
                             f"waypoint), got shape {times.shape}")
        if not np.isfinite(times).all():
            i = int(np.argmax(~np.isfinite(times)))
            raise ValueError(f"{points}[{i}].time_from_start: expected a finite time, got "
                             f"{float(times[i])!r}")
    if acceleration_limits is not None:
        acceleration_limits = as_float_array(acceleration_limits, "acceleration_limits")
        if acceleration_limits.shape != (model.n,):
            raise ValueError(f"acceleration_limits: expected shape ({model.n},) (one per "
                             f"joint, chain order), got shape {acceleration_limits.shape}")
        if not (acceleration_limits > 0.0).all():  # nan fails too; +inf means none
            j = int(np.argmax(~(acceleration_limits > 0.0)))
            raise ValueError(f"acceleration_limits[{j}] (joint {model.joint_names[j]!r}): "
                             f"expected a limit > 0 (inf for none), got "
                             f"{float(acceleration_limits[j])!r}")
    sample_period = float(sample_period)
    if not (0.0 < sample_period < math.inf):
        raise ValueError(f"sample_period: expected a period > 0 [s], got {sample_period!r}")
    return q, times, acceleration_limits


def _path_parameter(q: FloatArray, times: Optional[FloatArray], what: str
                    ) -> Tuple[FloatArray, IndexArray]:
    """Return (s (K',), kept (K',) indices of the waypoints kept): module docstring."""
    if times is not None and (np.diff(times) > 0.0).all():
        return times.copy(), np.arange(q.shape[0])
    with np.errstate(over="ignore", invalid="ignore"):
        step = np.linalg.norm(np.diff(q, axis=0), axis=1)
        total = float(np.sum(step))
    if not math.isfinite(total):
        k = int(np.argmax(~np.isfinite(np.cumsum(step)))) + 1
        raise ValueError(f"{what}.points[{k}].positions: the joint-space distance to it "
                         f"overflows float64 (values up to {float(np.abs(q).max()):.3g}); "
                         f"expected positions of a joint [rad, m]")
    kept = np.concatenate(([0], 1 + np.flatnonzero(step > 0.0)))
    if kept.shape[0] < 2:
        raise ValueError(f"{what}.points: expected at least 2 distinct waypoints, got "
                         f"{q.shape[0]} at one position")
    return np.concatenate(([0.0], np.cumsum(step[kept[1:] - 1]))), kept


def _grid(s_waypoints: FloatArray, steps: int) -> FloatArray:
    """Return the grid: ``steps`` uniform steps plus the waypoints (module docstring)."""
    uniform = np.linspace(s_waypoints[0], s_waypoints[-1], steps + 1)
    h = (s_waypoints[-1] - s_waypoints[0]) / steps
    k = np.clip(np.searchsorted(s_waypoints, uniform), 1, s_waypoints.shape[0] - 1)
    nearest = np.minimum(np.abs(uniform - s_waypoints[k - 1]), np.abs(uniform - s_waypoints[k]))
    grid = np.concatenate((uniform[nearest >= 0.25 * h], s_waypoints))
    grid.sort()
    return grid


def _dynamics_coefficients(model: Model, q: FloatArray, qp: FloatArray, qpp: FloatArray,
                           gravity: npt.ArrayLike, armature: Optional[npt.ArrayLike],
                           wrench: Optional[FloatArray], wrench_axes: Optional[str]
                           ) -> Tuple[FloatArray, FloatArray, FloatArray]:
    """Return a, b, c (P, n) at path points q with q', q'' (module docstring)."""
    zero = np.zeros_like(q)
    no_gravity = np.zeros(3)
    a = dynamics.rnea(model, q, zero, qp, no_gravity, armature)
    b = dynamics.rnea(model, q, qp, qpp, no_gravity, armature)
    c = dynamics.gravity_term(model, q, gravity)  # = rnea(q, 0, 0, gravity, armature)
    if wrench is not None:
        c = c + dynamics.external_term(model, q, wrench, model.tip_link, wrench_axes)
    return a, b, c


def _rows(a: FloatArray, b: FloatArray, c: FloatArray, qp: FloatArray, qpp: FloatArray,
          velocity: FloatArray, acceleration: FloatArray, effort: FloatArray) -> _Rows:
    """Return the :class:`_Rows` (P, 3n): effort rows, then velocity, then acceleration.

    ``velocity``, ``acceleration``, ``effort`` (n,) the scaled limits, +inf where none (their
    rows are then ±inf bounds, which the kernels skip).
    """
    inf = np.full_like(a, np.inf)
    shrink = 1.0 - MARGIN
    L, V, A = effort * shrink, velocity * shrink, acceleration * shrink
    alpha = np.concatenate((a, np.zeros_like(a), qp), axis=1)
    beta = np.concatenate((b, qp * qp, qpp), axis=1)
    lower = np.concatenate((-L - c, -inf, np.broadcast_to(-A, a.shape)), axis=1)
    upper = np.concatenate((L - c, np.broadcast_to(V * V, a.shape), np.broadcast_to(A, a.shape)),
                           axis=1)
    return _Rows(np.ascontiguousarray(alpha), np.ascontiguousarray(beta),
                 np.ascontiguousarray(lower), np.ascontiguousarray(upper))


def _place(s_grid: FloatArray, i: int, s_waypoints: FloatArray, kept: IndexArray,
           what: str) -> str:
    """Return where grid point i is, in the waypoints' names ('trajectory.points[3]' ...)."""
    k = int(np.searchsorted(s_waypoints, s_grid[i]))
    if k < s_waypoints.shape[0] and s_waypoints[k] == s_grid[i]:
        return f"{what}.points[{int(kept[k])}]"
    return (f"{what}.points[{int(kept[k - 1])}] to [{int(kept[k])}] (at path parameter "
            f"s = {s_grid[i]:.6g})")


def _refuse_static(model: Model, c: FloatArray, effort: FloatArray, s_grid: FloatArray,
                   s_waypoints: FloatArray, kept: IndexArray, what: str) -> None:
    """Raise ValueError at the first grid point whose static effort c exceeds a limit.

    Held at rest there (ṡ = 0, s̈ = 0) the joints carry c = g + Jᵀ F alone; where that
    exceeds an effort limit the set of admissible states at ṡ = 0 holds no resting state,
    and no timing of the path helps (module docstring, step 2).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(np.isfinite(effort), np.abs(c) / (effort * (1.0 - MARGIN)), 0.0)
    beyond = ratio > 1.0
    if not beyond.any():
        return
    i = int(np.argmax(beyond.any(axis=1)))
    j = int(np.argmax(ratio[i]))
    unit = joint_units(model, j)[2]
    raise ValueError(f"{_place(s_grid, i, s_waypoints, kept, what)}: joint "
                     f"{model.joint_names[j]!r} cannot hold the path even at rest: static "
                     f"effort {abs(c[i, j]):.6g} {unit} exceeds its limit {effort[j]:.6g} "
                     f"{unit}")


def _refuse_positions(model: Model, spline: Any, s_grid: FloatArray,
                      s_waypoints: FloatArray, kept: IndexArray, what: str) -> None:
    """Raise ValueError where the spline leaves a joint's position range on the grid."""
    limits = joint_limits(model)
    q = spline(s_grid)
    outside = (q < limits.lower) | (q > limits.upper)
    if not outside.any():
        return
    i, j = (int(k) for k in np.argwhere(outside)[0])
    unit = joint_units(model, j)[0]
    raise ValueError(f"{_place(s_grid, i, s_waypoints, kept, what)}: joint "
                     f"{model.joint_names[j]!r} position {q[i, j]:.6g} {unit} on the path is "
                     f"outside its limits [{limits.lower[j]:.6g}, {limits.upper[j]:.6g}] {unit}"
                     f" (no timing changes the path)")


def _solve(s_grid: FloatArray, rows: _Rows, s_waypoints: FloatArray, kept: IndexArray,
           what: str) -> Tuple[FloatArray, FloatArray, FloatArray]:
    """Return (x (M+1,), u (M,), t_grid (M+1,)): steps 3 and 4 of the module docstring."""
    M = s_grid.shape[0] - 1
    x_lo, x_hi = np.empty(M + 1), np.empty(M + 1)
    empty = kernels.controllable_sets(s_grid, *rows, x_lo, x_hi)
    if empty >= 0 or x_lo[0] > 0.0:
        i = max(empty, 0)
        raise ValueError(f"{_place(s_grid, i, s_waypoints, kept, what)}: no timing keeps the "
                         f"path within the limits from there to the end at rest")
    x, u = np.empty(M + 1), np.empty(M)
    stall = kernels.fastest_profile(s_grid, *rows, x_lo, x_hi, x, u)
    if stall >= 0:
        raise ValueError(f"{_place(s_grid, stall, s_waypoints, kept, what)}: the limits "
                         f"leave no acceleration to move the path from rest there")
    speed = np.sqrt(x)
    t_grid = np.concatenate(([0.0], np.cumsum(2.0 * np.diff(s_grid) / (speed[:-1] + speed[1:]))))
    return x, u, t_grid


def _sample(s_grid: FloatArray, x: FloatArray, u: FloatArray, t_grid: FloatArray,
            times: FloatArray) -> Tuple[IndexArray, FloatArray, FloatArray, FloatArray]:
    """Return (segment (N,), s, ṡ, s̈) at ``times`` (N,) of the piecewise-constant-s̈ timing."""
    M = s_grid.shape[0] - 1
    segment = np.clip(np.searchsorted(t_grid, times, side="right") - 1, 0, M - 1)
    since = times - t_grid[segment]
    speed0 = np.sqrt(x[segment])
    acc = u[segment]
    s = np.minimum(s_grid[segment] + speed0 * since + 0.5 * acc * since * since,
                   s_grid[segment + 1])
    s = np.maximum(s, s_grid[segment])
    s_dot = np.maximum(speed0 + acc * since, 0.0)
    s[-1], s_dot[-1] = s_grid[-1], 0.0  # the last point is the end, at rest
    s_dot[0] = 0.0
    return segment, s, s_dot, acc


def retime(model: Model, waypoints: npt.ArrayLike, *, times: Optional[npt.ArrayLike] = None,
           velocity_scaling: float = 1.0, acceleration_limits: Optional[npt.ArrayLike] = None,
           acceleration_scaling: float = 1.0, effort_scaling: float = 1.0,
           gravity: npt.ArrayLike = dynamics.DEFAULT_GRAVITY,
           armature: Optional[npt.ArrayLike] = None, wrench: Optional[npt.ArrayLike] = None,
           wrench_axes: Optional[str] = None, sample_period: float = 0.01,
           max_points: int = 100_000, grid_points: int = 1000,
           what: str = "trajectory") -> Retimed:
    """Return the path through ``waypoints`` played as fast as the limits allow, ends at rest.

    Algorithm, limits and guarantee: the module docstring.

    Args:
        model: the chain (a payload model if a payload is set).
        waypoints: (K, n) positions in chain order [rad, m], K >= 2.
        times: (K,) the waypoints' time_from_start [s], or None; the path parameter only if
            strictly increasing (else the cumulative joint-space distance).
        velocity_scaling: fraction in (0, 1] of the URDF velocity limits.
        acceleration_limits: (n,) [rad/s², m/s²] > 0 (+inf: none), or None for none.
        acceleration_scaling: fraction in (0, 1] of ``acceleration_limits``.
        effort_scaling: fraction in (0, 1] of the URDF effort limits.
        gravity: (3,) [m/s²] in base_link axes; armature: (n,) rotor inertia or None.
        wrench: (6,) [f; m] the tip applies to the environment (as
            :func:`.dynamics.external_term` with wrench_frame = tip_link), or None.
        wrench_axes: the axes of ``wrench``: ``model.base_link`` (None) or ``model.tip_link``.
        sample_period: [s] > 0 between output points; the last step is shorter (it ends at
            the duration).
        max_points: at most this many waypoints and output points.
        grid_points: uniform steps of the timing grid (the waypoints are added to it).
        what: the name of the trajectory in error messages ('trajectory.points[3]').

    Returns:
        :class:`Retimed`.

    Raises:
        ValueError: bad input (the message names the field: ``trajectory.points[i]...``,
            ``velocity_scaling``, ``acceleration_scaling``, ``effort_scaling``,
            ``acceleration_limits``, ``sample_period``, ``wrench``, ``wrench_axes``); a path
            that leaves a position range; a path that no timing makes feasible (names the
            waypoint and the joint); more than ``max_points`` output points (names
            ``sample_period``).
        RuntimeError: output points still beyond a limit after :data:`MAX_ITERATIONS`
            tightenings (not seen: 2 or 3 passes on every test path).

    """
    velocity_scaling = _scaling(velocity_scaling, "velocity_scaling")
    acceleration_scaling = _scaling(acceleration_scaling, "acceleration_scaling")
    effort_scaling = _scaling(effort_scaling, "effort_scaling")
    max_points = int(max_points)
    q_way, s_times, accelerations = _check_inputs(
        model, waypoints, times, acceleration_limits, sample_period, max_points, what)
    sample_period = float(sample_period)
    if wrench_axes not in (None, model.base_link, model.tip_link):
        raise ValueError(f"wrench_axes: expected {model.base_link!r} (base axes) or "
                         f"{model.tip_link!r} (the tip's axes), got {wrench_axes!r}")
    F = None if wrench is None else dynamics._wrench(wrench)
    if F is not None and F.shape != (6,):
        raise ValueError(f"wrench: expected shape (6,), got shape {F.shape}")
    if grid_points < 1:
        raise ValueError(f"grid_points: expected at least 1 step, got {grid_points!r}")
    limits = joint_limits(model)
    velocity = limits.velocity * velocity_scaling
    effort = limits.effort * effort_scaling
    acceleration = (np.full(model.n, np.inf) if accelerations is None
                    else accelerations * acceleration_scaling)

    s_way, kept = _path_parameter(q_way, s_times, what)
    from scipy.interpolate import CubicSpline  # here, not at import: 0.6 s of a start

    spline = CubicSpline(s_way, q_way[kept])
    # A lower bound of the duration (each joint at its velocity limit from waypoint to
    # waypoint) tells early when the output cannot fit max_points.
    fastest = float(np.sum(np.max(np.abs(np.diff(q_way[kept], axis=0)) / velocity, axis=1)))
    if fastest / sample_period + 1.0 > max_points:
        raise ValueError(f"sample_period: {sample_period!r} s gives more than max_points = "
                         f"{max_points} output points: the path takes at least {fastest:.6g} s")

    s_grid = _grid(s_way, int(grid_points))
    _refuse_positions(model, spline, s_grid, s_way, kept, what)
    q_grid, qp_grid, qpp_grid = spline(s_grid), spline(s_grid, 1), spline(s_grid, 2)
    a, b, c = _dynamics_coefficients(model, q_grid, qp_grid, qpp_grid, gravity, armature,
                                     F, wrench_axes)
    rows = _rows(a, b, c, qp_grid, qpp_grid, velocity, acceleration, effort)
    _refuse_static(model, c, effort, s_grid, s_way, kept, what)

    n = model.n
    bounds = np.concatenate((effort, velocity, acceleration))
    for iteration in range(1, MAX_ITERATIONS + 1):
        x, u, t_grid = _solve(s_grid, rows, s_way, kept, what)
        duration = float(t_grid[-1])
        count = int(math.floor(duration / sample_period)) + 1
        if duration - (count - 1) * sample_period > 1e-9 * sample_period:
            count += 1  # the last, shorter step ends at the duration
        if count > max_points:
            raise ValueError(f"sample_period: {sample_period!r} s gives {count} output points "
                             f"over the duration {duration:.6g} s, more than max_points = "
                             f"{max_points}")
        t = np.minimum(np.arange(count) * sample_period, duration)
        t[-1] = duration
        segment, s, s_dot, s_ddot = _sample(s_grid, x, u, t_grid, t)
        q = spline(s)
        qp, qpp = spline(s, 1), spline(s, 2)
        qd = qp * s_dot[:, None]
        qdd = qp * s_ddot[:, None] + qpp * (s_dot * s_dot)[:, None]
        tau = _efforts(model, q, qd, qdd, gravity, armature, F, wrench_axes)
        values = np.concatenate((tau, qd, qdd), axis=1)  # the rows' order: effort, vel, acc
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(np.isfinite(bounds), np.abs(values) / bounds, 0.0)
        over = ratio > 1.0 - 0.5 * MARGIN
        if not over.any():
            break
        _tighten(rows, over, values, bounds, segment, n)
    else:
        raise RuntimeError(f"retime: output points still beyond a limit after "
                           f"{MAX_ITERATIONS} tightenings (worst ratio {ratio.max():.9g})")
    peak = ratio.max(axis=0)
    if _refuse_positions_at(model, q):
        _refuse_positions(model, spline, s, s_way, kept, what)
    worst = np.argmax(ratio, axis=1)
    names = ["effort", "velocity", "acceleration"]
    binding = [f"{names[r // n]} {model.joint_names[r % n]}"
               if ratio[k, r] >= BINDING_RATIO else "" for k, r in enumerate(worst.tolist())]
    return Retimed(t, q, qd, qdd, tau, duration, peak[:n], peak[n:2 * n],
                   peak[2 * n:] if accelerations is not None else np.zeros(0),
                   binding, s, s_dot, s_ddot, s_way, kept, iteration)


def _efforts(model: Model, q: FloatArray, qd: FloatArray, qdd: FloatArray,
             gravity: npt.ArrayLike, armature: Optional[npt.ArrayLike],
             wrench: Optional[FloatArray], wrench_axes: Optional[str]) -> FloatArray:
    """Return τ (N, n) exactly as :func:`.trajectory.trajectory_efforts` computes it.

    The same two calls in the same order (rnea, then + Jᵀ F), so the very same numbers;
    without its static part, which the retiming does not use.
    """
    tau = dynamics.rnea(model, q, qd, qdd, gravity, armature)
    if wrench is not None:
        tau = tau + dynamics.external_term(model, q, wrench, None, wrench_axes)
    return tau


def _refuse_positions_at(model: Model, q: FloatArray) -> bool:
    """Return True if a position of q (N, n) is outside its joint's range."""
    limits = joint_limits(model)
    return bool(((q < limits.lower) | (q > limits.upper)).any())


def _tighten(rows: _Rows, over: npt.NDArray[np.bool_], values: FloatArray, bounds: FloatArray,
             segment: IndexArray, n: int) -> None:
    """Tighten each exceeded row at the two grid points around its output point (step 5).

    Rows are (effort, velocity, acceleration) x n; the excess e = |value| - bound is in the
    value's units, so the velocity row (ṡ² q'² <= V²) is tightened by its excess in
    squared units, e (|q̇| + V). Several output points on one grid point tighten it by the
    largest of their excesses.
    """
    points, columns = np.nonzero(over)
    value = values[points, columns]
    bound = bounds[columns] * (1.0 - MARGIN)
    excess = 1.5 * (np.abs(value) - bound) + MARGIN * bounds[columns]
    velocity = (columns >= n) & (columns < 2 * n)
    excess[velocity] *= np.abs(value[velocity]) + bound[velocity]
    upper_side = (value > 0.0) | velocity  # a velocity row has its upper bound only
    for side, bounds_of_side, sign in ((upper_side, rows.upper, -1.0),
                                       (~upper_side, rows.lower, 1.0)):
        shift = np.zeros_like(bounds_of_side)
        for end in (segment[points[side]], segment[points[side]] + 1):
            np.maximum.at(shift, (end, columns[side]), excess[side])
        bounds_of_side += sign * shift
