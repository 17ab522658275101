"""A MuJoCo world built from a world description (:mod:`.description`): joint drives, cameras and
sensors as devices bound by name, scripted machines, ground-truth quantities, and the scene
manipulations that fault injection needs. It knows no particular robot or spec.

Conventions (see :mod:`easpec.runtime.values`): poses are float64 (4, 4) homogeneous arrays,
positions float64 (3,), images uint8 (h, w, 3) RGB. The world frame is frame 0.

A joint drive's encoders report motor shaft positions ``m = gear * q + offset``; it is commanded
with desired motor shaft positions (MuJoCo position servos on the motor shaft, target
``m - offset``). With the ``stream`` servo model, the motor controllers treat a command that
continues a steady stream of commands (each a small step ahead of the measured position, one
command period apart, as a virtual effector sends them) as a constant-velocity move over the
command period with velocity feed-forward, so the displacement commanded for a period is executed
within it; an isolated step or a repeated fixed target is a plain position step. Without that, a
lagging servo would make the measured speed a fixed fraction of the commanded one, and
acceleration limits computed from measured velocity would cap the speed. The command period is
the period of the spec's real effector bound to the drive (the harness passes it).
"""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import mujoco
import numpy as np

from .description import WorldDescription, WorldError
from .devices import CameraDevice, JointDrive, Machine, SensorDevice
from .render_process import RenderProcess

__all__ = ["CameraDevice", "JointDrive", "SceneOptions", "SensorDevice", "World"]


@dataclass(frozen=True)
class SceneOptions:
    """What a run changes in a world: machine parameters (by name, e.g. ``{"amplitude": 0.2}``
    for every machine whose law has it), image size, initial joints and command periods of the
    drives (by device name; a single vector or period applies to every drive)."""

    #: the conveyor-style law x(t) = amplitude (1 - cos 2 pi frequency t): None keeps the file's
    amplitude_m: float | None = None
    frequency_hz: float | None = None
    #: image size of every camera; None keeps the file's
    image_width: int | None = None
    image_height: int | None = None
    #: initial joints: a tuple (every drive) or device -> tuple; None keeps the file's `initial`
    initial_joints: tuple[float, ...] | Mapping[str, tuple[float, ...]] | None = None
    #: command period (s) of the drives: a number (every drive) or device -> seconds; 0 makes
    #: every command a plain position step
    command_period: float | Mapping[str, float] = 0.0
    machine_parameters: Mapping[str, float] = field(default_factory=dict)
    #: the devices a spec binds (None: every device). A joint drive that moves the joint of a
    #: scripted machine is the alternative to it: it runs only when bound, and then the machine
    #: does not (an agent drives the conveyor instead of its script)
    bound_devices: frozenset[str] | None = None
    #: render the cameras in a child process, pipelined (:mod:`.render_process`; the same
    #: images), where it helps: only with a second core to run it on
    render_process: bool = False


#: how long a world waits for its render process to start (seconds) before rendering itself until it has
RENDER_PROCESS_START_S = 5.0


def render_process_helps() -> bool:
    """A render process overlaps rendering with the simulation only on a second core: on one
    (a process pinned to it) it only adds the cost of sending the state and the image."""
    return len(os.sched_getaffinity(0)) >= 2


def _check_model(model: mujoco.MjModel, d: WorldDescription) -> None:
    """What MuJoCo accepts but a run cannot use: a time step that is not a positive finite number
    (the physics would never reach the next event, and no signal would stop it), a joint range
    that is not finite (MuJoCo takes a NaN bound as no limit at all)."""
    step = float(model.opt.timestep)
    if not math.isfinite(step) or step <= 0:
        raise WorldError(f"{d.path}: [world.mjcf] {d.mjcf}: <option timestep> must be a positive number of "
                         f"seconds, got {step:g}")
    for j in range(model.njnt):
        if not np.all(np.isfinite(model.jnt_range[j])):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
            raise WorldError(f"{d.path}: [world.mjcf] {d.mjcf}: the range of joint {name!r}, "
                             f"{model.jnt_range[j].tolist()}, is not finite")


def _offscreen(model: mujoco.MjModel, sizes: list[tuple[int, int]]) -> None:
    """Offscreen rendering without multisampling (costly offscreen), into a framebuffer as large
    as the largest camera image and no larger: a frame at 320x240 costs 0.7 of one with the MJCF's
    1280x960, the image bit for bit the same."""
    model.vis.quality.offsamples = 0
    if sizes:
        model.vis.global_.offwidth = max(w for w, _ in sizes)
        model.vis.global_.offheight = max(h for _, h in sizes)


class World:
    """The simulated scene of a world description. Not thread-safe: call everything from one thread."""

    def __init__(self, options: SceneOptions, description: WorldDescription) -> None:
        """The scene of ``description`` (a world file read by :func:`~.description.load_world`: no
        world is built in)."""
        self.description = description
        self.options = options
        d = self.description
        try:
            model = mujoco.MjModel.from_xml_path(str(d.mjcf))
        except ValueError as exc:
            raise WorldError(f"{d.path}: [world.mjcf] MuJoCo cannot load {d.mjcf}: {exc}") from None
        _check_model(model, d)
        sizes = [(options.image_width or c.width, options.image_height or c.height) for c in d.cameras.values()]
        _offscreen(model, sizes)
        self.model = model
        self.data = mujoco.MjData(model)

        scripted = {m.joint for m in d.machines.values()}
        self.drives: dict[str, JointDrive] = {
            n: JointDrive(self, s, options) for n, s in d.drives.items()
            if not scripted & set(s.joints) or (options.bound_devices is not None and n in options.bound_devices)}
        driven = {j for drive in self.drives.values() for j in drive.joint_names}
        self.cameras: dict[str, CameraDevice] = {
            n: CameraDevice(self, s, *size) for (n, s), size in zip(d.cameras.items(), sizes)}
        for i, cam in enumerate(self.cameras.values()):
            cam.index = i
        self.sensors: dict[str, SensorDevice] = {n: SensorDevice(self, s) for n, s in d.sensors.items()}
        self.machines: dict[str, Machine] = {}
        for n, s in d.machines.items():
            if s.joint in driven:  # a spec's real effector moves it
                continue
            params = dict(s.parameters)
            overrides = {"amplitude": options.amplitude_m, "frequency": options.frequency_hz,
                         **options.machine_parameters}
            params.update({k: float(v) for k, v in overrides.items() if v is not None and k in params})
            self.machines[n] = Machine(self, s, params)
        self._truth = {n: (t, self._truth_id(t)) for n, t in d.truth.items()}
        self._fault_geoms: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # name -> (rgba, pos) as loaded
        for n, (t, gid) in self._truth.items():
            if t.kind == "geom":
                self._fault_geoms[n] = (model.geom_rgba[gid].copy(), model.geom_pos[gid].copy())
        self._decoy = self._decoy_ids()
        mujoco.mj_forward(self.model, self.data)
        self._fresh = True
        self._devices: dict[str, Any] = {**self.drives, **self.cameras, **self.sensors}
        self._register_kinematics()
        self._render_process: RenderProcess | None = None
        if options.render_process and self.cameras and render_process_helps():
            self._render_process = RenderProcess(
                model, [(c.camera_id, c.width, c.height) for c in self.cameras.values()])
            # set-up, as loading the model is: a run's loop starts with the child rendering (were it
            # to start before, it would render its first frames here and create a GL context for
            # them). Started ahead (render_process.start_ahead), the child is ready or nearly.
            self._render_process.wait_ready(RENDER_PROCESS_START_S)

    def _register_kinematics(self) -> None:
        """The kinematic models the spec's ``load_kinematic_model(NAME)`` may load."""
        from ..ops import kinematics

        for name, k in self.description.kinematics.items():
            key = f"kinematics.{name}"
            self._id(mujoco.mjtObj.mjOBJ_BODY, k.root, key, "root")
            for j in k.joints:
                self._id(mujoco.mjtObj.mjOBJ_JOINT, j, key, "joints")
            self._id(mujoco.mjtObj.mjOBJ_SITE, k.frame, key, "frame")
            try:
                kinematics.register_kinematic_model(name, self.description.mjcf, k.root, k.joints, k.frame)
            except ValueError as exc:
                raise self.description.error(key, str(exc)) from None

    def _id(self, kind: mujoco.mjtObj, name: str, key: str, item: str) -> int:
        i = mujoco.mj_name2id(self.model, kind, name)
        if i < 0:
            what = {mujoco.mjtObj.mjOBJ_JOINT: "joint", mujoco.mjtObj.mjOBJ_ACTUATOR: "actuator",
                    mujoco.mjtObj.mjOBJ_CAMERA: "camera", mujoco.mjtObj.mjOBJ_SENSOR: "sensor",
                    mujoco.mjtObj.mjOBJ_GEOM: "geom", mujoco.mjtObj.mjOBJ_BODY: "body",
                    mujoco.mjtObj.mjOBJ_SITE: "site"}[kind]
            count = {"joint": self.model.njnt, "actuator": self.model.nu, "camera": self.model.ncam,
                     "sensor": self.model.nsensor, "geom": self.model.ngeom, "body": self.model.nbody,
                     "site": self.model.nsite}[what]
            known = [mujoco.mj_id2name(self.model, kind, k) for k in range(count)]
            known = [k for k in known if k]
            raise self.description.error(
                key, f"{item}: no {what} {name!r} in {self.description.mjcf.name} "
                     f"(it has: {', '.join(known[:20]) or 'none'}{' ...' if len(known) > 20 else ''})")
        return int(i)

    def _truth_id(self, t) -> int:
        kind = {"geom": mujoco.mjtObj.mjOBJ_GEOM, "body": mujoco.mjtObj.mjOBJ_BODY,
                "site": mujoco.mjtObj.mjOBJ_SITE, "joint": mujoco.mjtObj.mjOBJ_JOINT}[t.kind]
        return self._id(kind, t.target, f"truth.{t.name}", t.kind)

    def _decoy_ids(self) -> tuple[int, int, np.ndarray] | None:
        name = self.description.faults.decoy
        if name is None:
            return None
        body = self._id(mujoco.mjtObj.mjOBJ_BODY, name, "faults", "decoy")
        geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, name, "faults", "decoy")
        mocap = int(self.model.body_mocapid[body])
        if mocap < 0:
            raise self.description.error("faults", f"decoy: body {name!r} must be a mocap body")
        return geom, mocap, self.data.mocap_pos[mocap].copy()

    # ------------------------------------------------------------------ simulation
    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def step(self) -> None:
        """One physics step. First the machines' controllers set their servo targets for the end
        of the step, and the drives' motor controllers advance their references."""
        data = self.data
        now = data.time
        t_next = now + self.model.opt.timestep
        for m in self.machines.values():
            m.control(t_next)
        for drive in self.drives.values():
            drive._servo_reference(now)
        mujoco.mj_step(self.model, data)
        self._fresh = False

    def advance_to(self, t: float) -> None:
        """Step the physics until simulated time ``t`` (s)."""
        target = t - 1e-9
        data, step = self.data, self.step
        while data.time < target:
            step()

    def _refresh_kinematics(self) -> None:
        # after mj_step the derived quantities (xpos, cam_xpos, ...) belong to the previous qpos
        if not self._fresh:
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_camlight(self.model, self.data)
            self._fresh = True

    # ------------------------------------------------------------------ devices
    def device(self, name: str) -> Any:
        """The device a spec's ``device "NAME"`` binds to."""
        try:
            return self._devices[name]
        except KeyError:
            raise KeyError(f"{self.description.path}: no device {name!r}; the world has: "
                           f"{', '.join(sorted(self._devices)) or 'none'}") from None

    @property
    def device_names(self) -> tuple[str, ...]:
        return tuple(self._devices)

    # ------------------------------------------------------------------ ground truth
    def truth_names(self) -> tuple[str, ...]:
        return tuple(self._truth)

    def _truth_entry(self, name: str):
        try:
            return self._truth[name]
        except KeyError:
            raise KeyError(f"{self.description.path}: no [truth.{name}] (known: {', '.join(self._truth)})") from None

    def point(self, name: str) -> np.ndarray:
        """Position (3,) of a ground-truth quantity in frame 0 (a geom's or body's centre, a
        site's origin)."""
        t, i = self._truth_entry(name)
        self._refresh_kinematics()
        if t.kind == "geom":
            return self.data.geom_xpos[i].copy()
        if t.kind == "body":
            return self.data.xpos[i].copy()
        if t.kind == "site":
            return self.data.site_xpos[i].copy()
        raise ValueError(f"[truth.{name}] is a joint, not a point")

    def pose(self, name: str) -> np.ndarray:
        """Pose (4, 4) in frame 0 of a ground-truth site or body."""
        t, i = self._truth_entry(name)
        self._refresh_kinematics()
        T = np.eye(4)
        if t.kind == "site":
            T[:3, :3], T[:3, 3] = self.data.site_xmat[i].reshape(3, 3), self.data.site_xpos[i]
        elif t.kind == "body":
            T[:3, :3], T[:3, 3] = self.data.xmat[i].reshape(3, 3), self.data.xpos[i]
        elif t.kind == "geom":
            T[:3, :3], T[:3, 3] = self.data.geom_xmat[i].reshape(3, 3), self.data.geom_xpos[i]
        else:
            raise ValueError(f"[truth.{name}] is a joint, not a pose")
        return T

    def scalar(self, name: str) -> float:
        """Position of a ground-truth joint (a machine's travel)."""
        t, i = self._truth_entry(name)
        if t.kind != "joint":
            raise ValueError(f"[truth.{name}] is a {t.kind}, not a joint")
        return float(self.data.qpos[self.model.jnt_qposadr[i]])

    def site_pose(self, site: str) -> np.ndarray:
        """Pose (4, 4) of an MJCF site in frame 0."""
        i = self._id(mujoco.mjtObj.mjOBJ_SITE, site, "world", "site")
        self._refresh_kinematics()
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.data.site_xmat[i].reshape(3, 3), self.data.site_xpos[i]
        return T

    def body_pose(self, body: str) -> np.ndarray:
        """Pose (4, 4) of an MJCF body's frame in frame 0."""
        i = self._id(mujoco.mjtObj.mjOBJ_BODY, body, "world", "body")
        self._refresh_kinematics()
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.data.xmat[i].reshape(3, 3), self.data.xpos[i]
        return T

    def joint_axis(self, joint: str) -> np.ndarray:
        """Axis (3,) of a hinge or slide joint in frame 0."""
        i = self._id(mujoco.mjtObj.mjOBJ_JOINT, joint, "world", "joint")
        self._refresh_kinematics()
        return self.data.xaxis[i].copy()

    # ------------------------------------------------------------------ fault injection
    # Manipulations of the scene for harness/faults.py and tests. Each takes effect from the next
    # rendering / ground-truth query on; none changes the physics of the drives or machines.
    def _fault_geom(self, name: str) -> int:
        t, i = self._truth_entry(name)
        if t.kind != "geom":
            raise ValueError(f"[truth.{name}] is not a geom; only geoms can be hidden or displaced")
        return i

    def set_visible(self, name: str, visible: bool) -> None:
        """Hide a ground-truth geom from every camera (an occlusion: its position is still
        reported), or show it again."""
        i = self._fault_geom(name)
        rgba = self._fault_geoms[name][0]
        self.model.geom_rgba[i] = rgba if visible else (*rgba[:3], 0.0)

    def visible(self, name: str) -> bool:
        return bool(self.model.geom_rgba[self._fault_geom(name), 3] > 0.0)

    def set_offset(self, name: str, offset: Any) -> None:
        """Displace a ground-truth geom by ``offset`` (3,) in its parent body's axes from where it
        was loaded (a ball that rolls off); (0, 0, 0) puts it back. Its truth follows."""
        d = np.asarray(offset, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(d)):
            raise ValueError("offset must be finite")
        self.model.geom_pos[self._fault_geom(name)] = self._fault_geoms[name][1] + d
        self._fresh = False

    def offset(self, name: str) -> np.ndarray:
        return self.model.geom_pos[self._fault_geom(name)] - self._fault_geoms[name][1]

    def set_decoy(self, position: Any | None, radius: float = 0.015) -> None:
        """Show the decoy (a second sphere in the fault target's colour) of ``radius`` with its
        centre at ``position`` (3,) in frame 0, or hide it (``position`` None)."""
        if self._decoy is None:
            raise ValueError(f"{self.description.path}: [faults] names no decoy")
        geom, mocap, hidden = self._decoy
        if position is None:
            self.model.geom_rgba[geom, 3] = 0.0
            self.data.mocap_pos[mocap] = hidden
        else:
            p = np.asarray(position, dtype=np.float64).reshape(3)
            if not (np.all(np.isfinite(p)) and math.isfinite(radius) and radius > 0.0):
                raise ValueError("decoy position must be finite and radius positive")
            self.model.geom_size[geom, 0] = float(radius)
            self.model.geom_rgba[geom] = self._target_colour()
            self.data.mocap_pos[mocap] = p
        self._fresh = False

    def target_colour(self) -> np.ndarray:
        """The RGBA (0..1) of the world's [faults] target as its material gives it (the paper's
        ball: blue; a decoy and a speckle fault paint it): what a receptor of this scene looks for."""
        return self._target_colour()

    def _target_colour(self) -> np.ndarray:
        target = self.description.faults.target
        if target is None:
            return np.array([0.0, 0.0, 1.0, 1.0])
        gid = self._fault_geom(target)
        mat = int(self.model.geom_matid[gid])
        return (self.model.mat_rgba[mat] if mat >= 0 else self._fault_geoms[target][0]).copy()

    def decoy_position(self) -> np.ndarray | None:
        """Centre of the decoy in frame 0, or None while it is hidden."""
        if self._decoy is None or self.model.geom_rgba[self._decoy[0], 3] <= 0.0:
            return None
        return self.data.mocap_pos[self._decoy[1]].copy()

    @property
    def renders_in_child(self) -> bool:
        """Whether the cameras are rendered in a render process (on another core)."""
        return self._render_process is not None

    @property
    def render_process_cpu_s(self) -> float | None:
        """CPU seconds its render process has used so far (None without one, or where the system
        does not say): with :attr:`render_wait_s`, whether the renderer bounds a run."""
        rp = self._render_process
        return None if rp is None else rp.cpu_s()

    @property
    def render_wait_s(self) -> float:
        """Seconds spent waiting for frames from the render process (0 without one)."""
        rp = self._render_process
        return 0.0 if rp is None else rp.waited_s

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        if self._render_process is not None:
            self._render_process.close()
            self._render_process = None
        for cam in self.cameras.values():
            cam.close()

    def __enter__(self) -> World:  # noqa: PYI034
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
