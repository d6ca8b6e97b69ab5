"""t_s of each residual sample of finished shear runs (issue 17): does the shear zone still
grow across the residual window?

    python benchmarks/zone_samples.py RUN_FOLDER [RUN_FOLDER ...]

stats.json's t_s is that of the window's mean rotation profile (docs/measurements.md).  The
paper reads t_s at u_x = 7 mm, the quick box's window is 4-5 mm; if the zone were still
widening, the 2 mm between would matter.  For every saved residual state (residual_KK.npz,
the run's own `save_residual_states`) this prints u_x, t_s of that state's profile (the same
cells and the same 5 % rule), the height of the rotation peak (d50) and the peak rotation
(rad).  Needs the run folder's config.json, specimen.json and specimen.npz.
"""
from __future__ import annotations

import os
import sys


def sample_zones(folder: str) -> list[tuple[float, float, float, float]]:
    """(u_x [m], t_s [d50], z_peak [d50], omega_max [rad]) of each residual state."""
    import numpy as np

    from dem import measure, wall_measures
    from dem.io import read_state
    from dem.scenarios.shear_config import ShearBoxConfig
    from dem.scenarios.shear_prep import Specimen
    from dem.scenarios.shear_remeasure import residual_state_files
    from dem.scenarios.shear_run import ShearRun
    from dem.system import System
    from dembc_common.files import read_json

    cfg = ShearBoxConfig.from_dict(read_json(os.path.join(folder, "config.json"))["config"])
    meta = read_json(os.path.join(folder, "specimen.json"))
    walls = {k: int(v) for k, v in meta["walls"].items()}
    disp0 = read_state(os.path.join(folder, "specimen.npz"))["WS.disp"]
    info = dict(meta["info"])
    info["x_wall0"] = {k: float(disp0[w, 0]) for k, w in walls.items()}   # as ShearRun.start
    rows = []
    for path in residual_state_files(folder):
        s = System.load(path, threads=1)
        run = ShearRun(Specimen(s, cfg, walls, float(meta["grain_volume"]), info))
        cells = run.cells()
        om = np.asarray(measure.cell_mean(cells, s.B.x, s.B.theta[:, 1]).mean, float)
        zone = wall_measures.shear_zone(np.asarray(cells.z, float), om, cfg.h_g, cfg.d50)
        rows.append((run.u_x(), zone.t_s / cfg.d50, zone.z_peak / cfg.d50, float(np.nanmax(om))))
    return rows


def main(argv=None) -> int:
    folders = sys.argv[1:] if argv is None else argv
    if not folders:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    for f in folders:
        for name in ("config.json", "specimen.json", "specimen.npz"):
            if not os.path.exists(os.path.join(f, name)):
                print(f"{f}: no {name}; a finished shear run folder is needed", file=sys.stderr)
                return 2
    for f in folders:
        rows = sample_zones(f)
        if not rows:
            print(f"{os.path.basename(f)}: no residual states saved")
            continue
        print(os.path.basename(os.path.normpath(f)) + ": " + " | ".join(
            f"u_x {u * 1e3:.2f} mm t_s {t:.2f} peak {zp:.1f} w_max {w:.3f}" for u, t, zp, w in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
