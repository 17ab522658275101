"""The C++ target (``spec-compile --target cpp``): the fused steps of an agent's elements as C++
on the native operations (native/include/easpec/ops.hpp, the bit-for-bit twins of the Python
ones), one function per element definition and step, each line with its ``// spec/FILE:LINE``.

The same lowering as the Python target's (fuse.py: one step, shared values computed once, every
value on its own spec line) written in another language: a step's inputs and memory are read from
the records the scheduler gives it, its ``??`` fallbacks are returned by site for the Python side
to count as the Python target counts them, its outputs and memory writes are handed back as the
Python step's are. An element is covered when everything its step computes has a C++ twin; the
others (the virtual receptors: their work is OpenCV's, native already) stay Python, and the
module says which and why (``COVERAGE``).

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
    "motion:limit_to_workspace", "conditions:held_for", "conditions:finite", "conditions:within_joint_limits",
    "conditions:translation_norm", "conditions:rotation_norm", "geometry:aligned",
})
#: the language's primitives (rt.*) that have one
_PRIMITIVES = {"rt.compose": "ops::compose", "rt.inverse": "ops::inverse", "rt.transform_point": "ops::transform_point"}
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


def cpp_type(t: ty.Ty) -> str:
    """The C++ type of a value of the language's type ``t`` (Unsupported: none yet)."""
    if t == ty.REAL:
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
    if isinstance(t, ty.OptionalT):
        return f"std::optional<{cpp_type(t.inner)}>"
    raise Unsupported(f"values of type {t}")


def _site(span: Span) -> str:
    return f"{span.file}:{span.line}"


def _string(text: str) -> str:
    """A C++ string literal of ``text`` (slots and spec lines: never code)."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'



class _StepWriter:
    """One step as the body of a C++ function: its reads, its named values, its writes."""

    def __init__(self, el: model.ElementDef, step: Step, operations: dict[str, model.Operation],
                 sites: list[tuple[str, ...]]) -> None:
        self.el, self.step, self.operations, self.sites = el, step, operations, sites
        self.inputs = {b.slot: b for b in el.inputs}
        self.memory = {f.slot: f for f in el.memory}
        self.read_inputs: dict[str, str] = {}
        self.read_memory: dict[str, str] = {}
        self.uses_period = False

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
            self.read_inputs[ir.slot] = cpp_type(buffer.type)
            return f"x_{ir.slot}"
        if ir.space == "memory":
            field = self.memory[ir.slot]
            if isinstance(field.type, ty.Opaque) and field.type.path == _KINEMATIC_MODEL:
                self.read_memory[ir.slot] = "model"
            else:
                self.read_memory[ir.slot] = cpp_type(field.type)
            return f"m_{ir.slot}"
        if ir.space == "local":
            return f"l_{ir.slot}"
        raise Unsupported(f"references to {ir.space} values")

    def _coalesce(self, ir: model.Coalesce) -> str:
        default = self.expr(ir.default)
        self.sites.append(tuple(_site(s) for s in (ir.span, *ir.also)))
        counted = f"(fell_back({len(self.sites) - 1}), {default})"
        if isinstance(ir.value, model.Lit):  # known now: `none ?? b` is b, `1 ?? b` is 1
            return counted if ir.value.python == "None" else self._literal(ir.value)
        value = self.expr(ir.value)
        return f"({value}.has_value() ? *{value} : {counted})"

    def _op(self, ir: model.Op) -> str:
        f = ir.function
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
        elif f.startswith("rt.") or f.startswith("ctx."):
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
    def body(self) -> list[str]:
        lines = []
        for temp in self.step.temps:
            what = f"  {temp.symbol}" if temp.symbol else ""
            lines.append(f"  const auto l_{temp.slot} = {self.expr(temp.value)};  // {_site(temp.span)}{what}")
        for w in self.step.writes:
            target = "out" if w.kind == "output" else "mem"
            lines.append(f"  {target}[{_string(w.slot)}] = gen::to_python({self.expr(w.value)});  "
                         f"// {_site(w.span)}  {w.symbol}")
        return lines

    def reads(self) -> list[str]:
        lines = []
        for slot, t in self.read_inputs.items():
            lines.append(f"  const auto x_{slot} = gen::read<{t}>(x, {_string(slot)});  "
                         f"// {_site(self.inputs[slot].span)}  {self.inputs[slot].symbol.text()}")
        for slot, t in self.read_memory.items():
            field = self.memory[slot]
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
    sites: list[tuple[str, ...]] = []
    functions: list[str] = []
    exported: list[tuple[str, str, str]] = []  # (definition, step, C++ function)
    coverage = []
    for el in agent.elements:
        if el.definition != el.slot or el.kind.is_device:
            continue
        covered, missing = [], []
        for step in _steps(el):
            mark = len(sites)
            w = _StepWriter(el, step, operations, sites)
            try:
                body = w.body()
                reads = w.reads()
            except Unsupported as exc:
                del sites[mark:]
                missing.append((step.name, str(exc)))
                continue
            name = _function_name(el, step)
            symbols = ", ".join(fn.symbol.text() for fn in el.functions if fn.slot in step.functions)
            functions += [f"// {el.symbol.text()}: {symbols}",
                          f"nb::tuple {name}(nb::handle x, nb::handle m, double period) {{",
                          "  (void)period;", "  gen::Fallbacks fell_back;", *reads, "  nb::dict out, mem;", *body,
                          "  return nb::make_tuple(out, mem, fell_back.hit);", "}", ""]
            exported.append((el.definition, step.name, name))
            covered.append(step.name)
        coverage.append(Coverage(el.definition, tuple(covered), tuple(missing)))
    return _module(spec, agent, version, functions, exported, sites, coverage), tuple(coverage)


def _module(spec: model.CheckedSpec, agent: model.AgentDef, version: str, functions: list[str],
            exported: list[tuple[str, str, str]], sites: list[tuple[str, ...]], coverage: list[Coverage]) -> str:
    said = [f"//   {c.definition}: " + (", ".join(c.steps) or "nothing")
            + "".join(f"; not {s} ({why})" for s, why in c.missing) for c in coverage]
    defs = [f'  mod.def("{name}", &{name}, "x"_a, "m"_a, "period"_a);' for _, _, name in exported]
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
        "  mod.def(\"reset_blas\", [] { ops::blas::routines() = ops::blas::Routines(); });",
        "}", ""])
