"""Checked model -> Python source of one module per agent, through Jinja2 templates.

Emitters return strings; only the CLI writes files. The output names its source and the compiler
version, carries ``# <spec>:LINE`` comments, and contains no timestamp or absolute path, so that
compiling twice gives byte-identical modules.
"""
from __future__ import annotations

import functools
import keyword
import re

import jinja2

from . import __version__, model
from . import types as ty
from .fuse import fused_steps

_SAFE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class CodegenError(RuntimeError):
    """An identifier that should have been rejected by the checker reached the generator."""


#: Attributes of easpec.runtime.values.Record, the type of ``x`` and ``m``: a memory field of one of
#: these names is read by subscript, as ``m.values`` is the Mapping method.
_RECORD_METHODS = frozenset({"get", "items", "keys", "replace", "values"})


def _ident(name: str) -> str:
    if not _SAFE_NAME.match(name) or keyword.iskeyword(name):
        raise CodegenError(f"unsafe identifier {name!r}")
    return name


def _field_key(name: str) -> str:
    """A record field name: emitted as a string key (``r['lambda']``), so a keyword is fine."""
    if not _SAFE_NAME.match(name):
        raise CodegenError(f"unsafe record field name {name!r}")
    return name


def _text(s: str) -> str:
    """Text for a comment or docstring (the spec's file name): ASCII, escaped, one line, no quote."""
    return ascii(str(s))[1:-1].replace('"', '\\"')


@functools.lru_cache(maxsize=1)
def _env() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("easpec.compiler", "templates"),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
    )
    env.filters["ident"] = _ident
    env.filters["pystr"] = lambda s: repr(str(s))
    env.filters["pyrepr"] = repr
    env.filters["text"] = _text
    return env


def emit_expr(ir: model.IR) -> str:
    """IR -> a Python expression over the function's inputs ``x``, memory ``m`` and locals."""
    if isinstance(ir, model.Lit):
        return ir.python
    if isinstance(ir, model.PeriodSeconds):
        return "period"
    if isinstance(ir, model.Ref):
        slot = _ident(ir.slot)
        if ir.space in ("input", "memory") and slot in _RECORD_METHODS:  # m.values would be the method
            return f"{'x' if ir.space == 'input' else 'm'}[{slot!r}]"
        return {"input": f"x.{slot}", "memory": f"m.{slot}", "local": slot, "constant": slot}[ir.space]
    if isinstance(ir, model.ListLit):
        items = ", ".join(emit_expr(i) for i in ir.items)
        return f"_rt.vector(({items},))" if ir.kind == "vector" else f"_rt.trajectory(({items},))"
    if isinstance(ir, model.Field):
        obj = emit_expr(ir.obj)
        if ir.lifted:
            return f"_rt.lift(_rt.record_field, (0,), {obj}, {_field_key(ir.name)!r})"
        return f"{obj}[{_field_key(ir.name)!r}]"
    if isinstance(ir, model.Coalesce):
        return f"_rt.fallback({emit_expr(ir.value)}, {emit_expr(ir.default)}, {ir.site!r})"
    if isinstance(ir, model.Op):
        fn = ir.function
        fn = "_rt." + _ident(fn[3:]) if fn.startswith("rt.") else _ident(fn)
        args = ", ".join(emit_expr(a) for a in ir.args)
        if ir.lifted:
            return f"_rt.lift({fn}, {ir.lifted!r}, {args})"
        return f"{fn}({args})"
    raise CodegenError(f"unknown IR node {ir!r}")


def emit_type(t: ty.Ty) -> str:
    """A runtime type descriptor (easpec.runtime.types) for debug-mode checks of buffer writes."""
    if isinstance(t, ty.Scalar):
        return f"_types.Scalar({t.name!r})"
    if isinstance(t, ty.Array):
        return f"_types.Array({t.kind!r}, {t.dims!r})"
    if isinstance(t, ty.Builtin):
        return f"_types.{'SegmentsType' if t.name == 'segments' else 'FeaturesType'}()"
    if isinstance(t, ty.Transform):
        return f"_types.TransformType({str(t.reference)!r}, {str(t.frame)!r})"
    if isinstance(t, ty.Position):
        return f"_types.PositionType({str(t.reference)!r}, {str(t.frame)!r})"
    if isinstance(t, ty.OptionalT):
        return f"_types.OptionalType({emit_type(t.inner)})"
    if isinstance(t, ty.Trajectory):
        return f"_types.TrajectoryType({emit_type(t.inner)})"
    if isinstance(t, ty.RecordT):
        fields = ", ".join(f"({_field_key(k)!r}, {emit_type(v)})" for k, v in t.fields)
        return f"_types.RecordType(({fields}{',' if len(t.fields) == 1 else ''}), {t.name!r})"
    if isinstance(t, ty.Opaque):
        return f"_types.OpaqueType({t.path!r})"
    return "_types.AnyType()"


def generate_module(spec: model.CheckedSpec, agent: model.AgentDef) -> str:
    # one class per definition: an element declared `like` another shares its base's class
    definitions = [el for el in agent.elements if el.definition == el.slot]
    template = _env().get_template("agent.py.jinja")
    text = template.render(
        version=__version__,
        source=spec.source,
        agent=agent,
        definitions=definitions,
        operations=spec.operations,
        constants=spec.constants,
        emit=emit_expr,
        fused=fused_steps,
        emit_type=emit_type,
        line=lambda span: f"# {_text(spec.source)}:{span.line}",
    )
    return text
