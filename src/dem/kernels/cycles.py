"""The CPU's cycle counter inside compiled code, for the step loop's phase timers
(``System.run(..., profile=...)``, docs/engine.md "Where the time goes").

``cycles()`` is LLVM's ``readcyclecounter`` (the x86 TSC: constant rate, a few ns per
read); :func:`cycles_per_second` calibrates it against ``time.perf_counter``.
"""
import time

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from . import JIT

__all__ = ["cycles", "cycles_per_second"]


@intrinsic
def _readcyclecounter(typingctx):
    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(64), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.readcyclecounter")
        return builder.call(fn, [])
    return types.int64(), codegen


@njit(**JIT)
def cycles():
    """The cycle counter now (int64)."""
    return _readcyclecounter()


def cycles_per_second(seconds: float = 0.05) -> float:
    """Counter ticks per second of ``time.perf_counter`` over ``seconds`` of sleep."""
    c0, t0 = cycles(), time.perf_counter()
    time.sleep(seconds)
    return (cycles() - c0) / (time.perf_counter() - t0)
