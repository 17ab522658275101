"""MuJoCo simulation of the experiment's world: the arm E_1 (device "irp6"), the conveyor and
the two cameras R_1_1 (SAC) and R_1_2 (EIH).

Conventions (see :mod:`easpec.runtime.values`): poses are float64 (4, 4) homogeneous arrays,
positions float64 (3,), images uint8 (h, w, 3) RGB.  The world frame is the robot base frame 0.

The arm's encoders report motor shaft positions ``m = gear * q + motor_offset``; the arm is
commanded with desired motor shaft positions (MuJoCo position servos on the motor shaft, target
``m - motor_offset``).  The motor controllers treat a command that continues a steady stream of
commands (each a small step ahead of the measured position, one control period apart, as the
virtual effector sends them) as a constant-velocity move over ``SceneOptions.command_period``
with velocity feed-forward, so the displacement commanded for a period is executed within it;
an isolated step or a repeated fixed target is a plain position step (~93 % after 5 ms, no
overshoot).  Without that, a lagging servo would make the measured speed a fixed fraction of
the commanded one, and acceleration limits computed from measured velocity would cap the speed.

The conveyor is a separate machine with its own controller that follows
``x(t) = A (1 - cos 2 pi f t)`` along its track; :meth:`World.step` runs the controllers and
then one physics step.
"""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from . import READY_JOINTS, SCENE_PATH

__all__ = ["READY_JOINTS", "SCENE_PATH", "ArmDevice", "CameraDevice", "SceneOptions", "World"]

ARM_JOINTS = ("j1", "j2", "j3", "j4", "j5", "j6")
ARM_ACTUATORS = ("m1", "m2", "m3", "m4", "m5", "m6")
CAMERAS = ("R_1_1", "R_1_2")
ARM_DEVICE = "irp6"

#: MuJoCo camera axes (x right, y up, looking along -z) -> OpenCV axes (x right, y down, z forward).
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class SceneOptions:
    """Parameters of a simulated run."""

    #: conveyor motion x(t) = amplitude_m * (1 - cos(2 pi frequency_hz t)) along the track
    amplitude_m: float = 0.1
    frequency_hz: float = 0.1
    image_width: int = 320
    image_height: int = 240
    #: initial arm joints (6); None -> READY_JOINTS
    initial_joints: tuple[float, ...] | None = None
    #: control period of the agent writing the arm: the motor controllers execute the continuing
    #: part of a command as a ramp of this duration with velocity feed-forward; 0 -> every
    #: command is a plain position step (then the measured speed lags the commanded one).
    command_period: float = 0.002


class ArmDevice:
    """Real effector E_1: encoders (read) and motor position commands (write)."""

    def __init__(self, world: World) -> None:
        self._world = world

    def read(self) -> np.ndarray:
        """Current motor shaft positions m (6,) = gear * q + motor_offset."""
        w = self._world
        return w.gear * w.data.qpos[w._arm_qadr] + w.motor_offset

    def write(self, m_desired: Any) -> None:
        """Command desired motor shaft positions (6,), to be reached within one command period
        (see the module docstring).  A vector with any non-finite entry is ignored (the previous
        command is kept); values are clipped to the actuator range (gear * joint range + offset)."""
        w = self._world
        m = np.asarray(m_desired, dtype=np.float64)
        if m.shape != (6,):
            m = m.reshape(-1)
            if m.shape != (6,):
                raise ValueError(f"irp6.write expects 6 motor positions, got shape {np.shape(m_desired)}")
        if not np.all(np.isfinite(m)):
            return
        w._arm_command(np.clip(m - w.motor_offset, w._ctrl_lo, w._ctrl_hi))

    def command(self) -> np.ndarray:
        """The motor positions currently commanded (last accepted write, clipped), for inspection."""
        w = self._world
        return w._arm_target + w.motor_offset


class CameraDevice:
    """Real receptor: an offscreen-rendered MuJoCo camera."""

    def __init__(self, world: World, name: str) -> None:
        self._world = world
        self.name = name
        self._renderer: mujoco.Renderer | None = None
        self.K = world.camera_intrinsics(name)

    def _get_renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            w = self._world
            r = mujoco.Renderer(w.model, height=w.options.image_height, width=w.options.image_width)
            # shadows and reflections multiply the cost of a frame; the scene needs neither
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
            self._renderer = r
        return self._renderer

    def read(self) -> dict[str, np.ndarray]:
        """Render the current state: ``{"image": uint8 (h, w, 3) RGB, "K": float64 (3, 3)}``."""
        r = self._get_renderer()
        self._world._refresh_kinematics()
        r.update_scene(self._world.data, camera=self.name)
        return {"image": r.render(), "K": self.K.copy()}

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class World:
    """The simulated scene.  Not thread-safe: call everything from one thread."""

    def __init__(self, options: SceneOptions = SceneOptions()) -> None:
        self.options = options
        model = mujoco.MjModel.from_xml_path(str(SCENE_PATH))
        model.vis.quality.offsamples = 0  # no multisampling (costly offscreen)
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), int(options.image_width))
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), int(options.image_height))
        self.model = model
        self.data = mujoco.MjData(model)

        self._arm_jnt = np.array([model.joint(n).id for n in ARM_JOINTS])
        self._arm_qadr = model.jnt_qposadr[self._arm_jnt].copy()
        self._arm_act = np.array([model.actuator(n).id for n in ARM_ACTUATORS])
        self._conv_qadr = int(model.jnt_qposadr[model.joint("conveyor_slide").id])
        self._conv_act = int(model.actuator("conveyor_drive").id)
        kp = float(model.actuator_gainprm[self._conv_act, 0])
        kv = -float(model.actuator_biasprm[self._conv_act, 2])
        self._conv_ff = kv / kp  # velocity feed-forward time constant of the conveyor servo
        self._ball_geom = int(model.geom("ball").id)
        self._ball_rgba = model.geom_rgba[self._ball_geom].copy()
        self._ball_pos = model.geom_pos[self._ball_geom].copy()  # in the cart, whose axes are frame 0's
        self._decoy_geom = int(model.geom("decoy").id)
        self._decoy_mocap = int(model.body_mocapid[model.body("decoy").id])
        self._decoy_hidden_pos = self.data.mocap_pos[self._decoy_mocap].copy()
        ball_mat = int(model.geom_matid[self._ball_geom])
        self._ball_colour = (model.mat_rgba[ball_mat] if ball_mat >= 0 else self._ball_rgba).copy()
        self._site_e = int(model.site("E").id)
        self._cam_ids = {n: int(model.camera(n).id) for n in CAMERAS}

        #: gear ratios (6,) and encoder offsets (6,) of the arm's drives, read from the MJCF
        self.gear: np.ndarray = model.actuator_gear[self._arm_act, 0].copy()
        self.motor_offset: np.ndarray = np.array(model.numeric("motor_offset").data, dtype=np.float64)
        if self.motor_offset.shape != (6,):
            raise ValueError("irp6.xml: custom numeric motor_offset must have 6 values")
        self.joint_lower: np.ndarray = model.jnt_range[self._arm_jnt, 0].copy()
        self.joint_upper: np.ndarray = model.jnt_range[self._arm_jnt, 1].copy()
        self._ctrl_lo = model.actuator_ctrlrange[self._arm_act, 0].copy()
        self._ctrl_hi = model.actuator_ctrlrange[self._arm_act, 1].copy()

        q0 = np.asarray(READY_JOINTS if options.initial_joints is None else options.initial_joints, dtype=np.float64)
        if q0.shape != (6,) or not np.all(np.isfinite(q0)):
            raise ValueError("initial_joints must be 6 finite joint positions")
        self.data.qpos[self._arm_qadr] = q0
        # motor controllers (see _arm_command, _arm_servo_reference); positions without offset
        self._arm_target = np.clip(self.gear * q0, self._ctrl_lo, self._ctrl_hi)
        self._arm_span = np.zeros(6)  # target - measured position when the command arrived
        self._arm_ramp = np.zeros(6)  # part of the current command executed as a ramp
        self._arm_t_write = 0.0
        act = self._arm_act
        self._arm_ff = -model.actuator_biasprm[act, 2] / model.actuator_gainprm[act, 0]  # kv/kp
        self.data.ctrl[act] = self._arm_target
        self.data.qpos[self._conv_qadr] = self.conveyor_target(0.0)
        self.data.ctrl[self._conv_act] = self.data.qpos[self._conv_qadr]
        mujoco.mj_forward(self.model, self.data)
        self._fresh = True

        self._devices: dict[str, Any] = {ARM_DEVICE: ArmDevice(self)}
        for n in CAMERAS:
            self._devices[n] = CameraDevice(self, n)

    # ------------------------------------------------------------------ simulation
    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def conveyor_target(self, t: float) -> float:
        """The conveyor's reference x(t) = A (1 - cos 2 pi f t) (metres along the track)."""
        o = self.options
        return o.amplitude_m * (1.0 - math.cos(2.0 * math.pi * o.frequency_hz * t))

    def _conveyor_velocity(self, t: float) -> float:
        o = self.options
        w = 2.0 * math.pi * o.frequency_hz
        return o.amplitude_m * w * math.sin(w * t)

    def step(self) -> None:
        """One physics step.  First the conveyor's controller sets its servo target for the end of
        the step from x(t) (position + velocity feed-forward), and the arm's motor controllers
        advance their references towards the last written motor positions."""
        t_next = self.data.time + self.model.opt.timestep
        self.data.ctrl[self._conv_act] = self.conveyor_target(t_next) + self._conv_ff * self._conveyor_velocity(t_next)
        self._arm_servo_reference(self.data.time)
        mujoco.mj_step(self.model, self.data)
        self._fresh = False

    def _arm_command(self, target: np.ndarray) -> None:
        """A new motor-position command (without offset) arrives."""
        span = target - self.gear * self.data.qpos[self._arm_qadr]
        moved = target - self._arm_target
        # Continuity of the commanded motion: the part of this command's displacement that
        # continues a steady stream of commands -- same direction as the previous command's
        # displacement and as the motion of the commanded position itself, at most as large as
        # either -- is executed as a constant-velocity move over one command period; the rest
        # (all of it for an isolated step or a repeated fixed target) is applied as a step.
        prev = self._arm_span
        same = (np.sign(span) == np.sign(prev)) & (np.sign(span) == np.sign(moved)) & (span != 0.0)
        self._arm_ramp = np.where(same, np.sign(span) * np.minimum(np.abs(span), np.minimum(np.abs(prev), np.abs(moved))), 0.0)
        self._arm_span = span
        self._arm_target = target
        self._arm_t_write = self.data.time

    def _arm_servo_reference(self, t: float) -> None:
        """Motor controllers (one per joint): position servo on the motor shaft with velocity
        feed-forward.  The continuing part of a command (see _arm_command) is followed as a
        ramp ending at the commanded position after ``command_period``, with the ramp's velocity
        fed forward (kv/kp * v added to the position target cancels the servo's damping), so a
        stream of commands, each a small step ahead of the measured position, is executed
        without lag; the rest of the displacement is applied as a step (plain position servo)."""
        # The reference is sampled at the start of each physics step (time t): with the
        # semi-implicit integrator this makes the displacement executed in one command period
        # equal the commanded one (measured speed == commanded increment / period).
        T = float(self.options.command_period)
        elapsed = t - self._arm_t_write
        if T <= 0.0 or elapsed >= T - 1e-9:
            self.data.ctrl[self._arm_act] = self._arm_target
            return
        ramp = self._arm_ramp
        ref = self._arm_target - ramp * (1.0 - elapsed / T)
        self.data.ctrl[self._arm_act] = np.clip(ref + self._arm_ff * (ramp / T), self._ctrl_lo, self._ctrl_hi)

    def _refresh_kinematics(self) -> None:
        # after mj_step the derived quantities (xpos, cam_xpos, ...) belong to the previous qpos
        if not self._fresh:
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_camlight(self.model, self.data)
            self._fresh = True

    # ------------------------------------------------------------------ devices
    def device(self, name: str) -> Any:
        """"irp6" -> :class:`ArmDevice`; "R_1_1", "R_1_2" -> :class:`CameraDevice`."""
        try:
            return self._devices[name]
        except KeyError:
            raise KeyError(f"no device {name!r}; known: {sorted(self._devices)}") from None

    # ------------------------------------------------------------------ ground truth
    def joint_positions(self) -> np.ndarray:
        """Ground-truth arm joint positions q (6,)."""
        return self.data.qpos[self._arm_qadr].copy()

    def ball_position(self) -> np.ndarray:
        """Ball centre in frame 0, (3,)."""
        self._refresh_kinematics()
        return self.data.geom_xpos[self._ball_geom].copy()

    def gripper_pose(self) -> np.ndarray:
        """Pose of site E in frame 0, (4, 4)."""
        self._refresh_kinematics()
        T = np.eye(4)
        T[:3, :3] = self.data.site_xmat[self._site_e].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[self._site_e]
        return T

    def conveyor_position(self) -> float:
        """Position x actually reached by the conveyor (slide joint), metres along the track."""
        return float(self.data.qpos[self._conv_qadr])

    def camera_pose_cv(self, name: str) -> np.ndarray:
        """Pose of camera ``name`` in frame 0, OpenCV axes (x right, y down, z forward)."""
        self._refresh_kinematics()
        cid = self._cam_ids[name]
        T = np.eye(4)
        T[:3, :3] = self.data.cam_xmat[cid].reshape(3, 3) @ _MJ_TO_CV
        T[:3, 3] = self.data.cam_xpos[cid]
        return T

    def camera_intrinsics(self, name: str) -> np.ndarray:
        """3x3 pinhole matrix K of camera ``name`` at the configured image size (square pixels,
        principal point at the image centre, pixel (0, 0) centred at coordinates (0, 0))."""
        cid = self._cam_ids[name]
        w, h = self.options.image_width, self.options.image_height
        fy = 0.5 * h / math.tan(math.radians(float(self.model.cam_fovy[cid])) / 2.0)
        return np.array([[fy, 0.0, (w - 1) / 2.0], [0.0, fy, (h - 1) / 2.0], [0.0, 0.0, 1.0]])

    # ------------------------------------------------------------------ fault injection
    # Manipulations of the scene for harness/faults.py and tests. Each takes effect from the next
    # rendering / ground-truth query on; none changes the physics of the arm or the conveyor.
    def set_ball_visible(self, visible: bool) -> None:
        """Hide the ball from both cameras (an occlusion: ``ball_position`` still reports where
        it is), or show it again."""
        self.model.geom_rgba[self._ball_geom] = self._ball_rgba if visible else (0.0, 0.0, 1.0, 0.0)

    def ball_visible(self) -> bool:
        return bool(self.model.geom_rgba[self._ball_geom, 3] > 0.0)

    def set_ball_offset(self, offset: Any) -> None:
        """Displace the ball by ``offset`` (3,) in frame 0 from its place on the cart (a ball that
        rolls off the conveyor or is carried away); (0, 0, 0) puts it back. The ground truth
        (``ball_position``) follows."""
        d = np.asarray(offset, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(d)):
            raise ValueError("ball offset must be finite")
        self.model.geom_pos[self._ball_geom] = self._ball_pos + d
        self._fresh = False

    def ball_offset(self) -> np.ndarray:
        return self.model.geom_pos[self._ball_geom] - self._ball_pos

    def set_decoy(self, position: Any | None, radius: float = 0.015) -> None:
        """Show a second blue ball (the decoy) of ``radius`` with its centre at ``position`` (3,)
        in frame 0, or hide it (``position`` None)."""
        if position is None:
            self.model.geom_rgba[self._decoy_geom] = (0.0, 0.0, 1.0, 0.0)
            self.data.mocap_pos[self._decoy_mocap] = self._decoy_hidden_pos
        else:
            p = np.asarray(position, dtype=np.float64).reshape(3)
            if not (np.all(np.isfinite(p)) and math.isfinite(radius) and radius > 0.0):
                raise ValueError("decoy position must be finite and radius positive")
            self.model.geom_size[self._decoy_geom, 0] = float(radius)
            self.model.geom_rgba[self._decoy_geom] = self._ball_colour  # the ball's blue
            self.data.mocap_pos[self._decoy_mocap] = p
        self._fresh = False

    def decoy_position(self) -> np.ndarray | None:
        """Centre of the decoy in frame 0, or None while it is hidden."""
        if self.model.geom_rgba[self._decoy_geom, 3] <= 0.0:
            return None
        return self.data.mocap_pos[self._decoy_mocap].copy()

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        for n in CAMERAS:
            dev = self._devices.get(n)
            if dev is not None:
                dev.close()

    def __enter__(self) -> World:  # noqa: PYI034
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
