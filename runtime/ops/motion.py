"""The realisable increment (Sections 5.2, 5.4, 5.5 of the paper) as the spec calls it: a proportional
servo law, bounded by velocity, acceleration and braking limits; the workspace limit and the joint guard."""
from __future__ import annotations

import math

import numpy as np

from .. import se3


def realisable_increment(delta: np.ndarray | None, gain: float, pose_c: np.ndarray,
                         pose_p: np.ndarray | None, dt: float, v_max: float, w_max: float,
                         a_max: float, eps_max: float) -> np.ndarray:
    """The desired increment ``delta`` = T[E_c <- E_d] reduced to T[E_c <- E_d'], realisable in one
    period ``dt``.

    ``pose_c``, ``pose_p``: current and previous measured T[0 <- E] (``dt`` seconds apart) give the
    measured linear and angular velocity; ``pose_p`` none (the first step): at rest.

    The servo law asks for speed ``gain * distance`` (and ``gain * angle``) toward the desired pose,
    but slows down no faster than ``a_max`` (``eps_max``) allows — braking near the target is the
    reduction's own, which never overshoots. The result translates along delta's translation and
    rotates about delta's rotation axis; its speeds (distance/dt, angle/dt) are at most ``v_max`` /
    ``w_max``, exceed the measured speed along that direction by at most ``a_max*dt`` /
    ``eps_max*dt``, never overshoot delta, and obey the braking bound in its discrete form
    s^2 <= 2 a (D - s dt), so that braking itself needs at most ``a*dt`` of speed change per period.

    ``delta`` none (no target) means stop and hold: brake from the measured velocity within
    ``a_max`` (``eps_max``) to rest, then hold (an immediate stop would be a jump of the velocity,
    the very thing the bounds exist to prevent). A non-finite ``delta`` is no target either. A
    non-finite measured pose (the velocity is unknown), a non-finite or non-positive bound or
    period: hold now (identity)."""
    hold = np.eye(4)
    try:
        Tc = np.asarray(pose_c, dtype=np.float64)
        Tp = Tc if pose_p is None else np.asarray(pose_p, dtype=np.float64)
        D = None if delta is None else np.asarray(delta, dtype=np.float64)
        params = [float(x) for x in (gain, dt, v_max, w_max, a_max, eps_max)]
    except (TypeError, ValueError):
        return hold
    if Tc.shape != (4, 4) or Tp.shape != (4, 4) or (D is not None and D.shape != (4, 4)):
        return hold
    if not (np.isfinite(Tc).all() and np.isfinite(Tp).all()):
        return hold
    gain, dt, v_max, w_max, a_max, eps_max = params
    if not all(math.isfinite(x) for x in params[1:]):
        return hold
    if dt <= 0.0 or v_max < 0.0 or w_max < 0.0 or a_max <= 0.0 or eps_max <= 0.0:
        return hold

    v_meas, w_meas = _measured_velocity(Tc, Tp, dt)
    if D is None or not np.isfinite(D).all():  # no (valid) target: brake to rest
        D = _stopping_increment(v_meas, w_meas, a_max, eps_max)
    t = D[:3, 3]
    dist = math.sqrt(float(t @ t))
    rv = se3.log3(D[:3, :3])
    angle = math.sqrt(float(rv @ rv))
    # the servo law's speeds, but never a deceleration beyond a_max (eps_max)
    v_lim = min(v_max, max(gain * dist, math.sqrt(float(v_meas @ v_meas)) - a_max * dt))
    w_lim = min(w_max, max(gain * angle, math.sqrt(float(w_meas @ w_meas)) - eps_max * dt))
    if v_lim < 0.0 or w_lim < 0.0:  # a negative gain
        return hold

    out = np.eye(4)
    if dist > 0.0:
        u = t / dist
        s = _limited_speed(dist, float(v_meas @ u), dt, v_lim, a_max)
        out[:3, 3] = u * min(s * dt, dist)
    if angle > 0.0:
        axis = rv / angle
        s = _limited_speed(angle, float(w_meas @ axis), dt, w_lim, eps_max)
        out[:3, :3] = se3.exp3(axis * min(s * dt, angle))
    return out


def _measured_velocity(pose_c: np.ndarray, pose_p: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear and angular velocity over the last period, both in E_c (the angular velocity's axis
    is the same in E_p and E_c)."""
    Rc = pose_c[:3, :3]
    v = Rc.T @ (pose_c[:3, 3] - pose_p[:3, 3]) / dt
    w = se3.log3(pose_p[:3, :3].T @ Rc) / dt
    return v, w


def _stopping_increment(v: np.ndarray, w: np.ndarray, a_max: float, eps_max: float) -> np.ndarray:
    """T[E_c <- E_s]: the pose where the arm comes to rest braking at ``a_max`` (``eps_max``) from
    the measured velocity (v, w) in E_c: v^2 / (2 a_max) ahead along v, turned by w^2 / (2 eps_max)
    about w. Identity at rest."""
    out = np.eye(4)
    out[:3, 3] = v * (math.sqrt(float(v @ v)) / (2.0 * a_max))
    speed = math.sqrt(float(w @ w))
    if speed > 0.0:
        out[:3, :3] = se3.exp3(w * (speed / (2.0 * eps_max)))
    return out


def _limited_speed(dist: float, s_meas: float, dt: float, s_max: float, acc: float) -> float:
    """Largest speed >= 0 along the remaining distance ``dist`` that respects the speed bound
    ``s_max``, the change bound ``s_meas + acc*dt`` and braking: after moving ``s*dt`` the
    remaining distance must still allow stopping with deceleration ``acc``, i.e.
    s^2 <= 2 acc (dist - s dt)  (which implies s <= sqrt(2 acc dist) and s dt <= dist)."""
    if dist <= 0.0:
        return 0.0
    s_brake = -acc * dt + math.sqrt((acc * dt) ** 2 + 2.0 * acc * dist)
    s = min(s_max, s_meas + acc * dt, s_brake, dist / dt)
    return max(s, 0.0)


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
            out[:3, :3] = se3.align(z, target) @ desired[:3, :3]
    return se3.inverse(pose_c) @ out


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


def lead(increment: np.ndarray, pose_c: np.ndarray, velocity: np.ndarray, time: float) -> np.ndarray:
    """A desired increment T[E_c <- E_d] moved ahead by where a target moving with ``velocity``
    (frame 0's axes) will be after ``time``: the desired position shifted by ``velocity * time``.
    Given to the proportional law of :func:`realisable_increment` with ``time`` = 1 / gain, this is a
    velocity feed-forward: the law's speed ``gain * distance`` becomes ``gain * error + velocity``."""
    out = np.array(increment, dtype=np.float64)
    shift = np.asarray(velocity, dtype=np.float64).reshape(3) * float(time)
    out[:3, 3] = out[:3, 3] + np.asarray(pose_c, dtype=np.float64)[:3, :3].T @ shift
    return out
