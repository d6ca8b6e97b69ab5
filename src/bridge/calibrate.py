"""Cosserat material parameters from DEM triaxial tests (issue 7, part 2).

The "sand" model of :mod:`cosserat.material` is fitted to DEM triaxial curves
(:mod:`bridge.triax`) through a **homogeneous element test of the material itself**: one
material point, the return mapping of :func:`cosserat.plasticity.return_map`, axial strain
driven and the lateral stress held (:func:`element_test`).

* elastic: ``G = E/(2(1 + nu))`` and ``nu`` from the DEM curve up to half the peak deviator
  (E50 and nu50, secant by default, or the initial tangent; ``eps_E`` fixes the range);
* friction law: ``phi0, phip, phir (= phicv), gamma_p, gamma_r`` by
  :func:`scipy.optimize.least_squares` on the mobilized-friction curve at the DEM's eps1 values,
  plus the peak and residual angles as two extra residuals;
* dilatancy: Rowe with ``phicv = phir``; by default capped (``psi_max_deg``) so that the element
  test's dilatancy angle does not exceed the DEM's (Rowe can only lower it; see docs).

Element tests (``mode``): ``"triaxial"`` (sigma_xx = sigma_zz = -sigma_c, the literal DEM test)
or ``"plane_strain"`` (sigma_xx = -sigma_c, e_zz = 0: the DEM's Mohr–Coulomb angles taken as
plane-strain angles, the condition of the FE shear layer).  The Drucker–Prager cone gives
``sin phi_tx = 3 s/(2 sqrt(3) + s)`` in triaxial compression for ``s = sin phi_DP`` (and the
same map for psi; checked numerically by :func:`steady_angles`): the triaxial angle cannot
exceed 42.22° (s -> 1).  See docs/calibration.md.

Signs: the triaxial quantities are compression positive, ``eps_v`` dilation positive (as in
:mod:`bridge.triax`); the Cosserat 7-vectors are tension positive (``yy`` is the axial axis).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from bridge.triax import TriaxRun
from dem.triax_measures import (EPS_ELASTIC, TriaxHistory, TriaxMeasures, default_res_from,
                                measure, mobilized_friction_deg, moving_average, peak,
                                residual_friction)

MODES = ("triaxial", "plane_strain")
DILATANCY = ("cap", "rowe")
ELASTIC = ("secant", "tangent")
PICKS = ("interpolate", "nearest")
#: the choices of ``dembc calibrate`` when no option is given (its option defaults, checked
#: equal by tests/test_bridge_calibrate.py), which the pipeline's calibrate stage uses too: plane-strain element test (the layer's condition, docs/calibration.md §5),
#: Rowe dilatancy capped at the DEM's psi, E50/nu50 secants, the parameters interpolated to
#: sigma_ref in ln sigma_c, and every run used within 1 deg of the DEM phi_max and phi_res
DEFAULT_OPTIONS = {"mode": "plane_strain", "dilatancy": "cap", "elastic": "secant",
                   "pick": "interpolate", "tol_deg": 1.0}
#: largest mobilized friction of the DP cone in triaxial compression, asin(3/(2 sqrt 3 + 1)) [deg]
PHI_TX_MAX_DEG = math.degrees(math.asin(3.0 / (2.0 * math.sqrt(3.0) + 1.0)))
#: bounds of the fitted angles [deg] and strains
PHIP_MAX_DEG = 89.5
GAMMA_P_BOUNDS = (1e-4, 1.0)
GAMMA_R_BOUNDS = (1e-3, 10.0)
#: element-test step in axial strain (400 steps to 20 %: the curve is converged to < 0.01 deg)
MAX_STEP = 5e-4
#: element test: Newton on the lateral stresses to |r| <= NEWTON_RTOL sigma_c, at most
#: NEWTON_MAX_ITER passes (the predictor and 40 corrections); a failing step is halved up to
#: MAX_SUBSTEPS pieces
NEWTON_RTOL, NEWTON_MAX_ITER, MAX_SUBSTEPS = 1e-10, 41, 64
#: rounding slack of the step count (eps1_max/max_step) and of the sub-step bookkeeping
STEP_ROUNDING, SUBSTEP_ROUNDING = 1e-9, 1e-12
#: a DEM phi_max within this of PHI_TX_MAX_DEG [deg] gets the "cannot exceed" hint
TX_LIMIT_HINT_DEG = 0.5
#: shear-strain step of the simple-shear check of the written material
SIMPLE_SHEAR_DGAMMA = 2e-3
#: last comment line of a written material file (what Material.to_toml writes first)
MATERIAL_TOML_TITLE = "dembc Cosserat material (SI units; angles in degrees)"


# ---------------------------------------------------------------------- the triaxial DP map
def sin_triaxial(s):
    """``sin phi_tx = 3 s/(2 sqrt 3 + s)``: Mohr–Coulomb angle in triaxial compression of the DP
    cone ``tau_bar = p' s`` (q = sqrt(3) tau_bar, q/p' = 6 sin phi_tx/(3 - sin phi_tx)); the same
    map holds for the dilatancy (plastic flow ratio)."""
    s = np.asarray(s, float)
    return 3.0 * s / (2.0 * math.sqrt(3.0) + s)


def sin_dp_from_triaxial(x):
    """Inverse of :func:`sin_triaxial`: ``s = 2 sqrt 3 x/(3 - x)``."""
    x = np.asarray(x, float)
    return 2.0 * math.sqrt(3.0) * x / (3.0 - x)


# ---------------------------------------------------------------------- element test
class ElementTestError(RuntimeError):
    """The element test could not follow the load path (local failure or no convergence)."""


def element_test(material, sigma_c: float, eps1_max: float = 0.2, *, mode: str = "triaxial",
                 max_step: float = MAX_STEP, n_steps: int | None = None) -> TriaxHistory:
    """Homogeneous compression of one Cosserat material point, mixed stress/strain control.

    Starts isotropic, ``sigma = -sigma_c I`` (tension-positive 7-vector), zero strain and
    gamma_p; the axial strain ``e_yy = -eps1`` is driven in ``n_steps`` equal steps (default
    ``ceil(eps1_max/max_step)``) to ``eps1_max``; shears and curvatures stay zero.  Lateral
    unknowns: ``e_xx, e_zz`` with ``sigma_xx = sigma_zz = -sigma_c`` ("triaxial"), or ``e_xx``
    with ``sigma_xx = -sigma_c``, ``e_zz = 0`` ("plane_strain").  Newton with the consistent
    tangent of the return map (predictor: the last tangent), ``|r| <= 1e-10 sigma_c``.

    Returns a :class:`~bridge.triax.TriaxHistory`, compression positive: ``eps1``,
    ``eps_v = tr e`` (dilation positive), ``sigma1 = -sigma_yy``, ``sigma3 = -sigma_xx``, and
    ``extra`` = ``sigma2 = -sigma_zz``, ``eps3 = -e_xx``, ``gamma_p``.
    """
    from cosserat.plasticity import axial_path

    if mode not in MODES:
        raise ValueError(f"element test mode {mode!r}: valid {', '.join(MODES)}")
    if not (math.isfinite(sigma_c) and sigma_c > 0):
        raise ValueError(f"sigma_c = {sigma_c} must be > 0 [Pa]")
    n = int(n_steps) if n_steps else max(1, math.ceil(eps1_max / max_step - STEP_ROUNDING))
    out = np.zeros((n + 1, 7))          # eps1, eps_v, s1, s3, s2, eps3, gamma_p
    fail = np.zeros(1)
    i = axial_path(np.ascontiguousarray(material.De(), dtype=float),
                   np.ascontiguousarray(material.Pi(), dtype=float),
                   float(material.G), float(material.K), int(material.code),
                   np.ascontiguousarray(material.law_params(), dtype=float), float(sigma_c),
                   np.linspace(0.0, eps1_max, n + 1), mode == "triaxial",
                   NEWTON_RTOL * sigma_c, NEWTON_MAX_ITER, MAX_SUBSTEPS, SUBSTEP_ROUNDING, out, fail)
    if i:
        raise ElementTestError(f"the return mapping or the lateral-stress Newton failed "
                               f"at eps1 = {fail[0]:.4g} ({MAX_SUBSTEPS} sub-steps)")
    return TriaxHistory(eps1=out[:, 0], eps_v=out[:, 1], sigma1=out[:, 2], sigma3=out[:, 3],
                        extra={"sigma2": out[:, 4], "eps3": out[:, 5], "gamma_p": out[:, 6]})


def resample(history: TriaxHistory, eps1) -> TriaxHistory:
    """The history linearly interpolated at the axial strains ``eps1`` (extras dropped)."""
    e = np.asarray(eps1, float)
    f = lambda v: np.interp(e, history.eps1, v)  # noqa: E731
    return TriaxHistory(eps1=e.copy(), eps_v=f(history.eps_v), sigma1=f(history.sigma1),
                        sigma3=f(history.sigma3))


def steady_angles(phi_deg: float, psi_deg: float = 0.0, *, mode: str = "triaxial",
                  sigma_c: float = 1e5, eps1_max: float = 0.05) -> tuple[float, float]:
    """Mobilized friction and dilatancy angles [deg] of a perfect DP material ("dp" model,
    constant ``phi_deg``, ``psi_deg``) in the steady plastic state of the element test, measured
    like the DEM (:mod:`bridge.triax`).  Triaxial: ``sin_triaxial`` of both sines."""
    from cosserat.material import Material

    m = Material(model="dp", phi_deg=phi_deg, psi_deg=psi_deg)
    h = element_test(m, sigma_c, eps1_max, mode=mode, max_step=eps1_max / 100)
    phi = mobilized_friction_deg(h.sigma1[-1], h.sigma3[-1])
    r = (h.eps_v[-1] - h.eps_v[-2]) / (h.eps1[-1] - h.eps1[-2])
    return float(phi), float(math.degrees(math.asin(r / (2.0 + r))))


# ---------------------------------------------------------------------- fit of one curve
#: strain that counts like 1 degree in the peak-position residual
EPS_PEAK_SCALE = 0.01
#: width of the soft-max peak location [deg]
PEAK_TEMPERATURE_DEG = 0.2
#: residual [deg] of every point when the element test fails: far worse than any fit, and
#: finite for least_squares
FAILED_RESIDUAL_DEG = 30.0
#: the starting points: sin phip at START_PEAK_FACTORS of the DEM's (inverted) value, kept
#: START_INSIDE of the upper bound; per START_SHAPES (sin phi0/sin phip as a fraction of
#: sin phir/sin phip, gamma_p factor, gamma_r factor); gamma_p0 = sqrt 3 max(eps1_peak,
#: GAMMA_P_START_MIN), gamma_r0 = sqrt 3 max(softening span, GAMMA_R_SPAN_MIN)/GAMMA_R_START_DIV
START_PEAK_FACTORS = (1.0, 0.97)
START_SHAPES = ((0.5, 1.0, 1.0), (0.9, 0.5, 3.0))
START_INSIDE = 0.999
GAMMA_P_START_MIN, GAMMA_R_SPAN_MIN, GAMMA_R_START_DIV = 1e-3, 0.01, 1.5
#: lower bounds: phip >= PHIP_MIN_DEG, sin phir/sin phip >= RATIO_R_MIN (start at least
#: RATIO_R_START_MIN); starts are clipped BOUND_MARGIN inside the bounds
PHIP_MIN_DEG, RATIO_R_MIN, RATIO_R_START_MIN, BOUND_MARGIN = 1.0, 0.02, 0.03, 1e-12
#: least_squares options: relative finite-difference step and tolerances far below the
#: angles' resolution (the residuals are smooth), at most 300 evaluations per start
LSQ_OPTIONS = dict(method="trf", x_scale="jac", diff_step=1e-7, xtol=1e-10, ftol=1e-12, gtol=1e-12,
                   max_nfev=300)
#: dilatancy cap: at most CAP_ROUNDS refits, until the element psi is within PSI_TOL_DEG of the
#: DEM's; the cap is searched in [0, PSI_CAP_MAX_DEG] to CAP_XTOL_DEG
CAP_ROUNDS, PSI_TOL_DEG, PSI_CAP_MAX_DEG, CAP_XTOL_DEG = 3, 0.01, 89.9, 1e-6


def _peak_location(eps1, phi_deg, window: int = 1,
                   temperature: float = PEAK_TEMPERATURE_DEG) -> float:
    """Soft-max location of the peak, ``sum eps1 w / sum w`` with ``w = exp((phi - phi_max)/T)``
    on the moving-averaged curve: varies smoothly with the curve (a fit residual; the reported
    eps1_peak is the argmax)."""
    ph = moving_average(phi_deg, window)
    w = np.exp((ph - ph.max()) / temperature)
    return float(np.sum(np.asarray(eps1, float) * w) / np.sum(w))


@dataclass(frozen=True)
class RunFit:
    """The fit of one DEM curve: its material, both sets of measures and the fit record."""
    label: str
    sigma_c: float                  #: [Pa]
    model: str                      #: DEM particle model ("clumps" | "spheres")
    material: object                #: cosserat.material.Material (element test reproduces it)
    dem: TriaxMeasures
    fe: TriaxMeasures               #: the same measures of the element test at the DEM eps1
    rms_deg: float                  #: rms of phi_fe - phi_dem over the DEM rows [deg]
    nfev: int
    success: bool
    message: str
    mode: str
    dilatancy: str
    elastic: str
    psi_cap_active: bool
    fe_history: TriaxHistory = field(repr=False, default=None)
    reported: dict | None = None    #: the DEM's own results (stats.json), None entries = null

    @property
    def d_phi_max(self) -> float:
        return self.fe.phi_max_deg - self.dem.phi_max_deg

    @property
    def d_phi_res(self) -> float:
        return self.fe.phi_res_deg - self.dem.phi_res_deg

    def params(self) -> dict:
        m = self.material
        return {"G": m.G, "nu": m.nu, "phi0_deg": m.phi0_deg, "phip_deg": m.phip_deg,
                "phir_deg": m.phir_deg, "phicv_deg": m.phicv_deg, "gamma_p": m.gamma_p,
                "gamma_r": m.gamma_r, "psi_max_deg": m.psi_max_deg, "e0": m.e0}


def _material(base, G, nu, x, psi_max_deg, e0):
    sp, a0, ar, lgp, lgr = x
    phip = math.degrees(math.asin(min(sp, 1.0)))
    phir = math.degrees(math.asin(min(ar * sp, 1.0)))
    phi0 = math.degrees(math.asin(min(a0 * sp, 1.0)))
    return dataclasses.replace(
        base, model="sand", G=G, nu=nu, Gc=base.Gc / base.G * G, phi0_deg=min(phi0, phip),
        phip_deg=phip, phir_deg=min(phir, phip), phicv_deg=min(phir, phip),
        gamma_p=math.exp(lgp), gamma_r=math.exp(lgr), psi_max_deg=psi_max_deg, e0=e0)


def fit_curve(history: TriaxHistory, sigma_c: float, *, E: float | None = None,
              nu: float | None = None, base=None, mode: str = "triaxial",
              dilatancy: str = "cap", elastic: str = "secant", window: int = 1,
              res_from: float | None = None, eps_E: float | None = EPS_ELASTIC, e0: float | None = None,
              key_weight: float = 2.0, peak_weight: float = 1.0, residual_weight: float = 1.0,
              label: str = "curve", model: str = "-", max_step: float = MAX_STEP) -> RunFit:
    """Fit the "sand" law to one triaxial curve (compression positive, Pa).

    ``E``, ``nu`` default to the curve's own E50 secant (or tangent, ``elastic``) values.
    Residuals [deg]: ``(phi_fe - phi_dem)/sqrt(N)`` at the N DEM rows;
    ``key_weight * (phi_max_fe - phi_max_dem)`` and ``key_weight * (phi_res_fe - phi_res_dem)``;
    ``peak_weight * (soft-max peak location difference)/0.01``; ``residual_weight *
    (law's residual angle in the element test - phi_res_dem)`` (docs/calibration.md §7).
    Parameters ``sin phip``, ``sin phi0/sin phip``, ``sin phir/sin phip``, ``ln gamma_p``,
    ``ln gamma_r`` with bounds; starts from the DEM measures, the best of two kept.
    """
    from scipy.optimize import brentq, least_squares

    from cosserat.material import Material

    if mode not in MODES:
        raise ValueError(f"element test {mode!r}: valid {', '.join(MODES)}")
    if dilatancy not in DILATANCY:
        raise ValueError(f"dilatancy {dilatancy!r}: valid {', '.join(DILATANCY)}")
    if elastic not in ELASTIC:
        raise ValueError(f"elastic {elastic!r}: valid {', '.join(ELASTIC)}")
    base = base or Material.S0()
    if res_from is None:
        res_from = default_res_from(history.eps1[-1])
    dem = measure(history, window=window, res_from=res_from, eps_E=eps_E)
    if E is None:
        E, nu = (dem.E, dem.nu) if elastic == "secant" else (dem.E_tangent, dem.nu_tangent)
    if not (math.isfinite(E) and E > 0):
        raise ValueError(f"{label}: E = {E:g} Pa from the first {dem.eps_E:.3g} of eps1 must be > 0")
    if not (math.isfinite(nu) and -1 < nu < 0.5):
        raise ValueError(f"{label}: nu = {nu:.3f} from the first {dem.eps_E:.3g} of eps1 is outside "
                         "(-1, 0.5) (dilating already?); try --elastic tangent or a smaller "
                         "--eps-elastic")
    G = E / (2.0 * (1.0 + nu))
    e0 = base.e0 if e0 is None else e0
    eps1 = history.eps1
    phi_dem = history.phi_deg
    N = len(eps1)
    emax = float(eps1[-1])
    inv = sin_dp_from_triaxial if mode == "triaxial" else (lambda x: np.asarray(x, float))
    bad = np.full(N + 4, FAILED_RESIDUAL_DEG)

    def steady_res(mat):
        """The law's own residual angle in this element test [deg] (psi = 0 there)."""
        sr = math.sin(math.radians(mat.phir_deg))
        return math.degrees(math.asin(float(sin_triaxial(sr)) if mode == "triaxial" else sr))

    epk_dem = _peak_location(eps1, phi_dem, window)

    def run(mat):
        fe = element_test(mat, sigma_c, emax, mode=mode, max_step=max_step)
        return fe, resample(fe, eps1)

    def resid(x, cap):
        mat = _material(base, G, nu, x, cap, e0)
        try:
            fe, on = run(mat)
        except ElementTestError:
            return bad
        ph = on.phi_deg
        # measure()'s phi_max and phi_res (its elastic constants and dilatancy are not used)
        phi_max = peak(eps1, ph, window)[0]
        phi_res = residual_friction(eps1, ph, res_from)
        return np.concatenate([(ph - phi_dem) / math.sqrt(N),
                               [key_weight * (phi_max - dem.phi_max_deg),
                                key_weight * (phi_res - dem.phi_res_deg),
                                peak_weight * (_peak_location(eps1, ph, window) - epk_dem) / EPS_PEAK_SCALE,
                                residual_weight * (steady_res(mat) - dem.phi_res_deg)]])

    # starting points from the DEM measures (inverse of the DP map where it is closed form)
    s_hi = math.sin(math.radians(PHIP_MAX_DEG))
    sp0 = float(min(inv(math.sin(math.radians(dem.phi_max_deg))), START_INSIDE * s_hi))
    sr0 = float(min(inv(math.sin(math.radians(dem.phi_res_deg))), sp0))
    gp0 = float(np.clip(math.sqrt(3.0) * max(dem.eps1_peak, GAMMA_P_START_MIN), *GAMMA_P_BOUNDS))
    gr0 = float(np.clip(math.sqrt(3.0) * max(emax - dem.eps1_peak, GAMMA_R_SPAN_MIN) / GAMMA_R_START_DIV,
                        *GAMMA_R_BOUNDS))
    lo = [math.sin(math.radians(PHIP_MIN_DEG)), 0.0, RATIO_R_MIN, math.log(GAMMA_P_BOUNDS[0]),
          math.log(GAMMA_R_BOUNDS[0])]
    hi = [s_hi, 1.0, 1.0, math.log(GAMMA_P_BOUNDS[1]), math.log(GAMMA_R_BOUNDS[1])]
    ar0 = max(sr0 / sp0, RATIO_R_START_MIN)
    starts = [np.array([f * sp0, a * ar0, ar0, math.log(g * gp0), math.log(k * gr0)])
              for f in START_PEAK_FACTORS for a, g, k in START_SHAPES]

    def clip(x):
        return np.clip(x, np.array(lo) + BOUND_MARGIN, np.array(hi) - BOUND_MARGIN)

    def solve(cap, xs, keep=2):
        """least_squares from the ``keep`` starts with the lowest initial cost (failing starts,
        e.g. where Rowe contraction makes the plastic modulus negative, are dropped)."""
        xs = [clip(x) for x in xs]
        if len(xs) > keep:
            fail = 0.5 * float(np.sum(bad ** 2))
            cost = [float(np.sum(resid(x, cap) ** 2)) for x in xs]
            order = [j for j in np.argsort(cost) if cost[j] < fail]
            xs = [xs[j] for j in order[:keep]]
        if not xs:
            raise ValueError(f"{label}: the {mode.replace('_', ' ')} element test fails from every "
                             "starting point (Rowe contraction or a negative plastic modulus)")
        best, nfev = None, 0
        for x0 in xs:
            r = least_squares(resid, x0, args=(cap,), bounds=(lo, hi), **LSQ_OPTIONS)
            nfev += r.nfev
            if best is None or r.cost < best.cost:
                best = r
        return best, nfev

    best, nfev = solve(None, starts)
    cap = None
    if dilatancy == "cap":
        # lower psi_max until the element test's psi equals the DEM's (Rowe can only be lowered)
        for _ in range(CAP_ROUNDS):
            def f(c, x=best.x):
                try:
                    on = run(_material(base, G, nu, x, c, e0))[1]
                except ElementTestError:
                    return 1.0
                return measure(on, window=window, res_from=res_from, eps_E=eps_E).psi_deg - dem.psi_deg

            d = f(cap)
            if d <= PSI_TOL_DEG and (cap is None or d >= -PSI_TOL_DEG):
                break
            if dem.psi_deg <= 0 or f(0.0) >= 0:
                cap = max(dem.psi_deg, 0.0)
            elif f(PSI_CAP_MAX_DEG) <= 0:   # Rowe alone stays below the DEM's psi: no cap
                cap = None
            else:
                cap = brentq(f, 0.0, PSI_CAP_MAX_DEG, xtol=CAP_XTOL_DEG)
            best, n2 = solve(cap, [best.x])
            nfev += n2
    mat = _material(base, G, nu, best.x, cap, e0)
    try:
        fe, on = run(mat)
    except ElementTestError as exc:
        raise ValueError(f"{label}: the fitted material fails in the element test ({exc})") from None
    fm = measure(on, window=window, res_from=res_from, eps_E=eps_E)
    rms = float(np.sqrt(np.mean((on.phi_deg - phi_dem) ** 2)))
    return RunFit(label=label, sigma_c=float(sigma_c), model=model, material=mat, dem=dem, fe=fm,
                  rms_deg=rms, nfev=nfev, success=bool(best.success), message=str(best.message),
                  mode=mode, dilatancy=dilatancy, elastic=elastic, psi_cap_active=cap is not None,
                  fe_history=fe)


def fit_run(run: TriaxRun, **kw) -> RunFit:
    """:func:`fit_curve` on a DEM run folder (its sigma_c, e0, label and model)."""
    f = fit_curve(run.history, run.sigma_c, e0=run.config.e0, label=run.label,
                  model=run.config.model, **kw)
    return dataclasses.replace(f, reported=dict(run.results))


# ---------------------------------------------------------------------- several runs
@dataclass(frozen=True)
class Calibration:
    """The material to write, the per-run fits it came from and how it was chosen."""
    material: object
    fits: list
    sigma_ref: float                #: [Pa]
    choice: str                     #: how the material was chosen (nearest run / interpolation)
    used: tuple                     #: labels of the runs the material comes from
    weight: float | None            #: interpolation weight of the upper run (None: nearest)
    simple_shear: dict              #: the material in steady simple shear at sigma_ref
    tol_deg: float

    def check(self) -> None:
        """Raise ValueError if a run used misses phi_max or phi_res by more than ``tol_deg``."""
        for f in self.fits:
            if f.label not in self.used:
                continue
            for name, d, dem in (("phi_max", f.d_phi_max, f.dem.phi_max_deg),
                                 ("phi_res", f.d_phi_res, f.dem.phi_res_deg)):
                if abs(d) > self.tol_deg:
                    hint = ""
                    if (f.mode == "triaxial" and name == "phi_max"
                            and dem > PHI_TX_MAX_DEG - TX_LIMIT_HINT_DEG):
                        hint = (f"; the Drucker-Prager cone cannot exceed {PHI_TX_MAX_DEG:.2f} deg in "
                                "triaxial compression (try --element plane-strain)")
                    raise ValueError(f"{f.label}: the element test misses the DEM {name} = "
                                     f"{dem:.2f} deg by {d:+.2f} deg (> {self.tol_deg:g} deg){hint}")

    def toml_header(self) -> list[str]:
        """The provenance of the material: element test, choices, and per run the DEM's and the
        element test's angles (comment lines of the TOML, without the ``#``)."""
        f0 = self.fits[0]
        lines = [f"calibrated by dembc calibrate from DEM triaxial runs ({f0.mode} element "
                 f"test, {f0.elastic} elastic constants, dilatancy {f0.dilatancy})",
                 self.choice]
        for f in self.fits:
            lines.append(f"{f.label}: sigma_c = {f.sigma_c:g} Pa, phi_max {f.dem.phi_max_deg:.2f} -> "
                         f"{f.fe.phi_max_deg:.2f} deg, phi_res {f.dem.phi_res_deg:.2f} -> "
                         f"{f.fe.phi_res_deg:.2f} deg, psi {f.dem.psi_deg:.2f} -> {f.fe.psi_deg:.2f} deg")
        return lines + [MATERIAL_TOML_TITLE]

    def write(self, path) -> None:
        """Write the material TOML atomically: the provenance comment, then every field of the
        material that is set (a None field, e.g. no psi cap, is left out); nothing is written
        unless the file reads back (``Material.from_toml``) as the identical material."""
        from cosserat.material import Material
        from dembc_common.files import atomic_output
        from dembc_common.tomlio import dumps_toml

        data = {k: v if isinstance(v, str) else float(v)
                for k, v in dataclasses.asdict(self.material).items() if v is not None}
        text = dumps_toml(data, comment="\n".join(self.toml_header()))
        with atomic_output(path) as tmp:
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                fh.write(text)
            if Material.from_toml(tmp) != self.material:
                raise RuntimeError("material TOML does not read back identically")


def simple_shear_check(material, sigma_n: float, gamma_max: float = 1.0) -> dict:
    """The material in the simple-shear point driver at ``sigma_n``: peak and final
    ``phi_w = atan(tau/sigma_n)`` [deg] (``None`` if the driver fails)."""
    from cosserat.material import simple_shear_point

    try:
        with np.errstate(all="ignore"):
            out = simple_shear_point(material, sigma_n, gamma_max, dgamma=SIMPLE_SHEAR_DGAMMA)
        phi = np.degrees(np.arctan(out["tau"] / sigma_n))
        if not np.all(np.isfinite(phi)):
            raise RuntimeError("non-finite stress")
        i = int(np.argmax(phi))
        return {"phi_w_peak_deg": float(phi[i]), "gamma_peak": float(out["gamma"][i]),
                "phi_w_end_deg": float(phi[-1]), "gamma_end": float(gamma_max), "error": None}
    except RuntimeError as exc:
        return {"phi_w_peak_deg": None, "gamma_peak": None, "phi_w_end_deg": None,
                "gamma_end": float(gamma_max), "error": str(exc)}


def _interp_materials(ma, mb, w):
    """Parameters interpolated with weight ``w`` of ``mb`` (log for moduli and strains)."""
    lin = lambda a, b: (1 - w) * a + w * b  # noqa: E731
    lg = lambda a, b: math.exp((1 - w) * math.log(a) + w * math.log(b))  # noqa: E731

    def cap(m):
        if m.psi_max_deg is not None:
            return m.psi_max_deg
        return math.degrees(math.asin(float(m.law(m.gamma_p)["s_psi"])))  # Rowe at the peak

    phip = lin(ma.phip_deg, mb.phip_deg)
    phir = min(lin(ma.phir_deg, mb.phir_deg), phip)
    G = lg(ma.G, mb.G)
    return dataclasses.replace(
        ma, G=G, Gc=ma.Gc / ma.G * G, nu=lin(ma.nu, mb.nu), phi0_deg=min(lin(ma.phi0_deg, mb.phi0_deg), phip),
        phip_deg=phip, phir_deg=phir, phicv_deg=phir, gamma_p=lg(ma.gamma_p, mb.gamma_p),
        gamma_r=lg(ma.gamma_r, mb.gamma_r), e0=lin(ma.e0, mb.e0),
        psi_max_deg=None if ma.psi_max_deg is None and mb.psi_max_deg is None
        else lin(cap(ma), cap(mb)))


def calibrate_runs(runs, sigma_ref: float = 1e5, *, pick: str = "interpolate", tol_deg: float = 1.0,
                   **kw) -> Calibration:
    """Fit every run (:func:`fit_run`, keyword options passed on) and choose the material.

    ``pick="interpolate"``: between the two runs bracketing ``sigma_ref`` (linear in
    ln sigma_c; angles and nu linearly, G, gamma_p, gamma_r logarithmically), the nearest run
    outside their range; ``"nearest"``: the run nearest in ln sigma_c (the lower on a tie).
    Does not check the tolerance; call :meth:`Calibration.check`.
    """
    if not runs:
        raise ValueError("no triax runs given")
    if not (math.isfinite(sigma_ref) and sigma_ref > 0):
        raise ValueError(f"sigma_ref = {sigma_ref:g} must be > 0 [Pa]")
    if pick not in PICKS:
        raise ValueError(f"pick {pick!r}: valid {', '.join(PICKS)}")
    models = sorted({r.config.model for r in runs})
    if len(models) > 1:
        raise ValueError(f"runs mix particle models ({', '.join(models)}); calibrate one model at a time")
    sc = [r.sigma_c for r in runs]
    if len(set(sc)) != len(sc):
        raise ValueError("two runs have the same sigma_c; give one run per confining pressure")
    fits = sorted((fit_run(r, **kw) for r in runs), key=lambda f: f.sigma_c)
    ls = np.log([f.sigma_c for f in fits])
    lr = math.log(sigma_ref)
    kPa = lambda s: f"{s / 1e3:g} kPa"  # noqa: E731
    weight = None
    if pick == "interpolate" and ls[0] < lr < ls[-1]:
        j = int(np.searchsorted(ls, lr))
        a, b = fits[j - 1], fits[j]
        if math.isclose(ls[j], lr):
            mat, used = b.material, (b.label,)
            choice = f"run {b.label} (sigma_c = {kPa(b.sigma_c)} = sigma_ref)"
        else:
            weight = (lr - ls[j - 1]) / (ls[j] - ls[j - 1])
            mat = _interp_materials(a.material, b.material, weight)
            used = (a.label, b.label)
            choice = (f"interpolated at sigma_ref = {kPa(sigma_ref)} between {a.label} "
                      f"({kPa(a.sigma_c)}) and {b.label} ({kPa(b.sigma_c)}), weight {weight:.3f} "
                      "on the upper (linear in ln sigma_c)")
    else:
        j = int(np.argmin(np.abs(ls - lr) - 1e-12 * np.arange(len(ls))[::-1]))
        f = fits[j]
        mat, used = f.material, (f.label,)
        choice = f"run {f.label} (sigma_c = {kPa(f.sigma_c)}), the nearest to sigma_ref = {kPa(sigma_ref)}"
    return Calibration(material=mat, fits=fits, sigma_ref=float(sigma_ref), choice=choice,
                       used=used, weight=weight, simple_shear=simple_shear_check(mat, sigma_ref),
                       tol_deg=float(tol_deg))


# ---------------------------------------------------------------------- report
def calibration_summary(c: Calibration) -> dict:
    """The calibration as plain numbers (the pipeline's ``calibrate_<model>.json``): how the
    material was chosen, per run the DEM's and the element test's phi_max, phi_res, psi [deg]
    and the DEM's E [Pa], nu, the fitted material's parameters and its simple-shear check."""
    fits = [{"run": f.label, "sigma_c": f.sigma_c, "used": f.label in c.used,
             "E": f.dem.E, "nu": f.dem.nu, "rms_deg": f.rms_deg,
             **{k: {"dem": getattr(f.dem, k), "fe": getattr(f.fe, k)}
                for k in ("phi_max_deg", "phi_res_deg", "psi_deg")}} for f in c.fits]
    m = c.material
    return {"choice": c.choice, "used": list(c.used), "weight": c.weight,
            "sigma_ref": c.sigma_ref, "tol_deg": c.tol_deg,
            "element": c.fits[0].mode, "dilatancy": c.fits[0].dilatancy,
            "elastic": c.fits[0].elastic, "fits": fits,
            "params": {"G": m.G, "nu": m.nu, "phi0_deg": m.phi0_deg, "phip_deg": m.phip_deg,
                       "phir_deg": m.phir_deg, "gamma_p": m.gamma_p, "gamma_r": m.gamma_r,
                       "psi_max_deg": m.psi_max_deg, "e0": m.e0, "d50": m.d50, "l": m.l},
            "simple_shear": dict(c.simple_shear)}


def format_fit(f: RunFit) -> str:
    """The table of one run: stats.json, the DEM history's measures, the element test."""
    d, e, m = f.dem, f.fe, f.material
    rep = f.reported or {}
    ps = f.mode == "plane_strain"
    # (name, stats.json key, scale, DEM value, element value, format)
    rows = [("E [MPa]" + (" (material)" if ps else ""), "E", 1e-6, d.E, m.E if ps else e.E, "{:.2f}"),
            ("nu" + (" (material)" if ps else ""), "nu", 1.0, d.nu, m.nu if ps else e.nu, "{:.4f}"),
            ("E initial tangent [MPa]", None, 1e-6, d.E_tangent, m.E if ps else e.E_tangent, "{:.2f}"),
            ("phi_max [deg]", "phi_max_deg", 1.0, d.phi_max_deg, e.phi_max_deg, "{:.2f}"),
            ("eps1 at peak [%]", "eps1_peak", 100.0, d.eps1_peak, e.eps1_peak, "{:.2f}"),
            ("psi [deg]", "psi_deg", 1.0, d.psi_deg, e.psi_deg, "{:.2f}"),
            (f"phi_res [deg] (eps1 >= {100 * d.res_from:g} %)", "phi_res_deg", 1.0, d.phi_res_deg,
             e.phi_res_deg, "{:.2f}")]
    head = f"{'quantity':<32} {'stats.json':>10} {'DEM':>10} {'element':>10} {'diff':>9}"
    lines = [f"run {f.label}: {f.model}, sigma_c = {f.sigma_c / 1e3:g} kPa, "
             f"{f.mode.replace('_', ' ')} element test", head, "-" * len(head)]
    for name, key, sc, a, b, fmt in rows:
        r = rep.get(key) if key else None
        rs = "-" if r is None else fmt.format(r * sc)
        a, b = a * sc, b * sc
        lines.append(f"{name:<32} {rs:>10} {fmt.format(a):>10} {fmt.format(b):>10} "
                     f"{fmt.format(b - a):>9}")
    if ps:
        lines.append("(plane strain: the element's elastic response is not a triaxial one; "
                     "the material's E, nu are shown)")
    cap = f"{m.psi_max_deg:.2f}" if m.psi_max_deg is not None else "none"
    lines.append(f"fit: phi0 = {m.phi0_deg:.2f}, phip = {m.phip_deg:.2f}, phir = phicv = "
                 f"{m.phir_deg:.2f} deg, gamma_p = {m.gamma_p:.4g}, gamma_r = {m.gamma_r:.4g}, "
                 f"psi_max = {cap} deg; G = {m.G / 1e6:.3f} MPa ({f.elastic}); rms "
                 f"{f.rms_deg:.3f} deg, {f.nfev} evaluations")
    return "\n".join(lines)


def format_calibration(c: Calibration) -> str:
    parts = [format_fit(f) for f in c.fits]
    m = c.material
    ss = c.simple_shear
    cap = f"{m.psi_max_deg:.2f}" if m.psi_max_deg is not None else "none"
    parts.append(
        f"material: {c.choice}\n  G = {m.G / 1e6:.3f} MPa, nu = {m.nu:.4f}, phi0 = {m.phi0_deg:.2f}, "
        f"phip = {m.phip_deg:.2f}, phir = phicv = {m.phir_deg:.2f} deg, gamma_p = {m.gamma_p:.4g}, "
        f"gamma_r = {m.gamma_r:.4g}, psi_max = {cap} deg, e0 = {m.e0:.3f}")
    if ss["error"] is None:
        parts.append(f"  in simple shear at {c.sigma_ref / 1e3:g} kPa (the layer's point driver): "
                     f"phi_w peak {ss['phi_w_peak_deg']:.2f} deg at gamma = {ss['gamma_peak']:.3f}, "
                     f"{ss['phi_w_end_deg']:.2f} deg at gamma = {ss['gamma_end']:g}")
    else:
        parts.append(f"  in simple shear at {c.sigma_ref / 1e3:g} kPa the point driver fails: "
                     f"{ss['error']}")
    return "\n\n".join(parts)
