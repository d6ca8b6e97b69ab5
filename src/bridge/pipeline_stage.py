"""What every stage of the pipeline shares: :class:`StageLog` (the counts and per-case lines
of one stage) and the formatting of the numbers in those lines.

This module imports only the standard library.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["StageLog", "fmt", "no_threads"]


@dataclass
class StageLog:
    """Counts and per-case lines of one stage."""

    name: str
    ran: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    failed: list = field(default_factory=list)     #: (case, one-line error)

    def line(self) -> str:
        return (f"{self.name}: {len(self.skipped)} skipped, {len(self.ran)} ran, "
                f"{len(self.failed)} failed")


def fmt(v, spec: str) -> str:
    """``v`` formatted with ``spec``, "-" for None or a non-finite float."""
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def no_threads(ov: dict) -> dict:
    """``ov`` without ``threads`` (the thread count is not part of a case's settings)."""
    return {k: v for k, v in ov.items() if k != "threads"}
