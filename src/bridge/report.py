"""The report of a pipeline folder: DEM versus the paper versus FE, as figures and tables.

``write_report(OUT)`` (``dembc report OUT``) reads

    OUT/dem/<model>_rn<R_n>/   stats.json, history.csv, profiles.csv   (DEM run folders;
                               a folder of run folders without dem/ works too)
    OUT/laws_<model>.json      fitted laws (none: the paper's eqs 7-9 are used)
    OUT/fit_<model>.json       the pipeline's fit record (error, runs left out)
    OUT/fe/<model>_rn<R_n>_<mode>/   result.json, profiles.csv          (FE layers)
    OUT/pipeline.json          the requested cases (optional)

and writes ``OUT/report.md`` with the PNG figures it embeds in ``OUT/report/`` and every
tabulated number in ``OUT/report/report.json``.  Numbers of ours come only from those files;
the paper's only from :mod:`bridge.reference` (each table names its table or section);
eqs 7-9 from :meth:`bridge.laws.Laws.paper`.  Missing pieces (a model not run, a failed case,
no FE) are listed, never fatal.  All files are written atomically, report.md last.

Figures (like the paper's): Fig. 7 phi_w and eps_v against u_x per R_n; Fig. 8 phi_peak and
phi_res against R_n with Table 2; Figs 13/15 and Table 3: t_s, B, A against R_n with eqs 7-8;
Fig. 24C / eq 9: C against R_n; Fig. 14: DEM and FE profiles of u_x and omega for three R_n;
DEM and FE phi_w; Fig. 20: coordination number histories.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from . import reference

MODELS = ("clumps", "spheres")
FIG_DIR = "report"
REPORT = "report.md"
DATA = "report.json"

#: marker per model (filled = ours, open = the paper)
_MARK = {"clumps": "o", "spheres": "s"}
_MODEL_COLOUR = {"clumps": "tab:blue", "spheres": "tab:red"}


# ============================================================================ reading
@dataclass
class DemCase:
    name: str
    folder: Path
    model: str | None
    rn: float | None
    status: str                       #: finished | failed | unfinished
    stats: dict | None = None
    history: dict | None = None
    profiles: dict | None = None
    error: str | None = None
    files: list = field(default_factory=list)   #: files read (for up_to_date)

    def r(self, key):
        """A result of stats.json as a finite float, or None."""
        if self.stats is None:
            return None
        return _num(self.stats.get("results", {}).get(key))


@dataclass
class FeCase:
    name: str
    folder: Path
    model: str
    rn: float
    mode: str
    status: str                       #: converged | not_converged | failed | missing
    result: dict | None = None
    profiles: dict | None = None
    error: str | None = None
    files: list = field(default_factory=list)


@dataclass
class LawsInfo:
    model: str
    laws: object                      #: bridge.laws.Laws
    source: str                       #: fitted | paper
    path: Path | None = None
    error: str | None = None
    files: list = field(default_factory=list)
    excluded: list = field(default_factory=list)   #: "case: why" of runs left out of the fit


@dataclass
class ReportData:
    out: Path
    dem_root: Path
    dem: list
    fe: list
    laws: dict
    settings: dict | None
    files: list

    def finished(self, model=None):
        return [c for c in self.dem if c.status == "finished" and (model is None or c.model == model)]

    def models(self):
        """Models with at least one finished DEM run, in MODELS order."""
        have = {c.model for c in self.finished()}
        return [m for m in MODELS if m in have]

    def case(self, model, rn):
        for c in self.finished(model):
            if c.rn == rn:
                return c
        return None

    def fe_cases(self, model=None, rn=None):
        return [f for f in self.fe if (model is None or f.model == model)
                and (rn is None or f.rn == rn)]


def _num(v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _first_error_line(path: Path) -> str:
    try:
        lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return "error"
    return lines[-1] if lines else "error"


def _read_json(path):
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def _dem_root(out: Path) -> Path:
    d = out / "dem"
    if d.is_dir():
        return d
    if out.is_dir() and any((p / "stats.json").is_file() for p in out.iterdir() if p.is_dir()):
        return out          # a sweep folder (dembc sweep -o out/)
    return d


def _read_dem(root: Path) -> list[DemCase]:
    from dem.io import read_history, read_profiles_csv

    from .pipeline import parse_dem_name

    cases = []
    if not root.is_dir():
        return cases
    for d in sorted(root.iterdir()):
        if not d.is_dir():
            continue
        parsed = parse_dem_name(d.name)
        stats_p = d / "stats.json"
        if not stats_p.is_file() and parsed is None:
            continue
        model, rn = parsed if parsed else (None, None)
        c = DemCase(d.name, d, model, rn, "unfinished")
        if stats_p.is_file():
            c.files.append(stats_p)
            try:
                c.stats = _read_json(stats_p)
                cfg = c.stats["config"]
                c.model, c.rn = cfg["model"], float(cfg["Rn"])
                c.status = "finished"
            except (OSError, KeyError, TypeError, ValueError) as exc:
                c.status, c.error = "failed", f"stats.json unreadable ({exc})"
            files = (c.stats or {}).get("files", {}) if c.status == "finished" else {}
            hp = d / files.get("history", "history.csv")
            pp = d / files.get("profiles", "profiles.csv")
            if c.status == "finished" and hp.is_file():
                c.files.append(hp)
                try:
                    c.history = read_history(hp)
                except (OSError, ValueError) as exc:
                    c.error = f"history.csv unreadable ({exc})"
            if c.status == "finished" and pp.is_file():
                c.files.append(pp)
                try:
                    c.profiles = read_profiles_csv(pp)
                except (OSError, ValueError) as exc:
                    c.error = f"profiles.csv unreadable ({exc})"
        elif (d / "error.txt").is_file():
            c.files.append(d / "error.txt")
            c.status, c.error = "failed", _first_error_line(d / "error.txt")
        cases.append(c)
    cases.sort(key=lambda c: (MODELS.index(c.model) if c.model in MODELS else 9,
                              -(c.rn if c.rn is not None else -1), c.name))
    return cases


def _read_laws(out: Path, models) -> dict:
    """Per model: the fitted laws (laws_<model>.json) or the paper's eqs 7-9, with the fit
    record's error and left-out runs (fit_<model>.json, written by the pipeline)."""
    from .laws import Laws

    info = {}
    for m in models:
        good, rec_p = out / f"laws_{m}.json", out / f"fit_{m}.json"
        rec, files = {}, []
        if rec_p.is_file():
            files.append(rec_p)
            try:
                rec = _read_json(rec_p)
            except (OSError, ValueError):
                rec = {}
        excluded = [str(e.get("error"))
                    for e in rec.get("excluded", []) if isinstance(e, dict)]
        if good.is_file():
            files.append(good)
            try:
                info[m] = LawsInfo(m, Laws.read(good), "fitted", good, files=files,
                                   excluded=excluded)
            except (OSError, ValueError) as exc:
                info[m] = LawsInfo(m, Laws.paper(), "paper", good,
                                   f"laws_{m}.json unreadable: {str(exc).splitlines()[0]}",
                                   files=files, excluded=excluded)
            continue
        err = rec.get("error") or "not fitted (no laws file)"
        info[m] = LawsInfo(m, Laws.paper(), "paper", None, err, files=files, excluded=excluded)
    return info


def _read_fe(root: Path) -> list[FeCase]:
    from dem.io import read_profiles_csv

    from .pipeline import parse_fe_name

    out = []
    if not root.is_dir():
        return out
    dirs = [(parse_fe_name(d.name), d) for d in root.iterdir() if d.is_dir()]
    dirs = sorted(((p, d) for p, d in dirs if p), key=lambda t: (
        MODELS.index(t[0][0]), -t[0][1], ("fixed", "kinematic", "static").index(t[0][2])))
    for parsed, d in dirs:
        if parsed is None:
            continue
        model, rn, mode = parsed
        c = FeCase(d.name, d, model, rn, mode, "missing")
        rp, pp, ep = d / "result.json", d / "profiles.csv", d / "error.txt"
        if rp.is_file():
            c.files.append(rp)
            try:
                c.result = _read_json(rp)
                c.status = c.result.get("status", "converged")
            except (OSError, ValueError) as exc:
                c.status, c.error = "failed", f"result.json unreadable ({exc})"
            if pp.is_file():
                c.files.append(pp)
                try:
                    c.profiles = read_profiles_csv(pp)
                except (OSError, ValueError) as exc:
                    c.error = f"profiles.csv unreadable ({exc})"
        elif ep.is_file():
            c.files.append(ep)
            c.status, c.error = "failed", _first_error_line(ep)
        out.append(c)
    return out


def collect(out) -> ReportData:
    """Read everything the report shows (no figure, no file written)."""
    out = Path(out)
    root = _dem_root(out)
    dem = _read_dem(root)
    settings = None
    files = []
    sp = out / "pipeline.json"
    if sp.is_file():
        files.append(sp)
        try:
            settings = _read_json(sp)
        except (OSError, ValueError):
            settings = None
    models = sorted({c.model for c in dem if c.model} | set((settings or {}).get("models", [])),
                    key=lambda m: MODELS.index(m) if m in MODELS else 99)
    models = [m for m in models if m in MODELS]
    laws = _read_laws(out, models)
    fe = _read_fe(out / "fe")
    for c in dem:
        files += c.files
    for li in laws.values():
        files += li.files
    for f in fe:
        files += f.files
    return ReportData(out, root, dem, fe, laws, settings, files)


def input_files(out) -> list[Path]:
    """Every file the report reads (its inputs)."""
    return collect(out).files


# ============================================================================ tables
def _diff(a, b):
    return None if a is None or b is None else a - b


def _ratio(a, b):
    return None if a is None or b is None or b == 0 else a / b


def _rn_rows(data: ReportData, model: str) -> list[float]:
    """Our R_n values of ``model`` and the paper's, rough to smooth."""
    ours = {c.rn for c in data.finished(model)}
    return sorted(ours | set(reference.RN), reverse=True)


def table2(data: ReportData) -> list[dict]:
    """Table 2: phi_peak, phi_res [deg], eps_v,res (fraction): ours, paper, ours - paper."""
    rows = []
    for m in data.models():
        for rn in _rn_rows(data, m):
            c = data.case(m, rn)
            row = {"model": m, "Rn": rn}
            for key, ref in (("phi_peak_deg", reference.PHI_PEAK_DEG),
                             ("phi_res_deg", reference.PHI_RES_DEG),
                             ("eps_v_res", reference.EPS_V_RES)):
                ours = c.r(key) if c else None
                paper = reference.value(key, rn, m)
                row[key] = {"ours": ours, "paper": paper, "diff": _diff(ours, paper)}
            rows.append(row)
    return rows


def table3(data: ReportData) -> list[dict]:
    """Table 3 (A), section 4.2.2 (B; t_s, Fig. 13a): ours, paper, ours - paper."""
    rows = []
    for m in data.models():
        for rn in _rn_rows(data, m):
            c = data.case(m, rn)
            row = {"model": m, "Rn": rn}
            for key in ("A", "B", "t_s_d50"):
                ours = c.r(key) if c else None
                paper = reference.value(key, rn, m)
                row[key] = {"ours": ours, "paper": paper, "diff": _diff(ours, paper)}
            rows.append(row)
    return rows


def table_c(data: ReportData) -> list[dict]:
    """C = t'd50/m' (section 4.2.5): ours, paper, ours/paper; t', m' of the run."""
    rows = []
    for m in data.models():
        for rn in _rn_rows(data, m):
            c = data.case(m, rn)
            ours = c.r("C") if c else None
            paper = reference.value("C", rn, m)
            rows.append({"model": m, "Rn": rn,
                         "C": {"ours": ours, "paper": paper, "ratio": _ratio(ours, paper)},
                         "t_prime": c.r("t_prime") if c else None,
                         "m_prime": c.r("m_prime") if c else None})
    return rows


def table_laws(data: ReportData) -> list[dict]:
    """Fitted laws against eqs 7-9 (section 5)."""
    from .laws import Laws

    paper = Laws.paper()
    rows = []
    for m, li in data.laws.items():
        for q in ("A", "B", "C"):
            law, pl = li.laws.law(q), paper.law(q)
            (pname, pval), = pl.params.items()
            coef = law.params.get(pname) if law.form == pl.form else None
            rows.append({"model": m, "law": q, "source": li.source, "error": li.error,
                         "expression": law.expression, "form": law.form,
                         "params": dict(law.params), "stderr": dict(law.stderr),
                         "paper_expression": pl.expression, "paper_param": pname,
                         "paper_value": pval, "coef": coef, "ratio": _ratio(coef, pval),
                         "r2": _num(law.r2), "n_points": law.n_points,
                         "Rn_range": list(law.Rn_range), "Rn_crit": li.laws.Rn_crit})
    return rows


def _fe_dem_pairs(data: ReportData):
    for f in data.fe:
        yield f, data.case(f.model, f.rn)


def table_fe(data: ReportData) -> list[dict]:
    """FE layer against the DEM run at the same R_n (residual = the FE's final state)."""
    rows = []
    for f, c in _fe_dem_pairs(data):
        r = f.result or {}
        li = data.laws.get(f.model)
        laws_src = (r.get("laws") or {}).get("source") if r else None
        row = {"model": f.model, "Rn": f.rn, "mode": f.mode, "status": f.status,
               "error": f.error, "laws": laws_src,
               "A": _num(r.get("A")), "B": _num(r.get("B")), "C": _num(r.get("C")),
               "U_max": _num((r.get("parameters") or {}).get("U_max")),
               "H": _num((r.get("parameters") or {}).get("H"))}
        for key, fek, demk in (("phi_peak_deg", "phi_w_peak_deg", "phi_peak_deg"),
                               ("phi_res_deg", "phi_w_res_deg", "phi_res_deg"),
                               ("eps_v_res", "eps_v_res", "eps_v_res"),
                               ("t_s_d50", "t_s_d50", "t_s_d50")):
            fe_v = _num(r.get(fek))
            dem_v = c.r(demk) if c else None
            row[key] = {"fe": fe_v, "dem": dem_v, "diff": _diff(fe_v, dem_v)}
        row["laws_fallback"] = bool(li is not None and li.source == "paper")
        rows.append(row)
    return rows


def table_coordination(data: ReportData) -> list[dict]:
    """Coordination number, maximum and residual (section 4.2.3: R_n = 1 only)."""
    rows = []
    for m in data.models():
        for c in sorted(data.finished(m), key=lambda c: -c.rn):
            ref = reference.COORDINATION_RN1.get(m, {}) if c.rn == 1.0 else {}
            rows.append({"model": m, "Rn": c.rn,
                         "max": {"ours": c.r("coordination_max"), "paper": ref.get("max")},
                         "res": {"ours": c.r("coordination_res"), "paper": ref.get("res")}})
    return rows


def table_times(data: ReportData) -> list[dict]:
    rows = []
    for c in data.finished():
        run = (c.stats or {}).get("run", {})
        rows.append({"kind": "DEM", "case": c.name, "wall_s": _num(run.get("wall_clock_s")),
                     "steps": run.get("steps"), "size": run.get("spheres"),
                     "grains": run.get("grains"), "status": c.status})
    for f in data.fe:
        r = f.result or {}
        sol = r.get("solver") or {}
        rows.append({"kind": "FE", "case": f.name, "wall_s": _num(sol.get("wall_time_s")),
                     "steps": sol.get("steps"),
                     "size": (r.get("layer") or {}).get("ndofs") if r else None,
                     "grains": None, "status": f.status})
    return rows


# ============================================================================ formatting
def fmt(v, spec="{:.3g}") -> str:
    """A table cell: '–' for missing values."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    text = spec.format(v)
    if text.startswith("-") and not any(ch in "123456789" for ch in text.split("e")[0]):
        text = ("+" if "+" in spec else "") + text[1:]      # no "-0.0"
    return text


def _pct(v):
    return None if v is None else 100.0 * v


def _md_table(head, rows) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def md_table2(rows) -> str:
    head = ["model", "R_n", "φ_peak ours [°]", "paper", "Δ", "φ_res ours [°]", "paper", "Δ",
            "ε_v,res ours [%]", "paper", "Δ"]
    out = []
    for r in rows:
        p, q, e = r["phi_peak_deg"], r["phi_res_deg"], r["eps_v_res"]
        out.append([r["model"], f"{r['Rn']:g}",
                    fmt(p["ours"], "{:.1f}"), fmt(p["paper"], "{:.1f}"), fmt(p["diff"], "{:+.1f}"),
                    fmt(q["ours"], "{:.1f}"), fmt(q["paper"], "{:.1f}"), fmt(q["diff"], "{:+.1f}"),
                    fmt(_pct(e["ours"]), "{:.2f}"), fmt(_pct(e["paper"]), "{:.2f}"),
                    fmt(_pct(e["diff"]), "{:+.2f}")])
    return _md_table(head, out)


def md_table3(rows) -> str:
    head = ["model", "R_n", "A ours", "paper", "Δ", "B ours", "paper", "Δ",
            "t_s ours [d50]", "paper", "Δ"]
    out = []
    for r in rows:
        a, b, t = r["A"], r["B"], r["t_s_d50"]
        out.append([r["model"], f"{r['Rn']:g}",
                    fmt(a["ours"]), fmt(a["paper"]), fmt(a["diff"], "{:+.3g}"),
                    fmt(b["ours"]), fmt(b["paper"]), fmt(b["diff"], "{:+.3g}"),
                    fmt(t["ours"], "{:.1f}"), fmt(t["paper"], "{:.1f}"), fmt(t["diff"], "{:+.1f}")])
    return _md_table(head, out)


def md_table_c(rows) -> str:
    head = ["model", "R_n", "C ours", "paper", "ours/paper", "t′ [N]", "m′ [N m]"]
    out = [[r["model"], f"{r['Rn']:g}", fmt(r["C"]["ours"]), fmt(r["C"]["paper"]),
            fmt(r["C"]["ratio"], "{:.2f}"), fmt(r["t_prime"]), fmt(r["m_prime"])] for r in rows]
    return _md_table(head, out)


def md_table_laws(rows) -> str:
    head = ["model", "law", "ours", "coefficient ± s.e.", "R²", "n", "paper (eq)",
            "ours/paper", "source"]
    eq = {"A": "eq 7", "B": "eq 8", "C": "eq 9"}
    out = []
    for r in rows:
        coef = ", ".join(f"{k} = {fmt(v, '{:.4g}')}" + (f" ± {fmt(r['stderr'].get(k), '{:.2g}')}"
                                                        if r["stderr"].get(k) is not None else "")
                         for k, v in r["params"].items())
        src = "fitted" if r["source"] == "fitted" else "paper's eqs 7–9 (no fit, see above)"
        out.append([r["model"], r["law"], f"`{r['expression']}`", coef, fmt(r["r2"], "{:.3f}"),
                    str(r["n_points"]), f"`{r['paper_expression']}` ({eq[r['law']]})",
                    fmt(r["ratio"], "{:.2f}"), src])
    return _md_table(head, out)


def md_table_fe(rows) -> str:
    head = ["model", "R_n", "mode", "A, B, C applied", "H [mm]", "U [mm]", "φ_peak FE [°]", "DEM",
            "Δ", "φ(end) FE [°]", "DEM φ_res", "Δ", "ε_v FE [%]", "DEM", "t_s FE [d50]", "DEM",
            "status"]
    out = []
    for r in rows:
        p, q, e, t = r["phi_peak_deg"], r["phi_res_deg"], r["eps_v_res"], r["t_s_d50"]
        abc = ("u = v = ω = 0" if r["mode"] == "fixed" else
               f"{fmt(r['A'])}, {fmt(r['B'])}, {fmt(r['C'])}")
        status = r["status"] + (f" ({r['error']})" if r["error"] else "")
        if r["laws_fallback"] and r["mode"] != "fixed":
            abc += " (eqs 7–9)"
        mm = lambda v: None if v is None else 1e3 * v  # noqa: E731
        out.append([r["model"], f"{r['Rn']:g}", r["mode"], abc, fmt(mm(r["H"]), "{:g}"),
                    fmt(mm(r["U_max"]), "{:g}"), fmt(p["fe"], "{:.1f}"), fmt(p["dem"], "{:.1f}"), fmt(p["diff"], "{:+.1f}"),
                    fmt(q["fe"], "{:.1f}"), fmt(q["dem"], "{:.1f}"), fmt(q["diff"], "{:+.1f}"),
                    fmt(_pct(e["fe"]), "{:.2f}"), fmt(_pct(e["dem"]), "{:.2f}"),
                    fmt(t["fe"], "{:.1f}"), fmt(t["dem"], "{:.1f}"), status])
    return _md_table(head, out)


def md_table_coordination(rows) -> str:
    head = ["model", "R_n", "Z_max ours", "paper", "Z_res ours", "paper"]
    out = [[r["model"], f"{r['Rn']:g}", fmt(r["max"]["ours"], "{:.2f}"),
            fmt(r["max"]["paper"], "{:.2f}"), fmt(r["res"]["ours"], "{:.2f}"),
            fmt(r["res"]["paper"], "{:.2f}")] for r in rows]
    return _md_table(head, out)


def md_table_times(rows) -> str:
    head = ["kind", "case", "wall time [s]", "steps", "spheres / FE DOFs", "grains", "status"]
    out = [[r["kind"], r["case"], fmt(r["wall_s"], "{:.1f}"), fmt(r["steps"], "{}"),
            fmt(r["size"], "{}"), fmt(r["grains"], "{}"), r["status"]] for r in rows]
    tot = {k: sum(r["wall_s"] for r in rows if r["kind"] == k and r["wall_s"] is not None)
           for k in ("DEM", "FE")}
    out.append(["**total**", "", f"DEM {tot['DEM']:.0f} s, FE {tot['FE']:.0f} s "
                f"({(tot['DEM'] + tot['FE']) / 60:.1f} min)", "", "", "", ""])
    return _md_table(head, out)


# ============================================================================ figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, folder: Path, name: str) -> str:
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / name
    tmp = folder / f".{name}.tmp"
    try:
        fig.savefig(tmp, format="png", dpi=110)
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            tmp.unlink()
        _plt().close(fig)
    return f"{FIG_DIR}/{name}"


def _colours(rns):
    """One colour per R_n (viridis, rough = dark), the same in every figure."""
    plt = _plt()
    rns = sorted(set(rns), reverse=True)
    cmap = plt.get_cmap("viridis")
    n = max(len(rns) - 1, 1)
    return {rn: cmap(0.9 * i / n) for i, rn in enumerate(rns)}


def _all_rns(data):
    return [c.rn for c in data.finished()] + [f.rn for f in data.fe] + list(reference.RN)


def fig_history(data, folder) -> str | None:
    """Fig. 7: phi_w and eps_v against u_x, one line per R_n."""
    models = [m for m in data.models() if any(c.history is not None for c in data.finished(m))]
    if not models:
        return None
    plt = _plt()
    col = _colours(_all_rns(data))
    fig, axs = plt.subplots(len(models), 2, figsize=(10, 3.6 * len(models)), squeeze=False)
    for i, m in enumerate(models):
        for c in sorted(data.finished(m), key=lambda c: -c.rn):
            if c.history is None:
                continue
            u = 1e3 * c.history["u_x"]
            axs[i, 0].plot(u, c.history["phi_w_deg"], color=col[c.rn], lw=1, label=f"R_n = {c.rn:g}")
            axs[i, 1].plot(u, 100 * c.history["eps_v"], color=col[c.rn], lw=1)
        axs[i, 0].set_ylabel(f"{m}: φ_w [°]")
        axs[i, 1].set_ylabel(f"{m}: ε_v [%] (dilation +)")
        axs[i, 0].legend(fontsize=8, ncol=2)
        for ax in axs[i]:
            ax.set_xlabel("u_x [mm]")
            ax.grid(alpha=0.3)
    fig.suptitle("Wall friction angle and volumetric strain against the box displacement (cf. Fig. 7)")
    fig.tight_layout()
    return _save(fig, folder, "fig07_phi_w_eps_v.png")


def fig_friction(data, folder) -> str | None:
    """Fig. 8: phi_peak and phi_res against R_n, ours and Table 2."""
    models = data.models()
    if not models:
        return None
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, ref, title in ((axs[0], "phi_peak_deg", reference.PHI_PEAK_DEG, "φ_w,max"),
                                (axs[1], "phi_res_deg", reference.PHI_RES_DEG, "φ_w,res")):
        for m in MODELS:
            pts = sorted((c.rn, c.r(key)) for c in data.finished(m) if c.r(key) is not None)
            if pts:
                ax.plot(*zip(*pts), marker=_MARK[m], color=_MODEL_COLOUR[m], label=f"{m} (ours)")
            ax.plot(reference.RN, ref[m], marker=_MARK[m], ls=":", mfc="none",
                    color=_MODEL_COLOUR[m], alpha=0.7, label=f"{m} (paper, Table 2)")
        ax.set_xlabel("R_n")
        ax.set_ylabel(f"{title} [°]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Peak and residual wall friction against roughness (cf. Fig. 8)")
    fig.tight_layout()
    return _save(fig, folder, "fig08_phi_peak_res.png")


def _law_curve(laws, q, grid):
    vals = []
    for rn in grid:
        v = laws.evaluate(float(rn))[q]
        vals.append(v if math.isfinite(v) else float("nan"))
    return vals


def fig_ts_b_a(data, folder) -> str | None:
    """Figs 13, 15, Table 3: t_s, B and A against R_n with eqs 7-8 and the fitted laws."""
    import numpy as np

    from .laws import Laws

    models = data.models()
    if not models:
        return None
    plt = _plt()
    grid = np.linspace(0.0, 2.05, 206)
    paper = Laws.paper()
    fig, axs = plt.subplots(1, 3, figsize=(14, 4))
    ylim_A = [0.0, 0.0]
    for m in MODELS:
        for ax, key in zip(axs, ("t_s_d50", "B", "A")):
            pts = sorted((c.rn, c.r(key)) for c in data.finished(m) if c.r(key) is not None)
            if pts:
                ax.plot(*zip(*pts), marker=_MARK[m], ls="", color=_MODEL_COLOUR[m],
                        label=f"{m} (DEM)")
                if key == "A":
                    ylim_A = [min(ylim_A[0], min(p[1] for p in pts)),
                              max(ylim_A[1], max(p[1] for p in pts))]
            ref = reference.points(key, m)
            if ref:
                shown = [(r, v) for r, v in ref if key != "A" or v < 5]   # sphere A at R_n >= 1: 1e4
                ax.plot(*zip(*shown), marker=_MARK[m], ls="", mfc="none", color=_MODEL_COLOUR[m],
                        alpha=0.7, label=f"{m} (paper)")
                if key == "A":
                    ylim_A[1] = max(ylim_A[1], max(v for _, v in shown))
                    off = [(r, v) for r, v in ref if v >= 5]
                    if off:
                        ax.text(0.5, 0.98, f"off scale, paper {m} (Table 3): " + ", ".join(
                            f"A({r:g}) = {v:g}" for r, v in off), transform=ax.transAxes,
                            ha="center", va="top", fontsize=7, color=_MODEL_COLOUR[m])
        for ax, key in zip(axs[1:], ("B", "A")):
            if m in data.laws and data.laws[m].source == "fitted":
                ax.plot(grid, _law_curve(data.laws[m].laws, key, grid), color=_MODEL_COLOUR[m],
                        lw=1, label=f"{m} fitted law")
        for f in data.fe_cases(m):
            v = _num((f.result or {}).get("t_s_d50"))
            if v is not None:
                axs[0].plot(f.rn, v, marker="x", ls="", color=_MODEL_COLOUR[m])
    axs[0].plot([], [], marker="x", ls="", color="k", label="FE layer")
    axs[0].axhline(reference.T_S_D50_EXPERIMENT_MAX, color="grey", ls="--", lw=0.8,
                   label="experiment max (section 4.2.2)")
    axs[1].plot(grid, _law_curve(paper, "B", grid), color="k", ls="--", lw=1, label="eq 8")
    axs[2].plot(grid, _law_curve(paper, "A", grid), color="k", ls="--", lw=1, label="eq 7")
    lo, hi = ylim_A
    axs[2].set_ylim(min(lo * 1.1, -0.02), max(hi * 1.15, 0.1))
    for ax, lab in zip(axs, ("t_s / d50", "B = u/u_x", "A = ω d50/u")):
        ax.set_xlabel("R_n")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Shear-zone thickness (cf. Fig. 13), slip ratio (cf. Fig. 15) and rotation "
                 "ratio (Table 3) against R_n")
    fig.tight_layout()
    return _save(fig, folder, "fig13_15_ts_B_A.png")


def fig_c(data, folder) -> str | None:
    """C = t'd50/m' against R_n (section 4.2.5, eq 9), log scale."""
    import numpy as np

    from .laws import Laws

    models = data.models()
    if not models:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    grid = np.geomspace(0.005, 2.05, 200)
    neg = []
    for m in MODELS:
        pts = sorted((c.rn, c.r("C")) for c in data.finished(m) if c.r("C") is not None)
        neg += [(m, r, v) for r, v in pts if v <= 0]
        pos = [(r, v) for r, v in pts if v > 0 and r > 0]
        if pos:
            ax.plot(*zip(*pos), marker=_MARK[m], ls="", color=_MODEL_COLOUR[m], label=f"{m} (DEM)")
        ref = reference.points("C", m)
        ax.plot(*zip(*ref), marker=_MARK[m], ls="", mfc="none", color=_MODEL_COLOUR[m],
                alpha=0.7, label=f"{m} (paper, section 4.2.5)")
        if m in data.laws and data.laws[m].source == "fitted":
            ax.plot(grid, _law_curve(data.laws[m].laws, "C", grid), color=_MODEL_COLOUR[m], lw=1,
                    label=f"{m} fitted law")
    ax.plot(grid, _law_curve(Laws.paper(), "C", grid), color="k", ls="--", lw=1, label="eq 9")
    ax.set_xscale("log")
    ax.set_yscale("log")
    if neg:
        ax.text(0.02, 0.02, "not shown (C ≤ 0): " + ", ".join(f"{m} R_n={r:g}: {v:.3g}"
                                                             for m, r, v in neg),
                transform=ax.transAxes, fontsize=7)
    ax.set_xlabel("R_n")
    ax.set_ylabel("C = t′ d50 / m′")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title("Wall force / wall moment against R_n")
    fig.tight_layout()
    return _save(fig, folder, "fig24_C.png")


def profile_rns(data) -> list[float]:
    """Up to three R_n for the profile figure: the roughest, the smoothest and the middle one
    of the runs with DEM profiles (preferring those that have an FE layer too)."""
    have = sorted({c.rn for c in data.finished() if c.profiles is not None}, reverse=True)
    both = [rn for rn in have if data.fe_cases(rn=rn)]
    pool = both if len(both) >= min(3, len(have)) else have
    if len(pool) <= 3:
        return pool
    return [pool[0], pool[len(pool) // 2], pool[-1]]


def _fe_block(f, U_target):
    """The FE profile block (dict of arrays) at the saved U closest to ``U_target``."""
    import numpy as np

    p = f.profiles
    if p is None or "U" not in p or len(p["U"]) == 0:
        return None, None
    Us = np.unique(p["U"])
    U = Us[-1] if U_target is None else Us[np.argmin(np.abs(Us - U_target))]
    sel = p["U"] == U
    return {k: np.asarray(v)[sel] for k, v in p.items()}, float(U)


def fig_profiles(data, folder) -> str | None:
    """Fig. 14: u_x/u_box and omega across the height, DEM against FE, three R_n."""
    rns = profile_rns(data)
    if not rns:
        return None
    plt = _plt()
    fig, axs = plt.subplots(2, len(rns), figsize=(4.2 * len(rns), 7.5), squeeze=False)
    ls = {"fixed": "-", "kinematic": "--", "static": ":"}
    for j, rn in enumerate(rns):
        for m in MODELS:
            c = data.case(m, rn)
            U_dem = None
            if c is not None and c.profiles is not None:
                U_dem = c.r("u_x")
                h = c.profiles["h_d50"]
                if U_dem:
                    axs[0, j].plot(c.profiles["u_x"] / U_dem, h, marker=_MARK[m], ms=3, lw=0.8,
                                   color=_MODEL_COLOUR[m], label=f"{m} DEM")
                axs[1, j].plot(c.profiles["omega"], h, marker=_MARK[m], ms=3, lw=0.8,
                               color=_MODEL_COLOUR[m], label=f"{m} DEM")
            for f in data.fe_cases(m, rn):
                blk, U = _fe_block(f, U_dem)
                if blk is None or not U:
                    continue
                axs[0, j].plot(blk["u_x"] / U, blk["h_d50"], ls=ls.get(f.mode, "-."), lw=1.5,
                               color=_MODEL_COLOUR[m], alpha=0.6, label=f"{m} FE {f.mode}")
                axs[1, j].plot(blk["omega"], blk["h_d50"], ls=ls.get(f.mode, "-."), lw=1.5,
                               color=_MODEL_COLOUR[m], alpha=0.6, label=f"{m} FE {f.mode}")
        axs[0, j].set_title(f"R_n = {rn:g}")
        axs[0, j].set_xlabel("u_x / u_box")
        axs[1, j].set_xlabel("ω [rad] (clockwise +)")
        for i in range(2):
            axs[i, j].set_ylabel("h / d50")
            axs[i, j].grid(alpha=0.3)
        axs[0, j].legend(fontsize=7)
    fig.suptitle("Profiles across the height at the residual state, DEM against FE (cf. Fig. 14)")
    fig.tight_layout()
    return _save(fig, folder, "fig14_profiles.png")


def fig_fe_phi(data, folder) -> str | None:
    """phi_w against u_x: DEM (solid) and the FE layer (dashed) per R_n."""
    models = [m for m in MODELS if any(f.result for f in data.fe_cases(m))]
    if not models:
        return None
    plt = _plt()
    col = _colours(_all_rns(data))
    fig, axs = plt.subplots(1, len(models), figsize=(max(9, 6 * len(models)), 4.5), squeeze=False)
    for ax, m in zip(axs[0], models):
        for f in sorted(data.fe_cases(m), key=lambda f: -f.rn):
            h = (f.result or {}).get("history") or {}
            if h.get("U") and h.get("phi_w_deg"):
                U = [1e3 * u for u in h["U"]]
                phi = [float("nan") if v is None else v for v in h["phi_w_deg"]]
                ax.plot(U, phi, ls="--" if f.mode != "static" else ":", color=col[f.rn],
                        label=f"FE {f.mode} R_n = {f.rn:g}")
        for c in sorted(data.finished(m), key=lambda c: -c.rn):
            if c.history is not None and data.fe_cases(m, c.rn):
                ax.plot(1e3 * c.history["u_x"], c.history["phi_w_deg"], color=col[c.rn], lw=0.8,
                        alpha=0.8, label=f"DEM R_n = {c.rn:g}")
        ax.set_xlabel("u_x [mm]")
        ax.set_ylabel("φ_w [°]")
        ax.set_title(m)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.suptitle("Wall friction: DEM (solid) against the Cosserat layer with the laws (dashed)")
    fig.tight_layout()
    return _save(fig, folder, "fig_fe_phi_w.png")


def fig_coordination(data, folder) -> str | None:
    """Fig. 20: coordination number against u_x, with section 4.2.3's values at R_n = 1."""
    models = [m for m in data.models() if any(c.history is not None for c in data.finished(m))]
    if not models:
        return None
    plt = _plt()
    col = _colours(_all_rns(data))
    fig, axs = plt.subplots(1, len(models), figsize=(max(9, 6 * len(models)), 4.5), squeeze=False)
    for ax, m in zip(axs[0], models):
        for c in sorted(data.finished(m), key=lambda c: -c.rn):
            if c.history is not None and "coordination" in c.history:
                ax.plot(1e3 * c.history["u_x"], c.history["coordination"], color=col[c.rn], lw=1,
                        label=f"R_n = {c.rn:g}")
        ref = reference.COORDINATION_RN1[m]
        ax.axhline(ref["max"], color="k", ls="--", lw=0.8, label="paper R_n = 1, max")
        ax.axhline(ref["res"], color="k", ls=":", lw=0.8, label="paper R_n = 1, residual")
        ax.set_xlabel("u_x [mm]")
        ax.set_ylabel("coordination number Z")
        ax.set_title(m)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Coordination number during shearing (cf. Fig. 20; paper values section 4.2.3)")
    fig.tight_layout()
    return _save(fig, folder, "fig20_coordination.png")


FIGURES = (("history", fig_history), ("friction", fig_friction), ("ts_B_A", fig_ts_b_a),
           ("C", fig_c), ("profiles", fig_profiles), ("fe_phi", fig_fe_phi),
           ("coordination", fig_coordination))


# ============================================================================ the report
def _rel(data, p: Path) -> str:
    try:
        return os.path.relpath(p, data.out)
    except ValueError:  # pragma: no cover - other drive
        return str(p)


def _status_lines(data: ReportData) -> list[str]:
    L = []
    s = data.settings
    if s:
        L.append(f"* Pipeline settings (`pipeline.json`): preset **{s.get('preset')}**, models "
                 f"{', '.join(s.get('models', []))}, R_n {', '.join(f'{r:g}' for r in s.get('rn', []))}, "
                 f"FE wall mode for R_n < R_crit: {s.get('fe_bc')}, FE material: {s.get('material')}"
                 + (f", DEM overrides {s.get('dem_overrides')}" if s.get("dem_overrides") else ""))
    presets = sorted({(c.stats or {}).get("config", {}).get("mode", "?") for c in data.finished()})
    if data.finished():
        L.append(f"* DEM runs: `{_rel(data, data.dem_root)}/` (mode: {', '.join(presets)})")
    for m in MODELS:
        fin = sorted((c.rn for c in data.finished(m)), reverse=True)
        bad = [c for c in data.dem if c.model == m and c.status != "finished"]
        if not fin and not bad:
            if data.settings is None or m in data.settings.get("models", []):
                L.append(f"* **{m}: no DEM runs found** (not run).")
            continue
        line = f"* {m}: {len(fin)} finished DEM run(s) at R_n = {', '.join(f'{r:g}' for r in fin) or '–'}"
        if bad:
            line += "; " + "; ".join(f"**{c.name} {c.status}**" + (f": {c.error}" if c.error else "")
                                     for c in bad)
        L.append(line)
    if data.settings:
        req = [(m, float(r)) for m in data.settings.get("models", []) for r in data.settings.get("rn", [])]
        missing = [f"{m} R_n = {r:g}" for m, r in req if data.case(m, r) is None]
        if missing:
            L.append(f"* **Missing** requested DEM cases: {', '.join(missing)}.")
    for m, li in data.laws.items():
        if li.source == "fitted":
            n = len((li.laws.provenance or {}).get("runs", []))
            L.append(f"* Laws {m}: fitted from {n} run(s), `{_rel(data, li.path)}`.")
        else:
            L.append(f"* Laws {m}: **the paper's eqs 7–9 are used** ({li.error}).")
        if li.excluded:
            L.append(f"  Left out of the {m} fit (stats.json contract): " + "; ".join(li.excluded))
    if data.fe:
        bad = [f for f in data.fe if f.status not in ("converged",)]
        L.append(f"* FE layers: {len(data.fe)} case(s) under `fe/`"
                 + (": " + "; ".join(f"**{f.name} {f.status}**" + (f" ({f.error})" if f.error else "")
                                     for f in bad) if bad else ", all converged") + ".")
    else:
        L.append("* **No FE layers found** under `fe/`.")
    return L


def _fig_md(figs, key, alt) -> str:
    p = figs.get(key)
    return f"![{alt}]({p})" if p else f"_No data for this figure ({alt})._"


def render(data: ReportData, figs: dict, tables: dict) -> str:
    from .laws import Laws

    paper = Laws.paper()
    L = [f"# dembc report: {data.out.name or data.out}", "",
         "What boundary conditions should an FE model use for this wall, and how good are they? "
         "DEM interface shear tests of sand against a saw-tooth wall of normalized roughness "
         "R_n = h_g/d50, the wall laws A, B, C fitted from them, and a micropolar (Cosserat) FE "
         "layer sheared with those laws as wall conditions.", "",
         f"Paper: {reference.CITATION} (values from `bridge.reference`; the table or section is "
         f"named with each). Our numbers are read from the run folders only. Eqs 7–9: "
         f"`{paper.A.expression}`, `{paper.B.expression}`, `{paper.C.expression}` for "
         f"0 ≤ R_n < {paper.Rn_crit:g}, fully rough (u = v = ω = 0) above.", "",
         "## What is here", "", *_status_lines(data), ""]
    L += ["## 1. Wall friction and volume change against the displacement (cf. Fig. 7)", "",
          _fig_md(figs, "history", "phi_w and eps_v against u_x"), "",
          "## 2. Peak and residual wall friction against R_n (cf. Fig. 8, Table 2)", "",
          _fig_md(figs, "friction", "phi_peak and phi_res against R_n"), "",
          "Ours against the paper's Table 2 (Δ = ours − paper; ε_v dilation positive):", "",
          md_table2(tables["table2"]) if tables["table2"] else "_No finished DEM runs._", "",
          "## 3. Shear zone, slip and rotation at the wall (cf. Figs 13, 15, Table 3, eqs 7–8)", "",
          _fig_md(figs, "ts_B_A", "t_s, B and A against R_n"), "",
          "A = ω d50/u (Table 3), B = u/u_x (section 4.2.2, clumps only), t_s / d50 "
          "(section 4.2.2, Fig. 13a, clumps only); Δ = ours − paper:", "",
          md_table3(tables["table3"]) if tables["table3"] else "_No finished DEM runs._", "",
          "## 4. Wall force over wall moment C (section 4.2.5, eq 9)", "",
          _fig_md(figs, "C", "C against R_n"), "",
          md_table_c(tables["C"]) if tables["C"] else "_No finished DEM runs._", "",
          "## 5. The wall laws used by the FE (section 5)", "",
          md_table_laws(tables["laws"]) if tables["laws"] else "_No laws (no model)._", "",
          "Fit tables: `fit_<model>.txt`; the laws files: `laws_<model>.json` (evaluate with "
          "`dembc laws laws_<model>.json --rn R`).", "",
          "## 6. DEM against the FE layer (cf. Fig. 14)", "",
          _fig_md(figs, "profiles", "DEM and FE profiles of u_x and omega"), "",
          _fig_md(figs, "fe_phi", "DEM and FE phi_w"), "",
          "The FE layer (height H, sheared to U; the pipeline takes both from the DEM preset) "
          "against the DEM run at the same R_n; φ(end) is the FE value at U, compared with the "
          "DEM residual φ_res; Δ = FE − DEM:", "",
          md_table_fe(tables["fe"]) if tables["fe"] else "_No FE layers found._", "",
          "## 7. Coordination number (cf. Fig. 20, section 4.2.3)", "",
          _fig_md(figs, "coordination", "coordination number against u_x"), "",
          md_table_coordination(tables["coordination"]) if tables["coordination"]
          else "_No finished DEM runs._", "",
          "## 8. Run times", "",
          md_table_times(tables["times"]) if tables["times"] else "_Nothing ran._", "",
          "## 9. Viewing the fields in ParaView", "",
          "* DEM grains: open `dem/<case>/particles.pvd` (a time series over u_x); apply "
          "Glyph → Sphere, scale by `radius`, colour by `rotation_y` (ω, clockwise +) or "
          "`displacement`. The walls: `wall_bottom_*.vtu`.",
          "* FE layer: open `fe/<case>/fields.xdmf` with the “Xdmf3 Reader” (time = U in m) or "
          "`fields_final.vtu`; point data `u`, `omega`, cell data `gamma_p`, stresses.",
          f"* Every number above is also in `{FIG_DIR}/{DATA}`.", ""]
    return "\n".join(L)


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        return _clean(obj.item())
    return obj


def write_report(out) -> Path:
    """Write OUT/report.md, OUT/report/*.png and OUT/report/report.json; returns report.md."""
    from .stats import atomic_write_text

    data = collect(out)
    folder = data.out / FIG_DIR
    figs = {}
    try:
        import matplotlib  # noqa: F401
        have_mpl = True
    except ImportError:
        have_mpl = False
    for key, fn in FIGURES if have_mpl else ():
        p = fn(data, folder)
        if p:
            figs[key] = p
    keep = {Path(p).name for p in figs.values()} | {DATA}
    if folder.is_dir():
        for f in folder.glob("fig*.png"):            # figures of data no longer there
            if f.name not in keep:
                f.unlink()
    tables = {"table2": table2(data), "table3": table3(data), "C": table_c(data),
              "laws": table_laws(data), "fe": table_fe(data),
              "coordination": table_coordination(data), "times": table_times(data)}
    inputs = sorted(_rel(data, p) for p in data.files)
    blob = {"schema": "dembc.report", "schema_version": 1, "figures": figs, "tables": tables,
            "inputs": inputs, "paper": reference.CITATION}
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / DATA, json.dumps(_clean(blob), indent=1, allow_nan=False) + "\n")
    path = data.out / REPORT
    text = render(data, figs, tables)
    if not have_mpl:
        text = text.replace("## What is here", "**No figures: matplotlib is not installed "
                            "(`pip install -e \".[plot]\"`).**\n\n## What is here", 1)
    atomic_write_text(path, text)
    return path


def up_to_date(out) -> bool:
    """report.md exists, is newer than every input, was made from the same inputs, and its
    figures are all there."""
    out = Path(out)
    md, js = out / REPORT, out / FIG_DIR / DATA
    if not (md.is_file() and js.is_file()):
        return False
    try:
        blob = _read_json(js)
    except (OSError, ValueError):
        return False
    data = collect(out)
    if sorted(_rel(data, p) for p in data.files) != blob.get("inputs"):
        return False
    if not all((out / p).is_file() for p in blob.get("figures", {}).values()):
        return False
    t = md.stat().st_mtime_ns
    return all(p.stat().st_mtime_ns <= t for p in data.files)
