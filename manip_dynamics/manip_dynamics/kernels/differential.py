"""Differential motion between frames (Paul), batched over N transforms.

Inverse of a rigid transform A = [R p; 0 1]: A⁻¹ = [Rᵀ, -Rᵀp; 0 1] (the notes' [n o a;
-p·n -p·o -p·a] rows), so B seen from A is A⁻¹ B = [R_aᵀ R_b, R_aᵀ (p_b - p_a); 0 1].

A differential motion D = [d; δ] in base axes, seen in the axes of T = [R p; 0 1]:
ᵀD = M D with M = [[Rᵀ, -Rᵀ [p]x], [0, Rᵀ]] (row i of the upper right block is (p × column i
of R)ᵀ: the notes' ᵀdx = n·(δ × p + d), with (δ × p)·n = δ·(p × n)).

The differential transformation of D: Δ = [[0, -δz, δy, dx], [δz, 0, -δx, dy],
[-δy, δx, 0, dz], [0, 0, 0, 0]].
"""

from .common import cross, kernel, position


@kernel
def relative_pose_batch(A, B, out):
    """Set out (N, 4, 4) ← A⁻¹ B for rigid transforms A, B (N, 4, 4): B seen from A.

    A⁻¹ = [Rᵀ, -Rᵀp; 0 1] (the notes' [n o a; -p·n -p·o -p·a] rows), so A⁻¹ B =
    [R_aᵀ R_b, R_aᵀ (p_b - p_a); 0 1].
    """
    for i in range(A.shape[0]):
        a, b, o = A[i], B[i], out[i]
        for r in range(3):
            for c in range(4):
                total = 0.0
                for k in range(3):
                    total += a[k, r] * (b[k, c] - a[k, 3] if c == 3 else b[k, c])
                o[r, c] = total
        o[3, 0], o[3, 1], o[3, 2], o[3, 3] = 0.0, 0.0, 0.0, 1.0


@kernel
def motion_transform_batch(T, M):
    """Set M (N, 6, 6) ← [[Rᵀ, -Rᵀ [p]x], [0, Rᵀ]] of each T = [R p; 0 1] (N, 4, 4).

    ᵀD = M D: row i of the upper right block is (p × column i of R)ᵀ, the notes'
    ᵀdx = n·(δ × p + d) with (δ × p)·n = δ·(p × n).
    """
    for i in range(T.shape[0]):
        t, m = T[i], M[i]
        p = position(t)
        for r in range(6):
            for c in range(6):
                m[r, c] = 0.0
        for r in range(3):
            column = (t[0, r], t[1, r], t[2, r])
            p_cross = cross(p, column)
            for c in range(3):
                m[r, c] = column[c]
                m[3 + r, 3 + c] = column[c]
                m[r, 3 + c] = p_cross[c]


@kernel
def transform_motion_batch(T, D, M, out):
    """Set M (N, 6, 6) ← :func:`motion_transform_batch` of T and out (N, 6) ← M D (N, 6)."""
    motion_transform_batch(T, M)
    for i in range(T.shape[0]):
        for r in range(6):
            total = 0.0
            for c in range(6):
                total += M[i, r, c] * D[i, c]
            out[i, r] = total


@kernel
def delta_matrix_batch(D, Delta):
    """Set Delta (N, 4, 4) ← the differential transformation of each D = [d; δ] (N, 6).

    Δ = [[0, -δz, δy, dx], [δz, 0, -δx, dy], [-δy, δx, 0, dz], [0, 0, 0, 0]].
    """
    for i in range(D.shape[0]):
        dx, dy, dz, rx, ry, rz = D[i, 0], D[i, 1], D[i, 2], D[i, 3], D[i, 4], D[i, 5]
        x = Delta[i]
        x[0, 0], x[0, 1], x[0, 2], x[0, 3] = 0.0, -rz, ry, dx
        x[1, 0], x[1, 1], x[1, 2], x[1, 3] = rz, 0.0, -rx, dy
        x[2, 0], x[2, 1], x[2, 2], x[2, 3] = -ry, rx, 0.0, dz
        x[3, 0], x[3, 1], x[3, 2], x[3, 3] = 0.0, 0.0, 0.0, 0.0
