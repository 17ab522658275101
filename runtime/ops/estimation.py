"""Estimation operations: an alpha-beta-gamma estimate of a point (gamma = 0: the constant-velocity
alpha-beta filter) whose state lives in the control subsystem's memory, as the paper wants
experience kept: the estimated position now, its velocity and acceleration are memory fields, and
each step of ${}^{c,c}f$ writes the next ones; and the scale of depth from apparent size (the
ball's radius) estimated from a plane the point is known to lie on.

The filter runs at the control subsystem's period ``dt`` and keeps the estimate of the point *now*:
between measurements it moves the point at the estimated velocity and acceleration; a new
measurement ``z``, taken ``latency`` seconds before the step that reads it (the spec computes it
as ``now - origin(x)``), is compared with where the estimate put the point then, and the residual
corrects position (``alpha``), velocity (``beta`` per measurement interval) and acceleration
(``gamma``). All functions are pure: the spec passes the state in and stores what they return.
"""
from __future__ import annotations

import math

import numpy as np

from ..values import Record

__all__ = ["tracked", "tracked_position", "tracked_velocity", "tracked_acceleration", "plane_scale", "averaged",
           "rescaled"]


def _finite_point(z) -> np.ndarray | None:
    if z is None:
        return None
    a = np.asarray(z, dtype=np.float64)
    return a if a.shape == (3,) and np.isfinite(a).all() else None


def _vector(v) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    return a if a.shape == (3,) and np.isfinite(a).all() else np.zeros(3)


def _step(p, v, a, z, new: bool, since: float, dt: float, latency: float, alpha: float, beta: float,
          gamma: float, coast: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """One step of the filter: the estimate (p, v, a) for the next step, or None (no estimate).

    Between measurements the point moves at (v, a). A new measurement ``z`` was taken ``latency``
    seconds ago; the residual against where the estimate put the point then corrects position by
    ``alpha``, velocity by ``beta`` and acceleration by ``gamma`` (per interval T and 2 / T^2, the
    alpha-beta-gamma filter's scaling; gamma = 0 keeps the acceleration zero: constant velocity)."""
    zz = _finite_point(z) if new else None
    pp = _finite_point(p)
    vv, aa = _vector(v), _vector(a)
    if zz is None and (pp is None or not (math.isfinite(since) and since <= coast)):
        return None  # no estimate yet, or the target lost for longer than coast: forget it
    if pp is None:  # the first measurement: where the point is, at rest as far as we know
        return (None if zz is None else (zz, np.zeros(3), np.zeros(3)))
    if zz is not None:
        interval = since + dt  # since the previous measurement (longer when frames were dropped)
        if math.isfinite(interval) and interval > 0.0:
            r = zz - (pp - vv * latency + aa * (0.5 * latency * latency))
            pp = pp + alpha * r
            vv = vv + (beta / interval) * r
            aa = aa + (2.0 * gamma / (interval * interval)) * r
    return pp + vv * dt + aa * (0.5 * dt * dt), vv + aa * dt, aa


def _args(*xs) -> list[float]:
    return [float(x) for x in xs]


def tracked(p: np.ndarray | None, v: np.ndarray, a: np.ndarray, z: np.ndarray | None, new: bool, since: float,
            dt: float, latency: float, alpha: float, beta: float, gamma: float, coast: float) -> Record:
    """One step of the filter as one value, the record ``{position, velocity, acceleration}``:
    what :func:`tracked_position`, :func:`tracked_velocity` and :func:`tracked_acceleration` give,
    the step computed once (the position none, the others zero, with no estimate)."""
    s = _step(p, v, a, z, bool(new), *_args(since, dt, latency, alpha, beta, gamma, coast))
    if s is None:
        return Record(position=None, velocity=np.zeros(3), acceleration=np.zeros(3))
    return Record(position=s[0], velocity=s[1], acceleration=s[2])


def tracked_position(p: np.ndarray | None, v: np.ndarray, a: np.ndarray, z: np.ndarray | None, new: bool,
                     since: float, dt: float, latency: float, alpha: float, beta: float, gamma: float,
                     coast: float) -> np.ndarray | None:
    """The estimated position of the point at the next step (``dt`` later).

    ``p``, ``v``, ``a``: the estimate now (position, none before the first measurement; velocity;
    acceleration). ``z``: the measurement, used only when ``new``; ``since``: seconds since the
    previous new one; ``latency``: its age when first read. The first measurement starts the
    estimate (at rest); without one for longer than ``coast`` seconds the estimate is dropped
    (none), so a lost target is not extrapolated for ever."""
    s = _step(p, v, a, z, bool(new), *_args(since, dt, latency, alpha, beta, gamma, coast))
    return None if s is None else s[0]


def tracked_velocity(p: np.ndarray | None, v: np.ndarray, a: np.ndarray, z: np.ndarray | None, new: bool,
                     since: float, dt: float, latency: float, alpha: float, beta: float, gamma: float,
                     coast: float) -> np.ndarray:
    """The estimated velocity at the next step (zero with no estimate); see :func:`tracked_position`."""
    s = _step(p, v, a, z, bool(new), *_args(since, dt, latency, alpha, beta, gamma, coast))
    return np.zeros(3) if s is None else s[1]


def tracked_acceleration(p: np.ndarray | None, v: np.ndarray, a: np.ndarray, z: np.ndarray | None, new: bool,
                         since: float, dt: float, latency: float, alpha: float, beta: float, gamma: float,
                         coast: float) -> np.ndarray:
    """The estimated acceleration at the next step (zero with no estimate, and always with
    gamma = 0); see :func:`tracked_position`."""
    s = _step(p, v, a, z, bool(new), *_args(since, dt, latency, alpha, beta, gamma, coast))
    return np.zeros(3) if s is None else s[2]


# ---- the scale of depth from apparent size, estimated from a plane the point is known to lie on ----
def plane_scale(p: np.ndarray | None, camera: np.ndarray | None, height: float) -> float | None:
    """The factor s that puts ``p`` (a point in camera frame C, e.g. a ball located by its apparent
    size with an assumed radius) on the plane z_0 = ``height`` of frame 0 along its viewing ray:
    ``camera`` is T[0 <- C]. Depth from size is proportional to the radius assumed, so s is also
    the ratio of the true radius to the assumed one. None if the ray does not meet the plane in
    front of the camera, or on bad values."""
    pp = _finite_point(p)
    if pp is None or camera is None:
        return None
    T = np.asarray(camera, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        return None
    dz = float(T[2, :3] @ pp)  # the ray's z component in frame 0, per unit of s
    if abs(dz) <= 1e-12:
        return None
    s = (float(height) - float(T[2, 3])) / dz
    return s if math.isfinite(s) and s > 0.0 else None


def averaged(mean: float, sample: float | None, new: bool, weight: float) -> float:
    """A running mean kept in memory: moved by ``weight`` toward each new sample (an exponential
    average over about 1 / weight samples); unchanged without one. A mean <= 0 means none yet:
    the first sample is taken as it is."""
    if not new or sample is None or not math.isfinite(float(sample)):
        return float(mean)
    if not float(mean) > 0.0:
        return float(sample)
    return float(mean) + float(weight) * (float(sample) - float(mean))


def rescaled(p: np.ndarray, s: float) -> np.ndarray | None:
    """The point s times as far along the same ray from the origin of its frame (depth from size
    with the radius scaled by s); none for s <= 0 (no radius estimated yet) or a non-finite s."""
    s = float(s)
    if not (math.isfinite(s) and s > 0.0):
        return None
    return np.asarray(p, dtype=np.float64) * s
