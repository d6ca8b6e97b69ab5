"""Contact materials and the contact model (paper eqs 1-4; Table 1, Fig. 5).

Units: SI.  ``E_c`` is the contact modulus of eq 3 (K_n = E_c 2R_AR_B/(R_A+R_B)),
``nu_c`` the stiffness ratio K_s/K_n (YADE's ``poisson``, not an elastic Poisson
ratio).  Friction of a pair is tan(min(phi_1, phi_2)) (YADE FrictPhys).

Rolling resistance (spheres with contact moments): K_r = beta K_s R_A R_B and
|M| <= eta min(R_A, R_B) |F_n| (YADE CohFrictMat alphaKr/etaRoll), incremental and
elastic-perfectly plastic, applied where both materials have ``rolling=True``.
At wall contacts the wall's reference radius is R_w = f_w r (f_w = 2, YADE facets).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Material:
    """A contact material (defaults: the paper's clump grains, Table 1)."""

    name: str = "grain"
    E_c: float = 300e6  #: contact modulus, Pa
    nu_c: float = 0.3  #: K_s/K_n, in (0, 1]
    friction_deg: float = 26.0  #: inter-particle friction angle, degrees
    density: float = 2600.0  #: kg/m^3
    rolling: bool = False  #: contact moments (rolling resistance) on/off
    beta: float = 0.7  #: dimensionless rolling stiffness
    eta: float = 0.4  #: dimensionless rolling strength (< 0: no cap)

    def __post_init__(self):
        if not (math.isfinite(self.E_c) and self.E_c > 0):
            raise ValueError(f"material {self.name!r}: E_c = {self.E_c} Pa must be > 0")
        if not (math.isfinite(self.nu_c) and 0 < self.nu_c <= 1):
            raise ValueError(f"material {self.name!r}: nu_c = K_s/K_n = {self.nu_c} must be in (0, 1]")
        if not (math.isfinite(self.friction_deg) and 0 <= self.friction_deg < 90):
            raise ValueError(f"material {self.name!r}: friction angle {self.friction_deg} deg "
                             "must be in [0, 90)")
        if not (math.isfinite(self.density) and self.density > 0):
            raise ValueError(f"material {self.name!r}: density {self.density} kg/m^3 must be > 0")
        if self.rolling and not (math.isfinite(self.beta) and self.beta >= 0):
            raise ValueError(f"material {self.name!r}: rolling beta = {self.beta} must be >= 0")
        if self.rolling and not math.isfinite(self.eta):
            raise ValueError(f"material {self.name!r}: rolling eta = {self.eta} must be finite")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class ContactModel:
    """How contact stiffness is computed.

    stiffness = "radius": the paper's eq 3 (YADE harmonic form per material pair);
    "constant": K_n = kn and K_s = ks for every contact, walls included (LAMMPS hooke).
    wall_radius_factor f_w: a wall's reference radius is f_w r (2: YADE facets,
    K_n = 4/3 E_c r; 1: YADE Wall/Box, K_n = E_c r).
    reproject: after rotating the stored shear force with the contact frame, remove
    its normal component and restore its length (YADE does not; O(dt^2)).
    facet_double_edge: YADE's facet convention at mesh creases, for comparison with YADE
    only (shared/design/dem.md section 1.5, "Pitfall: convex ridges"): a sphere on a
    convex ridge gets one edge contact from each of the two faces (twice the force), and
    a sphere in front of one flank within reach of the ridge also gets the other flank's
    edge contact.  False (the default): one contact per local minimum of the distance, the
    force of the equivalent analytic surface.
    """

    stiffness: str = "radius"
    kn: float = 0.0
    ks: float = 0.0
    wall_radius_factor: float = 2.0
    reproject: bool = True
    facet_double_edge: bool = False

    def __post_init__(self):
        if self.stiffness not in ("radius", "constant"):
            raise ValueError(f"contact stiffness {self.stiffness!r} must be 'radius' or 'constant'")
        if self.stiffness == "constant":
            if not (math.isfinite(self.kn) and self.kn > 0):
                raise ValueError(f"constant stiffness: kn = {self.kn} N/m must be > 0")
            if not (math.isfinite(self.ks) and 0 < self.ks <= self.kn):
                raise ValueError(f"constant stiffness: ks = {self.ks} N/m must be in (0, kn]")
        if not (math.isfinite(self.wall_radius_factor) and self.wall_radius_factor > 0):
            raise ValueError(f"wall_radius_factor = {self.wall_radius_factor} must be > 0")
        for name in ("reproject", "facet_double_edge"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"contact {name} = {getattr(self, name)!r} must be True or False")
