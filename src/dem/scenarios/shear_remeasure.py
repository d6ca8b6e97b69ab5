"""Re-measuring a finished shear run from its saved residual states: every
``residual_KK.npz`` (the engine state of residual sample k, written when
``save_residual_states`` is on) is loaded and measured again with the current definitions
(docs/measurements.md), then profiles.csv and stats.json are rewritten from them and the
run's history.csv.  No step is run: the result is what the run would have written had it
used this version's measures (tested bit-identical to the run's own stats.json).
"""
from __future__ import annotations

import glob
import os
import time

import numpy as np

from dembc_common.files import read_json

from ..io import read_state
from ..system import System
from .shear_config import ShearBoxConfig
from .shear_output import finish
from .shear_prep import Specimen
from .shear_run import RESIDUAL_STATE, ShearRun

__all__ = ["remeasure", "residual_state_files", "run_at_state"]


def residual_state_files(folder) -> list[str]:
    """The residual states of a run folder, in sample order."""
    pattern = os.path.join(os.fspath(folder), RESIDUAL_STATE.replace("{:02d}", "[0-9][0-9]"))
    return sorted(glob.glob(pattern))


def run_at_state(folder, path, threads: int | None = None) -> ShearRun:
    """The ShearRun of run ``folder`` placed at the saved state ``path`` (a residual_KK.npz),
    as it stood when the state was written: its measures (``interface_sample``, ``u_x``,
    ``x_mid``) read that state.  ``threads``: numba threads (default: the run's)."""
    folder = os.fspath(folder)
    cfg = ShearBoxConfig.from_dict(read_json(os.path.join(folder, "config.json"))["config"])
    meta = read_json(os.path.join(folder, "specimen.json"))
    walls = {k: int(v) for k, v in meta["walls"].items()}
    spec = read_state(os.path.join(folder, "specimen.npz"))
    disp0 = spec["WS.disp"]
    info = dict(meta["info"])
    # what ShearRun.start() records at the start of shearing
    info["x_wall0"] = {k: float(disp0[w, 0]) for k, w in walls.items()}
    s = System.load(path, threads=threads or cfg.threads or None)
    run = ShearRun(Specimen(s, cfg, walls, float(meta["grain_volume"]), info))
    extra = System.load_extra(path)
    run.X0 = extra["X0"]
    # the orientations at the start of shearing: the specimen's (states before 2026-12-24
    # did not store them)
    run.q0 = np.array(extra["q0"]) if "q0" in extra else np.array(spec["B.q"])
    return run


def remeasure(folder, log=print) -> dict:
    """Rewrite ``folder``'s profiles.csv and stats.json from its residual states; returns
    the new stats.  Raises ValueError (one line) for a folder that is not a finished run
    with saved residual states."""
    folder = os.fspath(folder)
    for name in ("config.json", "specimen.json", "specimen.npz", "history.csv", "stats.json"):
        if not os.path.exists(os.path.join(folder, name)):
            raise ValueError(f"{folder}: no {name}; remeasure needs a finished shear run folder")
    files = residual_state_files(folder)
    if not files:
        raise ValueError(f"{folder}: no residual_KK.npz states (the run was made with "
                         "save_residual_states = false or before 2026-12-18); rerun it to re-measure")
    t0 = time.time()
    old = read_json(os.path.join(folder, "stats.json"))
    samples, run = [], None
    for path in files:
        run = run_at_state(folder, path)
        smp = run.interface_sample()
        samples.append({**smp, "u_x": run.u_x(), "sigma": smp["sigma"].tolist()})
    run.state.update({"residual_samples": samples,
                      "t_shear_s": float(old["run"].get("shear_wall_clock_s", 0.0))})
    stats = finish(run, folder, float(old["run"].get("session_wall_clock_s", 0.0)),
                   steps=int(old["run"]["steps"]),
                   remeasured={"states": len(files), "wall_clock_s": time.time() - t0})
    log(f"{folder}: re-measured from {len(files)} residual states")
    return stats
