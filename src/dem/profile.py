"""Where the step loop's time goes: :class:`StepProfile` accumulates, over
``System.run(..., profile=p)`` calls, the cycle counts of every phase of the compiled step
loop (``dem.kernels.step.PHASES``), the neighbour-list rebuilds and the work between chunks
(state snapshot, progress, callbacks); :meth:`StepProfile.breakdown` turns them into
seconds and shares of the run (docs/engine.md, "Where the time goes").
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .kernels.step import PHASES

__all__ = ["StepProfile", "PHASES"]


def _zeros():
    return np.zeros(len(PHASES))


@dataclass
class StepProfile:
    """Accumulated timings (mutable: the engine adds to it while running)."""
    cycles: np.ndarray = field(default_factory=_zeros)  #: counter ticks per phase
    loop_s: float = 0.0      #: seconds inside the compiled step loop
    rebuild_s: float = 0.0   #: seconds of neighbour-list rebuilds
    rebuilds: int = 0
    run_s: float = 0.0       #: seconds of System.run in all
    steps: int = 0

    def breakdown(self) -> dict:
        """{phase: seconds} for the loop's phases (ticks scaled so that they sum to the
        loop's measured seconds), "rebuild", "between_chunks" (the rest of run_s), and
        the shares of run_s; steps and rebuilds."""
        ticks = float(self.cycles.sum())
        scale = self.loop_s / ticks if ticks > 0 else 0.0
        sec = {name: float(c * scale) for name, c in zip(PHASES, self.cycles)}
        sec["rebuild"] = self.rebuild_s
        sec["between_chunks"] = max(self.run_s - self.loop_s - self.rebuild_s, 0.0)
        total = self.run_s or 1.0
        return {"seconds": sec, "share": {k: v / total for k, v in sec.items()},
                "run_s": self.run_s, "steps": self.steps, "rebuilds": self.rebuilds}
