"""Walls: infinite planes and triangle meshes; the saw-tooth generator; mesh import.

All wall geometry is given in the wall's own frame at zero displacement (SI units,
m).  A wall translates rigidly with a prescribed velocity (optionally servo-
controlled along one direction); it does not rotate.

Saw-tooth (paper Fig. 6): symmetric triangular grooves with ridges along y, height
h_g = R_n d50, spacing s_g (default 2 d50), valleys at z = 0 (one valley at x = x0),
tips at z = h_g; flank inclination atan(2 h_g / s_g) = atan(R_n) for s_g = 2 d50.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Plane:
    """Infinite plane through ``point`` with unit ``normal`` (two-sided contacts)."""

    point: np.ndarray
    normal: np.ndarray

    def __post_init__(self):
        self.point = np.asarray(self.point, float).reshape(3)
        n = np.asarray(self.normal, float).reshape(3)
        norm = np.linalg.norm(n)
        if not np.isfinite(norm) or norm == 0.0:
            raise ValueError(f"plane normal {n.tolist()} must be a non-zero finite vector")
        self.normal = n / norm


@dataclass
class TriangleMesh:
    """Triangle surface: ``vertices`` (nv, 3) in m, ``faces`` (nf, 3) vertex indices."""

    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=float)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise ValueError(f"mesh vertices must have shape (n, 3), got {self.vertices.shape}")
        if self.faces.ndim != 2 or self.faces.shape[1] != 3 or len(self.faces) == 0:
            raise ValueError(f"mesh faces must have shape (n>0, 3), got {self.faces.shape}")
        if not np.all(np.isfinite(self.vertices)):
            raise ValueError("mesh vertices contain NaN or inf")
        if self.faces.min() < 0 or self.faces.max() >= len(self.vertices):
            raise ValueError("mesh faces refer to vertex indices outside the vertex array")
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
        scale = np.ptp(self.vertices, axis=0).max() if len(self.vertices) > 1 else 1.0
        bad = np.flatnonzero(area2 <= 1e-12 * scale * scale)
        if len(bad):
            raise ValueError(f"mesh has {len(bad)} degenerate (zero-area) triangles, "
                             f"first: face {int(bad[0])}")

    def translated(self, shift) -> "TriangleMesh":
        return TriangleMesh(self.vertices + np.asarray(shift, float), self.faces.copy())


def saw_tooth(Rn: float, d50: float, x0: float, x1: float, width: float, s_g: float | None = None,
              ny: int = 4, z0: float = 0.0, flip: bool = False) -> TriangleMesh:
    """Saw-tooth surface of normalized roughness R_n = h_g/d50 over x in [x0, x1].

    Parameters
    ----------
    Rn : groove height over d50 (>= 0; 0 gives a flat surface).
    d50 : mean grain diameter, m.
    x0, x1 : extent along the shear direction, m (x0 is a valley).
    width : extent along y (the periodic width D), m; the mesh spans [0, width].
    s_g : groove spacing, m (default 2 d50).
    ny : triangle strips across the width (>= 1).
    z0 : height of the valleys; ``flip`` mirrors the profile (tips pointing down,
         for a rough top plate with valleys at z0).
    """
    if not np.isfinite(Rn) or Rn < 0:
        raise ValueError(f"R_n = {Rn} must be a finite number >= 0")
    if not d50 > 0:
        raise ValueError(f"d50 = {d50} must be > 0")
    s_g = 2.0 * d50 if s_g is None else float(s_g)
    if not s_g > 0:
        raise ValueError(f"groove spacing s_g = {s_g} must be > 0")
    if not x1 > x0:
        raise ValueError(f"saw-tooth extent x1 = {x1} must exceed x0 = {x0}")
    if not width > 0 or ny < 1:
        raise ValueError(f"width = {width} must be > 0 and ny = {ny} >= 1")
    h_g = Rn * d50
    n_half = int(np.ceil((x1 - x0) / (0.5 * s_g) - 1e-9))
    xs = x0 + 0.5 * s_g * np.arange(n_half + 1)
    zs = np.where(np.arange(n_half + 1) % 2 == 0, 0.0, h_g)
    if flip:
        zs = -zs
    zs = zs + z0
    ys = np.linspace(0.0, width, ny + 1)
    nx = len(xs)
    verts = np.array([[x, y, z] for y in ys for x, z in zip(xs, zs)])
    faces = []
    for j in range(ny):
        for i in range(nx - 1):
            a = j * nx + i
            b = a + 1
            c = a + nx
            d = c + 1
            faces.append((a, b, d))
            faces.append((a, d, c))
    return TriangleMesh(verts, np.array(faces))


def rectangle(origin, edge_u, edge_v, nu: int = 1, nv: int = 1) -> TriangleMesh:
    """Planar rectangle origin + s edge_u + t edge_v, s, t in [0, 1], split into triangles."""
    origin = np.asarray(origin, float)
    eu = np.asarray(edge_u, float)
    ev = np.asarray(edge_v, float)
    s = np.linspace(0.0, 1.0, nu + 1)
    t = np.linspace(0.0, 1.0, nv + 1)
    verts = np.array([origin + a * eu + b * ev for b in t for a in s])
    faces = []
    for j in range(nv):
        for i in range(nu):
            a = j * (nu + 1) + i
            faces += [(a, a + 1, a + nu + 2), (a, a + nu + 2, a + nu + 1)]
    return TriangleMesh(verts, np.array(faces))


def mesh_from_file(path, scale: float = 1.0) -> TriangleMesh:
    """Read a triangle surface (STL, OBJ, VTU, ... anything meshio reads); quads are split.

    ``scale`` multiplies the coordinates (e.g. 1e-3 for a file in mm).
    """
    import meshio

    # meshio tells ASCII from binary STL by reading the header as a uint32 triangle count:
    # for an ASCII file that product overflows (a numpy RuntimeWarning, not an error)
    with np.errstate(over="ignore"):
        m = meshio.read(path)
    faces = []
    for block in m.cells:
        if block.type == "triangle":
            faces.append(block.data)
        elif block.type == "quad":
            q = block.data
            faces.append(np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]))
    if not faces:
        raise ValueError(f"{path}: no triangle or quad cells (found "
                         f"{', '.join(b.type for b in m.cells) or 'none'})")
    return TriangleMesh(np.asarray(m.points, float)[:, :3] * scale, np.concatenate(faces))


# --------------------------------------------------------------------------- topology
@dataclass
class MeshTopology:
    """Base (untiled) topology of one mesh with periodic vertices identified."""

    tri_verts: np.ndarray  # (nf, 3) base vertex ids
    tri_edges: np.ndarray  # (nf, 3) edge ids of edges ab, bc, ca
    edge_tris: np.ndarray  # (ne, 2) adjacent faces (-1 if boundary)
    edge_verts: np.ndarray  # (ne, 2)
    edge_t: np.ndarray  # (ne, 6) unit in-face directions perpendicular to the edge, into
    #                      each adjacent face (zeros where there is no face)
    vd_start: np.ndarray  # (nv+1,) CSR vertex -> unit directions along its incident edges
    vd_dir: np.ndarray  # (k, 3)
    n_verts: int = 0
    face_patch: np.ndarray | None = None  # (nf,) planar patch of each face, 0..n_patches-1
    n_patches: int = 0


def mesh_topology(mesh: TriangleMesh, period) -> MeshTopology:
    """Identify coincident vertices (modulo the periods), then build edges and adjacency.

    Edges are keyed by their two end vertices *and* the unwrapped vector between them,
    so a mesh spanning one period with few strips still has distinct edges.
    """
    period = np.asarray(period, float)
    v = mesh.vertices.copy()
    scale = max(float(np.ptp(v, axis=0).max()), 1e-300)
    tol = 1e-9 * scale
    w = v.copy()
    for d in range(3):
        if period[d] > 0:
            w[:, d] = np.mod(w[:, d], period[d])
            w[np.abs(w[:, d] - period[d]) < tol, d] = 0.0
    keys = np.round(w / tol).astype(np.int64)
    _, vid = np.unique(keys, axis=0, return_inverse=True)
    vid = vid.ravel()
    nv = int(vid.max()) + 1
    tv = vid[mesh.faces]
    edge_ids: dict = {}
    tri_edges = np.empty_like(tv)
    edge_tris = []
    edge_verts = []
    edge_t = []
    vdirs = [[] for _ in range(nv)]
    for f, (ia, ib, ic) in enumerate(mesh.faces):
        for k, (p, q) in enumerate(((ia, ib), (ib, ic), (ic, ia))):
            other = (ia, ib, ic)[(k + 2) % 3]
            u = v[q] - v[p]
            u /= np.linalg.norm(u)
            t = v[other] - v[p]
            t -= (t @ u) * u
            t /= np.linalg.norm(t)
            vdirs[vid[p]].append(u)
            vdirs[vid[q]].append(-u)
            a, b = vid[p], vid[q]
            dvec = np.round((v[q] - v[p]) / tol).astype(np.int64)
            if (a, b) > (b, a) or (a == b and tuple(dvec) < tuple(-dvec)):
                a, b, dvec = b, a, -dvec
            key = (a, b, *dvec.tolist())
            e = edge_ids.get(key)
            if e is None:
                e = len(edge_tris)
                edge_ids[key] = e
                edge_tris.append([f, -1])
                edge_verts.append([a, b])
                edge_t.append(np.concatenate([t, np.zeros(3)]))
            else:
                if edge_tris[e][1] != -1:
                    raise ValueError(f"mesh edge between vertices {a} and {b} is shared by more "
                                     "than two triangles (non-manifold surface)")
                edge_tris[e][1] = f
                edge_t[e][3:] = t
            tri_edges[f, k] = e
    vd_start = np.concatenate([[0], np.cumsum([len(d) for d in vdirs])]).astype(np.int64)
    vd_dir = np.array([u for d in vdirs for u in d], float).reshape(-1, 3)
    edge_tris = np.array(edge_tris, np.int64).reshape(-1, 2)
    edge_t = np.array(edge_t, float).reshape(-1, 6)
    n_patches, face_patch = planar_patches(len(mesh.faces), edge_tris, edge_t)
    return MeshTopology(tv.astype(np.int64), tri_edges.astype(np.int64), edge_tris,
                        np.array(edge_verts, np.int64).reshape(-1, 2), edge_t, vd_start, vd_dir,
                        nv, face_patch, n_patches)


def planar_patches(n_faces: int, edge_tris: np.ndarray, edge_t: np.ndarray, tol: float = 1e-9):
    """Faces joined across edges whose two faces are coplanar (in-face directions opposite):
    the flat pieces of a mesh (a saw-tooth's flanks).  Returns (n_patches, patch id per face)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    inner = edge_tris[:, 1] >= 0
    flat = inner & (np.linalg.norm(edge_t[:, :3] + edge_t[:, 3:], axis=1) < tol)
    a, b = edge_tris[flat, 0], edge_tris[flat, 1]
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n_faces, n_faces))
    n, labels = connected_components(graph, directed=False)
    return int(n), labels.astype(np.int64)


def tile_mesh(mesh: TriangleMesh, period, reach: float):
    """Copies of the mesh shifted by -L, 0, +L in each periodic direction, pruned to those
    whose triangles come within ``reach`` of [0, L).  Returns (tri (nt, 9), base (nt,))."""
    period = np.asarray(period, float)
    tri = mesh.vertices[mesh.faces].reshape(-1, 9)
    base = np.arange(len(mesh.faces))
    shifts = [np.zeros(3)]
    for d in range(3):
        if period[d] > 0:
            new = []
            for s in shifts:
                for k in (-1, 1):
                    t = s.copy()
                    t[d] += k * period[d]
                    new.append(t)
            shifts = shifts + new
    out_t, out_b = [], []
    for s in shifts:
        tt = tri + np.tile(s, 3)
        keep = np.ones(len(tt), bool)
        for d in range(3):
            if period[d] > 0:
                lo = tt[:, d::3].min(axis=1)
                hi = tt[:, d::3].max(axis=1)
                keep &= (hi > -reach) & (lo < period[d] + reach)
        out_t.append(tt[keep])
        out_b.append(base[keep])
    return np.concatenate(out_t), np.concatenate(out_b)


def triangle_grid(tri: np.ndarray, period, margin: float, h: float, max_cells: int = 2_000_000):
    """Uniform grid over the (tiled) triangles of one wall, each triangle registered in all
    cells its bounding box (+ margin) overlaps.  Periodic directions span [0, L).

    Returns origin (3,), size (3,), n (3,), cell_start (nc+1,), cell_tri (K,).
    """
    period = np.asarray(period, float)
    lo = np.empty(3)
    hi = np.empty(3)
    for d in range(3):
        if period[d] > 0:
            lo[d], hi[d] = 0.0, period[d]
        else:
            lo[d] = tri[:, d::3].min() - margin
            hi[d] = tri[:, d::3].max() + margin
    ext = np.maximum(hi - lo, 1e-300)
    n = np.maximum(1, np.floor(ext / h)).astype(np.int64)
    while np.prod(n) > max_cells:
        n = np.maximum(1, n // 2)
    size = ext / n
    tlo = np.stack([tri[:, d::3].min(axis=1) for d in range(3)], axis=1) - margin
    thi = np.stack([tri[:, d::3].max(axis=1) for d in range(3)], axis=1) + margin
    i0 = np.clip(np.floor((tlo - lo) / size).astype(np.int64), 0, n - 1)
    i1 = np.clip(np.floor((thi - lo) / size).astype(np.int64), 0, n - 1)
    cells, tris = [], []
    for t in range(len(tri)):
        ix = np.arange(i0[t, 0], i1[t, 0] + 1)
        iy = np.arange(i0[t, 1], i1[t, 1] + 1)
        iz = np.arange(i0[t, 2], i1[t, 2] + 1)
        c = ((ix[:, None, None] * n[1] + iy[None, :, None]) * n[2] + iz[None, None, :]).ravel()
        cells.append(c)
        tris.append(np.full(len(c), t))
    cells = np.concatenate(cells)
    tris = np.concatenate(tris)
    order = np.argsort(cells, kind="stable")
    counts = np.bincount(cells, minlength=int(np.prod(n)))
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return lo, size, n, start, tris[order].astype(np.int64)


@dataclass
class Wall:
    """A rigid wall: one plane or one triangle mesh, a material and its motion.

    ``velocity`` is prescribed (m/s).  A servo (``servo_dir`` non-zero) overrides the
    velocity component along ``servo_dir`` so that the force the grains exert on the
    wall along ``servo_dir`` approaches ``servo_target`` (N):
    v = clip(g_s (F - F*) / (K_w dt), +-v_max), K_w the sum of its contact stiffnesses.
    """

    name: str
    geometry: Plane | TriangleMesh
    material: int
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    radius_factor: float = 2.0
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    servo_dir: np.ndarray = field(default_factory=lambda: np.zeros(3))
    servo_target: float = 0.0
    servo_gain: float = 0.3
    servo_vmax: float = 0.0
