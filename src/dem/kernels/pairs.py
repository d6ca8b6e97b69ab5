"""Sphere-sphere contact law (paper eqs 1-4, YADE's ScGeom + FrictPhys + CundallStrack),
with optional rolling resistance (YADE CohFrictMat moment law, incremental form).

Pair (1, 2) = (i, j), i < j; the normal n points from i to j; F is the force on j.
Per pair history: state (0 = not in contact, 1 = in contact), shear force fs (3,),
previous normal n (3,) and rolling moment mr (3,) (mr has one row only when no
material uses rolling resistance).

Stiffness modes: 0 = paper/YADE radius law K_n = 2 E1R1 E2R2/(E1R1 + E2R2),
K_s = same with E*nu (one material: K_n = E_c 2R_AR_B/(R_A+R_B), K_s = nu_c K_n);
1 = constant K_n, K_s (LAMMPS ``hooke``).

The kernel works in batches of ``BATCH`` contacts (docs/engine.md, "The batched pair
kernel"): a scalar pass over the listed pairs tests the distances and gathers the contacts'
inputs into a flat scratch block; :func:`_law` evaluates the contact law over the batch in a
loop the compiler vectorizes (no gathers, no data-dependent branches left after
if-conversion); a scalar pass scatters the forces in the listed order.  The arithmetic of each
contact and the order of every sum are those of a pair-by-pair loop, so results are the same
bits.
"""
import math

import numpy as np
from numba import njit, prange

from . import JIT, JIT_PAR
from .vec import add_load, cross, inv_period, min_image_near, nonneg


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


#: contacts per batch; 64 keeps the batch's fields (SCRATCH doubles) in a 48 KiB L1 cache
BATCH = 64
# inputs of a contact (field f of batch slot k lives at f * STRIDE + k)
(_DX, _DY, _DZ, _RI, _RJ, _DVX, _DVY, _DVZ, _EX, _EY, _EZ, _WSX, _WSY, _WSZ, _SX, _SY, _SZ,
 _NPX, _NPY, _NPZ, _E1, _NU1, _E2, _NU2, _TPH, _ROLL, _MX, _MY, _MZ, _DWX, _DWY, _DWZ,
 _B1, _B2, _H1, _H2,
 # outputs
 _ONX, _ONY, _ONZ, _OSX, _OSY, _OSZ, _OFX, _OFY, _OFZ, _OQX, _OQY, _OQZ, _OTX, _OTY, _OTZ,
 _OMX, _OMY, _OMZ, _OKS, _OFN, _OSP, _NFIELD) = range(58)
#: doubles between consecutive fields of the block (see _f): BATCH + 8, not BATCH, so that
#: the fields of one slot are not 512 bytes apart; with that power-of-two stride every eighth
#: field shares the low 12 address bits (4K aliasing of loads against earlier stores) and
#: the pair kernel took 2-4 % longer (10k reference packing, docs/engine.md)
STRIDE = BATCH + 8
#: doubles of scratch per chunk (one batch block, 33 KiB)
SCRATCH = _NFIELD * STRIDE


@njit(**JIT, inline="always")
def _f(field, k):
    return field * STRIDE + k


@njit(**JIT)
def _law(nb, b, dt, stiff_mode, kn_c, ks_c, reproject):
    """The contact law over batch slots 0..nb-1 of block ``b`` (paper eqs 1-4): reads the
    gathered inputs, writes the outputs.  One expression per quantity, as in a pair-by-pair
    loop, so that every result has the same bits."""
    for k in range(nb):
        dx = b[_f(_DX, k)]
        dy = b[_f(_DY, k)]
        dz = b[_f(_DZ, k)]
        ri = b[_f(_RI, k)]
        rj = b[_f(_RJ, k)]
        rsum = ri + rj
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        inv = 1.0 / dist
        nx = dx * inv
        ny = dy * inv
        nz = dz * inv
        U = rsum - dist
        kn, ks = stiffness(stiff_mode, kn_c, ks_c, b[_f(_E1, k)], b[_f(_NU1, k)], ri,
                           b[_f(_E2, k)], b[_f(_NU2, k)], rj)
        npx = b[_f(_NPX, k)]
        npy = b[_f(_NPY, k)]
        npz = b[_f(_NPZ, k)]
        spin = 0.5 * dt * (b[_f(_WSX, k)] * npx + b[_f(_WSY, k)] * npy + b[_f(_WSZ, k)] * npz)
        # a new contact was gathered with a zero history, which rotate_history keeps zero
        sx, sy, sz = rotate_history(b[_f(_SX, k)], b[_f(_SY, k)], b[_f(_SZ, k)], npx, npy, npz,
                                    nx, ny, nz, spin, reproject)
        b[_f(_ONX, k)] = nx
        b[_f(_ONY, k)] = ny
        b[_f(_ONZ, k)] = nz
        # relative velocity at the contact (objective form, YADE avoidGranularRatcheting)
        alpha = rsum * inv
        cx, cy, cz = cross(b[_f(_EX, k)], b[_f(_EY, k)], b[_f(_EZ, k)], nx, ny, nz)
        vrx = alpha * b[_f(_DVX, k)] - cx
        vry = alpha * b[_f(_DVY, k)] - cy
        vrz = alpha * b[_f(_DVZ, k)] - cz
        fn = kn * U
        sx, sy, sz = shear_update(sx, sy, sz, vrx, vry, vrz, nx, ny, nz, ks, dt,
                                  b[_f(_TPH, k)] * fn)
        b[_f(_OSX, k)] = sx
        b[_f(_OSY, k)] = sy
        b[_f(_OSZ, k)] = sz
        b[_f(_OFX, k)] = fn * nx + sx
        b[_f(_OFY, k)] = fn * ny + sy
        b[_f(_OFZ, k)] = fn * nz + sz
        # torques about the member centres: T_i = -(r_i - U/2) n x fs, T_j likewise
        qx, qy, qz = cross(nx, ny, nz, sx, sy, sz)
        ai = -(ri - 0.5 * U)
        aj = -(rj - 0.5 * U)
        b[_f(_OQX, k)] = ai * qx
        b[_f(_OQY, k)] = ai * qy
        b[_f(_OQZ, k)] = ai * qz
        tjx = aj * qx
        tjy = aj * qy
        tjz = aj * qz
        b[_f(_OTX, k)] = tjx
        b[_f(_OTY, k)] = tjy
        b[_f(_OTZ, k)] = tjz
        # for _roll_law
        b[_f(_OKS, k)] = ks
        b[_f(_OFN, k)] = fn
        b[_f(_OSP, k)] = spin


@njit(**JIT)
def _roll_law(nb, b, dt, reproject):
    """The rolling moments of batch slots 0..nb-1 (after :func:`_law`, whose normal, K_s,
    F_n and spin it reads); adds the moment to the torque on j where the pair rolls."""
    for k in range(nb):
        nx = b[_f(_ONX, k)]
        ny = b[_f(_ONY, k)]
        nz = b[_f(_ONZ, k)]
        mx_, my_, mz_ = rotate_history(b[_f(_MX, k)], b[_f(_MY, k)], b[_f(_MZ, k)],
                                       b[_f(_NPX, k)], b[_f(_NPY, k)], b[_f(_NPZ, k)],
                                       nx, ny, nz, b[_f(_OSP, k)], reproject)
        mx_, my_, mz_ = rolling_update(mx_, my_, mz_, b[_f(_DWX, k)] * dt,
                                       b[_f(_DWY, k)] * dt, b[_f(_DWZ, k)] * dt, nx, ny, nz,
                                       b[_f(_B1, k)], b[_f(_B2, k)], b[_f(_OKS, k)],
                                       b[_f(_RI, k)], b[_f(_RJ, k)], b[_f(_H1, k)],
                                       b[_f(_H2, k)], b[_f(_OFN, k)])
        b[_f(_OMX, k)] = mx_
        b[_f(_OMY, k)] = my_
        b[_f(_OMZ, k)] = mz_
        if b[_f(_ROLL, k)] != 0.0:
            b[_f(_OTX, k)] += mx_
            b[_f(_OTY, k)] += my_
            b[_f(_OTZ, k)] += mz_


@njit(**JIT, inline="always")
def _scatter(nb, b, slot, c, state, fs, pn, mr, has_roll, f_buf, t_buf,
             cur, fix, fiy, fiz, tix, tiy, tiz):
    """Store the batch's histories and add its forces in the listed order.  The load on the
    row's member i is summed over its contacts and added when the next row starts (carried
    in cur, fi*, ti* across batches); returns the carried values."""
    for k in range(nb):
        p = nonneg(slot[0, k])
        i = slot[1, k]
        j = nonneg(slot[2, k])
        if i != cur:
            if cur >= 0:
                add_load(f_buf, t_buf, c, cur, fix, fiy, fiz, tix, tiy, tiz)
            cur = i
            fix = 0.0
            fiy = 0.0
            fiz = 0.0
            tix = 0.0
            tiy = 0.0
            tiz = 0.0
        state[p] = 1
        pn[p, 0] = b[_f(_ONX, k)]
        pn[p, 1] = b[_f(_ONY, k)]
        pn[p, 2] = b[_f(_ONZ, k)]
        fs[p, 0] = b[_f(_OSX, k)]
        fs[p, 1] = b[_f(_OSY, k)]
        fs[p, 2] = b[_f(_OSZ, k)]
        tix += b[_f(_OQX, k)]
        tiy += b[_f(_OQY, k)]
        tiz += b[_f(_OQZ, k)]
        if has_roll and b[_f(_ROLL, k)] != 0.0:
            mx_ = b[_f(_OMX, k)]
            my_ = b[_f(_OMY, k)]
            mz_ = b[_f(_OMZ, k)]
            mr[p, 0] = mx_
            mr[p, 1] = my_
            mr[p, 2] = mz_
            tix -= mx_
            tiy -= my_
            tiz -= mz_
        Fx = b[_f(_OFX, k)]
        Fy = b[_f(_OFY, k)]
        Fz = b[_f(_OFZ, k)]
        fix -= Fx
        fiy -= Fy
        fiz -= Fz
        add_load(f_buf, t_buf, c, j, Fx, Fy, Fz,
                 b[_f(_OTX, k)], b[_f(_OTY, k)], b[_f(_OTZ, k)])
    return cur, fix, fiy, fiz, tix, tiy, tiz


@njit(**JIT, inline="always")
def _run_batch(nb, b, slot, c, dt, stiff_mode, kn_c, ks_c, reproject, state, fs, pn, mr,
               has_roll, f_buf, t_buf, cur, fix, fiy, fiz, tix, tiy, tiz):
    """Evaluate the batch's contact law (and rolling moments) and scatter it; returns the
    carried row load of :func:`_scatter`."""
    _law(nb, b, dt, stiff_mode, kn_c, ks_c, reproject)
    if has_roll:
        _roll_law(nb, b, dt, reproject)
    return _scatter(nb, b, slot, c, state, fs, pn, mr, has_roll, f_buf, t_buf,
                    cur, fix, fiy, fiz, tix, tiy, tiz)


@njit(**JIT_PAR)
def pair_forces(chunk_rows, row_start, pj, state, fs, pn, mr,
                x, mv, mw, rad, mmat,
                mat_E, mat_nu, tanphi, roll_on, roll_beta, roll_eta,
                period, dt, stiff_mode, kn_c, ks_c, reproject,
                f_buf, t_buf, scratch, slots):
    """Contact forces of all listed pairs, accumulated per chunk into f_buf/t_buf (nchunk, N, 3).

    chunk_rows (nchunk+1,) splits the rows (members i) into contiguous chunks; chunk c works
    in scratch[c] (SCRATCH doubles) and slots[c] (3, BATCH) (pair, i, j of each batch slot).
    """
    nchunk = chunk_rows.shape[0] - 1
    has_roll = mr.shape[0] == fs.shape[0]
    Lx = period[0]
    Ly = period[1]
    Lz = period[2]
    ilx = inv_period(Lx)
    ily = inv_period(Ly)
    ilz = inv_period(Lz)
    for c in prange(nchunk):
        b = scratch[c]
        slot = slots[c]
        # np.int64(0), not 0: a literal 0 reaching the call after the loop made numba
        # compile _law and _roll_law a second time, for Literal[int](0) (docs/engine.md)
        nb = np.int64(0)
        cur = -1
        fix = 0.0
        fiy = 0.0
        fiz = 0.0
        tix = 0.0
        tiy = 0.0
        tiz = 0.0
        for i in range(chunk_rows[c], chunk_rows[c + 1]):
            p0 = row_start[i]
            p1 = row_start[i + 1]
            if p0 == p1:
                continue
            xi = x[i, 0]
            yi = x[i, 1]
            zi = x[i, 2]
            ri = rad[i]
            mi = nonneg(mmat[i])
            # member velocity (V + W x lever of its body) and spin (W), set by the integrator
            wix = mw[i, 0]
            wiy = mw[i, 1]
            wiz = mw[i, 2]
            vix = mv[i, 0]
            viy = mv[i, 1]
            viz = mv[i, 2]
            for p_ in range(p0, p1):
                p = nonneg(p_)
                j = nonneg(pj[p])
                dx = min_image_near(x[j, 0] - xi, Lx, ilx)   # member positions are wrapped
                dy = min_image_near(x[j, 1] - yi, Ly, ily)
                dz = min_image_near(x[j, 2] - zi, Lz, ilz)
                rj = rad[j]
                rsum = ri + rj
                if dx * dx + dy * dy + dz * dz >= rsum * rsum:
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
                mj = nonneg(mmat[j])
                old = state[p] != 0
                b[_f(_DX, nb)] = dx
                b[_f(_DY, nb)] = dy
                b[_f(_DZ, nb)] = dz
                b[_f(_RI, nb)] = ri
                b[_f(_RJ, nb)] = rj
                b[_f(_DVX, nb)] = mv[j, 0] - vix
                b[_f(_DVY, nb)] = mv[j, 1] - viy
                b[_f(_DVZ, nb)] = mv[j, 2] - viz
                wjx = mw[j, 0]
                wjy = mw[j, 1]
                wjz = mw[j, 2]
                b[_f(_EX, nb)] = ri * wix + rj * wjx
                b[_f(_EY, nb)] = ri * wiy + rj * wjy
                b[_f(_EZ, nb)] = ri * wiz + rj * wjz
                b[_f(_WSX, nb)] = wix + wjx
                b[_f(_WSY, nb)] = wiy + wjy
                b[_f(_WSZ, nb)] = wiz + wjz
                b[_f(_SX, nb)] = fs[p, 0] if old else 0.0
                b[_f(_SY, nb)] = fs[p, 1] if old else 0.0
                b[_f(_SZ, nb)] = fs[p, 2] if old else 0.0
                b[_f(_NPX, nb)] = pn[p, 0]
                b[_f(_NPY, nb)] = pn[p, 1]
                b[_f(_NPZ, nb)] = pn[p, 2]
                if stiff_mode != 1:
                    b[_f(_E1, nb)] = mat_E[mi]
                    b[_f(_NU1, nb)] = mat_nu[mi]
                    b[_f(_E2, nb)] = mat_E[mj]
                    b[_f(_NU2, nb)] = mat_nu[mj]
                b[_f(_TPH, nb)] = tanphi[mi, mj]
                if has_roll:
                    roll = roll_on[mi, mj]
                    b[_f(_ROLL, nb)] = 1.0 if roll else 0.0
                    b[_f(_MX, nb)] = mr[p, 0] if old and roll else 0.0
                    b[_f(_MY, nb)] = mr[p, 1] if old and roll else 0.0
                    b[_f(_MZ, nb)] = mr[p, 2] if old and roll else 0.0
                    b[_f(_DWX, nb)] = wjx - wix
                    b[_f(_DWY, nb)] = wjy - wiy
                    b[_f(_DWZ, nb)] = wjz - wiz
                    b[_f(_B1, nb)] = roll_beta[mi]
                    b[_f(_B2, nb)] = roll_beta[mj]
                    b[_f(_H1, nb)] = roll_eta[mi]
                    b[_f(_H2, nb)] = roll_eta[mj]
                slot[0, nb] = p
                slot[1, nb] = i
                slot[2, nb] = j
                nb += 1
                if nb == BATCH:
                    cur, fix, fiy, fiz, tix, tiy, tiz = _run_batch(
                        nb, b, slot, c, dt, stiff_mode, kn_c, ks_c, reproject, state, fs, pn,
                        mr, has_roll, f_buf, t_buf, cur, fix, fiy, fiz, tix, tiy, tiz)
                    nb = np.int64(0)
        if nb > 0:
            cur, fix, fiy, fiz, tix, tiy, tiz = _run_batch(
                nb, b, slot, c, dt, stiff_mode, kn_c, ks_c, reproject, state, fs, pn,
                mr, has_roll, f_buf, t_buf, cur, fix, fiy, fiz, tix, tiy, tiz)
        if cur >= 0:
            add_load(f_buf, t_buf, c, cur, fix, fiy, fiz, tix, tiy, tiz)
