"""Type aliases of the library's annotations, defined once.

``FloatArray`` is a numpy array of float64 (the library's arrays: positions, Jacobians,
poses, ...); its shape and units are in each function's docstring. ``ArrayLike`` is what
an entry point accepts and converts with :func:`.checks.as_float_array` (a sequence of
numbers, nested sequences, an array of another dtype).
"""

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike

__all__ = ["FloatArray", "ArrayLike"]
