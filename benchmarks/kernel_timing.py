"""Time the pair kernel and the sphere integration alone on the reference packing (issue 19).

    python benchmarks/kernel_timing.py                        # dembc's kernels, 10k packing
    python benchmarks/kernel_timing.py --pairs-module /tmp/pairs_try.py --pairs-module ...
    python benchmarks/kernel_timing.py --clumps               # 40 000 clump members: integrate_bodies

Each kernel is called ``--calls`` times per repetition on the settled 10k packing of
shared/anchors/speed (1 thread), with the contact histories (pair kernel) or the loads
(integration) restored before each call so that every call does the same work; the best
and the median of ``--reps`` repetitions are printed in ms per call (wall clock of the
calls only).  Variants given as ``--pairs-module FILE`` (a copy of src/dem/kernels/pairs.py
with absolute imports, ``from dem.kernels import JIT, JIT_PAR``, changed as one wants to
try) are timed in turn with the same inputs, alternating with dembc's kernel, and checked
bit for bit against it first: a variant whose forces or histories differ is reported as
such.  This is how the batch stride, the packed body record and the masked batch of
docs/engine.md ("Sixth session") were measured.
"""
from __future__ import annotations

import argparse
import importlib
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
PACKING = os.path.join(HERE, "..", "..", "shared", "anchors", "speed", "packing_10000.txt")


def _system(packing, clumps=False):
    sys.path.insert(0, HERE)
    from dem_throughput import read_packing, reference_system

    s = reference_system(*read_packing(packing), clumps=clumps)
    s.run(300 if clumps else 100)
    return s


def _load(path):
    """Import FILE as a module of its own name (Numba's cache imports it by that name)."""
    folder, name = os.path.split(os.path.abspath(path))
    sys.path.insert(0, folder)
    return importlib.import_module(os.path.splitext(name)[0])


def _pair_call(s, mod, hist):
    """A timed call of ``mod.pair_forces`` from the histories ``hist`` (state, fs, n)."""
    import numpy as np

    P, M, C, S, BUF = s.P, s.M, s.C, s.S, s.BUF
    scratch = np.zeros((BUF.scratch.shape[0], mod.SCRATCH))

    def call():
        P.state[:], P.fs[:], P.n[:] = hist
        BUF.f[:] = 0.0
        BUF.t[:] = 0.0
        t0 = time.perf_counter()
        mod.pair_forces(P.chunk_rows, P.row_start, P.pj, P.state, P.fs, P.n, P.mr,
                        M.x, M.v, M.w, M.rad, M.mat, C.E, C.nu, C.tanphi, C.roll_on,
                        C.roll_beta, C.roll_eta, S.period, S.dt, C.stiff_mode, C.kn, C.ks,
                        C.reproject, BUF.f, BUF.t, scratch, BUF.slots)
        return time.perf_counter() - t0

    def result():
        return [a.copy() for a in (P.state, P.fs, P.n, BUF.f, BUF.t)]
    return call, result


def _integrate_call(s):
    from dem.kernels.integrate import integrate_spheres, inverse_inertia

    B, M, S, BUF = s.B, s.M, s.S, s.BUF
    inverse_inertia(B.m, B.I, S.mass_scale, BUF.inv_m, BUF.inv_I)
    F, T = B.F.copy(), B.T.copy()
    state = [a.copy() for a in (B.x, B.v, B.w, B.u, B.theta)]

    def call():
        for a, a0 in zip((B.x, B.v, B.w, B.u, B.theta), state):
            a[:] = a0
        BUF.f[0], BUF.t[0] = F, T
        t0 = time.perf_counter()
        integrate_spheres(B.x, B.v, B.q, B.w, B.m, BUF.inv_m, BUF.inv_I, B.flag, B.theta, B.u,
                          B.F, B.T, M.x0, BUF.f, BUF.t, BUF.c_lo, BUF.c_hi, S.gravity, S.dt,
                          S.damping, S.period,
                          BUF.disp2, BUF.bad, S.vmax, S.sphere_q, True)
        return time.perf_counter() - t0
    return call


def _integrate_bodies_call(s):
    """A timed call of integrate_bodies (clumps) from a restored state and fixed loads."""
    import numpy as np

    from dem.kernels.integrate import integrate_bodies, inverse_inertia

    B, M, S, BUF = s.B, s.M, s.S, s.BUF
    inverse_inertia(B.m, B.I, S.mass_scale, BUF.inv_m, BUF.inv_I)
    F, T = BUF.f[0].copy(), BUF.t[0].copy()
    rng = np.random.default_rng(1)
    F += rng.normal(scale=1e-3, size=F.shape)        # the settled packing's loads are ~0
    T += rng.normal(scale=1e-7, size=T.shape)
    names = [(B, n) for n in ("x", "v", "q", "w", "L", "u", "theta")] + \
            [(M, n) for n in ("x", "v", "w", "lever")]
    state = [getattr(o, n).copy() for o, n in names]

    def call():
        for (o, n), a0 in zip(names, state):
            getattr(o, n)[:] = a0
        BUF.f[0], BUF.t[0] = F, T
        t0 = time.perf_counter()
        integrate_bodies(B.x, B.v, B.q, B.w, B.L, B.m, B.I, BUF.inv_m, BUF.inv_I, B.flag,
                         B.first, B.theta, B.u, B.F, B.T, M.x, M.lever, M.pb, M.x0, M.v, M.w,
                         BUF.f, BUF.t, BUF.c_lo, BUF.c_hi, S.gravity, S.dt, S.damping,
                         S.mass_scale, S.period, BUF.disp2, BUF.bad, S.vmax, S.sphere_q,
                         BUF.scratch, BUF.slots, True)
        return time.perf_counter() - t0
    return call


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--packing", default=PACKING)
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--pairs-module", action="append", default=[], metavar="FILE")
    ap.add_argument("--clumps", action="store_true",
                    help="the packing as 4-sphere clumps: time integrate_bodies, not integrate_spheres")
    a = ap.parse_args(argv)
    for p in [a.packing] + a.pairs_module:
        if not os.path.exists(p):
            print(f"{p}: no such file", file=sys.stderr)
            return 2
    if a.calls < 1 or a.reps < 1:
        print("--calls and --reps must be >= 1", file=sys.stderr)
        return 2
    from dem.kernels import pairs

    s = _system(a.packing, a.clumps)
    hist = (s.P.state.copy(), s.P.fs.copy(), s.P.n.copy())
    kernels = {"pair_forces (dembc)": _pair_call(s, pairs, hist)}
    call0, res0 = kernels["pair_forces (dembc)"]
    call0()
    ref = res0()
    for path in a.pairs_module:
        call, res = _pair_call(s, _load(path), hist)
        call()
        same = all(x.tobytes() == y.tobytes() for x, y in zip(ref, res()))
        kernels[f"pair_forces ({os.path.basename(path)}; "
                f"{'same bits' if same else 'DIFFERENT results'})"] = (call, res)
    if a.clumps:
        kernels["integrate_bodies (dembc)"] = (_integrate_bodies_call(s), None)
    else:
        kernels["integrate_spheres (dembc)"] = (_integrate_call(s), None)
    times = {k: [] for k in kernels}
    for _ in range(a.reps):
        for k, (call, _res) in kernels.items():
            call()
            times[k].append(sum(call() for _ in range(a.calls)) / a.calls * 1e3)
    print(f"{s.n_members} {'member ' if a.clumps else ''}spheres, {len(s.P.pj)} listed pairs, "
          f"{int(s.P.state.sum())} contacts; ms per call, best / median of {a.reps} x {a.calls}:")
    for k, t in times.items():
        print(f"  {k:60s} {min(t):.4f} / {statistics.median(t):.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
