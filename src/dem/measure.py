"""Measurements of the direct interface shear test (dem.md §5.5, §5.7 and §7).

Pure numpy/scipy: the functions take plain arrays (the engine passes them; tests build
synthetic ones).  SI units throughout (m, N, N m, Pa, rad); angles in degrees only where a
name ends in ``_deg``.

Conventions (dem.md §0):

* x is the shear direction (the box moves to +x), y the width (periodic, length D), z up;
  heights h = z are measured from the groove valleys (z = 0).
* Grain rotation omega = theta_y (rotation about +y, accumulated since the start of
  shearing), positive **clockwise** in the front view (x right, z up, seen from y < 0).
* Paper indices 1 -> x and 2 -> z: sigma11 = xx, sigma22 = zz, sigma12 = xz, sigma21 = zx.
* Dilation positive; stresses reported **compression positive**.
* Contacts (``dem.contacts.ContactSet``): for a sphere pair (i, j) the normal points from
  member i to member j and ``force`` is the force on j (i receives -force); for a wall
  contact the normal points from the wall into the sphere and ``w_force`` is the force on
  the sphere.  Contact points are global (not wrapped into the periodic cell), so every
  branch or lever vector is taken with the minimum image.
* Periodic lengths are passed as ``period = (Lx, Ly, Lz)`` with 0 meaning "not periodic";
  the shear box has ``(0, D, 0)``, the periodic-x mode ``(Lx, D, 0)``.

Functions taking a ``ContactSet`` (attribute access only, no engine import) end in ``_cs``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.spatial import cKDTree
from scipy.stats import qmc

# ---------------------------------------------------------------------------- helpers


def _period(period) -> np.ndarray:
    p = np.zeros(3) if period is None else np.asarray(period, float).reshape(3)
    if np.any(p < 0):
        raise ValueError(f"period must be >= 0 (0 = not periodic), got {p}")
    return p


def min_image(d, period=None) -> np.ndarray:
    """Minimum-image difference vectors ``d`` (..., 3): components in periodic directions
    are mapped into [-L/2, L/2)."""
    d = np.array(d, float)
    p = _period(period)
    for k in np.nonzero(p > 0)[0]:
        d[..., k] -= p[k] * np.floor(d[..., k] / p[k] + 0.5)
    return d


def _window(d, half, period_k) -> np.ndarray:
    """Half-open window -half <= d < half on min-image distances; all True when the window
    covers the whole period."""
    d = np.asarray(d, float)
    if period_k > 0 and 2.0 * half >= period_k * (1.0 - 1e-12):
        return np.ones(d.shape, bool)
    if period_k > 0:
        d = d - period_k * np.floor(d / period_k + 0.5)
    return (d >= -half) & (d < half)


# ------------------------------------------------------------- global measures (§5.5)


def phi_w_deg(T, N):
    """Mobilised wall friction angle phi_w = atan(T/N) [deg] (dem.md §5.5, paper §4.2).

    T: horizontal force driving the box (positive in the shear direction) [N];
    N: normal force on the top wall (> 0 in compression) [N].  Computed as atan2(T, N),
    identical to atan(T/N) for N > 0.
    """
    return np.degrees(np.arctan2(T, N))


def box_forces(w_wall, w_force, top: int, lateral: Sequence[int]) -> tuple[float, float]:
    """(T, N) from the wall contacts (dem.md §5.5).

    ``w_force`` is the force *on the spheres* from the walls, so the force of the grains on
    a wall is ``-w_force``.  T = -sum F_x(grain -> wall) over the top and lateral walls
    = +sum w_force_x (the force the box exerts on the grains, positive towards +x);
    N = sum F_z(grain -> top wall) = -sum w_force_z over the top wall (positive when the
    grains push the top wall up).
    """
    w_wall = np.asarray(w_wall)
    f = np.asarray(w_force, float).reshape(-1, 3)
    box = np.isin(w_wall, [top, *lateral])
    T = float(f[box, 0].sum())
    N = float(-f[w_wall == top, 2].sum())
    return T, N


def box_forces_from_wall_loads(wall_force, top: int, lateral: Sequence[int]) -> tuple[float, float]:
    """(T, N) from the resultant force of the grains *on* each wall, ``wall_force (Nw, 3)``:
    T = -sum F_x over the top and lateral walls, N = F_z on the top wall (dem.md §5.5)."""
    F = np.asarray(wall_force, float).reshape(-1, 3)
    return float(-F[[top, *lateral], 0].sum()), float(F[top, 2])


def volumetric_strain(z_top, z_top0, h_g):
    """eps_v = (z_top - z_top0)/(z_top0 - h_g/2), dilation positive (dem.md §5.5 [A]).

    The reference height z_top0 - h_g/2 is the mean sand height above the saw-tooth (the
    teeth fill half of the layer 0 < z < h_g); the lateral area is constant.
    """
    return (np.asarray(z_top, float) - z_top0) / (z_top0 - 0.5 * h_g)


def normal_stress_error(N, sigma_n: float, area: float):
    """Relative error of the servo, (N - sigma_n area)/(sigma_n area) (dem.md §5.4)."""
    return (np.asarray(N, float) - sigma_n * area) / (sigma_n * area)


def inertial_number(shear_rate, d50: float, rho: float, p: float):
    """I = gamma_dot d50 sqrt(rho/p) (dem.md §4.4); shear_rate [1/s], rho [kg/m^3], p [Pa]."""
    return np.asarray(shear_rate, float) * d50 * math.sqrt(rho / p)


def moving_average(u, y, window: float) -> np.ndarray:
    """Centred moving average of y(u) over a window of width ``window`` in u.

    Sample k is the mean of all samples with |u_j - u_k| <= window/2 (u non-decreasing; the
    window is truncated at the ends).  Works for non-uniform sampling.
    """
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    if u.shape != y.shape or u.ndim != 1:
        raise ValueError("u and y must be 1-D arrays of the same length")
    if np.any(np.diff(u) < 0):
        raise ValueError("u must be non-decreasing")
    c = np.concatenate([[0.0], np.cumsum(y)])
    lo = np.searchsorted(u, u - 0.5 * window, side="left")
    hi = np.searchsorted(u, u + 0.5 * window, side="right")
    return (c[hi] - c[lo]) / (hi - lo)


def residual_mean(u, y, lo: float, hi: float) -> tuple[float, float, int]:
    """(mean, standard deviation, count) of y over samples with lo <= u <= hi (nan if none)."""
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    sel = (u >= lo) & (u <= hi) & np.isfinite(y)
    n = int(sel.sum())
    if n == 0:
        return math.nan, math.nan, 0
    return float(y[sel].mean()), float(y[sel].std()), n


@dataclass(frozen=True)
class PeakResidual:
    peak: float           #: maximum of the moving average
    u_peak: float         #: u at the peak [m]
    residual: float       #: mean over the residual range (nan if no sample there)
    residual_std: float   #: standard deviation over the residual range
    n_residual: int       #: samples in the residual range


def peak_and_residual(u_x, phi, window: float = 1e-4,
                      residual: tuple[float, float] = (6.5e-3, 7.5e-3)) -> PeakResidual:
    """Peak of the moving average of phi(u_x) over ``window`` (default 0.1 mm) and the mean
    over ``residual`` = (lo, hi) in u_x (default 6.5-7.5 mm) (dem.md §5.5 [A])."""
    s = moving_average(u_x, phi, window)
    k = int(np.nanargmax(s))
    m, sd, n = residual_mean(u_x, phi, *residual)
    return PeakResidual(float(s[k]), float(np.asarray(u_x, float)[k]), m, sd, n)


# ------------------------------------------------------------- void ratio (§5.7)


def void_ratio_box(V_box: float, grain_union_volumes) -> float:
    """e = (V_box - V_s)/V_s with V_s = sum of the grains' *union* volumes (dem.md §5.7)."""
    Vs = float(np.sum(grain_union_volumes))
    return (V_box - Vs) / Vs


def box_volume(x_left: float, x_right: float, D: float, z_top: float, h_g: float = 0.0,
               z_wall: Callable | None = None, n: int = 200001) -> float:
    """Sand-filled box volume (dem.md §5.7).

    Without ``z_wall``: D (x_right - x_left)(z_top - h_g/2), exact for an integer number of
    teeth.  With ``z_wall(x)`` (wall surface height): D * integral of z_top - z_wall(x) over
    [x_left, x_right] (trapezoid rule on ``n`` points).
    """
    if z_wall is None:
        return D * (x_right - x_left) * (z_top - 0.5 * h_g)
    x = np.linspace(x_left, x_right, n)
    return D * float(np.trapezoid(z_top - np.asarray(z_wall(x), float), x))


# ----------------------------------------------------------- averaging cells (§7.1)


@dataclass(frozen=True)
class Cells:
    """A column of box-shaped averaging cells: centres (n, 3), edge lengths ``size`` (3,),
    periodic lengths ``period`` (3,; 0 = none).  A point P is in cell k when, for each axis,
    -size/2 <= minimage(P - centre) < size/2 (half-open, so abutting cells do not share
    grains); a cell at least one period wide contains every point along that axis."""
    centres: np.ndarray
    size: np.ndarray
    period: np.ndarray

    @property
    def z(self) -> np.ndarray:
        return self.centres[:, 2]

    @property
    def volume(self) -> float:
        return float(np.prod(self.size))

    def __len__(self) -> int:
        return len(self.centres)

    def contains(self, k: int, P) -> np.ndarray:
        """Boolean mask of the points P (N, 3) inside cell k."""
        P = np.asarray(P, float).reshape(-1, 3)
        d = P - self.centres[k]
        m = np.ones(len(P), bool)
        for a in range(3):
            m &= _window(d[:, a], 0.5 * self.size[a], self.period[a])
        return m


def profile_cells(x_mid: float, y_mid: float, D: float, d50: float, z_max: float,
                  cell: tuple = (5, None, 1), step: float | None = None,
                  Lx: float | None = None) -> Cells:
    """Cells of the profiles across the height (dem.md §7.1, paper Figs 14, 17, 21, 22).

    ``cell`` = edge lengths in d50 (x, y, z); y = None means the full periodic width D
    (the default, allowed because y is periodic), a number n gives n d50 centred at y_mid
    with periodic wrap.  z-centres at (k + 1/2) step (step = d50 by default) from the
    groove valleys z = 0 while (k + 1/2) step < z_max.  ``Lx`` makes x periodic (minimum
    image; periodic-x mode).
    """
    step = d50 if step is None else step
    sx = cell[0] * d50
    sy = D if cell[1] is None else cell[1] * d50
    sz = cell[2] * d50
    nz = max(0, int(math.ceil(z_max / step - 0.5 - 1e-12)))
    z = (np.arange(nz) + 0.5) * step
    centres = np.column_stack([np.full(nz, x_mid), np.full(nz, y_mid), z])
    return Cells(centres, np.array([sx, sy, sz]), _period((Lx or 0.0, D, 0.0)))


@dataclass(frozen=True)
class Profile:
    z: np.ndarray       #: cell centres [m]
    mean: np.ndarray    #: (n,) or (n, k) unweighted mean over grains in the cell; nan if empty
    count: np.ndarray   #: grains per cell


def cell_mean(cells: Cells, X, values) -> Profile:
    """Unweighted arithmetic mean of ``values`` over the grains whose centre X lies in each
    cell (dem.md §7.1: "centres of spheres considered independently of their diameter")."""
    X = np.asarray(X, float).reshape(-1, 3)
    v = np.asarray(values, float)
    if len(v) != len(X):
        raise ValueError(f"values has {len(v)} rows for {len(X)} grains")
    mean = np.full((len(cells),) + v.shape[1:], np.nan)
    count = np.zeros(len(cells), int)
    for k in range(len(cells)):
        m = cells.contains(k, X)
        count[k] = int(m.sum())
        if count[k]:
            mean[k] = v[m].mean(axis=0)
    return Profile(cells.z.copy(), mean, count)


def height_profile(X, values, x_mid: float, y_mid: float, D: float, d50: float, z_max: float,
                   cell: tuple = (5, None, 1), Lx: float | None = None) -> Profile:
    """Profile of per-grain ``values`` across the height at mid-length (dem.md §7.1): cells
    5 d50 (x) x D (y) x 1 d50 (z) moved by d50, see :func:`profile_cells` and
    :func:`cell_mean`."""
    return cell_mean(profile_cells(x_mid, y_mid, D, d50, z_max, cell, Lx=Lx), X, values)


def shear_zone_thickness(h, omega, frac: float = 0.05) -> float:
    """Shear-zone thickness t_s by the paper's rule (dem.md §7.3) [m, from h = 0].

    omega_max = max omega(h) (signed, clockwise positive); t_s is the smallest h above the
    location of omega_max where omega <= frac * omega_max, linearly interpolated between the
    neighbouring cell centres.  NaN cells are skipped.  Returns nan when omega_max <= 0 or
    the threshold is never reached.
    """
    h = np.asarray(h, float)
    w = np.asarray(omega, float)
    ok = np.isfinite(w) & np.isfinite(h)
    h, w = h[ok], w[ok]
    if w.size == 0:
        return math.nan
    i = int(np.argmax(w))
    thr = frac * w[i]
    if not w[i] > 0:
        return math.nan
    below = np.nonzero(w[i + 1:] <= thr)[0]
    if below.size == 0:
        return math.nan
    b = i + 1 + int(below[0])
    a = b - 1
    return float(h[a] + (w[a] - thr) / (w[a] - w[b]) * (h[b] - h[a]))


# ------------------------------------------------------ interface slip and rotation (§7.4)


def interface_set(X, body, w_member, w_wall, bottom, x_mid: float, d50: float,
                  half_width: float = 2.5, Lx: float | None = None) -> np.ndarray:
    """Sorted ids of the grains with at least one member touching a ``bottom`` wall and with
    centre x in x_mid +- half_width d50 (minimum image when ``Lx`` is given) (dem.md §7.4)."""
    X = np.asarray(X, float).reshape(-1, 3)
    body = np.asarray(body)
    wm = np.asarray(w_member, int)
    on = np.isin(np.asarray(w_wall), np.atleast_1d(bottom))
    g = np.unique(body[wm[on]])
    dx = X[g, 0] - x_mid
    return g[_window(dx, half_width * d50, Lx or 0.0)]


def slip_and_B(u_x_grains, u_box: float) -> tuple[float, float]:
    """(u, B): u = mean x-displacement of the interface grains [m], B = u/u_box (dem.md §7.4).
    nan for an empty set or u_box = 0."""
    u = np.asarray(u_x_grains, float)
    s = float(u.mean()) if u.size else math.nan
    return s, (s / u_box if u_box != 0 else math.nan)


def rotation_and_A(omega_grains, slip: float, d50: float) -> tuple[float, float | None]:
    """(omega, A): omega = mean rotation theta_y of the interface grains [rad, clockwise +],
    A = omega d50 / u (dem.md §7.4); A is None when u = 0 or not finite."""
    w = np.asarray(omega_grains, float)
    om = float(w.mean()) if w.size else math.nan
    if slip == 0 or not math.isfinite(slip) or not math.isfinite(om):
        return om, None
    return om, om * d50 / slip


def rotation_slip_ratio(omega, u, d50: float) -> np.ndarray:
    """A(h) = omega(h) d50 / u_x(h) elementwise, e.g. on profiles (dem.md §7.4, paper Fig. 17);
    nan where u = 0 or either value is nan."""
    w = np.asarray(omega, float)
    u = np.asarray(u, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(u != 0, w * d50 / np.where(u != 0, u, 1.0), np.nan)


# ------------------------------------------------------ interface forces (§7.5)


@dataclass(frozen=True)
class InterfaceForces:
    n: float          #: n' = sum f_z of the wall on the grains [N] (upward positive)
    t: float          #: t' = -sum f_x [N], positive when resisting the shear (+x) motion
    m: float          #: m' = sum [(c - X_p) x f + M]_y [N m], clockwise positive
    C: float | None   #: t' d50 / m' (None when m' = 0)
    count: int        #: contacts in the window


def wall_contact_window(w_wall, w_point, bottom, x_mid: float, y_mid: float, D: float,
                        d50: float, half_width: float = 2.5, full_width: bool = False,
                        Lx: float | None = None) -> np.ndarray:
    """Mask of the ``bottom`` wall contacts whose point lies in x_mid +- half_width d50 and
    (unless ``full_width``) y_mid +- half_width d50, periodic in y with D and in x with
    ``Lx`` (the paper's 5 d50 x 5 d50 area, Fig. 23)."""
    c = np.asarray(w_point, float).reshape(-1, 3)
    on = np.isin(np.asarray(w_wall), np.atleast_1d(bottom))
    on &= _window(c[:, 0] - x_mid, half_width * d50, Lx or 0.0)
    if not full_width:
        on &= _window(c[:, 1] - y_mid, half_width * d50, D)
    return on


def interface_forces(X, body, w_member, w_wall, w_force, w_point, bottom, x_mid: float,
                     y_mid: float, D: float, d50: float, w_moment=None, half_width: float = 2.5,
                     full_width: bool = False, Lx: float | None = None) -> InterfaceForces:
    """Interface grain forces n', t' and moment m' on the grooves, and C (dem.md §7.5, paper
    Figs 23-24).

    Contacts: the ``bottom`` wall contacts whose point c lies in x_mid +- half_width d50 and
    y_mid +- half_width d50 (periodic in y with period D, and in x with ``Lx``; all of y
    when ``full_width``).  f = force of the wall on the grain, X_p = the touching grain's
    centre, lever c - X_p by minimum image, M = rolling contact moment on the grain.
    Global axes, signs kept: n' = sum f_z, t' = -sum f_x, m' = sum [(c - X_p) x f + M]_y
    (y component, clockwise positive in the front view), C = t' d50/m'.
    """
    X = np.asarray(X, float).reshape(-1, 3)
    body = np.asarray(body)
    wm = np.asarray(w_member, int)
    f = np.asarray(w_force, float).reshape(-1, 3)
    c = np.asarray(w_point, float).reshape(-1, 3)
    on = wall_contact_window(w_wall, c, bottom, x_mid, y_mid, D, d50, half_width, full_width, Lx)
    f, c, g = f[on], c[on], body[wm[on]]
    r = min_image(c - X[g], (Lx or 0.0, D, 0.0))
    my = r[:, 2] * f[:, 0] - r[:, 0] * f[:, 2]
    if w_moment is not None:
        my = my + np.asarray(w_moment, float).reshape(-1, 3)[on, 1]
    n, t, m = float(f[:, 2].sum()), float(-f[:, 0].sum()), float(my.sum())
    return InterfaceForces(n, t, m, (t * d50 / m) if m != 0 else None, int(on.sum()))


def interface_forces_cs(cs, X, body, bottom, x_mid, y_mid, D, d50, **kw) -> InterfaceForces:
    """:func:`interface_forces` from a ``ContactSet``."""
    return interface_forces(X, body, cs.w_member, cs.w_wall, cs.w_force, cs.w_point, bottom,
                            x_mid, y_mid, D, d50, w_moment=cs.w_moment, **kw)


def box_forces_cs(cs, top: int, lateral: Sequence[int]) -> tuple[float, float]:
    """:func:`box_forces` from a ``ContactSet``."""
    return box_forces(cs.w_wall, cs.w_force, top, lateral)


#: a rigid plate on a support that takes no tension presses along its whole length only
#: while its resultant lies in the middle third, |e| <= L/6 (the kern of a rectangle)
MIDDLE_THIRD = 1.0 / 6.0


def plate_load_eccentricity(w_wall, w_point, w_force, plate: int, x_centre: float,
                            length: float) -> float:
    """e/L of the normal load on a horizontal plate (the shear box's top plate): e = the
    x of the resultant of the grains' vertical forces on it, sum |f_z| x_c / sum |f_z|
    over its contacts, minus the plate's centre ``x_centre`` [m]; L = ``length`` [m].
    e > 0: the load sits towards +x (the front of the moving box).  NaN without contacts.

    Why: in a box sheared by its lateral walls, the push of the rear wall at a height above
    the bottom wall's shear force is a couple, balanced by moving the vertical load towards
    the rear; once |e|/L > :data:`MIDDLE_THIRD` the plate no longer presses along the whole
    length and the mid-length sand carries a fraction of sigma_n (docs/shear_box.md)."""
    sel = np.asarray(w_wall) == plate
    fz = np.abs(np.asarray(w_force, float).reshape(-1, 3)[sel, 2])
    F = float(fz.sum())
    if F <= 0.0:
        return float("nan")
    xc = np.asarray(w_point, float).reshape(-1, 3)[sel, 0]
    return (float((fz * xc).sum()) / F - x_centre) / length


# ------------------------------------------------------ stress, paper eq 6 (§7.6)


def grain_stress_sums(n_grains: int, X, body, i, j, force, point, w_member=None, w_force=None,
                      w_point=None, xm=None, period=None,
                      branch_origin: str = "grain_centre") -> np.ndarray:
    """Per-grain sums S_p = sum_{c in p} x^{pc} (outer) f^{pc}, shape (n_grains, 3, 3),
    index order [i = branch, j = force] as in paper eq 6 (raw sign: tension positive).

    Sphere pairs: the grain of j receives +force, the grain of i -force, both at ``point``;
    wall contacts add ``w_force`` at ``w_point`` to the grain of ``w_member``.  Branch
    x^{pc} = c - X_p (``branch_origin="grain_centre"``, default) or c - x_m, the centre of
    the touching member sphere (``"member_centre"``, needs ``xm``), minimum image with
    ``period``.
    """
    if branch_origin not in ("grain_centre", "member_centre"):
        raise ValueError(f"branch_origin must be 'grain_centre' or 'member_centre', "
                         f"got {branch_origin!r}")
    X = np.asarray(X, float).reshape(-1, 3)
    body = np.asarray(body, int)
    i, j = np.asarray(i, int), np.asarray(j, int)
    F = np.asarray(force, float).reshape(-1, 3)
    c = np.asarray(point, float).reshape(-1, 3)
    mem = [j, i]
    pts = [c, c]
    frc = [F, -F]
    if w_member is not None and len(w_member):
        mem.append(np.asarray(w_member, int))
        pts.append(np.asarray(w_point, float).reshape(-1, 3))
        frc.append(np.asarray(w_force, float).reshape(-1, 3))
    mem = np.concatenate(mem)
    pts = np.concatenate(pts)
    frc = np.concatenate(frc)
    if branch_origin == "grain_centre":
        origin = X[body[mem]]
    else:
        if xm is None:
            raise ValueError("branch_origin='member_centre' needs the member positions xm")
        origin = np.asarray(xm, float).reshape(-1, 3)[mem]
    x = min_image(pts - origin, period)
    g = body[mem]
    S = np.empty((n_grains, 3, 3))
    for a in range(3):
        for b in range(3):
            S[:, a, b] = np.bincount(g, x[:, a] * frc[:, b], minlength=n_grains)
    return S


def grain_stress_sums_cs(cs, n_grains, X, body, xm=None, period=None,
                         branch_origin="grain_centre", walls: bool = True) -> np.ndarray:
    """:func:`grain_stress_sums` from a ``ContactSet`` (wall contacts included by default)."""
    w = (cs.w_member, cs.w_force, cs.w_point) if walls else (None, None, None)
    return grain_stress_sums(n_grains, X, body, cs.i, cs.j, cs.force, cs.point, *w, xm=xm,
                             period=period, branch_origin=branch_origin)


def eq6_stress(S, V: float, grains=None) -> np.ndarray:
    """Paper eq 6 (Love-Weber) stress of a cell, **compression positive** [Pa], (3, 3) with
    index order [branch, force]: -(1/V) sum_{p in grains} S_p (S from
    :func:`grain_stress_sums`; all grains when ``grains`` is None)."""
    S = np.asarray(S, float)
    sel = S if grains is None else S[grains]
    return -sel.sum(axis=0) / V


def eq6_stress_profile(cells: Cells, X, S) -> tuple[np.ndarray, np.ndarray]:
    """(sigma (n, 3, 3), count (n,)): :func:`eq6_stress` over the grains whose centre lies in
    each cell, V = the cell volume (dem.md §7.6; compression positive)."""
    X = np.asarray(X, float).reshape(-1, 3)
    sig = np.zeros((len(cells), 3, 3))
    cnt = np.zeros(len(cells), int)
    for k in range(len(cells)):
        m = cells.contains(k, X)
        cnt[k] = int(m.sum())
        sig[k] = eq6_stress(S, cells.volume, m)
    return sig, cnt


def paper_stress_components(sig) -> dict:
    """The paper's sigma11, sigma22, sigma12, sigma21 = our xx, zz, xz, zx (index order
    [branch, force]; sigma21 = zx is the wall shear stress), from (..., 3, 3)."""
    s = np.asarray(sig, float)
    return {"sigma11": s[..., 0, 0], "sigma22": s[..., 2, 2], "sigma12": s[..., 0, 2],
            "sigma21": s[..., 2, 0]}


# ------------------------------------------------------ void ratio per cell (§7.2)


@dataclass(frozen=True)
class CellVoid:
    e: float        #: (V_cell - V_out - V_solid)/V_solid (nan when V_solid = 0)
    V_cell: float   #: cell volume [m^3]
    V_out: float    #: wall (below z_wall) and above-ceiling part of the cell [m^3]
    V_solid: float  #: union of member spheres inside the cell, outside the wall [m^3]
    e_err: float    #: binomial (plain Monte Carlo) standard error of e; an upper estimate
    #: for Sobol points, a rough one for the grid


def _sample_points(size, method: str, n_points: int, spacing: float | None, seed) -> np.ndarray:
    """Offsets (n, 3) of sample points in a cell of edge lengths ``size`` centred at 0."""
    if method == "sobol":
        m = int(math.ceil(math.log2(max(n_points, 2))))
        u = qmc.Sobol(d=3, scramble=True, seed=seed).random_base2(m)
    elif method == "grid":
        if spacing is None or spacing <= 0:
            raise ValueError("method='grid' needs a positive spacing")
        axes = [(np.arange(k) + 0.5) / k for k in np.ceil(size / spacing).astype(int)]
        u = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    else:
        raise ValueError(f"method must be 'sobol' or 'grid', got {method!r}")
    return (u - 0.5) * size


def void_ratio_cells(cells: Cells, xm, rm, z_wall: Callable | None = None,
                     z_ceiling: float | None = None, method: str = "sobol",
                     n_points: int = 2 ** 16, spacing: float | None = None,
                     seed: int = 0) -> list[CellVoid]:
    """Void ratio per cell by point sampling of the union of member spheres (dem.md §7.2).

    e_cell = (V_cell - V_out - V_solid)/V_solid with V_out the points below the wall surface
    ``z_wall(x)`` (global x; the teeth) or above ``z_ceiling`` (the top wall), and V_solid
    the points inside any member sphere (xm, rm) and not in V_out.  Sampling: scrambled
    Sobol points (``n_points``, rounded up to a power of 2, the same set in every cell) or a
    regular grid of ``spacing`` (default r_min/3).  Members are taken with their periodic
    images.  A regular grid aliases with regular packings (a simple cubic lattice aligned with
    an r/3 grid reads e 0.59 instead of 0.91), so Sobol is the default; its error is about
    ``e_err`` or less (e_err = 0.007 at e ~ 0.9 with 2^16 points).  The point-in-union test
    is one nearest-neighbour query of a cKDTree in 4-D: a sphere (c, r) becomes the point
    (c, sqrt(R^2 - r^2)), R = max r, so a sample p is in the union iff its nearest 4-D
    distance to (p, 0) is < R.
    """
    xm = np.asarray(xm, float).reshape(-1, 3)
    rm = np.asarray(rm, float)
    if method == "grid" and spacing is None:
        spacing = float(rm.min()) / 3.0
    off = _sample_points(cells.size, method, n_points, spacing, seed)
    R = float(rm.max()) if rm.size else 0.0
    out = []
    for k in range(len(cells)):
        c0 = cells.centres[k]
        pts = c0 + off
        ex = np.zeros(len(pts), bool)
        if z_wall is not None:
            ex |= pts[:, 2] < np.asarray(z_wall(pts[:, 0]), float)
        if z_ceiling is not None:
            ex |= pts[:, 2] > z_ceiling
        solid = np.zeros(len(pts), bool)
        if rm.size:
            cen = min_image(xm - c0, cells.period)
            pre = np.all((np.abs(cen) <= 0.5 * cells.size + rm[:, None]) | (cells.period > 0),
                         axis=1)
            cen, rad = cen[pre], rm[pre]
            for a in np.nonzero(cells.period > 0)[0]:      # periodic images -L, 0, +L
                sh = np.zeros(3)
                sh[a] = cells.period[a]
                cen = np.concatenate([cen - sh, cen, cen + sh])
                rad = np.concatenate([rad, rad, rad])
            near = np.all(np.abs(cen) <= 0.5 * cells.size + rad[:, None], axis=1)
            cen, rad = cen[near], rad[near]
            if len(rad):
                tree = cKDTree(np.column_stack([cen, np.sqrt(np.maximum(R * R - rad * rad, 0))]))
                dist, _ = tree.query(np.column_stack([off, np.zeros(len(off))]), k=1,
                                     distance_upper_bound=R)
                solid = dist < R
        solid &= ~ex
        V = cells.volume
        n = len(pts)
        Vo, Vs = V * ex.sum() / n, V * solid.sum() / n
        fs = solid.sum() / n
        # e = (1 - f_o)/f_s - 1: sd(e) ~ (1 - f_o) sd(f_s)/f_s^2, sd(f_s) = sqrt(f_s(1-f_s)/n)
        err = (1 - Vo / V) * math.sqrt(fs * (1 - fs) / n) / fs ** 2 if fs > 0 else math.nan
        out.append(CellVoid((V - Vo - Vs) / Vs if Vs > 0 else math.nan, V, Vo, Vs, err))
    return out


def core_void_ratio(lo, hi, xm, rm, margin, n_points: int = 2 ** 16,
                    period=(0.0, 0.0, 0.0)) -> float:
    """Void ratio of the core of a walled box [lo, hi] (m), the box shrunk by ``margin`` (m;
    a number, or one per axis: 0 along a periodic axis) on every side, by point sampling of
    the union of member spheres (:func:`void_ratio_cells`, periodic images along the axes
    with ``period`` > 0).

    Next to a flat wall the packing is looser (the grains cannot interpenetrate it): in the
    quick triaxial cube (10 d50) the whole-box e of the clumps is 0.54 where the core at
    1 d50 off the walls is 0.46 (the wall layer weighs less in larger specimens)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    margin = np.broadcast_to(np.asarray(margin, float), (3,))
    size = hi - lo - 2.0 * margin
    if not (np.all(margin >= 0) and np.all(size > 0)):
        raise ValueError(f"margin {tuple(margin)} m leaves no core in a {tuple(hi - lo)} m box")
    cells = Cells(np.array([0.5 * (lo + hi)]), size, np.asarray(period, float))
    return float(void_ratio_cells(cells, xm, rm, n_points=n_points)[0].e)


# ------------------------------------------------------ coordination number (§7.7)


@dataclass(frozen=True)
class Coordination:
    Z: float               #: member-level contacts per grain (wall contacts included)
    Z_nb: float            #: distinct neighbouring grains per grain
    n_grains: int          #: grains counted
    contacts: np.ndarray   #: contacts of every grain (all grains)
    neighbours: np.ndarray  #: distinct neighbouring grains of every grain (all grains)


def coordination(n_grains: int, body, i, j, w_member=None, X=None, x_bounds=None,
                 z_bounds=None, margin: float = 0.0) -> Coordination:
    """Coordination numbers, YADE style (dem.md §7.7).

    Every member-level contact counts for its grain (two clumps touching through two member
    pairs count twice; pairs inside one grain are ignored); each wall contact counts for its
    grain.  Z = sum n_c / N over the counted grains; Z_nb = mean number of distinct
    neighbouring *grains* (walls not counted).  Grains with centre X within ``margin`` of
    the given ``x_bounds`` = (lo, hi) or ``z_bounds`` are excluded (e.g. margin = 2 d50 and
    the lateral walls).
    """
    body = np.asarray(body, int)
    bi, bj = body[np.asarray(i, int)], body[np.asarray(j, int)]
    keep = bi != bj
    bi, bj = bi[keep], bj[keep]
    nc = np.bincount(bi, minlength=n_grains) + np.bincount(bj, minlength=n_grains)
    if w_member is not None and len(w_member):
        nc = nc + np.bincount(body[np.asarray(w_member, int)], minlength=n_grains)
    pairs = np.unique(np.column_stack([np.minimum(bi, bj), np.maximum(bi, bj)]), axis=0)
    nn = (np.bincount(pairs[:, 0], minlength=n_grains)
          + np.bincount(pairs[:, 1], minlength=n_grains)) if len(pairs) else np.zeros(n_grains, int)
    sel = np.ones(n_grains, bool)
    for axis, b in ((0, x_bounds), (2, z_bounds)):
        if b is not None:
            if X is None:
                raise ValueError("bounds need the grain centres X")
            x = np.asarray(X, float).reshape(-1, 3)[:, axis]
            sel &= (x >= b[0] + margin) & (x <= b[1] - margin)
    N = int(sel.sum())
    Z = float(nc[sel].sum() / N) if N else math.nan
    Znb = float(nn[sel].sum() / N) if N else math.nan
    return Coordination(Z, Znb, N, nc, nn)


def coordination_cs(cs, n_grains, body, walls: bool = True, **kw) -> Coordination:
    """:func:`coordination` from a ``ContactSet``."""
    return coordination(n_grains, body, cs.i, cs.j, cs.w_member if walls else None, **kw)


# ------------------------------------------------------ polar force distribution (§7.8)


@dataclass(frozen=True)
class PolarDistribution:
    edges_deg: np.ndarray    #: bin edges in [0, 180]
    centres_deg: np.ndarray
    mean_fn: np.ndarray      #: mean |F_n| per bin [N] (nan in empty bins)
    count: np.ndarray
    major_deg: float         #: major principal direction of chi in the x-z plane, [0, 180)
    chi: np.ndarray          #: 2x2 force-weighted fabric [[xx, xz], [zx, zz]]


def polar_force_distribution(normals, fn, bins: int = 18) -> PolarDistribution:
    """Polar distribution of the mean normal contact force (dem.md §7.8, paper Fig. 19).

    Orientation theta = atan2(n_z, n_x) folded into [0, 180) deg (angle to the horizontal,
    counter-clockwise in the front view; n and -n equivalent); mean |F_n| in ``bins`` equal
    bins (18 = 10 deg); the major principal direction of chi = sum |F_n| n (x) n / sum |F_n|
    restricted to x-z.
    """
    n = np.asarray(normals, float).reshape(-1, 3)
    f = np.abs(np.asarray(fn, float))
    th = np.mod(np.degrees(np.arctan2(n[:, 2], n[:, 0])), 180.0)
    th[th >= 180.0] = 0.0
    edges = np.linspace(0.0, 180.0, bins + 1)
    k = np.minimum((th / (180.0 / bins)).astype(int), bins - 1)
    cnt = np.bincount(k, minlength=bins)
    tot = np.bincount(k, f, minlength=bins)
    mean = np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)
    nxz = n[:, [0, 2]]
    chi = np.einsum("c,ca,cb->ab", f, nxz, nxz) / f.sum() if f.sum() > 0 else np.zeros((2, 2))
    wv, vv = np.linalg.eigh(chi)
    v = vv[:, -1]
    major = float(np.mod(np.degrees(np.arctan2(v[1], v[0])), 180.0))
    return PolarDistribution(edges, 0.5 * (edges[1:] + edges[:-1]), mean, cnt,
                             major if major < 180.0 else 0.0, chi)


def polar_force_distribution_cs(cs, bins: int = 18) -> PolarDistribution:
    """:func:`polar_force_distribution` over the grain-grain contacts of a ``ContactSet``
    (pairs inside one clump do not occur in a ContactSet)."""
    return polar_force_distribution(cs.normal, cs.fn, bins)
