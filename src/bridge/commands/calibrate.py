"""Calibrate the Cosserat "sand" material from DEM triaxial runs -> material TOML.

  dembc calibrate runs/triax/sc200k -o material.toml
  dembc calibrate runs/triax/sc50k runs/triax/sc200k runs/triax/sc500k --sigma-ref 1e5 -o sand.toml
  dembc layer --rn 1.0 --bc fixed --material sand.toml -o fe/

Each run folder (read only, bridge.triax.read_run) holds stats.json (schema
dembc.triax_stats) and its history.csv (eps1, eps_v,
sigma1, sigma3; compression positive, eps_v dilation positive, SI).  Per run: G and nu from
the curve up to half its peak deviator (E50, nu50; --eps-elastic fixes the range); the
friction law (phi0, phip, phir = phicv, gamma_p, gamma_r) by least squares so that a
homogeneous element test of the material reproduces the DEM friction curve, its peak, peak
strain and residual; Rowe dilatancy, capped at the DEM's psi (--dilatancy cap).
The written material is interpolated to --sigma-ref (ln sigma_c) or taken from the nearest run.

--element plane-strain (default) takes the DEM's angles as Mohr-Coulomb angles and fits them
in a plane-strain element test, the condition of the shear layer the material is for.
--element triaxial fits the literal triaxial test: the Drucker-Prager cone then needs large
DP angles (phi_tx <= 42.22 deg for any phi_DP) and gives a far too high friction in simple
shear (printed; e.g. 72 deg for a DEM phi_max of 42 deg).  See docs/calibration.md.

Prints a table per run (stats.json, DEM history measures, element test, difference) and
writes the TOML atomically.  Exit 2 with one line for bad input or when phi_max or phi_res
of a run used is missed by more than --tol degrees (nothing is written then).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

HELP = "fit the Cosserat material (G, nu, friction law, dilatancy) to DEM triax runs -> material TOML"
#: largest --eps-elastic: 5 % of axial strain is past any elastic range (E50 is reached at
#: 0.2-1.6 %); a larger value is a percentage typed for a fraction
EPS_ELASTIC_MAX = 0.05
#: simple-shear friction this far [deg] above the DEM's triaxial phi_max gets a note
SIMPLE_SHEAR_NOTE_DEG = 5.0


def add_arguments(parser) -> None:
    parser.add_argument("runs", nargs="+", metavar="RUN",
                        help="triax run folders (stats.json + history.csv)")
    parser.add_argument("-o", "--output", default="material.toml",
                        help="material TOML to write (default: material.toml)")
    parser.add_argument("--sigma-ref", type=float, default=1e5, metavar="PA",
                        help="normal stress of the FE layer the material is for [Pa] (default 1e5)")
    parser.add_argument("--pick", default="interpolate", choices=("interpolate", "nearest"),
                        help="several runs: interpolate the fitted parameters to --sigma-ref "
                             "(ln sigma_c; nearest run outside the range) or take the nearest run")
    parser.add_argument("--element", default="plane-strain", choices=("triaxial", "plane-strain"),
                        help="element test the material is fitted with (default plane-strain)")
    parser.add_argument("--dilatancy", default="cap", choices=("cap", "rowe"),
                        help="cap: Rowe, capped so that the element psi does not exceed the DEM's "
                             "(default); rowe: Rowe with phi_cv = phi_r only")
    parser.add_argument("--elastic", default="secant", choices=("secant", "tangent"),
                        help="E and nu: the secant over the elastic range (default) or the "
                             "initial tangent")
    parser.add_argument("--eps-elastic", type=float, default=None, metavar="EPS",
                        help="axial strain range of E and nu (default: up to half the peak "
                             "deviator, E50)")
    parser.add_argument("--res-from", type=float, default=None, metavar="EPS",
                        help="residual window eps1 >= EPS (default 0.15, or 0.8 of the last "
                             "eps1 of a run that ends before 0.1875, as dembc triax does)")
    parser.add_argument("--smooth", type=int, default=1, metavar="N",
                        help="odd moving-average window (rows) for the peak and dilation rate "
                             "(default 1: none)")
    parser.add_argument("--tol", type=float, default=1.0, metavar="DEG",
                        help="largest accepted |phi_max|, |phi_res| misfit of the runs used "
                             "[deg] (default 1; inf writes whatever fits)")
    parser.add_argument("--base", metavar="TOML",
                        help="material whose unfitted fields (d50, l, Gc/G, K0) are kept "
                             "(default: the S0 set)")


def run(args) -> int:
    from bridge.calibrate import calibrate_runs, format_calibration
    from bridge.triax import read_run
    from cosserat.material import Material

    if not (math.isfinite(args.sigma_ref) and args.sigma_ref > 0):
        raise ValueError(f"--sigma-ref {args.sigma_ref:g}: must be a positive stress in Pa")
    if args.eps_elastic is not None and not (math.isfinite(args.eps_elastic)
                                             and 0 < args.eps_elastic <= EPS_ELASTIC_MAX):
        raise ValueError(f"--eps-elastic {args.eps_elastic:g}: must lie in (0, {EPS_ELASTIC_MAX:g}] "
                         "(a strain, not percent)")
    if args.res_from is not None and not (math.isfinite(args.res_from) and 0 < args.res_from < 1):
        raise ValueError(f"--res-from {args.res_from:g}: must lie in (0, 1) (a strain, not percent)")
    if args.smooth < 1 or args.smooth % 2 == 0:
        raise ValueError(f"--smooth {args.smooth}: must be an odd number of rows >= 1")
    if not (args.tol > 0) or math.isnan(args.tol):
        raise ValueError(f"--tol {args.tol:g}: must be > 0 degrees")
    out = Path(args.output)
    if out.is_dir():
        raise ValueError(f"-o {out}: is a folder; give a file name such as {out}/material.toml")
    if out.suffix != ".toml":
        raise ValueError(f"-o {out}: the material file must end in .toml")
    base = None
    if args.base is not None:
        if not Path(args.base).is_file():
            raise FileNotFoundError(f"--base {args.base}: no such file")
        b = Material.from_toml(args.base)
        base = Material(G=b.G, nu=b.nu, Gc=b.Gc, d50=b.d50, l=b.l, K0=b.K0, e0=b.e0)
    runs = [read_run(p) for p in args.runs]       # all input validated before any fitting
    cal = calibrate_runs(runs, args.sigma_ref, pick=args.pick, tol_deg=args.tol,
                         mode=args.element.replace("-", "_"), dilatancy=args.dilatancy,
                         elastic=args.elastic, window=args.smooth, res_from=args.res_from,
                         eps_E=args.eps_elastic, base=base)
    print(format_calibration(cal))
    ss = cal.simple_shear["phi_w_peak_deg"]
    phi_dem = max(f.dem.phi_max_deg for f in cal.fits if f.label in cal.used)
    if ss is not None and ss > phi_dem + SIMPLE_SHEAR_NOTE_DEG:
        print(f"dembc calibrate: note: in simple shear this material mobilizes phi_w = {ss:.1f} deg "
              f"against the DEM's triaxial phi_max = {phi_dem:.1f} deg: the Drucker-Prager cone fitted "
              "in triaxial compression overestimates plane-strain friction (see --element "
              "plane-strain, docs/calibration.md)", file=sys.stderr)
    cal.check()                                   # misfit > --tol: exit 2, nothing written
    cal.write(out)
    print(f"wrote {out}")
    return 0
