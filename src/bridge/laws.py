"""Wall laws A(R_n), B(R_n), C(R_n): forms, fitting, evaluation and ``laws.json``.

The three interface ratios of the paper (section 5), measured in the DEM at the
residual state, as functions of the normalized roughness R_n:

* A = omega*d50/u   (rotation/slip of the wall grains),   eq 7: A ~= 0.5*R_n
* B = u/u_x         (slip / box displacement),           eq 8: B = 1 - R_n
* C = t'*d50/m'     (wall force / wall moment),          eq 9: C = 1/R_n

valid for 0 <= R_n < R_n,crit = 0.75; for R_n >= R_n,crit the wall is fully rough
(omega = u = v = 0).  :meth:`Laws.evaluate` applies that regime switch and clamps
A >= 0 and 0 <= B <= 1.  At R_n = 0 the singular forms of C give ``float("inf")``
(the couple-free limit d50/C = 0); JSON output writes it as the string ``"inf"``.

Forms (``FORMS``) are fitted with ``scipy.optimize.curve_fit`` over a domain:
``"interface"`` (runs with R_n < R_n,crit, the default) or ``"all"`` (every run,
e.g. the paper's "hyperbolic in 0 <= R_n <= 2" description of B).  Weights: the
per-run standard errors ``<q>_err`` with ``absolute_sigma=True`` when every run has
them; otherwise A and B are weighted uniformly and C relatively (sigma ~ C, since C
spans decades), and the standard errors are scaled by the residual scatter.
AIC (and AICc) compare forms fitted to the same points.

This module imports only numpy at import time; scipy is imported inside the fit.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from . import reference

SCHEMA = "dembc.laws"
SCHEMA_VERSION = 1
QUANTITIES = ("A", "B", "C")
DOMAINS = ("interface", "all")
RN_CRIT = reference.RN_CRIT
FULLY_ROUGH = {"u": 0.0, "v": 0.0, "omega": 0.0}


class LawsError(ValueError):
    """Bad laws input or a fit that cannot be done (one line: what, why)."""


# ---- forms ------------------------------------------------------------------------
def _loglog(x, y):
    """(intercept, slope) of ln y = i + s ln x over the points with x, y > 0, or None."""
    m = (x > 0) & (y > 0)
    if np.count_nonzero(m) < 2 or np.ptp(np.log(x[m])) == 0:
        return None
    s, i = np.polyfit(np.log(x[m]), np.log(y[m]), 1)
    return i, s


def _p0_power(x, y):                 # y = a x^p
    ll = _loglog(x, y)
    return (0.5, 1.0) if ll is None else (math.exp(ll[0]), ll[1])


def _p0_one_minus_power(x, y):       # 1 - y = b x^p
    ll = _loglog(x, 1.0 - y)
    return (1.0, 1.0) if ll is None else (math.exp(ll[0]), ll[1])


def _p0_hill(x, y):                  # 1/y - 1 = (x/r)^n
    m = (y > 0) & (y < 1)
    ll = _loglog(x[m], 1.0 / y[m] - 1.0) if np.any(m) else None
    if ll is None or ll[1] <= 0:
        return (0.4, 2.0)
    return (math.exp(-ll[0] / ll[1]), ll[1])


def _p0_inverse_power(x, y):         # y = c x^-p
    ll = _loglog(x, y)
    return (1.0, 1.0) if ll is None else (math.exp(ll[0]), -ll[1])


def _inv(Rn, c):
    with np.errstate(divide="ignore"):
        return np.divide(c, Rn)


def _inv_power(Rn, c, p):
    with np.errstate(divide="ignore"):
        return c * np.power(Rn, -p)


@dataclass(frozen=True)
class Form:
    """A law family y = func(R_n, *params) for one quantity."""
    quantity: str
    name: str
    params: tuple
    func: Callable
    symbolic: str            #: e.g. "A = a*Rn"
    template: str            #: e.g. "A = {a:.4g}*Rn"
    bounds: tuple            #: (lower, upper), one entry per parameter
    p0: Callable             #: (Rn, y) -> initial guess
    source: str = "alternative"
    singular_at_zero: bool = False   #: y -> inf as Rn -> 0 (C forms)

    def expression(self, params: Mapping[str, float]) -> str:
        return self.template.format(**params)


_INF = np.inf
FORMS: dict[str, dict[str, Form]] = {
    "A": {
        "linear": Form("A", "linear", ("a",), lambda Rn, a: a * Rn, "A = a*Rn",
                       "A = {a:.4g}*Rn", ((0.0,), (_INF,)), lambda x, y: (0.5,),
                       source="paper eq 7"),
        "power": Form("A", "power", ("a", "p"), lambda Rn, a, p: a * np.power(Rn, p),
                      "A = a*Rn^p", "A = {a:.4g}*Rn^{p:.4g}", ((0.0, 0.0), (_INF, 10.0)),
                      _p0_power),
    },
    "B": {
        "linear": Form("B", "linear", ("b",), lambda Rn, b: 1.0 - b * Rn, "B = 1 - b*Rn",
                       "B = 1 - {b:.4g}*Rn", ((0.0,), (_INF,)), lambda x, y: (1.0,),
                       source="paper eq 8"),
        "power": Form("B", "power", ("b", "p"), lambda Rn, b, p: 1.0 - b * np.power(Rn, p),
                      "B = 1 - b*Rn^p", "B = 1 - {b:.4g}*Rn^{p:.4g}",
                      ((0.0, 0.0), (_INF, 10.0)), _p0_one_minus_power),
        "hill": Form("B", "hill", ("r", "n"),
                     lambda Rn, r, n: 1.0 / (1.0 + np.power(Rn / r, n)),
                     "B = 1/(1 + (Rn/r)^n)", "B = 1/(1 + (Rn/{r:.4g})^{n:.4g})",
                     ((1e-9, 0.1), (_INF, 20.0)), _p0_hill),
    },
    "C": {
        "inverse": Form("C", "inverse", ("c",), _inv, "C = c/Rn", "C = {c:.4g}/Rn",
                        ((0.0,), (_INF,)), lambda x, y: (1.0,), source="paper eq 9",
                        singular_at_zero=True),
        "power": Form("C", "power", ("c", "p"), _inv_power, "C = c*Rn^-p",
                      "C = {c:.4g}*Rn^-{p:.4g}", ((0.0, 0.0), (_INF, 5.0)),
                      _p0_inverse_power, singular_at_zero=True),
    },
}

#: The paper's forms (eqs 7-9), the default primary laws.
PAPER_FORMS = {"A": "linear", "B": "linear", "C": "inverse"}

#: (form, domain) pairs fitted by default for each quantity; the first is the primary.
DEFAULT_CANDIDATES = {
    "A": (("linear", "interface"), ("power", "interface")),
    "B": (("linear", "interface"), ("power", "interface"), ("hill", "interface"),
          ("hill", "all")),
    "C": (("inverse", "interface"), ("power", "interface"), ("inverse", "all"),
          ("power", "all")),
}


def get_form(quantity: str, name: str) -> Form:
    if quantity not in FORMS:
        raise LawsError(f"unknown quantity {quantity!r}; known: A, B, C")
    if name not in FORMS[quantity]:
        raise LawsError(f"unknown form {name!r} for {quantity}; known: "
                        f"{', '.join(FORMS[quantity])}")
    return FORMS[quantity][name]


# ---- one fitted law ---------------------------------------------------------------
@dataclass(frozen=True)
class Law:
    """One law y(R_n) of one quantity: form, coefficients, uncertainty, goodness of fit."""
    quantity: str
    form: str
    params: Mapping[str, float]
    stderr: Mapping[str, float | None]
    Rn_range: tuple                     #: (lo, hi) of the R_n values it was fitted on
    domain: str = "interface"
    Rn_crit: float = RN_CRIT
    r2: float | None = None             #: weighted coefficient of determination
    aic: float | None = None
    aicc: float | None = None
    n_points: int = 0
    chi2_dof: float | None = None       #: weighted chi^2 / (n - k)
    sigma: str = ""                     #: how the points were weighted
    cov: tuple | None = None            #: covariance matrix of params (order of the form)
    alternatives: tuple = ()            #: other Laws fitted to compare (no nesting)
    skipped: tuple = ()                 #: ({"form", "domain", "reason"}, ...) not fitted
    excluded: tuple = ()                #: ({"Rn", "value", "reason"}, ...) points left out

    @property
    def spec(self) -> Form:
        return get_form(self.quantity, self.form)

    @property
    def expression(self) -> str:
        return self.spec.expression(self.params)

    def raw(self, Rn):
        """The law value at Rn (scalar or array), unclamped; inf where singular."""
        x = np.asarray(Rn, dtype=float)
        y = self.spec.func(x, *(self.params[p] for p in self.spec.params))
        y = np.asarray(y, dtype=float)
        if self.spec.singular_at_zero:          # 0 * inf -> inf: the Rn -> 0 limit
            y = np.where((x == 0.0) & np.isnan(y), np.inf, y)
        return float(y) if y.ndim == 0 else y

    def __call__(self, Rn):
        """The law value, clamped to its physical range (A >= 0, 0 <= B <= 1, C >= 0)."""
        y = self.raw(Rn)
        hi = 1.0 if self.quantity == "B" else np.inf
        y = np.clip(y, 0.0, hi)
        return float(y) if np.ndim(y) == 0 else y

    def to_dict(self) -> dict:
        d = {"form": self.form, "expression": self.expression, "domain": self.domain,
             "params": dict(self.params), "stderr": dict(self.stderr),
             "Rn_range": list(self.Rn_range), "Rn_crit": self.Rn_crit, "r2": self.r2,
             "aic": self.aic, "aicc": self.aicc, "n_points": self.n_points,
             "chi2_dof": self.chi2_dof, "sigma": self.sigma,
             "cov": None if self.cov is None else [list(r) for r in self.cov]}
        if self.alternatives:
            d["alternatives"] = [a.to_dict() for a in self.alternatives]
        if self.skipped:
            d["skipped"] = [dict(s) for s in self.skipped]
        if self.excluded:
            d["excluded"] = [dict(s) for s in self.excluded]
        return d


# ---- points and fitting -------------------------------------------------------------
@dataclass(frozen=True)
class Points:
    """Measured values of one quantity: R_n, value (NaN = undefined), optional std. error."""
    quantity: str
    Rn: np.ndarray
    value: np.ndarray
    err: np.ndarray | None = None

    def select(self, domain: str, Rn_crit: float, positive_Rn: bool = False) -> "Points":
        m = np.isfinite(self.value)
        if domain == "interface":
            m &= self.Rn < Rn_crit
        if positive_Rn:
            m &= self.Rn > 0
        return Points(self.quantity, self.Rn[m], self.value[m],
                      None if self.err is None else self.err[m])


def _clean(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def fit_law(points: Points, form: str, domain: str = "interface",
            Rn_crit: float = RN_CRIT) -> Law:
    """Fit one form to ``points`` over ``domain`` with scipy.optimize.curve_fit.

    Raises :class:`LawsError` when there are too few points (n <= number of
    parameters), fewer distinct R_n than parameters, or the fit does not converge.
    """
    from scipy.optimize import OptimizeWarning, curve_fit

    spec = get_form(points.quantity, form)
    if domain not in DOMAINS:
        raise LawsError(f"unknown fit domain {domain!r}; known: {', '.join(DOMAINS)}")
    pts = points.select(domain, Rn_crit, positive_Rn=spec.singular_at_zero)
    excluded = ()
    if points.quantity == "C" and np.any(pts.value <= 0):
        # the C forms are positive: a wall couple of the opposite sense (C <= 0, e.g.
        # counter-rotating grains trapped in rough grooves) is outside the law; record it
        bad = pts.value <= 0
        excluded = tuple({"Rn": float(r), "value": float(v), "reason": "C <= 0: the wall couple "
                          "has the opposite sense to t' (outside the positive C laws)"}
                         for r, v in zip(pts.Rn[bad], pts.value[bad]))
        pts = Points(pts.quantity, pts.Rn[~bad], pts.value[~bad],
                     None if pts.err is None else pts.err[~bad])
    x, y = pts.Rn, pts.value
    n, k = len(x), len(spec.params)
    where = ("0 <= R_n < %g" % Rn_crit) if domain == "interface" else "all R_n"
    if n <= k:
        raise LawsError(f"{spec.symbolic} ({form}) needs at least {k + 1} points with "
                        f"{where}{' and R_n > 0' if spec.singular_at_zero else ''}; got {n}")
    if len(np.unique(x)) < k:
        raise LawsError(f"{spec.symbolic} ({form}) needs {k} distinct R_n; got "
                        f"{len(np.unique(x))}")
    if pts.err is not None:
        sigma, absolute = pts.err, True
        how = f"per-run standard errors {points.quantity}_err (absolute_sigma)"
        if np.any(sigma <= 0):
            raise LawsError(f"{points.quantity}_err must be > 0 to weight the fit; got "
                            f"{sigma.min():g}")
    elif points.quantity == "C":
        if np.any(y <= 0):
            raise LawsError(f"C must be > 0 for relative weights; got {y.min():g} "
                            f"at R_n = {x[np.argmin(y)]:g}")
        sigma, absolute = np.abs(y), False
        how = "relative (sigma ~ C), scaled by the residual scatter"
    else:
        sigma, absolute = None, False
        how = "uniform, scaled by the residual scatter"

    lo, hi = (np.asarray(b, float) for b in spec.bounds)
    p0 = np.asarray(spec.p0(x, y), float)
    span = np.where(np.isfinite(hi - lo), hi - lo, np.maximum(1.0, np.abs(p0)))
    p0 = np.clip(np.nan_to_num(p0, nan=1.0), lo + 1e-6 * span, hi - 1e-6 * span)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OptimizeWarning)
        try:
            popt, pcov = curve_fit(spec.func, x, y, p0=p0, sigma=sigma,
                                   absolute_sigma=absolute, bounds=(lo, hi), max_nfev=20000,
                                   xtol=1e-14, ftol=1e-14, gtol=1e-14)
        except (RuntimeError, ValueError) as exc:
            raise LawsError(f"fit of {spec.symbolic} did not converge: {exc}") from None
    if not np.all(np.isfinite(pcov)):
        raise LawsError(f"{spec.symbolic}: parameters not determined by the data "
                        f"(n = {n}, R_n = {sorted(set(x.tolist()))})")

    w = np.ones_like(y) if sigma is None else 1.0 / np.asarray(sigma) ** 2
    r = y - spec.func(x, *popt)
    chi2 = float(np.sum(w * r * r))
    ybar = np.sum(w * y) / np.sum(w)
    sst = float(np.sum(w * (y - ybar) ** 2))
    K = k if absolute else k + 1          # unknown error scale counts as a parameter
    if absolute:
        aic = chi2 + 2 * K
    else:
        aic = n * math.log(chi2 / n) + 2 * K if chi2 > 0 else -math.inf
    aicc = aic + 2 * K * (K + 1) / (n - K - 1) if n - K - 1 > 0 else math.nan
    names = spec.params
    return Law(
        quantity=points.quantity, form=form, domain=domain, Rn_crit=Rn_crit,
        params={p: float(v) for p, v in zip(names, popt)},
        stderr={p: _clean(math.sqrt(max(pcov[i, i], 0.0))) for i, p in enumerate(names)},
        Rn_range=(float(x.min()), float(x.max())),
        r2=_clean(1.0 - chi2 / sst) if sst > 0 else None,
        aic=_clean(aic), aicc=_clean(aicc), n_points=n, chi2_dof=_clean(chi2 / (n - k)),
        sigma=how, cov=tuple(tuple(float(c) for c in row) for row in pcov), excluded=excluded)


def fit_quantity(points: Points, candidates: Sequence[tuple[str, str]],
                 Rn_crit: float = RN_CRIT) -> Law:
    """Fit the first (form, domain) as the primary law, the rest as alternatives.

    The primary fit must succeed; an alternative that cannot be fitted (too few
    points, ...) is listed in ``skipped`` with the reason.
    """
    (form, domain), rest = candidates[0], candidates[1:]
    primary = fit_law(points, form, domain, Rn_crit)
    alts, skipped = [], []
    for f, d in rest:
        try:
            alts.append(fit_law(points, f, d, Rn_crit))
        except LawsError as exc:
            skipped.append({"form": f, "domain": d, "reason": str(exc)})
    return replace(primary, alternatives=tuple(alts), skipped=tuple(skipped))


def check_forms(forms: Mapping[str, str]) -> None:
    """Raise LawsError unless ``forms`` maps A/B/C to known "form" or "form:domain"."""
    for q, f in forms.items():
        if q not in QUANTITIES:
            raise LawsError(f"unknown quantity {q!r} in forms; known: A, B, C")
        _candidates(q, f)


def _candidates(quantity: str, primary: str | None) -> tuple:
    """Default candidates, with ``primary`` ("form" or "form:domain") moved first."""
    cands = list(DEFAULT_CANDIDATES[quantity])
    if primary:
        f, _, d = primary.partition(":")
        d = d or "interface"
        get_form(quantity, f)
        if d not in DOMAINS:
            raise LawsError(f"unknown fit domain {d!r} in {quantity}={primary}; "
                            f"known: {', '.join(DOMAINS)}")
        if (f, d) in cands:
            cands.remove((f, d))
        cands.insert(0, (f, d))
    return tuple(cands)


def _tool_version() -> str:
    try:
        from importlib.metadata import version
        return f"dembc {version('dembc')}"
    except Exception:  # pragma: no cover - not installed
        return "dembc (unknown version)"


def fit_points(points: Mapping[str, Points], Rn_crit: float = RN_CRIT,
               forms: Mapping[str, str] | None = None,
               provenance: Mapping | None = None) -> "Laws":
    """Fit A, B and C from per-quantity points; ``forms`` picks the primary form of
    each quantity as "form" or "form:domain" (default: the paper's forms, interface)."""
    if not (isinstance(Rn_crit, (int, float)) and math.isfinite(Rn_crit) and Rn_crit > 0):
        raise LawsError(f"Rn_crit must be a number > 0; got {Rn_crit!r}")
    forms = dict(forms or {})
    check_forms(forms)
    laws = {q: fit_quantity(points[q], _candidates(q, forms.get(q)), Rn_crit)
            for q in QUANTITIES}
    prov = {"tool": _tool_version(),
            "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            **dict(provenance or {})}
    return Laws(A=laws["A"], B=laws["B"], C=laws["C"], Rn_crit=float(Rn_crit),
                provenance=prov)


def points_from_stats(runs: Sequence, Rn_crit: float = RN_CRIT) -> dict[str, Points]:
    """Check a set of :class:`~bridge.stats.InterfaceStats` and collect A, B, C points.

    Errors (LawsError, naming the run): no runs; fewer than two runs with
    R_n < Rn_crit; mixed particle models; the same run twice (same R_n, model, seed
    and settings), above all with conflicting results; A undefined (slip u = 0) or C
    undefined (m' = 0) for a run with 0 < R_n < Rn_crit; ``<q>_err`` given for only
    some runs.
    """
    runs = list(runs)
    if not runs:
        raise LawsError("no runs given: pass stats.json files (or use --paper)")
    models = sorted({s.model for s in runs})
    if len(models) > 1:
        counts = ", ".join(f"{m}: {sum(s.model == m for s in runs)}" for m in models)
        raise LawsError(f"runs mix particle models ({counts}); fit one model at a time")
    seen: dict = {}
    for s in runs:
        c = s.config
        key = (c.model, c.Rn, c.seed, c.d50, c.sigma_n, c.e0, c.box, c.mode, c.velocity,
               c.density_scaling)
        if key in seen:
            o = seen[key]
            diff = [q for q in QUANTITIES if o.value(q) != s.value(q)]
            what = (f"conflicting values ({', '.join(f'{q}: {o.value(q)} vs {s.value(q)}' for q in diff)})"
                    if diff else "identical results (listed twice?)")
            raise LawsError(f"duplicate run at R_n = {c.Rn:g} (same model, seed and "
                            f"settings): {o.label} and {s.label} with {what}")
        seen[key] = s
    inside = [s for s in runs if s.Rn < Rn_crit]
    if len(inside) < 2:
        raise LawsError(f"need at least 2 runs with 0 <= R_n < {Rn_crit:g} to fit the laws "
                        f"with standard errors; got {len(inside)} of {len(runs)} run(s)"
                        + (f" ({inside[0].label})" if inside else ""))
    for s in inside:
        if s.results.A is None:
            raise LawsError(f"{s.label}: slip u = 0 at R_n = {s.Rn:g} < {Rn_crit:g}, so "
                            f"A = omega*d50/u is undefined (a fully rough wall); drop the "
                            f"run or lower --rn-crit below {s.Rn:g}")
        if s.results.C is None and s.Rn > 0:
            raise LawsError(f"{s.label}: m' = 0 at R_n = {s.Rn:g} < {Rn_crit:g}, so "
                            f"C = t'*d50/m' is undefined; drop the run")
    Rn = np.array([s.Rn for s in runs], float)
    out = {}
    for q in QUANTITIES:
        val = np.array([np.nan if s.value(q) is None else s.value(q) for s in runs], float)
        defined = [s for s in runs if s.value(q) is not None]    # null A, C carry no error
        given = [s.err(q) is not None for s in defined]
        if any(given) and not all(given):
            missing = next(s.label for s, g in zip(defined, given) if not g)
            raise LawsError(f"{q}_err is given in {sum(given)} of {len(defined)} runs that have "
                            f"{q} (not in {missing}); give it in all of them or in none")
        err = None
        if given and all(given):
            err = np.array([np.nan if s.value(q) is None else s.err(q) for s in runs], float)
            bad = [s.label for s in defined if s.err(q) <= 0]
            if bad:
                raise LawsError(f"{bad[0]}: {q}_err = 0 cannot weight the fit (give a "
                                f"positive standard error or none)")
        out[q] = Points(q, Rn, val, err)
    return out


def fit_laws(runs: Sequence, Rn_crit: float = RN_CRIT,
             forms: Mapping[str, str] | None = None) -> "Laws":
    """Fit A, B, C from DEM runs (:class:`~bridge.stats.InterfaceStats`)."""
    runs = list(runs)
    pts = points_from_stats(runs, Rn_crit)
    prov = {"source": "runs", "model": runs[0].model, "Rn_crit": float(Rn_crit),
            "runs": [{"path": s.path, "Rn": s.Rn, "model": s.model, "seed": s.config.seed,
                      "schema_version": s.schema_version} for s in runs]}
    return fit_points(pts, Rn_crit, forms, prov)


def paper_points(model: str = "clumps") -> dict[str, Points]:
    """The paper's reported A (Table 3), B (section 4.2.2) and C (section 4.2.5) points."""
    out = {}
    for q in QUANTITIES:
        pts = reference.points(q, model)
        if not pts:
            raise LawsError(f"the paper reports no {q} values for {model}")
        out[q] = Points(q, np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    return out


def fit_paper(Rn_crit: float = RN_CRIT, forms: Mapping[str, str] | None = None,
              model: str = "clumps") -> "Laws":
    """Fit the laws to the paper's own reported values (clumps by default)."""
    prov = {"source": "paper", "model": model, "Rn_crit": float(Rn_crit), "runs": [],
            "data": "Table 3 (A), section 4.2.2 slip percentages (B), section 4.2.5 "
                    "(C at R_n = 2, 0.1, 0.01)", "reference": reference.CITATION}
    return fit_points(paper_points(model), Rn_crit, forms, prov)


# ---- the laws set -----------------------------------------------------------------
def _check_Rn(Rn) -> float:
    if isinstance(Rn, bool) or not isinstance(Rn, (int, float, np.floating, np.integer)):
        raise ValueError(f"R_n must be a number, got {Rn!r}")
    Rn = float(Rn)
    if math.isnan(Rn):
        raise ValueError("R_n must be a number, got nan")
    if Rn < 0:
        raise ValueError(f"R_n must be >= 0 (normalized roughness), got {Rn:g}")
    return Rn


@dataclass(frozen=True)
class Laws:
    """A(R_n), B(R_n), C(R_n), the fully rough threshold and where they came from."""
    A: Law
    B: Law
    C: Law
    Rn_crit: float = RN_CRIT
    provenance: Mapping = field(default_factory=dict)

    def law(self, quantity: str) -> Law:
        return {"A": self.A, "B": self.B, "C": self.C}[quantity]

    def regime(self, Rn: float) -> str:
        """"fully_rough" for R_n >= Rn_crit, else "interface"."""
        return "fully_rough" if _check_Rn(Rn) >= self.Rn_crit else "interface"

    def in_range(self, Rn: float) -> bool:
        """True when every law was fitted over an R_n range that contains Rn."""
        Rn = _check_Rn(Rn)
        return all(l.Rn_range[0] <= Rn <= l.Rn_range[1] for l in (self.A, self.B, self.C))

    def evaluate(self, Rn: float) -> dict:
        """{"Rn", "A", "B", "C", "regime"} at Rn.

        Interface regime (R_n < Rn_crit): A >= 0 and 0 <= B <= 1 (clamped law
        values); C is the law value, ``float("inf")`` at R_n = 0 for c/R_n-type forms.
        Fully rough (R_n >= Rn_crit): A = 0 and B = 0 (omega = u = v = 0 at the wall);
        C is the (extrapolated) law value, for information only: the FE does not apply
        it there.  Negative or NaN R_n raises ValueError.
        """
        Rn = _check_Rn(Rn)
        C = self.C(Rn)
        if Rn >= self.Rn_crit:
            return {"Rn": Rn, "A": 0.0, "B": 0.0, "C": C, "regime": "fully_rough"}
        return {"Rn": Rn, "A": self.A(Rn), "B": self.B(Rn), "C": C, "regime": "interface"}

    @classmethod
    def paper(cls) -> "Laws":
        """The paper's eqs 7-9 exactly: A = 0.5 R_n, B = 1 - R_n, C = 1/R_n, Rn_crit 0.75."""
        how = "published equation (not fitted)"
        rng = (0.0, reference.RN_CRIT)
        mk = lambda q, f, p: Law(q, f, p, {k: None for k in p}, rng, "interface",
                                 reference.RN_CRIT, sigma=how)
        return cls(A=mk("A", "linear", {"a": reference.EQ7_A_SLOPE}),
                   B=mk("B", "linear", {"b": reference.EQ8_B_SLOPE}),
                   C=mk("C", "inverse", {"c": reference.EQ9_C_COEFF}),
                   Rn_crit=reference.RN_CRIT,
                   provenance={"source": "paper eqs 7-9", "reference": reference.CITATION,
                               "runs": []})

    # ---- laws.json ------------------------------------------------------------------
    def to_dict(self) -> dict:
        p = Laws.paper()
        return {"schema": SCHEMA, "schema_version": SCHEMA_VERSION,
                "A": self.A.to_dict(), "B": self.B.to_dict(), "C": self.C.to_dict(),
                "Rn_crit": self.Rn_crit, "fully_rough": dict(FULLY_ROUGH),
                "provenance": dict(self.provenance),
                "paper": {**{q: {"form": p.law(q).form, "expression": p.law(q).expression,
                                 "params": dict(p.law(q).params)} for q in QUANTITIES},
                          "Rn_crit": p.Rn_crit, "reference": reference.CITATION}}

    def dumps(self) -> str:
        return json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"

    @classmethod
    def from_dict(cls, data: Any, source: str = "<laws>") -> "Laws":
        return _parse_laws(data, source)

    @classmethod
    def read(cls, path: str | os.PathLike) -> "Laws":
        p = Path(path)
        text = p.read_text(encoding="utf-8")
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise LawsError(f"{p}: not valid JSON ({exc})") from None
        return _parse_laws(data, str(p))

    def write(self, path: str | os.PathLike) -> None:
        """Write ``laws.json`` atomically (temp file in the same folder, os.replace)."""
        from .stats import atomic_write_text
        text = self.dumps()                    # fails (nothing written) on NaN/inf
        _parse_laws(json.loads(text), str(path))
        atomic_write_text(path, text)


def dumps_evaluation(result: Mapping) -> str:
    """One JSON object for :meth:`Laws.evaluate` output; infinity is written as "inf"."""
    out = {k: ("inf" if isinstance(v, float) and math.isinf(v) and v > 0 else v)
           for k, v in result.items()}
    return json.dumps(out, allow_nan=False)


# ---- laws.json validation ---------------------------------------------------------
def _lfail(source: str, where: str, why: str) -> LawsError:
    return LawsError(f"{source}: field '{where}': {why}")


def _opt_num(d: Mapping, key: str, where: str, source: str) -> float | None:
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _lfail(source, f"{where}.{key}", f"must be a finite number or null, got {v!r}")
    return float(v)


def _parse_law(d: Any, q: str, where: str, source: str, Rn_crit: float,
               nested: bool = True) -> Law:
    if not isinstance(d, dict):
        raise _lfail(source, where, "missing" if d is None else "must be an object")
    form = d.get("form")
    if form not in FORMS[q]:
        raise _lfail(source, f"{where}.form", f"must be one of {', '.join(FORMS[q])}; "
                     f"got {form!r}")
    spec = FORMS[q][form]
    params, stderr = d.get("params"), d.get("stderr", {})
    if not isinstance(params, dict) or set(params) != set(spec.params):
        raise _lfail(source, f"{where}.params", f"must hold exactly {', '.join(spec.params)}"
                     f" for form {form!r}; got {params!r}")
    for k, v in params.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise _lfail(source, f"{where}.params.{k}", f"must be a finite number, got {v!r}")
    if not isinstance(stderr, dict):
        raise _lfail(source, f"{where}.stderr", "must be an object")
    stderr = {k: _opt_num(stderr, k, f"{where}.stderr", source) for k in stderr}
    rng = d.get("Rn_range")
    if (not isinstance(rng, list) or len(rng) != 2
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in rng)
            or not (0 <= rng[0] <= rng[1] < math.inf)):
        raise _lfail(source, f"{where}.Rn_range", f"must be [lo, hi] with 0 <= lo <= hi; "
                     f"got {rng!r}")
    domain = d.get("domain", "interface")
    if domain not in DOMAINS:
        raise _lfail(source, f"{where}.domain", f"must be one of {', '.join(DOMAINS)}")
    own_crit = d.get("Rn_crit", Rn_crit)
    if own_crit != Rn_crit:
        raise _lfail(source, f"{where}.Rn_crit", f"{own_crit!r} differs from the top-level "
                     f"Rn_crit {Rn_crit!r}")
    n = d.get("n_points", 0)
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise _lfail(source, f"{where}.n_points", f"must be an integer >= 0, got {n!r}")
    cov = d.get("cov")
    alts = ()
    if nested and d.get("alternatives") is not None:
        if not isinstance(d["alternatives"], list):
            raise _lfail(source, f"{where}.alternatives", "must be a list")
        alts = tuple(_parse_law(a, q, f"{where}.alternatives[{i}]", source, Rn_crit, False)
                     for i, a in enumerate(d["alternatives"]))
    return Law(q, form, {k: float(v) for k, v in params.items()}, stderr,
               (float(rng[0]), float(rng[1])), domain, Rn_crit,
               r2=_opt_num(d, "r2", where, source), aic=_opt_num(d, "aic", where, source),
               aicc=_opt_num(d, "aicc", where, source), n_points=n,
               chi2_dof=_opt_num(d, "chi2_dof", where, source), sigma=str(d.get("sigma", "")),
               cov=None if cov is None else tuple(tuple(float(c) for c in r) for r in cov),
               alternatives=alts, skipped=tuple(d.get("skipped", ())),
               excluded=tuple(d.get("excluded", ())))


def _parse_laws(data: Any, source: str) -> Laws:
    if not isinstance(data, dict):
        raise LawsError(f"{source}: not a laws object")
    if data.get("schema") != SCHEMA:
        raise _lfail(source, "schema", f"must be {SCHEMA!r}, got {data.get('schema')!r}")
    ver = data.get("schema_version")
    if isinstance(ver, bool) or not isinstance(ver, int) or ver < 1:
        raise _lfail(source, "schema_version", f"must be an integer >= 1, got {ver!r}")
    if ver > SCHEMA_VERSION:
        raise _lfail(source, "schema_version", f"{ver} is newer than this dembc reads "
                     f"({SCHEMA_VERSION}); upgrade dembc")
    crit = data.get("Rn_crit")
    if isinstance(crit, bool) or not isinstance(crit, (int, float)) or not (
            math.isfinite(crit) and crit > 0):
        raise _lfail(source, "Rn_crit", f"must be a number > 0, got {crit!r}")
    fr = data.get("fully_rough")
    if fr != FULLY_ROUGH:
        raise _lfail(source, "fully_rough", f"must be {json.dumps(FULLY_ROUGH)}, got {fr!r}")
    laws = {q: _parse_law(data.get(q), q, q, source, float(crit)) for q in QUANTITIES}
    prov = data.get("provenance", {})
    if not isinstance(prov, dict):
        raise _lfail(source, "provenance", "must be an object")
    return Laws(**laws, Rn_crit=float(crit), provenance=prov)
