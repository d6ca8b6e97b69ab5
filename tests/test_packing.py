"""Random sequential addition (dem.packing.random_spheres, its loop in dem.kernels.rsa).

The compiled loop keeps placed spheres in cell lists; the reference here checks every placed
sphere (no cells) with the same draws, so any sphere the cells miss would show as a
difference in the positions."""
import numpy as np
import pytest

from dem.packing import random_spheres


def brute_force_rsa(radii, lo, hi, period, seed, max_tries=200, gap=0.0):
    """The algorithm of random_spheres' docstring, all pairs checked: largest first, three
    uniforms per try, minimum image on periodic axes."""
    rng = np.random.default_rng(seed)
    radii, lo, hi, period = (np.asarray(v, float) for v in (radii, lo, hi, period))
    per = period > 0
    pos = np.full((len(radii), 3), np.nan)
    placed = []
    for k in np.argsort(-radii, kind="stable"):
        r = radii[k]
        a = np.where(per, 0.0, lo + r)
        b = np.where(per, period, hi - r)
        for _ in range(max_tries):
            p = a + rng.random(3) * (b - a)
            if placed:
                d = pos[placed] - p
                d = np.where(per, d - period * np.rint(d / np.where(per, period, 1.0)), d)
                if np.any(np.einsum("ij,ij->i", d, d) < (r + radii[placed] + gap) ** 2):
                    continue
            pos[k] = p
            placed.append(k)
            break
        else:
            raise AssertionError("the reference could not place a sphere")
    return pos


@pytest.mark.parametrize("period, gap", [((0.0, 0.0, 0.0), 0.0), ((4e-3, 3e-3, 0.0), 0.0),
                                         ((4e-3, 3e-3, 6e-3), 5e-5)])
def test_cells_find_every_overlap_the_all_pairs_reference_finds(period, gap):
    rng = np.random.default_rng(3)
    radii = 0.5 * rng.uniform(0.25e-3, 0.75e-3, 150)     # the paper's d = 0.25-0.75 mm
    lo, hi = (0.0, 0.0, 0.0), (4e-3, 3e-3, 6e-3)          # a solid fraction of 0.16
    x = random_spheres(radii, lo, hi, period=period, seed=11, gap=gap)
    ref = brute_force_rsa(radii, lo, hi, period, seed=11, gap=gap)
    assert np.array_equal(x, ref)
    # no overlap (minimum image on the periodic axes), inside the walls elsewhere
    per = np.asarray(period) > 0
    d = x[:, None, :] - x[None, :, :]
    d = np.where(per, d - np.asarray(period) * np.rint(d / np.where(per, period, 1.0)), d)
    dist = np.sqrt(np.einsum("ijk,ijk->ij", d, d))
    need = radii[:, None] + radii[None, :] + gap
    np.fill_diagonal(dist, np.inf)
    assert np.all(dist >= need * (1 - 1e-12))
    walls = ~per
    assert np.all(x[:, walls] - radii[:, None] >= np.asarray(lo)[walls])
    assert np.all(x[:, walls] + radii[:, None] <= np.asarray(hi)[walls])


def test_a_box_too_full_or_too_small_is_refused_naming_the_sphere():
    with pytest.raises(ValueError, match=r"could not place sphere \d+ of 3000 \(radius 0.05 m\) "
                                         "after 200 tries: the box is too full"):
        random_spheres(np.full(3000, 0.05), (0, 0, 0), (1, 1, 1), seed=1)
    with pytest.raises(ValueError, match="sphere of radius 0.6 m does not fit in the box"):
        random_spheres([0.6], (0, 0, 0), (1, 1, 1))
