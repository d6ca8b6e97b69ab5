"""`dembc report`: every number from the run folders, the paper's from bridge.reference.

Synthetic pipeline folders are written here directly (stats.json, history.csv,
profiles.csv in the DEM contract; result.json/profiles.csv in the FE one), so the tests
run no simulation.  ``write_dem_case`` and ``write_fe_case`` are reused by test_pipeline.
"""
from __future__ import annotations

import json
import math
import os
import re

import numpy as np
import pytest

from bridge import reference
from bridge.cli import main
from bridge.report import collect, up_to_date, write_report

# the tests that check a figure draw them (marked ``figures``); the others write the report as
# without matplotlib (tests/conftest.py): drawing was 60 % of this file's time

D50 = 5e-4
U_MAX = 7e-3
RES = (6e-3, 7e-3)
T_PRIME = 0.12                              # N

#: synthetic laws per model: A = a Rn, B = 1 - b Rn (>= 0.02), C = c/Rn
TRUE = {"clumps": (0.45, 1.1, 0.6), "spheres": (0.9, 1.3, 0.8)}


def synthetic_values(model, rn):
    a, b, c = TRUE[model]
    A = a * rn
    B = max(1.0 - b * rn, 0.02)
    C = c / rn if rn > 0 else None
    return A, B, C


def write_dem_case(root, model, rn, *, preset_box=(8e-3, 3e-3, 10e-3), seed=1, u_max=U_MAX,
                   residual=RES, phi_peak=None, wall_s=100.0, n=141):
    """A finished DEM run folder (stats.json, history.csv, profiles.csv) consistent with
    the contract: the stats' peak/residual are those of the written curves."""
    folder = root / f"{model}_rn{rn:g}"
    folder.mkdir(parents=True, exist_ok=True)
    A, B, C = synthetic_values(model, rn)
    u = np.linspace(u_max / (n - 1), u_max, n)
    pk = phi_peak if phi_peak is not None else 20.0 + 14.0 * min(rn, 1.0) + (2 if model == "clumps" else 0)
    res = pk - 6.0 * min(rn, 1.0)
    phi = res + (pk - res) * (u / 1.5e-3) * np.exp(1 - u / 1.5e-3)
    eps_v = 0.03 * min(rn, 1.0) * (1 - np.exp(-u / 1e-3))
    coord = (7.0 if model == "clumps" else 4.5) + np.exp(-u / 1e-3)
    win = (u >= residual[0]) & (u <= residual[1])
    cols = ["step", "time", "u_x", "phi_w_deg", "phi_bottom_deg", "T", "N", "eps_v",
            "sigma_n_err", "coordination", "inertial_number", "kinetic_energy", "z_top", "leaked"]
    rows = []
    for i in range(n):
        rows.append([i * 100, i * 1e-3, u[i], phi[i], phi[i] - 1, 0.3, 0.4, eps_v[i], 0.001,
                     coord[i], 2e-4, 1e-6, 0.01, 0])
    (folder / "history.csv").write_text(",".join(cols) + "\n" + "\n".join(
        ",".join(repr(float(v)) if isinstance(v, float) else str(v) for v in r) for r in rows) + "\n")
    h = (np.arange(20) + 0.5) * D50
    ux = u_max * np.clip(B + (1 - B) * h / h[-1], 0, 1)
    om = (A * B * u_max / D50) * np.exp(-h / (3 * D50))
    prof = {"h": h, "h_d50": h / D50, "u_x": ux, "omega": om, "omega_d50_over_u": om * D50 / ux,
            "void_ratio": 0.6 + 0 * h, "count": 30 + 0 * h, "sigma11": 1e5 + 0 * h,
            "sigma22": 1e5 + 0 * h, "sigma12": 3e4 + 0 * h, "sigma21": 3e4 + 0 * h}
    (folder / "profiles.csv").write_text(",".join(prof) + "\n" + "\n".join(
        ",".join(repr(float(prof[k][i])) for k in prof) for i in range(len(h))) + "\n")
    slip = B * u_max
    omega = A * slip / D50
    m_prime = T_PRIME * D50 / C if C else 0.0
    stats = {
        "schema": "dembc.interface_stats", "schema_version": 1,
        "config": {"Rn": rn, "d50": D50, "model": model, "sigma_n": 1e5, "e0": 0.56,
                   "box": list(preset_box), "mode": "periodic", "velocity": 0.06,
                   "density_scaling": 1.0, "seed": seed},
        "results": {"phi_peak_deg": float(phi.max()), "u_peak": float(u[np.argmax(phi)]),
                    "phi_res_deg": float(phi[win].mean()), "eps_v_res": float(eps_v[win].mean()),
                    "coordination_max": float(coord.max()),
                    "coordination_res": float(coord[win].mean()), "u_x": u_max, "slip_u": slip,
                    "B": B, "omega": omega, "A": A, "n_prime": 0.4, "t_prime": T_PRIME,
                    "m_prime": m_prime, "C": C, "t_s_d50": 3.0 + 5 * min(rn, 1.0),
                    "inertial_number_max": 3e-4},
        "run": {"wall_clock_s": wall_s, "steps": 123456, "spheres": 1900, "grains": 1900},
        "files": {"history": "history.csv", "profiles": "profiles.csv"},
    }
    (folder / "stats.json").write_text(json.dumps(stats, indent=1))
    return folder


def write_fe_case(root, model, rn, mode, *, A=0.2, B=0.5, C=2.0, U=U_MAX, H=10e-3,
                  phi_peak=40.0, phi_end=33.0, t_s=5.0, laws_source="paper eqs 7-9"):
    folder = root / f"{model}_rn{rn:g}_{mode}"
    folder.mkdir(parents=True, exist_ok=True)
    Us = [0.5e-3 * k for k in range(1, 15)]
    res = {"schema": "dembc.fe_result", "schema_version": 1, "status": "converged",
           "wall_mode": mode, "A": A, "B": B, "C": C,
           "parameters": {"U_max": U, "H": H, "d50": D50},
           "history": {"U": Us, "phi_w_deg": [phi_end + (phi_peak - phi_end) * math.exp(-u / 2e-3)
                                              for u in Us]},
           "phi_w_peak_deg": phi_peak, "phi_w_res_deg": phi_end, "eps_v_res": 0.01,
           "t_s_d50": t_s, "solver": {"wall_time_s": 4.5, "steps": 300},
           "layer": {"ndofs": 1300}, "laws": {"source": laws_source}}
    (folder / "result.json").write_text(json.dumps(res))
    h = (np.arange(20) + 0.5) * D50
    lines = ["U,h,h_d50,u_x,u_y,omega,void_ratio,sigma_xy,sigma_yx,m_y,gamma_p"]
    for Ub in (U / 2, U):
        for hh in h:
            lines.append(",".join(repr(float(v)) for v in
                                  (Ub, hh, hh / D50, Ub * (B + (1 - B) * hh / H), 0.0,
                                   0.1 * math.exp(-hh / 1e-3), 0.6, 3e4, 3e4, 0.0, 0.1)))
    (folder / "profiles.csv").write_text("\n".join(lines) + "\n")
    return folder


def make_out(tmp_path, models=("clumps", "spheres"), rns=(1.0, 0.5, 0.1), fe=True,
             settings=True):
    out = tmp_path / "out"
    for m in models:
        for rn in rns:
            write_dem_case(out / "dem", m, rn)
    if fe:
        write_fe_case(out / "fe", "spheres", 0.5, "kinematic")
        write_fe_case(out / "fe", "spheres", 1.0, "fixed", phi_peak=47.0, phi_end=36.0)
    if settings:
        (out / "pipeline.json").write_text(json.dumps({
            "schema": "dembc.pipeline", "preset": "quick", "dem_overrides": {},
            "rn": list(rns), "models": list(models), "fe_bc": "kinematic", "material": "auto"}))
    return out


def md_section(md: str, title_start: str) -> str:
    """The text of the ``## <title_start>...`` section."""
    parts = re.split(r"^## ", md, flags=re.M)
    hits = [p for p in parts if p.startswith(title_start)]
    assert len(hits) == 1, title_start
    return hits[0]


def md_rows(md: str, first_cell: str) -> list[list[str]]:
    """Cells of the Markdown table rows starting with ``first_cell``."""
    rows = []
    for ln in md.splitlines():
        if ln.startswith("| "):
            cells = [c.strip() for c in ln.strip().strip("|").split("|")]
            if cells[0] == first_cell:
                rows.append(cells)
    return rows


def stats_of(out, model, rn):
    return json.loads((out / "dem" / f"{model}_rn{rn:g}" / "stats.json").read_text())["results"]


# ---------------------------------------------------------------------------------- tests
def test_table2_and_3_values_are_the_run_folders_and_bridge_reference(tmp_path):
    out = make_out(tmp_path)
    write_report(out)
    blob = json.loads((out / "report" / "report.json").read_text())
    t2 = blob["tables"]["table2"]
    # every model, every paper R_n plus ours
    assert {(r["model"], r["Rn"]) for r in t2} == {(m, rn) for m in ("clumps", "spheres")
                                                   for rn in reference.RN}
    for r in t2:
        res = stats_of(out, r["model"], r["Rn"]) if r["Rn"] in (1.0, 0.5, 0.1) else None
        for key in ("phi_peak_deg", "phi_res_deg", "eps_v_res"):
            cell = r[key]
            assert cell["paper"] == reference.value(key, r["Rn"], r["model"])
            if res is None:
                assert cell["ours"] is None and cell["diff"] is None
            else:
                assert cell["ours"] == res[key]                       # exactly the file's value
                assert cell["diff"] == pytest.approx(res[key] - cell["paper"], abs=1e-12)
    t3 = blob["tables"]["table3"]
    for r in t3:
        for key in ("A", "B", "t_s_d50"):
            assert r[key]["paper"] == reference.value(key, r["Rn"], r["model"])
    row = next(r for r in t3 if r["model"] == "clumps" and r["Rn"] == 0.5)
    assert row["A"]["ours"] == stats_of(out, "clumps", 0.5)["A"] == pytest.approx(0.225)
    assert row["A"]["paper"] == 0.20 and row["A"]["diff"] == pytest.approx(0.025)
    assert row["B"]["paper"] == 0.35                                  # section 4.2.2
    # the Markdown cells are those numbers, formatted
    md = (out / "report.md").read_text()
    res = stats_of(out, "spheres", 0.5)
    sph = {float(c[1]): c for c in md_rows(md_section(md, "2. "), "spheres")}
    cells = sph[0.5]
    assert cells[2] == f"{res['phi_peak_deg']:.1f}" and cells[3] == "44.0"
    assert cells[4] == f"{res['phi_peak_deg'] - 44.0:+.1f}"
    assert cells[5] == f"{res['phi_res_deg']:.1f}" and cells[6] == "32.0"
    # the bottom-wall friction (cells 8-13) is compared with Table 2's phi_w as well; these
    # synthetic stats have none: "–"
    assert cells[8] == cells[11] == "–" and cells[9] == "44.0" and cells[12] == "32.0"
    assert cells[14] == f"{100 * res['eps_v_res']:.2f}" and cells[15] == "3.00"
    assert sph[2.0][2] == "–" and sph[2.0][3] == "49.0"               # not run, paper shown


def test_c_coordination_times_and_fe_tables(tmp_path):
    out = make_out(tmp_path)
    write_report(out)
    tables = json.loads((out / "report" / "report.json").read_text())["tables"]
    c = next(r for r in tables["C"] if r["model"] == "clumps" and r["Rn"] == 0.1)
    assert c["C"]["ours"] == pytest.approx(6.0) and c["C"]["paper"] == 8.0     # section 4.2.5
    assert c["C"]["ratio"] == pytest.approx(6.0 / 8.0)
    z = next(r for r in tables["coordination"] if r["model"] == "clumps" and r["Rn"] == 1.0)
    assert z["max"]["ours"] == stats_of(out, "clumps", 1.0)["coordination_max"]
    assert z["max"]["paper"] == reference.COORDINATION_RN1["clumps"]["max"] == 9.0
    assert z["res"]["paper"] == 7.2
    fe = {(r["Rn"], r["mode"]): r for r in tables["fe"]}
    k = fe[(0.5, "kinematic")]
    dem = stats_of(out, "spheres", 0.5)
    assert k["phi_peak_deg"]["fe"] == 40.0 and k["phi_peak_deg"]["dem"] == dem["phi_peak_deg"]
    assert k["phi_peak_deg"]["diff"] == pytest.approx(40.0 - dem["phi_peak_deg"])
    assert k["phi_res_deg"]["diff"] == pytest.approx(33.0 - dem["phi_res_deg"])
    assert (k["A"], k["B"], k["C"]) == (0.2, 0.5, 2.0)
    assert (k["H"], k["U_max"]) == (10e-3, 7e-3)                      # from result.json
    assert fe[(1.0, "fixed")]["phi_peak_deg"]["fe"] == 47.0
    times = tables["times"]
    assert sum(r["wall_s"] for r in times if r["kind"] == "DEM") == pytest.approx(6 * 100.0)
    assert sum(r["wall_s"] for r in times if r["kind"] == "FE") == pytest.approx(2 * 4.5)
    md = (out / "report.md").read_text()
    assert "DEM 600 s, FE 9 s (10.2 min)" in md


def test_laws_table_reads_the_laws_file_and_the_papers_spheres_values(tmp_path):
    from bridge.laws import Laws, fit_laws
    from bridge.stats import read_stats

    out = make_out(tmp_path, models=("spheres",), rns=(1.0, 0.5, 0.25, 0.1))
    runs = [read_stats(p) for p in sorted((out / "dem").glob("*/stats.json"))]
    fit_laws(runs).write(out / "laws_spheres.json")
    write_report(out)
    rows = json.loads((out / "report" / "report.json").read_text())["tables"]["laws"]
    laws = Laws.read(out / "laws_spheres.json")
    a = next(r for r in rows if r["law"] == "A")
    assert a["source"] == "fitted" and a["coef"] == laws.A.params["a"]
    # spheres are compared with the paper's spheres values (Table 3), not eq 7 (clumps):
    # least squares of A = a Rn through (0.5, 0.25), (0.25, 0.07), (0.1, 0.03), (0.01, 0.01)
    a_paper = (0.5 * 0.25 + 0.25 * 0.07 + 0.1 * 0.03 + 0.01 * 0.01) / (0.25 + 0.0625 + 0.01 + 1e-4)
    assert a["paper_value"] == pytest.approx(a_paper, rel=1e-9) != reference.EQ7_A_SLOPE
    assert a["ratio"] == pytest.approx(laws.A.params["a"] / a_paper)
    # the synthetic A = 0.9 Rn over the interface runs (R_n < 0.75): a = 0.9 exactly
    assert laws.A.params["a"] == pytest.approx(0.9, rel=1e-9)
    md = (out / "report.md").read_text()
    assert f"a = {laws.A.params['a']:.4g}" in md
    assert "`A = 0.4513*Rn` (least squares on the paper's spheres values)" in md
    assert "Laws spheres: fitted from 4 run(s)" in md


@pytest.mark.figures
def test_missing_pieces_are_listed_not_fatal(tmp_path):
    out = make_out(tmp_path, models=("spheres",), rns=(0.5, 0.1), fe=False)
    # the settings asked for clumps too; one clumps case failed, one never started
    s = json.loads((out / "pipeline.json").read_text())
    s["models"] = ["clumps", "spheres"]
    (out / "pipeline.json").write_text(json.dumps(s))
    bad = out / "dem" / "clumps_rn0.5"
    bad.mkdir(parents=True)
    (bad / "error.txt").write_text("Traceback ...\nSimulationError: grain left the box\n")
    write_report(out)
    md = (out / "report.md").read_text()
    assert "clumps_rn0.5 failed**: SimulationError: grain left the box" in md
    assert "**Missing** requested DEM cases: clumps R_n = 0.5, clumps R_n = 0.1" in md
    assert "**No FE layers found**" in md and "_No FE layers found._" in md
    assert "the paper's eqs 7–9 are used** (not fitted (no laws file))" in md
    figs = json.loads((out / "report" / "report.json").read_text())["figures"]
    assert "profiles" in figs and "fe_dem_spheres" not in figs       # DEM profiles only
    for p in figs.values():
        assert (out / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({p})" in md
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


@pytest.mark.figures
def test_up_to_date_follows_the_inputs(tmp_path):
    out = make_out(tmp_path)
    assert not up_to_date(out)
    write_report(out)
    assert up_to_date(out)
    p = out / "dem" / "spheres_rn0.5" / "stats.json"
    t = os.stat(out / "report.md").st_mtime_ns
    os.utime(p, ns=(t + 10**9, t + 10**9))                  # a newer stats.json
    assert not up_to_date(out)
    write_report(out)
    assert up_to_date(out)
    import shutil

    shutil.rmtree(out / "fe" / "spheres_rn1_fixed")          # an input disappears
    assert not up_to_date(out)
    (out / "report" / "fig08_phi_peak_res.png").unlink()
    write_report(out)
    assert up_to_date(out) and (out / "report" / "fig08_phi_peak_res.png").exists()


def test_collect_reads_a_sweep_folder_without_dem_subfolder(tmp_path):
    root = tmp_path / "sweep"
    write_dem_case(root, "spheres", 0.25)
    write_dem_case(root, "spheres", 1.0)
    data = collect(root)
    assert [(c.model, c.rn, c.status) for c in data.dem] == [("spheres", 1.0, "finished"),
                                                            ("spheres", 0.25, "finished")]


def test_report_cli(tmp_path, capsys):
    out = make_out(tmp_path, models=("clumps",), rns=(0.5,), fe=False)
    assert main(["report", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out and (out / "report.md").exists()
    assert main(["report", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such folder" in err[0]
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert "no DEM run folders" in capsys.readouterr().err
    assert not (tmp_path / "empty" / "report.md").exists()


def test_no_minus_zero_in_differences():
    from bridge.report import fmt

    assert fmt(-0.04, "{:+.1f}") == "+0.0" and fmt(-0.04, "{:.1f}") == "0.0"
    assert fmt(-0.4, "{:+.1f}") == "-0.4" and fmt(None) == "–" and fmt(float("nan")) == "–"
    assert fmt(-2e-5, "{:+.3g}") == "-2e-05"


# figures: the real import check must run (and fail on the blocked import)
@pytest.mark.figures
def test_without_matplotlib_the_tables_are_still_written(tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_mpl(name, *a, **k):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError("no matplotlib")
        return real(name, *a, **k)

    out = make_out(tmp_path, models=("spheres",), rns=(0.5,), fe=False)
    monkeypatch.setattr(builtins, "__import__", no_mpl)
    write_report(out)
    md = (out / "report.md").read_text()
    assert "No figures: matplotlib is not installed" in md
    res = stats_of(out, "spheres", 0.5)
    assert md_rows(md_section(md, "2. "), "spheres")[3][2] == f"{res['phi_peak_deg']:.1f}"
    assert not list((out / "report").glob("*.png"))


def test_report_package_is_light_and_independent_of_the_pipeline():
    """bridge.report imports neither the pipeline nor the commands (no cycle), nor numpy or
    matplotlib until a figure is drawn."""
    import subprocess
    import sys

    code = ("import sys, bridge.report\n"
            "print(sorted(m for m in sys.modules if m in ('bridge.pipeline', 'bridge.cli', "
            "'numpy', 'matplotlib') or m.startswith('bridge.commands')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stdout + r.stderr


@pytest.mark.figures
def test_figures_are_written_atomically(tmp_path, monkeypatch):
    """A figure whose writing fails leaves the old PNG and no temp file."""
    import matplotlib.figure

    from bridge.report import figures

    out = make_out(tmp_path, models=("spheres",), rns=(0.5,), fe=False)
    write_report(out)
    png = out / "report" / "fig08_phi_peak_res.png"
    old = png.read_bytes()

    def broken(self, fname, **kw):
        with open(fname, "wb") as fh:
            fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", broken)
    with pytest.raises(OSError, match="disk full"):
        figures.fig_friction(collect(out), out / "report")
    assert png.read_bytes() == old
    assert not [p.name for p in (out / "report").iterdir() if p.name.startswith(".")]


@pytest.mark.figures
def test_section_6_shows_fe_against_dem_per_model_and_the_fe_material(tmp_path):
    """The per-model FE-vs-DEM figure, the FE cases table (what each applied, the material),
    the checked FE-vs-DEM table and the material lines; an error.txt newer than result.json
    makes the case failed (its last try failed)."""
    out = make_out(tmp_path, models=("spheres",), rns=(1.0, 0.5))
    s = json.loads((out / "pipeline.json").read_text())
    s["fe_material"] = "calibrated"
    (out / "pipeline.json").write_text(json.dumps(s))
    for f in (out / "fe").glob("*/result.json"):
        d = json.loads(f.read_text())
        d["material_source"] = {"name": "S0", "path": None, "sha256": None}
        f.write_text(json.dumps(d))
    write_report(out)
    md = (out / "report.md").read_text()
    sec = md_section(md, "6. ")
    assert "![spheres: FE against DEM at each R_n](report/fig_fe_dem_spheres.png)" in sec
    assert "clumps: FE against DEM" not in sec                 # no clumps FE case: no figure
    dem = stats_of(out, "spheres", 0.5)
    k = md_rows(sec, "spheres")
    cases = [r for r in k if len(r) == 9 and r[2] == "kinematic"]      # the FE cases table
    assert cases == [["spheres", "0.5", "kinematic", "0.2, 0.5, 2 (eqs 7–9)", "–", "S0", "10",
                      "7", "converged"]]                      # no laws file: eqs 7-9
    checked = [r for r in k if len(r) == 19]                  # the FE-vs-DEM table
    row = next(r for r in checked if r[1] == "0.5")
    # the synthetic stats.json has no residual window: the FE's value at U (*) is used
    d_pk = 40.0 - dem["phi_peak_deg"]
    assert row[3:7] == ["40.0", f"{dem['phi_peak_deg']:.1f}", f"{d_pk:+.1f}",
                        "✓" if abs(d_pk) <= 3 else "✗"]
    assert row[7] == "33.0*"
    assert "FE material spheres: **no calibrated material** (no calibrate record" in md
    # a newer error.txt: the last try failed, the old result.json is not shown as converged
    (out / "fe" / "spheres_rn0.5_kinematic" / "error.txt").write_text("boom: the layer broke\n")
    write_report(out)
    md = (out / "report.md").read_text()
    assert "**spheres_rn0.5_kinematic failed** (boom: the layer broke)" in md
