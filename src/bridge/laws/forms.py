"""Law forms of A, B, C against R_n (eqs 7-9 and the alternatives compared by AIC) and of the
wall friction tan(phi_w) (residual and peak, paper Table 2)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from .. import reference
from ..wall_friction import FRICTION, FRICTION_SOURCES, PAPER_FRICTION

__all__ = ["LawsError", "QUANTITIES", "FRICTION", "ALL_QUANTITIES", "DOMAINS", "RN_CRIT",
           "FULLY_ROUGH", "Form", "FORMS", "PAPER_FORMS", "DEFAULT_CANDIDATES",
           "FRICTION_SOURCES", "PAPER_FRICTION", "get_form"]

QUANTITIES = ("A", "B", "C")
ALL_QUANTITIES = QUANTITIES + FRICTION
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


# The friction forms: tan phi_w between t0 (the grain-wall friction of a smooth wall, R_n -> 0)
# and a plateau t1 (the sand's own residual friction: above R_crit the shear zone forms inside
# the sand, away from the wall).  docs/bridge.md, "The wall friction laws".
def _ramp(Rn, t0, t1, rn_crit):
    return t0 + (t1 - t0) * np.minimum(np.asarray(Rn, float) / rn_crit, 1.0)


def _ramp_r(Rn, t0, t1, r):
    return t0 + (t1 - t0) * np.minimum(np.asarray(Rn, float) / r, 1.0)


def _tanh(Rn, t0, t1, r):
    return t0 + (t1 - t0) * np.tanh(np.asarray(Rn, float) / r)


def _hill_sat(Rn, t0, t1, r, n):
    q = np.power(np.asarray(Rn, float) / r, n)
    return t0 + (t1 - t0) * q / (1.0 + q)


def _p0_sat(x, y):                   # t0 at the smoothest wall, t1 at the roughest
    o = np.argsort(x)
    return (float(y[o[0]]), float(y[o[-1]]))


def _p0_sat_r(x, y):
    return (*_p0_sat(x, y), 0.3)


def _p0_hill_sat(x, y):
    return (*_p0_sat(x, y), 0.3, 2.0)


#: tan phi_w bounds: 0 <= t <= TAN_MAX (tan 85 deg; a wall friction angle near 90 deg is a
#: unit slip, e.g. radians given as degrees).
TAN_MAX = 11.43
#: Scale r of the saturating forms: (R_MIN, R_MAX); R_n spans 0.01-2 in the paper.
R_MIN, R_MAX = 1e-4, 100.0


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
    uses_rn_crit: bool = False       #: func takes the laws' R_crit as a keyword (ramp)

    def curve(self, Rn_crit: float = RN_CRIT) -> Callable:
        """y = f(R_n, *params), with R_crit bound for the forms that use it."""
        if not self.uses_rn_crit:
            return self.func
        return lambda Rn, *p: self.func(Rn, *p, rn_crit=Rn_crit)

    def expression(self, params: Mapping[str, float], Rn_crit: float = RN_CRIT) -> str:
        return self.template.format(**params, Rn_crit=Rn_crit)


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


def _friction_forms(q: str) -> dict[str, Form]:
    t = "tan(phi_w)" if q == "phi_w" else "tan(phi_w,peak)"
    tb = ((0.0, 0.0), (TAN_MAX, TAN_MAX))
    return {
        "ramp": Form(q, "ramp", ("t0", "t1"), _ramp,
                     f"{t} = t0 + (t1 - t0)*min(Rn/Rn_crit, 1)",
                     f"{t} = {{t0:.4g}} + ({{t1:.4g}} - {{t0:.4g}})*min(Rn/{{Rn_crit:g}}, 1)",
                     tb, _p0_sat, uses_rn_crit=True),
        "tanh": Form(q, "tanh", ("t0", "t1", "r"), _tanh, f"{t} = t0 + (t1 - t0)*tanh(Rn/r)",
                     f"{t} = {{t0:.4g}} + ({{t1:.4g}} - {{t0:.4g}})*tanh(Rn/{{r:.4g}})",
                     ((0.0, 0.0, R_MIN), (TAN_MAX, TAN_MAX, R_MAX)), _p0_sat_r),
        "ramp_r": Form(q, "ramp_r", ("t0", "t1", "r"), _ramp_r,
                       f"{t} = t0 + (t1 - t0)*min(Rn/r, 1)",
                       f"{t} = {{t0:.4g}} + ({{t1:.4g}} - {{t0:.4g}})*min(Rn/{{r:.4g}}, 1)",
                       ((0.0, 0.0, R_MIN), (TAN_MAX, TAN_MAX, R_MAX)), _p0_sat_r),
        "hill": Form(q, "hill", ("t0", "t1", "r", "n"), _hill_sat,
                     f"{t} = t0 + (t1 - t0)*(Rn/r)^n/(1 + (Rn/r)^n)",
                     f"{t} = {{t0:.4g}} + ({{t1:.4g}} - {{t0:.4g}})*(Rn/{{r:.4g}})^{{n:.4g}}"
                     f"/(1 + (Rn/{{r:.4g}})^{{n:.4g}})",
                     ((0.0, 0.0, R_MIN, 0.1), (TAN_MAX, TAN_MAX, R_MAX, 20.0)), _p0_hill_sat),
    }


for _q in FRICTION:
    FORMS[_q] = _friction_forms(_q)

#: The paper's forms (eqs 7-9), the default primary laws.
PAPER_FORMS = {"A": "linear", "B": "linear", "C": "inverse"}

#: (form, domain) pairs fitted by default for each quantity; the first is the primary.
DEFAULT_CANDIDATES = {
    "A": (("linear", "interface"), ("power", "interface")),
    "B": (("linear", "interface"), ("power", "interface"), ("hill", "interface"),
          ("hill", "all")),
    "C": (("inverse", "interface"), ("power", "interface"), ("inverse", "all"),
          ("power", "all")),
    # the friction laws: no paper equation, so the primary is the candidate of least AICc
    # (bridge.laws.fit.fit_friction); every form over all R_n (the plateau lies above R_crit)
    **{q: (("ramp", "all"), ("tanh", "all"), ("ramp_r", "all"), ("hill", "all"))
       for q in FRICTION},
}


def get_form(quantity: str, name: str) -> Form:
    if quantity not in FORMS:
        raise LawsError(f"unknown quantity {quantity!r}; known: {', '.join(ALL_QUANTITIES)}")
    if name not in FORMS[quantity]:
        raise LawsError(f"unknown form {name!r} for {quantity}; known: "
                        f"{', '.join(FORMS[quantity])}")
    return FORMS[quantity][name]
