"""External joint torques, the tip wrench and contact, from joint_states: a momentum observer.

The generalized-momentum observer (De Luca & Mattone 2005; Haddadin, De Luca &
Albu-Schäffer 2017, "Robot collisions: a survey"). With the generalized momentum
p = (D(q) + I_a) q̇ and the arm's dynamics (D + I_a) q̈ + C(q, q̇) q̇ + g(q) = τ + τ_ext,
Ḋ = C + Cᵀ gives ṗ = τ + Cᵀ(q, q̇) q̇ − g(q) + τ_ext, so the residual

    r(t) = K_O (p(t) − p(0) − ∫₀ᵗ (τ + Cᵀ q̇ − g + r) ds)

obeys ṙ = K_O (τ_ext − r): a first-order low pass of the external joint torques with time
constant 1/K_O [s], from q, q̇ and the applied torques τ only (no acceleration is
differentiated). τ_ext are the joint torques that forces of the environment exert on the arm
[N·m or N]; for a wrench F_env on the tip (environment on arm, at the tip origin, base
axes) τ_ext = Jᵀ F_env with J the base-axes Jacobian of the tip origin.

Discretisation (what :meth:`MomentumObserver.update` computes). Between two samples at
t_{k−1} and t_k (Δt = t_k − t_{k−1} from the stamps) the input of the low pass,
u = ṗ − β with β = τ + Cᵀ q̇ − g, is taken at its mean over the step,

    ū_k = (p_k − p_{k−1}) / Δt − (β_k + β_{k−1}) / 2        (β by the trapezoidal rule),

and the low pass is solved exactly for that constant input:

    r_k = e^{−K_O Δt} r_{k−1} + (1 − e^{−K_O Δt}) ū_k.

The trapezoid takes τ (the effort: the torque acting at each stamp) as linear between
samples: exact for continuous actuator torques; where a driver reports a torque held over
the step that follows its stamp, the input is off by half a step's change of τ (a bias of
about τ̇ Δt / 2 while the torque changes fast). For K_O Δt → 0 this is the continuous
observer; unlike the forward-Euler form of the
integral (r_k = r_{k−1} + K_O Δt (ū_k − r_{k−1}), which diverges for K_O Δt > 2) it is
stable for every step, so dropped messages (longer steps) cost accuracy, never stability.

Stamp rules. A step is *outlying* when it is negative (the stamp goes backwards), longer
than ``max_gap`` (0.1 s), or longer than :data:`OUTLIER_FACTOR` (5) times the median of the
last :data:`STEPS_KEPT` (15) accepted steps (once 3 are known). An outlying sample is held,
not used: :meth:`MomentumObserver.update` returns the last r. The next sample decides:

* its step from the last accepted sample is not outlying: the held one was a single bad
  stamp (one 50 ms early or late among 1 ms steps) and is dropped (``skipped`` counts it);
* its step from the held sample is not outlying: the jump was real (a pause, a replay
  from an earlier time). The observer restarts at the held sample if its step was
  negative or above ``max_gap``, else integrates it (a real step of a few missed
  messages), then takes this one;
* neither: it restarts at this sample.

Restarts (r = 0 and p(0) := p at that sample): the first message, a confirmed jump
backwards or beyond ``max_gap`` as above, and :meth:`MomentumObserver.reset`, which the
owner calls when the model, gravity, actuator inertia or payload change (a new observer
does the same). A message with the previous stamp adds nothing (Δt = 0) and returns the
last r. Friction is not modelled: it appears in r.

Contact (:class:`ContactDetector`): |r_i| above its threshold for some joint. A change of
the state needs evidence: the new state in :data:`DEBOUNCE_SAMPLES` (3) consecutive samples
spanning at least :data:`DEBOUNCE_TIME` (0.02 s = 1/K_O at the default gain) of stamps; a
shorter burst (one bad step, one outlier) changes nothing. (The node's rule for a contact
that cannot be estimated, no effort, stale or stuck stamps, is in
:mod:`manip_dynamics.ros.joint_states` and docs/node.md.)
"""

import math

import numpy as np

from . import dynamics, kernels
from .array_types import ArrayLike, FloatArray
from .checks import fixed_shape, joint_vector, nonnegative_number
from .kinematics import joint_rates
from .model import Model

__all__ = ["MomentumObserver", "external_wrench", "wrench_in_axes", "ContactDetector",
           "DEFAULT_GAIN", "DEFAULT_WRENCH_DAMPING", "MAX_GAP", "OUTLIER_FACTOR",
           "STEPS_KEPT", "DEBOUNCE_SAMPLES", "DEBOUNCE_TIME"]

#: Default observer gain K_O [1/s]: time constant 20 ms.
DEFAULT_GAIN = 50.0
#: A stamp gap above this [s] restarts the observer.
MAX_GAP = 0.1
#: A step longer than this times the median of the recent steps is outlying.
OUTLIER_FACTOR = 5.0
#: How many accepted steps the median is taken over.
STEPS_KEPT = 15
#: A contact change needs the new state in this many consecutive samples ...
DEBOUNCE_SAMPLES = 3
#: ... spanning at least this long [s] of stamps.
DEBOUNCE_TIME = 0.02
#: Damping λ of the least squares on Jᵀ (units of J's entries).
DEFAULT_WRENCH_DAMPING = 1e-3


class MomentumObserver:
    """The discrete momentum observer of one chain (see the module docstring).

    Args:
        model: the chain (with its payload, if the arm carries one: a
            :func:`~.payload.with_payload` model).
        gain: K_O >= 0 [1/s]; 0 turns the estimator off (:meth:`update` returns zeros and
            computes nothing).
        gravity: (3,) [m/s²] in base axes.
        armature: (n,) actuator inertia I_a >= 0 [kg·m² or kg]; None = zeros.
        max_gap: stamp gap [s] above which the observer restarts.

    The arguments are fixed for the observer's life: for another model, gravity, armature
    or payload make a new observer (or :meth:`reset` one built with them).

    Attributes:
        residual: (n,) the last r [N·m or N] (zeros after a restart).
        restarts: how many times it restarted after its first message (stamp rules and
            :meth:`reset` calls).
        skipped: how many single outlying stamps it dropped.

    Raises:
        ValueError: a gain or max_gap that is negative or not finite, bad gravity or
            armature (named).

    """

    def __init__(self, model: Model, gain: float = DEFAULT_GAIN,
                 gravity: ArrayLike = dynamics.DEFAULT_GRAVITY,
                 armature: ArrayLike | None = None, max_gap: float = MAX_GAP) -> None:
        """Check and keep the arguments; the observer starts at its first update."""
        self.model = model
        self.gain = nonnegative_number(gain, "gain")
        self.max_gap = nonnegative_number(max_gap, "max_gap")
        self.gravity = fixed_shape(gravity, (3,), "gravity")
        if armature is None:
            armature = np.zeros(model.n)
        self.armature = fixed_shape(armature, (model.n,), "armature")
        if model.n and self.armature.min() < 0.0:
            raise ValueError(f"armature: expected values >= 0, got {self.armature.tolist()}")
        n = model.n
        self._kernel_gravity, self._kernel_armature = (
            np.array(self.gravity), np.array(self.armature))
        self._buffers = (np.zeros((1, n)), np.zeros((1, n)), np.empty((1, n, n)),
                         np.empty((1, n, n)), np.empty((1, n)))
        self.reset()

    @property
    def enabled(self) -> bool:
        """False when the gain is 0 (the estimator is off)."""
        return self.gain > 0.0

    def reset(self) -> None:
        """Restart: the next :meth:`update` sets r = 0 and takes its momentum as p(0)."""
        self._stamp: float | None = None
        self._momentum: FloatArray | None = None
        self._beta: FloatArray | None = None
        self._held: tuple | None = None      # (stamp, momentum, beta) of an outlying sample
        self._steps: list[float] = []        # the last accepted steps [s]
        self.skipped = getattr(self, "skipped", 0)
        self.residual = np.zeros(self.model.n)
        self.restarts = getattr(self, "restarts", -1) + 1

    def update(self, stamp: float, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> FloatArray:
        """Take one joint state; return r (n,), the external joint torques [N·m or N].

        Args:
            stamp: the message's time [s] (header stamp, not the arrival time).
            q, qd: (n,) joint positions and velocities, chain order.
            tau: (n,) the torques [N·m] or forces [N] the actuators apply (joint_states
                effort).

        Returns a new array (r at this stamp; zeros at a restart or when disabled).

        Raises:
            ValueError: a stamp that is not finite, arrays of the wrong shape or not
                finite (named q, qd, tau); the observer's state is then unchanged.

        """
        model = self.model
        if not self.enabled:
            return np.zeros(model.n)
        stamp = float(stamp)
        if not math.isfinite(stamp):
            raise ValueError(f"stamp: expected a finite time [s], got {stamp!r}")
        q = joint_vector(q, model.n, "q", allow_batch=False)
        qd = joint_vector(qd, model.n, "qd", allow_batch=False)
        tau = joint_vector(tau, model.n, "tau", allow_batch=False)
        last = self._stamp
        if stamp == last or (self._held is not None and stamp == self._held[0]):
            return self.residual.copy()
        # The three kernels straight on preallocated (1, ...) buffers: the arguments are
        # checked above, so dynamics' public functions would only check them again.
        Q, QD, D, C, g = self._buffers
        Q[0], QD[0] = q, qd
        kernels.mass_matrix_batch(model.kernel_model, model.workspace, Q,
                                  self._kernel_armature, D)
        kernels.coriolis_matrix_batch(model.kernel_model, model.workspace, Q, QD, C)
        kernels.gravity_torques_batch(model.kernel_model, model.workspace, Q,
                                      self._kernel_gravity, g)
        momentum = D[0] @ qd
        beta = tau + qd @ C[0] - g[0]
        if last is None:
            self._restart(stamp, momentum, beta)
            return self.residual.copy()
        held, self._held = self._held, None
        if not self._outlying(stamp - last):
            if held is not None:
                self.skipped += 1  # a single bad stamp
            self._step(stamp, momentum, beta)
        elif held is not None and stamp > held[0] and not self._outlying(stamp - held[0]):
            if held[0] < last or held[0] - last > self.max_gap:
                self._restart(*held)  # a real jump: start over from the held sample
                self.restarts += 1
            else:
                self._step(*held)     # a real long step
            self._step(stamp, momentum, beta)
        elif held is not None:
            self._restart(stamp, momentum, beta)  # consistent with nothing: start over
            self.restarts += 1
        else:
            self._held = (stamp, momentum, beta)  # wait for the next sample to decide
        return self.residual.copy()

    def _outlying(self, dt: float) -> bool:
        """Whether a step dt [s] is outlying (see the module docstring)."""
        if dt < 0.0 or dt > self.max_gap:
            return True
        steps = self._steps
        # The upper median (a sort of <= 15 floats costs less than numpy's call overhead).
        return len(steps) >= 3 and dt > OUTLIER_FACTOR * sorted(steps)[len(steps) // 2]

    def _restart(self, stamp: float, momentum: FloatArray, beta: FloatArray) -> None:
        """Take this sample as p(0): r = 0."""
        self.residual = np.zeros(self.model.n)
        self._steps = []
        self._stamp, self._momentum, self._beta = stamp, momentum, beta

    def _step(self, stamp: float, momentum: FloatArray, beta: FloatArray) -> None:
        """Integrate the step from the last accepted sample to this one (dt > 0)."""
        last, last_momentum, last_beta = self._stamp, self._momentum, self._beta
        assert last is not None and last_momentum is not None and last_beta is not None
        dt = stamp - last
        decay = math.exp(-self.gain * dt)
        mean_input = (momentum - last_momentum) / dt - 0.5 * (beta + last_beta)
        self.residual = decay * self.residual + (1.0 - decay) * mean_input
        self._steps.append(dt)
        if len(self._steps) > STEPS_KEPT:
            del self._steps[0]
        self._stamp, self._momentum, self._beta = stamp, momentum, beta


def external_wrench(J_base: ArrayLike, r: ArrayLike,
                    damping: float = DEFAULT_WRENCH_DAMPING) -> FloatArray:
    """Return F (6,) [fx fy fz τx τy τz] [N, N·m] with Jᵀ F ≈ r, by damped least squares.

    F is the wrench the environment applies to the frame of ``J_base`` (the tip), force at
    and torque about its origin, in base axes, from the external joint torques r (n,)
    (:meth:`MomentumObserver.update`):

        F = argmin |Jᵀ F − r|² + λ² |F|² = J (JᵀJ + λ² 1)⁻¹ r,

    through the SVD of Jᵀ (:func:`~.kinematics.joint_rates` on Jᵀ). With fewer than 6
    joints Jᵀ F = r has many solutions: this is the one of minimum norm (in range(J));
    with more than 6 it is the least-squares fit. Sign: the environment's wrench on the
    arm. The wrench the tip applies to the environment (``dynamics.rnea``'s ``wrench``) is
    −F.

    Args:
        J_base: (6, n) Jacobian of the tip origin, rows in base axes.
        r: (n,) external joint torques [N·m or N].
        damping: λ >= 0 (units of J's entries); 0 = the pseudo-inverse.

    """
    J = fixed_shape(J_base, np.shape(J_base), "J_base")
    if J.ndim != 2 or J.shape[0] != 6:
        raise ValueError(f"J_base: expected shape (6, n), got shape {J.shape}")
    r = fixed_shape(r, (J.shape[1],), "r")
    return joint_rates(J.T, r, damping).velocities


def wrench_in_axes(wrench: ArrayLike, rotation: ArrayLike) -> FloatArray:
    """Return the wrench (6,) in other axes: [Rᵀ f; Rᵀ m], same point of application.

    ``rotation`` (3, 3) is R, the target axes in the axes ``wrench`` is given in (for the
    tip: the rotation of the tip pose in base, so base axes → tip axes). Only the axes
    change, because the point (the tip origin) stays the same.
    """
    wrench = fixed_shape(wrench, (6,), "wrench")
    R = fixed_shape(rotation, (3, 3), "rotation")
    return np.concatenate((wrench[:3] @ R, wrench[3:] @ R))


class ContactDetector:
    """Contact while any |r_i| exceeds its threshold, debounced (see the module docstring).

    Args:
        thresholds: [] (no contact detection: never in contact), one value for every joint,
            or n values (chain order) [N·m or N], each finite and >= 0.
        n: number of joints.
        what: the name used in messages (the node's parameter name).
        samples: consecutive samples (>= 1) of the new state a change needs.
        duration: the stamps of those samples span at least this [s] (>= 0).

    ``samples=1, duration=0`` switches on every sample.
    """

    def __init__(self, thresholds: ArrayLike, n: int, what: str = "contact_threshold",
                 samples: int = DEBOUNCE_SAMPLES, duration: float = DEBOUNCE_TIME) -> None:
        """Check the thresholds and start out of contact."""
        try:
            values = np.atleast_1d(np.asarray(thresholds, dtype=np.float64)).ravel()
        except (TypeError, ValueError):
            raise ValueError(f"{what}: expected numbers, got {thresholds!r}") from None
        if values.size not in (0, 1, n):
            raise ValueError(f"{what}: expected no value, one value or {n} (one per joint), "
                             f"got {values.size}")
        for i, value in enumerate(values.tolist()):
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{what}[{i}]: expected a finite value >= 0, got {value!r}")
        if int(samples) != samples or samples < 1:
            raise ValueError(f"samples: expected an integer >= 1, got {samples!r}")
        self.samples = int(samples)
        self.duration = nonnegative_number(duration, "duration")
        self.thresholds = np.broadcast_to(values, (n,)).copy() if values.size else None
        self.in_contact = False
        self._evidence: list[float] = []  # stamps of the consecutive samples against the state

    @property
    def enabled(self) -> bool:
        """False without thresholds (no contact detection)."""
        return self.thresholds is not None

    def reset(self) -> None:
        """Out of contact, no evidence kept."""
        self.in_contact = False
        self._evidence = []

    def update(self, r: ArrayLike, stamp: float | None = None) -> tuple[bool, bool]:
        """Take r (n,) at ``stamp`` [s]; return (in_contact, changed) after the debounce.

        Without a stamp only the sample count of the debounce applies (give stamps always
        or never).
        """
        if self.thresholds is None:
            return False, False
        now = bool((np.abs(r) > self.thresholds).any())
        if now == self.in_contact:
            self._evidence = []
            return now, False
        evidence = self._evidence
        evidence.append(0.0 if stamp is None else float(stamp))
        span = math.inf if stamp is None else evidence[-1] - evidence[0]
        if len(evidence) < self.samples or span < self.duration:
            return self.in_contact, False
        self.in_contact, self._evidence = now, []
        return now, True
