"""Operations for the conditions of behaviours: norms of positions and transformations (on
:mod:`easpec.runtime.se3`), and "held for" time, which a spec keeps in memory: a ^{c,c}f function
writes ``held^{i+1} = held_for(condition, held^i, period)`` and a condition reads ``held >= limit``."""
from __future__ import annotations

import math

import numpy as np

from .. import se3


def position_norm(p: np.ndarray) -> float:
    """|p|: the distance of a position P[A <- B] (3,) from the origin of A."""
    return math.hypot(*np.asarray(p, dtype=np.float64).tolist())


def translation_norm(t: np.ndarray) -> float:
    """The length of the translation of a transformation T[A <- B] (4, 4)."""
    return math.hypot(*np.asarray(t, dtype=np.float64)[:3, 3].tolist())


def rotation_norm(t: np.ndarray) -> float:
    """The angle (rad, in [0, pi]) of the rotation of a transformation T[A <- B] (4, 4)."""
    return se3.rotation_angle(np.asarray(t, dtype=np.float64)[:3, :3])


def held_for(condition: bool, held_s: float, dt: float) -> float:
    """How long ``condition`` has held, after one more step of ``dt`` seconds: ``held_s + dt``
    while it holds, 0 once it does not."""
    return float(held_s) + float(dt) if condition else 0.0


# ---- for invariants: finite values, bounds, what is in front of a camera ----

def finite(v: np.ndarray) -> bool:
    """Whether every entry of a vector or matrix is finite (no NaN, no infinity)."""
    a = v if type(v) is np.ndarray and v.dtype == np.float64 else np.asarray(v, dtype=np.float64)
    if a.size <= 16:  # the monitors call it at every step: Python floats beat a ufunc on a few entries
        entries = a.ravel().tolist()
        total = sum(entries)  # finite when every entry is, unless it overflows: then look at each
        return total - total == 0.0 or all(map(math.isfinite, entries))
    return bool(np.isfinite(a).all())


def finite_transform(t: np.ndarray) -> bool:
    """Whether a transformation T[A <- B] (4, 4) has only finite entries."""
    return finite(t)


def all_within(v: np.ndarray, low: np.ndarray, high: np.ndarray) -> bool:
    """Whether ``low <= v <= high`` entry by entry (NaN is within nothing)."""
    v = np.asarray(v, dtype=np.float64)
    return bool(((v >= np.asarray(low, dtype=np.float64)) & (v <= np.asarray(high, dtype=np.float64))).all())


#: the slack of joint-limit tests, as the kinematics' own (runtime/ops/motion.py admissible_joints)
JOINT_LIMIT_TOLERANCE = 1e-9


def within_joint_limits(model, theta: np.ndarray) -> bool:
    """Whether joint positions ``theta`` are finite and within the kinematic model's limits
    (``model.lower_list``, ``model.upper_list``, Python floats as a KinematicModel keeps them; an
    unlimited joint has infinite ones)."""
    a = theta if type(theta) is np.ndarray and theta.dtype == np.float64 else np.asarray(theta, dtype=np.float64)
    q = a.tolist()
    lower, upper = model.lower_list, model.upper_list
    if not isinstance(q, list) or len(q) != len(lower):
        return False
    tol = JOINT_LIMIT_TOLERANCE
    for x, lo, hi in zip(q, lower, upper):  # (x - x is 0 for a finite x, NaN for an infinite one)
        if not (lo - tol <= x <= hi + tol and x - x == 0.0):
            return False
    return True


def in_front(p: np.ndarray) -> bool:
    """Whether a position P[C <- X] lies in front of the camera C (z > 0) and is finite."""
    x, y, z = np.asarray(p, dtype=np.float64).tolist()
    return math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and z > 0.0


def length(trajectory: tuple) -> int:
    """The number of waypoints of a trajectory."""
    return len(trajectory)
