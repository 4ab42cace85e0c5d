"""Differential motion between frames (the notes' DTRT): Δ ↔ D, dA = ΔA, ᵀΔ = T⁻¹ΔT, M(T).

The worked examples of the lecture notes with values derived by hand here (the notes' slips
are pointed out where they occur), then properties on random frames and motions, then bad input.
"""

import numpy as np
import pytest

from manip_dynamics import differential as dm

# The notes' frame A of the first two DTRT examples: n = y, o = z, a = x, p = (10, 5, 0).
A = np.array([[0.0, 0.0, 1.0, 10.0],
              [1.0, 0.0, 0.0, 5.0],
              [0.0, 1.0, 0.0, 0.0],
              [0.0, 0.0, 0.0, 1.0]])
# The motion the notes' first example actually uses (base axes). The question text says
# δ = 0.1i + 0.1j + 0.1k (one copy: d = 1i, δ = 1k), but the Δ the notes then write, and the
# second example ("the d and δ of the previous example"), use d = (1, 0, 0.5), δ = (0, 0.1, 0).
D_BASE = np.array([1.0, 0.0, 0.5, 0.0, 0.1, 0.0])

# Δ of D_BASE: [[0, -δz, δy, dx], [δz, 0, -δx, dy], [-δy, δx, 0, dz], [0, 0, 0, 0]].
DELTA_BASE = np.array([[0.0, 0.0, 0.1, 1.0],
                       [0.0, 0.0, 0.0, 0.0],
                       [-0.1, 0.0, 0.0, 0.5],
                       [0.0, 0.0, 0.0, 0.0]])

# dA = Δ·A, by hand row by row: row 1 of Δ times the columns of A gives (0, 0.1, 0, 0·10 + 1),
# row 3 gives (0, 0, -0.1, -0.1·10 + 0.5).
DA = np.array([[0.0, 0.1, 0.0, 1.0],
               [0.0, 0.0, 0.0, 0.0],
               [0.0, 0.0, -0.1, -0.5],
               [0.0, 0.0, 0.0, 0.0]])

# The motion seen from A: δ × p = (0, 0.1, 0) × (10, 5, 0) = (0, 0, -1); δ × p + d = (1, 0, -0.5);
# ᴬd = (n·, o·, a·)(1, 0, -0.5) = (0, -0.5, 1); ᴬδ = (n·δ, o·δ, a·δ) = (0.1, 0, 0).
D_IN_A = np.array([0.0, -0.5, 1.0, 0.1, 0.0, 0.0])
DELTA_IN_A = np.array([[0.0, 0.0, 0.0, 0.0],
                       [0.0, 0.0, -0.1, -0.5],
                       [0.0, 0.1, 0.0, 1.0],
                       [0.0, 0.0, 0.0, 0.0]])

# M(A), rows n, o, a | p×n, p×o, p×a with p×n = (0, 0, 10), p×o = (5, -10, 0), p×a = (0, 0, -5).
M_OF_A = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 10.0],
                   [0.0, 0.0, 1.0, 5.0, -10.0, 0.0],
                   [1.0, 0.0, 0.0, 0.0, 0.0, -5.0],
                   [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                   [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                   [0.0, 0.0, 0.0, 1.0, 0.0, 0.0]])

# A⁻¹ = [Rᵀ, -Rᵀp]: -Rᵀp = -(p·n, p·o, p·a) = -(5, 0, 10), as the notes print it.
A_INVERSE = np.array([[0.0, 1.0, 0.0, -5.0],
                      [0.0, 0.0, 1.0, 0.0],
                      [1.0, 0.0, 0.0, -10.0],
                      [0.0, 0.0, 0.0, 1.0]])

# Camera on link 5: CAM and A6 both in T5. The notes print A6 twice: once with p = 0, once
# (and in the product CAM⁻¹·A6, whose p = (2, 0, 5) needs it) with p_z = 8; p_z = 8 is used.
CAM = np.array([[0.0, 0.0, -1.0, 5.0],
                [0.0, -1.0, 0.0, 0.0],
                [-1.0, 0.0, 0.0, 10.0],
                [0.0, 0.0, 0.0, 1.0]])
A6 = np.array([[0.0, -1.0, 0.0, 0.0],
               [1.0, 0.0, 0.0, 0.0],
               [0.0, 0.0, 1.0, 8.0],
               [0.0, 0.0, 0.0, 1.0]])
# CAM's rotation is symmetric and its own inverse; -Rᵀp = -R (5, 0, 10) = (10, 0, 5).
CAM_INVERSE = np.array([[0.0, 0.0, -1.0, 10.0],
                        [0.0, -1.0, 0.0, 0.0],
                        [-1.0, 0.0, 0.0, 5.0],
                        [0.0, 0.0, 0.0, 1.0]])
# T = CAM⁻¹·A6: rotation rows (0, 0, -1), (-1, 0, 0), (0, 1, 0); p = R_cam (0, 0, 8) + (10, 0, 5).
T_CAM_TO_6 = np.array([[0.0, 0.0, -1.0, 2.0],
                       [-1.0, 0.0, 0.0, 0.0],
                       [0.0, 1.0, 0.0, 5.0],
                       [0.0, 0.0, 0.0, 1.0]])
D_CAM = np.array([-1.0, 1.0, 0.0, 0.0, 0.0, 0.1])
# With n = (0, -1, 0), o = (0, 0, 1), a = (-1, 0, 0), p = (2, 0, 5):
# δ × p = (0, 0, 0.1) × (2, 0, 5) = (0, 0.2, 0)   (the notes print 0.2i + 0.2j),
# δ × p + d = (-1, 1.2, 0), ᵀ⁶d = (n·, o·, a·) = (-1.2, 0, 1)   (the notes print ᵀ⁶dx = -0.2),
# ᵀ⁶δ = (n·δ, o·δ, a·δ) = (0, 0.1, 0).
D_T6 = np.array([-1.2, 0.0, 1.0, 0.0, 0.1, 0.0])
DELTA_T6 = np.array([[0.0, 0.0, 0.1, -1.2],
                     [0.0, 0.0, 0.0, 0.0],
                     [-0.1, 0.0, 0.0, 1.0],
                     [0.0, 0.0, 0.0, 0.0]])

EXACT = dict(rtol=0.0, atol=1e-12)


# --- the notes' worked examples --------------------------------------------------------


def test_delta_matrix_of_the_first_example():
    np.testing.assert_allclose(dm.delta_matrix(D_BASE), DELTA_BASE, **EXACT)
    np.testing.assert_allclose(dm.motion_vector(DELTA_BASE), D_BASE, **EXACT)


def test_differential_change_and_moved_frame_of_the_first_example():
    np.testing.assert_allclose(dm.differential_change(D_BASE, A), DA, **EXACT)
    # A + dA: p_x = 10 + 1 = 11 (one copy of the notes prints 1).
    expected = np.array([[0.0, 0.1, 1.0, 11.0],
                         [1.0, 0.0, 0.0, 5.0],
                         [0.0, 1.0, -0.1, -0.5],
                         [0.0, 0.0, 0.0, 1.0]])
    np.testing.assert_allclose(dm.moved_frame(A, D_BASE), expected, **EXACT)


def test_motion_seen_from_frame_a():
    np.testing.assert_allclose(dm.transform_delta(DELTA_BASE, A), DELTA_IN_A, **EXACT)
    np.testing.assert_allclose(dm.motion_transform(A), M_OF_A, **EXACT)
    np.testing.assert_allclose(dm.transform_motion(D_BASE, A), D_IN_A, **EXACT)
    # The same change of A, written in A: dA = A·ᴬΔ (= ⁰Δ·A, "same as the previous example").
    np.testing.assert_allclose(A @ DELTA_IN_A, DA, **EXACT)


def test_motion_in_a_back_to_base_through_a_inverse():
    np.testing.assert_allclose(dm.rigid_inverse(A), A_INVERSE, **EXACT)
    # ᴬδ × (A⁻¹ p) = (0.1, 0, 0) × (-5, 0, -10) = (0, 1, 0); + ᴬd = (0, 0.5, 1);
    # ⁰d = (n', o', a') · (0, 0.5, 1) with n' = (0, 0, 1), o' = (1, 0, 0), a' = (0, 1, 0).
    np.testing.assert_allclose(dm.transform_motion(D_IN_A, A_INVERSE), D_BASE, **EXACT)
    np.testing.assert_allclose(dm.transform_delta(DELTA_IN_A, A_INVERSE), DELTA_BASE, **EXACT)


def test_camera_on_link_5_to_t6():
    np.testing.assert_allclose(dm.rigid_inverse(CAM), CAM_INVERSE, **EXACT)
    T = dm.relative_pose(CAM, A6)
    np.testing.assert_allclose(T, T_CAM_TO_6, **EXACT)
    np.testing.assert_allclose(dm.transform_motion(D_CAM, T), D_T6, **EXACT)
    np.testing.assert_allclose(dm.transform_delta(dm.delta_matrix(D_CAM), T), DELTA_T6,
                               **EXACT)


def test_camera_example_as_a_chain_of_frames():
    # ᵀ⁶Δ = A6⁻¹ CAM ᶜᵃᵐΔ CAM⁻¹ A6, as the notes derive it, equals T⁻¹ ᶜᵃᵐΔ T.
    cam_delta = dm.delta_matrix(D_CAM)
    in_t5 = CAM @ cam_delta @ CAM_INVERSE
    np.testing.assert_allclose(dm.transform_delta(in_t5, A6), DELTA_T6, **EXACT)
    np.testing.assert_allclose(dm.transform_motion(dm.motion_vector(in_t5), A6), D_T6, **EXACT)


# --- properties ------------------------------------------------------------------------


def random_rotation(rng):
    """Return a random proper rotation (QR of a Gaussian matrix, sign-fixed)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def random_frame(rng):
    """Return a random rigid transform with |p| up to a few metres."""
    T = np.eye(4)
    T[:3, :3] = random_rotation(rng)
    T[:3, 3] = rng.uniform(-3.0, 3.0, size=3)
    return T


def exact_motion(D):
    """Return Transl(d)·Rot(δ) (finite rotation by |δ| about δ/|δ|), the notes' Δ + I exactly."""
    d, delta = D[:3], D[3:]
    angle = np.linalg.norm(delta)
    K = dm.cross_matrix(delta / angle)
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K
    T[:3, 3] = d
    return T


@pytest.mark.parametrize("seed", range(20))
def test_transform_delta_equals_the_6x6_motion_transform(seed):
    rng = np.random.default_rng(seed)
    T, D = random_frame(rng), rng.normal(size=6)
    by_matrix = dm.transform_delta(dm.delta_matrix(D), T)
    assert np.allclose(by_matrix, dm.delta_matrix(dm.transform_motion(D, T)), atol=1e-12)
    # Against the notes' entry formulas, with n, o, a, p the columns of T.
    n, o, a, p = T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3]
    d, delta = D[:3], D[3:]
    moved = np.cross(delta, p) + d
    expected = [n @ moved, o @ moved, a @ moved, n @ delta, o @ delta, a @ delta]
    np.testing.assert_allclose(dm.transform_motion(D, T), expected, atol=1e-12)
    # M(T) = [[Rᵀ, (p×R)ᵀ], [0, Rᵀ]]: ᵀdx = n·d + (p×n)·δ.
    M = dm.motion_transform(T)
    np.testing.assert_allclose(M[:3, 3:], np.stack([np.cross(p, n), np.cross(p, o),
                                                    np.cross(p, a)]), atol=1e-12)
    np.testing.assert_allclose(M[3:, :3], 0.0, atol=0.0)


@pytest.mark.parametrize("seed", range(10))
def test_motion_transforms_compose_and_invert(seed):
    rng = np.random.default_rng(100 + seed)
    A_, B = random_frame(rng), random_frame(rng)
    D = rng.normal(size=6)
    # Seen from A, then from B in A, equals seen from A·B at once.
    np.testing.assert_allclose(dm.transform_motion(dm.transform_motion(D, A_), B),
                               dm.transform_motion(D, A_ @ B), atol=1e-11)
    np.testing.assert_allclose(dm.motion_transform(dm.rigid_inverse(A_)),
                               np.linalg.inv(dm.motion_transform(A_)), atol=1e-11)
    np.testing.assert_allclose(dm.rigid_inverse(A_), np.linalg.inv(A_), atol=1e-12)
    np.testing.assert_allclose(dm.relative_pose(A_, B), np.linalg.inv(A_) @ B, atol=1e-11)
    # The same change dA written in base (Δ·A) and in A (A·ᴬΔ).
    np.testing.assert_allclose(dm.differential_change(D, A_),
                               A_ @ dm.delta_matrix(dm.transform_motion(D, A_)), atol=1e-11)


@pytest.mark.parametrize("seed", range(10))
def test_moved_frame_is_the_first_order_motion(seed):
    rng = np.random.default_rng(200 + seed)
    A_, D = random_frame(rng), rng.normal(size=6)
    errors = []
    for scale in (1e-2, 1e-3):
        exact = exact_motion(scale * D) @ A_
        errors.append(np.abs(dm.moved_frame(A_, scale * D) - exact).max())
    # Second order: ten times smaller a motion, a hundred times smaller an error.
    assert errors[1] < errors[0] / 50.0
    assert errors[1] < 1e-5 * (1.0 + np.abs(A_).max())


def test_batches_are_row_by_row():
    rng = np.random.default_rng(7)
    frames = np.stack([random_frame(rng) for _ in range(5)])
    motions = rng.normal(size=(5, 6))
    batch = {
        "delta_matrix": dm.delta_matrix(motions),
        "motion_vector": dm.motion_vector(dm.delta_matrix(motions)),
        "transform_motion": dm.transform_motion(motions, frames),
        "transform_delta": dm.transform_delta(dm.delta_matrix(motions), frames),
        "motion_transform": dm.motion_transform(frames),
        "rigid_inverse": dm.rigid_inverse(frames),
        "moved_frame": dm.moved_frame(frames, motions),
    }
    for k in range(5):
        D, T = motions[k], frames[k]
        single = {
            "delta_matrix": dm.delta_matrix(D),
            "motion_vector": D,
            "transform_motion": dm.transform_motion(D, T),
            "transform_delta": dm.transform_delta(dm.delta_matrix(D), T),
            "motion_transform": dm.motion_transform(T),
            "rigid_inverse": dm.rigid_inverse(T),
            "moved_frame": dm.moved_frame(T, D),
        }
        for name, value in single.items():
            np.testing.assert_allclose(batch[name][k], value, atol=1e-12, err_msg=name)
    # One frame for many motions and one motion for many frames broadcast; the matrix
    # that came with the motion is motion_transform's; ᵀΔ = T⁻¹ΔT by numpy's inverse.
    for D, T in ((motions, frames[0]), (motions[0], frames), (motions[:, None], frames[None])):
        moved, M = dm.transform_motion_and_matrix(D, T)
        np.testing.assert_allclose(moved, dm.transform_motion(D, T), rtol=0, atol=0)
        np.testing.assert_allclose(M, np.broadcast_to(dm.motion_transform(T), M.shape),
                                   rtol=0, atol=0)
        by_inverse = dm.motion_vector(np.linalg.inv(T) @ dm.delta_matrix(D) @ T)
        np.testing.assert_allclose(moved, by_inverse, atol=1e-12)
    assert dm.transform_motion(motions[:, None], frames[None]).shape == (5, 5, 6)
    np.testing.assert_allclose(dm.relative_pose(frames[0], frames),
                               np.linalg.inv(frames[0]) @ frames, atol=1e-12)


# --- bad input -------------------------------------------------------------------------


def test_motion_vector_refuses_a_non_differential_matrix():
    not_skew = DELTA_BASE.copy()
    not_skew[0, 1] = 0.3  # no longer -Δ[1, 0]
    with pytest.raises(ValueError, match=r"Delta: expected a differential transformation"):
        dm.motion_vector(not_skew)
    last_row = DELTA_BASE.copy()
    last_row[3, 3] = 1.0  # a transform, not its differential
    with pytest.raises(ValueError, match=r"Delta: expected a differential transformation"):
        dm.motion_vector(last_row)
    with pytest.raises(ValueError, match=r"Delta: expected shape \(4, 4\)"):
        dm.motion_vector(np.zeros((3, 3)))


@pytest.mark.parametrize("D, pattern", [
    (np.zeros(5), r"D: expected shape \(6,\)"),
    (np.zeros((2, 3)), r"D: expected shape \(6,\)"),
    ([0, 0, np.nan, 0, 0, 0], r"D: expected finite values"),
    ([0, 0, 0, np.inf, 0, 0], r"D: expected finite values"),
    ("abcdef", r"D: expected an array of numbers"),
])
def test_bad_motion_vectors(D, pattern):
    with pytest.raises(ValueError, match=pattern):
        dm.delta_matrix(D)
    with pytest.raises(ValueError, match=pattern):
        dm.transform_motion(D, A)


@pytest.mark.parametrize("T, pattern", [
    (np.eye(3), r"T: expected shape \(4, 4\)"),
    (np.diag([1.0, 1.0, -1.0, 1.0]), r"T: expected a proper rotation"),
    (np.diag([2.0, 1.0, 1.0, 1.0]), r"T: expected a proper rotation"),
    (np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1.0]]),
     r"T: expected last row \[0, 0, 0, 1\]"),
    (np.full((4, 4), np.nan), r"T: expected finite values"),
])
def test_bad_frames(T, pattern):
    with pytest.raises(ValueError, match=pattern):
        dm.motion_transform(T)
    with pytest.raises(ValueError, match=pattern):
        dm.transform_delta(DELTA_BASE, T)


def test_bad_frame_for_differential_change_is_named_a():
    with pytest.raises(ValueError, match=r"A: expected a proper rotation"):
        dm.differential_change(D_BASE, np.diag([1.0, -1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match=r"A: expected shape"):
        dm.moved_frame(np.eye(3), D_BASE)
