"""One fitted law (:class:`Law`), the set A, B, C and the wall friction laws (:class:`Laws`) and
``laws.json``."""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from dembc_common.files import atomic_write_text, read_json
from dembc_common.validate import check_number, check_schema

from .. import reference
from .forms import (DOMAINS, FORMS, FRICTION, FULLY_ROUGH, QUANTITIES, RN_CRIT, Form, LawsError,
                    get_form)

__all__ = ["SCHEMA", "SCHEMA_VERSION", "Law", "Laws", "dumps_evaluation"]

SCHEMA = "dembc.laws"
#: 2: each law carries its fit verdict ("usable", "problems"); version-1 files are read, their
#: laws unchecked (usable None).  The friction laws "phi_w", "phi_w_peak" are optional keys of
#: version 2 (a file without them has no friction law: the FE runs without a wall limit).
SCHEMA_VERSION = 2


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
    usable: bool | None = None          #: the fit verdict (laws.verdict); None = unchecked
    problems: tuple = ()                #: one-line reasons why it is not usable

    @property
    def verdict(self) -> str:
        """"usable", "not usable" or "unchecked" (no verdict: a version-1 laws.json)."""
        return "unchecked" if self.usable is None else ("usable" if self.usable else "not usable")

    @property
    def spec(self) -> Form:
        return get_form(self.quantity, self.form)

    @property
    def expression(self) -> str:
        return self.spec.expression(self.params, self.Rn_crit)

    def raw(self, Rn):
        """The law value at Rn (scalar or array), unclamped; inf where singular."""
        x = np.asarray(Rn, dtype=float)
        y = self.spec.curve(self.Rn_crit)(x, *(self.params[p] for p in self.spec.params))
        y = np.asarray(y, dtype=float)
        if self.spec.singular_at_zero:          # 0 * inf -> inf: the Rn -> 0 limit
            y = np.where((x == 0.0) & np.isnan(y), np.inf, y)
        return float(y) if y.ndim == 0 else y

    def __call__(self, Rn):
        """The law value, clamped to its physical range (A >= 0, 0 <= B <= 1, C >= 0,
        tan phi_w >= 0)."""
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
        if self.usable is not None:             # unchecked: no verdict written
            d["usable"] = self.usable
            d["problems"] = list(self.problems)
        return d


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
    """A(R_n), B(R_n), C(R_n), the fully rough threshold and where they came from; optionally
    the wall friction laws tan phi_w,res(R_n) (``phi_w``, the FE's wall limit) and
    tan phi_w,peak(R_n) (``phi_w_peak``: the peak of the FE's slip-weakening limit, bridge.fe).
    None: no friction law."""
    A: Law
    B: Law
    C: Law
    Rn_crit: float = RN_CRIT
    provenance: Mapping = field(default_factory=dict)
    phi_w: Law | None = None
    phi_w_peak: Law | None = None

    def law(self, quantity: str) -> Law | None:
        """The law of ``quantity`` (A, B, C, phi_w, phi_w_peak); None: no such friction law."""
        return {"A": self.A, "B": self.B, "C": self.C, "phi_w": self.phi_w,
                "phi_w_peak": self.phi_w_peak}[quantity]

    def unusable(self, quantities=QUANTITIES) -> list[Law]:
        """The laws among ``quantities`` whose verdict is "not usable" (absent ones skipped)."""
        return [self.law(q) for q in quantities
                if self.law(q) is not None and self.law(q).usable is False]

    def phi_w_deg(self, Rn: float) -> float | None:
        """The residual wall friction angle phi_w = atan(law(R_n)) [deg]; None without a law."""
        return _angle_deg(self.phi_w, Rn)

    def phi_w_peak_deg(self, Rn: float) -> float | None:
        """The peak wall friction angle atan(phi_w_peak law(R_n)) [deg]; None without a law."""
        return _angle_deg(self.phi_w_peak, Rn)

    def regime(self, Rn: float) -> str:
        """"fully_rough" for R_n >= Rn_crit, else "interface"."""
        return "fully_rough" if _check_Rn(Rn) >= self.Rn_crit else "interface"

    def in_range(self, Rn: float) -> bool:
        """True when every law was fitted over an R_n range that contains Rn."""
        Rn = _check_Rn(Rn)
        return all(l.Rn_range[0] <= Rn <= l.Rn_range[1] for l in (self.A, self.B, self.C))

    def evaluate(self, Rn: float) -> dict:
        """{"Rn", "A", "B", "C", "regime", "phi_w_deg"} at Rn.

        Interface regime (R_n < Rn_crit): A >= 0 and 0 <= B <= 1 (clamped law
        values); C is the law value, ``float("inf")`` at R_n = 0 for c/R_n-type forms.
        Fully rough (R_n >= Rn_crit): A = 0 and B = 0 (omega = u = v = 0 at the wall);
        C is the (extrapolated) law value, for information only: the FE does not apply
        it there.  ``phi_w_deg``: the residual wall friction law in degrees (both regimes; the
        FE's fixed wall does not use it), None when the laws have none.  Negative or NaN R_n
        raises ValueError.
        """
        Rn = _check_Rn(Rn)
        C, phi = self.C(Rn), self.phi_w_deg(Rn)
        if Rn >= self.Rn_crit:
            return {"Rn": Rn, "A": 0.0, "B": 0.0, "C": C, "regime": "fully_rough",
                    "phi_w_deg": phi}
        return {"Rn": Rn, "A": self.A(Rn), "B": self.B(Rn), "C": C, "regime": "interface",
                "phi_w_deg": phi}

    @classmethod
    def paper(cls) -> "Laws":
        """The paper's eqs 7-9 exactly: A = 0.5 R_n, B = 1 - R_n, C = 1/R_n, Rn_crit 0.75.

        No friction law (``phi_w`` None): the paper proposes no equation for phi_w(R_n), and
        Table 2 differs between clumps and spheres; ``fit_paper`` fits one to Table 2
        (docs/bridge.md, "The wall friction laws")."""
        how = "published equation (not fitted)"
        rng = (0.0, reference.RN_CRIT)
        mk = lambda q, f, p: Law(q, f, p, {k: None for k in p}, rng, "interface",
                                 reference.RN_CRIT, sigma=how, usable=True)
        return cls(A=mk("A", "linear", {"a": reference.EQ7_A_SLOPE}),
                   B=mk("B", "linear", {"b": reference.EQ8_B_SLOPE}),
                   C=mk("C", "inverse", {"c": reference.EQ9_C_COEFF}),
                   Rn_crit=reference.RN_CRIT,
                   provenance={"source": "paper eqs 7-9", "reference": reference.CITATION,
                               "runs": []})

    # ---- laws.json ------------------------------------------------------------------
    def to_dict(self) -> dict:
        p = Laws.paper()
        friction = {q: self.law(q).to_dict() for q in FRICTION if self.law(q) is not None}
        return {"schema": SCHEMA, "schema_version": SCHEMA_VERSION,
                "A": self.A.to_dict(), "B": self.B.to_dict(), "C": self.C.to_dict(),
                **friction,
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
        return _parse_laws(read_json(path, LawsError), str(Path(path)))

    def write(self, path: str | os.PathLike) -> None:
        """Write ``laws.json`` atomically (temp file in the same folder, os.replace)."""
        text = self.dumps()                    # fails (nothing written) on NaN/inf
        _parse_laws(json.loads(text), str(path))
        atomic_write_text(path, text)


def _angle_deg(law, Rn) -> float | None:
    """atan(law(R_n)) in degrees for a tan(phi) law; None without one."""
    return None if law is None else math.degrees(math.atan(law(_check_Rn(Rn))))


def dumps_evaluation(result: Mapping) -> str:
    """One JSON object for :meth:`Laws.evaluate` output; infinity is written as "inf"."""
    out = {k: ("inf" if isinstance(v, float) and math.isinf(v) and v > 0 else v)
           for k, v in result.items()}
    return json.dumps(out, allow_nan=False)


# ---- laws.json validation ---------------------------------------------------------
def _lfail(source: str, where: str, why: str) -> LawsError:
    return LawsError(f"{source}: field '{where}': {why}")


def _opt_num(d: Mapping, key: str, where: str, source: str) -> float | None:
    return check_number(d.get(key), f"{where}.{key}", nullable=True,
                        fail=lambda n, why: _lfail(source, n, why))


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
        check_number(v, f"{where}.params.{k}", fail=lambda n, why: _lfail(source, n, why))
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
    usable, problems = _parse_verdict(d, where, source)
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
               excluded=tuple(d.get("excluded", ())), usable=usable, problems=problems)


def _parse_verdict(d: Mapping, where: str, source: str) -> tuple[bool | None, tuple]:
    """``usable`` (true, false; missing or null = unchecked) and ``problems`` (strings): a
    law that is not usable names at least one problem, a usable one none."""
    usable, problems = d.get("usable"), d.get("problems", [])
    if usable is not None and not isinstance(usable, bool):
        raise _lfail(source, f"{where}.usable", f"must be true, false or null; got {usable!r}")
    if not isinstance(problems, list) or not all(isinstance(p, str) for p in problems):
        raise _lfail(source, f"{where}.problems", f"must be a list of strings; got {problems!r}")
    if usable is False and not problems:
        raise _lfail(source, f"{where}.problems", "a law that is not usable must name a problem")
    if usable is not False and problems:
        raise _lfail(source, f"{where}.problems", f"must be empty unless usable is false; got "
                     f"{problems!r}")
    return usable, tuple(problems)


def _parse_laws(data: Any, source: str) -> Laws:
    if not isinstance(data, dict):
        raise LawsError(f"{source}: not a laws object")
    check_schema(data, SCHEMA, SCHEMA_VERSION, fail=lambda n, why: _lfail(source, n, why))
    crit = data.get("Rn_crit")
    if isinstance(crit, bool) or not isinstance(crit, (int, float)) or not (
            math.isfinite(crit) and crit > 0):
        raise _lfail(source, "Rn_crit", f"must be a number > 0, got {crit!r}")
    fr = data.get("fully_rough")
    if fr != FULLY_ROUGH:
        raise _lfail(source, "fully_rough", f"must be {json.dumps(FULLY_ROUGH)}, got {fr!r}")
    laws = {q: _parse_law(data.get(q), q, q, source, float(crit)) for q in QUANTITIES}
    for q in FRICTION:              # optional: missing or null = no friction law
        laws[q] = (None if data.get(q) is None
                   else _parse_law(data[q], q, q, source, float(crit)))
    prov = data.get("provenance", {})
    if not isinstance(prov, dict):
        raise _lfail(source, "provenance", "must be an object")
    return Laws(**laws, Rn_crit=float(crit), provenance=prov)
