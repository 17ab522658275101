"""Binding a compiled agent to a world, and every check that can be made before the first step:
the spec's devices exist in the world with the right kind and size, memory fields named by the
world file exist with a fitting type, and the calibration entries agree (spec value vs world
value). The one place that knows both sides; it knows no particular spec or world."""
from __future__ import annotations

import ast
import inspect
import math
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Mapping

import numpy as np

from easpec.runtime import se3
from easpec.runtime import value_types as rtypes
from easpec.runtime.agent import AgentDefinition, ElementInstance
from easpec.runtime.world.description import MetricSpec, WorldDescription, WorldError


class BindingError(ValueError):
    """The agent and the world do not fit; the message names both sides."""


@dataclass(frozen=True)
class FieldRef:
    """A memory field named ``ELEMENT.FIELD`` in a world file or on the command line."""

    text: str
    element: str  # slot
    field: str  # slot
    type: rtypes.RuntimeType


def _element(agent: AgentDefinition, name: str, where: str) -> ElementInstance:
    try:
        return agent.element(name)
    except KeyError:
        raise BindingError(f"{where}: the agent {agent.name} has no element {name!r} (it has: "
                           f"{', '.join(e.symbol for e in agent.elements)})") from None


def _canonical(symbol: str) -> str:
    return symbol.replace("\\varepsilon", "\\epsilon").replace("\\vartheta", "\\theta").replace(" ", "")


def memory_field(agent: AgentDefinition, text: str, where: str) -> FieldRef:
    """Resolve ``ELEMENT.FIELD`` (symbols as written in the spec, e.g. ``c_1.^E_O T_d``)."""
    element, dot, name = text.partition(".")
    if not dot or not name.strip():
        raise BindingError(f"{where}: {text!r} must be ELEMENT.FIELD, e.g. ELEMENT.FIELD=1")
    inst = _element(agent, element.strip(), where)
    name = name.strip()
    memory = inst.definition.memory
    symbols = dict(inst.memory_symbols)
    for slot in memory:
        if name == slot or _canonical(name) == _canonical(symbols.get(slot, slot)):
            return FieldRef(text, inst.slot, slot, memory[slot])
    raise BindingError(f"{where}: {inst.symbol} has no memory field {name!r} (it has: "
                       f"{', '.join(symbols.get(s, s) for s in memory) or 'none'})")


def _base(t: rtypes.RuntimeType) -> rtypes.RuntimeType:
    return t.inner if isinstance(t, rtypes.OptionalType) else t


# ---------------------------------------------------------------------------------------------
# --set ELEMENT.FIELD=VALUE
# ---------------------------------------------------------------------------------------------
def evaluate_value(module: ModuleType, ref: FieldRef, text: str, where: str) -> Any:
    """A value for a memory field, written as in the spec: numbers, lists ``[...]``, ``none``,
    and calls of the spec's operations with such arguments (``pose(0, 0, 0.3, 0, 0, 0)``).
    Nothing else is evaluated; the value is checked against the field's declared type."""
    source = text.strip().replace("none", "None")
    try:
        tree = ast.parse(source, mode="eval")
    except SyntaxError:
        raise BindingError(f"{where}: cannot read the value {text!r}") from None

    def value(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant) and (node.value is None or isinstance(node.value, (int, float))) \
                and not isinstance(node.value, bool):
            if isinstance(node.value, float) and not math.isfinite(node.value):
                written = ast.get_source_segment(source, node) or ast.unparse(node)
                raise BindingError(f"{where}: {written} is not a finite number")
            return node.value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = value(node.operand)
            if isinstance(v, (int, float)):
                return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, (ast.List, ast.Tuple)):
            return [value(e) for e in node.elts]
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and not node.keywords:
            op = getattr(module, "op_" + node.func.id, None)
            if not callable(op):
                raise BindingError(f"{where}: {node.func.id!r} is not an operation of the spec")
            return _call(op, node.func.id, [value(a) for a in node.args], where)
        raise BindingError(f"{where}: {ast.unparse(node)!r} is not a number, list, none or operation call")

    return _coerce(value(tree.body), ref, where)


def _call(op: Any, name: str, args: list, where: str) -> Any:
    """An operation called with the arguments as written: a wrong count, or an operation that
    refuses them, is said with the option, not as a traceback."""
    try:
        params = list(inspect.signature(op).parameters.values())
    except (TypeError, ValueError):
        params = None
    if params is not None and not any(p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) for p in params):
        required = [p for p in params if p.default is p.empty]
        if not len(required) <= len(args) <= len(params):
            count = str(len(params)) if len(required) == len(params) else f"{len(required)} to {len(params)}"
            raise BindingError(f"{where}: {name} takes {count} arguments ({', '.join(p.name for p in params)}), "
                               f"got {len(args)}")
    try:
        return op(*args)
    except Exception as exc:
        raise BindingError(f"{where}: {name}({', '.join(map(repr, args))}) failed: {type(exc).__name__}: {exc}") from None


def _coerce(v: Any, ref: FieldRef, where: str) -> Any:
    t = _base(ref.type)
    if v is None:
        if not isinstance(ref.type, rtypes.OptionalType):
            raise BindingError(f"{where}: {ref.text} is {ref.type}, not optional: it cannot be none")
        return None
    if isinstance(t, rtypes.Array) and isinstance(v, list):
        v = np.asarray(v, dtype=np.float64)
    elif isinstance(t, rtypes.TrajectoryType) and isinstance(v, list):
        v = tuple(v)
    elif isinstance(t, rtypes.Scalar) and isinstance(v, (int, float)):
        v = float(v) if t.name == "real" else v
    try:
        ref.type.check(v, ref.text)
    except rtypes.BufferTypeError as exc:
        raise BindingError(f"{where}: {exc}") from None
    return v


def parse_settings(module: ModuleType, settings: list[str]) -> dict[str, dict[str, Any]]:
    """``--set`` options -> memory overrides for the scheduler (element slot -> field slot -> value)."""
    out: dict[str, dict[str, Any]] = {}
    for s in settings:
        target, eq, text = s.partition("=")
        where = f"--set {s!r}"
        if not eq:
            raise BindingError(f"{where}: expected ELEMENT.FIELD=VALUE")
        ref = memory_field(module.AGENT, target, where)
        out.setdefault(ref.element, {})[ref.field] = evaluate_value(module, ref, text, where)
    return out


# ---------------------------------------------------------------------------------------------
# the binding
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Binding:
    agent: AgentDefinition
    world: WorldDescription
    command_periods: Mapping[str, float]  # joint-drive device -> period (s) of its real effector
    metric: MetricSpec | None
    offset: FieldRef | None
    trajectory: FieldRef | None
    index: FieldRef | None


def bind(agent: AgentDefinition, world: WorldDescription, behaviour: str, metric_table: str | None = None) -> Binding:
    """Check that ``agent`` fits ``world`` (before any simulation is built); ``metric_table`` names
    the world's metric table the run reports (None: the behaviour's own, else the default)."""
    spec = agent.source
    periods: dict[str, float] = {}
    for inst in agent.elements:
        if not inst.is_device:
            continue
        dev = inst.device
        kind = inst.definition.kind
        if dev not in world.devices:
            raise BindingError(f"{spec}: {inst.symbol} is bound to device {dev!r}, which the world {world.path} "
                               f"does not provide (it has: {', '.join(world.devices) or 'none'})")
        if kind == "real_effector":
            if dev not in world.drives:
                raise BindingError(f"{spec}: {inst.symbol} is a real effector, but {dev!r} in {world.path} is "
                                   f"not a joint_drive")
            n = len(world.drives[dev].joints)
            for slot, t in {**inst.definition.inputs, **inst.definition.outputs}.items():
                t = _base(t)
                if isinstance(t, rtypes.Array) and t.dims != (n,):
                    raise BindingError(
                        f"{spec}: {inst.symbol}'s buffer {inst.buffers.get(slot, slot)} is {t}, but device "
                        f"{dev!r} in {world.path} drives {n} joints ({', '.join(world.drives[dev].joints)})")
            periods[dev] = inst.period_us * 1e-6
        elif dev in world.drives:
            raise BindingError(f"{spec}: {inst.symbol} is a real receptor, but {dev!r} in {world.path} is a "
                               f"joint_drive")
        else:
            for slot, t in inst.definition.outputs.items():
                base = _base(t)
                camera = isinstance(base, rtypes.RecordType) and "image" in dict(base.fields)
                if dev in world.cameras and not camera:
                    raise BindingError(f"{spec}: {inst.symbol}'s buffer {inst.buffers.get(slot, slot)} is {t}, but "
                                       f"device {dev!r} in {world.path} is a camera, which reads a record "
                                       f"{{image, K}}")
                if dev in world.sensors and not (isinstance(base, rtypes.Array) and base.kind == "vector"):
                    raise BindingError(f"{spec}: {inst.symbol}'s buffer {inst.buffers.get(slot, slot)} is {t}, but "
                                       f"device {dev!r} in {world.path} is a sensors device, which reads a vector")
    try:
        metric = world.metric_for(behaviour, metric_table)
    except WorldError as exc:
        raise BindingError(f"--metric: {exc}") from None
    where = f"{world.path}: [metrics.{metric.behaviour if metric is not None else behaviour}]"
    offset = trajectory = index = None
    if metric is not None:
        if metric.offset is not None:
            offset = memory_field(agent, metric.offset, where + " offset")
            if not isinstance(_base(offset.type), rtypes.TransformType):
                raise BindingError(f"{where} offset: {metric.offset} is {offset.type}, not a transform T[A <- B]")
        if metric.kind == "waypoints" and metric.trajectory is not None and metric.index is not None:
            trajectory = memory_field(agent, metric.trajectory, where + " trajectory")
            index = memory_field(agent, metric.index, where + " index")
            if not isinstance(_base(trajectory.type), rtypes.TrajectoryType):
                raise BindingError(f"{where} trajectory: {metric.trajectory} is {trajectory.type}, not a trajectory")
            if _base(index.type) != rtypes.Scalar("int"):
                raise BindingError(f"{where} index: {metric.index} is {index.type}, not an int (the waypoint "
                                   "the follower is heading for)")
    return Binding(agent, world, periods, metric, offset, trajectory, index)


def world_quantity(world_sim, key: str, where: str) -> np.ndarray:
    """A quantity of the simulated world named in a [[calibration]] entry."""
    parts = key.split(".")
    d = world_sim.description
    if len(parts) == 3 and parts[0] == "devices" and parts[1] in world_sim.drives:
        drive = world_sim.drives[parts[1]]
        if parts[2] in ("gear", "offset", "joint_lower", "joint_upper"):
            return np.asarray(getattr(drive, parts[2]), dtype=np.float64)
        if parts[2] == "initial":
            return drive.joint_positions()
    if len(parts) >= 3 and parts[0] == "cameras" and parts[1] in world_sim.cameras:
        cam = world_sim.cameras[parts[1]].pose_cv()
        if len(parts) == 3 and parts[2] == "pose":
            return cam
        if len(parts) == 4 and parts[2] == "pose_in":
            return se3.inverse(world_sim.site_pose(parts[3])) @ cam
    if len(parts) == 3 and parts[0] == "bodies" and parts[2] == "pose":
        try:
            return world_sim.body_pose(parts[1])
        except WorldError as exc:
            raise BindingError(f"{where}: {exc}") from None
    raise BindingError(f"{where}: world = {key!r} is not a world quantity (devices.DRIVE.gear|offset|initial, "
                       f"cameras.CAMERA.pose, cameras.CAMERA.pose_in.SITE, bodies.BODY.pose; {d.path})")


def _is_pose(key: str) -> bool:
    parts = key.split(".")
    return parts[-1] == "pose" or (len(parts) == 4 and parts[2] == "pose_in")


def _in_declared_direction(ref: FieldRef, c, world_value: np.ndarray, where: str) -> np.ndarray:
    """The world's pose as the spec's field declares it: the world file says between which of
    the spec's frames it is (``frames``), and a field declared the other way holds its inverse.
    Numbers alone cannot tell a pose from its inverse: a calibration written backwards would pass."""
    if not _is_pose(c.world):
        return world_value
    declared = _base(ref.type)
    if not isinstance(declared, rtypes.TransformType):
        raise BindingError(f"{where}: world {c.world} is a pose, but spec {c.spec} is {ref.type}")
    if c.frames is None:
        raise BindingError(f"{where}: world {c.world} is a pose: say between which of the spec's frames it is, "
                           f"frames = \"REFERENCE <- FRAME\" (spec {c.spec} is declared "
                           f"{declared}: frames = \"{declared.reference} <- {declared.frame}\" if the world's pose "
                           f"is that one)")
    if (declared.reference, declared.frame) == c.frames:
        return world_value
    if (declared.frame, declared.reference) == c.frames:
        return se3.inverse(world_value)
    raise BindingError(f"{where}: world {c.world} is T[{c.frames[0]} <- {c.frames[1]}] in the spec's frames, but "
                       f"spec {c.spec} is declared {declared}: not between those frames")


def check_calibration(world_sim, agent: AgentDefinition, memory: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Every [[calibration]] entry: the spec's value (initial memory, after --set) against the
    world's. Returns the checks made; raises BindingError on the first mismatch."""
    d = world_sim.description
    done = []
    for i, c in enumerate(d.calibration):
        where = f"{d.path}: [[calibration]] #{i + 1}"
        ref = memory_field(agent, c.spec, where + " spec")
        spec_value = memory.get(ref.element, {}).get(ref.field)
        world_value = _in_declared_direction(ref, c, world_quantity(world_sim, c.world, where), where)
        a = np.asarray(spec_value, dtype=np.float64) if spec_value is not None else None
        if a is None or a.shape != world_value.shape:
            raise BindingError(f"{where}: spec {c.spec} = {None if a is None else a.tolist()} and world {c.world} "
                               f"= {np.round(world_value, 6).tolist()} have different shapes")
        diff = float(np.max(np.abs(a - world_value))) if a.size else 0.0
        if not math.isfinite(diff) or diff > c.tolerance:
            raise BindingError(
                f"{where}: spec {c.spec} = {np.round(a, 6).tolist()} but world {c.world} = "
                f"{np.round(world_value, 6).tolist()} (largest difference {diff:.3g} > tolerance {c.tolerance:g}); "
                f"change the spec or the world so that they agree")
        done.append(f"{c.spec} == {c.world}")
    return done
