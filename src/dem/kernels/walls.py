"""Sphere-wall contacts: infinite planes and triangle meshes (face, edge and vertex contacts).

Geometry is evaluated in each wall's own frame (member position minus the wall's
displacement, wrapped into [0, L) in periodic directions at each neighbour-list build
and moved on continuously until the next, so that the candidate facets found at the
build stay the right image; meshes are tiled by one period on each side so that seams
are ordinary shared edges).

Feature keys (history keys): plane p -> p; face of base triangle t -> Np + t;
edge e -> Np + NB + e; vertex v -> Np + NB + NE + v; with ``double_edge``, planar patch
p -> Np + NB + NE + NV + p.  A sphere touching several
features of one mesh keeps only contacts whose closest point is a local minimum of
the distance over the surface (an edge contact is dropped when the sphere centre
lies in front of an adjacent face, a vertex contact when it lies ahead along an
incident edge); equal keys (a shared edge seen from both faces) count once.  So a sphere on a flat
facet pair, in a valley or on a ridge gets the force of the equivalent analytic
surface.  When a contact moves onto an adjacent feature (its contact point moves
by less than the sphere radius), the shear-force history is carried over.

``double_edge`` (ContactModel.facet_double_edge) reproduces YADE's facets or boxes, for
comparison only: each planar patch of a mesh (faces joined across coplanar edges, e.g. a
saw-tooth flank) is a surface of its own with one contact at its closest point, so a
sphere on a convex ridge gets two contacts with the same point and normal (twice the
force), and a sphere in front of one flank within reach of the ridge also gets the other
flank's edge contact.

Wall contacts follow YADE's facet convention: reference radii R_w = f_w r (f_w = 2
for facets: K_n = 4/3 E r) and R_s = r; contact point c = x - (r - U/2) n with n
from the wall into the sphere; relative velocity v_s + w_s x (c - x_s) - v_wall.

Slot layout (per wall-candidate member row, S slots): key (int64, -1 empty) and
a float record of length NSLOT: fs(0:3) n(3:6) mr(6:9) c(9:12, wall frame)
F(12:15, total force on the sphere) U(15).
"""
import math

import numpy as np
from numba import njit, prange

from . import JIT, JIT_PAR
from .pairs import rolling_update, rotate_history, shear_update, stiffness
from .vec import add_load, cross, min_image, wrap

NSLOT = 16
MAXC = 24  # contacts considered per member per step (overflow flagged)

FACE, EDGE, VERTEX, PLANE = 0, 1, 2, 3
PATCH = 4  # double_edge: the closest point of one planar patch


@njit(**JIT)
def closest_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Closest point of triangle abc to p and its Voronoi region.

    region: 0 face, 1 edge ab, 2 edge bc, 3 edge ca, 4 vertex a, 5 vertex b, 6 vertex c.
    """
    abx = bx - ax
    aby = by - ay
    abz = bz - az
    acx = cx - ax
    acy = cy - ay
    acz = cz - az
    apx = px - ax
    apy = py - ay
    apz = pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, 4
    bpx = px - bx
    bpy = py - by
    bpz = pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, 5
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, 1
    cpx = px - cx
    cpy = py - cy
    cpz = pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz, 6
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, 3
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz), 2
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return (ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, 0)


@njit(**JIT, inline="always")
def _set_geo(sc_geo, ch, a, nx, ny, nz, U, qx, qy, qz):
    """Scratch geometry of gathered contact a: normal, overlap U, contact point."""
    sc_geo[ch, a, 0] = nx
    sc_geo[ch, a, 1] = ny
    sc_geo[ch, a, 2] = nz
    sc_geo[ch, a, 3] = U
    sc_geo[ch, a, 4] = qx
    sc_geo[ch, a, 5] = qy
    sc_geo[ch, a, 6] = qz


@njit(**JIT)
def _grid_cell(w, px, py, pz, tg_origin, tg_size, tg_n):
    """Cell of wall w's triangle grid containing the wall-frame point p, or -1."""
    ix = int(math.floor((px - tg_origin[w, 0]) / tg_size[w, 0]))
    iy = int(math.floor((py - tg_origin[w, 1]) / tg_size[w, 1]))
    iz = int(math.floor((pz - tg_origin[w, 2]) / tg_size[w, 2]))
    if ix < 0 or iy < 0 or iz < 0 or ix >= tg_n[w, 0] or iy >= tg_n[w, 1] or iz >= tg_n[w, 2]:
        return -1
    return (ix * tg_n[w, 1] + iy) * tg_n[w, 2] + iz


@njit(**JIT_PAR)
def _cand_pass(x, rad, period, skin, pl_p0, pl_n, pl_wall, tr_v, tr_wall,
               tg_origin, tg_size, tg_n, tg_off, tg_cstart, tg_tri, w_disp,
               count, start, feat, fill):
    n = x.shape[0]
    npl = pl_p0.shape[0]
    nw = w_disp.shape[0]
    for k in prange(n):
        r = rad[k]
        reach = r + skin
        pos = start[k] if fill else 0
        cnt = 0
        for p in range(npl):
            w = pl_wall[p]
            L = ((x[k, 0] - w_disp[w, 0] - pl_p0[p, 0]) * pl_n[p, 0]
                 + (x[k, 1] - w_disp[w, 1] - pl_p0[p, 1]) * pl_n[p, 1]
                 + (x[k, 2] - w_disp[w, 2] - pl_p0[p, 2]) * pl_n[p, 2])
            if abs(L) < reach:
                if fill:
                    feat[pos] = p
                    pos += 1
                cnt += 1
        for w in range(nw):
            if tg_n[w, 0] == 0:
                continue
            px = wrap(x[k, 0] - w_disp[w, 0], period[0])
            py = wrap(x[k, 1] - w_disp[w, 1], period[1])
            pz = wrap(x[k, 2] - w_disp[w, 2], period[2])
            cell = _grid_cell(w, px, py, pz, tg_origin, tg_size, tg_n)
            if cell < 0:
                continue
            cell += tg_off[w]
            for q in range(tg_cstart[cell], tg_cstart[cell + 1]):
                t = tg_tri[q]
                qx, qy, qz, reg = closest_on_triangle(px, py, pz, tr_v[t, 0], tr_v[t, 1], tr_v[t, 2],
                                                      tr_v[t, 3], tr_v[t, 4], tr_v[t, 5],
                                                      tr_v[t, 6], tr_v[t, 7], tr_v[t, 8])
                d2 = (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
                if d2 < reach * reach:
                    if fill:
                        feat[pos] = npl + t
                        pos += 1
                    cnt += 1
        if not fill:
            count[k] = cnt


@njit(**JIT)
def wall_candidates(x, rad, period, skin, pl_p0, pl_n, pl_wall, tr_v, tr_wall,
                    tg_origin, tg_size, tg_n, tg_off, tg_cstart, tg_tri, w_disp):
    """Member rows near walls: (rows (M,) member ids, start (M+1,), feat (K,) candidate features).

    Features: plane index p, or Np + tiled triangle index.
    """
    n = x.shape[0]
    count = np.zeros(n, dtype=np.int64)
    start = np.zeros(n + 1, dtype=np.int64)
    dummy = np.zeros(1, dtype=np.int64)
    # np.bool_, not a literal: numba compiled _cand_pass once per literal (docs/engine.md)
    _cand_pass(x, rad, period, skin, pl_p0, pl_n, pl_wall, tr_v, tr_wall, tg_origin, tg_size,
               tg_n, tg_off, tg_cstart, tg_tri, w_disp, count, start, dummy, np.bool_(False))
    for k in range(n):
        start[k + 1] = start[k] + count[k]
    feat_all = np.empty(start[n], dtype=np.int64)
    _cand_pass(x, rad, period, skin, pl_p0, pl_n, pl_wall, tr_v, tr_wall, tg_origin, tg_size,
               tg_n, tg_off, tg_cstart, tg_tri, w_disp, count, start, feat_all, np.bool_(True))
    m = 0
    for k in range(n):
        if count[k] > 0:
            m += 1
    rows = np.empty(m, dtype=np.int64)
    rstart = np.zeros(m + 1, dtype=np.int64)
    a = 0
    for k in range(n):
        if count[k] > 0:
            rows[a] = k
            rstart[a + 1] = rstart[a] + count[k]
            a += 1
    return rows, rstart, feat_all


@njit(**JIT)
def remap_slots(old_rows, old_key, old_rec, new_rows, new_key, new_rec):
    """Carry wall-contact slots to the new rows (by member id; both row lists ascending)."""
    a = 0
    for b in range(new_rows.shape[0]):
        k = new_rows[b]
        while a < old_rows.shape[0] and old_rows[a] < k:
            a += 1
        if a < old_rows.shape[0] and old_rows[a] == k:
            for s in range(old_key.shape[1]):
                new_key[b, s] = old_key[a, s]
                for q in range(old_rec.shape[2]):
                    new_rec[b, s, q] = old_rec[a, s, q]


@njit(**JIT_PAR)
def wall_forces(chunk_r, rows, rstart, feat,
                x, x0, mvel, mspin, rad, mmat,
                pl_p0, pl_n, pl_wall, tr_v, tr_n, tr_wall, tr_base,
                tb_edges, tb_verts, edge_t, vd_start, vd_dir, tb_patch,
                w_disp, w_disp0, w_vel, w_mat, w_radf, w_origin, feat_wall,
                slot_key, slot_rec,
                mat_E, mat_nu, tanphi, roll_on, roll_beta, roll_eta,
                period, dt, stiff_mode, kn_c, ks_c, reproject, has_roll, double_edge,
                sc_key, sc_int, sc_geo, sc_slot,
                f_buf, t_buf, wf_buf, wt_buf, wk_buf, wn_buf, overflow):
    """Wall contact forces of all candidate rows, chunked like the pair loop.

    f_buf/t_buf (nchunk, N, 3): member force/torque; wf_buf/wt_buf (nchunk, Nw, 3):
    force/torque exerted by the grains on each wall (torque about w_origin + w_disp);
    wk_buf (nchunk, Nw): sum of K_n of the wall's contacts; wn_buf: contact count.
    Scratch per chunk: sc_key (nchunk, MAXC), sc_int (nchunk, MAXC, 4) = (type, id,
    wall, slot), sc_geo (nchunk, MAXC, 8) = (n, U, c, ok), sc_slot (nchunk, S).
    feat_wall (nkeys,): the wall owning each feature key.
    double_edge (ContactModel.facet_double_edge): one contact per planar patch (tb_patch of
    each base triangle), at the patch's closest point, as YADE's facets and boxes.
    """
    nchunk = chunk_r.shape[0] - 1
    npl = pl_p0.shape[0]
    nb = tb_edges.shape[0]
    ne = edge_t.shape[0]
    patch_off = npl + nb + ne + vd_start.shape[0] - 1
    nslot = slot_key.shape[1]
    for ch in prange(nchunk):
        for row in range(chunk_r[ch], chunk_r[ch + 1]):
            k = rows[row]
            r = rad[k]
            # ---- gather contacts
            m = 0
            for q in range(rstart[row], rstart[row + 1]):
                f = feat[q]
                if f < npl:
                    w = pl_wall[f]
                    px = x[k, 0] - w_disp[w, 0]
                    py = x[k, 1] - w_disp[w, 1]
                    pz = x[k, 2] - w_disp[w, 2]
                    L = ((px - pl_p0[f, 0]) * pl_n[f, 0] + (py - pl_p0[f, 1]) * pl_n[f, 1]
                         + (pz - pl_p0[f, 2]) * pl_n[f, 2])
                    aL = abs(L)
                    if aL >= r:
                        continue
                    s = 1.0 if L >= 0.0 else -1.0
                    nx = s * pl_n[f, 0]
                    ny = s * pl_n[f, 1]
                    nz = s * pl_n[f, 2]
                    key = f
                    typ = PLANE
                    fid = f
                    dist = aL
                    qx = px - L * pl_n[f, 0]
                    qy = py - L * pl_n[f, 1]
                    qz = pz - L * pl_n[f, 2]
                else:
                    t = f - npl
                    w = tr_wall[t]
                    # the image the candidates were found for (at the last build), moved on
                    # continuously: wrapping the position now would jump by L at the seam
                    # and lose the contact until the next build
                    px = wrap(x0[k, 0] - w_disp0[w, 0], period[0]) + min_image(
                        x[k, 0] - x0[k, 0] - (w_disp[w, 0] - w_disp0[w, 0]), period[0])
                    py = wrap(x0[k, 1] - w_disp0[w, 1], period[1]) + min_image(
                        x[k, 1] - x0[k, 1] - (w_disp[w, 1] - w_disp0[w, 1]), period[1])
                    pz = wrap(x0[k, 2] - w_disp0[w, 2], period[2]) + min_image(
                        x[k, 2] - x0[k, 2] - (w_disp[w, 2] - w_disp0[w, 2]), period[2])
                    qx, qy, qz, reg = closest_on_triangle(
                        px, py, pz, tr_v[t, 0], tr_v[t, 1], tr_v[t, 2], tr_v[t, 3], tr_v[t, 4],
                        tr_v[t, 5], tr_v[t, 6], tr_v[t, 7], tr_v[t, 8])
                    ex = px - qx
                    ey = py - qy
                    ez = pz - qz
                    d2 = ex * ex + ey * ey + ez * ez
                    if d2 >= r * r:
                        continue
                    dist = math.sqrt(d2)
                    base = tr_base[t]
                    if reg == 0:
                        s = (ex * tr_n[t, 0] + ey * tr_n[t, 1] + ez * tr_n[t, 2])
                        s = 1.0 if s >= 0.0 else -1.0
                        nx = s * tr_n[t, 0]
                        ny = s * tr_n[t, 1]
                        nz = s * tr_n[t, 2]
                        typ = FACE
                        fid = base
                        key = npl + base
                    else:
                        if dist == 0.0:
                            continue
                        nx = ex / dist
                        ny = ey / dist
                        nz = ez / dist
                        if reg <= 3:
                            typ = EDGE
                            fid = tb_edges[base, reg - 1]
                            key = npl + nb + fid
                        else:
                            typ = VERTEX
                            fid = tb_verts[base, reg - 4]
                            key = npl + nb + ne + fid
                    if double_edge:
                        typ = PATCH
                        fid = tb_patch[base]
                        key = patch_off + fid
                dup = False
                for a in range(m):
                    if sc_key[ch, a] == key:
                        dup = True
                        if typ == PATCH and r - dist > sc_geo[ch, a, 3]:  # the patch's closest point
                            _set_geo(sc_geo, ch, a, nx, ny, nz, r - dist, qx, qy, qz)
                        break
                if dup:
                    continue
                if m >= sc_key.shape[1]:
                    overflow[ch] += 1
                    continue
                sc_key[ch, m] = key
                sc_int[ch, m, 0] = typ
                sc_int[ch, m, 1] = fid
                sc_int[ch, m, 2] = w
                sc_int[ch, m, 3] = -1
                _set_geo(sc_geo, ch, m, nx, ny, nz, r - dist, qx, qy, qz)
                sc_geo[ch, m, 7] = 1.0
                m += 1
            # ---- keep only local minima of the distance over the surface: an edge contact
            # is dropped if moving into an adjacent face brings the surface closer, a vertex
            # contact if moving along an incident edge does
            for a in range(m):
                typ = sc_int[ch, a, 0]
                if typ == EDGE:
                    e = sc_int[ch, a, 1]
                    ex = sc_geo[ch, a, 0]
                    ey = sc_geo[ch, a, 1]
                    ez = sc_geo[ch, a, 2]
                    for h in range(2):
                        if (ex * edge_t[e, 3 * h] + ey * edge_t[e, 3 * h + 1]
                                + ez * edge_t[e, 3 * h + 2]) > 1e-9:
                            sc_geo[ch, a, 7] = 0.0
                elif typ == VERTEX:
                    v = sc_int[ch, a, 1]
                    ex = sc_geo[ch, a, 0]
                    ey = sc_geo[ch, a, 1]
                    ez = sc_geo[ch, a, 2]
                    for z in range(vd_start[v], vd_start[v + 1]):
                        if ex * vd_dir[z, 0] + ey * vd_dir[z, 1] + ez * vd_dir[z, 2] > 1e-9:
                            sc_geo[ch, a, 7] = 0.0
                            break
            # the same contact point reached through two features (a projection exactly on a
            # shared edge or vertex): keep one, preferring the face
            for a in range(m):
                if sc_geo[ch, a, 7] == 0.0 or sc_int[ch, a, 0] == PATCH:
                    continue
                for b in range(a):
                    if (sc_geo[ch, b, 7] == 0.0 or sc_int[ch, b, 2] != sc_int[ch, a, 2]
                            or sc_int[ch, b, 0] == PATCH):
                        continue
                    d2 = ((sc_geo[ch, a, 4] - sc_geo[ch, b, 4]) ** 2 + (sc_geo[ch, a, 5] - sc_geo[ch, b, 5]) ** 2
                          + (sc_geo[ch, a, 6] - sc_geo[ch, b, 6]) ** 2)
                    if d2 < 1e-18 * r * r:
                        if sc_int[ch, a, 0] >= sc_int[ch, b, 0]:
                            sc_geo[ch, a, 7] = 0.0
                            break
                        sc_geo[ch, b, 7] = 0.0
            # ---- match history slots by key, then by proximity (same wall, adjacent feature)
            # slot status: 0 empty, 1 occupied not yet matched, 2 matched, 3 fresh this step
            for s_ in range(nslot):
                sc_slot[ch, s_] = 1 if slot_key[row, s_] >= 0 else 0
            for a in range(m):
                if sc_geo[ch, a, 7] == 0.0:
                    continue
                for s_ in range(nslot):
                    if sc_slot[ch, s_] == 1 and slot_key[row, s_] == sc_key[ch, a]:
                        sc_int[ch, a, 3] = s_
                        sc_slot[ch, s_] = 2
                        break
            for a in range(m):
                if sc_geo[ch, a, 7] == 0.0 or sc_int[ch, a, 3] >= 0:
                    continue
                best = -1
                bestd = r * r
                for s_ in range(nslot):
                    if sc_slot[ch, s_] != 1 or feat_wall[slot_key[row, s_]] != sc_int[ch, a, 2]:
                        continue
                    ddx = min_image(sc_geo[ch, a, 4] - slot_rec[row, s_, 9], period[0])
                    ddy = min_image(sc_geo[ch, a, 5] - slot_rec[row, s_, 10], period[1])
                    ddz = min_image(sc_geo[ch, a, 6] - slot_rec[row, s_, 11], period[2])
                    d2 = ddx * ddx + ddy * ddy + ddz * ddz
                    if d2 < bestd:
                        bestd = d2
                        best = s_
                if best >= 0:
                    sc_int[ch, a, 3] = best
                    sc_slot[ch, best] = 2
            # erase unmatched slots, then give free slots to new contacts
            for s_ in range(nslot):
                if sc_slot[ch, s_] == 1:
                    slot_key[row, s_] = -1
                    sc_slot[ch, s_] = 0
            for a in range(m):
                if sc_geo[ch, a, 7] == 0.0 or sc_int[ch, a, 3] >= 0:
                    continue
                for s_ in range(nslot):
                    if sc_slot[ch, s_] == 0:
                        sc_int[ch, a, 3] = s_
                        sc_slot[ch, s_] = 3
                        break
                if sc_int[ch, a, 3] < 0:
                    overflow[ch] += 1
                    sc_geo[ch, a, 7] = 0.0
            # ---- forces
            wsx = mspin[k, 0]
            wsy = mspin[k, 1]
            wsz = mspin[k, 2]
            vsx = mvel[k, 0]
            vsy = mvel[k, 1]
            vsz = mvel[k, 2]
            ms = mmat[k]
            for a in range(m):
                if sc_geo[ch, a, 7] == 0.0:
                    continue
                s_ = sc_int[ch, a, 3]
                w = sc_int[ch, a, 2]
                mw = w_mat[w]
                nx = sc_geo[ch, a, 0]
                ny = sc_geo[ch, a, 1]
                nz = sc_geo[ch, a, 2]
                U = sc_geo[ch, a, 3]
                Rw = w_radf[w] * r
                kn, ks = stiffness(stiff_mode, kn_c, ks_c, mat_E[mw], mat_nu[mw], Rw,
                                   mat_E[ms], mat_nu[ms], r)
                roll = has_roll and roll_on[mw, ms]
                if sc_slot[ch, s_] == 3:
                    sx = 0.0
                    sy = 0.0
                    sz = 0.0
                    mx_ = 0.0
                    my_ = 0.0
                    mz_ = 0.0
                else:
                    npx = slot_rec[row, s_, 3]
                    npy = slot_rec[row, s_, 4]
                    npz = slot_rec[row, s_, 5]
                    spin = 0.5 * dt * (wsx * npx + wsy * npy + wsz * npz)
                    sx, sy, sz = rotate_history(slot_rec[row, s_, 0], slot_rec[row, s_, 1],
                                                slot_rec[row, s_, 2], npx, npy, npz, nx, ny, nz,
                                                spin, reproject)
                    if roll:
                        mx_, my_, mz_ = rotate_history(slot_rec[row, s_, 6], slot_rec[row, s_, 7],
                                                       slot_rec[row, s_, 8], npx, npy, npz,
                                                       nx, ny, nz, spin, reproject)
                    else:
                        mx_ = 0.0
                        my_ = 0.0
                        mz_ = 0.0
                arm = r - 0.5 * U
                # contact-point velocity of the sphere minus the wall's (translating walls)
                cx, cy, cz = cross(wsx, wsy, wsz, nx, ny, nz)
                vrx = vsx - arm * cx - w_vel[w, 0]
                vry = vsy - arm * cy - w_vel[w, 1]
                vrz = vsz - arm * cz - w_vel[w, 2]
                fn = kn * U
                sx, sy, sz = shear_update(sx, sy, sz, vrx, vry, vrz, nx, ny, nz, ks, dt,
                                          tanphi[mw, ms] * fn)
                Fx = fn * nx + sx
                Fy = fn * ny + sy
                Fz = fn * nz + sz
                qx, qy, qz = cross(nx, ny, nz, sx, sy, sz)
                tx = -arm * qx
                ty = -arm * qy
                tz = -arm * qz
                if roll:  # the wall does not turn: dtheta = w_s dt
                    mx_, my_, mz_ = rolling_update(mx_, my_, mz_, wsx * dt, wsy * dt, wsz * dt, nx, ny,
                                                   nz, roll_beta[mw], roll_beta[ms], ks, Rw, r,
                                                   roll_eta[mw], roll_eta[ms], fn)
                    tx += mx_
                    ty += my_
                    tz += mz_
                slot_key[row, s_] = sc_key[ch, a]
                slot_rec[row, s_, 0] = sx
                slot_rec[row, s_, 1] = sy
                slot_rec[row, s_, 2] = sz
                slot_rec[row, s_, 3] = nx
                slot_rec[row, s_, 4] = ny
                slot_rec[row, s_, 5] = nz
                slot_rec[row, s_, 6] = mx_
                slot_rec[row, s_, 7] = my_
                slot_rec[row, s_, 8] = mz_
                slot_rec[row, s_, 9] = sc_geo[ch, a, 4]
                slot_rec[row, s_, 10] = sc_geo[ch, a, 5]
                slot_rec[row, s_, 11] = sc_geo[ch, a, 6]
                slot_rec[row, s_, 12] = Fx
                slot_rec[row, s_, 13] = Fy
                slot_rec[row, s_, 14] = Fz
                slot_rec[row, s_, 15] = U
                add_load(f_buf, t_buf, ch, k, Fx, Fy, Fz, tx, ty, tz)
                # reaction on the wall (-F at c), torque about the wall's reference point
                ccx = sc_geo[ch, a, 4] - w_origin[w, 0]
                ccy = sc_geo[ch, a, 5] - w_origin[w, 1]
                ccz = sc_geo[ch, a, 6] - w_origin[w, 2]
                ux, uy, uz = cross(ccx, ccy, ccz, -Fx, -Fy, -Fz)
                add_load(wf_buf, wt_buf, ch, w, -Fx, -Fy, -Fz, ux, uy, uz)
                wk_buf[ch, w] += kn
                wn_buf[ch, w] += 1.0
