"""cosserat: a scikit-fem 2D micropolar elasto-plastic shear layer with DEM-derived wall laws.

Knows nothing of ``dem`` or ``bridge``: the wall laws A, B, C come in as numbers or
callables of R_n (or are read from a ``laws.json`` file).
"""
__all__: list[str] = []
