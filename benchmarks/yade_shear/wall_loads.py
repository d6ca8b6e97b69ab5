"""Where the walls' loads sit, dembc against YADE, in the residual states of one case.

    python benchmarks/yade_shear/wall_loads.py RUN [RUN ...]

RUN is a dembc shear run folder with its YADE run in RUN/yade (benchmarks/yade_shear/
README.md).  For every wall (bottom, top, left, right) and both codes, averaged over the
residual states (dembc's residual_KK.npz, YADE's yade_state_KK.npz): the number of contacts
and the walls' force on the sand (the sum of the wall's forces on the grains, N; x the
shear direction, z up), the contacts at a lateral wall's lower edge (contact point within
EDGE_D50 d50 above its z_lo), and for the bottom the contacts that come in pairs at one
point on one grain (YADE's double contacts at the convex tooth ridges, README "Known
differences") with their share of the bottom wall's force.

Exit status 0; 2 on bad input (a folder that is not a finished run with its YADE states).
"""
from __future__ import annotations

import argparse
import glob
import os
import sys

import numpy as np

from dembc_common.files import read_json

#: a lateral wall's contact counts as at its lower edge below z_lo + EDGE_D50 d50
EDGE_D50 = 0.1
#: two contacts of one grain with the bottom wall closer than this [m] are a ridge pair
PAIR_TOL = 1e-7
WALLS = ("bottom", "top", "left", "right")


def ridge_pairs(member, point) -> np.ndarray:
    """Mask of the contacts that share their grain and their point (within PAIR_TOL)."""
    member, point = np.asarray(member), np.asarray(point, float).reshape(-1, 3)
    order = np.lexsort((point[:, 2], point[:, 0], member))
    m, p = member[order], point[order]
    same = (m[1:] == m[:-1]) & (np.linalg.norm(p[1:] - p[:-1], axis=1) < PAIR_TOL)
    dbl = np.zeros(len(m), bool)
    dbl[1:] |= same
    dbl[:-1] |= same
    out = np.zeros(len(m), bool)
    out[order] = dbl
    return out


def state_loads(w_wall, w_member, w_point, w_force, ids: dict, z_lo: dict, d50: float) -> dict:
    """Per wall name: contacts, force [N] (3,), lower-edge contacts and force, and for the
    bottom the ridge-pair contacts and their force, of one state."""
    w_wall = np.asarray(w_wall)
    w_point = np.asarray(w_point, float).reshape(-1, 3)
    w_force = np.asarray(w_force, float).reshape(-1, 3)
    out = {}
    for name in WALLS:
        s = w_wall == ids[name]
        d = {"n": int(s.sum()), "f": w_force[s].sum(axis=0)}
        if name in z_lo:
            e = s & (w_point[:, 2] < z_lo[name] + EDGE_D50 * d50)
            d.update(n_edge=int(e.sum()), f_edge=w_force[e].sum(axis=0))
        if name == "bottom":
            pair = ridge_pairs(np.asarray(w_member)[s], w_point[s])
            d.update(n_pair=int(pair.sum()), f_pair=w_force[s][pair].sum(axis=0))
        out[name] = d
    return out


def mean_loads(states: list[dict]) -> dict:
    """The per-wall entries of ``states`` averaged over the states."""
    return {name: {k: np.mean([s[name][k] for s in states], axis=0) for k in states[0][name]}
            for name in WALLS}


def case_loads(run: str) -> tuple[dict, dict]:
    """(dembc's, YADE's) mean loads over the residual states of ``run``."""
    from dem.scenarios.shear_remeasure import residual_state_files, run_at_state

    yade = os.path.join(run, "yade")
    ys = sorted(glob.glob(os.path.join(yade, "yade_state_[0-9][0-9].npz")))
    ds = residual_state_files(run)
    if not ys or not ds or not os.path.isfile(os.path.join(yade, "yade_input.json")):
        raise ValueError(f"{run}: needs residual_KK.npz states and RUN/yade with "
                         "yade_input.json and yade_state_KK.npz (a finished yshear.py run)")
    walls = read_json(os.path.join(yade, "yade_input.json"))["walls"]
    z_lo = {k: float(walls[k]["z_lo"]) for k in ("left", "right")}
    d50 = float(read_json(os.path.join(run, "config.json"))["config"]["d50"])
    ids = {k: int(v) for k, v in read_json(os.path.join(run, "specimen.json"))["walls"].items()}
    dem = []
    for path in ds:
        cs = run_at_state(run, path, threads=1).sp.system.contacts()
        dem.append(state_loads(cs.w_wall, cs.w_member, cs.w_point, cs.w_force, ids, z_lo, d50))
    yad = []
    for path in ys:
        with np.load(path) as z:        # yshear.py dumps dembc's wall ids
            yad.append(state_loads(z["w_wall"], z["w_member"], z["w_point"], z["w_force"],
                                   ids, z_lo, d50))
    return mean_loads(dem), mean_loads(yad)


def table(name: str, dem: dict, yade: dict) -> list[str]:
    """Markdown rows of one case."""
    rows = []
    for wall in WALLS:
        for code, L in (("dembc", dem), ("YADE", yade)):
            d = L[wall]
            more = ""
            if "n_edge" in d:
                more = f"lower edge: {d['n_edge']:.1f} contacts, f_x {d['f_edge'][0]:+.3f}, f_z {d['f_edge'][2]:+.3f}"
            if "n_pair" in d:
                share = d["f_pair"][0] / d["f"][0] if d["f"][0] else float("nan")
                more = f"ridge pairs: {d['n_pair']:.1f} contacts, {100 * share + 0.0:.0f} % of f_x"
            rows.append(f"| {name} | {wall} | {code} | {d['n']:.1f} | {d['f'][0]:+.3f} | "
                        f"{d['f'][2]:+.3f} | {more} |")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", metavar="RUN", help="dembc run folders, each with RUN/yade")
    a = ap.parse_args(argv)
    out = ["| run | wall | code | contacts | f_x [N] | f_z [N] | |", "|---" * 7 + "|"]
    for run in a.runs:
        try:
            dem, yade = case_loads(run)
        except (ValueError, OSError, KeyError) as exc:
            print(f"wall_loads: {exc}", file=sys.stderr)
            return 2
        out += table(os.path.basename(os.path.normpath(run)), dem, yade)
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
