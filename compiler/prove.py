"""What the checker proves about the guards of a task, with the Z3 SMT solver.

A guard (a bool IR over instant-i values) becomes a Z3 formula: int, real and bool input buffers
and memory fields are variables, an optional one has a second, bool, variable "is none";
arithmetic, comparisons, ``and``/``or``/``not``, ``is none`` and ``??`` are translated exactly;
``period`` is the element's period. Anything else (a bound operation such as a norm, a record
field, a constant) becomes an uninterpreted value, the same one wherever the same expression
occurs: unconstrained, so every proof holds whatever the operation computes, and what cannot be
proved is reported as "may" (a warning), never as a fact.
"""
from __future__ import annotations

import ctypes
import importlib.util
import os
import sys
from fractions import Fraction
from pathlib import Path
from typing import Any


def _load_z3_library() -> None:
    """Load the z3 wheel's libz3 bound to its own symbols (RTLD_DEEPBIND), before the z3 module
    loads it. Mesa's software renderer (MuJoCo's offscreen cameras) links LLVM, which links the
    system's libz3: in a process that rendered before its first compile, the wheel's libz3 loaded
    after it would bind part of its code to that other version and abort the process at the first
    numeral it prints (std::bad_variant_access)."""
    if not sys.platform.startswith("linux") or not hasattr(os, "RTLD_DEEPBIND"):
        return
    spec = importlib.util.find_spec("z3")
    if spec is None or not spec.submodule_search_locations:
        return
    lib = Path(next(iter(spec.submodule_search_locations))) / "lib"
    for candidate in sorted(lib.glob("libz3.so.*")) + [lib / "libz3.so"]:  # the file z3core opens first
        if candidate.is_file():
            try:
                ctypes.CDLL(str(candidate), mode=os.RTLD_NOW | os.RTLD_DEEPBIND)
            except OSError:  # z3 itself will say what is wrong with it
                pass
            return


_load_z3_library()
import z3  # noqa: E402  (after its library)

from . import model  # noqa: E402
from . import spec_types as ty  # noqa: E402
from .diagnostics import DiagnosticSink  # noqa: E402

#: a solver gives up after this long (ms): the guard is then reported as not proved
TIMEOUT_MS = 2000

_COMPARE = {"rt.lt": lambda a, b: a < b, "rt.le": lambda a, b: a <= b, "rt.gt": lambda a, b: a > b,
            "rt.ge": lambda a, b: a >= b, "rt.eq": lambda a, b: a == b, "rt.ne": lambda a, b: a != b}
_ARITH = {"rt.add": lambda a, b: a + b, "rt.sub": lambda a, b: a - b, "rt.mul": lambda a, b: a * b,
          "rt.div": lambda a, b: a / b}


class GuardProver:
    """Translates the guards of one control subsystem ``element``; ``results`` gives the result
    type of each bound operation (by slot), to know which may be none."""

    def __init__(self, element: model.ElementDef, results: dict[str, ty.Ty]) -> None:
        self.results = results
        self.period = Fraction(element.period_us, 1_000_000)
        self.types: dict[tuple[str, str], tuple[ty.Ty, str]] = {}
        for b in element.inputs:
            self.types[("input", b.slot)] = (b.type, b.symbol.text())
        for f in element.memory:
            self.types[("memory", f.slot)] = (f.type, f"{element.symbol.text()}.{f.name}")
        self._opaque: dict[tuple[Any, str], z3.ExprRef] = {}
        self._named: dict[str, z3.ExprRef] = {}

    # ---- translation ----
    def _var(self, name: str, sort: z3.SortRef) -> z3.ExprRef:
        v = self._named.get(name)
        if v is None:
            v = self._named[name] = z3.Const(name, sort)
        return v

    def _unknown(self, ir: model.IR, sort: z3.SortRef, what: str) -> z3.ExprRef:
        """An uninterpreted value of ``ir`` (the same for equal expressions)."""
        key = (ir, str(sort) + what)
        v = self._opaque.get(key)
        if v is None:
            v = self._opaque[key] = z3.Const(f"{_describe(ir)}{what}#{len(self._opaque) + 1}", sort)
        return v

    def _sort(self, t: ty.Ty) -> z3.SortRef | None:
        t = ty.strip_optional(t)[0]
        if t == ty.BOOL:
            return z3.BoolSort()
        if t == ty.INT:
            return z3.IntSort()
        if t == ty.REAL or isinstance(t, ty.Coordinate):
            return z3.RealSort()
        return None

    def is_none(self, ir: model.IR) -> z3.BoolRef:
        if isinstance(ir, model.Lit):
            return z3.BoolVal(ir.python == "None")
        if isinstance(ir, model.Ref) and (ir.space, ir.slot) in self.types:
            t, name = self.types[(ir.space, ir.slot)]
            return self._var(f"{name} is none", z3.BoolSort()) if isinstance(t, ty.OptionalT) else z3.BoolVal(False)
        if isinstance(ir, model.Coalesce):
            return z3.And(self.is_none(ir.value), self.is_none(ir.default))
        if isinstance(ir, model.Conditional):
            return z3.If(self.value(ir.condition, z3.BoolSort()), self.is_none(ir.then), self.is_none(ir.otherwise))
        if isinstance(ir, model.Op):
            lifted = [self.is_none(ir.args[i]) for i in ir.lifted]
            if ir.function.startswith("rt.") or ir.function in ("ctx.now", "ctx.new"):
                return z3.Or(*lifted) if lifted else z3.BoolVal(False)
            # an operation's optional result, or age/origin/at of an input (none before its first value)
            own = isinstance(self.results.get(ir.function), ty.OptionalT) or ir.function.startswith("ctx.")
            if own:
                lifted.append(self._unknown(ir, z3.BoolSort(), " is none"))
            return z3.Or(*lifted) if lifted else z3.BoolVal(False)
        if isinstance(ir, (model.PeriodSeconds, model.ListLit)):
            return z3.BoolVal(False)
        return self._unknown(ir, z3.BoolSort(), " is none")

    def value(self, ir: model.IR, sort: z3.SortRef) -> z3.ExprRef:
        """``ir`` as a Z3 term of ``sort`` (bool, or real for numbers: ints are coerced)."""
        if isinstance(ir, model.Lit):
            if ir.python in ("True", "False"):
                return z3.BoolVal(ir.python == "True")
            try:
                return z3.RealVal(Fraction(ir.python)) if sort == z3.RealSort() else self._unknown(ir, sort, "")
            except ValueError:
                return self._unknown(ir, sort, "")
        if isinstance(ir, model.PeriodSeconds) and sort == z3.RealSort():
            return z3.RealVal(self.period)
        if isinstance(ir, model.Ref) and (ir.space, ir.slot) in self.types:
            t, name = self.types[(ir.space, ir.slot)]
            own = self._sort(t)
            if own is not None and (own == sort or (own == z3.IntSort() and sort == z3.RealSort())):
                v = self._var(name, own)
                return z3.ToReal(v) if own != sort else v
        if isinstance(ir, model.Coalesce):
            return z3.If(self.is_none(ir.value), self.value(ir.default, sort), self.value(ir.value, sort))
        if isinstance(ir, model.Conditional):
            return z3.If(self.value(ir.condition, z3.BoolSort()), self.value(ir.then, sort),
                         self.value(ir.otherwise, sort))
        if isinstance(ir, model.Op):
            args = ir.args
            if ir.function in ("rt.and", "rt.or") and sort == z3.BoolSort():
                parts = [self.value(a, sort) for a in args]
                return z3.And(*parts) if ir.function == "rt.and" else z3.Or(*parts)
            if ir.function == "rt.not" and sort == z3.BoolSort():
                return z3.Not(self.value(args[0], sort))
            if ir.function == "rt.is_none" and sort == z3.BoolSort():
                return self.is_none(args[0])
            if ir.function in _COMPARE and sort == z3.BoolSort():
                kind = z3.BoolSort() if ir.function in ("rt.eq", "rt.ne") and _is_bool(args[0]) else z3.RealSort()
                return _COMPARE[ir.function](self.value(args[0], kind), self.value(args[1], kind))
            if ir.function in _ARITH and sort == z3.RealSort():
                return _ARITH[ir.function](self.value(args[0], sort), self.value(args[1], sort))
            if ir.function == "rt.neg" and sort == z3.RealSort():
                return -self.value(args[0], sort)
        return self._unknown(ir, sort, "")

    def formula(self, guard: model.IR) -> z3.BoolRef:
        return self.value(guard, z3.BoolSort())

    # ---- proofs ----
    def _solve(self, *facts: z3.BoolRef) -> tuple[z3.CheckSatResult, str]:
        solver = z3.Solver()
        solver.set("timeout", TIMEOUT_MS)
        solver.add(*facts)
        result = solver.check()
        return result, (_witness(solver.model()) if result == z3.sat else "")

    def check(self, transitions: list[model.TransitionDef], sink: DiagnosticSink) -> None:
        """Warn of guards that never hold, always hold, or may hold together out of one state."""
        for t in transitions:
            g = self.formula(t.guard)
            result, _ = self._solve(g)
            if result == z3.unsat:
                sink.report("guard-never", t.span, f"{t.source} -> {t.target} can never fire: its condition "
                            f"({t.condition}) is false for every value of what it reads",
                            "correct the condition, or remove the transition")
                continue
            result, _ = self._solve(z3.Not(g))
            if result == z3.unsat:
                sink.report("guard-always", t.span, f"{t.source} -> {t.target} fires at the first step of "
                            f"{t.source}: its condition ({t.condition}) holds for every value",
                            f"{t.source} then runs one step only; if that is meant, write `when true`")
        for i, first in enumerate(transitions):
            for second in transitions[i + 1:]:
                if first.source != second.source or first.target == second.target:
                    continue
                result, witness = self._solve(self.formula(first.guard), self.formula(second.guard))
                if result == z3.unsat:
                    continue
                how = f"e.g. {witness}" if witness else "the solver could not decide"
                sink.report("guard-overlap", second.span,
                            f"the conditions of {first.source} -> {first.target} and {second.source} -> "
                            f"{second.target} may both hold ({how}): the first written, to {first.target}, "
                            f"is taken", "make the conditions exclusive, or order the transitions as meant")


def _is_bool(ir: model.IR) -> bool:
    if isinstance(ir, model.Lit):
        return ir.python in ("True", "False")
    if isinstance(ir, model.Conditional):
        return _is_bool(ir.then) or _is_bool(ir.otherwise)
    return isinstance(ir, model.Op) and ir.function in ("rt.and", "rt.or", "rt.not", "rt.is_none", *_COMPARE)


def _describe(ir: model.IR) -> str:
    if isinstance(ir, model.Op):
        return ir.function.removeprefix("op_").removeprefix("rt.") + "(...)"
    if isinstance(ir, model.Field):
        return f"(...).{ir.name}"
    if isinstance(ir, model.Ref):
        return ir.slot
    return type(ir).__name__.lower()


def _witness(m: z3.ModelRef) -> str:
    """The named values of a model, as ``name = value``, sorted (the solver's own names skipped)."""
    parts = []
    for d in sorted(m.decls(), key=lambda d: d.name()):
        name, v = d.name(), m[d]
        if "#" in name:
            continue  # an uninterpreted value of an operation: any value
        if name.endswith(" is none"):
            parts.append(f"{name.removesuffix(' is none')} {'is' if z3.is_true(v) else 'is not'} none")
            continue
        if z3.is_rational_value(v):
            frac = v.as_fraction()
            text = str(frac.numerator) if frac.denominator == 1 else f"{float(frac):g}"
        else:
            text = str(v)
        parts.append(f"{name} = {text}")
    return ", ".join(parts)
