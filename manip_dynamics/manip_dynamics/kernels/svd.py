"""Singular values by one-sided Jacobi, manipulability, condition number, damped least squares.

One-sided Jacobi (Hestenes; Demmel and Veselić): rotate the rows of A (k, L), k <= L, in
pairs until they are orthogonal, the same rotations applied to G (k, k) started at 1. For
rows i, j with a = |A_i|², b = |A_j|², c = A_i · A_j:

    ζ = (b - a) / (2c),  t = sign(ζ) / (|ζ| + √(1 + ζ²)),  cos = 1 / √(1 + t²),  sin = cos·t

Then A = Σ Vᵀ (the row norms are the singular values σ, Vᵀ's rows orthonormal) and A_0 =
Gᵀ A. It keeps small singular values to high relative accuracy; for a 6 x n Jacobian
LAPACK's gesdd cost three times as much (33 µs against 11 µs in a node process whose caches
other work had emptied).

Measures: Yoshikawa's manipulability Π σ_i and the condition number σ_max / σ_min.

Damped least squares: q̇ = Jᵀ (J Jᵀ + λ² 1)⁻¹ ẋ = Σ g_i (u_i · ẋ) v_i with J = Σ σ_i u_i v_iᵀ
and g_i = σ_i / (σ_i² + λ²); λ = 0 gives the Moore-Penrose pseudo-inverse.

Task-space inertia (:func:`task_inertia`): Λ = (J M⁻¹ Jᵀ + λ² 1)⁻¹ without inverting M. With
the Cholesky factor M = L Lᵀ and A = J L⁻ᵀ (6, n; row r solves L x = J_r by forward
substitution), J M⁻¹ Jᵀ = A Aᵀ. Orthogonalizing A's rows, A = Gᵀ diag(σ) Ŵᵀ: the columns of
Gᵀ are the left singular vectors v_i, so Λ = Gᵀ diag(1 / (σ_i² + λ²)) G.
"""

import math

import numpy as np

from .common import inline, kernel


@kernel
def _orthogonalize_rows(A, G):
    """Rotate the rows of A (k, L), k <= L, in pairs until orthogonal; the same to G (k, k)."""
    k, length = A.shape
    for _ in range(60):  # converges quadratically: ~6 sweeps for a 6 x 7 Jacobian
        rotated = False
        for i in range(k - 1):
            for j in range(i + 1, k):
                a, b, c = 0.0, 0.0, 0.0
                for t in range(length):
                    a += A[i, t] * A[i, t]
                    b += A[j, t] * A[j, t]
                    c += A[i, t] * A[j, t]
                if abs(c) <= 1e-15 * math.sqrt(a * b):
                    continue  # orthogonal to working precision (or a zero row)
                rotated = True
                zeta = (b - a) / (2.0 * c)
                tangent = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                cosine = 1.0 / math.sqrt(1.0 + tangent * tangent)
                sine = cosine * tangent
                for t in range(length):
                    x, y = A[i, t], A[j, t]
                    A[i, t] = cosine * x - sine * y
                    A[j, t] = sine * x + cosine * y
                for t in range(k):
                    x, y = G[i, t], G[j, t]
                    G[i, t] = cosine * x - sine * y
                    G[j, t] = sine * x + cosine * y
        if not rotated:
            return


@inline
def _jacobi_svd(J):
    """Return (A, G, sigma, order) of :func:`_orthogonalize_rows` on J (m, n), or on Jᵀ.

    Jᵀ when m > n. sigma (k,): the row norms of A, k = min(m, n); order: their indices,
    descending.
    """
    m, n = J.shape
    k, length = min(m, n), max(m, n)
    A, G = np.empty((k, length)), np.zeros((k, k))
    for i in range(k):
        G[i, i] = 1.0
        for j in range(length):
            A[i, j] = J[i, j] if m <= n else J[j, i]
    _orthogonalize_rows(A, G)
    sigma = np.empty(k)
    for i in range(k):
        total = 0.0
        for t in range(length):
            total += A[i, t] * A[i, t]
        sigma[i] = math.sqrt(total)
    order = np.argsort(sigma)[::-1]
    return A, G, sigma, order


@kernel
def singular_values(J, sigma):
    """Set sigma (k,) ← the singular values of J (m, n), descending, k = min(m, n)."""
    _, _, values, order = _jacobi_svd(J)
    for i in range(values.shape[0]):
        sigma[i] = values[order[i]]


@kernel
def damped_least_squares(J, xdot, damping, qd, sigma):
    """Set qd (n,) ← Jᵀ (J Jᵀ + λ² 1)⁻¹ ẋ and sigma (k,) ← J's singular values, descending.

    g_i = σ_i / (σ_i² + λ²) is written 1 / (σ_i + λ (λ / σ_i)) (no 0/0 where σ² and λ²
    underflow), and g_i = 0 for σ_i = 0. λ = damping = 0: σ_i <= 1e-12 σ_max dropped.
    From :func:`_jacobi_svd`: for m <= n, u_i is row i of G and v_i = A_i / σ_i; for
    m > n (J's transpose was rotated), u_i = A_i / σ_i and v_i is row i of G.
    """
    m, n = J.shape
    A, G, values, order = _jacobi_svd(J)
    k = values.shape[0]
    for i in range(k):
        sigma[i] = values[order[i]]
    largest = sigma[0] if k else 0.0
    qd[:] = 0.0
    for i in range(k):
        s = values[i]
        if s <= 0.0:
            continue
        if damping > 0.0:
            gain = 1.0 / (s + damping * (damping / s))
        elif s > 1e-12 * max(largest, 1e-300):
            gain = 1.0 / s
        else:
            continue
        if m <= n:  # u_i = G_i (m,), v_i = A_i / σ_i (n,)
            projection = 0.0
            for t in range(m):
                projection += G[i, t] * xdot[t]
            for t in range(n):
                qd[t] += gain * projection * (A[i, t] / s)
        else:  # u_i = A_i / σ_i (m,), v_i = G_i (n,)
            projection = 0.0
            for t in range(m):
                projection += (A[i, t] / s) * xdot[t]
            for t in range(n):
                qd[t] += gain * projection * G[i, t]


@inline
def measures(J):
    """Return (manipulability, condition number) of J (m, n) from its singular values σ.

    Π σ, and σ_max / σ_min, inf where σ_min <= 1e-15 σ_max (J = 0 included) or J has no
    rows or columns (0 and inf then). NaN for both if J is not finite.
    """
    if J.shape[0] == 0 or J.shape[1] == 0:
        return 0.0, np.inf
    for r in range(J.shape[0]):
        for c in range(J.shape[1]):
            if not math.isfinite(J[r, c]):
                return np.nan, np.nan
    sigma = np.empty(min(J.shape[0], J.shape[1]))
    singular_values(J, sigma)
    product = 1.0
    for j in range(sigma.shape[0]):
        product *= sigma[j]
    largest, smallest = sigma[0], sigma[sigma.shape[0] - 1]
    return product, largest / smallest if smallest > 1e-15 * largest else np.inf


@kernel
def jacobian_measures_batch(J, manipulability, condition):
    """Set manipulability (N,) and condition (N,) ← :func:`measures` of each J (N, m, n)."""
    for i in range(J.shape[0]):
        manipulability[i], condition[i] = measures(J[i])


@kernel
def task_inertia(M, J, threshold, Lambda, sigma):
    """Set Λ (6, 6) and σ (6,) of M (n, n) and J (6, n); return (ok, rank, λ).

    See the module docstring for Λ. σ: the singular values of A = J L⁻ᵀ, descending,
    0 beyond n. rank: the σ above 1e-12 σ_max. λ = 0 when σ_min >= ε = threshold·σ_max
    (Λ the exact inverse), else Maciejewski and Klein's λ² = (1 - (σ_min / ε)²) ε² (λ = ε at
    rank < 6; ε = 1 when σ_max = 0). Λ is set exactly symmetric. ok is False, and nothing
    set, when M is not positive definite (a Cholesky pivot not > 0, NaN included).
    """
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        pivot = M[j, j]
        for k in range(j):
            pivot -= L[j, k] * L[j, k]
        if not pivot > 0.0:
            return False, 0, 0.0
        L[j, j] = math.sqrt(pivot)
        for i in range(j + 1, n):
            total = M[i, j]
            for k in range(j):
                total -= L[i, k] * L[j, k]
            L[i, j] = total / L[j, j]
    # Zero columns beyond n: 6 rows never exceed the columns, so _jacobi_svd works on the
    # rows of A itself (not Aᵀ) and G is the rotation of those rows.
    A = np.zeros((6, max(n, 6)))
    for r in range(6):
        for i in range(n):
            total = J[r, i]
            for k in range(i):
                total -= L[i, k] * A[r, k]
            A[r, i] = total / L[i, i]
    _, G, norms, order = _jacobi_svd(A)
    for i in range(6):
        sigma[i] = norms[order[i]]
    largest, smallest = sigma[0], sigma[5]
    rank = 0
    for i in range(6):
        if largest > 0.0 and sigma[i] > 1e-12 * largest:
            rank += 1
    epsilon = threshold * largest if largest > 0.0 else 1.0
    damping = 0.0
    if smallest < epsilon:
        damping = epsilon * math.sqrt(1.0 - (smallest / epsilon) ** 2)
    for a in range(6):
        for b in range(a, 6):
            total = 0.0
            for i in range(6):
                total += G[i, a] * G[i, b] / (norms[i] * norms[i] + damping * damping)
            Lambda[a, b] = total
            Lambda[b, a] = total
    return True, rank, damping
