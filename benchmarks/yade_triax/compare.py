"""dembc against YADE on the same consolidated clump specimens (triaxial, sigma_c = 200 kPa).

    python benchmarks/yade_triax/compare.py runs/yade_triax runs/sensitivity_paired [TAG]

TAG picks the YADE variant by its file suffix (ytriax.py's KW=4/3 writes ``_kw1.333``).

For every seed folder ``s<N>`` of the first argument with YADE histories (base E_c and
E_c/3, see ytriax.py) prints phi_max, eps1 at phi_max, E50 and eps_v at eps1 = 8 %
beside dembc's runs of the same seed (``clumps_base_s<N>``, ``clumps_E_c3_s<N>`` of
benchmarks/triax_sensitivity.py), all cut at eps1 = 8 %, and the E_c/3 changes.
"""
import glob
import os
import sys

import numpy as np

from bridge import triax as T
from dem.triax_measures import elastic_constants, mobilized_friction_deg, peak

#: both codes are compared up to eps1 = 8 % (where ytriax.py stops); the cut keeps the row
#: that reaches it (within CUT_SLACK)
EPS1_END, CUT_SLACK = 0.08, 1e-4
#: the curves are compared from 0.5 % (past the start-up stress waves) on a 0.1 % grid
EPS1_FROM, GRID_STEP = 0.005, 1e-3


def measures(h):
    h = h[h[:, 0] <= EPS1_END + CUT_SLACK]
    ph = mobilized_friction_deg(h[:, 2], h[:, 3])
    pm, ep = peak(h[:, 0], ph, 1)
    el = elastic_constants(h[:, 0], h[:, 1], h[:, 2], h[:, 3])
    return pm, ep, el["E"], float(np.interp(EPS1_END, h[:, 0], h[:, 1]))


def curve_difference(hd, hy, lo=EPS1_FROM, hi=EPS1_END):
    """dembc minus YADE on a common eps1 grid (GRID_STEP steps from lo to hi): mean and largest
    |difference| of phi [deg] and the largest |difference| of eps_v (a fraction)."""
    g = np.arange(lo, hi + 0.01 * GRID_STEP, GRID_STEP)

    def on_grid(h):
        return (np.interp(g, h[:, 0], mobilized_friction_deg(h[:, 2], h[:, 3])),
                np.interp(g, h[:, 0], h[:, 1]))
    (pd, vd), (py, vy) = on_grid(hd), on_grid(hy)
    return float(np.mean(pd - py)), float(np.max(np.abs(pd - py))), float(np.max(np.abs(vd - vy)))


def dembc(folder):
    (run,) = glob.glob(os.path.join(folder, "sc*"))
    h = T.read_run(run).history
    return np.column_stack([h.eps1, h.eps_v, h.sigma1, h.sigma3])


def main(argv=None):
    a = argv or sys.argv[1:]
    yroot, droot = a[0], a[1]
    suffix = a[2] if len(a) > 2 else ""
    print(f"{'seed':>4} {'code':6} {'E_c':5} {'phi_max':>7} {'eps1_pk %':>9} {'E50 MPa':>7} {'eps_v(8%) %':>11}")
    for d in sorted(glob.glob(os.path.join(yroot, "s*/"))):
        seed = os.path.basename(d.rstrip("/"))[1:]
        yb, ye = (os.path.join(d, f"yade_history_E{x}{suffix}.csv") for x in ("1", "0.3333333333"))
        if not (os.path.isfile(yb) and os.path.isfile(ye)):
            continue
        hy = {"E_c": np.loadtxt(yb, delimiter=",", skiprows=1),
              "E_c/3": np.loadtxt(ye, delimiter=",", skiprows=1)}
        res = {("yade", k): measures(h) for k, h in hy.items()}
        diffs = []
        for tag, name in (("E_c", "base"), ("E_c/3", "E_c3")):
            p = os.path.join(droot, f"clumps_{name}_s{seed}")
            if os.path.isdir(p):
                hd = dembc(p)
                res[("dembc", tag)] = measures(hd)
                diffs.append((tag, curve_difference(hd, hy[tag])))
        for (code, tag), (pm, ep, E, ev) in res.items():
            print(f"{seed:>4} {code:6} {tag:5} {pm:7.2f} {100 * ep:9.2f} {E / 1e6:7.1f} {100 * ev:11.2f}")
        for code in ("yade", "dembc"):
            if (code, "E_c") in res and (code, "E_c/3") in res:
                b, e = res[(code, "E_c")], res[(code, "E_c/3")]
                print(f"{seed:>4} {code:6} E_c/3 change: phi_max {100 * (e[0] / b[0] - 1):+.1f} %, "
                      f"eps1_pk {100 * (e[1] / b[1] - 1):+.0f} %, E50 {100 * (e[2] / b[2] - 1):+.1f} %")
        for tag, (mean, big, dv) in diffs:
            print(f"{seed:>4} dembc-yade {tag:5} curves 0.5-8 %: phi mean {mean:+.2f}, max |d| {big:.2f} deg; "
                  f"eps_v max |d| {100 * dv:.2f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
