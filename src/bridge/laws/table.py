"""The fit table text of ``dembc fit`` (and ``OUT/fit_<model>.txt``): each fitted form with its
coefficients, R², AIC against the alternatives, beside the paper's eqs 7-9 and Table 3, the wall
friction laws beside Table 2, and the verdict of each law (:mod:`bridge.laws.verdict`)."""
from __future__ import annotations

import math

from .. import reference
from .forms import FRICTION, FRICTION_SOURCES, PAPER_FRICTION
from .model import Laws

__all__ = ["format_laws", "format_points", "fit_table", "verdict_lines"]

_EQ = {"A": "eq 7", "B": "eq 8", "C": "eq 9"}


def _num(x, fmt="{:.4g}") -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    if isinstance(x, float) and math.isnan(x):
        return "-"
    return fmt.format(x)


def _coeffs(law) -> str:
    return ", ".join(f"{p} = {_num(v)}" + (f" ± {_num(law.stderr.get(p), '{:.2g}')}"
                                           if law.stderr.get(p) is not None else "")
                     for p, v in law.params.items())


def _fit_rows(q: str, law) -> list[str]:
    """The primary law and its alternatives, ΔAIC within each group of the same points."""
    fits = [law, *law.alternatives]
    best = {}
    for f in fits:            # AIC is comparable only among fits to the same points
        if f.aic is not None:
            key = (f.domain, f.n_points)
            best[key] = min(best.get(key, math.inf), f.aic)
    lines = []
    for i, f in enumerate(fits):
        key = (f.domain, f.n_points)
        daic = None if f.aic is None or key not in best else f.aic - best[key]
        name = f"{f.form}{'*' if i == 0 else ''} [{f.domain}]"
        lines.append(f"{q if i == 0 else '':<4} {name:<20} {f.expression:<30} "
                     f"{_coeffs(f):<38} {_num(f.r2, '{:.3f}'):>6} "
                     f"{_num(f.aic, '{:.1f}'):>8} {_num(daic, '{:.1f}'):>6} "
                     f"{_num(f.aicc, '{:.1f}'):>8} {f.n_points:>3}  [{f.Rn_range[0]:g}, {f.Rn_range[1]:g}]")
    for s in law.skipped:
        lines.append(f"{'':<4} {s['form'] + ' [' + s['domain'] + ']':<20} not fitted: "
                     f"{s['reason']}")
    return lines


def _friction_rows(laws) -> list[str]:
    """The friction laws (primary chosen by AICc), or why there is none."""
    lines = []
    not_fitted = dict(laws.provenance.get("not_fitted", {}))
    for q in FRICTION:
        law = laws.law(q)
        if law is None:
            why = not_fitted.get(q, "eqs 7-9 carry no friction law (the FE wall has no limit)"
                                 if laws.provenance.get("source") == "paper eqs 7-9"
                                 else "not in the laws file (the FE wall has no limit)")
            lines.append(f"{q:<4} none: {why}")
            continue
        lines += _fit_rows(q, law)
    if laws.provenance.get("source") == "paper":
        data = "Table 2's phi_w,res / phi_w,max"
    else:
        src = laws.provenance.get("friction_source") or {}
        data = ("the stats.json " + " / ".join(src.get(q) or " or ".join(FRICTION_SOURCES[q])
                                               for q in FRICTION)
                + " (the bottom-wall friction where every run has it)")
    lines.append(f"phi_w = residual wall friction (the FE's wall limit), phi_w_peak = peak (for "
                 f"comparison); fitted to tan(phi) of {data}, the form of least AICc written "
                 f"(paper: Table 2, no equation).")
    return lines


def format_laws(laws) -> str:
    """The law table: each fitted form beside the paper's equation."""
    paper = Laws.paper()
    head = (f"{'law':<4} {'form':<20} {'expression':<30} {'coefficients ± s.e.':<38} "
            f"{'R²':>6} {'AIC':>8} {'ΔAIC':>6} {'AICc':>8} {'n':>3}  R_n range")
    lines = [head, "-" * len(head)]
    for q in ("A", "B", "C"):
        law = laws.law(q)
        lines += _fit_rows(q, law)
        p = paper.law(q)
        note = ""
        if p.form == law.form:
            (name, pv), = p.params.items()
            se = law.stderr.get(name)
            if se:
                note = (f"{name} = {pv:g}: {(pv - law.params[name]) / se:+.1f} s.e. from the "
                        f"fit; paper/fit = {pv / law.params[name]:.2f}")
        lines.append(f"{'':<4} {_EQ[q] + ' (paper)':<20} {p.expression:<30} {note}")
    lines += _friction_rows(laws)
    lines.append(f"* = written as the law.  R_n >= {laws.Rn_crit:g}: fully rough, "
                 f"omega = u = v = 0.  ΔAIC: against the best fit to the same points.")
    lines.append("AICc: AIC corrected for small n, what the verdict compares ('-': undefined, "
                 "n <= K + 1 points for K parameters and scale).")
    lines += [f"weights {q}: {laws.law(q).sigma}" for q in ("A", "B", "C", *FRICTION)
              if laws.law(q) is not None]
    for q in ("A", "B", "C"):
        for e in laws.law(q).excluded:
            lines.append(f"excluded from {q}: R_n = {e['Rn']:g}, {q} = {e['value']:.4g} ({e['reason']})")
    lines += ["verdict (docs/bridge.md, 'Fit verdict'; the FE refuses a law that is not usable):",
              *(f"  {line}" for line in verdict_lines(laws))]
    return "\n".join(lines)


def verdict_lines(laws) -> list[str]:
    """One line per law: "A: usable", "C: NOT USABLE: <problem>; <problem>", or
    "B: unchecked (...)" for a law read from a laws.json without verdicts; the friction laws
    only when present."""
    out = []
    for q in ("A", "B", "C", *FRICTION):
        law = laws.law(q)
        if law is None:
            continue
        if law.usable is None:
            out.append(f"{q}: unchecked (no fit verdict: a version-1 laws.json)")
        elif law.usable:
            out.append(f"{q}: usable")
        else:
            out.append(f"{q}: NOT USABLE: " + "; ".join(law.problems))
    return out


def format_points(laws, points, labels=None) -> str:
    """Data, fitted law, eqs 7-9 and the paper's points at each R_n (regime-aware); the
    friction laws (degrees) beside Table 2 when the laws have them."""
    paper = Laws.paper()
    fr = [q for q in FRICTION if laws.law(q) is not None and q in points]
    qs = ("A", "B", "C", *fr)
    rows = []          # (Rn, label, {q: value or None}); friction values as tan phi
    def clean(v):
        return None if v is None or math.isnan(v) else float(v)
    if labels is not None:          # one row per run: all quantities share the run order
        for i, rn in enumerate(points["A"].Rn):
            rows.append((float(rn), labels[i], {q: clean(points[q].value[i]) for q in qs}))
    else:                           # reference points: look each quantity up by R_n
        for rn in sorted({float(r) for q in ("A", "B", "C") for r in points[q].Rn}):
            vals = {}
            for q in qs:
                hit = [v for r, v in zip(points[q].Rn, points[q].value) if r == rn]
                vals[q] = clean(hit[0]) if hit else None
            rows.append((rn, "", vals))
    have = {r[0] for r in rows}
    for rn in reference.RN:
        if rn not in have:
            rows.append((rn, "", {q: None for q in qs}))
    rows.sort(key=lambda r: (-r[0], r[1]))
    head = "  ".join(f"{q + ' ' + c:>7}" for q in ("A", "B", "C")
                     for c in ("data", "fit", _EQ[q].replace(" ", ""), "paper"))
    head += "".join(f"  {_FR_HEAD[q] + ' ' + c:>7}" for q in fr for c in ("data", "fit", "T2"))
    head = f"{'R_n':>6}  {head}  {'regime':<11} run"
    lines = [head, "-" * len(head)]
    for rn, label, vals in rows:
        fit, eq = laws.evaluate(rn), paper.evaluate(rn)
        cells = []
        for q in ("A", "B", "C"):
            cells += [_num(vals[q], "{:.3g}"), _num(fit[q], "{:.3g}"), _num(eq[q], "{:.3g}"),
                      _num(reference.value(q, rn, "clumps"), "{:.3g}")]
        for q in fr:
            cells += [_num(_deg(vals[q]), "{:.1f}"), _num(_deg(laws.law(q)(rn)), "{:.1f}"),
                      _num(reference.value(PAPER_FRICTION[q], rn, "clumps"), "{:.1f}")]
        lines.append(f"{rn:>6g}  " + "  ".join(f"{c:>7}" for c in cells)
                     + f"  {fit['regime']:<11} {label}")
    lines.append("(fit and eq columns are what the FE applies: A = B = 0 when fully rough; "
                 "paper = clumps, Table 3, section 4.2.2, section 4.2.5"
                 + ("; φ columns in degrees, T2 = Table 2, clumps)" if fr else ")"))
    return "\n".join(lines)


_FR_HEAD = {"phi_w": "φres", "phi_w_peak": "φpk"}


def _deg(tan_phi) -> float | None:
    return None if tan_phi is None else math.degrees(math.atan(tan_phi))


def fit_table(laws, points, title: str, labels=None) -> str:
    """The whole fit text: title, law table, per-R_n points."""
    return (f"dembc fit: {title}\n"
            f"fit range 0 <= R_n < {laws.Rn_crit:g} (domain 'interface'); 'all' = every R_n\n\n"
            f"{format_laws(laws)}\n\n{format_points(laws, points, labels)}")
