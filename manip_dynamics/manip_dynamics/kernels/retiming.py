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
interval [x_lo_i, x_hi_i]: the x-range of a polygon in (u, x). Each row is one-sided,
A u + B x <= H. A row with A = 0 bounds x directly (x-range [x0, x1] of those and x >= 0);
the others bound u by a line P - Q x (P = H / A, Q = B / A): for a given x,
u ∈ [lo(x), hi(x)] with lo(x) = max over A < 0 and hi(x) = min over A > 0 of P - Q x, so
φ(x) = hi(x) - lo(x) is concave and piecewise linear, and K_i = {x ∈ [x0, x1] : φ(x) >= 0}.
Its upper end by Newton's method on φ from x = x1: where φ(x) < 0, the two lines k (the
max of lo) and p (the min of hi) at x give the implied row P_k - Q_k x <= P_p - Q_p x (u
eliminated: a Fourier-Motzkin pair). Where Q_p > Q_k it moves x down to
x = (P_p - P_k) / (Q_p - Q_k), where the two lines meet: a bound that every admissible x
keeps, so none is skipped; else (the pair only bounds x from below) K_i is empty. φ is
concave, so each pair is used at most once and the iteration ends after a few steps (2.2
evaluations of φ per stage on a Panda path); the lower end alike from x = x0 upwards.
Accepted where φ >= -1e-12 of the u-scale (rounding).

Forward pass (:func:`fastest_profile`): x_0 = 0 and on each segment the largest u that
keeps segment i's rows and x_(i+1) ∈ K_(i+1); with x_i fixed every row is a bound on u.
Greedy and time-optimal on the grid (Pham & Pham, "A new approach to time-optimal path
parameterization based on reachability analysis", 2018).
"""

import numpy as np

from .common import inline, kernel

#: The largest x = ṡ² considered where no limit bounds it (a path without limits).
UNBOUNDED = 1e12


@inline
def _lowest(A, B, H, count, x):
    """Return (min over k of (H_k - B_k x) / A_k, its k)."""
    best, at = np.inf, -1
    for k in range(count):
        v = (H[k] - B[k] * x) / A[k]
        if v < best:
            best, at = v, k
    return best, at


@inline
def _highest(A, B, H, count, x):
    """Return (max over k of (H_k - B_k x) / A_k, its k)."""
    best, at = -np.inf, -1
    for k in range(count):
        v = (H[k] - B[k] * x) / A[k]
        if v > best:
            best, at = v, k
    return best, at


@inline
def _x_end(A_hi, B_hi, H_hi, n_hi, A_lo, B_lo, H_lo, n_lo, x, x_other, upwards):
    """Return the end of {x : φ(x) >= 0} nearest to x (module docstring), or nan if empty.

    Newton from x (the upper end x1 of the direct bounds going down, the lower end x0
    ``upwards``); x_other is the other end of the direct bounds.
    """
    for _ in range(n_hi * n_lo + 2):
        hi, p = _lowest(A_hi, B_hi, H_hi, n_hi, x)
        lo, k = _highest(A_lo, B_lo, H_lo, n_lo, x)
        if lo - hi <= 1e-12 * (abs(lo) + abs(hi)) + 1e-300:
            return x
        slope = B_hi[p] / A_hi[p] - B_lo[k] / A_lo[k]  # -dφ/dx on the two active lines
        if upwards:
            if slope >= 0.0:
                return np.nan  # moving up only makes φ smaller
            x_new = (H_hi[p] / A_hi[p] - H_lo[k] / A_lo[k]) / slope
            if x_new > x_other:
                return np.nan
            if not x_new > x:
                return x  # no progress: rounding at the end
        else:
            if slope <= 0.0:
                return np.nan
            x_new = (H_hi[p] / A_hi[p] - H_lo[k] / A_lo[k]) / slope
            if x_new < x_other:
                return np.nan
            if not x_new < x:
                return x
        x = x_new
    return x


@kernel(nogil=True)
def controllable_sets(s, alpha, beta, lower, upper, x_lo, x_hi):
    """Set x_lo, x_hi (M+1,), the controllable sets; return -1, or the stage found empty.

    s (M+1,) the grid; alpha, beta, lower, upper (M+1, R) the rows (module docstring).
    Going backwards from K_M = {0}, returns the first (largest) i whose K_i is empty, the
    later ones set; -1 when every K_i is an interval.
    """
    M = s.shape[0] - 1
    R = alpha.shape[1]
    size = 4 * R + 2
    A_hi, B_hi, H_hi = np.empty(size), np.empty(size), np.empty(size)
    A_lo, B_lo, H_lo = np.empty(size), np.empty(size), np.empty(size)
    x_lo[M], x_hi[M] = 0.0, 0.0
    for i in range(M - 1, -1, -1):
        twice = 2.0 * (s[i + 1] - s[i])
        # The rows as u-bounds A u <= H - B x filed by the sign of A (> 0: upper bounds of u,
        # < 0: lower), or bounds of x alone [x0, x1]: point i's at (u, x), point i+1's at
        # (u, x + 2Δu), and x + 2Δu ∈ K_(i+1) (one more point with alpha = 2Δ, beta = 1).
        n_hi = 0
        n_lo = 0
        x0 = 0.0
        x1 = np.inf
        for j in range(2 * R + 1):
            if j < 2 * R:
                point, r = i + j // R, j % R
                b = beta[point, r]
                a = alpha[point, r] + (twice * b if point > i else 0.0)
                high, low = upper[point, r], lower[point, r]
            else:
                a, b, high, low = twice, 1.0, x_hi[i + 1], x_lo[i + 1]
            for sign in (1.0, -1.0):
                h = high if sign > 0.0 else -low
                if h < np.inf:
                    aa, bb = sign * a, sign * b
                    if aa > 0.0:
                        A_hi[n_hi], B_hi[n_hi], H_hi[n_hi] = aa, bb, h
                        n_hi += 1
                    elif aa < 0.0:
                        A_lo[n_lo], B_lo[n_lo], H_lo[n_lo] = aa, bb, h
                        n_lo += 1
                    elif bb > 0.0:
                        x1 = min(x1, h / bb)
                    elif bb < 0.0:
                        x0 = max(x0, h / bb)
                    elif h < 0.0:
                        x0, x1 = 1.0, 0.0
        x1 = min(x1, UNBOUNDED)
        top = _x_end(A_hi, B_hi, H_hi, n_hi, A_lo, B_lo, H_lo, n_lo, x1, x0, False)
        bottom = _x_end(A_hi, B_hi, H_hi, n_hi, A_lo, B_lo, H_lo, n_lo, x0, x1, True)
        if not (x0 <= x1 and bottom <= top):  # nan compares False: empty too
            x_lo[i], x_hi[i] = 1.0, 0.0
            return i
        x_lo[i], x_hi[i] = bottom, top
    return -1


@inline
def _largest_u(a, bx, lower, upper, u_hi):
    """Return min(u_hi, the largest u with lower <= a u + bx <= upper), for a ≠ 0."""
    if a > 0.0:
        return min(u_hi, (upper - bx) / a)
    if a < 0.0:
        return min(u_hi, (lower - bx) / a)
    return u_hi


@kernel(nogil=True)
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
