"""One array convention for what the compiled kernels read.

numba compiles a kernel once per combination of argument *types*, and for an array the type
includes its layout (C-contiguous or strided) and whether it is writable. The same model can
reach a kernel as a strided read-only slice (the exact discretization's block of a matrix
exponential), as a writable copy of it (``np.ascontiguousarray``) or read-only, and each
variant would be compiled on its first use, even after ``inscore.warm_up`` had compiled
another. Inputs made with :func:`readonly` have one type, the one ``warm_up`` compiles.
"""

from __future__ import annotations

import numpy as np

__all__ = ["readonly"]


def readonly(a, dtype=np.float64) -> np.ndarray:
    """``a`` as a C-contiguous, read-only array of ``dtype``: ``a`` itself when it is one, a
    read-only view of it when it is only writable (O(1), no copy), a read-only copy when its
    layout or dtype differ. The view shares ``a``'s memory: a later write through ``a`` shows."""
    arr = np.ascontiguousarray(a, dtype=dtype)
    if arr.flags.writeable:
        arr = arr.view()
        arr.flags.writeable = False
    return arr
