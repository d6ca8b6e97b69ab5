"""Example 5 — bring your own grain shape: a clump template in TOML.

The story.  The paper's sand grains are rigid clumps of 4 overlapping spheres; your sand
may be rounder, flatter or more elongated.  A clump template is a small TOML file of
member spheres (``[[sphere]] x y z r``, any length unit: grains are scaled to their
volume-equivalent diameter).  This script writes one, an elongated "peanut" of three
overlapping equal spheres in a row, measures it with ``dem.clumps.shape_metrics`` (the
paper's descriptors: circumscribing diameter d_circ, CI1 = V(d_circ sphere)/V, CI2 =
V_hull/V, aspect and Feret ratios) and checks CI1 against its closed form: the union of
three spheres of radius r, centres a apart (r <= a < 2r), has the volume
3 (4/3) pi r^3 - 2 V_lens(a) with V_lens(a) = pi (4r + a)(2r - a)^2 / 12, and
d_circ = 2a + 2r.  Then it shears sand made of these grains against a saw-tooth wall
(the shear-box parameter ``template`` takes the file).

    python examples/ex05_own_clump_template.py            # metrics + quick shear test (~20 min)
    python examples/ex05_own_clump_template.py --small    # metrics + tiny shear test (~20 s)

Command line: ``dembc shear --rn 0.5 --model clumps --set template=\\"peanut.toml\\" -o runs/p``.
"""
from __future__ import annotations

import math
import os
import sys

TEMPLATE = """# an elongated grain: three equal spheres in a row, centres 0.5 apart (radius 0.5)
name = "peanut"
units = "arbitrary (grains are scaled to their volume-equivalent diameter)"

[[sphere]]
x = -0.5
y = 0.0
z = 0.0
r = 0.5

[[sphere]]
x = 0.0
y = 0.0
z = 0.0
r = 0.5

[[sphere]]
x = 0.5
y = 0.0
z = 0.0
r = 0.5
"""


def ci1_closed_form(r: float = 0.5, a: float = 0.5) -> float:
    """CI1 of three collinear equal spheres (r <= a < 2r: only neighbours overlap)."""
    lens = math.pi * (4 * r + a) * (2 * r - a) ** 2 / 12.0
    volume = 3 * 4.0 / 3.0 * math.pi * r ** 3 - 2 * lens
    d_circ = 2 * a + 2 * r
    return math.pi * d_circ ** 3 / 6.0 / volume


def main(small: bool = False, out: str = "runs/examples/ex05", rn: float = 0.5) -> dict:
    from dem import ClumpTemplate, shape_metrics
    from dem.scenarios.shear_box import make_config, run_shear

    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, "peanut.toml")
    with open(path, "w") as fh:
        fh.write(TEMPLATE)
    tpl = ClumpTemplate.from_toml(path)
    m = shape_metrics(tpl, n_points=2**18 if small else 2**20)
    exact = ci1_closed_form()
    print(f"{tpl.name}: {tpl.n} spheres, d_circ = {m.d_circ:.4f}, d_eq = {m.d_eq:.4f}, "
          f"CI1 = {m.ci1:.4f} +- {m.ci1_err:.1e} (closed form {exact:.4f}), CI2 = {m.ci2:.3f}, "
          f"aspect ratio {m.aspect_ratio:.2f}, Feret ratio {m.feret_ratio:.2f}")
    preset = "tiny" if small else "quick"
    ov = {"template": os.path.abspath(path)}
    if small:   # the tiny preset's short growth compaction leaves elongated grains loose
        ov.update(threads=1, prep_growth=12, prep_steps=1000, prep_max_blocks=20)
    cfg = make_config(preset, rn, "clumps", ov)
    folder = os.path.join(out, f"shear_{preset}_rn{rn:g}")
    stats = run_shear(cfg, folder, resume=True, progress=not small,
                      log=(lambda *a: None) if small else print)
    r = stats["results"]
    print(f"shear test with {stats['run']['grains']} peanut grains ({stats['run']['spheres']} "
          f"spheres), R_n = {rn:g}: phi_w peak {r['phi_peak_deg']:.1f} deg, residual "
          f"{r['phi_res_deg']:.1f} deg, e0 = {stats['config']['e0']:.3f} -> {folder}")
    return {"ci1": m.ci1, "ci1_err": m.ci1_err, "ci1_exact": exact, "d_circ": m.d_circ,
            "grains": stats["run"]["grains"], "spheres": stats["run"]["spheres"],
            "phi_peak_deg": r["phi_peak_deg"]}


if __name__ == "__main__":
    main(small="--small" in sys.argv[1:])
