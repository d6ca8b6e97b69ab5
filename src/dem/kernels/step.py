"""The compiled step loop: contacts -> walls -> servo -> integration -> wall motion.

``run_steps`` advances up to ``nsteps`` steps and returns (status, steps_done):
status 0 = all done, 1 = neighbour lists must be rebuilt (Verlet criterion fired;
the step was completed), 2 = a body became non-finite or exceeded vmax,
3 = wall contact slots overflowed.  Arguments are namedtuples of arrays built in
``dem.engine``; the parallel kernels themselves take plain arrays.
"""
import math

from numba import njit

from . import JIT
from .cycles import cycles
from .integrate import integrate_bodies, integrate_spheres, inverse_inertia
from .pairs import pair_forces
from .walls import wall_forces

OK, REBUILD, BAD, OVERFLOW = 0, 1, 2, 3
#: the phases of ``timers`` (cycle counts added per phase when timers is not empty)
PHASES = ("pair_forces", "wall_forces", "servo", "integrate", "checks")


@njit(**JIT)
def servo_and_move(WS, WK, dt):
    """Reduce wall loads, apply the force servos, move the walls by one step."""
    nw = WS.disp.shape[0]
    nch = WK.wf.shape[0]
    WS.n_sum[0] += 1.0
    for w in range(nw):
        for d in range(3):
            sf = 0.0
            st = 0.0
            for c in range(nch):
                sf += WK.wf[c, w, d]
                st += WK.wt[c, w, d]
                WK.wf[c, w, d] = 0.0
                WK.wt[c, w, d] = 0.0
            WS.force[w, d] = sf
            WS.torque[w, d] = st
            WS.force_sum[w, d] += sf
        kw = 0.0
        nc = 0.0
        for c in range(nch):
            kw += WK.wk[c, w]
            nc += WK.wn[c, w]
            WK.wk[c, w] = 0.0
            WK.wn[c, w] = 0.0
        WS.kn_sum[w] = kw
        WS.ncontact[w] = nc
        dx = WS.servo_dir[w, 0]
        dy = WS.servo_dir[w, 1]
        dz = WS.servo_dir[w, 2]
        vx = WS.vel_presc[w, 0]
        vy = WS.vel_presc[w, 1]
        vz = WS.vel_presc[w, 2]
        if dx != 0.0 or dy != 0.0 or dz != 0.0:
            push = WS.force[w, 0] * dx + WS.force[w, 1] * dy + WS.force[w, 2] * dz
            vmax = WS.servo_vmax[w]
            if kw > 0.0:
                v = WS.servo_gain[w] * (push - WS.servo_target[w]) / (kw * dt)
            else:
                v = -vmax
            v = min(max(v, -vmax), vmax)
            vp = vx * dx + vy * dy + vz * dz
            vx += (v - vp) * dx
            vy += (v - vp) * dy
            vz += (v - vp) * dz
        WS.vel[w, 0] = vx
        WS.vel[w, 1] = vy
        WS.vel[w, 2] = vz
        WS.disp[w, 0] += dt * vx
        WS.disp[w, 1] += dt * vy
        WS.disp[w, 2] += dt * vz


@njit(**JIT)
def run_steps(nsteps, B, M, P, G, WS, WR, WK, C, S, BUF, clock, timers):
    """Advance up to nsteps steps; returns (status, steps_done).  clock = [time, step];
    ``timers`` (len(PHASES) float64, or empty: off): cycles spent per phase are added."""
    skin = S.skin
    dt = S.dt
    timed = timers.shape[0] > 0
    inverse_inertia(B.m, B.I, S.mass_scale, BUF.inv_m, BUF.inv_I)
    c0 = cycles() if timed else 0
    for n in range(nsteps):
        pair_forces(P.chunk_rows, P.row_start, P.pj, P.state, P.fs, P.n, P.mr,
                    M.x, M.v, M.w, M.rad, M.mat,
                    C.E, C.nu, C.tanphi, C.roll_on, C.roll_beta, C.roll_eta,
                    S.period, dt, C.stiff_mode, C.kn, C.ks, C.reproject,
                    BUF.f, BUF.t, BUF.scratch, BUF.slots)
        if timed:
            c1 = cycles()
            timers[0] += c1 - c0
            c0 = c1
        if WR.rows.shape[0] > 0:
            wall_forces(WR.chunk_r, WR.rows, WR.start, WR.feat,
                        M.x, M.x0, M.v, M.w, M.rad, M.mat,
                        G.pl_p0, G.pl_n, G.pl_wall, G.tr_v, G.tr_n, G.tr_wall, G.tr_base,
                        G.tb_edges, G.tb_verts, G.edge_t, G.vd_start, G.vd_dir, G.tb_patch,
                        WS.disp, WS.disp0, WS.vel, WS.mat, WS.radf, WS.origin, G.feat_wall,
                        WR.key, WR.rec,
                        C.E, C.nu, C.tanphi, C.roll_on, C.roll_beta, C.roll_eta,
                        S.period, dt, C.stiff_mode, C.kn, C.ks, C.reproject, C.has_roll,
                        C.double_edge,
                        WK.sc_key, WK.sc_int, WK.sc_geo, WK.sc_slot,
                        BUF.f, BUF.t, WK.wf, WK.wt, WK.wk, WK.wn, WK.overflow)
        if timed:
            c1 = cycles()
            timers[1] += c1 - c0
            c0 = c1
        servo_and_move(WS, WK, dt)
        if timed:
            c1 = cycles()
            timers[2] += c1 - c0
            c0 = c1
        # B.F/B.T (the bodies' loads) are read after the loop only: stored in its last step
        # (a REBUILD or BAD exit earlier leaves them to the next call's last step)
        last = n == nsteps - 1
        if S.alias:
            integrate_spheres(B.x, B.v, B.q, B.w, B.m, BUF.inv_m, BUF.inv_I, B.flag, B.theta, B.u,
                              B.F, B.T, M.x0, BUF.f, BUF.t, BUF.c_lo, BUF.c_hi, S.gravity, dt,
                              S.damping, S.period,
                              BUF.disp2, BUF.bad, S.vmax, S.sphere_q, last)
        else:
            integrate_bodies(B.x, B.v, B.q, B.w, B.L, B.m, B.I, BUF.inv_m, BUF.inv_I, B.flag,
                             B.first, B.theta, B.u, B.F, B.T, M.x, M.lever, M.pb, M.x0, M.v, M.w,
                             BUF.f, BUF.t, BUF.c_lo, BUF.c_hi, S.gravity, dt, S.damping,
                             S.mass_scale, S.period,
                             BUF.disp2, BUF.bad, S.vmax, S.sphere_q, BUF.scratch, BUF.slots, last)
        if timed:
            c1 = cycles()
            timers[3] += c1 - c0
            c0 = c1
        clock[0] += dt
        clock[1] += 1.0
        bad = 0
        for b in range(BUF.bad.shape[0]):
            bad += BUF.bad[b]
        if bad > 0:
            return BAD, n + 1
        ov = 0
        for c in range(WK.overflow.shape[0]):
            ov += WK.overflow[c]
        if ov > 0:
            return OVERFLOW, n + 1
        dmax = 0.0
        for b in range(BUF.disp2.shape[0]):
            if BUF.disp2[b] > dmax:
                dmax = BUF.disp2[b]
        dmax = math.sqrt(dmax)
        wmax = 0.0
        for w in range(WS.disp.shape[0]):
            ddx = WS.disp[w, 0] - WS.disp0[w, 0]
            ddy = WS.disp[w, 1] - WS.disp0[w, 1]
            ddz = WS.disp[w, 2] - WS.disp0[w, 2]
            wmax = max(wmax, math.sqrt(ddx * ddx + ddy * ddy + ddz * ddz))
        if timed:
            c1 = cycles()
            timers[4] += c1 - c0
            c0 = c1
        if 2.0 * dmax > skin or dmax + wmax > skin:
            return REBUILD, n + 1
    return OK, nsteps
