"""dembc against YADE on the same consolidated clump specimens (triaxial, sigma_c = 200 kPa).

    python benchmarks/yade_triax/compare.py runs/yade_triax runs/sensitivity_paired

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


def measures(h):
    h = h[h[:, 0] <= 0.0801]
    ph = T.mobilized_friction_deg(h[:, 2], h[:, 3])
    pm, ep = T.peak(h[:, 0], ph, 1)
    el = T.elastic_constants(h[:, 0], h[:, 1], h[:, 2], h[:, 3])
    return pm, ep, el["E"], float(np.interp(0.08, h[:, 0], h[:, 1]))


def dembc(folder):
    (run,) = glob.glob(os.path.join(folder, "sc*"))
    h = T.read_run(run).history
    return np.column_stack([h.eps1, h.eps_v, h.sigma1, h.sigma3])


def main(argv=None):
    a = argv or sys.argv[1:]
    yroot, droot = a[0], a[1]
    print(f"{'seed':>4} {'code':6} {'E_c':5} {'phi_max':>7} {'eps1_pk %':>9} {'E50 MPa':>7} {'eps_v(8%) %':>11}")
    for d in sorted(glob.glob(os.path.join(yroot, "s*/"))):
        seed = os.path.basename(d.rstrip("/"))[1:]
        yb, ye = (os.path.join(d, f"yade_history_E{x}.csv") for x in ("1", "0.3333333333"))
        if not (os.path.isfile(yb) and os.path.isfile(ye)):
            continue
        res = {("yade", "E_c"): measures(np.loadtxt(yb, delimiter=",", skiprows=1)),
               ("yade", "E_c/3"): measures(np.loadtxt(ye, delimiter=",", skiprows=1))}
        for tag, name in (("E_c", "base"), ("E_c/3", "E_c3")):
            p = os.path.join(droot, f"clumps_{name}_s{seed}")
            if os.path.isdir(p):
                res[("dembc", tag)] = measures(dembc(p))
        for (code, tag), (pm, ep, E, ev) in res.items():
            print(f"{seed:>4} {code:6} {tag:5} {pm:7.2f} {100 * ep:9.2f} {E / 1e6:7.1f} {100 * ev:11.2f}")
        for code in ("yade", "dembc"):
            if (code, "E_c") in res and (code, "E_c/3") in res:
                b, e = res[(code, "E_c")], res[(code, "E_c/3")]
                print(f"{seed:>4} {code:6} E_c/3 change: phi_max {100 * (e[0] / b[0] - 1):+.1f} %, "
                      f"eps1_pk {100 * (e[1] / b[1] - 1):+.0f} %, E50 {100 * (e[2] / b[2] - 1):+.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
