"""World description files: the hardware a spec's `device` names bind to, as data (the way
ros2_control describes hardware), read with :mod:`tomllib`. The format is documented in
docs/worlds.md; this module only parses and validates the file's own structure. Names inside the
MJCF are checked when :class:`~easpec.runtime.world.scene.World` loads the model, and the spec's
side (devices, vector sizes, calibration) when the harness binds an agent to the world.
"""
from __future__ import annotations

import math
import pathlib
import tomllib
from dataclasses import dataclass, field
from typing import Any, Mapping, TypeVar

_T = TypeVar("_T")

__all__ = ["WorldError", "WorldDescription", "load_world"]

FORMAT = 1
SERVO_MODELS = ("stream", "position")
MACHINE_LAWS = {"raised_cosine": ("amplitude", "frequency")}
METRIC_KINDS = ("tracking", "waypoints")


class WorldError(ValueError):
    """A world file that cannot be right; the message names the file and the key."""


@dataclass(frozen=True)
class JointDriveSpec:
    """A real effector's hardware: joints driven by position actuators through a transmission,
    read as encoder (motor shaft) positions ``m = gear * q + offset``."""

    name: str
    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    offset: tuple[float, ...]
    servo: str
    initial: tuple[float, ...]


@dataclass(frozen=True)
class CameraSpec:
    name: str
    camera: str
    width: int
    height: int


@dataclass(frozen=True)
class SensorSpec:
    name: str
    sensors: tuple[str, ...]


@dataclass(frozen=True)
class KinematicsSpec:
    """What ``load_kinematic_model(name)`` loads: the robot's own subtree of the MJCF."""

    name: str
    root: str
    joints: tuple[str, ...]
    frame: str


@dataclass(frozen=True)
class MachineSpec:
    """A scripted machine (no agent drives it): a joint moved along a law of time."""

    name: str
    law: str
    joint: str
    actuator: str
    parameters: Mapping[str, float]


@dataclass(frozen=True)
class TruthSpec:
    """A ground-truth quantity traced from the simulation: a point (geom or body centre), a pose
    (site or body frame) or a scalar (joint position)."""

    name: str
    kind: str  # geom | body | site | joint
    target: str

    @property
    def shape(self) -> str:
        return {"geom": "point", "body": "pose", "site": "pose", "joint": "scalar"}[self.kind]


@dataclass(frozen=True)
class MetricSpec:
    behaviour: str
    kind: str
    follower: str
    target: str | None = None
    offset: str | None = None  # ELEMENT.FIELD: desired pose of the target in the follower
    trajectory: str | None = None
    index: str | None = None


@dataclass(frozen=True)
class FaultTargets:
    target: str | None = None
    decoy: str | None = None
    singular: Mapping[str, float] = field(default_factory=dict)  # joint -> position: a singular pose


@dataclass(frozen=True)
class CalibrationSpec:
    spec: str  # ELEMENT.FIELD
    world: str  # devices.NAME.QUANTITY | cameras.NAME.pose | cameras.NAME.pose_in.SITE | bodies.NAME.pose
    tolerance: float
    #: for a pose of the world: the spec's frames it is between, (reference, frame): the world's
    #: pose is the spec's T[reference <- frame] (``frames = "0 <- C"``)
    frames: tuple[str, str] | None = None


#: the metric table a behaviour without one of its own is measured by, and the name of no metric
DEFAULT_METRIC, NO_METRIC = "default", "none"


@dataclass(frozen=True)
class WorldDescription:
    path: pathlib.Path
    name: str
    mjcf: pathlib.Path
    drives: Mapping[str, JointDriveSpec] = field(default_factory=dict)
    cameras: Mapping[str, CameraSpec] = field(default_factory=dict)
    sensors: Mapping[str, SensorSpec] = field(default_factory=dict)
    kinematics: Mapping[str, KinematicsSpec] = field(default_factory=dict)
    machines: Mapping[str, MachineSpec] = field(default_factory=dict)
    truth: Mapping[str, TruthSpec] = field(default_factory=dict)
    metrics: Mapping[str, MetricSpec] = field(default_factory=dict)
    faults: FaultTargets = FaultTargets()
    calibration: tuple[CalibrationSpec, ...] = ()

    @property
    def devices(self) -> tuple[str, ...]:
        return tuple(self.drives) + tuple(self.cameras) + tuple(self.sensors)

    def error(self, key: str, message: str) -> WorldError:
        return WorldError(f"{self.path}: [{key}] {message}")

    def metric_for(self, behaviour: str, chosen: str | None = None) -> MetricSpec | None:
        """What a run of ``behaviour`` measures: the table ``chosen`` names (``spec-run --metric``;
        "none": nothing), else the behaviour's own ``[metrics.BEHAVIOUR]``, else the world's
        ``[metrics.default]``, which fits any behaviour that tracks what it names (None: no table
        applies). A table's ``behaviour`` field is its name."""
        if chosen is not None:
            if chosen == NO_METRIC:
                return None
            if chosen not in self.metrics:
                raise WorldError(f"{self.path}: no [metrics.{chosen}] (it has: "
                                 f"{', '.join(sorted(self.metrics)) or 'none'}; or --metric {NO_METRIC})")
            return self.metrics[chosen]
        return self.metrics.get(behaviour, self.metrics.get(DEFAULT_METRIC))


class _Table:
    """One TOML table being read: every access names its key in errors; unknown keys are errors."""

    def __init__(self, path: pathlib.Path, key: str, data: Any) -> None:
        if not isinstance(data, dict):
            raise WorldError(f"{path}: [{key}] must be a table")
        self.path, self.key, self.data = path, key, data
        self.used: set[str] = set()

    def fail(self, message: str, item: str | None = None) -> WorldError:
        where = f"{self.key}.{item}" if item else self.key
        return WorldError(f"{self.path}: [{where}] {message}")

    def get(self, item: str, kind: type | tuple, default: Any = ..., what: str = "") -> Any:
        self.used.add(item)
        if item not in self.data:
            if default is ...:
                raise self.fail(f"missing key {item!r}{' (' + what + ')' if what else ''}")
            return default
        value = self.data[item]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kinds) or isinstance(value, bool) and bool not in kinds:
            names = " or ".join(k.__name__ for k in kinds)
            raise self.fail(f"must be {names}, got {value!r}", item)
        return value

    def names(self, item: str, default: Any = ...) -> tuple[str, ...]:
        value = self.get(item, list, default)
        if value is default and default is not ...:
            return default
        if not value or not all(isinstance(v, str) and v for v in value):
            raise self.fail("must be a non-empty list of names", item)
        if len(set(value)) != len(value):
            raise self.fail(f"names repeated in {value}", item)
        return tuple(value)

    def numbers(self, item: str, default: Any = ..., length: int | None = None) -> tuple[float, ...]:
        value = self.get(item, list, default)
        if value is default and default is not ...:
            return default
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
            raise self.fail(f"must be a list of finite numbers, got {value!r}", item)
        if length is not None and len(value) != length:
            raise self.fail(f"must have {length} values (one per joint), got {len(value)}", item)
        return tuple(float(v) for v in value)

    def done(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise self.fail(f"unknown key{'s' if len(extra) > 1 else ''} {', '.join(map(repr, extra))}")

    def read(self, value: _T) -> _T:
        """``value``, built from this table, once no key of the table is left unread (:meth:`done`)."""
        self.done()
        return value


def _tables(top: _Table, item: str) -> dict[str, _Table]:
    section = top.get(item, dict, {})
    return {name: _Table(top.path, f"{item}.{name}", value) for name, value in section.items()}


def load_world(path: str | pathlib.Path) -> WorldDescription:
    """Read and validate a world file. No world is built in: a spec's world is the file it names
    (spec-run looks for ``world.toml`` beside the spec, harness/loader.py's find_world)."""
    path = pathlib.Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise WorldError(f"{path}: cannot read the world file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise WorldError(f"{path}: not a UTF-8 text file (byte {exc.start}): a world file is TOML") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise WorldError(f"{path}: not valid TOML: {exc}") from None
    top = _Table(path, "world", data)
    fmt = top.get("format", int, FORMAT)
    if fmt != FORMAT:
        raise top.fail(f"format {fmt} is not supported (this easpec reads format {FORMAT})", "format")
    name = top.get("name", str, path.stem)
    mjcf = (path.parent / top.get("mjcf", str, what="the MJCF scene, relative to this file")).resolve()
    if not mjcf.is_file():
        raise top.fail(f"no MJCF file {mjcf}", "mjcf")
    drives, cameras, sensors = _devices(top)
    kinematics = {model: t.read(KinematicsSpec(model, t.get("root", str), t.names("joints"), t.get("frame", str)))
                  for model, t in _tables(top, "kinematics").items()}
    machines = {mach: _machine(mach, t) for mach, t in _tables(top, "machines").items()}
    truth = {q: _truth(q, t) for q, t in _tables(top, "truth").items()}
    metrics = {behaviour: _metric(behaviour, t, truth) for behaviour, t in _tables(top, "metrics").items()}
    faults = _fault_targets(top, data, truth)
    calibration = []
    for i, entry in enumerate(top.get("calibration", list, [])):
        t = _Table(path, f"calibration #{i + 1}", entry)
        tolerance = t.get("tolerance", float, 1e-6)
        if not math.isfinite(tolerance) or tolerance < 0:
            raise t.fail(f"tolerance must be a finite number >= 0, got {tolerance}", "tolerance")
        frames = _frames(t)
        calibration.append(t.read(CalibrationSpec(t.get("spec", str), t.get("world", str), tolerance, frames)))
    top.done()
    clash = {d for d in drives if d in cameras or d in sensors} | {d for d in cameras if d in sensors}
    if clash:
        raise top.fail(f"device names used twice: {sorted(clash)}", "devices")
    return WorldDescription(path, name, mjcf, drives, cameras, sensors, kinematics, machines, truth,
                            metrics, faults, tuple(calibration))


def _frames(t: "_Table") -> tuple[str, str] | None:
    """``frames = "REFERENCE <- FRAME"`` of a [[calibration]] entry (None: not given)."""
    text = t.get("frames", str, None)
    if text is None:
        return None
    inner = text.strip()
    if inner.startswith("T[") and inner.endswith("]"):
        inner = inner[2:-1]
    reference, arrow, frame = (s.strip() for s in inner.partition("<-"))
    if not arrow or not reference or not frame or "<-" in frame:
        raise t.fail(f"frames must be written REFERENCE <- FRAME (the spec's frames of the pose, e.g. "
                     f"\"0 <- C\"), got {text!r}", "frames")
    return reference, frame


def _devices(top: "_Table") -> tuple[dict[str, JointDriveSpec], dict[str, CameraSpec], dict[str, SensorSpec]]:
    """[devices.NAME]: the joint drives, cameras and sensors, by device name."""
    drives: dict[str, JointDriveSpec] = {}
    cameras: dict[str, CameraSpec] = {}
    sensors: dict[str, SensorSpec] = {}
    for dev, t in _tables(top, "devices").items():
        kind = t.get("kind", str, what="joint_drive, camera or sensors")
        if kind == "joint_drive":
            drives[dev] = _joint_drive(dev, t)
        elif kind == "camera":
            width, height = t.get("width", int, 320), t.get("height", int, 240)
            if width <= 0 or height <= 0:
                raise t.fail(f"image size must be positive, got {width}x{height}")
            cameras[dev] = CameraSpec(dev, t.get("camera", str, dev), width, height)
        elif kind == "sensors":
            sensors[dev] = SensorSpec(dev, t.names("sensors"))
        else:
            raise t.fail(f"unknown device kind {kind!r}; one of joint_drive, camera, sensors", "kind")
        t.done()
    return drives, cameras, sensors


def _joint_drive(dev: str, t: "_Table") -> JointDriveSpec:
    joints = t.names("joints")
    actuators = t.names("actuators")
    if len(actuators) != len(joints):
        raise t.fail(f"{len(actuators)} actuators for {len(joints)} joints", "actuators")
    servo = t.get("servo", str, "stream")
    if servo not in SERVO_MODELS:
        raise t.fail(f"unknown servo model {servo!r}; one of {', '.join(SERVO_MODELS)}", "servo")
    return JointDriveSpec(dev, joints, actuators, t.numbers("offset", (0.0,) * len(joints), len(joints)), servo,
                          t.numbers("initial", (0.0,) * len(joints), len(joints)))


def _machine(mach: str, t: "_Table") -> MachineSpec:
    law = t.get("law", str)
    if law not in MACHINE_LAWS:
        raise t.fail(f"unknown law {law!r}; one of {', '.join(MACHINE_LAWS)}", "law")
    params = {p: t.get(p, float) for p in MACHINE_LAWS[law]}
    return t.read(MachineSpec(mach, law, t.get("joint", str), t.get("actuator", str), params))


def _truth(q: str, t: "_Table") -> TruthSpec:
    given = [k for k in ("geom", "body", "site", "joint") if k in t.data]
    if len(given) != 1:
        raise t.fail("needs exactly one of geom, body, site, joint")
    return t.read(TruthSpec(q, given[0], t.get(given[0], str)))


def _metric(behaviour: str, t: "_Table", truth: Mapping[str, TruthSpec]) -> MetricSpec:
    kind = t.get("kind", str)
    if kind not in METRIC_KINDS:
        raise t.fail(f"unknown metric kind {kind!r}; one of {', '.join(METRIC_KINDS)}", "kind")
    follower = t.get("follower", str)
    if kind == "tracking":
        m = MetricSpec(behaviour, kind, follower, target=t.get("target", str), offset=t.get("offset", str, None))
    else:
        m = MetricSpec(behaviour, kind, follower, trajectory=t.get("trajectory", str), index=t.get("index", str))
    for item in ("follower", "target"):
        ref = getattr(m, item)
        if ref is not None and ref not in truth:
            raise t.fail(f"{ref!r} is not a [truth] quantity (known: {', '.join(truth) or 'none'})", item)
    if truth[m.follower].shape != "pose":
        raise t.fail(f"the follower {m.follower!r} must be a pose (a site or body)", "follower")
    if m.target is not None and truth[m.target].shape == "scalar":
        raise t.fail(f"the target {m.target!r} must be a point or pose", "target")
    return t.read(m)


def _fault_targets(top: "_Table", data: Mapping[str, Any], truth: Mapping[str, TruthSpec]) -> FaultTargets:
    top.used.add("faults")
    if "faults" not in data:
        return FaultTargets()
    t = _Table(top.path, "faults", data["faults"])
    target = t.get("target", str, None)
    if target is not None and (target not in truth or truth[target].kind != "geom"):
        raise t.fail(f"{target!r} must be a [truth] quantity given by a geom", "target")
    singular = t.get("singular", dict, {})
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in singular.values()):
        raise t.fail("must map joint names to positions", "singular")
    return t.read(FaultTargets(target, t.get("decoy", str, None), {j: float(v) for j, v in singular.items()}))
