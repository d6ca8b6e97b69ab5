"""FE against DEM (issue 18, item 3): does the Cosserat layer reproduce the DEM it was built from?

    python benchmarks/fe_vs_dem.py OUT          # OUT: a dembc pipeline folder

For every FE case of OUT/fe (model, R_n, wall mode) against the DEM at the same model and
R_n (OUT/dem; the mean over replicates): phi_peak, phi_res (the FE's phi_w averaged over the
DEM's residual window of u_x), t_s, and the wall slip and rotation, with the checks of issue
18's acceptance (``bridge.report.validation``, the same numbers as the report's section 6):

* FE phi_res within +-2 deg of the DEM's, phi_peak within +-3 deg;
* FE t_s within +-30 % of the DEM's at R_n >= 0.25, and <= 3 d50 where the DEM's is <= 2 d50
  (or the DEM slides on the wall as a block); a detached DEM zone is not judged.

A DEM R_n without an FE case, an FE case that failed or did not converge, or one without a
DEM run counts as outside.  Exit status: 0 every case within the tolerances, 1 some case
outside, 2 bad input (OUT is not a folder, no finished DEM run or no FE layer, a stats.json
that breaks the contract, an unreadable result.json): one line on stderr, nothing written.
"""
from __future__ import annotations

import sys
from pathlib import Path

#: the schema of an FE result.json (cosserat.output)
FE_SCHEMA = "dembc.fe_result"


class BadInput(ValueError):
    """The folder cannot be compared (exit status 2)."""


def _load(out: Path):
    """The report's data of ``out``, every DEM and FE record validated (BadInput, one line)."""
    from bridge.report import collect
    from bridge.stats import read_stats

    if not out.is_dir():
        raise BadInput(f"{out}: no such folder (give a dembc pipeline -o folder)")
    data = collect(out)
    for c in data.dem:
        if c.error and "stats.json" in c.error:
            raise BadInput(f"{c.folder}/stats.json: {c.error}")
    if not data.finished():
        raise BadInput(f"{out}: no finished DEM run under {data.dem_root}")
    for c in data.finished():
        try:
            read_stats(c.folder / "stats.json")
        except ValueError as exc:                         # StatsError: the contract
            raise BadInput(str(exc).strip().splitlines()[0]) from None
    if not data.fe:
        raise BadInput(f"{out}: no FE layer under {out / 'fe'}")
    for f in data.fe:
        if f.error and "result.json" in f.error:
            raise BadInput(f"{f.folder}/result.json: {f.error}")
        if f.result is not None and f.result.get("schema") != FE_SCHEMA:
            raise BadInput(f"{f.folder}/result.json: schema {f.result.get('schema')!r}, "
                           f"expected {FE_SCHEMA!r}")
    return data


def compare(out) -> tuple[list[dict], list[tuple[str, float]]]:
    """The FE-vs-DEM rows of ``out`` (:func:`bridge.report.tables.table_fe`, each with its
    ``check``) and the (model, R_n) of finished DEM runs without an FE case."""
    from bridge.report import table_fe

    data = _load(Path(out))
    rows = table_fe(data)
    have = {(r["model"], r["Rn"]) for r in rows}
    missing = [(m, rn) for m in data.models() for rn in data.rns(m) if (m, rn) not in have]
    return rows, missing


def _f(v, spec, scale=1.0):
    from bridge.report import fmt

    return fmt(None if v is None else v * scale, spec)


def table(rows, missing) -> str:
    """The plain-text table: one line per FE case, then the DEM R_n without an FE case."""
    mark = {True: "ok", False: "OUT", None: "-"}
    cols = [("model", 8), ("R_n", 5), ("mode", 9), ("pk FE", 6), ("DEM", 6), ("d", 6), ("", 3),
            ("res FE", 6), ("DEM", 6), ("d", 6), ("", 3), ("t_s FE", 6), ("DEM", 8), ("", 3),
            ("u_w FE", 7), ("DEM", 7), ("w_w FE", 7), ("DEM", 7), ("verdict", 0)]
    lines = [" ".join(f"{h:>{w}}" if w else h for h, w in cols),
             "  (phi [deg]; t_s [d50]; wall slip u_w [mm]; wall rotation w_w [rad], clockwise +)"]
    for r in rows:
        ck, ts = r["check"], r["t_s_d50"]
        dem_ts = _f(ts["dem"], "{:.1f}")
        if ts["dem"] is None and ts.get("dem_lower_bound") is not None:
            dem_ts = ">=" + _f(ts["dem_lower_bound"], "{:.1f}")
        elif ts["dem"] is None and ts.get("dem_zone") not in (None, "attached"):
            dem_ts = ts["dem_zone"]                     # detached, sliding, none, mixed
        res = _f(r["phi_res_deg"]["fe"], "{:.1f}") + (
            "*" if r["phi_res_deg"].get("fe_from") == "end" else "")
        cells = [r["model"], f"{r['Rn']:g}", r["mode"],
                 _f(r["phi_peak_deg"]["fe"], "{:.1f}"), _f(r["phi_peak_deg"]["dem"], "{:.1f}"),
                 _f(r["phi_peak_deg"]["diff"], "{:+.1f}"), mark[ck["phi_peak"]["ok"]],
                 res, _f(r["phi_res_deg"]["dem"], "{:.1f}"),
                 _f(r["phi_res_deg"]["diff"], "{:+.1f}"), mark[ck["phi_res"]["ok"]],
                 "sliding" if ts.get("fe_zone") == "sliding" else _f(ts["fe"], "{:.1f}"),
                 dem_ts, mark[ck["t_s"]["ok"]],
                 _f(r["u_w"]["fe"], "{:.3f}", 1e3), _f(r["u_w"]["dem"], "{:.3f}", 1e3),
                 _f(r["omega_w"]["fe"], "{:.3g}"), _f(r["omega_w"]["dem"], "{:.3g}"),
                 "pass" if ck["ok"] else "FAIL: " + ", ".join(ck["failed"])]
        lines.append(" ".join(f"{c:>{w}}" if w else c for c, (_, w) in zip(cells, cols)))
    for m, rn in missing:
        lines.append(f"{m:>8} {rn:>5g}  FAIL: a DEM run and no FE case at this R_n")
    if any(r["phi_res_deg"].get("fe_from") == "end" for r in rows):
        lines.append("  * the FE's phi_w at its last U (the DEM's stats.json gives no residual window)")
    return "\n".join(lines)


def main(argv=None) -> int:
    from bridge.report.validation import TOLERANCES

    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or argv[0].startswith("-"):
        print("usage: python benchmarks/fe_vs_dem.py OUT (a dembc pipeline folder)",
              file=sys.stderr)
        return 2
    try:
        rows, missing = compare(argv[0])
    except BadInput as exc:
        print(f"fe_vs_dem: error: {exc}", file=sys.stderr)
        return 2
    print(table(rows, missing))
    bad = sum(not r["check"]["ok"] for r in rows) + len(missing)
    print(f"tolerances: {TOLERANCES}")
    print(f"{len(rows) - sum(not r['check']['ok'] for r in rows)} of {len(rows)} FE case(s) "
          f"within the tolerances" + (f"; {len(missing)} DEM R_n without an FE case"
                                      if missing else ""))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
