"""Whether the kernels' machine code on disk is that of their current source (a stamp).

numba keys each cached kernel on its own file only; the kernels inline helpers of
common.py (and of each other), so a change of one file can leave stale machine code in
the others' cache entries. The install step (scripts/fill_kernel_cache.py, run by
scripts/setup.sh) therefore clears the package's cache when any kernels/*.py changed,
compiles every kernel once and writes :func:`source_hash` to :data:`STAMP`;
:func:`is_filled` tells a process whether it will find every kernel compiled. Standard
library only (importing it imports the kernels package, which compiles nothing).
"""

import glob
import hashlib
import os

HERE = os.path.dirname(os.path.realpath(__file__))
CACHE_DIR = os.path.join(HERE, "__pycache__")
STAMP = os.path.join(CACHE_DIR, "kernels.sha256")
#: About how long compiling every kernel takes on this project's 2-core VMs (measured: 70 s on
#: a Xeon, 105-160 s on an AMD EPYC, the wall time of scripts/fill_kernel_cache.py).
COMPILE_SECONDS = 120


def source_hash():
    """Return the SHA-256 of every kernels/*.py file, names and contents, in name order."""
    digest = hashlib.sha256()
    for path in sorted(glob.glob(os.path.join(HERE, "*.py"))):
        digest.update(os.path.basename(path).encode() + b"\0")
        with open(path, "rb") as f:
            digest.update(f.read() + b"\0")
    return digest.hexdigest()


def is_filled():
    """Return True if the cache was filled from the current kernel sources."""
    try:
        with open(STAMP) as f:
            return f.read().strip() == source_hash()
    except OSError:
        return False


def clear():
    """Delete the package's numba cache files (index .nbi, code .nbc) and the stamp."""
    for path in glob.glob(os.path.join(CACHE_DIR, "*.nb[ic]")) + [STAMP]:
        try:
            os.remove(path)
        except FileNotFoundError:
            pass


def write_stamp():
    """Record that the cache now holds the current sources' machine code."""
    os.makedirs(CACHE_DIR, exist_ok=True)
    with open(STAMP, "w") as f:
        f.write(source_hash() + "\n")
