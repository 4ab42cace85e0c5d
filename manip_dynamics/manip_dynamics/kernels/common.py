"""What every kernel file shares: the compile options, the model's structures, 3-vectors.

The model's constant arrays (built once by :class:`~manip_dynamics.model.Model`), m = n_moving:

* :class:`Chain` — origins (m, 4, 4): the frame of joint k in body k (its parent), at q = 0
  body k+1 is that joint frame; axes (m, 3): the unit axis u_k of joint k in the joint
  (= child body k+1) frame; prismatic (m,) bool: joint k slides along u_k (else it turns
  about it); q_index (m,) int, multiplier, offset (m,): moving joint k is at
  q[q_index[k]]·multiplier[k] + offset[k] (mimic joints; 1 and 0 for the others), its rate is
  q̇[q_index[k]]·multiplier[k] and its torque τ_k adds multiplier[k]·τ_k to τ[q_index[k]].
* :class:`BodyInertia` — mass (m+1,), first_moment (m+1, 3) = mass·centre of mass,
  inertia_origin (m+1, 3, 3): body b's inertia about its own origin, in its own axes (body 0,
  the base, never moves).

The kernels take both packed into two arrays, ``Model.kernel_model`` = (values, indices) of
:func:`pack_model`: float64 values (origins, axes, multiplier, offset, mass, first_moment,
inertia_origin, flattened in that order) and int indices (q_index, then prismatic as 0/1).
:func:`model_of` gives them their names again inside compiled code, as views. Why packed:
numba's dispatcher unboxes every array argument (about 0.1 µs each, measured: a kernel of 10
arrays cost 1.2 µs more per call than one of 3), and types a NamedTuple in Python (about 1 µs
more per NamedTuple and call than a plain tuple).

:class:`Workspace` — the per-state intermediates (body poses, joint screws, velocities,
forces, ...) as views into ONE float64 buffer that the Model allocates once
(``Model.workspace``, :func:`workspace_size` entries, like pinocchio.Data); one array is one
argument to unbox per call. The kernels that take a workspace hold the GIL (no ``nogil``), so
two Python threads never run kernels on one buffer at once, and a buffer only carries
intermediates within one kernel call: every result is written to an output array the caller
allocated. One Model may be used from several threads. The kernels that take only arrays of
their caller's (the limits along a trajectory, the retiming's passes: ``kernel(nogil=True)``)
release the GIL while they run: a long trajectory's pass then leaves another thread (the
node's joint_states) free to run. The batch functions of the library cut a long batch of a
workspace kernel into calls of :data:`~manip_dynamics.dynamics.CHUNK` states for the same
reason.

Numbering: joint k (0-based) moves body k+1; body 0 is base_link. 3-vectors are tuples
(cheap, no allocation) or rows of (m, 3) arrays; spatial 6-vectors are [linear; angular],
like the library's Jacobian rows. Units: rad, m, s, kg, N, N·m.

Speed notes (a 7-joint arm). Helpers, and the one-state functions that other kernels call,
are inlined where they are used (``inline="always"``): a call from one compiled function to
another that passes array views costs tens of ns. Values read from an array that is written
later are read into locals first (the compiler must assume the write may change them). No
slice copies between arrays (``A[:, :] = B``): explicit loops are faster.

Caching: ``@njit(cache=True)`` stores the machine code in __pycache__ next to each file (or
numba's user cache where that is read-only). numba checks only the file of the cached
function itself: after changing THIS file, delete the package's __pycache__ so that the
kernels that inline its helpers are compiled again.
"""

import math
import warnings
from typing import NamedTuple

import numpy as np
from numba import njit


def _cache_probe():
    """Compiled only to ask numba whether machine code can be cached on disk here."""


try:
    njit(cache=True)(_cache_probe)
    CACHE = True
except RuntimeError:  # numba found no writable cache directory: it raises at decoration
    CACHE = False
    warnings.warn("manip_dynamics.kernels: numba has no writable cache directory (read-only "
                  "install and no writable user cache); the kernels are compiled in every "
                  "process, several seconds at the first calls. Set NUMBA_CACHE_DIR to a "
                  "writable directory to cache them.", RuntimeWarning, stacklevel=2)


def kernel(function=None, *, nogil=False):
    """Compile ``function`` as a kernel called from Python (cached on disk where possible).

    ``@kernel(nogil=True)``: it releases the GIL while it runs; only for kernels that take
    no workspace (see the module docstring).
    """
    if function is None:
        return lambda f: njit(cache=CACHE, nogil=nogil)(f)
    return njit(cache=CACHE, nogil=nogil)(function)


def inline(function):
    """Compile ``function`` to be inlined into the kernels that call it."""
    return njit(cache=CACHE, inline="always")(function)


# --- the model's structures ------------------------------------------------------------------


class Chain(NamedTuple):
    """The chain's constant arrays (see the module docstring)."""

    origins: np.ndarray     #: (m, 4, 4) joint k's frame in body k
    axes: np.ndarray        #: (m, 3) unit axis of joint k in its own frame
    prismatic: np.ndarray   #: (m,) bool (0 / 1 in the kernels), true where joint k slides
    q_index: np.ndarray     #: (m,) int, the variable that drives joint k
    multiplier: np.ndarray  #: (m,) joint k = q[q_index[k]]·multiplier[k] + offset[k]
    offset: np.ndarray      #: (m,)


class BodyInertia(NamedTuple):
    """The bodies' constant inertias, body 0 = the base (see the module docstring)."""

    mass: np.ndarray            #: (m+1,) [kg]
    first_moment: np.ndarray    #: (m+1, 3) mass · centre of mass [kg m], body axes
    inertia_origin: np.ndarray  #: (m+1, 3, 3) about the body origin [kg m²], body axes


def pack_model(chain, inertia):
    """Return (values, indices): a Chain and a BodyInertia packed as the kernels take them.

    values (float64): origins, axes, multiplier, offset, mass, first_moment, inertia_origin,
    each flattened, in that order; indices (intp): q_index, then prismatic as 0 / 1.
    :func:`model_of` is the inverse.
    """
    values = np.concatenate([np.ravel(a) for a in (
        chain.origins, chain.axes, chain.multiplier, chain.offset, inertia.mass,
        inertia.first_moment, inertia.inertia_origin)]).astype(np.float64)
    indices = np.concatenate([chain.q_index, chain.prismatic]).astype(np.intp)
    return values, indices


def with_inertia(packed, inertia):
    """Return ``packed`` (a :func:`pack_model` result) with the BodyInertia ``inertia`` instead.

    The chain part of the values and the indices are kept as they are (the same chain):
    what a payload costs is the inertia part only.
    """
    values, indices = packed
    m = indices.shape[0] // 2
    chain_size = m * (16 + 3 + 1 + 1)  # origins, axes, multiplier, offset
    values = np.concatenate((values[:chain_size], np.ravel(inertia.mass),
                             np.ravel(inertia.first_moment), np.ravel(inertia.inertia_origin)))
    return values, indices


@inline
def model_of(arrays):
    """Return (:class:`Chain`, :class:`BodyInertia`): views into :func:`pack_model` arrays."""
    values, indices = arrays
    m = indices.shape[0] // 2
    at, end = 0, m * 16
    origins = values[at:end].reshape((m, 4, 4))
    at, end = end, end + m * 3
    axes = values[at:end].reshape((m, 3))
    at, end = end, end + m
    multiplier = values[at:end]
    at, end = end, end + m
    offset = values[at:end]
    at, end = end, end + m + 1
    mass = values[at:end]
    at, end = end, end + (m + 1) * 3
    first_moment = values[at:end].reshape((m + 1, 3))
    at, end = end, end + (m + 1) * 9
    inertia_origin = values[at:end].reshape((m + 1, 3, 3))
    chain = Chain(origins, axes, indices[m:], indices[:m], multiplier, offset)
    return chain, BodyInertia(mass, first_moment, inertia_origin)


class Workspace(NamedTuple):
    """Per-state intermediates of one kernel call, views of the model's buffer (m, n)."""

    T: np.ndarray             #: (m+1, 4, 4) body poses in base_link
    A: np.ndarray             #: (m, 4, 4) joint transforms, body k+1 in body k
    R: np.ndarray             #: (3, 3) a rotation (the axes a Jacobian's rows are put in)
    J: np.ndarray             #: (6, n) a Jacobian
    S: np.ndarray             #: (m, 6) joint screws in base axes
    body_mass: np.ndarray     #: (m,) bodies 1..m
    body_moment: np.ndarray   #: (m, 3) first moments about the base origin, base axes
    body_inertia: np.ndarray  #: (m, 3, 3) inertias about the base origin, base axes
    omega: np.ndarray         #: (m+1, 3) angular velocities
    omega_dot: np.ndarray     #: (m+1, 3) angular accelerations
    accel: np.ndarray         #: (m+1, 3) origin accelerations (RNEA), origin velocities (J̇)
    force: np.ndarray         #: (m, 3) forces (RNEA)
    moment: np.ndarray        #: (m, 3) moments (RNEA)
    spatial: np.ndarray       #: (m, 6, 6) spatial inertias (Coriolis)
    twist: np.ndarray         #: (m, 6) body velocities (Coriolis)
    S_dot: np.ndarray         #: (m, 6) joint screw rates (Coriolis)
    B: np.ndarray             #: (m, 6, 6) Coriolis body terms
    cross: np.ndarray         #: (6, 6) a motion cross-product matrix
    vector: np.ndarray        #: (12,) two 6-vectors
    moving: np.ndarray        #: (m, m) a matrix over the moving joints
    zeros: np.ndarray         #: (max(n, 3),) zeros (gravity or rates that are absent)


def _shapes(m, n):
    """Return the shapes of the :class:`Workspace` fields, in field order."""
    return ((m + 1, 4, 4), (m, 4, 4), (3, 3), (6, n), (m, 6), (m,), (m, 3), (m, 3, 3),
            (m + 1, 3), (m + 1, 3), (m + 1, 3), (m, 3), (m, 3), (m, 6, 6), (m, 6), (m, 6),
            (m, 6, 6), (6, 6), (12,), (m, m), (max(n, 3),))


def workspace_size(m, n):
    """Return the float64 entries of the workspace buffer: m moving joints, n variables."""
    return sum(math.prod(shape) for shape in _shapes(m, n))


# What a kernel asks of the workspace (:func:`workspace_of`): only those views are made (each
# costs a reshape per call); the others are empty arrays.
POSES = 1       #: T, R
SCRATCH = 32    #: J, zeros
VELOCITIES = 2  #: omega, accel (the bodies' origin velocities for J̇)
RNEA = 4        #: A, omega, omega_dot, accel, force, moment
BODIES = 8      #: S, body_mass, body_moment, body_inertia
CORIOLIS = 16   #: spatial, twist, S_dot, B, cross, vector, moving


@inline
def _view(buffer, at, shape, wanted, empty):
    """Return buffer[at:] as an array of ``shape`` if wanted, else ``empty`` (its ndim)."""
    if wanted:
        size = 1
        for extent in shape:
            size *= extent
        return buffer[at:at + size].reshape(shape)
    return empty


@inline
def workspace_of(buffer, m, n, parts):
    """Return the :class:`Workspace` views into ``buffer`` that ``parts`` (POSES | ...) asks for.

    The layout is fixed (field order, :func:`workspace_size` entries); fields not asked for
    are empty arrays, so a kernel pays only for the views it uses.
    """
    empty1 = buffer[:0]
    empty2, empty3 = empty1.reshape((0, 0)), empty1.reshape((0, 0, 0))
    poses, rnea, scratch = parts & POSES != 0, parts & RNEA != 0, parts & SCRATCH != 0
    moving = parts & (VELOCITIES | RNEA) != 0
    bodies, coriolis = parts & BODIES != 0, parts & CORIOLIS != 0
    at = 0
    T = _view(buffer, at, (m + 1, 4, 4), poses, empty3)
    at += (m + 1) * 16
    A = _view(buffer, at, (m, 4, 4), rnea, empty3)
    at += m * 16
    R = _view(buffer, at, (3, 3), poses, empty2)
    at += 9
    J = _view(buffer, at, (6, n), scratch, empty2)
    at += 6 * n
    S = _view(buffer, at, (m, 6), bodies, empty2)
    at += m * 6
    body_mass = _view(buffer, at, (m,), bodies, empty1)
    at += m
    body_moment = _view(buffer, at, (m, 3), bodies, empty2)
    at += m * 3
    body_inertia = _view(buffer, at, (m, 3, 3), bodies, empty3)
    at += m * 9
    omega = _view(buffer, at, (m + 1, 3), moving, empty2)
    at += (m + 1) * 3
    omega_dot = _view(buffer, at, (m + 1, 3), rnea, empty2)
    at += (m + 1) * 3
    accel = _view(buffer, at, (m + 1, 3), moving, empty2)
    at += (m + 1) * 3
    force = _view(buffer, at, (m, 3), rnea, empty2)
    at += m * 3
    moment = _view(buffer, at, (m, 3), rnea, empty2)
    at += m * 3
    spatial = _view(buffer, at, (m, 6, 6), coriolis, empty3)
    at += m * 36
    twist = _view(buffer, at, (m, 6), coriolis, empty2)
    at += m * 6
    S_dot = _view(buffer, at, (m, 6), coriolis, empty2)
    at += m * 6
    B = _view(buffer, at, (m, 6, 6), coriolis, empty3)
    at += m * 36
    cross_matrix = _view(buffer, at, (6, 6), coriolis, empty2)
    at += 36
    vector = _view(buffer, at, (12,), coriolis, empty1)
    at += 12
    moving_matrix = _view(buffer, at, (m, m), coriolis, empty2)
    at += m * m
    zeros = _view(buffer, at, (max(n, 3),), scratch, empty1)
    zeros[:] = 0.0
    return Workspace(T, A, R, J, S, body_mass, body_moment, body_inertia, omega, omega_dot,
                     accel, force, moment, spatial, twist, S_dot, B, cross_matrix, vector,
                     moving_matrix, zeros)


# --- 3-vectors (tuples or array rows in, tuples out) -----------------------------------------


@inline
def vec(a):
    """Return the 3-vector a (an array row or a tuple) as a tuple."""
    return (a[0], a[1], a[2])


@inline
def store(out, a):
    """Write the 3-vector a into the array row out."""
    out[0] = a[0]
    out[1] = a[1]
    out[2] = a[2]


@inline
def add(a, b):
    """Return a + b."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@inline
def sub(a, b):
    """Return a - b."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@inline
def scale(s, a):
    """Return s a."""
    return (s * a[0], s * a[1], s * a[2])


@inline
def dot(a, b):
    """Return a · b."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@inline
def cross(a, b):
    """Return a × b."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@inline
def rotate(T, v):
    """Return R v, R the upper-left 3x3 of T (a rotation or a 4x4 pose)."""
    return (T[0, 0] * v[0] + T[0, 1] * v[1] + T[0, 2] * v[2],
            T[1, 0] * v[0] + T[1, 1] * v[1] + T[1, 2] * v[2],
            T[2, 0] * v[0] + T[2, 1] * v[1] + T[2, 2] * v[2])


@inline
def rotate_back(T, v):
    """Return Rᵀ v, R the upper-left 3x3 of T: a base-axes vector seen in T's axes."""
    return (T[0, 0] * v[0] + T[1, 0] * v[1] + T[2, 0] * v[2],
            T[0, 1] * v[0] + T[1, 1] * v[1] + T[2, 1] * v[2],
            T[0, 2] * v[0] + T[1, 2] * v[1] + T[2, 2] * v[2])


@inline
def position(T):
    """Return the position column p of a 4x4 pose T."""
    return (T[0, 3], T[1, 3], T[2, 3])
