"""`dembc fit` and `dembc laws`: round trip, the paper fit, bad input -> exit 2, nothing written."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from bridge.cli import main
from bridge.laws import Laws, fit_laws
from bridge.stats import read_stats
from test_bridge_stats import make_dict, write_stats

# a sweep in the style of the paper (clumps), with per-run standard errors
SWEEP = [  # Rn, A, B, C
    (2.0, None, 0.0, 1.1), (1.0, 0.6, 0.06, 0.55), (0.5, 0.21, 0.40, 1.3),
    (0.25, 0.11, 0.71, 2.2), (0.1, 0.045, 0.90, 5.5), (0.05, 0.02, 0.95, 11.0),
]
ERR = {"A": 0.01, "B": 0.02, "C": 0.2}


def sweep(tmp_path, rows=SWEEP, errors=ERR):
    return [str(write_stats(tmp_path / "runs" / f"rn{rn:g}", rn, A, B, C, seed=i,
                            errors=None if errors is None else
                            {"A": None if A is None else errors["A"], "B": errors["B"],
                             "C": errors["C"]}))
            for i, (rn, A, B, C) in enumerate(rows)]


def test_round_trip_stats_fit_laws_json_evaluate(tmp_path, capsys):
    files = sweep(tmp_path)
    out = tmp_path / "laws.json"
    assert main(["fit", *files, "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "eq 7 (paper)" in printed and "A = 0.5*Rn" in printed and f"wrote {out}" in printed
    laws = Laws.read(out)
    direct = fit_laws([read_stats(f) for f in files])
    for q, p in (("A", "a"), ("B", "b"), ("C", "c")):
        assert laws.law(q).params[p] == direct.law(q).params[p]
        assert laws.law(q).stderr[p] == direct.law(q).stderr[p]
    # the file carries the runs it came from (the fully rough R_n = 2 run included)
    prov = json.loads(out.read_text())["provenance"]
    assert [r["path"] for r in prov["runs"]] == files and prov["model"] == "clumps"
    assert laws.A.n_points == 4 and laws.A.Rn_range == (0.05, 0.5)
    # `dembc laws` prints exactly what Laws evaluates
    assert main(["laws", str(out), "--rn", "0.3,0.75,0"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    got = [json.loads(s) for s in lines]
    assert got[0] == laws.evaluate(0.3) == direct.evaluate(0.3)
    assert got[0]["regime"] == "interface"
    assert got[0]["A"] == pytest.approx(0.3 * laws.A.params["a"], rel=1e-15)
    assert got[1] == {"Rn": 0.75, "A": 0.0, "B": 0.0, "C": laws.C(0.75), "regime": "fully_rough",
                      "phi_w_deg": laws.phi_w_deg(0.75)}      # the friction law, Table-2-like
    assert got[2]["C"] == "inf" and got[2]["B"] == 1.0


def test_round_trip_weighted_slope_is_the_closed_form(tmp_path, capsys):
    """With A_err = sigma for all runs, a = sum(Rn A)/sum(Rn^2) (weighted LS, equal sigma)."""
    files = sweep(tmp_path)
    out = tmp_path / "laws.json"
    assert main(["fit", *files, "-o", str(out)]) == 0
    capsys.readouterr()
    x = np.array([r[0] for r in SWEEP if r[0] < 0.75])
    y = np.array([r[1] for r in SWEEP if r[0] < 0.75])
    a = Laws.read(out).A.params["a"]
    assert a == pytest.approx(float(x @ y / (x @ x)), rel=1e-9)
    assert Laws.read(out).A.stderr["a"] == pytest.approx(ERR["A"] / math.sqrt(x @ x), rel=1e-6)


def test_fit_paper_and_laws_query(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["fit", "--paper"]) == 0                     # default -o laws.json
    text = capsys.readouterr().out
    assert "a = 0.394 ± 0.021" in text and "b = 1.256 ± 0.081" in text
    assert "c = 0.48 ± 0.16" in text and "eq 9 (paper)" in text
    assert main(["laws", "laws.json", "--rn", "0.3"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev == {"Rn": 0.3, "A": pytest.approx(0.3 * 1271 / 3226, rel=1e-9),
                  "B": pytest.approx(1 - 0.3 * 4051 / 3226, rel=1e-9),
                  "C": pytest.approx(0.48 / 0.3, rel=1e-9), "regime": "interface",
                  "phi_w_deg": pytest.approx(Laws.read("laws.json").phi_w_deg(0.3), rel=1e-12)}
    assert main(["laws", "--paper", "--rn", "0.3"]) == 0
    assert json.loads(capsys.readouterr().out) == {"Rn": 0.3, "A": 0.15, "B": 0.7,
                                                   "C": pytest.approx(1 / 0.3), "regime": "interface",
                                                   "phi_w_deg": None}   # eqs 7-9: no friction law
    assert main(["fit", "--paper", "--form", "B=hill:all,C=power:all", "-o", "alt.json"]) == 0
    capsys.readouterr()
    alt = Laws.read(tmp_path / "alt.json")
    assert (alt.B.form, alt.B.domain, alt.C.form, alt.C.domain) == ("hill", "all", "power", "all")
    assert alt.evaluate(0.01)["C"] == pytest.approx(40.0, rel=0.01)   # the paper's point


@pytest.mark.parametrize("case,words", [
    ("empty", "no runs given"),
    ("one_run", "need at least 2 runs with 0 <= R_n < 0.75"),
    ("duplicate", "duplicate run at R_n = 0.5"),
    ("zero_slip", "slip u = 0 at R_n = 0.25 < 0.75, so A = omega*d50/u is undefined"),
    ("A_with_zero_slip", "field 'results.A': slip_u = 0"),
    ("negative_Rn", "field 'config.Rn': -0.1 is out of range"),
    ("newer_schema", "field 'schema_version': 2 is newer"),
    ("nan", "field 'results.B': must be finite"),
    ("missing_file", "no such file or folder"),
    ("paper_and_files", "not both"),
    ("bad_form", "unknown form 'cubic' for A"),
])
def test_bad_input_exit_2_and_nothing_written(tmp_path, capsys, case, words):
    out = tmp_path / "laws.json"
    files = sweep(tmp_path)
    run_dir = tmp_path / "runs"
    args = ["fit", *files]
    if case == "empty":
        args = ["fit"]
    elif case == "one_run":
        args = ["fit", files[2], files[0]]                     # 0.5 and the fully rough 2.0
    elif case == "duplicate":
        args.append(str(write_stats(run_dir / "copy", 0.5, 0.35, 0.40, 1.3, seed=2, errors=ERR)))
    elif case == "zero_slip":
        args = ["fit", *sweep(tmp_path, errors=None)]
        args.append(str(write_stats(run_dir / "stuck", 0.25, None, 0.0, 2.0, seed=40)))
    elif case in ("A_with_zero_slip", "negative_Rn", "newer_schema", "nan"):
        d = make_dict(0.3, 0.15, 0.7, 3.0, seed=50, errors=ERR)
        if case == "A_with_zero_slip":
            d["results"].update(slip_u=0.0, B=0.0)
        elif case == "negative_Rn":
            d["config"]["Rn"] = -0.1
        elif case == "newer_schema":
            d["schema_version"] = 2
        else:
            d["results"]["B"] = float("nan")
        p = run_dir / "bad" / "stats.json"
        p.parent.mkdir()
        p.write_text(json.dumps(d))
        args.append(str(p))
    elif case == "missing_file":
        args.append(str(run_dir / "nothing" / "stats.json"))
    elif case == "paper_and_files":
        args.append("--paper")
    elif case == "bad_form":
        args += ["--form", "A=cubic"]
    rc = main([*args, "-o", str(out)])
    cap = capsys.readouterr()
    assert rc == 2
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dembc fit: error: ") and words in err[0]
    assert not out.exists()
    assert not list(tmp_path.glob(".laws.json*"))             # no temp file either


def test_laws_command_errors(tmp_path, capsys):
    assert main(["laws", "--paper", "--rn", "-0.2"]) == 2
    assert "R_n must be a number >= 0" in capsys.readouterr().err
    assert main(["laws", "--rn", "0.3"]) == 2
    assert "give a laws.json file or --paper" in capsys.readouterr().err
    p = tmp_path / "laws.json"
    d = Laws.paper().to_dict()
    d["schema_version"] = 9
    p.write_text(json.dumps(d))
    assert main(["laws", str(p), "--rn", "0.3"]) == 2
    assert "'schema_version': 9 is newer" in capsys.readouterr().err


def test_console_entry_point_lists_subcommands(tmp_path):
    """`python -m bridge.cli` (the `dembc` script) runs fit --paper in a fresh process."""
    r = subprocess.run([sys.executable, "-m", "bridge.cli", "fit", "--paper", "-o",
                        str(tmp_path / "laws.json")], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert Laws.read(tmp_path / "laws.json").A.params["a"] == pytest.approx(1271 / 3226, rel=1e-9)
    h = subprocess.run([sys.executable, "-m", "bridge.cli", "--help"], capture_output=True,
                       text=True, timeout=60)
    assert " fit " in h.stdout and " laws " in h.stdout


def test_fit_with_another_omega_reading(tmp_path, capsys):
    """--omega-reading rotvec fits A to the runs' rotvec values (here 0.5 x the default's,
    so the slope halves exactly) and names the reading; a run without it: exit 2, nothing
    written."""
    from test_bridge_stats import _with_readings

    files = []
    for i, (rn, A, B, C) in enumerate(SWEEP):
        d = _with_readings(rn, A, B, C, seed=i) if A is not None else make_dict(rn, A, B, C, seed=i)
        p = tmp_path / "runs" / f"rn{rn:g}" / "stats.json"
        p.parent.mkdir(parents=True)
        p.write_text(json.dumps(d))
        files.append(str(p))
    fit = [str(f) for f, row in zip(files, SWEEP) if row[1] is not None]
    acc, rot = tmp_path / "acc.json", tmp_path / "rot.json"
    assert main(["fit", *fit, "-o", str(acc)]) == 0
    assert main(["fit", *fit, "-o", str(rot), "--omega-reading", "rotvec"]) == 0
    assert "omega read as 'rotvec'" in capsys.readouterr().out
    a_acc, a_rot = Laws.read(acc).A.params["a"], Laws.read(rot).A.params["a"]
    assert a_rot == pytest.approx(0.5 * a_acc, rel=1e-9)    # unweighted LS: linear in A
    assert json.loads(acc.read_text())["provenance"]["omega_reading"] == "accumulated"
    assert json.loads(rot.read_text())["provenance"]["omega_reading"] == "rotvec"
    assert Laws.read(rot).B.params == Laws.read(acc).B.params
    # the fully rough run (written without readings) has none: refused, nothing written
    bad = tmp_path / "bad.json"
    assert main(["fit", *files, "-o", str(bad), "--omega-reading", "rotvec"]) == 2
    assert "no 'rotvec' reading of omega" in capsys.readouterr().err and not bad.exists()
    assert main(["fit", *fit, "-o", str(bad), "--omega-reading", "spin"]) == 2
    assert "must be one of accumulated, rotvec, yade_rot" in capsys.readouterr().err
    assert main(["fit", "--paper", "-o", str(bad), "--omega-reading", "rotvec"]) == 2
    assert not bad.exists()
