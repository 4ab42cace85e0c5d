"""Time-optimal path timing by reachability analysis: the backward and the forward pass.

A path q(s), s_0 < s_1 < ... < s_M (the grid), is timed by x = ṡ² >= 0 at the grid points
and a constant path acceleration u_i = s̈ on each segment [s_i, s_(i+1)], so that

    x_(i+1) = x_i + 2 Δ_i u_i,   Δ_i = s_(i+1) - s_i.

Every limit at grid point i is one row r of

    lower_ir <= alpha_ir u + beta_ir x <= upper_ir         (±inf where absent)

(for an effort: alpha = (D + I_a) q', beta = (D + I_a) q'' + h(q, q'), bounds ±L - g - Jᵀ F;
for a velocity: alpha = 0, beta = q'², upper = V²; for an acceleration: alpha = q',
beta = q'', bounds ±A). Segment i must satisfy the rows of point i at (u_i, x_i) AND the
rows of point i+1 at (u_i, x_(i+1)) (toppra's "interpolation" scheme: the constant u_i of
a segment is admissible at both of its ends).

Backward pass (:func:`controllable_sets`): K_M = {0} (at rest at the end) and
K_i = {x >= 0 : some u satisfies the rows of segment i and x + 2 Δ_i u ∈ K_(i+1)}, an
interval [x_lo_i, x_hi_i]. Its ends are the x-range of a polygon in (u, x), computed
exactly by Fourier-Motzkin elimination of u: each row is one-sided, A u + B x <= H; a row
with A = 0 bounds x directly, and every pair of a row with A < 0 (a lower bound on u) and
one with A > 0 (an upper bound) gives (A_p B_l - A_l B_p) x <= A_p H_l - A_l H_p (the
multipliers A_p > 0 and -A_l > 0 cancel u).

Forward pass (:func:`fastest_profile`): x_0 = 0 and on each segment the largest u that
keeps segment i's rows and x_(i+1) ∈ K_(i+1); with x_i fixed every row is a bound on u.
Greedy and time-optimal on the grid (Pham & Pham, "A new approach to time-optimal path
parameterization based on reachability analysis", 2018).
"""

import numpy as np

from .common import inline, kernel


@inline
def _bound_x(A, B, H, x_lo, x_hi):
    """Intersect [x_lo, x_hi] with {x : A u + B x <= H} for A = 0; return the new ends."""
    if B > 0.0:
        x_hi = min(x_hi, H / B)
    elif B < 0.0:
        x_lo = max(x_lo, H / B)
    elif H < 0.0:
        x_lo, x_hi = 1.0, 0.0  # 0 <= H fails: empty
    return x_lo, x_hi


@inline
def _add(A, B, H, m, a, b, lower, upper):
    """Append the one-sided rows of lower <= a u + b x <= upper to (A, B, H); return m."""
    if upper < np.inf:
        A[m], B[m], H[m] = a, b, upper
        m += 1
    if lower > -np.inf:
        A[m], B[m], H[m] = -a, -b, -lower
        m += 1
    return m


@inline
def _largest_u(a, bx, lower, upper, u_hi):
    """Return min(u_hi, the largest u with lower <= a u + bx <= upper), for a ≠ 0."""
    if a > 0.0:
        return min(u_hi, (upper - bx) / a)
    if a < 0.0:
        return min(u_hi, (lower - bx) / a)
    return u_hi


@kernel
def controllable_sets(s, alpha, beta, lower, upper, x_lo, x_hi):
    """Set x_lo, x_hi (M+1,), the controllable sets; return -1, or the stage found empty.

    s (M+1,) the grid; alpha, beta, lower, upper (M+1, R) the rows (module docstring).
    Going backwards from K_M = {0}, returns the first (largest) i whose K_i is empty (its
    x_lo > x_hi), the later ones set; -1 when every K_i is an interval.
    """
    M = s.shape[0] - 1
    R = alpha.shape[1]
    A, B, H = np.empty(4 * R + 2), np.empty(4 * R + 2), np.empty(4 * R + 2)
    x_lo[M], x_hi[M] = 0.0, 0.0
    for i in range(M - 1, -1, -1):
        twice = 2.0 * (s[i + 1] - s[i])
        m = 0
        for r in range(R):
            m = _add(A, B, H, m, alpha[i, r], beta[i, r], lower[i, r], upper[i, r])
            m = _add(A, B, H, m, alpha[i + 1, r] + twice * beta[i + 1, r], beta[i + 1, r],
                     lower[i + 1, r], upper[i + 1, r])
        m = _add(A, B, H, m, twice, 1.0, x_lo[i + 1], x_hi[i + 1])
        lo, hi = 0.0, np.inf
        for k in range(m):
            if A[k] == 0.0:
                lo, hi = _bound_x(A[k], B[k], H[k], lo, hi)
        for l in range(m):
            if A[l] < 0.0:
                for p in range(m):
                    if A[p] > 0.0:
                        lo, hi = _bound_x(0.0, A[p] * B[l] - A[l] * B[p],
                                          A[p] * H[l] - A[l] * H[p], lo, hi)
        x_lo[i], x_hi[i] = lo, hi
        if lo > hi:
            return i
    return -1


@kernel
def fastest_profile(s, alpha, beta, lower, upper, x_lo, x_hi, x, u):
    """Set x (M+1,) and u (M,): the greedy forward pass from x_0 = 0; return -1 or a stall.

    Arguments as :func:`controllable_sets`, whose x_lo, x_hi it takes. On each segment u_i
    is the largest u that the segment's rows and x_(i+1) <= x_hi_(i+1) allow at x_i (the
    backward pass made the rest admissible). x_(i+1) is kept in [x_lo, x_hi] of
    K_(i+1) (x_M = 0 exactly) and u_i recomputed from it. Returns the first segment i with
    x_i = x_(i+1) = 0 (the path cannot be left at rest there: no finite time), else -1.
    """
    M = s.shape[0] - 1
    R = alpha.shape[1]
    x[0] = 0.0
    for i in range(M):
        twice = 2.0 * (s[i + 1] - s[i])
        xi = x[i]
        u_hi = (x_hi[i + 1] - xi) / twice
        for r in range(R):
            u_hi = _largest_u(alpha[i, r], beta[i, r] * xi, lower[i, r], upper[i, r], u_hi)
            u_hi = _largest_u(alpha[i + 1, r] + twice * beta[i + 1, r], beta[i + 1, r] * xi,
                              lower[i + 1, r], upper[i + 1, r], u_hi)
        x_next = min(max(xi + twice * u_hi, x_lo[i + 1], 0.0), x_hi[i + 1])
        x[i + 1] = x_next
        u[i] = (x_next - xi) / twice
        if xi == 0.0 and x_next == 0.0:
            return i
    return -1
