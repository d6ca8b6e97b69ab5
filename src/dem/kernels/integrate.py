"""Leapfrog integration of rigid bodies (YADE NewtonIntegrator) with Cundall damping (eq 5).

Positions and orientations live at integer steps, velocities at half steps.  The
forces of step n (from x^n and v^{n-1/2}) give v^{n+1/2} and x^{n+1}.

Translation: a = (F/m + g)/s (s = density-scaling factor: inertia x s, weight kept),
damped per component a_i <- a_i (1 - alpha sgn(a_i (v_i + dt a_i / 2))).
Rotation, spherical bodies: dw = T/(I s), damped likewise with w; q <- dq(w dt) q.
Rotation, aspherical bodies (clumps): global angular momentum L at half steps,
torque damped per global component with sgn(T_i W_i); the half-step orientation
q^{n+1/2} is used for the second velocity evaluation (Fincham/Omelyan form of
YADE's exactAsphericalRot scheme).

Body flags: bit 0 = aspherical, bit 1 = kinematic (velocity and spin prescribed: the body
moves and turns with them whatever the forces; its load is still recorded).

``integrate_spheres`` is the scheme for a system of spheres only (member k = body k, the
member arrays are the body arrays, no levers): the same arithmetic as ``integrate_bodies``
there, without the member loop and the zero levers (13 % of the integration's time on the
10k reference case, docs/engine.md).
"""
import math

from numba import njit, prange

from . import JIT, JIT_PAR
from .vec import (cross, min_image, nonneg, quat_mul, quat_normalize, quat_rotate,
                  quat_rotate_inv, wrap)


@njit(**JIT, inline="always")
def _damp_factor(x, alpha):
    """1 - alpha sgn(x), picked from its three values (1 - alpha, 1, 1 + alpha: the same
    doubles as the product form) by two selects, not branches: the sign flips at random in a
    moving packing (docs/engine.md, "Branch-free damping signs")."""
    f = 1.0 + alpha if x < 0.0 else 1.0
    return 1.0 - alpha if x > 0.0 else f


@njit(**JIT, inline="always")
def _damp(a, v, dt, alpha):
    """Cundall damping of one component (eq 5): a (1 - alpha sgn(a (v + a dt/2)))."""
    return a * _damp_factor(a * (v + 0.5 * dt * a), alpha)


@njit(**JIT, inline="always")
def _take_load(f_buf, t_buf, k, c_lo, c_hi):
    """Member k's force and torque summed over the chunk buffers c_lo[k] .. c_hi[k] (the only
    ones that can hold a load of k, :func:`load_chunks`), which are zeroed.  The buffers
    outside that range hold +0.0, so the sums are those over every chunk, bit for bit."""
    fx = 0.0
    fy = 0.0
    fz = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for c_ in range(c_lo[k], c_hi[k] + 1):
        c = nonneg(c_)
        fx += f_buf[c, k, 0]
        fy += f_buf[c, k, 1]
        fz += f_buf[c, k, 2]
        tx += t_buf[c, k, 0]
        ty += t_buf[c, k, 1]
        tz += t_buf[c, k, 2]
        f_buf[c, k, 0] = 0.0
        f_buf[c, k, 1] = 0.0
        f_buf[c, k, 2] = 0.0
        t_buf[c, k, 0] = 0.0
        t_buf[c, k, 1] = 0.0
        t_buf[c, k, 2] = 0.0
    return fx, fy, fz, tx, ty, tz


@njit(**JIT)
def load_chunks(chunk_rows, row_start, pj, chunk_r, wrows, c_lo, c_hi):
    """The chunks whose force buffers can receive a load of each member, as the range
    c_lo[k] .. c_hi[k] (empty: c_lo = 0, c_hi = -1): the pair chunk of k's own row and of
    every row listing k, and the wall chunk of k's wall row.  Set at every list build.

    With one buffer per thread, summing all of them for every member made the reduction
    cost T buffer rows per member on T threads, so the integration did not speed up with
    threads (100k packing: 1.35 ms on 1 thread, 1.54 ms on 2; docs/engine.md).  A member's
    range is nearly always its own chunk (one near a chunk boundary or a periodic seam)."""
    n = c_lo.shape[0]
    big = chunk_rows.shape[0] + chunk_r.shape[0]
    for k in range(n):
        c_lo[k] = big
        c_hi[k] = -1
    for c in range(chunk_rows.shape[0] - 1):
        for i in range(chunk_rows[c], chunk_rows[c + 1]):
            if row_start[i] == row_start[i + 1]:
                continue
            c_lo[i] = min(c_lo[i], c)
            c_hi[i] = max(c_hi[i], c)
            for p in range(row_start[i], row_start[i + 1]):
                j = pj[p]
                c_lo[j] = min(c_lo[j], c)
                c_hi[j] = max(c_hi[j], c)
    for c in range(chunk_r.shape[0] - 1):
        for r in range(chunk_r[c], chunk_r[c + 1]):
            k = wrows[r]
            c_lo[k] = min(c_lo[k], c)
            c_hi[k] = max(c_hi[k], c)
    for k in range(n):
        if c_hi[k] < 0:
            c_lo[k] = 0


@njit(**JIT, inline="always")
def _translate(bx, bv, bu, bbad, b, Fx, Fy, Fz, m, inv_m, kinematic, gravity, dt, damping,
               period, vmax):
    """Body b's damped leapfrog translation (a kinematic body keeps its velocity); updates x
    (wrapped), v, the unwrapped displacement u and the runaway flag; returns v^{n+1/2}.
    ``inv_m`` = 1/(m s) (:func:`inverse_inertia`)."""
    inv = 0.0 if kinematic else inv_m
    if kinematic:  # prescribed motion: velocities are kept
        ax = 0.0
        ay = 0.0
        az = 0.0
    else:
        ax = (Fx + m * gravity[0]) * inv
        ay = (Fy + m * gravity[1]) * inv
        az = (Fz + m * gravity[2]) * inv
    if damping > 0.0 and not kinematic:
        ax = _damp(ax, bv[b, 0], dt, damping)
        ay = _damp(ay, bv[b, 1], dt, damping)
        az = _damp(az, bv[b, 2], dt, damping)
    vx = bv[b, 0] + dt * ax
    vy = bv[b, 1] + dt * ay
    vz = bv[b, 2] + dt * az
    bv[b, 0] = vx
    bv[b, 1] = vy
    bv[b, 2] = vz
    bu[b, 0] += dt * vx  # unwrapped displacement (periodic directions)
    bu[b, 1] += dt * vy
    bu[b, 2] += dt * vz
    bx[b, 0] = wrap(bx[b, 0] + dt * vx, period[0])
    bx[b, 1] = wrap(bx[b, 1] + dt * vy, period[1])
    bx[b, 2] = wrap(bx[b, 2] + dt * vz, period[2])
    if not (vx * vx + vy * vy + vz * vz <= vmax * vmax):  # also catches NaN
        bbad[b] = 1
    return vx, vy, vz


@njit(**JIT, inline="always")
def _spin_sphere(qw, qx, qy, qz, wx, wy, wz, dt):
    """q <- dq(w dt) q: rotation by |w| dt about w, dq = (cos(a/2), sin(a/2) w/|w|)."""
    w2 = wx * wx + wy * wy + wz * wz
    if w2 > 0.0:
        a2 = w2 * dt * dt
        if a2 < 1e-6:  # Taylor series, exact to round-off for a < 1e-3
            c = 1.0 - a2 / 8.0 + a2 * a2 / 384.0
            s = 0.5 * dt * (1.0 - a2 / 24.0 + a2 * a2 / 1920.0)
        else:
            wn = math.sqrt(w2)
            c = math.cos(0.5 * wn * dt)
            s = math.sin(0.5 * wn * dt) / wn
        qw, qx, qy, qz = quat_mul(c, wx * s, wy * s, wz * s, qw, qx, qy, qz)
        n2 = qw * qw + qx * qx + qy * qy + qz * qz
        if abs(n2 - 1.0) > 1e-13:  # dq is unit to round-off: renormalize rarely
            qw, qx, qy, qz = quat_normalize(qw, qx, qy, qz)
    return qw, qx, qy, qz


@njit(**JIT, inline="always")
def _spin_update(bw, inv_I, b, Tx, Ty, Tz, kinematic, dt, damping):
    """A spherical body's damped spin update dw = T/(I s); returns w^{n+1/2} (a kinematic
    body keeps its spin)."""
    iI = 0.0 if kinematic else inv_I
    aax = Tx * iI
    aay = Ty * iI
    aaz = Tz * iI
    if damping > 0.0 and not kinematic:
        aax = _damp(aax, bw[b, 0], dt, damping)
        aay = _damp(aay, bw[b, 1], dt, damping)
        aaz = _damp(aaz, bw[b, 2], dt, damping)
    return bw[b, 0] + dt * aax, bw[b, 1] + dt * aay, bw[b, 2] + dt * aaz


@njit(**JIT, inline="always")
def _rotate_sphere(bw, bq, inv_I, b, Tx, Ty, Tz, kinematic, dt, damping, sphere_q):
    """:func:`_spin_update` and, with ``sphere_q``, the orientation; returns (w^{n+1/2},
    q^{n+1}) (without ``sphere_q`` q is returned unchanged)."""
    wx, wy, wz = _spin_update(bw, inv_I, b, Tx, Ty, Tz, kinematic, dt, damping)
    qw = bq[b, 0]
    qx = bq[b, 1]
    qy = bq[b, 2]
    qz = bq[b, 3]
    if sphere_q:
        qw, qx, qy, qz = _spin_sphere(qw, qx, qy, qz, wx, wy, wz, dt)
    return wx, wy, wz, qw, qx, qy, qz


@njit(**JIT, inline="always")
def _store_spin(bw, btheta, b, wx, wy, wz, dt):
    bw[b, 0] = wx
    bw[b, 1] = wy
    bw[b, 2] = wz
    btheta[b, 0] += dt * wx
    btheta[b, 1] += dt * wy
    btheta[b, 2] += dt * wz


@njit(**JIT, inline="always")
def _store_load(bF, bT, b, Fx, Fy, Fz, Tx, Ty, Tz):
    """Record body b's total force [N] and torque [N m] of this step in bF, bT."""
    bF[b, 0] = Fx
    bF[b, 1] = Fy
    bF[b, 2] = Fz
    bT[b, 0] = Tx
    bT[b, 1] = Ty
    bT[b, 2] = Tz


@njit(**JIT, inline="always")
def _store_rotation(bw, bq, btheta, b, wx, wy, wz, qw, qx, qy, qz, dt):
    _store_spin(bw, btheta, b, wx, wy, wz, dt)
    bq[b, 0] = qw
    bq[b, 1] = qx
    bq[b, 2] = qy
    bq[b, 3] = qz


@njit(**JIT_PAR)
def inverse_inertia(bm, bI, mass_scale, inv_m, inv_I):
    """inv_m = 1/(m s), inv_I = 1/(I_1 s) per body (s = mass_scale; I_1 is a sphere's moment
    of inertia), so that the integration multiplies instead of dividing: the same values
    as dividing in place, so the same bits.  Set once per call of the step loop."""
    for b in prange(bm.shape[0]):
        inv_m[b] = 1.0 / (bm[b] * mass_scale)
        inv_I[b] = 1.0 / (bI[b, 0] * mass_scale)


@njit(**JIT_PAR)
def integrate_spheres(bx, bv, bq, bw, bm, inv_m, inv_I, bflag, btheta, bu, bF, bT, mx0,
                      f_buf, t_buf, c_lo, c_hi, gravity, dt, damping, period, bdisp2, bbad, vmax,
                      sphere_q, store_loads):
    """:func:`integrate_bodies` for spheres only (the member arrays are the body arrays):
    sum the chunk loads (and zero the buffers), integrate, write bF/bT (only if
    ``store_loads``), bdisp2 and bbad."""
    for b in prange(bx.shape[0]):
        Fx, Fy, Fz, Tx, Ty, Tz = _take_load(f_buf, t_buf, b, c_lo, c_hi)
        if store_loads:
            _store_load(bF, bT, b, Fx, Fy, Fz, Tx, Ty, Tz)
        kinematic = (bflag[b] & 2) != 0
        _translate(bx, bv, bu, bbad, b, Fx, Fy, Fz, bm[b], inv_m[b], kinematic, gravity, dt,
                   damping, period, vmax)
        if sphere_q:
            wx, wy, wz, qw, qx, qy, qz = _rotate_sphere(bw, bq, inv_I[b], b, Tx, Ty, Tz,
                                                        kinematic, dt, damping, sphere_q)
            _store_rotation(bw, bq, btheta, b, wx, wy, wz, qw, qx, qy, qz, dt)
        else:  # q is neither read nor written: 64 bytes less per sphere and step
            wx, wy, wz = _spin_update(bw, inv_I[b], b, Tx, Ty, Tz, kinematic, dt, damping)
            _store_spin(bw, btheta, b, wx, wy, wz, dt)
        ddx = min_image(bx[b, 0] - mx0[b, 0], period[0])
        ddy = min_image(bx[b, 1] - mx0[b, 1], period[1])
        ddz = min_image(bx[b, 2] - mx0[b, 2], period[2])
        bdisp2[b] = ddx * ddx + ddy * ddy + ddz * ddz


#: aspherical bodies per batch of :func:`_clump_rotation` (integrate_bodies)
BODY_BATCH = 64
#: doubles between consecutive fields of the batch block (BODY_BATCH + 8: not a power of two,
#: as for the pair kernel's block, docs/engine.md "The batched pair kernel")
_BSTRIDE = BODY_BATCH + 8
# fields of a batch slot: q^n, L^{n-1/2}, the damped torque, the principal moments in;
# q^{n+1}, L^{n+1/2} over their inputs and w^{n+1/2} out
_QW, _QX, _QY, _QZ, _LX, _LY, _LZ, _TX, _TY, _TZ, _I1, _I2, _I3, _WX, _WY, _WZ, _BFIELDS = range(17)
#: doubles of the batch block (it lives in the pair kernel's per-chunk scratch, free while the
#: integration runs)
BODY_SCRATCH = _BFIELDS * _BSTRIDE


@njit(**JIT, inline="always")
def _g(field, k):
    return field * _BSTRIDE + k


@njit(**JIT)
def _clump_rotation(nb, s, dt, isc):
    """The aspherical rotation of batch slots 0..nb-1 (YADE's exactAsphericalRot in the
    Fincham/Omelyan form of the module docstring): from q^n, L^{n-1/2} and the damped torque,
    L^{n+1/2}, q^{n+1} and w^{n+1/2} (global).  ``isc`` = 1/mass_scale.  A loop over
    constant field offsets of one block, which LLVM vectorizes (the divisions and square
    roots 8 wide with AVX-512); each body's operations are those of a body-by-body loop, so
    the results are the same bits (docs/engine.md, "Eighth session")."""
    for k in range(nb):
        qw = s[_g(_QW, k)]
        qx = s[_g(_QX, k)]
        qy = s[_g(_QY, k)]
        qz = s[_g(_QZ, k)]
        Tx = s[_g(_TX, k)]
        Ty = s[_g(_TY, k)]
        Tz = s[_g(_TZ, k)]
        I1 = s[_g(_I1, k)]
        I2 = s[_g(_I2, k)]
        I3 = s[_g(_I3, k)]
        Lx = s[_g(_LX, k)]
        Ly = s[_g(_LY, k)]
        Lz = s[_g(_LZ, k)]
        # L^n = L^{n-1/2} + dt/2 T ; w_b^n = R^T L^n / I
        hx = Lx + 0.5 * dt * Tx * isc
        hy = Ly + 0.5 * dt * Ty * isc
        hz = Lz + 0.5 * dt * Tz * isc
        ox, oy, oz = quat_rotate_inv(qw, qx, qy, qz, hx, hy, hz)
        ox /= I1
        oy /= I2
        oz /= I3
        dw, dx_, dy_, dz_ = quat_mul(qw, qx, qy, qz, 0.0, ox, oy, oz)
        hw = qw + 0.25 * dt * dw
        hqx = qx + 0.25 * dt * dx_
        hqy = qy + 0.25 * dt * dy_
        hqz = qz + 0.25 * dt * dz_
        hw, hqx, hqy, hqz = quat_normalize(hw, hqx, hqy, hqz)
        Lx += dt * Tx * isc
        Ly += dt * Ty * isc
        Lz += dt * Tz * isc
        ox, oy, oz = quat_rotate_inv(hw, hqx, hqy, hqz, Lx, Ly, Lz)
        ox /= I1
        oy /= I2
        oz /= I3
        dw, dx_, dy_, dz_ = quat_mul(hw, hqx, hqy, hqz, 0.0, ox, oy, oz)
        qw, qx, qy, qz = quat_normalize(qw + 0.5 * dt * dw, qx + 0.5 * dt * dx_,
                                        qy + 0.5 * dt * dy_, qz + 0.5 * dt * dz_)
        wx, wy, wz = quat_rotate(qw, qx, qy, qz, ox, oy, oz)
        s[_g(_QW, k)] = qw
        s[_g(_QX, k)] = qx
        s[_g(_QY, k)] = qy
        s[_g(_QZ, k)] = qz
        s[_g(_LX, k)] = Lx
        s[_g(_LY, k)] = Ly
        s[_g(_LZ, k)] = Lz
        s[_g(_WX, k)] = wx
        s[_g(_WY, k)] = wy
        s[_g(_WZ, k)] = wz


@njit(**JIT, inline="always")
def _place_members(b, bx, bv, flag, qw, qx, qy, qz, wx, wy, wz, bfirst, mx, mlev, mpb, mx0,
                   mv, mw, period, bdisp2):
    """Place body b's members rigidly (x = X + lever, v = V + W x lever, spin W) and record
    the largest squared member displacement since the last list build in bdisp2[b]."""
    vx = bv[b, 0]
    vy = bv[b, 1]
    vz = bv[b, 2]
    dmax = 0.0
    for k_ in range(bfirst[b], bfirst[b + 1]):
        k = nonneg(k_)
        if flag & 1:
            lx, ly, lz = quat_rotate(qw, qx, qy, qz, mpb[k, 0], mpb[k, 1], mpb[k, 2])
        else:
            lx = mlev[k, 0]
            ly = mlev[k, 1]
            lz = mlev[k, 2]
        mlev[k, 0] = lx
        mlev[k, 1] = ly
        mlev[k, 2] = lz
        px = bx[b, 0] + lx
        py = bx[b, 1] + ly
        pz = bx[b, 2] + lz
        mx[k, 0] = px
        mx[k, 1] = py
        mx[k, 2] = pz
        cx, cy, cz = cross(wx, wy, wz, lx, ly, lz)
        mv[k, 0] = vx + cx
        mv[k, 1] = vy + cy
        mv[k, 2] = vz + cz
        mw[k, 0] = wx
        mw[k, 1] = wy
        mw[k, 2] = wz
        ddx = min_image(px - mx0[k, 0], period[0])
        ddy = min_image(py - mx0[k, 1], period[1])
        ddz = min_image(pz - mx0[k, 2], period[2])
        d2 = ddx * ddx + ddy * ddy + ddz * ddz
        if d2 > dmax:
            dmax = d2
    bdisp2[b] = dmax


@njit(**JIT, inline="always")
def _flush_clumps(nbat, s, slot, dt, isc, bx, bv, bq, bw, bL, bflag, btheta, bfirst, mx, mlev,
                  mpb, mx0, mv, mw, period, bdisp2):
    """Rotate the batch's bodies (:func:`_clump_rotation`), store their L, q, w and place
    their members."""
    _clump_rotation(nbat, s, dt, isc)
    for k in range(nbat):
        b = nonneg(slot[k])
        bL[b, 0] = s[_g(_LX, k)]
        bL[b, 1] = s[_g(_LY, k)]
        bL[b, 2] = s[_g(_LZ, k)]
        qw = s[_g(_QW, k)]
        qx = s[_g(_QX, k)]
        qy = s[_g(_QY, k)]
        qz = s[_g(_QZ, k)]
        wx = s[_g(_WX, k)]
        wy = s[_g(_WY, k)]
        wz = s[_g(_WZ, k)]
        _store_rotation(bw, bq, btheta, b, wx, wy, wz, qw, qx, qy, qz, dt)
        _place_members(b, bx, bv, bflag[b], qw, qx, qy, qz, wx, wy, wz, bfirst, mx, mlev, mpb,
                       mx0, mv, mw, period, bdisp2)


@njit(**JIT_PAR)
def integrate_bodies(bx, bv, bq, bw, bL, bm, bI, inv_m, inv_I, bflag, bfirst, btheta, bu, bF,
                     bT, mx, mlev, mpb, mx0, mv, mw,
                     f_buf, t_buf, c_lo, c_hi, gravity, dt, damping, mass_scale, period,
                     bdisp2, bbad, vmax, sphere_q, scratch, slots, store_loads):
    """Sum member loads (and zero the buffers), integrate bodies, place members.

    Members get their position x = X + lever, velocity V + W x lever and spin W (a system of
    spheres only, whose member arrays *are* the body arrays, takes :func:`integrate_spheres`).

    Accumulates the unwrapped displacement bu and rotation btheta (integrals of v and w).
    Writes bF/bT (total load of this step, torque about the body centre; only if
    ``store_loads``: the step loop stores them in its last step, all that is read), bdisp2[b]
    (largest squared member displacement since the last list build) and bbad[b]
    (1 if the body's velocity became non-finite or exceeded vmax).  ``sphere_q``: integrate
    the orientation of spherical bodies too (clumps' always are).

    The bodies are split into scratch.shape[0] contiguous ranges, one per chunk; a chunk
    rotates its aspherical bodies in batches of BODY_BATCH in scratch[c] (slots[c, 0]: the
    batch's body indices), the others one by one.
    """
    nbody = bx.shape[0]
    nchunk = scratch.shape[0]
    isc = 1.0 / mass_scale
    for c in prange(nchunk):
        s = scratch[c]
        slot = slots[c, 0]
        nbat = 0
        last = (c + 1) * nbody // nchunk - 1
        for b_ in range(c * nbody // nchunk, last + 1):
            b = nonneg(b_)
            Fx = 0.0
            Fy = 0.0
            Fz = 0.0
            Tx = 0.0
            Ty = 0.0
            Tz = 0.0
            for k_ in range(bfirst[b], bfirst[b + 1]):
                k = nonneg(k_)
                fx, fy, fz, tx, ty, tz = _take_load(f_buf, t_buf, k, c_lo, c_hi)
                ux, uy, uz = cross(mlev[k, 0], mlev[k, 1], mlev[k, 2], fx, fy, fz)
                Fx += fx
                Fy += fy
                Fz += fz
                Tx += tx + ux
                Ty += ty + uy
                Tz += tz + uz
            if store_loads:
                _store_load(bF, bT, b, Fx, Fy, Fz, Tx, Ty, Tz)
            flag = bflag[b]
            kinematic = (flag & 2) != 0
            _translate(bx, bv, bu, bbad, b, Fx, Fy, Fz, bm[b], inv_m[b], kinematic,
                       gravity, dt, damping, period, vmax)
            if (flag & 1) and not kinematic:
                # aspherical: damp the torque per global component with the current spin
                if damping > 0.0:
                    Tx *= _damp_factor(Tx * bw[b, 0], damping)
                    Ty *= _damp_factor(Ty * bw[b, 1], damping)
                    Tz *= _damp_factor(Tz * bw[b, 2], damping)
                s[_g(_QW, nbat)] = bq[b, 0]
                s[_g(_QX, nbat)] = bq[b, 1]
                s[_g(_QY, nbat)] = bq[b, 2]
                s[_g(_QZ, nbat)] = bq[b, 3]
                s[_g(_LX, nbat)] = bL[b, 0]
                s[_g(_LY, nbat)] = bL[b, 1]
                s[_g(_LZ, nbat)] = bL[b, 2]
                s[_g(_TX, nbat)] = Tx
                s[_g(_TY, nbat)] = Ty
                s[_g(_TZ, nbat)] = Tz
                s[_g(_I1, nbat)] = bI[b, 0]
                s[_g(_I2, nbat)] = bI[b, 1]
                s[_g(_I3, nbat)] = bI[b, 2]
                slot[nbat] = b_
                nbat += 1
            else:
                wx, wy, wz, qw, qx, qy, qz = _rotate_sphere(bw, bq, inv_I[b], b, Tx, Ty, Tz,
                                                            kinematic, dt, damping, sphere_q)
                _store_rotation(bw, bq, btheta, b, wx, wy, wz, qw, qx, qy, qz, dt)
                _place_members(b, bx, bv, flag, qw, qx, qy, qz, wx, wy, wz, bfirst, mx, mlev,
                               mpb, mx0, mv, mw, period, bdisp2)
            # a full batch, or the chunk's last body: one call site (each inlined copy of
            # _flush_clumps cost compile time; the writes are in the same order as before)
            if nbat == BODY_BATCH or (nbat > 0 and b_ == last):
                _flush_clumps(nbat, s, slot, dt, isc, bx, bv, bq, bw, bL, bflag, btheta,
                              bfirst, mx, mlev, mpb, mx0, mv, mw, period, bdisp2)
                nbat = 0
