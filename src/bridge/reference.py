"""The paper's reported values, as data (Grabowski, Nitka & Tejchman 2021).

Source: A. Grabowski, M. Nitka, J. Tejchman, "Comparative 3D DEM simulations of
sand-structure interfaces with similarly shaped clumps versus spheres with contact
moments", Acta Geotechnica (2021).  Sphere values are the authors' earlier study
(their ref. [15]), quoted in this paper.  All runs: e0 = 0.55, sigma_n = 100 kPa,
d50 = 0.5 mm, residual state at u_x = 7 mm.

Conventions: ratios are dimensionless; angles in degrees (``*_deg``); volumetric
strain as a fraction (dilation positive), not a percentage.  ``None`` marks a value
the paper does not report.  The tuples run over :data:`RN` (rough to smooth).
"""
from __future__ import annotations

CITATION = ("Grabowski A, Nitka M, Tejchman J (2021) Comparative 3D DEM simulations of "
            "sand-structure interfaces with similarly shaped clumps versus spheres with "
            "contact moments. Acta Geotechnica")

#: Normalized roughness R_n of the seven DEM runs (section 4.2, Table 2).
RN = (2.0, 1.0, 0.75, 0.50, 0.25, 0.10, 0.01)

# The per-R_n values (Tables 2 and 3, section 4.2) are data: ``paper_values.csv`` beside
# this module, one row per quantity and model, columns over RN, the source in each row.
# Notes from the text: A of spheres is huge at R_n >= 1 because the slip u -> 0 there
# (section 4.2.2); slip of clumps (Fig. 15a) "about 0 %, 7 %, 14 %, 35 %, 70 %, 95 % and
# 99 %", of spheres (Fig. 15b) only in words ("similar for R_n <= 0.25, slightly lower
# above"); C (Fig. 24C) of clumps "between 1.0 (R_n = 2) and 40 (R_n = 0.01) and between 1.0
# (R_n = 2) and 8.0 (R_n = 0.10)", of spheres 4.5, 40 and 7.0; t_s of spheres (Fig. 13b)
# only in words: bi-linear, clump zones 15-40 % thinner for R_n >= 0.5.
def _read_table() -> dict:
    import csv
    from pathlib import Path

    path = Path(__file__).with_name("paper_values.csv")
    with path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(line for line in fh if not line.startswith("#")))
    head, out = rows[0], {}
    if tuple(float(r) for r in head[2:-1]) != RN:
        raise RuntimeError(f"{path}: the R_n columns {head[2:-1]} are not {RN}")
    for q, model, *vals, _source in rows[1:]:
        out.setdefault(q, {})[model] = tuple(float(v) if v else None for v in vals)
    return out


_TABLE = _read_table()
PHI_PEAK_DEG = _TABLE["phi_peak_deg"]   #: Table 2: phi_w,max [deg]
PHI_RES_DEG = _TABLE["phi_res_deg"]     #: Table 2: phi_w,res [deg]
EPS_V_RES = _TABLE["eps_v_res"]         #: Table 2: residual eps_v (fraction, dilation > 0)
A = _TABLE["A"]                         #: Table 3: A = omega d50/u
B = _TABLE["B"]                         #: section 4.2.2: B = u/u_x (clumps only)
C = _TABLE["C"]                         #: section 4.2.5: C = t' d50/m' (three R_n)
T_S_D50 = _TABLE["t_s_d50"]             #: section 4.2.2: t_s/d50 (clumps only)

#: Section 4.2.2: experimental maximum shear-zone thickness [d50] (their ref. [6]).
T_S_D50_EXPERIMENT_MAX = 9.0

#: Section 4.2.2: maximum void ratio in the wall shear zone at the residual state.
E_MAX_RES = {0.01: 0.55, 2.0: 0.86}

#: Section 4.2.3 (Fig. 20), R_n = 1.0: coordination number, maximum and residual.
COORDINATION_RN1 = {
    "clumps": {"max": 9.0, "res": 7.2},
    "spheres": {"max": 5.25, "res": 4.6},
}

#: Section 5, eqs 7-9 (clumps, 0 <= R_n < 0.75): A ~= 0.5 R_n, B = 1 - R_n, C = 1/R_n,
#: and for R_n >= 0.75 the wall is fully rough: omega = u = v = 0.
EQ7_A_SLOPE = 0.5
EQ8_B_SLOPE = 1.0
EQ9_C_COEFF = 1.0
RN_CRIT = 0.75

#: Section 4.2.2: for spheres with contact moments, A ~= R_n for R_n <= 0.75 (ref. [15]).
SPHERES_A_SLOPE = 1.0

#: Section 4.2: sphere critical roughness for phi_w,max, R_n,crit = 0.50-0.75.
SPHERES_RN_CRIT_RANGE = (0.50, 0.75)


def points(quantity: str, model: str = "clumps") -> list[tuple[float, float]]:
    """The reported (R_n, value) pairs of ``quantity`` ("A", "B", "C", "t_s_d50",
    "phi_peak_deg", "phi_res_deg", "eps_v_res") for ``model``, skipping unreported ones."""
    table = {"A": A, "B": B, "C": C, "t_s_d50": T_S_D50, "phi_peak_deg": PHI_PEAK_DEG,
             "phi_res_deg": PHI_RES_DEG, "eps_v_res": EPS_V_RES}
    if quantity not in table:
        raise ValueError(f"unknown paper quantity {quantity!r}; known: {', '.join(table)}")
    if model not in table[quantity]:
        raise ValueError(f"unknown particle model {model!r}; known: clumps, spheres")
    return [(rn, v) for rn, v in zip(RN, table[quantity][model]) if v is not None]


#: our measures compared with a reported value of another name: the bottom-wall friction
#: with Table 2's phi_w (in a short box atan(T/N_top) exceeds it through N_bottom/N_top;
#: benchmarks/RESULTS.md, box-size study), the rise over the paper's 20 mm with its eps_v
COMPARED_WITH = {"phi_bottom_peak_deg": "phi_peak_deg", "phi_bottom_res_deg": "phi_res_deg",
                 "eps_v_paper_res": "eps_v_res"}


def value(quantity: str, Rn: float, model: str = "clumps") -> float | None:
    """The reported value of ``quantity`` at ``Rn`` (one of :data:`RN`), or None
    (:data:`COMPARED_WITH` names the reported quantity of our derived measures)."""
    for rn, v in points(COMPARED_WITH.get(quantity, quantity), model):
        if rn == Rn:
            return v
    return None

#: Section 3 (Fig. 5 caption and text), triaxial compression of spheres with contact
#: moments at sigma_c = 200 kPa, linear contact law: E, nu, phi_max, psi.
TRIAX_SPHERES_200K = {"E": 80e6, "nu": 0.25, "phi_max_deg": 42.0, "psi_deg": 30.0}

#: Section 3 (Fig. 4 and text), clumps at sigma_c = 200 kPa: relative changes caused by
#: E_c / 3 and by mu - 20 % (26 -> 21 deg); eps1 at phi_max is 5-7 % (Fig. 4A).
TRIAX_SENSITIVITY = {
    "E_c/3": {"E": -0.60, "phi_max_deg": -0.03, "eps_v_max": -0.10, "eps1_peak": +0.50},
    "mu*0.8": {"phi_max_deg": -0.10, "eps_v_max": -0.20},
}
TRIAX_EPS1_PEAK_RANGE = (0.05, 0.07)
