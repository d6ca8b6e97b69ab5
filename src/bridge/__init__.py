"""bridge: DEM interface statistics -> fitted wall laws A, B, C (paper eqs 7-9) -> FE.

Reads DEM run folders (``stats.json``), fits the boundary-condition laws, writes
``laws.json``, and hosts the ``dembc`` command line (``bridge.cli``).  Imports of
``dem`` and ``cosserat`` happen lazily inside the subcommands that need them.
"""
__all__: list[str] = []
