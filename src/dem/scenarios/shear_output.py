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

from .. import measure, wall_measures
from ..io import host_cpu, read_history, write_mesh_vtu, write_particles_vtu, write_profiles_csv

if TYPE_CHECKING:                      # pragma: no cover
    from .shear_prep import Specimen
    from .shear_run import ShearRun

__all__ = ["HISTORY_COLUMNS", "STATS_SCHEMA", "write_snapshot", "ProgressBar", "finish",
           "max_zone_inertial_number", "max_sigma_n_error"]

STATS_SCHEMA = 1
HISTORY_COLUMNS = ["step", "time", "u_x", "phi_w_deg", "phi_bottom_deg", "T", "N", "N_bottom",
                   "T_bottom", "eps_v",
                   "sigma_n_err", "coordination", "coordination_mech", "inertial_number", "kinetic_energy", "z_top",
                   "leaked"]
#: moving-average window [m] of the peak of phi_w (0.1 mm, dem.md section 5.5), at most
#: PEAK_WINDOW_FRACTION of u_max in short runs
PEAK_WINDOW = 1e-4
PEAK_WINDOW_FRACTION = 0.2
#: the paper's specimen height [m] (P section 4.1, h = 20 mm): Table 2's eps_v is the
#: residual rise of the top over it (the zone's dilation does not grow with the height)
PAPER_HEIGHT = 0.02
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
    """Means of n', t', m' over the residual samples, C = t' d50 / m' (None if m' = 0) of
    the default reading and every reading of C (dem.wall_measures)."""
    n_ = float(np.mean([x["n"] for x in samples])) if samples else float("nan")
    t_ = float(np.mean([x["t"] for x in samples])) if samples else float("nan")
    m_ = float(np.mean([x["m"] for x in samples])) if samples else float("nan")
    readings = [x["C_readings"] for x in samples if "C_readings" in x]
    variants = wall_measures.combine_readings(readings, d50) if readings else {}
    C = (t_ * d50 / m_) if samples and m_ != 0 else None
    return {"n_prime": n_, "t_prime": t_, "m_prime": m_,
            "C": variants.get(wall_measures.C_DEFAULT, C), "C_reading": wall_measures.C_DEFAULT,
            "C_readings": variants}


def _legacy_kinematics(p: dict) -> dict:
    """A single profile snapshot of a run started before 2026-12-18 as one sample."""
    return {"z": p["z"], "omega_profile": p["omega"], "u_profile": p["u"], "count": p["count"],
            "void_ratio": p["void_ratio"], "slip_u": p["slip_u"], "u_box": p["u_x"],
            "omega_interface": p["omega_interface"], "n_interface": p["n_interface"]}


def residual_profile(run: "ShearRun") -> dict:
    """The residual-window mean of the samples' profiles (the cells common to all of them:
    the top moves) and wall kinematics, the shear zone of the mean rotation profile, and
    A where the slip is resolvable (paper Figs 13-17, Table 3; docs/measurements.md)."""
    cfg, samples = run.cfg, run.state["residual_samples"]
    kin = [x for x in samples if "omega_profile" in x]
    if not kin:
        kin = [_legacy_kinematics(run.state["profile"])]
    n = min(len(x["z"]) for x in kin)

    def mean(key):
        return np.nanmean(np.array([np.asarray(x[key], float)[:n] for x in kin]), axis=0) \
            if len(kin) > 1 else np.asarray(kin[0][key], float)[:n]

    z = np.asarray(kin[0]["z"], float)[:n]
    omega, u = mean("omega_profile"), mean("u_profile")
    slip = float(np.mean([x["slip_u"] for x in kin]))
    u_box = float(np.mean([x["u_box"] for x in kin]))
    om_i = float(np.mean([x["omega_interface"] for x in kin]))
    zone = wall_measures.shear_zone(z, omega, cfg.h_g, cfg.d50)
    # every reading of omega, where every sample has them (orientations integrated)
    om_r = {}
    if all(x.get("omega_interface_readings") for x in kin):
        om_r = {k: float(np.mean([x["omega_interface_readings"][k] for x in kin]))
                for k in wall_measures.OMEGA_READINGS}
    return {"z": z, "omega": omega, "u": u, "count": mean("count"), "void_ratio": mean("void_ratio"),
            "omega_d50_over_u": measure.rotation_slip_ratio(omega, u, cfg.d50),
            "u_x": u_box, "slip_u": slip, "B": slip / u_box if u_box else float("nan"),
            "omega_interface": om_i, "A": wall_measures.resolvable_A(om_i, slip, cfg.d50),
            "A_raw": om_i * cfg.d50 / slip if slip else None, "zone": zone,
            "omega_readings": om_r,
            "A_readings": {k: wall_measures.resolvable_A(v, slip, cfg.d50) for k, v in om_r.items()},
            "n_interface": int(round(np.mean([x["n_interface"] for x in kin]))),
            "samples": len(kin)}


def _mean_sigma(samples: list):
    """The residual samples' mean eq-6 stress profile (n_cells, 3, 3) over the cells common
    to all of them, or None without samples."""
    n_cells = min((len(x["sigma"]) for x in samples), default=0)
    return (np.mean([np.asarray(x["sigma"])[:n_cells] for x in samples], axis=0)
            if samples else None)


def mid_sigma_zz_ratio(z, sig, cfg) -> float | None:
    """sigma_zz / sigma_n of the mid-length column: the mean eq-6 sigma_zz of the profile
    cells from 2 d50 above the tooth tips to 2 d50 below the highest common cell (the
    residual window's mean).  1 in a box whose top plate presses evenly; in a short box
    the rear wall's couple moves the load to the rear and this falls well below 1
    (docs/shear_box.md, "Where the load goes")."""
    if sig is None or not len(sig):
        return None
    z = np.asarray(z, float)[:len(sig)]
    szz = np.asarray(sig)[:len(z), 2, 2]
    m = (z >= cfg.h_g + 2 * cfg.d50) & (z <= z[-1] - 2 * cfg.d50) & np.isfinite(szz)
    return _finite(float(np.mean(szz[m])) / cfg.sigma_n) if m.any() else None


def _write_profiles(run: "ShearRun", p: dict, folder) -> None:
    """profiles.csv: the residual-window means of the profiles and of the eq-6 stress."""
    cfg = run.cfg
    sig = _mean_sigma(run.state["residual_samples"])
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


def _zone_results(p: dict, d50: float) -> dict:
    """t_s (attached zones only) and where the zone lies, in d50 (docs/measurements.md)."""
    zn = p["zone"]
    state = wall_measures.zone_state(zn, p["B"])

    def d(v):
        return _finite(v / d50) if v == v else None

    attached = state == "attached"
    t_s = zn.t_s if attached else float("nan")
    return {"t_s_d50": d(t_s),
            # the 5 % level not reached below the top: the zone spans the specimen (lower bound)
            "t_s_min_d50": (_finite(p["z"][np.isfinite(p["omega"])][-1] / d50)
                            if attached and zn.reaches_top else d(t_s)),
            "zone_state": state, "zone_attached": attached, "zone_lo_d50": d(zn.z_lo),
            "zone_hi_d50": d(zn.z_hi), "zone_peak_d50": d(zn.z_peak)}


def _results(run: "ShearRun", h: dict, p: dict) -> dict:
    """The "results" table of stats.json from the history ``h``, the residual profile ``p``
    and the run state."""
    cfg = run.cfg
    u, phi = np.asarray(h["u_x"]), np.asarray(h["phi_w_deg"])
    pr = measure.peak_and_residual(u, phi, window=min(PEAK_WINDOW, PEAK_WINDOW_FRACTION * cfg.u_max),
                                   residual=cfg.residual)
    coord = np.asarray(h["coordination"])

    def res_mean(col):
        if col not in h:                      # a history of before the column existed
            return None
        return _finite(measure.residual_mean(u, np.asarray(h[col], float), *cfg.residual)[0])

    def res_ratio(a, b):
        ra, rb = res_mean(a), res_mean(b)
        return _finite(ra / rb) if ra is not None and rb else None

    bottom = None               # the bottom wall's own friction atan(T_bottom/N_bottom)
    if "T_bottom" in h:
        bottom = measure.peak_and_residual(
            u, np.degrees(np.arctan2(np.asarray(h["T_bottom"], float), np.asarray(h["N_bottom"], float))),
            window=min(PEAK_WINDOW, PEAK_WINDOW_FRACTION * cfg.u_max), residual=cfg.residual)
    dh = res_mean("z_top")
    dh = dh - run.sp.info["z_top0"] if dh is not None else None
    samples = run.state["residual_samples"]
    means = _interface_means(samples, cfg.d50)
    # NaN where a sample had no top-plate contact (measure.plate_load_eccentricity)
    ecc = [x["top_e_over_L"] for x in samples if "top_e_over_L" in x and math.isfinite(x["top_e_over_L"])]
    Tb, Nb = res_mean("T_bottom"), res_mean("N_bottom")
    return {
        "phi_peak_deg": _finite(pr.peak), "u_peak": _finite(pr.u_peak),
        "phi_res_deg": _finite(pr.residual), "eps_v_res": res_mean("eps_v"),
        "dh_res": dh, "eps_v_paper_res": dh / PAPER_HEIGHT if dh is not None else None,
        "e0_core": _finite(run.sp.info["e0_core"]) if "e0_core" in run.sp.info else None,
        "coordination_max": float(np.nanmax(coord)), "coordination_res": res_mean("coordination"),
        "coordination_mech_max": (_finite(np.nanmax(np.asarray(h["coordination_mech"], float)))
                                  if "coordination_mech" in h else None),
        "coordination_mech_res": res_mean("coordination_mech"),
        "u_x": float(p["u_x"]), "slip_u": float(p["slip_u"]), "B": float(p["B"]),
        "omega": float(p["omega_interface"]), "A": p["A"], "A_raw": _finite(p["A_raw"]),
        "A_slip_min_d50": wall_measures.SLIP_RESOLVABLE_D50,
        "omega_reading": wall_measures.OMEGA_DEFAULT,
        "omega_readings": p["omega_readings"] or None, "A_readings": p["A_readings"] or None,
        **means,
        **_zone_results(p, cfg.d50), "residual_samples": p["samples"],
        "inertial_number_max": max_zone_inertial_number(h["step"], h["inertial_number"]),
        "inertial_number_res": res_mean("inertial_number"),
        "phi_bottom_res_deg": (_finite(math.degrees(math.atan2(Tb, Nb))) if Tb is not None and Nb
                               else res_mean("phi_bottom_deg")),
        "phi_bottom_peak_deg": _finite(bottom.peak) if bottom is not None else None,
        "N_bottom_over_N_top_res": res_ratio("N_bottom", "N") if cfg.mode == "box" else None,
        "sigma_zz_mid_over_sigma_n": mid_sigma_zz_ratio(p["z"], _mean_sigma(samples), cfg),
        "top_load_eccentricity": (_finite(float(np.mean(ecc))) if ecc else None),
        "sigma_n_err_res": res_mean("sigma_n_err"),
        "sigma_n_err_max": max_sigma_n_error(u, h["sigma_n_err"]),
        "leaked_grains": int(np.max(h["leaked"])) if len(h["leaked"]) else 0,
        "interface_grains": p["n_interface"],
    }


def finish(run: "ShearRun", folder, wall_s: float, steps: int | None = None,
           remeasured: dict | None = None) -> dict:
    """Peak/residual, profiles, A, B, C, t_s -> profiles.csv and stats.json (the bridge's
    InterfaceStats contract); ``wall_s``: wall-clock seconds of this session; ``steps``:
    the run's steps when the system is not its final state, ``remeasured``: a record of a
    re-measurement (:mod:`dem.scenarios.shear_remeasure`).  Returns the stats."""
    sp, cfg, s = run.sp, run.cfg, run.sp.system
    h = read_history(os.path.join(folder, "history.csv"))
    p = residual_profile(run)
    _write_profiles(run, p, folder)
    stats = {
        "schema": "dembc.interface_stats", "schema_version": STATS_SCHEMA,
        "config": {"Rn": cfg.Rn, "d50": cfg.d50, "model": cfg.model, "sigma_n": cfg.sigma_n,
                   "e0": sp.info["e0"], "box": [cfg.length, cfg.width, cfg.height], "mode": cfg.mode,
                   "velocity": cfg.shear_velocity, "density_scaling": cfg.density_scaling,
                   "seed": cfg.seed, "resolved": cfg.to_dict()},
        "results": _results(run, h, p),
        # preparation + shear summed over every session of a resumed run
        "run": {"wall_clock_s": float(sp.info.get("prep_wall_s", 0.0)) + run.state["t_shear_s"],
                "shear_wall_clock_s": run.state["t_shear_s"], "session_wall_clock_s": wall_s,
                "steps": int(s.step) if steps is None else steps,
                "prep_steps": int(sp.info.get("prep_steps", 0)), "spheres": int(s.n_members),
                "grains": int(s.n_bodies), "dt": s.dt, "threads": s.threads,
                # the same seed gives other bits on a CPU with other flags (docs/engine.md)
                "cpu": host_cpu(), "prep_cpu": sp.info.get("prep_cpu")},
        "files": {"history": "history.csv", "profiles": "profiles.csv", "vtk": "particles.pvd"},
    }
    if remeasured is not None:
        stats["remeasured"] = remeasured
    atomic_write_json(os.path.join(folder, "stats.json"), stats)
    return stats
