"""Law forms of A, B, C against R_n (eqs 7-9 and the alternatives compared by AIC)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from .. import reference

__all__ = ["LawsError", "QUANTITIES", "DOMAINS", "RN_CRIT", "FULLY_ROUGH", "Form", "FORMS",
           "PAPER_FORMS", "DEFAULT_CANDIDATES", "get_form"]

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
