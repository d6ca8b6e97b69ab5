"""Grain sizes and random loose packings.

Grain-size distribution of the paper: diameters uniform *by number* in
[d_min, d_max] = [0.25, 0.75] mm (d50 = 0.5 mm); for clumps the sampled diameter is
the volume-equivalent diameter d_eq of the grain (see ``dem.clumps``).

``random_spheres`` places non-overlapping spheres by random sequential addition
(cell lists; the loop is :func:`dem.kernels.rsa.place_spheres`), reproducibly for a given seed.
"""
from __future__ import annotations

import numpy as np

from .kernels.rsa import BOX_TOO_FULL, DOES_NOT_FIT, place_spheres


def sample_diameters(n: int, d_min: float, d_max: float, rng) -> np.ndarray:
    """n diameters uniform by number in [d_min, d_max] (m)."""
    if not (np.isfinite(d_min) and np.isfinite(d_max)) or d_min <= 0:
        raise ValueError(f"d_min = {d_min} m must be a finite number > 0")
    if d_min > d_max:
        raise ValueError(f"d_min = {d_min} m must not exceed d_max = {d_max} m")
    if n < 0:
        raise ValueError(f"number of grains {n} must be >= 0")
    return rng.uniform(d_min, d_max, n)


def mean_grain_volume(d_min: float, d_max: float) -> float:
    """E[pi d^3/6] for d uniform in [d_min, d_max] (m^3)."""
    if d_max == d_min:
        return np.pi / 6 * d_min ** 3
    return np.pi / 6 * (d_max ** 4 - d_min ** 4) / (4 * (d_max - d_min))


def random_spheres(radii, lo, hi, period=(0, 0, 0), seed=0, max_tries=200, gap=0.0):
    """Random sequential addition of spheres with the given radii inside the box [lo, hi].

    Periodic axes (period > 0) use [0, period) and minimum-image distances; elsewhere
    the sphere must lie fully inside [lo, hi].  Larger spheres are placed first.
    Returns positions (N, 3) in the order of ``radii``.  Raises ValueError when a
    sphere cannot be placed in ``max_tries`` attempts (box too full).
    """
    rng = np.random.default_rng(seed)
    radii = np.asarray(radii, float)
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    period = np.asarray(period, float)
    n = len(radii)
    pos = np.full((n, 3), np.nan)
    if n == 0:
        return pos
    rmax = radii.max()
    h = 2 * rmax + gap
    span = np.where(period > 0, period, hi - lo)
    origin = np.where(period > 0, 0.0, lo)
    if np.any(span <= 0):
        raise ValueError(f"empty box: lo = {lo.tolist()}, hi = {hi.tolist()}")
    ncell = np.maximum(1, np.floor(span / h)).astype(np.int64)
    size = span / ncell
    order = np.argsort(-radii, kind="stable")
    status = np.zeros(2, np.int64)
    place_spheres(radii, order, lo, hi, period, origin, size, ncell, float(gap), int(max_tries),
                  rng, pos, status)
    if status[0] == DOES_NOT_FIT:
        raise ValueError(f"sphere of radius {radii[order[status[1]]]:.4g} m does not fit in the box")
    if status[0] == BOX_TOO_FULL:
        r = radii[order[status[1]]]
        raise ValueError(f"could not place sphere {status[1] + 1} of {n} (radius {r:.4g} m) after "
                         f"{max_tries} tries: the box is too full for a loose random packing")
    return pos


def add_clumps_like(system, x, d, material=0, template=None, seed=0, growth_steps=30,
                    relax_steps=200, relax_damping=0.5):
    """Replace a packing of spheres (centres x, diameters d) by clumps of the same volume.

    Each grain starts as the template inscribed in its sphere (circumscribing diameter
    d, random orientation: no new overlaps) and all grains are then grown together in
    ``growth_steps`` increments, each followed by ``relax_steps`` damped steps, until
    their equivalent diameter is d (union volume = sphere volume).  Returns the body ids.
    """
    from .clumps import enclosing_sphere, paper_template, principal_template

    template = template or paper_template()
    unit, _ = principal_template(template, 1.0)
    _, dc = enclosing_sphere(unit)  # circumscribing diameter per unit d_eq
    d = np.asarray(d, float)
    ids = system.add_clumps(template, d / dc, x, material=material, seed=seed)
    total = dc
    f = total ** (1.0 / growth_steps)
    damping0 = system.damping
    system.finalize()
    system.S = system.S._replace(damping=relax_damping)
    for _ in range(growth_steps):
        system.scale_particles(f)
        system.run(relax_steps)
    system.S = system.S._replace(damping=damping0)
    return ids
