"""Coulomb limit at the wall (issue 18, item 1): closed forms, read-back of result.json, tangent."""
import dataclasses
import json
import math

import numpy as np
import pytest

from cosserat.api import run_layer
from cosserat.interface import WallLaws, resolve_wall
from cosserat.layer import LayerConfig, ShearLayer, TopBC, WallBC
from cosserat.material import Material
from cosserat.wall_friction import K_W_REL, WallFriction
from cosserat_closed_form import (ElasticLayer, frictional_wall, kinematic_wall_coefficients,
                                  stick_slip_transition, symmetric_tau)

# elastic benchmark (note §6a units): G = 1, Gc = G/2, l = d50 = 1, H = 10 l, sigma_n = 0.01 G
G, GC, L, H, SN, TAN = 1.0, 0.5, 1.0, 10.0, 0.01, 0.5
TAU_MAX = SN * TAN


def _elastic():
    return Material(G=G, nu=0.25, Gc=GC, l=L, d50=L, model="elastic")


def _elastic_cfg(U_max, ny=20, dU=0.01):
    return LayerConfig(H=H, ny=ny, sigma_n=SN, U_max=U_max, dU0=dU, dU_max=dU, save_every=dU,
                       h_max_over_l=None)


def _k_w(bc=None):
    return (K_W_REL if bc is None else bc.k_w_rel) * G / H


# ---------------------------------------------------------------------- the law and the API
def test_spring_return_map():
    f = WallFriction(k_w=100.0, tau_max=1.0)
    assert f.trial(0.005) == pytest.approx(0.5) and not f.slip and f.dtau == 100.0
    assert f.trial(0.03) == 1.0 and f.slip and f.dtau == 0.0 and f.gp == pytest.approx(0.02)
    f.commit()
    assert f.state == "slip" and f.trial(0.025) == pytest.approx(0.5) and not f.slip   # unloading
    assert f.trial(-0.03) == -1.0 and f.gp == pytest.approx(-0.02)                    # reverse slip
    with pytest.raises(ValueError, match="k_w"):
        WallFriction(k_w=0.0, tau_max=1.0)


def test_resolve_wall_friction_limit():
    w = resolve_wall("kinematic", 0.3)
    assert w.tan_phi_w is None and w.bc().tan_phi_w is None and not w.bc().limited
    assert "phi_w_deg" not in w.to_dict()
    w = resolve_wall("kinematic", 0.3, phi_w_deg=20.0)
    assert w.tan_phi_w == pytest.approx(math.tan(math.radians(20.0)))
    bc = w.bc()
    assert bc.limited and bc.omega_per_slip == pytest.approx(w.A / w.d50)
    assert w.to_dict()["phi_w_deg"] == pytest.approx(20.0) and "stick" in w.to_dict()["applied"]
    assert resolve_wall("static", 0.3, tan_phi_w=0.4).bc().tan_phi_w == 0.4
    laws = WallLaws(tan_phi_w=lambda r: 0.3 + 0.2 * r)
    assert resolve_wall("static", 0.5, laws=laws).tan_phi_w == pytest.approx(0.4)
    assert resolve_wall("static", 0.5, laws=laws, tan_phi_w=0.1).tan_phi_w == 0.1   # explicit wins
    w = resolve_wall("kinematic", 1.0, phi_w_deg=20.0)                                # fully rough
    assert w.mode == "fixed" and w.tan_phi_w is None and any("friction" in n for n in w.notes)
    for kw, msg in ((dict(tan_phi_w=-0.1), "tan"), (dict(phi_w_deg=90.0), "phi_w"),
                    (dict(tan_phi_w=0.3, phi_w_deg=10.0), "not both")):
        with pytest.raises(ValueError, match=msg):
            resolve_wall("kinematic", 0.3, **kw)
    with pytest.raises(ValueError, match="tan_phi_w"):
        WallBC(0.5, tan_phi_w=math.nan)


# ---------------------------------------------------------------------- closed forms
def test_effective_stiffness_closed_form():
    """c_u = G_eff / H with G_eff = G H / (H - alpha tanh(kH/2)) (rigid, rough wall and lid)."""
    c_u, c_w = kinematic_wall_coefficients(G, GC, H, L)
    lay = ElasticLayer(G, GC, H, L)
    G_eff = G * H / (H - lay.alpha * math.tanh(lay.k * H / 2))
    assert c_u * H == pytest.approx(G_eff, rel=1e-12)
    assert c_u == pytest.approx(symmetric_tau(G, GC, H, L, 1.0, 0.0), rel=1e-12)
    # superposition: tau(U, u0, omega0) of the general solution
    cf = ElasticLayer(G, GC, H, L).solve([("u", 0.0, 0.3), ("u", H, 1.0), ("omega", 0.0, 0.02),
                                          ("omega", H, 0.0)])
    assert cf.tau == pytest.approx(c_u * 0.7 + c_w * 0.02, rel=1e-12)
    # rigid wall: U* = tau_max (H / G_eff + 1 / k_w)
    k_w = _k_w()
    assert stick_slip_transition(c_u, c_w, B=0.0, a=0.0, k_w=k_w, tau_max=TAU_MAX) == \
        pytest.approx(TAU_MAX * (H / G_eff + 1 / k_w), rel=1e-14)


@pytest.mark.parametrize("B", [0.0, 0.5])
def test_frictional_wall_homogeneous_exact(B):
    """Couple-free lid and wall: homogeneous shear (the FE is exact), G_eff = G.  Lid force and
    wall slip against the closed form to 1e-6 on the stick and the slip branch."""
    bc = WallBC(B, "free", tan_phi_w=TAN)
    k_w = _k_w(bc)
    c_u, c_w = kinematic_wall_coefficients(G, GC, H, L, couple_free=True)
    U_star = stick_slip_transition(c_u, c_w, B=B, a=0.0, k_w=k_w, tau_max=TAU_MAX)
    lay = ShearLayer(_elastic(), bc, TopBC(1.0, "free", 0.0, "lid"), _elastic_cfg(2.0 * U_star)).run()
    h = lay.history
    states = set()
    for U, tau, uw, st in zip(h.U[1:], h.tau[1:], h.u_w[1:], h.wall_state[1:]):
        tc, uc, sc = frictional_wall(c_u, c_w, U, B=B, a=0.0, k_w=k_w, tau_max=TAU_MAX)
        assert st == sc
        assert tau == pytest.approx(tc, rel=1e-6)
        assert uw == pytest.approx(uc, rel=1e-6)
        states.add(st)
        if st == "slip":
            assert abs(tau - TAU_MAX) <= 1e-6 * TAU_MAX
    assert states == {"stick", "slip"}
    assert lay.wall_state()["R_top_x"] == pytest.approx(TAU_MAX, rel=1e-6)    # lid force / W


def test_frictional_wall_kinematic_cosserat():
    """Rough lid, kinematic wall omega_w = A u_w / d50 (Cosserat boundary layers).  The stick
    branch equals today's kinematic solution (to the spring compliance, ~1e-7); with the FE's
    own layer coefficients c_u, c_w the frictional closed form holds to 1e-6 on both branches;
    the FE coefficients approach the analytic ones at O(h^2) (<= 5e-4 at n_y = 40)."""
    A, B, ny = 0.25, 0.5, 40
    mat = _elastic()
    wl = resolve_wall("kinematic", 0.5, A=A, B=B, C=2.0, d50=L, tan_phi_w=TAN)
    w0 = resolve_wall("kinematic", 0.5, A=A, B=B, C=2.0, d50=L)
    one = LayerConfig(H=H, ny=ny, sigma_n=SN, U_max=1.0, dU0=1.0, dU_max=1.0, save_every=None,
                      h_max_over_l=None)
    fe_cu = ShearLayer(mat, WallBC(0.0, "fixed", 0.0), TopBC(), one).run().wall_state()["tau"]
    fe_cw = ShearLayer(mat, WallBC(0.0, "fixed", 1.0), TopBC(0.0), one).run().wall_state()["tau"]
    c_u, c_w = kinematic_wall_coefficients(G, GC, H, L)
    assert fe_cu == pytest.approx(c_u, rel=5e-4) and fe_cw == pytest.approx(c_w, rel=5e-3)
    a, k_w = A / L, _k_w()
    U_star = stick_slip_transition(fe_cu, fe_cw, B=B, a=a, k_w=k_w, tau_max=TAU_MAX)
    cfg = _elastic_cfg(1.6 * U_star, ny=ny, dU=0.1 * U_star)
    lay = ShearLayer(mat, wl.bc(), TopBC(), cfg).run()
    ref = ShearLayer(mat, w0.bc(), TopBC(), cfg).run()
    h = lay.history
    states = set()
    for i in range(1, len(h.U)):
        tc, uc, sc = frictional_wall(fe_cu, fe_cw, h.U[i], B=B, a=a, k_w=k_w, tau_max=TAU_MAX)
        assert h.wall_state[i] == sc
        assert h.tau[i] == pytest.approx(tc, rel=1e-6) and h.u_w[i] == pytest.approx(uc, rel=1e-6)
        assert h.omega_w[i] == pytest.approx(a * h.u_w[i], rel=1e-12)       # from the actual slip
        if sc == "stick":
            assert h.tau[i] == pytest.approx(ref.history.tau[i], rel=1e-6)
        states.add(sc)
    assert states == {"stick", "slip"}


# ---------------------------------------------------------------------- plastic layer, result.json
PLASTIC = dict(H=0.01, ny=20, U_max=1.5e-3, save_every=0.25e-3)   # h = d50 = l (coarsest allowed)
A_LAW, B_LAW, C_LAW, PHI_W = 0.25, 0.5, 2.0, 30.0


@pytest.fixture(scope="module")
def plastic_runs(tmp_path_factory):
    mat = Material.S0()
    out = {}
    for mode in ("kinematic", "static"):
        wc = resolve_wall(mode, 0.5, A=A_LAW, B=B_LAW, C=C_LAW, d50=mat.d50, phi_w_deg=PHI_W)
        d = tmp_path_factory.mktemp(mode)
        lay, _ = run_layer(mat, wc, LayerConfig(**PLASTIC), outdir=d)
        out[mode] = (wc, lay, json.loads((d / "result.json").read_text()))
    return out


@pytest.mark.parametrize("mode", ["kinematic", "static"])
def test_plastic_wall_law_read_back(plastic_runs, mode):
    """Issue 18 acceptance on result.json: at the limit tau = sigma_n tan phi_w (1 %); where the
    wall sticks, slip and rotation equal the law (2 %, kinematic), couple/force = C (2 %, static)."""
    wc, lay, res = plastic_runs[mode]
    d50, tan_w = lay.material.d50, math.tan(math.radians(PHI_W))
    h = res["history"]
    fr = res["wall_friction"]
    assert fr["tan_phi_w"] == pytest.approx(tan_w) and fr["k_w"] == pytest.approx(K_W_REL * 30e6 / 0.01)
    assert [s["U"] for s in fr["saved"]] == pytest.approx(res["profiles_U"])
    st = h["wall_state"]
    assert "stick" in st[1:] and "slip" in st and st.index("slip") > 1
    assert fr["first_slip_U"] == pytest.approx(h["U"][st.index("slip")])
    for i in range(1, len(h["U"])):
        U, tau, uw, om, mu = (h[k][i] for k in ("U", "tau", "u_w", "omega_w", "mu_w"))
        assert abs(tau) <= 100e3 * tan_w * (1 + 1e-9)
        if st[i] == "slip":
            assert h["tau_over_sigma_n"][i] == pytest.approx(tan_w, rel=1e-2)
            assert uw > B_LAW * U                                          # slips ahead of the law
        elif mode == "kinematic":
            assert uw == pytest.approx(B_LAW * U, rel=2e-2)
        if mode == "kinematic":
            assert om * d50 / uw == pytest.approx(A_LAW, rel=2e-2)          # from the actual slip
        else:
            assert tau * d50 / mu == pytest.approx(C_LAW, rel=2e-2)         # C_FE, stick and slip
    for s in fr["saved"]:
        assert s["state"] in ("stick", "slip")
        if s["state"] == "slip":
            assert s["tau_over_sigma_n"] == pytest.approx(tan_w, rel=1e-2)


def test_plastic_independent_of_k_w(plastic_runs):
    """k_w H / G = 1e6 instead of 1e7: the wall shear stress history moves by < 1e-6 (relative)."""
    wc, lay, _ = plastic_runs["kinematic"]
    bc = dataclasses.replace(wc.bc(), k_w_rel=1e6)
    soft = ShearLayer(lay.material, bc, TopBC(), LayerConfig(**PLASTIC)).run()
    t0, t1 = np.array(lay.history.tau), np.array(soft.history.tau)
    assert t0.shape == t1.shape and np.abs(t1 - t0).max() <= 1e-6 * np.abs(t0).max()
    assert soft.history.wall_state == lay.history.wall_state


@pytest.mark.parametrize("mode", ["kinematic", "static"])
def test_global_tangent_fd_limited(mode):
    """Q^T K_T P plus the spring against central differences (stick state, plastic increment)."""
    mat = Material.S0()
    wc = resolve_wall(mode, 0.5, A=A_LAW, B=B_LAW, C=C_LAW, d50=mat.d50, phi_w_deg=40.0)
    lay = ShearLayer(mat, wc.bc(), TopBC(), LayerConfig(ny=40, U_max=0.4e-3, save_every=None)).run()
    assert lay.fric.state == "stick"
    committed = (lay.sig_c.copy(), lay.eps_c.copy(), lay.gam_c.copy())
    d_c = lay.d_c
    lay.step(lay.U_c + 0.01e-3)
    x0, d0 = lay.x_c.copy(), lay.d_c
    lay.fric.gp_c = 0.0
    lay.sig_c, lay.eps_c, lay.gam_c = committed
    rr0 = lay._eval_reduced(x0, d0)[1]
    assert np.count_nonzero(lay.flag == 1) > 20 and d0 != d_c
    Kred = lay.reduced_tangent(lay.Dt.copy())[0].toarray()
    isom = np.zeros(lay.nred, bool)
    om = lay.basis.get_dofs(elements=True).all("u^2")
    isom[lay.cmap[om][lay.cmap[om] >= 0]] = True
    isom[lay._us] = False
    rng = np.random.default_rng(1)
    cols = np.r_[lay._us, rng.choice(lay.nred, 12, replace=False)]
    for j in cols:
        e = np.zeros(lay.nred)
        e[j] = 1e-7 if isom[j] else 1e-11
        if j == lay._us:
            e[j] = 1e-14                # k_w e = 150 Pa: stays on the stick branch
        dd = e[lay._us]
        rp = lay._eval_reduced(x0 + lay.prolong(e), d0 + dd)[1]
        rm = lay._eval_reduced(x0 - lay.prolong(e), d0 - dd)[1]
        fd = (rp - rm) / (2 * e[j])
        assert np.abs(fd - Kred[:, j]).max() <= 1e-6 * np.abs(Kred[:, j]).max()
    assert np.isfinite(rr0).all()


# ---------------------------------------------------------------------- dembc layer --phi-w
@pytest.mark.parametrize("bc", ["kinematic", "static"])
def test_cli_phi_w(tmp_path, bc):
    from bridge.cli import main

    out = tmp_path / bc
    rc = main(["layer", "--rn", "0.3", "--bc", bc, "--material", "elastic", "--u-max", "2e-4",
               "--save-every", "1e-4", "--phi-w", "5", "--quiet", "-o", str(out)])
    assert rc == 0
    d = json.loads((out / "result.json").read_text())
    assert d["wall"]["phi_w_deg"] == pytest.approx(5.0)
    fr, h = d["wall_friction"], d["history"]
    assert h["wall_state"][-1] == "slip" and h["wall_state"][1] == "stick"
    assert h["tau_over_sigma_n"][-1] == pytest.approx(math.tan(math.radians(5.0)), rel=1e-9)
    states = [s["state"] for s in fr["saved"]]          # 0.1, 0.2 mm and the peak of tau
    assert len(states) >= 2 and set(states) == {"slip"}


def test_cli_phi_w_bad_input(tmp_path, capsys):
    from bridge.cli import main
    from bridge.fe import LayerCase

    rc = main(["layer", "--rn", "0.3", "--phi-w", "95", "--quiet", "-o", str(tmp_path / "o")])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--phi-w" in err[0]
    assert "phi_w_deg" not in LayerCase(rn=0.3).to_dict()          # earlier pipeline stamps match
    assert LayerCase(rn=0.3, phi_w_deg=18.0).to_dict()["phi_w_deg"] == 18.0


# ---------------------------------------------------------------------- slip weakening
def test_spring_slip_weakening_return_map():
    """The cap falls as tau_res + (tau_max - tau_res) exp(-gamma/slip_soft), gamma the
    committed accumulated frictional slip; both parameters or neither."""
    f = WallFriction(k_w=100.0, tau_max=1.0, tau_res=0.4, slip_soft=0.05)
    assert f.cap() == 1.0
    assert f.trial(0.03) == 1.0 and f.gp == pytest.approx(0.02)        # slip at the peak cap
    f.commit()
    assert f.gamma_c == pytest.approx(0.02)
    cap = 0.4 + 0.6 * math.exp(-0.02 / 0.05)
    assert f.cap() == pytest.approx(cap, rel=1e-15)
    assert f.trial(0.05) == pytest.approx(cap, rel=1e-15) and f.slip
    f.commit()
    assert f.gamma_c == pytest.approx(0.02 + (0.05 - 0.02 - cap / 100.0))
    f.trial(-0.5)                                                   # reverse slip adds |dg_p|
    f.commit()
    assert f.gamma_c > 0.5
    for bad in (dict(tau_res=0.4), dict(slip_soft=0.1), dict(tau_res=1.5, slip_soft=0.1),
                dict(tau_res=0.4, slip_soft=0.0)):
        with pytest.raises(ValueError):
            WallFriction(k_w=100.0, tau_max=1.0, **bad)


def test_resolve_wall_slip_weakening():
    w = resolve_wall("kinematic", 0.3, phi_w_deg=20.0, phi_w_peak_deg=30.0, slip_soft=1e-4)
    bc = w.bc()
    assert bc.tan_phi_w_peak == pytest.approx(math.tan(math.radians(30.0))) and bc.slip_soft == 1e-4
    assert w.to_dict()["phi_w_peak_deg"] == pytest.approx(30.0) and "weakens" in w.to_dict()["applied"]
    w = resolve_wall("kinematic", 0.3, phi_w_deg=20.0, phi_w_peak_deg=15.0, slip_soft=1e-4)
    assert w.tan_phi_w_peak is None and any("no slip weakening" in n for n in w.notes)
    assert resolve_wall("kinematic", 1.0, phi_w_deg=20.0, phi_w_peak_deg=30.0,
                        slip_soft=1e-4).bc().tan_phi_w_peak is None              # fixed wall
    for kw in (dict(phi_w_peak_deg=30.0), dict(slip_soft=1e-4),
               dict(phi_w_peak_deg=30.0, slip_soft=-1.0)):
        with pytest.raises(ValueError):
            resolve_wall("kinematic", 0.3, phi_w_deg=20.0, **kw)
    with pytest.raises(ValueError, match="residual"):
        resolve_wall("kinematic", 0.3, phi_w_peak_deg=30.0, slip_soft=1e-4)


def test_frictional_wall_slip_weakening_homogeneous():
    """Couple-free lid and wall (homogeneous elastic shear, tau = c_u (U - u_s)) on a wall whose
    limit weakens from sigma_n tan 0.8 to sigma_n tan 0.5 over slip_soft = 0.2 l.  (1) Every
    slipping step carries exactly the cap of the previous step's accumulated plastic slip
    gamma = u_s - B U - tau/k_w (the explicit-in-gamma update, rel 1e-6).  (2) Against the
    continuous law, tau = cap(gamma(U)) with gamma(U) = (1 - B) U - tau (1/c_u + 1/k_w)
    solved exactly at each U: the error e_n = tau_n - tau(U_n) of the one-step lag obeys
    e_n <= Lip (dgamma + e_n (1/c_u + 1/k_w)) with Lip = (tau_pk - tau_res)/slip_soft the
    cap's largest slope and dgamma the largest step of gamma, so
    e_n <= Lip dgamma / (1 - Lip (1/c_u + 1/k_w)), plus 1e-6 of the peak."""
    from scipy.optimize import brentq

    B, TAN_PK, S = 0.5, 0.8, 0.2
    t_pk, t_res = SN * TAN_PK, SN * TAN
    bc = WallBC(B, "free", tan_phi_w=TAN, tan_phi_w_peak=TAN_PK, slip_soft=S)
    k_w = _k_w(bc)
    c_u, c_w = kinematic_wall_coefficients(G, GC, H, L, couple_free=True)
    U_star = stick_slip_transition(c_u, c_w, B=B, a=0.0, k_w=k_w, tau_max=t_pk)
    lay = ShearLayer(_elastic(), bc, TopBC(1.0, "free", 0.0, "lid"),
                     _elastic_cfg(U_star + 6 * S / (1 - B))).run()
    h = lay.history
    U, tau, uw = (np.asarray(v, float) for v in (h.U, h.tau, h.u_w))
    gam = uw - B * U - tau / k_w
    cap = lambda g: t_res + (t_pk - t_res) * math.exp(-g / S)               # noqa: E731
    slip = [i for i, st in enumerate(h.wall_state) if st == "slip"]
    assert len(slip) > 20 and slip[0] > 1
    for i in slip[1:]:
        assert tau[i] == pytest.approx(cap(max(gam[i - 1], 0.0)), rel=1e-6)
    dg = np.max(np.diff(np.maximum(gam[[slip[0] - 1] + slip], 0.0)))   # from the last stick step
    lip = (t_pk - t_res) / S
    bound = lip * dg / (1.0 - lip * (1 / c_u + 1 / k_w)) + 1e-6 * t_pk
    for i in slip:
        tc = brentq(lambda t: t - cap((1 - B) * U[i] - t * (1 / c_u + 1 / k_w)), t_res, t_pk)
        assert abs(tau[i] - tc) <= bound
    assert tau[-1] == pytest.approx(t_res, rel=0.01)        # 6 e-folds: within 0.25 % of the drop
    assert lay.wall_state()["R_top_x"] == pytest.approx(tau[-1], rel=1e-6)


def test_cli_phi_w_slip_bad_input(tmp_path, capsys):
    """--phi-w-slip must be >= 0 (in d50): one line, exit 2, nothing written; the field is
    in every FE stamp (a pipeline's FE cases of before the weakening rerun on resume)."""
    from bridge.cli import main
    from bridge.fe import WALL_SOFTENING_SLIP_D50, LayerCase

    rc = main(["layer", "--rn", "0.3", "--phi-w-slip", "-1", "--quiet", "-o", str(tmp_path / "o")])
    assert rc == 2 and not (tmp_path / "o").exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--phi-w-slip" in err[0]
    assert LayerCase(rn=0.3).to_dict()["phi_w_slip_d50"] == WALL_SOFTENING_SLIP_D50
