"""FE against DEM, judged by the acceptance of issue 18 ("the FE layer must reproduce the DEM
it was built from"): the verdict of one row of :func:`bridge.report.tables.table_fe`.

Per FE case (model, R_n, wall mode) against the DEM at the same model and R_n (the mean over
replicates):

* phi_res: |FE - DEM| <= :data:`PHI_RES_TOL_DEG` (2 deg); the FE value is the mean of its
  phi_w over the DEM's residual window of u_x (its value at the last U when its history does
  not cover the window);
* phi_peak: |FE - DEM| <= :data:`PHI_PEAK_TOL_DEG` (3 deg);
* t_s (the shear-zone thickness [d50]):
  - where the DEM's t_s <= :data:`T_S_THIN_DEM_D50` (2 d50, at any R_n), or the DEM
    specimen slides on the wall as a block (``zone_state`` "sliding", B >= 0.95: no zone
    above the wall grains, docs/measurements.md): FE t_s <= :data:`T_S_THIN_FE_MAX_D50`
    (3 d50) — a zone of one or two grains is below the continuum's resolution, so only
    "thin" is asked for;
  - else at R_n >= :data:`T_S_RN_MIN` (0.25): |FE/DEM - 1| <= :data:`T_S_REL_TOL` (30 %);
    where the DEM's t_s is only a lower bound (its zone reaches the top cell,
    ``t_s_min_d50``) the FE must reach (1 - 30 %) of that bound;
  - the FE's zone is classified by the DEM's rule (:func:`fe_zone_state`: "sliding" where
    its wall slip at the DEM's u_x is at least ``dem.wall_measures.SLIDING_B`` = 95 % of u_x,
    the layer then moves as a block on the wall and has no zone whatever the decay length of
    its small wall rotation): a sliding FE meets "thin" and fails every rule that asks for a
    zone of the DEM's thickness;
  - else (R_n < 0.25 with a DEM zone thicker than 2 d50), and where the DEM's zone is
    detached from the wall or there is none (``zone_state`` "detached" / "none", or
    ``zone_attached`` false in an older stats.json: t_s undefined), t_s is shown, not
    judged.

A case passes when the FE converged, a DEM run is there, and every judged quantity is within
its tolerance; a quantity that should be judged but has no value fails.  The wall slip and
rotation are shown beside these (the laws' own check is docs/cosserat.md's; the acceptance's
2 % on them is against the law values, not the DEM's).  Tolerances are the issue's, not
tuned.  Plain Python (the one constant shared with the DEM's rule is imported when used).
"""
from __future__ import annotations

__all__ = ["PHI_RES_TOL_DEG", "PHI_PEAK_TOL_DEG", "T_S_REL_TOL", "T_S_RN_MIN",
           "T_S_THIN_DEM_D50", "T_S_THIN_FE_MAX_D50", "fe_zone_state", "judge", "t_s_rule",
           "TOLERANCES"]

#: issue 18, acceptance: FE phi_res within +-2 deg of the DEM's, phi_peak within +-3 deg
PHI_RES_TOL_DEG = 2.0
PHI_PEAK_TOL_DEG = 3.0
#: FE t_s within +-30 % of the DEM's at R_n >= 0.25 ...
T_S_REL_TOL = 0.30
T_S_RN_MIN = 0.25
#: ... and <= 3 d50 where the DEM's is <= 2 d50
T_S_THIN_DEM_D50 = 2.0
T_S_THIN_FE_MAX_D50 = 3.0

#: one line per rule, for the report and the benchmark
TOLERANCES = (f"φ_res: |FE − DEM| ≤ {PHI_RES_TOL_DEG:g}°; φ_peak: |FE − DEM| ≤ "
              f"{PHI_PEAK_TOL_DEG:g}°; t_s: FE ≤ {T_S_THIN_FE_MAX_D50:g} d50 where the DEM's "
              f"≤ {T_S_THIN_DEM_D50:g} d50 (or the DEM slides on the wall), else within "
              f"±{T_S_REL_TOL:.0%} at R_n ≥ {T_S_RN_MIN:g}, not judged for a detached DEM "
              "zone; an FE layer whose wall slip is ≥ 95 % of u_x slides as a block (no "
              "zone), by the DEM's rule (issue 18)")


def _within(diff, tol) -> dict:
    if diff is None:
        return {"ok": False, "why": "no value"}
    return {"ok": abs(diff) <= tol, "why": f"|Δ| = {abs(diff):.2f}° {'≤' if abs(diff) <= tol else '>'} {tol:g}°"}


def fe_zone_state(fe_B) -> str | None:
    """The FE layer's zone state by the DEM's rule (``dem.wall_measures.zone_state``):
    "sliding" where the fraction ``fe_B`` = u_w/u_x of its top displacement taken by the wall
    slip passes ``dem.wall_measures.slides`` (no zone in the layer), else None (the FE's t_s
    stands, as for an unknown fraction)."""
    from dem.wall_measures import slides

    if fe_B is None:
        return None
    return "sliding" if slides(fe_B) else None


def t_s_rule(rn: float, fe, dem, dem_lower_bound=None, dem_zone=None, fe_zone=None) -> dict:
    """The t_s verdict: ``{"ok": True | False | None (not judged), "rule", "why"}``; ``fe``,
    ``dem``, ``dem_lower_bound`` in d50 (None: undefined), ``dem_zone`` the DEM's
    ``zone_state`` ("attached", "detached", "sliding", "none", "mixed" over replicates) or
    None (unknown); ``fe_zone`` the FE's (:func:`fe_zone_state`: "sliding" or None)."""
    if dem is None and dem_zone in ("detached", "none", "mixed"):
        return {"ok": None, "rule": "not judged", "why": f"the DEM zone: {dem_zone}"}
    sliding = dem is None and dem_zone == "sliding"
    fe_slides = fe_zone == "sliding"
    if sliding or (dem is not None and dem <= T_S_THIN_DEM_D50):
        rule = (f"{'DEM slides on the wall' if sliding else 'thin DEM zone'} "
                f"(≤ {T_S_THIN_DEM_D50:g} d50): FE ≤ {T_S_THIN_FE_MAX_D50:g} d50")
        if fe_slides:
            return {"ok": True, "rule": rule,
                    "why": "the FE slides on the wall as a block too (no zone; ω-rule "
                           f"{'undefined' if fe is None else f'{fe:.1f} d50'})"}
        if fe is None:
            return {"ok": False, "rule": rule, "why": "FE t_s undefined"}
        ok = fe <= T_S_THIN_FE_MAX_D50
        return {"ok": ok, "rule": rule,
                "why": f"FE {fe:.2f} {'≤' if ok else '>'} {T_S_THIN_FE_MAX_D50:g} d50"}
    if rn < T_S_RN_MIN:
        return {"ok": None, "rule": "not judged",
                "why": f"R_n < {T_S_RN_MIN:g} and no thin DEM zone"}
    rule = f"±{T_S_REL_TOL:.0%} (R_n ≥ {T_S_RN_MIN:g})"
    if fe_slides and (dem is not None or dem_lower_bound is not None):
        return {"ok": False, "rule": rule if dem is not None else "DEM zone reaches the top",
                "why": "the FE slides on the wall as a block (no zone) where the DEM has one"}
    if dem is None and dem_lower_bound is not None:
        lo = (1.0 - T_S_REL_TOL) * dem_lower_bound
        rule = f"DEM ≥ {dem_lower_bound:.1f} d50 (zone reaches the top): FE ≥ {lo:.1f} d50"
        if fe is None:
            return {"ok": False, "rule": rule, "why": "FE t_s undefined"}
        return {"ok": fe >= lo, "rule": rule, "why": f"FE {fe:.2f} d50"}
    if dem is None:
        return {"ok": None, "rule": "not judged", "why": "DEM t_s undefined"}
    if fe is None:
        return {"ok": False, "rule": rule, "why": "FE t_s undefined"}
    rel = fe / dem - 1.0
    ok = abs(rel) <= T_S_REL_TOL
    return {"ok": ok, "rule": rule, "why": f"FE/DEM − 1 = {rel:+.0%}"}


def judge(row: dict) -> dict:
    """The verdict of one FE-vs-DEM row (:func:`bridge.report.tables.table_fe`):
    ``{"ok": bool, "phi_peak", "phi_res", "t_s": each {"ok", "why", ...}, "failed": [names
    of what failed, or why the case cannot be judged]}``."""
    out = {"phi_peak": _within(row["phi_peak_deg"]["diff"], PHI_PEAK_TOL_DEG),
           "phi_res": _within(row["phi_res_deg"]["diff"], PHI_RES_TOL_DEG)}
    ts = row["t_s_d50"]
    out["t_s"] = t_s_rule(row["Rn"], ts["fe"], ts["dem"], ts.get("dem_lower_bound"),
                          ts.get("dem_zone"), ts.get("fe_zone"))
    failed = []
    if row["status"] != "converged":
        failed.append(f"FE {row['status']}")
    if not row.get("has_dem"):
        failed.append("no DEM run at this R_n")
    failed += [k for k in ("phi_peak", "phi_res", "t_s") if out[k]["ok"] is False]
    out["failed"] = failed
    out["ok"] = not failed
    return out
