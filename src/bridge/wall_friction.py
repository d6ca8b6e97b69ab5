"""Which DEM result is the wall friction the FE's wall carries (the friction laws phi_w,
phi_w_peak of laws.json, and the DEM side of the FE-vs-DEM comparison).  Plain Python, no
numpy: the report reads it."""
from __future__ import annotations

from typing import Callable

from .reference import COMPARED_WITH

__all__ = ["FRICTION", "FRICTION_SOURCES", "PAPER_FRICTION", "friction_key"]

#: The wall friction laws, y = tan(phi_w) against R_n: residual (the FE's limit) and peak.
FRICTION = ("phi_w", "phi_w_peak")
#: The stats.json results each friction law is fitted to, in order of preference (degrees; the
#: law is in tan phi_w): the bottom-wall friction atan(T_bottom/N_bottom) where every run has
#: it, else phi_w = atan(T/N_top).  The FE's wall is the bottom wall, and in a box shorter than
#: the paper's the passive push on the lateral walls makes N_bottom/N_top 1.25-1.7, so
#: atan(T/N_top) is not the friction the wall carries (docs/measurements.md, "Bottom-wall
#: friction"); in periodic mode the two are the same figure.
FRICTION_SOURCES = {"phi_w": ("phi_bottom_res_deg", "phi_res_deg"),
                    "phi_w_peak": ("phi_bottom_peak_deg", "phi_peak_deg")}
#: The paper's Table 2 value each friction law is compared with: the one
#: bridge.reference.COMPARED_WITH names for the bottom-wall friction
PAPER_FRICTION = {q: COMPARED_WITH[keys[0]] for q, keys in FRICTION_SOURCES.items()}


def friction_key(q: str, has: Callable[[str], bool]) -> str:
    """The stats.json result the friction law ``q`` ("phi_w" or "phi_w_peak") is fitted to
    and compared with: the first of ``FRICTION_SOURCES[q]`` for which ``has(key)`` is true
    (``has``: every run, or every replicate group, has a value), else the last (phi_w
    itself, what a stats.json of before the bottom-wall figures has)."""
    keys = FRICTION_SOURCES[q]
    return next((k for k in keys[:-1] if has(k)), keys[-1])
