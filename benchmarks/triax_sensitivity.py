"""Sensitivity of the triaxial response to E_c and mu (paper section 3, Fig. 4), DEM side.

    python benchmarks/triax_sensitivity.py --model clumps --seeds 1,2 -o runs/sensitivity

For each seed it runs (or reuses) three triaxial tests at sigma_c = 200 kPa with
``dembc triax``: the base material, E_c/3 and the grain friction angle times 0.8, and
prints the relative change of E, phi_max, eps_v,max and eps1 at phi_max beside the
paper's (bridge.reference.TRIAX_SENSITIVITY), as mean +- spread over the seeds.  The
issue's check: the same sign and |ours / paper| within [1/1.5, 1.5].  Also prints
eps1 at phi_max of the base material against the paper's 5-7 %.  Writes
``sensitivity.json`` into the output folder.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys

import numpy as np


#: the paper's base contact modulus E_c [Pa] (section 3) and the two changes of Fig. 4
E_C_BASE = 3e8
E_C_FACTOR = 1 / 3
MU_FACTOR = 0.8
#: the issue's check: |ours / paper| within [1/RATIO_BAND, RATIO_BAND]
RATIO_BAND = 1.5


def variants(model: str) -> dict[str, list[str]]:
    from dem.scenarios.grains import GRAIN_FRICTION_DEG

    mu = GRAIN_FRICTION_DEG[model]
    # E_c/3 on the base specimen: consolidated with the base E_c (bit-identical friction
    # ladder), then E_c/3 for the final equilibration and the test (paired specimens)
    return {"base": [], "E_c/3": ["--set", f"E_c={E_C_FACTOR * E_C_BASE:.0e}",
                                  "--set", f"prep_E_c={E_C_BASE:.0e}"],
            "mu*0.8": ["--set", f"grain_friction_deg={MU_FACTOR * mu:g}"]}


def _rel(x, base) -> float:
    return x / base - 1.0 if base else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="clumps", choices=("clumps", "spheres"))
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--sigma-c", default="200e3")
    ap.add_argument("--set", action="append", default=[], help="extra override for every run")
    ap.add_argument("--variants", default="base,E_c/3,mu*0.8",
                    help="comma-separated subset of base,E_c/3,mu*0.8 (base is always run)")
    ap.add_argument("-o", "--output", default="runs/sensitivity")
    a = ap.parse_args(argv)
    known = variants(a.model)
    chosen = ["base"] + [v for v in a.variants.split(",") if v and v != "base"]
    bad = [v for v in chosen if v not in known]
    if bad:
        ap.error(f"unknown variant(s) {', '.join(bad)} (valid: {', '.join(known)})")

    from bridge.cli import main as dembc
    from bridge.reference import TRIAX_EPS1_PEAK_RANGE, TRIAX_SENSITIVITY
    from bridge.triax import read_stats
    from dembc_common.files import atomic_write_json

    seeds = [int(s) for s in a.seeds.split(",")]
    extra = [x for s in a.set for x in ("--set", s)]
    res: dict[str, dict[int, dict]] = {}
    for name, ov in known.items():
        if name not in chosen:
            continue
        res[name] = {}
        for seed in seeds:
            out = os.path.join(a.output, f"{a.model}_{name.replace('/', '').replace('*', 'x')}_s{seed}")
            with contextlib.redirect_stdout(io.StringIO()):
                rc = dembc(["triax", "--model", a.model, "--sigma-c", a.sigma_c, "--preset", a.preset,
                            "--set", f"seed={seed}", *ov, *extra, "-o", out, "--quiet"])
            if rc != 0:
                return rc
            (sub,) = [d for d in os.listdir(out) if d.startswith("sc")]
            st = read_stats(os.path.join(out, sub))
            res[name][seed] = {**st["results"], "e0": st["config"]["e0"],
                               "wall_clock_s": st["run"]["wall_clock_s"]}

    lines = [f"triaxial sensitivity, {a.model}, {a.preset} preset, sigma_c = {float(a.sigma_c) / 1e3:g} kPa, "
             f"seeds {a.seeds}", ""]
    lines.append(f"{'':8} {'seed':>4} {'e0':>6} {'E MPa':>7} {'phi_max':>7} {'eps_v,max %':>11} "
                 f"{'eps1_pk %':>9} {'phi_res':>7} {'time s':>6}")
    for name, by in res.items():
        for seed, r in by.items():
            lines.append(f"{name:8} {seed:4d} {r['e0']:6.3f} {r['E'] / 1e6:7.1f} {r['phi_max_deg']:7.2f} "
                         f"{100 * r['eps_v_max']:11.2f} {100 * r['eps1_peak']:9.2f} {r['phi_res_deg']:7.2f} "
                         f"{r['wall_clock_s']:6.0f}")
    lines += ["", f"{'change':8} {'quantity':12} {'ours (mean +- sd)':>18} {'paper':>7} {'ratio':>6}  check"]
    summary = {}
    for name, ref in TRIAX_SENSITIVITY.items():
        if name not in res:
            continue
        for q, p in ref.items():
            rel = np.array([_rel(res[name][s][q], res["base"][s][q]) for s in seeds])
            m, sd = float(rel.mean()), float(rel.std(ddof=1)) if len(rel) > 1 else 0.0
            ratio = m / p
            ok = bool(1 / RATIO_BAND <= ratio <= RATIO_BAND)  # nan -> False
            summary[f"{name}:{q}"] = {"ours": m, "sd": sd, "per_seed": rel.tolist(), "paper": p,
                                      "ratio": ratio, f"within_{RATIO_BAND:g}": ok}
            lines.append(f"{name:8} {q:12} {100 * m:+8.1f} +- {100 * sd:4.1f} % {100 * p:+6.0f}% "
                         f"{ratio:6.2f}  {'ok' if ok else 'OUTSIDE'}")
    for name in res:
        rel = np.array([_rel(res[name][s]["phi_res_deg"], res["base"][s]["phi_res_deg"]) for s in seeds])
        if name != "base":
            lines.append(f"{name:8} {'phi_res_deg':12} {100 * rel.mean():+8.1f} +- "
                         f"{100 * (rel.std(ddof=1) if len(rel) > 1 else 0):4.1f} %  paper: unaffected")
    pk = np.array([res["base"][s]["eps1_peak"] for s in seeds])
    lo, hi = TRIAX_EPS1_PEAK_RANGE
    lines.append(f"base eps1 at phi_max: {100 * pk.mean():.2f} % (seeds: "
                 f"{', '.join(f'{100 * x:.2f}' for x in pk)}); paper {100 * lo:g}-{100 * hi:g} %")
    text = "\n".join(lines)
    print(text)
    atomic_write_json(os.path.join(a.output, "sensitivity.json"),
                      {"model": a.model, "preset": a.preset, "seeds": seeds, "runs": res,
                       "summary": summary, "command": " ".join(sys.argv)}, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
