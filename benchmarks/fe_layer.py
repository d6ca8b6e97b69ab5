"""Benchmark: full shear history of the Cosserat FE layer to U = 7 mm for each wall mode.

h = d50/2 (n_y = 80, 3 columns, Q2/Q1, 2578 DOFs), sand set S0, sigma_n = 100 kPa, paper laws
(R_n = 0.5 for kinematic and static, R_n = 1.0 for fixed with the 4 d50 pre-softened wall zone,
as `dembc layer` does).  Target: <= 30 s per mode on the 2-core development machine.

    .venv/bin/python benchmarks/fe_layer.py [--ny 80] [--modes fixed,kinematic,static]

Prints one JSON object per mode (wall and CPU seconds, steps, Newton iterations, results).
Numba compilation is done by a warm-up run first and is not timed.
"""
from __future__ import annotations

import argparse
import json
import os
import time

from cosserat import LayerConfig, Material, resolve_wall, run_layer


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ny", type=int, default=80)
    ap.add_argument("--modes", default="fixed,kinematic,static")
    ap.add_argument("--u-max", type=float, default=7e-3)
    args = ap.parse_args(argv)
    mat = Material.S0()
    # warm-up (Numba compilation / cache load)
    run_layer(mat, resolve_wall("kinematic", 0.5), LayerConfig(ny=40, U_max=0.05e-3, save_every=None))
    for mode in args.modes.split(","):
        Rn = 1.0 if mode == "fixed" else 0.5
        wc = resolve_wall(mode, Rn, d50=mat.d50)
        imp = 4.0 if mode == "fixed" else 0.0
        cfg = LayerConfig(ny=args.ny, U_max=args.u_max, save_every=0.5e-3,
                          gamma0=0.3 if imp else 0.0, gamma0_zone=(0.0, imp * mat.d50))
        t0, c0 = time.perf_counter(), time.process_time()
        lay, res = run_layer(mat, wc, cfg)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        print(json.dumps({
            "benchmark": "fe_layer", "mode": mode, "Rn": Rn, "ny": args.ny, "h_d50": 40 / args.ny,
            "ndofs": int(lay.N), "U_max": args.u_max, "wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
            "steps": lay.stats["steps"], "iterations": lay.stats["iterations"],
            "cuts": lay.stats["cuts"], "phi_w_peak_deg": round(res["phi_w_peak_deg"], 3),
            "phi_w_res_deg": round(res["phi_w_res_deg"], 3), "t_s_d50": res["t_s_d50"],
            "load_avg_1min": round(os.getloadavg()[0], 2), "target_s": 30}), flush=True)


if __name__ == "__main__":
    main()
