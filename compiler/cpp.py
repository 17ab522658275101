"""The C++ target (``spec-compile --target cpp``): the fused steps of an agent's elements as C++
on the native operations (native/include/easpec/ops.hpp, the bit-for-bit twins of the Python
ones), one function per element definition and step, each line with its ``// spec/FILE:LINE``.

The same lowering as the Python target's (fuse.py: one step, shared values computed once, every
value on its own spec line) written in another language: a step's inputs and memory are read from
the records the scheduler gives it, its ``??`` fallbacks are returned by site for the Python side
to count as the Python target counts them, its outputs and memory writes are handed back as the
Python step's are. A step reads the step's times (``now``, ``new``, ``age``, ``origin``, ``at``)
from the scheduler's step context, as the Python step does. An element is covered when everything
its step computes has a C++ twin; the others (the virtual receptors: their work is OpenCV's,
native already) stay Python, and the module says which and why (``COVERAGE``, per kind of
element; ``Coverage``, per element definition and step). A task's guards are not part of any
step: the scheduler evaluates them (the generated Python guard methods) after the step,
whichever language computed it, so a task is covered when the behaviours it switches between are.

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
#: the step's times (runtime/agent.py:StepContext), read from the context the scheduler passes
_TIMES = {"ctx.new": "gen::is_new", "ctx.age": "gen::age", "ctx.origin": "gen::origin"}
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
    """The record types of one translation unit: a C++ struct each, read from a Python Record
    field by field and handed back as one."""

    def __init__(self) -> None:
        self.structs: dict[ty.RecordT, str] = {}
        self.text: list[str] = []

    def struct(self, t: ty.RecordT) -> str:
        key = ty.RecordT(t.fields)
        name = self.structs.get(key)
        if name is not None:
            return name
        for field, _ in t.fields:
            if not field.isidentifier() or not field.isascii() or field in _CPP_WORDS:
                raise Unsupported(f"the record field name {field}")
        members = [(field, cpp_type(ft, self)) for field, ft in t.fields]
        name = self.structs[key] = f"rec_{len(self.structs) + 1}"
        reads = ", ".join(f"gen::field<{ct}>(h, {_string(f)})" for f, ct in members)
        writes = ", ".join(f"nb::arg({_string(f)}) = gen::to_python({f})" for f, _ in members)
        self.text += [f"struct {name} {{  // record {{ {', '.join(f for f, _ in t.fields)} }}",
                      *(f"  {ct} {f};" for f, ct in members),
                      f"  static {name} from_python(nb::handle h) {{ return {{{reads}}}; }}",
                      f"  nb::object to_python() const {{ return gen::record_type()({writes}); }}",
                      "};", ""]
        return name


_CPP_WORDS = frozenset({"auto", "bool", "break", "case", "char", "class", "const", "default", "delete", "do",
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
    if t == ty.BUILTINS["features"]:
        return "ops::Features"
    if isinstance(t, ty.OptionalT):
        return f"std::optional<{cpp_type(t.inner, records)}>"
    if isinstance(t, ty.Trajectory) and isinstance(t.inner, ty.Transform):
        return "std::vector<ops::Pose>"
    if isinstance(t, ty.RecordT) and records is not None:
        return records.struct(t)
    raise Unsupported(f"values of type {t}")


def _site(span: Span) -> str:
    return f"{span.file}:{span.line}"


def _string(text: str) -> str:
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
            return "period"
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
        text = ir.python
        if text in ("True", "False"):
            return text.lower()
        try:
            float(text)
        except ValueError:
            raise Unsupported(f"the literal {text}") from None
        return text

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
        self.sites.append(tuple(_site(s) for s in (ir.span, *ir.also)))
        counted = f"(fell_back({len(self.sites) - 1}), {default})"
        if isinstance(ir.value, model.Lit):  # known now: `none ?? b` is b, `1 ?? b` is 1
            return counted if ir.value.python == "None" else self._literal(ir.value)
        value = self.expr(ir.value)
        return f"({value}.has_value() ? *{value} : {counted})"

    def _field(self, ir: model.Field) -> str:
        obj = self.expr(ir.obj)
        if not ir.name.isidentifier() or ir.name in _CPP_WORDS:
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
        slot = _string(buffer.slot)
        if f in _TIMES and len(ir.args) == 1:
            return f"{_TIMES[f]}(ctx, {slot})"
        if f == "ctx.at" and len(ir.args) == 2:
            t = self.type_of(self.inputs[buffer.slot].type)
            return f"gen::at<{t}>(ctx, {slot}, {self.expr(ir.args[1])})"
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
        """A write whose value may be a real memory field's own Python object (``x ?? m.f`` with f
        real: an int initial value stays the int it is, as in the Python step): (the optional
        tested, the field), else None."""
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
            lines.append(f"  const auto l_{temp.slot} = {self.expr(temp.value)};  // {_site(temp.span)}{what}")
        for w in self.step.writes:
            target = "out" if w.kind == "output" else "mem"
            value = f"gen::to_python({self.expr(w.value)})"
            through = self._passthrough(w.value)
            if through is not None:
                tested, slot = through
                self.raw_memory.add(slot)
                value = f"({tested}.has_value() ? {value} : mo_{slot})"
            lines.append(f"  {target}[{_string(w.slot)}] = {value};  // {_site(w.span)}  {w.symbol}")
        return lines

    def reads(self) -> list[str]:
        lines = [f"  static constexpr {text}" for text in self.read_constants.values()]
        if self.uses_now:
            lines.append("  const double now = gen::now(ctx);")
        for slot, t in self.read_inputs.items():
            lines.append(f"  const auto x_{slot} = gen::read<{t}>(x, {_string(slot)});  "
                         f"// {_site(self.inputs[slot].span)}  {self.inputs[slot].symbol.text()}")
        for slot, t in self.read_memory.items():
            field = self.memory[slot]
            if slot in self.raw_memory:
                lines.append(f"  nb::object mo_{slot} = m.attr({_string(slot)});")
                read = f"gen::cast<{t}>(mo_{slot})"
            else:
                read = f"gen::model(m, {_string(slot)})" if t == "model" else f"gen::read<{t}>(m, {_string(slot)})"
            kind = "auto&" if t == "model" else "auto"
            lines.append(f"  {kind} m_{slot} = {read};  // {_site(field.span)}  {field.name}")
        return lines


def _steps(el: model.ElementDef) -> tuple[Step, ...]:
    """The steps the Python target's table computes (step_table), by their method names: fused
    steps, and the steps of a single function."""
    wanted = dict.fromkeys(method for _, method in step_table(el))
    found = {s.name: s for s in (*fused_steps(el), *function_steps(el)) if s.name in wanted}
    return tuple(found[m] for m in wanted if m in found)


def _function_name(el: model.ElementDef, step: Step) -> str:
    return f"{el.definition}__{step.name}"


def generate_cpp(spec: model.CheckedSpec, agent: model.AgentDef, version: str) -> tuple[str, tuple[Coverage, ...]]:
    """The C++ translation unit of ``agent``'s covered steps, and what it covers."""
    operations = {op.slot: op for op in spec.operations}
    constants = {k.slot: k for k in spec.constants}
    records = Records()
    sites: list[tuple[str, ...]] = []
    functions: list[str] = []
    exported: list[tuple[str, str, str]] = []  # (definition, step, C++ function)
    coverage = []
    for el in agent.elements:
        if el.definition != el.slot or el.kind.is_device:
            continue
        covered, missing = [], []
        for step in _steps(el):
            if el.kind == "virtual_receptor":
                missing.append((step.name, "a virtual receptor: its work is OpenCV's on images (stays in Python)"))
                continue
            mark, structs = len(sites), (dict(records.structs), len(records.text))
            w = _StepWriter(el, step, operations, sites, records, constants)
            try:
                body = w.body()
                reads = w.reads()
            except Unsupported as exc:
                del sites[mark:]
                records.structs, records.text[structs[1]:] = structs[0], []
                missing.append((step.name, str(exc)))
                continue
            name = _function_name(el, step)
            symbols = ", ".join(fn.symbol.text() for fn in el.functions if fn.slot in step.functions)
            functions += [f"// {el.symbol.text()}: {symbols}",
                          f"nb::tuple {name}(nb::handle x, nb::handle m, double period, nb::handle ctx) {{",
                          "  (void)period, (void)ctx;", "  gen::Fallbacks fell_back;", *reads, "  nb::dict out, mem;",
                          *body,
                          "  return nb::make_tuple(out, mem, fell_back.hit);", "}", ""]
            exported.append((el.definition, step.name, name))
            covered.append(step.name)
        coverage.append(Coverage(el.definition, tuple(covered), tuple(missing)))
    return _module(spec, agent, version, records.text + functions, exported, sites, coverage), tuple(coverage)


def _module(spec: model.CheckedSpec, agent: model.AgentDef, version: str, functions: list[str],
            exported: list[tuple[str, str, str]], sites: list[tuple[str, ...]], coverage: list[Coverage]) -> str:
    said = [f"//   {c.definition}: " + (", ".join(c.steps) or "nothing")
            + "".join(f"; not {s} ({why})" for s, why in c.missing) for c in coverage]
    defs = [f'  mod.def("{name}", &{name}, "x"_a, "m"_a, "period"_a, "ctx"_a);' for _, _, name in exported]
    table = ", ".join(f"nb::make_tuple({_string(d)}, {_string(s)}, {_string(n)})" for d, s, n in exported)
    site_list = ", ".join("nb::make_tuple(" + ", ".join(map(_string, group)) + ")" for group in sites)
    return "\n".join([
        f"// {spec.source}, agent {agent.symbol.text()}: its steps in C++ (spec-compile --target cpp, easpec {version}).",
        "// Generated: do not edit. What it covers, by element definition and step:",
        *said,
        "#include <cstdint>", "#include <optional>", "",
        "#include <nanobind/nanobind.h>", "#include <nanobind/stl/vector.h>", "",
        '#include "easpec/generated.hpp"', "",
        "namespace nb = nanobind;", "namespace ops = easpec::ops;", "namespace gen = easpec::gen;",
        "using namespace nb::literals;", "using gen::add, gen::sub, gen::mul, gen::div, gen::when;", "",
        "namespace {", "", *functions, "}  // namespace", "",
        f"NB_MODULE({agent.slot}_native, mod) {{",
        *defs,
        f"  mod.attr(\"STEPS\") = nb::make_tuple({table});",
        f"  mod.attr(\"SITES\") = nb::make_tuple({site_list});",
        "  mod.def(\"set_blas\", [](std::uintptr_t dgemm, std::uintptr_t dgemv, std::uintptr_t dsyrk, std::uintptr_t ddot,",
        "                          std::uintptr_t dgesv) {",
        "    auto& r = ops::blas::routines();",
        "    r.dgemm = reinterpret_cast<decltype(r.dgemm)>(dgemm);",
        "    r.dgemv = reinterpret_cast<decltype(r.dgemv)>(dgemv);",
        "    r.dsyrk = reinterpret_cast<decltype(r.dsyrk)>(dsyrk);",
        "    r.ddot = reinterpret_cast<decltype(r.ddot)>(ddot);",
        "    r.dgesv = reinterpret_cast<decltype(r.dgesv)>(dgesv);",
        "  });",
        "  mod.def(\"set_lapack64\", [](std::uintptr_t dgesv64) {",
        "    ops::blas::routines().dgesv64 = reinterpret_cast<decltype(ops::blas::routines().dgesv64)>(dgesv64);",
        "  });",
        "  mod.def(\"reset_blas\", [] { ops::blas::routines() = ops::blas::Routines(); });",
        "}", ""])
