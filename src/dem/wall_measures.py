"""Measures at the bottom wall that the paper defines in words and that admit several
readings: the readings of m' and C (paper section 4.2, Figs 23-24), whether the shear zone
is attached to the wall (Fig. 13), the slip threshold below which A is not resolvable
(Table 3), and YADE's mechanical coordination number (Fig. 20).  Plain numpy on arrays or a
``ContactSet``, like :mod:`dem.measure` (docs/measurements.md, "Readings of the paper").

SI units; x the shear direction, z up from the groove valleys; omega = theta_y clockwise
positive in the front view; f is the force of the wall on the grain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import quat
from .measure import min_image, wall_contact_window

__all__ = ["C_AVERAGES", "C_MOMENTS", "C_LEVERS", "C_DEFAULT", "c_variant_names",
           "moment_readings", "combine_readings", "ShearZone", "shear_zone",
           "ATTACH_GAP_D50", "SLIDING_B", "SLIP_RESOLVABLE_D50", "resolvable_A", "slides",
           "zone_state", "mechanical_coordination", "OMEGA_READINGS", "OMEGA_DEFAULT",
           "omega_readings"]

#: the readings of "the moments were evaluated by multiplying the tangential and normal
#: contact forces by their distance from the gravity centres" (P section 4.2):
#: sum: C = sum t d50 / sum m (signed sums over the contacts of the window);
#: abs: C = sum |t_p| d50 / sum |m_p| (magnitudes per grain p, then summed);
#: median: the median over grains of t_p d50 / m_p
C_AVERAGES = ("sum", "abs", "median")
#: force: the moment of the contact forces only; total: plus the rolling contact moment
C_MOMENTS = ("force", "total")
#: grain: lever from the grain's (clump's) centre of mass; member: from the touching
#: member sphere's centre (the same for spheres)
C_LEVERS = ("grain", "member")
#: the reading written as C (chosen from the evidence in docs/measurements.md)
C_DEFAULT = "sum.total.grain"

#: the zone is attached when its lower edge (omega down to 5 % of its maximum below the
#: maximum) lies within this many d50 above the tooth tips: a d_max = 1.5 d50 grain layer
#: plus half a 1 d50 profile cell
ATTACH_GAP_D50 = 2.0
#: B at or above this: the specimen slides on the wall as a block and its rotation profile
#: is grain rattling (+-0.03 rad at R_n = 0.01 in the ci preset, peak anywhere): no zone
SLIDING_B = 0.95
#: A = omega d50/u is reported only where the mean wall slip is at least this many d50:
#: below it the slip is the grains' rattling in their grooves, not sliding (at R_n = 1 a
#: slip of 0.001 u_x = 7 um gave A = 0.89 and, one seed later, -0.74)
SLIP_RESOLVABLE_D50 = 0.1


def c_variant_names() -> list[str]:
    """Every reading as "average.moment.lever", e.g. "sum.total.grain"."""
    return [f"{a}.{m}.{l}" for a in C_AVERAGES for m in C_MOMENTS for l in C_LEVERS]


def moment_readings(X, xm, body, w_member, w_wall, w_force, w_point, w_moment, bottom,
                    x_mid: float, y_mid: float, D: float, d50: float, half_width: float = 2.5,
                    full_width: bool = False, Lx: float | None = None) -> dict:
    """Per-reading sums of one state: {name: {"t", "m", "abs_t", "abs_m", "median_C",
    "grains"}} over the bottom-wall contacts with points in x_mid +- half_width d50 (and
    y_mid +- half_width d50 unless ``full_width``), as :func:`dem.measure.interface_forces`.

    t = -f_x (positive resisting the shear), m = [(c - O) x f]_y (+ M_y for "total"), O the
    grain centre X or the member centre xm; per grain p the contacts are summed first.
    """
    X = np.asarray(X, float).reshape(-1, 3)
    xm = np.asarray(xm, float).reshape(-1, 3)
    body = np.asarray(body, int)
    wm = np.asarray(w_member, int)
    f = np.asarray(w_force, float).reshape(-1, 3)
    c = np.asarray(w_point, float).reshape(-1, 3)
    M = np.asarray(w_moment, float).reshape(-1, 3)
    on = wall_contact_window(w_wall, c, bottom, x_mid, y_mid, D, d50, half_width, full_width, Lx)
    f, c, M, mem = f[on], c[on], M[on], wm[on]
    g = body[mem]
    grains, gi = np.unique(g, return_inverse=True)
    t_c = -f[:, 0]
    t_p = np.bincount(gi, t_c, minlength=len(grains))
    out = {}
    for lever in C_LEVERS:
        origin = X[g] if lever == "grain" else xm[mem]
        r = min_image(c - origin, (Lx or 0.0, D, 0.0))
        m_force = r[:, 2] * f[:, 0] - r[:, 0] * f[:, 2]
        for moment in C_MOMENTS:
            m_c = m_force + (M[:, 1] if moment == "total" else 0.0)
            m_p = np.bincount(gi, m_c, minlength=len(grains))
            ok = m_p != 0
            ratios = t_p[ok] * d50 / m_p[ok]
            out[f"{moment}.{lever}"] = {
                "t": float(t_c.sum()), "m": float(m_c.sum()),
                "abs_t": float(np.abs(t_p).sum()), "abs_m": float(np.abs(m_p).sum()),
                "median_C": float(np.median(ratios)) if ratios.size else math.nan,
                "grains": int(len(grains))}
    return out


def combine_readings(samples: list[dict], d50: float) -> dict:
    """C of every reading ("average.moment.lever" -> value or None) from the per-state
    sums of :func:`moment_readings` over the residual samples: sums and magnitudes are
    averaged over the samples before the ratio; the median reading averages the samples'
    medians."""
    out = {}
    if not samples:
        return {name: None for name in c_variant_names()}
    for key in samples[0]:
        def mean(q):
            return float(np.mean([s[key][q] for s in samples]))
        t, m, at, am = mean("t"), mean("m"), mean("abs_t"), mean("abs_m")
        med = [s[key]["median_C"] for s in samples if math.isfinite(s[key]["median_C"])]
        out[f"sum.{key}"] = t * d50 / m if m != 0 else None
        out[f"abs.{key}"] = at * d50 / am if am != 0 else None
        out[f"median.{key}"] = float(np.mean(med)) if med else None
    return {name: out.get(name) for name in c_variant_names()}


@dataclass(frozen=True)
class ShearZone:
    """The zone of grain rotation across the height (paper Fig. 13, rule of section 4.2).

    ``attached``: the zone reaches the wall (its lower edge within ATTACH_GAP_D50 of the
    tips); ``t_s``: the paper's thickness from h = 0 (nan if detached or if the 5 % level is
    not reached below the top); ``z_lo``/``z_hi``: the zone's edges [m] (z_hi nan when it
    reaches the top cell); ``z_peak``: the height of omega_max [m]."""
    attached: bool
    t_s: float
    z_lo: float
    z_hi: float
    z_peak: float
    reaches_top: bool


def _crossing(h, w, a: int, b: int, thr: float) -> float:
    """h where w crosses thr between cells a and b (linear)."""
    return float(h[a] + (w[a] - thr) / (w[a] - w[b]) * (h[b] - h[a]))


def shear_zone(h, omega, h_g: float, d50: float, frac: float = 0.05) -> ShearZone:
    """The rotation zone of a profile omega(h) (cells at h, NaN cells skipped): its peak,
    its upper edge (the paper's t_s rule: first h above the peak with omega <= frac
    omega_max) and its lower edge (the same rule downwards; the lowest cell when omega
    stays above the level down to the wall)."""
    h = np.asarray(h, float)
    w = np.asarray(omega, float)
    ok = np.isfinite(w) & np.isfinite(h)
    h, w = h[ok], w[ok]
    nan = math.nan
    if w.size == 0 or not np.max(w) > 0:
        return ShearZone(False, nan, nan, nan, nan, False)
    i = int(np.argmax(w))
    thr = frac * w[i]
    above = np.nonzero(w[i + 1:] <= thr)[0]
    z_hi = _crossing(h, w, i + int(above[0]), i + 1 + int(above[0]), thr) if above.size else nan
    below = np.nonzero(w[:i] <= thr)[0]
    z_lo = _crossing(h, w, int(below[-1]) + 1, int(below[-1]), thr) if below.size else float(h[0])
    attached = z_lo <= h_g + ATTACH_GAP_D50 * d50
    t_s = z_hi if attached else nan
    return ShearZone(bool(attached), t_s, z_lo, z_hi, float(h[i]), not above.size)


def slides(B: float) -> bool:
    """A specimen (or an FE layer) with slip fraction B = u/u_x >= SLIDING_B slides on the
    wall as a block: no shear zone above the wall (False for a non-finite B)."""
    return math.isfinite(B) and B >= SLIDING_B


def zone_state(zone: ShearZone, B: float) -> str:
    """"sliding" (:func:`slides`: no shear zone above the wall), "attached", "detached", or
    "none" (no positive rotation)."""
    if slides(B):
        return "sliding"
    if not math.isfinite(zone.z_peak):
        return "none"
    return "attached" if zone.attached else "detached"


def resolvable_A(omega: float, slip: float, d50: float) -> float | None:
    """A = omega d50 / u where the slip u is resolvable (u >= SLIP_RESOLVABLE_D50 d50),
    else None (P Table 3; docs/measurements.md)."""
    if not (math.isfinite(slip) and math.isfinite(omega)) or slip < SLIP_RESOLVABLE_D50 * d50:
        return None
    return omega * d50 / slip


#: the readings of the grain rotation omega in A = omega d50/u (P Table 3, Figs 14, 16-17):
#: accumulated: theta_y, the integral of the spin w_y since the start of shearing (any size);
#: rotvec: the y-component of the rotation vector of the net rotation since the start of
#:   shearing, in the global frame (|omega| <= pi: what an orientation, not a history, gives);
#: yade_rot: YADE's ``State.rot()[1]`` with ``refOri`` set at the start of shearing, the
#:   rotation vector of refOri^-1 ori, i.e. the net rotation in the frame of the grain's
#:   orientation at the start (|omega| <= pi); the paper's code is YADE (P section 2)
OMEGA_READINGS = ("accumulated", "rotvec", "yade_rot")
#: the reading written as omega, A and the profiles (docs/measurements.md)
OMEGA_DEFAULT = "accumulated"


def omega_readings(theta_y, q0, q) -> dict:
    """The grains' rotation omega [rad, clockwise + in the front view] in every reading of
    :data:`OMEGA_READINGS`: ``theta_y`` (N,) the accumulated rotation about +y, ``q0`` and
    ``q`` (N, 4) the orientations (body -> global, (w, x, y, z)) at the start of shearing
    and now.  A rotation about y alone by |theta| < pi reads the same in all three."""
    c0 = quat.conj(np.asarray(q0, float))
    return {"accumulated": np.asarray(theta_y, float),
            "rotvec": quat.rotation_vector(quat.mul(q, c0))[:, 1],
            "yade_rot": quat.rotation_vector(quat.mul(c0, q))[:, 1]}


def mechanical_coordination(contacts_per_grain) -> float:
    """YADE's mechanical coordination number (utils.avgNumInteractions, skipFree=True):
    Z_m = (sum n_c - N_1) / (N - N_0 - N_1), with N_0 and N_1 the grains with no and with
    one contact (rattlers left out); n_c counts every member-level and wall contact."""
    nc = np.asarray(contacts_per_grain, int)
    n0, n1 = int(np.sum(nc == 0)), int(np.sum(nc == 1))
    den = len(nc) - n0 - n1
    return float((nc.sum() - n1) / den) if den > 0 else math.nan
