"""The readings of omega in A = omega d50/u (docs/measurements.md, "omega: three readings")
of finished quick-box runs, against Table 3 (issue 17, the clumps' A slope):

    python benchmarks/omega_readings.py RUN [RUN ...]

For each RUN: A of every reading in the paper's mid-length cell (stats.json ``A_readings``),
and in the wider lowest grain layer (z < h_g + d50, the middle half of the box) of the five
residual states (residual_*.npz, which hold the orientations at the start of shearing):
how many grains turned past pi and how much of the gap is their tumbling.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import sys

import numpy as np

from bridge import reference as ref
from dem import wall_measures as wm

def layer_readings(run: str, cfg: dict) -> dict | None:
    """Mean omega readings and slip of the lowest grain layer over the residual states."""
    d50, hg, L = cfg["d50"], cfg["Rn"] * cfg["d50"], cfg["length"]
    om = {k: [] for k in wm.OMEGA_READINGS}
    u = []
    for f in sorted(glob.glob(os.path.join(run, "residual_*.npz"))):
        d = np.load(f)
        if "extra.q0" not in d.files:
            return None
        X = d["B.x"]
        sel = (X[:, 2] < hg + d50) & (np.abs(X[:, 0] - 0.5 * L) < 0.25 * L)
        r = wm.omega_readings(d["B.theta"][sel, 1], d["extra.q0"][sel], d["B.q"][sel])
        for k in om:
            om[k].append(r[k])
        u.append(d["B.u"][sel, 0])
    if not u:
        return None
    om = {k: np.concatenate(v) for k, v in om.items()}
    u = np.concatenate(u)
    acc = om["accumulated"]
    small = np.abs(acc) < np.pi
    return {"grains": len(u) // len(glob.glob(os.path.join(run, "residual_*.npz"))),
            "A": {k: float(v.mean() * d50 / u.mean()) for k, v in om.items()},
            "past_pi": float(np.mean(~small)),
            "below_pi": (float(acc[small].mean()), float(om["rotvec"][small].mean()))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="finished dembc shear run folders")
    a = ap.parse_args(argv)
    missing = [r for r in a.runs if not os.path.isfile(os.path.join(r, "stats.json"))]
    if missing:
        print(f"omega_readings: no stats.json in {', '.join(missing)} (finished dembc shear "
              "run folders are needed); nothing printed", file=sys.stderr)
        return 2
    f = lambda x: "–" if x is None else f"{x:.3f}"
    print("| run | model | R_n | cell grains | A cell: accumulated / rotvec / yade_rot | "
          "A layer: accumulated / rotvec / yade_rot | layer grains | past pi | below pi: "
          "theta_y / rotvec | Table 3 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for run in a.runs:
        st = json.load(open(os.path.join(run, "stats.json")))
        cfg, r = st["config"]["resolved"], st["results"]
        ar = r.get("A_readings") or {}
        lay = layer_readings(run, cfg)
        t3 = ref.value("A", cfg["Rn"], cfg["model"])  # Table 3
        cell = " / ".join(f(ar.get(k)) for k in wm.OMEGA_READINGS)
        if lay:
            layer = " / ".join(f(lay["A"][k]) for k in wm.OMEGA_READINGS)
            rest = (f"{lay['grains']} | {lay['past_pi'] * 100:.0f} % | "
                    f"{lay['below_pi'][0]:.3f} / {lay['below_pi'][1]:.3f}")
        else:
            layer, rest = "–", "– | – | –"
        print(f"| {os.path.basename(os.path.normpath(run))} | {cfg['model']} | {cfg['Rn']} | "
              f"{r.get('interface_grains')} | {cell} | {layer} | {rest} | {f(t3)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
