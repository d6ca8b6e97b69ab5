"""Rigid multi-sphere clump templates: geometry, union mass properties, shape metrics.

Pure numpy/scipy (no numba); the engine consumes the results.  See docs/clumps.md
and dem.md §3.2, §3.6.

Length conventions
------------------
* A template is dimensionless.  After :func:`principal_template` its lengths are in
  units of the **volume-equivalent diameter** d_eq: the union volume is pi/6, i.e. the
  clump has the volume of a sphere of diameter 1.  d_eq is the grading diameter.
* ``d_circ`` (= the paper's d_clump, D_c) is the diameter of the smallest sphere
  enclosing the clump; member-sphere diameters are quoted as fractions of it.
* A grain of sampled diameter d (its d_eq, in metres) uses positions and radii x d,
  mass rho V_hat d^3 and principal moments rho I_hat d^5 (:func:`scaled_mass_properties`).

All volumes and inertias here are per unit density and for the **union** of the
members (overlaps counted once), unlike YADE's default double-counting sum.
"""

from __future__ import annotations

import csv
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import ConvexHull
from scipy.stats import qmc

__all__ = [
    "ClumpTemplate",
    "MassProperties",
    "ShapeMetrics",
    "inside_union",
    "members_overlap",
    "mass_properties",
    "principal_template",
    "scaled_mass_properties",
    "enclosing_sphere",
    "fibonacci_sphere",
    "shape_metrics",
    "paper_template",
    "paper_prolate_template",
    "DATA_DIR",
]

DATA_DIR = Path(__file__).with_name("data")


# --------------------------------------------------------------------------- template
@dataclass(frozen=True, eq=False)
class ClumpTemplate:
    """Member spheres of a rigid clump in its body frame.

    centres : (n, 3) member centres; radii : (n,) member radii (same length unit,
    d_eq after :func:`principal_template`); name : label.  Arrays are stored as
    read-only float64 copies.
    """

    centres: np.ndarray
    radii: np.ndarray
    name: str = "clump"

    def __post_init__(self):
        try:
            c = np.array(self.centres, dtype=np.float64, copy=True)
            r = np.array(self.radii, dtype=np.float64, copy=True)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"ClumpTemplate {self.name!r}: centres/radii are not numeric: {exc}") from None
        if c.size == 0 or r.size == 0:
            raise ValueError(f"ClumpTemplate {self.name!r}: needs at least one member sphere, got 0")
        if c.ndim == 1 and c.size == 3:
            c = c.reshape(1, 3)
        r = r.reshape(-1) if r.ndim == 0 else r
        if c.ndim != 2 or c.shape[1] != 3:
            raise ValueError(f"ClumpTemplate {self.name!r}: centres must have shape (n, 3), got {c.shape}")
        if c.shape[0] < 1:
            raise ValueError(f"ClumpTemplate {self.name!r}: needs at least one member sphere, got 0")
        if r.ndim != 1 or r.shape[0] != c.shape[0]:
            raise ValueError(
                f"ClumpTemplate {self.name!r}: radii must have shape ({c.shape[0]},) to match centres, got {r.shape}"
            )
        bad = np.flatnonzero(~np.isfinite(c).all(axis=1))
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"ClumpTemplate {self.name!r}: centre[{k}] = {c[k].tolist()} is not finite")
        bad = np.flatnonzero(~np.isfinite(r))
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"ClumpTemplate {self.name!r}: radius[{k}] = {r[k]} is not finite")
        bad = np.flatnonzero(r <= 0.0)
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"ClumpTemplate {self.name!r}: radius[{k}] = {r[k]} must be > 0")
        c.setflags(write=False)
        r.setflags(write=False)
        object.__setattr__(self, "centres", c)
        object.__setattr__(self, "radii", r)
        object.__setattr__(self, "name", str(self.name))

    @property
    def n(self) -> int:
        """Number of member spheres."""
        return int(self.radii.shape[0])

    @classmethod
    def sphere(cls, radius: float = 0.5, name: str = "sphere") -> "ClumpTemplate":
        """One member of radius 0.5 at the origin (d_eq = 1)."""
        return cls(np.zeros((1, 3)), np.array([radius]), name)

    def transformed(self, scale: float = 1.0, rotation=None, origin=None, name: str | None = None):
        """New template with members at scale * R^T (x - origin), radii * scale.

        rotation R has the new axes as its columns (body = R^T global).
        """
        c = self.centres - (np.zeros(3) if origin is None else np.asarray(origin, float))
        if rotation is not None:
            c = c @ np.asarray(rotation, float)
        return ClumpTemplate(scale * c, scale * self.radii, self.name if name is None else name)

    # ---------------- I/O
    @classmethod
    def from_toml(cls, path) -> "ClumpTemplate":
        """Read a template from TOML.

        Format::

            name = "my grain"        # optional (default: file stem)
            units = "d_eq"           # optional, informational
            length = 1.0             # optional: all lengths are multiplied by this
            [[sphere]]
            x = 0.0
            y = 0.0
            z = 0.0
            r = 0.5
        """
        path = Path(path)
        with path.open("rb") as fh:
            data = tomllib.load(fh)
        spheres = data.get("sphere", [])
        if not isinstance(spheres, list):
            raise ValueError(f"{path}: 'sphere' must be an array of tables ([[sphere]])")
        try:
            rows = [[float(s[k]) for k in ("x", "y", "z", "r")] for s in spheres]
        except KeyError as exc:
            raise ValueError(f"{path}: every [[sphere]] needs keys x, y, z, r (missing {exc})") from None
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: non-numeric sphere entry: {exc}") from None
        length = float(data.get("length", 1.0))
        if not (np.isfinite(length) and length > 0):
            raise ValueError(f"{path}: length = {length} must be a finite number > 0")
        arr = np.array(rows, dtype=float).reshape(-1, 4) * length
        return cls(arr[:, :3], arr[:, 3], str(data.get("name", path.stem)))

    def to_toml(self, path, units: str = "", comment: str = "") -> None:
        """Write the template as TOML (full float precision, atomically, read back before it
        lands; see :meth:`from_toml`)."""
        from dembc_common.tomlio import write_toml

        data = {"name": self.name, **({"units": units} if units else {}),
                "sphere": [{"x": float(c[0]), "y": float(c[1]), "z": float(c[2]), "r": float(r)}
                           for c, r in zip(self.centres, self.radii)]}
        write_toml(path, data, comment)

    @classmethod
    def from_csv(cls, path, name: str | None = None) -> "ClumpTemplate":
        """Read a template from CSV with a header naming columns x, y, z, r ('#' lines skipped)."""
        path = Path(path)
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(row for row in fh if row.strip() and not row.lstrip().startswith("#"))
            fields = [f.strip().lower() for f in (reader.fieldnames or [])]
            if not {"x", "y", "z", "r"} <= set(fields):
                raise ValueError(f"{path}: CSV header must contain columns x, y, z, r; got {fields}")
            rows = []
            for i, row in enumerate(reader):
                row = {k.strip().lower(): v for k, v in row.items() if k is not None}
                try:
                    rows.append([float(row[k]) for k in ("x", "y", "z", "r")])
                except (TypeError, ValueError):
                    raise ValueError(f"{path}: data row {i} is not numeric: {row}") from None
        arr = np.array(rows, dtype=float).reshape(-1, 4)
        return cls(arr[:, :3], arr[:, 3], path.stem if name is None else name)

    def to_csv(self, path) -> None:
        """Write the template as CSV with header x,y,z,r (full float precision)."""
        with Path(path).open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["x", "y", "z", "r"])
            for c, r in zip(self.centres, self.radii):
                w.writerow([repr(float(c[0])), repr(float(c[1])), repr(float(c[2])), repr(float(r))])


# --------------------------------------------------------------------------- mass properties
@dataclass(frozen=True, eq=False)
class MassProperties:
    """Union mass properties per unit density (template length units L).

    volume [L^3]; centroid (3,) [L]; inertia (3,3) about the centroid [L^5];
    principal_moments (3,) ascending [L^5]; rotation Q (3,3), det +1, columns =
    principal axes, inertia = Q diag(principal_moments) Q^T.  ``*_err`` are one-sigma
    standard errors of the estimator (0 for exact results).  method: "exact"
    (non-overlapping members, parallel-axis sum) or "sobol" (scrambled-Sobol
    quasi-Monte-Carlo, error from the scatter of ``n_replicates`` independent scrambles).
    """

    volume: float
    centroid: np.ndarray
    inertia: np.ndarray
    principal_moments: np.ndarray
    rotation: np.ndarray
    volume_err: float
    centroid_err: np.ndarray
    inertia_err: np.ndarray
    principal_moments_err: np.ndarray
    method: str
    n_points: int = 0
    n_replicates: int = 0

    @property
    def d_eq(self) -> float:
        """Volume-equivalent diameter (6 V / pi)^(1/3) [L]."""
        return (6.0 * self.volume / math.pi) ** (1.0 / 3.0)

    def scaled(self, s: float) -> "MassProperties":
        """Mass properties of the template scaled by length factor s (V s^3, I s^5)."""
        s = float(s)
        return MassProperties(
            volume=self.volume * s**3, centroid=self.centroid * s, inertia=self.inertia * s**5,
            principal_moments=self.principal_moments * s**5, rotation=self.rotation.copy(),
            volume_err=self.volume_err * s**3, centroid_err=self.centroid_err * s,
            inertia_err=self.inertia_err * s**5, principal_moments_err=self.principal_moments_err * s**5,
            method=self.method, n_points=self.n_points, n_replicates=self.n_replicates,
        )


def members_overlap(template: ClumpTemplate, rtol: float = 1e-12) -> bool:
    """True if any two members overlap (centre distance < r_i + r_j; touching is not overlap)."""
    c, r = template.centres, template.radii
    if template.n < 2:
        return False
    d = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=-1)
    s = r[:, None] + r[None, :]
    iu = np.triu_indices(template.n, 1)
    return bool(np.any(d[iu] < s[iu] * (1.0 - rtol)))


def inside_union(centres, radii, points) -> np.ndarray:
    """Boolean mask: points (N, 3) lying inside at least one sphere (centres, radii)."""
    points = np.asarray(points, dtype=float)
    mask = np.zeros(points.shape[0], dtype=bool)
    for c, r in zip(np.asarray(centres, float), np.asarray(radii, float)):
        d = points - c
        mask |= np.einsum("ij,ij->i", d, d) <= r * r
    return mask


def _principal(inertia: np.ndarray):
    """Ascending eigenvalues and a right-handed eigenvector matrix with a fixed sign convention."""
    w, q = np.linalg.eigh(0.5 * (inertia + inertia.T))
    for j in range(3):  # largest-magnitude component of each axis positive
        if q[np.argmax(np.abs(q[:, j])), j] < 0:
            q[:, j] = -q[:, j]
    if np.linalg.det(q) < 0:
        q[:, 2] = -q[:, 2]
    return w, q


def _inertia_from_second_moment(j: np.ndarray) -> np.ndarray:
    """I = tr(J) 1 - J for J = int y y^T dV about the centroid."""
    return np.trace(j) * np.eye(3) - j


def _exact_mass_properties(template: ClumpTemplate) -> MassProperties:
    c, r = template.centres, template.radii
    vk = 4.0 / 3.0 * math.pi * r**3
    vol = float(vk.sum())
    x = (vk[:, None] * c).sum(axis=0) / vol
    d = c - x
    inertia = np.zeros((3, 3))
    for vkk, rk, dk in zip(vk, r, d):
        inertia += 0.4 * vkk * rk**2 * np.eye(3) + vkk * (dk @ dk * np.eye(3) - np.outer(dk, dk))
    w, q = _principal(inertia)
    z3 = np.zeros(3)
    return MassProperties(vol, x, inertia, w, q, 0.0, z3, np.zeros((3, 3)), z3.copy(), "exact")


def _sobol(seed_seq: np.random.SeedSequence):
    rng = np.random.default_rng(seed_seq)
    try:
        return qmc.Sobol(d=3, scramble=True, rng=rng)
    except TypeError:  # scipy < 1.15
        return qmc.Sobol(d=3, scramble=True, seed=rng)


def mass_properties(template: ClumpTemplate, n_points: int = 2**20, seed: int = 0,
                    n_replicates: int = 16, exact_if_disjoint: bool = True) -> MassProperties:
    """Union volume, centroid and inertia (per unit density) of a clump template.

    Non-overlapping members (and a single sphere): exact parallel-axis sum, zero error.
    Otherwise: ``n_replicates`` independent scrambled-Sobol point sets (each 2^m points,
    m = ceil(log2(n_points / n_replicates))) fill the members' bounding box; each point
    inside any member is counted once.  Estimates use the pooled raw moments; the
    one-sigma errors are the standard deviation of the per-replicate estimates / sqrt(R).
    """
    if exact_if_disjoint and not members_overlap(template):
        return _exact_mass_properties(template)
    c, r = template.centres, template.radii
    lo = (c - r[:, None]).min(axis=0)
    hi = (c + r[:, None]).max(axis=0)
    ref = 0.5 * (lo + hi)
    vbox = float(np.prod(hi - lo))
    R = int(n_replicates)
    if R < 2:
        raise ValueError(f"n_replicates = {R} must be >= 2 to estimate an error")
    m = max(1, int(math.ceil(math.log2(max(n_points, 2 * R) / R))))
    n_each = 2**m
    cc = c - ref
    raw = np.empty((R, 1 + 3 + 9))  # V, S1, S2 (relative to ref)
    for i, ss in enumerate(np.random.SeedSequence(seed).spawn(R)):
        eng = _sobol(ss)
        p = qmc.scale(eng.random_base2(m), lo - ref, hi - ref)
        ins = inside_union(cc, r, p)
        q = p[ins]
        raw[i, 0] = ins.sum()
        raw[i, 1:4] = q.sum(axis=0)
        raw[i, 4:] = (q.T @ q).reshape(-1)
    raw *= vbox / n_each

    def derive(rw):
        v = rw[0]
        x = rw[1:4] / v
        j = rw[4:].reshape(3, 3) - v * np.outer(x, x)
        inert = _inertia_from_second_moment(j)
        return v, x, inert

    per = [derive(rw) for rw in raw]
    v, x, inert = derive(raw.mean(axis=0))
    w, qrot = _principal(inert)
    pv = np.array([p[0] for p in per])
    px = np.array([p[1] for p in per])
    pi_ = np.array([p[2] for p in per])
    pw = np.array([np.linalg.eigvalsh(0.5 * (a + a.T)) for a in pi_])
    se = lambda a: np.std(a, axis=0, ddof=1) / math.sqrt(R)  # noqa: E731
    return MassProperties(
        volume=float(v), centroid=x + ref, inertia=inert, principal_moments=w, rotation=qrot,
        volume_err=float(se(pv)), centroid_err=se(px), inertia_err=se(pi_), principal_moments_err=se(pw),
        method="sobol", n_points=R * n_each, n_replicates=R,
    )


def principal_template(template: ClumpTemplate, d_eq: float = 1.0, n_points: int = 2**20, seed: int = 0,
                       name: str | None = None):
    """Template moved to its union centroid, rotated to its principal frame and scaled
    so its union volume is pi d_eq^3 / 6.

    Returns (template, mass properties of the returned template).  The returned
    properties are the estimate of the input, transformed exactly (centroid 0,
    rotation = identity, principal moments ascending along x, y, z); their errors
    are those of the estimate, scaled.
    """
    mp = mass_properties(template, n_points=n_points, seed=seed)
    s = float(d_eq) / mp.d_eq
    out = template.transformed(scale=s, rotation=mp.rotation, origin=mp.centroid, name=name)
    q = mp.rotation
    ierr = np.sqrt((q.T**2) @ mp.inertia_err**2 @ (q**2))  # component errors, rotated (uncorrelated approx.)
    mp_out = MassProperties(
        volume=math.pi * float(d_eq) ** 3 / 6.0, centroid=np.zeros(3),
        inertia=np.diag(mp.principal_moments) * s**5, principal_moments=mp.principal_moments * s**5,
        rotation=np.eye(3), volume_err=mp.volume_err * s**3,
        centroid_err=np.abs(q.T) @ mp.centroid_err * s, inertia_err=ierr * s**5,
        principal_moments_err=mp.principal_moments_err * s**5, method=mp.method,
        n_points=mp.n_points, n_replicates=mp.n_replicates,
    )
    return out, mp_out


def scaled_mass_properties(mp: MassProperties, d: float, rho: float):
    """Mass and principal moments of a grain of diameter d and density rho.

    mp must describe a template normalised to d_eq = 1 (see :func:`principal_template`);
    the grain's positions and radii are the template's x d.  Returns
    (mass = rho V_hat d^3 [kg], principal moments = rho I_hat d^5 [kg m^2]) for d in m,
    rho in kg/m^3.
    """
    d = float(d)
    rho = float(rho)
    return rho * mp.volume * d**3, rho * mp.principal_moments * d**5


# --------------------------------------------------------------------------- shape metrics
def fibonacci_sphere(n: int) -> np.ndarray:
    """n quasi-uniform unit vectors (spherical Fibonacci lattice), shape (n, 3)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def enclosing_sphere(template: ClumpTemplate):
    """Smallest sphere enclosing all members: returns (centre (3,), diameter d_circ).

    Minimises the convex function f(x) = max_k(|x - c_k| + r_k): SLSQP on the epigraph
    form (min t s.t. t >= |x - c_k| + r_k), then Nelder-Mead restarts from the best point
    until f stops improving; d_circ = 2 min f.
    """
    c, r = template.centres, template.radii
    if template.n == 1:
        return c[0].copy(), 2.0 * float(r[0])
    f = lambda x: float(np.max(np.linalg.norm(c - x, axis=1) + r))  # noqa: E731
    x = (r[:, None] ** 3 * c).sum(axis=0) / (r**3).sum()
    best = f(x)
    scale = float(np.ptp(np.vstack([c - r[:, None], c + r[:, None]]), axis=0).max())
    cons = {"type": "ineq", "fun": lambda z: z[3] - np.linalg.norm(c - z[:3], axis=1) - r}
    res = minimize(lambda z: z[3], np.r_[x, best], jac=lambda z: np.array([0.0, 0.0, 0.0, 1.0]),
                   constraints=[cons], method="SLSQP", options=dict(ftol=1e-14 * scale, maxiter=500))
    if f(res.x[:3]) < best:
        x, best = res.x[:3].copy(), f(res.x[:3])
    step = 0.1 * scale
    for _ in range(20):
        simplex = np.vstack([x, x + step * np.eye(3)])
        res = minimize(f, x, method="Nelder-Mead",
                       options=dict(xatol=1e-13 * scale, fatol=1e-15 * scale, maxiter=20000,
                                    initial_simplex=simplex))
        if res.fun < best - 1e-15 * scale:
            x, best = res.x, float(res.fun)
        elif step < 1e-6 * scale:
            break
        step *= 0.1
    return x, 2.0 * best


@dataclass(frozen=True, eq=False)
class ShapeMetrics:
    """Shape descriptors of a clump (lengths in the template's unit; see dem.md §3.6).

    d_circ: smallest enclosing sphere diameter (the paper's d_clump); d_eq: volume-equivalent
    diameter; ci1 = V(d_circ sphere)/V_union; ci2 = V_hull/V_union, with V_hull from the
    convex hull of quasi-uniform points on the member surfaces (an inscribed polytope:
    it underestimates the true hull by at most ``hull_rel_bound``, relative, and ci2_err
    covers only the union-volume error); extents (3,) along the principal axes
    (ascending principal moments), aspect_ratio = max/min extent; feret_ratio =
    max/min caliper width over directions; member_d_over_dcirc (n,); overcount =
    sum of member volumes / V_union; inertia_over_m_dcirc2 = principal moments /
    (V_union d_circ^2); enclosing_centre_offset = |centre of enclosing sphere - centroid|.
    """

    d_circ: float
    d_eq: float
    ci1: float
    ci1_err: float
    ci2: float
    ci2_err: float
    hull_volume: float
    hull_rel_bound: float
    extents: np.ndarray
    aspect_ratio: float
    feret_max: float
    feret_min: float
    feret_ratio: float
    member_d_over_dcirc: np.ndarray
    overcount: float
    inertia_over_m_dcirc2: np.ndarray
    enclosing_centre_offset: float
    mass: MassProperties

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "mass"}


def _widths(c, r, u):
    """Caliper widths of the member union along unit directions u (m, 3)."""
    proj = u @ c.T  # (m, n)
    return (proj + r).max(axis=1) - (proj - r).min(axis=1)


def _refine_width(c, r, u0, sign):
    """Locally extremise the caliper width (sign=+1 max, -1 min) from direction u0."""
    def g(a):
        th, ph = a
        u = np.array([[math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)]])
        return -sign * float(_widths(c, r, u)[0])
    th0 = math.acos(max(-1.0, min(1.0, u0[2])))
    ph0 = math.atan2(u0[1], u0[0])
    res = minimize(g, [th0, ph0], method="Nelder-Mead", options=dict(xatol=1e-10, fatol=1e-14))
    return -sign * res.fun


def shape_metrics(template: ClumpTemplate, n_points: int = 2**20, seed: int = 0,
                  hull_points: int = 6000, n_directions: int = 20000) -> ShapeMetrics:
    """Measure the paper's shape descriptors of a template (dem.md §3.6 "How to verify").

    n_points: quasi-MC points for the union volume/inertia; hull_points (>= 2000):
    surface points per member for the convex hull; n_directions (>= 10^4): caliper
    directions (the extremes are then refined locally).
    """
    if hull_points < 2000 or n_directions < 10_000:
        raise ValueError(f"hull_points = {hull_points} (need >= 2000), n_directions = {n_directions} (need >= 10^4)")
    mp = mass_properties(template, n_points=n_points, seed=seed)
    c, r = template.centres, template.radii
    xc, d_circ = enclosing_sphere(template)
    v = mp.volume
    ci1 = math.pi * d_circ**3 / 6.0 / v
    ci1_err = ci1 * mp.volume_err / v

    # Convex hull of surface points: an inscribed polytope P.  Each member's point polytope
    # contains the ball of radius r_k (1 - eps), eps = 1 - inradius of the unit-sphere point
    # polytope, so K = conv(balls of radii r_k - delta) c P c H = K + delta B, delta = eps r_max.
    # Steiner: V(H) - V(K) <= delta S(H), and S(H) <= S(P + delta B) = S(P) + 2 delta M(P)
    # + 4 pi delta^2 with the mean-curvature integral M(P) <= M(ball d_circ) = 2 pi d_circ.
    u = fibonacci_sphere(hull_points)
    unit_hull = ConvexHull(u)
    eps = 1.0 + float(unit_hull.equations[:, 3].max())  # offsets are -distance from origin
    pts = (c[:, None, :] + r[:, None, None] * u[None, :, :]).reshape(-1, 3)
    hull = ConvexHull(pts)
    vh = float(hull.volume)
    delta = eps * float(r.max())
    area_upper = float(hull.area) + 4.0 * math.pi * delta * (d_circ + delta)
    hull_rel_bound = delta * area_upper / vh
    ci2 = vh / v
    ci2_err = ci2 * mp.volume_err / v

    # extents along principal axes
    axes = mp.rotation.T  # rows = principal axes, ascending moments
    ext = _widths(c, r, axes)
    ar = float(ext.max() / ext.min())

    # Feret (caliper) widths
    dirs = fibonacci_sphere(2 * n_directions)
    dirs = dirs[dirs[:, 2] >= 0.0]  # width(u) = width(-u)
    w = _widths(c, r, dirs)
    fmax = max(float(w.max()), _refine_width(c, r, dirs[np.argmax(w)], +1))
    fmin = min(float(w.min()), _refine_width(c, r, dirs[np.argmin(w)], -1))

    vsum = float((4.0 / 3.0 * math.pi * r**3).sum())
    return ShapeMetrics(
        d_circ=d_circ, d_eq=mp.d_eq, ci1=ci1, ci1_err=ci1_err, ci2=ci2, ci2_err=ci2_err,
        hull_volume=vh, hull_rel_bound=hull_rel_bound, extents=ext, aspect_ratio=ar,
        feret_max=fmax, feret_min=fmin, feret_ratio=fmax / fmin,
        member_d_over_dcirc=2.0 * r / d_circ, overcount=vsum / v,
        inertia_over_m_dcirc2=mp.principal_moments / (v * d_circ**2),
        enclosing_centre_offset=float(np.linalg.norm(xc - mp.centroid)), mass=mp,
    )


# --------------------------------------------------------------------------- shipped templates
def paper_template() -> ClumpTemplate:
    """The shipped 4-sphere grain of Grabowski et al. 2021 (dem.md §3.6 table, units of d_eq)."""
    return ClumpTemplate.from_toml(DATA_DIR / "clump_paper.toml")


def paper_prolate_template() -> ClumpTemplate:
    """The prolate alternative of dem.md §3.6 (units of D_c; normalise with principal_template)."""
    return ClumpTemplate.from_toml(DATA_DIR / "clump_paper_prolate.toml")
