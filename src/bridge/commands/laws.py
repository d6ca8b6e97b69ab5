"""Evaluate a laws.json at R_n: A, B, C and the regime, as one JSON object per R_n.

  dembc laws laws.json --rn 0.3        # {"Rn": 0.3, "A": ..., "B": ..., "C": ..., "regime": "interface"}
  dembc laws --paper --rn 0.3          # the paper's eqs 7-9
  dembc laws laws.json                 # the law table

Regimes: "interface" for R_n < Rn_crit (A >= 0, 0 <= B <= 1 clamped); "fully_rough"
for R_n >= Rn_crit, where A = B = 0 (omega = u = v = 0 at the wall) and C is the law
value, for information only.  C is infinite at R_n = 0 for the c/R_n-type forms; it is
written as the string "inf" (the output stays strict JSON).  A note goes to stderr
when R_n lies outside the R_n range the laws were fitted on.
"""
from __future__ import annotations

import math
import sys

HELP = "evaluate laws.json at R_n: prints {Rn, A, B, C, regime} as JSON"


def add_arguments(parser) -> None:
    parser.add_argument("laws", nargs="?", metavar="LAWS", help="laws.json written by dembc fit")
    parser.add_argument("--paper", action="store_true", help="use the paper's eqs 7-9 instead")
    parser.add_argument("--rn", metavar="RN[,RN...]",
                        help="normalized roughness (comma-separated for several; one JSON "
                             "object per line)")


def _parse_rn(text: str) -> list[float]:
    out = []
    for part in text.split(","):
        try:
            out.append(float(part))
        except ValueError:
            raise ValueError(f"--rn {part.strip()!r}: not a number") from None
    for rn in out:
        if math.isnan(rn) or rn < 0:
            raise ValueError(f"--rn {rn:g}: R_n must be a number >= 0")
    return out


def run(args) -> int:
    from bridge.laws import Laws, dumps_evaluation

    if args.paper == bool(args.laws):
        raise ValueError("give a laws.json file or --paper (one of them)")
    laws = Laws.paper() if args.paper else Laws.read(args.laws)
    if args.rn is None:
        from bridge.laws import format_laws
        print(format_laws(laws))
        return 0
    values = _parse_rn(args.rn)
    results = [laws.evaluate(rn) for rn in values]      # all checked before printing
    for rn, res in zip(values, results):
        if res["regime"] == "interface" and not laws.in_range(rn):
            print(f"dembc laws: note: R_n = {rn:g} lies outside the fitted R_n range "
                  f"(A {list(laws.A.Rn_range)}, B {list(laws.B.Rn_range)}, "
                  f"C {list(laws.C.Rn_range)}): extrapolated", file=sys.stderr)
        print(dumps_evaluation(res))
    return 0
