"""The pipeline's FE material: DEM triaxial tests of each model, then the Cosserat material
calibrated from them (issue 18, item 2: "the chain calibrates its own FE material").

::

    OUT/triax/<model>/sc<kPa>k/    one DEM triaxial test per model and confining pressure
                                   (:data:`TRIAX_SIGMA_C`: 50, 200, 500 kPa), the run folder
                                   of ``dembc triax`` (config.json, history.csv, stats.json
                                   written last, run.log; error.txt on failure)
    OUT/material_<model>.toml      the Cosserat "sand" material calibrated from them
                                   (``dembc calibrate`` with its defaults, at sigma_ref = the
                                   DEM preset's sigma_n)
    OUT/calibrate_<model>.txt      the calibration table (``dembc calibrate``'s text)
    OUT/calibrate_<model>.json     the record: the runs used (path and SHA-256 of each
                                   stats.json), the options, status, error, the material's
                                   SHA-256 and, per run, phi_max / phi_res / psi of the DEM
                                   and of the element test

The FE material (``--fe-material``, :func:`check_fe_material`): ``calibrated`` (default) is
``OUT/material_<model>.toml`` as its record vouches for it, never the generic set in its
place: without a calibrated material the model's FE cases fail with one line saying why.
``S0`` is the generic sand set (docs/cosserat.md §3) and must be asked for; a material
TOML file is used as it is.  With ``S0`` or a file there is no triax and no calibrate stage.

The triax preset follows the DEM preset (:func:`triax_preset_for`: the triax preset of the
same name, else ``quick``); the triaxial tests get the sand's parameters of the DEM
overrides (:data:`SAND_KEYS`: the contact law and grain friction, not the grain size: the
triaxial grains are 10x the sand's, as in the paper) and the thread count.

Skip rules: a triax case with ``stats.json`` (or the partial record of a simulated run) is
finished; an existing ``config.json`` must hold the same configuration (threads aside).  The
calibration is skipped when its record lists the same runs with the same stats.json hashes
and options and (when it succeeded) the material file still has the recorded hash; a failed
calibration of the same runs is not retried.  The triax cases run as the DEM cases do,
through :func:`bridge.cluster.run_work`: in spawned worker processes (``--jobs`` at a time,
cores/jobs numba threads each, or ``threads``; :func:`bridge.cases.run_cases`), or with
``--scheduler`` as one-core dask tasks; each case is a :class:`bridge.cases.Case` whose
task is :func:`run_triax_case`.

The stages (:func:`run_triax`, :func:`run_calibrate`) take the pipeline's settings
(:class:`bridge.pipeline.Settings`).

This module imports only the standard library at import time.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from dembc_common.files import atomic_write_json, atomic_write_text, read_json, sha256

from .cases import Case, case_threads, check_case_config, numba_pool_at_least
from .cluster import run_work
from .pipeline_stage import StageLog, fmt, no_threads

if TYPE_CHECKING:
    from .pipeline import Settings

__all__ = ["FE_MATERIALS", "TRIAX_SIGMA_C", "SAND_KEYS", "TRIAX_DIR", "DEFAULT_TRIAX_PRESET",
           "check_fe_material", "triax_preset_for", "triax_overrides", "TriaxCase",
           "triax_cases", "check_triax_folder", "run_triax_case",
           "material_path", "calibrate_record_path", "calibrate_model", "calibrated_material",
           "fe_material_for", "CALIBRATE_SCHEMA", "triax_work", "run_triax", "run_calibrate"]

#: ``--fe-material`` words (anything else must be a material TOML file)
FE_MATERIALS = ("calibrated", "S0")
#: confining pressures of the triax stage [Pa] (issue 18: 50/200/500 kPa per model)
TRIAX_SIGMA_C = (50e3, 200e3, 500e3)
#: DEM parameters that describe the sand (contact law, grain friction, damping, clump
#: template), passed on from ``--set``/``--config`` to the triaxial tests; ``threads`` too
SAND_KEYS = ("grain_friction_deg", "E_c", "nu_c", "density", "beta", "eta", "damping",
             "template", "threads")
#: the triax run folders: OUT/TRIAX_DIR/<model>/sc<kPa>k
TRIAX_DIR = "triax"
#: the triax preset of a DEM preset without a namesake (e.g. quick_periodic, ci)
DEFAULT_TRIAX_PRESET = "quick"
CALIBRATE_SCHEMA = "dembc.pipeline_calibrate"
_CALIBRATE_SCHEMA_VERSION = 1
_FE_MATERIAL_VALID = ("valid: calibrated (the default: calibrated from the pipeline's "
                      "triaxial tests), S0 (the generic sand set) or a material TOML file")


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


# ---------------------------------------------------------------------------- options
def check_fe_material(spec) -> str:
    """``--fe-material``: "calibrated", "S0" or a material TOML file that reads as a
    :class:`cosserat.material.Material` (returned as an absolute path); ValueError with one
    line naming the value otherwise."""
    if spec in FE_MATERIALS:
        return spec
    if not isinstance(spec, (str, os.PathLike)) or not os.path.isfile(spec):
        raise ValueError(f"--fe-material {os.fspath(spec) if isinstance(spec, os.PathLike) else spec!r}: "
                         f"not a word the pipeline knows and no such file; {_FE_MATERIAL_VALID}")
    from cosserat.material import Material

    try:
        Material.from_toml(spec)
    except (ValueError, OSError) as exc:
        raise ValueError(f"--fe-material {os.fspath(spec)!r}: not a material file "
                         f"({_one_line(exc)}); {_FE_MATERIAL_VALID}") from None
    return os.path.abspath(spec)


def triax_preset_for(preset: str) -> str:
    """The triax preset of a DEM preset: the one of the same name (paper, quick, tiny), else
    :data:`DEFAULT_TRIAX_PRESET`."""
    from dem.scenarios.triaxial import PRESETS

    return preset if preset in PRESETS else DEFAULT_TRIAX_PRESET


def triax_overrides(dem_overrides: dict) -> dict:
    """The DEM overrides that the triaxial tests share (:data:`SAND_KEYS`)."""
    return {k: v for k, v in dem_overrides.items() if k in SAND_KEYS}


# ---------------------------------------------------------------------------- triax cases
@dataclass(frozen=True)
class TriaxCase:
    """One triaxial test of the pipeline: model, confining pressure [Pa], run folder, triax
    preset, overrides, numba threads."""

    model: str
    sigma_c: float
    folder: str
    preset: str
    overrides: dict
    threads: int

    @property
    def name(self) -> str:
        return f"{self.model}/{os.path.basename(self.folder)}"


def triax_cases(root, models, preset: str, overrides: dict, threads: int) -> list[TriaxCase]:
    """Every triax case of ``models`` under ``root``/triax (models outermost, then sigma_c)."""
    from .triax import run_folder_name

    return [TriaxCase(m, float(sc), os.path.join(root, TRIAX_DIR, m, run_folder_name(sc)),
                      preset, dict(overrides), int(threads))
            for m in models for sc in TRIAX_SIGMA_C]


def triax_config(case: TriaxCase):
    """The case's TriaxialConfig (ConfigError, one line, on a bad value)."""
    from dem.scenarios.triaxial import make_config

    return make_config(case.preset, case.model, case.sigma_c,
                       dict(case.overrides, threads=case.threads))


def _jsonable(d: dict) -> dict:
    return json.loads(json.dumps(d))


def _triax_changes(old: dict, cfg) -> list[str]:
    """Fields in which ``cfg`` differs from a stored triax configuration (a field added
    since the folder was written counts as its default)."""
    from dem.scenarios.triaxial import TriaxialConfig

    new, defaults = _jsonable(cfg.to_dict()), _jsonable(TriaxialConfig().to_dict())
    return sorted(k for k in set(old) | set(new)
                  if old.get(k, defaults.get(k)) != new.get(k, defaults.get(k)))


def check_triax_folder(case: TriaxCase) -> None:
    """An existing run folder must hold the same configuration (threads aside; a field added
    since counts as its default): ValueError naming the changed fields otherwise."""
    check_case_config(case.folder, triax_config(case), changes=_triax_changes)


def run_triax_case(model, sigma_c, folder, preset, ov, threads) -> tuple:
    """One triaxial test in the calling process (``dem.scenarios.triaxial.run_triaxial``: a
    finished folder is only read, the partial record of a simulated run is measured), its
    log in ``<folder>/run.log``: the task of a triax :class:`bridge.cases.Case`, run by a
    pool or dask worker (module level, so that it travels by name).  Errors come back as
    text (traceback in ``<folder>/error.txt``) so that the other cases go on.  Returns
    ``(folder, stats, error)`` like :func:`bridge.cases.run_case`."""
    import traceback

    numba_pool_at_least(threads)
    from dem.scenarios.triaxial import make_config, run_triaxial

    os.makedirs(folder, exist_ok=True)
    err = os.path.join(folder, "error.txt")
    try:
        cfg = make_config(preset, model, sigma_c, dict(ov, threads=threads))
        with open(os.path.join(folder, "run.log"), "a") as logf:
            stats = run_triaxial(cfg, folder, log=lambda *a: print(*a, file=logf, flush=True),
                                 progress=False)
        if os.path.exists(err):
            os.remove(err)
        return folder, stats, None
    except Exception as exc:  # noqa: BLE001 - reported per case, the pipeline goes on
        with open(err, "w") as f:
            f.write(traceback.format_exc())
        return folder, None, f"{type(exc).__name__}: {_one_line(exc)}"


# ---------------------------------------------------------------------------- calibration
def material_path(root, model: str) -> Path:
    return Path(root) / f"material_{model}.toml"


def calibrate_record_path(root, model: str) -> Path:
    return Path(root) / f"calibrate_{model}.json"


def _stats_file(folder: Path) -> Path | None:
    from .triax import PARTIAL_FILE, STATS_FILE

    for name in (STATS_FILE, PARTIAL_FILE):
        if (folder / name).is_file():
            return folder / name
    return None


def _inputs(folders) -> list[dict] | None:
    """``[{"run", "stats", "sha256"}]`` of the finished runs, None when one is unfinished."""
    out = []
    for f in map(Path, folders):
        p = _stats_file(f)
        if p is None:
            return None
        out.append({"run": f.name, "stats": os.path.realpath(p), "sha256": sha256(p)})
    return out


def _options(sigma_ref: float) -> dict:
    from .calibrate import DEFAULT_OPTIONS

    return {"sigma_ref": float(sigma_ref), **DEFAULT_OPTIONS}


def _record_current(rec: dict, mat: Path) -> bool:
    """A "calibrated" record's material file is there with the recorded hash."""
    return mat.is_file() and rec.get("material_sha256") == sha256(mat)


def calibrated_material(root, model: str) -> tuple[Path, str | None]:
    """``(OUT/material_<model>.toml, error)``: error None when the calibrate record says
    "calibrated" and the file has the recorded hash, else one line saying why not."""
    mat, rec_p = material_path(root, model), calibrate_record_path(root, model)
    try:
        rec = read_json(rec_p)
    except (OSError, ValueError):
        return mat, (f"no calibrated material for {model} ({rec_p.name} missing or unreadable: "
                     "the triax and calibrate stages have not run)")
    if rec.get("status") != "calibrated":
        return mat, f"no calibrated material for {model} (calibration failed: {rec.get('error')})"
    if not _record_current(rec, mat):
        return mat, (f"no calibrated material for {model} ({mat.name} is missing or not the "
                     f"file {rec_p.name} records)")
    return mat, None


def fe_material_for(root, spec: str, model: str) -> tuple[str, str, str | None]:
    """What the FE cases of ``model`` use for ``--fe-material spec``: ``(material for
    bridge.fe.LayerCase, origin "calibrated" | "S0" | "file", error or None)``; the error
    (no calibrated material) fails those cases."""
    if spec == "S0":
        return "plastic", "S0", None
    if spec == "calibrated":
        mat, err = calibrated_material(root, model)
        return str(mat), "calibrated", err
    return spec, "file", None


def calibrate_model(root, model: str, folders, sigma_ref: float, log=print) -> tuple[str, str | None]:
    """Calibrate ``OUT/material_<model>.toml`` from the triax run ``folders`` of ``model``
    (``dembc calibrate``'s defaults, :data:`bridge.calibrate.DEFAULT_OPTIONS`, at
    ``sigma_ref`` [Pa]).  Returns ``(status, error)``: "skipped" (up to date, or failed
    before on the same runs), "ran", or "failed" (unfinished runs, a run breaking the triax
    contract, a misfit beyond the tolerance: no material file, the FE cases of the model
    fail)."""
    root = Path(root)
    mat, rec_p = material_path(root, model), calibrate_record_path(root, model)
    txt = root / f"calibrate_{model}.txt"
    inputs, options = _inputs(folders), _options(sigma_ref)
    try:
        old = read_json(rec_p)
    except (OSError, ValueError):
        old = None
    base = {"schema": CALIBRATE_SCHEMA, "schema_version": _CALIBRATE_SCHEMA_VERSION,
            "model": model, "inputs": inputs, "options": options}
    if inputs is None:
        unfinished = [Path(f).name for f in folders if _stats_file(Path(f)) is None]
        msg = f"triax run(s) {', '.join(unfinished)} not finished"
        _fail(rec_p, mat, {**base, "inputs": None}, msg, old)
        log(f"calibrate {model}: FAILED: {msg}; the {model} FE cases have no material")
        return "failed", msg
    if isinstance(old, dict) and {k: old.get(k) for k in base} == base:
        if old.get("status") == "calibrated" and _record_current(old, mat):
            log(f"calibrate {model}: {mat.name} up to date ({len(inputs)} runs), skipped")
            return "skipped", None
        if old.get("status") == "failed":
            log(f"calibrate {model}: failed before on the same runs ({old.get('error')}), "
                "skipped")
            return "skipped", old.get("error")
    from .calibrate import DEFAULT_OPTIONS as D
    from .calibrate import calibrate_runs, calibration_summary, format_calibration
    from .triax import read_run

    t0 = time.time()
    try:
        runs = [read_run(f) for f in folders]
        cal = calibrate_runs(runs, sigma_ref, pick=D["pick"], tol_deg=D["tol_deg"],
                             mode=D["mode"], dilatancy=D["dilatancy"], elastic=D["elastic"])
        text = format_calibration(cal)
        summary = calibration_summary(cal)
        cal.check()                         # a run used missing phi_max/phi_res by > tol_deg
    except (ValueError, RuntimeError, OSError) as exc:  # TriaxError, misfit, element test
        msg = _one_line(exc)
        _fail(rec_p, mat, base, msg, old)
        log(f"calibrate {model}: FAILED: {msg}; the {model} FE cases have no material")
        return "failed", msg
    cal.write(mat)
    atomic_write_text(txt, text + "\n")
    atomic_write_json(rec_p, {**base, "status": "calibrated", "error": None,
                              "material": mat.name, "material_sha256": sha256(mat),
                              "wall_s": time.time() - t0, **summary})
    p = summary["params"]
    log(f"calibrate {model}: {len(runs)} triax runs -> {mat.name} in {time.time() - t0:.0f} s "
        f"(phip {p['phip_deg']:.1f}, phir {p['phir_deg']:.1f} deg, G {p['G'] / 1e6:.1f} MPa; "
        f"{summary['choice']})")
    return "ran", None


def _fail(rec_p: Path, mat: Path, base: dict, msg: str, old) -> None:
    """Record a failed calibration (only when the record changes) and remove a material file
    that no longer has a calibration behind it."""
    rec = {**base, "status": "failed", "error": msg, "material": None, "material_sha256": None}
    if old != json.loads(json.dumps(rec)):
        atomic_write_json(rec_p, rec)
    if mat.exists():
        mat.unlink()


# ---------------------------------------------------------------------------- the stages
def triax_work(s: Settings, threads: int | None = None) -> list[TriaxCase]:
    """The triax cases (:class:`TriaxCase`; none unless the pipeline calibrates): every
    model at 50, 200, 500 kPa with the triax preset, the sand's overrides and ``threads``
    numba threads (default: ``threads`` of the overrides, else all cores)."""
    if not s.calibrates:
        return []
    threads = case_threads(s.overrides, 1) if threads is None else threads
    return triax_cases(s.root, s.models, s.triax_preset, no_threads(s.triax_overrides),
                       threads)


def run_triax(s: Settings, log=print, runner=None) -> StageLog:
    """Run the unfinished triax cases as :class:`bridge.cases.Case` with the task
    :func:`run_triax_case` (``rn`` is sigma_c [Pa]) through :func:`bridge.cluster.run_work`:
    in the worker pool (``s.jobs`` at a time, threads from the overrides or cores/jobs), or
    with ``s.scheduler`` as one-core dask tasks.  ``runner(model, sigma_c, folder, preset,
    ov, threads) -> (folder, stats, error)`` runs them in this process, one after the other,
    instead (tests)."""
    from .triax import is_finished

    st = StageLog("triax")
    todo = {}
    for c in triax_work(s):
        if is_finished(c.folder):
            st.skipped.append(c.name)
            log(f"triax {c.name}: finished, skipped")
        else:
            todo[c.folder] = c
    if not todo:
        return st

    def make_work(threads):
        return [Case(c.model, c.sigma_c, c.folder, c.preset, c.overrides, threads,
                     task=run_triax_case, label=c.name) for c in todo.values()]

    def done(res):
        c = todo[res.folder]
        if res.error:
            st.failed.append((c.name, res.error.splitlines()[0]))
            log(f"triax {c.name}: FAILED: {res.error.splitlines()[0]} (see {c.folder}/error.txt)")
            return
        st.ran.append(c.name)
        r = res.stats["results"]
        log(f"triax {c.name}: done in {res.elapsed_s:.0f} s: phi_max = "
            f"{fmt(r.get('phi_max_deg'), '.1f')} deg, phi_res = {fmt(r.get('phi_res_deg'), '.1f')}"
            f" deg, E = {fmt(None if r.get('E') is None else r['E'] / 1e6, '.1f')} MPa")

    remote = s.scheduler is not None and runner is None
    run_work(make_work, ov={"threads": 1} if remote else s.overrides, jobs=s.jobs,
             scheduler=s.scheduler if remote else None, on_done=done, log=log, runner=runner,
             stage="triax")
    return st


def run_calibrate(s: Settings, log=print) -> dict:
    """Per model: ``OUT/material_<model>.toml`` from its triax runs at sigma_ref = the DEM
    preset's sigma_n (:func:`calibrate_model`); model -> (status, error).  Empty unless the
    pipeline calibrates."""
    from dem.scenarios.shear_box import make_config

    out = {}
    if not s.calibrates:
        return out
    work = triax_work(s)
    for m in s.models:
        sigma_ref = float(make_config(s.preset, s.rns[0], m, s.overrides).sigma_n)
        out[m] = calibrate_model(s.root, m, [c.folder for c in work if c.model == m],
                                 sigma_ref, log)
    return out
