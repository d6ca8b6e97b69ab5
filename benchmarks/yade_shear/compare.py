"""dembc against YADE on the same box-mode shear specimen (issue 17, item 6).

    python benchmarks/yade_shear/compare.py RUN YADE [--rows N] [--rerun RUN2]

RUN is the dembc shear run folder (stats.json, history.csv, config.json) whose specimen
export_specimen.py exported; YADE the folder yshear.py wrote (yade_history.csv,
yade_state_KK.npz, yade_run.json).  The YADE data are measured by dembc's own code: each
residual state goes through ``ShearRun.interface_sample`` (profiles, wall-grain slip and
rotation, n', t', m', C, coordination) and the history and samples through
``shear_output.residual_profile`` and ``_results``, exactly what a dembc run writes into
stats.json (docs/measurements.md); these are dembc internals, so a change of theirs shows
here as an error, never as a silently different definition.  Prints a markdown table of phi_peak, phi_res, the
residual bottom-wall friction, eps_v, B, A and t_s, dembc beside YADE with the difference
and the issue's tolerance, then every reading of C of both codes, and, with ``--rows N``,
the first N history rows side by side.

Exit status: 0 all checked measures within tolerance (phi +-2 deg, B +-0.05, t_s +-2 d50);
1 some outside; 2 bad input; 3 a checked measure is missing (the YADE run stopped before
the residual window, or only one code resolves t_s; both sliding on the wall as a block,
zone_state "sliding", counts as agreement).
"""
from __future__ import annotations

import argparse
import glob
import json
import math
import os
import sys
from types import SimpleNamespace

import numpy as np

from dembc_common.files import read_json, sha256
from dem import measure
from dem.contacts import ContactSet
from dem.io import read_history
from dem.scenarios import shear_output
from dem.scenarios.shear_config import U_TOL, ShearBoxConfig
from dem.scenarios.shear_run import ShearRun

#: (stats key, label, tolerance or None, display scale) of the table; tolerances from
#: issue 17, item 6 (in the stats' units: degrees, a fraction, d50)
MEASURES = [("phi_peak_deg", "phi_peak [deg]", 2.0, 1.0),
            ("phi_res_deg", "phi_res [deg]", 2.0, 1.0),
            ("phi_bottom_res_deg", "phi_bottom residual [deg]", 2.0, 1.0),
            ("eps_v_res", "eps_v residual [%]", None, 100.0),
            ("B", "B", 0.05, 1.0),
            ("A", "A", None, 1.0),
            ("t_s_d50", "t_s [d50]", 2.0, 1.0),
            ("N_bottom_over_N_top_res", "N_bottom/N_top residual", None, 1.0),
            ("C", "C", None, 1.0),
            ("coordination_res", "Z residual", None, 1.0),
            ("sigma_n_err_max", "max |sigma_n error| [%]", None, 100.0),
            ("leaked_grains", "leaked grains", None, 1.0),
            ("phi_w_long_deg", "phi_w over the long window [deg]", None, 1.0),
            ("phi_bottom_long_deg", "phi_bottom over the long window [deg]", None, 1.0)]
#: the long window: history rows with u_x >= LONG_FROM u_max (the quick box: 2-5 mm, 60 rows
#: against the residual window's 20).  One quick-box run's phi_w wanders by 3-5 deg from one
#: mm to the next (rerunning a specimen on another thread count moved its residual phi_w by
#: up to 4.3 deg, benchmarks/RESULTS.md), so this mean over three times the rows is printed
#: beside the paper's residual measures as a less noisy estimate of the same friction.
LONG_FROM = 0.4
#: history columns printed by --rows (dembc/YADE)
ROW_COLUMNS = ("phi_w_deg", "N", "T", "N_bottom", "T_bottom", "eps_v", "coordination")


class YadeState(ShearRun):
    """One YADE state (yade_state_KK.npz) measured by dembc's ShearRun: the engine is
    replaced by the dump's arrays (the grains' X, u, theta; the member spheres' ``mx``,
    ``rad`` and grain index ``body``, or the grains themselves in a dump without ``mx``),
    the box position by the dump's u_x and x_mid."""

    def __init__(self, cfg: ShearBoxConfig, z, walls: dict, z_top0: float):
        self.cfg = cfg
        X = np.asarray(z["X"], float)
        n = len(X)
        mx = np.asarray(z["mx"], float) if "mx" in z else X
        body = np.asarray(z["body"], int) if "mx" in z else np.arange(n)
        cs = ContactSet(
            i=z["p_i"], j=z["p_j"], normal=z["p_normal"], overlap=z["p_overlap"],
            fn=np.einsum("pi,pi->p", z["p_force"], z["p_normal"]), force=z["p_force"],
            point=z["p_point"], moment=z["p_moment"], w_member=z["w_member"], w_wall=z["w_wall"],
            w_normal=z["w_normal"], w_overlap=z["w_overlap"], w_force=z["w_force"],
            w_point=z["w_point"], w_moment=z["w_moment"])
        system = SimpleNamespace(
            B=SimpleNamespace(x=X, theta=np.asarray(z["theta"], float), u=np.asarray(z["u"], float)),
            M=SimpleNamespace(x=mx, rad=np.asarray(z["rad"], float), body=body),
            n_bodies=n, contacts=lambda: cs)
        self.sp = SimpleNamespace(system=system, walls=walls, top=walls["top"],
                                  info={"z_top0": z_top0}, top_height=lambda: float(z["z_top"]))
        self._u, self._x_mid = float(z["u_box"]), float(z["x_mid"])
        self.state = {}
        self.q0 = None  # the dump holds no orientations: the omega readings are unknown

    def u_x(self) -> float:
        return self._u

    def x_mid(self) -> float:
        return self._x_mid


def yade_results(cfg: ShearBoxConfig, folder: str, walls: dict, z_top0: float) -> tuple[dict, dict]:
    """stats.json's "results" for the YADE run in ``folder`` (dembc's definitions) and its
    history."""
    h = read_history(os.path.join(folder, "yade_history.csv"))
    h["inertial_number"] = np.full(len(h["u_x"]), np.nan)     # not measured by yshear.py
    samples = []
    for path in sorted(glob.glob(os.path.join(folder, "yade_state_[0-9][0-9].npz"))):
        with np.load(path) as z:
            st = YadeState(cfg, {k: z[k] for k in z.files}, walls, z_top0)
        smp = st.interface_sample()
        samples.append({**smp, "u_x": st.u_x(), "sigma": smp["sigma"].tolist()})
    if not samples:
        return {}, h
    run = SimpleNamespace(cfg=cfg, state={"residual_samples": samples},
                          sp=SimpleNamespace(info={"z_top0": z_top0}))
    p = shear_output.residual_profile(run)
    return shear_output._results(run, h, p), h


def short_run_peaks(cfg: ShearBoxConfig, hd: dict, hy: dict, u_end: float) -> tuple[dict, dict]:
    """phi_peak of both histories cut at ``u_end`` (a YADE run stopped early), with the
    moving-average window of the full run."""
    window = min(shear_output.PEAK_WINDOW, shear_output.PEAK_WINDOW_FRACTION * cfg.u_max)

    def peak(h):
        u = np.asarray(h["u_x"], float)
        keep = u <= u_end + U_TOL
        return {"phi_peak_deg": measure.peak_and_residual(
            u[keep], np.asarray(h["phi_w_deg"], float)[keep], window=window,
            residual=cfg.residual).peak}
    return peak(hd), peak(hy)


def long_window(h: dict, u_max: float) -> dict:
    """phi_w = atan(sum T / sum N) and the bottom wall's atan(sum T_b / sum N_b) over the
    history rows with u_x >= LONG_FROM u_max [deg] (the rows' forces are means over equal
    steps, so the sums are the window's means); {} if no row is there."""
    sel = np.asarray(h["u_x"]) >= LONG_FROM * u_max - U_TOL
    if not sel.any():
        return {}

    def deg(t, n):
        return math.degrees(math.atan2(float(np.sum(np.asarray(h[t])[sel])),
                                       float(np.sum(np.asarray(h[n])[sel]))))

    return {"phi_w_long_deg": deg("T", "N"), "phi_bottom_long_deg": deg("T_bottom", "N_bottom")}


def _fmt(v, scale: float) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v * scale:.4g}"


def table(dem: dict, yade: dict, rerun: dict | None = None) -> tuple[list[str], int]:
    """Markdown lines and the exit status (0, 1 or 3; from ``dem`` against ``yade``).
    ``rerun``: a dembc rerun of the same specimen (``dembc shear --specimen-from``), shown
    in two more columns, its value and its difference from ``dem`` (the case's own spread)."""
    extra = " dembc rerun | rerun - dembc |" if rerun is not None else ""
    lines = ["| measure | dembc | YADE | YADE - dembc | tolerance | within |" + extra,
             "|---|---|---|---|---|---|" + ("---|---|" if rerun is not None else "")]
    outside = missing = False
    for key, label, tol, scale in MEASURES:
        a, b = dem.get(key), yade.get(key)
        if key == "t_s_d50" and a is None and b is None:
            za, zb = dem.get("zone_state"), yade.get("zone_state")
            if za == zb == "sliding":      # both slide on the wall as a block: no zone in either
                lines.append(f"| t_s [d50] | sliding | sliding | – | +-{tol:g} | yes (both "
                             f"slide, B >= 0.95) |" + (" – | – |" if rerun is not None else ""))
                continue
            key, label = "t_s_min_d50", "t_s lower bound [d50]"   # detached or unbounded
            a, b = dem.get(key), yade.get(key)
        if tol is None and a is None and b is None:
            continue
        have = all(v is not None and math.isfinite(float(v)) for v in (a, b))
        diff = (float(b) - float(a)) if have else None
        ok = ""
        if tol is not None:
            if not have:
                ok, missing = "missing", True
            elif abs(diff) <= tol:
                ok = "yes"
            else:
                ok, outside = "**no**", True
        more = ""
        if rerun is not None:
            c = rerun.get(key)
            both = all(v is not None and math.isfinite(float(v)) for v in (a, c))
            more = f" {_fmt(c, scale)} | {_fmt(float(c) - float(a) if both else None, scale)} |"
        lines.append(f"| {label} | {_fmt(a, scale)} | {_fmt(b, scale)} | {_fmt(diff, scale)} | "
                     f"{'' if tol is None else f'+-{tol:g}'} | {ok} |" + more)
    return lines, 1 if outside else 3 if missing else 0


def readings_table(dem: dict, yade: dict) -> list[str]:
    """Every reading of C (``C_readings``, docs/measurements.md) of both codes, or none."""
    a, b = dem.get("C_readings") or {}, yade.get("C_readings") or {}
    names = [n for n in sorted(a) if n in b]
    if not names:
        return []
    return (["| C reading | dembc | YADE |", "|---|---|---|"]
            + [f"| {n} | {_fmt(a[n], 1.0)} | {_fmt(b[n], 1.0)} |" for n in names])


def rows_table(hd: dict, hy: dict, n: int) -> list[str]:
    """The first ``n`` history rows of both codes (matched by u_x: both chunk alike)."""
    cols = [c for c in ROW_COLUMNS if c in hd and c in hy]
    lines = ["| u_x [mm] | " + " | ".join(f"{c} dembc / YADE" for c in cols) + " |",
             "|---|" + "---|" * len(cols)]
    for k in range(min(n, len(hd["u_x"]), len(hy["u_x"]))):
        if abs(hd["u_x"][k] - hy["u_x"][k]) > 1e-9:
            lines.append(f"| rows differ in u_x from row {k} on | |")
            break
        lines.append(f"| {1e3 * hd['u_x'][k]:.3f} | "
                     + " | ".join(f"{hd[c][k]:.4g} / {hy[c][k]:.4g}" for c in cols) + " |")
    return lines


class CompareError(ValueError):
    """Bad input: the message says which file or folder and why (exit status 2)."""


def read_rerun(run: str, rerun: str) -> dict:
    """The results of ``rerun``, a dembc rerun of ``run``'s specimen (the same specimen.npz)."""
    spec2 = os.path.join(rerun, "specimen.npz")
    if not os.path.isfile(os.path.join(rerun, "stats.json")) or not os.path.isfile(spec2):
        raise CompareError(f"{rerun} is not a finished dembc run with its specimen.npz")
    if sha256(spec2) != sha256(os.path.join(run, "specimen.npz")):
        raise CompareError(f"{rerun} sheared another specimen than {run} (specimen.npz differs); "
                           "make it with dembc shear --specimen-from RUN")
    res = dict(read_json(os.path.join(rerun, "stats.json"))["results"])
    cfg = read_json(os.path.join(rerun, "config.json"))["config"]
    res.update(long_window(read_history(os.path.join(rerun, "history.csv")), cfg["u_max"]))
    return res


def load_case(run: str, yade: str) -> SimpleNamespace:
    """One dembc run and the YADE run of its exported specimen, measured alike:
    ``cfg, dem, yade`` (stats.json "results" of each), ``hd, hy`` (histories), ``info``
    (yade_run.json), ``inp`` (yade_input.json) and ``note`` (set for a YADE run stopped
    before u_max: then ``dem``/``yade`` hold only the histories' peaks up to its end)."""
    for path in (os.path.join(run, "stats.json"), os.path.join(run, "config.json"),
                 os.path.join(run, "history.csv"), os.path.join(yade, "yade_history.csv"),
                 os.path.join(yade, "yade_run.json")):
        if not os.path.isfile(path):
            raise CompareError(f"{path} is missing (RUN: a finished dembc shear run; YADE: a "
                               "finished yshear.py run)")
    cfg = ShearBoxConfig.from_dict(read_json(os.path.join(run, "config.json"))["config"])
    spec = read_json(os.path.join(run, "specimen.json"))
    walls = {k: int(v) for k, v in spec["walls"].items()}
    info = read_json(os.path.join(yade, "yade_run.json"))
    if os.path.abspath(info["dir"]) != os.path.abspath(yade):
        inp = read_json(os.path.join(info["dir"], "yade_input.json"))
    else:
        inp = read_json(os.path.join(yade, "yade_input.json"))
    if os.path.abspath(inp["source"]) != os.path.abspath(run):
        raise CompareError(f"{yade} was exported from {inp['source']}, not {run}")
    dem = read_json(os.path.join(run, "stats.json"))["results"]
    yres, hy = yade_results(cfg, yade, walls, inp["shear"]["z_top0"])
    hd = read_history(os.path.join(run, "history.csv"))
    note = ""
    dem = {**dem, **long_window(hd, cfg.u_max)}
    yres = {**yres, **long_window(hy, cfg.u_max)}
    if info["u_max"] < cfg.u_max - U_TOL:   # a short YADE run: both histories up to its end
        dem, yres = short_run_peaks(cfg, hd, hy, info["u_max"])
        note = (f"\nYADE stopped at u_x = {info['u_max'] * 1e3:g} mm: phi_peak of both histories "
                "up to there; the residual measures need the full run (exit status 3).")
    return SimpleNamespace(cfg=cfg, dem=dem, yade=yres, hd=hd, hy=hy, info=info, inp=inp,
                           note=note)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="dembc shear run folder (stats.json, history.csv)")
    ap.add_argument("yade", help="folder written by yshear.py")
    ap.add_argument("--rows", type=int, default=0, help="also print the first N history rows")
    ap.add_argument("--rerun", metavar="RUN2",
                    help="a dembc rerun of RUN's specimen (dembc shear --specimen-from RUN, e.g. on "
                         "another thread count): its figures and their difference from RUN's")
    a = ap.parse_args(argv)
    if a.rows < 0:
        print(f"compare: --rows {a.rows} must be >= 0", file=sys.stderr)
        return 2
    try:
        rerun = read_rerun(a.run, a.rerun) if a.rerun else None
        c = load_case(a.run, a.yade)
    except CompareError as exc:
        print(f"compare: {exc}", file=sys.stderr)
        return 2
    cfg, info = c.cfg, c.info
    if rerun is not None and c.note:
        rerun = None   # a short YADE run compares the histories' peaks only
    lines, status = table(c.dem, c.yade, rerun)
    stats = json.load(open(os.path.join(a.run, "stats.json")))["run"]
    print(f"## dembc vs YADE: {cfg.model}, R_n = {cfg.Rn}, {c.inp['n_grains']} grains, "
          f"{cfg.length * 1e3:g} x {cfg.width * 1e3:g} mm, u_max {cfg.u_max * 1e3:g} mm "
          f"(YADE to {info['u_max'] * 1e3:g} mm)\n")
    print("\n".join(lines) + c.note)
    cs, cd = info["contacts_start"], info["contacts_start_dembc"]
    print(f"\nContacts at the start: pairs {cd['pairs']} / {cs['pairs']}, walls (dembc / YADE) "
          + ", ".join(f"{k} {cd['walls'][k]} / {cs[k]}" for k in cd["walls"])
          + f"; histories carried over: {info['histories_matched']}")
    print(f"Cost: dembc {stats.get('steps', 0) - stats.get('prep_steps', 0)} shear steps in "
          f"{stats.get('shear_wall_clock_s', float('nan')):.1f} s ({stats.get('threads')} thread(s)); "
          f"YADE {info['steps']} steps in {info['wall_s']:.1f} s ({info['steps_per_s']:.0f} steps/s, "
          f"{info['threads']} thread(s))")
    readings = readings_table(c.dem, c.yade)
    if readings:
        print("\nC, every reading of the paper's m' (no tolerance):\n\n" + "\n".join(readings))
    if a.rows:
        print()
        print("\n".join(rows_table(c.hd, c.hy, a.rows)))
    return status


if __name__ == "__main__":
    sys.exit(main())
