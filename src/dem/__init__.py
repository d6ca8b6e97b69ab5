"""dem: a Numba discrete-element engine for the direct interface shear test.

Spheres (optionally with rolling resistance) and rigid clumps share one engine: a
sphere is a one-member rigid body.  Walls are infinite planes and triangle meshes
(face/edge/vertex contacts).  Kernels live in ``dem.kernels`` (numba only there);
this package's top level stays light.
"""
__all__: list[str] = []
