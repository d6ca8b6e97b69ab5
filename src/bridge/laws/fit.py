"""Fitting the law forms to measured A, B, C and wall friction points (scipy ``curve_fit``,
AIC)."""
from __future__ import annotations

import datetime as _dt
import math
import warnings
from dataclasses import dataclass, replace
from typing import Mapping, Sequence

import numpy as np

from .. import reference
from .forms import (ALL_QUANTITIES, DEFAULT_CANDIDATES, DOMAINS, FRICTION, FRICTION_SOURCES,
                    PAPER_FRICTION, QUANTITIES, RN_CRIT, LawsError, get_form)
from ..wall_friction import friction_key
from .model import Law, Laws
from .verdict import EXACT_FIT_1_MINUS_R2, aicc_of, with_verdict

__all__ = ["Points", "fit_law", "fit_quantity", "fit_friction", "check_forms", "fit_points",
           "points_from_stats", "points_from_aggregate", "friction_points", "fit_laws",
           "paper_points", "fit_paper"]


# ---- points and fitting -------------------------------------------------------------
@dataclass(frozen=True)
class Points:
    """Measured values of one quantity: R_n, value (NaN = undefined), optional std. error.

    ``n`` set: each point is the mean of ``n`` replicate runs (seeds) and ``err`` its standard
    error s.e. = sd/sqrt(n) (NaN where n < 2): :func:`fit_law` weights by w = 1/s.e.² when every
    point it fits has an s.e. > 0, else fits unweighted and says so (``Law.sigma``)."""
    quantity: str
    Rn: np.ndarray
    value: np.ndarray
    err: np.ndarray | None = None
    n: np.ndarray | None = None
    source: str | None = None       #: the stats.json result the values come from, if named

    def _take(self, m) -> "Points":
        return Points(self.quantity, self.Rn[m], self.value[m],
                      None if self.err is None else self.err[m],
                      None if self.n is None else self.n[m], self.source)

    def select(self, domain: str, Rn_crit: float, positive_Rn: bool = False) -> "Points":
        m = np.isfinite(self.value)
        if domain == "interface":
            m &= self.Rn < Rn_crit
        if positive_Rn:
            m &= self.Rn > 0
        return self._take(m)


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
        pts = pts._take(~bad)
    x, y = pts.Rn, pts.value
    n, k = len(x), len(spec.params)
    where = ("0 <= R_n < %g" % Rn_crit) if domain == "interface" else "all R_n"
    if n <= k:
        raise LawsError(f"{spec.symbolic} ({form}) needs at least {k + 1} points with "
                        f"{where}{' and R_n > 0' if spec.singular_at_zero else ''}; got {n}")
    if len(np.unique(x)) < k:
        raise LawsError(f"{spec.symbolic} ({form}) needs {k} distinct R_n; got "
                        f"{len(np.unique(x))}")
    fallback = ""
    if pts.n is not None:                 # replicate means: weighted only if every s.e. > 0
        ok = pts.err is not None and np.all(np.isfinite(pts.err) & (pts.err > 0))
        if not ok:
            lack = sorted({float(r) for r, e in zip(x, pts.err if pts.err is not None
                                                    else np.full(n, np.nan))
                           if not (np.isfinite(e) and e > 0)})
            fallback = (f"unweighted: no replicate s.e. > 0 at R_n = "
                        f"{', '.join(f'{r:g}' for r in lack)} (fewer than 2 seeds, or equal "
                        f"values): the means of {points.quantity}, ")
            pts = Points(pts.quantity, x, y)
    if pts.err is not None and pts.n is not None:
        sigma, absolute = pts.err, True
        how = (f"replicate standard errors: w = 1/s.e.², s.e. = sd/sqrt(n) of the mean "
               f"{points.quantity} over n = {_n_text(pts.n)} seeds (absolute_sigma)")
    elif pts.err is not None:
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
        how = fallback + "relative (sigma ~ C), scaled by the residual scatter"
    else:
        sigma, absolute = None, False
        how = fallback + "uniform, scaled by the residual scatter"

    lo, hi = (np.asarray(b, float) for b in spec.bounds)
    p0 = np.asarray(spec.p0(x, y), float)
    span = np.where(np.isfinite(hi - lo), hi - lo, np.maximum(1.0, np.abs(p0)))
    p0 = np.clip(np.nan_to_num(p0, nan=1.0), lo + 1e-6 * span, hi - 1e-6 * span)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OptimizeWarning)
        try:
            popt, pcov = curve_fit(spec.curve(Rn_crit), x, y, p0=p0, sigma=sigma,
                                   absolute_sigma=absolute, bounds=(lo, hi), max_nfev=20000,
                                   xtol=1e-14, ftol=1e-14, gtol=1e-14)
        except (RuntimeError, ValueError) as exc:
            raise LawsError(f"fit of {spec.symbolic} did not converge: {exc}") from None
    if not np.all(np.isfinite(pcov)):
        raise LawsError(f"{spec.symbolic}: parameters not determined by the data "
                        f"(n = {n}, R_n = {sorted(set(x.tolist()))})")

    w = np.ones_like(y) if sigma is None else 1.0 / np.asarray(sigma) ** 2
    r = y - spec.curve(Rn_crit)(x, *popt)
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


def _n_text(n) -> str:
    """The replicate counts of the fitted points: "3" or "2-3"."""
    lo, hi = int(np.min(n)), int(np.max(n))
    return f"{lo}" if lo == hi else f"{lo}-{hi}"


def fit_quantity(points: Points, candidates: Sequence[tuple[str, str]],
                 Rn_crit: float = RN_CRIT) -> Law:
    """Fit the first (form, domain) as the primary law, the rest as alternatives.

    The primary fit must succeed; an alternative that cannot be fitted (too few
    points, ...) is listed in ``skipped`` with the reason.  The primary carries its
    verdict (:func:`bridge.laws.verdict.judge`): ``usable`` and the ``problems``.
    """
    (form, domain), rest = candidates[0], candidates[1:]
    primary = fit_law(points, form, domain, Rn_crit)
    alts, skipped = [], []
    for f, d in rest:
        try:
            alts.append(fit_law(points, f, d, Rn_crit))
        except LawsError as exc:
            skipped.append({"form": f, "domain": d, "reason": str(exc)})
    return with_verdict(replace(primary, alternatives=tuple(alts), skipped=tuple(skipped)))


def _selection_key(law: Law, index: int) -> tuple:
    """Order of preference of the friction candidates: an exact fit (fewest parameters first),
    then the least AICc (+inf where undefined), then the candidate order."""
    if law.r2 is not None and 1.0 - law.r2 < EXACT_FIT_1_MINUS_R2:
        return (0, len(law.params), index)
    return (1, aicc_of(law), index)


def fit_friction(points: Points, candidates: Sequence[tuple[str, str]],
                 Rn_crit: float = RN_CRIT, forced: bool = False) -> Law:
    """Fit a wall friction law (tan phi_w against R_n): every candidate (form, domain), the
    primary chosen by AICc (:func:`_selection_key`) unless ``forced`` (the first candidate,
    asked for by name, must fit and is the law); the others are its alternatives, and the law
    carries its verdict.  Raises :class:`LawsError` when no candidate can be fitted."""
    fits, skipped = [], []
    for i, (f, d) in enumerate(candidates):
        try:
            fits.append((i, fit_law(points, f, d, Rn_crit)))
        except LawsError as exc:
            if forced and i == 0:
                raise
            skipped.append({"form": f, "domain": d, "reason": str(exc)})
    if not fits:
        raise LawsError(f"no form of {points.quantity} could be fitted: "
                        + "; ".join(f"{s['form']}: {s['reason']}" for s in skipped))
    best = fits[0] if forced else min(fits, key=lambda t: _selection_key(t[1], t[0]))
    alts = tuple(law for i, law in fits if i != best[0])
    return with_verdict(replace(best[1], alternatives=alts, skipped=tuple(skipped)))


def check_forms(forms: Mapping[str, str]) -> None:
    """Raise LawsError unless ``forms`` maps A/B/C/phi_w/phi_w_peak to known "form" or
    "form:domain"."""
    for q, f in forms.items():
        if q not in ALL_QUANTITIES:
            raise LawsError(f"unknown quantity {q!r} in forms; known: "
                            f"{', '.join(ALL_QUANTITIES)}")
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
    each quantity as "form" or "form:domain" (default: the paper's forms, interface).

    The friction laws (``phi_w``, ``phi_w_peak``) are fitted when ``points`` holds them
    (:func:`fit_friction`: the form of least AICc unless ``forms`` names one).  One that cannot
    be fitted is left out (no friction law) with the reason in ``provenance["not_fitted"]``,
    unless ``forms`` asked for it, which raises."""
    if not (isinstance(Rn_crit, (int, float)) and math.isfinite(Rn_crit) and Rn_crit > 0):
        raise LawsError(f"Rn_crit must be a number > 0; got {Rn_crit!r}")
    forms = dict(forms or {})
    check_forms(forms)
    laws = {q: fit_quantity(points[q], _candidates(q, forms.get(q)), Rn_crit)
            for q in QUANTITIES}
    not_fitted = {}
    for q in FRICTION:
        laws[q] = None
        if q not in points:
            continue
        try:
            laws[q] = fit_friction(points[q], _candidates(q, forms.get(q)), Rn_crit,
                                   forced=q in forms)
        except LawsError as exc:
            if q in forms:
                raise
            not_fitted[q] = str(exc)
    prov = {"tool": _tool_version(),
            "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            **dict(provenance or {})}
    if not_fitted:
        prov["not_fitted"] = not_fitted
    sources = {q: points[q].source for q in FRICTION if q in points and points[q].source}
    if sources:
        prov["friction_source"] = sources
    return Laws(**laws, Rn_crit=float(Rn_crit), provenance=prov)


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
    out.update(friction_points(runs))
    return out


def _tan_points(q: str, Rn, deg, err_deg=None) -> Points:
    """tan phi points from angles [deg]; a standard error of phi [deg] becomes that of tan phi
    (d tan phi = sec² phi d phi, phi in radians)."""
    phi = np.radians(np.asarray(deg, float))
    err = None if err_deg is None else np.radians(np.asarray(err_deg, float)) / np.cos(phi) ** 2
    return Points(q, np.asarray(Rn, float), np.tan(phi), err)


def friction_points(runs: Sequence) -> dict[str, Points]:
    """tan phi_w,res (``phi_w``) and tan phi_w,peak (``phi_w_peak``) of each run, from the
    stats.json results named by :func:`friction_key` (the bottom-wall friction
    ``phi_bottom_res_deg`` / ``phi_bottom_peak_deg`` where every run has it, else
    ``phi_res_deg`` / ``phi_peak_deg``) and their ``_err``, all or none."""
    out = {}
    Rn = [s.Rn for s in runs]
    for q in FRICTION:
        key = friction_key(q, lambda k: all(s.value(k) is not None for s in runs))
        errs = [s.err(key) for s in runs]
        if any(e is not None for e in errs) and not all(e is not None and e > 0 for e in errs):
            raise LawsError(f"{key}_err must be > 0 in all runs or given in none (to weight the "
                            f"{q} fit)")
        t = _tan_points(q, Rn, [s.value(key) for s in runs],
                        errs if all(e is not None for e in errs) else None)
        out[q] = replace(t, source=key)
    return out


def points_from_aggregate(agg) -> dict[str, Points]:
    """A, B, C and friction points from replicates (:class:`bridge.replicates.Aggregate` of one
    model): per R_n the mean over the seeds, its s.e. (NaN for n < 2) and n.  tan phi points
    take the mean angle and its s.e. through :func:`_tan_points`."""
    groups = sorted(agg.groups, key=lambda g: g.Rn)
    Rn = np.array([g.Rn for g in groups], float)

    def column(key, what):
        return np.array([np.nan if getattr(g.get(key), what) is None else getattr(g.get(key), what)
                         for g in groups], float)

    out = {}
    for q in QUANTITIES:
        out[q] = Points(q, Rn, column(q, "mean"), column(q, "se"),
                        np.array([g.get(q).n for g in groups], int))
    for q in FRICTION:
        key = friction_key(q, lambda k: all(g.get(k).n > 0 and g.get(k).missing == 0
                                            for g in groups))
        t = _tan_points(q, Rn, column(key, "mean"), column(key, "se"))
        out[q] = Points(q, t.Rn, t.value, t.err, np.array([g.get(key).n for g in groups], int),
                        key)
    return out


def fit_laws(runs: Sequence, Rn_crit: float = RN_CRIT,
             forms: Mapping[str, str] | None = None) -> "Laws":
    """Fit A, B, C from DEM runs (:class:`~bridge.stats.InterfaceStats`).

    Replicates (more than one run, different seeds, at some R_n): the runs are checked as
    one set (:func:`points_from_stats`), then aggregated per R_n (:mod:`bridge.replicates`)
    and the laws fitted to the means, weighted by w = 1/s.e.² where every fitted point has
    an s.e. (else unweighted, said in each law's ``sigma``); the per-run ``<q>_err`` are not
    used then.  ``provenance["replicates"]`` lists R_n, n and the seeds, and
    ``provenance["omega_reading"]`` the reading of omega behind A
    (:meth:`~bridge.stats.InterfaceStats.with_omega_reading` picks another)."""
    from ..replicates import aggregate

    runs = list(runs)
    pts = points_from_stats(runs, Rn_crit)
    readings = sorted({s.omega_reading for s in runs})
    prov = {"source": "runs", "model": runs[0].model, "Rn_crit": float(Rn_crit),
            "omega_reading": readings[0] if len(readings) == 1 else readings,
            "runs": [{"path": s.path, "Rn": s.Rn, "model": s.model, "seed": s.config.seed,
                      "schema_version": s.schema_version} for s in runs]}
    agg = aggregate(runs)             # ReplicatesError (a ValueError): same seed, other settings
    if agg.has_replicates:
        pts = points_from_aggregate(agg)
        prov["replicates"] = {
            "fitted_to": "the mean over the seeds at each R_n, weighted by w = 1/s.e.^2 "
                         "(s.e. = sd/sqrt(n)) where every point of a fit has one, else "
                         "unweighted (each law's 'sigma' says which)",
            "groups": [{"Rn": g.Rn, "n": g.n_runs, "seeds": list(g.seeds)}
                       for g in sorted(agg.groups, key=lambda g: -g.Rn)]}
    laws = fit_points(pts, Rn_crit, forms, prov)
    if agg.has_replicates:
        laws = replace(laws, provenance={**laws.provenance, "replicates": {
            **laws.provenance["replicates"],
            "weights": {q: laws.law(q).sigma for q in (*QUANTITIES, *FRICTION)
                        if laws.law(q) is not None}}})
    return laws


def paper_points(model: str = "clumps") -> dict[str, Points]:
    """The paper's reported A (Table 3), B (section 4.2.2) and C (section 4.2.5) points, and
    tan phi_w,res / tan phi_w,peak from Table 2."""
    out = {}
    for q in QUANTITIES:
        pts = reference.points(q, model)
        if not pts:
            raise LawsError(f"the paper reports no {q} values for {model}")
        out[q] = Points(q, np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    for q, key in PAPER_FRICTION.items():
        pts = reference.points(key, model)
        out[q] = _tan_points(q, [p[0] for p in pts], [p[1] for p in pts])
    return out


def fit_paper(Rn_crit: float = RN_CRIT, forms: Mapping[str, str] | None = None,
              model: str = "clumps") -> "Laws":
    """Fit the laws to the paper's own reported values (clumps by default)."""
    prov = {"source": "paper", "model": model, "Rn_crit": float(Rn_crit), "runs": [],
            "data": "Table 3 (A), section 4.2.2 slip percentages (B), section 4.2.5 "
                    "(C at R_n = 2, 0.1, 0.01), Table 2 (phi_w,res, phi_w,max)",
            "reference": reference.CITATION}
    return fit_points(paper_points(model), Rn_crit, forms, prov)
