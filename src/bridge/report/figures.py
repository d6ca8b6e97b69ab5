"""The report's figures (PNG, like the paper's): each ``fig_*(data, folder)`` draws one from a
:class:`~bridge.report.data.ReportData`, writes ``folder/<name>.png`` atomically and returns
its path relative to the output folder (``report/<name>.png``), or None with no data for it.

matplotlib (Agg) and numpy are imported only when a figure is drawn, so importing the report
stays light.  Colours: one per model (ours filled, the paper's open markers), one per R_n
(viridis, rough = dark), the same in every figure.  The figures against R_n (phi, t_s, B, A,
C) show our value per R_n; with replicates (several seeds) the mean over the runs with error
bars of ± one standard error s.e. = sd/sqrt(n) (none where a single run is there).
"""
from __future__ import annotations

import math
from functools import partial
from pathlib import Path

from dembc_common.files import atomic_output

from .. import reference
from .data import FE_MODES, FIG_DIR, MM_PER_M, MODELS, PERCENT, num

__all__ = ["fig_history", "fig_friction", "fig_ts_b_a", "fig_c", "fig_profiles", "fig_fe_dem",
           "fig_coordination", "profile_rns", "FIGURES"]

#: PNG resolution: 10 in wide figures come out ~1100 px, readable in a Markdown viewer
DPI = 110
#: marker per model (filled = ours, open = the paper)
_MARK = {"clumps": "o", "spheres": "s"}
_MODEL_COLOUR = {"clumps": "tab:blue", "spheres": "tab:red"}
#: line style of each FE wall mode in the profile figure (any other mode: dash-dot)
_MODE_STYLE = dict(zip(FE_MODES, ("-", "--", ":")))
#: colour of each FE wall mode in the FE-vs-DEM figures (the DEM is black)
_MODE_COLOUR = dict(zip(FE_MODES, ("tab:green", "tab:orange", "tab:purple")))
_DEM_COLOUR = "k"
#: the FE-vs-DEM figure: width per R_n column, height [in]; the residual window's shade
_FE_DEM_COLUMN_W, _FE_DEM_H, _FE_DEM_MIN_W = 3.4, 10.0, 6.0
_WINDOW_ALPHA = 0.12
#: the part of viridis used for R_n: its bright yellow end is unreadable on white
_VIRIDIS_SPAN = 0.9
#: light grid, small legends (font size in pt) for crowded panels
_GRID_ALPHA = 0.3
_LEGEND_FONT = 8
_SMALL_FONT = 7
#: law curves over R_n from 0 to just past the paper's largest R_n (2), in steps of 0.01
_RN_PLOT_MAX = 2.05
_RN_GRID_POINTS = 206
#: log-scale C curve from a smoothest R_n well below the paper's (eq 9 diverges at 0)
_RN_LOG_MIN = 0.005
_RN_LOG_POINTS = 200
#: the paper's A above this is off any useful scale (spheres at R_n >= 1: 1e4, Table 3);
#: such points are named in the panel instead
_A_OFF_SCALE = 5
#: the A panel's y range: the data with margins, at least [-0.02, 0.1]
_A_LOW_MARGIN, _A_HIGH_MARGIN = 1.1, 1.15
_A_YLIM_MIN = (-0.02, 0.1)
#: figure sizes [in]: a one-row panel per model (at least _ROW_MIN_W wide)
_ROW_PANEL = (6, 4.5)
_ROW_MIN_W = 9
#: error-bar cap width [pt] of the replicate means
_CAPSIZE = 3


# ============================================================================ helpers
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _subplots(*args, **kwargs):
    """``plt.subplots`` (Agg)."""
    return _plt().subplots(*args, **kwargs)


def _finish(fig, folder: Path, name: str, title: str | None = None) -> str:
    """Title and lay out ``fig``, write it to ``folder/name`` atomically and close it;
    returns the path relative to OUT."""
    if title is not None:
        fig.suptitle(title)
    fig.tight_layout()
    try:
        with atomic_output(folder / name) as tmp:
            fig.savefig(tmp, format="png", dpi=DPI)
    finally:
        _plt().close(fig)
    return f"{FIG_DIR}/{name}"


def _colours(rns):
    """One colour per R_n (viridis, rough = dark), the same in every figure."""
    rns = sorted(set(rns), reverse=True)
    cmap = _plt().get_cmap("viridis")
    n = max(len(rns) - 1, 1)
    return {rn: cmap(_VIRIDIS_SPAN * i / n) for i, rn in enumerate(rns)}


def _all_rns(data):
    return [c.rn for c in data.finished()] + [f.rn for f in data.fe] + list(reference.RN)


def _models_with_history(data):
    return [m for m in data.models() if any(c.history is not None for c in data.finished(m))]


def _rough_first(cases):
    return sorted(cases, key=lambda c: -c.rn)


def _ours(data, m, key):
    """(R_n, value, s.e.) of our finished ``m`` runs that have ``key``, smooth to rough: per
    R_n the mean over the replicates and its standard error (None for a single run)."""
    out = []
    for rn in data.rns(m):
        st = data.stat(m, rn, key)
        if st is not None and st.mean is not None:
            out.append((rn, st.mean, st.se))
    return out


def _label(data, text):
    """A legend label of our points; "mean ± s.e." added when the data has replicates."""
    return f"{text[:-1]}, mean ± s.e.)" if data.replicated and text.endswith(")") else text


def _plot_ours(ax, pts, **style):
    """Our (R_n, value, s.e.) points: with error bars of ± s.e. where any point has one
    (replicates), else a plain plot."""
    x, y = [p[0] for p in pts], [p[1] for p in pts]
    if any(p[2] is not None for p in pts):
        yerr = [float("nan") if p[2] is None else p[2] for p in pts]
        ax.errorbar(x, y, yerr=yerr, capsize=_CAPSIZE, **style)
    else:
        ax.plot(x, y, **style)


def _once(seen: set, key, label: str) -> str | None:
    """``label`` the first time ``key`` (model, R_n) is drawn, then None: the replicates of
    one R_n share its colour and one legend entry."""
    if key in seen:
        return None
    seen.add(key)
    return label


def _law_curve(laws, q, grid):
    vals = []
    for rn in grid:
        v = laws.evaluate(float(rn))[q]
        vals.append(v if math.isfinite(v) else float("nan"))
    return vals


def _plot_fitted_law(ax, data, m, q, grid):
    if m in data.laws and data.laws[m].source == "fitted":
        ax.plot(grid, _law_curve(data.laws[m].laws, q, grid), color=_MODEL_COLOUR[m], lw=1,
                label=f"{m} fitted law")


def _model_panels(data, models):
    """A figure with one panel per model in a row: ``(fig, [(ax, model)], R_n colours)``."""
    col = _colours(_all_rns(data))
    w, h = _ROW_PANEL
    fig, axs = _subplots(1, len(models), figsize=(max(_ROW_MIN_W, w * len(models)), h),
                         squeeze=False)
    return fig, list(zip(axs[0], models)), col


def _finish_u_panel(ax, ylabel, title, **legend):
    """Labels, grid and legend of a panel against u_x [mm]."""
    ax.set_xlabel("u_x [mm]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=_GRID_ALPHA)
    ax.legend(fontsize=_SMALL_FONT, **legend)


def _finish_rn_panels(axs, labels, fontsize):
    """Labels, grid and legend of panels against R_n."""
    for ax, lab in zip(axs, labels):
        ax.set_xlabel("R_n")
        ax.set_ylabel(lab)
        ax.grid(alpha=_GRID_ALPHA)
        ax.legend(fontsize=fontsize)


# ============================================================================ figures
def fig_history(data, folder) -> str | None:
    """Fig. 7: phi_w and eps_v against u_x, one line per R_n."""
    models = _models_with_history(data)
    if not models:
        return None
    col = _colours(_all_rns(data))
    fig, axs = _subplots(len(models), 2, figsize=(10, 3.6 * len(models)), squeeze=False)
    seen = set()
    for i, m in enumerate(models):
        for c in _rough_first(data.finished(m)):
            if c.history is None:
                continue
            u = MM_PER_M * c.history["u_x"]
            axs[i, 0].plot(u, c.history["phi_w_deg"], color=col[c.rn], lw=1,
                           label=_once(seen, (m, c.rn), f"R_n = {c.rn:g}"))
            axs[i, 1].plot(u, PERCENT * c.history["eps_v"], color=col[c.rn], lw=1)
        axs[i, 0].set_ylabel(f"{m}: φ_w [°]")
        axs[i, 1].set_ylabel(f"{m}: ε_v [%] (dilation +)")
        axs[i, 0].legend(fontsize=_LEGEND_FONT, ncol=2)
        for ax in axs[i]:
            ax.set_xlabel("u_x [mm]")
            ax.grid(alpha=_GRID_ALPHA)
    return _finish(fig, folder, "fig07_phi_w_eps_v.png", "Wall friction angle and volumetric "
                   "strain against the box displacement (cf. Fig. 7)")


def fig_friction(data, folder) -> str | None:
    """Fig. 8: phi_peak and phi_res against R_n, ours and Table 2."""
    if not data.models():
        return None
    fig, axs = _subplots(1, 2, figsize=(10, 4))
    for ax, key, ref in ((axs[0], "phi_peak_deg", reference.PHI_PEAK_DEG),
                         (axs[1], "phi_res_deg", reference.PHI_RES_DEG)):
        for m in MODELS:
            pts = _ours(data, m, key)
            if pts:
                _plot_ours(ax, pts, marker=_MARK[m], color=_MODEL_COLOUR[m],
                           label=_label(data, f"{m} (ours)"))
            ax.plot(reference.RN, ref[m], marker=_MARK[m], ls=":", mfc="none",
                    color=_MODEL_COLOUR[m], alpha=0.7, label=f"{m} (paper, Table 2)")
    _finish_rn_panels(axs, ("φ_w,max [°]", "φ_w,res [°]"), _LEGEND_FONT)
    return _finish(fig, folder, "fig08_phi_peak_res.png",
                   "Peak and residual wall friction against roughness (cf. Fig. 8)")


def _paper_points(ax, key, m, ylim_A):
    """The paper's ``key`` of model ``m`` (open markers); for A, widen ``ylim_A`` and name the
    points off scale instead of drawing them."""
    ref = reference.points(key, m)
    if not ref:
        return
    shown = [(r, v) for r, v in ref if key != "A" or v < _A_OFF_SCALE]
    ax.plot(*zip(*shown), marker=_MARK[m], ls="", mfc="none", color=_MODEL_COLOUR[m],
            alpha=0.7, label=f"{m} (paper)")
    if key != "A":
        return
    ylim_A[1] = max(ylim_A[1], max(v for _, v in shown))
    off = [(r, v) for r, v in ref if v >= _A_OFF_SCALE]
    if off:
        ax.text(0.5, 0.98, f"off scale, paper {m} (Table 3): " + ", ".join(
            f"A({r:g}) = {v:g}" for r, v in off), transform=ax.transAxes,
            ha="center", va="top", fontsize=_SMALL_FONT, color=_MODEL_COLOUR[m])


def fig_ts_b_a(data, folder) -> str | None:
    """Figs 13, 15, Table 3: t_s, B and A against R_n with eqs 7-8 and the fitted laws."""
    import numpy as np

    from ..laws import Laws

    if not data.models():
        return None
    grid = np.linspace(0.0, _RN_PLOT_MAX, _RN_GRID_POINTS)
    paper = Laws.paper()
    fig, axs = _subplots(1, 3, figsize=(14, 4))
    ylim_A = [0.0, 0.0]
    for m in MODELS:
        for ax, key in zip(axs, ("t_s_d50", "B", "A")):
            pts = _ours(data, m, key)
            if pts:
                _plot_ours(ax, pts, marker=_MARK[m], ls="", color=_MODEL_COLOUR[m],
                           label=_label(data, f"{m} (DEM)"))
                if key == "A":
                    ylim_A = [min(ylim_A[0], min(p[1] - (p[2] or 0.0) for p in pts)),
                              max(ylim_A[1], max(p[1] + (p[2] or 0.0) for p in pts))]
            _paper_points(ax, key, m, ylim_A)
        for ax, key in zip(axs[1:], ("B", "A")):
            _plot_fitted_law(ax, data, m, key, grid)
        for f in data.fe_cases(m):
            v = num((f.result or {}).get("t_s_d50"))
            if v is not None:
                axs[0].plot(f.rn, v, marker="x", ls="", color=_MODEL_COLOUR[m])
    axs[0].plot([], [], marker="x", ls="", color="k", label="FE layer")
    axs[0].axhline(reference.T_S_D50_EXPERIMENT_MAX, color="grey", ls="--", lw=0.8,
                   label="experiment max (section 4.2.2)")
    axs[1].plot(grid, _law_curve(paper, "B", grid), color="k", ls="--", lw=1, label="eq 8")
    axs[2].plot(grid, _law_curve(paper, "A", grid), color="k", ls="--", lw=1, label="eq 7")
    lo, hi = ylim_A
    axs[2].set_ylim(min(lo * _A_LOW_MARGIN, _A_YLIM_MIN[0]),
                    max(hi * _A_HIGH_MARGIN, _A_YLIM_MIN[1]))
    _finish_rn_panels(axs, ("t_s / d50", "B = u/u_x", "A = ω d50/u"), _SMALL_FONT)
    return _finish(fig, folder, "fig13_15_ts_B_A.png", "Shear-zone thickness (cf. Fig. 13), slip "
                   "ratio (cf. Fig. 15) and rotation ratio (Table 3) against R_n")


def fig_c(data, folder) -> str | None:
    """C = t'd50/m' against R_n (section 4.2.5, eq 9), log scale."""
    import numpy as np

    from ..laws import Laws

    if not data.models():
        return None
    fig, ax = _subplots(figsize=(6, 4))
    grid = np.geomspace(_RN_LOG_MIN, _RN_PLOT_MAX, _RN_LOG_POINTS)
    neg = []
    for m in MODELS:
        pts = _ours(data, m, "C")
        neg += [(m, r, v) for r, v, _ in pts if v <= 0]
        pos = [p for p in pts if p[1] > 0 and p[0] > 0]
        if pos:
            _plot_ours(ax, pos, marker=_MARK[m], ls="", color=_MODEL_COLOUR[m],
                       label=_label(data, f"{m} (DEM)"))
        ref = reference.points("C", m)
        ax.plot(*zip(*ref), marker=_MARK[m], ls="", mfc="none", color=_MODEL_COLOUR[m],
                alpha=0.7, label=f"{m} (paper, section 4.2.5)")
        _plot_fitted_law(ax, data, m, "C", grid)
    ax.plot(grid, _law_curve(Laws.paper(), "C", grid), color="k", ls="--", lw=1, label="eq 9")
    ax.set_xscale("log")
    ax.set_yscale("log")
    if neg:
        ax.text(0.02, 0.02, "not shown (C ≤ 0): " + ", ".join(f"{m} R_n={r:g}: {v:.3g}"
                                                             for m, r, v in neg),
                transform=ax.transAxes, fontsize=_SMALL_FONT)
    ax.set_xlabel("R_n")
    ax.set_ylabel("C = t′ d50 / m′")
    ax.grid(alpha=_GRID_ALPHA, which="both")
    ax.legend(fontsize=_SMALL_FONT)
    ax.set_title("Wall force / wall moment against R_n")
    return _finish(fig, folder, "fig24_C.png")


def profile_rns(data) -> list[float]:
    """Up to three R_n for the profile figure: the roughest, the smoothest and the middle one
    of the runs with DEM profiles (preferring those that have an FE layer too)."""
    have = sorted({c.rn for c in data.finished() if c.profiles is not None}, reverse=True)
    both = [rn for rn in have if data.fe_cases(rn=rn)]
    pool = both if len(both) >= min(3, len(have)) else have
    if len(pool) <= 3:
        return pool
    return [pool[0], pool[len(pool) // 2], pool[-1]]


def _fe_block(f, U_target):
    """The FE profile block (dict of arrays) at the saved U closest to ``U_target``."""
    import numpy as np

    p = f.profiles
    if p is None or "U" not in p or len(p["U"]) == 0:
        return None, None
    Us = np.unique(p["U"])
    U = Us[-1] if U_target is None else Us[np.argmin(np.abs(Us - U_target))]
    sel = p["U"] == U
    return {k: np.asarray(v)[sel] for k, v in p.items()}, float(U)


def _profile_lines(ax_u, ax_w, data, model, rn, dem_style: dict, fe_style):
    """u_x/u_box (``ax_u``) and omega (``ax_w``) across the height at one R_n: the DEM's
    residual-window means (profiles.csv, drawn with ``dem_style``) and each FE mode's saved
    profile at the U closest to the DEM's u_x (``fe_style(f, U)`` -> plot keywords)."""
    c = data.case(model, rn)
    U_dem = None
    if c is not None and c.profiles is not None:
        U_dem = c.r("u_x")
        h = c.profiles["h_d50"]
        if U_dem:
            ax_u.plot(c.profiles["u_x"] / U_dem, h, ms=3, lw=0.8, **dem_style)
        ax_w.plot(c.profiles["omega"], h, ms=3, lw=0.8, **dem_style)
    for f in data.fe_cases(model, rn):
        blk, U = _fe_block(f, U_dem)
        if blk is None or not U:
            continue
        style = fe_style(f, U)
        ax_u.plot(blk["u_x"] / U, blk["h_d50"], **style)
        ax_w.plot(blk["omega"], blk["h_d50"], **style)


def _profile_column(data, ax_u, ax_w, rn):
    """One R_n of Fig. 14: u_x/u_box (``ax_u``) and omega (``ax_w``), DEM and FE, per model."""
    for m in MODELS:
        _profile_lines(ax_u, ax_w, data, m, rn,
                       dict(marker=_MARK[m], color=_MODEL_COLOUR[m], label=f"{m} DEM"),
                       lambda f, U, m=m: dict(ls=_MODE_STYLE.get(f.mode, "-."), lw=1.5,
                                              color=_MODEL_COLOUR[m], alpha=0.6,
                                              label=f"{m} FE {f.mode}"))


def fig_profiles(data, folder) -> str | None:
    """Fig. 14: u_x/u_box and omega across the height, DEM against FE, three R_n."""
    rns = profile_rns(data)
    if not rns:
        return None
    fig, axs = _subplots(2, len(rns), figsize=(4.2 * len(rns), 7.5), squeeze=False)
    for j, rn in enumerate(rns):
        _profile_column(data, axs[0, j], axs[1, j], rn)
        axs[0, j].set_title(f"R_n = {rn:g}")
        axs[0, j].set_xlabel("u_x / u_box")
        axs[1, j].set_xlabel("ω [rad] (clockwise +)")
        for i in range(2):
            axs[i, j].set_ylabel("h / d50")
            axs[i, j].grid(alpha=_GRID_ALPHA)
        axs[0, j].legend(fontsize=_SMALL_FONT)
    return _finish(fig, folder, "fig14_profiles.png", "Profiles across the height at the residual "
                   "state, DEM against FE (cf. Fig. 14)")


def _phi_panel(ax, data, model, rn):
    """phi_w against u_x at one R_n: every DEM run (history.csv), each FE mode (result.json),
    the DEM's residual window shaded."""
    runs = [c for c in data.finished(model) if c.rn == rn and c.history is not None]
    for k, c in enumerate(runs):
        ax.plot(MM_PER_M * c.history["u_x"], c.history["phi_w_deg"], color=_DEM_COLOUR, lw=0.8,
                alpha=0.8, label="DEM" if k == 0 else None)
    win = runs[0].residual_window() if runs else None
    if win:
        ax.axvspan(MM_PER_M * win[0], MM_PER_M * win[1], color="grey", alpha=_WINDOW_ALPHA,
                   label="DEM residual window")
    for f in data.fe_cases(model, rn):
        h = (f.result or {}).get("history") or {}
        if h.get("U") and h.get("phi_w_deg"):
            ax.plot([MM_PER_M * u for u in h["U"]],
                    [float("nan") if v is None else v for v in h["phi_w_deg"]],
                    ls=_MODE_STYLE.get(f.mode, "-."), color=_MODE_COLOUR.get(f.mode, "tab:grey"),
                    lw=1.5, label=f"FE {f.mode}")
    _finish_u_panel(ax, "φ_w [°]", f"{model}, R_n = {rn:g}")


def _height_panels(ax_u, ax_w, data, model, rn):
    """u_x/u_box and omega across the height at one R_n: the DEM's residual-window means
    (profiles.csv) and each FE mode's saved profile at the U closest to the DEM's u_x."""
    _profile_lines(ax_u, ax_w, data, model, rn, dict(marker="o", color=_DEM_COLOUR, label="DEM"),
                   lambda f, U: dict(ls=_MODE_STYLE.get(f.mode, "-."),
                                     color=_MODE_COLOUR.get(f.mode, "tab:grey"), lw=1.5,
                                     label=f"FE {f.mode} (U = {MM_PER_M * U:.2f} mm)"))
    for ax, xlabel in ((ax_u, "u_x / u_box"), (ax_w, "ω [rad] (clockwise +)")):
        ax.set_xlabel(xlabel)
        ax.set_ylabel("h / d50")
        ax.grid(alpha=_GRID_ALPHA)
        ax.legend(fontsize=_SMALL_FONT)


def fig_fe_dem(data, folder, model: str) -> str | None:
    """FE against DEM for ``model``, one column per R_n with an FE layer (rough to smooth):
    phi_w against u_x (DEM history.csv, FE result.json), u_x/u_box and omega across the height
    (DEM profiles.csv, residual-window means; the FE profile at the DEM's u_x)."""
    rns = sorted({f.rn for f in data.fe_cases(model)}, reverse=True)
    if not rns:
        return None
    fig, axs = _subplots(3, len(rns), squeeze=False, figsize=(
        max(_FE_DEM_MIN_W, _FE_DEM_COLUMN_W * len(rns)), _FE_DEM_H))
    for j, rn in enumerate(rns):
        _phi_panel(axs[0, j], data, model, rn)
        _height_panels(axs[1, j], axs[2, j], data, model, rn)
    return _finish(fig, folder, f"fig_fe_dem_{model}.png", f"{model}: FE layer against the DEM "
                   "at each R_n (φ_w against u_x; u_x and ω across the height, residual state)")


def fig_coordination(data, folder) -> str | None:
    """Fig. 20: coordination number against u_x, with section 4.2.3's values at R_n = 1."""
    models = _models_with_history(data)
    if not models:
        return None
    fig, panels, col = _model_panels(data, models)
    seen = set()
    for ax, m in panels:
        for c in _rough_first(data.finished(m)):
            if c.history is not None and "coordination" in c.history:
                ax.plot(MM_PER_M * c.history["u_x"], c.history["coordination"], color=col[c.rn],
                        lw=1, label=_once(seen, (m, c.rn), f"R_n = {c.rn:g}"))
        ref = reference.COORDINATION_RN1[m]
        ax.axhline(ref["max"], color="k", ls="--", lw=0.8, label="paper R_n = 1, max")
        ax.axhline(ref["res"], color="k", ls=":", lw=0.8, label="paper R_n = 1, residual")
        _finish_u_panel(ax, "coordination number Z", m)
    return _finish(fig, folder, "fig20_coordination.png", "Coordination number during shearing "
                   "(cf. Fig. 20; paper values section 4.2.3)")


#: (report.json key, figure function), in the report's order
FIGURES = (("history", fig_history), ("friction", fig_friction), ("ts_B_A", fig_ts_b_a),
           ("C", fig_c), ("profiles", fig_profiles),
           *((f"fe_dem_{m}", partial(fig_fe_dem, model=m)) for m in MODELS),
           ("coordination", fig_coordination))
