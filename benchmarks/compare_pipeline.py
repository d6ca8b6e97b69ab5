"""Compare two pipeline output folders file by file: are the results bit-identical?

    python benchmarks/compare_pipeline.py OLD_OUT NEW_OUT

Data files (``*.csv``, ``*.vtu``, ``*.xdmf``, ``*.pvd``) are compared byte for byte, saved
states (``specimen.npz``) array by array.  JSON files are compared as parsed values after dropping what is not a result:
wall-clock times, dates, tool versions, host names and absolute paths (listed in VOLATILE).
Text and TOML files (fit tables, materials) are compared after dropping ``#`` comment lines.
Figures (PNG) and the report's Markdown hold run times and are only listed.
Exits 1 when any result differs, printing which file and which key.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

#: JSON keys whose values are not results (timings, provenance, where a file was)
VOLATILE = {"wall_clock_s", "wall_time_s", "date", "tool", "created", "timestamp", "host",
            "python", "versions", "numba", "numpy", "platform", "elapsed_s", "path", "stats",
            "used", "source", "dem", "sessions", "session_wall_s", "steps_per_s", "cpu",
            "dembc", "wall_s"}
BYTES = {".csv", ".vtu", ".xdmf", ".pvd"}
TEXT = {".txt", ".toml"}
SKIP_DIRS = {"report"}
#: not results: restart state, logs, the FE stage's record of its inputs (its layout changed
#: with issue 16), the report (run times)
SKIP_NAMES = {"checkpoint.npz", "checkpoint.json", "run.log", "layer.log", "report.md",
              ".pipeline.lock", "pipeline_stamp.json"}
#: saved states: compared array by array (same keys, equal values and dtypes)
ARRAYS = {".npz"}


def _volatile(key: str) -> bool:
    return key in VOLATILE or key.endswith(("_wall_s", "wall_clock_s"))


def _clean(obj):
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items() if not _volatile(k)}
    if isinstance(obj, list):
        return [_clean(v) for v in obj]
    return obj


def _diff(a, b, where=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                yield f"{where}.{k}: only in {'new' if k in b else 'old'}"
            else:
                yield from _diff(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            yield from _diff(x, y, f"{where}[{i}]")
    elif a != b:
        yield f"{where}: {a!r:.60} != {b!r:.60}"


def _same_arrays(a: Path, b: Path) -> bool:
    import numpy as np

    with np.load(a) as x, np.load(b) as y:
        return set(x) == set(y) and all(x[k].dtype == y[k].dtype and np.array_equal(x[k], y[k])
                                        for k in x)


def _text(p: Path) -> list[str]:
    return [ln for ln in p.read_text(encoding="utf-8").splitlines() if not ln.startswith("#")]


def compare(old: Path, new: Path) -> int:
    bad, n = 0, {"bytes": 0, "json": 0, "text": 0, "listed": 0}
    files = sorted(p.relative_to(old) for p in old.rglob("*") if p.is_file())
    for rel in files:
        if rel.parts[0] in SKIP_DIRS or rel.name in SKIP_NAMES or rel.suffix == ".png":
            n["listed"] += 1
            continue
        a, b = old / rel, new / rel
        if not b.exists():
            print(f"MISSING {rel}")
            bad += 1
            continue
        if rel.suffix in BYTES:
            n["bytes"] += 1
            if a.read_bytes() != b.read_bytes():
                print(f"DIFF    {rel} (bytes)")
                bad += 1
        elif rel.suffix in ARRAYS:
            n["bytes"] += 1
            if not _same_arrays(a, b):
                print(f"DIFF    {rel} (arrays)")
                bad += 1
        elif rel.suffix == ".json":
            n["json"] += 1
            d = list(_diff(_clean(json.loads(a.read_text())), _clean(json.loads(b.read_text()))))
            if d:
                print(f"DIFF    {rel}: " + "; ".join(d[:5]))
                bad += 1
        elif rel.suffix in TEXT:
            n["text"] += 1
            if _text(a) != _text(b):
                print(f"DIFF    {rel} (text)")
                bad += 1
        else:
            n["listed"] += 1
    print(f"compared {n['bytes']} data files byte for byte (npz array by array), {n['json']} JSON files as values "
          f"(without timings and provenance), {n['text']} text files; {n['listed']} listed "
          f"only (figures, report, logs, checkpoints); {bad} differ")
    return 1 if bad else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(compare(Path(sys.argv[1]), Path(sys.argv[2])))
