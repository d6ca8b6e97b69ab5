"""cosserat: a scikit-fem 2D micropolar elasto-plastic shear layer with DEM-derived wall laws.

Knows nothing of ``dem`` or ``bridge``: the wall laws A, B, C come in as numbers or
callables of R_n (:class:`WallLaws`, default the paper's eqs 7–9); the command line reads
``laws.json`` through ``bridge.laws`` and hands plain numbers over.

Modules: ``material`` (elastic constants, friction law, TOML), ``plasticity`` (Numba return
map), ``forms`` (scikit-fem weak forms, B-operator), ``layer`` (periodic strip, Newton),
``interface`` (wall modes fixed / kinematic / static), ``wall_friction`` (the Coulomb limit
at the wall), ``config`` (WallBC, TopBC, LayerConfig), ``output`` (profiles, t_s, files),
``api`` (:func:`run_layer`).  SI units; omega clockwise positive.
"""
from .api import run_layer
from .interface import MODES, WallCondition, WallLaws, resolve_wall
from .layer import ConvergenceError, LayerConfig, ShearLayer, TopBC, WallBC
from .material import Material, calibrate
from .wall_friction import K_W_REL, WallFriction

__all__: list[str] = ["Material", "calibrate", "WallLaws", "WallCondition", "resolve_wall", "MODES",
                      "LayerConfig", "ShearLayer", "TopBC", "WallBC", "ConvergenceError", "run_layer",
                      "WallFriction", "K_W_REL"]
