"""The report of a pipeline folder: DEM versus the paper versus FE, as figures and tables.

``write_report(OUT)`` (``dembc report OUT``) reads

    OUT/dem/<model>_rn<R_n>/   stats.json, history.csv, profiles.csv   (DEM run folders;
                               a folder of run folders without dem/ works too)
    OUT/laws_<model>.json      fitted laws (none: the paper's eqs 7-9 are used)
    OUT/fit_<model>.json       the pipeline's fit record (error, runs left out)
    OUT/fe/<model>_rn<R_n>_<mode>/   result.json, profiles.csv          (FE layers)
    OUT/pipeline.json          the requested cases (optional)
    OUT/calibrate_<model>.json, material_<model>.toml   the calibrated FE material (optional)

and writes ``OUT/report.md`` with the PNG figures it embeds in ``OUT/report/`` and every
tabulated number in ``OUT/report/report.json``.  Numbers of ours come only from those files;
the paper's only from :mod:`bridge.reference` (each table names its table or section);
eqs 7-9 from :meth:`bridge.laws.Laws.paper`.  Missing pieces (a model not run, a failed case,
no FE) are listed, never fatal.  All files are written atomically, report.md last.

Figures (like the paper's): Fig. 7 phi_w and eps_v against u_x per R_n; Fig. 8 phi_peak and
phi_res against R_n with Table 2; Figs 13/15 and Table 3: t_s, B, A against R_n with eqs 7-8;
Fig. 24C / eq 9: C against R_n; Fig. 14: DEM and FE profiles of u_x and omega for three R_n;
per model the FE against the DEM at every R_n (phi_w against u_x, u_x and omega across the
height), with the FE-vs-DEM table judged by issue 18's tolerances (:mod:`.validation`); the
FE material (calibrated from the pipeline's triax runs, or S0, or a file); Fig. 20:
coordination number histories.

Modules: :mod:`.data` (reading the folder: :func:`collect`), :mod:`.tables` (the tables and
their Markdown), :mod:`.validation` (FE against DEM: issue 18's tolerances), :mod:`.figures`
(the PNGs), :mod:`.document` (report.md, report.json, :func:`up_to_date`).  Importing this package loads neither numpy nor matplotlib.
"""
from __future__ import annotations

from .data import (DATA, FIG_DIR, MODELS, REPORT, DemCase, FeCase, LawsInfo, MaterialInfo,
                   ReportData, collect)
from .document import render, up_to_date, write_report
from .figures import (FIGURES, fig_c, fig_coordination, fig_fe_dem, fig_friction, fig_history,
                      fig_profiles, fig_ts_b_a, profile_rns)
from .tables import (fmt, md_table2, md_table3, md_table_c, md_table_coordination, md_table_fe,
                     md_table_fe_dem, md_table_laws, md_table_materials, md_table_times, table2,
                     table3, table_c, table_coordination, table_fe, table_laws, table_materials,
                     table_times)
from .validation import judge

__all__ = ["DATA", "FIG_DIR", "MODELS", "REPORT", "DemCase", "FeCase", "LawsInfo",
           "MaterialInfo", "ReportData", "collect", "render", "up_to_date", "write_report",
           "FIGURES", "fig_c", "fig_coordination", "fig_fe_dem", "fig_friction", "fig_history",
           "fig_profiles", "fig_ts_b_a", "profile_rns", "fmt", "md_table2", "md_table3",
           "md_table_c", "md_table_coordination", "md_table_fe", "md_table_fe_dem",
           "md_table_laws", "md_table_materials", "md_table_times", "table2", "table3",
           "table_c", "table_coordination", "table_fe", "table_laws", "table_materials",
           "table_times", "judge"]
