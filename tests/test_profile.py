"""The step loop's phase timers (dem.profile): they add up to the run, leave the physics
bit-identical, and see the walls only where there are walls."""
import numpy as np
import pytest

from dem.kernels.cycles import cycles, cycles_per_second
from dem.materials import Material
from dem.profile import PHASES, StepProfile
from dem.system import System
from dem.walls import Plane


def _box(walls: bool):
    # a 4 x 4 x 4 lattice of spheres 0.1 r apart, jiggled, falling onto the wall
    g = (np.arange(4) + 0.5) * 1.0e-3
    x = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    x += np.random.default_rng(3).uniform(-2e-5, 2e-5, x.shape)
    s = System(period=(0.0 if walls else 4e-3, 4e-3, 4e-3), gravity=(0, 0, -9.81), threads=1)
    m = s.add_material(Material(friction_deg=20.0))
    s.add_spheres(x, np.full(len(x), 4.76e-4), m)
    if walls:
        s.add_wall("bottom", Plane((0, 0, 0), (0, 0, 1)), m)
    return s


def test_counter_is_monotonic_and_calibrated():
    a, b = cycles(), cycles()
    assert b >= a
    assert cycles_per_second(0.02) > 1e6       # any counter worth timing with ticks faster


@pytest.mark.parametrize("walls", [True, False])
def test_phase_times_sum_to_the_run_and_leave_results_unchanged(walls):
    ref, s = _box(walls), _box(walls)
    ref.run(400)
    prof = StepProfile()
    s.run(150, profile=prof)
    s.run(250, profile=prof)
    assert np.array_equal(s.B.x, ref.B.x) and np.array_equal(s.B.v, ref.B.v)
    b = prof.breakdown()
    assert b["steps"] == 400 and set(b["seconds"]) == {*PHASES, "rebuild", "between_chunks"}
    assert all(v >= 0 for v in b["seconds"].values())
    # the parts are a partition of the run's wall time (scaled ticks: exact for the loop)
    assert sum(b["seconds"].values()) == pytest.approx(b["run_s"], rel=1e-9)
    if not walls:     # only the timer reads themselves (tens of ticks a step)
        # Ticks per step of the wall phase: this box without walls against the same box on a
        # wall (a real wall_forces call), measured 124-127 against 8 500-8 800 on the idle
        # machine (2026-12-18).  The bound, 10 % of the wall case, leaves 7x for noise and is
        # far below any wall work.  The least of three runs, because the counter ticks
        # through a preemption.
        k = PHASES.index("wall_forces")
        ticks = [prof.cycles[k] / prof.steps]
        for _ in range(2):
            p = StepProfile()
            s.run(400, profile=p)
            ticks.append(p.cycles[k] / p.steps)
        w = _box(True)
        w.run(100)
        pw = StepProfile()
        w.run(400, profile=pw)
        assert min(ticks) < 0.1 * pw.cycles[k] / pw.steps, (ticks, pw.cycles[k] / pw.steps)
