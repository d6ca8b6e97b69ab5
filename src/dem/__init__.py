"""dem: a Numba discrete-element engine for the direct interface shear test.

Spheres (optionally with rolling resistance) and rigid clumps share one engine: a
sphere is a one-member rigid body.  Walls are infinite planes and triangle meshes
(face/edge/vertex contacts).  Kernels live in ``dem.kernels`` (numba only there).

The public names below are importable from the package (``from dem import System``);
each is loaded from its module on first use, so ``import dem`` itself imports nothing
(neither numpy, scipy nor numba).  Modules: ``system`` (the System facade over
``builder``, ``engine``, ``servo`` and the checkpoint functions of ``io``),
``materials``, ``walls``, ``clumps``, ``packing``, ``contacts``, ``measure``, ``io``
(run folder files), ``scenarios`` (shear box, triaxial test).
"""
from dembc_common.lazy import lazy_exports

#: public name -> module that defines it
_PUBLIC = {
    "System": "system", "SimulationError": "engine", "random_quaternions": "quat",
    "Material": "materials", "ContactModel": "materials",
    "Plane": "walls", "TriangleMesh": "walls", "saw_tooth": "walls", "rectangle": "walls",
    "mesh_from_file": "walls",
    "ClumpTemplate": "clumps", "paper_template": "clumps", "paper_prolate_template": "clumps",
    "shape_metrics": "clumps", "principal_template": "clumps", "mass_properties": "clumps",
    "random_spheres": "packing", "sample_diameters": "packing", "mean_grain_volume": "packing",
    "add_clumps_like": "packing",
    "ContactSet": "contacts",
    "History": "io", "read_history": "io", "write_particles_vtu": "io", "write_mesh_vtu": "io",
    "write_pvd": "io", "read_pvd": "io",
}

__all__ = sorted(_PUBLIC)
__getattr__, __dir__ = lazy_exports(__name__, _PUBLIC)
