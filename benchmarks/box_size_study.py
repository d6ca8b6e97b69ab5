"""Size study of the reduced box test (issue 17, item 1): the paper's box (fixed saw-tooth
bottom, lateral walls driving the sand and ending one d_max above the tips, smooth top) at
reduced length and height, spheres with contact moments at R_n = 1 and 0.25.

For every case it prints the paper's phi_w = atan(T/N) (T on the top and lateral walls, N on
the top), the bottom-wall friction atan(T_bottom/N_bottom), N_bottom/N_top, B, A and t_s
(residual means over the window), so that the box length at which the paper's definition
is comparable with Table 2 can be read off.  Cases run as ``dembc shear`` subprocesses, two
at a time on one thread each; a finished case (stats.json) is not rerun, an unfinished one
resumes.

    python benchmarks/box_size_study.py OUT [--jobs 2] [--only NAME,...] [--list]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np

#: the study's common settings: the quick preset's grains and loading, box mode, sheared
#: to 5 mm with the residual window 4-5 mm (the rough-wall phi_w is flat from about 3 mm on
#: in the quick runs; 7 mm would cost 40 % more)
COMMON = {"mode": '"box"', "u_max": "5e-3", "residual": "[4e-3,5e-3]", "threads": "1",
          "lateral_walls": '"held"', "length": "16e-3", "width": "3e-3", "height": "10e-3",
          "dt_safety": "0.7", "inertial_number": "6.5e-4"}
#: name -> (R_n, overrides)
CASES = {
    "rn1_L8": (1.0, {"length": "8e-3"}),
    "rn1_L16": (1.0, {"length": "16e-3"}),
    "rn0.25_L8": (0.25, {"length": "8e-3"}),
    "rn0.25_L16": (0.25, {"length": "16e-3"}),
    "rn1_L8_follow": (1.0, {"length": "8e-3", "lateral_walls": '"follow"'}),
    "rn1_L24": (1.0, {"length": "24e-3"}),
    "rn0.25_L24": (0.25, {"length": "24e-3"}),
    "rn1_L16_H20": (1.0, {"length": "16e-3", "height": "20e-3"}),
}


def run_case(out: str, name: str) -> str:
    rn, over = CASES[name]
    folder = os.path.join(out, name)
    if os.path.exists(os.path.join(folder, "stats.json")):
        return f"{name}: done already"
    args = [sys.executable, "-m", "bridge.cli", "shear", "--rn", str(rn), "--model", "spheres",
            "--preset", "quick", "-o", folder, "--quiet"]
    for k, v in {**COMMON, **over}.items():
        args += ["--set", f"{k}={v}"]
    if os.path.isdir(folder):
        args.append("--resume")
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, f"{name}.log"), "a") as log:
        r = subprocess.run(args, stdout=log, stderr=subprocess.STDOUT)
    return f"{name}: exit {r.returncode}"


def residual_mean(h: dict, col: str, lo: float, hi: float) -> float:
    u = h["u_x"]
    sel = (u >= lo) & (u <= hi)
    return float(np.nanmean(h[col][sel])) if sel.any() else float("nan")


def summary(folder: str) -> dict | None:
    p = os.path.join(folder, "stats.json")
    if not os.path.exists(p):
        return None
    st = json.load(open(p))
    r, cfg = st["results"], st["config"]["resolved"]
    h = np.genfromtxt(os.path.join(folder, "history.csv"), delimiter=",", names=True)
    h = {k: h[k] for k in h.dtype.names}
    lo, hi = cfg["residual"]
    Tb, Nb = residual_mean(h, "T_bottom", lo, hi), residual_mean(h, "N_bottom", lo, hi)
    return {"L_mm": cfg["length"] * 1e3, "H_mm": cfg["height"] * 1e3, "Rn": cfg["Rn"],
            "lateral": cfg.get("lateral_walls", "held"),
            "phi_peak": r["phi_peak_deg"], "phi_res": r["phi_res_deg"],
            "phi_bottom_res": float(np.degrees(np.arctan2(Tb, Nb))),
            "Nb_over_Ntop": Nb / residual_mean(h, "N", lo, hi),
            "B": r["B"], "A": r["A"], "t_s": r["t_s_d50"], "t_s_min": r["t_s_min_d50"],
            "eps_v_res": r["eps_v_res"], "grains": st["run"]["grains"],
            "wall_s": st["run"]["wall_clock_s"], "steps": st["run"]["steps"]}


def fmt(v, spec=".3g"):
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", default="", help="comma-separated case names")
    ap.add_argument("--list", action="store_true", help="only print the table of finished cases")
    a = ap.parse_args(argv)
    names = [n for n in a.only.split(",") if n] or list(CASES)
    bad = [n for n in names if n not in CASES]
    if bad:
        print(f"unknown case(s) {', '.join(bad)} (valid: {', '.join(CASES)})", file=sys.stderr)
        return 2
    if not a.list:
        with ThreadPoolExecutor(a.jobs) as ex:
            for msg in ex.map(lambda n: run_case(a.out, n), names):
                print(msg, flush=True)
    print("| case | L mm | H mm | lateral | phi_peak | phi_res | phi_bottom_res | N_b/N_top | B | A | "
          "t_s d50 | eps_v % | grains | wall s |")
    print("|---" * 14 + "|")
    for n in names:
        s = summary(os.path.join(a.out, n))
        if s is None:
            continue
        ts = fmt(s["t_s"]) if s["t_s"] is not None else f">= {fmt(s['t_s_min'])}"
        print(f"| {n} | {s['L_mm']:g} | {s['H_mm']:g} | {s['lateral']} | {fmt(s['phi_peak'], '.1f')} | "
              f"{fmt(s['phi_res'], '.1f')} | {fmt(s['phi_bottom_res'], '.1f')} | "
              f"{fmt(s['Nb_over_Ntop'])} | {fmt(s['B'])} | {fmt(s['A'])} | {ts} | "
              f"{fmt(100 * s['eps_v_res'], '.2f')} | {s['grains']} | {s['wall_s']:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
