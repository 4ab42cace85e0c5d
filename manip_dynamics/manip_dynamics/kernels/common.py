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

* :class:`Frames` — body (F,) int, offset (F, 4, 4): frame f (a link of the chain or one
  fixed to it, numbered by ``Model.frame_index``) is at ``offset`` on body ``body``; frame 0
  is base_link (body 0, the identity).

The kernels take all three packed into ONE float64 array, ``Model.kernel_model``
(:func:`pack_model`); :func:`model_of` gives them their names again inside compiled code, as
views (:data:`view`: a few instructions each, where ``reshape`` calls into numba's runtime).
Frames are passed as their index. Why packed: numba's dispatcher types and unboxes every
array argument (70-100 ns each, measured), and types a NamedTuple in Python (about 1 µs
more per NamedTuple and call than a plain tuple).

The kernels that the library calls for one state or a batch (forward kinematics, the
Jacobian, RNEA, the mass matrix, the gravity torques) take q (n,) or (N, n) as the caller
gives it (numba compiles each kernel once per ndim; :func:`states_of` views both as (N, n)),
write outputs of the matching shape and return whether every joint value given was finite:
the entry points' finiteness check, fused into the kernel (nothing is computed otherwise).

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
from typing import Any, NamedTuple

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.core.imputils import impl_ret_borrowed
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array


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


class Entry:
    """A kernel called straight through its compiled entry point, without numba's dispatch.

    ``Entry(kernel).call(*args)``: the first call goes through the dispatcher (which compiles
    the kernel or loads it from the cache) and keeps the compiled entry point for exactly
    those argument types; every later call is that entry point, which unboxes the arguments
    as those types without typing them first (the dispatcher's typing and overload lookup
    cost 20-40 ns per argument). So every call of one Entry must pass arguments of the first
    call's types (same dtypes, ndims, layout, flags): a library entry point keeps one Entry
    per call it makes, after checks that guarantee those types (:func:`..checks.kernel_vector`
    and outputs it allocates). Thread-safe: a first call in two threads at once compiles once
    (numba's lock) and both keep the same entry point.
    """

    __slots__ = ("kernel", "call")

    def __init__(self, kernel):
        """Wrap the dispatcher ``kernel`` (a :func:`kernel`)."""
        self.kernel = kernel
        self.call = self._first

    def _first(self, *args):
        result = self.kernel(*args)
        types_ = tuple(self.kernel.typeof_pyval(arg) for arg in args)
        self.call = self.kernel.overloads[types_].entry_point
        return result


# --- views without a reshape -----------------------------------------------------------------


def _view_intrinsic(dtype):
    """Return an intrinsic view(buffer, at, shape) whose entries are read as ``dtype``."""

    @intrinsic
    def view(typingctx, buffer, at, shape):
        if not (isinstance(buffer, types.Array) and buffer.layout == "C"
                and buffer.dtype.bitwidth == 64 and isinstance(at, types.Integer)
                and isinstance(shape, (types.UniTuple, types.Tuple))
                and all(isinstance(extent, types.Integer) for extent in shape.types)):
            raise TypingError("view(buffer, at, shape): expected a C-contiguous array of a "
                              "64-bit type, an integer and a tuple of integers")
        kinds = shape.types
        ndim = len(kinds)
        result = types.Array(dtype, ndim, "C")

        def codegen(context, builder, signature, args):
            source = make_array(buffer)(context, builder, args[0])
            intp = context.get_value_type(types.intp)
            extents = [context.cast(builder, value, kind, types.intp) for value, kind in
                       zip(cgutils.unpack_tuple(builder, args[2], ndim), kinds)]
            strides: list[Any] = []
            stride = intp(8)
            for extent in reversed(extents):
                strides.insert(0, stride)
                stride = builder.mul(stride, extent)
            start = context.cast(builder, args[1], at, types.intp)
            data = builder.bitcast(builder.gep(source.data, [start]),
                                   context.get_value_type(dtype).as_pointer())
            out = make_array(result)(context, builder)
            # No meminfo: the view holds no reference on the buffer (no atomic reference
            # counting per view and use), so it must not outlive it, which the caller's
            # argument does for the whole call (a kernel never returns a view).
            populate_array(out, data=data, shape=extents, strides=strides, itemsize=intp(8),
                           meminfo=None)
            return impl_ret_borrowed(context, builder, result, out._getvalue())

        return result(buffer, at, shape), codegen

    return view


#: view(buffer, at, shape): the C-contiguous float64 array of ``shape`` whose first entry is
#: entry ``at`` of the C-contiguous 64-bit array ``buffer`` (any ndim, counted flat). No copy
#: and no check: the caller keeps the view inside the buffer. Unlike ``reshape`` (a call into
#: numba's runtime per view, ~35 ns) it is a few instructions, and one the code never reads
#: costs nothing.
view = _view_intrinsic(types.float64)
#: index_view(buffer, at, shape): the same, its entries read as int64 (the indices that
#: :func:`pack_model` stores bit for bit among the float64 values).
index_view = _view_intrinsic(types.int64)


@inline
def states_of(q, n):
    """Return q (n,) or (N, n) as the (N, n) view the per-state loops take (N = 1 for (n,))."""
    return view(q, 0, (1 if q.ndim == 1 else q.shape[0], n))


@inline
def batch_of(out, shape):
    """Return the output ``out`` of one state ``shape`` or of N states (N,) + shape as (N, ...).

    ``shape`` is the tuple of one state's extents; N = 1 when out has no batch axis.
    """
    return view(out, 0, (1 if out.ndim == len(shape) else out.shape[0],) + shape)


@inline
def all_finite(Q):
    """Return True if every entry of the (N, n) array Q is finite (the entry points' check)."""
    for i in range(Q.shape[0]):
        for j in range(Q.shape[1]):
            if not math.isfinite(Q[i, j]):
                return False
    return True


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


class Frames(NamedTuple):
    """The frames a kernel can be asked about, by index (``Model.frame_index``)."""

    body: np.ndarray    #: (F,) int, the body frame f is fixed to (0 = base_link)
    offset: np.ndarray  #: (F, 4, 4) its constant pose in that body


_HEADER = 3  # m, n, F


def pack_model(n, chain, inertia, frames):
    """Return the one float64 array the kernels take for the model (``Model.kernel_model``).

    n: the number of joint variables; chain (:class:`Chain`), inertia (:class:`BodyInertia`)
    and frames (:class:`Frames`). Layout, each part flattened: the header m, n, F (as
    floats), origins, axes, multiplier, offset, the frames' offsets, then q_index,
    prismatic (0 / 1) and the frames' bodies as int64 bit patterns, then mass,
    first_moment, inertia_origin (last: :func:`with_inertia` replaces them).
    :func:`model_of` is the inverse.
    """
    m, count = chain.origins.shape[0], frames.body.shape[0]
    header = np.array([m, n, count], dtype=np.float64)
    indices = np.concatenate([np.ravel(chain.q_index), np.ravel(chain.prismatic),
                              np.ravel(frames.body)]).astype(np.int64).view(np.float64)
    parts = [header] + [np.ravel(a).astype(np.float64) for a in (
        chain.origins, chain.axes, chain.multiplier, chain.offset, frames.offset)]
    parts += [indices] + [np.ravel(a).astype(np.float64) for a in inertia]
    return np.concatenate(parts)


def _inertia_at(packed):
    """Return where the inertia part of a :func:`pack_model` array starts."""
    m, count = int(packed[0]), int(packed[2])
    return _HEADER + m * (16 + 3 + 1 + 1 + 2) + count * (16 + 1)


def with_inertia(packed, inertia):
    """Return ``packed`` (a :func:`pack_model` array) with the BodyInertia ``inertia`` instead.

    The chain and frame parts are kept as they are (the same chain): what a payload costs
    is the inertia part only.
    """
    return np.concatenate([packed[:_inertia_at(packed)]]
                          + [np.ravel(a).astype(np.float64) for a in inertia])


@inline
def model_of(packed):
    """Return (Chain, BodyInertia, Frames, n): views into a :func:`pack_model` array."""
    m, n, count = int(packed[0]), int(packed[1]), int(packed[2])
    at = _HEADER
    origins = view(packed, at, (m, 4, 4))
    at += m * 16
    axes = view(packed, at, (m, 3))
    at += m * 3
    multiplier = view(packed, at, (m,))
    at += m
    offset = view(packed, at, (m,))
    at += m
    frame_offset = view(packed, at, (count, 4, 4))
    at += count * 16
    q_index = index_view(packed, at, (m,))
    at += m
    prismatic = index_view(packed, at, (m,))
    at += m
    frame_body = index_view(packed, at, (count,))
    at += count
    mass = view(packed, at, (m + 1,))
    at += m + 1
    first_moment = view(packed, at, (m + 1, 3))
    at += (m + 1) * 3
    inertia_origin = view(packed, at, (m + 1, 3, 3))
    return (Chain(origins, axes, prismatic, q_index, multiplier, offset),
            BodyInertia(mass, first_moment, inertia_origin), Frames(frame_body, frame_offset), n)


@inline
def start(model, buffer, q):
    """Return (Chain, BodyInertia, Frames, Workspace, Q, finite) for q (n,) or (N, n).

    What a kernel of one state or a batch begins with: :func:`model_of`, :func:`workspace_of`,
    :func:`states_of` and whether every entry of q is finite (if not, it computes nothing).
    """
    chain, inertia, frames, n = model_of(model)
    Q = states_of(q, n)
    return (chain, inertia, frames, workspace_of(buffer, chain.origins.shape[0], n), Q,
            all_finite(Q))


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


@inline
def workspace_of(buffer, m, n):
    """Return the :class:`Workspace`: views into ``buffer`` in field order (:func:`_shapes`).

    The views cost nothing until used (:data:`view`); ``zeros`` is zero on return.
    """
    at = 0
    T = view(buffer, at, (m + 1, 4, 4))
    at += (m + 1) * 16
    A = view(buffer, at, (m, 4, 4))
    at += m * 16
    R = view(buffer, at, (3, 3))
    at += 9
    J = view(buffer, at, (6, n))
    at += 6 * n
    S = view(buffer, at, (m, 6))
    at += m * 6
    body_mass = view(buffer, at, (m,))
    at += m
    body_moment = view(buffer, at, (m, 3))
    at += m * 3
    body_inertia = view(buffer, at, (m, 3, 3))
    at += m * 9
    omega = view(buffer, at, (m + 1, 3))
    at += (m + 1) * 3
    omega_dot = view(buffer, at, (m + 1, 3))
    at += (m + 1) * 3
    accel = view(buffer, at, (m + 1, 3))
    at += (m + 1) * 3
    force = view(buffer, at, (m, 3))
    at += m * 3
    moment = view(buffer, at, (m, 3))
    at += m * 3
    spatial = view(buffer, at, (m, 6, 6))
    at += m * 36
    twist = view(buffer, at, (m, 6))
    at += m * 6
    S_dot = view(buffer, at, (m, 6))
    at += m * 6
    B = view(buffer, at, (m, 6, 6))
    at += m * 36
    cross_matrix = view(buffer, at, (6, 6))
    at += 36
    vector = view(buffer, at, (12,))
    at += 12
    moving_matrix = view(buffer, at, (m, m))
    at += m * m
    zeros = view(buffer, at, (max(n, 3),))
    for i in range(zeros.shape[0]):
        zeros[i] = 0.0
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
