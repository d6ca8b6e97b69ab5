"""The typed schema of the shear test's configuration (issue 16): every field is refused in
one line naming it when given a wrong type, a value out of range, NaN or inf.  The fields
are taken from the dataclass, so a new field is covered automatically.  No DEM run."""
import dataclasses
import json
import math

import pytest

from dem.scenarios import shear_box as sb
from dembc_common.validate import ConfigError, schema_of

SCHEMA = schema_of(sb.ShearBoxConfig)
NUMERIC = sorted(k for k, (t, _) in SCHEMA.items() if t in ("float", "int"))
TUPLES = sorted(k for k, (t, _) in SCHEMA.items() if t == "tuple")
FIXED_LENGTH = [k for k in TUPLES if SCHEMA[k][1].length is not None]


def _refused(overrides: dict, name: str) -> str:
    """The message of make_config("quick", ...) and of the direct constructor: one line,
    a ConfigError (a ValueError), naming the field."""
    with pytest.raises(ConfigError) as err:
        sb.make_config("quick", overrides=overrides)
    msg = str(err.value)
    assert "\n" not in msg and name in msg, msg
    base = sb.make_config("quick").to_dict()
    base.update(overrides)
    with pytest.raises(ValueError) as err2:   # the frozen dataclass checks itself too
        sb.ShearBoxConfig(**{k: tuple(v) if k in TUPLES and isinstance(v, list) else v
                             for k, v in base.items()})
    assert name in str(err2.value) and "\n" not in str(err2.value)
    return msg


def test_every_field_has_a_schema_and_the_defaults_are_valid():
    for f in dataclasses.fields(sb.ShearBoxConfig):
        assert "schema" in f.metadata, f"{f.name} is not declared with param(...)"
    sb.ShearBoxConfig()
    for preset in sb.PRESETS:
        for model in ("spheres", "clumps"):
            sb.make_config(preset, 1.0, model)
    assert len(NUMERIC) >= 35 and "residual" in FIXED_LENGTH


@pytest.mark.parametrize("name", NUMERIC)
def test_numeric_field_refuses_a_string(name):
    msg = _refused({name: "abc"}, name)
    assert msg.startswith(f"{name}: must be ") and "'abc'" in msg


@pytest.mark.parametrize("name", NUMERIC)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_numeric_field_refuses_nan_and_inf(name, value):
    msg = _refused({name: value}, name)
    assert msg.startswith(f"{name}: must be ")


@pytest.mark.parametrize("name", [k for k in NUMERIC if SCHEMA[k][1].range.lo > -math.inf])
def test_numeric_field_refuses_a_negative_below_its_range(name):
    t, spec = SCHEMA[name]
    lo = spec.range.lo
    value = -1 if not spec.range.contains(-1) else lo - 1      # -1 is a sentinel for some
    value = int(value) if t == "int" else float(value)
    msg = _refused({name: value}, name)
    assert "out of range" in msg and spec.range.describe() in msg


@pytest.mark.parametrize("name", [k for k, (t, _) in SCHEMA.items() if t == "int"])
def test_int_field_refuses_a_fraction(name):
    msg = _refused({name: 1.5}, name)
    assert msg.startswith(f"{name}: must be ") and "1.5" in msg


def test_seed_1_5():
    msg = _refused({"seed": 1.5}, "seed")
    assert msg.startswith("seed: must be ") and "(>= 0), got 1.5" in msg


@pytest.mark.parametrize("name", FIXED_LENGTH)
def test_fixed_length_tuple_refuses_other_lengths(name):
    n = SCHEMA[name][1].length
    for bad in ([1e-4] * (n - 1), [1e-4] * (n + 1), []):
        msg = _refused({name: bad}, name)
        assert f"must hold {n} numbers" in msg


@pytest.mark.parametrize("name", TUPLES)
def test_tuple_field_refuses_a_scalar_and_bad_elements(name):
    assert "must be a list" in _refused({name: 0.5}, name)
    assert "must be a list" in _refused({name: "abc"}, name)
    n = SCHEMA[name][1].length or 1
    for bad in (math.nan, "x", -1.0):
        msg = _refused({name: [bad] * n}, f"{name}[0]")
        assert msg.startswith(f"{name}[0]: ")


def test_prep_friction_takes_any_length():
    for levels in ([], [0.0], [10.0, 5.0, 2.0, 0.0]):
        cfg = sb.make_config("quick", overrides={"prep_friction_deg": levels})
        assert cfg.prep_friction_deg == tuple(levels)
    assert sb.make_config("quick").prep_friction_levels == [3.0, 0.0]
    assert sb.make_config("quick", model="clumps").prep_friction_levels == [10.0, 5.0, 2.0, 0.0]


@pytest.mark.parametrize("name", [k for k, (t, _) in SCHEMA.items() if t == "str" and SCHEMA[k][1].choices])
def test_choice_fields_list_what_is_valid(name):
    msg = _refused({name: "nope"}, name)
    assert all(c in msg for c in SCHEMA[name][1].choices)


def test_bool_field_refuses_a_string():
    assert "true or false" in _refused({"rolling_at_walls": "yes"}, "rolling_at_walls")


def test_friction_sentinels():
    for name in ("grain_friction_deg", "top_friction_deg", "lateral_friction_deg"):
        assert "must be -1" in _refused({name: -0.5}, name)
    cfg = sb.make_config("quick", overrides={"top_friction_deg": 5.0, "lateral_friction_deg": 7.0})
    assert (cfg.top_friction, cfg.lateral_friction) == (5.0, 7.0)
    cfg = sb.make_config("quick", model="clumps")
    assert (cfg.top_friction, cfg.lateral_friction) == (26.0, 18.0)


def test_tooth_height_must_be_below_the_specimen():
    with pytest.raises(ConfigError) as err:
        sb.make_config("quick", Rn=1e9)
    msg = str(err.value)
    assert "tooth height" in msg and "valid: 0 <= Rn < 20" in msg and "\n" not in msg
    sb.make_config("quick", Rn=19.0)
    with pytest.raises(ConfigError, match="valid: 0 <= top_Rn < 20"):
        sb.make_config("quick", overrides={"top_Rn": 20.0})


def test_cross_field_checks():
    with pytest.raises(ConfigError, match="must not exceed d_max"):
        sb.make_config("quick", overrides={"d_min": 8e-4})
    with pytest.raises(ConfigError, match="whole number of grooves"):
        sb.make_config("quick_periodic", overrides={"length": 8.5e-3})
    with pytest.raises(ConfigError, match="residual window"):
        sb.make_config("quick", overrides={"residual": [6e-3, 8e-3]})
    with pytest.raises(ConfigError, match="residual window"):
        sb.make_config("quick", overrides={"residual": [7e-3, 6e-3]})
    with pytest.raises(ConfigError, match="u_profile"):
        sb.make_config("quick", overrides={"u_profile": 8e-3})
    with pytest.raises(ConfigError, match="unknown shear-test parameter"):
        sb.make_config("quick", overrides={"heigth": 0.01})


def test_explicit_rn_or_model_conflicting_with_overrides():
    with pytest.raises(ConfigError) as err:
        sb.make_config("quick", Rn=1.0, overrides={"Rn": "abc"})
    assert str(err.value) == ("--set Rn=abc (or Rn in --config) conflicts with --rn 1: "
                              "give Rn once")
    with pytest.raises(ConfigError, match="conflicts with --rn 1"):
        sb.make_config("quick", Rn=1.0, overrides={"Rn": 0.5})
    with pytest.raises(ConfigError, match="conflicts with --model clumps"):
        sb.make_config("quick", model="clumps", overrides={"model": "spheres"})
    # the same value twice is fine, and either source alone
    assert sb.make_config("quick", Rn=1.0, overrides={"Rn": 1}).Rn == 1.0
    assert sb.make_config("quick", model="clumps", overrides={"model": "clumps"}).model == "clumps"
    assert sb.make_config("quick", overrides={"Rn": 0.25}).Rn == 0.25


def test_old_config_json_stays_equal():
    """A config.json written before the schema (field order of the old dataclass, ints where
    the user typed ints) compares equal to the same configuration now."""
    old = {"Rn": 0.5, "model": "spheres", "mode": "periodic", "d50": 0.0005, "d_min": 0.00025,
           "d_max": 0.00075, "s_g_d50": 2.0, "length": 0.008, "width": 0.003, "height": 0.01,
           "sigma_n": 100000.0, "e0": 0.55, "e0_tol": 0.01, "u_max": 0.007,
           "residual": [0.006, 0.007], "u_profile": 0.0, "inertial_number": 0.00065,
           "h_ref_d50": 10.0, "velocity": 0.0, "density_scaling": 1.0, "damping": 0.08,
           "prep_damping": 0.3, "grain_friction_deg": -1.0, "wall_friction_deg": 18.0,
           "top_friction_deg": -1.0, "lateral_friction_deg": -1.0, "E_c": 300000000.0,
           "nu_c": 0.3, "density": 2600.0, "beta": 0.7, "eta": 0.4, "rolling_at_walls": True,
           "top_Rn": 1.0, "gap_d_max": 1.0, "prep_friction_deg": [], "prep_growth": 12,
           "prep_steps": 1000, "prep_max_blocks": 60, "servo_gain": 0.2,
           "servo_vmax_factor": 5.0, "dt_safety": 0.7, "history_du": 5e-05,
           "snapshot_du": 0.001, "residual_snapshots": 5, "checkpoint_s": 120.0,
           "template": "paper", "seed": 1, "threads": 0}
    cfg = sb.make_config("quick_periodic", 0.5, "spheres")
    added = {"lateral_walls", "save_residual_states",   # fields of 2026-12-18, at their defaults
             "facet_double_edge", "sphere_orientation"}  # 2026-12-24
    assert set(cfg.to_dict()) - set(old) == added and set(old) <= set(cfg.to_dict())
    now = json.loads(json.dumps(cfg.to_dict()))
    assert {k: v for k, v in now.items() if k not in added} == old
    assert sb.config_changes(old, cfg) == []
    assert sb.config_changes(dict(old, seed=1, Rn=0.5, e0_tol=0.01), cfg) == []
    assert sb.ShearBoxConfig.from_dict(old) == cfg


@pytest.mark.parametrize("args,match", [
    (["--rn", "1", "--set", "height=abc"], "height: must be a number (m, > 0), got 'abc'"),
    (["--rn", "1", "--set", "seed=1.5"], "seed: must be "),
    (["--rn", "1", "--set", "residual=[1e-4]"], "residual: must hold 2 numbers"),
    (["--rn", "1", "--set", "width=nan"], "width: must be finite"),
    (["--rn", "1", "--set", "u_max=inf"], "u_max: must be finite"),
    (["--rn", "1", "--set", "sigma_n=-1e5"], "sigma_n: -100000 is out of range (Pa, > 0)"),
    (["--rn", "1e9"], "must be below the specimen height"),
    (["--rn", "1", "--set", "Rn=abc"], "--set Rn=abc (or Rn in --config) conflicts with --rn 1"),
    (["--rn", "1", "--threads", "1", "--set", "threads=2"], "conflicts with --threads 1"),
])
def test_shear_cli_refuses_bad_values_in_one_line(tmp_path, capsys, args, match):
    from bridge.cli import main

    out = tmp_path / "run"
    assert main(["shear", *args, "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0] and err[0].startswith("dembc shear: error:"), err
    assert not out.exists()


def test_long_preset_is_the_quick_box_at_the_papers_length():
    """`long` differs from `quick` only in the box length, the paper's 100 mm (P section 4.1),
    so that the two presets isolate the length's effect (docs/shear_box.md)."""
    quick = sb.make_config("quick", 1.0, "spheres").to_dict()
    long = sb.make_config("long", 1.0, "spheres").to_dict()
    assert {k for k in quick if quick[k] != long[k]} == {"length"}
    assert long["length"] == sb.make_config("paper", 1.0, "spheres").length == 0.1
