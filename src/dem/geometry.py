"""Wall tables of the step loop: :class:`dem.state.Geometry` (static, wall frame) and
:class:`dem.state.WallState` (motion, servo settings, loads) built from a list of walls.

Planes are stored as (point, normal); triangle meshes are tiled across the periodic
cell (``dem.walls.tile_mesh``), their faces/edges/vertices numbered as contact features
(planes first, then faces, edges and vertices of every mesh in wall order), and each mesh
gets a cell grid of its tiled triangles for the candidate search.  Units SI (m).
"""
from __future__ import annotations

import numpy as np

from .state import Geometry, WallState
from .walls import Plane, mesh_topology, tile_mesh, triangle_grid

__all__ = ["wall_geometry", "wall_state"]

#: WallState fields that carry the history of a run (kept when the tables are rebuilt)
_WS_HISTORY = ("disp", "disp0", "vel", "force", "torque", "kn_sum", "ncontact", "force_sum", "n_sum")


def _cat(lst, shape, dtype=float):
    if not lst:
        return np.zeros(shape, dtype)
    return np.ascontiguousarray(np.concatenate([np.reshape(a, (-1,) + shape[1:]) for a in lst])
                                .astype(dtype))


def _grid_tables(grids, tr_v, nw):
    """Concatenate the per-mesh triangle grids (None for planes) into the Geometry's tg_* arrays."""
    tg_origin = np.zeros((nw, 3))
    tg_size = np.ones((nw, 3))
    tg_n = np.zeros((nw, 3), np.int64)
    tg_off = np.zeros(nw, np.int64)
    cstart, ctri = [np.zeros(1, np.int64)], []
    tri_offset = 0  # index of the wall's first tiled triangle in the concatenated triangles
    cell_total = 0
    entries = 0
    k = 0
    for wi, gr in enumerate(grids):
        if gr is None:
            continue
        lo, size, n, start, tris = gr
        tg_origin[wi], tg_size[wi], tg_n[wi] = lo, size, n
        tg_off[wi] = cell_total
        cstart.append(start[1:] + entries)
        ctri.append(tris + tri_offset)
        entries += len(tris)
        cell_total += int(np.prod(n))
        tri_offset += len(tr_v[k])
        k += 1
    return (tg_origin, tg_size, tg_n, tg_off,
            np.ascontiguousarray(np.concatenate(cstart)).astype(np.int64), _cat(ctri, (0,), np.int64))


def wall_geometry(walls, period, r_max: float, skin: float) -> Geometry:
    """Static wall tables for members of radius <= ``r_max`` (m) and Verlet ``skin`` (m):
    meshes are tiled and gridded for a reach of r_max + skin, grid cells are 2 r_max + skin."""
    pl_p0, pl_n, pl_wall = [], [], []
    tr_v, tr_wall, tr_base = [], [], []
    tb_e, tb_v, e_t, vd_s, vd_d, feat_wall_f, feat_wall_e, feat_wall_v = ([] for _ in range(8))
    tb_p, feat_wall_p = [], []
    np_off = 0
    grids = []
    nb_off = ne_off = nv_off = 0
    reach = r_max + skin
    h = 2.0 * r_max + skin
    for wi, w in enumerate(walls):
        g = w.geometry
        if isinstance(g, Plane):
            pl_p0.append(g.point)
            pl_n.append(g.normal)
            pl_wall.append(wi)
            grids.append(None)
            continue
        top = mesh_topology(g, period)
        tri, base = tile_mesh(g, period, reach)
        tr_v.append(tri)
        tr_wall.append(np.full(len(tri), wi))
        tr_base.append(base + nb_off)
        tb_e.append(top.tri_edges + ne_off)
        tb_v.append(top.tri_verts + nv_off)
        e_t.append(top.edge_t)
        vd_s.append(top.vd_start[:-1] + sum(len(a) for a in vd_d))
        vd_d.append(top.vd_dir)
        feat_wall_f.append(np.full(len(g.faces), wi))
        feat_wall_e.append(np.full(len(top.edge_tris), wi))
        feat_wall_v.append(np.full(top.n_verts, wi))
        tb_p.append(top.face_patch + np_off)
        feat_wall_p.append(np.full(top.n_patches, wi))
        np_off += top.n_patches
        grids.append(triangle_grid(tri, period, reach, h))
        nb_off += len(g.faces)
        ne_off += len(top.edge_tris)
        nv_off += top.n_verts

    tri_all = _cat(tr_v, (0, 9))
    if len(tri_all):
        a, b, c = tri_all[:, 0:3], tri_all[:, 3:6], tri_all[:, 6:9]
        nrm = np.cross(b - a, c - a)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    else:
        nrm = np.zeros((0, 3))
    n_vd = sum(len(a) for a in vd_d)
    vd_start = np.concatenate(vd_s + [[n_vd]]).astype(np.int64) if vd_d else np.zeros(1, np.int64)
    feat_wall = np.concatenate([np.asarray(pl_wall, np.int64)]
                               + [np.concatenate(x) if x else np.zeros(0, np.int64)
                                  for x in (feat_wall_f, feat_wall_e, feat_wall_v, feat_wall_p)]
                               ).astype(np.int64)
    return Geometry(_cat(pl_p0, (0, 3)), _cat(pl_n, (0, 3)), _cat(pl_wall, (0,), np.int64),
                    tri_all, np.ascontiguousarray(nrm), _cat(tr_wall, (0,), np.int64),
                    _cat(tr_base, (0,), np.int64), _cat(tb_e, (0, 3), np.int64),
                    _cat(tb_v, (0, 3), np.int64), _cat(e_t, (0, 6)),
                    vd_start, _cat(vd_d, (0, 3)), _cat(tb_p, (0,), np.int64),
                    np.ascontiguousarray(feat_wall if len(feat_wall) else np.zeros(1, np.int64)),
                    *_grid_tables(grids, tr_v, len(walls)))


def wall_state(walls, old: WallState | None = None) -> WallState:
    """Wall motion/load table (at least one row, so that the kernels never see empty arrays),
    set from the walls' velocities and servo settings; the run history of the first walls
    (displacement, velocity, loads) is copied from ``old`` when given."""
    nw = len(walls)
    nw1 = max(nw, 1)
    z3 = lambda: np.zeros((nw1, 3))  # noqa: E731
    WS = WallState(z3(), z3(), z3(), z3(), np.zeros(nw1, np.int64), np.ones(nw1), z3(), z3(), z3(),
                   np.zeros(nw1), np.zeros(nw1), z3(), np.zeros(nw1), np.zeros(nw1), np.zeros(nw1),
                   z3(), np.zeros(1))
    for wi, w in enumerate(walls):
        WS.vel[wi] = w.velocity
        WS.vel_presc[wi] = w.velocity
        WS.mat[wi] = w.material
        WS.radf[wi] = w.radius_factor
        WS.origin[wi] = w.origin
        WS.servo_dir[wi] = w.servo_dir
        WS.servo_target[wi] = w.servo_target
        WS.servo_gain[wi] = w.servo_gain
        WS.servo_vmax[wi] = w.servo_vmax
    if old is not None:
        n_old = min(len(old.disp), nw)
        for name in _WS_HISTORY:
            getattr(WS, name)[:n_old] = getattr(old, name)[:n_old]
    return WS
