"""Shearing a prepared specimen: :class:`ShearRun` (the loop and its measurements) and
:func:`run_shear` (the run folder: prepare or load, shear, checkpoint, resume, retry after a
runaway body, finish).

The box (box mode: the top and lateral walls; periodic mode: the top plate) moves at the
constant shear velocity along x while the top servo holds sigma_n.  A history row is written
every ``history_du`` of u_x (the columns of :data:`~dem.scenarios.shear_output.HISTORY_COLUMNS`),
and ``residual_snapshots`` samples of everything measured at the wall and across the height
are taken over the residual window (averaged at the end; docs/measurements.md).
SI units; x shear, y width, z up from the groove valleys.
"""
from __future__ import annotations

import math
import os
import time

import numpy as np

from dembc_common.files import atomic_write_bytes, atomic_write_json, read_json

from .. import measure, wall_measures
from ..io import History, resolved_config, write_pvd
from ..system import SimulationError, System
from .shear_config import LEGACY_VALUES, U_TOL, ShearBoxConfig, config_changes
from .shear_output import HISTORY_COLUMNS, ProgressBar, finish, write_snapshot
from .shear_prep import Specimen, load_specimen, prepare, save_specimen, servo_top, specimen_meta

__all__ = ["ShearRun", "run_shear", "chunk_steps", "DT_RETRY_FACTOR", "MAX_DT_RETRIES"]

#: a runaway body sends the run back to its last checkpoint with dt times this factor
#: (docs/shear_box.md, Runaway bodies), at most MAX_DT_RETRIES times
DT_RETRY_FACTOR = 0.7
MAX_DT_RETRIES = 2
#: a history row spans hist_steps, or all the steps left when they are fewer than this many
#: hist_steps (no sliver row at the end; see chunk_steps)
LAST_CHUNK_FACTOR = 1.5
#: measured I: a 1 d50 bin of the velocity profile needs this many grains, the profile this
#: many such bins (fewer: I is nan)
MIN_BIN_GRAINS = 3
MIN_BINS = 6
#: box mode: interface sample and profile cells span this many d50 along x at mid-length
#: (docs/shear_box.md, Measurements)
BOX_CELL_D50 = 5
#: Monte Carlo points per cell of the void ratio profile
VOID_RATIO_POINTS = 2**13
#: floor [s] of a chunk's duration in the steps-per-second of the progress bar
MIN_CHUNK_S = 1e-9
#: file name of the engine state of residual sample k (re-measured by dem.scenarios.remeasure)
RESIDUAL_STATE = "residual_{:02d}.npz"


def chunk_steps(remaining: int, hist_steps: int) -> int:
    """Steps until the next history row: ``hist_steps``, or all that remain when they are
    fewer than 1.5 ``hist_steps`` (no sliver row at the end: over a few dozen steps grain
    rattling, not the shear rate, sets the velocities, and I read up to 1.7x too high)."""
    if remaining < LAST_CHUNK_FACTOR * hist_steps:
        return max(int(remaining), 1)
    return int(hist_steps)


def _saw_profile(cfg: ShearBoxConfig):
    """z_b(x) [m] of the bottom saw-tooth (valleys at x = k s_g)."""
    sg = cfg.s_g_d50 * cfg.d50
    hg = cfg.h_g

    def z(x):
        t = np.mod(np.asarray(x, float), sg) / sg
        return hg * (1.0 - np.abs(1.0 - 2.0 * t))

    return z


class ShearRun:
    """Shears a specimen to u_max, writing history rows through callbacks; its bookkeeping
    (``state``, JSON, and the per-grain arrays) is what a checkpoint stores."""

    def __init__(self, sp: Specimen):
        self.sp = sp
        self.cfg = sp.cfg
        self.state = {"next_snap": 0.0, "snap_index": 0, "residual_samples": [], "t_shear_s": 0.0}
        #: per-grain bookkeeping, checkpointed as arrays beside the engine state
        self.X0 = None          #: grain positions at the start of shearing [m]
        self.q0 = None          #: grain orientations at the start of shearing (w, x, y, z)
        self.u_prev = None      #: (time [s], x-displacements [m]) at the previous history row
        #: k -> path of the engine state of residual sample k (None: not saved)
        self.state_path = None
        #: a dem.profile.StepProfile to time the step loop with (None: not timed)
        self.profile = None

    def checkpoint_arrays(self) -> dict:
        d = {"X0": self.X0}
        if self.q0 is not None:
            d["q0"] = self.q0
        if self.u_prev is not None:
            d["u_prev_time"] = np.float64(self.u_prev[0])
            d["u_prev"] = self.u_prev[1]
        return d

    def restore(self, state: dict, arrays: dict, legacy: dict | None = None):
        """Bookkeeping from a checkpoint: ``state`` (JSON), ``arrays`` (System.load_extra);
        ``legacy``: a checkpoint.json of before 2026-12-17 that held X0 and u_prev itself."""
        self.state = dict(state)
        self.u_prev = None
        # checkpoints of before 2026-12-24 hold no q0: the orientation readings stay unknown
        self.q0 = np.array(arrays["q0"]) if "q0" in arrays else None
        legacy = legacy or {}
        if "X0" in arrays:
            self.X0 = np.array(arrays["X0"])
            if "u_prev" in arrays:
                self.u_prev = (float(arrays["u_prev_time"]), np.array(arrays["u_prev"]))
        else:
            self.X0 = np.asarray(legacy["X0"], float)
            up = self.state.pop("u_prev", None)
            if up is not None:
                self.u_prev = (float(up[0]), np.asarray(up[1], float))

    # ---------------------------------------------------------------- set-up
    def start(self):
        """Zero the accumulators and set the box in motion (start of shearing, t0)."""
        sp, s, cfg = self.sp, self.sp.system, self.cfg
        s.B.theta[:] = 0.0
        s.B.u[:] = 0.0
        v = cfg.shear_velocity
        moving = [sp.top] if cfg.mode == "periodic" else [sp.top, sp.walls["left"], sp.walls["right"]]
        for w in moving:
            s.set_wall_velocity(w, (v, 0.0, 0.0))
        servo_top(sp, vmax=cfg.servo_vmax_factor * v)
        sp.info["z_top0"] = sp.top_height()
        sp.info["x_wall0"] = {k: float(s.WS.disp[w, 0]) for k, w in sp.walls.items()}
        sp.info["step0"] = s.step
        sp.info["time0"] = s.time
        s.mean_wall_forces(reset=True)
        self.X0 = s.B.x.copy()
        self.q0 = s.B.q.copy()

    def u_x(self) -> float:
        """Shear displacement [m] of the top since the start of shearing."""
        s = self.sp.system
        return float(s.WS.disp[self.sp.top, 0] - self.sp.info["x_wall0"]["top"])

    # ---------------------------------------------------------------- measures
    def global_row(self) -> dict:
        """One history row; forces are averaged over the steps since the previous row.

        box: T = -sum F_x of the grains on the top and lateral walls, N = F_z on the top
        (the paper's phi_w = atan(T/N)); periodic: phi_w = atan(tau_wall/sigma_n) with
        tau_wall = F_x of the grains on the bottom wall per area.
        """
        sp, s, cfg = self.sp, self.sp.system, self.cfg
        top = sp.top
        F = s.mean_wall_forces()
        if cfg.mode == "periodic":
            N = cfg.sigma_n * cfg.area
            T = float(F[sp.walls["bottom"], 0])
        else:
            N = float(F[top, 2])
            T = float(-(F[top, 0] + F[sp.walls["left"], 0] + F[sp.walls["right"], 0]))
        N_top = float(F[top, 2])
        Fb = F[sp.walls["bottom"]]
        # the grains push the bottom down (F_z < 0) and drag it along +x
        phi_b = math.degrees(math.atan2(Fb[0], -Fb[2])) if Fb[2] < 0 else float("nan")
        eps_v = measure.volumetric_strain(sp.top_height(), sp.info["z_top0"], cfg.h_g)
        cs = s.contacts()
        Z = measure.coordination_cs(cs, s.n_bodies, s.M.body)
        leaked = 0
        if cfg.mode == "box":
            xl = s.WS.disp[sp.walls["left"], 0]
            xr = cfg.length + s.WS.disp[sp.walls["right"], 0]
            leaked = int(np.sum((s.B.x[:, 0] < xl) | (s.B.x[:, 0] > xr)))
        return {"step": s.step, "time": s.time - sp.info["time0"], "u_x": self.u_x(),
                "phi_w_deg": measure.phi_w_deg(T, N) if N > 0 else float("nan"),
                "phi_bottom_deg": phi_b, "T": T, "N": N, "N_bottom": float(-Fb[2]),
                "T_bottom": float(Fb[0]), "eps_v": eps_v,
                "sigma_n_err": float(measure.normal_stress_error(N_top, cfg.sigma_n, cfg.area)),
                "coordination": Z.Z,
                "coordination_mech": wall_measures.mechanical_coordination(Z.contacts),
                "inertial_number": self.measured_inertial_number(),
                "kinetic_energy": s.kinetic_energy(), "z_top": sp.top_height(), "leaked": leaked}

    def measured_inertial_number(self) -> float:
        """I = gamma_dot d50 sqrt(rho/sigma_n) in the shear zone: gamma_dot is the largest mean
        shear rate across any band of thickness h_ref (the zone thickness the velocity was
        designed for, 10 d50 by default) of the x-velocity profile, from the grains'
        displacement since the previous history row (1 d50 bins; time-averaged, so contact
        rattling does not count).  A 5 d50 window reads up to about 2x more in thin zones."""
        s, cfg = self.sp.system, self.cfg
        prev = self.u_prev  # (time, x-displacements) at the previous row
        now = (s.time, s.B.u[:, 0].copy())
        self.u_prev = now
        if prev is None or now[0] <= prev[0]:
            return float("nan")
        vel = (now[1] - prev[1]) / (now[0] - prev[0])
        z = s.B.x[:, 2]
        edges = np.arange(0.0, self.sp.top_height() + cfg.d50, cfg.d50)
        idx = np.digitize(z, edges) - 1
        ok = (idx >= 0) & (idx < len(edges) - 1)
        cnt = np.bincount(idx[ok], minlength=len(edges) - 1)
        vx = np.bincount(idx[ok], vel[ok], minlength=len(edges) - 1)
        good = cnt >= MIN_BIN_GRAINS
        if good.sum() < MIN_BINS:
            return float("nan")
        zc = (edges[:-1] + 0.5 * cfg.d50)[good]
        v = vx[good] / cnt[good]
        w = min(cfg.h_ref_d50 * cfg.d50, 0.5 * (zc[-1] - zc[0]))  # thin specimens: half the height
        zs = zc[zc + w <= zc[-1]]
        if len(zs) == 0:
            return float("nan")
        rate = np.max(np.abs(np.interp(zs + w, zc, v) - np.interp(zs, zc, v))) / w
        return float(measure.inertial_number(rate, cfg.d50, cfg.density * cfg.density_scaling,
                                             cfg.sigma_n))

    def _interface_half_width_d50(self) -> float:
        """Half the x-extent [d50] of the interface set: the whole period, or BOX_CELL_D50."""
        cfg = self.cfg
        return 0.5 * cfg.length / cfg.d50 if cfg.mode == "periodic" else 0.5 * BOX_CELL_D50

    def interface_sample(self) -> dict:
        """Everything measured at one residual state (the residual window's samples are
        averaged in :func:`~dem.scenarios.shear_output.finish`): the wall forces n', t', m'
        (the default reading) and the per-reading sums of C, the eq-6 stress, u_x, omega
        and void-ratio profiles, the wall grains' slip and rotation, and the coordination."""
        sp, s, cfg = self.sp, self.sp.system, self.cfg
        cs = s.contacts()
        periodic = cfg.mode == "periodic"
        Lx = cfg.length if periodic else None
        window = dict(full_width=periodic, Lx=Lx, half_width=self._interface_half_width_d50())
        f = measure.interface_forces_cs(cs, s.B.x, s.M.body, sp.walls["bottom"], self.x_mid(),
                                        0.5 * cfg.width, cfg.width, cfg.d50, **window)
        readings = wall_measures.moment_readings(
            s.B.x, s.M.x, s.M.body, cs.w_member, cs.w_wall, cs.w_force, cs.w_point, cs.w_moment,
            sp.walls["bottom"], self.x_mid(), 0.5 * cfg.width, cfg.width, cfg.d50, **window)
        cells = self.cells()
        S = measure.grain_stress_sums_cs(cs, s.n_bodies, s.B.x, s.M.body,
                                         period=(cfg.length if periodic else 0.0, cfg.width, 0.0))
        sig, _ = measure.eq6_stress_profile(cells, s.B.x, S)
        kin = self.kinematics(cs, cells)
        Z = measure.coordination_cs(cs, s.n_bodies, s.M.body)
        extra = {}
        if not periodic:
            extra["top_e_over_L"] = measure.plate_load_eccentricity(
                cs.w_wall, cs.w_point, cs.w_force, sp.top, self.x_mid(), cfg.length)
        return {"n": f.n, "t": f.t, "m": f.m, "sigma": sig, "C_readings": readings,
                "coordination": Z.Z, "coordination_mech": wall_measures.mechanical_coordination(Z.contacts),
                **kin, **extra}

    def kinematics(self, cs, cells) -> dict:
        """u_x, omega and void-ratio profiles and the wall grains' mean slip and rotation of
        the current state (JSON-ready lists)."""
        sp, s, cfg = self.sp, self.sp.system, self.cfg
        X, om, ux = s.B.x, s.B.theta[:, 1], s.B.u[:, 0]
        p_om = measure.cell_mean(cells, X, om)
        p_ux = measure.cell_mean(cells, X, ux)
        gset = measure.interface_set(X, s.M.body, cs.w_member, cs.w_wall, sp.walls["bottom"],
                                     self.x_mid(), cfg.d50,
                                     half_width=self._interface_half_width_d50(),
                                     Lx=cfg.length if cfg.mode == "periodic" else None)
        slip = float(np.mean(ux[gset])) if len(gset) else float("nan")
        omega = float(np.mean(om[gset])) if len(gset) else float("nan")
        readings = {}
        if len(gset) and self.orientation_tracked():
            readings = {k: float(np.mean(v)) for k, v in
                        wall_measures.omega_readings(om[gset], self.q0[gset], s.B.q[gset]).items()}
        e_vals = [c.e for c in measure.void_ratio_cells(cells, s.M.x, s.M.rad, z_wall=_saw_profile(cfg),
                                                        z_ceiling=sp.top_height(),
                                                        n_points=VOID_RATIO_POINTS)]
        return {"u_box": self.u_x(), "z": cells.z.tolist(), "omega_profile": p_om.mean.tolist(),
                "u_profile": p_ux.mean.tolist(), "count": p_om.count.tolist(),
                "void_ratio": np.asarray(e_vals, float).tolist(), "slip_u": slip,
                "omega_interface": omega, "n_interface": int(len(gset)),
                "omega_interface_readings": readings}

    def orientation_tracked(self) -> bool:
        """Whether the grains' orientations are integrated (clumps always, spheres with
        ``sphere_orientation``) and known at the start of shearing, so that every reading
        of omega (:data:`dem.wall_measures.OMEGA_READINGS`) can be measured."""
        s = self.sp.system
        return self.q0 is not None and (not s.S.alias or s.S.sphere_q)

    def x_mid(self) -> float:
        """x [m] of the middle of the measured region (box mode: it moves with the box)."""
        cfg, s = self.cfg, self.sp.system
        if cfg.mode == "periodic":
            return 0.5 * cfg.length
        return 0.5 * cfg.length + float(s.WS.disp[self.sp.walls["left"], 0])

    def cells(self):
        """1 d50 high profile cells up to the top (periodic: the whole cell in x)."""
        cfg = self.cfg
        periodic = cfg.mode == "periodic"
        return measure.profile_cells(self.x_mid(), 0.5 * cfg.width, cfg.width, cfg.d50,
                                     self.sp.top_height(),
                                     cell=((cfg.length / cfg.d50) if periodic else BOX_CELL_D50, None, 1),
                                     Lx=cfg.length if periodic else None)

    # ---------------------------------------------------------------- main loop
    def run(self, history, checkpoint_cb=None, snapshot_cb=None, progress_bar=None):
        """Shear to u_max; ``history.append(row)`` every history_du."""
        cfg, s = self.cfg, self.sp.system
        v = cfg.shear_velocity
        steps_per_du = cfg.history_du / (v * s.dt)
        hist_steps = max(1, int(round(steps_per_du)))
        st = self.state
        last_ckpt = time.time()
        t_run = time.time()
        while True:
            u = self.u_x()
            if u >= cfg.u_max - U_TOL:
                break
            n = chunk_steps(int(math.ceil((cfg.u_max - u) / (v * s.dt))), hist_steps)
            t_chunk = time.time()
            z_before = float(s.WS.disp[self.sp.top, 2])
            t_before = s.time
            s.run(max(n, 1), profile=self.profile)
            if cfg.mode == "box" and cfg.lateral_walls == "follow":
                self._follow_top(z_before, t_before)
            u = self.u_x()
            row = self.global_row()
            history.append(row)
            if u >= st["next_snap"] - U_TOL and snapshot_cb is not None:
                snapshot_cb(st["snap_index"])
                st["snap_index"] += 1
                st["next_snap"] += cfg.snapshot_du
            self._sample_residual(u)
            if checkpoint_cb is not None and time.time() - last_ckpt > cfg.checkpoint_s:
                st["t_shear_s"] += time.time() - t_run
                t_run = time.time()
                checkpoint_cb()
                last_ckpt = time.time()
            if progress_bar is not None:  # last: an interrupt here loses nothing
                progress_bar(u, row, max(n, 1) / max(time.time() - t_chunk, MIN_CHUNK_S))
        st["t_shear_s"] += time.time() - t_run
        if not st["residual_samples"]:      # a window too short for any row: the last state
            self._sample_residual(cfg.residual[1], force=True)

    def _follow_top(self, z_before: float, t_before: float):
        """Lateral walls rising and sinking with the top plate: over the next chunk they move
        vertically at the top's mean velocity of the chunk just run (they trail the plate by
        one history interval, a few micrometres)."""
        sp, s = self.sp, self.sp.system
        vz = (float(s.WS.disp[sp.top, 2]) - z_before) / max(s.time - t_before, MIN_CHUNK_S)
        for name in ("left", "right"):
            s.set_wall_velocity(sp.walls[name], (self.cfg.shear_velocity, 0.0, vz))

    def _sample_residual(self, u: float, force: bool = False):
        """An interface sample when u_x passes the next of ``residual_snapshots`` evenly
        spaced points of the residual window (``force``: now)."""
        cfg, st = self.cfg, self.state
        res_lo, res_hi = cfg.residual
        res_every = (res_hi - res_lo) / max(cfg.residual_snapshots - 1, 1)
        nxt = res_lo + len(st["residual_samples"]) * res_every
        if force or (res_lo - U_TOL <= u and u >= nxt - U_TOL
                     and len(st["residual_samples"]) < cfg.residual_snapshots):
            smp = self.interface_sample()
            if cfg.save_residual_states and self.state_path is not None:
                k = len(st["residual_samples"])
                self.sp.system.save(self.state_path(k), extra=self.checkpoint_arrays())
            st["residual_samples"].append({**smp, "u_x": u, "sigma": smp["sigma"].tolist()})

# ============================================================================ run folder
def _open_folder(folder: str, cfg: ShearBoxConfig, resume: bool):
    """Refuse a finished or foreign folder, check a resumed one's configuration, write
    config.json (resolved, with versions)."""
    if os.path.exists(os.path.join(folder, "stats.json")):
        raise ValueError(f"{folder} holds a finished run (stats.json); choose another folder")
    if os.path.isdir(folder) and os.listdir(folder) and not resume:
        raise ValueError(f"output folder {folder} is not empty; use --resume to continue it "
                         "or choose another folder")
    os.makedirs(folder, exist_ok=True)
    cfg_path = os.path.join(folder, "config.json")
    if resume and os.path.exists(cfg_path):
        diff = config_changes(read_json(cfg_path)["config"], cfg)
        if diff:
            hint = "".join(f" --set {k}={LEGACY_VALUES[k]:g}" for k in diff if k in LEGACY_VALUES)
            raise ValueError(f"{folder}: --resume with a different configuration "
                             f"(changed: {', '.join(diff)})"
                             + (f"; this folder predates the field: resume with{hint}" if hint else ""))
    atomic_write_json(cfg_path, resolved_config(cfg, config=cfg.to_dict()))


class _Session:
    """One call of :func:`run_shear`: the specimen, run and history of the folder, the
    snapshot/checkpoint callbacks, the retries after a runaway body."""

    def __init__(self, cfg: ShearBoxConfig, folder: str, log, progress: bool):
        self.cfg, self.folder, self.log, self.progress = cfg, folder, log, progress
        self.sp = self.run = self.history = None
        self.pvd = []

    def path(self, name: str) -> str:
        return os.path.join(self.folder, name)

    def _attach(self, sp: Specimen, run: ShearRun, history):
        self.sp, self.run, self.history = sp, run, history
        run.state_path = lambda k: self.path(RESIDUAL_STATE.format(k))
        sp.system.fail_path = self.path("failed_state.npz")
        self.pvd = list(run.state.get("pvd", []))

    def from_checkpoint(self):
        """Specimen, run state and history (rows after the checkpoint dropped) of checkpoint.*"""
        meta = read_json(self.path("checkpoint.json"))
        sp = load_specimen(self.folder, self.cfg, name="checkpoint", meta=meta["specimen"])
        run = ShearRun(sp)
        run.restore(meta["state"], System.load_extra(self.path("checkpoint.npz")), legacy=meta)
        history = History.resume(self.path("history.csv"), sp.system.step, columns=HISTORY_COLUMNS)
        self._attach(sp, run, history)

    def open(self, resume: bool, specimen_folder):
        """Resume from the checkpoint, or start shearing a loaded or freshly prepared specimen."""
        if resume and os.path.exists(self.path("checkpoint.npz")):
            self.from_checkpoint()
            self.log(f"resuming {self.folder} at u_x = {self.run.u_x() * 1e3:.3f} mm "
                     f"(step {self.sp.system.step})")
            return
        src = specimen_folder or self.folder
        if os.path.exists(os.path.join(src, "specimen.npz")):
            sp = load_specimen(src, self.cfg)
            self.log(f"specimen from {src}: e0 = {sp.info['e0']:.4f}")
        else:
            self.log(f"preparing the specimen ({self.cfg.model}, R_n = {self.cfg.Rn}, {self.cfg.mode})")
            sp = prepare(self.cfg, self.log, fail_path=self.path("failed_state.npz"))
            save_specimen(sp, self.folder)
        run = ShearRun(sp)
        run.start()
        self._attach(sp, run, History(self.path("history.csv"), HISTORY_COLUMNS))

    def snapshot(self, k: int):
        """VTU files of snapshot ``k`` and the updated particles.pvd."""
        write_snapshot(self.sp, self.folder, k)
        self.pvd.append((self.run.u_x(), f"particles_{k:04d}.vtu"))
        self.run.state["pvd"] = self.pvd
        write_pvd(self.path("particles.pvd"), self.pvd)

    def checkpoint(self):
        """The engine state first, then the bookkeeping that refers to it (both atomic)."""
        s = self.sp.system
        s.save(self.path("checkpoint.npz"), extra=self.run.checkpoint_arrays())
        atomic_write_json(self.path("checkpoint.json"),
                          {"specimen": specimen_meta(self.sp), "state": self.run.state, "step": s.step})
        atomic_write_json(self.path("progress.json"),
                          {"u_x": self.run.u_x(), "step": s.step, "stage": "shear"})

    def _retry(self, exc: SimulationError):
        """Back to the last good checkpoint with dt x DT_RETRY_FACTOR (recorded in the state)."""
        reason = str(exc).split(";")[0]
        self.from_checkpoint()
        s = self.sp.system
        dt_new = DT_RETRY_FACTOR * s.dt
        s.set_time_step(dt_new)
        self.run.state.setdefault("dt_changes", []).append(
            {"step": int(s.step), "dt": dt_new, "reason": reason})
        self.log(f"  {reason}; back to the checkpoint at step {s.step} "
                 f"(u_x = {self.run.u_x() * 1e3:.3f} mm), continuing with dt = {dt_new:.4g} s")

    def _failure(self, exc: SimulationError, have_ckpt: bool, retries: int) -> SimulationError:
        ck = read_json(self.path("checkpoint.json")) if have_ckpt else None
        where = (f"the checkpoint at step {ck['step']} is kept" if ck
                 else "no checkpoint was written yet")
        return SimulationError(f"{exc}; {where} (after {retries} restart(s) with a smaller "
                               f"time step). Rerun in a new folder with a smaller "
                               f"--set dt_safety (now {self.cfg.dt_safety:g})", exc.step, exc.path)

    def shear(self):
        """Shear to u_max; Ctrl-C checkpoints; a runaway body (SimulationError) never
        checkpoints the runaway state (the engine wrote its last good chunk to
        failed_state.npz): back to the last checkpoint with a smaller dt, MAX_DT_RETRIES
        times at most."""
        bar = ProgressBar(self.cfg, enabled=self.progress)
        retries = 0
        while True:
            try:
                self.run.run(self.history, checkpoint_cb=self.checkpoint, snapshot_cb=self.snapshot,
                             progress_bar=bar.update)
                break
            except KeyboardInterrupt:
                self.checkpoint()
                bar.close()
                self.history.close()
                raise
            except SimulationError as exc:
                self.history.close()
                have_ckpt = os.path.exists(self.path("checkpoint.json"))
                if have_ckpt and retries < MAX_DT_RETRIES:
                    retries += 1
                    self._retry(exc)
                    continue
                bar.close()
                raise self._failure(exc, have_ckpt, retries) from exc
        bar.close()
        self.history.close()

    def finish(self, t_start: float) -> dict:
        """Last snapshot, profiles.csv and stats.json; the checkpoint files are removed."""
        self.snapshot(self.run.state["snap_index"])
        stats = finish(self.run, self.folder, time.time() - t_start)
        for f in ("checkpoint.npz", "checkpoint.json", "progress.json"):
            if os.path.exists(self.path(f)):
                os.remove(self.path(f))
        return stats


#: configuration fields that may differ when a run shears another run's specimen again
#: (:func:`specimen_source_check`): the thread count changes round-off only
#: fields a reshear of a stored specimen may change: the thread count (round-off only) and
#: the wall-contact convention (the same specimen under YADE's facet convention)
RESHEAR_MAY_DIFFER = ("threads", "facet_double_edge", "sphere_orientation")


def specimen_source_check(cfg: ShearBoxConfig, source) -> None:
    """Raise ValueError (one line) unless ``source`` is a run folder with a specimen made
    with ``cfg`` (all fields but :data:`RESHEAR_MAY_DIFFER` equal): shearing that specimen
    again with ``cfg`` repeats the run but for round-off (or for the wall convention)."""
    source = os.fspath(source)
    for name in ("specimen.npz", "specimen.json"):
        if not os.path.exists(os.path.join(source, name)):
            raise ValueError(f"{source}: no {name}; --specimen-from needs a shear run folder "
                             "whose specimen was prepared (specimen.npz/.json)")
    diff = [k for k in config_changes(read_json(os.path.join(source, "specimen.json"))["config"], cfg)
            if k not in RESHEAR_MAY_DIFFER]
    if diff:
        raise ValueError(f"{source}: its specimen was made with other settings ({', '.join(diff)} "
                         f"differ); --specimen-from reshears an identical case, only "
                         f"{', '.join(RESHEAR_MAY_DIFFER)} may differ")


def run_shear(cfg: ShearBoxConfig, folder, resume: bool = False, log=print, progress: bool = True,
              specimen_folder=None) -> dict:
    """Prepare (or load) the specimen, shear it and write the run folder; returns stats.

    Files: config.json (resolved), specimen.npz/.json, checkpoint.npz + progress.json while
    running, history.csv, particles_*.vtu + walls_*.vtu + particles.pvd, profiles.csv,
    stats.json (written last: its presence marks a finished run).  ``resume`` continues
    from the checkpoint (or the specimen) of an interrupted run; ``specimen_folder``: take
    specimen.npz from there (several shears of one specimen).
    """
    folder = os.fspath(folder)
    stats_path = os.path.join(folder, "stats.json")
    if resume and os.path.exists(stats_path):
        log(f"{folder}: finished already (stats.json present)")
        return read_json(stats_path)
    _open_folder(folder, cfg, resume)
    if specimen_folder is not None and not os.path.exists(os.path.join(folder, "specimen.npz")):
        # the folder gets the specimen it shears (remeasure and the export read it there)
        for name in ("specimen.npz", "specimen.json"):
            with open(os.path.join(specimen_folder, name), "rb") as fh:
                atomic_write_bytes(os.path.join(folder, name), fh.read())
    t_start = time.time()
    session = _Session(cfg, folder, log, progress)
    session.open(resume, specimen_folder)
    session.shear()
    return session.finish(t_start)
