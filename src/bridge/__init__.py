"""bridge: DEM interface statistics -> fitted wall laws A, B, C (paper eqs 7-9) -> FE.

Reads DEM run folders (``stats.json``), fits the boundary-condition laws, writes
``laws.json``, runs the FE layer with them, drives the whole chain (``pipeline``) and
writes the report; the ``dembc`` command line (``bridge.cli``, ``bridge.commands``) is a
thin layer over these modules, which never import it.  The public names below load their
module on first use, so ``import bridge`` imports neither ``dem`` nor ``cosserat``.

Modules: ``stats`` (the stats.json contract), ``laws`` (forms, fits, laws.json, fit table),
``reference`` (the paper's numbers), ``cases`` (case folders, the worker pool), ``cluster``
(the cases on dask.distributed), ``fe`` (one FE case), ``pipeline`` (triax -> calibrate ->
sweep -> fit -> FE -> report: settings and driver) with one module per stage,
``pipeline_material`` (triax, calibrate), ``pipeline_dem``, ``pipeline_fit``, ``pipeline_fe``
and ``pipeline_stage`` (their shared ``StageLog``), ``report`` (figures and tables), ``triax``
and ``calibrate`` (triaxial runs -> FE material).
"""
from dembc_common.lazy import lazy_exports

#: public name -> module that defines it
_PUBLIC = {
    "InterfaceStats": "stats", "StatsError": "stats", "read_stats": "stats",
    "Laws": "laws", "Law": "laws", "LawsError": "laws", "Points": "laws", "fit_laws": "laws",
    "fit_paper": "laws", "fit_points": "laws", "points_from_stats": "laws",
    "paper_points": "laws", "fit_table": "laws",
    "Case": "cases", "run_case": "cases", "run_cases": "cases", "case_name": "cases",
    "run_work": "cluster", "parse_scheduler": "cluster",
    "LayerCase": "fe", "run_layer_case": "fe",
    "Settings": "pipeline", "make_settings": "pipeline", "run_pipeline": "pipeline",
    "collect": "report", "write_report": "report",
}

__all__ = sorted(_PUBLIC)
__getattr__, __dir__ = lazy_exports(__name__, _PUBLIC)
