"""The direct interface shear test of the paper (section 4.1, Fig. 6): the public module.

Dense sand (clumps or spheres with contact moments) under constant normal stress
sigma_n is sheared along a fixed saw-tooth wall of normalized roughness
R_n = h_g/d50 (groove spacing s_g = 2 d50, valleys at z = 0).  Two lateral modes:

* ``box`` (the paper's): left/right walls and the top wall move together at the shear
  velocity; the lateral walls end a gap d_max above the groove tips; grains leaking out
  are counted; phi_w = atan(T/N) with T the horizontal force on the top and lateral walls
  and N the vertical force on the top.
* ``periodic`` (the default of reduced presets): periodic also along x, the top plate is
  a rough flipped saw-tooth dragging the sand; phi_w = atan(tau/sigma_n) with tau the
  shear force on the bottom wall per area.

Stages: ``prepare`` (growth compaction under the top servo with reduced friction, the
friction lowered stepwise until e <= e0; then the test friction restored and the specimen
re-equilibrated; saved so several shears can start from it) and ``shear`` (constant
velocity from the inertial number I = v/h_ref d50 sqrt(rho/sigma_n), top servo on
sigma_n, measurements of ``dem.measure``).  Axes: x shear, y width (periodic), z up.

Steps and I: N_steps = (u_max/h_ref) (d50/(f r_min)) sqrt(E_c/sigma_n) / I, with
f = dt/dt_p; halving I doubles the steps (density scaling does not change N_steps
at a given I).

The code lives in modules with one job each; this module re-exports their public names:

* :mod:`.shear_config` -- :class:`ShearBoxConfig` (typed schema), presets, ``make_config``,
  ``config_changes``;
* :mod:`.shear_prep` -- :class:`Specimen`, ``build_specimen``, ``prepare``, save/load;
* :mod:`.shear_run` -- :class:`ShearRun` (loop and measurements), ``run_shear``;
* :mod:`.shear_output` -- history columns, VTU snapshots, progress bar, stats.json;
* :mod:`.grains` -- the grain fields shared with the triaxial test, ``E_MIN``, ``e0_band_note``.
"""
from __future__ import annotations

from .grains import E_MIN, GrainConfig, clump_template, e0_band_note
from .shear_config import (LEGACY_VALUES, MODES, PRESETS, ShearBoxConfig, config_changes,
                           make_config)
from .shear_output import (HISTORY_COLUMNS, STATS_SCHEMA, ProgressBar, finish,
                           max_sigma_n_error, max_zone_inertial_number, write_snapshot)
from .shear_prep import (Specimen, build_specimen, equilibrate, load_specimen, prepare,
                         save_specimen, servo_top, specimen_meta)
from .shear_run import DT_RETRY_FACTOR, MAX_DT_RETRIES, ShearRun, chunk_steps, run_shear

__all__ = ["ShearBoxConfig", "GrainConfig", "PRESETS", "MODES", "make_config", "config_changes",
           "LEGACY_VALUES", "E_MIN", "e0_band_note", "clump_template", "Specimen",
           "build_specimen", "prepare", "equilibrate", "servo_top", "save_specimen",
           "load_specimen", "specimen_meta", "ShearRun", "run_shear", "chunk_steps",
           "DT_RETRY_FACTOR", "MAX_DT_RETRIES", "HISTORY_COLUMNS", "STATS_SCHEMA", "ProgressBar",
           "write_snapshot", "finish", "max_zone_inertial_number", "max_sigma_n_error"]
