"""The control step of agent a_1 (behaviour pb_eol_eih) written by hand, as one would without the
specification language: plain NumPy / Pinocchio / OpenCV, no generated code, no scheduler, no
Records, no freezing. It calls the same easpec.runtime.ops functions for the heavy mathematics
(inverse kinematics, the realisable increment, the vision chain), so that comparing it with the
generated module run by the Scheduler measures the overhead of generated code + runtime.

Its arguments and results are named for what they are; bench/paper.toml says which spec field
each is. Also here: the receptor aggregation ^{r,c}f_{1,2} as the bare OpenCV calls it consists of.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from easpec.runtime.ops import kinematics, motion, vision


@dataclass
class Params:
    """Constants of the step: memory fields that the step never writes (which field each is:
    bench/paper.toml, ``[handwritten.params]``)."""

    model: Any
    gear: np.ndarray
    offset: np.ndarray
    camera_in_gripper: np.ndarray  # pose of the eye-in-hand camera in the gripper's frame
    desired_offset: np.ndarray  # pose of the ball in the desired gripper frame
    gain: float
    max_speed: float
    max_rate: float
    max_acceleration: float
    max_angular_acceleration: float
    period: float  # of the control subsystem, s
    colour_low: np.ndarray
    colour_high: np.ndarray
    smallest_area: float
    aspect: float
    hu_tolerance: float
    radius: float
    plane: np.ndarray
    workspace_low: np.ndarray | None = None
    workspace_high: np.ndarray | None = None
    approach: np.ndarray | None = None
    cone: float | None = None

    _REALS = ("gain", "max_speed", "max_rate", "max_acceleration", "max_angular_acceleration",
              "smallest_area", "aspect", "hu_tolerance", "radius", "cone")

    @classmethod
    def from_fields(cls, values: dict[str, Any], period: float) -> Params:
        """From the memory fields named in paper.toml (reals as floats)."""
        return cls(period=period, **{k: (float(v) if k in cls._REALS and v is not None else v)
                                     for k, v in values.items()})


def control_step(p: Params, encoders: np.ndarray | None, increment: np.ndarray | None, joints: np.ndarray,
                 pose: np.ndarray | None, commanded: np.ndarray | None, target: np.ndarray | None,
                 previous_increment: np.ndarray) -> dict:
    """One tick of the virtual effector e_{1,1} and the control subsystem c_1 (pb_eol_eih) from
    the same inputs and memory as the generated functions (spec/a1.spec, faults included: a
    missing encoder reading, pose or target gives none, an inadmissible joint solution holds);
    returns what they write: the effector's motor command, current pose and the pose it
    commanded, the joints it remembers, the subsystem's realisable increment (relative to the
    pose last commanded) and the increment it remembers."""
    model = p.model
    # e_{1,1}, Fig. 5: proprioception
    pose_now = None if encoders is None else kinematics.forward_kinematics(model, (encoders - p.offset) / p.gear)
    # Figs. 6 and 7: one inverse kinematics serves the motor command, the memory and the pose reported
    theta_d = None
    if increment is not None:
        desired = kinematics.forward_kinematics(model, joints) @ increment
        theta_d = kinematics.inverse_kinematics(model, desired, joints)
        if theta_d is not None and hasattr(motion, "admissible_joints"):
            theta_d = motion.admissible_joints(model, theta_d)
    if theta_d is None:
        theta_d = joints
    command = p.gear * theta_d + p.offset
    commanded_now = kinematics.forward_kinematics(model, theta_d)
    # c_1, Fig. 11: PB-EOL-EIH, from the pose last commanded
    delta = None
    if target is not None and pose is not None and commanded is not None:
        in_gripper = p.camera_in_gripper[:3, :3] @ target + p.camera_in_gripper[:3, 3]  # ball in E_c
        rc = commanded[:3, :3].T
        commanded_inv = np.eye(4)
        commanded_inv[:3, :3] = rc
        commanded_inv[:3, 3] = -rc @ commanded[:3, 3]
        relative = commanded_inv @ pose  # E_c in E_p
        obj = np.eye(4)
        obj[:3, 3] = relative[:3, :3] @ in_gripper + relative[:3, 3]  # ball in E_p, E_p's orientation
        rt = p.desired_offset[:3, :3].T
        inv = np.eye(4)
        inv[:3, :3] = rt
        inv[:3, 3] = -rt @ p.desired_offset[:3, 3]
        delta = obj @ inv
        if p.workspace_low is not None:
            delta = motion.limit_to_workspace(delta, commanded, p.workspace_low, p.workspace_high, p.approach, p.cone)
    inc = motion.realisable_increment(delta, p.gain, previous_increment, p.period, p.max_speed, p.max_rate,
                                      p.max_acceleration, p.max_angular_acceleration)
    return {"command": command, "pose": pose_now, "commanded": commanded_now, "joints": theta_d,
            "increment": inc, "previous_increment": inc}


def aggregate(p: Params, frame: dict) -> np.ndarray | None:
    """^{r,c}f_{1,2} by hand: the ops chain without generated code."""
    if frame is None:
        return None
    binary = vision.classify_colour(frame["image"], p.colour_low, p.colour_high)
    features = vision.describe_segments(vision.segment(binary))
    best = vision.select_ball(features, p.smallest_area, p.aspect, p.hu_tolerance)
    if best is None:
        return None
    return vision.ball_position(best, frame["K"], p.radius, p.plane)


# ---- the aggregation as bare OpenCV calls -------------------------------------------------------
_KERNEL = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


def _lohi(p: Params) -> tuple[tuple, tuple]:
    lo = tuple(int(np.ceil(v)) for v in p.colour_low)
    hi = tuple(int(np.floor(v)) for v in p.colour_high)
    return lo, hi


def bare_opencv(p: Params, frame: dict, crop: bool = False) -> np.ndarray | None:
    """cvtColor -> inRange -> 3x3-cross opening -> connected components with stats (BBDT) ->
    moments + Hu moments of each candidate -> the largest disc-like one -> its position (the
    sphere geometry of vision.ball_position, which is no OpenCV call).  ``crop``: label only the
    bounding box of the foreground, as vision.segment does."""
    lo, hi = _lohi(p)
    hsv = cv2.cvtColor(frame["image"], cv2.COLOR_RGB2HSV)
    mask = cv2.morphologyEx(cv2.inRange(hsv, lo, hi), cv2.MORPH_OPEN, _KERNEL)
    x0 = y0 = 0
    if crop:
        x, y, w, h = cv2.boundingRect(mask)
        if w == 0:
            return None
        x0, y0 = x & ~1, y & ~1
        mask = mask[y0:y + h, x0:x + w]
    n, labels, stats, centroids = cv2.connectedComponentsWithStatsWithAlgorithm(mask, 8, cv2.CV_32S, cv2.CCL_BBDT)
    best, best_area = None, -1
    for s in range(1, n):
        x, y, w, h, area = (int(v) for v in stats[s])
        if area < p.smallest_area or h == 0 or abs(w / h - 1.0) > p.aspect or area <= best_area:
            continue
        hu1 = cv2.HuMoments(cv2.moments((labels[y:y + h, x:x + w] == s).view(np.uint8), binaryImage=True))[0, 0]
        if abs(hu1 - vision.DISC_HU1) <= p.hu_tolerance:
            best, best_area = (centroids[s, 0] + x0, centroids[s, 1] + y0, w, h, area), area
    if best is None:
        return None
    feature = np.zeros(12)
    feature[:5] = best
    return vision.ball_position(feature, frame["K"], p.radius, p.plane)
