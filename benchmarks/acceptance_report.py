"""The common end of the acceptance scripts (shear_acceptance.py, box_acceptance.py): print
each model's table and its checks, write them as JSON (atomically) and give the exit status."""
from __future__ import annotations

import os


def report(sweep: str, models, json_path: str | None = None, heading: bool = False) -> int:
    """``models``: (model, table text, [(check, passed, measured), ...]) per model.  Prints
    the table, then ``PASS``/``FAIL  check: measured`` lines, and the verdict; writes
    ``{"sweep", "checks": {model: [{"check", "pass", "measured"}]}, "all_pass"}`` to
    ``json_path``.  Returns 0 when every check passes, else 1."""
    ok_all, checks = True, {}
    for model, text, cs in models:
        if heading:
            print(f"## {model}\n")
        print(text)
        print()
        checks[model] = [{"check": n, "pass": bool(p), "measured": m} for n, p, m in cs]
        for n, p, m in cs:
            ok_all &= bool(p)
            print(f"  {'PASS' if p else 'FAIL'}  {n}: {m}")
        print()
    if json_path:
        from dembc_common.files import atomic_write_json

        atomic_write_json(json_path, {"sweep": os.path.abspath(sweep), "checks": checks,
                                      "all_pass": bool(ok_all)})
    print("all checks pass" if ok_all else "some checks FAIL")
    return 0 if ok_all else 1
