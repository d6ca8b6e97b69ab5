"""Wall conditions from the DEM interface laws A, B, C (seed paper §5, eqs 7–9; note §4.3–4.4).

The laws are ratios of wall quantities, as plain numbers or callables of R_n (this package
does not depend on the DEM or the bridge)::

    A = omega d50 / u      (wall rotation over slip; eq 7: A = 0.5 R_n)
    B = u / U              (slip over box displacement; eq 8: B = 1 - R_n)
    C = t' d50 / m'        (wall shear force over wall moment; eq 9: C = 1 / R_n)

Three wall modes (CLI ``--bc``):

``fixed``      very rough wall (``R_n >= R_crit = 0.75``): ``u = v = omega = 0``.
``kinematic``  ``u_w = B U`` and ``omega_w = A u_w / d50`` (both Dirichlet, ratios of totals).
``static``     ``u_w = B U`` and the wall couple ``mu = c' t`` with ``c' = couple_sign * d50 / C``
               (``couple_sign = -1``, open assumption A4: the wall couple and wall shear traction
               act in opposite senses on the body, so the wall drives the rotation above the
               macro-rotation); ``omega_w`` is free.  ``C = inf`` (``R_n = 0``) or ``R_n < R_min``
               gives the couple-free wall ``c' = 0``.

Optional Coulomb limit (all wall modes but ``fixed``): ``tan_phi_w`` (or ``phi_w_deg``) caps the
wall shear stress at ``|tau| <= sigma_n tan(phi_w)``.  Below it the wall follows the law (stick);
at it the wall slips further than ``B U`` (docs/cosserat.md §5.1).  The kinematic rotation keeps
``omega_w = A u_w / d50`` with the *actual* slip u_w, the static wall keeps ``mu = c' t``.

The mode is resolved once per run: ``fixed`` when the law's regime is fully rough (``R_n >=
R_crit``), otherwise the user's choice.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Callable, Union

from .layer import WallBC

Law = Union[float, Callable[[float], float]]

MODES = ("fixed", "kinematic", "static")

#: Sign convention recorded with every result.
SIGN_CONVENTION = ("omega clockwise positive (x right, y up); tau = sigma_xy at the wall > 0 when "
                   "the box moves in +x; t = -tau and mu are the shear traction and couple of the "
                   "wall on the sand; static wall: mu = couple_sign * (d50/C) * t")


def _paper_A(Rn):
    return 0.5 * Rn


def _paper_B(Rn):
    return 1.0 - Rn


def _paper_C(Rn):
    return math.inf if Rn == 0 else 1.0 / Rn


@dataclass(frozen=True)
class WallLaws:
    """A, B, C as numbers or callables of R_n, with the critical roughness (fully rough above)."""

    A: Law = _paper_A
    B: Law = _paper_B
    C: Law = _paper_C
    Rn_crit: float = 0.75
    tan_phi_w: Law | None = None          #: wall friction limit (None: no limit)
    source: str = "paper eqs 7-9 (A = 0.5 Rn, B = 1 - Rn, C = 1/Rn)"

    @classmethod
    def paper(cls) -> "WallLaws":
        """The seed paper's eqs 7–9, valid for 0 <= R_n < 0.75."""
        return cls()

    def evaluate(self, Rn: float) -> dict:
        """``{"Rn", "A", "B", "C", "tan_phi_w", "regime"}`` at R_n (regime ``interface`` |
        ``fully_rough``; tan_phi_w None without a friction limit)."""
        Rn = _check_rn(Rn)
        ev = lambda f: float(f(Rn)) if callable(f) else float(f)  # noqa: E731
        return {"Rn": Rn, "A": ev(self.A), "B": ev(self.B), "C": ev(self.C),
                "tan_phi_w": None if self.tan_phi_w is None else ev(self.tan_phi_w),
                "regime": "fully_rough" if Rn >= self.Rn_crit else "interface"}


def _check_rn(Rn) -> float:
    try:
        Rn = float(Rn)
    except (TypeError, ValueError):
        raise ValueError(f"R_n={Rn!r} is not a number; valid: R_n >= 0") from None
    if not math.isfinite(Rn) or Rn < 0:
        raise ValueError(f"R_n={Rn} is invalid: the normalized roughness must be finite and >= 0")
    return Rn


@dataclass(frozen=True)
class WallCondition:
    """The resolved wall condition of one run (recorded in ``result.json``).

    ``mode`` is the mode applied, ``requested`` the user's choice; ``A, B, C`` the law values at
    ``Rn`` (for ``fixed`` the applied values are u = omega = 0); ``d50`` [m] the grain size
    of the ratios; ``c_prime`` [m] the static couple coefficient (``mu = c_prime * t``);
    ``tan_phi_w`` the wall friction limit ``|tau| <= sigma_n tan_phi_w`` (None: none).
    """

    mode: str
    requested: str
    Rn: float
    A: float
    B: float
    C: float
    d50: float
    regime: str = "interface"
    couple_sign: float = -1.0
    Rn_min: float = 0.01
    notes: tuple = field(default_factory=tuple)
    tan_phi_w: float | None = None
    tan_phi_w_peak: float | None = None   #: slip weakening from this peak (None: constant cap)
    slip_soft: float | None = None        #: slip weakening: e-folding frictional slip [m]

    @property
    def c_prime(self) -> float:
        """Static wall couple coefficient ``couple_sign * d50 / C`` [m] (0 for C = inf or R_n < R_min)."""
        if self.mode != "static" or not math.isfinite(self.C) or self.Rn < self.Rn_min:
            return 0.0
        return self.couple_sign * self.d50 / self.C

    def bc(self) -> WallBC:
        """The layer's :class:`~cosserat.layer.WallBC` for this condition."""
        if self.mode == "fixed":
            return WallBC(ux_coef=0.0, omega="fixed", omega_coef=0.0)
        if self.mode == "kinematic":
            return WallBC(ux_coef=self.B, omega="fixed", omega_coef=self.A * self.B / self.d50,
                          tan_phi_w=self.tan_phi_w,
                          omega_slip_coef=None if self.tan_phi_w is None else self.A / self.d50,
                          tan_phi_w_peak=self.tan_phi_w_peak, slip_soft=self.slip_soft)
        return WallBC(ux_coef=self.B, omega="static", c_prime=self.c_prime, tan_phi_w=self.tan_phi_w,
                      tan_phi_w_peak=self.tan_phi_w_peak, slip_soft=self.slip_soft)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["notes"] = list(self.notes)
        d["c_prime"] = self.c_prime
        d["C"] = self.C if math.isfinite(self.C) else None
        d["applied"] = {"fixed": "u = v = omega = 0",
                        "kinematic": "u_w = B U, omega_w = A u_w / d50",
                        "static": "u_w = B U, mu = couple_sign (d50/C) t"}[self.mode]
        if self.tan_phi_w is not None:
            d["phi_w_deg"] = math.degrees(math.atan(self.tan_phi_w))
            d["applied"] += (" while |tau| < sigma_n tan_phi_w (stick); slip with |tau| = "
                             "sigma_n tan_phi_w at the limit (omega_w from the actual slip)"
                             if self.mode == "kinematic" else
                             " while |tau| < sigma_n tan_phi_w (stick); slip with |tau| = "
                             "sigma_n tan_phi_w at the limit")
        if self.tan_phi_w_peak is not None:
            d["phi_w_peak_deg"] = math.degrees(math.atan(self.tan_phi_w_peak))
            d["applied"] += ("; the limit weakens from sigma_n tan_phi_w_peak to sigma_n "
                             "tan_phi_w with the accumulated slip (e-folding slip_soft)")
        d["sign_convention"] = SIGN_CONVENTION
        return d


def resolve_wall(bc: str, Rn: float, *, A: float | None = None, B: float | None = None,
                 C: float | None = None, laws: WallLaws | None = None, regime: str | None = None,
                 d50: float = 0.5e-3, Rn_crit: float = 0.75, couple_sign: float = -1.0,
                 Rn_min: float = 0.01, tan_phi_w: float | None = None,
                 phi_w_deg: float | None = None, phi_w_peak_deg: float | None = None,
                 slip_soft: float | None = None) -> WallCondition:
    """Resolve the wall mode and check the law values.

    Give the law values either as numbers (``A``, ``B``, ``C``, optionally ``regime``) or as a
    :class:`WallLaws` (``laws``; default: the paper's eqs 7–9).  ``R_n >= R_crit`` (or
    ``regime == "fully_rough"``) gives the ``fixed`` mode whatever ``bc`` asks for.
    The wall friction limit comes from ``tan_phi_w`` or ``phi_w_deg`` (not both), else from
    ``laws.tan_phi_w``; it is not applied in the ``fixed`` mode (a note says so).
    ``phi_w_peak_deg`` with ``slip_soft`` [m] (both or neither, and only with a limit): the
    limit weakens from the peak to phi_w with the accumulated frictional slip (a peak below
    phi_w: no weakening, a note says so).
    Raises ``ValueError`` with one clear line for invalid input (R_n < 0, B outside [0, 1],
    A < 0, C <= 0, tan phi_w < 0 or phi_w outside [0, 90) deg, unknown mode).
    """
    if bc not in MODES:
        raise ValueError(f"wall condition --bc {bc!r} is unknown; valid: {', '.join(MODES)}")
    Rn = _check_rn(Rn)
    tan_phi_w = _friction_limit(tan_phi_w, phi_w_deg)
    if A is None and B is None and C is None:
        laws = laws or WallLaws.paper()
        ev = laws.evaluate(Rn)
        A, B, C = ev["A"], ev["B"], ev["C"]
        regime = regime or ev["regime"]
        if tan_phi_w is None and ev["tan_phi_w"] is not None:
            tan_phi_w = _friction_limit(ev["tan_phi_w"], None)
    if regime is None:
        regime = "fully_rough" if Rn >= Rn_crit else "interface"
    if regime not in ("interface", "fully_rough"):
        raise ValueError(f"regime={regime!r}; valid: interface, fully_rough")
    notes = []
    mode = bc
    if regime == "fully_rough" and bc != "fixed":
        mode = "fixed"
        notes.append(f"R_n = {Rn:g} is in the fully rough regime: the wall is fixed "
                     f"(u = v = omega = 0) instead of {bc}")
    A = math.nan if A is None else float(A)
    B = math.nan if B is None else float(B)
    C = math.nan if C is None else float(C)
    if mode in ("kinematic", "static"):
        if not (math.isfinite(B) and 0.0 <= B <= 1.0):
            raise ValueError(f"wall law B = {B:g} at R_n = {Rn:g} is outside [0, 1] "
                             f"(B = slip / box displacement)")
    if mode == "kinematic" and not (math.isfinite(A) and A >= 0.0):
        raise ValueError(f"wall law A = {A:g} at R_n = {Rn:g} is invalid: A = omega d50 / u must be >= 0")
    if mode == "static":
        if math.isnan(C) or C <= 0:
            raise ValueError(f"wall law C = {C:g} at R_n = {Rn:g} is invalid: C = t' d50 / m' must be > 0")
        if Rn < Rn_min and math.isfinite(C):
            notes.append(f"R_n = {Rn:g} < R_min = {Rn_min:g}: couple-free static wall (d50/C -> 0)")
    if not (d50 > 0 and math.isfinite(d50)):
        raise ValueError(f"d50={d50} must be a positive length [m]")
    tan_peak = None
    if (phi_w_peak_deg is None) != (slip_soft is None):
        raise ValueError("slip weakening of the wall friction needs both the peak angle "
                         "phi_w_peak and the softening slip")
    if phi_w_peak_deg is not None:
        if tan_phi_w is None:
            raise ValueError("a peak wall friction (slip weakening) needs the residual limit phi_w")
        if not (isinstance(slip_soft, (int, float)) and math.isfinite(slip_soft) and slip_soft > 0):
            raise ValueError(f"softening slip {slip_soft!r} must be a length > 0 [m]")
        tan_peak = _friction_limit(None, phi_w_peak_deg)
        if tan_peak < tan_phi_w:
            notes.append(f"peak wall friction {phi_w_peak_deg:.2f} deg below the residual "
                         f"{math.degrees(math.atan(tan_phi_w)):.2f} deg: no slip weakening")
            tan_peak = None
    if mode == "fixed" and tan_phi_w is not None:
        notes.append("the wall friction limit is not applied in the fixed mode (u = v = omega = 0)")
        tan_phi_w = tan_peak = None
    return WallCondition(mode=mode, requested=bc, Rn=Rn, A=A, B=B, C=C, d50=float(d50),
                         regime=regime, couple_sign=float(couple_sign), Rn_min=float(Rn_min),
                         notes=tuple(notes), tan_phi_w=tan_phi_w, tan_phi_w_peak=tan_peak,
                         slip_soft=float(slip_soft) if tan_peak is not None else None)


def _friction_limit(tan_phi_w, phi_w_deg) -> float | None:
    """tan(phi_w) from either argument (None: no limit); ValueError for invalid values."""
    if tan_phi_w is not None and phi_w_deg is not None:
        raise ValueError("give the wall friction as tan_phi_w or phi_w_deg, not both")
    if phi_w_deg is not None:
        phi = float(phi_w_deg)
        if not (math.isfinite(phi) and 0.0 <= phi < 90.0):
            raise ValueError(f"wall friction angle phi_w = {phi:g} deg is invalid: valid 0 <= phi_w < 90")
        return math.tan(math.radians(phi))
    if tan_phi_w is None:
        return None
    t = float(tan_phi_w)
    if not (math.isfinite(t) and t >= 0.0):
        raise ValueError(f"wall friction tan(phi_w) = {t:g} is invalid: it must be finite and >= 0")
    return t
