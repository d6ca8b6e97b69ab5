"""benchmarks/fe_sand_interface.py: what the FE sand needs to carry a given wall friction in
plane-strain simple shear (issue 18, fixed walls).

At critical state (psi = 0, coaxial flow) the Drucker–Prager point in simple shear carries
tau/sigma_yy = sin phi_cv on the horizontal plane (Davis' relation with psi = 0), so the
residual angle the script finds must be asin(tan phi_res) — a closed form the bisection
(tolerance 0.01 deg) and the point driver at its default gamma = 2 must meet within 0.05 deg
(at gamma = 2 S0's Gaussian decay, gamma_r = 0.5, is complete: its end value is 32 deg to
1e-5 deg; at gamma = 1 it is still 0.39 deg above, measured).
"""
from __future__ import annotations

import math

import pytest

from script_loader import load_script



def _bench():
    return load_script("benchmarks", "fe_sand_interface")


@pytest.mark.parametrize("res_deg", [28.0, 32.0])
def test_the_residual_needed_is_the_coaxial_critical_state(res_deg):
    from cosserat.material import Material

    mat = Material()                                   # the S0 sand
    r = _bench().needed(mat, peak_deg=mat.phip_deg - 5.0, res_deg=res_deg)
    expect = math.degrees(math.asin(math.tan(math.radians(res_deg))))
    assert r["coaxial_phicv_deg"] == pytest.approx(expect, abs=1e-12)
    assert r["phir_needed_deg"] == pytest.approx(expect, abs=0.05)
    # S0's own phir is asin(tan 32 deg): its simple-shear residual is 32 deg
    assert r["own_end_deg"] == pytest.approx(32.0, abs=0.05)


def test_bad_input_exits_2_with_one_line(tmp_path, capsys):
    b = _bench()
    assert b.main([str(tmp_path / "nope.toml"), "--peak", "45", "--res", "35"]) == 2
    assert b.main([str(tmp_path / "nope.toml"), "--peak", "95", "--res", "35"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--peak = 95 must be in (0, 80]" in err[1]
