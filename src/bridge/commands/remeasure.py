"""Re-measure finished shear runs from their saved residual states (no DEM steps).

    dembc remeasure runs/rn0.5 runs/rn1          # rewrite profiles.csv and stats.json
    dembc remeasure runs/sweep/*                 # every run folder of a sweep

Each folder's ``residual_KK.npz`` states (written while shearing; ``save_residual_states``)
are measured with this version's definitions (docs/measurements.md): a run made before a
measure changed gets the new A, B, t_s, C readings and profiles without rerunning it.
"""
from __future__ import annotations

HELP = "re-measure finished shear runs from their saved residual states"


def add_arguments(p):
    p.add_argument("folders", nargs="+", help="finished shear run folders")


def run(args) -> int:
    import os

    from dem.scenarios.shear_remeasure import residual_state_files

    bad = [f for f in args.folders if not os.path.exists(os.path.join(f, "stats.json"))
           or not residual_state_files(f)]
    if bad:
        raise ValueError(f"{bad[0]}: not a finished shear run with residual_KK.npz states "
                         f"({len(bad)} of {len(args.folders)} folders); nothing was rewritten")
    from dem.scenarios.shear_remeasure import remeasure

    from .shear import summary_line

    for f in args.folders:
        print(summary_line(remeasure(f, log=lambda *a: None), f))
    return 0
