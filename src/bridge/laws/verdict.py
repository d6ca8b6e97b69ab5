"""The fit verdict: is a fitted law fit to be applied by the FE?  (docs/bridge.md, "Fit verdict")

:func:`judge` looks at the primary law of one quantity (with the alternatives fitted to the
same points) and returns ``(usable, problems)``: ``problems`` are one-line reasons, and a law
with any problem is not usable.  The rules, each with its threshold:

* fewer than k + 1 points for k parameters: nothing is left to test the form with;
* R² < 0 (:data:`R2_MIN`): the law explains less of the scatter than the mean of its points;
* the primary's AICc exceeds the best alternative on the same points (same domain, same n)
  by more than 2 (:data:`DELTA_AIC_MAX`, Burnham & Anderson 2002, section 2.6);
* C only: a coefficient c <= 0, or points with C <= 0 left out of the fit (the mean wall
  moment m' is near zero and changes sign, so C = t' d50/m' is not determined there).

The same rules judge the wall friction laws (``phi_w``, ``phi_w_peak``), whose primary is the
form of least AICc (so the AICc rule acts only on a form asked for by name).  The verdict is
computed from the fitted numbers only: it changes no fit.
"""
from __future__ import annotations

import math
from dataclasses import replace

from .model import Law

__all__ = ["R2_MIN", "DELTA_AIC_MAX", "EXACT_FIT_1_MINUS_R2", "judge", "with_verdict",
           "aicc_of"]

#: R² = 1 - chi²/SST (weighted): below 0 the law predicts the points worse than their
#: (weighted) mean, a constant with no R_n dependence at all.
R2_MIN = 0.0

#: Burnham & Anderson (2002), Model Selection and Multimodel Inference, 2nd ed., section 2.6:
#: Delta <= 2 "substantial support", 4-7 "considerably less", > 10 "essentially none".  A
#: primary form more than 2 above the best alternative is outside the substantial band.
DELTA_AIC_MAX = 2.0

#: 1 - R² below this: the fit is exact to rounding, and AICc's n ln(chi²/n) would compare
#: rounding noise.  fit_law converges to xtol = ftol = 1e-14, so an exact model leaves
#: residuals <= 1e-14 |y| and 1 - R² <= 1e-28 (|y|/sd(y))²; 1e-20 covers points whose spread
#: is down to 1e-4 of their size, and any measured scatter gives far more.
EXACT_FIT_1_MINUS_R2 = 1e-20


def aicc_of(law: Law) -> float:
    """The law's AICc; +inf where it is undefined (n <= K + 1: the small-sample correction
    2K(K+1)/(n-K-1) diverges, the form has no support from so few points)."""
    return math.inf if law.aicc is None else float(law.aicc)


def _aic_problem(law: Law) -> str | None:
    """The AICc rule: the best alternative fitted to the same points, if it beats ``law``
    by more than DELTA_AIC_MAX."""
    if law.r2 is not None and 1.0 - law.r2 < EXACT_FIT_1_MINUS_R2:
        return None                                     # exact: nothing fits better
    same = [a for a in law.alternatives
            if a.domain == law.domain and a.n_points == law.n_points]
    if not same:
        return None
    best = min(same, key=aicc_of)
    mine, theirs = aicc_of(law), aicc_of(best)
    if math.isinf(theirs) or not mine - theirs > DELTA_AIC_MAX:
        return None
    if math.isinf(mine):
        return (f"form {law.form} rejected by AICc: undefined for it with n = {law.n_points} "
                f"points (too few for its parameters), {best.form} [{best.domain}] "
                f"({best.expression}) has AICc = {theirs:.1f}")
    return (f"form {law.form} rejected by AICc: {best.form} [{best.domain}] "
            f"({best.expression}) is {mine - theirs:.1f} lower on the same {law.n_points} "
            f"points (> {DELTA_AIC_MAX:g}: substantially less support for {law.form})")


def judge(law: Law) -> tuple[bool, tuple[str, ...]]:
    """``(usable, problems)`` of a fitted primary law (its alternatives attached)."""
    problems = []
    k = len(law.spec.params)
    if law.n_points < k + 1:
        problems.append(f"{law.n_points} point(s) for {k} parameter(s): needs at least {k + 1}")
    if law.r2 is not None and law.r2 < R2_MIN:
        problems.append(f"R² = {law.r2:.3g} < {R2_MIN:g}: explains less than the mean of its "
                        f"{law.n_points} points")
    aic = _aic_problem(law)
    if aic:
        problems.append(aic)
    if law.quantity == "C":
        c = law.params.get("c")
        if c is not None and not c > 0:
            problems.append(f"c = {c:.3g} <= 0: C = t' d50/m' must be > 0")
        bad = [e for e in law.excluded if not e.get("value", 1.0) > 0]
        if bad:
            where = ", ".join(f"{e['Rn']:g}" for e in bad)
            problems.append(f"{len(bad)} point(s) with C <= 0 left out (R_n = {where}): the mean "
                            f"wall moment m' is near zero and changes sign there")
    return not problems, tuple(problems)


def with_verdict(law: Law) -> Law:
    """``law`` with its verdict (``usable``, ``problems``) filled in."""
    usable, problems = judge(law)
    return replace(law, usable=usable, problems=problems)
