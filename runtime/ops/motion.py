"""The realisable increment (Sections 5.2, 5.4, 5.5 of the paper) as the spec calls it: a proportional
servo law, bounded by velocity, acceleration and braking limits; the workspace limit and the joint guard."""
from __future__ import annotations

import math

import numpy as np

from .. import se3


def realisable_increment(delta: np.ndarray | None, gain: float, previous: np.ndarray, dt: float,
                         v_max: float, w_max: float, a_max: float, eps_max: float) -> np.ndarray:
    """The desired increment ``delta`` = T[E_p <- E_d] from the pose last commanded (E_p) reduced to
    T[E_p <- E_d'], realisable in one period ``dt``.

    ``previous`` is the increment sent one period before (T[E_pp <- E_p], ending where this one
    starts): it gives the commanded linear and angular velocity, so the bounds hold on the
    command itself, not on a measured velocity that lags it. The servo law asks for the velocity ``gain * distance``
    (``gain * angle``) toward the desired pose, at most ``v_max`` (``w_max``) and slow enough to
    stop on the target braking at ``a_max`` (``eps_max``) — in its discrete form
    s^2 <= 2 a (D - s dt). The result is the previous velocity moved toward that one by at most
    ``a_max * dt`` (``eps_max * dt``): as vectors, so a change of direction counts too. Its speeds
    are at most ``v_max`` / ``w_max``.

    ``delta`` none or non-finite (no target) means stop and hold: brake within ``a_max``
    (``eps_max``) to rest. A non-finite ``previous`` (the velocity is unknown), a non-finite or
    non-positive bound or period: hold now (identity)."""
    return _bounded_increment(delta, None, gain, previous, dt, v_max, w_max, a_max, eps_max)


def tracking_increment(delta: np.ndarray | None, velocity: np.ndarray | None, gain: float, previous: np.ndarray,
                       dt: float, v_max: float, w_max: float, a_max: float, eps_max: float) -> np.ndarray:
    """:func:`realisable_increment` with a feed-forward velocity, for predictive servos: toward a
    target moving at ``velocity`` (a free vector in E_p; none: at rest) the law asks for
    ``velocity + gain * t`` (t: ``delta``'s translation; the proportional part within its braking
    distance, so it does not overshoot the moving target), at most ``v_max``; the result is the
    previous increment's velocity moved toward it by at most ``a_max * dt``. The rotation is the
    proportional law's. Bounded as the proportional law is, against the increment sent last, so
    the bounds hold on the command itself. No target: brake to rest and hold."""
    try:
        vff = (0.0, 0.0, 0.0) if velocity is None else tuple(np.asarray(velocity, dtype=np.float64).reshape(3).tolist())
    except (TypeError, ValueError):
        return np.eye(4)
    return _bounded_increment(delta, vff, gain, previous, dt, v_max, w_max, a_max, eps_max)


def _finite(values: list) -> bool:
    """Whether every entry is finite (one sum tests them all unless it overflows)."""
    return math.isfinite(sum(values)) or all(map(math.isfinite, values))


def _bounded_increment(delta: np.ndarray | None, vff: tuple[float, ...] | None, gain: float, previous: np.ndarray,
                       dt: float, v_max: float, w_max: float, a_max: float, eps_max: float) -> np.ndarray:
    """Both laws: the velocity asked for (the proportional law's, plus ``vff`` when given), reached
    from the previous increment's velocity within the acceleration bounds. (On Python floats: for
    4x4 poses cheaper than NumPy's and Pinocchio's per-call cost, above all in a closed loop whose
    physics and rendering leave their code out of the caches between two steps.)"""
    try:
        Q = np.asarray(previous, dtype=np.float64)
        D = None if delta is None else np.asarray(delta, dtype=np.float64)
        gain, dt, v_max, w_max = float(gain), float(dt), float(v_max), float(w_max)
        a_max, eps_max = float(a_max), float(eps_max)
    except (TypeError, ValueError):
        return np.eye(4)
    if Q.shape != (4, 4) or (D is not None and D.shape != (4, 4)):
        return np.eye(4)
    if not _finite([gain, dt, v_max, w_max, a_max, eps_max]):
        return np.eye(4)
    if dt <= 0.0 or v_max < 0.0 or w_max < 0.0 or a_max <= 0.0 or eps_max <= 0.0 or gain < 0.0:
        return np.eye(4)
    q = Q.ravel().tolist()
    if not _finite(q):
        return np.eye(4)
    # the previous velocity, in E_p: its translation was along E_pp's axes, R^T t
    r00, r01, r02, tx, r10, r11, r12, ty, r20, r21, r22, tz = q[:12]
    v0 = ((r00 * tx + r10 * ty + r20 * tz) / dt, (r01 * tx + r11 * ty + r21 * tz) / dt,
          (r02 * tx + r12 * ty + r22 * tz) / dt)
    l0, l1, l2 = se3.log3_floats(r00, r01, r02, r10, r11, r12, r20, r21, r22)  # the same axis in E_pp and E_p
    w0 = (l0 / dt, l1 / dt, l2 / dt)
    d = None if D is None else D.ravel().tolist()
    if d is None or not _finite(d) or (vff is not None and not _finite(list(vff))):
        v_des: tuple[float, ...] = (0.0, 0.0, 0.0)  # no (valid) target: brake to rest
        w_des: tuple[float, ...] = (0.0, 0.0, 0.0)
    else:
        if vff is None:
            v_des = _desired_velocity((d[3], d[7], d[11]), gain, dt, v_max, a_max)
        else:  # the proportional part within its braking distance, plus the feed-forward, at most v_max
            p = _desired_velocity((d[3], d[7], d[11]), gain, dt, math.inf, a_max)
            x, y, z = vff[0] + p[0], vff[1] + p[1], vff[2] + p[2]
            s = math.sqrt(x * x + y * y + z * z)
            k = v_max / s if s > v_max else 1.0
            v_des = (x * k, y * k, z * k)
        w_des = _desired_velocity(se3.log3_floats(d[0], d[1], d[2], d[4], d[5], d[6], d[8], d[9], d[10]),
                                  gain, dt, w_max, eps_max)
    v = _toward(v0, v_des, a_max * dt, v_max)
    w = _toward(w0, w_des, eps_max * dt, w_max)
    (o00, o01, o02), (o10, o11, o12), (o20, o21, o22) = se3.exp3_floats(w[0] * dt, w[1] * dt, w[2] * dt)
    return np.array([[o00, o01, o02, v[0] * dt], [o10, o11, o12, v[1] * dt],
                     [o20, o21, o22, v[2] * dt], [0.0, 0.0, 0.0, 1.0]])


def _desired_velocity(d: tuple[float, ...], gain: float, dt: float, s_max: float, acc: float) -> tuple[float, ...]:
    """The servo law's velocity toward the remaining displacement ``d`` (a translation or a rotation
    vector): speed ``gain * |d|``, at most ``s_max`` and at most what still stops on the target
    braking with ``acc``: s^2 <= 2 acc (|d| - s dt), which implies s dt <= |d|."""
    dist = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if dist <= 0.0:
        return (0.0, 0.0, 0.0)
    s_brake = -acc * dt + math.sqrt((acc * dt) ** 2 + 2.0 * acc * dist)
    k = max(min(s_max, gain * dist, s_brake), 0.0) / dist
    return (d[0] * k, d[1] * k, d[2] * k)


def _toward(v0: tuple[float, ...], v1: tuple[float, ...], step: float, s_max: float) -> tuple[float, ...]:
    """``v0`` moved toward ``v1`` by at most ``step`` (a vector bound on the change); when both are
    within ``s_max`` so is the result (it lies between them). A ``v0`` beyond ``s_max`` (not one
    this function made) is scaled back to it."""
    dx, dy, dz = v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2]
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    if n > step:
        k = step / n
        dx, dy, dz = dx * k, dy * k, dz * k
    x, y, z = v0[0] + dx, v0[1] + dy, v0[2] + dz
    s = math.sqrt(x * x + y * y + z * z)
    if s > s_max:
        k = s_max / s
        x, y, z = x * k, y * k, z * k
    return (x, y, z)


def limit_to_workspace(increment: np.ndarray, pose_c: np.ndarray, box_min: np.ndarray, box_max: np.ndarray,
                       approach_axis: np.ndarray, cone_half_angle: float) -> np.ndarray:
    """Constrain a desired increment T[E_c <- E_d] so that the desired gripper position stays in the
    box [box_min, box_max] (base frame) and its approach axis (E's z) within ``cone_half_angle`` of
    ``approach_axis``: a target outside makes the arm stop at the boundary, never cross it. A desired
    orientation outside the cone is replaced by the current one when that is inside, else by the
    nearest orientation on the cone's axis side."""
    cos_limit = math.cos(cone_half_angle)
    (p00, p01, p02, px), (p10, p11, p12, py), (p20, p21, p22, pz) = np.asarray(pose_c, dtype=np.float64)[:3].tolist()
    (i00, i01, i02, ix), (i10, i11, i12, iy), (i20, i21, i22, iz) = np.asarray(increment, dtype=np.float64)[:3].tolist()
    a0, a1, a2 = np.asarray(approach_axis, dtype=np.float64).tolist()
    n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    a0, a1, a2 = a0 / n, a1 / n, a2 / n
    # the desired approach axis (third column of pose_c's rotation times the increment's)
    z0, z1, z2 = (p00 * i02 + p01 * i12 + p02 * i22, p10 * i02 + p11 * i12 + p12 * i22,
                  p20 * i02 + p21 * i12 + p22 * i22)
    if z0 * a0 + z1 * a1 + z2 * a2 >= cos_limit:
        # within the cone: the position alone is limited; the rotation stays the increment's and
        # the result is pose_c^-1 (clamped desired position) (on Python floats: cheaper)
        (l0, l1, l2), (h0, h1, h2) = np.asarray(box_min).tolist(), np.asarray(box_max).tolist()
        x = min(max(p00 * ix + p01 * iy + p02 * iz + px, l0), h0) - px
        y = min(max(p10 * ix + p11 * iy + p12 * iz + py, l1), h1) - py
        z = min(max(p20 * ix + p21 * iy + p22 * iz + pz, l2), h2) - pz
        return np.array([[i00, i01, i02, p00 * x + p10 * y + p20 * z], [i10, i11, i12, p01 * x + p11 * y + p21 * z],
                         [i20, i21, i22, p02 * x + p12 * y + p22 * z], [0.0, 0.0, 0.0, 1.0]])
    desired = pose_c @ increment
    out = desired.copy()
    out[:3, 3] = np.minimum(np.maximum(desired[:3, 3], box_min), box_max)  # == np.clip, cheaper
    axis = np.array([a0, a1, a2])
    if float(desired[:3, 2] @ axis) < cos_limit:
        current_ok = float(pose_c[:3, 2] @ axis) >= cos_limit
        if current_ok:
            out[:3, :3] = pose_c[:3, :3]
        else:  # rotate the desired approach axis onto the cone's boundary, keeping the rest
            z = desired[:3, 2]
            perp = z - (z @ axis) * axis
            pn = float(np.linalg.norm(perp))
            perp = perp / pn if pn > 1e-12 else np.array([1.0, 0.0, 0.0])
            target = np.cos(cone_half_angle) * axis + np.sin(cone_half_angle) * perp
            out[:3, :3] = se3.align(z, target) @ desired[:3, :3]
    return se3.inverse(pose_c) @ out


def admissible_joints(model, theta: np.ndarray | None) -> np.ndarray | None:
    """``theta`` if it is finite and within the model's joint limits, else none (the caller holds).
    (On Python floats: for a handful of joints cheaper than NumPy's reductions.)"""
    if theta is None:
        return None
    theta = np.asarray(theta, dtype=np.float64)
    if theta.shape != model.lower.shape:
        return None
    for q, lo, hi in zip(theta.tolist(), model.lower_list, model.upper_list):
        # a NaN fails both comparisons' negations: not (q >= lo - 1e-9) holds for it
        if not (lo - 1e-9 <= q <= hi + 1e-9) or q - q != 0.0:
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
