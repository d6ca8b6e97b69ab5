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
from .data import MM_PER_M, PERCENT, ReportData, num

__all__ = ["table2", "table3", "table_c", "table_laws", "table_fe", "table_coordination",
           "table_times", "fmt", "md_table2", "md_table3", "md_table_c", "md_table_laws",
           "md_table_fe", "md_table_coordination", "md_table_times"]

#: wall times are in s, their total is shown in min
S_PER_MIN = 60

#: Table 2 and Table 3 / section 4.2.2 in Markdown:
#: (key, column head, format, difference format, display factor)
_TABLE2_COLUMNS = (("phi_peak_deg", "φ_peak ours [°]", "{:.1f}", "{:+.1f}", None),
                   ("phi_res_deg", "φ_res ours [°]", "{:.1f}", "{:+.1f}", None),
                   ("eps_v_res", "ε_v,res ours [%]", "{:.2f}", "{:+.2f}", PERCENT))
_TABLE3_COLUMNS = (("A", "A ours", "{:.3g}", "{:+.3g}", None),
                   ("B", "B ours", "{:.3g}", "{:+.3g}", None),
                   ("t_s_d50", "t_s ours [d50]", "{:.1f}", "{:+.1f}", None))
#: FE layer against DEM: (row key, result.json key, stats.json key)
_FE_DEM_KEYS = (("phi_peak_deg", "phi_w_peak_deg", "phi_peak_deg"),
                ("phi_res_deg", "phi_w_res_deg", "phi_res_deg"),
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


def table_laws(data: ReportData) -> list[dict]:
    """Fitted laws against eqs 7-9 (section 5)."""
    from ..laws import Laws

    paper = Laws.paper()
    rows = []
    for m, li in data.laws.items():
        for q in ("A", "B", "C", "phi_w"):
            law = li.laws.law(q)
            if law is None:                 # no friction law (fit failed, or an older file)
                continue
            pl = paper.law(q)               # None for phi_w: the paper gives Table 2, no equation
            pname, pval = next(iter(pl.params.items())) if pl is not None else (None, None)
            coef = law.params.get(pname) if pl is not None and law.form == pl.form else None
            rows.append({"model": m, "law": q, "source": li.source, "error": li.error,
                         "expression": law.expression, "form": law.form,
                         "params": dict(law.params), "stderr": dict(law.stderr),
                         "paper_expression": None if pl is None else pl.expression,
                         "paper_param": pname, "paper_value": pval, "coef": coef,
                         "ratio": _ratio(coef, pval), "r2": num(law.r2),
                         "n_points": law.n_points, "Rn_range": list(law.Rn_range),
                         "Rn_crit": li.laws.Rn_crit, "verdict": law.verdict,
                         "problems": list(law.problems)})
    return rows


def table_fe(data: ReportData) -> list[dict]:
    """FE layer against the DEM run at the same R_n (residual = the FE's final state);
    ``diff`` = FE - DEM."""
    rows = []
    for f in data.fe:
        c = data.case(f.model, f.rn)
        r = f.result or {}
        li = data.laws.get(f.model)
        params = r.get("parameters") or {}
        row = {"model": f.model, "Rn": f.rn, "mode": f.mode, "status": f.status,
               "error": f.error, "laws": (r.get("laws") or {}).get("source"),
               "A": num(r.get("A")), "B": num(r.get("B")), "C": num(r.get("C")),
               "U_max": num(params.get("U_max")), "H": num(params.get("H"))}
        for key, fek, demk in _FE_DEM_KEYS:
            fe_v = num(r.get(fek))
            dem_v = _mean(data, f.model, f.rn, demk) if c else None
            row[key] = {"fe": fe_v, "dem": dem_v, "diff": _diff(fe_v, dem_v),
                        **_spread(data, f.model, f.rn, demk)}
        row["laws_fallback"] = bool(li is not None and li.source == "paper")
        rows.append(row)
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
        paper = (f"`{r['paper_expression']}` ({_EQ[r['law']]})" if r["paper_expression"]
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


def md_table_fe(rows) -> str:
    head = ["model", "R_n", "mode", "A, B, C applied", "H [mm]", "U [mm]", "φ_peak FE [°]", "DEM",
            "Δ", "φ(end) FE [°]", "DEM φ_res", "Δ", "ε_v FE [%]", "DEM", "t_s FE [d50]", "DEM",
            "status"]
    out = []
    for r in rows:
        abc = ("u = v = ω = 0" if r["mode"] == "fixed" else
               f"{fmt(r['A'])}, {fmt(r['B'])}, {fmt(r['C'])}")
        if r["laws_fallback"] and r["mode"] != "fixed":
            abc += " (eqs 7–9)"
        status = r["status"] + (f" ({r['error']})" if r["error"] else "")
        out.append([r["model"], f"{r['Rn']:g}", r["mode"], abc,
                    fmt(_scaled(r["H"], MM_PER_M), "{:g}"),
                    fmt(_scaled(r["U_max"], MM_PER_M), "{:g}"),
                    *_fe_dem(r["phi_peak_deg"], "{:.1f}", "{:+.1f}"),
                    *_fe_dem(r["phi_res_deg"], "{:.1f}", "{:+.1f}"),
                    *_fe_dem(r["eps_v_res"], "{:.2f}", "{:+.2f}", PERCENT)[:2],
                    *_fe_dem(r["t_s_d50"], "{:.1f}", "{:+.1f}")[:2], status])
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
