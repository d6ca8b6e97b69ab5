"""Each example in examples/ runs at its smallest size and pins one number (design rule 6).

The DEM examples use the tiny preset (not physics, a smoke test of the story); the numbers
pinned are the ones that must hold whatever the preset: the wall friction a sliding
specimen reaches, an ordinary least-squares identity, the wall condition applied by the
FE, static equilibrium on an imported wall, and a closed-form shape descriptor.
"""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from script_loader import load_script

# the DEM kernels compiled once for the whole run (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("dem_kernels_compiled")

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load(name):
    return load_script("examples", name)


def test_every_example_has_a_story_and_a_small_main():
    files = sorted(EXAMPLES.glob("ex*.py"))
    assert [f.stem[:4] for f in files] == ["ex01", "ex02", "ex03", "ex04", "ex05"]
    for f in files:
        mod = load(f.stem)
        assert mod.__doc__ and len(mod.__doc__.split()) > 80, f.name       # tells a story
        assert "--small" in mod.__doc__ and callable(mod.main)


def test_ex01_smooth_wall_slides_at_the_grain_wall_friction(tmp_path):
    r = load("ex01_first_shear").main(small=True, out=str(tmp_path / "ex01"))
    # R_n = 0.01: the sand slides on the wall, phi_w,res -> the contact friction (18 deg;
    # the paper's Table 2 has 18 deg too)
    assert r["wall_friction_deg"] == 18.0
    assert r["phi_res_deg"] == pytest.approx(18.0, abs=1.0)
    assert r["B"] > 0.8                                                      # mostly slip


def test_ex02_fitted_slope_is_the_least_squares_slope(tmp_path):
    r = load("ex02_sweep_and_fit").main(small=True, out=str(tmp_path / "ex02"))
    assert r["a"] == pytest.approx(r["a_ols"], rel=1e-6)
    assert r["a_ols"] == pytest.approx(sum(x * a for x, a in zip(r["Rn"], r["A"]))
                                       / sum(x * x for x in r["Rn"]), rel=1e-12)
    assert Path(r["laws"]).is_file()


def test_ex03_fe_wall_applies_the_law(tmp_path):
    r = load("ex03_fe_layer_with_laws").main(small=True, out=str(tmp_path / "ex03"))
    # the laws fitted to the paper's values (docs/bridge.md): B = 1 - 1.2557 R_n at R_n = 0.3
    assert r["B_law"] == pytest.approx(1 - 4051 / 3226 * 0.3, rel=1e-4)
    assert r["B_fe"] == pytest.approx(r["B_law"], rel=1e-9)                 # u_w = B U
    assert r["C_fe_static"] == pytest.approx(r["C_law"], rel=1e-6)          # mu = -(d50/C) t


def test_ex04_imported_wall_carries_the_weight(tmp_path):
    r = load("ex04_own_wall_mesh").main(small=True, out=str(tmp_path / "ex04"))
    assert r["ratio"] == pytest.approx(1.0, abs=1e-3)
    assert (tmp_path / "ex04" / "wall.stl").is_file()


def test_ex05_template_ci1_matches_the_closed_form(tmp_path):
    mod = load("ex05_own_clump_template")
    r = mod.main(small=True, out=str(tmp_path / "ex05"))
    # three spheres r = 0.5 in a row, 0.5 apart: V = 4 pi r^3 - 2 pi (4r + a)(2r - a)^2/12
    exact = math.pi * 2.0 ** 3 / 6 / (4 * math.pi * 0.125 - 2 * math.pi * 2.5 * 0.25 / 12)
    assert r["ci1_exact"] == pytest.approx(exact, rel=1e-12)
    assert r["ci1"] == pytest.approx(exact, abs=4 * r["ci1_err"])
    assert r["d_circ"] == pytest.approx(2.0, rel=1e-6)
    assert r["spheres"] == 3 * r["grains"]                                   # the shape was used
