"""Consolidate one quick clumps triax specimen with dembc and export it for YADE.

    python benchmarks/yade_triax/export_specimen.py [OUT [SEED]]

Writes OUT/specimen.npz (member spheres, clump masses, dt) and OUT/specimen.json (wall
faces, e0, material, strain rate) for ytriax.py, atomically.
"""
import os
import sys

import numpy as np

from dem.scenarios import triaxial as tx
from dembc_common.files import atomic_output, atomic_write_json

#: confining pressure [Pa] of the comparison: the paper's sensitivity runs (Fig. 4, clumps)
SIGMA_C = 200e3

OUT = sys.argv[1] if len(sys.argv) > 1 else "runs/yade_triax"
SEED = int(sys.argv[2]) if len(sys.argv) > 2 else 3
os.makedirs(OUT, exist_ok=True)
cfg = tx.make_config("quick", model="clumps", sigma_c=SIGMA_C, overrides={"seed": SEED})
t = tx.Triaxial(cfg)
t.consolidate()
s = t.s
M, B = s.M, s.B
with atomic_output(os.path.join(OUT, "specimen.npz")) as tmp:
    np.savez(tmp, x=M.x, rad=M.rad, body=M.body, bx=B.x, bm=B.m, dt=s.dt)
W, D, H = t.dims()
atomic_write_json(os.path.join(OUT, "specimen.json"),
                  {"walls": {n: t.pos(n) for n in tx.WALLS}, "dims": [W, D, H], "e0": t.e0,
                   "strain_rate": cfg.strain_rate, "dt": s.dt, "E_c": cfg.E_c, "nu_c": cfg.nu_c,
                   "mu": cfg.grain_friction, "density": cfg.density, "damping": cfg.damping,
                   "sigma_c": cfg.sigma_c, "grain_volume": t.grain_volume, "n": t.n}, indent=1)
print("e0", t.e0, "dims", W, D, H, "dt", s.dt, "mu", cfg.grain_friction)
