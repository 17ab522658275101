"""The realisable-increment reduction (Sections 5.2, 5.4, 5.5 of the paper) as the spec calls it:
a proportional servo law, bounded by kinematics.realisable_increment's velocity, acceleration and
braking limits."""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from . import kinematics


def realisable_increment(delta: np.ndarray | None, gain: float, pose_c: np.ndarray,
                         pose_p: np.ndarray | None, dt: float, v_max: float, w_max: float,
                         a_max: float, eps_max: float) -> np.ndarray:
    """``delta``: desired increment T[E_c <- E_d]; none (no target) means stop and hold: brake from
    the measured velocity within ``a_max`` (``eps_max``) to rest, then hold (an immediate stop
    would be a jump of the velocity, the very thing the bounds exist to prevent). A non-finite
    ``delta`` is no target either; a non-finite measured pose (the velocity is unknown): hold now.

    The servo law asks for speed ``gain * distance`` (and ``gain * angle``) toward the desired
    pose, but slows down no faster than ``a_max`` (``eps_max``) allows — braking near the target is
    the reduction's own, which never overshoots. ``pose_p`` none (the first step): at rest."""
    previous = pose_c if pose_p is None else pose_p
    if not (np.isfinite(pose_c).all() and np.isfinite(previous).all()):
        return np.eye(4)
    wanted = None if delta is None else np.asarray(delta, dtype=np.float64)
    if wanted is None or not np.isfinite(wanted).all():  # no (valid) target: brake to rest
        wanted = _stopping_increment(pose_c, previous, dt, a_max, eps_max)
    t = wanted[:3, 3]
    dist = math.sqrt(float(t @ t))  # == np.linalg.norm(t)
    angle = kinematics.rotation_angle(wanted[:3, :3])  # == Rotation.from_matrix(...).magnitude(), cheaper
    v_meas, w_meas = _measured_speeds(pose_c, previous, dt)
    v_lim = min(v_max, max(gain * dist, v_meas - a_max * dt))
    w_lim = min(w_max, max(gain * angle, w_meas - eps_max * dt))
    return kinematics.realisable_increment(wanted, pose_c, previous, dt, v_lim, w_lim, a_max, eps_max)


def _stopping_increment(pose_c: np.ndarray, pose_p: np.ndarray, dt: float, a_max: float,
                        eps_max: float) -> np.ndarray:
    """T[E_c <- E_s]: the pose where the arm comes to rest braking at ``a_max`` (``eps_max``) from
    its measured velocity: v^2 / (2 a_max) ahead along the velocity, turned by w^2 / (2 eps_max)
    about the angular velocity. Identity at rest, on a first step or for non-positive bounds."""
    out = np.eye(4)
    if not (dt > 0 and a_max > 0 and eps_max > 0):
        return out
    R = pose_c[:3, :3]
    v = R.T @ (pose_c[:3, 3] - pose_p[:3, 3]) / dt  # in E_c
    out[:3, 3] = v * (math.sqrt(float(v @ v)) / (2.0 * a_max))
    w = Rotation.from_matrix(pose_p[:3, :3].T @ R).as_rotvec() / dt  # same axis in E_p and E_c
    speed = math.sqrt(float(w @ w))
    if speed > 0.0:
        out[:3, :3] = Rotation.from_rotvec(w * (speed / (2.0 * eps_max))).as_matrix()
    return out


def _measured_speeds(pose_c: np.ndarray, pose_p: np.ndarray, dt: float) -> tuple[float, float]:
    if dt <= 0:
        return 0.0, 0.0
    d = pose_c[:3, 3] - pose_p[:3, 3]
    v = math.sqrt(float(d @ d)) / dt
    cos = (float(np.trace(pose_p[:3, :3].T @ pose_c[:3, :3])) - 1.0) / 2.0
    return v, math.acos(min(1.0, max(-1.0, cos))) / dt  # scalar math: numpy's clip/arccos cost more


def limit_to_workspace(increment: np.ndarray, pose_c: np.ndarray, box_min: np.ndarray, box_max: np.ndarray,
                       approach_axis: np.ndarray, cone_half_angle: float) -> np.ndarray:
    """Constrain a desired increment T[E_c <- E_d] so that the desired gripper position stays in the
    box [box_min, box_max] (base frame) and its approach axis (E's z) within ``cone_half_angle`` of
    ``approach_axis``: a target outside makes the arm stop at the boundary, never cross it. A desired
    orientation outside the cone is replaced by the current one when that is inside, else by the
    nearest orientation on the cone's axis side."""
    desired = pose_c @ increment
    out = desired.copy()
    out[:3, 3] = np.minimum(np.maximum(desired[:3, 3], box_min), box_max)  # == np.clip, cheaper
    axis = np.asarray(approach_axis, dtype=np.float64)
    axis = axis / math.sqrt(float(axis @ axis))
    cos_limit = math.cos(cone_half_angle)
    if float(desired[:3, 2] @ axis) < cos_limit:
        current_ok = float(pose_c[:3, 2] @ axis) >= cos_limit
        if current_ok:
            out[:3, :3] = pose_c[:3, :3]
        else:  # rotate the desired approach axis onto the cone's boundary, keeping the rest
            z = desired[:3, 2]
            perp = z - (z @ axis) * axis
            n = np.linalg.norm(perp)
            perp = perp / n if n > 1e-12 else np.array([1.0, 0.0, 0.0])
            target = np.cos(cone_half_angle) * axis + np.sin(cone_half_angle) * perp
            rot, _ = Rotation.align_vectors([target], [z])
            out[:3, :3] = rot.as_matrix() @ desired[:3, :3]
    inv = np.eye(4)
    inv[:3, :3] = pose_c[:3, :3].T
    inv[:3, 3] = -pose_c[:3, :3].T @ pose_c[:3, 3]
    return inv @ out


def admissible_joints(model, theta: np.ndarray | None) -> np.ndarray | None:
    """``theta`` if it is finite and within the model's joint limits, else none (the caller holds)."""
    if theta is None:
        return None
    theta = np.asarray(theta, dtype=np.float64)
    if theta.shape != model.lower.shape or not np.isfinite(theta).all():
        return None
    if (theta < model.lower - 1e-9).any() or (theta > model.upper + 1e-9).any():
        return None
    return theta
