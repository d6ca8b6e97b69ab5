"""Write the report of a pipeline folder: OUT/report.md with its figures in OUT/report/.

    dembc report out/                  # after dembc pipeline -o out/
    dembc report runs/quick            # a dembc sweep folder works too (DEM parts only)

Figures (PNG, like the paper's Figs 7, 8, 13/15, 14, 20 and C of section 4.2.5) and tables
of ours against the paper's Tables 2 and 3 with the differences, the fitted laws against
eqs 7-9, the FE layers against the DEM, the coordination numbers and the run times.  Our
numbers are read from the run folders (stats.json, history.csv, profiles.csv, laws_*.json,
fe/*/result.json, profiles.csv); the paper's come from bridge.reference.  Anything missing
is listed in the report.  Every tabulated number is also in OUT/report/report.json.
"""
from __future__ import annotations

HELP = "write OUT/report.md (+ PNG figures): DEM vs the paper vs FE, from the run folders"


def add_arguments(p):
    p.add_argument("folder", metavar="OUT", help="pipeline output folder (or a sweep folder)")


def run(args) -> int:
    import os

    from bridge.report import collect, write_report

    if not os.path.exists(args.folder):
        raise FileNotFoundError(f"{args.folder}: no such folder")
    if not os.path.isdir(args.folder):
        raise NotADirectoryError(f"{args.folder}: not a folder")
    data = collect(args.folder)
    if not data.dem and not data.fe:
        raise ValueError(f"{args.folder}: no DEM run folders (dem/<model>_rn<R_n>/ or */stats.json) "
                         "and no FE folders (fe/) found")
    path = write_report(args.folder)
    print(f"dembc report: wrote {path} ({len(data.finished())} DEM runs, {len(data.fe)} FE layers)")
    return 0
