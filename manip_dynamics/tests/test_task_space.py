"""Tests of manip_dynamics.task_space: ComputeDynamics' quantities and the ellipsoids.

Oracles: Pinocchio on real arms (crba, Coriolis matrix, nonlinear effects, gravity, frame
Jacobians, classical frame acceleration with q̈ = 0, Λ from its own matrices), the identity
Ḋ = C + Cᵀ by central differences, and ellipsoids worked out by hand.
"""

import numpy as np
import pytest

from chains import ARMS, PinChain, assert_close, load_arm
from manip_dynamics import dynamics, kinematics, task_space
from manip_dynamics.model import Model

G = 9.80665
GRAVITY = np.array([0.5, 0.2, -G])


class PinTask:
    """Pinocchio's joint- and task-space quantities per joint variable, base axes as ours."""

    def __init__(self, xml, model, armature):
        import pinocchio as pin

        self.pin, self.model = pin, model
        self.chain = PinChain(xml, model)
        pm = self.chain.pin_model
        self.base = self.chain.world_pose(np.zeros(model.n), model.base_link)
        pm.gravity.linear = self.base[:3, :3] @ GRAVITY
        moving_armature = np.zeros(pm.nv)
        moving_armature[self.chain.cols] = armature
        pm.armature = moving_armature
        self.data = pm.createData()
        self.S, self.cols = model.selection, self.chain.moving_cols

    def _vector(self, x):
        return self.S.T @ np.asarray(x)[self.cols]

    def _matrix(self, M):
        return self.S.T @ np.asarray(M)[np.ix_(self.cols, self.cols)] @ self.S

    def joint_space(self, q, qd):
        """Return (D + I_a, C, h, g) by crba, computeCoriolisMatrix, nle - g, gravity."""
        pin, pm, data, chain = self.pin, self.chain.pin_model, self.data, self.chain
        pq, pv = chain.q(q), chain.v(qd)
        M = pin.crba(pm, data, pq)
        M = self._matrix(np.triu(M) + np.triu(M, 1).T)
        C = self._matrix(pin.computeCoriolisMatrix(pm, data, pq, pv))
        g = self._vector(pin.computeGeneralizedGravity(pm, data, pq))
        h = self._vector(pin.nonLinearEffects(pm, data, pq, pv)) - g
        return M, C, h, g

    def frame(self, q, qd, name, local):
        """Return (J, J̇q̇): Jacobian and classical acceleration at q̈ = 0, base or own axes."""
        pin, pm, data, chain = self.pin, self.chain.pin_model, self.data, self.chain
        fid = chain.frame_id(name)
        pq, pv = chain.q(q), chain.v(qd)
        pin.forwardKinematics(pm, data, pq, pv, np.zeros(pm.nv))
        pin.updateFramePlacements(pm, data)
        reference = pin.LOCAL if local else pin.LOCAL_WORLD_ALIGNED
        acc = np.asarray(pin.getFrameClassicalAcceleration(pm, data, fid, reference).vector)
        J = chain.columns(pin.computeFrameJacobian(pm, data, pq, fid, reference))
        if not local:  # world axes -> base_link axes
            Rt = self.base[:3, :3].T
            J = np.concatenate([Rt @ J[:3], Rt @ J[3:]])
            acc = np.concatenate([Rt @ acc[:3], Rt @ acc[3:]])
        return J, acc


def random_state(rng, model):
    return rng.uniform(-2.0, 2.0, size=model.n), rng.uniform(-1.5, 1.5, size=model.n)


@pytest.mark.parametrize("axes", ["base", "tip"])
@pytest.mark.parametrize("name", sorted(ARMS))
def test_task_dynamics_matches_pinocchio(name, axes):
    xml, model = load_arm(name)
    rng = np.random.default_rng(len(name) * 7 + len(axes))
    armature = rng.uniform(0.01, 0.3, size=model.n)
    oracle = PinTask(xml, model, armature)
    local = axes == "tip"
    for trial in range(4):
        q, qd = random_state(rng, model)
        result = task_space.task_dynamics(model, q, qd, None,
                                          model.tip_link if local else None, GRAVITY, armature)
        what = f"{name} {axes} state {trial}"
        M, C, h, g = oracle.joint_space(q, qd)
        assert_close(result.mass_matrix, M, what=f"{what} D + I_a")
        assert_close(result.coriolis_matrix, C, what=f"{what} C")
        assert_close(result.velocity_efforts, h, what=f"{what} h")
        assert_close(result.gravity_efforts, g, what=f"{what} g")
        J, acc = oracle.frame(q, qd, model.tip_link, local)
        assert_close(result.jacobian, J, what=f"{what} J")
        assert_close(result.bias_acceleration, acc, what=f"{what} J̇q̇")
        # Λ from Pinocchio's own M and J: (J M⁻¹ Jᵀ + λ² I) Λ = I, λ = 0 unless damped.
        A = J @ np.linalg.solve(M, J.T) + result.damping ** 2 * np.eye(6)
        assert_close(A @ result.task_inertia, np.eye(6), rtol=1e-8, what=f"{what} Λ")
        np.testing.assert_array_equal(result.task_inertia, result.task_inertia.T)
        assert result.damped == (result.damping > 0.0) == bool(result.reason), what
        if model.n < 6:
            assert result.damped and result.rank == model.n
            assert f"the chain has {model.n} joints" in result.reason
        assert result.joint_names == model.joint_names and result.frame == model.tip_link
        assert_close(result.pose, kinematics.frame_pose(model, q, model.tip_link), rtol=1e-15)


@pytest.mark.parametrize("name", ["panda", "ur5", "z1"])
def test_mass_matrix_derivative_is_c_plus_c_transpose(name):
    # Ḋ along q̇ by central differences of D(q + εq̇) and D(q - εq̇).
    _, model = load_arm(name)
    rng = np.random.default_rng(4)
    eps = 1e-6
    for _ in range(3):
        q, qd = random_state(rng, model)
        C = task_space.task_dynamics(model, q, qd).coriolis_matrix
        D_dot = (dynamics.mass_matrix(model, q + eps * qd)
                 - dynamics.mass_matrix(model, q - eps * qd)) / (2 * eps)
        assert_close(C + C.T, D_dot, rtol=1e-7, what=f"{name} Ḋ = C + Cᵀ")


def test_undamped_task_inertia_is_the_exact_inverse_and_a_singular_ur5_is_damped():
    xml, model = load_arm("ur5")
    oracle = PinTask(xml, model, np.zeros(6))
    q = np.array([0.3, -1.1, 1.4, -0.8, 1.2, 0.4])  # well away from singularities
    result = task_space.task_dynamics(model, q, np.zeros(6), armature=None)
    assert not result.damped and result.damping == 0.0 and result.reason == ""
    M, _, _, _ = oracle.joint_space(q, np.zeros(6))
    J, _ = oracle.frame(q, np.zeros(6), model.tip_link, local=False)
    assert_close(result.task_inertia, np.linalg.inv(J @ np.linalg.inv(M) @ J.T), rtol=1e-8,
                 what="Λ")
    assert result.rank == 6 and result.singular_values[-1] > 0
    # Wrist singular: joint 5 at 0 aligns the axes of joints 4 and 6.
    singular = task_space.task_dynamics(model, np.array([0.3, -1.1, 1.4, -0.8, 0.0, 0.4]),
                                        np.zeros(6))
    assert singular.damped and singular.rank == 5
    assert "rank 5 < 6" in singular.reason and singular.reason.startswith("task_inertia: ")
    assert np.isfinite(singular.task_inertia).all()
    # The damped inverse with λ = ε = threshold σ_max (rank < 6), σ by LAPACK's SVD of
    # J L⁻ᵀ from Pinocchio's M and J.
    qs = np.array([0.3, -1.1, 1.4, -0.8, 0.0, 0.4])
    M, _, _, _ = oracle.joint_space(qs, np.zeros(6))
    J, _ = oracle.frame(qs, np.zeros(6), model.tip_link, local=False)
    weighted = J @ np.linalg.inv(np.linalg.cholesky(M)).T
    sigma = np.linalg.svd(weighted, compute_uv=False)
    assert_close(singular.singular_values, sigma, rtol=1e-9, what="σ")
    assert singular.damping == pytest.approx(task_space.DEFAULT_SINGULAR_THRESHOLD * sigma[0],
                                             rel=1e-12)
    assert_close(singular.task_inertia, np.linalg.inv(weighted @ weighted.T + singular.damping
                                                      ** 2 * np.eye(6)), rtol=1e-9, what="Λ")
    # Near it (σ_min/σ_max between 0 and the threshold): damped, less than at rank 5.
    near = task_space.task_dynamics(model, np.array([0.3, -1.1, 1.4, -0.8, 1e-4, 0.4]),
                                    np.zeros(6))
    assert near.damped and near.rank == 6 and "near a singularity" in near.reason
    assert 0.0 < near.damping < singular.damping


def test_a_joint_that_moves_no_mass_needs_an_armature():
    from test_dynamics import two_link_urdf

    model = Model.from_urdf(two_link_urdf(1.0, 1.0, 0.0, 0.0))  # massless links: D = 0
    with pytest.raises(ValueError, match="^mass_matrix: D.q. . diag.armature. is not positive "
                                         "definite"):
        task_space.task_dynamics(model, np.zeros(2), np.zeros(2))
    result = task_space.task_dynamics(model, np.zeros(2), np.zeros(2), armature=[0.5, 0.25])
    assert result.damped and "the chain has 2 joints" in result.reason
    J = result.jacobian
    A = J @ np.diag([2.0, 4.0]) @ J.T + result.damping ** 2 * np.eye(6)
    assert_close(A @ result.task_inertia, np.eye(6), rtol=1e-9, what="Λ, armature only")


def test_refusals():
    _, model = load_arm("panda")
    q = np.zeros(7)
    with pytest.raises(ValueError, match=r"q: expected shape \(7,\)"):
        task_space.task_dynamics(model, np.zeros(6), q)
    with pytest.raises(ValueError, match="qd: expected finite values"):
        task_space.task_dynamics(model, q, np.full(7, np.nan))
    with pytest.raises(ValueError, match="frame: expected a frame of the chain"):
        task_space.task_dynamics(model, q, q, "nowhere")
    with pytest.raises(ValueError, match="axes: expected a frame of the chain"):
        task_space.task_dynamics(model, q, q, None, "nowhere")
    with pytest.raises(ValueError, match=r"singular_threshold: expected a value in \(0, 1\)"):
        task_space.task_dynamics(model, q, q, singular_threshold=0.0)


# --- ellipsoids ----------------------------------------------------------------------------


@pytest.mark.parametrize("columns", [7, 3, 2])
def test_ellipsoids_are_the_singular_vectors_and_values(columns):
    rng = np.random.default_rng(columns)
    J = rng.normal(size=(3, columns))
    result = task_space.manipulability_ellipsoids(J)
    U, s, _ = np.linalg.svd(J)
    sigma = np.zeros(3)
    sigma[:s.size] = s
    R = result.rotation
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    for k in range(3):  # each axis is a singular vector, up to sign
        assert abs(abs(R[:, k] @ U[:, k]) - 1.0) < 1e-12
    np.testing.assert_allclose(result.velocity_lengths, sigma, atol=1e-12)
    # J = R Σ V'ᵀ: the rows of Rᵀ J are orthogonal with lengths σ (a reconstruction).
    np.testing.assert_allclose((R.T @ J) @ (R.T @ J).T, np.diag(sigma ** 2), atol=1e-12)
    expected_force = np.minimum(np.where(sigma > 1e-14, 1.0 / np.maximum(sigma, 1e-300), np.inf),
                                1e3 / sigma[0])
    np.testing.assert_allclose(result.force_lengths, expected_force, rtol=1e-12)
    np.testing.assert_array_equal(result.capped, [False, False, columns < 3])


def test_ellipsoids_worked_by_hand():
    # J = diag(2, 0.5, 0) rows: axes x, y, z; lengths 2, 0.5, 0; force 0.5, 2, cap 1e3/2.
    J = np.diag([2.0, 0.5, 0.0])
    result = task_space.manipulability_ellipsoids(J)
    np.testing.assert_allclose(np.abs(result.rotation), np.eye(3), atol=1e-15)
    np.testing.assert_allclose(result.velocity_lengths, [2.0, 0.5, 0.0])
    np.testing.assert_allclose(result.force_lengths, [0.5, 2.0, 500.0])
    np.testing.assert_array_equal(result.capped, [False, False, True])
    zero = task_space.manipulability_ellipsoids(np.zeros((3, 4)), force_cap_ratio=50.0)
    np.testing.assert_allclose(zero.force_lengths, [50.0] * 3)
    with pytest.raises(ValueError, match=r"J_linear: expected shape \(3, n\)"):
        task_space.manipulability_ellipsoids(np.zeros((6, 4)))
    with pytest.raises(ValueError, match="force_cap_ratio: expected a finite value > 1"):
        task_space.manipulability_ellipsoids(J, force_cap_ratio=1.0)
