"""Export a dembc box-mode shear specimen for YADE (benchmarks/yade_shear/yshear.py).

    python benchmarks/yade_shear/export_specimen.py RUN [OUT]

RUN is a dembc shear run folder (``dembc shear ... --set 'mode="box"'``) with
specimen.npz/specimen.json (the prepared specimen, the state at the start of shearing) and
config.json (the configuration the shear used).  OUT (default RUN/yade) receives, atomically:

* ``yade_input.npz``: the spheres (centres ``x``, radii ``rad``, grain index ``body``: a
  clump's members share it; the member's lever in the grain's principal frame ``pb``;
  grain centres of mass ``bx``, half-step velocities ``bv`` and spins ``bw`` [m/s, rad/s],
  orientations ``bq`` (w, x, y, z; body frame to world), masses ``bm`` [kg] and principal
  inertia ``bI`` [kg m^2], both *unscaled*), the contact histories (pairs ``p_i``, ``p_j`` with the shear
  force ``p_fs`` and rolling moment ``p_mr`` on member j [N, N m]; wall contacts ``w_member``,
  ``w_wall`` (dembc wall id), ``w_point`` [m], ``w_fs``, ``w_mr`` on the sphere) and the
  bottom saw-tooth profile ``bottom_x``, ``bottom_z`` [m] (the mesh's polyline at y = 0,
  valleys at z = 0, ridges along y);
* ``yade_input.json``: time step, damping, gravity, density scaling, the materials of the
  grains and of every wall (dembc's contact law: paper eqs 1-4, K_n = 2 E1R1 E2R2/(E1R1 +
  E2R2), K_s = nu K_n, friction tan(min(phi1, phi2)), K_r = beta K_s R1 R2, |M| <= eta
  min(R1, R2) F_n, a wall's reference radius f_w r), the wall geometry (top plane z, lateral
  planes x with their lower and upper edges z), and the loading (shear velocity, top servo
  v = clip(g (F - F*)/(K_w dt), +-vmax), sigma_n, area, u_max, history_du, residual window and
  samples).

SI units; x the shear direction, y the periodic width, z up from the groove valleys.
Spheres with contact moments and rigid clumps (``--model clumps``: each grain's members,
mass, principal inertia and orientation as dembc integrates them) are exported.
Bad input: one line on stderr, exit status 2, nothing written.
"""
from __future__ import annotations

import os
import sys

import numpy as np

from dembc_common.files import atomic_output, atomic_write_json, read_json
from dembc_common.validate import ConfigError

from dem.scenarios.shear_config import ShearBoxConfig
from dem.scenarios.shear_prep import load_specimen
from dem.walls import Plane

#: exported walls: the gap closers of the preparation sit 1 m below (GAP_CLOSER_DROP) and
#: never touch a grain while shearing
WALLS = ("bottom", "top", "left", "right")
#: round-off [m] when reading the saw-tooth polyline off the mesh (vertices at y = 0)
Y_TOL = 1e-12
#: a member's centre against its grain's centre + R(q) lever, relative to the member radius
MEMBER_TOL = 1e-9


def _fail(msg: str):
    raise ConfigError(msg)


def _profile(mesh, disp) -> tuple[np.ndarray, np.ndarray]:
    """The saw-tooth's x-z polyline (vertices on y = 0, sorted by x), displaced."""
    v = mesh.vertices
    row = v[np.abs(v[:, 1] - v[:, 1].min()) < Y_TOL]
    order = np.argsort(row[:, 0])
    return row[order, 0] + disp[0], row[order, 2] + disp[2]


def _plane_x(mesh, disp) -> dict:
    """A lateral wall (a rectangle in a plane x = const): its x and z range, displaced."""
    v = mesh.vertices + disp
    if np.ptp(v[:, 0]) > Y_TOL:
        _fail("lateral wall is not a plane x = const; export supports the box preset's walls only")
    return {"x": float(v[0, 0]), "z_lo": float(v[:, 2].min()), "z_hi": float(v[:, 2].max())}


def _check_members(run: str, B, M, width: float) -> None:
    """Each member at its grain's centre + R(q) lever (y periodic), so that YADE, which
    rebuilds a clump from its members, gets dembc's rigid body."""
    from dem.quat import rotate

    b = np.asarray(M.body)
    d = M.x - B.x[b] - rotate(B.q[b], M.pb)
    d[:, 1] -= width * np.round(d[:, 1] / width)
    err = float(np.max(np.linalg.norm(d, axis=1) / M.rad)) if len(d) else 0.0
    if err > MEMBER_TOL:
        _fail(f"{run}: a member lies {err:.3g} radii off its grain's frame (tolerance {MEMBER_TOL:g}); "
              "the specimen's members and bodies disagree")


def export(run: str, out: str) -> dict:
    """Write OUT/yade_input.npz and .json from the run folder ``run``; returns the JSON."""
    for name in ("specimen.npz", "specimen.json"):
        if not os.path.isfile(os.path.join(run, name)):
            _fail(f"{run}: no {name} (a dembc shear run folder of the box mode is needed)")
    cfg_path = os.path.join(run, "config.json")
    cfg = ShearBoxConfig.from_dict(read_json(cfg_path)["config"] if os.path.isfile(cfg_path)
                                   else read_json(os.path.join(run, "specimen.json"))["config"])
    if cfg.mode != "box":
        _fail(f"{run}: mode = {cfg.mode!r}; yshear.py replicates the box mode only "
              "(valid: a run made with --set 'mode=\"box\"')")
    sp = load_specimen(run, cfg)
    s = sp.system
    s.finalize()
    if s.contact.stiffness != "radius":
        _fail(f"{run}: contact stiffness {s.contact.stiffness!r}; only the paper's radius law is exported")
    if abs(s.gravity[0]) + abs(s.gravity[1]) > 0:
        _fail(f"{run}: gravity {s.gravity.tolist()} is not along z")
    walls = {k: sp.walls[k] for k in WALLS}
    B, M, WS = s.B, s.M, s.WS
    cs = s.contacts()
    fs = cs.force - cs.fn[:, None] * cs.normal
    wfs = cs.w_force - cs.w_fn[:, None] * cs.w_normal
    keep = np.isin(cs.w_wall, list(walls.values()))
    bx, bz = _profile(s.walls[walls["bottom"]].geometry, WS.disp[walls["bottom"]])
    _check_members(run, B, M, cfg.width)
    os.makedirs(out, exist_ok=True)
    with atomic_output(os.path.join(out, "yade_input.npz")) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, x=M.x, rad=M.rad, body=M.body, pb=M.pb, bx=B.x, bv=B.v, bw=B.w, bq=B.q, bm=B.m,
                     bI=B.I, bflag=B.flag, p_i=cs.i, p_j=cs.j, p_fs=fs, p_mr=cs.moment,
                     w_member=cs.w_member[keep], w_wall=cs.w_wall[keep],
                     w_point=cs.w_point[keep], w_fs=wfs[keep], w_mr=cs.w_moment[keep],
                     bottom_x=bx, bottom_z=bz)

    def material(m: int) -> dict:
        mt = s.materials[m]
        return {"E": mt.E_c, "nu": mt.nu_c, "friction_deg": mt.friction_deg, "density": mt.density,
                "rolling": bool(s.C.roll_on[m, m]), "beta": mt.beta, "eta": mt.eta}

    top = s.walls[walls["top"]].geometry
    if not isinstance(top, Plane) or abs(abs(top.normal[2]) - 1) > 1e-12:
        _fail(f"{run}: the top wall is not a plane z = const")
    geom = {"top": {"z": float(top.point[2] + WS.disp[walls["top"], 2])},
            "left": _plane_x(s.walls[walls["left"]].geometry, WS.disp[walls["left"]]),
            "right": _plane_x(s.walls[walls["right"]].geometry, WS.disp[walls["right"]]),
            "bottom": {"x_lo": float(bx[0]), "x_hi": float(bx[-1])}}
    v = cfg.shear_velocity
    meta = {
        "source": os.path.abspath(run), "model": cfg.model, "n_grains": int(s.n_bodies),
        "n_members": int(s.n_members), "e0": sp.info.get("e0"),
        "dt": s.dt, "damping": s.damping, "gravity": s.gravity.tolist(), "mass_scale": s.mass_scale,
        "width": cfg.width, "length": cfg.length, "d50": cfg.d50, "h_g": cfg.h_g,
        "grain_material": material(int(M.mat[0])),
        "walls": {k: {"id": int(w), "radius_factor": float(WS.radf[w]),
                      "material": material(int(WS.mat[w])), **geom[k]} for k, w in walls.items()},
        "shear": {"velocity": v, "servo_gain": cfg.servo_gain,
                  "servo_vmax": cfg.servo_vmax_factor * v, "sigma_n": cfg.sigma_n,
                  "area": cfg.area, "target_force": cfg.sigma_n * cfg.area, "u_max": cfg.u_max,
                  "history_du": cfg.history_du, "snapshot_du": cfg.snapshot_du,
                  "residual": list(cfg.residual),
                  "residual_snapshots": cfg.residual_snapshots,
                  "lateral_walls": cfg.lateral_walls, "z_top0": float(sp.top_height())},
        "contacts": {"pairs": int(len(cs.i)),
                     "walls": {k: int(np.sum(cs.w_wall == w)) for k, w in walls.items()}},
        # the dembc force of the grains on each wall in the last step (N), for yshear's check
        "wall_force": {k: WS.force[w].tolist() for k, w in walls.items()},
    }
    if len(set(int(m) for m in M.mat)) != 1:
        _fail(f"{run}: grains of several materials; export supports one grain material")
    atomic_write_json(os.path.join(out, "yade_input.json"), meta, indent=1)
    return meta


def main(argv=None) -> int:
    a = sys.argv[1:] if argv is None else argv
    if len(a) not in (1, 2):
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    run = a[0]
    out = a[1] if len(a) > 1 else os.path.join(run, "yade")
    try:
        meta = export(run, out)
    except ConfigError as exc:
        print(f"export_specimen: {exc}", file=sys.stderr)
        return 2
    print(f"{out}: {meta['n_grains']} {meta['model']}, e0 {meta['e0']:.4f}, dt {meta['dt']:.4g} s, "
          f"v {meta['shear']['velocity']:.4g} m/s, {meta['contacts']['pairs']} pairs, wall "
          f"contacts {meta['contacts']['walls']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
