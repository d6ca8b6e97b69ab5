"""The readings of omega in A = omega d50/u (docs/measurements.md, "omega: three readings")
of finished quick-box runs, against Table 3 (issue 17, the clumps' A slope):

    python benchmarks/omega_readings.py RUN [RUN ...]

For each RUN: A of every reading in the paper's mid-length cell (stats.json ``A_readings``),
and in the wider lowest grain layer (z < h_g + d50, the middle half of the box) of the five
residual states (residual_*.npz, which hold the orientations at the start of shearing):
how many grains turned past pi and how much of the gap is their tumbling.

    python benchmarks/omega_readings.py --history RUN [RUN ...]

A(u_x) of the same lowest layer at every particles_*.vtu snapshot, accumulated against
rotvec, for clumps runs, finished or still running: each clump's rotation is recovered from
its member centres (Kabsch, with the body-frame levers ``M.pb`` and the start orientations
``B.q`` of specimen.npz, or ``extra.q0`` of residual_00.npz), checked against the stored
orientations of the last residual state of a finished run.  The paper's A "was almost the same during
shearing" (P section 4.2, Fig. 16): a reading whose A drifts with u_x is not the paper's.

    python benchmarks/omega_readings.py --history --yade [DIR] RUN [RUN ...]

adds, beside each run's table, A(u_x) and B of the same lowest layer in YADE on the same
specimen (DIR, default RUN/yade: the yade_snap_*.npz of benchmarks/yade_shear/yshear.py;
accumulated reading, the one both codes integrate).  Where a YADE snapshot and a dembc one
share u_x, the grains' own rotations are compared one by one: the least-squares slope of
YADE's theta_y on dembc's and their correlation, over the layer's grains (both codes number
the grains alike).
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

#: snapshots of both codes within this u_x [m] are taken for the same state (history rows are
#: 50 um apart in the quick box; a run's last chunk ends a few nm off the row spacing)
SAME_U = 1e-6


def _lowest_layer(X, hg: float, d50: float, L: float):
    """The grains of the lowest layer: centre below h_g + d50, in the middle half of the box."""
    return (X[:, 2] < hg + d50) & (np.abs(X[:, 0] - 0.5 * L) < 0.25 * L)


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
        sel = _lowest_layer(X, hg, d50, L)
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


def _kabsch(P, Q):
    """Rotations R (n, 3, 3) with Q_k ~ R P_k for centred point sets P, Q (n, k, 3)."""
    U, _, Vt = np.linalg.svd(np.einsum("nki,nkj->nij", P, Q))
    d = np.sign(np.linalg.det(np.einsum("nji,nkj->nik", Vt, U)))
    D = np.zeros((len(P), 3, 3))
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    return np.einsum("nji,njk,nlk->nil", Vt, D, U)


def _snapshots(run: str) -> list[tuple[float, str]]:
    """(u_x [m], file) of particles.pvd, in order."""
    import re

    with open(os.path.join(run, "particles.pvd")) as fh:
        return [(float(t), f) for t, f in
                re.findall(r'timestep="([^"]+)"[^>]*file="([^"]+)"', fh.read())]


def _start_frames(run: str):
    """(levers M.pb, member grains M.body, orientations q0) at the start of shearing: from
    specimen.npz (the state the shear starts from), else from residual_00.npz (its
    ``extra.q0``); None if neither holds them."""
    spec = os.path.join(run, "specimen.npz")
    if os.path.isfile(spec):
        z = np.load(spec)
        if {"M.pb", "M.body", "B.q"} <= set(z.files):
            return z["M.pb"], z["M.body"], z["B.q"]
    f0 = os.path.join(run, "residual_00.npz")
    if os.path.isfile(f0):
        z = np.load(f0)
        if {"M.pb", "M.body", "extra.q0"} <= set(z.files):
            return z["M.pb"], z["M.body"], z["extra.q0"]
    return None


def history(run: str, cfg: dict) -> dict | None:
    """A(u_x) of the lowest grain layer (as :func:`layer_readings`) at every snapshot of a
    clumps run in the accumulated and rotvec readings, or None (spheres, or no start
    orientations).  Works on a run still in progress.  ``check``: max |R - R(q)| of the
    recovered rotations against the last residual state (None before the first)."""
    import meshio
    from scipy.spatial.transform import Rotation

    from dem import quat

    start = _start_frames(run) if cfg["model"] == "clumps" else None
    if start is None:
        return None
    d50, hg, L, D = cfg["d50"], cfg["Rn"] * cfg["d50"], cfg["length"], cfg["width"]
    pb, body, q0 = start
    k = np.bincount(body)
    if not np.all(k == k[0]) or np.any(np.diff(body) < 0):
        raise ValueError(f"{run}: clumps of unequal member counts are not supported")
    k = int(k[0])
    lev = pb.reshape(-1, k, 3)
    P = lev - lev.mean(axis=1, keepdims=True)
    R0t = np.transpose(quat.rotmat(q0), (0, 2, 1))
    rows, R = [], None
    for u_x, name in _snapshots(run):
        m = meshio.read(os.path.join(run, name))
        x = np.asarray(m.points, float).reshape(-1, k, 3).copy()
        for ax, period in ((1, D), (0, L if cfg.get("mode") == "periodic" else 0.0)):
            if period:                      # members of one clump across a periodic face
                x[:, :, ax] -= period * np.round((x[:, :, ax] - x[:, :1, ax]) / period)
        R = _kabsch(P, x - x.mean(axis=1, keepdims=True))
        centre = x.mean(axis=1) - np.einsum("nij,nj->ni", R, lev.mean(axis=1))
        net = Rotation.from_matrix(np.einsum("nij,njk->nik", R, R0t)).as_rotvec()[:, 1]
        theta = np.asarray(m.point_data["rotation_y"], float)[::k]
        u = np.asarray(m.point_data["displacement"], float)[::k, 0]
        sel = _lowest_layer(centre, hg, d50, L)
        rows.append({"u_x": u_x, "grains": int(sel.sum()), "B": float(u[sel].mean() / u_x),
                     "A": {"accumulated": float(theta[sel].mean() * d50 / u[sel].mean()),
                           "rotvec": float(net[sel].mean() * d50 / u[sel].mean())},
                     "theta": theta, "layer": sel})
    # a finished run's last snapshot is its last residual state; a running one's may not be
    res = sorted(glob.glob(os.path.join(run, "residual_*.npz")))
    done = os.path.isfile(os.path.join(run, "stats.json"))
    check = float(np.abs(R - quat.rotmat(np.load(res[-1])["B.q"])).max()) if res and done else None
    return {"rows": rows, "check": check}


def yade_history(folder: str, cfg: dict) -> list[dict]:
    """A(u_x) (accumulated) and B of the lowest layer (:func:`_lowest_layer`) at every
    yade_snap_*.npz of ``folder``, in u_x order; [] if none."""
    d50, hg, L = cfg["d50"], cfg["Rn"] * cfg["d50"], cfg["length"]
    rows = []
    for f in sorted(glob.glob(os.path.join(folder, "yade_snap_[0-9][0-9][0-9].npz"))):
        with np.load(f) as z:
            u_x, X, u, th = float(z["u_box"]), z["X"], z["u"][:, 0], z["theta"][:, 1]
        sel = _lowest_layer(X, hg, d50, L)
        rows.append({"u_x": u_x, "grains": int(sel.sum()), "B": float(u[sel].mean() / u_x),
                     "A": float(th[sel].mean() * d50 / u[sel].mean()), "theta": th})
    return rows


def grain_match(theta_dem, theta_yade, sel) -> tuple[float, float]:
    """(slope, r): least squares of YADE's theta_y on dembc's through the origin, and the
    correlation, over the grains ``sel``."""
    a, b = theta_dem[sel], theta_yade[sel]
    return float(a @ b / (a @ a)), float(np.corrcoef(a, b)[0, 1])


def _run_config(run: str) -> dict:
    """The resolved configuration of a finished run (stats.json) or of one in progress
    (config.json)."""
    st = os.path.join(run, "stats.json")
    if os.path.isfile(st):
        return json.load(open(st))["config"]["resolved"]
    return json.load(open(os.path.join(run, "config.json")))["config"]


def print_history(runs, yade: str | None = None) -> int:
    for run in runs:
        cfg = _run_config(run)
        h = history(run, cfg)
        if h is None:
            print(f"{run}: no rotation history (a clumps run with specimen.npz or residual_00.npz "
                  "holding the start orientations is needed; the snapshots do not hold spheres' "
                  "orientations)")
            continue
        check = ("run in progress, not checked" if h["check"] is None else
                 f"recovered rotations against the last residual state's q: max |dR| = {h['check']:.1e}")
        print(f"{os.path.basename(os.path.normpath(run))} (R_n {cfg['Rn']:g}): {check}")
        print("| u_x [mm] | layer grains | B | A accumulated | A rotvec |")
        print("|---|---|---|---|---|")
        for r in h["rows"]:
            print(f"| {r['u_x'] * 1e3:.2f} | {r['grains']} | {r['B']:.3f} | "
                  f"{r['A']['accumulated']:.3f} | {r['A']['rotvec']:.3f} |")
        if yade is not None:
            folder = yade or os.path.join(run, "yade")
            y = yade_history(folder, cfg)
            if not y:
                print(f"\n{folder}: no yade_snap_*.npz (run yshear.py on the exported specimen)")
                continue
            def dem_at(u):   # dembc's snapshot at the same u_x (a run's last chunk may be longer)
                near = [r for r in h["rows"] if abs(r["u_x"] - u) < SAME_U]
                return near[-1] if near else None
            print(f"\nYADE on the same specimen ({folder}; accumulated reading):\n")
            print("| u_x [mm] | layer grains | B | A accumulated | theta_y YADE/dembc, layer: slope, r |")
            print("|---|---|---|---|---|")
            for r in y:
                d = dem_at(r["u_x"])
                m = ("–" if d is None or len(d["theta"]) != len(r["theta"]) else
                     "%.3f, %.3f" % grain_match(d["theta"], r["theta"], d["layer"]))
                print(f"| {r['u_x'] * 1e3:.2f} | {r['grains']} | {r['B']:.3f} | {r['A']:.3f} | {m} |")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="finished dembc shear run folders")
    ap.add_argument("--history", action="store_true",
                    help="A(u_x) over the snapshots, accumulated against rotvec (clumps)")
    ap.add_argument("--yade", nargs="?", const="", default=None, metavar="DIR",
                    help="with --history: YADE's A(u_x) on the same specimen (DIR, default "
                         "RUN/yade; with DIR, one RUN)")
    a = ap.parse_args(argv)
    if a.yade is not None and not a.history:
        print("omega_readings: --yade needs --history; nothing printed", file=sys.stderr)
        return 2
    if a.yade and len(a.runs) != 1:
        print(f"omega_readings: --yade {a.yade} names one YADE folder, for one RUN "
              f"({len(a.runs)} given); nothing printed", file=sys.stderr)
        return 2
    # --history reads the snapshots, so a run in progress will do (its config.json)
    need = ("stats.json", "config.json") if a.history else ("stats.json",)
    missing = [r for r in a.runs if not any(os.path.isfile(os.path.join(r, n)) for n in need)]
    if missing:
        what = ("dembc shear run folders, finished or in progress" if a.history else
                "finished dembc shear run folders")
        print(f"omega_readings: no {' or '.join(need)} in {', '.join(missing)} ({what} are "
              "needed); nothing printed", file=sys.stderr)
        return 2
    if a.history:
        return print_history(a.runs, yade=a.yade)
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
