"""The one home of SO(3)/SE(3) arithmetic in the runtime, built on Pinocchio.

Poses are float64 (4, 4) homogeneous arrays T[A <- B], rotations (3, 3) arrays, rotation vectors
(axis * angle) arrays of 3 — the conventions of :mod:`easpec.runtime.values`. Everything else in the
runtime (operations, the language's ``inverse`` primitive) calls these rather than writing its own.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

__all__ = [
    "align",
    "exp3",
    "exp3_floats",
    "inverse",
    "log3",
    "log3_floats",
    "pose",
    "project_rotation",
    "rotation_angle",
    "rpy",
]


def rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation from roll-pitch-yaw angles (rad), extrinsic x, y, z: Rz(yaw) Ry(pitch) Rx(roll)."""
    return pin.rpy.rpyToMatrix(float(roll), float(pitch), float(yaw))


def pose(rotation: np.ndarray, translation) -> np.ndarray:
    """Homogeneous transformation (4, 4) from a rotation (3, 3) and a translation (3,)."""
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = translation
    return t


def exp3(rotvec) -> np.ndarray:
    """Rotation matrix of the rotation vector ``rotvec`` (axis * angle)."""
    return pin.exp3(np.asarray(rotvec, dtype=np.float64))


def log3(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, angle in [0, pi]) of the rotation R (a rotation up to rounding,
    such as a product of poses; project anything further off with :func:`project_rotation`)."""
    return pin.log3(np.asarray(R, dtype=np.float64))


def log3_floats(r00: float, r01: float, r02: float, r10: float, r11: float, r12: float,
                r20: float, r21: float, r22: float) -> tuple[float, float, float]:
    """:func:`log3` of the rotation given by its entries, on Python floats (for one rotation cheaper
    than a call into NumPy or Pinocchio; the control step calls it at every period). Within about
    30 degrees of a half turn, where the skew part loses precision, it is Pinocchio's log3."""
    c = 0.5 * (r00 + r11 + r22 - 1.0)
    x, y, z = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)  # sin(angle) * axis
    if c < -0.85:
        return tuple(pin.log3(np.array([[r00, r01, r02], [r10, r11, r12], [r20, r21, r22]])).tolist())
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-5:  # angle / sin(angle) = 1 + s^2 / 6 + O(s^4)
        k = 1.0 + s * s / 6.0
    else:
        k = math.atan2(s, c) / s
    return (x * k, y * k, z * k)


def exp3_floats(x: float, y: float, z: float) -> tuple[tuple[float, float, float], ...]:
    """:func:`exp3` of the rotation vector (x, y, z) on Python floats, as rows (Rodrigues' formula;
    its coefficients by their series for small angles)."""
    t2 = x * x + y * y + z * z
    if t2 < 1e-8:  # sin(t)/t and (1 - cos(t))/t^2 to O(t^6)
        a = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0)
        b = 0.5 - t2 / 24.0 * (1.0 - t2 / 30.0)
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / t2
    xx, yy, zz, xy, xz, yz = b * x * x, b * y * y, b * z * z, b * x * y, b * x * z, b * y * z
    ax, ay, az = a * x, a * y, a * z
    return ((1.0 - yy - zz, xy - az, xz + ay),
            (xy + az, 1.0 - xx - zz, yz - ax),
            (xz - ay, yz + ax, 1.0 - xx - yy))


def rotation_angle(R: np.ndarray) -> float:
    """Angle in [0, pi] of the rotation R (3, 3): the norm of its logarithm."""
    return math.hypot(*log3(R).tolist())


def inverse(T: np.ndarray) -> np.ndarray:
    """T[B <- A] from T[A <- B] for a rigid transformation: (R^T, -R^T t). (On Python floats: for a
    4x4 cheaper than a NumPy or Pinocchio call.)"""
    (a, b, c, x), (d, e, f, y), (g, h, i, z) = np.asarray(T, dtype=np.float64)[:3].tolist()
    return np.array([[a, d, g, -(a * x + d * y + g * z)], [b, e, h, -(b * x + e * y + h * z)],
                     [c, f, i, -(c * x + f * y + i * z)], [0.0, 0.0, 0.0, 1.0]])


def align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation R with R a = b, for unit vectors a and b (about a x b; for opposite
    vectors a half turn about an axis perpendicular to a)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    axis = np.cross(a, b)
    s = math.sqrt(float(axis @ axis))
    c = float(a @ b)
    if s > 1e-12:
        return exp3(axis * (math.atan2(s, c) / s))
    if c > 0.0:
        return np.eye(3)
    perp = np.cross(a, np.eye(3)[int(np.argmin(np.abs(a)))])
    return exp3(perp * (math.pi / math.sqrt(float(perp @ perp))))


def project_rotation(R: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix to R (3, 3), which may carry rounding error from products of poses.

    A rotation up to rounding (the usual case) takes one Newton step of the polar decomposition,
    Q = R (3 I - R^T R) / 2, whose error is O(|R^T R - I|^2): the SVD's result to rounding at a
    fraction of its cost; anything else takes the SVD (a reflection comes out as a rotation)."""
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    e00, e11, e22 = a * a + d * d + g * g - 1.0, b * b + e * e + h * h - 1.0, c * c + f * f + i * i - 1.0
    e01, e02, e12 = a * b + d * e + g * h, a * c + d * f + g * i, b * c + e * f + h * i
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if det > 0.0 and all(abs(x) <= 1e-12 for x in (e00, e11, e22, e01, e02, e12)):
        return R - 0.5 * (R @ np.array([[e00, e01, e02], [e01, e11, e12], [e02, e12, e22]]))
    u, _, vt = np.linalg.svd(R)
    Q = u @ vt
    if np.linalg.det(Q) < 0.0:
        u[:, -1] = -u[:, -1]
        Q = u @ vt
    return Q
