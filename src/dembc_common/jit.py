"""The Numba flags of every compiled kernel in ``dem.kernels`` and ``cosserat.plasticity``.

``cache=True``: compiled code is kept next to the source (numba compilation is minutes of a
test run otherwise); ``fastmath=False``: IEEE arithmetic, so results do not depend on what
the compiler may reorder; ``error_model="numpy"``: a division by zero gives inf/nan as in
numpy instead of raising (no exception checks in hot loops); ``nogil=True``: callers may run
kernels from threads.
"""
JIT = dict(cache=True, fastmath=False, nogil=True, error_model="numpy")
#: the same flags for kernels with ``prange`` loops
JIT_PAR = dict(JIT, parallel=True)

__all__ = ["JIT", "JIT_PAR"]
