"""Outputs of the shear layer for the DEM comparison (note §5): wall friction, profiles, files.

* Wall quantities come from the nodal reactions (``ShearLayer.wall_state``), not facet
  integrals.  ``phi_w = atan(tau / sigma_n)``, ``eps_v = v_top / H`` (dilation positive).
* Implied ratios at the wall: ``A_FE = omega_w d50 / u_w``, ``B_FE = u_w / U`` and
  ``C_FE = tau d50 / mu_w`` (``= -t d50 / mu_w``: with the sign convention A4 the wall couple
  and wall shear traction act in opposite senses, so C_FE > 0 reproduces the paper's C).
* Profiles are binned like the DEM (``5 x 5 x 1 d50`` cells moved by d50): quadrature-point
  values averaged over ``[k d50, (k+1) d50)``, weighted by ``basis.dx``, reported at the bin
  centres ``h = (k + 1/2) d50``.  Void ratio ``e = (1 + e0) J - 1`` with ``J = det F``.
* Shear-zone thickness by the DEM rule: from the height of ``max |omega|`` scan upward to the
  first height where ``|omega| <= 5 % max |omega|`` (linear interpolation), measured from the
  wall.  Also reported: the same rule on ``omega - omega_far`` (median of the upper third) and
  on ``gamma_p``.
* Files (atomic writes): ``result.json`` (schema ``dembc.fe_result`` v1), ``profiles.csv``
  (one block of rows per saved U), ``fields.xdmf`` (meshio XDMF time series in the XML data
  format, time = U; no .h5 next to the cwd) and ``fields_final.vtu``.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import platform

import numpy as np

from dembc_common.files import atomic_output, atomic_write_text

SCHEMA = "dembc.fe_result"
SCHEMA_VERSION = 1

#: profiles.csv columns (DEM-compatible names, SI units).
PROFILE_COLUMNS = ("U", "h", "h_d50", "u_x", "u_y", "omega", "void_ratio", "sigma_xy", "sigma_yx",
                   "m_y", "gamma_p")


# ---------------------------------------------------------------------- profiles and t_s
def binned_profiles(qp: dict, d50: float, H: float, e0: float, l: float) -> dict:
    """Bin quadrature-point fields into 1 d50 layers (see the module docstring).

    ``qp`` is :meth:`ShearLayer.qp_fields`.  Returns arrays (one entry per bin) ``h``, ``h_d50``,
    ``u_x``, ``u_y``, ``omega``, ``void_ratio``, ``sigma_xx``, ``sigma_yy``, ``sigma_xy``,
    ``sigma_yx``, ``m_y``, ``gamma_p``.
    """
    nb = max(1, int(math.ceil(H / d50 - 1e-9)))
    k = np.clip(np.floor(qp["y"] / d50 + 1e-12).astype(int), 0, nb - 1)
    w = qp["dx"]
    wsum = np.bincount(k, w, minlength=nb)
    avg = lambda a: np.bincount(k, a * w, minlength=nb) / np.where(wsum > 0, wsum, 1)  # noqa: E731
    s = qp["sig"]
    top = np.minimum((np.arange(nb) + 1) * d50, H)
    h = 0.5 * (np.arange(nb) * d50 + top)
    return {"h": h, "h_d50": h / d50, "u_x": avg(qp["u_x"]), "u_y": avg(qp["u_y"]),
            "omega": avg(qp["omega"]), "void_ratio": avg((1.0 + e0) * qp["J"] - 1.0),
            "sigma_xx": avg(s[:, 0]), "sigma_yy": avg(s[:, 1]), "sigma_xy": avg(s[:, 3]),
            "sigma_yx": avg(s[:, 4]), "m_y": avg(s[:, 6] * l), "gamma_p": avg(qp["gamma_p"])}


def shear_zone_thickness(h, f, frac: float = 0.05) -> float:
    """DEM rule: first height above ``argmax |f|`` where ``|f| <= frac * max |f|`` (m, from the wall).

    Linear interpolation between stations; ``nan`` if ``f`` is zero everywhere, ``h[-1]`` if it
    never falls below the threshold.
    """
    h, a = np.asarray(h, float), np.abs(np.asarray(f, float))
    if a.size == 0 or not np.any(a > 0):
        return math.nan
    i = int(np.argmax(a))
    thr = frac * a[i]
    for j in range(i + 1, a.size):
        if a[j] <= thr:
            return float(h[j - 1] + (a[j - 1] - thr) / (a[j - 1] - a[j]) * (h[j] - h[j - 1]))
    return float(h[-1])


def row_profile(layer, values: np.ndarray, level: str = "qp"):
    """Profile across the height of point values (point-major) of an x-independent layer.

    ``level="qp"``: average over the points at the same height (3 per element row for Q2);
    ``level="element"``: element-row averages.  Returns ``(y, f, dy)`` sorted by y, with ``dy``
    the height each row represents (its quadrature weight; ``sum(dy) = H``).
    """
    dx = layer.B.dx
    ne, nq = dx.shape
    if level == "element":
        f = (values.reshape(ne, nq) * dx).sum(1) / dx.sum(1)
        y = (layer.qp_y.reshape(ne, nq) * dx).sum(1) / dx.sum(1)
        w = dx.sum(1)
    else:
        f, y, w = values.ravel(), layer.qp_y, dx.ravel()
    key = np.round(y / layer.H * 1e9).astype(np.int64)
    _, inv = np.unique(key, return_inverse=True)
    ws = np.bincount(inv, w)
    return np.bincount(inv, w * y) / ws, np.bincount(inv, w * f) / ws, ws / layer.W


def band_measure(dy, f, frac: float = 0.05) -> float:
    """Total height of the rows where ``|f| > frac * max |f|`` (rows and dy from :func:`row_profile`)."""
    a = np.abs(np.asarray(f, float))
    if a.size == 0 or not np.any(a > 0):
        return 0.0
    return float(np.sum(np.asarray(dy)[a > frac * a.max()]))


def shear_zone(prof: dict) -> dict:
    """``t_s`` (omega rule), ``t_s_far`` (omega - omega_far) and ``t_s_gamma`` (gamma_p) in m."""
    om = prof["omega"]
    n = om.size
    far = float(np.median(om[n - max(1, n // 3):]))
    return {"t_s": shear_zone_thickness(prof["h"], om),
            "t_s_far": shear_zone_thickness(prof["h"], om - far),
            "t_s_gamma": shear_zone_thickness(prof["h"], prof["gamma_p"]),
            "omega_far": far}


# ---------------------------------------------------------------------- histories
def _ratio(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(b != 0, a / np.where(b != 0, b, 1), np.nan)


def histories(layer) -> dict:
    """History arrays (SI) with derived phi_w [deg], eps_v and the implied A, B, C."""
    h = layer.history
    d50 = layer.material.d50
    sn = layer.config.sigma_n if layer.top.uy == "lid" else 0.0
    U, tau, mu = np.array(h.U), np.array(h.tau), np.array(h.mu_w)
    uw, ow = np.array(h.u_w), np.array(h.omega_w)
    phi = np.degrees(np.arctan2(tau, sn)) if sn > 0 else np.full_like(tau, np.nan)
    out = {"U": U, "tau": tau, "phi_w_deg": phi, "eps_v": np.array(h.v_top) / layer.H,
           "v_top": np.array(h.v_top), "u_w": uw, "omega_w": ow, "mu_w": mu,
           "A_FE": _ratio(ow * d50, uw), "B_FE": _ratio(uw, U), "C_FE": _ratio(tau * d50, mu),
           "iterations": np.array(h.iterations), "n_plastic": np.array(h.n_plastic)}
    if getattr(layer, "fric", None) is not None:   # frictional wall: state, tau / sigma_n
        out["wall_state"] = list(h.wall_state)
        out["tau_over_sigma_n"] = tau / sn if sn > 0 else np.full_like(tau, np.nan)
    return out


def wall_friction(layer, hist: dict, snaps) -> dict | None:
    """The ``wall_friction`` record of ``result.json`` (None without a friction limit): limit,
    spring, and the wall state, actual slip and tau/sigma_n at every saved U."""
    fric = getattr(layer, "fric", None)
    if fric is None:
        return None
    wall = layer.wall
    U = np.asarray(hist["U"])
    saved = []
    for s in snaps:
        i = int(np.argmin(np.abs(U - s.U)))
        saved.append({"U": U[i], "state": hist["wall_state"][i], "u_w": hist["u_w"][i],
                      "omega_w": hist["omega_w"][i], "tau": hist["tau"][i],
                      "tau_over_sigma_n": hist["tau_over_sigma_n"][i]})
    return {"tan_phi_w": wall.tan_phi_w, "phi_w_deg": math.degrees(math.atan(wall.tan_phi_w)),
            "tau_max": fric.tau_max, "k_w": fric.k_w, "k_w_rel": wall.k_w_rel,
            "law": "tau = k_w (u_w - B U - g_p), |tau| <= sigma_n tan_phi_w (elastic-perfectly "
                   "plastic interface spring; docs/cosserat.md 5.1)",
            "n_slip": int(sum(st == "slip" for st in hist["wall_state"])),
            "first_slip_U": next((float(u) for u, st in zip(U, hist["wall_state"]) if st == "slip"), None),
            "plastic_slip": fric.gp_c, "saved": saved,
            **({} if fric.tau_res is None else {
                "tan_phi_w_peak": wall.tan_phi_w_peak,
                "phi_w_peak_deg": math.degrees(math.atan(wall.tan_phi_w_peak)),
                "slip_soft": fric.slip_soft, "tau_res": fric.tau_res,
                "accumulated_slip": fric.gamma_c, "cap_end": fric.cap(),
                "weakening": "|tau| <= tau_res + (tau_max - tau_res) exp(-gamma/slip_soft), "
                             "gamma = accumulated frictional slip (docs/cosserat.md 5.1)"})}


def _clean(v):
    """JSON-safe: numpy -> python, nan/inf -> None."""
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _versions() -> dict:
    out = {"python": platform.python_version()}
    for mod in ("numpy", "scipy", "skfem", "numba", "meshio"):
        try:
            out[mod] = __import__(mod).__version__
        except Exception:  # pragma: no cover
            out[mod] = None
    return out


def result_dict(layer, wall=None, *, status: str = "converged", message: str = "",
                extra: dict | None = None) -> dict:
    """The ``result.json`` content (schema ``dembc.fe_result`` v1, SI units).

    ``wall`` is the :class:`~cosserat.interface.WallCondition` (None for generic WallBC runs).
    """
    mat = layer.material
    d50 = mat.d50
    hist = histories(layer)
    i_pk = int(np.nanargmax(hist["phi_w_deg"])) if np.any(np.isfinite(hist["phi_w_deg"])) else \
        int(np.argmax(np.abs(hist["tau"])))
    snaps = layer.snapshots
    final = snaps[-1] if snaps else None
    zone = {}
    if final is not None:
        prof = binned_profiles(final.qp, d50, layer.H, mat.e0, mat.l)
        zone = shear_zone(prof)
        imax = int(np.argmax(np.abs(prof["omega"])))
        zone.update(omega_max=float(prof["omega"][imax]), h_omega_max=float(prof["h"][imax]))
    last = -1
    d = {
        "schema": SCHEMA, "schema_version": SCHEMA_VERSION, "status": status, "message": message,
        "units": "SI (m, Pa, rad, N); angles in *_deg fields; omega clockwise positive",
        "material": mat.to_dict(),
        "parameters": {"G": mat.G, "nu": mat.nu, "Gc": mat.Gc, "Mc": mat.Mc, "l": mat.l,
                       "d50": d50, "H": layer.H, "W": layer.W, "h": layer.h, "ny": layer.ny,
                       "sigma_n": layer.config.sigma_n, "U_max": layer.config.U_max,
                       "K0": mat.K0, "e0": mat.e0, "model": mat.model},
        "layer": layer.parameters(),
        "wall": None if wall is None else wall.to_dict(),
        "wall_mode": None if wall is None else wall.mode,
        "A": None if wall is None else wall.A, "B": None if wall is None else wall.B,
        "C": None if wall is None else wall.C,
        "history": hist,
        "phi_w_peak_deg": hist["phi_w_deg"][i_pk], "U_peak": hist["U"][i_pk],
        "tau_peak": hist["tau"][i_pk],
        "phi_w_res_deg": hist["phi_w_deg"][last], "U_res": hist["U"][last],
        "eps_v_res": hist["eps_v"][last], "v_top_res": hist["v_top"][last],
        "implied": {"A": hist["A_FE"][last], "B": hist["B_FE"][last], "C": hist["C_FE"][last],
                    "u_w": hist["u_w"][last], "omega_w": hist["omega_w"][last],
                    "mu_w": hist["mu_w"][last], "t": -hist["tau"][last]},
        "t_s": zone.get("t_s", math.nan), "t_s_d50": zone.get("t_s", math.nan) / d50,
        "t_s_far_d50": zone.get("t_s_far", math.nan) / d50,
        "t_s_gamma_d50": zone.get("t_s_gamma", math.nan) / d50,
        "omega_max": zone.get("omega_max", math.nan),
        "h_omega_max_d50": zone.get("h_omega_max", math.nan) / d50,
        "profiles_U": [s.U for s in snaps],
        "solver": dict(layer.stats),
        "versions": _versions(),
    }
    fr = wall_friction(layer, hist, snaps)
    if fr is not None:
        d["wall_friction"] = fr
    if extra:
        d.update(extra)
    return _clean(d)


# ---------------------------------------------------------------------- files
def write_result_json(path, d: dict):
    """Write ``result.json`` atomically."""
    atomic_write_text(path, json.dumps(d, indent=1, allow_nan=False) + "\n")


def profiles_table(layer) -> list[dict]:
    """Rows of ``profiles.csv``: one block per saved U (sorted), bins bottom to top."""
    mat = layer.material
    rows = []
    for s in sorted(layer.snapshots, key=lambda s: s.U):
        p = binned_profiles(s.qp, mat.d50, layer.H, mat.e0, mat.l)
        for k in range(p["h"].size):
            row = {"U": s.U}
            row.update({c: float(p[c][k]) for c in PROFILE_COLUMNS[1:]})
            rows.append(row)
    return rows


def write_profiles_csv(path, layer):
    """Write ``profiles.csv`` atomically (columns :data:`PROFILE_COLUMNS`, SI)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=PROFILE_COLUMNS, lineterminator="\n")
    w.writeheader()
    for row in profiles_table(layer):
        w.writerow({k: f"{v:.10g}" for k, v in row.items()})
    atomic_write_text(path, buf.getvalue())


def write_fields(outdir, layer, name: str = "fields"):
    """XDMF time series (XML data, time = U [m]) of all snapshots plus a VTU of the last one."""
    import meshio
    from skfem.io.meshio import to_meshio

    if not layer.snapshots:
        return []
    snaps = sorted(layer.snapshots, key=lambda s: s.U)
    m = to_meshio(layer.mesh)
    pts = m.points if m.points.shape[1] == 3 else np.c_[m.points, np.zeros(len(m.points))]

    def data(s):
        u = s.nodal["u"]
        pdata = {"u": np.c_[u, np.zeros(len(u))], "omega": s.nodal["omega"]}
        cdata = {k: [np.asarray(v, float)] for k, v in s.cell.items()}
        return pdata, cdata

    xdmf = os.path.join(outdir, f"{name}.xdmf")
    with atomic_output(xdmf) as tmp:
        with meshio.xdmf.TimeSeriesWriter(tmp, data_format="XML") as w:
            w.write_points_cells(pts, m.cells)
            for s in snaps:
                pdata, cdata = data(s)
                w.write_data(float(s.U), point_data=pdata, cell_data=cdata)
    pdata, cdata = data(snaps[-1])
    vtu = os.path.join(outdir, f"{name}_final.vtu")
    with atomic_output(vtu) as tmp:
        meshio.Mesh(pts, m.cells, point_data=pdata, cell_data=cdata).write(tmp)
    return [xdmf, vtu]


def write_outputs(outdir, layer, wall=None, *, status="converged", message="", extra=None) -> dict:
    """Write ``result.json``, ``profiles.csv``, ``fields.xdmf`` and ``fields_final.vtu`` into outdir.

    Returns the result dict.
    """
    os.makedirs(outdir, exist_ok=True)
    write_profiles_csv(os.path.join(outdir, "profiles.csv"), layer)
    files = write_fields(outdir, layer)
    d = result_dict(layer, wall, status=status, message=message, extra=extra)
    d["files"] = ["result.json", "profiles.csv"] + [os.path.basename(f) for f in files]
    write_result_json(os.path.join(outdir, "result.json"), d)
    return d
