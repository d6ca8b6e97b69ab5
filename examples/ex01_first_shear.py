"""Example 1 — a first interface shear test: sand sliding on a nearly smooth wall.

The story.  Dense sand is pressed with sigma_n = 100 kPa onto a saw-tooth steel wall and
sheared along it (Grabowski, Nitka & Tejchman 2021, section 4.1).  How rough the wall is,
is measured by R_n = h_g/d50, the tooth height over the mean grain size.  On an almost
smooth wall (R_n = 0.01, teeth of 5 micrometres) the grains cannot interlock with the
wall: the sand slides over it as a block, and the wall friction angle phi_w = atan(T/N)
should settle at the friction angle of the grain-wall contacts (18 deg here, the paper's
Table 2 gives phi_w,res = 18 deg for R_n = 0.01 as well).  This script runs that test,
prints the peak and residual wall friction and checks the residual against the contact
friction.

    python examples/ex01_first_shear.py            # quick preset: ~2000 spheres, ~5 min
    python examples/ex01_first_shear.py --small    # tiny preset: ~350 spheres, seconds

The run folder (runs/examples/ex01_<preset>/) holds history.csv (phi_w, eps_v, ... against
u_x), profiles.csv, stats.json and particles.pvd: open the .pvd in ParaView (Glyph ->
Sphere, scale by radius) to watch the grains.  The same test from the command line:
``dembc shear --rn 0.01 --preset quick -o runs/rn0.01``.
"""
from __future__ import annotations

import sys


def main(small: bool = False, out: str | None = None, rn: float = 0.01) -> dict:
    from dem.scenarios.shear_box import make_config, run_shear

    preset = "tiny" if small else "quick"
    cfg = make_config(preset, rn, "spheres", {"threads": 1} if small else {})
    out = out or f"runs/examples/ex01_{preset}"
    stats = run_shear(cfg, out, resume=True, progress=not small,
                      log=(lambda *a: None) if small else print)
    r = stats["results"]
    mu_wall = cfg.wall_friction_deg
    print(f"R_n = {rn:g} ({cfg.model}, {preset} preset, e0 = {stats['config']['e0']:.3f}): "
          f"phi_w peak {r['phi_peak_deg']:.1f} deg at u_x = {r['u_peak'] * 1e3:.2f} mm, "
          f"residual {r['phi_res_deg']:.1f} deg; grain-wall contact friction {mu_wall:g} deg; "
          f"slip ratio B = u/u_x = {r['B']:.2f}")
    return {"phi_peak_deg": r["phi_peak_deg"], "phi_res_deg": r["phi_res_deg"],
            "wall_friction_deg": mu_wall, "B": r["B"], "folder": out}


if __name__ == "__main__":
    main(small="--small" in sys.argv[1:])
