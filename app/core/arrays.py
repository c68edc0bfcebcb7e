"""Arrays as the compiled kernels take them.

numba compiles one specialization of a kernel per pattern of its arguments' types, and an
array's read-only flag is part of its type. The planner freezes what it hands out (a timed
motion's coefficients, a fruit's rows, IK's candidates: ``setflags(write=False)``), so those
arrays passed on as they are made numba compile a second copy of every kernel down the call
tree: ``certify_ends`` three times (about 25 s each on a fresh machine: a third of the whole
compile), ``clearance`` and ``kind_minima`` twice. The Python wrappers pass them through
``kernel_array`` instead, which copies only what a kernel would otherwise be compiled anew for.
"""

from __future__ import annotations

import numpy as np


def kernel_array(a) -> np.ndarray:
    """``a`` as float64, C-contiguous and writable: itself when it already is (no copy), else
    a copy. Units are the caller's (radians for configurations, metres for slacks)."""
    x = np.asarray(a, dtype=float)
    if x.flags.writeable and x.flags.c_contiguous:
        return x
    return np.array(x, dtype=float, order="C")


__all__ = ["kernel_array"]
