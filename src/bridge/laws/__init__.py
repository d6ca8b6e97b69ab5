"""Wall laws A(R_n), B(R_n), C(R_n) and the wall friction phi_w(R_n): forms, fitting,
evaluation and ``laws.json``.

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
spans decades), and the standard errors are scaled by the residual scatter.  Replicates
(several seeds at one R_n, :mod:`bridge.replicates`): the laws are fitted to the means,
weighted by w = 1/s.e.² (absolute_sigma) where every point of a fit has an s.e., else
unweighted as above, which the law's ``sigma`` says.
AIC (and AICc) compare forms fitted to the same points.  Each fitted law carries a verdict
(:mod:`~bridge.laws.verdict`: ``usable``, ``problems``): R² < 0, a form rejected by AICc, too
few points, a C that is not positive; the FE refuses a law that is not usable.

The wall friction laws ``phi_w`` (residual, the FE's wall limit tau <= sigma_n tan phi_w) and
``phi_w_peak`` fit tan phi_w of each run (stats.json ``phi_res_deg`` / ``phi_peak_deg``) over
every R_n with saturating forms (ramp, tanh, ramp_r, hill); the form of least AICc is the law
and carries the same verdict.  They are optional in laws.json (absent: no friction law).


Modules: :mod:`~bridge.laws.forms` (the forms), :mod:`~bridge.laws.model` (one law, the set,
``laws.json``), :mod:`~bridge.laws.fit` (fitting), :mod:`~bridge.laws.verdict` (the fit
verdict), :mod:`~bridge.laws.table` (the fit table text).
"""
from .fit import (Points, check_forms, fit_friction, fit_law, fit_laws, fit_paper, fit_points,
                  fit_quantity, friction_points, paper_points, points_from_aggregate,
                  points_from_stats)
from .forms import (ALL_QUANTITIES, DEFAULT_CANDIDATES, DOMAINS, FORMS, FRICTION,
                    FRICTION_SOURCES, PAPER_FRICTION, FULLY_ROUGH, PAPER_FORMS, QUANTITIES,
                    RN_CRIT, Form, LawsError, get_form)
from .model import SCHEMA, SCHEMA_VERSION, Law, Laws, dumps_evaluation
from .table import fit_table, format_laws, format_points, verdict_lines
from .verdict import DELTA_AIC_MAX, R2_MIN, judge

__all__ = ["Points", "check_forms", "fit_friction", "friction_points", "ALL_QUANTITIES",
           "FRICTION", "FRICTION_SOURCES", "PAPER_FRICTION", "fit_law", "fit_laws", "fit_paper",
           "fit_points",
           "fit_quantity", "paper_points", "points_from_aggregate", "points_from_stats",
           "DEFAULT_CANDIDATES", "DOMAINS",
           "FORMS", "FULLY_ROUGH", "PAPER_FORMS", "QUANTITIES", "RN_CRIT", "Form", "LawsError",
           "get_form", "SCHEMA", "SCHEMA_VERSION", "Law", "Laws", "dumps_evaluation",
           "fit_table", "format_laws", "format_points", "verdict_lines", "DELTA_AIC_MAX",
           "R2_MIN", "judge"]
