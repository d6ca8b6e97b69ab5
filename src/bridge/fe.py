"""One FE case: the Cosserat shear layer whose wall conditions come from the A, B, C laws.

:class:`LayerCase` holds what ``dembc layer`` and the pipeline's FE stage ask for (SI units);
:func:`run_layer_case` resolves the material and the laws, builds the wall condition
(``cosserat.resolve_wall``), shears the layer and writes the result folder (``result.json``,
``profiles.csv``, ``fields.xdmf``, ``material.toml``).  Both callers use this one code path.

A law the chosen wall mode applies (:data:`MODE_LAWS`) whose fit verdict is "not usable"
(``laws.json``, docs/bridge.md "Fit verdict") is refused with one line
(:class:`UnusableLawError`) unless the case allows it (``allow_unusable``).

The wall friction limit (docs/cosserat.md §5.1): an explicit ``LayerCase.phi_w_deg`` wins;
otherwise, in the kinematic and static modes (:data:`FRICTION_MODES`), the laws' residual
friction law ``phi_w`` gives phi_w = law(R_n) when the laws have one (refused like A, B, C
when not usable); without one the wall has no limit.  result.json's ``laws.friction`` says
which (docs/bridge.md, "The wall friction laws").  With the law's limit and a peak law
``phi_w_peak``, the limit weakens from phi_w_peak(R_n) to phi_w(R_n) with the accumulated
frictional wall slip, e-folding length ``LayerCase.phi_w_slip_d50`` d50 (default
:data:`WALL_SOFTENING_SLIP_D50`; 0: no weakening, the residual limit from the start).
"""
from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass

from dembc_common.validate import ConfigError

__all__ = ["LayerCase", "run_layer_case", "load_material", "material_source", "laws_values",
           "UnusableLawError",
           "MODE_LAWS", "FRICTION_MODES", "FRICTION_LAW", "WALL_IMPERFECTION_GAMMA_P",
           "WALL_IMPERFECTION_D50", "PAPER_LAWS_SOURCE", "WALL_SOFTENING_SLIP_D50"]

#: Fixed wall mode: a pre-softened wall zone (initial plastic shear strain gamma_p0 over the
#: lowest 4 d50) puts the shear band at the wall as in the DEM; without it the band forms at
#: mid-height of the layer (design note shared/design/cosserat.md, A7; docs/cosserat.md).
WALL_IMPERFECTION_GAMMA_P = 0.3
WALL_IMPERFECTION_D50 = 4.0
PAPER_LAWS_SOURCE = "paper eqs 7-9 (A = 0.5 Rn, B = 1 - Rn, C = 1/Rn)"
BC_MODES = ("kinematic", "static", "fixed")

#: The laws each wall mode applies (cosserat.interface): kinematic u_w = B U and
#: omega_w = A u_w/d50; static u_w = B U and m_w = -(d50/C) t_w; fixed u = v = omega = 0.
MODE_LAWS = {"kinematic": ("A", "B"), "static": ("B", "C"), "fixed": ()}
#: The wall modes that apply a friction limit (cosserat.interface; fixed: u = v = omega = 0)
#: and the law that gives it when the case sets none: the residual wall friction.
FRICTION_MODES = ("kinematic", "static")
FRICTION_LAW = "phi_w"
FRICTION_PEAK_LAW = "phi_w_peak"
#: The frictional wall slip [d50] over which the limit falls by 1/e from the peak to the
#: residual wall friction: fitted to the DEM's bottom-wall friction after its peak,
#: tan phi(u) = t_r + (t_p - t_r) exp(-B (u - u_peak)/s_c), on the quick box (spheres, seed 1,
#: 2026-12-18): s_c = 0.10, 0.15, 0.24, 0.18 d50 at R_n = 0.5, 0.25, 0.1, 0.01
#: (benchmarks/RESULTS.md, "FE against DEM on the quick box").
WALL_SOFTENING_SLIP_D50 = 0.15


class UnusableLawError(ValueError):
    """A law the wall mode applies is "not usable" (its fit verdict); one line.  ``summary``
    is the line without the remedy, ``problems`` maps each refused quantity to its reasons."""

    def __init__(self, source: str, problems: dict):
        self.source, self.problems = source, dict(problems)
        qs = list(self.problems)
        what = (f"law {qs[0]} is" if len(qs) == 1
                else f"laws {', '.join(qs[:-1])} and {qs[-1]} are")
        why = "; ".join(("" if len(qs) == 1 else f"{q}: ") + "; ".join(p)
                        for q, p in self.problems.items())
        self.summary = f"{source}: {what} not usable ({why})"
        super().__init__(f"{self.summary}; refit, or pass --allow-unusable-laws to apply it anyway")


@dataclass(frozen=True)
class LayerCase:
    """One FE layer: roughness R_n (>= 0), wall mode, laws file (None: the paper's eqs 7-9),
    material ("plastic" = sand set S0, "elastic", or a TOML file), layer height H [m], final
    lid displacement [m], normal stress [Pa], element height [m] (None: d50/2), spacing in U
    of the saved fields [m], wall imperfection height [d50] (None: 4 in the fixed mode of a
    plastic material, else 0), sign of the static wall relation mu = sign (d50/C) t,
    whether laws whose fit verdict is "not usable" may be applied (default: refused), and the
    wall friction angle phi_w [deg] of the Coulomb limit |tau| <= sigma_n tan phi_w at the
    wall (None: no limit; not applied in the fixed mode; docs/cosserat.md §5.1)."""

    rn: float
    bc: str = "kinematic"
    laws: str | None = None
    material: str = "plastic"
    height: float = 0.02
    u_max: float = 7e-3
    sigma_n: float = 100e3
    h: float | None = None
    save_every: float = 0.5e-3
    wall_imperfection: float | None = None
    couple_sign: float = -1.0
    allow_unusable: bool = False        #: apply laws whose fit verdict is "not usable"
    phi_w_deg: float | None = None      #: wall friction limit [deg] (None: none)
    phi_w_slip_d50: float = WALL_SOFTENING_SLIP_D50  #: slip weakening of the law's limit [d50]; 0: none

    def __post_init__(self):
        def bad(msg):
            raise ConfigError(msg)

        if not (isinstance(self.rn, (int, float)) and math.isfinite(self.rn) and self.rn >= 0):
            bad(f"--rn {self.rn}: the normalized roughness R_n must be finite and >= 0")
        if self.bc not in BC_MODES:
            bad(f"--bc {self.bc!r}: valid: {', '.join(BC_MODES)}")
        for name, v in (("--height", self.height), ("--u-max", self.u_max)):
            if not (math.isfinite(v) and v > 0):
                bad(f"{name} {v:g}: must be a positive length in metres (SI)")
        if not (math.isfinite(self.sigma_n) and self.sigma_n > 0):
            bad(f"--sigma-n {self.sigma_n:g}: must be a positive stress in Pa")
        if self.h is not None and not (math.isfinite(self.h) and self.h > 0):
            bad(f"--h {self.h:g}: must be a positive length in metres")
        if not math.isfinite(self.save_every):
            bad(f"--save-every {self.save_every:g}: must be a finite length in metres")
        if self.wall_imperfection is not None and not (
                math.isfinite(self.wall_imperfection) and self.wall_imperfection >= 0):
            bad(f"--wall-imperfection {self.wall_imperfection:g}: must be >= 0 (height in d50)")
        if self.couple_sign not in (-1.0, 1.0):
            bad(f"--couple-sign {self.couple_sign:g}: must be -1 or 1")
        if not isinstance(self.allow_unusable, bool):
            bad(f"allow_unusable {self.allow_unusable!r}: must be true or false")
        if self.phi_w_deg is not None and not (
                isinstance(self.phi_w_deg, (int, float)) and math.isfinite(self.phi_w_deg)
                and 0 <= self.phi_w_deg < 90):
            bad(f"--phi-w {self.phi_w_deg}: the wall friction angle must be in [0, 90) deg")
        if not (isinstance(self.phi_w_slip_d50, (int, float)) and math.isfinite(self.phi_w_slip_d50)
                and self.phi_w_slip_d50 >= 0):
            bad(f"--phi-w-slip {self.phi_w_slip_d50}: the softening slip must be >= 0 (in d50; "
                "0: no weakening)")

    def to_dict(self) -> dict:
        """The fields; ``phi_w_deg`` only when set (earlier pipeline stamps still match)."""
        d = asdict(self)
        if d["phi_w_deg"] is None:
            del d["phi_w_deg"]
        return d


def load_material(spec: str):
    """``plastic`` (sand set S0), ``elastic`` or a material TOML file -> cosserat Material."""
    from cosserat.material import Material

    if spec == "plastic":
        return Material.S0()
    if spec == "elastic":
        return Material.elastic()
    if not os.path.exists(spec):
        raise FileNotFoundError(f"--material {spec!r}: not 'elastic' or 'plastic' and no such file")
    return Material.from_toml(spec)


def material_source(spec: str) -> dict:
    """Which material a case used, for result.json's ``material_source``: ``{"name": "S0"}``
    (the generic sand set, ``plastic``), ``{"name": "elastic"}``, or ``{"name": "file",
    "path": absolute path, "sha256": of the file's bytes}``."""
    if spec == "plastic":
        return {"name": "S0", "path": None, "sha256": None}
    if spec == "elastic":
        return {"name": "elastic", "path": None, "sha256": None}
    from dembc_common.files import sha256

    return {"name": "file", "path": os.path.abspath(spec), "sha256": sha256(spec)}


def laws_values(path, rn: float, bc: str | None = None, *, allow_unusable: bool = False,
                note=None, friction: bool = True):
    """The laws at R_n as plain numbers: ``(evaluated {Rn, A, B, C, regime, phi_w_deg},
    source, R_crit, in_range)``; ``path`` None: the paper's eqs 7-9 (no friction law).

    With a wall mode ``bc``: the laws that mode applies (:data:`MODE_LAWS`; "fixed" where
    R_n is fully rough; plus the friction law ``phi_w`` in :data:`FRICTION_MODES` when
    ``friction`` and the laws have one) must not be "not usable", else
    :class:`UnusableLawError` (one line) unless ``allow_unusable``, which applies them with a
    note.  ``note(text)`` also hears of laws without a verdict (a version-1 laws.json:
    unchecked, applied)."""
    from .laws import Laws

    note = note or (lambda text: None)
    if path is None:
        laws, source = Laws.paper(), PAPER_LAWS_SOURCE
    else:
        if not os.path.isfile(path):
            raise FileNotFoundError(f"--laws {path!r}: no such file")
        laws, source = Laws.read(path), os.path.abspath(path)
    ev = laws.evaluate(rn)
    peak = laws.law(FRICTION_PEAK_LAW)
    ev["phi_w_peak_deg"] = None if ev.get("phi_w_deg") is None else laws.phi_w_peak_deg(rn)
    in_range = ev.get("regime") != "interface" or bool(laws.in_range(rn))
    if bc is not None:
        if bc not in MODE_LAWS:
            raise ConfigError(f"--bc {bc!r}: valid: {', '.join(BC_MODES)}")
        mode = "fixed" if ev["regime"] == "fully_rough" else bc
        applied = MODE_LAWS[mode]
        if friction and mode in FRICTION_MODES and laws.law(FRICTION_LAW) is not None:
            applied = (*applied, FRICTION_LAW)
            if peak is not None:
                applied = (*applied, FRICTION_PEAK_LAW)
        bad = {law.quantity: law.problems for law in laws.unusable(applied)}
        if bad and not allow_unusable:
            raise UnusableLawError(os.fspath(path), bad)
        if bad:
            note(f"{UnusableLawError(os.fspath(path), bad).summary}: applied anyway "
                 "(--allow-unusable-laws)")
        unchecked = [q for q in applied if laws.law(q).usable is None]
        if unchecked:
            note(f"{os.fspath(path)}: law(s) {', '.join(unchecked)} carry no fit verdict "
                 "(a version-1 laws.json): unchecked, applied")
    return ev, source, float(laws.Rn_crit), in_range


def _friction_limit(case: LayerCase, ev: dict, d50: float) -> dict:
    """The wall friction limit of the case: ``{"phi_w_deg", "from", "phi_w_peak_deg",
    "slip_soft"}`` with "from" one of "--phi-w" (the case's own, wins; constant), "law" (the
    laws' phi_w at R_n, kinematic and static modes; weakening from the peak law's value over
    ``slip_soft`` [m] = phi_w_slip_d50 d50 when the laws have ``phi_w_peak`` and the slip is
    > 0), "none" (no law: no limit) or "fixed wall" (the mode applies no limit)."""
    none = {"phi_w_peak_deg": None, "slip_soft": None}
    if case.phi_w_deg is not None:
        return {"phi_w_deg": float(case.phi_w_deg), "from": "--phi-w", **none}
    if case.bc not in FRICTION_MODES or ev["regime"] == "fully_rough":
        return {"phi_w_deg": None, "from": "fixed wall", **none}
    if ev.get("phi_w_deg") is None:
        return {"phi_w_deg": None, "from": "none", **none}
    out = {"phi_w_deg": float(ev["phi_w_deg"]), "from": "law", **none}
    if ev.get("phi_w_peak_deg") is not None and case.phi_w_slip_d50 > 0:
        out.update(phi_w_peak_deg=float(ev["phi_w_peak_deg"]),
                   slip_soft=float(case.phi_w_slip_d50) * d50)
    return out


def _progress(case: LayerCase, mode: str):
    """A tqdm bar over U [mm] and its callback for ``ShearLayer.run``."""
    import sys

    from tqdm import tqdm

    bar = tqdm(total=round(case.u_max * 1e3, 6), unit="mm", desc=f"layer {mode}",
               file=sys.stderr, mininterval=0.5,
               bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} mm [{elapsed}<{remaining}]")

    def callback(layer):
        bar.update(round(layer.U_c * 1e3, 6) - bar.n)

    return bar, callback


def run_layer_case(case: LayerCase, out, *, progress: bool = False, note=None):
    """Shear the layer of ``case`` into the folder ``out``.

    ``note(text)`` receives the one-line notes (fixed mode forced, extrapolated laws, laws
    applied although not usable or without a verdict).  A law the wall mode applies that is
    not usable raises :class:`UnusableLawError` unless ``case.allow_unusable``.
    Returns ``(status, result, mode)``: status "converged" or "not_converged" (the last
    converged state is written and ``result["status"]`` says so), mode the wall mode applied.
    result.json's ``material_source`` names the material (:func:`material_source`).  Invalid input raises ValueError /
    FileNotFoundError before anything is written."""
    from cosserat.api import run_layer
    from cosserat.interface import resolve_wall
    from cosserat.layer import ConvergenceError, LayerConfig

    note = note or (lambda text: None)
    mat = load_material(case.material)
    ev, source, rn_crit, in_range = laws_values(case.laws, case.rn, case.bc,
                                                allow_unusable=case.allow_unusable, note=note,
                                                friction=case.phi_w_deg is None)
    friction = _friction_limit(case, ev, mat.d50)
    wall = resolve_wall(case.bc, case.rn, A=ev["A"], B=ev["B"], C=ev["C"], regime=ev["regime"],
                        d50=mat.d50, Rn_crit=rn_crit, couple_sign=case.couple_sign,
                        phi_w_deg=friction["phi_w_deg"],
                        phi_w_peak_deg=friction["phi_w_peak_deg"],
                        slip_soft=friction["slip_soft"])
    for text in wall.notes:
        note(text)
    if not in_range:
        note(f"R_n = {case.rn:g} lies outside the fitted R_n range of the laws (extrapolated)")
    nimp = case.wall_imperfection
    if nimp is None:
        nimp = WALL_IMPERFECTION_D50 if (wall.mode == "fixed" and mat.model != "elastic") else 0.0
    cfg = LayerConfig(H=case.height, h=case.h, sigma_n=case.sigma_n, U_max=case.u_max,
                      save_every=case.save_every if case.save_every > 0 else None,
                      gamma0=WALL_IMPERFECTION_GAMMA_P if nimp > 0 else 0.0,
                      gamma0_zone=(0.0, nimp * mat.d50))
    cfg.check_mesh(mat)
    if os.path.exists(out) and not os.path.isdir(out):
        raise NotADirectoryError(f"-o {out!r}: exists and is not a folder")
    os.makedirs(out, exist_ok=True)
    mat.to_toml(os.path.join(out, "material.toml"))
    bar, callback = _progress(case, wall.mode) if progress else (None, None)
    extra = {"laws": {"source": source, "Rn_crit": rn_crit, "evaluated": ev, "in_range": in_range,
                      "allow_unusable": case.allow_unusable, "friction": friction},
             "material_source": material_source(case.material),
             "imperfection": {"gamma0": cfg.gamma0, "gamma0_zone": list(cfg.gamma0_zone),
                              "height_d50": nimp}}
    try:
        _, res = run_layer(mat, wall, cfg, outdir=out, callback=callback, extra=extra)
        status = "converged"
    except ConvergenceError as exc:
        res = exc.result[1]
        status = "not_converged"
    finally:
        if bar is not None:
            bar.close()
    return status, res, wall.mode
