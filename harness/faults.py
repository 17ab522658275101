"""Faults in the loop: device wrappers, scheduler hooks and scene manipulations that inject the
faults a controller must survive (dropped or noisy frames, an occluded ball, a decoy, a ball that
leaves the conveyor, NaN/Inf or stale readings in any input buffer, a virtual effector driven to
an unreachable pose or a joint limit), and a log of every motor command the arm receives.

A fault is written as text, the same for ``spec-run --fault`` and for tests::

    NAME[:ARG[:ARG...]]          times in simulated seconds, WINDOW = T0-T1 (T1 may be omitted: to the end)

See :data:`FAULT_HELP` for the list. A :class:`FaultPlan` is the ``faults`` hook of
:func:`easpec.harness.experiment.run_experiment`: it wraps the devices, then (``attach``) hooks
into the scheduler and (``advance``) moves the scene before each event; ``summary()`` goes into
metrics.json ("faults": how many times each fault acted, and the motor-command check).

Over 500 lines on purpose: it is one catalogue, each fault kind a few lines, kept in one file so
that a fault's name, its help line, its parser and its class are read in one place.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from easpec.runtime import value_types as rtypes
from easpec.runtime.values import Record

_EPS = 1e-9

FAULT_HELP = """\
faults (--fault, repeatable; times in simulated seconds, WINDOW = T0-T1, T1 may be left out):
 cameras (every camera device of the world; a dropped frame is a reading of none)
  drop:P[:WINDOW]            drop each frame with probability P (seeded by --fault-seed)
  burst:WINDOW               drop every frame in the window
  blind:CAMERA:WINDOW        drop every frame of one camera (its device name or the real
                             receptor's symbol, e.g. R_1_2 or R_{1,2}) in the window
  noise:SIGMA[:WINDOW]       add Gaussian noise of SIGMA grey levels to every pixel
  speckle:P[:WINDOW]         paint a fraction P of the pixels the target's colour (the world's
                             [faults] target: the paper's ball is blue)
  nan-camera:WINDOW          frames whose intrinsic matrix K is NaN
 scene (the target and decoy named in the world file's [faults])
  occlude:WINDOW             hide the target from every camera
  out-of-view:WINDOW[:D]     move the target by D = DX,DY,DZ m (default 2,0,0: out of every view)
  runaway:WINDOW[:D]         the target leaves its carrier: it moves by D (default 0,0.5,0 m)
                             at constant speed during the window and stays there
  decoy:WINDOW[:R[:D]]       a second sphere in the target's colour, of radius R (default
                             0.015 m), riding with the target at offset D (default 0.09,0,0 m)
  decoy-at:WINDOW:X,Y,Z[:R]  a decoy at a fixed point of frame 0 (default R 0.03 m)
 readings and internal buffers (BUFFER = ELEMENT.BUFFER as in --record, symbols as in the spec)
  nan-encoders:WINDOW        the encoders of every joint drive read NaN
  inf-encoders:WINDOW        the encoders of every joint drive read +Inf
  stale-encoders:WINDOW      the virtual effectors' inputs from real effectors keep the
                             reading they had at T0
  nan-target:WINDOW          the control subsystem's inputs from virtual receptors are NaN
  nan-pose:WINDOW            the control subsystem's inputs from virtual effectors are NaN
  nan-increment:WINDOW       the virtual effectors' inputs from the control subsystem are NaN
  nan:BUFFER:WINDOW          any input buffer reads NaN (float arrays; K of a camera frame)
  inf:BUFFER:WINDOW          ... reads +Inf
  stale:BUFFER:WINDOW        an input buffer keeps the value (and age) it had at T0
  freeze:ELEMENT:WINDOW      an element hangs: it does not run, its outputs age
                             (a device: its consumers keep their last reading)
 the virtual effector driven by a wrong increment (replaces its input from the control subsystem)
  unreachable:WINDOW         an increment to a pose 2 m above the gripper (in frame 0)
  singular:WINDOW            an increment to the singular pose named in the world's [faults]
  stretch:WINDOW             a drive at 0.25 m/s along the arm's reach (horizontally away from
                             its base) and up, in frame 0
  joint-limit:WINDOW         a rotation about the approach axis at 3 rad/s, past a joint limit
  bad-increment:WINDOW       a non-rigid increment (a rotation scaled by 1.5)
  push:WINDOW:V[:W]          a drive at V = VX,VY,VZ m/s, W = WX,WY,WZ rad/s in the gripper frame
"""


# ---------------------------------------------------------------------------------------------
# parsing
# ---------------------------------------------------------------------------------------------
class FaultSyntaxError(ValueError):
    pass


def _window(text: str) -> tuple[float, float]:
    t0, sep, t1 = text.partition("-")
    try:
        a = float(t0)
        b = float(t1) if t1.strip() else math.inf
    except ValueError:
        raise FaultSyntaxError(f"expected a window T0-T1 in seconds, got {text!r}") from None
    if not sep or not (0.0 <= a < b):
        raise FaultSyntaxError(f"expected a window T0-T1 with 0 <= T0 < T1, got {text!r}")
    return a, b


def _vec(text: str, n: int = 3) -> np.ndarray:
    try:
        v = np.array([float(p) for p in text.split(",")], dtype=np.float64)
    except ValueError:
        raise FaultSyntaxError(f"expected {n} numbers separated by commas, got {text!r}") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise FaultSyntaxError(f"expected {n} finite numbers separated by commas, got {text!r}")
    return v


def _real(text: str, what: str, lo: float = 0.0, hi: float = math.inf) -> float:
    try:
        x = float(text)
    except ValueError:
        raise FaultSyntaxError(f"expected {what}, got {text!r}") from None
    if not (lo <= x <= hi):
        raise FaultSyntaxError(f"{what} must be in [{lo:g}, {hi:g}], got {text!r}")
    return x


# ---------------------------------------------------------------------------------------------
# base classes
# ---------------------------------------------------------------------------------------------
class Fault:
    """One fault, active in the window [t0, t1) of simulated time. Subclasses override the hooks
    they need; ``injected`` counts the times the fault acted (frames dropped or altered, values
    replaced, steps skipped, scene changes)."""

    def __init__(self, text: str, window: tuple[float, float] = (0.0, math.inf)) -> None:
        self.text = text
        self.t0, self.t1 = window
        self.injected = 0

    def active(self, t: float) -> bool:
        return self.t0 - _EPS <= t < self.t1 - _EPS

    def wrap_device(self, name: str, device: Any, world) -> Any:
        return device

    def attach(self, scheduler, world) -> None:
        pass

    def advance(self, world, t: float) -> None:
        pass

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.text!r})"


class _Proxy:
    """A device with some of its methods replaced; everything else is the wrapped device's."""

    def __init__(self, device: Any, read: Callable | None = None, write: Callable | None = None) -> None:
        self._device = device
        self.read = read or device.read
        if write is not None or hasattr(device, "write"):
            self.write = write or device.write

    def __getattr__(self, name: str) -> Any:
        return getattr(self._device, name)


# ---------------------------------------------------------------------------------------------
# cameras
# ---------------------------------------------------------------------------------------------
class CameraFault(Fault):
    """Acts on the frames of the cameras (both unless ``cameras`` says otherwise)."""

    def __init__(self, text: str, window=(0.0, math.inf), cameras: Sequence[str] | None = None) -> None:
        super().__init__(text, window)
        self.cameras = None if cameras is None else tuple(cameras)

    def wrap_device(self, name, device, world):
        if name not in (world.cameras if self.cameras is None else self.cameras):
            return device
        return _Proxy(device, read=lambda: self.read(device, world.time))

    def read(self, device, t: float):
        frame = device.read()
        if frame is None or not self.active(t):
            return frame
        self.injected += 1
        return self.alter(frame)

    def alter(self, frame):  # pragma: no cover - overridden
        return frame


class DropFrames(CameraFault):
    def __init__(self, text, p: float, window=(0.0, math.inf), seed: int = 0, cameras=None) -> None:
        super().__init__(text, window, cameras)
        self.p = p
        self.rng = np.random.default_rng(seed)

    def read(self, device, t):
        if self.active(t) and self.rng.random() < self.p:
            self.injected += 1
            return None  # not even rendered: the frame never arrives
        return device.read()


class Blind(DropFrames):
    """Every frame of one camera dropped in the window: the ball hidden from that camera only."""

    def __init__(self, text, camera: str, window) -> None:
        super().__init__(text, 1.0, window, cameras=(camera,))
        self.camera = camera

    def resolve(self, agent) -> list:
        """The camera by device name or by the symbol of the real receptor bound to it."""
        receptors = [e for e in agent.elements if e.definition.kind == "real_receptor"]
        for e in receptors:
            if self.camera in (e.device, e.symbol):
                self.cameras = (e.device,)
                return [e.slot]
        raise FaultSyntaxError(f"fault {self.text!r}: {agent.name} has no camera {self.camera!r} (its real "
                               f"receptors: {', '.join(f'{e.symbol} (device {e.device})' for e in receptors)})")


class ImageNoise(CameraFault):
    def __init__(self, text, sigma: float, window=(0.0, math.inf), seed: int = 0, cameras=None) -> None:
        super().__init__(text, window, cameras)
        self.sigma = sigma
        self.rng = np.random.default_rng(seed)

    def alter(self, frame):
        img = np.asarray(frame["image"])
        noisy = img + self.rng.normal(0.0, self.sigma, img.shape).astype(np.float32)
        return {**frame, "image": np.clip(np.rint(noisy), 0, 255).astype(np.uint8)}


class Speckle(CameraFault):
    """A fraction of the pixels painted the colour of the world's target (its [faults] target's
    material: the paper's ball is blue, another scene's may be red), so that they pass a receptor's
    colour classification as the target's pixels would."""

    def __init__(self, text, p: float, window=(0.0, math.inf), seed: int = 0, cameras=None) -> None:
        super().__init__(text, window, cameras)
        self.p = p
        self.rng = np.random.default_rng(seed)
        self.colour = (0, 0, 255)

    def wrap_device(self, name, device, world):
        rgba = world.target_colour()
        self.colour = tuple(int(round(255 * c)) for c in np.clip(rgba[:3], 0.0, 1.0))
        return super().wrap_device(name, device, world)

    def alter(self, frame):
        img = np.array(frame["image"])
        img[self.rng.random(img.shape[:2]) < self.p] = self.colour
        return {**frame, "image": img}


class NonFiniteIntrinsics(CameraFault):
    def alter(self, frame):
        return {**frame, "K": np.full((3, 3), np.nan)}


# ---------------------------------------------------------------------------------------------
# encoders
# ---------------------------------------------------------------------------------------------
class EncoderFault(Fault):
    def __init__(self, text, window, value: float) -> None:
        super().__init__(text, window)
        self.value = value

    def wrap_device(self, name, device, world):
        if name not in world.drives:
            return device

        def read():
            m = device.read()
            if not self.active(world.time):
                return m
            self.injected += 1
            return np.full(np.shape(m), self.value)
        return _Proxy(device, read=read)


# ---------------------------------------------------------------------------------------------
# the scene
# ---------------------------------------------------------------------------------------------
def _target(world) -> str:
    target = world.description.faults.target
    if target is None:
        raise FaultSyntaxError(f"{world.description.path}: [faults] names no target, which this fault moves or hides")
    return target


class Occlude(Fault):
    def advance(self, world, t):
        hide = self.active(t)
        target = _target(world)
        if hide == world.visible(target):
            world.set_visible(target, not hide)
            self.injected += hide


class MoveBall(Fault):
    """The ball displaced by ``offset``: during the window only (out of view), or reached at
    constant speed over the window and kept (a ball that runs off the conveyor)."""

    def __init__(self, text, window, offset: np.ndarray, keep: bool) -> None:
        super().__init__(text, window)
        self.offset = offset
        self.keep = keep
        self._last = None

    def advance(self, world, t):
        if self.keep:
            s = min(max((t - self.t0) / (self.t1 - self.t0), 0.0), 1.0) if math.isfinite(self.t1) else \
                float(t >= self.t0)
        else:
            s = float(self.active(t))
        if s != self._last:
            world.set_offset(_target(world), s * self.offset)
            if s > 0.0 and not self._last:
                self.injected += 1
            self._last = s


class Decoy(Fault):
    def __init__(self, text, window, radius: float, offset: np.ndarray | None = None,
                 position: np.ndarray | None = None) -> None:
        super().__init__(text, window)
        self.radius = radius
        self.offset = offset
        self.position = position
        self._shown = False

    def advance(self, world, t):
        if self.active(t):
            if self.position is not None:
                if not self._shown:
                    world.set_decoy(self.position, self.radius)
            else:
                world.set_decoy(world.point(_target(world)) + self.offset, self.radius)
            self.injected += not self._shown
            self._shown = True
        elif self._shown:
            world.set_decoy(None)
            self._shown = False


# ---------------------------------------------------------------------------------------------
# input buffers of the scheduler's elements
# ---------------------------------------------------------------------------------------------
def non_finite_like(value, fill: float):
    """``value`` with every float array (and float scalar) replaced by ``fill``; images (uint8)
    and none are kept: what a broken sensor or computation would deliver."""
    if value is None:
        return None
    if isinstance(value, np.ndarray):
        return np.full(value.shape, fill) if value.dtype.kind == "f" else value
    if isinstance(value, (float, np.floating)):
        return fill
    if isinstance(value, Record):
        return Record({k: non_finite_like(v, fill) for k, v in value.items()})
    if isinstance(value, dict):
        return {k: non_finite_like(v, fill) for k, v in value.items()}
    if isinstance(value, tuple):
        return tuple(non_finite_like(v, fill) for v in value)
    return value


#: the links a fault name acts on, by the kinds of their producer and consumer elements
ROUTES = {"stale-encoders": ("real_effector", "virtual_effector"),
          "nan-target": ("virtual_receptor", "control_subsystem"),
          "nan-pose": ("virtual_effector", "control_subsystem"),
          "nan-increment": ("control_subsystem", "virtual_effector"),
          "drive": ("control_subsystem", "virtual_effector")}


def _running_agent(scheduler) -> set[str] | None:
    """The elements of the agent whose control subsystem runs the run's behaviour (None: a single
    agent, all of its elements): a routed fault acts on the arm being tested, not on every agent
    of a system that happens to have a link of the same kinds (the conveyor's own increment)."""
    agent = scheduler.agent
    if not agent.members:
        return None
    chosen = {slot for slot, name in scheduler.behaviours.items() if name == scheduler.behaviour}
    found: set[str] = set()
    for member in agent.members:
        slots = {e.slot for e in member.elements}
        if slots & chosen:
            found |= slots
    return found or None


class LinkFault(Fault):
    """Alters what an input buffer receives, after the scheduler's transport (between steps).
    ``buffers``: names as for --record ("element.buffer"), or ``route``: every link from an
    element of the first kind to one of the second; resolved when attached."""

    def __init__(self, text, window, buffers: Sequence[str] = (), route: tuple[str, str] | None = None) -> None:
        super().__init__(text, window)
        self.buffers = tuple(buffers)
        self.route = route
        self.links: list = []  # (consumer slot, consumer buffer slot, producer slot, producer buffer)

    def resolve(self, agent, within: set[str] | None = None) -> list:
        """(consumer slot, buffer slot, link) of each buffer named; FaultSyntaxError if one is not
        an input buffer of the agent. A route's links are taken among the elements ``within``
        (None: all): in a system, the agent whose behaviour the run runs, not the others."""
        from .experiment import resolve_record

        found = []
        if self.route is not None:
            kinds = {e.slot: e.definition.kind for e in agent.elements}
            found = [(ln.consumer, ln.consumer_buffer, ln) for ln in agent.links
                     if (kinds[ln.producer], kinds[ln.consumer]) == self.route and self._carries(agent, ln)
                     and (within is None or ln.consumer in within)]
            if not found:
                raise FaultSyntaxError(f"fault {self.text!r}: agent {agent.name} has no input of a "
                                       f"{self.route[1].replace('_', ' ')} from a {self.route[0].replace('_', ' ')}")
        for name in self.buffers:
            try:
                slot, kind, buf = resolve_record(agent, name)
            except KeyError as exc:
                raise FaultSyntaxError(f"fault {self.text!r}: {exc.args[0]}") from None
            if kind != "input":
                raise FaultSyntaxError(f"fault {self.text!r}: {name} is not an input buffer")
            found += [(slot, buf, ln) for ln in agent.links if ln.consumer == slot and ln.consumer_buffer == buf]
        return found

    #: the runtime type (class) a routed link must carry, e.g. a transform for an increment
    #: (in a system of agents, a route's kinds match links of every agent)
    carries: type | None = None

    def _carries(self, agent, ln) -> bool:
        if self.carries is None:
            return True
        t = agent.element(ln.consumer).definition.inputs[ln.consumer_buffer]
        return isinstance(t.inner if isinstance(t, rtypes.OptionalType) else t, self.carries)

    def attach(self, scheduler, world):
        self.scheduler = scheduler
        for slot, buf, ln in self.resolve(scheduler.agent, _running_agent(scheduler)):
            self.links.append((slot, buf, ln.producer, ln.producer_buffer))
        self.setup(scheduler)

    def targets(self) -> list[str]:
        """The input buffers it acts on, as the spec writes them."""
        scheduler = getattr(self, "scheduler", None)
        if scheduler is None:
            return []
        return [f"{scheduler.elements[c].symbol}.{scheduler.elements[c].instance.buffers.get(b, b)}"
                for c, b, _, _ in self.links]

    def setup(self, scheduler) -> None:
        pass

    def after_transport(self, scheduler) -> None:  # pragma: no cover - overridden
        pass


class ReplaceInput(LinkFault):
    """While active, the input buffer holds ``replace(value)`` instead of the value delivered."""

    def __init__(self, text, window, buffers, replace: Callable[[Any], Any], route=None) -> None:
        super().__init__(text, window, buffers, route)
        self.replace = replace
        self._seen: dict = {}

    def after_transport(self, scheduler):
        if not self.active(scheduler.time_us * 1e-6):
            return
        for consumer, buf, producer, pbuf in self.links:
            value = scheduler.elements[consumer].inputs[buf]
            if value is None:
                continue
            scheduler.replace_input(consumer, buf, self.replace(value))
            stamp = scheduler.elements[producer].output_time_us(pbuf)
            if self._seen.get(consumer, {}).get(buf) != stamp:  # count each value replaced once
                self._seen.setdefault(consumer, {})[buf] = stamp
                self.injected += 1


class StaleInput(LinkFault):
    """While active, the input buffer keeps the value and production time it had at T0: the
    producer's new values never arrive, so the data ages."""

    def __init__(self, text, window, buffers=(), route=None) -> None:
        super().__init__(text, window, buffers, route)
        self._held: dict = {}

    def after_transport(self, scheduler):
        active = self.active(scheduler.time_us * 1e-6)
        for consumer, buf, producer, pbuf in self.links:
            key = (consumer, buf)
            if not active:
                self._held.pop(key, None)
                continue
            view = scheduler.elements[consumer]
            if key not in self._held:
                produced = view.input_time_us(buf)
                self._held[key] = [view.inputs[buf], -1 if produced is None else produced, None]
            held = self._held[key]
            stamp = scheduler.elements[producer].output_time_us(pbuf)
            if stamp is not None and stamp > held[1] and stamp != held[2]:
                held[2] = stamp
                self.injected += 1  # a newer value withheld
            scheduler.replace_input(consumer, buf, held[0], produced_us=held[1])


class Freeze(Fault):
    """An element hangs for the window: a virtual element does not run (its outputs keep their
    value and age); a device's consumers keep its last reading (their inputs age)."""

    def __init__(self, text, window, element: str) -> None:
        super().__init__(text, window)
        self.element = element
        self.stale: StaleInput | None = None

    def resolve(self, agent):
        try:
            return agent.element(self.element)
        except KeyError:
            raise FaultSyntaxError(f"fault {self.text!r}: the agent has no element {self.element!r} (it has: "
                                   f"{', '.join(e.symbol for e in agent.elements)})") from None

    def attach(self, scheduler, world):
        inst = self.resolve(scheduler.agent)
        self.slot = inst.slot
        if inst.is_device:
            names = [f"{ln.consumer}.{ln.consumer_buffer}" for ln in scheduler.agent.links
                     if ln.producer == inst.slot]
            self.stale = StaleInput(self.text, (self.t0, self.t1), names)
            self.stale.attach(scheduler, world)

    def after_transport(self, scheduler):
        if self.stale is not None:
            self.stale.after_transport(scheduler)
            self.injected = self.stale.injected

    def skip(self, scheduler, element) -> bool:
        # a hung device still reads (its consumers' inputs age instead: see attach)
        if self.stale is None and element.slot == self.slot and self.active(scheduler.time_us * 1e-6):
            self.injected += 1
            return True
        return False


def _increment(translation: Iterable[float], rotvec: Iterable[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    from easpec.runtime import se3

    t = se3.pose(se3.exp3(np.asarray(list(rotvec), dtype=np.float64)), np.asarray(list(translation), dtype=np.float64))
    t.setflags(write=False)
    return t


class DriveEffector(ReplaceInput):
    """The virtual effector's input from the control subsystem (e_{1,1}'s from c_1) replaced by a
    fixed increment (per period of the virtual effector)."""

    def __init__(self, text, window, increment: np.ndarray | None = None,
                 velocity: np.ndarray | None = None, angular: np.ndarray | None = None) -> None:
        super().__init__(text, window, (), replace=lambda v: self.value, route=ROUTES["drive"])
        self.carries = rtypes.TransformType
        self.value = increment
        self.velocity, self.angular = velocity, angular

    def setup(self, scheduler):
        if self.value is None:
            dt = scheduler.elements[self.links[0][0]].instance.period_us * 1e-6
            self.value = _increment(self.velocity * dt, (self.angular if self.angular is not None else np.zeros(3)) * dt)


def _arm(world, text: str):
    """The joint drive with a [kinematics] model of the world (the arm the faults drive), and that
    model's name; FaultSyntaxError when the world has none."""
    d = world.description
    for drive in world.drives.values():
        model = next((k for k in d.kinematics.values() if k.joints == drive.joint_names), None)
        if model is not None:
            return drive, model.name
    raise FaultSyntaxError(f"fault {text!r}: {d.path}: no joint drive has a [kinematics] model")


class WorldMotion(DriveEffector):
    """An increment stated in frame 0, not in the gripper's: ``displacement`` (m, frame 0) per
    step, or ``velocity(pose)`` (m/s, frame 0, from the gripper's pose: its reach outward, say),
    turned into the gripper's frame E at each step through the arm's kinematic model. So the fault
    means the same for any arm and any gripper orientation."""

    def __init__(self, text, window, displacement: np.ndarray | None = None,
                 velocity: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None) -> None:
        super().__init__(text, window, increment=np.eye(4))
        self.replace = self._in_gripper_frame
        self.displacement, self.world_velocity = displacement, velocity
        self.drive = self.model = None
        self.dt = 0.0

    def attach(self, scheduler, world):
        from easpec.runtime.ops.kinematics import load_kinematic_model

        self.drive, self.model = _arm(world, self.text)
        # the arm's base in frame 0: where its first joint sits (the model's placement of it)
        self.base = np.eye(4)
        self.base[:3, 3] = np.asarray(load_kinematic_model(self.model).model.jointPlacements[1].translation)
        super().attach(scheduler, world)

    def setup(self, scheduler):
        self.dt = scheduler.elements[self.links[0][0]].instance.period_us * 1e-6

    def _in_gripper_frame(self, value):
        from easpec.runtime.ops.kinematics import forward_kinematics, load_kinematic_model

        pose = forward_kinematics(load_kinematic_model(self.model), self.drive.joint_positions())
        d = self.displacement if self.displacement is not None else self.world_velocity(pose, self.base) * self.dt
        return _increment(pose[:3, :3].T @ d)


def _reach_out_and_up(pose: np.ndarray, base: np.ndarray) -> np.ndarray:
    """0.25 m/s along the arm's reach (horizontally away from its base) and up, in frame 0."""
    out = pose[:3, 3] - base[:3, 3]
    out[2] = 0.0
    n = float(np.linalg.norm(out))
    out = out / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
    return 0.25 * (out + np.array([0.0, 0.0, 1.0])) / math.sqrt(2.0)


class SingularPose(DriveEffector):
    """An increment from the arm's current pose to the singular configuration the world file
    names ([faults] singular: some joints set, the others kept), through the world's kinematic
    model of that arm: a pose whose only nearby solution is singular and outside the joint ranges."""

    def __init__(self, text, window) -> None:
        super().__init__(text, window, increment=np.eye(4))
        self.replace = self._singular
        self.world = None

    def attach(self, scheduler, world):
        d = world.description
        if not d.faults.singular:
            raise FaultSyntaxError(f"fault {self.text!r}: {d.path} [faults] names no singular pose")
        drive = next((dr for dr in world.drives.values() if set(d.faults.singular) <= set(dr.joint_names)), None)
        model = next((k for k in d.kinematics.values() if drive is not None and k.joints == drive.joint_names), None)
        if model is None:
            raise FaultSyntaxError(f"fault {self.text!r}: {d.path}: no joint drive with a [kinematics] model has "
                                   f"the joints {sorted(d.faults.singular)}")
        self.world, self.drive, self.model = world, drive, model.name
        super().attach(scheduler, world)

    def _singular(self, value):
        from easpec.runtime import se3
        from easpec.runtime.ops.kinematics import forward_kinematics, load_kinematic_model

        model = load_kinematic_model(self.model)
        theta = self.drive.joint_positions()
        singular = theta.copy()
        for joint, q in self.world.description.faults.singular.items():
            singular[self.drive.joint_names.index(joint)] = q
        out = se3.inverse(forward_kinematics(model, theta)) @ forward_kinematics(model, singular)
        out.setflags(write=False)
        return out


# ---------------------------------------------------------------------------------------------
# the motor commands
# ---------------------------------------------------------------------------------------------
class CommandLog:
    """Every motor command written to a joint drive, with the time it was written, checked against
    the limits implied by the world (gear * joint range + encoder offset)."""

    def __init__(self, world, drive: str, tolerance: float = 1e-6) -> None:
        d = world.drives[drive]
        self.lower, self.upper, self.n = d.motor_lower, d.motor_upper, d.n
        self.tolerance = tolerance
        self.times: list[float] = []
        self.commands: list[np.ndarray] = []

    def wrap(self, device, world):
        def write(value):
            self.times.append(world.time)
            self.commands.append(np.array(value, dtype=np.float64, copy=True).reshape(-1))
            device.write(value)
        return _Proxy(device, write=write)

    def array(self) -> np.ndarray:
        return np.array(self.commands).reshape(-1, self.n) if self.commands else np.zeros((0, self.n))

    def summary(self) -> dict:
        m = self.array()
        finite = np.all(np.isfinite(m), axis=1)
        with np.errstate(invalid="ignore"):
            outside = np.any((m < self.lower - self.tolerance) | (m > self.upper + self.tolerance), axis=1)
            margin = np.minimum(m - self.lower, self.upper - m)
        return {"count": len(m), "non_finite": int(np.sum(~finite)),
                "out_of_limits": int(np.sum(outside & finite)),
                "min_margin": float(np.min(margin[finite])) if np.any(finite) else None}


# ---------------------------------------------------------------------------------------------
# the plan: the run_experiment hook
# ---------------------------------------------------------------------------------------------
class FaultPlan:
    """Faults injected into one run: ``run_experiment(..., faults=FaultPlan([...]))``.

    Call order (run_experiment): ``plan(world, devices)`` wraps the devices (and the arm's in a
    :class:`CommandLog`, outermost: it records what the virtual effector sent);
    ``plan.attach(scheduler, world)`` hooks into the scheduler's transport and readiness;
    ``plan.advance(world, t)`` before the world moves to each event time t (seconds)."""

    def __init__(self, faults: Iterable[Fault | str] = (), seed: int = 0) -> None:
        self.faults: list[Fault] = [parse_fault(f, seed + i) if isinstance(f, str) else f
                                    for i, f in enumerate(faults)]
        self.log: CommandLog | None = None

    def __call__(self, world, devices: dict) -> dict:
        out = {}
        for name, device in devices.items():
            for f in self.faults:
                device = f.wrap_device(name, device, world)
            if name in world.drives and self.log is None:  # the first drive's commands are checked
                self.log = CommandLog(world, name)
                device = self.log.wrap(device, world)
            out[name] = device
        return out

    def check(self, agent) -> None:
        """Raise FaultSyntaxError if a fault names a buffer or element the agent does not have."""
        for f in self.faults:
            if hasattr(f, "resolve"):
                f.resolve(agent)

    def attach(self, scheduler, world) -> None:
        for f in self.faults:
            f.attach(scheduler, world)
        link = [f for f in self.faults if isinstance(f, (LinkFault, Freeze))]
        if link:
            def after_transport(sched) -> None:
                for f in link:
                    f.after_transport(sched)
            scheduler.add_after_transport(after_transport)
        frozen = [f for f in self.faults if isinstance(f, Freeze)]
        if frozen:
            def not_frozen(sched, element) -> bool:
                # evaluate every freeze (each counts the steps it skipped)
                return not any([f.skip(sched, element) for f in frozen])
            scheduler.add_run_condition(not_frozen)

    def advance(self, world, t: float) -> None:
        for f in self.faults:
            f.advance(world, t)

    def summary(self) -> dict:
        return {"injected": {f.text: f.injected for f in self.faults},
                "targets": {f.text: f.targets() for f in self.faults if isinstance(f, LinkFault)},
                "motor_commands": self.log.summary() if self.log is not None else None}


# ---------------------------------------------------------------------------------------------
# the fault names
# ---------------------------------------------------------------------------------------------
def parse_fault(text: str, seed: int = 0) -> Fault:
    """A fault from its text (see :data:`FAULT_HELP`); ``seed`` for the random ones. An error
    names the fault as given."""
    try:
        return _parse_fault(text, seed)
    except FaultSyntaxError as exc:
        if str(exc).startswith(("fault ", "unknown fault ")):
            raise
        raise FaultSyntaxError(f"fault {text!r}: {exc}") from None


@dataclass(frozen=True)
class _FaultSyntax:
    """How a fault is written (``usage``, with ``fewest`` to ``most`` arguments after its name)
    and what builds it: ``make(text, name, args, seed)``."""

    usage: str
    fewest: int
    most: int
    make: Callable[[str, str, list[str], int], Fault]


def _opt_window(args: list[str], i: int) -> tuple[float, float]:
    return _window(args[i]) if len(args) > i else (0.0, math.inf)


def _bad_increment() -> np.ndarray:
    bad = np.eye(4)
    bad[:3, :3] *= 1.5
    bad.setflags(write=False)
    return bad


def _fill(name: str) -> float:
    return math.nan if name.startswith("nan") else math.inf


def _non_finite_input(text: str, name: str, args: list[str]) -> Fault:
    fill = _fill(name)
    return ReplaceInput(text, _window(args[1]), (args[0],), lambda v: non_finite_like(v, fill))


#: every fault by name, in the order FAULT_HELP lists them (a buffer name never contains ':')
_FAULTS: dict[str, _FaultSyntax] = {
    "drop": _FaultSyntax("drop:P[:WINDOW]", 1, 2, lambda t, n, a, seed: DropFrames(
        t, _real(a[0], "a probability", 0.0, 1.0), _opt_window(a, 1), seed)),
    "burst": _FaultSyntax("burst:WINDOW", 1, 1, lambda t, n, a, seed: DropFrames(t, 1.0, _window(a[0]), seed)),
    "blind": _FaultSyntax("blind:CAMERA:WINDOW", 2, 2, lambda t, n, a, seed: Blind(t, a[0], _window(a[1]))),
    "noise": _FaultSyntax("noise:SIGMA[:WINDOW]", 1, 2, lambda t, n, a, seed: ImageNoise(
        t, _real(a[0], "a standard deviation in grey levels", 0.0, 255.0), _opt_window(a, 1), seed)),
    "speckle": _FaultSyntax("speckle:P[:WINDOW]", 1, 2, lambda t, n, a, seed: Speckle(
        t, _real(a[0], "a fraction of pixels", 0.0, 1.0), _opt_window(a, 1), seed)),
    "nan-camera": _FaultSyntax("nan-camera:WINDOW", 1, 1,
                               lambda t, n, a, seed: NonFiniteIntrinsics(t, _window(a[0]))),
    "occlude": _FaultSyntax("occlude:WINDOW", 1, 1, lambda t, n, a, seed: Occlude(t, _window(a[0]))),
    "out-of-view": _FaultSyntax("out-of-view:WINDOW[:DX,DY,DZ]", 1, 2, lambda t, n, a, seed: MoveBall(
        t, _window(a[0]), _vec(a[1]) if len(a) > 1 else np.array([2.0, 0.0, 0.0]), keep=False)),
    "runaway": _FaultSyntax("runaway:WINDOW[:DX,DY,DZ]", 1, 2, lambda t, n, a, seed: MoveBall(
        t, _window(a[0]), _vec(a[1]) if len(a) > 1 else np.array([0.0, 0.5, 0.0]), keep=True)),
    "decoy": _FaultSyntax("decoy:WINDOW[:R[:DX,DY,DZ]]", 1, 3, lambda t, n, a, seed: Decoy(
        t, _window(a[0]), _real(a[1], "a radius", 1e-4, 1.0) if len(a) > 1 else 0.015,
        offset=_vec(a[2]) if len(a) > 2 else np.array([0.09, 0.0, 0.0]))),
    "decoy-at": _FaultSyntax("decoy-at:WINDOW:X,Y,Z[:R]", 2, 3, lambda t, n, a, seed: Decoy(
        t, _window(a[0]), _real(a[2], "a radius", 1e-4, 1.0) if len(a) > 2 else 0.03, position=_vec(a[1]))),
    **{name: _FaultSyntax(f"{name}:WINDOW", 1, 1, lambda t, n, a, seed: EncoderFault(t, _window(a[0]), _fill(n)))
       for name in ("nan-encoders", "inf-encoders")},
    "stale-encoders": _FaultSyntax("stale-encoders:WINDOW", 1, 1, lambda t, n, a, seed: StaleInput(
        t, _window(a[0]), route=ROUTES[n])),
    **{name: _FaultSyntax(f"{name}:WINDOW", 1, 1, lambda t, n, a, seed: ReplaceInput(
        t, _window(a[0]), (), lambda v: non_finite_like(v, math.nan), route=ROUTES[n]))
       for name in ("nan-target", "nan-pose", "nan-increment")},
    **{name: _FaultSyntax(f"{name}:ELEMENT.BUFFER:WINDOW", 2, 2, lambda t, n, a, seed: _non_finite_input(t, n, a))
       for name in ("nan", "inf")},
    "stale": _FaultSyntax("stale:ELEMENT.BUFFER:WINDOW", 2, 2, lambda t, n, a, seed: StaleInput(
        t, _window(a[1]), (a[0],))),
    "freeze": _FaultSyntax("freeze:ELEMENT:WINDOW", 2, 2, lambda t, n, a, seed: Freeze(t, _window(a[1]), a[0])),
    "unreachable": _FaultSyntax("unreachable:WINDOW", 1, 1, lambda t, n, a, seed: WorldMotion(
        t, _window(a[0]), displacement=np.array([0.0, 0.0, 2.0]))),
    "singular": _FaultSyntax("singular:WINDOW", 1, 1, lambda t, n, a, seed: SingularPose(t, _window(a[0]))),
    "stretch": _FaultSyntax("stretch:WINDOW", 1, 1, lambda t, n, a, seed: WorldMotion(
        t, _window(a[0]), velocity=_reach_out_and_up)),
    "joint-limit": _FaultSyntax("joint-limit:WINDOW", 1, 1, lambda t, n, a, seed: DriveEffector(
        t, _window(a[0]), velocity=np.zeros(3), angular=np.array([0.0, 0.0, 3.0]))),
    "bad-increment": _FaultSyntax("bad-increment:WINDOW", 1, 1, lambda t, n, a, seed: DriveEffector(
        t, _window(a[0]), increment=_bad_increment())),
    "push": _FaultSyntax("push:WINDOW:VX,VY,VZ[:WX,WY,WZ]", 2, 3, lambda t, n, a, seed: DriveEffector(
        t, _window(a[0]), velocity=_vec(a[1]), angular=_vec(a[2]) if len(a) > 2 else None)),
}


def _parse_fault(text: str, seed: int = 0) -> Fault:
    name, _, rest = text.strip().partition(":")
    args = rest.split(":") if rest else []
    syntax = _FAULTS.get(name)
    if syntax is None:
        raise FaultSyntaxError(f"unknown fault {name!r} in {text!r}; known: {', '.join(FAULT_NAMES)}")
    if not syntax.fewest <= len(args) <= syntax.most:
        raise FaultSyntaxError(f"fault {text!r}: usage {syntax.usage}")
    return syntax.make(text, name, args, seed)


FAULT_NAMES = tuple(_FAULTS)
