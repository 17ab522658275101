"""The devices and machines of a world (conventions: see :mod:`.scene`): joint drives with
their motor controllers, offscreen cameras, MJCF sensors, and scripted machines. Each is built by
:class:`~easpec.runtime.world.scene.World` from its entry in the world description."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Mapping

import mujoco
import numpy as np

from ..values import DeferredRecord
from .description import CameraSpec, JointDriveSpec, MachineSpec, SensorSpec
from .render_process import make_renderer, render_state

if TYPE_CHECKING:
    from .scene import SceneOptions, World

#: MuJoCo camera axes (x right, y up, looking along -z) -> OpenCV axes (x right, y down, z forward).
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


def _per_drive(value: Any, name: str, default: Any) -> Any:
    if value is None:
        return default
    if isinstance(value, Mapping):
        return value.get(name, default)
    return value


def _view(array: np.ndarray, index: np.ndarray) -> np.ndarray | None:
    """``array[index]`` as a view (a slice) when ``index`` is a run of consecutive indices, else None."""
    index = np.asarray(index)
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return array[int(index[0]):int(index[0]) + index.size]
    return None


class JointDrive:
    """A real effector's hardware: encoders (read) and motor position commands (write)."""

    def __init__(self, world: World, spec: JointDriveSpec, options: SceneOptions) -> None:
        model, data = world.model, world.data
        self.name = spec.name
        self.spec = spec
        self._world = world
        self.joint_names = spec.joints
        self.n = len(spec.joints)
        jnt = np.array([world._id(mujoco.mjtObj.mjOBJ_JOINT, j, f"devices.{spec.name}", "joints") for j in spec.joints])
        for j, jid in zip(spec.joints, jnt):
            if int(model.jnt_type[jid]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                raise world.description.error(f"devices.{spec.name}", f"joints: {j!r} is not a hinge or slide joint")
        self._qadr = model.jnt_qposadr[jnt].copy()
        act = np.array([world._id(mujoco.mjtObj.mjOBJ_ACTUATOR, a, f"devices.{spec.name}", "actuators")
                        for a in spec.actuators])
        for a, aid, jid in zip(spec.actuators, act, jnt):
            if model.actuator_trnid[aid, 0] != jid:
                raise world.description.error(
                    f"devices.{spec.name}",
                    f"actuators: {a!r} drives joint {model.joint(model.actuator_trnid[aid, 0]).name!r}, "
                    f"not {model.joint(jid).name!r} (actuators must be in the order of the joints)")
        self._act = act
        #: gear ratios of the transmissions (from the MJCF actuators) and encoder offsets
        self.gear: np.ndarray = model.actuator_gear[act, 0].copy()
        self.offset: np.ndarray = np.array(spec.offset, dtype=np.float64)
        self.joint_lower: np.ndarray = model.jnt_range[jnt, 0].copy()
        self.joint_upper: np.ndarray = model.jnt_range[jnt, 1].copy()
        self._ctrl_lo = model.actuator_ctrlrange[act, 0].copy()
        self._ctrl_hi = model.actuator_ctrlrange[act, 1].copy()
        self.command_period = float(_per_drive(options.command_period, spec.name, 0.0))
        self.servo = spec.servo

        q0 = np.asarray(_per_drive(options.initial_joints, spec.name, spec.initial), dtype=np.float64)
        if q0.shape != (self.n,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"initial joints of {spec.name} must be {self.n} finite joint positions, got {q0.tolist()}")
        data.qpos[self._qadr] = q0
        target = np.clip(self.gear * q0, self._ctrl_lo, self._ctrl_hi)
        self._t_write = 0.0
        self._ff = -model.actuator_biasprm[act, 2] / model.actuator_gainprm[act, 0]  # kv/kp
        data.ctrl[act] = target
        # The motor controllers' state per joint as Python floats: a handful of joints per drive,
        # updated at the physics rate, where numpy's per-call cost is most of the work (the same
        # IEEE operations either way: the same values)
        self._span_f = [0.0] * self.n  # target - measured position when the command arrived
        self._ramp_f = [0.0] * self.n  # part of the current command executed as a ramp
        self._target_f = target.tolist()  # the command being executed (without offset)
        self._gear_f = self.gear.tolist()
        self._ff_f = self._ff.tolist()
        self._lo_f, self._hi_f = self._ctrl_lo.tolist(), self._ctrl_hi.tolist()
        # views of the joints' positions and the actuators' controls when they are contiguous (as
        # MJCF usually lays them out): the same values as indexing, without a copy per access
        self._qpos = _view(data.qpos, self._qadr)
        self._ctrl = _view(data.ctrl, act)
        self._stream = self.servo == "stream" and self.command_period > 0.0

    # ---- the device protocol ----
    def read(self) -> np.ndarray:
        """Current motor shaft positions m (n,) = gear * q + offset."""
        q = self._qpos if self._qpos is not None else self._world.data.qpos[self._qadr]
        return self.gear * q + self.offset

    def write(self, m_desired: Any) -> None:
        """Command desired motor shaft positions (n,), to be reached within one command period.
        A vector with any non-finite entry is ignored (the previous command is kept); values are
        clipped to the actuator range (gear * joint range + offset)."""
        m = np.asarray(m_desired, dtype=np.float64).reshape(-1)
        if m.shape != (self.n,):
            raise ValueError(f"{self.name}.write expects {self.n} motor positions, got shape {np.shape(m_desired)}")
        if not all(map(math.isfinite, m.tolist())):  # (np.isfinite(m).all(), cheaper for a few values)
            return
        self._command(np.minimum(np.maximum(m - self.offset, self._ctrl_lo), self._ctrl_hi))  # == np.clip

    def command(self) -> np.ndarray:
        """The motor positions currently commanded (last accepted write, clipped)."""
        return np.array(self._target_f) + self.offset

    def joint_positions(self) -> np.ndarray:
        """Ground-truth joint positions q (n,)."""
        return self._world.data.qpos[self._qadr].copy()

    @property
    def motor_lower(self) -> np.ndarray:
        return self.gear * self.joint_lower + self.offset

    @property
    def motor_upper(self) -> np.ndarray:
        return self.gear * self.joint_upper + self.offset

    # ---- the motor controllers ----
    def _command(self, target: np.ndarray) -> None:
        """A new motor-position command (without offset) arrives."""
        q = (self._qpos if self._qpos is not None else self._world.data.qpos[self._qadr]).tolist()
        new = target.tolist()
        # Continuity of the commanded motion: the part of this command's displacement that
        # continues a steady stream of commands -- same direction as the previous command's
        # displacement and as the motion of the commanded position itself, at most as large as
        # either -- is executed as a constant-velocity move over one command period; the rest
        # (all of it for an isolated step or a repeated fixed target) is applied as a step.
        span = [t - g * qj for t, g, qj in zip(new, self._gear_f, q)]
        ramp = []
        for s, p, t, old in zip(span, self._span_f, new, self._target_f):
            moved = t - old
            if s != 0.0 and _sign(s) == _sign(p) == _sign(moved):
                size = min(abs(s), min(abs(p), abs(moved)))
                ramp.append(size if s > 0.0 else -size)
            else:
                ramp.append(0.0)
        self._ramp_f = ramp
        self._span_f = span
        self._target_f = new
        self._t_write = self._world.data.time

    def _servo_reference(self, t: float) -> None:
        """Position servo on the motor shaft with velocity feed-forward. The continuing part of a
        command is followed as a ramp ending at the commanded position after the command period,
        with the ramp's velocity fed forward (kv/kp * v cancels the servo's damping); the rest of
        the displacement is a step. The reference is sampled at the start of each physics step:
        with the semi-implicit integrator the displacement executed in one command period then
        equals the commanded one."""
        T = self.command_period
        elapsed = t - self._t_write
        if not self._stream or elapsed >= T - 1e-9:
            value = self._target_f
        else:
            left = 1.0 - elapsed / T
            value = [min(max((tg - r * left) + ff * (r / T), lo), hi)  # == np.clip
                     for tg, r, ff, lo, hi in zip(self._target_f, self._ramp_f, self._ff_f, self._lo_f, self._hi_f)]
        if self._ctrl is not None:
            self._ctrl[:] = value
        else:
            self._world.data.ctrl[self._act] = value


def _sign(x: float) -> int:
    """np.sign for a finite float, as an int (0 for both zeros)."""
    return (x > 0.0) - (x < 0.0)


class CameraDevice:
    """A real receptor: an offscreen-rendered MuJoCo camera."""

    def __init__(self, world: World, spec: CameraSpec, width: int, height: int) -> None:
        self._world = world
        self.name = spec.name
        self.camera = spec.camera
        self.width, self.height = width, height
        self.camera_id = world._id(mujoco.mjtObj.mjOBJ_CAMERA, spec.camera, f"devices.{spec.name}", "camera")
        self._renderer: mujoco.Renderer | None = None
        self.index = 0  # among the world's cameras (the render process's numbering; World sets it)
        self.K = self.intrinsics()

    def intrinsics(self) -> np.ndarray:
        """3x3 pinhole matrix K at the configured image size (square pixels, principal point at
        the image centre, pixel (0, 0) centred at coordinates (0, 0))."""
        fovy = float(self._world.model.cam_fovy[self.camera_id])
        fy = 0.5 * self.height / math.tan(math.radians(fovy) / 2.0)
        return np.array([[fy, 0.0, (self.width - 1) / 2.0], [0.0, fy, (self.height - 1) / 2.0], [0.0, 0.0, 1.0]])

    def _get_renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            self._renderer = make_renderer(self._world.model, self.width, self.height)
        return self._renderer

    def read(self) -> Mapping[str, np.ndarray]:
        """Render the current state: ``{"image": uint8 (h, w, 3) RGB, "K": float64 (3, 3)}``. With
        the world's render process running, the image is rendered there and the reading is a
        record whose image arrives when first read (the same pixels)."""
        w = self._world
        rp = w._render_process
        if rp is not None and rp.ready:
            job = rp.submit(self.index, render_state(w.model, w.data))
            K = self.K.copy()
            K.setflags(write=False)
            return DeferredRecord(lambda: {"image": rp.collect(job), "K": K})
        r = self._get_renderer()
        w._refresh_kinematics()
        r.update_scene(w.data, camera=self.camera_id)
        return {"image": r.render(), "K": self.K.copy()}

    def pose_cv(self) -> np.ndarray:
        """Pose of the camera in frame 0, OpenCV axes (x right, y down, z forward)."""
        w = self._world
        w._refresh_kinematics()
        T = np.eye(4)
        T[:3, :3] = w.data.cam_xmat[self.camera_id].reshape(3, 3) @ _MJ_TO_CV
        T[:3, 3] = w.data.cam_xpos[self.camera_id]
        return T

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class SensorDevice:
    """A real receptor reading MJCF sensors, concatenated into one vector."""

    def __init__(self, world: World, spec: SensorSpec) -> None:
        self._world = world
        self.name = spec.name
        ids = [world._id(mujoco.mjtObj.mjOBJ_SENSOR, s, f"devices.{spec.name}", "sensors") for s in spec.sensors]
        m = world.model
        self._index = np.concatenate([np.arange(m.sensor_adr[i], m.sensor_adr[i] + m.sensor_dim[i]) for i in ids])

    def read(self) -> np.ndarray:
        self._world._refresh_kinematics()
        mujoco.mj_sensorPos(self._world.model, self._world.data)
        return self._world.data.sensordata[self._index].copy()


class Machine:
    """A scripted machine: its controller follows x(t) = A (1 - cos 2 pi f t) along its joint,
    as a position servo with velocity feed-forward."""

    def __init__(self, world: World, spec: MachineSpec, parameters: Mapping[str, float]) -> None:
        self.name = spec.name
        key = f"machines.{spec.name}"
        jid = world._id(mujoco.mjtObj.mjOBJ_JOINT, spec.joint, key, "joint")
        self._qadr = int(world.model.jnt_qposadr[jid])
        self._act = world._id(mujoco.mjtObj.mjOBJ_ACTUATOR, spec.actuator, key, "actuator")
        if world.model.actuator_trnid[self._act, 0] != jid:
            raise world.description.error(key, f"actuator: {spec.actuator!r} does not drive joint {spec.joint!r}")
        self.parameters = dict(parameters)
        kp = float(world.model.actuator_gainprm[self._act, 0])
        kv = -float(world.model.actuator_biasprm[self._act, 2])
        self._ff = kv / kp  # velocity feed-forward time constant of the servo
        self._world = world
        world.data.qpos[self._qadr] = self.target(0.0)
        world.data.ctrl[self._act] = world.data.qpos[self._qadr]

    def target(self, t: float) -> float:
        a, f = self.parameters["amplitude"], self.parameters["frequency"]
        return a * (1.0 - math.cos(2.0 * math.pi * f * t))

    def velocity(self, t: float) -> float:
        a, w = self.parameters["amplitude"], 2.0 * math.pi * self.parameters["frequency"]
        return a * w * math.sin(w * t)

    def position(self) -> float:
        """Position actually reached along the joint."""
        return float(self._world.data.qpos[self._qadr])

    def control(self, t_next: float) -> None:
        self._world.data.ctrl[self._act] = self.target(t_next) + self._ff * self.velocity(t_next)
