"""An arm simulated by MuJoCo from its URDF: an independent simulator for the tests.

MuJoCo (PyPI ``mujoco``, a test dependency only) parses the same URDF text the library's
:class:`~manip_dynamics.model.Model` is built from, with its own parser, its own
inertia handling and its own dynamics (``mj_inverse``, ``mj_step``): what the estimators,
the identification and the retiming are checked against, never their own equations run
backwards.

Prepared for a like-for-like comparison (:func:`mujoco_urdf`):

* visuals and collisions are dropped (meshes behind ``package://`` URIs do not resolve,
  and contacts are not part of these tests);
* joints off the chain (a gripper's fingers) are made fixed: the library lumps them in at
  q = 0, so MuJoCo holds them there too;
* fixed links are not fused (``fusestatic="false"``), inertias are not "balanced";
* optional extras: a payload (a link fixed to a chain frame carrying mass, centre of mass and
  inertia), per-joint viscous damping and dry friction (``frictionloss``, a soft constraint
  in MuJoCo, not a tanh), armature; the URDF's own ``<dynamics damping>`` is zeroed unless
  damping is given;
* gravity is the library's default, (0, 0, -9.80665) m/s².

Units and frames: joint vectors in the Model's joint order [rad, m, rad/s, m/s, N·m, N];
time [s]. Example::

    arm = MujocoArm(xml, model, payload=("panda_hand", 1.5, (0.02, -0.01, 0.08), I))
    tau = arm.inverse(q, qd, qdd)          # mj_inverse, chain order
    run = arm.track(t, q_ref, qd_ref, tau_ff, kp=..., kd=...)
"""

import re
from typing import NamedTuple, Optional, Sequence

import mujoco
import numpy as np

from manip_dynamics.dynamics import DEFAULT_GRAVITY

__all__ = ["mujoco_urdf", "MujocoArm", "TrackingRun"]

PAYLOAD_LINK = "test_payload"


def _strip(xml):
    return re.sub(r"<(visual|collision)\b.*?</\1>|<(visual|collision)\b[^>]*/>", "", xml,
                  flags=re.S)


def mujoco_urdf(xml, chain_joints, payload=None):
    """Return URDF text MuJoCo loads like the library does (see the module docstring).

    Args:
        xml: the URDF text.
        chain_joints: names of the chain's moving joints (kept moving); every other moving
            joint becomes fixed.
        payload: None, or (frame, mass [kg], com (3,) [m] in frame coordinates, inertia
            (3, 3) about the com in frame axes [kg m²]): a link fixed to ``frame``.

    """
    text = _strip(xml)

    def fix(match):
        tag = match.group(0)
        name = re.search(r'name\s*=\s*"([^"]*)"', tag).group(1)
        if name in chain_joints:
            return tag
        return re.sub(r'type\s*=\s*"(revolute|continuous|prismatic)"', 'type="fixed"', tag)

    text = re.sub(r"<joint\b[^>]*>", fix, text)
    extra = ('<mujoco><compiler fusestatic="false" discardvisual="true" '
             'balanceinertia="false" angle="radian"/></mujoco>')
    if payload is not None:
        frame, mass, com, inertia = payload
        c = [float(x) for x in com]
        i = np.asarray(inertia, float).tolist()
        extra += (
            f'<link name="{PAYLOAD_LINK}"><inertial><origin xyz="{c[0]!r} {c[1]!r} {c[2]!r}" '
            f'rpy="0 0 0"/><mass value="{float(mass)!r}"/><inertia ixx="{i[0][0]!r}" '
            f'ixy="{i[0][1]!r}" ixz="{i[0][2]!r}" iyy="{i[1][1]!r}" iyz="{i[1][2]!r}" '
            f'izz="{i[2][2]!r}"/></inertial></link>'
            f'<joint name="{PAYLOAD_LINK}_joint" type="fixed"><parent link="{frame}"/>'
            f'<child link="{PAYLOAD_LINK}"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>')
    return text.replace("</robot>", extra + "</robot>")


class TrackingRun(NamedTuple):
    """Samples of :meth:`MujocoArm.track` (chain order), one per simulator step."""

    t: np.ndarray         # (N,) [s]
    q: np.ndarray         # (N, n) positions
    qd: np.ndarray        # (N, n) velocities
    tau: np.ndarray       # (N, n) applied joint torques (feed-forward + PD)
    q_ref: np.ndarray     # (N, n) reference positions at t


class MujocoArm:
    """The chain of a Model simulated by MuJoCo from the same URDF.

    Attributes:
        m, d: MuJoCo's MjModel and MjData.
        qpos, dof: (n,) int indices of the chain's joints in qpos and qvel (chain order).

    """

    def __init__(self, xml, model, *, payload=None, damping=None, frictionloss=None,
                 armature=None, timestep=0.001):
        """Load ``xml`` for the chain of ``model`` (a Model of the same URDF).

        damping, frictionloss, armature: None (zeros) or (n,) per chain joint [N·m·s/rad,
        N·m, kg m²]; payload as in :func:`mujoco_urdf`.
        """
        self.model = model
        self.m = mujoco.MjModel.from_xml_string(
            mujoco_urdf(xml, set(model.moving_names), payload))
        self.m.opt.gravity[:] = DEFAULT_GRAVITY
        self.m.opt.timestep = timestep
        names = [mujoco.mj_id2name(self.m, mujoco.mjtObj.mjOBJ_JOINT, j)
                 for j in range(self.m.njnt)]
        missing = [j for j in model.joint_names if j not in names]
        if missing or self.m.nv != model.n:
            raise ValueError(f"MuJoCo's joints {names} are not the chain {model.joint_names}")
        ids = [names.index(j) for j in model.joint_names]
        self.qpos = np.array([self.m.jnt_qposadr[i] for i in ids])
        self.dof = np.array([self.m.jnt_dofadr[i] for i in ids])
        for field, values in (("dof_damping", damping), ("dof_frictionloss", frictionloss),
                              ("dof_armature", armature)):
            target = getattr(self.m, field)
            target[:] = 0.0
            if values is not None:
                target[self.dof] = np.broadcast_to(np.asarray(values, float), (model.n,))
        self.d = mujoco.MjData(self.m)

    def set_state(self, q, qd=None):
        """Set positions (and velocities, else zero) and recompute the derived quantities."""
        self.d.qpos[self.qpos] = q
        self.d.qvel[:] = 0.0
        if qd is not None:
            self.d.qvel[self.dof] = qd
        mujoco.mj_forward(self.m, self.d)

    def inverse(self, q, qd, qdd):
        """Return the joint torques (n,) that give ``qdd`` at (q, qd): MuJoCo's mj_inverse.

        Includes the passive forces set at construction (damping; frictionloss is a
        constraint, not part of mj_inverse's smooth dynamics).
        """
        self.set_state(q, qd)
        self.d.qacc[:] = 0.0
        self.d.qacc[self.dof] = qdd
        mujoco.mj_inverse(self.m, self.d)
        return self.d.qfrc_inverse[self.dof].copy()

    def tip_position(self, body: str) -> np.ndarray:
        """Return the world position (3,) of body ``body``'s origin at the current state."""
        return self.d.xpos[mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, body)].copy()

    def step(self, tau):
        """Advance one timestep with joint torques ``tau`` (n,) applied."""
        self.d.qfrc_applied[:] = 0.0
        self.d.qfrc_applied[self.dof] = tau
        mujoco.mj_step(self.m, self.d)

    def state(self):
        """Return (q, qd) (n,) of the current state, chain order."""
        return self.d.qpos[self.qpos].copy(), self.d.qvel[self.dof].copy()

    def track(self, t, q_ref, qd_ref, tau_ff, kp, kd, duration: Optional[float] = None,
              tau_limit: Optional[Sequence[float]] = None):
        """Play a reference with feed-forward torques plus a PD, starting on the reference.

        The reference (t (N,), q_ref, qd_ref, tau_ff (N, n)) is interpolated linearly at
        each simulator step; tau = tau_ff + kp (q_ref - q) + kd (qd_ref - qd). Returns a
        :class:`TrackingRun` over ``duration`` (default t[-1]). ``tau_limit`` is not
        enforced, only carried for the caller's check.
        """
        t = np.asarray(t, float)
        self.set_state(q_ref[0], qd_ref[0])
        h = self.m.opt.timestep
        steps = int(round((t[-1] if duration is None else duration) / h)) + 1
        rows = {k: [] for k in TrackingRun._fields}
        for k in range(steps):
            now = min(k * h, t[-1])
            ref = [np.array([np.interp(now, t, column) for column in a.T])
                   for a in (q_ref, qd_ref, tau_ff)]
            q, qd = self.state()
            tau = ref[2] + kp * (ref[0] - q) + kd * (ref[1] - qd)
            for key, value in zip(TrackingRun._fields, (k * h, q, qd, tau, ref[0])):
                rows[key].append(value)
            self.step(tau)
        return TrackingRun(*(np.asarray(rows[key]) for key in TrackingRun._fields))
