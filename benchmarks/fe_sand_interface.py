"""What the FE sand would need to carry the DEM's rough-wall friction (issue 18, fixed walls).

The FE layer at a fully rough wall (fixed mode, R_n >= 0.75) is in plane-strain simple shear,
so its wall friction arctan(tau/sigma_n) is bounded by what its material carries in the
simple-shear point driver (``cosserat.material.simple_shear_point``, the same driver as
``bridge.calibrate.simple_shear_check``).  This script takes a material (the pipeline's
calibrated ``material_<model>.toml``) and the DEM's bottom-wall friction at the rough wall, and
finds by root bracketing (scipy's brentq)

* the peak friction angle ``phip_deg`` at which the point driver's peak arctan(tau/sigma_n)
  equals the DEM's peak (every other parameter kept), and
* the residual angle ``phir_deg`` (= ``phicv_deg``, with phip raised to at least it) at which its
  value at gamma = ``--gamma`` equals the DEM's residual.

    python benchmarks/fe_sand_interface.py MATERIAL.toml --peak 49.1 --res 38.2 [--sigma-n 1e5]

It prints the material's own simple-shear peak and end, the angles needed and, for reference,
the coaxial critical-state relation tau/sigma_n = sin phi_cv (psi = 0), whose inverse
asin(tan phi_res) the needed phir should approach.  Exit 0; 2 on bad input (one line).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys


def _shear(material, sigma_n, gamma):
    from bridge.calibrate import simple_shear_check

    r = simple_shear_check(material, sigma_n, gamma_max=gamma)
    if r["error"]:
        raise RuntimeError(r["error"])
    return r["phi_w_peak_deg"], r["phi_w_end_deg"]


def _bisect(f, lo, hi, tol=0.01):
    """The root of increasing f on [lo, hi] to tol by scipy's brentq (None when f does not
    change sign there)."""
    from scipy.optimize import brentq

    flo, fhi = f(lo), f(hi)
    if flo > 0 or fhi < 0:
        return None
    return float(brentq(f, lo, hi, xtol=tol))


def needed(material, peak_deg, res_deg, sigma_n=1e5, gamma=2.0, lo_deg=5.0, hi_deg=57.0) -> dict:
    """The angles the material needs (see the module docstring); None where none in
    [lo_deg, hi_deg] reaches the target (the peak from phir up; the point driver fails above about
    57 deg)."""
    own_peak, own_end = _shear(material, sigma_n, gamma)

    def peak_gap(phip):
        m = dataclasses.replace(material, phip_deg=phip, phi0_deg=min(material.phi0_deg, phip))
        return _shear(m, sigma_n, gamma)[0] - peak_deg

    def res_gap(phir):
        m = dataclasses.replace(material, phip_deg=max(material.phip_deg, phir + 0.1),
                                phi0_deg=min(material.phi0_deg, phir),
                                phir_deg=phir, phicv_deg=phir)
        return _shear(m, sigma_n, gamma)[1] - res_deg

    phir = _bisect(res_gap, lo_deg, hi_deg)

    # both together, the dilatancy kept: phicv (Rowe's reference) stays the material's, phir
    # is solved for the residual, then phip above it for the peak
    def base_for(phir_):
        return dataclasses.replace(material, phir_deg=phir_,
                                   phicv_deg=min(material.phicv_deg, phir_),
                                   phip_deg=max(material.phip_deg, phir_ + 0.1),
                                   phi0_deg=min(material.phi0_deg, phir_))

    def res_gap_kept(phir_):
        return _shear(base_for(phir_), sigma_n, gamma)[1] - res_deg

    joint = None
    phir_j = _bisect(res_gap_kept, lo_deg, hi_deg)
    if phir_j is not None:
        base = base_for(phir_j)

        def joint_gap(phip):
            return _shear(dataclasses.replace(base, phip_deg=phip), sigma_n, gamma)[0] - peak_deg

        phip_j = _bisect(joint_gap, base.phip_deg, hi_deg)
        if phip_j is not None:
            joint = dataclasses.replace(base, phip_deg=phip_j)
    return {"own_peak_deg": own_peak, "own_end_deg": own_end,
            "phip_needed_deg": _bisect(peak_gap, max(lo_deg, material.phir_deg), hi_deg),
            "phir_needed_deg": phir,
            "coaxial_phicv_deg": (math.degrees(math.asin(math.tan(math.radians(res_deg))))
                                  if math.tan(math.radians(res_deg)) <= 1 else None),
            "joint": joint,
            "joint_shear": None if joint is None else _shear(joint, sigma_n, gamma)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("material", help="a Cosserat material TOML (dembc calibrate's output)")
    ap.add_argument("--peak", type=float, required=True, help="DEM bottom-wall peak friction [deg]")
    ap.add_argument("--res", type=float, required=True, help="DEM bottom-wall residual friction [deg]")
    ap.add_argument("--sigma-n", type=float, default=1e5, help="normal stress [Pa] (default 1e5)")
    ap.add_argument("--gamma", type=float, default=2.0, help="shear strain of the residual (default 2)")
    ap.add_argument("--write", metavar="PATH", help="write the material of both angles together (TOML)")
    a = ap.parse_args(argv)
    for name, v, lo, hi in (("--peak", a.peak, 0.0, 80.0), ("--res", a.res, 0.0, 80.0),
                            ("--sigma-n", a.sigma_n, 0.0, math.inf), ("--gamma", a.gamma, 0.0, 10.0)):
        if not (math.isfinite(v) and lo < v <= hi):
            print(f"fe_sand_interface: error: {name} = {v:g} must be in ({lo:g}, {hi:g}]",
                  file=sys.stderr)
            return 2
    from cosserat.material import Material

    try:
        mat = Material.from_toml(a.material)
    except (OSError, ValueError) as exc:
        print(f"fe_sand_interface: error: {a.material}: {exc}", file=sys.stderr)
        return 2
    try:
        r = needed(mat, a.peak, a.res, a.sigma_n, a.gamma)
    except RuntimeError as exc:   # the point driver did not converge inside the search range
        print(f"fe_sand_interface: error: {a.material}: {exc} (try a lower --peak/--res)",
              file=sys.stderr)
        return 2
    f = lambda v: "none in range" if v is None else f"{v:.2f} deg"  # noqa: E731
    print(f"material {a.material}: phip {mat.phip_deg:.2f}, phir {mat.phir_deg:.2f} deg; simple "
          f"shear at {a.sigma_n / 1e3:g} kPa: peak {r['own_peak_deg']:.2f}, at gamma = {a.gamma:g} "
          f"{r['own_end_deg']:.2f} deg")
    print(f"DEM rough wall: peak {a.peak:g}, residual {a.res:g} deg")
    print(f"needed: phip {f(r['phip_needed_deg'])} (peak), phir = phicv {f(r['phir_needed_deg'])} "
          f"(residual); coaxial critical state asin(tan phi_res) = {f(r['coaxial_phicv_deg'])}")
    j = r["joint"]
    if j is None:
        print("both together: none in range")
        return 0
    pk, end = r["joint_shear"]
    print(f"both together, dilatancy kept: phip {j.phip_deg:.2f}, phir {j.phir_deg:.2f}, phicv "
          f"{j.phicv_deg:.2f} deg "
          f"(simple shear: peak {pk:.2f}, at gamma = {a.gamma:g} {end:.2f} deg)")
    if a.write:
        j.to_toml(a.write, comment=(f"interface-calibrated by benchmarks/fe_sand_interface.py from "
                                    f"{a.material}: DEM rough-wall friction peak {a.peak:g}, "
                                    f"residual {a.res:g} deg at {a.sigma_n:g} Pa"))
        print(f"written {a.write}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
