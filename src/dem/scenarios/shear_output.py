"""What a shear run writes besides its checkpoints: the history columns, VTU snapshots, the
progress bar and, at the end, profiles.csv and stats.json (the bridge's InterfaceStats
contract, ``bridge.stats``).  The writers themselves are those of :mod:`dem.io` (atomic).
"""
from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING

import numpy as np

from dembc_common.files import atomic_write_json

from .. import measure
from ..io import read_history, write_mesh_vtu, write_particles_vtu, write_profiles_csv

if TYPE_CHECKING:                      # pragma: no cover
    from .shear_prep import Specimen
    from .shear_run import ShearRun

__all__ = ["HISTORY_COLUMNS", "STATS_SCHEMA", "write_snapshot", "ProgressBar", "finish",
           "max_zone_inertial_number", "max_sigma_n_error"]

STATS_SCHEMA = 1
HISTORY_COLUMNS = ["step", "time", "u_x", "phi_w_deg", "phi_bottom_deg", "T", "N", "eps_v",
                   "sigma_n_err", "coordination", "inertial_number", "kinetic_energy", "z_top",
                   "leaked"]
#: moving-average window [m] of the peak of phi_w (0.1 mm, dem.md section 5.5), at most
#: PEAK_WINDOW_FRACTION of u_max in short runs
PEAK_WINDOW = 1e-4
PEAK_WINDOW_FRACTION = 0.2
#: the progress bar counts micrometres of shear displacement
UM_PER_M = 1e6


def write_snapshot(sp: "Specimen", folder, k: int) -> None:
    """particles_{k}.vtu (member spheres with grain id, velocity, omega, rotation about y,
    displacement) and wall_{name}_{k}.vtu for every mesh wall, at its current displacement."""
    s = sp.system
    write_particles_vtu(os.path.join(folder, f"particles_{k:04d}.vtu"), s.M.x, s.M.rad, {
        "grain_id": s.M.body.astype(float),
        "velocity": s.M.v, "omega": s.M.w,
        "rotation_y": s.B.theta[s.M.body, 1],
        "displacement": s.B.u[s.M.body],
    })
    for name, w in sp.walls.items():
        g = s.walls[w].geometry
        if hasattr(g, "faces"):
            write_mesh_vtu(os.path.join(folder, f"wall_{name}_{k:04d}.vtu"),
                           g.vertices + s.WS.disp[w], g.faces)


class ProgressBar:
    """tqdm bar over the shear displacement: u_x, phi_w, steps/s, ETA."""

    def __init__(self, cfg, enabled=True):
        self.cfg = cfg
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=round(cfg.u_max * UM_PER_M), unit="um", desc="u_x", leave=True,
                            bar_format="{desc} {n_fmt}/{total_fmt} um |{bar}| {elapsed}<{remaining} {postfix}")

    def update(self, u, row, steps_per_s):
        if self.bar is None:
            return
        self.bar.n = min(round(u * UM_PER_M), self.bar.total)
        self.bar.set_postfix_str(f"phi_w {row['phi_w_deg']:.1f} deg, eps_v {row['eps_v'] * 100:.2f} %, "
                                 f"{steps_per_s:.0f} steps/s", refresh=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()


# ============================================================================ summaries
def max_zone_inertial_number(step, inertial_number) -> float:
    """Largest measured I over the history rows that span at least half the median row
    interval (rows of earlier versions that ended on a sliver of steps are left out)."""
    I = np.asarray(inertial_number, float)
    if I.size == 0 or not np.isfinite(I).any():
        return float("nan")
    ds = np.diff(np.asarray(step, float), prepend=np.nan)
    ok = np.isfinite(I)
    if np.isfinite(ds).sum() >= 3:
        ok &= ~(ds < 0.5 * np.nanmedian(ds))
    return float(np.nanmax(I[ok])) if ok.any() else float("nan")


def max_sigma_n_error(u_x, sigma_n_err) -> float:
    """Largest |sigma_n error| (a fraction of sigma_n) over the history rows taken while
    shearing (u_x > 0); nan without such rows."""
    u, e = np.asarray(u_x, float), np.abs(np.asarray(sigma_n_err, float))
    sel = (u > 0) & np.isfinite(e)
    return float(np.max(e[sel])) if sel.any() else float("nan")


def _finite(v):
    return None if v is None or not math.isfinite(v) else float(v)


def _interface_means(samples: list, d50: float) -> dict:
    """Means of n', t', m' over the residual samples and C = t' d50 / m' (None if m' = 0)."""
    n_ = float(np.mean([x["n"] for x in samples])) if samples else float("nan")
    t_ = float(np.mean([x["t"] for x in samples])) if samples else float("nan")
    m_ = float(np.mean([x["m"] for x in samples])) if samples else float("nan")
    C = (t_ * d50 / m_) if samples and m_ != 0 else None
    return {"n_prime": n_, "t_prime": t_, "m_prime": m_, "C": C}


def _write_profiles(run: "ShearRun", folder) -> None:
    """profiles.csv: the profile snapshot's columns plus the eq-6 stress averaged over the
    residual samples."""
    cfg, p, samples = run.cfg, run.state["profile"], run.state["residual_samples"]
    # the top moves, so samples may have different numbers of (fixed-height) cells: keep
    # the cells common to all of them
    n_cells = min((len(x["sigma"]) for x in samples), default=0)
    sig = (np.mean([np.asarray(x["sigma"])[:n_cells] for x in samples], axis=0)
           if samples else None)
    z = np.asarray(p["z"])
    cols = {"h": z, "h_d50": z / cfg.d50, "u_x": p["u"], "omega": p["omega"],
            "omega_d50_over_u": p["omega_d50_over_u"], "void_ratio": p["void_ratio"],
            "count": p["count"]}
    if sig is not None and len(sig) != len(z):      # cells above the common ones: nan
        sig = (sig[:len(z)] if len(sig) > len(z) else
               np.concatenate([sig, np.full((len(z) - len(sig),) + sig.shape[1:], np.nan)]))
    if sig is not None and len(sig) == len(z):
        comp = measure.paper_stress_components(sig)
        cols.update({k: comp[k] for k in ("sigma11", "sigma22", "sigma12", "sigma21")})
    write_profiles_csv(os.path.join(folder, "profiles.csv"), cols)


def _results(run: "ShearRun", h: dict) -> dict:
    """The "results" table of stats.json from the history ``h`` and the run state."""
    cfg, p = run.cfg, run.state["profile"]
    u, phi = np.asarray(h["u_x"]), np.asarray(h["phi_w_deg"])
    pr = measure.peak_and_residual(u, phi, window=min(PEAK_WINDOW, PEAK_WINDOW_FRACTION * cfg.u_max),
                                   residual=cfg.residual)
    eps_res = measure.residual_mean(u, np.asarray(h["eps_v"]), *cfg.residual)[0]
    coord = np.asarray(h["coordination"])

    def res_mean(col):
        return float(measure.residual_mean(u, np.asarray(h[col]), *cfg.residual)[0])

    means = _interface_means(run.state["residual_samples"], cfg.d50)
    return {
        "phi_peak_deg": _finite(pr.peak), "u_peak": _finite(pr.u_peak),
        "phi_res_deg": _finite(pr.residual), "eps_v_res": float(eps_res),
        "coordination_max": float(np.nanmax(coord)), "coordination_res":
            float(measure.residual_mean(u, coord, *cfg.residual)[0]),
        "u_x": float(p["u_x"]), "slip_u": float(p["slip_u"]), "B": float(p["B"]),
        "omega": float(p["omega_interface"]), "A": p["A"], **means,
        "t_s_d50": float(p["t_s"] / cfg.d50) if p["t_s"] == p["t_s"] else None,
        "t_s_min_d50": (float(p["t_s_min"] / cfg.d50) if p.get("t_s_min") == p.get("t_s_min")
                        and p.get("t_s_min") is not None else None),
        "inertial_number_max": max_zone_inertial_number(h["step"], h["inertial_number"]),
        "inertial_number_res": res_mean("inertial_number"),
        "phi_bottom_res_deg": res_mean("phi_bottom_deg"),
        "sigma_n_err_res": res_mean("sigma_n_err"),
        "sigma_n_err_max": max_sigma_n_error(u, h["sigma_n_err"]),
        "leaked_grains": int(np.max(h["leaked"])) if len(h["leaked"]) else 0,
        "interface_grains": p["n_interface"],
    }


def finish(run: "ShearRun", folder, wall_s: float) -> dict:
    """Peak/residual, profiles, A, B, C, t_s -> profiles.csv and stats.json (the bridge's
    InterfaceStats contract); ``wall_s``: wall-clock seconds of this session.  Returns the
    stats."""
    sp, cfg, s = run.sp, run.cfg, run.sp.system
    h = read_history(os.path.join(folder, "history.csv"))
    _write_profiles(run, folder)
    stats = {
        "schema": "dembc.interface_stats", "schema_version": STATS_SCHEMA,
        "config": {"Rn": cfg.Rn, "d50": cfg.d50, "model": cfg.model, "sigma_n": cfg.sigma_n,
                   "e0": sp.info["e0"], "box": [cfg.length, cfg.width, cfg.height], "mode": cfg.mode,
                   "velocity": cfg.shear_velocity, "density_scaling": cfg.density_scaling,
                   "seed": cfg.seed, "resolved": cfg.to_dict()},
        "results": _results(run, h),
        # preparation + shear summed over every session of a resumed run
        "run": {"wall_clock_s": float(sp.info.get("prep_wall_s", 0.0)) + run.state["t_shear_s"],
                "shear_wall_clock_s": run.state["t_shear_s"], "session_wall_clock_s": wall_s,
                "steps": int(s.step),
                "prep_steps": int(sp.info.get("prep_steps", 0)), "spheres": int(s.n_members),
                "grains": int(s.n_bodies), "dt": s.dt, "threads": s.threads},
        "files": {"history": "history.csv", "profiles": "profiles.csv", "vtk": "particles.pvd"},
    }
    atomic_write_json(os.path.join(folder, "stats.json"), stats)
    return stats
