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
records and step context into those structs and hands the outputs and memory writes back as the
Python step does, the fallbacks for the Python side to count. The C++ host (``cpp_host.py``)
runs the same steps with no Python. An element is covered when everything its step computes has
a C++ twin; the others (the virtual receptors: their work is OpenCV's, native already) stay
Python, and the module says which and why (``COVERAGE``, per kind of element; ``Coverage``, per
element definition and step). A task's guards are not part of any step: the scheduler evaluates
them (the generated Python guard methods) after the step, whichever language computed it, so a
task is covered when the behaviours it switches between are.

Frames are the checker's: the C++ values are untyped coordinates (``ops::Pose``, ``ops::Vec3``),
checked before any of this is written. This module emits text only; it imports no native code.
"""
from __future__ import annotations

from dataclasses import dataclass

from . import model
from . import spec_types as ty
from .fuse import Step, function_steps, fused_steps, step_table
from .source import Span


class Unsupported(Exception):
    """Something a step computes that the C++ target does not cover (the reason)."""


#: the operations (by their Python binding, module:function) that have a C++ twin in ops.hpp
NATIVE_OPERATIONS = frozenset({
    "kinematics:motors_to_joints", "kinematics:joints_to_motors", "kinematics:forward_kinematics",
    "kinematics:inverse_kinematics", "motion:admissible_joints", "motion:realisable_increment",
    "motion:limit_to_workspace", "motion:tracking_increment", "motion:lead", "conditions:held_for",
    "conditions:finite", "conditions:within_joint_limits", "conditions:translation_norm", "conditions:rotation_norm",
    "geometry:aligned", "geometry:waypoint", "geometry:next_waypoint", "geometry:moving_point",
    "estimation:tracked_position", "estimation:tracked_velocity", "estimation:tracked_acceleration",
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
        reads = ", ".join(f"gen::field<{ct}>(h, {string_literal(f)})" for f, ct in members)
        writes = ", ".join(f"nb::arg({string_literal(f)}) = gen::to_python(v.{f})" for f, _ in members)
        moving = {f for f, _ in members} == {"position", "velocity"}
        self.text += [f"struct {name} {{  // record {{ {', '.join(f for f, _ in t.fields)} }}",
                      *(f"  {ct} {f};" for f, ct in members),
                      *([f"  static {name} from(const ops::MovingPoint& p) {{ {name} r; r.position = p.position; "
                         "r.velocity = p.velocity; return r; }"] if moving else []),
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


def site_text(span: Span) -> str:
    """``FILE:LINE`` of a span: the ``// spec/FILE:LINE`` comments and the ``??`` sites."""
    return f"{span.file}:{span.line}"


def string_literal(text: str) -> str:
    """A C++ string literal of ``text`` (slots and spec lines: never code)."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'



class _StepWriter:
    """One step as the body of a C++ function: its reads, its named values, its writes."""

    def __init__(self, el: model.ElementDef, step: Step, operations: dict[str, model.Operation],
                 sites: list[tuple[str, ...]], records: Records | None = None,
                 constants: dict[str, model.ConstantDef] | None = None) -> None:
        self.el, self.step, self.operations, self.sites = el, step, operations, sites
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

    def type_of(self, t: ty.Ty) -> str:
        return cpp_type(t, self.records)

    # ---- expressions ----
    def expr(self, ir: model.IR) -> str:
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
        raise Unsupported(f"{type(ir).__name__.lower()} expressions")

    def _literal(self, ir: model.Lit) -> str:
        return cpp_literal(ir.python)

    def _ref(self, ir: model.Ref) -> str:
        if ir.space == "input":
            buffer = self.inputs[ir.slot]
            self.read_inputs[ir.slot] = self.type_of(buffer.type)
            return f"x_{ir.slot}"
        if ir.space == "memory":
            field = self.memory[ir.slot]
            if isinstance(field.type, ty.Opaque) and field.type.path == _KINEMATIC_MODEL:
                self.read_memory[ir.slot] = "model"
            else:
                self.read_memory[ir.slot] = self.type_of(field.type)
            return f"m_{ir.slot}"
        if ir.space == "local":
            return f"l_{ir.slot}"
        if ir.space == "constant":
            k = self.constants.get(ir.slot)
            if k is None or not isinstance(k.value, model.Lit) or k.type not in (ty.REAL, ty.INT, ty.BOOL):
                raise Unsupported(f"the constant {k.symbol.text() if k else ir.slot} (not a literal number)")
            self.read_constants[ir.slot] = f"{self.type_of(k.type)} k_{ir.slot} = {self._literal(k.value)};"
            return f"k_{ir.slot}"
        raise Unsupported(f"references to {ir.space} values")

    def _coalesce(self, ir: model.Coalesce) -> str:
        default = self.expr(ir.default)
        if ir.counted:
            self.sites.append(tuple(site_text(s) for s in (ir.span, *ir.also)))
        counted = f"(fell_back({len(self.sites) - 1}), {default})" if ir.counted else default
        if isinstance(ir.value, model.Lit):  # known now: `none ?? b` is b, `1 ?? b` is 1
            return counted if ir.value.python == "None" else self._literal(ir.value)
        value = self.expr(ir.value)
        return f"({value}.has_value() ? *{value} : {counted})"

    def _field(self, ir: model.Field) -> str:
        obj = self.expr(ir.obj)
        if not ir.name.isidentifier() or ir.name in CPP_WORDS:
            raise Unsupported(f"the record field {ir.name}")
        if ir.lifted:
            return f"when({obj}.has_value(), [&] {{ return {obj}->{ir.name}; }})"
        return f"{obj}.{ir.name}"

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
        if f == "ctx.age" and len(ir.args) == 1:
            self.uses_now = True
            return f"gen::age(t.now_us, t.{slot})"
        if f == "ctx.origin" and len(ir.args) == 1:
            return f"gen::origin(t.{slot})"
        if f == "ctx.at" and len(ir.args) == 2 and not ir.lifted:
            self.times[slot] = True
            return f"gen::at(t.{slot}, {self.expr(ir.args[1])})"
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
            return f"(-{self.expr(ir.args[0])})"
        lifted = set(ir.lifted)
        args = [f"*{self.expr(a)}" if i in lifted else self.expr(a) for i, a in enumerate(ir.args)]
        if f in _COMPARISONS:
            text = f"({args[0]} {_COMPARISONS[f]} {args[1]})"
        elif f in _ARITHMETIC:
            text = f"{_ARITHMETIC[f]}({args[0]}, {args[1]})"
        elif f in _PRIMITIVES:
            text = f"{_PRIMITIVES[f]}({', '.join(args)})"
        elif f.startswith("rt."):
            raise Unsupported(f"the primitive {f[f.index('.') + 1:]}")
        else:
            text = self._operation(f, args)
        if not lifted:
            return text
        ready = " && ".join(f"{self.expr(ir.args[i])}.has_value()" for i in sorted(lifted))
        return f"when({ready}, [&] {{ return {text}; }})"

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
            lines.append(f"  const auto l_{temp.slot} = {self.expr(temp.value)};  // {site_text(temp.span)}{what}")
        outputs = {b.slot: b for b in self.el.outputs}
        for w in self.step.writes:
            if w.kind == "output":
                target, t = "y", outputs[w.slot].type
                self.writes_outputs.append(w.slot)
            else:
                target, t = "n", self.memory[w.slot].type
                self.writes_memory.append(w.slot)
            value = self.expr(w.value)
            lines.append(f"  {target}.{w.slot} = gen::as<{self.field_type(t)}>({value});  "
                         f"// {site_text(w.span)}  {w.symbol}")
            through = self._passthrough(w.value) if w.kind == "memory" else None
            if through is not None:
                tested, slot = through
                self.raw_memory.add(slot)
                lines.append(f"  if (!{tested}.has_value()) fell_back.keep({string_literal(slot)});  // {slot} as it was")
        return lines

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
            lines.append(f"  const auto& x_{slot} = x.{slot};  // {site_text(b.span)}  {b.symbol.text()}")
        for slot, t in self.read_memory.items():
            field = self.memory[slot]
            read = f"auto& m_{slot} = *m.{slot};" if t == "model" else f"const auto& m_{slot} = m.{slot};"
            lines.append(f"  {read}  // {site_text(field.span)}  {field.name}")
        return lines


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


def _definition_struct(el: model.ElementDef, records: Records, members: list[list[str]],
                       field_types: dict[tuple[str, str], str]) -> list[str]:
    """The struct of an element definition: its Inputs, Outputs, Memory and Times (fields named
    by slot, typed by cpp_type, each with its spec line and symbol), then its steps (members)."""
    w = _StepWriter(el, Step("", (), (), ()), {}, [], records)  # (for the types)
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
            w = _StepWriter(el, step, operations, sites, records, constants)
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
                tuple(definitions), tuple(codes), tuple(sites), tuple(coverage), field_types)


def steps_text(unit: Unit) -> list[str]:
    """The plain C++ of a unit: its records and element definitions with their steps, in the
    agent's namespace, and its ?? sites (SITES)."""
    sites = ", ".join("{" + ", ".join(map(string_literal, group)) + "}" for group in unit.sites)
    return [f"namespace {unit.namespace} {{", "",
            "namespace ops = easpec::ops;", "namespace gen = easpec::gen;",
            "using gen::add, gen::sub, gen::mul, gen::div, gen::when;", "",
            "/// The spec lines of each ?? site a step counts (gen::Fallbacks::hit indexes it).",
            f"inline const std::vector<std::vector<const char*>> SITES = {{{sites}}};", "",
            *unit.records, *(line for _, text in unit.definitions for line in text),
            f"}}  // namespace {unit.namespace}", ""]


def _adapter(unit: Unit, code: StepCode, period_arg: str = "period") -> list[str]:
    """The nanobind entry point of one step: the scheduler's records and context into the step's
    structs, the step, its outputs and memory writes back as the Python step hands them."""
    d, ns = code.definition, unit.namespace
    name = f"{d}__{code.method}"
    lines = [f"nb::tuple {name}(nb::handle x, nb::handle m, double {period_arg}, nb::handle ctx) {{",
             f"  using E = {ns}::{d};", "  (void)ctx;", "  E::Inputs xi;", "  E::Memory mi, ni;", "  E::Times t;",
             f"  t.period = {period_arg};"]
    if code.uses_now:
        lines.append("  t.now_us = gen::now_us(ctx);")
    for slot, ct in code.inputs:
        lines.append(f"  xi.{slot} = gen::read<{ct}>(x, {string_literal(slot)});")
    for slot, ct in code.memory:
        if slot in code.raw:
            lines.append(f"  nb::object mo_{slot} = m.attr({string_literal(slot)});")
            lines.append(f"  mi.{slot} = gen::cast<{ct}>(mo_{slot});")
        elif ct == "model":
            lines.append(f"  mi.{slot} = gen::model(m, {string_literal(slot)});")
        else:
            lines.append(f"  mi.{slot} = gen::read<{ct}>(m, {string_literal(slot)});")
    for slot, history in code.times:
        v = value_type(unit.field_types[(d, slot)])
        lines.append(f"  t.{slot} = gen::input_time<{v}>(ctx, {string_literal(slot)}, {'true' if history else 'false'});")
    lines += ["  gen::Fallbacks fell_back;", f"  const E::Outputs y = E::{code.method}(xi, mi, ni, t, fell_back);",
              "  nb::dict out, mem;"]
    lines += [f"  out[{string_literal(s)}] = gen::to_python(y.{s});" for s in code.outputs]
    for s in code.writes:
        if s in code.raw:
            lines.append(f"  mem[{string_literal(s)}] = fell_back.was_kept({string_literal(s)}) ? mo_{s} : gen::to_python(ni.{s});")
        else:
            lines.append(f"  mem[{string_literal(s)}] = gen::to_python(ni.{s});")
    lines += ["  return nb::make_tuple(out, mem, fell_back.hit);", "}", ""]
    return lines


def generate_cpp(spec: model.CheckedSpec, agent: model.AgentDef, version: str) -> tuple[str, tuple[Coverage, ...]]:
    """The C++ translation unit of ``agent``'s covered steps (plain C++ steps and their nanobind
    adapters: the module spec-run --target cpp loads), and what it covers."""
    unit = build_unit(spec, agent)
    return _module(spec, agent, version, unit), unit.coverage


def _module(spec: model.CheckedSpec, agent: model.AgentDef, version: str, unit: Unit) -> str:
    said = [f"//   {c.definition}: " + (", ".join(c.steps) or "nothing")
            + "".join(f"; not {s} ({why})" for s, why in c.missing) for c in unit.coverage]
    exported = [(c.definition, c.method, f"{c.definition}__{c.method}") for c in unit.steps]
    defs = [f'  mod.def("{name}", &{unit.namespace}::{name}, "x"_a, "m"_a, "period"_a, "ctx"_a);'
            for _, _, name in exported]
    table = ", ".join(f"nb::make_tuple({string_literal(d)}, {string_literal(s)}, {string_literal(n)})" for d, s, n in exported)
    site_list = ", ".join("nb::make_tuple(" + ", ".join(map(string_literal, group)) + ")" for group in unit.sites)
    adapters = [line for code in unit.steps for line in _adapter(unit, code)]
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
        f"namespace {unit.namespace} {{", "namespace {", "", *adapters, "}  // namespace",
        f"}}  // namespace {unit.namespace}", "",
        f"NB_MODULE({agent.slot}_native, mod) {{",
        *defs,
        f"  mod.attr(\"STEPS\") = nb::make_tuple({table});",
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
