"""Where the load goes along a shear box (issue 17): the top plate's and the bottom wall's
pressure and the eq-6 stress in columns along x, averaged over a finished run's residual
states.

    python benchmarks/box_load_x.py RUN_FOLDER [RUN_FOLDER ...] [--columns 8]

A rigid top plate under the servo carries N = sigma_n L D, but not necessarily evenly: the
rear lateral wall pushes the sand at a height above the bottom wall's shear force, a couple
that moves the load towards the rear.  Once its resultant leaves the middle third
(|e|/L > 1/6, stats.json ``top_load_eccentricity``) the front of the plate carries almost
nothing and the mid-length cell, where the profiles, A, B and t_s are measured, is sheared
under a fraction of sigma_n (``sigma_zz_mid_over_sigma_n``).  For each run this prints, per
column of the box (x from its rear wall, box mode only), the top plate's and the bottom
wall's vertical pressure [kPa] from their contact forces and the grains' eq-6 sigma_zz,
sigma_xx, sigma_xz [kPa] (compression positive) in two height bands: 2 d50 above the tips
to mid-height, and mid-height to 2 d50 below the top; and t_s and the height of the
rotation peak of each column's mean rotation profile (1 d50 cells over the column's length
and the full width, the 5 % rule of docs/measurements.md): the spread of the zone along
the box.  A column wider than the paper's 5 d50 cell reads a wider zone where the zone's
height varies along x (its mean profile averages over the variation).  Needs the run folder's config.json and residual_KK.npz states
(``save_residual_states``, the default).
"""
from __future__ import annotations

import argparse
import os
import sys


def load_columns(folder: str, columns: int = 8) -> dict:
    """Residual-window means per x column: ``x`` (column centres from the rear wall, m),
    ``p_top``, ``p_bottom`` (Pa), ``bands`` [(z_lo, z_hi, sigma (columns, 3, 3))], and the
    run's ``config``."""
    import numpy as np

    from dem import measure, wall_measures
    from dem.scenarios.shear_config import ShearBoxConfig
    from dem.scenarios.shear_remeasure import residual_state_files
    from dem.system import System
    from dembc_common.files import read_json

    cfg = ShearBoxConfig.from_dict(read_json(os.path.join(folder, "config.json"))["config"])
    if cfg.mode != "box":
        raise ValueError(f"{folder}: mode {cfg.mode!r}; the load along x is a box-mode measure")
    walls = {k: int(v) for k, v in read_json(os.path.join(folder, "specimen.json"))["walls"].items()}
    files = residual_state_files(folder)
    if not files:
        raise ValueError(f"{folder}: no residual_KK.npz states (save_residual_states = false?)")
    L, D, d50 = cfg.length, cfg.width, cfg.d50
    edges = np.linspace(0.0, L, columns + 1)
    area = np.diff(edges) * D
    p_top, p_bot, sig, omega = [], [], [], []
    for path in files:
        s = System.load(path, threads=1)
        cs = s.contacts()
        x_rear = float(s.WS.disp[walls["left"], 0])         # the box's rear wall started at x = 0
        X = s.B.x
        S = measure.grain_stress_sums_cs(cs, s.n_bodies, X, s.M.body, period=(0.0, D, 0.0))
        z_top = float(np.max(X[:, 2]))
        z_lo, z_hi = cfg.h_g + 2 * d50, z_top - 2 * d50
        z_mid = 0.5 * (z_lo + z_hi)
        bands = ((z_lo, z_mid), (z_mid, z_hi))
        for wall, out in ((walls["top"], p_top), (walls["bottom"], p_bot)):
            sel = cs.w_wall == wall
            f, _ = np.histogram(cs.w_point[sel, 0] - x_rear, bins=edges,
                                weights=np.abs(cs.w_force[sel, 2]))
            out.append(f / area)
        xs = X[:, 0] - x_rear
        one = np.zeros((len(bands), columns, 3, 3))
        for b, (lo, hi) in enumerate(bands):
            for k in range(columns):
                m = (xs >= edges[k]) & (xs < edges[k + 1]) & (X[:, 2] >= lo) & (X[:, 2] < hi)
                one[b, k] = measure.eq6_stress(S, area[k] * (hi - lo), m)
        sig.append(one)
        # the rotation profile of each column (1 d50 cells over the column's length)
        om = []
        for k in range(columns):
            cells = measure.profile_cells(x_rear + 0.5 * (edges[k] + edges[k + 1]), 0.5 * D, D,
                                          d50, z_top - d50,
                                          cell=((edges[k + 1] - edges[k]) / d50, None, 1))
            om.append(np.asarray(measure.cell_mean(cells, X, s.B.theta[:, 1]).mean, float))
            z_cells = np.asarray(cells.z, float)
        omega.append((z_cells, om))
    sig = np.mean(sig, axis=0)
    n_z = min(len(z) for z, _ in omega)
    zones = []
    for k in range(columns):
        om_k = np.nanmean([o[k][:n_z] for _, o in omega], axis=0)
        zones.append(wall_measures.shear_zone(omega[0][0][:n_z], om_k, cfg.h_g, d50))
    return {"x": 0.5 * (edges[1:] + edges[:-1]), "p_top": np.mean(p_top, axis=0),
            "p_bottom": np.mean(p_bot, axis=0),
            "bands": [("lower", sig[0]), ("upper", sig[1])], "zones": zones,
            "config": cfg, "states": len(files)}


def table(folder: str, columns: int = 8) -> str:
    """The markdown table of :func:`load_columns` for one run."""
    c = load_columns(folder, columns)
    cfg = c["config"]
    kpa = 1e-3
    head = ["x / L", "top plate p", "bottom wall p"] + [
        f"{name} σ_zz / σ_xx / σ_xz" for name, _ in c["bands"]] + ["t_s [d50] / ω peak at [d50]"]
    rows = [f"{folder} ({cfg.model}, R_n = {cfg.Rn:g}, L = {cfg.length * 1e3:g} mm, "
            f"{c['states']} residual states; kPa, σ_n = {cfg.sigma_n * kpa:g})", "",
            "| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for k, x in enumerate(c["x"]):
        cells = [f"{x / cfg.length:.3f}", f"{c['p_top'][k] * kpa:.0f}", f"{c['p_bottom'][k] * kpa:.0f}"]
        for _, sg in c["bands"]:
            cells.append(f"{sg[k, 2, 2] * kpa:.0f} / {sg[k, 0, 0] * kpa:.0f} / {sg[k, 0, 2] * kpa:.0f}")
        zn = c["zones"][k]
        cells.append(f"{zn.t_s / cfg.d50:.1f} / {zn.z_peak / cfg.d50:.1f}")
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--columns", type=int, default=8, help="columns along x (>= 2)")
    a = ap.parse_args(argv)
    if a.columns < 2:
        print(f"--columns {a.columns}: need at least 2 columns along the box", file=sys.stderr)
        return 2
    for f in a.folders:
        for name in ("config.json", "specimen.json"):
            if not os.path.exists(os.path.join(f, name)):
                print(f"{f}: no {name}; a finished shear run folder is needed", file=sys.stderr)
                return 2
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))
    for f in a.folders:
        try:
            print(table(f, a.columns) + "\n")
        except ValueError as e:
            print(str(e), file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
