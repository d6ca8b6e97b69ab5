"""Bad configuration input, tried as a new user would (issue 16): one line on stderr, exit
status 2, nothing written (the output folder is not even created)."""
from __future__ import annotations

import pytest

from bridge.cli import main

#: (--set / option arguments, words the one-line message must hold)
BAD = [
    (["--set", "height=abc"], "height"),
    (["--set", "height=nan"], "height"),
    (["--set", "height=inf"], "height"),
    (["--set", "height=-0.01"], "height"),
    (["--set", "seed=1.5"], "seed"),
    (["--set", "seed=-1"], "seed"),
    (["--set", "residual=[1]"], "residual"),
    (["--set", "residual=[1, 2, 3]"], "residual"),
    (["--set", "residual=abc"], "residual"),
    (["--set", "threads=-3"], "threads"),
    (["--set", "sigma_n=0"], "sigma_n"),
    (["--set", "e0=0.1"], "e0"),
    (["--set", "model=ellipsoids"], "model"),
    (["--set", "mode=box2"], "mode"),
    (["--set", "rolling_at_walls=3"], "rolling_at_walls"),
    (["--set", "no_such_key=1"], "no_such_key"),
    (["--set", "Rn=abc"], "--rn"),
]


def _run(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


@pytest.mark.parametrize("extra,words", BAD)
@pytest.mark.parametrize("command", ["shear", "sweep", "pipeline"])
def test_bad_parameter_one_line_exit_2_nothing_written(tmp_path, capsys, command, extra, words):
    out = tmp_path / "out"
    argv = [command, "--preset", "tiny", "--rn", "1", *extra, "-o", str(out)]
    rc, err = _run(capsys, argv)
    assert rc == 2, err
    assert len(err) == 1 and err[0].startswith(f"dembc {command}: error:") and words in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("command", ["shear", "sweep", "pipeline"])
def test_huge_roughness_is_refused_before_anything_is_written(tmp_path, capsys, command):
    out = tmp_path / "out"
    rc, err = _run(capsys, [command, "--preset", "tiny", "--rn", "1e9", "-o", str(out)])
    assert rc == 2 and len(err) == 1 and "Rn" in err[0] and "number of grains" not in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("rn", ["nan", "inf", "-1", "abc"])
@pytest.mark.parametrize("command", ["shear", "sweep", "pipeline"])
def test_bad_rn_values(tmp_path, capsys, command, rn):
    out = tmp_path / "out"
    rc, err = _run(capsys, [command, "--preset", "tiny", "--rn", rn, "-o", str(out)])
    assert rc == 2 and len(err) == 1, err
    assert not out.exists()


def test_triax_bad_parameter(tmp_path, capsys):
    out = tmp_path / "out"
    rc, err = _run(capsys, ["triax", "--preset", "tiny", "--set", "size=abc", "-o", str(out)])
    assert rc == 2 and len(err) == 1 and "size" in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("line,words", [
    ('G = "abc"', "material G: must be a number"),
    ("phi0_deg = nan", "material phi0_deg: must be finite"),
    ("floor = -1.0", "material floor: -1 is out of range"),
    ("nu = 0.7", "material nu: 0.7 is out of range"),
])
def test_bad_material_file_one_line_exit_2_nothing_written(tmp_path, capsys, line, words):
    mat = tmp_path / "sand.toml"
    mat.write_text(line + "\n")
    out = tmp_path / "fe"
    rc, err = _run(capsys, ["layer", "--rn", "0.3", "--material", str(mat), "-o", str(out)])
    assert rc == 2 and len(err) == 1 and words in err[0], err
    assert not out.exists()
