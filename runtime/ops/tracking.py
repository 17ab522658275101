"""A servo law with a feed-forward velocity, for predictive visual servos: the proportional law of
:mod:`easpec.runtime.ops.motion` leaves a moving target behind by its speed over the gain; adding
the target's estimated velocity to the law's own removes that lag. The result is bounded as the
proportional law's is: speeds by ``v_max`` / ``w_max``, their change per period against the
measured velocity by ``a_max dt`` / ``eps_max dt``; with no target it brakes to rest."""
from __future__ import annotations

import math

import numpy as np

from .. import se3

__all__ = ["tracking_increment"]


def tracking_increment(delta: np.ndarray | None, velocity: np.ndarray | None, gain: float, pose_c: np.ndarray,
                       pose_p: np.ndarray | None, dt: float, v_max: float, w_max: float, a_max: float,
                       eps_max: float) -> np.ndarray:
    """The desired increment ``delta`` = T[E_c <- E_d] toward a target moving at ``velocity`` (a
    free vector in E_c; none: at rest), reduced to T[E_c <- E_d'], realisable in one period ``dt``.

    The commanded linear velocity is ``velocity + gain * t`` (t: delta's translation) — the
    proportional part approaching the moving target no faster than braking at ``a_max`` allows,
    so it does not overshoot it — then cut to ``v_max`` and to a change of at most ``a_max dt``
    from the measured velocity (``pose_c``, ``pose_p`` one period apart; ``pose_p`` none: at
    rest). The rotation is the proportional law's, bounded alike by ``w_max``, ``eps_max``.

    ``delta`` none or non-finite: no target, brake to rest within ``a_max`` (``eps_max``) and hold.
    A non-finite measured pose, a non-finite or non-positive bound or period: hold (identity)."""
    hold = np.eye(4)
    try:
        Tc = np.asarray(pose_c, dtype=np.float64)
        Tp = Tc if pose_p is None else np.asarray(pose_p, dtype=np.float64)
        D = None if delta is None else np.asarray(delta, dtype=np.float64)
        vff = np.zeros(3) if velocity is None else np.asarray(velocity, dtype=np.float64).reshape(-1)
        params = [float(x) for x in (gain, dt, v_max, w_max, a_max, eps_max)]
    except (TypeError, ValueError):
        return hold
    if Tc.shape != (4, 4) or Tp.shape != (4, 4) or (D is not None and D.shape != (4, 4)) or vff.shape != (3,):
        return hold
    if not (np.isfinite(Tc).all() and np.isfinite(Tp).all()):
        return hold
    gain, dt, v_max, w_max, a_max, eps_max = params
    if not all(math.isfinite(x) for x in params) or gain < 0.0:
        return hold
    if dt <= 0.0 or v_max < 0.0 or w_max < 0.0 or a_max <= 0.0 or eps_max <= 0.0:
        return hold
    Rc = Tc[:3, :3]
    v_meas = Rc.T @ (Tc[:3, 3] - Tp[:3, 3]) / dt
    w_meas = se3.log3(Tp[:3, :3].T @ Rc) / dt
    if D is None or not np.isfinite(D).all():  # no target: the target is where braking stops, at rest
        D = np.eye(4)
        D[:3, 3] = v_meas * (math.sqrt(float(v_meas @ v_meas)) / (2.0 * a_max))
        speed = math.sqrt(float(w_meas @ w_meas))
        if speed > 0.0:
            D[:3, :3] = se3.exp3(w_meas * (speed / (2.0 * eps_max)))
        vff = np.zeros(3)
    if not np.isfinite(vff).all():
        vff = np.zeros(3)

    out = np.eye(4)
    t = D[:3, 3]
    dist = math.sqrt(float(t @ t))
    v_cmd = vff.copy()
    if dist > 0.0:  # the proportional part, relative to the target, within its braking distance
        s_rel = min(gain * dist, _braking_speed(dist, dt, a_max))
        v_cmd += t * (s_rel / dist)
    speed = math.sqrt(float(v_cmd @ v_cmd))
    if speed > v_max:
        v_cmd *= v_max / speed
    change = v_cmd - v_meas
    c = math.sqrt(float(change @ change))
    if c > a_max * dt:
        v_cmd = v_meas + change * (a_max * dt / c)
    out[:3, 3] = v_cmd * dt

    rv = se3.log3(D[:3, :3])
    angle = math.sqrt(float(rv @ rv))
    if angle > 0.0:
        axis = rv / angle
        w_lim = min(w_max, max(gain * angle, math.sqrt(float(w_meas @ w_meas)) - eps_max * dt))
        s_meas = float(w_meas @ axis)
        s = max(0.0, min(w_lim, s_meas + eps_max * dt, _braking_speed(angle, dt, eps_max), angle / dt))
        out[:3, :3] = se3.exp3(axis * min(s * dt, angle))
    return out


def _braking_speed(dist: float, dt: float, acc: float) -> float:
    """The largest speed s with s^2 <= 2 acc (dist - s dt): moving s dt now, the rest of ``dist``
    can still be braked within ``acc``."""
    return -acc * dt + math.sqrt((acc * dt) ** 2 + 2.0 * acc * dist)
