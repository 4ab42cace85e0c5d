"""A physics simulation of an arm for testing estimators: Pinocchio's forward dynamics.

The arm is the chain of a :class:`~manip_dynamics.model.Model`, simulated by Pinocchio's
articulated-body algorithm (``pinocchio.aba``, with external forces ``fext``) on the same
URDF: an oracle independent of the library's dynamics. The simulated arm may carry a payload
(a body appended to a Pinocchio joint, :meth:`ArmSimulation.__init__`) that an estimator's
model does not know about, and a known wrench acts on its tip on a schedule.

Usable from tests/ and from scripts/ (put this folder on sys.path first): it imports
pinocchio (a test dependency) and ``chains`` beside it.

Units and frames: joint vectors in the Model's joint order [rad, m, rad/s, m/s, N·m, N];
the wrench F_env = [fx fy fz τx τy τz] [N, N·m] is what the ENVIRONMENT applies to the arm,
force at and torque about the tip origin, in base_link axes. Time [s].

Example::

    sim = ArmSimulation(xml, model, armature=0.1 * np.ones(model.n))
    run = sim.run(2.0, wrench=[(0.5, 1.5, [0, 0, -10, 0, 0, 0])])
    run.t, run.q, run.qd, run.tau, run.tau_ext, run.wrench   # 1 kHz samples
"""

from typing import NamedTuple

import numpy as np

from chains import PinChain

__all__ = ["ArmSimulation", "SimulationRun", "hold", "sine_trajectory", "wrench_schedule"]

G = 9.80665


class SimulationRun(NamedTuple):
    """The samples of a run, one row per sample (N of them), all in the Model's joint order.

    At sample k the arm is at (q[k], qd[k]) and its actuators apply tau[k] at that instant
    (continuous torques, linear between samples: :meth:`ArmSimulation.run`); wrench[k]
    acts from t[k] to t[k + 1].
    """

    t: np.ndarray        #: (N,) sample times [s], from 0, every dt
    q: np.ndarray        #: (N, n) joint positions
    qd: np.ndarray       #: (N, n) joint velocities
    qdd: np.ndarray      #: (N, n) joint accelerations at the sample (aba with tau[k])
    tau: np.ndarray      #: (N, n) actuator torques acting at t[k] (the effort to report)
    tau_ext: np.ndarray  #: (N, n) true external joint torques Jᵀ F_env at the sample
    wrench: np.ndarray   #: (N, 6) true F_env: environment on the tip, tip origin, base axes
    joint_names: tuple   #: the Model's joint names (for joint_states)


def hold(q):
    """Return a trajectory (t -> (q_d, qd_d)) that holds ``q``."""
    q = np.array(q, dtype=float)
    zero = np.zeros_like(q)
    return lambda t: (q, zero)


def sine_trajectory(q0, amplitude, frequency):
    """Return the trajectory q_d(t) = q0 + A sin(2π f t) (per joint A, one f [Hz])."""
    q0, amplitude = np.array(q0, dtype=float), np.asarray(amplitude, dtype=float)
    w = 2.0 * np.pi * frequency
    return lambda t: (q0 + amplitude * np.sin(w * t), amplitude * w * np.cos(w * t))


def wrench_schedule(segments):
    """Return F_env(t) (6,) from segments [(t_on, t_off, wrench (6,)), ...], summed where on.

    A segment acts for t_on <= t < t_off.
    """
    segments = [(float(a), float(b), np.asarray(w, dtype=float)) for a, b, w in segments]

    def wrench(t):
        total = np.zeros(6)
        for t_on, t_off, w in segments:
            if t_on <= t < t_off:
                total = total + w
        return total
    return wrench


class ArmSimulation:
    """The arm of a Model, simulated by Pinocchio, under PD + gravity compensation.

    Args:
        xml: the URDF text the model was built from.
        model: the chain (no mimic joints).
        armature: (n,) actuator inertia [kg·m² or kg] of the simulated arm; None = zeros.
        gravity: (3,) [m/s²] in base axes.
        payload: None, or (frame, mass, com (3,), inertia about com (3, 3)) in that
            frame's coordinates and axes: a body the simulated arm carries (appended to the
            Pinocchio joint the frame moves with, at the frame's placement).

    The controller's command τ = g₀(q) + K_p (q_d − q) + K_d (q̇_d − q̇) uses the gravity g₀
    of the arm WITHOUT payload (it does not know the load), with per-joint gains from the
    diagonal of the mass matrix at the first state: K_p = ω² M_ii, K_d = 2 ζ ω M_ii.
    """

    def __init__(self, xml, model, armature=None, gravity=(0.0, 0.0, -G), payload=None):
        """Build the Pinocchio model of the simulated arm (and the controller's, bare)."""
        import pinocchio as pin

        if model.n != model.n_moving:
            raise ValueError("ArmSimulation: chains with mimic joints are not supported")
        self.pin, self.model = pin, model
        self.chain = PinChain(xml, model)
        self.bare = PinChain(xml, model)  # the controller's model: no payload
        base = self.chain.world_pose(np.zeros(model.n), model.base_link)
        self.base_rotation = base[:3, :3]
        self.gravity = np.asarray(gravity, dtype=float)
        self.armature = np.zeros(model.n) if armature is None else np.asarray(armature, float)
        for chain in (self.chain, self.bare):
            chain.pin_model.gravity.linear = self.base_rotation @ self.gravity
            moving_armature = np.zeros(chain.pin_model.nv)
            moving_armature[chain.cols] = self.armature
            chain.pin_model.armature = moving_armature
        if payload is not None:
            frame, mass, com, inertia = payload
            pm = self.chain.pin_model
            fid = pm.getFrameId(frame or model.tip_link, pin.FrameType.BODY)
            placed = pm.frames[fid]
            body = pin.Inertia(float(mass), np.asarray(com, dtype=float),
                               np.asarray(inertia, dtype=float))
            pm.appendBodyToJoint(placed.parentJoint, body, placed.placement)
        self.data = self.chain.pin_model.createData()
        self.bare_data = self.bare.pin_model.createData()
        pm = self.chain.pin_model
        self.tip_id = pm.getFrameId(model.tip_link, pin.FrameType.BODY)
        self.tip_joint = pm.frames[self.tip_id].parentJoint
        self.tip_name = model.tip_link

    # --- physics -----------------------------------------------------------------------

    def _pin_tau(self, tau):
        out = np.zeros(self.chain.pin_model.nv)
        out[self.chain.cols] = tau
        return out

    def _fext(self, pq, wrench):
        """Return Pinocchio's fext (joint frames) and Jᵀ F for F_env at the tip (base axes)."""
        pin, pm, data = self.pin, self.chain.pin_model, self.data
        pin.forwardKinematics(pm, data, pq)
        pin.updateFramePlacements(pm, data)
        f_world = self.base_rotation @ wrench[:3]
        m_world = self.base_rotation @ wrench[3:]
        tip = data.oMf[self.tip_id].translation
        # The same wrench as a force at the world origin, then in the tip joint's frame.
        at_origin = pin.Force(f_world, m_world + np.cross(tip, f_world))
        fext = pin.StdVec_Force()
        for _ in range(pm.njoints):
            fext.append(pin.Force.Zero())
        fext[self.tip_joint] = data.oMi[self.tip_joint].actInv(at_origin)
        J = pin.computeFrameJacobian(pm, data, pq, self.tip_id, pin.LOCAL_WORLD_ALIGNED)
        tau_ext = self.chain.columns(J).T @ np.concatenate([f_world, m_world])
        return fext, tau_ext

    def acceleration(self, q, qd, tau, wrench):
        """Return (q̈ (n,), Jᵀ F (n,)) of the simulated arm at (q, q̇) under τ and F_env."""
        pq = self.chain.q(q)
        fext, tau_ext = self._fext(pq, wrench)
        qdd = self.pin.aba(self.chain.pin_model, self.data, pq, self.chain.v(qd),
                           self._pin_tau(tau), fext)
        return np.asarray(qdd)[self.chain.cols], tau_ext

    def controller_gravity(self, q):
        """Return g₀(q) (n,): gravity torques of the arm without payload (Pinocchio)."""
        g = self.pin.computeGeneralizedGravity(self.bare.pin_model, self.bare_data,
                                               self.bare.q(q))
        return np.asarray(g)[self.bare.cols]

    def gravity_torques(self, q):
        """Return g(q) (n,) of the simulated arm, payload included (Pinocchio)."""
        g = self.pin.computeGeneralizedGravity(self.chain.pin_model, self.data, self.chain.q(q))
        return np.asarray(g)[self.chain.cols]

    def mass_matrix(self, q):
        """Return M(q) + diag(armature) (n, n) of the simulated arm (Pinocchio crba)."""
        M = np.asarray(self.pin.crba(self.chain.pin_model, self.data, self.chain.q(q)))
        M = np.triu(M) + np.triu(M, 1).T
        return M[np.ix_(self.chain.cols, self.chain.cols)]

    # --- a run -------------------------------------------------------------------------

    def start_pose(self):
        """Return the default start (n,): mid-range of finite limits (0 else), + 0.3 rad.

        Clipped into the limits; off zero so that no joint sits at a symmetric pose.
        """
        model = self.model
        bounded = np.isfinite(model.lower) & np.isfinite(model.upper)
        middle = 0.5 * (np.where(bounded, model.lower, 0.0) +
                        np.where(bounded, model.upper, 0.0))
        return np.clip(middle + 0.3, model.lower, model.upper)

    def run(self, duration, dt=1e-3, q0=None, trajectory=None, wrench=(), omega=20.0,
            zeta=1.0):
        """Simulate ``duration`` [s] from rest at q0; return a :class:`SimulationRun`.

        Args:
            duration: [s]; samples at 0, dt, 2 dt, ... below duration.
            dt: sample and control period [s] (1e-3: 1 kHz).
            q0: (n,) start (at rest); None = :meth:`start_pose`.
            trajectory: t -> (q_d, q̇_d); None = :func:`hold` q0.
            wrench: F_env(t) -> (6,), or segments for :func:`wrench_schedule`.
            omega, zeta: the PD's natural frequency [rad/s] and damping ratio.

        The actuators: the torque is continuous, piecewise linear in time; it ramps from its
        value at t[k] to the command computed at t[k] by t[k + 1] (a one-period lag, as a
        current loop gives). ``tau[k]`` is the torque acting at t[k], as a driver measures
        it. Integration: classical Runge-Kutta 4 over each period on that ramp, F_env held
        (fixed in base axes, at the moving tip origin, within the step).
        """
        model = self.model
        q = self.start_pose() if q0 is None else np.array(q0, dtype=float)
        qd = np.zeros(model.n)
        trajectory = trajectory or hold(q)
        wrench_of = wrench if callable(wrench) else wrench_schedule(wrench)
        diagonal = np.diag(self.mass_matrix(q))
        kp, kd = omega ** 2 * diagonal, 2.0 * zeta * omega * diagonal
        steps = int(round(duration / dt))
        out = {key: np.empty((steps, model.n)) for key in ("q", "qd", "qdd", "tau", "tau_ext")}
        wrenches = np.empty((steps, 6))
        applied = None
        for k in range(steps):
            t = k * dt
            q_d, qd_d = trajectory(t)
            command = self.controller_gravity(q) + kp * (q_d - q) + kd * (qd_d - qd)
            applied = command if applied is None else applied  # no jump at the start
            middle = 0.5 * (applied + command)
            F = wrench_of(t)
            a1, tau_ext = self.acceleration(q, qd, applied, F)
            out["q"][k], out["qd"][k], out["qdd"][k] = q, qd, a1
            out["tau"][k], out["tau_ext"][k], wrenches[k] = applied, tau_ext, F
            v1 = qd
            a2, _ = self.acceleration(q + 0.5 * dt * v1, qd + 0.5 * dt * a1, middle, F)
            v2 = qd + 0.5 * dt * a1
            a3, _ = self.acceleration(q + 0.5 * dt * v2, qd + 0.5 * dt * a2, middle, F)
            v3 = qd + 0.5 * dt * a2
            a4, _ = self.acceleration(q + dt * v3, qd + dt * a3, command, F)
            applied = command
            v4 = qd + dt * a3
            q = q + dt / 6.0 * (v1 + 2.0 * v2 + 2.0 * v3 + v4)
            qd = qd + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return SimulationRun(np.arange(steps) * dt, out["q"], out["qd"], out["qdd"], out["tau"],
                             out["tau_ext"], wrenches, tuple(model.joint_names))
