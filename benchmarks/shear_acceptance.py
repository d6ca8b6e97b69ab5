"""Acceptance of the direct interface shear test (issue 4) over a quick-preset sweep.

    dembc sweep --rn 1,0.01,0.5,0.25,0.1 --model clumps,spheres --preset quick -o out/dem
    python benchmarks/shear_acceptance.py out/dem [--json out/dem/acceptance.json]

Reads every ``<model>_rn<R_n>/stats.json`` of the sweep folder and prints, per model, a
table of our values beside the paper's (bridge.reference: Table 2 phi_w peak/residual,
eps_v, and the reported A, B, t_s), with the wall-clock time and grains of each run, then
the issue's checks:

* R_n = 0.01: phi_peak and phi_res = 18 +- 1.5 deg, B >= 0.95, t_s <= 2 d50;
* R_n = 1.0: 40 <= phi_peak <= 55, 28 <= phi_res <= 38, eps_v,res > 0, B <= 0.2, t_s >= 6 d50
  (where the rotation stays above 5 % of its maximum up to the top cell, t_s is null
  and ``t_s_min_d50``, the top cell's height, is the lower bound the check uses);
* phi_peak non-decreasing and B non-increasing over R_n = 0.01, 0.1, 0.25, 0.5, 1.0;
* the measured zone inertial number I <= 1e-3 (every history row) in every run.

The table also gives the largest |sigma_n error| of the top servo while shearing
(``sigma_n_err_max`` of stats.json, or read from history.csv for runs of before that
field): the issue asks for it to be reported, without a bound.

In a box-mode sweep (the ``quick`` preset since 2026-12-18) the friction checks read the
bottom-wall friction ``phi_bottom_*_deg`` (the paper's atan(T/N_top) is inflated by
N_bottom/N_top in a box shorter than the paper's), and a specimen sliding on the smooth wall
as a block (``zone_state`` "sliding") meets the thin-zone check.  Issue 17's acceptance is
benchmarks/box_acceptance.py.

Exit status 0 when every check of every model found holds, 1 otherwise (2: no runs).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # acceptance_report

ORDER = (0.01, 0.1, 0.25, 0.5, 1.0)


def load(root: str) -> dict[str, dict[float, dict]]:
    """{model: {R_n: stats}} of the finished cases under ``root``."""
    out: dict[str, dict[float, dict]] = {}
    for name in sorted(os.listdir(root)):
        p = os.path.join(root, name, "stats.json")
        if os.path.isfile(p):
            with open(p) as f:
                st = json.load(f)
            c = st["config"]
            st["_folder"] = os.path.join(root, name)
            out.setdefault(c["model"], {})[float(c["Rn"])] = st
    return out


def sigma_n_err_max(folder: str, st: dict) -> float:
    """Largest |sigma_n error| (fraction) while shearing: stats.json, else history.csv."""
    v = st["results"].get("sigma_n_err_max")
    if v is not None:
        return float(v)
    p = os.path.join(folder, "history.csv")
    if not os.path.isfile(p):
        return float("nan")
    from dem.io import read_history
    from dem.scenarios.shear_box import max_sigma_n_error

    h = read_history(p)
    return max_sigma_n_error(h["u_x"], h["sigma_n_err"])


def checks(runs: dict[float, dict]) -> list[tuple[str, bool, str]]:
    """(check, passed, what was measured) for one model's runs."""
    res = []

    box = all(st["config"].get("mode") == "box" and
              st["results"].get("phi_bottom_res_deg") is not None for st in runs.values())
    # box mode: the wall's friction is atan(T_bottom/N_bottom); the paper's atan(T/N_top)
    # carries N_bottom/N_top in a box shorter than the paper's (benchmarks/box_acceptance.py)
    PHI = ({"phi_peak_deg": "phi_bottom_peak_deg", "phi_res_deg": "phi_bottom_res_deg"}
           if box else {})

    def r(rn, key):
        v = runs[rn]["results"].get(PHI.get(key, key))
        return float("nan") if v is None else float(v)

    if 0.01 in runs:
        pk, rs, B, ts = (r(0.01, k) for k in ("phi_peak_deg", "phi_res_deg", "B", "t_s_d50"))
        res.append(("R_n 0.01: phi_peak, phi_res = 18 +- 1.5 deg",
                    abs(pk - 18) <= 1.5 and abs(rs - 18) <= 1.5, f"{pk:.2f}, {rs:.2f}"))
        res.append(("R_n 0.01: B >= 0.95", B >= 0.95, f"{B:.3f}"))
        if runs[0.01]["results"].get("zone_state") == "sliding":    # a block on the wall
            res.append(("R_n 0.01: t_s <= 2 d50", True, "sliding (no zone above the wall grains)"))
        else:
            res.append(("R_n 0.01: t_s <= 2 d50", ts <= 2, f"{ts:.1f}"))
    if 1.0 in runs:
        pk, rs, ev, B, ts = (r(1.0, k) for k in ("phi_peak_deg", "phi_res_deg", "eps_v_res",
                                                 "B", "t_s_d50"))
        res.append(("R_n 1: 40 <= phi_peak <= 55 deg", 40 <= pk <= 55, f"{pk:.2f}"))
        res.append(("R_n 1: 28 <= phi_res <= 38 deg", 28 <= rs <= 38, f"{rs:.2f}"))
        res.append(("R_n 1: dilatant (eps_v,res > 0)", ev > 0, f"{100 * ev:.2f} %"))
        res.append(("R_n 1: B <= 0.2", B <= 0.2, f"{B:.4f}"))
        ts_lo = r(1.0, "t_s_min_d50") if "t_s_min_d50" in runs[1.0]["results"] else math.nan
        if math.isnan(ts) and not math.isnan(ts_lo):
            # omega stays above 5 % of its maximum up to the top cell: t_s >= that height
            res.append(("R_n 1: t_s >= 6 d50", ts_lo >= 6,
                        f">= {ts_lo:.1f} (rotation above 5 % of its max up to the top cell)"))
        else:
            res.append(("R_n 1: t_s >= 6 d50", ts >= 6, f"{ts:.1f}"))
    have = [rn for rn in ORDER if rn in runs]
    if len(have) == len(ORDER):
        pk = [r(rn, "phi_peak_deg") for rn in ORDER]
        B = [r(rn, "B") for rn in ORDER]
        res.append(("phi_peak non-decreasing over R_n 0.01..1",
                    all(b >= a for a, b in zip(pk, pk[1:])), ", ".join(f"{v:.1f}" for v in pk)))
        res.append(("B non-increasing over R_n 0.01..1",
                    all(b <= a for a, b in zip(B, B[1:])), ", ".join(f"{v:.3f}" for v in B)))
    Imax = {rn: r(rn, "inertial_number_max") for rn in runs}
    worst = max(Imax, key=lambda k: Imax[k])
    res.append(("I <= 1e-3 in every run", all(v <= 1e-3 for v in Imax.values()),
                f"max {Imax[worst]:.3g} at R_n {worst:g}"))
    return res


def _ts(x: dict) -> str:
    """t_s [d50], or '>= t_s_min' where the rotation never falls to 5 % below the top."""
    if x.get("t_s_d50") is not None:
        return f"{x['t_s_d50']:.1f}"
    lo = x.get("t_s_min_d50")
    return "–" if lo is None else f"≥ {lo:.1f}"


def table(model: str, runs: dict[float, dict]) -> str:
    from bridge import reference as ref

    def pv(q, rn):
        v = ref.value(q, rn, model) if rn in ref.RN else None
        return "–" if v is None else f"{v:g}"

    def f(v, fmt):
        return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)

    lines = [f"| {model} R_n | φ_peak ours / paper ° | φ_res ours / paper ° | ε_v,res ours / paper % "
             "| B ours / paper | A ours / paper | t_s/d50 ours / paper | I_max | |σ_n err| max % "
             "| e0 | grains | wall s |",
             "|---" * 12 + "|"]
    for rn in sorted(runs, reverse=True):
        st = runs[rn]
        x, c, run = st["results"], st["config"], st["run"]
        ev_p = ref.value("eps_v_res", rn, model) if rn in ref.RN else None
        lines.append(
            f"| {rn:g} | {f(x['phi_peak_deg'], '.1f')} / {pv('phi_peak_deg', rn)} "
            f"| {f(x['phi_res_deg'], '.1f')} / {pv('phi_res_deg', rn)} "
            f"| {100 * x['eps_v_res']:.2f} / {'–' if ev_p is None else f'{100 * ev_p:g}'} "
            f"| {f(x['B'], '.4f')} / {pv('B', rn)} | {f(x['A'], '.3f')} / {pv('A', rn)} "
            f"| {_ts(x)} / {pv('t_s_d50', rn)} | {x['inertial_number_max']:.3g} "
            f"| {f(100 * sigma_n_err_max(st.get('_folder', ''), st), '.1f')} "
            f"| {c['e0']:.3f} | {run['grains']} | {run['wall_clock_s']:.0f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", help="a dembc sweep output folder")
    ap.add_argument("--json", help="write the checks here as JSON")
    a = ap.parse_args(argv)
    if not os.path.isdir(a.sweep):
        print(f"shear_acceptance: {a.sweep}: no such folder", file=sys.stderr)
        return 2
    data = load(a.sweep)
    if not data:
        print(f"shear_acceptance: {a.sweep}: no finished runs (stats.json)", file=sys.stderr)
        return 2
    from acceptance_report import report

    return report(a.sweep, [(m, table(m, data[m]), checks(data[m])) for m in sorted(data)],
                  a.json)

if __name__ == "__main__":
    sys.exit(main())
