"""dembc against YADE over several specimens of one case (issue 17, item 6): the mean of the
paired differences.

    python benchmarks/yade_shear/compare_seeds.py RUN [RUN ...] [--rerun RUN2 ...] [--json F]
        [--edges yade]

Each RUN is a dembc shear run folder whose specimen was exported and sheared by YADE into
``RUN/yade`` (benchmarks/yade_shear/README.md); the RUNs are one case (model, R_n, preset)
with different seeds.  Every pair is measured as ``compare.py`` measures it.  ``--rerun``
adds dembc reruns of a RUN's specimen (``dembc shear --specimen-from RUN``, e.g. on another
thread count): dembc's value for that specimen is then the mean over RUN and its reruns.
``--edges yade`` judges instead the reruns made with YADE's ridge convention (``dembc shear
--specimen-from RUN --set facet_double_edge=true``): dembc's value for a specimen is the mean
over its reruns with that convention, and every specimen needs one.  Runs of the other
convention are never averaged in.

One run of the 16 mm box is one draw of a chaotic process: the same specimen on another
thread count (round-off only) moved φ_res by +4.3° at R_n = 1 (benchmarks/RESULTS.md), so one
pair cannot test ±2°.  The specimens are paired (YADE starts from dembc's state), so the
estimate is the mean over specimens of d = YADE − dembc, with the standard error
s.e. = sd(d)/sqrt(n).  A measure is "within" when |mean d| <= the tolerance of compare.py
(φ ±2°, B ±0.05, t_s ±2 d50); the s.e. says how far that verdict can be trusted.

Exit status: 0 every checked measure within tolerance, 1 some outside, 2 bad input (a
missing or unfinished run, runs of different cases, a rerun of no RUN's specimen), 3 a
checked measure missing in some pair (compare.py's rule for t_s of sliding runs applies).
"""
from __future__ import annotations

import argparse
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # compare

import compare  # noqa: E402
from bridge.replicates import summarize  # noqa: E402
from dembc_common.files import sha256  # noqa: E402

#: config keys allowed to differ between the RUNs of one case
MAY_DIFFER = ("seed", "threads")


def _finite(v) -> bool:
    return v is not None and not isinstance(v, (str, bool)) and math.isfinite(float(v))


def mean_se(xs) -> tuple[float | None, float | None]:
    """Mean and standard error sd/sqrt(n) (None for n < 2) of ``xs`` (bridge.replicates)."""
    sm = summarize(xs)
    return sm.mean, sm.se


def case_key(cfg) -> dict:
    """The config that defines the case: everything but MAY_DIFFER."""
    return {k: v for k, v in cfg.to_dict().items() if k not in MAY_DIFFER}


def _value(results: dict, key: str):
    """A measure of one run, compare.py's way: t_s of a run sliding as a block is 'sliding'."""
    v = results.get(key)
    if key == "t_s_d50" and v is None and results.get("zone_state") == "sliding":
        return "sliding"
    return v


def pair_values(dem_runs: list[dict], yade: dict, key: str):
    """(dembc's value, YADE's) of one specimen: dembc's is the mean over the run and its
    reruns; 'sliding' when all of them slide; None when any is missing."""
    vals = [_value(r, key) for r in dem_runs]
    y = _value(yade, key)
    if all(v == "sliding" for v in vals) and y == "sliding":
        return "sliding", "sliding"
    if not all(_finite(v) for v in vals) or not _finite(y):
        return None, None
    return math.fsum(float(v) for v in vals) / len(vals), float(y)


def table(pairs: list[tuple[list[dict], dict]]) -> tuple[list[str], int, list[dict]]:
    """Markdown lines, the exit status and the rows as dicts, over ``pairs`` = [(dembc
    results of one specimen (the run, then its reruns), YADE results), ...]."""
    n = len(pairs)
    lines = [f"| measure | dembc mean ± s.e. | YADE mean ± s.e. | YADE − dembc, mean ± s.e. "
             f"(n = {n}) | per specimen | tolerance | within |", "|---" * 7 + "|"]
    rows, outside, missing = [], False, False
    for key, label, tol, scale in compare.MEASURES:
        got = [pair_values(d, y, key) for d, y in pairs]
        if all(g == ("sliding", "sliding") for g in got):
            lines.append(f"| {label} | sliding | sliding | – | – | "
                         f"{'' if tol is None else f'+-{tol:g}'} | yes (both slide) |")
            rows.append({"measure": key, "within": True, "sliding": True})
            continue
        have = [g for g in got if _finite(g[0]) and _finite(g[1])]
        if tol is None and not have:
            continue
        dm, dse = mean_se(a for a, _ in have)
        ym, yse = mean_se(b for _, b in have)
        d = [b - a for a, b in have]
        m, se = mean_se(d)
        ok = ""
        if tol is not None:
            if len(have) < n:
                ok, missing = "missing", True
            elif abs(m) <= tol:
                ok = "yes"
            else:
                ok, outside = "**no**", True

        def pm(v, e):
            return "n/a" if v is None else compare._fmt(v, scale) + (
                "" if e is None else " ± " + compare._fmt(e, scale))

        lines.append(f"| {label} | {pm(dm, dse)} | {pm(ym, yse)} | {pm(m, se)} | "
                     + ", ".join(compare._fmt(x, scale) for x in d)
                     + f" | {'' if tol is None else f'+-{tol:g}'} | {ok} |")
        rows.append({"measure": key, "dembc": dm, "dembc_se": dse, "yade": ym, "yade_se": yse,
                     "diff": m, "diff_se": se, "diffs": d, "n": len(have), "tolerance": tol,
                     "within": None if tol is None else ok == "yes"})
    return lines, 1 if outside else 3 if missing else 0, rows


def _double_edge(run: str) -> bool:
    cfg = compare.read_json(os.path.join(run, "config.json"))["config"]
    return bool(cfg.get("facet_double_edge", False))


def group_runs(runs, reruns, want: bool, specimen_of, double_edge_of) -> list[list[str]]:
    """The dembc folders judged for each RUN's specimen: the RUN itself and its reruns
    (same ``specimen_of``, a hash) whose ``double_edge_of`` is ``want``.  CompareError for a
    rerun of no RUN's specimen, or a specimen left with no folder of that convention."""
    specs = [specimen_of(r) for r in runs]
    groups = [[r] if double_edge_of(r) == want else [] for r in runs]
    for rr in reruns:
        h = specimen_of(rr)
        if h is None or h not in specs:
            raise compare.CompareError(f"{rr} is not a rerun of any RUN's specimen "
                                       "(its specimen.npz matches none)")
        if double_edge_of(rr) == want:
            groups[specs.index(h)].append(rr)
    for r, g in zip(runs, groups):
        if not g:
            raise compare.CompareError(
                f"no dembc run of {r}'s specimen with facet_double_edge={want}: make one with "
                f"dembc shear --specimen-from {r} --set facet_double_edge={str(want).lower()} "
                "and give it with --rerun")
    return groups


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", metavar="RUN",
                    help="dembc shear run folders of one case, each with its YADE run in RUN/yade")
    ap.add_argument("--rerun", nargs="+", default=[], metavar="RUN2",
                    help="dembc reruns of a RUN's specimen (dembc shear --specimen-from RUN)")
    ap.add_argument("--edges", choices=("dembc", "yade"), default="dembc",
                    help="the wall convention of the dembc runs judged: dembc's (one contact per "
                         "local minimum; the RUNs) or YADE's (facet_double_edge reruns)")
    ap.add_argument("--json", help="write the table's rows here as JSON")
    a = ap.parse_args(argv)
    try:
        if len(set(map(os.path.abspath, a.runs))) != len(a.runs):
            raise compare.CompareError("a RUN is given twice")
        cases = [compare.load_case(r, os.path.join(r, "yade")) for r in a.runs]
        short = [r for r, c in zip(a.runs, cases) if c.note]
        if short:
            raise compare.CompareError(f"{short[0]}/yade stopped before u_max: finish it first "
                                       "(yshear.py resumes from its checkpoint)")
        key0 = case_key(cases[0].cfg)
        for r, c in zip(a.runs[1:], cases[1:]):
            k = case_key(c.cfg)
            diff = sorted(x for x in set(key0) | set(k) if key0.get(x) != k.get(x))
            if diff:
                raise compare.CompareError(
                    f"{r} is another case than {a.runs[0]}: {', '.join(diff)} differ "
                    f"(only {', '.join(MAY_DIFFER)} may)")
        want = a.edges == "yade"
        groups = group_runs(a.runs, a.rerun, want,
                            lambda r: sha256(os.path.join(r, "specimen.npz"))
                            if os.path.isfile(os.path.join(r, "specimen.npz")) else None,
                            _double_edge)
        dem = [[c.dem if f == r else compare.read_rerun(r, f) for f in g]
               for r, c, g in zip(a.runs, cases, groups)]
    except compare.CompareError as exc:
        print(f"compare_seeds: {exc}", file=sys.stderr)
        return 2
    cfg = cases[0].cfg
    lines, status, rows = table([(d, c.yade) for d, c in zip(dem, cases)])
    print(f"## dembc vs YADE over {len(cases)} specimens: {cfg.model}, R_n = {cfg.Rn}, "
          f"{cfg.length * 1e3:g} x {cfg.width * 1e3:g} mm, seeds "
          + ", ".join(str(c.cfg.seed) for c in cases)
          + (f"; dembc runs per specimen: {', '.join(str(len(d)) for d in dem)}" if a.rerun else "")
          + ("; dembc with YADE's ridge convention (facet_double_edge)" if want else "") + "\n")
    print("\n".join(lines))
    if a.json:
        from dembc_common.files import atomic_write_json

        atomic_write_json(a.json, {"runs": [os.path.abspath(r) for r in a.runs],
                                   "reruns": [os.path.abspath(r) for r in a.rerun],
                                   "edges": a.edges,
                                   "rows": rows, "status": status})
    return status


if __name__ == "__main__":
    sys.exit(main())
