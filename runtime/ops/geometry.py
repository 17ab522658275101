"""Geometry operations of the specification: pose constructors, the orientation of a position-only
object frame, and trajectories held in memory."""
from __future__ import annotations

import numpy as np

from .. import se3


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
    t = np.eye(4)
    t[:3, 3] = p
    if type(p) is np.ndarray and not p.flags.writeable:
        t.setflags(write=False)
        last[0], last[1] = p, t
    return t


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
