"""Fit the wall laws A, B, C (paper eqs 7-9) from DEM runs, or from the paper's values.

  dembc fit runs/*/stats.json -o laws.json      # your DEM runs (files or run folders)
  dembc fit --paper -o laws.json                # the paper's own clump values

Prints the fitted laws (coefficients with standard errors, R^2, AIC) beside eqs 7-9
and a table of the data, the fitted law, the equation and the paper's points at each
R_n, then writes laws.json atomically (nothing is written on any error).

Forms: A linear|power, B linear|power|hill, C inverse|power; a domain "interface"
(runs with R_n < --rn-crit, the default) or "all".  The paper's forms are written
as the laws unless --form picks another, e.g. --form B=hill:all.  AIC compares
forms fitted to the same points (same domain).

Each law gets a verdict, printed under the table and stored in laws.json ("usable",
"problems"; docs/bridge.md, "Fit verdict"): not usable when R² < 0, when its form is
rejected by AICc (an alternative on the same points more than 2 lower), with too few
points, or (C) when c <= 0 or points with C <= 0 were left out.  A law that is not usable
is still written, marked: dembc layer refuses it unless --allow-unusable-laws.

--omega-reading NAME fits A with another reading of the wall grains' rotation (accumulated,
rotvec, yade_rot; docs/measurements.md, "omega: three readings"), where every run recorded
it; laws.json names the reading behind A in its provenance ("omega_reading").

Exit status 0; with --strict 1 when any law is not usable (laws.json is written first, so the
verdict can be read), 2 for invalid input (nothing written).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

HELP = "fit the wall laws A, B, C (eqs 7-9) from stats.json files (or --paper) -> laws.json"


def add_arguments(parser) -> None:
    parser.add_argument("stats", nargs="*", metavar="STATS",
                        help="stats.json files or run folders holding one")
    parser.add_argument("--paper", action="store_true",
                        help="fit the paper's own clump values (Table 3, section 4.2) instead")
    parser.add_argument("--strict", action="store_true",
                        help="exit 1 when any law is not usable (laws.json is still written, "
                             "marked)")
    parser.add_argument("-o", "--output", default="laws.json",
                        help="laws file to write (default: laws.json)")
    parser.add_argument("--rn-crit", type=float, default=0.75, metavar="RN",
                        help="fully rough threshold: R_n >= RN gives omega = u = v = 0 "
                             "(default 0.75, the paper's)")
    parser.add_argument("--omega-reading", default=None, metavar="NAME",
                        help="fit A with this reading of omega: accumulated, rotvec or "
                             "yade_rot (default: the runs' own, accumulated)")
    parser.add_argument("--form", action="append", default=[], metavar="Q=FORM[:DOMAIN]",
                        help="primary form of a law, e.g. B=hill:all or C=power "
                             "(repeat or comma-separate; default: the paper's forms)")


def parse_forms(items) -> dict:
    forms = {}
    for item in items:
        for part in filter(None, (s.strip() for s in item.split(","))):
            q, eq, f = part.partition("=")
            if not eq or q.strip() not in ("A", "B", "C") or not f.strip():
                raise ValueError(f"--form {part!r}: expected Q=FORM[:DOMAIN] with Q one of "
                                 "A, B, C (e.g. B=hill:all)")
            forms[q.strip()] = f.strip()
    return forms


def run(args) -> int:
    from bridge import laws as L
    from bridge.stats import InterfaceStats

    if args.paper and args.stats:
        raise ValueError("give stats.json files or --paper, not both")
    if not args.paper and not args.stats:
        raise ValueError("no runs given: pass stats.json files (e.g. runs/*/stats.json) "
                         "or --paper")
    if not (math.isfinite(args.rn_crit) and args.rn_crit > 0):
        raise ValueError(f"--rn-crit must be > 0, got {args.rn_crit:g}")
    out = Path(args.output)
    if out.is_dir():
        raise ValueError(f"-o {out}: is a folder; give a file name such as {out}/laws.json")
    forms = parse_forms(args.form)
    L.check_forms(forms)
    if args.omega_reading is not None:
        from dem.wall_measures import OMEGA_READINGS

        if args.omega_reading not in OMEGA_READINGS:
            raise ValueError(f"--omega-reading {args.omega_reading!r}: must be one of "
                             f"{', '.join(OMEGA_READINGS)}")
        if args.paper:
            raise ValueError("--omega-reading applies to DEM runs, not to --paper")

    if args.paper:
        laws = L.fit_paper(args.rn_crit, forms)
        points = L.paper_points("clumps")
        title = ("the paper's clump values (Table 3, section 4.2.2 slip %, section 4.2.5 C)")
        labels = None
    else:
        runs = []
        for p in args.stats:
            path = Path(p)
            if not path.exists():
                raise FileNotFoundError(f"{p}: no such file or folder")
            run = InterfaceStats.read(path)
            runs.append(run if args.omega_reading is None
                        else run.with_omega_reading(args.omega_reading))
        laws = L.fit_laws(runs, args.rn_crit, forms)
        points = L.points_from_stats(runs, args.rn_crit)
        title = f"{len(runs)} run(s), model {runs[0].model}"
        if args.omega_reading is not None:
            title += f", omega read as {args.omega_reading!r}"
        labels = [Path(s.path).parent.name or s.path for s in runs]
    print(L.fit_table(laws, points, title, labels))
    laws.write(out)                 # validated and serialised before anything is written
    print(f"wrote {out}")
    bad = [law.quantity for law in laws.unusable()]
    if not bad:
        return 0
    what = f"law{'s' if len(bad) > 1 else ''} {', '.join(bad)} not usable (verdict above)"
    if args.strict:
        print(f"dembc fit: error: {what}; {out} written, marked (--strict)", file=sys.stderr)
        return 1
    print(f"dembc fit: note: {what}: dembc layer refuses {'them' if len(bad) > 1 else 'it'} "
          "unless --allow-unusable-laws", file=sys.stderr)
    return 0

if __name__ == "__main__":  # pragma: no cover
    from bridge.cli import main
    sys.exit(main(["fit", *sys.argv[1:]]))
