"""Numba kernels of the DEM.  Only this sub-package uses numba.

Every kernel is a top-level ``@njit(**JIT)`` (or ``**JIT_PAR``) function on
C-contiguous float64/int64 arrays and scalars: no classes, dicts or closures.
"""
JIT = dict(cache=True, fastmath=False, nogil=True, error_model="numpy")
JIT_PAR = dict(JIT, parallel=True)
