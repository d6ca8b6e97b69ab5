"""Shear a periodic Cosserat FE layer against a wall whose conditions come from the A, B, C laws.

  dembc layer --rn 0.3 --bc kinematic -o fe/                    # paper's eqs 7-9
  dembc layer --laws laws.json --rn 0.3 --bc static -o fe/      # fitted laws
  dembc layer --rn 1.0 --bc fixed --material my_sand.toml -o fe/

Wall modes (--bc): fixed (u = v = omega = 0; forced for R_n >= R_crit), kinematic
(u_w = B U, omega_w = A u_w / d50), static (u_w = B U, wall couple = -(d50/C) x wall
shear traction); --phi-w DEG adds a Coulomb limit |tau| <= sigma_n tan(phi_w) at the wall
(kinematic and static: the wall sticks to the law below it and slips at it).  The layer is H high (default 20 mm = 40 d50), periodic in x, under a rigid
rough lid at constant normal stress; the lid is displaced by U up to --u-max (SI units).

Material (--material): "plastic" (default sand set S0: Drucker-Prager, peak 50 deg,
residual asin(tan 32 deg), Rowe dilatancy), "elastic", or a TOML file of Material keys
(docs/cosserat.md).  In the fixed mode a pre-softened wall zone (gamma_p = 0.3 over
--wall-imperfection d50, default 4) puts the band at the wall as in the DEM; 0 disables it.

Writes OUT/result.json, profiles.csv, fields.xdmf (+ fields_final.vtu) and material.toml.
A law the mode applies (kinematic: A, B; static: B, C; fixed: none) whose fit verdict in
laws.json is "not usable" (docs/bridge.md, "Fit verdict") is refused (exit 2) unless
--allow-unusable-laws.
Exit status 2 for invalid input, 1 when the solver cannot converge (the last converged state
is written, result.json status "not_converged").
"""
from __future__ import annotations

import sys

HELP = "Cosserat FE shear layer with wall conditions from the A, B, C laws (result.json, profiles.csv, XDMF)"


def add_arguments(parser) -> None:
    parser.add_argument("--laws", metavar="LAWS_JSON",
                        help="laws.json written by dembc fit (default: the paper's eqs 7-9)")
    parser.add_argument("--rn", type=float, required=True, metavar="RN",
                        help="normalized wall roughness R_n = h_g/d50 (>= 0)")
    parser.add_argument("--bc", default="kinematic", choices=("kinematic", "static", "fixed"),
                        help="wall condition mode (default kinematic; fixed is forced for "
                             "R_n >= R_crit)")
    parser.add_argument("--material", default="plastic", metavar="elastic|plastic|FILE",
                        help="material: plastic (sand set S0, default), elastic, or a TOML file")
    parser.add_argument("--height", type=float, default=0.02, metavar="H",
                        help="layer height [m] (default 0.02 = 40 d50)")
    parser.add_argument("--u-max", type=float, default=7e-3, metavar="U",
                        help="final box displacement [m] (default 7e-3)")
    parser.add_argument("--sigma-n", type=float, default=100e3, metavar="PA",
                        help="constant normal stress on the lid [Pa] (default 1e5)")
    parser.add_argument("--h", type=float, default=None, metavar="M",
                        help="element height [m] (default d50/2; must be <= l)")
    parser.add_argument("--save-every", type=float, default=0.5e-3, metavar="M",
                        help="spacing in U of the saved profiles/fields [m] (default 5e-4; the "
                             "peak and final states are always saved)")
    parser.add_argument("--wall-imperfection", type=float, default=None, metavar="N_D50",
                        help="height of the pre-softened wall zone (gamma_p = 0.3) in d50; "
                             "default 4 in the fixed mode, 0 otherwise")
    parser.add_argument("--couple-sign", type=float, default=-1.0, choices=(-1.0, 1.0),
                        help="sign of the static wall relation mu = sign*(d50/C)*t (default -1)")
    parser.add_argument("--phi-w", type=float, default=None, metavar="DEG",
                        help="wall friction angle: Coulomb limit |tau| <= sigma_n tan(phi_w) at the "
                             "wall (kinematic and static modes; default: no limit)")
    parser.add_argument("--phi-w-slip", type=float, default=None, metavar="N_D50",
                        help="slip weakening of the laws' wall friction limit: from the peak law "
                             "phi_w_peak(R_n) to phi_w(R_n), e-folding frictional slip in d50 "
                             "(default 0.15, measured on the quick box DEM; 0: the residual "
                             "limit from the start)")
    parser.add_argument("--allow-unusable-laws", action="store_true",
                        help="apply laws whose fit verdict is 'not usable' (default: refused)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder")


def case_from_args(args):
    from bridge.fe import LayerCase

    return LayerCase(rn=args.rn, bc=args.bc, laws=args.laws, material=args.material,
                     height=args.height, u_max=args.u_max, sigma_n=args.sigma_n, h=args.h,
                     save_every=args.save_every or 0.0, wall_imperfection=args.wall_imperfection,
                     couple_sign=args.couple_sign, allow_unusable=args.allow_unusable_laws,
                     phi_w_deg=args.phi_w,
                     **({} if args.phi_w_slip is None else {"phi_w_slip_d50": args.phi_w_slip}))


def run(args) -> int:
    from bridge.fe import run_layer_case

    case = case_from_args(args)
    status, res, mode = run_layer_case(
        case, args.out, progress=not args.quiet,
        note=lambda text: print(f"dembc layer: note: {text}", file=sys.stderr))
    if status != "converged":
        print(f"dembc layer: error: {res.get('message') or 'the solver did not converge'} "
              f"(last converged state written to {args.out})", file=sys.stderr)
        return 1
    print(f"dembc layer: {mode} wall, R_n = {case.rn:g}: phi_w peak {res['phi_w_peak_deg']:.2f} deg "
          f"at U = {res['U_peak'] * 1e3:.3f} mm, phi_w({case.u_max * 1e3:g} mm) = "
          f"{res['phi_w_res_deg']:.2f} deg, t_s = {_fmt(res['t_s_d50'])} d50 -> {args.out}")
    return 0


def _fmt(v):
    return "n/a" if v is None else f"{v:.2f}"
