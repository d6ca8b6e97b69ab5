"""Sphere-sphere contact law (paper eqs 1-4, YADE's ScGeom + FrictPhys + CundallStrack),
with optional rolling resistance (YADE CohFrictMat moment law, incremental form).

Pair (1, 2) = (i, j), i < j; the normal n points from i to j; F is the force on j.
Per pair history: state (0 = not in contact, 1 = in contact), shear force fs (3,),
previous normal n (3,) and rolling moment mr (3,) (mr has one row only when no
material uses rolling resistance).

Stiffness modes: 0 = paper/YADE radius law K_n = 2 E1R1 E2R2/(E1R1 + E2R2),
K_s = same with E*nu (one material: K_n = E_c 2R_AR_B/(R_A+R_B), K_s = nu_c K_n);
1 = constant K_n, K_s (LAMMPS ``hooke``).
"""
import math

from numba import njit, prange

from . import JIT, JIT_PAR
from .vec import cross, min_image


@njit(**JIT, inline="always")
def stiffness(mode, kn_c, ks_c, E1, nu1, R1, E2, nu2, R2):
    if mode == 1:
        return kn_c, ks_c
    a = E1 * R1
    b = E2 * R2
    kn = 2.0 * a * b / (a + b)
    a *= nu1
    b *= nu2
    ks = 2.0 * a * b / (a + b) if a > 0.0 and b > 0.0 else 0.0
    return kn, ks


@njit(**JIT, inline="always")
def rotate_history(hx, hy, hz, npx, npy, npz, nx, ny, nz, spin, reproject):
    """Rotate a stored tangential vector with the contact frame (YADE ScGeom::rotate).

    Tilt a1 = n_prev x n, then the common spin about n_prev (angle ``spin``).  With
    ``reproject`` the normal component is removed and the length restored.
    """
    n0 = hx * hx + hy * hy + hz * hz
    if n0 == 0.0:
        return 0.0, 0.0, 0.0
    ax, ay, az = cross(npx, npy, npz, nx, ny, nz)
    cx, cy, cz = cross(ax, ay, az, hx, hy, hz)
    hx += cx
    hy += cy
    hz += cz
    cx, cy, cz = cross(npx * spin, npy * spin, npz * spin, hx, hy, hz)
    hx += cx
    hy += cy
    hz += cz
    if reproject:
        dn = hx * nx + hy * ny + hz * nz
        hx -= dn * nx
        hy -= dn * ny
        hz -= dn * nz
        n1 = hx * hx + hy * hy + hz * hz
        if n1 > 0.0:
            s = math.sqrt(n0 / n1)
            hx *= s
            hy *= s
            hz *= s
    return hx, hy, hz


@njit(**JIT, inline="always")
def shear_update(sx, sy, sz, vrx, vry, vrz, nx, ny, nz, ks, dt, lim):
    """Paper eqs 2 and 4: F_s <- F_s - K_s dt v_t (v_t the tangential part of the relative
    velocity of body 2), then the Coulomb cap |F_s| <= lim (radial return)."""
    vn = vrx * nx + vry * ny + vrz * nz
    sx -= ks * dt * (vrx - vn * nx)
    sy -= ks * dt * (vry - vn * ny)
    sz -= ks * dt * (vrz - vn * nz)
    s2 = sx * sx + sy * sy + sz * sz
    if s2 > lim * lim:
        sc = lim / math.sqrt(s2)
        sx *= sc
        sy *= sc
        sz *= sc
    return sx, sy, sz


@njit(**JIT, inline="always")
def rolling_update(mx, my, mz, dtx, dty, dtz, nx, ny, nz, b1, b2, ks, R1, R2, e1, e2, fn):
    """YADE CohFrictMat moment law (incremental): M <- M - K_r dtheta_b with
    K_r = beta K_s R1 R2 (beta the harmonic mean of the materials' values) and the cap
    |M| <= min(eta1 R1, eta2 R2) F_n (no cap when negative)."""
    dn = dtx * nx + dty * ny + dtz * nz
    beta = 2.0 * b1 * b2 / (b1 + b2) if b1 > 0.0 and b2 > 0.0 else 0.0
    kr = beta * ks * R1 * R2
    mx -= kr * (dtx - dn * nx)
    my -= kr * (dty - dn * ny)
    mz -= kr * (dtz - dn * nz)
    mlim = min(e1 * R1, e2 * R2) * fn
    m2 = mx * mx + my * my + mz * mz
    if mlim >= 0.0 and m2 > mlim * mlim:
        sc = mlim / math.sqrt(m2)
        mx *= sc
        my *= sc
        mz *= sc
    return mx, my, mz


@njit(**JIT_PAR)
def pair_forces(chunk_rows, row_start, pj, state, fs, pn, mr,
                x, mv, mw, rad, mmat,
                mat_E, mat_nu, tanphi, roll_on, roll_beta, roll_eta,
                period, dt, stiff_mode, kn_c, ks_c, reproject,
                f_buf, t_buf):
    """Contact forces of all listed pairs, accumulated per chunk into f_buf/t_buf (nchunk, N, 3).

    chunk_rows (nchunk+1,) splits the rows (members i) into contiguous chunks.
    """
    nchunk = chunk_rows.shape[0] - 1
    has_roll = mr.shape[0] == fs.shape[0]
    for c in prange(nchunk):
        for i in range(chunk_rows[c], chunk_rows[c + 1]):
            p0 = row_start[i]
            p1 = row_start[i + 1]
            if p0 == p1:
                continue
            xi = x[i, 0]
            yi = x[i, 1]
            zi = x[i, 2]
            ri = rad[i]
            mi = mmat[i]
            # member velocity (V + W x lever of its body) and spin (W), set by the integrator
            wix = mw[i, 0]
            wiy = mw[i, 1]
            wiz = mw[i, 2]
            vix = mv[i, 0]
            viy = mv[i, 1]
            viz = mv[i, 2]
            fix = 0.0
            fiy = 0.0
            fiz = 0.0
            tix = 0.0
            tiy = 0.0
            tiz = 0.0
            for p in range(p0, p1):
                j = pj[p]
                dx = min_image(x[j, 0] - xi, period[0])
                dy = min_image(x[j, 1] - yi, period[1])
                dz = min_image(x[j, 2] - zi, period[2])
                rj = rad[j]
                rsum = ri + rj
                d2 = dx * dx + dy * dy + dz * dz
                if d2 >= rsum * rsum:
                    if state[p] != 0:
                        state[p] = 0
                        fs[p, 0] = 0.0
                        fs[p, 1] = 0.0
                        fs[p, 2] = 0.0
                        if has_roll:
                            mr[p, 0] = 0.0
                            mr[p, 1] = 0.0
                            mr[p, 2] = 0.0
                    continue
                dist = math.sqrt(d2)
                inv = 1.0 / dist
                nx = dx * inv
                ny = dy * inv
                nz = dz * inv
                U = rsum - dist
                mj = mmat[j]
                kn, ks = stiffness(stiff_mode, kn_c, ks_c, mat_E[mi], mat_nu[mi], ri,
                                   mat_E[mj], mat_nu[mj], rj)
                wjx = mw[j, 0]
                wjy = mw[j, 1]
                wjz = mw[j, 2]
                vjx = mv[j, 0]
                vjy = mv[j, 1]
                vjz = mv[j, 2]
                roll = has_roll and roll_on[mi, mj]
                if state[p] == 0:
                    state[p] = 1
                    sx = 0.0
                    sy = 0.0
                    sz = 0.0
                    mx_ = 0.0
                    my_ = 0.0
                    mz_ = 0.0
                else:
                    npx = pn[p, 0]
                    npy = pn[p, 1]
                    npz = pn[p, 2]
                    spin = 0.5 * dt * ((wix + wjx) * npx + (wiy + wjy) * npy + (wiz + wjz) * npz)
                    sx, sy, sz = rotate_history(fs[p, 0], fs[p, 1], fs[p, 2], npx, npy, npz,
                                                nx, ny, nz, spin, reproject)
                    if roll:
                        mx_, my_, mz_ = rotate_history(mr[p, 0], mr[p, 1], mr[p, 2], npx, npy,
                                                       npz, nx, ny, nz, spin, reproject)
                    else:
                        mx_ = 0.0
                        my_ = 0.0
                        mz_ = 0.0
                pn[p, 0] = nx
                pn[p, 1] = ny
                pn[p, 2] = nz
                # relative velocity at the contact (objective form, YADE avoidGranularRatcheting)
                alpha = rsum * inv
                cx, cy, cz = cross(ri * wix + rj * wjx, ri * wiy + rj * wjy, ri * wiz + rj * wjz,
                                   nx, ny, nz)
                vrx = alpha * (vjx - vix) - cx
                vry = alpha * (vjy - viy) - cy
                vrz = alpha * (vjz - viz) - cz
                fn = kn * U
                sx, sy, sz = shear_update(sx, sy, sz, vrx, vry, vrz, nx, ny, nz, ks, dt,
                                          tanphi[mi, mj] * fn)
                fs[p, 0] = sx
                fs[p, 1] = sy
                fs[p, 2] = sz
                Fx = fn * nx + sx
                Fy = fn * ny + sy
                Fz = fn * nz + sz
                # torques about the member centres: T_i = -(r_i - U/2) n x fs, T_j likewise
                qx, qy, qz = cross(nx, ny, nz, sx, sy, sz)
                ai = -(ri - 0.5 * U)
                aj = -(rj - 0.5 * U)
                tjx = aj * qx
                tjy = aj * qy
                tjz = aj * qz
                tix += ai * qx
                tiy += ai * qy
                tiz += ai * qz
                if roll:
                    mx_, my_, mz_ = rolling_update(mx_, my_, mz_, (wjx - wix) * dt, (wjy - wiy) * dt,
                                                   (wjz - wiz) * dt, nx, ny, nz, roll_beta[mi],
                                                   roll_beta[mj], ks, ri, rj, roll_eta[mi],
                                                   roll_eta[mj], fn)
                    mr[p, 0] = mx_
                    mr[p, 1] = my_
                    mr[p, 2] = mz_
                    tjx += mx_
                    tjy += my_
                    tjz += mz_
                    tix -= mx_
                    tiy -= my_
                    tiz -= mz_
                fix -= Fx
                fiy -= Fy
                fiz -= Fz
                f_buf[c, j, 0] += Fx
                f_buf[c, j, 1] += Fy
                f_buf[c, j, 2] += Fz
                t_buf[c, j, 0] += tjx
                t_buf[c, j, 1] += tjy
                t_buf[c, j, 2] += tjz
            f_buf[c, i, 0] += fix
            f_buf[c, i, 1] += fiy
            f_buf[c, i, 2] += fiz
            t_buf[c, i, 0] += tix
            t_buf[c, i, 1] += tiy
            t_buf[c, i, 2] += tiz
