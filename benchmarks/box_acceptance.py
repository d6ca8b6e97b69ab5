"""Acceptance of the paper's test at reduced scale (issue 17) over a box-mode sweep.

    dembc sweep --rn 2,1,0.75,0.5,0.25,0.1,0.01 --model clumps,spheres --seeds 1,2,3 \\
        --preset quick -o out/dem
    python benchmarks/box_acceptance.py out/dem [--json out/dem/box_acceptance.json]

Reads every finished case under the sweep folder (``<model>_rn<R_n>[_seed<k>]/stats.json``),
takes the mean over the seeds at each (model, R_n) (bridge.replicates) and prints, per
model, our values beside the paper's, then the issue's checks:

* friction: |ours - Table 2| <= 3 deg for the peak and the residual.  Which of our figures:
  the paper's phi_w = atan(T/N_top) when the box is the paper's length (100 mm); in a
  shorter box the bottom-wall friction atan(T_bottom/N_bottom), because there the passive
  push on the lateral walls makes N_bottom/N_top 1.25-1.7 (docs/measurements.md).  The
  table shows both;
* B: |B - paper| <= 0.1 (the paper's slip values are for clumps, section 4.2.2; for spheres
  they are only described in words, so the clumps values are the reference for both);
* t_s: within +-30 % of the paper's (clumps, Fig. 13a; the paper gives the spheres' zone only
  as 15-40 % thicker than the clumps' at R_n >= 0.5, so for spheres this is the lenient side)
  where the zone is attached; a
  specimen sliding on the wall as a block (zone_state "sliding") counts as t_s <= 1 d50;
  the zone attached to the wall at every R_n >= 0.5;
* A: the slope a of the linear law A = a R_n fitted as ``dembc fit`` does (R_n < 0.75,
  weighted by the seeds' s.e.) within [0.3, 0.6] (clumps) / [0.3, 0.65] (spheres), and A > 0
  at every R_n (``A_raw`` where the slip is below the resolvable 0.1 d50);
* C (the default reading): decreasing with R_n below 0.75, and within a factor 2 of the
  paper's C at R_n = 0.1 and 0.01; then the same two conditions for every reading of the
  paper's sentence on m' (``C_readings``, docs/measurements.md): a table of each reading's
  mean +- s.e. per R_n and the check "some reading reproduces the paper's C(R_n)", which
  names the readings that do (none: the documented demonstration the issue allows);
* at least 3 seeds per case, and every R_n of Table 2 run.

The table also shows where the top plate's load sits (``top_load_eccentricity``, e/L; beyond
1/6 the plate no longer presses along the whole length) and the mid-length sigma_zz/sigma_n
(``sigma_zz_mid_over_sigma_n``): the load under which the measuring cell was sheared
(docs/shear_box.md, "Where the load goes"; '–' for runs measured before 2026-12-24).

``--omega-reading NAME`` judges A (its values, the slope and A > 0) in another reading of
the wall grains' rotation, for runs that recorded it (docs/measurements.md).

Exit status 0 when every check of every model holds, 1 otherwise, 2 on bad input (no such
folder, no finished run).  The YADE side-by-side is benchmarks/yade_shear/compare.py.
"""
from __future__ import annotations

import argparse
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # acceptance_report

PAPER_LENGTH = 0.1          #: the paper's box length [m] (P section 3)
PHI_TOL_DEG = 3.0
B_TOL = 0.1
T_S_REL_TOL = 0.30
SLIDING_T_S_D50 = 1.0       #: a block sliding on the wall: a zone of at most one grain
A_SLOPE_BAND = {"clumps": (0.3, 0.6), "spheres": (0.3, 0.65)}
C_FACTOR = 2.0
MIN_SEEDS = 3
RN_ALL = (2.0, 1.0, 0.75, 0.5, 0.25, 0.1, 0.01)


def load(root: str, omega_reading: str | None = None):
    """(Aggregate of the finished runs, the runs, the broken ones) under ``root``; with
    ``omega_reading`` the runs' omega and A in that reading (StatsError naming a run that
    lacks it)."""
    from bridge.replicates import aggregate, read_runs

    folders = [os.path.join(root, n) for n in sorted(os.listdir(root))]
    runs, bad = read_runs(f for f in folders if os.path.isdir(f))
    if omega_reading is not None:
        runs = [s.with_omega_reading(omega_reading) for s in runs]
    return aggregate(runs), runs, bad


def _m(g, key):
    """Mean over the seeds of ``key`` (None when no run has it)."""
    return None if g is None else g.get(key).mean


def _f(v, fmt="{:.1f}"):
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def friction_keys(runs) -> tuple[str, str, str]:
    """(peak key, residual key, why): phi_w at the paper's length, else the bottom wall."""
    short = [s for s in runs if float(s.config.box[0]) < PAPER_LENGTH * (1 - 1e-9)]
    if short and all(s.value("phi_bottom_res_deg") is not None for s in runs):
        L = max(float(s.config.box[0]) for s in short) * 1e3
        return ("phi_bottom_peak_deg", "phi_bottom_res_deg",
                f"bottom-wall friction (box {L:g} mm < the paper's 100 mm: atan(T/N_top) "
                f"carries N_bottom/N_top)")
    return "phi_peak_deg", "phi_res_deg", "phi_w = atan(T/N_top) (the paper's definition)"


def c_reproduces(C: dict, model: str) -> tuple[bool, str]:
    """(Whether the C values ``{R_n: C}`` reproduce the paper's C(R_n), the reasons they do
    not): decreasing with R_n below 0.75 and within C_FACTOR of the paper's C at R_n = 0.1
    and 0.01."""
    from bridge import reference as ref

    below = sorted(rn for rn in C if rn < 0.75)
    vals = [C[rn] for rn in below]
    if len(below) < 2 or any(v is None for v in vals):
        return False, "not measured at two R_n below 0.75"
    why = [] if all(b < a for a, b in zip(vals, vals[1:])) else ["not decreasing"]
    for rn in (0.1, 0.01):
        cp = ref.value("C", rn, model)
        if cp is None:
            continue
        if rn not in C:
            why.append(f"not run at R_n {rn:g}")
        elif not (C[rn] > 0 and cp / C_FACTOR <= C[rn] <= cp * C_FACTOR):
            why.append(f"{C[rn]:.3g} at R_n {rn:g}")
    return not why, "; ".join(why) or "reproduces"


def c_readings(model: str, runs) -> tuple[str, tuple[str, bool, str] | None]:
    """Every reading of C (``C_readings`` in stats.json) per R_n, mean +- s.e. over the
    seeds, as a table, and the check "some reading reproduces the paper's C(R_n)"."""
    from bridge import reference as ref
    from bridge.replicates import summarize

    per: dict = {}
    for s in runs:
        if s.model != model:
            continue
        for name, v in (s.results.extra.get("C_readings") or {}).items():
            per.setdefault(name, {}).setdefault(s.Rn, []).append(v)
    if not per:
        return "", None
    rns = sorted({rn for d in per.values() for rn in d}, reverse=True)
    rows = ["| reading | " + " | ".join(f"R_n {rn:g}" for rn in rns) + " | verdict |",
            "|---" * (len(rns) + 2) + "|",
            "| paper | " + " | ".join(_f(ref.value("C", rn, model) if rn in ref.RN else None,
                                         "{:g}") for rn in rns) + " | |"]
    good, why_not = [], {}
    for name in sorted(per):
        means, cells = {}, []
        for rn in rns:
            sm = summarize(per[name].get(rn, []))
            means[rn] = sm.mean
            cells.append("–" if sm.mean is None else f"{sm.mean:.3g}"
                         + ("" if sm.se is None else f" ± {sm.se:.2g}"))
        ok, why = c_reproduces(means, model)
        if ok:
            good.append(name)
        else:
            why_not[name] = why
        rows.append(f"| {name} | " + " | ".join(cells) + f" | {why} |")
    detail = (", ".join(good) if good else
              f"none of {len(per)} ({sum(w.startswith('not decreasing') for w in why_not.values())} "
              f"not decreasing below R_n 0.75)")
    return "\n".join(rows), ("C: some reading of the paper's m' reproduces its C(R_n)",
                              bool(good), detail)


def checks(model: str, agg, runs, ctx: "Context") -> list[tuple[str, bool, str]]:
    from bridge import reference as ref
    from bridge.laws import fit_laws

    groups = {g.Rn: g for g in agg.groups if g.model == model}
    mruns = [s for s in runs if s.model == model]
    pk_key, res_key, why = friction_keys(mruns)
    out = [("friction compared with Table 2", True, why)]
    missing = [rn for rn in RN_ALL if rn not in groups]
    out.append(("every R_n of Table 2 run", not missing,
                "missing " + ", ".join(f"{r:g}" for r in missing) if missing else "all 7"))
    few = {rn: g.n_runs for rn, g in groups.items() if g.n_runs < MIN_SEEDS}
    out.append((f"at least {MIN_SEEDS} seeds per case", not few,
                ", ".join(f"R_n {r:g}: {n}" for r, n in sorted(few.items())) or "all"))
    for rn in sorted(groups, reverse=True):
        g = groups[rn]
        for key, q, label in ((pk_key, "phi_peak_deg", "peak"), (res_key, "phi_res_deg", "res")):
            ours, paper = _m(g, key), ref.value(q, rn, model)
            if paper is None or ours is None:
                continue
            out.append((f"R_n {rn:g}: {key} within ±{PHI_TOL_DEG:g}° of Table 2's φ_{label}",
                        abs(ours - paper) <= PHI_TOL_DEG, f"{ours:.1f} vs {paper:g}"))
        B, Bp = _m(g, "B"), ref.value("B", rn, "clumps")
        if B is not None and Bp is not None:
            out.append((f"R_n {rn:g}: B within ±{B_TOL:g} of the paper's (clumps)",
                        abs(B - Bp) <= B_TOL, f"{B:.3f} vs {Bp:g}"))
        states = sorted(ctx.zone(g))
        ts, tp = _m(g, "t_s_d50"), ref.value("t_s_d50", rn, "clumps")
        if tp is not None:
            lo, hi = (1 - T_S_REL_TOL) * tp, (1 + T_S_REL_TOL) * tp
            if states == ["sliding"]:
                ok, got = lo <= SLIDING_T_S_D50, f"sliding (≤ {SLIDING_T_S_D50:g} d50)"
            else:
                ok, got = ts is not None and lo <= ts <= hi, _f(ts)
            out.append((f"R_n {rn:g}: t_s within ±{T_S_REL_TOL:.0%} of {tp:g} d50", ok,
                        f"{got} [{'/'.join(states)}]"))
        if rn >= 0.5:
            out.append((f"R_n {rn:g}: zone attached to the wall", states == ["attached"],
                        "/".join(states)))
        a = _m(g, "A") if g.get("A").n == g.n_runs else None
        a = _m(g, "A_raw") if a is None else a
        out.append((f"R_n {rn:g}: A > 0", a is not None and a > 0, _f(a, "{:.3g}")))
    # the A slope, fitted as dembc fit does
    lo, hi = A_SLOPE_BAND[model]
    try:
        law = fit_laws(mruns, forms={"A": "linear"}).law("A")
        a = law.params["a"]
        se = law.stderr.get("a")
        out.append((f"A = a R_n: a in [{lo:g}, {hi:g}]", lo <= a <= hi,
                    f"a = {a:.3f} ± {_f(se, '{:.3f}')} (R_n < {law.Rn_crit:g})"))
    except ValueError as exc:
        out.append((f"A = a R_n: a in [{lo:g}, {hi:g}]", False, f"not fitted: {exc}"))
    below = sorted(rn for rn in groups if rn < 0.75)
    C = [_m(groups[rn], "C") for rn in below]
    if len(below) >= 2:
        dec = all(c is not None for c in C) and all(b < a for a, b in zip(C, C[1:]))
        out.append(("C decreasing with R_n below 0.75", dec,
                    ", ".join(f"{rn:g}: {_f(c, '{:.3g}')}" for rn, c in zip(below, C))))
    for rn in (0.1, 0.01):
        c, cp = _m(groups.get(rn), "C"), ref.value("C", rn, model)
        if rn in groups and cp is not None:
            ok = c is not None and c > 0 and cp / C_FACTOR <= c <= cp * C_FACTOR
            out.append((f"R_n {rn:g}: C within ×{C_FACTOR:g} of the paper's {cp:g}", ok,
                        _f(c, "{:.3g}")))
    readings = c_readings(model, mruns)[1]
    if readings is not None:
        out.append(readings)
    return out


def table(model: str, agg, ctx: "Context") -> str:
    from bridge import reference as ref

    rows = ["| R_n | seeds | φ_w peak / res [°] | bottom-wall φ peak / res [°] | Table 2 [°] "
            "| N_b/N_top | B / paper | t_s [d50] / paper | zone | A / paper | C / paper "
            "| Δh/20 mm / Table 2 ε_v [%] | e0 | top load e/L | σ_zz mid / σ_n |",
            "|---" * 15 + "|"]
    for g in sorted((g for g in agg.groups if g.model == model), key=lambda g: -g.Rn):
        rn = g.Rn

        def pm(key, fmt="{:.1f}", scale=1.0):
            s = g.get(key)
            if s.mean is None:
                return "–"
            return (fmt.format(scale * s.mean)
                    + ("" if s.se is None else " ± " + fmt.format(scale * s.se)))

        def p(q, m=model, fmt="{:g}"):
            v = ref.value(q, rn, m) if rn in ref.RN else None
            return "–" if v is None else fmt.format(v)

        ev = ref.value("eps_v_res", rn, model) if rn in ref.RN else None
        rows.append(
            f"| {rn:g} | {g.n_runs} | {pm('phi_peak_deg')} / {pm('phi_res_deg')} "
            f"| {pm('phi_bottom_peak_deg')} / {pm('phi_bottom_res_deg')} "
            f"| {p('phi_peak_deg')} / {p('phi_res_deg')} | {pm('N_bottom_over_N_top_res', '{:.2f}')} "
            f"| {pm('B', '{:.3f}')} / {p('B', 'clumps')} | {pm('t_s_d50')} / {p('t_s_d50', 'clumps')} "
            f"| {'/'.join(sorted(ctx.zone(g)))} "
            f"| {pm('A', '{:.3g}')} / {p('A')} | {pm('C', '{:.3g}')} / {p('C')} "
            f"| {pm('eps_v_paper_res', '{:.2f}', 100.0)} / {'–' if ev is None else f'{100 * ev:g}'} "
            f"| {_f(ctx.e0.get((model, rn)), '{:.3f}')} "
            f"| {pm('top_load_eccentricity', '{:.2f}')} | {pm('sigma_zz_mid_over_sigma_n', '{:.2f}')} |")
    return "\n".join(rows)


class Context:
    """What the aggregate does not carry: per (model, R_n) the zone states of the runs and
    their mean e0 (a config value).  (A plain class: the tests load this script without
    registering it as a module, which a dataclass needs.)"""

    def __init__(self, states: dict, e0: dict):
        self.states, self.e0 = states, e0

    @classmethod
    def of(cls, runs) -> "Context":
        states: dict = {}
        e0: dict = {}
        for s in runs:
            st = s.results.extra.get("zone_state")
            states.setdefault((s.model, s.Rn), set()).add(str(st) if st is not None else "?")
            e0.setdefault((s.model, s.Rn), []).append(float(s.config.e0))
        return cls(states, {k: sum(v) / len(v) for k, v in e0.items()})

    def zone(self, g) -> set:
        return self.states.get((g.model, g.Rn), set())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", help="a dembc sweep output folder (box mode)")
    ap.add_argument("--json", help="write the checks here as JSON")
    ap.add_argument("--omega-reading", metavar="NAME",
                    help="judge A in this reading of omega (accumulated, rotvec, yade_rot; "
                         "every run must have recorded it)")
    a = ap.parse_args(argv)
    if not os.path.isdir(a.sweep):
        print(f"box_acceptance: {a.sweep}: no such folder", file=sys.stderr)
        return 2
    try:
        agg, runs, bad = load(a.sweep, a.omega_reading)
    except ValueError as exc:           # StatsError: a run without that reading
        print(f"box_acceptance: {exc}; nothing judged", file=sys.stderr)
        return 2
    for b in bad:
        print(f"box_acceptance: left out {b['path']}: {b['error']}", file=sys.stderr)
    if not runs:
        print(f"box_acceptance: {a.sweep}: no finished runs (stats.json)", file=sys.stderr)
        return 2
    from acceptance_report import report

    ctx = Context.of(runs)
    models = sorted({s.model for s in runs})
    def text(m):
        c = c_readings(m, runs)[0]
        return table(m, agg, ctx) + (f"\n\nC, every reading (mean ± s.e. over the seeds):\n\n{c}"
                                     if c else "")

    return report(a.sweep, [(m, text(m), checks(m, agg, runs, ctx)) for m in models],
                  a.json, heading=True)

if __name__ == "__main__":
    sys.exit(main())
