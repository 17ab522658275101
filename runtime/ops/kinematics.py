"""Kinematic operations of the virtual effector e_{1,1} (paper, section 5.1): the arm's kinematic
model, motor <-> joint conversion, forward and inverse kinematics.

All functions are pure (they read only their arguments and never modify them); the
:class:`KinematicModel` carries Pinocchio's scratch data, so one model must not be used from
two threads at once.  Conventions follow :mod:`easpec.runtime.values`: a pose ``T[A <- B]``
is a float64 (4, 4) homogeneous array, joint and motor vectors are float64 (n,) for an arm of
n joints.  Frame 0 is the world frame of the MJCF, E the end-effector frame (an MJCF site).

Pinocchio never reads the MJCF: MuJoCo compiles it (includes, ``<attach>``, defaults, frames,
keyframes and all), and the Pinocchio model of the robot's own subtree is built from the compiled
poses, then checked against MuJoCo's forward kinematics (runtime/world/kinematic_check.py).
Pinocchio 4.1's own MJCF parser reads only the first body tree of ``<worldbody>``, ignores the pose
of a jointless root body, misplaces a site nested in two jointless bodies, rejects ``<key>`` and
reads an ``<attach>``-composed scene as an empty model.
"""
from __future__ import annotations

import math
import pathlib
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv as _dgesv

from .. import se3

if TYPE_CHECKING:
    import mujoco

__all__ = [
    "KinematicModel",
    "forward_kinematics",
    "inverse_kinematics",
    "joints_to_motors",
    "kinematic_model_names",
    "load_kinematic_model",
    "motors_to_joints",
    "register_kinematic_model",
]

# inverse-kinematics tuning
_IK_MAX_ITER = 40
_IK_STOP = 1e-8  # stop iterating when position (m) and angle (rad) errors are below this (100x inside
# the acceptance tolerance; one step from Θ_p gets there for the increments of a control period)
_IK_TOL_POS = 1e-6  # accept a solution within these tolerances
_IK_TOL_ROT = 1e-6
_IK_MAX_STEP = 0.3  # rad: largest joint change per iteration (keeps the solution on theta_p's branch)

_EYE6 = np.eye(6)
_EYE6.setflags(write=False)

#: MuJoCo's joint types (mjtJoint): hinge and slide, the joints an arm's chain may have. MuJoCo
#: itself is imported only where a model is built from an MJCF (register_kinematic_model): a
#: generated controller that only steps imports none of it.
_HINGE, _SLIDE = 3, 2


class KinematicModel:
    """Pinocchio model + data of one arm (its joints only, in the given order) and the id of its
    end-effector frame (an MJCF site of the robot's subtree)."""

    def __init__(self, name: str, path: pathlib.Path, root: str, joints: tuple[str, ...], frame: str,
                 model: pin.Model) -> None:
        self.name = name
        self.path = path
        self.root = root
        self.joint_names = tuple(joints)
        self.frame = frame
        self.model = model
        self.data = model.createData()
        self.frame_id = int(model.getFrameId(frame))
        self.lower: np.ndarray = np.array(model.lowerPositionLimit, dtype=np.float64)
        self.upper: np.ndarray = np.array(model.upperPositionLimit, dtype=np.float64)
        self.lower.setflags(write=False)
        self.upper.setflags(write=False)
        self.lower_list: tuple[float, ...] = tuple(self.lower.tolist())  # for checks on Python floats
        self.upper_list: tuple[float, ...] = tuple(self.upper.tolist())
        # the poses of the last two read-only joint vectors (q0, pose0, q1, pose1): inverse kinematics
        # leaves its solution's pose here, so forward kinematics of the solution (the pose commanded)
        # and, one step later, of the same vector remembered as Θ_p costs nothing
        self.kept: list = [None, None, None, None]
        self.nq = int(model.nq)

    def __repr__(self) -> str:
        return f"KinematicModel({self.name!r}, joints={self.joint_names}, frame={self.frame!r})"


#: name -> model, filled by register_kinematic_model (the world loader registers the models of its
#: world file's [kinematics] entries; a program embedding a generated agent registers its own)
_REGISTERED: dict[str, KinematicModel] = {}


def register_kinematic_model(name: str, mjcf_path, root: str, joints: Sequence[str],
                             frame: str) -> KinematicModel:
    """Build the kinematic model ``name`` of the robot whose own subtree is body ``root`` of the MJCF
    at ``mjcf_path`` (its world pose applied), moved by ``joints`` (hinge or slide, listed from the
    root outwards; any other joint is held at its reference position), with end-effector frame the
    site ``frame``; check it against MuJoCo and make it what ``load_kinematic_model(name)`` returns.
    Raises ValueError naming the file and what is wrong."""
    path = pathlib.Path(mjcf_path)
    known = _REGISTERED.get(name)
    if known is not None and (known.path, known.root, known.joint_names, known.frame) == \
            (path, root, tuple(joints), frame):
        return known  # the same model again (each World of a world file registers its models)
    import mujoco

    try:
        mj_model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ValueError(f"{path}: MuJoCo cannot load it: {exc}") from None
    model = KinematicModel(name, path, root, tuple(joints), frame,
                           _pinocchio_model(mj_model, path, root, tuple(joints), frame))
    from ..world.kinematic_check import check_forward_kinematics  # world/ imports this module

    try:
        check_forward_kinematics(model, mj_model, frame, model.joint_names)
    except ValueError as exc:
        raise ValueError(f"{path}: kinematic model {name!r}: {exc}") from None
    _REGISTERED[name] = model
    return model


def load_kinematic_model(name: str) -> KinematicModel:
    """The kinematic model registered as ``name`` (the spec's load_kinematic_model operation)."""
    model = _REGISTERED.get(name)
    if model is None:
        known = kinematic_model_names()
        raise ValueError(f"no kinematic model {name!r}; the world's [kinematics] entries register "
                         f"them (registered: {', '.join(map(repr, known)) or 'none'})")
    return model


def kinematic_model_names() -> list[str]:
    """The names load_kinematic_model knows."""
    return sorted(_REGISTERED)


def _pinocchio_model(m: "mujoco.MjModel", path: pathlib.Path, root: str, joints: tuple[str, ...],
                     frame: str) -> pin.Model:
    """Pinocchio model of the subtree ``root`` of the compiled MuJoCo model ``m``, from the world
    poses MuJoCo computes at the reference configuration qpos0 (so every way MJCF has of writing a
    pose, and every fixed body between two joints, is MuJoCo's own)."""
    import mujoco

    assert (_HINGE, _SLIDE) == (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))

    def name_of(kind, i):
        return mujoco.mj_id2name(m, kind, i)

    root_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, root)
    if root_id <= 0:
        bodies = [name_of(mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, m.nbody)]
        raise ValueError(f"{path}: no body {root!r} to root the kinematic model at (bodies: {bodies})")
    in_subtree = np.zeros(m.nbody, dtype=bool)
    for b in range(root_id, m.nbody):  # MuJoCo numbers bodies depth first: parents come first
        in_subtree[b] = b == root_id or in_subtree[m.body_parentid[b]]
    a = int(m.body_parentid[root_id])
    while a > 0:
        if m.body_jntnum[a]:
            raise ValueError(f"{path}: body {root!r} hangs below the joints of body "
                             f"{name_of(mujoco.mjtObj.mjOBJ_BODY, a)!r}: its world pose is not fixed")
        a = int(m.body_parentid[a])
    wanted = set(joints)
    if len(wanted) != len(joints):
        raise ValueError(f"{path}: a joint is listed twice in {list(joints)}")
    for j in joints:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        if jid < 0:
            raise ValueError(f"{path}: no joint {j!r}")
        if not in_subtree[m.jnt_bodyid[jid]]:
            raise ValueError(f"{path}: joint {j!r} is not in the subtree of body {root!r}")
        if m.jnt_type[jid] not in (_HINGE, _SLIDE):
            raise ValueError(f"{path}: joint {j!r} is neither a hinge nor a slide")
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, frame)
    if sid < 0 or not in_subtree[m.site_bodyid[sid]]:
        raise ValueError(f"{path}: no site {frame!r} in the subtree of body {root!r}")

    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)  # at qpos0

    def world(pos, mat) -> pin.SE3:
        return pin.SE3(np.asarray(mat, dtype=np.float64).reshape(3, 3).copy(), np.asarray(pos, dtype=np.float64).copy())

    model = pin.Model()
    model.name = root
    # per body: (Pinocchio joint that moves it, that joint's frame in the world at qpos0)
    carrier: dict[int, tuple[int, pin.SE3]] = {}
    order = []
    for b in range(root_id, m.nbody):
        if not in_subtree[b]:
            continue
        parent_joint, parent_frame = carrier.get(int(m.body_parentid[b]), (0, pin.SE3.Identity()))
        body_world = world(d.xpos[b], d.xmat[b])
        for jid in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            jname = name_of(mujoco.mjtObj.mjOBJ_JOINT, jid)
            if jname not in wanted:
                continue  # held at qpos0, where the poses were taken
            axis = np.asarray(m.jnt_axis[jid], dtype=np.float64)
            q0 = float(m.qpos0[m.jnt_qposadr[jid]])
            if m.jnt_type[jid] == _HINGE:
                # the joint frame: the body's axes at the anchor point; q counts from 0 as in MuJoCo
                jframe = body_world * pin.SE3(np.eye(3), np.asarray(m.jnt_pos[jid], dtype=np.float64).copy())
                joint_model = pin.JointModelRevoluteUnaligned(*axis)
                at_zero = pin.SE3(pin.exp3(-q0 * axis), np.zeros(3))
            else:
                jframe = body_world
                joint_model = pin.JointModelPrismaticUnaligned(*axis)
                at_zero = pin.SE3(np.eye(3), -q0 * axis)
            if m.jnt_limited[jid]:
                low, high = (np.array([x], dtype=np.float64) for x in m.jnt_range[jid])
            else:
                low, high = np.array([-np.inf]), np.array([np.inf])
            big = np.array([np.inf])
            parent_joint = model.addJoint(parent_joint, joint_model, parent_frame.inverse() * jframe * at_zero,
                                          jname, big, big, low, high)
            parent_frame = jframe
            order.append(jname)
        carrier[b] = (parent_joint, parent_frame)
        if parent_joint > 0 and m.body_mass[b] > 0.0:
            inertia = pin.Inertia(float(m.body_mass[b]), np.zeros(3), np.diag(m.body_inertia[b]))
            model.appendBodyToJoint(parent_joint, inertia, parent_frame.inverse() * world(d.xipos[b], d.ximat[b]))
    if order != list(joints):
        raise ValueError(f"{path}: list the joints from the root outwards, in the MJCF's order: {order}")
    for s in range(m.nsite):
        if in_subtree[m.site_bodyid[s]]:
            joint, jframe = carrier[int(m.site_bodyid[s])]
            placement = jframe.inverse() * world(d.site_xpos[s], d.site_xmat[s])
            model.addFrame(pin.Frame(name_of(mujoco.mjtObj.mjOBJ_SITE, s), joint, placement, pin.FrameType.OP_FRAME))
    return model


# ---------------------------------------------------------------------- motors <-> joints
def _f64(*arrays) -> bool:
    """Whether every argument is already a float64 array (then np.asarray would change nothing)."""
    for a in arrays:
        if type(a) is not np.ndarray or a.dtype != np.float64:
            return False
    return True


def motors_to_joints(m, gear, offset) -> np.ndarray:
    """Joint positions Θ = (m - offset) / gear from motor shaft positions m."""
    if _f64(m, gear, offset):
        return (m - offset) / gear
    return (np.asarray(m, dtype=np.float64) - np.asarray(offset, dtype=np.float64)) / np.asarray(gear, dtype=np.float64)


def joints_to_motors(theta, gear, offset) -> np.ndarray:
    """Motor shaft positions m = gear * Θ + offset from joint positions Θ."""
    if _f64(theta, gear, offset):
        return gear * theta + offset
    return np.asarray(gear, dtype=np.float64) * np.asarray(theta, dtype=np.float64) + np.asarray(offset, dtype=np.float64)


# ---------------------------------------------------------------------- kinematics
def _as_joints(model: KinematicModel, theta) -> np.ndarray:
    if type(theta) is np.ndarray and theta.dtype == np.float64 and theta.shape == (model.nq,):
        return theta
    q = np.asarray(theta, dtype=np.float64).reshape(-1)
    if q.shape != (model.nq,):
        raise ValueError(f"expected {model.nq} joint positions, got shape {np.shape(theta)}")
    return q


def _frame_pose(model: KinematicModel, q: np.ndarray) -> pin.SE3:
    pin.forwardKinematics(model.model, model.data, q)
    return pin.updateFramePlacement(model.model, model.data, model.frame_id)


def forward_kinematics(model: KinematicModel, theta) -> np.ndarray:
    """Pose of E in frame 0, T[0 <- E] (4, 4), for joint positions Θ (n,). For a read-only Θ (a
    frozen value: the same object, the same value) the pose is read-only and kept with it."""
    kept = model.kept
    if theta is kept[0]:
        return kept[1]
    if theta is kept[2]:
        return kept[3]
    q = _as_joints(model, theta)
    pose = _frame_pose(model, q).homogeneous.copy()
    if q is theta and not q.flags.writeable:
        pose.setflags(write=False)
        _keep(model, q, pose)
    return pose


def _keep(model: KinematicModel, q: np.ndarray, pose: np.ndarray) -> None:
    kept = model.kept
    kept[2], kept[3], kept[0], kept[1] = kept[0], kept[1], q, pose


def _rigid(T: np.ndarray) -> tuple[list, list] | None:
    """The rotation (rows, re-orthonormalised so that log6 is well defined) and translation of a
    rigid transformation T (4, 4) given within 1e-6 (R^T R == I, det R > 0, last row 0 0 0 1
    within 1e-9), or None for anything else (a non-finite entry included). On Python floats: for
    a 4x4 cheaper than NumPy, and one pass serves the check and the projection."""
    rows = T.tolist()
    (a, b, c, x), (d, e, f, y), (g, h, i, z), (p0, p1, p2, p3) = rows
    if not math.isfinite(a + b + c + x + d + e + f + y + g + h + i + z + p0 + p1 + p2 + p3):
        return None
    if max(abs(p0), abs(p1), abs(p2), abs(p3 - 1.0)) > 1e-9:
        return None
    # E = R^T R - I (symmetric)
    e00, e11, e22 = a * a + d * d + g * g - 1.0, b * b + e * e + h * h - 1.0, c * c + f * f + i * i - 1.0
    e01, e02, e12 = a * b + d * e + g * h, a * c + d * f + g * i, b * c + e * f + h * i
    worst = max(abs(e00), abs(e11), abs(e22), abs(e01), abs(e02), abs(e12))
    if worst >= 1e-6:
        return None
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if det <= 0.0:
        return None
    if worst > 1e-12:  # further off than rounding: the nearest rotation by SVD
        return se3.project_rotation(np.array([[a, b, c], [d, e, f], [g, h, i]])).tolist(), [x, y, z]
    # one Newton step of the polar decomposition, Q = R - R E / 2 (se3.project_rotation's fast path)
    return [[a - 0.5 * (a * e00 + b * e01 + c * e02), b - 0.5 * (a * e01 + b * e11 + c * e12),
             c - 0.5 * (a * e02 + b * e12 + c * e22)],
            [d - 0.5 * (d * e00 + e * e01 + f * e02), e - 0.5 * (d * e01 + e * e11 + f * e12),
             f - 0.5 * (d * e02 + e * e12 + f * e22)],
            [g - 0.5 * (g * e00 + h * e01 + i * e02), h - 0.5 * (g * e01 + h * e11 + i * e12),
             i - 0.5 * (g * e02 + h * e12 + i * e22)]], [x, y, z]


def _solve(H: np.ndarray, b: np.ndarray) -> np.ndarray:
    """H x = b for the 6x6 damped normal matrix: LAPACK gesv (what numpy.linalg.solve calls),
    without numpy.linalg's per-call overhead."""
    _, _, x, info = _dgesv(H, b)
    if info != 0:
        return np.linalg.solve(H, b)
    return x


def inverse_kinematics(model: KinematicModel, target, theta_p) -> np.ndarray | None:
    """Joint positions Θ (n,) with forward_kinematics(Θ) == target (T[0 <- E], 4x4), found by
    damped Newton iterations on the SE(3) log error starting from the remembered Θ_p (so the
    solution on Θ_p's branch, nearest to it, is returned).  Joint limits are respected.
    Returns None if the pose is not reached within 1e-6 m / 1e-6 rad (unreachable, outside the
    limits, or a non-finite / non-rigid input)."""
    T = np.asarray(target, dtype=np.float64)
    q = np.asarray(theta_p, dtype=np.float64).reshape(-1)
    if q.shape != (model.nq,):
        raise ValueError(f"expected {model.nq} joint positions, got shape {np.shape(theta_p)}")
    if T.shape != (4, 4):
        raise ValueError(f"expected a (4, 4) pose, got shape {T.shape}")
    return _inverse_kinematics(model, T, q)


def _inverse_kinematics(model: KinematicModel, T: np.ndarray, q: np.ndarray) -> np.ndarray | None:
    """Damped least squares (Levenberg-Marquardt) on the SE(3) log error, warm-started at Θ_p:
    for the increments of one control period the first step already lands within _IK_STOP (its
    residual is quadratic in the increment), so a call usually costs two evaluations of the error
    and one solve. The loop continues (up to _IK_MAX_ITER) for larger moves."""
    rigid = _rigid(T)
    if rigid is None or not math.isfinite(sum(q.tolist())):
        return None
    pm, pd, fid = model.model, model.data, model.frame_id
    lower, upper = model.lower, model.upper
    oMdes = pin.SE3(np.array(rigid[0]), np.array(rigid[1]))
    q = np.minimum(np.maximum(q, lower), upper)  # == np.clip(q, lower, upper), cheaper; a new array
    stop2 = _IK_STOP * _IK_STOP
    for _ in range(_IK_MAX_ITER):
        pin.computeJointJacobians(pm, pd, q)  # forward kinematics + joint Jacobians
        oMf = pin.updateFramePlacement(pm, pd, fid)
        iMd = oMf.actInv(oMdes)
        err = pin.log6(iMd).vector  # (v, w) in the local frame
        t0, t1, t2 = iMd.translation.tolist()
        v0, v1, v2, w0, w1, w2 = err.tolist()
        # |R^T dt| = |dt|, and the angular part of log6 is log3 of the rotation error: these are
        # the acceptance test's own errors
        if t0 * t0 + t1 * t1 + t2 * t2 < stop2 and w0 * w0 + w1 * w1 + w2 * w2 < stop2:
            return _solution(model, q, oMf)
        # err(q + dq) ~ err - Jlog6(iMd^-1) J dq  ->  Newton step solves Je dq = err. Near the goal
        # Jlog6 = I + O(|err|), which changes the step by O(|err|^2), the order of the Newton
        # step's own residual: the plain Jacobian is used there
        e2 = v0 * v0 + v1 * v1 + v2 * v2 + w0 * w0 + w1 * w1 + w2 * w2
        Je = pin.getFrameJacobian(pm, pd, fid, pin.LOCAL)
        if e2 > 1e-6:
            Je = pin.Jlog6(iMd.inverse()) @ Je
        JeT = Je.T
        H = np.dot(Je, JeT)  # (np.dot: for 6x6 cheaper than @)
        H += (1e-10 + 1e-3 * e2) * _EYE6  # Levenberg-Marquardt damping, vanishes near the goal
        dq = np.dot(JeT, _solve(H, err))
        n = max(map(abs, dq.tolist()))
        if n > _IK_MAX_STEP:
            dq *= _IK_MAX_STEP / n
        q_new = np.minimum(np.maximum(q + dq, lower), upper)
        if q_new.tolist() == q.tolist():
            break  # stuck (at a limit or singular)
        q = q_new
    oMf = _frame_pose(model, q)
    d = oMf.translation - oMdes.translation
    dp = math.sqrt(float(d @ d))
    r = pin.log3(oMf.rotation.T @ oMdes.rotation)
    dr = math.sqrt(float(r @ r))
    if dp <= _IK_TOL_POS and dr <= _IK_TOL_ROT:
        return _solution(model, q, oMf)
    return None


def _solution(model: KinematicModel, q: np.ndarray, oMf: pin.SE3) -> np.ndarray:
    """The solution q, read-only, its pose oMf (Pinocchio's forward kinematics at q, as
    forward_kinematics computes it) kept for forward_kinematics."""
    pose = oMf.homogeneous.copy()
    pose.setflags(write=False)
    q.setflags(write=False)
    _keep(model, q, pose)
    return q
