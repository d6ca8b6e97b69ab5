"""Example 4 — bring your own wall: a corrugated plate from an STL file.

The story.  Real structures are not saw-tooth walls: a pile shaft, a geotextile or a
corrugated sheet has its own surface.  ``dem.walls.mesh_from_file`` reads any triangle
surface meshio can read (STL, OBJ, VTU, ...; quads are split) and turns it into a wall.
Here we make such a file ourselves: a sinusoidally corrugated plate, written in
millimetres as an STL with meshio, read back with ``scale=1e-3``, placed at the bottom of
a box that is periodic in x and y, and let sand grains (spheres with contact moments,
so they stop rolling) fall onto it under gravity.  When they have come to rest, the plate
must carry their whole weight: the vertical wall force equals m g.  The script prints
both and their ratio.

    python examples/ex04_own_wall_mesh.py            # 300 grains (~10 s)
    python examples/ex04_own_wall_mesh.py --small    # 40 grains (seconds)

The plate and the grains go to runs/examples/ex04/ (wall.stl, grains.vtu, wall.vtu: open
both in ParaView, Glyph -> Sphere scaled by radius for the grains).  To shear sand along
your own wall, replace ``dem.walls.saw_tooth`` in a copy of the shear-box scenario
(``dem.scenarios.shear_box.build_specimen``) by ``mesh_from_file``.
"""
from __future__ import annotations

import math
import os
import sys

import numpy as np

G = 9.81


def write_corrugated_stl(path, length_mm=3.0, width_mm=3.0, amplitude_mm=0.2, waves=2, n=24):
    """A plate z = a sin(2 pi waves x / L) over [0, L] x [0, W] (mm), as an STL via meshio."""
    import meshio

    x = np.linspace(0.0, length_mm, n + 1)
    y = np.array([0.0, width_mm / 2, width_mm])
    X, Y = np.meshgrid(x, y, indexing="ij")
    Z = amplitude_mm * np.sin(2 * math.pi * waves * X / length_mm)
    pts = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    idx = np.arange(len(pts)).reshape(X.shape)
    tris = []
    for i in range(n):
        for j in range(len(y) - 1):
            a, b, c, d = idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]
            tris += [(a, b, c), (a, c, d)]
    meshio.write(path, meshio.Mesh(pts, [("triangle", np.array(tris))]), binary=True)
    return path


def main(small: bool = False, out: str = "runs/examples/ex04", seed: int = 3) -> dict:
    from dem import (Material, System, mesh_from_file, random_spheres, write_mesh_vtu,
                     write_particles_vtu)

    os.makedirs(out, exist_ok=True)
    L = 3e-3                                                    # periodic cell, m
    stl = write_corrugated_stl(os.path.join(out, "wall.stl"), L * 1e3, L * 1e3)
    wall_mesh = mesh_from_file(stl, scale=1e-3)                 # the file is in mm
    n = 40 if small else 300
    rng = np.random.default_rng(seed)
    radii = rng.uniform(0.2e-3, 0.3e-3, n)
    z_hi = 0.5e-3 + n * (0.5e-3) ** 3 / (0.3 * L * L) * 2.0      # a loose cloud above the plate
    x = random_spheres(radii, (0, 0, 0.5e-3), (L, L, z_hi), period=(L, L, 0), seed=seed)
    s = System(period=(L, L, 0), gravity=(0, 0, -G), damping=0.4, threads=1)
    sand = s.add_material(Material("sand", E_c=10e6, friction_deg=20.0, rolling=True))
    s.add_spheres(x, radii, sand)
    w = s.add_wall("plate", wall_mesh, sand)
    s.finalize()                                                # the runtime arrays (s.B, s.M)
    weight = float(s.B.m.sum() * G)
    s.run(400_000, callback=lambda s: np.abs(s.B.v).max() < 1e-6, every=2000)
    load = float(-s.wall_force(w)[2])                           # grains push the plate down
    write_particles_vtu(os.path.join(out, "grains.vtu"), s.M.x, s.M.rad)
    write_mesh_vtu(os.path.join(out, "wall.vtu"), wall_mesh.vertices, wall_mesh.faces)
    print(f"{n} grains settled on the corrugated plate from {stl} in {s.step} steps "
          f"({s.time * 1e3:.1f} ms): wall load {load * 1e6:.3f} uN, weight {weight * 1e6:.3f} uN, "
          f"ratio {load / weight:.5f}; max speed {np.abs(s.B.v).max():.1e} m/s")
    return {"load": load, "weight": weight, "ratio": load / weight, "steps": s.step}


if __name__ == "__main__":
    main(small="--small" in sys.argv[1:])
