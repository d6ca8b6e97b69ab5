"""DEM throughput on the reference case of shared/anchors/speed (sphere-steps per second).

Dense periodic packing (x y z r in m, header line "# L <length>"), linear contacts with
constant K_n = 1.5e5 N/m, K_s = 0.3 K_n, Coulomb limit tan 26 deg, dt = 3e-7 s,
no gravity; 100 untimed settle steps, then M timed steps.  Like YADE's script it applies
Cundall damping 0.08 by default; LAMMPS/LIGGGHTS run undamped, so ``--damping 0`` is their
case exactly (the damping is 0.10 ms of a 2.3 ms step at 10k, docs/engine.md).

    python benchmarks/dem_throughput.py --packing packing_10000.txt --steps 4000 --threads 1
    python benchmarks/dem_throughput.py --packing packing_10000.txt --steps 2000 --clumps
    python benchmarks/dem_throughput.py --packing packing_10000.txt --steps 2000 --profile

``--clumps`` replaces every sphere by the paper's 4-sphere clump of the same volume
(equivalent diameter), relaxes the overlaps this creates, and reports member-sphere-steps.
The last line is ``sphere_steps_per_s=<number>`` (timed steps only; compilation and
set-up excluded and printed separately).
"""
from __future__ import annotations

import argparse
import os
import sys
import time


def read_packing(path):
    import numpy as np

    L = None
    with open(path) as f:
        for line in f:
            if not line.startswith("#"):
                break
            tok = line[1:].split()
            if len(tok) == 2 and tok[0] == "L":
                L = float(tok[1])
    if L is None:
        raise SystemExit(f"{path}: no '# L <length>' header line")
    p = np.loadtxt(path)
    return L, p[:, :3], p[:, 3]


def reference_system(L, x, r, threads=1, damping=0.08, dt=3.0e-7, clumps=False):
    """The anchors' reference case as a finalized dembc System: the packing (from
    :func:`read_packing`) in its periodic cube, K_n = 1.5e5 N/m, K_s = 0.3 K_n, friction
    26 deg, no gravity.  ``clumps``: every sphere replaced by the paper's 4-sphere clump of
    the same volume (then dt follows the P-wave estimate: the inscribed members start
    smaller than the spheres; the cost per step does not depend on dt)."""
    import numpy as np

    from dem.materials import ContactModel, Material
    from dem.system import System

    kn = 1.5e5
    s = System(period=(L, L, L), gravity=(0, 0, 0), damping=damping, dt=None if clumps else dt,
               contact=ContactModel("constant", kn=kn, ks=0.3 * kn), threads=threads)
    g = s.add_material(Material(friction_deg=26.0))
    x = np.mod(x, L)
    if clumps:
        from dem.packing import add_clumps_like
        add_clumps_like(s, x, 2 * r, g, seed=1)
    else:
        s.add_spheres(x, r, g)
    s.finalize()
    return s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--packing", required=True)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--settle", type=int, default=100)
    ap.add_argument("--clumps", action="store_true", help="replace spheres by 4-sphere clumps")
    ap.add_argument("--dt", type=float, default=3.0e-7)
    ap.add_argument("--damping", type=float, default=0.08,
                    help="Cundall damping (YADE's case: 0.08; LAMMPS' and LIGGGHTS': 0)")
    ap.add_argument("--profile", action="store_true",
                    help="then run the timed steps again with the phase timers and print where the time goes")
    ap.add_argument("--cold", action="store_true",
                    help="compile into an empty Numba cache, so that compile_s is the full compilation")
    a = ap.parse_args(argv)
    if not 0.0 <= a.damping < 1.0:
        print(f"--damping {a.damping}: must be in [0, 1)", file=sys.stderr)
        return 2
    if a.cold:
        import tempfile

        os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="dembc-cold-")
    import numpy as np

    L, x, r = read_packing(a.packing)
    t0 = time.perf_counter()
    s = reference_system(L, x, r, threads=a.threads, damping=a.damping, dt=a.dt, clumps=a.clumps)
    t_setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    s.run(1)  # compiles the step loop (or loads it from the cache)
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    s.run(a.settle - 1)
    t_settle = time.perf_counter() - t0
    n = s.n_members
    z0 = 2.0 * np.count_nonzero(s.P.state) / s.n_bodies
    rb0 = s.n_rebuilds
    t0 = time.perf_counter()
    s.run(a.steps)
    t_loop = time.perf_counter() - t0
    z1 = 2.0 * np.count_nonzero(s.P.state) / s.n_bodies
    print(f"packing {a.packing}: {s.n_bodies} bodies, {n} member spheres, L = {L:.6g} m, "
          f"threads {a.threads}, dt {s.dt:.3g} s, damping {a.damping:g}")
    print(f"setup {t_setup:.2f} s (includes compiling the list builders when cold); "
          f"settle {a.settle} steps {t_settle:.2f} s")
    print(f"compile_s={t_compile:.2f} ({'cold cache' if a.cold else 'cached unless sources changed'})")
    print(f"contacts per body {z0:.3f} -> {z1:.3f}; list entries per member "
          f"{len(s.P.pj) / n:.2f}; rebuilds in timed phase {s.n_rebuilds - rb0}")
    print(f"timed {a.steps} steps in {t_loop:.3f} s = {t_loop / a.steps * 1e3:.3f} ms/step")
    if a.profile:
        from dem.profile import StepProfile

        prof = StepProfile()
        s.run(a.steps, profile=prof)
        b = prof.breakdown()
        print(f"profiled rerun of {a.steps} steps: {b['run_s']:.3f} s "
              f"(timer overhead {b['run_s'] / t_loop - 1:+.1%} of the timed run), "
              f"{b['rebuilds']} rebuilds")
        for k, v in b["seconds"].items():
            print(f"  {k:15s} {v * 1e3 / a.steps:8.4f} ms/step  {100 * b['share'][k]:5.1f} %")
    print(f"sphere_steps_per_s={n * a.steps / t_loop:.4g}")


if __name__ == "__main__":
    sys.exit(main())
