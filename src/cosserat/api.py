"""One-call API: build the layer for a wall condition, shear it, write the result folder."""
from __future__ import annotations

import os

from .interface import WallCondition
from .layer import ConvergenceError, LayerConfig, ShearLayer, TopBC
from .material import Material
from .output import write_outputs


def run_layer(material: Material, wall: WallCondition, config: LayerConfig = LayerConfig(), *,
              top: TopBC = TopBC(), outdir: str | os.PathLike | None = None, callback=None,
              extra: dict | None = None):
    """Shear the periodic layer to ``config.U_max`` with the wall condition ``wall``.

    Writes ``result.json``, ``profiles.csv``, ``fields.xdmf`` and ``fields_final.vtu`` into
    ``outdir`` when given; ``extra`` (a JSON-able dict, e.g. the laws' provenance) is merged
    into the result.  Returns ``(layer, result_dict)``.  When Newton cannot converge the
    last converged state is written (``status = "not_converged"``) and the
    :class:`~cosserat.layer.ConvergenceError` is re-raised with ``.result = (layer, result)``.
    """
    layer = ShearLayer(material, wall.bc(), top, config)
    extra = {"imperfection": {"gamma0": config.gamma0, "gamma0_zone": list(config.gamma0_zone)},
             **(extra or {})}
    try:
        layer.run(callback=callback)
    except ConvergenceError as exc:
        res = None
        if outdir is not None:
            res = write_outputs(outdir, layer, wall, status="not_converged", message=str(exc), extra=extra)
        exc.result = (layer, res)
        raise
    res = write_outputs(outdir, layer, wall, extra=extra) if outdir is not None else None
    if res is None:
        from .output import result_dict
        res = result_dict(layer, wall, extra=extra)
    return layer, res
