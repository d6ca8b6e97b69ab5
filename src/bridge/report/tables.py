"""The report's tables: our numbers (from :class:`~bridge.report.data.ReportData`) beside the
paper's (:mod:`bridge.reference`), as rows of plain values (``table_*``, written to
report.json) and as Markdown (``md_table_*``).

Units: angles in degrees, eps_v as a fraction (dilation positive; shown in percent),
lengths in m (shown in mm), wall times in s.  A missing value is None, shown as '–'.

Replicates (several seeds at one model and R_n): "ours" is the mean over the runs, and each
cell also holds its standard error "se" = sd/sqrt(n) (None for a single run) and "n"; the
Markdown shows "mean ± s.e." and an n column.  Without replicates the rows and the Markdown
are those of one run per R_n (no se, n).
"""
from __future__ import annotations

import math

from .. import reference
from ..wall_friction import FRICTION, friction_key
from .data import MM_PER_M, PERCENT, ReportData, num
from .validation import fe_zone_state, judge

__all__ = ["table2", "table3", "table_c", "table_laws", "table_fe", "table_materials",
           "table_coordination", "table_times", "fmt", "md_table2", "md_table3", "md_table_c",
           "md_table_laws", "md_table_fe", "md_table_fe_dem", "md_table_materials",
           "md_table_coordination", "md_table_times", "fe_window_mean", "fe_at"]

#: wall times are in s, their total is shown in min
S_PER_MIN = 60

#: Table 2 and Table 3 / section 4.2.2 in Markdown:
#: (key, column head, format, difference format, display factor)
_TABLE2_COLUMNS = (("phi_peak_deg", "φ_peak ours [°]", "{:.1f}", "{:+.1f}", None),
                   ("phi_res_deg", "φ_res ours [°]", "{:.1f}", "{:+.1f}", None),
                   ("phi_bottom_peak_deg", "bottom-wall φ_peak ours [°]", "{:.1f}", "{:+.1f}", None),
                   ("phi_bottom_res_deg", "bottom-wall φ_res ours [°]", "{:.1f}", "{:+.1f}", None),
                   ("eps_v_res", "ε_v,res ours [%]", "{:.2f}", "{:+.2f}", PERCENT),
                   ("eps_v_paper_res", "Δh/20 mm ours [%]", "{:.2f}", "{:+.2f}", PERCENT))
_TABLE3_COLUMNS = (("A", "A ours", "{:.3g}", "{:+.3g}", None),
                   ("B", "B ours", "{:.3g}", "{:+.3g}", None),
                   ("t_s_d50", "t_s ours [d50]", "{:.1f}", "{:+.1f}", None))
#: FE layer against DEM, the values read as they are: (row key, result.json key, stats.json
#: key); phi_res, the wall slip and rotation are computed (:func:`table_fe`)
_FE_DEM_KEYS = (("phi_peak_deg", "phi_w_peak_deg", "phi_w_peak"),
                ("eps_v_res", "eps_v_res", "eps_v_res"),
                ("t_s_d50", "t_s_d50", "t_s_d50"))
_EQ = {"A": "eq 7", "B": "eq 8", "C": "eq 9"}


# ============================================================================ values
def _diff(a, b):
    return None if a is None or b is None else a - b


def _ratio(a, b):
    return None if a is None or b is None or b == 0 else a / b


def _cases_by_rn(data: ReportData):
    """(model, R_n, our finished case or None) for every model we ran and every R_n of ours
    or the paper's, rough to smooth."""
    for m in data.models():
        ours = {c.rn for c in data.finished(m)}
        for rn in sorted(ours | set(reference.RN), reverse=True):
            yield m, rn, data.case(m, rn)


def _mean(data: ReportData, m, rn, key):
    """Our value of ``key`` at (m, rn): the mean over the replicates (one run: its value)."""
    st = data.stat(m, rn, key)
    return None if st is None else st.mean


def _spread(data: ReportData, m, rn, key) -> dict:
    """``{"se", "n"}`` of ``key`` at (m, rn) when the data has replicates, else ``{}``."""
    if not data.replicated:
        return {}
    st = data.stat(m, rn, key)
    return {"se": None if st is None else st.se, "n": 0 if st is None else st.n}


def _runs(data: ReportData, m, rn) -> dict:
    """``{"n_runs"}`` (finished runs at (m, rn)) when the data has replicates, else ``{}``."""
    if not data.replicated:
        return {}
    g = data.agg.group(m, rn)
    return {"n_runs": 0 if g is None else g.n_runs}


def _against_paper(data: ReportData, keys) -> list[dict]:
    """Per model and R_n: ``{key: {"ours", "paper", "diff" = ours - paper}}`` for ``keys``
    (with replicates also "se" and "n" of ours, the mean)."""
    rows = []
    for m, rn, c in _cases_by_rn(data):
        row = {"model": m, "Rn": rn, **_runs(data, m, rn)}
        for key in keys:
            ours = _mean(data, m, rn, key)
            paper = reference.value(key, rn, m)
            row[key] = {"ours": ours, "paper": paper, "diff": _diff(ours, paper),
                        **_spread(data, m, rn, key)}
        rows.append(row)
    return rows


def table2(data: ReportData) -> list[dict]:
    """Table 2: phi_peak, phi_res [deg], eps_v,res (fraction): ours, paper, ours - paper."""
    return _against_paper(data, [c[0] for c in _TABLE2_COLUMNS])


def table3(data: ReportData) -> list[dict]:
    """Table 3 (A), section 4.2.2 (B; t_s, Fig. 13a): ours, paper, ours - paper."""
    return _against_paper(data, [c[0] for c in _TABLE3_COLUMNS])


def table_c(data: ReportData) -> list[dict]:
    """C = t'd50/m' (section 4.2.5): ours, paper, ours/paper; t' [N], m' [N m] of the run."""
    rows = []
    for m, rn, c in _cases_by_rn(data):
        ours = _mean(data, m, rn, "C")
        paper = reference.value("C", rn, m)
        rows.append({"model": m, "Rn": rn, **_runs(data, m, rn),
                     "C": {"ours": ours, "paper": paper, "ratio": _ratio(ours, paper),
                           **_spread(data, m, rn, "C")},
                     "t_prime": _mean(data, m, rn, "t_prime"),
                     "m_prime": _mean(data, m, rn, "m_prime")})
    return rows


def _paper_law(paper, q: str, model: str, Rn_crit: float):
    """(the paper's law to compare a fitted law with, its source): eqs 7-9, which the paper
    fits to clumps, or for spheres the same form fitted by least squares to the paper's
    spheres values (Table 3's A, section 4.2.5's C) where it reports them (issue 17)."""
    pl = paper.law(q)
    if pl is None or model == "clumps":
        return pl, _EQ.get(q)
    import numpy as np

    from ..laws.fit import Points, fit_law

    pts = [(rn, v) for rn, v in reference.points(q, model) if rn < Rn_crit and (q != "C" or rn > 0)]
    if len(pts) < 2:
        return pl, _EQ.get(q)
    law = fit_law(Points(q, np.array([p[0] for p in pts]), np.array([p[1] for p in pts])),
                  pl.form, Rn_crit=Rn_crit)
    return law, f"least squares on the paper's {model} values"


def table_laws(data: ReportData) -> list[dict]:
    """Fitted laws against the paper's (section 5): eqs 7-9 for clumps, the paper's spheres
    values fitted in the same form for spheres (:func:`_paper_law`)."""
    from ..laws import Laws

    paper = Laws.paper()
    rows = []
    for m, li in data.laws.items():
        for q in ("A", "B", "C", "phi_w"):
            law = li.laws.law(q)
            if law is None:                 # no friction law (fit failed, or an older file)
                continue
            # None for phi_w: the paper gives Table 2, no equation
            pl, psource = _paper_law(paper, q, m, li.laws.Rn_crit)
            pname, pval = next(iter(pl.params.items())) if pl is not None else (None, None)
            coef = law.params.get(pname) if pl is not None and law.form == pl.form else None
            rows.append({"model": m, "law": q, "source": li.source, "error": li.error,
                         "expression": law.expression, "form": law.form,
                         "params": dict(law.params), "stderr": dict(law.stderr),
                         "paper_expression": None if pl is None else pl.expression,
                         "paper_source": psource,
                         "paper_param": pname, "paper_value": pval, "coef": coef,
                         "ratio": _ratio(coef, pval), "r2": num(law.r2),
                         "n_points": law.n_points, "Rn_range": list(law.Rn_range),
                         "Rn_crit": li.laws.Rn_crit, "verdict": law.verdict,
                         "problems": list(law.problems)})
    return rows


def fe_window_mean(U, y, lo: float, hi: float):
    """The mean of ``y(U)`` over ``lo <= U <= hi`` (trapezoids over the points inside; the
    FE's phi_w over the DEM's residual window), or None with fewer than two points there."""
    pts = [(u, v) for u, v in zip(U or [], y or []) if u is not None and v is not None
           and lo <= u <= hi]
    if len(pts) < 2 or pts[-1][0] <= pts[0][0]:
        return None
    area = sum(0.5 * (v0 + v1) * (u1 - u0) for (u0, v0), (u1, v1) in zip(pts, pts[1:]))
    return area / (pts[-1][0] - pts[0][0])


def fe_at(U, y, u):
    """``y`` linearly interpolated at ``u`` over the FE history ``U`` (ascending; held at the
    ends), or None."""
    pts = [(a, b) for a, b in zip(U or [], y or []) if a is not None and b is not None]
    if not pts or u is None:
        return None
    if u <= pts[0][0]:
        return float(pts[0][1])
    for (u0, v0), (u1, v1) in zip(pts, pts[1:]):
        if u0 <= u <= u1:
            return float(v0 + (v1 - v0) * (u - u0) / (u1 - u0)) if u1 > u0 else float(v1)
    return float(pts[-1][1])


def _dem_zone(data: ReportData, m, rn):
    """The DEM runs' ``zone_state`` at (m, rn) (attached, detached, sliding, none; an older
    stats.json: from ``zone_attached``), "mixed" when the replicates differ, None unknown."""
    states = set()
    for c in data.finished(m):
        if c.rn != rn:
            continue
        res = (c.stats or {}).get("results", {})
        st = res.get("zone_state")
        if st is None and isinstance(res.get("zone_attached"), bool):
            st = "attached" if res["zone_attached"] else "detached"
        states.add(st)
    if not states or None in states:
        return None
    return states.pop() if len(states) == 1 else "mixed"


def _dem_friction_key(data: ReportData, m, rn, key):
    """The DEM result the FE's wall friction is compared with: for ``key`` "phi_w" /
    "phi_w_peak" the bottom-wall friction where the runs at (m, rn) have it, else phi_w
    (:func:`bridge.wall_friction.friction_key`, the same choice as the friction law's fit); any
    other ``key`` as it is."""
    if key not in FRICTION:
        return key

    def has(k):
        st = data.stat(m, rn, k)
        return st is not None and st.n > 0 and st.missing == 0

    return friction_key(key, has)


def table_fe(data: ReportData) -> list[dict]:
    """FE layer against the DEM run at the same R_n (the mean over replicates); ``diff`` =
    FE - DEM.  phi_res: the FE's phi_w averaged over the DEM's residual window of u_x (the
    part of it the FE history reaches; ``fe_from`` "window"), or its value at the last U
    (``fe_from`` "end": no window in the DEM's stats.json, or fewer than two FE points in
    it).  Wall slip ``u_w`` [m] and
    rotation ``omega_w`` [rad, clockwise +]: the DEM's residual means (``slip_u``,
    ``omega``) and the FE's at the DEM's u_x.  t_s [d50] with the DEM's lower bound
    (``t_s_min_d50``) and zone state (attached, detached, sliding, none), and the FE's zone
    state by the DEM's rule (``fe_zone`` "sliding" where its wall slip at the DEM's u_x is at
    least SLIDING_B u_x, ``fe_B`` that fraction).  ``check``: the verdict of issue 18's
    tolerances (:func:`bridge.report.validation.judge`)."""
    rows = []
    for f in data.fe:
        c = data.case(f.model, f.rn)
        r = f.result or {}
        h = r.get("history") or {}
        li = data.laws.get(f.model)
        params = r.get("parameters") or {}
        fric = (r.get("laws") or {}).get("friction") or {}
        row = {"model": f.model, "Rn": f.rn, "mode": f.mode, "status": f.status,
               "error": f.error, "laws": (r.get("laws") or {}).get("source"),
               "A": num(r.get("A")), "B": num(r.get("B")), "C": num(r.get("C")),
               "phi_w_limit_deg": num(fric.get("phi_w_deg")),
               "material": r.get("material_source"),
               "U_max": num(params.get("U_max")), "H": num(params.get("H")),
               "has_dem": c is not None}
        for key, fek, demk in _FE_DEM_KEYS:
            demk = _dem_friction_key(data, f.model, f.rn, demk)
            fe_v = num(r.get(fek))
            dem_v = _mean(data, f.model, f.rn, demk) if c else None
            row[key] = {"fe": fe_v, "dem": dem_v, "diff": _diff(fe_v, dem_v),
                        **_spread(data, f.model, f.rn, demk)}
        # phi_res over the DEM's residual window
        win = c.residual_window() if c else None
        end = num(r.get("phi_w_res_deg"))
        mean = fe_window_mean(h.get("U"), h.get("phi_w_deg"), *win) if win else None
        fe_res = mean if mean is not None else end
        res_key = _dem_friction_key(data, f.model, f.rn, "phi_w")
        dem_res = _mean(data, f.model, f.rn, res_key) if c else None
        row["phi_res_deg"] = {"fe": fe_res, "dem": dem_res, "diff": _diff(fe_res, dem_res),
                              "fe_from": "window" if mean is not None else "end",
                              "fe_end": end, "window": list(win) if win else None,
                              "dem_key": res_key, **_spread(data, f.model, f.rn, res_key)}
        # the DEM t_s: a lower bound where the zone reaches the top, undefined if detached
        if c:
            row["t_s_d50"]["dem_lower_bound"] = (_mean(data, f.model, f.rn, "t_s_min_d50")
                                                 if row["t_s_d50"]["dem"] is None else None)
            row["t_s_d50"]["dem_zone"] = _dem_zone(data, f.model, f.rn)
        # the wall slip and rotation at the DEM's u_x
        u_x = _mean(data, f.model, f.rn, "u_x") if c else None
        imp = r.get("implied") or {}
        for key, hk, demk in (("u_w", "u_w", "slip_u"), ("omega_w", "omega_w", "omega")):
            fe_v = fe_at(h.get("U"), h.get(hk), u_x) if u_x is not None else None
            if fe_v is None:
                fe_v = num(imp.get(hk))
            dem_v = _mean(data, f.model, f.rn, demk) if c else None
            row[key] = {"fe": fe_v, "dem": dem_v, "diff": _diff(fe_v, dem_v)}
        row["u_x"] = u_x
        # the FE's zone state by the DEM's rule (slip fraction at the DEM's u_x)
        fe_B = (row["u_w"]["fe"] / u_x if row["u_w"]["fe"] is not None and u_x
                else num(imp.get("B")))
        row["t_s_d50"]["fe_B"] = fe_B
        row["t_s_d50"]["fe_zone"] = fe_zone_state(fe_B)
        row["laws_fallback"] = bool(li is not None and li.source == "paper")
        row["check"] = judge(row)
        rows.append(row)
    return rows


def table_materials(data: ReportData) -> list[dict]:
    """The FE material of each model: where it came from (the pipeline's calibration,
    ``calibrate_<model>.json``; S0; a file) and, when calibrated, per triax run the DEM's and
    the element test's phi_max, phi_res [deg]."""
    rows = []
    for m, mi in data.materials.items():
        rec = mi.record or {}
        rows.append({"model": m, "origin": mi.origin, "path": mi.path, "sha256": mi.sha256,
                     "status": rec.get("status"), "error": mi.error,
                     "choice": rec.get("choice"), "params": rec.get("params"),
                     "fits": rec.get("fits") or [], "sigma_ref": rec.get("sigma_ref")})
    return rows


def table_coordination(data: ReportData) -> list[dict]:
    """Coordination number, maximum and residual (section 4.2.3: R_n = 1 only)."""
    rows = []
    for m in data.models():
        for rn in reversed(data.rns(m)):
            ref = reference.COORDINATION_RN1.get(m, {}) if rn == 1.0 else {}
            rows.append({"model": m, "Rn": rn, **_runs(data, m, rn),
                         "max": {"ours": _mean(data, m, rn, "coordination_max"),
                                 "paper": ref.get("max"),
                                 **_spread(data, m, rn, "coordination_max")},
                         "res": {"ours": _mean(data, m, rn, "coordination_res"),
                                 "paper": ref.get("res"),
                                 **_spread(data, m, rn, "coordination_res")}})
    return rows


def table_times(data: ReportData) -> list[dict]:
    """Wall time [s], steps and size of every finished DEM run and every FE layer."""
    rows = []
    for c in data.finished():
        run = (c.stats or {}).get("run", {})
        rows.append({"kind": "DEM", "case": c.name, "wall_s": num(run.get("wall_clock_s")),
                     "steps": run.get("steps"), "size": run.get("spheres"),
                     "grains": run.get("grains"), "status": c.status})
    for f in data.fe:
        r = f.result or {}
        sol = r.get("solver") or {}
        rows.append({"kind": "FE", "case": f.name, "wall_s": num(sol.get("wall_time_s")),
                     "steps": sol.get("steps"), "size": (r.get("layer") or {}).get("ndofs"),
                     "grains": None, "status": f.status})
    return rows


# ============================================================================ Markdown
def fmt(v, spec="{:.3g}") -> str:
    """A table cell: '–' for missing values."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    text = spec.format(v)
    if text.startswith("-") and not any(ch in "123456789" for ch in text.split("e")[0]):
        text = ("+" if "+" in spec else "") + text[1:]      # no "-0.0"
    return text


def _scaled(v, factor):
    return None if v is None else factor * v


def _with_se(cell: dict, key: str, spec: str, factor=None, n_runs=None) -> str:
    """``cell[key]`` formatted, with " ± s.e." when the cell has one (replicates) and
    " (n = k)" when fewer of the runs than ``n_runs`` have the value."""
    def scale(v):
        return v if factor is None else _scaled(v, factor)

    text = fmt(scale(cell[key]), spec)
    if cell.get("se") is not None:
        text += " ± " + fmt(scale(cell["se"]), spec.replace("+", ""))
    if n_runs is not None and cell.get("n") is not None and 0 < cell["n"] < n_runs:
        text += f" (n = {cell['n']})"
    return text


def _cells(cell: dict, spec: str, diff_spec: str, keys=("ours", "paper", "diff"),
           factor=None, n_runs=None) -> list[str]:
    """The three cells of a value pair and its difference, each times ``factor`` if given;
    the first with its s.e. when it has one (:func:`_with_se`)."""
    def scale(v):
        return v if factor is None else _scaled(v, factor)

    return [_with_se(cell, keys[0], spec, factor, n_runs), fmt(scale(cell[keys[1]]), spec),
            fmt(scale(cell[keys[2]]), diff_spec)]


def _replicated(rows) -> bool:
    """Rows made from replicates carry "n_runs" (the finished runs at the R_n)."""
    return bool(rows) and "n_runs" in rows[0]


def _n_col(rows) -> list[str]:
    return ["n"] if _replicated(rows) else []


def _n_cell(r) -> list[str]:
    return [str(r["n_runs"])] if "n_runs" in r else []


def _md_table(head, rows) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _md_against_paper(rows, columns) -> str:
    """Rows of :func:`_against_paper` as Markdown: model, R_n, then ours, paper, Δ for each
    ``(key, head, format, difference format, display factor)`` of ``columns``."""
    head = (["model", "R_n", *_n_col(rows)]
            + [h for _, label, *_ in columns for h in (label, "paper", "Δ")])
    out = [[r["model"], f"{r['Rn']:g}", *_n_cell(r),
            *(cell for key, _, spec, diff_spec, factor in columns
              for cell in _cells(r[key], spec, diff_spec, factor=factor,
                                 n_runs=r.get("n_runs")))] for r in rows]
    return _md_table(head, out)


def md_table2(rows) -> str:
    """:func:`table2` as Markdown (eps_v in percent)."""
    return _md_against_paper(rows, _TABLE2_COLUMNS)


def md_table3(rows) -> str:
    """:func:`table3` as Markdown."""
    return _md_against_paper(rows, _TABLE3_COLUMNS)


def md_table_c(rows) -> str:
    head = ["model", "R_n", *_n_col(rows), "C ours", "paper", "ours/paper", "t′ [N]", "m′ [N m]"]
    out = [[r["model"], f"{r['Rn']:g}", *_n_cell(r),
            _with_se(r["C"], "ours", "{:.3g}", n_runs=r.get("n_runs")), fmt(r["C"]["paper"]),
            fmt(r["C"]["ratio"], "{:.2f}"), fmt(r["t_prime"]), fmt(r["m_prime"])] for r in rows]
    return _md_table(head, out)


def md_table_laws(rows) -> str:
    head = ["model", "law", "ours", "coefficient ± s.e.", "R²", "n", "paper (eq)",
            "ours/paper", "verdict", "source"]
    out = []
    for r in rows:
        coef = ", ".join(f"{k} = {fmt(v, '{:.4g}')}" + (f" ± {fmt(r['stderr'].get(k), '{:.2g}')}"
                                                        if r["stderr"].get(k) is not None else "")
                         for k, v in r["params"].items())
        src = "fitted" if r["source"] == "fitted" else "paper's eqs 7–9 (no fit, see above)"
        paper = (f"`{r['paper_expression']}` ({r.get('paper_source') or _EQ[r['law']]})" if r["paper_expression"]
                 else "Table 2 (values, no equation)")
        verdict = r.get("verdict", "unchecked")
        if r.get("problems"):
            verdict += ": " + r["problems"][0]
        out.append([r["model"], r["law"], f"`{r['expression']}`", coef, fmt(r["r2"], "{:.3f}"),
                    str(r["n_points"]), paper, fmt(r["ratio"], "{:.2f}"), verdict, src])
    return _md_table(head, out)


def _fe_dem(cell: dict, spec: str, diff_spec: str, factor=None) -> list[str]:
    """FE value, DEM value (the mean ± s.e. with replicates), FE - DEM."""
    def scale(v):
        return v if factor is None else _scaled(v, factor)

    return [fmt(scale(cell["fe"]), spec), _with_se(cell, "dem", spec, factor),
            fmt(scale(cell["diff"]), diff_spec)]


def _material_cell(mat) -> str:
    """result.json's material_source: "S0", or the file's name and the start of its hash."""
    if not isinstance(mat, dict):
        return "–"
    if mat.get("name") != "file":
        return str(mat.get("name"))
    name = str(mat.get("path") or "?").replace("\\", "/").rsplit("/", 1)[-1]
    return f"`{name}` ({str(mat.get('sha256') or '')[:_SHA_SHOWN]})"


#: hex digits of a SHA-256 shown in the tables (the whole hash is in report.json)
_SHA_SHOWN = 12


def md_table_fe(rows) -> str:
    """The FE cases: what each applied (A, B, C, the wall friction limit, the material), its
    layer and status."""
    head = ["model", "R_n", "mode", "A, B, C applied", "φ_w limit [°]", "material", "H [mm]",
            "U [mm]", "status"]
    out = []
    for r in rows:
        abc = ("u = v = ω = 0" if r["mode"] == "fixed" else
               f"{fmt(r['A'])}, {fmt(r['B'])}, {fmt(r['C'])}")
        if r["laws_fallback"] and r["mode"] != "fixed":
            abc += " (eqs 7–9)"
        status = r["status"] + (f" ({r['error']})" if r["error"] else "")
        out.append([r["model"], f"{r['Rn']:g}", r["mode"], abc,
                    fmt(r.get("phi_w_limit_deg"), "{:.1f}"), _material_cell(r.get("material")),
                    fmt(_scaled(r["H"], MM_PER_M), "{:g}"),
                    fmt(_scaled(r["U_max"], MM_PER_M), "{:g}"), status])
    return _md_table(head, out)


def _ok(check: dict) -> str:
    return {True: "✓", False: "✗", None: "·"}[check["ok"]]


def _t_s_fe(cell: dict) -> str:
    if cell.get("fe_zone") == "sliding":     # by the DEM's rule: no zone, whatever its ω decay
        return f"sliding (ω-rule {fmt(cell['fe'], '{:.1f}')})"
    return fmt(cell["fe"], "{:.1f}")


def _t_s_dem(cell: dict) -> str:
    if cell["dem"] is not None:
        return _with_se(cell, "dem", "{:.1f}")
    if cell.get("dem_lower_bound") is not None:
        return f"≥ {fmt(cell['dem_lower_bound'], '{:.1f}')}"
    return cell.get("dem_zone") if cell.get("dem_zone") not in (None, "attached") else "–"


def md_table_fe_dem(rows) -> str:
    """FE against DEM per model, R_n and wall mode: phi_peak, phi_res (the FE's over the DEM's
    residual window; * its value at U where there is none), t_s, the wall slip and rotation,
    each check (✓ within, ✗ outside the tolerance, · not judged) and the verdict."""
    head = ["model", "R_n", "mode", "φ_peak FE [°]", "DEM", "Δ", "", "φ_res FE [°]", "DEM", "Δ",
            "", "t_s FE [d50]", "DEM", "", "slip u_w FE [mm]", "DEM", "ω_w FE [rad]", "DEM",
            "verdict"]
    out = []
    for r in rows:
        ck, res = r["check"], r["phi_res_deg"]
        fe_res = fmt(res["fe"], "{:.1f}") + ("*" if res.get("fe_from") == "end" else "")
        verdict = "pass" if ck["ok"] else "**FAIL**: " + ", ".join(ck["failed"])
        out.append([r["model"], f"{r['Rn']:g}", r["mode"],
                    *_fe_dem(r["phi_peak_deg"], "{:.1f}", "{:+.1f}"), _ok(ck["phi_peak"]),
                    fe_res, _with_se(res, "dem", "{:.1f}"), fmt(res["diff"], "{:+.1f}"),
                    _ok(ck["phi_res"]),
                    _t_s_fe(r["t_s_d50"]), _t_s_dem(r["t_s_d50"]), _ok(ck["t_s"]),
                    fmt(_scaled(r["u_w"]["fe"], MM_PER_M), "{:.3f}"),
                    fmt(_scaled(r["u_w"]["dem"], MM_PER_M), "{:.3f}"),
                    fmt(r["omega_w"]["fe"], "{:.3g}"), fmt(r["omega_w"]["dem"], "{:.3g}"),
                    verdict])
    return _md_table(head, out)


def md_table_materials(rows) -> str:
    """Per model: the FE material and, when calibrated, per triax run the DEM's and the
    element test's phi_max and phi_res."""
    head = ["model", "FE material", "triax run", "σ_c [kPa]", "φ_max DEM [°]", "element",
            "φ_res DEM [°]", "element", "used"]
    out = []
    for r in rows:
        if r["origin"] == "calibrated" and r["status"] == "calibrated":
            what = (f"calibrated: `{r['path'].rsplit('/', 1)[-1]}` "
                    f"({(r['sha256'] or '')[:_SHA_SHOWN]})")
        elif r["origin"] == "calibrated":
            what = f"**not calibrated** ({r['error']})"
        elif r["origin"] == "file":
            what = f"file `{r['path']}` ({(r['sha256'] or '')[:_SHA_SHOWN]})"
        else:
            what = str(r["origin"])
        fits = r["fits"] or [None]
        for i, f in enumerate(fits):
            cells = ["–"] * 7 if f is None else [
                f["run"], fmt(_scaled(f["sigma_c"], 1e-3), "{:g}"),
                fmt(f["phi_max_deg"]["dem"], "{:.2f}"), fmt(f["phi_max_deg"]["fe"], "{:.2f}"),
                fmt(f["phi_res_deg"]["dem"], "{:.2f}"), fmt(f["phi_res_deg"]["fe"], "{:.2f}"),
                "yes" if f["used"] else "no"]
            out.append([r["model"] if i == 0 else "", what if i == 0 else "", *cells])
    return _md_table(head, out)


def md_table_coordination(rows) -> str:
    head = ["model", "R_n", *_n_col(rows), "Z_max ours", "paper", "Z_res ours", "paper"]
    out = [[r["model"], f"{r['Rn']:g}", *_n_cell(r),
            _with_se(r["max"], "ours", "{:.2f}", n_runs=r.get("n_runs")),
            fmt(r["max"]["paper"], "{:.2f}"),
            _with_se(r["res"], "ours", "{:.2f}", n_runs=r.get("n_runs")),
            fmt(r["res"]["paper"], "{:.2f}")] for r in rows]
    return _md_table(head, out)


def md_table_times(rows) -> str:
    head = ["kind", "case", "wall time [s]", "steps", "spheres / FE DOFs", "grains", "status"]
    out = [[r["kind"], r["case"], fmt(r["wall_s"], "{:.1f}"), fmt(r["steps"], "{}"),
            fmt(r["size"], "{}"), fmt(r["grains"], "{}"), r["status"]] for r in rows]
    tot = {k: sum(r["wall_s"] for r in rows if r["kind"] == k and r["wall_s"] is not None)
           for k in ("DEM", "FE")}
    out.append(["**total**", "", f"DEM {tot['DEM']:.0f} s, FE {tot['FE']:.0f} s "
                f"({(tot['DEM'] + tot['FE']) / S_PER_MIN:.1f} min)", "", "", "", ""])
    return _md_table(head, out)
