"""Example 2 — a roughness sweep and the wall laws A, B, C fitted from it.

The story.  An FE model of a sand layer on a wall needs to know what the sand does right
at the wall: how far the wall grains slip (B = u/u_x), how much they rotate per slip
(A = omega d50/u) and how the wall shear force relates to the wall moment (C = t' d50/m').
The paper measures these in DEM at seven roughnesses and finds simple laws for
0 <= R_n < 0.75 (eqs 7-9: A = 0.5 R_n, B = 1 - R_n, C = 1/R_n); rougher walls are fully
rough (no slip, no rotation).  Here we do the same on a small scale: shear tests of clumps
(4-sphere grains, the paper's shape) at three roughnesses below R_crit, then fit the laws
with ``bridge.laws.fit_laws`` and print them beside eqs 7-9.

The fitted slope of A is an ordinary least-squares slope through the origin (runs without
standard errors are weighted equally), so it must equal sum(R_n A)/sum(R_n^2) of the runs:
the script checks that.

    python examples/ex02_sweep_and_fit.py           # quick preset, 3 clump runs (~1 hour)
    python examples/ex02_sweep_and_fit.py --small   # tiny preset (~40 s; a smoke test, not physics)

Writes one run folder per R_n and laws.json under runs/examples/ex02_<preset>/.  The
command-line equivalent: ``dembc sweep --rn 0.5,0.25,0.1 --model clumps -o runs/`` then
``dembc fit runs/*/stats.json -o laws.json`` (``dembc pipeline`` does all of it).
"""
from __future__ import annotations

import os
import sys

RN = (0.5, 0.25, 0.1)


def main(small: bool = False, out: str | None = None, rns=RN) -> dict:
    from bridge import InterfaceStats, fit_laws, fit_table, points_from_stats
    from dem.scenarios.shear_box import make_config, run_shear

    preset = "tiny" if small else "quick"
    out = out or f"runs/examples/ex02_{preset}"
    runs = []
    for rn in rns:
        folder = os.path.join(out, f"clumps_rn{rn:g}")
        cfg = make_config(preset, rn, "clumps", {"threads": 1} if small else {})
        run_shear(cfg, folder, resume=True, progress=not small,
                  log=(lambda *a: None) if small else print)
        runs.append(InterfaceStats.read(folder))          # validates the stats.json contract
    laws = fit_laws(runs)
    print(fit_table(laws, points_from_stats(runs), f"{len(runs)} clump runs, {preset} preset",
                 [os.path.basename(os.path.dirname(r.path)) for r in runs]))
    laws.write(os.path.join(out, "laws.json"))
    a = laws.A.params["a"]
    a_ols = sum(r.Rn * r.results.A for r in runs) / sum(r.Rn ** 2 for r in runs)
    print(f"A = a R_n: a = {a:.4f} (least squares by hand: {a_ols:.4f}; eq 7: 0.5)")
    return {"a": a, "a_ols": a_ols, "laws": os.path.join(out, "laws.json"),
            "A": [r.results.A for r in runs], "Rn": [r.Rn for r in runs]}


if __name__ == "__main__":
    main(small="--small" in sys.argv[1:])
