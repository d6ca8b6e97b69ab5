"""Shear a periodic Cosserat FE layer against a wall whose conditions come from the A, B, C laws.

  dembc layer --rn 0.3 --bc kinematic -o fe/                    # paper's eqs 7-9
  dembc layer --laws laws.json --rn 0.3 --bc static -o fe/      # fitted laws
  dembc layer --rn 1.0 --bc fixed --material my_sand.toml -o fe/

Wall modes (--bc): fixed (u = v = omega = 0; forced for R_n >= R_crit), kinematic
(u_w = B U, omega_w = A u_w / d50), static (u_w = B U, wall couple = -(d50/C) x wall
shear traction).  The layer is H high (default 20 mm = 40 d50), periodic in x, under a rigid
rough lid at constant normal stress; the lid is displaced by U up to --u-max (SI units).

Material (--material): "plastic" (default sand set S0: Drucker-Prager, peak 50 deg,
residual asin(tan 32 deg), Rowe dilatancy), "elastic", or a TOML file of Material keys
(docs/cosserat.md).  In the fixed mode a pre-softened wall zone (gamma_p = 0.3 over
--wall-imperfection d50, default 4) puts the band at the wall as in the DEM; 0 disables it.

Writes OUT/result.json, profiles.csv, fields.xdmf (+ fields_final.vtu) and material.toml.
Exit status 2 for invalid input, 1 when the solver cannot converge (the last converged state
is written, result.json status "not_converged").
"""
from __future__ import annotations

import math
import os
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
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder")


def _material(spec: str):
    from cosserat.material import Material

    if spec == "plastic":
        return Material.S0()
    if spec == "elastic":
        return Material.elastic()
    if not os.path.exists(spec):
        raise FileNotFoundError(f"--material {spec!r}: not 'elastic' or 'plastic' and no such file")
    return Material.from_toml(spec)


def _laws_values(path, Rn):
    """Plain numbers from bridge.laws: ({Rn, A, B, C, regime}, source description)."""
    from bridge.laws import Laws

    if path is None:
        laws, source = Laws.paper(), "paper eqs 7-9 (A = 0.5 Rn, B = 1 - Rn, C = 1/Rn)"
    else:
        if not os.path.isfile(path):
            raise FileNotFoundError(f"--laws {path!r}: no such file")
        laws, source = Laws.read(path), os.path.abspath(path)
    ev = laws.evaluate(Rn)
    in_range = True
    if hasattr(laws, "in_range") and ev.get("regime") == "interface":
        try:
            in_range = bool(laws.in_range(Rn))
        except Exception:  # pragma: no cover - informative only
            in_range = True
    return ev, source, float(getattr(laws, "Rn_crit", 0.75)), in_range


def run(args) -> int:
    from cosserat.api import run_layer
    from cosserat.interface import resolve_wall
    from cosserat.layer import ConvergenceError, LayerConfig

    Rn = args.rn
    if not math.isfinite(Rn) or Rn < 0:
        raise ValueError(f"--rn {Rn:g}: the normalized roughness R_n must be finite and >= 0")
    for name, v in (("--height", args.height), ("--u-max", args.u_max)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} {v:g}: must be a positive length in metres (SI)")
    if not (math.isfinite(args.sigma_n) and args.sigma_n > 0):
        raise ValueError(f"--sigma-n {args.sigma_n:g}: must be a positive stress in Pa")
    if args.h is not None and not (math.isfinite(args.h) and args.h > 0):
        raise ValueError(f"--h {args.h:g}: must be a positive length in metres")
    mat = _material(args.material)
    ev, source, Rn_crit, in_range = _laws_values(args.laws, Rn)
    wall = resolve_wall(args.bc, Rn, A=ev["A"], B=ev["B"], C=ev["C"], regime=ev["regime"],
                        d50=mat.d50, Rn_crit=Rn_crit, couple_sign=args.couple_sign)
    for note in wall.notes:
        print(f"dembc layer: note: {note}", file=sys.stderr)
    if not in_range:
        print(f"dembc layer: note: R_n = {Rn:g} lies outside the fitted R_n range of the laws "
              f"(extrapolated)", file=sys.stderr)
    nimp = args.wall_imperfection
    if nimp is None:
        nimp = 4.0 if (wall.mode == "fixed" and mat.model != "elastic") else 0.0
    if not (math.isfinite(nimp) and nimp >= 0):
        raise ValueError(f"--wall-imperfection {nimp:g}: must be >= 0 (height in d50)")
    cfg = LayerConfig(H=args.height, h=args.h, sigma_n=args.sigma_n, U_max=args.u_max,
                      save_every=args.save_every if args.save_every and args.save_every > 0 else None,
                      gamma0=0.3 if nimp > 0 else 0.0, gamma0_zone=(0.0, nimp * mat.d50))
    cfg.check_mesh(mat)
    out = args.out
    if os.path.exists(out) and not os.path.isdir(out):
        raise NotADirectoryError(f"-o {out!r}: exists and is not a folder")
    os.makedirs(out, exist_ok=True)
    mat.to_toml(os.path.join(out, "material.toml"))

    bar = None
    callback = None
    if not args.quiet:
        try:
            from tqdm import tqdm
            bar = tqdm(total=round(cfg.U_max * 1e3, 6), unit="mm", desc=f"layer {wall.mode}",
                       file=sys.stderr, mininterval=0.5,
                       bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} mm [{elapsed}<{remaining}]")

            def callback(layer):
                bar.update(round(layer.U_c * 1e3, 6) - bar.n)
        except ImportError:  # pragma: no cover
            bar = None
    extra = {"laws": {"source": source, "Rn_crit": Rn_crit, "evaluated": ev, "in_range": in_range},
             "imperfection": {"gamma0": cfg.gamma0, "gamma0_zone": list(cfg.gamma0_zone),
                              "height_d50": nimp}}
    try:
        layer, res = run_layer(mat, wall, cfg, outdir=out, callback=callback, extra=extra)
    except ConvergenceError as exc:
        if bar is not None:
            bar.close()
        print(f"dembc layer: error: {exc} (last converged state written to {out})", file=sys.stderr)
        return 1
    if bar is not None:
        bar.close()
    print(f"dembc layer: {wall.mode} wall, R_n = {Rn:g}: phi_w peak {res['phi_w_peak_deg']:.2f} deg "
          f"at U = {res['U_peak'] * 1e3:.3f} mm, phi_w({cfg.U_max * 1e3:g} mm) = "
          f"{res['phi_w_res_deg']:.2f} deg, t_s = {_fmt(res['t_s_d50'])} d50 -> {out}")
    return 0


def _fmt(v):
    return "n/a" if v is None else f"{v:.2f}"
