"""InterfaceStats (stats.json): round trip, validation errors naming file and field."""
from __future__ import annotations

import json
import math

import pytest

from bridge.stats import InterfaceStats, StatsError, read_stats

D50 = 0.5e-3        # m
U_X = 7.0e-3        # m, residual box displacement (paper: u_x = 7 mm)
T_PRIME = 0.12      # N


def make_dict(Rn, A, B, C, seed=1, model="clumps", errors=None, **results) -> dict:
    """A contract-conforming stats.json dict whose raw quantities reproduce A, B, C:
    slip_u = B*u_x, omega = A*slip_u/d50, m' = t'*d50/C (A, C None -> slip_u, m' = 0)."""
    slip = B * U_X
    omega = 0.0 if A is None else A * slip / D50
    m_prime = 0.0 if C is None else T_PRIME * D50 / C
    res = {"phi_peak_deg": 40.0, "u_peak": 1.5e-3, "phi_res_deg": 30.0, "eps_v_res": 0.02,
           "coordination_max": 9.0, "coordination_res": 7.2, "u_x": U_X, "slip_u": slip,
           "B": B, "omega": omega, "A": A, "n_prime": 0.5, "t_prime": T_PRIME,
           "m_prime": m_prime, "C": C, "t_s_d50": 6.0, "inertial_number_max": 2e-4}
    res.update({f"{k}_err": v for k, v in (errors or {}).items()})
    res.update(results)
    return {"schema": "dembc.interface_stats", "schema_version": 1,
            "config": {"Rn": Rn, "d50": D50, "model": model, "sigma_n": 1e5, "e0": 0.55,
                       "box": [0.1, 0.005, 0.02], "mode": "box", "velocity": 0.062,
                       "density_scaling": 1.0, "seed": seed, "preset": "quick"},
            "results": res,
            "run": {"wall_clock_s": 12.5, "steps": 100000, "spheres": 32000, "grains": 8000},
            "files": {"history": "history.csv", "profiles": "profiles.csv"}}


def make_stats(Rn, A, B, C, **kw) -> InterfaceStats:
    return InterfaceStats.from_dict(make_dict(Rn, A, B, C, **kw))


def write_stats(folder, Rn, A, B, C, **kw):
    """Write <folder>/stats.json; return its path."""
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / "stats.json"
    p.write_text(json.dumps(make_dict(Rn, A, B, C, **kw)))
    return p


def test_round_trip_keeps_every_number(tmp_path):
    d = make_dict(0.25, 0.1, 0.7, 4.0, errors={"A": 0.01, "B": 0.02, "C": None},
                  extra_result=3.5)
    p = tmp_path / "rn0.25" / "stats.json"
    InterfaceStats.from_dict(d).write(p)
    s = read_stats(p.parent)                        # a run folder is accepted
    assert s.Rn == 0.25 and s.model == "clumps" and s.config.seed == 1
    assert s.results.A == 0.1 and s.results.B == 0.7 and s.results.C == 4.0
    assert s.err("A") == 0.01 and s.err("B") == 0.02 and s.err("C") is None
    assert s.config.box == (0.1, 0.005, 0.02) and s.config.extra == {"preset": "quick"}
    assert s.results.extra == {"extra_result": 3.5}
    # the raw quantities reproduce the ratios of the contract
    assert s.results.slip_u / s.results.u_x == pytest.approx(0.7, rel=1e-15)
    assert s.results.omega * D50 / s.results.slip_u == pytest.approx(0.1, rel=1e-15)
    assert s.results.t_prime * D50 / s.results.m_prime == pytest.approx(4.0, rel=1e-15)
    assert json.loads(p.read_text()) == d
    assert s.path == str(p) and list(p.parent.iterdir()) == [p]   # no temp file left


def test_fully_rough_run_with_null_A_is_valid():
    s = make_stats(2.0, None, 0.0, 1.0)
    assert s.results.A is None and s.results.slip_u == 0.0 and s.results.C == 1.0


def _mutate(section, key, value):
    d = make_dict(0.5, 0.2, 0.35, 2.0)
    if value is _DROP:
        del d[section][key]
    else:
        d[section][key] = value
    return d


_DROP = object()


@pytest.mark.parametrize("section,key,value,words", [
    ("results", "A", _DROP, "'results.A': missing"),
    ("config", "Rn", _DROP, "'config.Rn': missing"),
    ("config", "Rn", -0.1, "'config.Rn': -0.1 is out of range"),
    ("config", "d50", 0.5, "'config.d50': 0.5 is out of range (metres"),        # mm slip
    ("results", "eps_v_res", 2.4, "'results.eps_v_res': 2.4 is out of range (a fraction"),
    ("results", "B", 35.0, "'results.B': 35 is out of range"),                  # percent
    ("results", "u_x", 7.0, "'results.u_x': 7 is out of range (metres"),
    ("results", "phi_res_deg", float("nan"), "'results.phi_res_deg': must be finite"),
    ("results", "C", float("inf"), "'results.C': must be finite"),
    ("results", "A", "0.2", "'results.A': must be a number"),
    ("results", "A_err", -0.01, "'results.A_err': -0.01 is out of range"),
    ("config", "model", "ellipsoids", "'config.model': must be one of clumps, spheres"),
    ("config", "seed", 1.5, "'config.seed': must be an integer"),
    ("config", "box", [0.1, 0.005], "'config.box': must be [Lx, Ly, Lz]"),
    ("run", "steps", True, "'run.steps': must be an integer"),
    ("files", "history", _DROP, "'files.history': missing"),
])
def test_bad_field_names_file_and_field(tmp_path, section, key, value, words):
    p = tmp_path / "stats.json"
    p.write_text(json.dumps(_mutate(section, key, value)))   # json writes NaN/Infinity
    with pytest.raises(StatsError) as exc:
        read_stats(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: field ") and words in msg and "\n" not in msg


def test_newer_schema_version_is_refused(tmp_path):
    d = make_dict(0.5, 0.2, 0.35, 2.0)
    d["schema_version"] = 2
    p = tmp_path / "stats.json"
    p.write_text(json.dumps(d))
    with pytest.raises(StatsError, match=r"schema_version': 2 is newer than this dembc reads "
                                         r"\(1\); upgrade dembc"):
        read_stats(p)


def test_wrong_schema_and_bad_json(tmp_path):
    d = make_dict(0.5, 0.2, 0.35, 2.0)
    d["schema"] = "dembc.laws"
    with pytest.raises(StatsError, match="field 'schema': must be 'dembc.interface_stats'"):
        InterfaceStats.from_dict(d, "x.json")
    p = tmp_path / "stats.json"
    p.write_text("{\"schema\": ")
    with pytest.raises(StatsError, match="not valid JSON"):
        read_stats(p)


def test_A_given_with_zero_slip_is_an_error():
    """u = 0: A = omega*d50/u is undefined (fully rough wall), so A must be null."""
    d = make_dict(0.3, None, 0.0, 2.0)
    d["results"]["A"] = 0.15
    with pytest.raises(StatsError, match=r"'results.A': slip_u = 0, so A = omega\*d50/u is "
                                         r"undefined"):
        InterfaceStats.from_dict(d, "run.json")
    d = make_dict(0.3, 0.15, 0.7, None)
    d["results"]["C"] = 3.0
    with pytest.raises(StatsError, match="'results.C': m_prime = 0"):
        InterfaceStats.from_dict(d, "run.json")


def test_write_refuses_invalid_and_leaves_nothing(tmp_path):
    s = make_stats(0.5, 0.2, 0.35, 2.0)
    bad = InterfaceStats(config=s.config.__class__(**{**s.config.__dict__, "Rn": math.nan}),
                         results=s.results, run=s.run, files=s.files)
    with pytest.raises(StatsError, match="config.Rn"):
        bad.write(tmp_path / "stats.json")
    assert list(tmp_path.iterdir()) == []


def _with_readings(Rn, A, B, C, rotvec_factor=0.5, **kw) -> dict:
    """A run that recorded every reading of omega: rotvec = factor x accumulated,
    yade_rot = 0.1 x accumulated; A_readings as dem.scenarios.shear_output writes them."""
    d = make_dict(Rn, A, B, C, **kw)
    r = d["results"]
    om = {"accumulated": r["omega"], "rotvec": rotvec_factor * r["omega"],
          "yade_rot": 0.1 * r["omega"]}
    r.update(omega_reading="accumulated", omega_readings=om,
             A_readings={k: v * D50 / r["slip_u"] for k, v in om.items()}, A_raw=A)
    return d


def test_with_omega_reading_swaps_omega_and_A_only():
    s = InterfaceStats.from_dict(_with_readings(0.5, 0.2, 0.35, 2.0,
                                                errors={"A": 0.01, "B": 0.02, "omega": 0.1}))
    assert s.omega_reading == "accumulated" and s.with_omega_reading("accumulated") is s
    r = s.with_omega_reading("rotvec")
    assert r.omega_reading == "rotvec"
    assert r.results.omega == 0.5 * s.results.omega
    assert r.results.A == pytest.approx(0.1, rel=1e-14)        # A = omega d50/u, halved
    assert r.results.extra["A_raw"] == pytest.approx(0.1, rel=1e-14)
    for q in ("B", "C", "slip_u", "phi_res_deg", "t_s_d50"):
        assert r.value(q) == s.value(q)
    # the errors of A and omega belonged to the accumulated reading
    assert r.results.errors == {"B": 0.02}
    assert r.with_omega_reading("accumulated").results.A == pytest.approx(0.2, rel=1e-14)
    # the swapped run is still a valid stats.json
    assert InterfaceStats.from_dict(r.to_dict()).results.A == r.results.A


def test_with_omega_reading_refuses_a_run_without_it():
    s = make_stats(0.5, 0.2, 0.35, 2.0)         # written before the readings existed
    assert s.omega_reading == "accumulated"
    with pytest.raises(StatsError, match="no 'rotvec' reading of omega .*only 'accumulated'"
                                         ".*sphere_orientation=true"):
        s.with_omega_reading("rotvec")
