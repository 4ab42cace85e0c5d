"""Shared test helpers: real arms, a Pinocchio oracle on the same chain, random URDF chains.

Used by the kinematics and the dynamics tests. Pinocchio is a test oracle only; the library
never imports it.

* :func:`robots_dir`, :data:`ARMS`, :func:`load_arm`: real serial arms from the PyPI package
  ``example-robot-data`` (found through site-packages, never through a fixed path).
* :class:`PinChain`: the Pinocchio model of exactly the chain of a :class:`Model`, with the
  maps from our joint vectors to Pinocchio's and the results expressed in our base_link frame.
* :func:`random_chain_urdf`: a random serial chain as URDF text (random axes, origins, joint
  types, fixed joints, a fixed camera branch, a trailing tool frame, mimic joints, inertias).
* :class:`Agreement`: comparisons of one quantity of one robot over many configurations,
  judged together, so that a failure names robot, quantity and every failing configuration.

Conventions are the library's: rows [dx dy dz δx δy δz] (linear, then angular), poses 4x4 in
base_link, lengths in m, angles in rad.
"""

import glob
import os
import pathlib
import sysconfig

import numpy as np

from manip_dynamics.model import Model

#: Where example-robot-data keeps its robots, below an installation prefix of site-packages.
_ROBOTS_GLOB = os.path.join("cmeel.prefix", "share", "example-robot-data", "robots")

#: name -> (URDF path relative to robots_dir(), base_link, tip_link)
ARMS = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_link0", "panda_hand"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "base_link", "tool0"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "base_link", "tool0"),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_base", "link_eef"),
    "z1": ("z1_description/urdf/z1.urdf", "link00", "gripperStator"),
    "so100": ("so_arm_description/urdf/so100.urdf", "base", "gripper"),
}

#: Link names of every chain made by random_chain_urdf.
RANDOM_BASE = "base_link"
RANDOM_TIP = "tool"
RANDOM_CAMERA = "camera_link"


def robots_dir():
    """Return the ``robots`` folder of example-robot-data (a pathlib.Path).

    Searched below every site-packages folder of this interpreter (purelib, platlib and
    sys.path entries). Raises RuntimeError if it is missing: the arms are a required test
    input, a skipped test would hide the missing dependency.
    """
    import sys

    roots = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    roots.update(p for p in sys.path if p.endswith("site-packages"))
    for root in sorted(roots):
        for found in glob.glob(os.path.join(root, _ROBOTS_GLOB)):
            if os.path.isdir(found):
                return pathlib.Path(found)
    raise RuntimeError(f"example-robot-data not found: no {_ROBOTS_GLOB} below {sorted(roots)}; "
                       f"install the test requirements (pip install example-robot-data)")


def arm_xml(name):
    """Return the URDF text of arm ``name`` (a key of :data:`ARMS`)."""
    path = robots_dir() / ARMS[name][0]
    return path.read_text()


def load_arm(name):
    """Return (xml, model): the URDF text of arm ``name`` and its Model base -> tip."""
    _, base, tip = ARMS[name]
    xml = arm_xml(name)
    return xml, Model.from_urdf(xml, base_link=base, tip_link=tip)


def _homogeneous(se3):
    """Return a Pinocchio SE3 as a 4x4 numpy array."""
    return np.array(se3.homogeneous, dtype=float)


def _rotate_rows(rotation_t, J):
    """Apply blockdiag(Rᵀ, Rᵀ) to the rows of a (6, ...) array."""
    return np.concatenate([rotation_t @ J[:3], rotation_t @ J[3:]], axis=0)


def _rename_clashing_joints(xml):
    """Return (xml, {old: new}) with joints renamed that share their name with a link.

    Pinocchio's buildReducedModel cannot tell a joint frame from a body frame of the same name
    (so100 has a link and a joint called "gripper"); only the names change, and mimic
    references follow.
    """
    from lxml import etree

    root = etree.fromstring(xml.encode() if isinstance(xml, str) else xml)
    links = {link.get("name") for link in root.findall("link")}
    renamed = {}
    for joint in root.findall("joint"):
        name = joint.get("name")
        if name in links:
            renamed[name] = name + "__joint"
            joint.set("name", renamed[name])
    if not renamed:
        return xml, renamed
    for mimic in root.iter("mimic"):
        if mimic.get("joint") in renamed:
            mimic.set("joint", renamed[mimic.get("joint")])
    return etree.tostring(root, encoding="unicode"), renamed


class PinChain:
    """Pinocchio's model of exactly the chain of a :class:`Model`, as a test oracle.

    The reduced Pinocchio model keeps the moving joints of the chain (``model.moving_names``:
    the joint variables ``model.joint_names`` plus, if any, the chain's mimic joints, which
    Pinocchio's URDF parser reads as ordinary joints) and locks every other joint at
    Pinocchio's neutral configuration. Mimic couplings are applied by :meth:`q` / :meth:`v`
    and :meth:`columns` (through ``model.selection``), so every result below is per joint
    variable, in our joint order.

    Pinocchio's world is the URDF root; results are expressed in our base_link frame (its
    pose in Pinocchio's world is constant, the joints above it are locked).

    Attributes:
        model: our Model.
        pin_model, pin_data: the reduced Pinocchio model and a data for it.
        cols: (n,) Pinocchio v index of each of our joint variables (model.joint_names).
        moving_cols: (n_moving,) Pinocchio v index of each moving joint (model.moving_names).

    """

    def __init__(self, xml, model):
        """Build the reduced Pinocchio model of ``model``'s chain from the URDF text ``xml``."""
        import pinocchio as pin

        self.pin = pin
        self.model = model
        xml, renamed = _rename_clashing_joints(xml)
        full = pin.buildModelFromXML(xml)
        keep = {renamed.get(name, name) for name in model.moving_names}
        lock = [full.getJointId(name) for name in list(full.names)[1:] if name not in keep]
        self.pin_model = pin.buildReducedModel(full, lock, pin.neutral(full))
        names = list(self.pin_model.names)[1:]
        if sorted(names) != sorted(keep):
            raise AssertionError(f"reduced Pinocchio model has joints {names}, "
                                 f"expected {sorted(keep)}")
        joints = [self.pin_model.joints[self.pin_model.getJointId(renamed.get(n, n))]
                  for n in model.moving_names]
        self._idx_q = [j.idx_q for j in joints]
        self._nq = [j.nq for j in joints]
        self.moving_cols = np.array([j.idx_v for j in joints], dtype=int)
        self.cols = np.array([self.moving_cols[model.moving_names.index(n)]
                              for n in model.joint_names], dtype=int)
        self.pin_data = self.pin_model.createData()
        self._renamed = renamed
        self._shifted = {}

    def pin_name(self, joint_name):
        """Return the name of our joint ``joint_name`` in pin_model (renamed on a clash)."""
        return self._renamed.get(joint_name, joint_name)

    # --- joint vectors -------------------------------------------------------------------

    def q(self, q):
        """Return Pinocchio's configuration (nq,) for our joint positions (n,)."""
        q = np.asarray(q, dtype=float)
        qm = q[self.model.q_index] * self.model.multiplier + self.model.offset
        out = self.pin.neutral(self.pin_model)
        for value, idx, nq in zip(qm, self._idx_q, self._nq):
            if nq == 1:
                out[idx] = value
            else:  # unbounded revolute (URDF continuous): (cos, sin)
                out[idx:idx + 2] = np.cos(value), np.sin(value)
        return out

    def v(self, v):
        """Return Pinocchio's velocity (nv,) for our joint velocities (n,), or accelerations."""
        out = np.zeros(self.pin_model.nv)
        out[self.moving_cols] = self.model.selection @ np.asarray(v, dtype=float)
        return out

    a = v

    def columns(self, J):
        """Return the (6, n) Jacobian per joint variable of a Pinocchio (6, nv) Jacobian."""
        J = np.reshape(J, (6, self.pin_model.nv))  # Pinocchio returns (6,) when nv = 1
        return J[:, self.moving_cols] @ self.model.selection

    # --- frames --------------------------------------------------------------------------

    def frame_id(self, name, point=None):
        """Return the Pinocchio frame id of link ``name``, shifted to ``point`` if given.

        point: (3,) in the link frame [m]. A shifted frame (same axes, origin at the point) is
        added to pin_model on first use; pin_data is then recreated.
        """
        pin = self.pin
        fid = self.pin_model.getFrameId(name, pin.FrameType.BODY)
        if fid >= len(self.pin_model.frames):
            raise KeyError(f"Pinocchio model has no body frame {name!r}")
        if point is None:
            return fid
        key = (name, tuple(float(x) for x in point))
        if key not in self._shifted:
            parent = self.pin_model.frames[fid]
            placement = parent.placement * pin.SE3(np.eye(3), np.asarray(point, dtype=float))
            frame = pin.Frame(f"{name}@{key[1]}", parent.parentJoint, fid, placement,
                              pin.FrameType.OP_FRAME)
            self._shifted[key] = self.pin_model.addFrame(frame)
            self.pin_data = self.pin_model.createData()
        return self._shifted[key]

    def _kinematics(self, q, v=None, a=None):
        pin = self.pin
        pq = self.q(q)
        pv = np.zeros(self.pin_model.nv) if v is None else self.v(v)
        pa = np.zeros(self.pin_model.nv) if a is None else self.a(a)
        pin.forwardKinematics(self.pin_model, self.pin_data, pq, pv, pa)
        pin.updateFramePlacements(self.pin_model, self.pin_data)
        return pq, pv

    def world_pose(self, q, name, point=None):
        """Return the (4, 4) pose of link ``name`` (origin moved to point) in Pinocchio's world."""
        fid = self.frame_id(name, point)
        self._kinematics(q)
        return _homogeneous(self.pin_data.oMf[fid])

    def base_inverse(self, q):
        """Return the (4, 4) inverse of base_link's pose in Pinocchio's world (constant)."""
        return np.linalg.inv(self.world_pose(q, self.model.base_link))

    def pose(self, q, name, point=None):
        """Return the (4, 4) pose of link ``name`` in our base_link frame at q (n,)."""
        return self.base_inverse(q) @ self.world_pose(q, name, point)

    def _to_axes(self, q, axes):
        """Return Rᵀ (3, 3): world axes -> axes of frame ``axes`` (default base_link)."""
        rotation = self.world_pose(q, axes or self.model.base_link)[:3, :3]
        return rotation.T

    def jacobian(self, q, name, point=None, axes=None):
        """Return the (6, n) Jacobian of the point (in link ``name``) with rows in ``axes`` axes.

        From Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian (velocity of the frame origin and
        angular velocity, world axes) of the (shifted) frame; axes None = base_link.
        """
        pin = self.pin
        fid = self.frame_id(name, point)
        pq, _ = self._kinematics(q)
        J = pin.computeFrameJacobian(self.pin_model, self.pin_data, pq, fid,
                                     pin.LOCAL_WORLD_ALIGNED)
        return _rotate_rows(self._to_axes(q, axes), self.columns(J))

    def jacobian_local(self, q, name, point=None):
        """Return the (6, n) Jacobian in the (shifted) frame's own axes: Pinocchio's LOCAL."""
        pin = self.pin
        fid = self.frame_id(name, point)
        pq, _ = self._kinematics(q)
        return self.columns(pin.computeFrameJacobian(self.pin_model, self.pin_data, pq, fid,
                                                     pin.LOCAL))

    def twist(self, q, v, name, point=None, axes=None):
        """Return the (6,) [v; ω] of the point from getFrameVelocity, rows in ``axes`` axes."""
        pin = self.pin
        fid = self.frame_id(name, point)
        self._kinematics(q, v)
        twist = pin.getFrameVelocity(self.pin_model, self.pin_data, fid,
                                     pin.LOCAL_WORLD_ALIGNED).vector
        return _rotate_rows(self._to_axes(q, axes), np.asarray(twist)[:, None])[:, 0]

    def jacobian_dot(self, q, v, name, point=None):
        """Return the (6, n) time derivative of :meth:`jacobian` in base axes, along v.

        Pinocchio's getFrameJacobianTimeVariation in LOCAL_WORLD_ALIGNED: the derivative of
        the world-aligned Jacobian [ṗ; ω] = J v (classical, not spatial, linear velocity),
        so that J v̇ + J̇ v is the classical acceleration [p̈; ω̇].
        """
        pin = self.pin
        fid = self.frame_id(name, point)
        pq, pv = self._kinematics(q, v)
        pin.computeJointJacobiansTimeVariation(self.pin_model, self.pin_data, pq, pv)
        J_dot = pin.getFrameJacobianTimeVariation(self.pin_model, self.pin_data, fid,
                                                  pin.LOCAL_WORLD_ALIGNED)
        return _rotate_rows(self._to_axes(q, None), self.columns(J_dot))

    def classical_acceleration(self, q, v, name, point=None, a=None):
        """Return the (6,) classical acceleration [p̈; ω̇] of the point in base axes.

        At a = None (q̈ = 0) this is the bias J̇ q̇.
        """
        pin = self.pin
        fid = self.frame_id(name, point)
        self._kinematics(q, v, a)
        acc = pin.getFrameClassicalAcceleration(self.pin_model, self.pin_data, fid,
                                                pin.LOCAL_WORLD_ALIGNED).vector
        return _rotate_rows(self._to_axes(q, None), np.asarray(acc)[:, None])[:, 0]


# --- comparisons judged together --------------------------------------------------------


def describe(values):
    """Return a short text of a joint vector or point for a failure message."""
    return np.array2string(np.asarray(values, dtype=float), precision=4, separator=", ",
                           max_line_width=1000)


class Agreement:
    """Comparisons of one quantity of one robot at many configurations, judged together.

    A test parametrized per quantity makes one Agreement(robot, quantity) and calls
    :meth:`check` for every quantity at every configuration: a check of another quantity is
    skipped without being computed (``compute`` is a callable returning (ours, reference)),
    a check of this one records a mismatch instead of raising. :meth:`verdict` then fails
    once, naming robot, quantity and each failing configuration, so the first failure does
    not hide the rest; it also fails if nothing was compared (a misspelt quantity).
    """

    def __init__(self, robot, quantity, rtol=0.0, atol=1e-9):
        """Judge ``quantity`` of ``robot`` with np.testing.assert_allclose's rtol and atol."""
        self.robot, self.quantity = robot, quantity
        self.tolerance = dict(rtol=rtol, atol=atol)
        self.compared = 0
        self.mismatches = []

    def check(self, quantity, configuration, compute, **tolerance):
        """Compare compute() = (ours, reference) if ``quantity`` is the one under test.

        configuration: text naming the state (joint values, frame, axes, point).
        tolerance: rtol / atol for this check instead of the Agreement's.
        """
        if quantity != self.quantity:
            return
        ours, reference = compute()
        self.compared += 1
        try:
            np.testing.assert_allclose(ours, reference, **{**self.tolerance, **tolerance})
        except AssertionError as error:
            detail = " ".join(line.strip() for line in str(error).splitlines()
                              if line.strip().startswith(("Max absolute", "Max relative",
                                                          "Mismatched", "(shapes")))
            self.mismatches.append(f"{configuration}: {detail}")

    def verdict(self):
        """Fail with every mismatch (robot, quantity, configuration), or if none was compared."""
        assert self.compared, f"{self.robot} {self.quantity}: nothing was compared"
        assert not self.mismatches, (
            f"{self.robot} {self.quantity}: {len(self.mismatches)} of {self.compared} "
            f"comparisons differ:\n" + "\n".join(self.mismatches[:20]))


# --- random chains ----------------------------------------------------------------------


def random_rotation(rng):
    """Return a uniformly random 3x3 rotation matrix."""
    quaternion = rng.normal(size=4)
    w, x, y, z = quaternion / np.linalg.norm(quaternion)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def random_inertia(rng):
    """Return (mass, com (3,), I (3, 3) about the com): a random physical rigid body.

    Principal moments (b+c, a+c, a+b) from positive second moments a, b, c of the mass
    distribution satisfy the triangle inequality; they are rotated by a random rotation.
    """
    mass = rng.uniform(0.1, 5.0)
    spread = rng.uniform(0.001, 0.05, size=3) * mass
    moments = np.array([spread[1] + spread[2], spread[0] + spread[2], spread[0] + spread[1]])
    rotation = random_rotation(rng)
    return mass, rng.uniform(-0.2, 0.2, size=3), rotation @ np.diag(moments) @ rotation.T


def _fmt(values):
    return " ".join(repr(float(v)) for v in values)


def _origin_xml(rng):
    xyz = rng.uniform(-0.5, 0.5, size=3)
    rpy = rng.uniform(-np.pi, np.pi, size=3)
    return f'<origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>'


def _random_axis(rng):
    """Return a nonzero axis: a random direction or a coordinate axis, often not unit length."""
    if rng.random() < 0.3:
        axis = np.zeros(3)
        axis[rng.integers(3)] = rng.choice([-1.0, 1.0])
    else:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
    return axis * (rng.uniform(0.3, 3.0) if rng.random() < 0.5 else 1.0)


def _link_xml(name, rng, inertia):
    if not inertia:
        return f'<link name="{name}"/>'
    mass, com, tensor = random_inertia(rng)
    # The inertial frame is rotated too: the tensor is given in it.
    rpy = rng.uniform(-np.pi, np.pi, size=3)
    i = tensor
    return (f'<link name="{name}"><inertial><origin xyz="{_fmt(com)}" rpy="{_fmt(rpy)}"/>'
            f'<mass value="{float(mass)!r}"/><inertia ixx="{float(i[0, 0])!r}" '
            f'ixy="{float(i[0, 1])!r}" ixz="{float(i[0, 2])!r}" iyy="{float(i[1, 1])!r}" '
            f'iyz="{float(i[1, 2])!r}" izz="{float(i[2, 2])!r}"/>'
            f'</inertial></link>')


def _fixed_xml(name, parent, child, rng):
    return (f'<joint name="{name}" type="fixed"><parent link="{parent}"/>'
            f'<child link="{child}"/>{_origin_xml(rng)}</joint>')


def random_chain_urdf(rng, n_joints, prismatic=True, fixed=True, mimic=True, inertia=True):
    """Return the URDF text of a random serial chain RANDOM_BASE -> RANDOM_TIP.

    Args:
        rng: a numpy Generator.
        n_joints: number of moving joints (mimic joints included; the first is never a mimic).
        prismatic: allow prismatic joints (else revolute and continuous only).
        fixed: sprinkle fixed joints between moving ones and add the fixed branch
            RANDOM_CAMERA (on a middle link) and the trailing fixed frame RANDOM_TIP; without
            it the tip is the last moving joint's child, named RANDOM_TIP.
        mimic: make some joints mimic an earlier joint variable (random multiplier, offset).
        inertia: give every link a random physical inertial (mass > 0, random com and inertial
            frame rotation, rotated principal moments obeying the triangle inequality); else
            links have no inertial.

    Every origin has random xyz and rpy; axes are random, nonzero, often not normalised.
    Joint names are j1, j2, ... in chain order.
    """
    parts = [_link_xml(RANDOM_BASE, rng, inertia)]
    variables = []
    parent = RANDOM_BASE
    camera_at = int(rng.integers(n_joints + 1)) if fixed else None
    for k in range(1, n_joints + 1):
        if fixed and rng.random() < 0.3:
            link = f"fixed_link{k}"
            parts += [_fixed_xml(f"fixed{k}", parent, link, rng), _link_xml(link, rng, inertia)]
            parent = link
        kinds = ["revolute", "continuous"] + (["prismatic"] if prismatic else [])
        kind = str(rng.choice(kinds))
        child = RANDOM_TIP if (k == n_joints and not fixed) else f"link{k}"
        limit = ""
        if kind != "continuous":
            lower = rng.uniform(-3.0, -0.5)
            upper = rng.uniform(0.5, 3.0)
            limit = (f'<limit lower="{float(lower)!r}" upper="{float(upper)!r}" '
                     f'effort="10" velocity="2"/>')
        coupling = ""
        if mimic and variables and rng.random() < 0.3:
            master = str(rng.choice(variables))
            multiplier = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 2.0)
            coupling = (f'<mimic joint="{master}" multiplier="{float(multiplier)!r}" '
                        f'offset="{float(rng.uniform(-0.5, 0.5))!r}"/>')
        else:
            variables.append(f"j{k}")
        parts.append(f'<joint name="j{k}" type="{kind}"><parent link="{parent}"/>'
                     f'<child link="{child}"/>{_origin_xml(rng)}'
                     f'<axis xyz="{_fmt(_random_axis(rng))}"/>{limit}{coupling}</joint>')
        parts.append(_link_xml(child, rng, inertia))
        parent = child
        if camera_at == k:
            parts += [_fixed_xml("camera_joint", parent, RANDOM_CAMERA, rng),
                      _link_xml(RANDOM_CAMERA, rng, inertia)]
    if fixed:
        if camera_at == 0:
            parts += [_fixed_xml("camera_joint", RANDOM_BASE, RANDOM_CAMERA, rng),
                      _link_xml(RANDOM_CAMERA, rng, inertia)]
        parts += [_fixed_xml("tool_joint", parent, RANDOM_TIP, rng),
                  _link_xml(RANDOM_TIP, rng, inertia)]
    return '<robot name="random_chain">' + "".join(parts) + "</robot>"


def random_chain(rng, n_joints, **kwargs):
    """Return (xml, model) of :func:`random_chain_urdf`, model RANDOM_BASE -> RANDOM_TIP."""
    xml = random_chain_urdf(rng, n_joints, **kwargs)
    return xml, Model.from_urdf(xml, base_link=RANDOM_BASE, tip_link=RANDOM_TIP)
