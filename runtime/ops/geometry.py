"""Geometry operations of the specification: pose constructors, the orientation of a position-only
object frame, products and norms of free vectors, and trajectories held in memory."""
from __future__ import annotations

import numpy as np

from .. import se3
from ..values import Record


def pose(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Homogeneous transformation from a translation and roll-pitch-yaw angles (rad, extrinsic xyz)."""
    return se3.pose(se3.rpy(roll, pitch, yaw), (x, y, z))


_last_aligned: list = [None, None]  # (the last read-only position, its pose, read-only)


def aligned(p: np.ndarray) -> np.ndarray:
    """A full pose for a position whose orientation is undetermined (the ball is a sphere): the object
    frame is given the orientation of the reference frame. (The pose of the last read-only position
    is kept: between two camera frames a control step asks for the same one.)"""
    last = _last_aligned
    if p is last[0]:
        return last[1]
    x, y, z = np.asarray(p, dtype=np.float64).tolist()
    t = np.array([[1.0, 0.0, 0.0, x], [0.0, 1.0, 0.0, y], [0.0, 0.0, 1.0, z], [0.0, 0.0, 0.0, 1.0]])
    if type(p) is np.ndarray and not p.flags.writeable:
        t.setflags(write=False)
        last[0], last[1] = p, t
    return t


# ---- free vectors V[A] (displacements, velocities): frame-invariant numbers and the cross product ----
def dot(a: np.ndarray, b: np.ndarray) -> float:
    """a . b of two free vectors expressed in the same frame (the checker sees to it)."""
    return float(np.dot(a, b))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two free vectors in the same frame, in that frame (rotations preserve it)."""
    return np.cross(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))


def norm(v: np.ndarray) -> float:
    """|v|: the length of a free vector, the same in every frame."""
    return float(np.linalg.norm(v))


# ---- trajectories held in memory ----
def waypoint(trajectory: tuple, k: int) -> np.ndarray:
    """The k-th pose of a trajectory held in memory (the last one once k runs past the end)."""
    return trajectory[min(max(int(k), 0), len(trajectory) - 1)]


def next_waypoint(trajectory: tuple, k: int, pose_c: np.ndarray, tolerance: float) -> int:
    """Advance to the next waypoint once the current pose is within ``tolerance`` (m, and rad/m)."""
    k = min(max(int(k), 0), len(trajectory) - 1)
    target = trajectory[k]
    err = np.linalg.norm(target[:3, 3] - pose_c[:3, 3])
    rot = se3.rotation_angle(target[:3, :3].T @ pose_c[:3, :3])
    if err <= tolerance and rot <= 10 * tolerance and k < len(trajectory) - 1:
        return k + 1
    return k


def moving_point(position: np.ndarray, velocity: np.ndarray) -> Record:
    """A point and its velocity, as one value: the record ``{position, velocity}``."""
    return Record(position=np.asarray(position, dtype=np.float64), velocity=np.asarray(velocity, dtype=np.float64))
