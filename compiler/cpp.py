"""The C++ target (``spec-compile --target cpp``): the fused steps of an agent's elements as C++
on the native operations (native/include/easpec/ops.hpp, the bit-for-bit twins of the Python
ones), one function per element definition and step, each line with its ``// spec/FILE:LINE``.

The same lowering as the Python target's (fuse.py: one step, shared values computed once, every
value on its own spec line) written in another language, in two layers. The steps are plain C++:
each element definition is a struct with its ``Inputs``, ``Outputs``, ``Memory`` and ``Times``
(fields named by slot, typed by :func:`cpp_type`), and each step a static member
``Outputs step(const Inputs& x, const Memory& m, Memory& n, const Times& t, gen::Fallbacks&)``:
it reads the inputs and memory at instant i (``x``, ``m``), writes the memory for i+1 (``n``) and
returns the outputs, never reading what it wrote; its ``??`` fallbacks are reported by site, and
the step's times (``now``, ``new``, ``age``, ``origin``, ``at``) come from ``t``. Beside them, a
thin nanobind adapter per step (what ``spec-run --target cpp`` calls) reads the scheduler's
records and step context into those structs, counts the fallbacks in the context and hands the
outputs and memory writes back as the Python step does; asked to (a mask of the definition's
invariants, ``cpp_invariants.py``), it also evaluates the invariants the monitor requires of the
step, on its structs, and leaves the verdicts for the monitor to count (``harness/native.py``).
The C++ host (``cpp_host.py``) runs the same steps with no Python. An element is covered when everything its step computes has
a C++ twin; the others (the virtual receptors: their work is OpenCV's, native already) stay
Python, and the module says which and why (``COVERAGE``, per kind of element; ``Coverage``, per
element definition and step). A task's guards are not part of any step: the scheduler evaluates
them (the generated Python guard methods) after the step, whichever language computed it, so a
task is covered when the behaviours it switches between are.

Frames are the checker's, and the C++ compiler's too: in a step's body every pose, position and
free vector whose frames are known is a typed value (easpec/frames.hpp: ``frames::T<A, B>``,
``P<A, O>``, ``V<A>`` over one tag type per spec frame, :class:`FrameTags`), its compositions the
typed ones, so a composition with mismatched frames does not compile; the structs, the ops and the
records keep the plain coordinates (``ops::Pose``, ``ops::Vec3``). This module emits text only; it
imports no native code.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterator, Mapping

from . import model
from . import spec_types as ty
from .fuse import Step, function_steps, fused_steps, step_table
from .source import Span

if TYPE_CHECKING:
    from .cpp_invariants import InvariantCode


class Unsupported(Exception):
    """Something a step computes that the C++ target does not cover (the reason)."""


#: the operations (by their Python binding, module:function) that have a C++ twin in ops.hpp
NATIVE_OPERATIONS = frozenset({
    "kinematics:motors_to_joints", "kinematics:joints_to_motors", "kinematics:forward_kinematics",
    "kinematics:inverse_kinematics", "motion:admissible_joints", "motion:realisable_increment",
    "motion:limit_to_workspace", "motion:tracking_increment", "motion:lead", "conditions:held_for",
    "conditions:finite", "conditions:finite_transform", "conditions:in_front", "conditions:length",
    "conditions:within_joint_limits", "conditions:translation_norm", "conditions:rotation_norm",
    "geometry:aligned", "geometry:waypoint", "geometry:next_waypoint", "geometry:moving_point",
    "estimation:tracked", "estimation:tracked_position", "estimation:tracked_velocity",
    "estimation:tracked_acceleration",
    "estimation:plane_scale", "estimation:averaged", "estimation:rescaled",
    "vision:select_ball_near", "vision:ball_position", "vision:no_plane",
    "scalar:cos", "scalar:sin", "scalar:component",
})
#: which elements each target computes, and why (docs/native.md, "The C++ target", has this table)
COVERAGE = (
    ("virtual effectors", ("python", "cpp"), "every step whose operations have C++ twins (all of spec/)"),
    ("control subsystems", ("python", "cpp"),
     "every behaviour's fused step whose operations have C++ twins (all of spec/); a task's guards are "
     "evaluated by the scheduler after the step (the generated Python guard methods), so a task runs "
     "its behaviours' C++ steps"),
    ("virtual receptors", ("python",),
     "their work is OpenCV's on images (classify_colour, segment, describe_segments), native already: "
     "a C++ step would only cross the image twice"),
    ("real effectors and receptors", ("python",), "devices: the world's (MuJoCo) or a driver's code"),
)
#: the language's primitives (rt.*) that have one
_PRIMITIVES = {"rt.compose": "ops::compose", "rt.inverse": "ops::inverse", "rt.transform_point": "ops::transform_point",
               "rt.rotate": "ops::rotate"}
_ARITHMETIC = {"rt.add": "add", "rt.sub": "sub", "rt.mul": "mul", "rt.div": "div"}
_COMPARISONS = {"rt.lt": "<", "rt.le": "<=", "rt.gt": ">", "rt.ge": ">=", "rt.eq": "==", "rt.ne": "!=",
                "rt.and": "&&", "rt.or": "||"}
#: primitives whose operands may be none as they are (an optional compares as Python's None does)
_TAKES_OPTIONAL = frozenset({"rt.eq", "rt.ne"})
_KINEMATIC_MODEL = "easpec.runtime.ops.kinematics:KinematicModel"


@dataclass(frozen=True)
class Coverage:
    """What the C++ target computes of one element definition: its steps (method names, as the
    Python target's) and, if not all, why not."""

    definition: str
    steps: tuple[str, ...]
    missing: tuple[tuple[str, str], ...]  # (step, reason)


class Records:
    """The record types of one translation unit: a C++ struct each (plain C++), and how each
    crosses to Python (``record_io``: read from a Python Record field by field, handed back as
    one), written apart so that a C++ host includes the structs without the adapter."""

    def __init__(self) -> None:
        self.structs: dict[ty.RecordT, str] = {}
        self.text: list[str] = []
        self.adapter: list[str] = []

    def struct(self, t: ty.RecordT) -> str:
        key = ty.RecordT(t.fields)
        name = self.structs.get(key)
        if name is not None:
            return name
        for field, _ in t.fields:
            if not field.isidentifier() or not field.isascii() or field in CPP_WORDS:
                raise Unsupported(f"the record field name {field}")
        members = [(field, cpp_type(ft, self)) for field, ft in t.fields]
        name = self.structs[key] = f"rec_{len(self.structs) + 1}"
        reads = ", ".join(f"gen::field<{ct}>(h, {python_name(f)})" for f, ct in members)
        writes = ", ".join(f"nb::arg({string_literal(f)}) = gen::to_python(v.{f})" for f, _ in members)
        moving = {f for f, _ in members} == {"position", "velocity"}
        filtered = {f for f, _ in members} == {"position", "velocity", "acceleration"}
        self.text += [f"struct {name} {{  // record {{ {', '.join(f for f, _ in t.fields)} }}",
                      *(f"  {ct} {f};" for f, ct in members),
                      *([f"  static {name} from(const ops::MovingPoint& p) {{ {name} r; r.position = p.position; "
                         "r.velocity = p.velocity; return r; }"] if moving else []),
                      *([f"  static {name} from(const ops::Tracked& p) {{ {name} r; r.position = gen::as<"
                         f"{dict(members)['position']}>(p.position); r.velocity = p.velocity; "
                         "r.acceleration = p.acceleration; return r; }"] if filtered else []),
                      "};", ""]
        self.adapter += [f"template <> struct record_io<UNIT::{name}> {{",
                         "  static constexpr bool defined = true;",
                         f"  static UNIT::{name} from_python(nb::handle h) {{ return {{{reads}}}; }}",
                         f"  static nb::object to_python(const UNIT::{name}& v) {{ return record_type()({writes}); }}",
                         "};"]
        return name


CPP_WORDS = frozenset({"auto", "bool", "break", "case", "char", "class", "const", "default", "delete", "do",
                        "double", "else", "enum", "float", "for", "if", "int", "long", "new", "operator",
                        "private", "public", "return", "short", "signed", "sizeof", "static", "struct", "switch",
                        "template", "this", "throw", "try", "typedef", "union", "unsigned", "using", "virtual",
                        "void", "while", "and", "or", "not", "xor"})


def cpp_type(t: ty.Ty, records: Records | None = None) -> str:
    """The C++ type of a value of the language's type ``t`` (Unsupported: none yet)."""
    if t == ty.REAL or isinstance(t, ty.Coordinate):  # (a coordinate's frame is the checker's)
        return "double"
    if t == ty.BOOL:
        return "bool"
    if t == ty.INT:
        return "std::int64_t"
    if isinstance(t, ty.Transform):
        return "ops::Pose"
    if isinstance(t, (ty.Position, ty.FreeVector)):
        return "ops::Vec3"
    if isinstance(t, ty.Array) and t.kind == "vector" and len(t.dims) == 1:
        return "ops::Vec3" if t.dims[0] == 3 else "ops::VecX"
    if isinstance(t, ty.Array) and t.kind == "matrix" and t.dims == (3, 3):
        return "ops::Mat3R"
    if isinstance(t, ty.Array) and t.kind == "matrix" and t.dims == (None, 12):  # the vision library's Features
        return "ops::Features"
    if isinstance(t, ty.OptionalT):
        return f"std::optional<{cpp_type(t.inner, records)}>"
    if isinstance(t, ty.Trajectory) and isinstance(t.inner, ty.Transform):
        return "std::vector<ops::Pose>"
    if isinstance(t, ty.RecordT) and records is not None:
        return records.struct(t)
    raise Unsupported(f"values of type {t}")


def cpp_literal(text: str) -> str:
    """A literal of the IR (a Python number, True, False) as C++; any other is Unsupported."""
    if text in ("True", "False"):
        return text.lower()
    try:
        float(text)
    except ValueError:
        raise Unsupported(f"the literal {text}") from None
    if "_" in text:  # (Python's digit separators are not C++'s)
        raise Unsupported(f"the literal {text}")
    return text


def _not_none_when(condition: model.IR, holds: bool, temps: Mapping[str, model.IR]) -> frozenset[model.IR]:
    """The values ``condition`` tests for none that are known not to be none when it is
    ``holds``: when ``x is none or y is none`` is false, x and y; when ``x is not none and ...``
    is true, x and the others (a part of it the step named: ``temps``, its value)."""
    condition = _named_value(condition, temps)
    if isinstance(condition, model.Op):
        f, args = condition.function, condition.args
        if f == "rt.is_none" and not holds:
            return frozenset(args[:1])
        if f == "rt.not" and holds:
            return _not_none_when(args[0], False, temps) if _is_none_test(args[0], temps) else frozenset()
        if f == ("rt.and" if holds else "rt.or"):
            return _not_none_when(args[0], holds, temps) | _not_none_when(args[1], holds, temps)
    return frozenset()


def _is_none_test(ir: model.IR, temps: Mapping[str, model.IR]) -> bool:
    ir = _named_value(ir, temps)
    return isinstance(ir, model.Op) and ir.function == "rt.is_none"


def _named_value(ir: model.IR, temps: Mapping[str, model.IR]) -> model.IR:
    """``ir``, or the value of the step's named value it reads."""
    while isinstance(ir, model.Ref) and ir.space == "local" and ir.slot in temps:
        ir = temps[ir.slot]
    return ir


def site_text(span: Span) -> str:
    """``FILE:LINE`` of a span: the ``// spec/FILE:LINE`` comments and the ``??`` sites."""
    return f"{span.file}:{span.line}"


def string_literal(text: str) -> str:
    """A C++ string literal of ``text`` (slots and spec lines: never code)."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def python_name(text: str) -> str:
    """The Python string ``text`` (a buffer's, a field's name), made once where it is written."""
    return f"EASPEC_NAME({string_literal(text)})"


# ---- frames as C++ types (easpec/frames.hpp) ----
_FRAMED = (ty.Transform, ty.Position, ty.FreeVector)
_TYPED_PRIMITIVES = {"rt.compose": "compose", "rt.inverse": "inverse", "rt.transform_point": "transform_point",
                     "rt.rotate": "rotate"}


def concrete(t: ty.Ty | None) -> ty.Ty | None:
    """``t`` if it is a pose, position or free vector (or an optional one) of known frames (what a
    step carries as a typed value), else None."""
    inner = ty.strip_optional(t)[0] if t is not None else None
    if isinstance(inner, _FRAMED) and all(isinstance(f, str) for f in ty.frames_of(inner)):
        return t
    return None


def typable(t: ty.Ty | None) -> ty.Ty | None:
    """``t`` if it is a pose, position or free vector (or an optional one): a frame variable the
    checker bound where the value goes (an operation's ``-> T[?c <- ?r]``) is ``frames::Free``."""
    inner = ty.strip_optional(t)[0] if t is not None else None
    return t if isinstance(inner, _FRAMED) else None


def lift(t: ty.Ty) -> ty.Ty:
    """The type of a lifted value: optional (once)."""
    return t if isinstance(t, ty.OptionalT) else ty.OptionalT(t)


def _numeric(t: ty.Ty) -> bool:
    return t in (ty.REAL, ty.INT) or isinstance(t, ty.Coordinate)


def framed_result(f: str, args: list[ty.Ty], u: ty.Unifier) -> ty.Ty:
    """The checker's type of a primitive on framed values (check_expressions._point_algebra):
    ``T[A <- B] T[B <- C] = T[A <- C]``, ... (Unknown: not framed)."""
    a = ty.strip_optional(args[0])[0] if args else ty.Unknown()
    b = ty.strip_optional(args[1])[0] if len(args) > 1 else ty.Unknown()
    if f == "rt.compose" and isinstance(a, ty.Transform) and isinstance(b, ty.Transform):
        return ty.Transform(a.reference, b.frame)
    if f == "rt.inverse" and isinstance(a, ty.Transform):
        return ty.Transform(a.frame, a.reference)
    if f == "rt.transform_point" and isinstance(a, ty.Transform) and isinstance(b, ty.Position):
        return ty.Position(a.reference, b.frame)
    if f == "rt.rotate" and isinstance(a, ty.Transform) and isinstance(b, ty.FreeVector):
        return ty.FreeVector(a.reference)
    return _arithmetic_result(f, a, b, u) if f in _ARITHMETIC else ty.Unknown()


def _arithmetic_result(f: str, a: ty.Ty, b: ty.Ty, u: ty.Unifier) -> ty.Ty:
    """V + V, V - V, P - P = V; P + V = P (a fresh frame); V k, k V, V / k = V; numbers."""
    if f in ("rt.add", "rt.sub") and isinstance(a, ty.FreeVector) and isinstance(b, ty.FreeVector) or \
            f == "rt.sub" and isinstance(a, ty.Position) and isinstance(b, ty.Position):
        return ty.FreeVector(a.reference)
    if f in ("rt.add", "rt.sub") and {type(a), type(b)} == {ty.Position, ty.FreeVector}:
        p = a if isinstance(a, ty.Position) else b
        assert isinstance(p, ty.Position)
        return ty.Position(p.reference, u.fresh("?moved"))  # a displaced point: a fresh frame
    if f in ("rt.mul", "rt.div") and isinstance(a, ty.FreeVector) and _numeric(b):
        return a
    if f == "rt.mul" and _numeric(a) and isinstance(b, ty.FreeVector):
        return b
    if _numeric(a) and _numeric(b):  # (the frame of a coordinate is not carried)
        return ty.INT if a == b == ty.INT else ty.REAL
    return ty.Unknown()


def _literal_type(text: str) -> ty.Ty:
    if text == "None":
        return ty.NONE
    if text in ("True", "False"):
        return ty.BOOL
    try:
        int(text)
        return ty.INT
    except ValueError:
        return ty.REAL


class FrameTags:
    """The frame tag types of one translation unit (``struct F_E_p``), one per spec frame its
    typed values name, each with the frame it is at the next instant (``using next``: E_c -> E_p,
    the memory's i -> i+1 rule); a frame of another agent (``a_2.0``) has its own."""

    def __init__(self) -> None:
        self.names: dict[str, str] = {}

    def tag(self, frame: str) -> str:
        name = self.names.get(frame)
        if name is None:
            base = "F_" + "".join(c if c.isascii() and (c.isalnum() or c == "_") else
                                  {"'": "prime", ".": "__"}.get(c, f"_x{ord(c):x}_") for c in frame)
            name, n = base, 1
            while name in self.names.values():
                n += 1
                name = f"{base}_{n}"
            self.names[frame] = name
            nxt = next_frame(frame)
            if nxt != frame:
                self.tag(nxt)
        return name

    def typed(self, t: ty.Ty) -> str:
        """The typed C++ type of a pose, position or free vector (a frame variable: frames::Free)."""
        def tag(f: ty.Frame) -> str:
            return self.tag(f) if isinstance(f, str) else "frames::Free"

        if isinstance(t, ty.Transform):
            return f"frames::T<{tag(t.reference)}, {tag(t.frame)}>"
        if isinstance(t, ty.Position):
            return f"frames::P<{tag(t.reference)}, {tag(t.frame)}>"
        assert isinstance(t, ty.FreeVector)
        return f"frames::V<{tag(t.reference)}>"

    def text(self) -> list[str]:
        if not self.names:
            return []
        lines = ["/// The spec's frames, as types (easpec/frames.hpp): next is the frame at i+1 (memory).",
                 *(f"struct {n};" for n in self.names.values())]
        for frame, name in self.names.items():
            nxt = next_frame(frame)
            using = f" using next = {self.names[nxt]};" if nxt != frame else ""
            lines.append(f"struct {name} {{{using} }};  // {frame}")
        return [*lines, ""]


def next_frame(frame: str) -> str:
    """The frame at i+1 of ``frame`` at i (spec_types.shift_current_to_previous)."""
    shifted = ty.shift_current_to_previous(ty.FreeVector(frame))
    assert isinstance(shifted, ty.FreeVector)
    return str(shifted.reference)


class _SpecTypes:
    """The checker's types of a step's IR, derived again from what the model holds (the declared
    types of the buffers, memory and constants, the operations' signatures unified with their
    arguments, the frame rules of the primitives): what the typed values are wrapped as."""

    def __init__(self, w: "StepWriter") -> None:
        self.w = w
        self.u = ty.Unifier()
        self.memo: dict[model.IR, ty.Ty] = {}

    def of(self, ir: model.IR) -> ty.Ty:
        t = self.declared(ir)
        return ty.strip_optional(t)[0] if ir in self.w.narrowed else t

    def declared(self, ir: model.IR) -> ty.Ty:
        """``ir``'s type where nothing narrows it (a value a conditional tested: optional still)."""
        t = self.memo.get(ir)
        if t is None:
            t = self.memo[ir] = self._of(ir)
        return t

    def _of(self, ir: model.IR) -> ty.Ty:
        if isinstance(ir, model.Ref):
            return self._ref(ir)
        if isinstance(ir, model.Coalesce):
            default = self.of(ir.default)
            return default if concrete(default) or isinstance(ir.value, model.Lit) else \
                ty.strip_optional(self.of(ir.value))[0]
        if isinstance(ir, model.Field):
            obj = ty.strip_optional(self.of(ir.obj))[0]
            t = (obj.field(ir.name) if isinstance(obj, ty.RecordT) else None) or ty.Unknown()
            return lift(t) if ir.lifted else t
        if isinstance(ir, model.Op):
            return self._op(ir)
        if isinstance(ir, model.Lit):
            return _literal_type(ir.python)
        if isinstance(ir, model.Bind):
            return self.of(ir.value)
        if isinstance(ir, model.Conditional):
            return self._conditional(ir)
        return ty.REAL if isinstance(ir, model.PeriodSeconds) else ty.Unknown()

    def _conditional(self, ir: model.Conditional) -> ty.Ty:
        """The checker's rule: the branches' common type, optional when either branch is ``none``
        or optional; an int branch and a real one give a real. Each branch is typed as it is
        written, with the values its condition tested narrowed (StepWriter._conditional)."""
        branches = []
        for branch, narrowed in self.w.branches(ir):
            with self.w.narrowing(self.w.narrowed | narrowed):
                branches.append(self.of(branch))
        values = [ty.strip_optional(t) for t in branches if t != ty.NONE]
        if not values:
            return ty.Unknown()
        inner = [t for t, _ in values]
        known = [t for t in inner if not isinstance(t, ty.Unknown)]
        base = known[0] if known else ty.Unknown()
        if len(set(known)) > 1:  # (an int and a real; else the one whose frames are known)
            base = ty.REAL if set(known) <= {ty.REAL, ty.INT} else \
                next((t for t in known if concrete(t) is not None), known[0])
        optional = len(values) < len(branches) or any(o for _, o in values)
        return lift(base) if optional else base

    def _ref(self, ir: model.Ref) -> ty.Ty:
        w = self.w
        if ir.space == "input" and ir.slot in w.inputs:
            return w.inputs[ir.slot].type
        if ir.space == "memory" and ir.slot in w.memory:
            return w.memory[ir.slot].type
        if ir.space == "local" and ir.slot in w.temps:
            return concrete(w.temp_types.get(ir.slot)) or self.of(w.temps[ir.slot])
        if ir.space == "constant" and ir.slot in w.constants:
            return w.constants[ir.slot].type
        return ty.Unknown()

    def _op(self, ir: model.Op) -> ty.Ty:
        args = [ty.strip_optional(self.of(a))[0] if i in ir.lifted else self.of(a) for i, a in enumerate(ir.args)]
        f = ir.function
        if f == "ctx.at" and args:
            t: ty.Ty = lift(ty.strip_optional(args[0])[0])
        elif f in _PRIMITIVES or f in _ARITHMETIC:
            t = framed_result(f, args, self.u)
        elif f == "rt.neg" and args:
            t = args[0]
        elif f in ("ctx.age", "ctx.origin") and args:  # (the checker's: optional of an optional input)
            t = ty.OptionalT(ty.REAL) if isinstance(self.of(ir.args[0]), ty.OptionalT) else ty.REAL
        elif f.startswith("ctx.") and f != "ctx.new":
            t = ty.REAL
        elif f.startswith(("rt.", "ctx.")):
            t = ty.Unknown()
        else:
            t = self.result(f, args)
        return lift(t) if ir.lifted else t

    def result(self, slot: str, args: list[ty.Ty]) -> ty.Ty:
        """An operation's result type, its signature's frame variables bound by its arguments."""
        op = self.w.operations.get(slot)
        if op is None:
            return ty.Unknown()
        scope: dict[str, ty.FrameVar] = {}
        params = [ty.instantiate(t, self.u, scope) for _, t in op.params]
        for a, p in zip(args, params):
            self.u.unify(a, p)
        return self.u.apply(ty.instantiate(op.result, self.u, scope))



class StepWriter:
    """One step as the body of a C++ function: its reads, its named values, its writes."""

    def __init__(self, el: model.ElementDef, step: Step, operations: dict[str, model.Operation],
                 sites: list[tuple[str, ...]], records: Records | None = None,
                 constants: dict[str, model.ConstantDef] | None = None, frames: FrameTags | None = None) -> None:
        self.el, self.step, self.operations, self.sites = el, step, operations, sites
        self.frames = frames if frames is not None else FrameTags()
        self.types = _SpecTypes(self)
        self.carried: dict[model.IR, ty.Ty | None] = {}  # the framed type a typed C++ expression has
        self.typed_reads: dict[str, str] = {}  # a read (x_slot, m_slot) -> its typed C++ type
        self.temp_types = _temp_types(el, step)  # a named value's declared type (its statement's)
        self.temp_carried: dict[str, ty.Ty | None] = {}
        self.records = records if records is not None else Records()
        self.constants = constants or {}
        self.inputs = {b.slot: b for b in el.inputs}
        self.memory = {f.slot: f for f in el.memory}
        self.temps = {t.slot: t.value for t in step.temps}
        self.read_inputs: dict[str, str] = {}
        self.read_memory: dict[str, str] = {}
        self.read_constants: dict[str, str] = {}
        self.raw_memory: set[str] = set()
        self.times: dict[str, bool] = {}  # input slot -> whether the step reads its history (at)
        self.writes_outputs: list[str] = []
        self.writes_memory: list[str] = []
        self.uses_period = False
        self.uses_now = False
        #: values known not to be none where the expression being written is: the operands of the
        #: none tests of the conditional around it (a call made none by a none argument)
        self.narrowed: frozenset[model.IR] = frozenset()

    def type_of(self, t: ty.Ty) -> str:
        return cpp_type(t, self.records)

    # ---- typed values ----
    def carries(self, ir: model.IR) -> ty.Ty | None:
        """The framed type of ``ir``'s C++ expression if it is a typed value, else None (plain)."""
        return self.carried.get(ir)

    def _typed(self, ir: model.IR, text: str, t: ty.Ty) -> str:
        """``text`` (plain coordinates) as the typed value of type ``t`` if its frames are known."""
        c = self.carried[ir] = typable(t)
        return text if c is None else f"frames::typed<{self.frames.typed(ty.strip_optional(c)[0])}>({text})"

    def plain(self, ir: model.IR, text: str) -> str:
        """``ir``'s expression ``text`` as plain coordinates (what ops and structs take)."""
        return f"frames::raw({text})" if self.carries(ir) is not None else text

    # ---- expressions ----
    def expr(self, ir: model.IR) -> str:
        if ir in self.narrowed:
            return self._narrowed(ir)
        if isinstance(ir, model.Lit):
            return self._literal(ir)
        if isinstance(ir, model.PeriodSeconds):
            self.uses_period = True
            return "t.period"
        if isinstance(ir, model.Ref):
            return self._ref(ir)
        if isinstance(ir, model.Coalesce):
            return self._coalesce(ir)
        if isinstance(ir, model.Op):
            return self._op(ir)
        if isinstance(ir, model.Field):
            return self._field(ir)
        if isinstance(ir, model.ListLit) and ir.kind == "vector":
            return f"gen::vector({{{', '.join(f'static_cast<double>({self.expr(i)})' for i in ir.items)}}})"
        if isinstance(ir, model.Conditional):
            return self._conditional(ir)
        raise Unsupported(f"{type(ir).__name__.lower()} expressions")

    def _conditional(self, ir: model.Conditional) -> str:
        """``if c then a else b``: a lambda evaluating the branch ``c`` selects and no other (a
        ``??`` of the other is not counted), as plain coordinates of the conditional's type. Where
        ``c`` tests values for none (``x is none or ...``: a call made none by a none argument), the
        branch taken when none of them is reads them as the values they then hold."""
        result = self.type_of(self.types.of(ir))
        condition = self.expr(ir.condition)
        taken = []
        for branch, known in self.branches(ir):
            if isinstance(branch, model.Lit) and branch.python == "None":
                taken.append("std::nullopt")
                continue
            with self.narrowing(self.narrowed | known):
                taken.append(self.plain(branch, self.expr(branch)))
        return (f"[&]() -> {result} {{ if ({condition}) return {result}({taken[0]}); "
                f"return {result}({taken[1]}); }}()")

    def branches(self, ir: model.Conditional) -> tuple[tuple[model.IR, frozenset[model.IR]], ...]:
        """The branches of ``ir``, each with the values known not to be none where it is taken."""
        return ((ir.then, _not_none_when(ir.condition, True, self.temps)),
                (ir.otherwise, _not_none_when(ir.condition, False, self.temps)))

    @contextlib.contextmanager
    def narrowing(self, values: frozenset[model.IR]) -> Iterator[None]:
        """:attr:`narrowed` is ``values`` while the expression inside is typed or written."""
        outer, self.narrowed = self.narrowed, values
        try:
            yield
        finally:
            self.narrowed = outer

    def _narrowed(self, ir: model.IR) -> str:
        """A value the conditional around it tested not to be none: its value (``*x``), typed as
        the value is."""
        with self.narrowing(self.narrowed - {ir}):
            text = self.expr(ir)
        c = self.carries(ir)
        self.carried[ir] = ty.strip_optional(c)[0] if c is not None else None
        return f"(*{text})" if ty.strip_optional(self.types.declared(ir))[1] else text

    def _tested(self, ir: model.IR) -> tuple[str, str | None]:
        """An operand a None test reads: its name, and, for a value bound where the test evaluates
        it (model.Bind, in a branch of a conditional), its declaration, which goes before the test."""
        if not isinstance(ir, model.Bind):
            return self.expr(ir), None
        value = self.expr(ir.value)
        self.carried[ir] = self.carries(ir.value)
        return f"l_{ir.slot}", f"const auto l_{ir.slot} = {value};"

    def _literal(self, ir: model.Lit) -> str:
        return cpp_literal(ir.python)

    def _ref(self, ir: model.Ref) -> str:
        if ir.space == "input":
            buffer = self.inputs[ir.slot]
            self.read_inputs[ir.slot] = self.type_of(buffer.type)
            self._typed_read(ir, f"x_{ir.slot}", buffer.type)
            return f"x_{ir.slot}"
        if ir.space == "memory":
            field = self.memory[ir.slot]
            if isinstance(field.type, ty.Opaque) and field.type.path == _KINEMATIC_MODEL:
                self.read_memory[ir.slot] = "model"
            else:
                self.read_memory[ir.slot] = self.type_of(field.type)
                self._typed_read(ir, f"m_{ir.slot}", field.type)
            return f"m_{ir.slot}"
        if ir.space == "local":
            if ir.slot in self.temps:
                self.carried[ir] = self.temp_carried.get(ir.slot, self.carries(self.temps[ir.slot]))
            return f"l_{ir.slot}"
        if ir.space == "constant":
            k = self.constants.get(ir.slot)
            if k is None or not isinstance(k.value, model.Lit) or k.type not in (ty.REAL, ty.INT, ty.BOOL):
                raise Unsupported(f"the constant {k.symbol.text() if k else ir.slot} (not a literal number)")
            self.read_constants[ir.slot] = f"{self.type_of(k.type)} k_{ir.slot} = {self._literal(k.value)};"
            return f"k_{ir.slot}"
        raise Unsupported(f"references to {ir.space} values")

    def _typed_read(self, ir: model.Ref, name: str, t: ty.Ty) -> None:
        c = self.carried[ir] = concrete(t)
        if c is not None:
            self.typed_reads[name] = self.frames.typed(ty.strip_optional(c)[0])

    def _coalesce(self, ir: model.Coalesce) -> str:
        default = self.expr(ir.default)
        if ir.counted:
            self.sites.append(tuple(site_text(s) for s in (ir.span, *ir.also)))
        site = len(self.sites) - 1
        if isinstance(ir.value, model.Lit):  # known now: `none ?? b` is b, `1 ?? b` is 1
            if ir.value.python != "None":
                return self._literal(ir.value)
            self.carried[ir] = self.carries(ir.default)
            return f"(fell_back({site}), {default})" if ir.counted else default
        value, declaration = self._tested(ir.value)
        d, v = self.carries(ir.default), self.carries(ir.value)
        if (d and ty.strip_optional(d)[0]) != (v and ty.strip_optional(v)[0]):  # not both typed alike: both plain
            default, value = self.plain(ir.default, default), self.plain(ir.value, value)
        else:
            self.carried[ir] = d
        counted = f"(fell_back({site}), {default})" if ir.counted else default
        text = f"({value}.has_value() ? *{value} : {counted})"
        return text if declaration is None else f"[&] {{ {declaration} return {text}; }}()"

    def _field(self, ir: model.Field) -> str:
        obj, declaration = self._tested(ir.obj) if ir.lifted else (self.expr(ir.obj), None)
        if not ir.name.isidentifier() or ir.name in CPP_WORDS:
            raise Unsupported(f"the record field {ir.name}")
        t = self.types.of(ir)
        if ir.lifted:
            inner = self._typed(ir, f"{obj}->{ir.name}", ty.strip_optional(t)[0])
            self.carried[ir] = typable(t)
            text = f"when({obj}.has_value(), [&] {{ return {inner}; }})"
            return text if declaration is None else f"[&] {{ {declaration} return {text}; }}()"
        self._not_optional(ir.obj, f"the record whose field {ir.name} is read")
        return self._typed(ir, f"{obj}.{ir.name}", t)

    def _time(self, ir: model.Op) -> str:
        f = ir.function
        if f == "ctx.now" and not ir.args:
            self.uses_now = True
            return "now"
        buffer = ir.args[0] if ir.args else None
        if not (isinstance(buffer, model.Ref) and buffer.space == "input"):
            raise Unsupported(f"the primitive {f[4:]}")
        slot = buffer.slot
        self.times.setdefault(slot, False)
        if f == "ctx.new" and len(ir.args) == 1:
            return f"gen::is_new(t.{slot})"
        optional = ty.strip_optional(self.types.of(ir))[1]  # (of an optional input: _SpecTypes._op)
        if f == "ctx.age" and len(ir.args) == 1:
            self.uses_now = True
            text = f"gen::age(t.now_us, t.{slot})"
            return text if optional else f"gen::known({text}, {string_literal(f'age({slot})')})"
        if f == "ctx.origin" and len(ir.args) == 1:
            text = f"gen::origin(t.{slot})"
            return text if optional else f"gen::known({text}, {string_literal(f'origin({slot})')})"
        if f == "ctx.at" and len(ir.args) == 2 and not ir.lifted:
            self.times[slot] = True
            return self._typed(ir, f"gen::at(t.{slot}, {self.expr(ir.args[1])})", self.types.of(ir))
        raise Unsupported(f"the primitive {f[4:]}")

    def _op(self, ir: model.Op) -> str:
        f = ir.function
        if f.startswith("ctx."):
            return self._time(ir)
        if f == "rt.is_none":
            return f"!{self.expr(ir.args[0])}.has_value()"
        if f == "rt.not":
            return f"!({self.expr(ir.args[0])})"
        if f == "rt.neg":
            value = self.expr(ir.args[0])
            c = self.carried[ir] = self.carries(ir.args[0])
            if c is None:
                return f"(-{value})"
            return f"frames::typed<{self.frames.typed(ty.strip_optional(c)[0])}>(-frames::raw({value}))"
        lifted = set(ir.lifted)
        tested: list[tuple[str, str | None]] = []  # the lifted operands, in order: (name, declaration)
        args = []
        for i, a in enumerate(ir.args):
            if i in lifted:
                tested.append(self._tested(a))
                args.append(f"*{tested[-1][0]}")
            else:
                args.append(self.expr(a))
                if f not in _TAKES_OPTIONAL and not self._takes_optional(f, i):
                    self._not_optional(a, f"argument {i + 1} of {f.removeprefix('rt.')}")
        carried = self._carried_args(ir)
        plain = [f"frames::raw({a})" if c is not None else a for a, c in zip(args, carried)]
        inner = ty.strip_optional(self.types.of(ir))[0] if lifted else self.types.of(ir)
        result: ty.Ty | None = None
        if f in _COMPARISONS:
            text = f"({plain[0]} {_COMPARISONS[f]} {plain[1]})"
        elif f in _TYPED_PRIMITIVES and all(c is not None for c in carried):  # checked by the C++ compiler
            text, result = f"frames::{_TYPED_PRIMITIVES[f]}({', '.join(args)})", typable(
                framed_result(f, [c for c in carried if c is not None], self.types.u))
        elif f in _ARITHMETIC and self._typed_arithmetic(ir, carried, inner):
            text, result = f"frames::{_ARITHMETIC[f]}({', '.join(args)})", inner
        elif f in _ARITHMETIC or f in _PRIMITIVES:
            text = f"{_ARITHMETIC.get(f) or _PRIMITIVES[f]}({', '.join(plain)})"
            text, result = self._typed(ir, text, inner), typable(inner)
        elif f.startswith("rt."):
            raise Unsupported(f"the primitive {f[f.index('.') + 1:]}")
        else:
            text = self._typed(ir, self._operation(f, plain), inner)
            result = typable(inner)
        self.carried[ir] = result if not lifted or result is None else lift(result)
        if not lifted:
            return text
        if all(declaration is None for _, declaration in tested):
            ready = " && ".join(f"{name}.has_value()" for name, _ in tested)
            return f"when({ready}, [&] {{ return {text}; }})"
        body = f"return {text};"  # tested in order, each bound value only once those before it held
        for name, declaration in reversed(tested):
            body = f"{declaration + ' ' if declaration else ''}return when({name}.has_value(), [&] {{ {body} }});"
        return f"[&] {{ {body} }}()"

    def _takes_optional(self, slot: str, index: int) -> bool:
        """Whether operation ``slot`` declares its ``index``-th parameter optional."""
        op = self.operations.get(slot)
        return op is not None and index < len(op.params) and isinstance(op.params[index][1], ty.OptionalT)

    def _not_optional(self, ir: model.IR, what: str) -> None:
        """Unsupported when ``ir`` may be none where a value is used as it is: a branch of a
        conditional whose condition tested it (a call of an operation written in the spec, made
        none by a none argument) reads it so in Python; C++ would need the test to narrow its type."""
        t = self.types.of(ir)
        if ty.strip_optional(t)[1] and not isinstance(ir, model.Lit):
            raise Unsupported(f"{what} may be none where it is used: the conditional around it tests it (a call made "
                              "none by a none argument), and C++ would need that test to narrow its type")

    def _carried_args(self, ir: model.Op) -> list[ty.Ty | None]:
        """The framed types of an op's arguments as it takes them (a lifted one: its value)."""
        carried = [self.carries(a) for a in ir.args]
        return [ty.strip_optional(c)[0] if c is not None and i in ir.lifted else c for i, c in enumerate(carried)]

    def _typed_arithmetic(self, ir: model.Op, carried: list[ty.Ty | None], result: ty.Ty) -> bool:
        """Whether ``ir`` is V + V, V - V, P - P, V k, k V or V / k on typed values (frames.hpp's)."""
        if not isinstance(typable(result), ty.FreeVector):
            return False
        lifted = set(ir.lifted)
        for i, a in enumerate(ir.args):
            t = self.types.of(a)
            t = ty.strip_optional(t)[0] if i in lifted else t
            if not (_numeric(t) or carried[i] is not None):
                return False
        return True

    def _operation(self, slot: str, args: list[str]) -> str:
        op = self.operations.get(slot)
        if op is None:
            raise Unsupported(f"the call {slot}")
        key = f"{op.module.rsplit('.', 1)[-1]}:{op.function}"
        if key not in NATIVE_OPERATIONS or not op.module.startswith("easpec.runtime.ops."):
            raise Unsupported(f"operation {op.name} ({op.module}.{op.function}) has no C++ twin")
        return f"ops::{op.function}({', '.join(args)})"

    # ---- the function ----
    def _passthrough(self, ir: model.IR) -> tuple[str, str] | None:
        """A write whose value may be a real memory field's own value (``x ?? m.f`` with f real):
        (the optional tested, the field), else None. The step reports when it passed through, and
        the adapter then hands back the field's own Python object (an int initial value stays the
        int it is, as in the Python step)."""
        if isinstance(ir, model.Ref) and ir.space == "local" and ir.slot in self.temps:
            ir = self.temps[ir.slot]
        if not (isinstance(ir, model.Coalesce) and isinstance(ir.default, model.Ref)
                and ir.default.space == "memory" and isinstance(ir.value, model.Ref)):
            return None
        field = self.memory.get(ir.default.slot)
        if field is None or field.type != ty.REAL:
            return None
        return self.expr(ir.value), ir.default.slot

    def body(self) -> list[str]:
        lines = []
        for temp in self.step.temps:
            what = f"  {temp.symbol}" if temp.symbol else ""
            lines.append(f"  const auto l_{temp.slot} = {self._temp(temp.slot, temp.value)};  // {site_text(temp.span)}{what}")
        outputs = {b.slot: b for b in self.el.outputs}
        for w in self.step.writes:
            if w.kind == "output":
                target, t = "y", outputs[w.slot].type
                self.writes_outputs.append(w.slot)
            else:
                target, t = "n", self.memory[w.slot].type
                self.writes_memory.append(w.slot)
            value = self._written(w.value, t, w.kind == "memory")
            lines.append(f"  {target}.{w.slot} = gen::as<{self.field_type(t)}>({value});  "
                         f"// {site_text(w.span)}  {w.symbol}")
            through = self._passthrough(w.value) if w.kind == "memory" else None
            if through is not None:
                tested, slot = through
                self.raw_memory.add(slot)
                lines.append(f"  if (!{tested}.has_value()) fell_back.keep({string_literal(slot)});  // {slot} as it was")
        return lines

    def _temp(self, slot: str, ir: model.IR) -> str:
        """A named value: typed as its statement declares it when its expression is plain (an
        operation's result whose frames its arguments do not bind, a moved point)."""
        value = self.expr(ir)
        declared, carried = concrete(self.temp_types.get(slot)), self.carries(ir)
        if declared is None or concrete(carried) is not None:
            return value
        self.temp_carried[slot] = declared
        want = self.frames.typed(ty.strip_optional(declared)[0])
        return f"frames::typed<{want}>({value if carried is None else f'frames::out<{want}>({value})'})"

    def _written(self, ir: model.IR, declared: ty.Ty, memory: bool) -> str:
        """The value of a write as plain coordinates, a typed one checked by the C++ compiler against
        the buffer's (frames::out) or memory field's (frames::stored: at i, or shifted to i+1) frames."""
        value = self.expr(ir)
        if self.carries(ir) is None:
            return value
        want = concrete(declared)
        if want is None:
            return f"frames::raw({value})"
        return f"frames::{'stored' if memory else 'out'}<{self.frames.typed(ty.strip_optional(want)[0])}>({value})"

    def field_type(self, t: ty.Ty) -> str:
        """The C++ type of a buffer or memory field of type ``t`` (the kinematic model: shared)."""
        if isinstance(t, ty.Opaque) and t.path == _KINEMATIC_MODEL:
            return "std::shared_ptr<ops::KinematicModel>"
        return self.type_of(t)

    def reads(self) -> list[str]:
        """The step's reads, from its structs: its constants, inputs and memory at instant i."""
        lines = [f"  static constexpr {text}" for text in self.read_constants.values()]
        if self.uses_now:
            lines.append("  const double now = gen::seconds(t.now_us);")
        for slot in self.read_inputs:
            b = self.inputs[slot]
            lines.append(f"  {self._read(f'x_{slot}', f'x.{slot}')}  // {site_text(b.span)}  {b.symbol.text()}")
        for slot, t in self.read_memory.items():
            field = self.memory[slot]
            read = f"auto& m_{slot} = *m.{slot};" if t == "model" else self._read(f"m_{slot}", f"m.{slot}")
            lines.append(f"  {read}  // {site_text(field.span)}  {field.name}")
        return lines


    def _read(self, name: str, member: str) -> str:
        typed = self.typed_reads.get(name)
        if typed is None:
            return f"const auto& {name} = {member};"
        return f"const auto {name} = frames::typed<{typed}>({member});"


def _temp_types(el: model.ElementDef, step: Step) -> dict[str, ty.Ty]:
    """The declared type of each named value of ``step`` (fuse names a value by its local's slot,
    ``slot_2`` ... when two functions name different values alike): the type all the local
    statements of that name and slot agree on."""
    found: dict[str, set[ty.Ty]] = {}
    statements = [st for fn in el.functions if fn.slot in step.functions for st in fn.statements if st.kind == "local"]
    for temp in step.temps:
        for st in statements:
            if st.symbol == temp.symbol and (temp.slot == st.slot or temp.slot.startswith(st.slot + "_")):
                found.setdefault(temp.slot, set()).add(st.type)
    return {slot: next(iter(types)) for slot, types in found.items() if len(types) == 1}


def _steps(el: model.ElementDef) -> tuple[Step, ...]:
    """The steps the Python target's table computes (step_table), by their method names: fused
    steps, and the steps of a single function."""
    wanted = dict.fromkeys(method for _, method in step_table(el))
    found = {s.name: s for s in (*fused_steps(el), *function_steps(el)) if s.name in wanted}
    return tuple(found[m] for m in wanted if m in found)


def _function_name(el: model.ElementDef, step: Step) -> str:
    return f"{el.definition}__{step.name}"


@dataclass(frozen=True)
class StepCode:
    """One step in C++: its element definition and method (the Python target's names), the
    plain C++ function (a static member of the definition's struct), and what its nanobind
    adapter reads and hands back."""

    definition: str
    method: str
    inputs: tuple[tuple[str, str], ...]  # (slot, C++ type) it reads
    memory: tuple[tuple[str, str], ...]  # (slot, C++ type or "model") it reads
    times: tuple[tuple[str, bool], ...]  # (input slot, whether it reads its history) whose times it reads
    uses_now: bool
    outputs: tuple[str, ...]  # the output buffers it writes
    writes: tuple[str, ...]  # the memory fields it writes
    raw: frozenset[str]  # real memory fields a write may pass through unchanged


@dataclass(frozen=True)
class Unit:
    """An agent's C++: the record structs, each covered element definition's structs and steps
    (plain C++), their nanobind adapters, the ?? sites, and what it covers."""

    namespace: str
    records: tuple[str, ...]
    records_adapter: tuple[str, ...]
    definitions: tuple[tuple[str, tuple[str, ...]], ...]  # (definition, its struct's text)
    steps: tuple[StepCode, ...]
    sites: tuple[tuple[str, ...], ...]
    coverage: tuple[Coverage, ...]
    field_types: dict[tuple[str, str], str]  # (definition, slot) -> C++ type, of its buffers and memory
    frames: tuple[str, ...] = ()  # the frame tag types of its typed values (FrameTags.text)
    record_structs: tuple[tuple[ty.RecordT, str], ...] = ()  # each record type's struct


def _definition_struct(el: model.ElementDef, records: Records, members: list[list[str]],
                       field_types: dict[tuple[str, str], str]) -> list[str]:
    """The struct of an element definition: its Inputs, Outputs, Memory and Times (fields named
    by slot, typed by cpp_type, each with its spec line and symbol), then its steps (members)."""
    w = StepWriter(el, Step("", (), (), ()), {}, [], records)  # (for the types)
    lines = [f"/// {el.symbol.text()} ({el.kind.value}, {site_text(el.span)}): its buffers, memory and steps",
             f"struct {el.definition} {{"]

    def block(name: str, what: str, fields: list[tuple[str, str, str]]) -> None:
        lines.append(f"  struct {name} {{  // {what}")
        lines.extend(f"    {ct} {slot}{{}};  // {where}" for slot, ct, where in fields)
        lines.append("  };")

    def typed(t: ty.Ty, slot: str) -> str:
        return w.field_type(t)

    inputs = [(b.slot, typed(b.type, b.slot), f"{site_text(b.span)}  {b.symbol.text()}") for b in el.inputs]
    outputs = [(b.slot, typed(b.type, b.slot), f"{site_text(b.span)}  {b.symbol.text()}") for b in el.outputs]
    memory = [(f.slot, w.field_type(f.type), f"{site_text(f.span)}  {f.name}") for f in el.memory]
    for slot, ct, _ in (*inputs, *outputs, *memory):
        field_types[(el.definition, slot)] = ct
    block("Inputs", "the input buffers at instant i (an optional one may be none)", inputs)
    block("Outputs", "the output buffers for i+1 (a step writes those its functions write)", outputs)
    block("Memory", "the memory at i (m), for i+1 (n)", memory)
    times = [(b.slot, f"gen::InputTime<{value_type(typed(b.type, b.slot))}>", f"{site_text(b.span)}  {b.symbol.text()}")
             for b in el.inputs]
    lines.append("  struct Times {  // the step's period (s), its instant (us), what is known of each input's value")
    lines.append("    double period = 0;")
    lines.append("    std::int64_t now_us = 0;")
    lines.extend(f"    {ct} {slot};  // {where}" for slot, ct, where in times)
    lines.append("  };")
    for m in members:
        lines.extend(m)
    lines += ["};", ""]
    return lines


def value_type(ct: str) -> str:
    """The C++ type behind an optional one (``T`` of ``std::optional<T>``)."""
    return ct[len("std::optional<"):-1] if ct.startswith("std::optional<") and ct.endswith(">") else ct


def build_unit(spec: model.CheckedSpec, agent: model.AgentDef) -> Unit:
    """The C++ of ``agent``'s covered steps (what ``generate_cpp`` and the C++ host write)."""
    operations = {op.slot: op for op in spec.operations}
    constants = {k.slot: k for k in spec.constants}
    records = Records()
    frames = FrameTags()
    sites: list[tuple[str, ...]] = []
    definitions: list[tuple[str, tuple[str, ...]]] = []
    codes: list[StepCode] = []
    coverage = []
    field_types: dict[tuple[str, str], str] = {}
    for el in agent.elements:
        if el.definition != el.slot or el.kind.is_device:
            continue
        covered, missing, members = [], [], []
        for step in _steps(el):
            if el.kind == "virtual_receptor":
                missing.append((step.name, "a virtual receptor: its work is OpenCV's on images (stays in Python)"))
                continue
            mark, structs = len(sites), (dict(records.structs), len(records.text), len(records.adapter))
            w = StepWriter(el, step, operations, sites, records, constants, frames)
            try:
                body = w.body()
                reads = w.reads()
            except Unsupported as exc:
                del sites[mark:]
                records.structs, records.text[structs[1]:], records.adapter[structs[2]:] = structs[0], [], []
                missing.append((step.name, str(exc)))
                continue
            symbols = ", ".join(fn.symbol.text() for fn in el.functions if fn.slot in step.functions)
            used = ["x", "m", "n", "t"]
            members.append([
                f"  // {el.symbol.text()}: {symbols}",
                f"  static Outputs {step.name}(const Inputs& x, const Memory& m, Memory& n, const Times& t, "
                "gen::Fallbacks& fell_back) {",
                f"    (void){', (void)'.join(used)}, (void)fell_back;", *("  " + r for r in reads), "    Outputs y;",
                *("  " + line for line in body), "    return y;", "  }"])
            codes.append(StepCode(el.definition, step.name, tuple(w.read_inputs.items()),
                                  tuple(w.read_memory.items()), tuple(w.times.items()), w.uses_now,
                                  tuple(w.writes_outputs), tuple(w.writes_memory), frozenset(w.raw_memory)))
            covered.append(step.name)
        coverage.append(Coverage(el.definition, tuple(covered), tuple(missing)))
        if covered:
            try:
                definitions.append((el.definition, tuple(_definition_struct(el, records, members, field_types))))
            except Unsupported as exc:  # a buffer or field of a type the target has none of
                codes = [c for c in codes if c.definition != el.definition]
                coverage[-1] = Coverage(el.definition, (), tuple((s, str(exc)) for s in covered) + tuple(missing))
    namespace = agent.slot
    return Unit(namespace, tuple(records.text), tuple(x.replace("UNIT::", f"{namespace}::") for x in records.adapter),
                tuple(definitions), tuple(codes), tuple(sites), tuple(coverage), field_types, tuple(frames.text()),
                tuple(records.structs.items()))


def steps_text(unit: Unit) -> list[str]:
    """The plain C++ of a unit: its records and element definitions with their steps, in the
    agent's namespace, and its ?? sites (SITES)."""
    sites = ", ".join("{" + ", ".join(map(string_literal, group)) + "}" for group in unit.sites)
    return [f"namespace {unit.namespace} {{", "",
            "namespace ops = easpec::ops;", "namespace gen = easpec::gen;",
            "using gen::add, gen::sub, gen::mul, gen::div, gen::when;", "namespace frames = easpec::frames;", "",
            *unit.frames,
            "/// The spec lines of each ?? site a step counts (gen::Fallbacks::hit indexes it).",
            f"inline const std::vector<std::vector<const char*>> SITES = {{{sites}}};", "",
            *unit.records, *(line for _, text in unit.definitions for line in text),
            f"}}  // namespace {unit.namespace}", ""]


def _read_line(target: str, record: str, slot: str, ct: str) -> str:
    """The adapter's read of buffer or memory field ``slot`` of a Python record into a struct's member."""
    if ct == "model" or ct.startswith("std::shared_ptr<ops::KinematicModel"):
        return f"{target}.{slot} = gen::model({record}, {python_name(slot)});"
    return f"{target}.{slot} = gen::read<{ct}>({record}, {python_name(slot)});"


def _adapter(unit: Unit, code: StepCode, invariants: tuple[tuple[int, "InvariantCode"], ...] = ()) -> list[str]:
    """The nanobind entry point of one step: the scheduler's records and context into the step's
    structs, the step, its ?? fallbacks counted in the context, its outputs and memory writes back
    as the Python step hands them; and, when ``checks`` asks (``[mask, outputs, verdicts, tally]``),
    the invariants of the definition the mask names evaluated on the step as the Python monitor
    evaluates them (the snapshot at i, the outputs, the whole memory at i+1; at time 0, no input
    times, their ?? counted nowhere): their verdicts left in ``checks`` beside the outputs, or
    counted in its tally (gen::checked)."""
    d, ns = code.definition, unit.namespace
    name = f"{d}__{code.method}"
    lines = [f"nb::object {name}(nb::handle x, nb::handle m, nb::handle ctx, nb::handle checks) {{",
             f"  using E = {ns}::{d};", "  E::Inputs xi;", "  E::Memory mi, ni;", "  E::Times t;",
             f"  t.period = nb::cast<double>(ctx.attr({python_name('period')}));", "  const std::uint64_t mask = gen::checks_of(checks);"]
    if code.uses_now:
        lines.append("  t.now_us = gen::now_us(ctx);")
    for slot, ct in code.inputs:
        lines.append("  " + _read_line("xi", "x", slot, ct))
    for slot, ct in code.memory:
        if slot in code.raw:
            lines.append(f"  nb::object mo_{slot} = m.attr({python_name(slot)});")
            lines.append(f"  mi.{slot} = gen::cast<{ct}>(mo_{slot});")
        else:
            lines.append("  " + _read_line("mi", "m", slot, ct))
    for slot, history in code.times:
        v = value_type(unit.field_types[(d, slot)])
        lines.append(f"  t.{slot} = gen::input_time<{v}>(ctx, {python_name(slot)}, {'true' if history else 'false'});")
    lines += ["  gen::Fallbacks fell_back;", f"  const E::Outputs y = E::{code.method}(xi, mi, ni, t, fell_back);",
              f"  gen::count_fallbacks(ctx, fell_back.hit, {ns}::SITES);", "  nb::dict out, mem;"]
    lines += [f"  out[{python_name(s)}] = gen::to_python(y.{s});" for s in code.outputs]
    for s in code.writes:
        if s in code.raw:
            lines.append(f"  mem[{python_name(s)}] = fell_back.was_kept({string_literal(s)}) ? mo_{s} : gen::to_python(ni.{s});")
        else:
            lines.append(f"  mem[{python_name(s)}] = gen::to_python(ni.{s});")
    if invariants:
        lines += ["  if (mask) {", "    std::vector<gen::Verdict> verdicts;",
                  f"    {name}__verdicts(x, m, mask, xi, mi, ni, y, t.period, verdicts);",
                  "    gen::checked(checks, out, verdicts, ctx);", "  }"]
    lines += ["  return nb::make_tuple(out, mem);", "}", ""]
    return _verdicts(unit, code, invariants) + lines


def _verdicts(unit: Unit, code: StepCode, invariants: tuple[tuple[int, "InvariantCode"], ...]) -> list[str]:
    """The invariants ``mask`` names evaluated on one step, each on its own as the monitor's
    ``evaluate_all`` does (``gen::Verdict``: none, false, true, or raised), in the definition's
    order: what one reads that the step does not is read within it (once)."""
    if not invariants:
        return []
    d, ns = code.definition, unit.namespace
    read_x, read_m = {s for s, _ in code.inputs}, {s for s, _ in code.memory}
    extra_x = {slot for _, v in invariants for slot, _ in v.inputs if slot not in read_x}
    extra_m = {slot for _, v in invariants for slot in (*(s for s, _ in v.memory), *v.next_memory) if slot not in read_m}
    lines = [f"void {d}__{code.method}__verdicts(nb::handle x, nb::handle m, std::uint64_t mask, "
             f"{ns}::{d}::Inputs& xi, {ns}::{d}::Memory& mi, {ns}::{d}::Memory& ni, const {ns}::{d}::Outputs& y, "
             "double period, std::vector<gen::Verdict>& verdicts) {", "  (void)x, (void)m;",
             f"  {ns}::{d}::Times ti;  // the monitor's: at time 0, no input times", "  ti.period = period;",
             "  gen::Fallbacks uncounted;  // (an invariant's ?? counted nowhere)",
             *(f"  bool have_x_{slot} = false;" for slot in sorted(extra_x)),
             *(f"  bool have_m_{slot} = false;" for slot in sorted(extra_m))]
    for bit, v in invariants:
        body = [f"if (!have_x_{slot}) {{ {_read_line('xi', 'x', slot, ct)} have_x_{slot} = true; }}"
                for slot, ct in v.inputs if slot in extra_x]
        body += [f"if (!have_m_{slot}) {{ {_read_line('mi', 'm', slot, unit.field_types[(d, slot)])} have_m_{slot} = true; }}"
                 for slot in dict.fromkeys([*(s for s, _ in v.memory), *v.next_memory]) if slot in extra_m]
        body += [f"ni.{slot} = mi.{slot};  // not written by the step: at i+1 as at i"
                 for slot in v.next_memory if slot not in code.writes]
        lines += [f"  if (mask & (std::uint64_t(1) << {bit})) verdicts.push_back(gen::evaluate([&] {{",
                  *(f"    {line}" for line in body),
                  f"    return {ns}::{v.function}(xi, mi, y, ni, ti, uncounted);", "  }));"]
    return lines + ["}", ""]


def generate_cpp(spec: model.CheckedSpec, agent: model.AgentDef, version: str) -> tuple[str, tuple[Coverage, ...]]:
    """The C++ translation unit of ``agent``'s covered steps (plain C++ steps and their nanobind
    adapters: the module spec-run --target cpp loads), and what it covers."""
    unit = build_unit(spec, agent)
    return _module(spec, agent, version, unit), unit.coverage


@dataclass(frozen=True)
class UnitInvariants:
    """The invariants of a unit's covered element definitions in C++ (cpp_invariants.py), for the
    steps' adapters to check as the Python monitor does: per definition, every invariant's name in
    the model's order (its bit in a step's mask) and its code (None: no C++ twin)."""

    by_definition: dict[str, tuple[tuple[str, "InvariantCode | None"], ...]]
    lines: tuple[str, ...]

    def of_step(self, code: StepCode) -> tuple[tuple[int, "InvariantCode"], ...]:
        """The invariants a step can be checked against (by bit): those in C++ whose outputs it writes."""
        return tuple((bit, v) for bit, (_, v) in enumerate(self.by_definition.get(code.definition, ()))
                     if v is not None and set(v.outputs) <= set(code.outputs) and bit < 64)  # (a mask's bits)


def unit_invariants(spec: model.CheckedSpec, agent: model.AgentDef, unit: Unit) -> UnitInvariants:
    """The C++ of the invariants of ``unit``'s covered definitions (those without a twin: None)."""
    from .cpp_invariants import KnownRecords, invariant_code

    records = Records()
    records.structs = dict(unit.record_structs)
    covered = {c.definition for c in unit.steps}
    found: dict[str, tuple[tuple[str, InvariantCode | None], ...]] = {}
    lines: list[str] = []
    for el in agent.elements:
        if el.definition != el.slot or el.definition not in covered:
            continue
        codes: list[tuple[str, InvariantCode | None]] = []
        for inv in el.invariants:
            try:
                v: InvariantCode | None = invariant_code(spec, el, inv, [], KnownRecords(records))
            except Unsupported:
                v = None
            codes.append((inv.name, v))
            lines += v.lines if v is not None else []
        found[el.definition] = tuple(codes)
    return UnitInvariants(found, tuple(lines))


def _module(spec: model.CheckedSpec, agent: model.AgentDef, version: str, unit: Unit) -> str:
    said = [f"//   {c.definition}: " + (", ".join(c.steps) or "nothing")
            + "".join(f"; not {s} ({why})" for s, why in c.missing) for c in unit.coverage]
    invariants = unit_invariants(spec, agent, unit)
    exported = [(c.definition, c.method, f"{c.definition}__{c.method}") for c in unit.steps]
    defs = [f'  mod.def("{name}", &{unit.namespace}::{name}, "x"_a, "m"_a, "ctx"_a, "checks"_a.none());'
            for _, _, name in exported]
    table = ", ".join(f"nb::make_tuple({string_literal(d)}, {string_literal(s)}, {string_literal(n)})" for d, s, n in exported)
    checks = ", ".join(f"nb::make_tuple({string_literal(c.definition)}, {string_literal(c.method)}, "
                       f"std::uint64_t({sum(1 << bit for bit, _ in invariants.of_step(c))}))" for c in unit.steps)
    names = ", ".join(f"nb::make_tuple({string_literal(d)}, nb::make_tuple({', '.join(string_literal(n) for n, _ in codes)}))"
                      for d, codes in invariants.by_definition.items())
    site_list = ", ".join("nb::make_tuple(" + ", ".join(map(string_literal, group)) + ")" for group in unit.sites)
    adapters = [line for code in unit.steps for line in _adapter(unit, code, invariants.of_step(code))]
    return "\n".join([
        f"// {spec.source}, agent {agent.symbol.text()}: its steps in C++ (spec-compile --target cpp, easpec {version}).",
        "// Generated: do not edit. What it covers, by element definition and step:",
        *said,
        "// The steps are plain C++ (structs in, structs out: no Python); the nanobind adapter below them",
        "// reads the scheduler's records into the structs and hands the results back.",
        "#include <cstdint>", "#include <memory>", "#include <optional>", "#include <vector>", "",
        "#include <nanobind/nanobind.h>", "#include <nanobind/stl/vector.h>", "",
        '#include "easpec/generated.hpp"', "",
        "// ---- the steps: plain C++ ----",
        *steps_text(unit),
        "// ---- the nanobind adapter ----",
        "namespace nb = nanobind;", "namespace ops = easpec::ops;", "namespace gen = easpec::gen;",
        "using namespace nb::literals;", "",
        "namespace easpec::gen {", *unit.records_adapter, "}  // namespace easpec::gen", "",
        "// ---- the invariants of the covered definitions (what the adapters check when asked) ----",
        f"namespace {unit.namespace} {{", *invariants.lines, f"}}  // namespace {unit.namespace}", "",
        f"namespace {unit.namespace} {{", "namespace {", "", *adapters, "}  // namespace",
        f"}}  // namespace {unit.namespace}", "",
        f"NB_MODULE({agent.slot}_native, mod) {{",
        *defs,
        f"  mod.attr(\"STEPS\") = nb::make_tuple({table});",
        "  // (definition, step, the invariants it can check: bit k for INVARIANTS' k-th of the definition)",
        f"  mod.attr(\"CHECKS\") = nb::make_tuple({checks});",
        f"  mod.attr(\"INVARIANTS\") = nb::make_tuple({names});",
        f"  mod.attr(\"SITES\") = nb::make_tuple({site_list});",
        "  mod.def(\"set_blas\", [](std::uintptr_t dgemm, std::uintptr_t dgemv, std::uintptr_t dsyrk, std::uintptr_t ddot,",
        "                          std::uintptr_t dgesv) {",
        "    auto& r = easpec::ops::blas::routines();",
        "    r.dgemm = reinterpret_cast<decltype(r.dgemm)>(dgemm);",
        "    r.dgemv = reinterpret_cast<decltype(r.dgemv)>(dgemv);",
        "    r.dsyrk = reinterpret_cast<decltype(r.dsyrk)>(dsyrk);",
        "    r.ddot = reinterpret_cast<decltype(r.ddot)>(ddot);",
        "    r.dgesv = reinterpret_cast<decltype(r.dgesv)>(dgesv);",
        "  });",
        "  mod.def(\"set_lapack64\", [](std::uintptr_t dgesv64) {",
        "    easpec::ops::blas::routines().dgesv64 =",
        "        reinterpret_cast<decltype(easpec::ops::blas::routines().dgesv64)>(dgesv64);",
        "  });",
        "  mod.def(\"reset_blas\", [] { easpec::ops::blas::routines() = easpec::ops::blas::Routines(); });",
        "}", ""])
