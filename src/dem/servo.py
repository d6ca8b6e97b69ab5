"""Wall control and wall loads of a :class:`dem.system.System`.

Walls translate rigidly (no rotation) with a prescribed velocity; a force servo
overrides the velocity component along its direction.  Loads are those of the grains
on the wall: force (N), torque about the wall's origin + displacement (N m), sum of
the normal stiffnesses of its contacts (N/m).  Every function takes the system as its
first argument (``System`` binds them as methods); ``wall`` is a wall id
(:meth:`System.add_wall`, :meth:`System.wall_id`).
"""
from __future__ import annotations

import numpy as np

from .engine import rebuild

__all__ = ["set_wall_velocity", "set_servo", "move_wall", "wall_displacement", "wall_force",
           "mean_wall_forces", "wall_torque", "wall_stiffness"]


def set_wall_velocity(s, wall: int, velocity) -> None:
    """Prescribed wall velocity (m/s); a servo still overrides its own direction."""
    s.walls[wall].velocity = np.asarray(velocity, float).reshape(3).copy()
    if s._ready:
        s.WS.vel_presc[wall] = s.walls[wall].velocity
        s.WS.vel[wall] = s.walls[wall].velocity


def set_servo(s, wall: int, direction, target_force: float, gain: float = 0.3,
              vmax: float = 0.1) -> None:
    """Hold the grains' force on ``wall`` along ``direction`` at ``target_force`` N.

    v = clip(gain (F - F*) / (K_w dt), +-vmax) along ``direction`` (the direction
    in which the grains push the wall; v > 0 moves it away when overloaded); K_w is the
    wall's contact stiffness (N/m), vmax in m/s.  ``direction = (0, 0, 0)`` switches the
    servo off.
    """
    d = np.asarray(direction, float).reshape(3)
    nd = np.linalg.norm(d)
    if nd > 0:
        d = d / nd
    if not (np.isfinite(gain) and 0 < gain <= 1):
        raise ValueError(f"servo gain {gain} must be in (0, 1]")
    if not (np.isfinite(vmax) and vmax > 0):
        raise ValueError(f"servo vmax {vmax} m/s must be > 0")
    w = s.walls[wall]
    w.servo_dir, w.servo_target, w.servo_gain, w.servo_vmax = d, float(target_force), float(gain), float(vmax)
    if s._ready:
        s.WS.servo_dir[wall] = d
        s.WS.servo_target[wall] = w.servo_target
        s.WS.servo_gain[wall] = w.servo_gain
        s.WS.servo_vmax[wall] = w.servo_vmax


def move_wall(s, wall: int, displacement) -> None:
    """Displace a wall (m), e.g. to place it before a stage; its history is kept."""
    s.finalize()
    s.WS.disp[wall] += np.asarray(displacement, float).reshape(3)
    rebuild(s)


def wall_displacement(s, wall: int) -> np.ndarray:
    """Displacement (m) of the wall from its frame at zero displacement."""
    s.finalize()
    return s.WS.disp[wall].copy()


def wall_force(s, wall: int) -> np.ndarray:
    """Force (N) exerted by the grains on the wall during the last step."""
    s.finalize()
    return s.WS.force[wall].copy()


def mean_wall_forces(s, reset: bool = True) -> np.ndarray:
    """Forces (Nw, 3) of the grains on the walls averaged over the steps since the last
    reset (the instantaneous force if no step was run)."""
    s.finalize()
    WS = s.WS
    n = WS.n_sum[0]
    out = WS.force_sum / n if n > 0 else WS.force.copy()
    if reset:
        WS.force_sum[:] = 0.0
        WS.n_sum[0] = 0.0
    return out[:len(s.walls)].copy()


def wall_torque(s, wall: int) -> np.ndarray:
    """Torque (N m) of the grains' forces about the wall's origin (+ displacement)."""
    s.finalize()
    return s.WS.torque[wall].copy()


def wall_stiffness(s, wall: int) -> float:
    """Sum of the normal stiffnesses of the wall's contacts (N/m) in the last step."""
    s.finalize()
    return float(s.WS.kn_sum[wall])
