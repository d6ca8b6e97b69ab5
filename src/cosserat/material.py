"""Cosserat (micropolar) material: isotropic elasticity and the Drucker–Prager friction law.

Units are SI (Pa, m, rad); angles only in fields named ``*_deg``.  The 7-vector layout of
strains and stresses (de Borst's arrangement, design note §1.7) is::

    eps_hat = [e_xx, e_yy, e_zz, e_xy, e_yx, l*k_x, l*k_y]
    sig_hat = [s_xx, s_yy, s_zz, s_xy, s_yx, m_x/l, m_y/l]

with ``e_ij = du_i/dx_j - e_ij*omega`` (omega clockwise positive, e_xy = +1), ``k_j =
d omega/dx_j`` and ``t_i = s_ij n_j``.  Elasticity (note §2)::

    s_ij = lam e_kk d_ij + (G + Gc) e_ij + (G - Gc) e_ji,    m_j = Mc k_j,  Mc = 2 G l^2

Plasticity (note §3): ``F = tau_bar - p' s_phi(gamma_p) - k(gamma_p)`` on the Cosserat invariant
``tau_bar^2 = 1/4 s_ij s_ij + 1/4 s_ij s_ji + 1/2 m_i m_i / l^2`` (a1 = a2 = 1/4, a3 = 1/2),
Rowe-type non-associated dilatancy.  Four models (``Material.model``):

``"elastic"``  no yield.
``"sand"``     the smooth hardening-softening friction law of note §3.4 (peak phi_p at
               gamma_p, Gaussian decay to phi_r with scale gamma_r), Rowe dilatancy with
               phi_cv, optional cap psi_max.  Default: the "S0" set.
``"dp"``       perfect Drucker–Prager with constant phi (``phi_deg``) and psi (``psi_deg``).
``"j2"``       Cosserat J2 with linear softening ``k = max(tau0 + hs gamma_p, floor*tau0)``
               (the de Borst-type benchmark of note §6c).

The formulas of the friction law are written once, in the Numba kernel
(:func:`cosserat.plasticity.friction_law`); :meth:`Material.law` evaluates them from Python.
"""
from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass

import numpy as np

from dembc_common.validate import ConfigError, param, validate_instance

#: Model name -> integer code used by the Numba kernel.
MODEL_CODES = {"elastic": 0, "sand": 1, "dp": 2, "j2": 3}

#: Keys accepted in a material TOML file (besides the dataclass fields): aliases.
_TOML_ALIASES = ("l_d50", "sin_phir", "Mc")


#: residual friction of the sand set S0 [deg]: asin(tan 32 deg), so that its residual wall
#: friction in simple shear is 32 deg (design note A10)
PHIR_DEG_S0 = math.degrees(math.asin(math.tan(math.radians(32.0))))

#: header of a written material file
TOML_COMMENT = "dembc Cosserat material (SI units; angles in degrees)"


@dataclass(frozen=True)
class Material:
    """Isotropic Cosserat elasto-plastic material (SI units, angles in degrees).

    Parameters
    ----------
    G, nu : shear modulus [Pa] and Poisson's ratio.
    Gc : Cosserat (skew) shear modulus [Pa]; ``None`` -> ``G/2``.
    d50 : mean grain diameter [m] (the length of the wall laws and of the DEM bins).
    l : characteristic length [m]; ``None`` -> ``d50``.  The couple modulus is ``Mc = 2 G l^2``.
    model : ``"elastic" | "sand" | "dp" | "j2"`` (see the module docstring).
    phi0_deg, phip_deg, phir_deg, phicv_deg : initial, peak, residual, critical-state
        friction angles of the "sand" law (``phicv_deg=None`` -> ``phir_deg``).
    gamma_p, gamma_r : plastic shear strain at the peak and softening scale ("sand").
    psi_max_deg : cap on the dilatancy angle ("sand"), ``None`` = no cap.
    phi_deg, psi_deg : constant friction and dilatancy angles ("dp").
    tau0, hs, floor : J2 yield stress [Pa], softening modulus [Pa], residual fraction ("j2").
    K0, e0 : earth-pressure coefficient of the geostatic initial stress and initial void ratio.
    """

    G: float = param(30e6, gt=0, unit="Pa")
    nu: float = param(0.25, gt=-1.0, lt=0.5)
    Gc: float | None = param(None, ge=0, unit="Pa")
    d50: float = param(0.5e-3, gt=0, unit="m")
    l: float | None = param(None, gt=0, unit="m")
    model: str = param("sand", choices=tuple(MODEL_CODES))
    phi0_deg: float = param(25.0, ge=0, lt=90.0, unit="deg")
    phip_deg: float = param(50.0, ge=0, lt=90.0, unit="deg")
    phir_deg: float = param(PHIR_DEG_S0, gt=0, lt=90.0, unit="deg")
    phicv_deg: float | None = param(None, ge=0, lt=90.0, unit="deg")
    gamma_p: float = param(0.10, gt=0)
    gamma_r: float = param(0.50, gt=0)
    psi_max_deg: float | None = param(None, ge=0, lt=90.0, unit="deg")
    phi_deg: float = param(40.0, ge=0, lt=90.0, unit="deg")
    psi_deg: float = param(0.0, ge=0, lt=90.0, unit="deg")
    tau0: float = param(0.0, ge=0, unit="Pa")
    hs: float = param(0.0, unit="Pa, < 0: softening")
    floor: float = param(0.2, ge=0, le=1.0)
    K0: float = param(0.6, gt=0)
    e0: float = param(0.55, gt=0, le=3.0, unit="void ratio")

    def __post_init__(self):
        validate_instance(self, fail=lambda name, why: ConfigError(f"material {name}: {why}"))
        if self.Gc is None:
            object.__setattr__(self, "Gc", 0.5 * self.G)
        if self.l is None:
            object.__setattr__(self, "l", self.d50)
        if self.phicv_deg is None:
            object.__setattr__(self, "phicv_deg", self.phir_deg)
        if self.model not in MODEL_CODES:
            raise ValueError(f"material model={self.model!r} is unknown; valid: {', '.join(MODEL_CODES)}")
        if self.G <= 0:
            raise ValueError(f"material G={self.G} must be > 0 [Pa]")
        if not -1.0 < self.nu < 0.5:
            raise ValueError(f"material nu={self.nu} must lie in (-1, 0.5)")
        if self.Gc < 0:
            raise ValueError(f"material Gc={self.Gc} must be >= 0 [Pa]")
        if self.l <= 0 or self.d50 <= 0:
            raise ValueError(f"material l={self.l}, d50={self.d50} must be > 0 [m]")
        if self.model == "sand":
            if not 0 <= self.phi0_deg <= self.phip_deg < 90:
                raise ValueError(f"material needs 0 <= phi0_deg <= phip_deg < 90, got "
                                 f"{self.phi0_deg}, {self.phip_deg}")
            if not 0 < self.phir_deg <= self.phip_deg:
                raise ValueError(f"material needs 0 < phir_deg <= phip_deg, got {self.phir_deg}")
            if not 0 <= self.phicv_deg < 90:
                raise ValueError(f"material phicv_deg={self.phicv_deg} must lie in [0, 90)")
            if self.gamma_p <= 0 or self.gamma_r <= 0:
                raise ValueError("material gamma_p and gamma_r must be > 0")
        if self.model == "dp" and not (0 <= self.psi_deg <= self.phi_deg < 90):
            raise ValueError(f"material needs 0 <= psi_deg <= phi_deg < 90, got {self.psi_deg}, {self.phi_deg}")
        if self.model == "j2" and self.tau0 <= 0:
            raise ValueError(f"material tau0={self.tau0} must be > 0 for model 'j2' [Pa]")
        if self.K0 <= 0:
            raise ValueError(f"material K0={self.K0} must be > 0")

    # ------------------------------------------------------------------ presets
    @classmethod
    def S0(cls, **kw) -> "Material":
        """The default sand set S0 of the design note (A10): peak ~45°, residual 32° wall friction."""
        return cls(model="sand", **kw)

    @classmethod
    def elastic(cls, **kw) -> "Material":
        """Linear Cosserat elasticity with the default constants (G = 30 MPa, nu = 0.25, Gc = G/2)."""
        return cls(model="elastic", **kw)

    # ------------------------------------------------------------------ elastic constants
    @property
    def lam(self) -> float:
        """Lamé's first constant [Pa]."""
        return 2.0 * self.G * self.nu / (1.0 - 2.0 * self.nu)

    @property
    def K(self) -> float:
        """Bulk modulus [Pa]."""
        return self.lam + 2.0 * self.G / 3.0

    @property
    def E(self) -> float:
        """Young's modulus [Pa]."""
        return 2.0 * self.G * (1.0 + self.nu)

    @property
    def Mc(self) -> float:
        """Couple-stress (bending) modulus ``2 G l^2`` [N]."""
        return 2.0 * self.G * self.l ** 2

    @property
    def l_boundary_layer(self) -> float:
        """Elastic boundary-layer length ``1/k = l sqrt((G + Gc)/(2 Gc))`` [m] (inf for Gc = 0)."""
        return math.inf if self.Gc == 0 else self.l * math.sqrt((self.G + self.Gc) / (2.0 * self.Gc))

    def De(self) -> np.ndarray:
        """Elastic 7x7 matrix ``sig_hat = De @ eps_hat`` (note §2)."""
        lam, G, Gc = self.lam, self.G, self.Gc
        D = np.zeros((7, 7))
        D[:3, :3] = lam
        D[[0, 1, 2], [0, 1, 2]] += 2.0 * G
        D[3, 3] = D[4, 4] = G + Gc
        D[3, 4] = D[4, 3] = G - Gc
        D[5, 5] = D[6, 6] = self.Mc / self.l ** 2
        return D

    @staticmethod
    def Pi(a1: float = 0.25, a2: float = 0.25, a3: float = 0.5) -> np.ndarray:
        """Plastic projector: ``tau_bar^2 = 1/2 sig_hat . Pi sig_hat`` (note §3.1)."""
        P = np.zeros((7, 7))
        P[:3, :3] = np.eye(3) - 1.0 / 3.0
        P[3:5, 3:5] = 2.0 * np.array([[a1, a2], [a2, a1]])
        P[5, 5] = P[6, 6] = 2.0 * a3
        return P

    # ------------------------------------------------------------------ plastic law
    @property
    def code(self) -> int:
        """Integer model code of the Numba kernel."""
        return MODEL_CODES[self.model]

    def law_params(self) -> np.ndarray:
        """Parameter vector of the kernel's friction law (layout in ``plasticity.friction_law``)."""
        s = lambda d: math.sin(math.radians(d))  # noqa: E731
        p = np.zeros(8)
        if self.model == "sand":
            psimax = 1.0 if self.psi_max_deg is None else s(self.psi_max_deg)
            p[:7] = [s(self.phi0_deg), s(self.phip_deg), s(self.phir_deg), s(self.phicv_deg),
                     self.gamma_p, self.gamma_r, psimax]
        elif self.model == "dp":
            p[:3] = [s(self.phi_deg), s(self.psi_deg), 0.0]
        elif self.model == "j2":
            p[:3] = [self.tau0, self.hs, self.floor]
        return p

    def law(self, gamma_p) -> dict:
        """Evaluate the friction law at plastic strain(s) ``gamma_p``.

        Returns a dict of arrays ``s_phi, ds_phi, s_psi, ds_psi, k, dk`` (sin of mobilized friction and
        dilatancy, cohesion-like k [Pa], and their derivatives with respect to gamma_p).
        """
        from .plasticity import eval_law

        g = np.atleast_1d(np.asarray(gamma_p, dtype=float)).ravel()
        out = eval_law(np.ascontiguousarray(g), self.code, self.law_params())
        names = ("s_phi", "ds_phi", "s_psi", "ds_psi", "k", "dk")
        shape = np.shape(gamma_p)
        return {n: out[i].reshape(shape) for i, n in enumerate(names)}

    def initial_stress(self, sigma_n: float) -> np.ndarray:
        """Geostatic stress 7-vector ``diag(-K0 sn, -sn, -K0 sn)``, no couple stress [Pa]."""
        return np.array([-self.K0 * sigma_n, -sigma_n, -self.K0 * sigma_n, 0, 0, 0, 0], dtype=float)

    # ------------------------------------------------------------------ I/O
    def to_dict(self) -> dict:
        """All parameters, fully resolved, plus the derived constants (lam, K, E, Mc), SI units."""
        d = dataclasses.asdict(self)
        d.update(lam=self.lam, K=self.K, E=self.E, Mc=self.Mc, l_d50=self.l / self.d50)
        return d

    @classmethod
    def from_dict(cls, d: dict, *, source: str = "material") -> "Material":
        """Build from a dict of parameters (aliases ``l_d50``, ``sin_phir`` and ``Mc`` accepted)."""
        d = dict(d)
        names = {f.name for f in dataclasses.fields(cls)}
        derived = {"lam", "K", "E"}
        unknown = sorted(set(d) - names - set(_TOML_ALIASES) - derived)
        if unknown:
            raise ValueError(f"{source}: unknown material key(s) {', '.join(unknown)}; valid: "
                             f"{', '.join(sorted(names | set(_TOML_ALIASES)))}")
        for k in derived:
            d.pop(k, None)
        d50 = float(d.get("d50", cls.d50))
        if "l_d50" in d:
            ld = d.pop("l_d50")
            if "l" in d and d["l"] is not None and not math.isclose(d["l"], ld * d50):
                raise ValueError(f"{source}: give either l or l_d50, not both different")
            d["l"] = float(ld) * d50
        if "sin_phir" in d:
            sr = float(d.pop("sin_phir"))
            if not 0 < sr < 1:
                raise ValueError(f"{source}: sin_phir={sr} must lie in (0, 1)")
            d["phir_deg"] = math.degrees(math.asin(sr))
        if "Mc" in d:
            Mc = float(d.pop("Mc"))
            G = float(d.get("G", cls.G))
            if Mc <= 0:
                raise ValueError(f"{source}: Mc={Mc} must be > 0")
            lc = math.sqrt(Mc / (2.0 * G))
            if d.get("l") is not None and not math.isclose(d["l"], lc, rel_tol=1e-9):
                raise ValueError(f"{source}: Mc={Mc} contradicts l={d['l']} (Mc = 2 G l^2)")
            d["l"] = lc
        try:
            return cls(**d)
        except (TypeError, ConfigError) as exc:  # wrong value types or ranges
            raise ValueError(f"{source}: {exc}") from None

    @classmethod
    def from_toml(cls, path) -> "Material":
        """Read a TOML file of material keys (top level or a ``[material]`` table)."""
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"material file {path!r} does not exist")
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"material file {path!r} is not valid TOML: {exc}") from None
        if "material" in data and isinstance(data["material"], dict):
            data = data["material"]
        return cls.from_dict(data, source=f"material file {path!r}")

    def toml_data(self) -> dict:
        """All fields (resolved) as flat TOML values, numbers as floats, None left out."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is not None:
                out[f.name] = v if isinstance(v, str) else float(v)
        return out

    def to_toml(self, path, comment: str = TOML_COMMENT) -> None:
        """Write :meth:`toml_data` atomically as a TOML file that :meth:`from_toml` reads back
        (``dembc_common.tomlio``; ``comment`` becomes the ``#`` header)."""
        from dembc_common.tomlio import write_toml

        write_toml(path, self.toml_data(), comment)


# ---------------------------------------------------------------------- calibration (note §3.4)
def tan_phi_w_steady(s_phi, s_psi):
    """Steady plane-strain simple shear at constant sigma_n, m = 0 (note §3.4, exact for this model).

    Returns ``tan(phi_w) = tau/sigma_n`` for ``s_phi = sin(phi_m)``, ``s_psi = sin(psi_m)``.
    """
    s_phi, s_psi = np.asarray(s_phi, float), np.asarray(s_psi, float)
    return s_phi * np.sqrt(1.0 - 4.0 / 3.0 * s_psi ** 2) / (1.0 - 4.0 / 3.0 * s_phi * s_psi)


def dilatancy_rate_steady(s_psi):
    """``d eps_v / d gamma`` in steady simple shear (note §3.4), dilation positive."""
    s_psi = np.asarray(s_psi, float)
    return s_psi / np.sqrt(1.0 - 4.0 / 3.0 * s_psi ** 2)


def rowe_sin_psi(s_phi, s_phicv):
    """Rowe-type dilatancy ``sin psi = (sin phi - sin phi_cv)/(1 - sin phi sin phi_cv)``."""
    return (s_phi - s_phicv) / (1.0 - s_phi * s_phicv)


def calibrate(phi_w_peak_deg: float, phi_w_res_deg: float, base: Material | None = None) -> Material:
    """Material whose steady simple-shear wall friction has the given peak and residual angles.

    Residual (psi = 0): ``sin phi_r = tan phi_w,res``; peak: ``phi_p`` solves the steady formula with
    Rowe dilatancy and ``phi_cv = phi_r`` (note §3.4; the point driver matches it to about 0.25°).
    """
    from scipy.optimize import brentq

    base = base or Material.S0()
    sr = math.tan(math.radians(phi_w_res_deg))
    if not 0 < sr < 1:
        raise ValueError(f"phi_w_res_deg={phi_w_res_deg} gives sin(phi_r) = {sr:.3f} outside (0, 1)")
    target = math.tan(math.radians(phi_w_peak_deg))

    def resid(sp):
        return float(tan_phi_w_steady(sp, rowe_sin_psi(sp, sr))) - target

    if resid(sr) >= 0:
        raise ValueError(f"phi_w_peak_deg={phi_w_peak_deg} must exceed phi_w_res_deg={phi_w_res_deg}")
    grid = np.linspace(sr, 0.999, 2001)
    with np.errstate(invalid="ignore", divide="ignore"):
        vals = tan_phi_w_steady(grid, rowe_sin_psi(grid, sr)) - target
    ok = np.nonzero(np.isfinite(vals) & (vals > 0))[0]
    if ok.size == 0:
        raise ValueError(f"phi_w_peak_deg={phi_w_peak_deg} cannot be reached by this model")
    sp = brentq(resid, grid[ok[0] - 1], grid[ok[0]], xtol=1e-14)
    phir = math.degrees(math.asin(sr))
    return dataclasses.replace(base, model="sand", phip_deg=math.degrees(math.asin(sp)),
                               phir_deg=phir, phicv_deg=phir)


def simple_shear_point(material: Material, sigma_n: float, gamma_max: float, dgamma: float = 1e-3,
                       sig0=None) -> dict:
    """Homogeneous plane-strain simple shear at one material point (the "point driver").

    ``u_x,y = gamma`` is prescribed, ``e_xx = e_zz = 0``, curvature zero; ``e_yy`` and the Cosserat
    rotation follow from ``sigma_yy = -sigma_n`` and moment balance ``sigma_xy = sigma_yx`` (m = 0).
    Starts from ``sig0`` (default: the geostatic stress of ``material``).  Returns arrays
    ``gamma, tau (= sigma_xy), eps_v (= e_yy, dilation +), omega, gamma_p``.
    """
    from .plasticity import point_state, return_map

    De = np.ascontiguousarray(material.De())
    Pi = np.ascontiguousarray(material.Pi())
    prm = np.ascontiguousarray(material.law_params())
    eps_c, sig_c, gam_c, kf, sig, Dt, gam, flag = point_state(np.asarray(
        material.initial_stress(sigma_n) if sig0 is None else sig0, float).reshape(7))
    n = int(round(gamma_max / dgamma))
    out = {k: np.zeros(n + 1) for k in ("gamma", "tau", "eps_v", "omega", "gamma_p")}
    out["tau"][0] = sig_c[0, 3]
    ey, om = 0.0, 0.0
    for i in range(1, n + 1):
        g = i * dgamma
        for _ in range(50):
            eps = np.array([[0.0, ey, 0.0, g - om, om, 0.0, 0.0]])
            if return_map(eps, eps_c, sig_c, gam_c, kf, De, Pi, material.G, material.K,
                          material.code, prm, sig, Dt, gam, flag):
                raise RuntimeError("return mapping failed in the point driver")
            r = np.array([sig[0, 1] + sigma_n, sig[0, 3] - sig[0, 4]])
            if abs(r[0]) <= 1e-12 * sigma_n and abs(r[1]) <= 1e-12 * max(sigma_n, abs(sig[0, 3])):
                break
            D = Dt[0]
            # d eps/d(ey, om): e_yy -> (1), e_xy -> (-om), e_yx -> (+om)
            J = np.array([[D[1, 1], -D[1, 3] + D[1, 4]],
                          [D[3, 1] - D[4, 1], -D[3, 3] + D[3, 4] + D[4, 3] - D[4, 4]]])
            d = np.linalg.solve(J, -r)
            ey, om = ey + d[0], om + d[1]
        else:
            raise RuntimeError("point driver did not converge")
        sig_c, eps_c, gam_c = sig.copy(), eps.copy(), gam.copy()
        out["gamma"][i], out["tau"][i], out["eps_v"][i] = g, sig[0, 3], ey
        out["omega"][i], out["gamma_p"][i] = om, gam[0]
    return out
