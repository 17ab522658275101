"""Geometry operations of the specification: pose constructors, the orientation of a position-only
object frame, products and norms of free vectors, and trajectories held in memory."""
from __future__ import annotations

import numpy as np

from .. import se3


def pose(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Homogeneous transformation from a translation and roll-pitch-yaw angles (rad, extrinsic xyz)."""
    return se3.pose(se3.rpy(roll, pitch, yaw), (x, y, z))


def aligned(p: np.ndarray) -> np.ndarray:
    """A full pose for a position whose orientation is undetermined (the ball is a sphere): the object
    frame is given the orientation of the reference frame."""
    return se3.pose(np.eye(3), p)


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
