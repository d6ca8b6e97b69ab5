"""A small DEM demo: a tiny interface shear test of spheres with contact moments at
R_n = 1 (a few hundred grains, fast loading), with the run folder of a real test.

    dembc demo -o runs/demo
"""
from __future__ import annotations

HELP = "run the small built-in demo (tiny shear test) and print what it measured"


def add_arguments(p):
    p.add_argument("-o", "--output", default="runs/demo", help="run folder (default runs/demo)")
    p.add_argument("--rn", type=float, default=1.0)
    p.add_argument("--model", choices=("clumps", "spheres"), default="spheres")


def run(args) -> int:
    import os

    from dem.scenarios.shear_box import make_config, run_shear

    from .shear import summary_line

    cfg = make_config("tiny", args.rn, args.model)
    print("dembc demo: tiny interface shear test (first run compiles the Numba kernels, ~1-2 min)")
    stats = run_shear(cfg, args.output, resume=True, progress=True)
    print(summary_line(stats, args.output))
    print(f"open {os.path.join(args.output, 'particles.pvd')} in ParaView; curves in "
          f"{os.path.join(args.output, 'history.csv')}")
    return 0
