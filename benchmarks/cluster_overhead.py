"""The cost of dask: a 4-case tiny sweep on ``--scheduler local:2`` against the local pool.

    python benchmarks/cluster_overhead.py [--rounds 2] [-o runs/cluster_overhead]

Each round runs, one after the other, the same sweep twice into fresh folders (the order
alternates between rounds so that neither side always runs on a warmer machine)::

    dembc sweep --rn 1,0.5,0.25,0.01 --preset tiny --threads-per-case 1 --jobs 2 -o DIR
    dembc sweep --rn 1,0.5,0.25,0.01 --preset tiny --threads-per-case 1 --scheduler local:2 -o DIR

and times the whole command (process start, cluster start and close included).  It prints
the wall times, the ratio local:2 / pool of each round (the acceptance of issue 20: at most
1.15) and checks that both sides wrote the same history.csv and stats.json results.  It
also prints the CPU time (user + system) of each command with all its processes: what dask
adds in work, which a busy machine does not blur as much as the wall time.  The load
average before and after is printed too: on a shared machine the wall times are only as
good as the machine was idle.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

RNS = "1,0.5,0.25,0.01"
#: the acceptance bound of issue 20 on local:2 / pool wall time
MAX_RATIO = 1.15
DEMBC = [sys.executable, "-m", "bridge.cli"]


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def sweep(out: Path, extra: list[str]) -> tuple[float, float]:
    """(wall s, CPU s of the command and every process it started) of one sweep."""
    shutil.rmtree(out, ignore_errors=True)
    cmd = [*DEMBC, "sweep", "--rn", RNS, "--preset", "tiny", "--threads-per-case", "1",
           "--quiet", "-o", str(out), *extra]
    c0, t0 = _children_cpu(), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0, _children_cpu() - c0


def same(a: Path, b: Path) -> bool:
    for case in sorted(p.name for p in a.iterdir() if p.is_dir()):
        if (a / case / "history.csv").read_bytes() != (b / case / "history.csv").read_bytes():
            return False
        ra, rb = (json.loads((d / case / "stats.json").read_text())["results"] for d in (a, b))
        if ra != rb:
            return False
    return True


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("-o", "--output", default="runs/cluster_overhead")
    a = ap.parse_args()
    root = Path(a.output)
    sides = {"pool": ["--jobs", "2"], "local:2": ["--scheduler", "local:2"]}
    print(f"load average before: {os.getloadavg()}")
    ratios = []
    for r in range(a.rounds):
        order = list(sides) if r % 2 == 0 else list(reversed(sides))
        t, cpu = {}, {}
        for side in order:
            t[side], cpu[side] = sweep(root / f"{side.replace(':', '')}_{r}", sides[side])
        ok = same(root / f"pool_{r}", root / f"local2_{r}")
        ratios.append(t["local:2"] / t["pool"])
        print(f"round {r + 1} ({' then '.join(order)}): wall pool {t['pool']:.2f} s, local:2 "
              f"{t['local:2']:.2f} s, ratio {ratios[-1]:.3f}; CPU pool {cpu['pool']:.2f} s, "
              f"local:2 {cpu['local:2']:.2f} s, ratio {cpu['local:2'] / cpu['pool']:.3f}; "
              f"results identical: {ok}")
        if not ok:
            return 1
    print(f"load average after: {os.getloadavg()}")
    print(f"worst ratio {max(ratios):.3f} (acceptance: <= {MAX_RATIO})")
    return 0 if max(ratios) <= MAX_RATIO else 1


if __name__ == "__main__":
    sys.exit(main())
