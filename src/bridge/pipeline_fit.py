"""The pipeline's fit stage: per model, the laws A, B, C fitted from its finished DEM runs.

::

    OUT/laws_<model>.json        the laws fitted from that model's finished runs
                                 (replicates: their means, weighted by 1/s.e.²)
    OUT/fit_<model>.txt          the fit table (``dembc fit``'s text)
    OUT/fit_<model>.json         the fit record: runs used, runs left out (stats.json
                                 contract), outcome, the verdict of each law

Skipped when ``fit_<model>.json`` is newer than every ``stats.json`` of the model and was
made from exactly those runs.  When the fit fails there is no laws file and the FE uses the
paper's eqs 7-9; a law that is fitted but not usable is not replaced.

This module imports only the standard library at import time.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

from dembc_common.files import atomic_write_json, read_json

from .pipeline_dem import finished_stats

if TYPE_CHECKING:
    from .pipeline import Settings

__all__ = ["laws_path", "fit_record_path", "fit_model"]


def _mtime(path) -> float:
    return os.stat(path).st_mtime_ns / 1e9


def laws_path(s: Settings, model: str) -> Path:
    return s.root / f"laws_{model}.json"


def fit_record_path(s: Settings, model: str) -> Path:
    return s.root / f"fit_{model}.json"


def _fit_up_to_date(s: Settings, model: str, stats: list[Path]) -> dict | None:
    """The fit record if it was made from exactly ``stats`` after their last change."""
    rec_p = fit_record_path(s, model)
    if not rec_p.exists() or not stats:
        return None
    try:
        rec = read_json(rec_p)
        if set(rec["stats"]) != {os.path.realpath(p) for p in stats}:
            return None
    except (OSError, KeyError, TypeError, json.JSONDecodeError):
        return None
    if rec.get("status") == "fitted" and not _laws_current(laws_path(s, model)):
        return None
    if _mtime(rec_p) < max(_mtime(p) for p in stats):
        return None
    return rec


def _laws_current(path: Path) -> bool:
    """The laws file exists in the current schema version (an older one has no fit verdict,
    so the fit is redone to give it one)."""
    from .laws.model import SCHEMA_VERSION

    try:
        return read_json(path).get("schema_version") == SCHEMA_VERSION
    except (OSError, ValueError, AttributeError):
        return False


def fit_model(s: Settings, model: str, log=print) -> tuple[str, str | None]:
    """Fit ``laws_<model>.json`` from the model's finished runs; returns (status, error).

    Runs whose stats.json breaks the contract are left out (named in the record).  The
    record ``fit_<model>.json`` lists the runs, the left-out ones and the outcome; the fit
    table goes to ``fit_<model>.txt``.  status: "skipped" (up to date), "ran", "failed"
    (no laws file: the paper's eqs 7-9 are used downstream) or "none" (no finished runs).
    The verdict of each law (usable, or the problems) is logged and recorded; a law that is
    not usable is written marked, and the FE cases whose mode applies it fail (no fallback).
    """
    from dembc_common.files import atomic_write_text

    stats = finished_stats(s, model)
    good, rec_p = laws_path(s, model), fit_record_path(s, model)
    if not stats:
        for p in (good, rec_p):
            if p.exists():
                p.unlink()
        log(f"fit  {model}: no finished DEM runs; the FE uses the paper's eqs 7-9")
        return "none", "no finished DEM runs"
    rec = _fit_up_to_date(s, model, stats)
    if rec is not None:
        if rec.get("status") == "fitted":
            log(f"fit  {model}: laws_{model}.json up to date ({len(rec.get('used', []))} runs), "
                "skipped")
            from .laws import Laws, verdict_lines

            for line in verdict_lines(Laws.read(good)):
                log(f"fit  {model}: {line}")
            return "skipped", None
        log(f"fit  {model}: failed before on the same runs ({rec.get('error')}); the paper's "
            "eqs 7-9 are used, skipped")
        return "skipped", rec.get("error")
    from . import laws as L
    from .stats import InterfaceStats

    runs, excluded = [], []
    for p in stats:
        try:
            runs.append(InterfaceStats.read(p))
        except ValueError as exc:                      # StatsError: one line
            excluded.append({"path": str(p), "error": str(exc).strip().splitlines()[0]})
    for e in excluded:
        log(f"fit  {model}: left out: {e['error']}")
    record = {"schema": "dembc.pipeline_fit", "schema_version": 1, "model": model,
              "stats": sorted(os.path.realpath(p) for p in stats),
              "used": [r.path for r in runs], "excluded": excluded}
    try:
        if not runs:
            raise ValueError("no run satisfies the stats.json contract")
        laws = L.fit_laws(runs, s.rn_crit)
        points = L.points_from_stats(runs, s.rn_crit)
        text = L.fit_table(laws, points, f"{len(runs)} run(s), model {model}",
                        [Path(r.path).parent.name for r in runs])
    except ValueError as exc:                          # LawsError
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        if good.exists():
            good.unlink()
        atomic_write_json(rec_p, {**record, "status": "failed", "error": msg, "laws": None,
                                  "fallback": "paper eqs 7-9 (A = 0.5 Rn, B = 1 - Rn, C = 1/Rn)"})
        log(f"fit  {model}: FAILED: {msg}; the FE uses the paper's eqs 7-9")
        return "failed", msg
    if excluded:
        text += "\n\nleft out (stats.json contract):\n" + "\n".join(
            f"  {e['path']}: {e['error']}" for e in excluded)
    atomic_write_text(s.root / f"fit_{model}.txt", text + "\n")
    laws.write(good)
    verdict = {q: {"usable": laws.law(q).usable, "problems": list(laws.law(q).problems)}
               for q in L.QUANTITIES}
    atomic_write_json(rec_p, {**record, "status": "fitted", "error": None, "laws": good.name,
                              "verdict": verdict})
    log(f"fit  {model}: {len(runs)} runs -> laws_{model}.json ({laws.A.expression}, "
        f"{laws.B.expression}, {laws.C.expression})")
    rep = laws.provenance.get("replicates")
    if rep:
        ns = sorted({g["n"] for g in rep["groups"]})
        w = ", ".join(f"{q} {'1/s.e.²' if how.startswith('replicate') else 'unweighted'}"
                      for q, how in rep["weights"].items())
        log(f"fit  {model}: replicates: means over {'/'.join(map(str, ns))} seed(s) at "
            f"{len(rep['groups'])} R_n; weights: {w}")
    for line in L.verdict_lines(laws):
        log(f"fit  {model}: {line}")
    return "ran", None
