"""The measures of a triaxial curve (dem.md §6.2) and the run folder's ``stats.json`` record.

**Signs: compression positive** for ``eps1``, ``sigma1``, ``sigma3``; ``eps_v`` is
**dilation positive** (``eps_v > 0``: the specimen has expanded).  SI units (Pa, strains as
fractions, never percent); angles in degrees only in names ending ``_deg``.

Measures (pure numpy; the DEM scenario writes them, bridge.calibrate applies them to the
element test):

* mobilized friction ``sin phi = (sigma1 - sigma3)/(sigma1 + sigma3)``;
* peak ``phi_max`` and ``eps1`` there, optionally on a centred moving average;
* residual ``phi_res`` = mean of phi over the rows with ``eps1 >= res_from`` (default 0.15);
* dilatancy ``sin psi = r/(2 + r)``, ``r = max d eps_v/d eps1`` (the maximum dilation rate,
  ``eps_v`` dilation positive): this is ``eps_v_dot+ / (2 eps1_dot + eps_v_dot+)``;
* elastic constants over ``0 <= eps1 - eps1[0] <= eps_E``:
  ``E = d(sigma1 - sigma3)/d eps1`` and ``nu = (1 + d eps_v/d eps1)/2``, each as the secant
  over the range and as the initial tangent (slope at the first row of a quadratic
  least-squares fit).  By default (``eps_E = None``) the range ends where the deviator first
  reaches half its peak: the geotechnical **E50** and nu50.  A fixed range such as 0.1 %
  is not quasi-static in the DEM: the platen starts at full speed, and a stress wave needs
  ``2 L eps1_dot / c`` of axial strain for one round trip of the specimen (about 0.07 % in the
  5 cm quick cube and 0.14 % in the paper's 10 cm cube at I = 1e-3), so over the first 0.1 %
  the deviator climbs in steps and the 0.1 % secant read E_c/3 as -80 % (quick) and -34 %
  (paper size) where E50 reads -61 % and -58 % (the paper: -60 %).  E50 is reached at
  eps1 = 0.2-1.6 %, 3-23 round trips (measured, both models, 50-500 kPa).

Derivation of nu (small strains): with the lateral strain ``eps3`` (compression positive; the
specimen bulges, ``eps3 < 0``) the volume change is ``dV/V0 = -(eps1 + 2 eps3)``, so
``eps_v = -(eps1 + 2 eps3)`` and ``eps3 = -(eps1 + eps_v)/2``.  Hence
``nu = -d eps3/d eps1 = (1 + d eps_v/d eps1)/2``.  Check: linear elasticity at constant
sigma3 gives ``eps_v = -(1 - 2 nu) eps1`` and the formula returns nu.  (The DEM's
``eps_v = dV/V0`` with ``V = H W D`` differs from the linear form by O(eps1) relative, i.e.
about eps1/2 relative: < 1 % of nu over the E50 range of 0.2-1.6 %.)

The run folder's record (schema ``dembc.triax_stats``, version 1; :func:`write_stats` is its
only writer, ``bridge.triax.parse_stats`` its reader)::

    stats.json   {"schema": "dembc.triax_stats", "schema_version": 1,
                  "config":  {"model": "clumps"|"spheres", "sigma_c" [Pa], "e0", "d50" [m], ...},
                  "results": {"E" [Pa], "nu", "phi_max_deg", "eps1_peak", "psi_deg",
                              "phi_res_deg", ..., "measures_version"},
                  "run":     {...}  (optional: cost of the simulation)
                  "files":   {"history": "history.csv"}}
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

__all__ = ["TriaxHistory", "TriaxMeasures", "mobilized_friction_deg", "moving_average", "peak",
           "default_res_from", "residual_friction", "dilation_rate", "sin_psi_from_rate",
           "dilatancy", "strain_at_half_peak", "elastic_constants", "measure", "stats_results",
           "stats_record", "write_stats", "RES_FROM", "EPS_ELASTIC", "MEASURES_VERSION",
           "SCHEMA", "SCHEMA_VERSION", "STATS_FILE", "HISTORY_FILE"]

SCHEMA = "dembc.triax_stats"
SCHEMA_VERSION = 1
STATS_FILE = "stats.json"
HISTORY_FILE = "history.csv"
#: version of the measures in stats.json results; 2: E and nu are E50 secants (was 0.1 %)
MEASURES_VERSION = 2

#: default start of the residual window: eps1 >= 15 %, well past the peak (the paper's
#: clumps peak at eps1 = 5-7 %, Fig. 4A; bridge.reference.TRIAX_EPS1_PEAK_RANGE)
RES_FROM = 0.15
#: a run stopped before RES_FROM / RES_TAIL keeps the last fifth of its curve as the window
RES_TAIL = 0.8
EPS_ELASTIC = None   #: None: E50 (the secant to half the peak deviator)
#: relative slack on eps_E when selecting the rows of the elastic range: the row at eps_E
#: itself (E50 interpolated onto a row) must not drop out by rounding
ELASTIC_RANGE_RTOL = 1e-12
#: degree of the least-squares polynomial whose slope at the first row is the tangent
TANGENT_FIT_DEGREE = 2


# ---------------------------------------------------------------------- data
@dataclass(frozen=True)
class TriaxHistory:
    """One triaxial curve (compression positive; ``eps_v`` dilation positive; Pa)."""
    eps1: np.ndarray
    eps_v: np.ndarray
    sigma1: np.ndarray
    sigma3: np.ndarray
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)   #: other CSV columns

    def __len__(self) -> int:
        return len(self.eps1)

    @property
    def phi_deg(self) -> np.ndarray:
        """Mobilized friction angle [deg]."""
        return mobilized_friction_deg(self.sigma1, self.sigma3)


@dataclass(frozen=True)
class TriaxMeasures:
    """The derived triaxial parameters of one curve (dem.md §6.2)."""
    E: float                #: secant Young's modulus over [0, eps_E] (E50 by default) [Pa]
    nu: float               #: secant Poisson's ratio over the same range
    E_tangent: float        #: initial tangent [Pa]
    nu_tangent: float
    phi_max_deg: float      #: peak mobilized friction [deg]
    eps1_peak: float        #: eps1 at the peak
    phi_res_deg: float      #: mean friction over eps1 >= res_from [deg]
    psi_deg: float          #: dilatancy angle at the maximum dilation rate [deg]
    eps1_psi: float         #: eps1 where the dilation rate is largest
    dilation_rate_max: float  #: max d eps_v / d eps1
    res_from: float
    eps_E: float            #: axial strain range of E, nu (for E50: where q = q_peak/2)
    window: int

    def as_dict(self) -> dict:
        return dict(self.__dict__)

    def results(self) -> dict:
        """The ``results`` block of the contract's stats.json (plus the tangent values and the
        eps1 of the maximum dilation rate)."""
        return {"E": self.E, "nu": self.nu, "phi_max_deg": self.phi_max_deg,
                "eps1_peak": self.eps1_peak, "psi_deg": self.psi_deg,
                "phi_res_deg": self.phi_res_deg, "E_tangent": self.E_tangent,
                "nu_tangent": self.nu_tangent, "eps1_psi": self.eps1_psi, "eps_E": self.eps_E}


# ---------------------------------------------------------------------- measures
def mobilized_friction_deg(sigma1, sigma3) -> np.ndarray:
    """``phi = asin((sigma1 - sigma3)/(sigma1 + sigma3))`` [deg], compression positive."""
    s1, s3 = np.asarray(sigma1, float), np.asarray(sigma3, float)
    return np.degrees(np.arcsin((s1 - s3) / (s1 + s3)))


def moving_average(x, window: int = 1) -> np.ndarray:
    """Centred moving average over ``window`` (odd) points; shorter windows at the ends."""
    x = np.asarray(x, float)
    w = int(window)
    if w < 1 or w % 2 == 0:
        raise ValueError(f"moving-average window must be an odd integer >= 1, got {window}")
    if w == 1 or x.size == 0:
        return x.copy()
    k = w // 2
    c = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(x.size)
    lo, hi = np.maximum(i - k, 0), np.minimum(i + k + 1, x.size)
    return (c[hi] - c[lo]) / (hi - lo)


def peak(eps1, phi_deg, window: int = 1) -> tuple[float, float]:
    """``(phi_max_deg, eps1_peak)``: the largest (moving-averaged) friction and its eps1."""
    eps1 = np.asarray(eps1, float)
    ph = moving_average(phi_deg, window)
    i = int(np.argmax(ph))
    return float(ph[i]), float(eps1[i])


def default_res_from(eps1_max: float) -> float:
    """Residual window start for a run that ends at ``eps1_max``: RES_FROM, or 0.8 eps1_max
    for runs stopped before 1.25 RES_FROM (so that the window keeps its last fifth)."""
    return min(RES_FROM, RES_TAIL * float(eps1_max))


def residual_friction(eps1, phi_deg, res_from: float = RES_FROM) -> float:
    """Mean friction [deg] over the rows with ``eps1 >= res_from`` (at least two rows)."""
    eps1, ph = np.asarray(eps1, float), np.asarray(phi_deg, float)
    sel = eps1 >= res_from
    if np.count_nonzero(sel) < 2:
        raise ValueError(f"the history ends at eps1 = {eps1[-1]:.4g}, before the residual window "
                         f"eps1 >= {res_from:g} has two rows; lower res_from (--res-from)")
    return float(np.mean(ph[sel]))


def dilation_rate(eps1, eps_v, window: int = 1) -> np.ndarray:
    """``d eps_v / d eps1`` (second-order differences, non-uniform rows allowed) of the
    moving-averaged ``eps_v``; dilation positive."""
    return np.gradient(moving_average(eps_v, window), np.asarray(eps1, float))


def sin_psi_from_rate(rate):
    """``sin psi = r/(2 + r)`` for the dilation rate ``r = d eps_v+/d eps1`` (dem.md §6.2)."""
    r = np.asarray(rate, float)
    return r / (2.0 + r)


def dilatancy(eps1, eps_v, window: int = 1) -> tuple[float, float, float]:
    """``(psi_deg, eps1_at, rate_max)`` at the maximum dilation rate.

    ``sin psi = eps_v_dot+/(2 eps1_dot + eps_v_dot+)`` (eps_v dilation positive); a contractant
    curve (all rates < 0) gives a negative psi.
    """
    r = dilation_rate(eps1, eps_v, window)
    i = int(np.argmax(r))
    return float(np.degrees(np.arcsin(sin_psi_from_rate(r[i])))), float(np.asarray(eps1)[i]), float(r[i])


def strain_at_half_peak(eps1, sigma1, sigma3) -> float:
    """Axial strain (from the first row) where ``q - q[0]`` first reaches half its maximum,
    interpolated linearly between rows: the range of E50."""
    x = np.asarray(eps1, float) - float(np.asarray(eps1, float)[0])
    dq = np.asarray(sigma1, float) - np.asarray(sigma3, float)
    dq = dq - dq[0]
    half = 0.5 * float(np.max(dq))
    if not half > 0:
        raise ValueError("the deviator sigma1 - sigma3 never rises above its first value; "
                         "no E50 (is the history compression positive?)")
    i = int(np.argmax(dq >= half))
    return float(np.interp(half, [dq[i - 1], dq[i]], [x[i - 1], x[i]]))


def elastic_constants(eps1, eps_v, sigma1, sigma3, eps_E: float | None = EPS_ELASTIC) -> dict:
    """E [Pa] and nu over the first ``eps_E`` of axial strain (from the first row); ``None``:
    up to half the peak deviator (E50, nu50).

    Returns ``{"E", "nu"}`` (secants: differences between the first row and the value
    interpolated at ``eps1[0] + eps_E``) and ``{"E_tangent", "nu_tangent"}`` (slopes at the first
    row of quadratic least-squares fits over the range; linear with 2 rows).
    ``E = d(sigma1 - sigma3)/d eps1``, ``nu = (1 + d eps_v/d eps1)/2`` (module docstring).
    """
    e1 = np.asarray(eps1, float)
    x = e1 - e1[0]
    q = np.asarray(sigma1, float) - np.asarray(sigma3, float)
    ev = np.asarray(eps_v, float)
    if eps_E is None:
        eps_E = strain_at_half_peak(e1, sigma1, sigma3)
    if not eps_E > 0:
        raise ValueError(f"eps_E = {eps_E} must be > 0")
    if x[-1] < eps_E:
        raise ValueError(f"the history ends at eps1 = {e1[-1]:.4g}, before the elastic range "
                         f"eps1 <= {eps_E:g}")
    sel = x <= eps_E * (1 + ELASTIC_RANGE_RTOL)
    n = int(np.count_nonzero(sel))
    if n < 2:
        raise ValueError(f"fewer than 2 rows within the elastic range eps1 <= {eps_E:g} "
                         f"(first step {x[1]:.3g}); write the history more often")
    qE = np.interp(eps_E, x, q) - q[0]
    vE = np.interp(eps_E, x, ev) - ev[0]
    deg = TANGENT_FIT_DEGREE if n > TANGENT_FIT_DEGREE else 1
    # scaled abscissa keeps the normal equations well conditioned
    t = x[sel] / eps_E
    dq = np.polynomial.polynomial.polyfit(t, q[sel] - q[0], deg)[1] / eps_E
    dv = np.polynomial.polynomial.polyfit(t, ev[sel] - ev[0], deg)[1] / eps_E
    return {"E": qE / eps_E, "nu": 0.5 * (1.0 + vE / eps_E),
            "E_tangent": float(dq), "nu_tangent": float(0.5 * (1.0 + dv)), "eps_E": float(eps_E)}


def measure(history: TriaxHistory, *, window: int = 1, res_from: float = RES_FROM,
            eps_E: float | None = EPS_ELASTIC) -> TriaxMeasures:
    """All measures of one curve; ``window`` smooths the peak and the dilation rate."""
    h = history
    ph = mobilized_friction_deg(h.sigma1, h.sigma3)
    el = elastic_constants(h.eps1, h.eps_v, h.sigma1, h.sigma3, eps_E)
    pmax, epk = peak(h.eps1, ph, window)
    psi, e_psi, rmax = dilatancy(h.eps1, h.eps_v, window)
    return TriaxMeasures(E=float(el["E"]), nu=float(el["nu"]), E_tangent=el["E_tangent"],
                         nu_tangent=el["nu_tangent"], phi_max_deg=pmax, eps1_peak=epk,
                         phi_res_deg=residual_friction(h.eps1, ph, res_from), psi_deg=psi,
                         eps1_psi=e_psi, dilation_rate_max=rmax, res_from=float(res_from),
                         eps_E=float(el["eps_E"]), window=int(window))


# ---------------------------------------------------------------------- the stats.json record
def stats_results(history: TriaxHistory) -> dict:
    """The ``results`` block of a run's stats.json: :func:`measure` with the defaults of
    ``dembc triax`` (no smoothing, E50, the residual window of :func:`default_res_from`),
    the largest ``eps_v`` and :data:`MEASURES_VERSION`."""
    m = measure(history, res_from=default_res_from(float(history.eps1[-1])))
    res = m.results()
    res["eps_v_max"] = float(max(history.eps_v))
    res["measures_version"] = MEASURES_VERSION
    return res


def stats_record(config: Mapping, results: Mapping, run: Mapping | None = None,
                 history_file: str = HISTORY_FILE) -> dict:
    """A ``dembc.triax_stats`` document: ``config`` needs model, sigma_c [Pa], e0, d50 [m];
    ``run`` (the simulation's cost and trace) is optional."""
    doc = {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "config": dict(config),
           "results": dict(results)}
    if run is not None:
        doc["run"] = dict(run)
    doc["files"] = {"history": history_file}
    return doc


def write_stats(folder, record: Mapping) -> str:
    """Write ``record`` (:func:`stats_record`) as ``folder/stats.json`` atomically (non-finite
    numbers as null); returns the path."""
    from dembc_common.files import atomic_write_json

    path = os.path.join(os.fspath(folder), STATS_FILE)
    atomic_write_json(path, record)
    return path
