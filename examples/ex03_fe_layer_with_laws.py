"""Example 3 — a Cosserat FE layer whose wall conditions come from the fitted laws.

The story.  A finite-element engineer wants to model a sand layer sheared along a wall of
roughness R_n without grains.  A micropolar (Cosserat) continuum has a rotation omega
besides the displacement, so the wall needs two conditions.  The DEM laws give them:

* kinematic: u_wall = B U (the slip) and omega_wall = A u_wall / d50,
* static:    u_wall = B U and the wall couple mu = -(d50/C) t (t the wall shear traction),
* fixed:     u = v = omega = 0 for R_n >= R_crit = 0.75 (fully rough).

This script takes laws (a laws.json from ``dembc fit`` / example 2, or by default the
laws fitted to the paper's own reported values, ``bridge.laws.fit_paper``), evaluates them
at R_n, shears the layer of the default sand set S0 under sigma_n = 100 kPa in both wall
modes, and prints the wall friction, the dilation and the shear-zone thickness.  It checks
that the wall really did what the law says: the slip ratio u_wall/U in the result equals B.

    python examples/ex03_fe_layer_with_laws.py                      # 20 mm layer to 7 mm, ~30 s
    python examples/ex03_fe_layer_with_laws.py --small              # 5 mm layer to 1 mm, seconds
    python examples/ex03_fe_layer_with_laws.py runs/examples/ex02_quick/laws.json

Each run writes result.json, profiles.csv and fields.xdmf (open in ParaView with the Xdmf3
reader) under runs/examples/ex03/<mode>/.  From the command line:
``dembc layer --laws laws.json --rn 0.3 --bc kinematic -o fe/``.
"""
from __future__ import annotations

import os
import sys


def main(small: bool = False, laws_path: str | None = None, rn: float = 0.3,
         out: str | None = None) -> dict:
    import cosserat as cs
    from bridge import Laws, fit_paper

    laws = Laws.read(laws_path) if laws_path else fit_paper()
    ev = laws.evaluate(rn)                                    # {"Rn", "A", "B", "C", "regime"}
    print(f"laws ({laws_path or 'fitted to the paper values'}) at R_n = {rn:g}: A = {ev['A']:.3f}, "
          f"B = {ev['B']:.3f}, C = {ev['C']:.3f} ({ev['regime']})")
    mat = cs.Material.S0()
    cfg = (cs.LayerConfig(H=5e-3, U_max=1e-3, save_every=None) if small
           else cs.LayerConfig(H=0.02, U_max=7e-3))
    out = out or "runs/examples/ex03"
    res = {}
    for mode in ("kinematic", "static"):
        wall = cs.resolve_wall(mode, rn, A=ev["A"], B=ev["B"], C=ev["C"], regime=ev["regime"],
                               d50=mat.d50, Rn_crit=laws.Rn_crit)
        _, r = cs.run_layer(mat, wall, cfg, outdir=os.path.join(out, mode))
        res[mode] = r
        print(f"  {wall.mode:9s}: phi_w peak {r['phi_w_peak_deg']:.1f} deg, at U = "
              f"{cfg.U_max * 1e3:g} mm {r['phi_w_res_deg']:.1f} deg, eps_v {100 * r['eps_v_res']:.2f} %, "
              f"t_s = {r['t_s_d50']:.1f} d50; wall slip u_w/U = {r['implied']['B']:.4f}, "
              f"omega_w d50/u_w = {r['implied']['A']:.4f}, t d50/mu = {r['implied']['C']:.3g}")
    return {"B_law": ev["B"], "A_law": ev["A"], "C_law": ev["C"],
            "B_fe": res["kinematic"]["implied"]["B"], "A_fe": res["kinematic"]["implied"]["A"],
            "C_fe_static": res["static"]["implied"]["C"], "results": res}


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--small"]
    main(small="--small" in sys.argv[1:], laws_path=args[0] if args else None)
