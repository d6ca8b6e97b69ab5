"""Bit-identity check of the engine between two versions of the code (issue 19 item 4).

A kernel change that keeps each contact's arithmetic and the order of every sum must give
the same bits.  Dump the state after a fixed run with each version, then compare:

    PYTHONPATH=/path/to/old/src python benchmarks/bitcheck.py dump old.npz
    PYTHONPATH=src python benchmarks/bitcheck.py dump new.npz
    python benchmarks/bitcheck.py compare old.npz new.npz      # exit 0: identical

The cases: the tiny shear box (spheres with contact moments, and clumps) at R_n = 1 and
0.25 on 1 and 2 threads, 3 000 shear steps each (saw-tooth walls, servo, rolling moments,
clump integration), and the 10k reference packing of shared/anchors/speed (constant
stiffness, periodic), 300 steps.  Every numeric array of the system's state is kept.
About 2-3 minutes per dump on 2 cores with a warm Numba cache.
"""
from __future__ import annotations

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
PACKING = os.path.join(HERE, "..", "..", "shared", "anchors", "speed", "packing_10000.txt")


def _arrays(s, key, out):
    import numpy as np

    from dem.io import state_dict

    for name, a in state_dict(s).items():
        if isinstance(a, np.ndarray) and a.dtype.kind in "fiub":
            out[f"{key}/{name}"] = a


def dump(path: str, packing: str) -> None:
    import numpy as np

    from dem.scenarios.shear_box import make_config
    from dem.scenarios.shear_prep import prepare
    from dem.scenarios.shear_run import ShearRun

    out = {}
    for model in ("spheres", "clumps"):
        for rn in (1.0, 0.25):
            for threads in (1, 2):
                cfg = make_config("tiny", rn, model, {"threads": threads, "seed": 3})
                sp = prepare(cfg, log=lambda *a: None)
                run = ShearRun(sp)
                run.start()
                sp.system.run(3000)
                _arrays(sp.system, f"{model}_rn{rn}_t{threads}", out)
                print(f"{model} R_n = {rn}, {threads} thread(s): done", flush=True)
    if os.path.exists(packing):
        sys.path.insert(0, HERE)
        from dem_throughput import read_packing, reference_system

        s = reference_system(*read_packing(packing))
        s.run(300)
        _arrays(s, "packing10k", out)
        print("10k reference packing: done", flush=True)
    else:
        print(f"{packing}: not found, the reference packing case is left out", flush=True)
    np.savez(path, **out)
    print(f"{len(out)} arrays -> {path}")


def compare(a_path: str, b_path: str) -> int:
    import numpy as np

    a, b = np.load(a_path), np.load(b_path)
    if set(a.files) != set(b.files):
        print("different arrays:", sorted(set(a.files) ^ set(b.files))[:10])
        return 1
    bad = [k for k in a.files if a[k].shape != b[k].shape or a[k].tobytes() != b[k].tobytes()]
    cases = sorted({k.split("/")[0] for k in a.files})
    if bad:
        print(f"{len(bad)} of {len(a.files)} arrays differ, e.g. {bad[:8]}")
        return 1
    print(f"IDENTICAL: {len(a.files)} arrays over {len(cases)} cases ({', '.join(cases)})")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump")
    d.add_argument("out")
    d.add_argument("--packing", default=PACKING)
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    a = ap.parse_args(argv)
    if a.cmd == "dump":
        dump(a.out, a.packing)
        return 0
    for p in (a.a, a.b):
        if not os.path.exists(p):
            print(f"{p}: no such file", file=sys.stderr)
            return 2
    return compare(a.a, a.b)


if __name__ == "__main__":
    sys.exit(main())
