"""The report document: OUT/report.md (the figures, the tables, what is missing) and
OUT/report/report.json (every tabulated number), written atomically, report.md last;
:func:`up_to_date` tells whether they still match their inputs.
"""
from __future__ import annotations

import os
from pathlib import Path

from dembc_common.files import atomic_write_json, atomic_write_text, read_json

from .. import reference
from .data import DATA, FIG_DIR, MODELS, REPORT, ReportData, collect
from .figures import FIGURES
from .tables import (md_table2, md_table3, md_table_c, md_table_coordination, md_table_fe,
                     md_table_fe_dem, md_table_laws, md_table_materials, md_table_times, table2,
                     table3, table_c, table_coordination, table_fe, table_laws,
                     table_materials, table_times)
from .validation import TOLERANCES

__all__ = ["render", "write_report", "up_to_date"]

#: report.json: its schema, and its indent (one space: the tables are long)
_SCHEMA, _SCHEMA_VERSION = "dembc.report", 1
_JSON_INDENT = 1
_NO_MPL = ("**No figures: matplotlib is not installed (`pip install -e \".[plot]\"`).**\n\n")


def _rel(data, p: Path) -> str:
    try:
        return os.path.relpath(p, data.out)
    except ValueError:  # pragma: no cover - other drive
        return str(p)


def _rn_list(rns) -> str:
    return ", ".join(f"{r:g}" for r in rns)


def _settings_line(s: dict) -> str:
    return (f"* Pipeline settings (`pipeline.json`): preset **{s.get('preset')}**, models "
            f"{', '.join(s.get('models', []))}, R_n {_rn_list(s.get('rn', []))}, "
            + (f"seeds {', '.join(map(str, s['seeds']))}, " if s.get("seeds") else "")
            + f"FE wall mode for R_n < R_crit: {s.get('fe_bc')}, FE material: "
            + f"{s.get('fe_material', s.get('material'))}"
            + (f" (triax preset {s['triax'].get('preset')}, σ_c "
               + ", ".join(f"{v / 1e3:g}" for v in s["triax"].get("sigma_c", [])) + " kPa)"
               if isinstance(s.get("triax"), dict) else "")
            + (f", DEM overrides {s.get('dem_overrides')}" if s.get("dem_overrides") else ""))


def _dem_lines(data: ReportData) -> list[str]:
    """Per model: the finished DEM runs, the failed and unfinished ones; requested but missing."""
    L = []
    for m in MODELS:
        fin = sorted((c.rn for c in data.finished(m)), reverse=True)
        bad = [c for c in data.dem if c.model == m and c.status != "finished"]
        if not fin and not bad:
            if data.settings is None or m in data.settings.get("models", []):
                L.append(f"* **{m}: no DEM runs found** (not run).")
            continue
        if data.replicated:
            groups = sorted(data.agg.of_model(m), key=lambda g: -g.Rn)
            line = (f"* {m}: {len(fin)} finished DEM run(s) at R_n = "
                    + ", ".join(f"{g.Rn:g} (n = {g.n_runs})" for g in groups))
        else:
            line = f"* {m}: {len(fin)} finished DEM run(s) at R_n = {_rn_list(fin) or '–'}"
        if bad:
            line += "; " + "; ".join(f"**{c.name} {c.status}**" + (f": {c.error}" if c.error else "")
                                     for c in bad)
        L.append(line)
    if data.settings and data.settings.get("seeds"):
        req = [(m, float(r), sd) for m in data.settings.get("models", [])
               for sd in data.settings["seeds"] for r in data.settings.get("rn", [])]
        have = {(g.model, g.Rn, sd) for g in (data.agg.groups if data.agg else ())
                for sd in g.seeds}
        missing = [f"{m} R_n = {r:g} seed {sd}" for m, r, sd in req if (m, r, sd) not in have]
        if missing:
            L.append(f"* **Missing** requested DEM cases: {', '.join(missing)}.")
    elif data.settings:
        req = [(m, float(r)) for m in data.settings.get("models", []) for r in data.settings.get("rn", [])]
        missing = [f"{m} R_n = {r:g}" for m, r in req if data.case(m, r) is None]
        if missing:
            L.append(f"* **Missing** requested DEM cases: {', '.join(missing)}.")
    return L


def _laws_fe_lines(data: ReportData) -> list[str]:
    """The laws used per model (fitted or the paper's, runs left out), the FE layers."""
    L = []
    for m, li in data.laws.items():
        if li.source == "fitted":
            prov = li.laws.provenance or {}
            n = len(prov.get("runs", []))
            rep = prov.get("replicates")
            how = ""
            if rep:
                w = [q for q, s in (rep.get("weights") or {}).items()
                     if str(s).startswith("replicate")]
                how = (f" (fitted to the means over the seeds at each R_n; weighted by 1/s.e.²: "
                       f"{', '.join(w) or 'none'}; the others unweighted, see `fit_{m}.txt`)")
            L.append(f"* Laws {m}: fitted from {n} run(s), `{_rel(data, li.path)}`{how}.")
        else:
            L.append(f"* Laws {m}: **the paper's eqs 7–9 are used** ({li.error}).")
        if li.excluded:
            L.append(f"  Left out of the {m} fit (stats.json contract): " + "; ".join(li.excluded))
    for m, mi in data.materials.items():
        if mi.origin == "calibrated" and mi.error is None:
            L.append(f"* FE material {m}: calibrated from the pipeline's triaxial tests, "
                     f"`{_rel(data, Path(mi.path))}` (SHA-256 {mi.sha256}; "
                     f"`calibrate_{m}.txt`).")
        elif mi.origin == "calibrated":
            L.append(f"* FE material {m}: **no calibrated material** ({mi.error}); its FE "
                     "cases fail (the generic set S0 is not put in its place).")
        elif mi.origin == "S0":
            L.append(f"* FE material {m}: the generic sand set S0 (`--fe-material S0`), not "
                     "calibrated to this DEM sand.")
        else:
            L.append(f"* FE material {m}: the file `{mi.path}` (SHA-256 {mi.sha256}).")
    if data.fe:
        bad = [f for f in data.fe if f.status not in ("converged",)]
        L.append(f"* FE layers: {len(data.fe)} case(s) under `fe/`"
                 + (": " + "; ".join(f"**{f.name} {f.status}**" + (f" ({f.error})" if f.error else "")
                                     for f in bad) if bad else ", all converged") + ".")
    else:
        L.append("* **No FE layers found** under `fe/`.")
    return L


def _status_lines(data: ReportData) -> list[str]:
    """The "What is here" list: settings, DEM runs, laws, FE layers; what is missing."""
    L = [_settings_line(data.settings)] if data.settings else []
    if data.finished():
        presets = sorted({(c.stats or {}).get("config", {}).get("mode", "?") for c in data.finished()})
        L.append(f"* DEM runs: `{_rel(data, data.dem_root)}/` (mode: {', '.join(presets)})")
    if data.replicated:
        L.append("* **Replicates** (several seeds at one R_n): our values below are the mean "
                 "over the runs ± its standard error s.e. = sd/√n (sample sd), n = the runs "
                 "at that R_n (a cell's own n where fewer of them have the value); the figures "
                 "against R_n show ± s.e. error bars. Per run: `aggregate.json`/`.csv` (when "
                 "written by `--seeds`) and the run folders.")
    return L + _dem_lines(data) + _laws_fe_lines(data)


def _fig(key: str, alt: str):
    """A figure block: its Markdown image, or a line saying it has no data."""
    def block(figs, tables):
        p = figs.get(key)
        return f"![{alt}]({p})" if p else f"_No data for this figure ({alt})._"
    return block


def _fe_dem_figures(figs, tables):
    """The FE-vs-DEM figure of every model that has one."""
    found = [f"![{m}: FE against DEM at each R_n]({figs[f'fe_dem_{m}']})" for m in MODELS
             if f"fe_dem_{m}" in figs]
    return "\n\n".join(found) if found else "_No FE layers with a DEM run to draw._"


def _table(key: str, md, empty: str = "_No finished DEM runs._"):
    """A table block: ``md(rows)``, or ``empty`` without rows."""
    def block(figs, tables):
        return md(tables[key]) if tables[key] else empty
    return block


#: report.md after the introduction: (section title, blocks); a block is a text or a
#: function of (figures, tables)
_SECTIONS = (
    ("1. Wall friction and volume change against the displacement (cf. Fig. 7)",
     [_fig("history", "phi_w and eps_v against u_x")]),
    ("2. Peak and residual wall friction against R_n (cf. Fig. 8, Table 2)",
     [_fig("friction", "phi_peak and phi_res against R_n"),
      "Ours against the paper's Table 2 (Δ = ours − paper; ε_v dilation positive):",
      _table("table2", md_table2)]),
    ("3. Shear zone, slip and rotation at the wall (cf. Figs 13, 15, Table 3, eqs 7–8)",
     [_fig("ts_B_A", "t_s, B and A against R_n"),
      "A = ω d50/u (Table 3), B = u/u_x (section 4.2.2, clumps only), t_s / d50 "
      "(section 4.2.2, Fig. 13a, clumps only); Δ = ours − paper:",
      _table("table3", md_table3)]),
    ("4. Wall force over wall moment C (section 4.2.5, eq 9)",
     [_fig("C", "C against R_n"), _table("C", md_table_c)]),
    ("5. The wall laws used by the FE (section 5)",
     [_table("laws", md_table_laws, "_No laws (no model)._"),
      "Fit tables: `fit_<model>.txt`; the laws files: `laws_<model>.json` (evaluate with "
      "`dembc laws laws_<model>.json --rn R`)."]),
    ("6. DEM against the FE layer (cf. Fig. 14)",
     [_fig("profiles", "DEM and FE profiles of u_x and omega"),
      "Per model, one column per R_n: φ_w against u_x (the DEM's history.csv, the FE's "
      "result.json; the DEM's residual window shaded), and u_x/u_box and ω across the height "
      "(the DEM's residual-window means, profiles.csv; the FE profile saved at the U closest "
      "to the DEM's u_x):",
      _fe_dem_figures,
      "The FE layers (height H, sheared to U: both from the DEM preset), what each applied "
      "and the material:",
      _table("fe", md_table_fe, "_No FE layers found._"),
      "FE against the DEM run at the same R_n (Δ = FE − DEM). FE φ_res: the FE's φ_w "
      "averaged over the DEM's residual window of u_x (* its value at U where the DEM gives "
      "no window); slip u_w and rotation ω_w at the wall: the DEM's residual means, the FE's "
      f"at the DEM's u_x. Checks (✓ within, ✗ outside, · not judged): {TOLERANCES}; "
      "`python benchmarks/fe_vs_dem.py OUT` prints this table and exits 1 outside them.",
      _table("fe", md_table_fe_dem, "_No FE layers found._"),
      "The FE material of each model (from the pipeline's DEM triaxial tests, "
      "`calibrate_<model>.json`; element test = the calibrated material's plane-strain "
      "element test, docs/calibration.md):",
      _table("materials", md_table_materials, "_No FE material recorded._")]),
    ("7. Coordination number (cf. Fig. 20, section 4.2.3)",
     [_fig("coordination", "coordination number against u_x"),
      _table("coordination", md_table_coordination)]),
    ("8. Run times", [_table("times", md_table_times, "_Nothing ran._")]),
    ("9. Viewing the fields in ParaView",
     ["* DEM grains: open `dem/<case>/particles.pvd` (a time series over u_x); apply "
      "Glyph → Sphere, scale by `radius`, colour by `rotation_y` (ω, clockwise +) or "
      "`displacement`. The walls: `wall_bottom_*.vtu`.\n"
      "* FE layer: open `fe/<case>/fields.xdmf` with the “Xdmf3 Reader” (time = U in m) or "
      "`fields_final.vtu`; point data `u`, `omega`, cell data `gamma_p`, stresses.\n"
      f"* Every number above is also in `{FIG_DIR}/{DATA}`."]),
)


def _intro(data: ReportData) -> list[str]:
    from ..laws import Laws

    paper = Laws.paper()
    return [f"# dembc report: {data.out.name or data.out}", "",
            "What boundary conditions should an FE model use for this wall, and how good are they? "
            "DEM interface shear tests of sand against a saw-tooth wall of normalized roughness "
            "R_n = h_g/d50, the wall laws A, B, C fitted from them, and a micropolar (Cosserat) FE "
            "layer sheared with those laws as wall conditions.", "",
            f"Paper: {reference.CITATION} (values from `bridge.reference`; the table or section is "
            f"named with each). Our numbers are read from the run folders only. Eqs 7–9: "
            f"`{paper.A.expression}`, `{paper.B.expression}`, `{paper.C.expression}` for "
            f"0 ≤ R_n < {paper.Rn_crit:g}, fully rough (u = v = ω = 0) above.", "",
            "## What is here", "", *_status_lines(data), ""]


def render(data: ReportData, figs: dict, tables: dict) -> str:
    """report.md's text from the data, the figure paths (key -> path relative to OUT) and
    the tables (key -> rows)."""
    L = _intro(data)
    for title, blocks in _SECTIONS:
        L += [f"## {title}", ""]
        for b in blocks:
            L += [b if isinstance(b, str) else b(figs, tables), ""]
    return "\n".join(L)


def _have_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def _draw_figures(data: ReportData, folder: Path, have_mpl: bool) -> dict:
    """Draw every figure that has data (none without matplotlib); remove the figures of
    data no longer there.  Key -> path relative to OUT."""
    figs = {}
    for key, fn in FIGURES if have_mpl else ():
        p = fn(data, folder)
        if p:
            figs[key] = p
    keep = {Path(p).name for p in figs.values()} | {DATA}
    if folder.is_dir():
        for f in folder.glob("fig*.png"):
            if f.name not in keep:
                f.unlink()
    return figs


def _inputs(data: ReportData) -> list[str]:
    return sorted(_rel(data, p) for p in data.files)


def write_report(out) -> Path:
    """Write OUT/report.md, OUT/report/*.png and OUT/report/report.json; returns report.md."""
    data = collect(out)
    folder = data.out / FIG_DIR
    have_mpl = _have_matplotlib()
    figs = _draw_figures(data, folder, have_mpl)
    tables = {"table2": table2(data), "table3": table3(data), "C": table_c(data),
              "laws": table_laws(data), "fe": table_fe(data), "materials": table_materials(data),
              "coordination": table_coordination(data), "times": table_times(data)}
    blob = {"schema": _SCHEMA, "schema_version": _SCHEMA_VERSION, "figures": figs,
            "tables": tables, "inputs": _inputs(data), "paper": reference.CITATION}
    atomic_write_json(folder / DATA, blob, indent=_JSON_INDENT)
    text = render(data, figs, tables)
    if not have_mpl:
        text = text.replace("## What is here", _NO_MPL + "## What is here", 1)
    path = data.out / REPORT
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
        blob = read_json(js)
    except (OSError, ValueError):
        return False
    data = collect(out)
    if _inputs(data) != blob.get("inputs"):
        return False
    if not all((out / p).is_file() for p in blob.get("figures", {}).values()):
        return False
    t = md.stat().st_mtime_ns
    return all(p.stat().st_mtime_ns <= t for p in data.files)
