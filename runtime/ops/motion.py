"""The realisable-increment reduction as the spec calls it: a proportional servo law bounded by
the velocity, acceleration and braking limits of kinematics.realisable_increment."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from . import kinematics


def realisable_increment(delta: np.ndarray | None, gain: float, pose_c: np.ndarray,
                         pose_p: np.ndarray | None, dt: float, v_max: float, w_max: float,
                         a_max: float, eps_max: float) -> np.ndarray:
    """``delta``: desired increment T[E_c <- E_d]; none (no target) means stop: brake and hold.

    The servo law asks for speed ``gain * distance`` (and ``gain * angle``) toward the desired
    pose; kinematics.realisable_increment then bounds speed by ``v_max``/``w_max``, its change by
    ``a_max*dt``/``eps_max*dt`` and brakes so the target is never overshot. ``pose_p`` none (the
    first step) means the arm is at rest."""
    wanted = np.eye(4) if delta is None else np.asarray(delta, dtype=np.float64)
    previous = pose_c if pose_p is None else pose_p
    if not np.all(np.isfinite(wanted)):
        wanted = np.eye(4)
    dist = float(np.linalg.norm(wanted[:3, 3]))
    try:
        angle = float(Rotation.from_matrix(wanted[:3, :3]).magnitude())
    except ValueError:
        angle = 0.0
    v_lim = min(v_max, gain * dist)
    w_lim = min(w_max, gain * angle)
    return kinematics.realisable_increment(wanted, pose_c, previous, dt, v_lim, w_lim, a_max, eps_max)
