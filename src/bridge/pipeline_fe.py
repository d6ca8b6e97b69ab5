"""The pipeline's FE stage: the Cosserat layer per model, R_n and wall mode, with the laws
of the fit stage (or the paper's eqs 7-9) and the FE material.

::

    OUT/fe/<model>_rn<R_n>_<mode>/  the layer (``dembc layer``'s folder): fixed for
                                 R_n >= R_crit, else kinematic (and/or static, ``fe_bc``),
                                 with the calibrated material (or S0, or a file:
                                 ``fe_material``); result.json's material_source says which

A case is skipped when ``result.json`` is there and ``pipeline_stamp.json`` records the
same inputs (the layer case, the SHA-256 of the laws and material files).  The cases run in
this process through :func:`bridge.fe.run_layer_case` (the code path of ``dembc layer``),
or as one-core dask tasks with ``--scheduler``.

This module imports only the standard library at import time.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from dembc_common.files import atomic_write_json, read_json, sha256

from . import pipeline_material as PM
from .cases import case_name
from .fe import LayerCase, UnusableLawError, run_layer_case
from .pipeline_fit import laws_path
from .pipeline_stage import StageLog, fmt

if TYPE_CHECKING:
    from .pipeline import Settings

__all__ = ["FECase", "fe_material", "fe_cases", "fe_stamp", "run_fe_case", "timed_fe_case",
           "run_fe"]


@dataclass(frozen=True)
class FECase:
    """One FE case of the pipeline: the layer (``bridge.fe.LayerCase``) and its folder."""

    model: str
    rn: float
    mode: str            #: fixed | kinematic | static (the mode applied)
    folder: Path
    laws: Path | None    #: None: the paper's eqs 7-9
    material: str        #: the LayerCase material: a TOML file, or "plastic" (S0)
    layer: LayerCase
    material_origin: str = "calibrated"     #: calibrated | S0 | file
    material_error: str | None = None       #: no calibrated material: the case fails


def fe_material(s: Settings, model: str) -> tuple[str, str, str | None]:
    """The FE material of ``model``: (LayerCase material, origin, error); see
    :func:`bridge.pipeline_material.fe_material_for`."""
    return PM.fe_material_for(s.root, s.fe_material, model)


def fe_cases(s: Settings) -> list[FECase]:
    """The FE cases of every model and R_n with the laws that are there now: the layer
    height, final displacement and normal stress of the DEM preset."""
    from dem.scenarios.shear_box import make_config

    from .laws import Laws

    out = []
    for model in s.models:
        lp = laws_path(s, model)
        laws = Laws.read(lp) if lp.exists() else Laws.paper()
        mat, origin, mat_err = fe_material(s, model)
        for rn in s.rns:
            cfg = make_config(s.preset, rn, model, s.overrides)
            if laws.evaluate(rn)["regime"] == "fully_rough":
                modes = ["fixed"]
            else:
                modes = ["kinematic", "static"] if s.fe_bc == "both" else [s.fe_bc]
            for mode in modes:
                layer = LayerCase(rn=float(rn), bc=mode, laws=str(lp) if lp.exists() else None,
                                  material=mat, height=float(cfg.height),
                                  u_max=float(cfg.profile_u), sigma_n=float(cfg.sigma_n))
                out.append(FECase(model, float(rn), mode, s.fe_root / f"{case_name(model, rn)}_{mode}",
                                  lp if lp.exists() else None, mat, layer, origin, mat_err))
    return out


def fe_stamp(case: FECase) -> dict:
    """What an FE result was made from: the layer case and the hashes of its input files."""
    mat = case.material
    return {"layer": case.layer.to_dict(),
            "laws_sha256": sha256(case.laws) if case.laws is not None else "paper eqs 7-9",
            "material_sha256": sha256(mat) if os.path.isfile(mat) else mat}


def _fe_up_to_date(case: FECase) -> bool:
    if case.material_error is not None:
        return False
    try:
        return ((case.folder / "result.json").is_file() and
                read_json(case.folder / "pipeline_stamp.json") == fe_stamp(case))
    except (OSError, json.JSONDecodeError):
        return False


def run_fe_case(case: FECase) -> tuple[str, str | None]:
    """The layer in this process (``bridge.fe.run_layer_case``, as ``dembc layer``), its
    notes in <folder>/layer.log.  Returns (status, error): status "converged",
    "not_converged" or "failed"."""
    import traceback

    case.folder.mkdir(parents=True, exist_ok=True)
    err_file = case.folder / "error.txt"
    stamp = case.folder / "pipeline_stamp.json"
    if stamp.exists():
        stamp.unlink()
    if case.material_error is not None:             # no calibrated material: no S0 instead
        msg = (f"{case.material_error}; not replaced by the generic set (rerun after fixing, "
               "or give --fe-material S0 or a material TOML file)")
        err_file.write_text(msg + "\n")
        return "failed", msg
    with open(case.folder / "layer.log", "w") as logf:
        try:
            status, _, _ = run_layer_case(
                case.layer, str(case.folder),
                note=lambda text: print(f"dembc layer: note: {text}", file=logf, flush=True))
        except Exception as exc:  # noqa: BLE001 - reported per case, the pipeline goes on
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            if isinstance(exc, UnusableLawError):         # refused, not replaced by eqs 7-9
                msg = (f"{exc.summary}; not applied (refit from more runs, or run dembc layer "
                       "--allow-unusable-laws)")
            elif not isinstance(exc, (ValueError, OSError)):
                msg = f"{type(exc).__name__}: {msg}"
            # a refused law is a verdict, not a crash: its one line is the whole error.txt
            err_file.write_text(f"{msg}\n" if isinstance(exc, UnusableLawError)
                                else traceback.format_exc())
            return "failed", msg
    if err_file.exists():
        err_file.unlink()
    atomic_write_json(stamp, fe_stamp(case))
    return status, None


def timed_fe_case(case: FECase) -> tuple[str, str | None, float]:
    """:func:`run_fe_case` and its wall time [s] (a dask task with ``--scheduler``)."""
    t0 = time.time()
    status, err = run_fe_case(case)
    return status, err, time.time() - t0


def run_fe(s: Settings, log=print) -> StageLog:
    """The FE cases that are not up to date: in this process, or with ``s.scheduler`` as dask
    tasks (one core each; each writes only its own folder)."""
    st = StageLog("fe")
    todo = []
    for case in fe_cases(s):
        if _fe_up_to_date(case):
            st.skipped.append(case.folder.name)
            log(f"fe   {case.folder.name}: result.json up to date, skipped")
        else:
            todo.append(case)
    if s.scheduler is None:
        results = [timed_fe_case(c) for c in todo]
    else:
        from .cluster import map_on_scheduler

        results = map_on_scheduler(s.scheduler, timed_fe_case, todo, log=log)
    for case, (status, err, elapsed) in zip(todo, results):
        name = case.folder.name
        if status == "failed":
            st.failed.append((name, err))
            log(f"fe   {name}: FAILED: {err} (see {case.folder}/error.txt)")
            continue
        st.ran.append(name)
        res = read_json(case.folder / "result.json")
        src = "fitted laws" if case.laws is not None else "paper eqs 7-9"
        src += f", {case.material_origin} material"
        log(f"fe   {name}: {status} in {elapsed:.1f} s ({src}): phi_w peak "
            f"{fmt(res.get('phi_w_peak_deg'), '.1f')} deg, end "
            f"{fmt(res.get('phi_w_res_deg'), '.1f')} deg, t_s = {fmt(res.get('t_s_d50'), '.1f')} d50")
    return st
