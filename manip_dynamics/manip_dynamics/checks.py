"""Entry-point checks shared by the library: shapes, finiteness, names.

Every public function of the library validates its arguments with these
helpers, so a wrong input fails at once with a ``ValueError`` whose message
names the argument and says "expected ..., got ...", never with a numpy
traceback from deep inside an algorithm.
"""

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from .array_types import ArrayLike, FloatArray


_SMALL = 64  # entries up to which require_finite tests a Python list


def _describe(value: ArrayLike) -> str:
    """Return a short description of ``value`` for an error message."""
    shape = np.shape(value)
    return f"shape {shape}" if shape else f"scalar {value!r}"


_FLOAT64 = np.dtype(np.float64)


def as_float_array(value: ArrayLike, name: str) -> FloatArray:
    """Convert ``value`` to a float64 array or raise ``ValueError`` naming it.

    A float64 ndarray is returned as it is (the usual case; np.asarray costs more).
    """
    if type(value) is np.ndarray and value.dtype is _FLOAT64:
        return value
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name}: expected an array of numbers, got {type(value).__name__}"
                         f" ({exc})") from None
    return array


def _finite_sum(values: Iterable[float]) -> bool:
    """Return True if the sum of the floats ``values`` is finite: then every one of them is.

    False does not mean a value is not finite (finite values may overflow the sum).
    """
    try:
        return math.isfinite(math.fsum(values))
    except (OverflowError, ValueError):  # fsum: an overflow, or inf - inf
        return False


def plain_vectors(arrays: Iterable[object], n: int) -> bool:
    """Return True if every one of ``arrays`` is a float64 ndarray (n,) and all are finite.

    The fast path of the entry points for the usual call (one state as float64 arrays): one
    test for all of them. False means: check each one the usual way (which names the bad one).
    """
    values = []
    for array in arrays:
        if type(array) is not np.ndarray or array.dtype is not _FLOAT64 or array.shape != (n,):
            return False
        values += array.tolist()
    return _finite_sum(values)


def kernel_vector(value: object, n: int) -> bool:
    """Return True if ``value`` is one state (n,) that the kernels take as it is.

    A float64 ndarray of shape (n,), C-contiguous, aligned and writable (``flags.carray``:
    the one array type the kernels are compiled for). Its values are not looked at: the
    kernels of one state or a batch check that they are finite. False means: check it the
    usual way (:func:`joint_vector`, which names what is wrong).
    """
    return (type(value) is np.ndarray and value.dtype is _FLOAT64
            and value.shape == (n,) and value.flags.carray)


def require_finite(array: FloatArray, name: str) -> FloatArray:
    """Raise ``ValueError`` if ``array`` (float64) holds a NaN or an infinity.

    The arrays of one call (a few entries) are tested as a Python list, by their sum first:
    a finite sum means every entry is finite (an inf or NaN makes it inf, NaN or an error);
    a sum that overflows on finite entries falls back to testing each entry. Five times
    faster than numpy's isfinite and all() at that size.
    """
    if array.size <= _SMALL:
        values = array.tolist() if array.ndim == 1 else array.ravel().tolist()
        finite = _finite_sum(values) or all(map(math.isfinite, values))
    else:
        finite = bool(np.isfinite(array).all())
    if finite:
        return array
    index = np.argwhere(~np.isfinite(array))[0]
    where = f" at index {tuple(int(i) for i in index)}" if array.ndim else ""
    raise ValueError(f"{name}: expected finite values, got {float(array[tuple(index)])!r}"
                     f"{where}")


def nonnegative_number(value: Any, name: str) -> float:
    """Return ``value`` as a finite float >= 0 or raise ``ValueError`` naming it."""
    try:
        value = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name}: expected a number >= 0, got {value!r}") from None
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{name}: expected a finite value >= 0, got {value}")
    return value


def for_kernel(array: FloatArray) -> FloatArray:
    """Return a checked float64 ``array`` as the compiled kernels take it.

    C-contiguous and writable: the kernels are compiled for that one array layout (another
    layout, or a read-only array, would compile a second copy of a kernel). Copies only
    when ``array`` is not already so.
    """
    flags = array.flags
    if flags.c_contiguous and flags.writeable:
        return array
    return np.array(array, dtype=np.float64, order="C")


def kernel_stack(array: FloatArray, shape: tuple[int, ...], ndim: int) -> FloatArray:
    """Return checked ``array`` broadcast to the batch ``shape``, flattened for the kernels.

    Its last ``ndim`` axes are one state; the result is (N, ...) with N = prod(shape),
    C-contiguous and writable. A copy only where needed: none when ``array`` already
    has N states (its batch shape then differs from ``shape`` at most by axes of 1).
    """
    state = array.shape[array.ndim - ndim:]
    N = math.prod(shape)
    if math.prod(array.shape[:array.ndim - ndim]) != N:
        array = np.broadcast_to(array, shape + state)
    return for_kernel(array.reshape((N,) + state))


def run_batched(kernel: Callable[..., Any], shape: tuple[int, ...],
                out_shapes: Sequence[tuple[int, ...]],
                *arrays: tuple[FloatArray, int]) -> list[FloatArray]:
    """Run a batch ``kernel`` on (array, per-state ndim) pairs broadcast to batch ``shape``.

    The kernel takes the stacked arrays, then one output per entry of ``out_shapes`` (the
    per-state shape of each); returns those outputs with the batch shape in front.
    """
    N = math.prod(shape)
    outs = [np.empty((N,) + out_shape) for out_shape in out_shapes]
    kernel(*[kernel_stack(array, shape, ndim) for array, ndim in arrays], *outs)
    return [out.reshape(shape + out_shape) for out, out_shape in zip(outs, out_shapes)]


def joint_vector(value: ArrayLike, n: int, name: str, allow_batch: bool = True) -> FloatArray:
    """Return ``value`` as a float array of shape (n,) or, if allowed, (N, n).

    Raises:
        ValueError: wrong shape or a non-finite entry; the message names ``name``.

    """
    if type(value) is np.ndarray and value.dtype is _FLOAT64:
        array = value
        if array.shape == (n,) and _finite_sum(array.tolist()):
            return array  # the usual call: one state, float64, finite
    else:
        array = as_float_array(value, name)
    ok = array.ndim == 1 or (allow_batch and array.ndim == 2)
    if not ok or array.shape[-1] != n:
        expected = f"({n},) or (N, {n})" if allow_batch else f"({n},)"
        raise ValueError(f"{name}: expected shape {expected}, got {_describe(value)}")
    return require_finite(array, name)


def fixed_shape(value: ArrayLike, shape: Sequence[int], name: str) -> FloatArray:
    """Return ``value`` as a finite float array of exactly ``shape``."""
    array = as_float_array(value, name)
    if array.shape != tuple(shape):
        raise ValueError(f"{name}: expected shape {tuple(shape)}, got {_describe(value)}")
    return require_finite(array, name)


def same_batch(arrays: Sequence[FloatArray], names: Sequence[str]) -> None:
    """Raise ``ValueError`` unless all joint arrays share their batch shape."""
    first = arrays[0].shape
    for array, name in zip(arrays[1:], names[1:]):
        if array.shape != first:
            raise ValueError(f"{name}: expected shape {first} like {names[0]}, got {array.shape}")


def homogeneous(value: ArrayLike, name: str) -> FloatArray:
    """Return ``value`` as a finite 4x4 rigid transform, checked.

    The rotation part must be orthonormal with determinant +1 (to 1e-6) and
    the last row must be [0, 0, 0, 1] (to 1e-9). Checked on Python floats: a
    handful of numpy calls on a 4x4 cost more than the arithmetic.
    """
    array = fixed_shape(value, (4, 4), name)
    (a, b, c, _), (d, e, f, _), (g, h, i, _), last = array.tolist()
    if max(abs(last[0]), abs(last[1]), abs(last[2]), abs(last[3] - 1.0)) > 1e-9:
        raise ValueError(f"{name}: expected last row [0, 0, 0, 1], got {last}")
    # RᵀR - 1 entry by entry: the columns (a, d, g), (b, e, h), (c, f, i) orthonormal.
    gram_error = max(abs(a * a + d * d + g * g - 1.0), abs(b * b + e * e + h * h - 1.0),
                     abs(c * c + f * f + i * i - 1.0), abs(a * b + d * e + g * h),
                     abs(a * c + d * f + g * i), abs(b * c + e * f + h * i))
    determinant = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if gram_error > 1e-6 or determinant < 0.0:
        raise ValueError(f"{name}: expected a proper rotation (orthonormal, det +1) in the "
                         f"upper-left 3x3, got {array[:3, :3].tolist()}")
    return array


# ------------------------------------------------- the node's checks (manip_dynamics.ros)


def all_finite(value: ArrayLike) -> bool:
    """Return True if every value of ``value`` (a number or an array) is finite.

    Tested on Python floats for the few values of one message (faster than numpy there),
    by numpy for more (a trajectory's efforts: 70 000 values in 0.1 ms instead of 1.5 ms).
    """
    if isinstance(value, float):  # numpy's float64 too
        return math.isfinite(value)
    flat = np.ravel(value)
    if flat.size > 64:
        return bool(np.isfinite(flat).all())
    return all(map(math.isfinite, flat.tolist()))


def finite_result(value: Any, name: str) -> Any:
    """Return ``value`` if all of it is finite, else raise ``ValueError`` naming ``name``.

    For results computed from finite inputs that overflowed (finite but huge inputs).
    """
    if not all_finite(value):
        raise ValueError(f"{name}: the result is not finite (an input is too large)")
    return value


def number_vector(values: Sequence[float], name: str, length: int | None = None,
                  each: str = "") -> FloatArray:
    """Return a sequence of numbers as a finite float64 array (length,), checked.

    ``values``: a list, array.array (a message field, a parameter value) or 1-D array.
    ``each`` completes the count in the message, e.g. " (one per joint)". Checked on the
    Python numbers: one numpy call in all.
    """
    if length is not None and len(values) != length:
        raise ValueError(f"{name}: expected {length} values{each}, got {len(values)}")
    if not all(map(math.isfinite, values)):
        require_finite(as_float_array(values, name), name)  # raises, naming value and index
    return np.array(values, dtype=np.float64)


def nonnegative_values(array: FloatArray, name: str) -> FloatArray:
    """Return ``array`` (float64, finite) if no entry is negative, else raise ``ValueError``."""
    if array.size and array.min() < 0.0:
        index = int(np.argmax(array < 0.0))
        raise ValueError(f"{name}: expected values >= 0, got {float(array.flat[index])!r} at "
                         f"index {index}")
    return array
