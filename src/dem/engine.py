"""The run loop of a :class:`dem.system.System`: chunked calls of the compiled step loop,
neighbour-list rebuilds, the time step, and the energy/contact diagnostics.

Every function takes the system as its first argument (``System`` binds them as methods).
Runs are split into chunks of at most :data:`RUN_CHUNK` steps (and at callback
boundaries); the state at the start of each chunk is kept so that a run that fails
(non-finite or runaway motion, wall-slot overflow) can save its last good state.
Units SI.
"""
from __future__ import annotations

import math
import time
import warnings

import numpy as np

from . import io as dio
from .quat import conj, rotate
from .state import SLOTS, Pairs, WallRows

__all__ = ["SimulationError", "RUN_CHUNK", "RUNAWAY_FRACTION", "runaway_speed", "chunks", "rebuild",
           "run", "time_step", "set_time_step", "set_damping", "critical_time_step",
           "kinetic_energy", "elastic_energy", "contacts", "unbalanced_force"]

#: steps per call of the compiled loop: each chunk starts with a copy of the state (the
#: last good state saved on failure), so a chunk must be long against that copy's cost
#: and short enough that a failure loses little; changing it changes nothing else
#: (the kernels stop at rebuilds and callbacks anyway).
RUN_CHUNK = 2000
#: a body moving more than this fraction of the smallest member radius in one step is a
#: runaway (the contact law is meaningless at such overlap rates): the run stops.
RUNAWAY_FRACTION = 0.1
#: relative slack when comparing a time step with the P-wave estimate (rounding of dt_p)
DT_TOLERANCE = 1e-12


class SimulationError(RuntimeError):
    """The run stopped (non-finite or runaway motion, contact overflow); see ``.path``."""

    def __init__(self, msg, step=None, path=None):
        super().__init__(msg)
        self.step = step
        self.path = path


def runaway_speed(r_min: float, dt: float) -> float:
    """A body faster than this (m/s; RUNAWAY_FRACTION r_min per step) stops the run as a runaway."""
    return RUNAWAY_FRACTION * r_min / float(dt)


def chunks(start, threads: int) -> np.ndarray:
    """Split CSR rows (row pointers ``start``) into ``threads`` contiguous chunks of about
    equal entries; returns the threads + 1 chunk boundaries (row indices)."""
    total = start[-1]
    targets = total * np.arange(threads + 1) / threads
    cuts = np.searchsorted(start, targets, side="left")
    cuts[0], cuts[-1] = 0, len(start) - 1
    return np.ascontiguousarray(np.maximum.accumulate(cuts).astype(np.int64))


def rebuild(s) -> None:
    """Rebuild the Verlet pair list and the wall candidate rows, carrying contact histories."""
    from .kernels.neighbours import build_pairs, merge_history
    from .kernels.walls import NSLOT, remap_slots, wall_candidates

    M, S = s.M, s.S
    h = 2.0 * s._r_max + S.skin
    row_start, pj = build_pairs(M.x, M.rad, M.body, S.period, S.skin, h)
    P = len(pj)
    state = np.zeros(P, np.uint8)
    fs = np.zeros((P, 3))
    n = np.zeros((P, 3))
    mr = np.zeros((P if s.C.has_roll else 0, 3))
    old = s.P
    if len(old.pj):
        omr = old.mr if old.mr.shape[0] == old.fs.shape[0] else np.zeros((0, 3))
        lost = merge_history(old.row_start, old.pj, old.state, old.fs, old.n, omr,
                             row_start, pj, state, fs, n, mr)
        if lost:
            warnings.warn(f"step {s.step}: {lost} active contacts missing from the rebuilt "
                          "neighbour list (skin too small for the motion)")
    s.P = Pairs(chunks(row_start, s.threads), row_start, pj, state, fs, n, mr)
    G = s.G
    rows, start, feat = wall_candidates(M.x, M.rad, S.period, S.skin, G.pl_p0, G.pl_n, G.pl_wall,
                                        G.tr_v, G.tr_wall, G.tg_origin, G.tg_size, G.tg_n,
                                        G.tg_off, G.tg_cstart, G.tg_tri, s.WS.disp)
    key = np.full((len(rows), SLOTS), -1, np.int64)
    rec = np.zeros((len(rows), SLOTS, NSLOT))
    if len(s.WR.rows):
        remap_slots(s.WR.rows, s.WR.key, s.WR.rec, rows, key, rec)
    s.WR = WallRows(chunks(start, s.threads), rows, start, feat, key, rec)
    M.x0[:] = M.x
    s.WS.disp0[:] = s.WS.disp
    s.n_rebuilds += 1
    load_chunks(s)


def load_chunks(s) -> None:
    """Which per-thread force buffers can hold each member's load (``BUF.c_lo``/``c_hi``,
    :func:`dem.kernels.integrate.load_chunks`), for the current pair list and wall rows;
    :func:`run` redoes it whenever those (or the buffers) were replaced since."""
    from .kernels.integrate import load_chunks as _kernel

    _kernel(s.P.chunk_rows, s.P.row_start, s.P.pj, s.WR.chunk_r, s.WR.rows, s.BUF.c_lo,
            s.BUF.c_hi)
    s._load_chunks_for = (s.P, s.WR, s.BUF)


#: run_steps' timers argument when no profile is taken
_NO_TIMERS = np.zeros(0)


def run(s, nsteps: int, callback=None, every: int = 0, progress=None, profile=None) -> None:
    """Advance ``nsteps`` steps; ``callback(system)`` every ``every`` steps.

    A callback may return True to stop early.  ``progress(n)`` is called with the number
    of steps done after each chunk.  ``profile``: a :class:`dem.profile.StepProfile` that
    accumulates the time of every phase of the step loop, of the neighbour-list rebuilds
    and of the work between chunks (docs/engine.md, "Where the time goes").  On non-finite or runaway motion (a body faster than
    RUNAWAY_FRACTION r_min/dt) or a wall-slot overflow the state at the last chunk
    boundary is saved to ``system.fail_path`` (default ``failed_state.npz`` in the current
    directory) and :class:`SimulationError` is raised with the step number.
    """
    import numba

    from .kernels.step import BAD, OVERFLOW, REBUILD, run_steps

    nsteps = int(nsteps)
    if nsteps < 0:
        raise ValueError(f"nsteps = {nsteps} must be >= 0")
    s.finalize()
    now = getattr(s, "_load_chunks_for", None)
    if now is None or any(a is not b for a, b in zip(now, (s.P, s.WR, s.BUF))):
        load_chunks(s)         # lists set without a rebuild (a restored checkpoint)
    numba.set_num_threads(s.threads)
    clock = np.array([s.time, float(s.step)])
    timers = profile.cycles if profile is not None else _NO_TIMERS
    t_start = time.perf_counter()
    remaining = nsteps
    while remaining > 0:
        n = min(remaining, RUN_CHUNK)
        if every:
            n = min(n, every - s.step % every)
        snap = dio.state_dict(s, light=True)
        t0 = time.perf_counter()
        status, done = run_steps(n, s.B, s.M, s.P, s.G, s.WS, s.WR, s.WK, s.C, s.S, s.BUF, clock,
                                 timers)
        t1 = time.perf_counter()
        s.time, s.step = float(clock[0]), int(round(clock[1]))
        remaining -= done
        if progress is not None:
            progress(done)
        if status == REBUILD:
            rebuild(s)
            if profile is not None:
                profile.rebuild_s += time.perf_counter() - t1
                profile.rebuilds += 1
        elif status in (BAD, OVERFLOW):
            _fail(s, snap, status == BAD)
        if profile is not None:
            profile.loop_s += t1 - t0
            profile.steps += done
        if every and callback is not None and s.step % every == 0:
            if callback(s):
                break
    if profile is not None:
        profile.run_s += time.perf_counter() - t_start


def _fail(s, snap: dict, bad_motion: bool):
    """Save the full state with the arrays of ``snap`` (the last chunk boundary) and raise."""
    path = s.fail_path
    full = dio.state_dict(s)
    full.update(snap)
    dio.write_state(full, path)
    what = (f"a body's velocity became non-finite or exceeded {RUNAWAY_FRACTION} r_min/dt "
            f"({s.S.vmax:.3g} m/s)" if bad_motion else
            "too many simultaneous wall contacts for one sphere (slot overflow)")
    raise SimulationError(f"step {s.step}: {what}; last good state (step "
                          f"{snap['step']}) saved to {path}", s.step, path)


# ---------------------------------------------------------------------- time step
def critical_time_step(s) -> float:
    """P-wave time-step estimate dt_p (s), YADE's PWaveTimeStep.

    Radius law: dt_p = min over member spheres r sqrt(rho/E_c).  Constant stiffness:
    the same expression with E_c replaced by k_n/r, i.e. sqrt(3 m/(4 pi k_n)).
    """
    rad = np.concatenate(s._mem["rad"]) if not s._ready else s.M.rad
    mat = np.concatenate(s._mem["mat"]) if not s._ready else s.M.mat
    if len(rad) == 0:
        raise ValueError("no particles: add spheres or clumps before running")
    rho = np.array([m.density for m in s.materials])[mat]
    if s.contact.stiffness == "constant":
        return float(np.min(np.sqrt(rho * rad ** 3 / s.contact.kn)))
    E = np.array([m.E_c for m in s.materials])[mat]
    return float(np.min(rad * np.sqrt(rho / E)))


def time_step(s) -> float:
    """The time step dt (s) of the run (finalizes the system)."""
    s.finalize()
    return s.S.dt


def set_time_step(s, dt: float) -> None:
    """Change the time step (s) of a running system; 0 < dt <= the critical estimate."""
    s.finalize()
    dtp = s.critical_time_step()
    if not (math.isfinite(dt) and 0 < dt <= dtp * (1 + DT_TOLERANCE)):
        raise ValueError(f"time step dt = {dt:.4g} s must be in (0, {dtp:.4g}] s (P-wave estimate)")
    s._dt_user = float(dt)
    s.S = s.S._replace(dt=float(dt), vmax=runaway_speed(float(s.M.rad.min()), dt))


def set_damping(s, damping: float) -> None:
    """Cundall damping alpha_d for the following steps."""
    if not 0.0 <= damping < 1.0:
        raise ValueError(f"damping alpha_d = {damping} must be in [0, 1)")
    s.damping = float(damping)
    if s._ready:
        s.S = s.S._replace(damping=s.damping)


# ---------------------------------------------------------------------- diagnostics
def kinetic_energy(s) -> float:
    """Translational + rotational kinetic energy (J) with the true masses (half-step velocities)."""
    s.finalize()
    B = s.B
    ke = 0.5 * np.sum(B.m * np.sum(B.v ** 2, axis=1))
    sph = (B.flag & 1) == 0
    ke += 0.5 * np.sum(B.I[sph, 0] * np.sum(B.w[sph] ** 2, axis=1))
    if np.any(~sph):
        wb = rotate(conj(B.q[~sph]), B.w[~sph])
        ke += 0.5 * np.sum(B.I[~sph] * wb ** 2)
    return float(ke)


def elastic_energy(s) -> float:
    """Elastic energy (J) stored in contacts: F_n^2/2K_n + |F_s|^2/2K_s (+ |M|^2/2K_r)."""
    from .kernels.diagnostics import elastic_energy as _elastic

    s.finalize()
    return float(_elastic(s.P.row_start, s.P.pj, s.P.state, s.P.fs, s.P.mr,
                          s.M.x, s.M.rad, s.M.mat, s.C.E, s.C.nu,
                          s.C.roll_on, s.C.roll_beta, s.S.period,
                          s.C.stiff_mode, s.C.kn, s.C.ks,
                          s.WR.rows, s.WR.key, s.WR.rec, s.G.feat_wall,
                          s.WS.mat, s.WS.radf))


def contacts(s):
    """Active contacts as a :class:`dem.contacts.ContactSet` (forces on the second body)."""
    from .contacts import collect

    s.finalize()
    return collect(s)


def unbalanced_force(s) -> float:
    """YADE's unbalanced-force ratio: mean |F + m g| over free bodies / mean |contact force|."""
    s.finalize()
    B = s.B
    free = (B.flag & 2) == 0
    res = np.linalg.norm(B.F[free] + B.m[free, None] * s.gravity, axis=1).mean() if free.any() else 0.0
    cs = contacts(s)
    mags = np.concatenate([np.linalg.norm(cs.force, axis=1), np.linalg.norm(cs.w_force, axis=1)])
    return float(res / mags.mean()) if len(mags) and mags.mean() > 0 else float("inf")
