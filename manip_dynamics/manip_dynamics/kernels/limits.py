"""Joint limits along a trajectory: limit ratios, the first point outside, the time scale.

Per point i and joint variable j, with the limits of :func:`~manip_dynamics.trajectory
.joint_limits` (+inf where none; velocity and effort limits > 0) and a relative
``tolerance`` ε (:data:`~manip_dynamics.trajectory.LIMIT_TOLERANCE`):

* ratios |q̇_ij| / V_j and |τ_ij| / L_j, 0 where the limit is +inf; a point is outside when
  q_ij < lower_j - ε max(1, |lower_j|), q_ij > upper_j + ε max(1, |upper_j|) or a ratio
  exceeds 1 + ε (a limit met to rounding is met);
* the time scale k >= 1 of :func:`~manip_dynamics.trajectory.time_scale`: 1 when every
  point is within (as above); else, with s = 1/k², velocities scale as q̇ sqrt(s) and
  efforts as a s + b (a = τ - b the dynamic part, b the static part). Each velocity gives
  s <= (V / |q̇|)²; each limited effort with a ≠ 0 gives (-L - β)/|a| <= s <= (L - β)/|a|
  with β = sign(a) b, and with a = 0 holds for every s when |b| <= L and for none
  otherwise. k = 1 / sqrt(s_hi) for the intersection [s_lo, s_hi] of all of them and
  (0, 1] (the exact limits, no tolerance: at k the binding limit is met to rounding), or
  inf when it is empty or a position is outside its range.

Loops over the points, not numpy expressions over arrays: for one point of a 7-joint arm the
two numpy versions cost about 120 µs in calls of their own, warm.
"""

import math

import numpy as np

from .common import inline, kernel


@kernel(nogil=True)
def limit_ratios_batch(q, qd, tau, lower, upper, velocity, effort, tolerance, velocity_ratio,
                       effort_ratio, peak_velocity, peak_effort):
    """Set the ratios (N, n) and their peaks over points (n,); return the first point outside.

    Arguments q, qd, tau (N, n); lower, upper, velocity, effort (n,); tolerance ε >= 0.
    Returns the index of the first point outside a limit, -1 if none (module docstring).
    """
    N, n = q.shape
    first = -1
    for j in range(n):
        peak_velocity[j], peak_effort[j] = 0.0, 0.0
    for i in range(N):
        for j in range(n):
            v = abs(qd[i, j]) / velocity[j] if velocity[j] < np.inf else 0.0
            e = abs(tau[i, j]) / effort[j] if effort[j] < np.inf else 0.0
            velocity_ratio[i, j], effort_ratio[i, j] = v, e
            peak_velocity[j] = max(peak_velocity[j], v)
            peak_effort[j] = max(peak_effort[j], e)
            if first < 0 and (outside_range(q[i, j], lower[j], upper[j], tolerance)
                              or v > 1.0 + tolerance or e > 1.0 + tolerance):
                first = i
    return first


@inline
def outside_range(value, lower, upper, tolerance):
    """Return True if ``value`` is below lower or above upper by more than the tolerance."""
    return (value < lower - tolerance * max(1.0, abs(lower))
            or value > upper + tolerance * max(1.0, abs(upper)))


@kernel(nogil=True)
def time_scale_batch(q, qd, tau, static, lower, upper, velocity, effort, tolerance):
    """Return the time scale k in [1, inf] (module docstring) of q, qd, tau, static (N, n).

    ``tolerance`` ε >= 0: within limits to 1 + ε already gives 1.
    """
    N, n = q.shape
    s_hi, s_lo = 1.0, 0.0
    within = True
    for i in range(N):
        for j in range(n):
            if outside_range(q[i, j], lower[j], upper[j], tolerance):
                return np.inf
            speed = abs(qd[i, j])
            if speed > 0.0 and velocity[j] < np.inf:
                s_hi = min(s_hi, (velocity[j] / speed) ** 2)
                within = within and speed <= velocity[j] * (1.0 + tolerance)
            limit = effort[j]
            if limit < np.inf:
                b = static[i, j]
                a = tau[i, j] - b
                within = within and abs(tau[i, j]) <= limit * (1.0 + tolerance)
                if a == 0.0:
                    if abs(b) > limit * (1.0 + tolerance):
                        return np.inf
                else:
                    beta = b if a > 0.0 else -b
                    s_hi = min(s_hi, (limit - beta) / abs(a))
                    s_lo = max(s_lo, (-limit - beta) / abs(a))
    if within:
        return 1.0
    if s_hi <= 0.0 or s_hi < s_lo:
        return np.inf
    return 1.0 / math.sqrt(s_hi)
