"""Type expressions of a spec -> types (compiler/spec_types.py), with the spec's named types."""
from __future__ import annotations

import dataclasses
import re
from typing import TYPE_CHECKING

from . import spec_types as ty
from . import syntax
from .diagnostics import DiagnosticSink
from .source import Span
from .symbols import is_identifier

if TYPE_CHECKING:
    from .check_declarations import Declarations

#: Longest chain of named types or constants defined in terms of one another; resolving them
#: recurses once per link.
MAX_DEPENDENCY_CHAIN = 50


class TypeResolver:
    """Type expressions -> types, with the spec's named types; shared by both checker passes, so a
    type is resolved (and its errors reported) the same way wherever it is written."""

    def __init__(self, decls: "Declarations", sink: DiagnosticSink) -> None:
        self.decls = decls
        self.sink = sink
        self._resolving: list[str] = []

    @property
    def _type_decls(self) -> dict[str, syntax.TypeDecl]:
        return self.decls.type_decls

    def _named_type(self, key: str, span: Span) -> ty.Ty:
        if key in self.decls.types:
            return self.decls.types[key]
        if key in self._resolving:
            self.sink.report("cycle", span, f"type {key} is defined in terms of itself",
                             " -> ".join(self._resolving + [key]))
            return ty.Unknown()
        if len(self._resolving) >= MAX_DEPENDENCY_CHAIN:
            self.sink.report("limit", span, f"type {key} ends a chain of more than {MAX_DEPENDENCY_CHAIN} "
                             "types defined in terms of one another", "define the types directly")
            return ty.Unknown()
        self._resolving.append(key)
        decl = self._type_decls[key]
        t = self.resolve(decl.type)
        if isinstance(t, ty.RecordT):
            t = dataclasses.replace(t, name=key)
        elif isinstance(t, (ty.Opaque, ty.Array)):
            t = dataclasses.replace(t, name=key)
        self._resolving.pop()
        self.decls.types[key] = t
        return t

    def resolve_concrete(self, texpr: syntax.TypeExpr, what: str) -> ty.Ty:
        """The type of a buffer, memory field, constant or named value: its frames are frames, a
        frame variable (``?e``) is an operation signature's alone, bound at each call; here it
        would let the value take any frame, [frame]."""
        t = self.resolve(texpr)
        variables = [f for f in ty.frames_of(t) if isinstance(f, str) and f.startswith("?")]
        if variables:
            self.sink.report("frame", texpr.span, f"the type of {what} has the frame variable {variables[0]}: "
                             "frame variables belong to operation signatures, where each call binds them",
                             f"name the frame of {what}, e.g. {str(t).replace(variables[0], 'E_c', 1)}")
            return ty.Unknown()
        return t

    def resolve(self, texpr: syntax.TypeExpr) -> ty.Ty:
        if isinstance(texpr, syntax.NamedType):
            name = texpr.name.key()
            if name in ty.SCALARS:
                return ty.SCALARS[name]
            if name in self._type_decls:
                return self._named_type(name, texpr.span)
            if name in ty.ARRAY_KINDS:
                self.sink.report("type", texpr.span, f"{name} needs its dimensions",
                                 f"write {name}[{', '.join(['?'] * ty.ARRAY_KINDS[name])}] or give sizes")
                return ty.Unknown()
            if name in ty.VISION_TYPES:
                declared = ty.VISION_TYPES[name].split()[1]
                self.sink.report("undefined", texpr.span, f"unknown type {name}",
                                 f"{name} is a type of the vision library: declare it, "
                                 f"{ty.VISION_TYPES[name]}, and write {declared}")
                return ty.Unknown()
            self.sink.report("undefined", texpr.span, f"unknown type {name}",
                             "built-in types: real, int, bool, string, vector[n], matrix[n, m], "
                             "image[h, w, c], binary[h, w], T[A <- B], P[A <- B], V[A], "
                             "optional[...], trajectory[...], record {...}")
            return ty.Unknown()
        if isinstance(texpr, syntax.SizedType):
            name = texpr.name.key()
            if name not in ty.ARRAY_KINDS:
                self.sink.report("undefined", texpr.span, f"unknown sized type {name}",
                                 "sized types: vector[n], matrix[n, m], image[h, w, c], binary[h, w]")
                return ty.Unknown()
            if len(texpr.dims) != ty.ARRAY_KINDS[name]:
                self.sink.report("type", texpr.span,
                                 f"{name} takes {ty.ARRAY_KINDS[name]} dimension(s), got {len(texpr.dims)}")
                return ty.Unknown()
            bad = next((d for d in texpr.dims if isinstance(d, str)), None)
            if bad is not None:
                self.sink.report("type", texpr.span, f"a dimension of {name} is a number (at most 9 digits) or ?, "
                                 f"got {bad}", "real[A] is the one type whose brackets name a frame")
                return ty.Unknown()
            return ty.Array(name, tuple(d for d in texpr.dims if not isinstance(d, str)))
        if isinstance(texpr, syntax.CoordinateType):
            return ty.Coordinate(ty.normalize_frame(texpr.frame.text))
        if isinstance(texpr, (syntax.TransformType, syntax.PositionType)):
            ref, frm = (ty.normalize_frame(texpr.reference.text), ty.normalize_frame(texpr.frame.text))
            cls = ty.Transform if isinstance(texpr, syntax.TransformType) else ty.Position
            return cls(ref, frm)
        if isinstance(texpr, syntax.FreeVectorType):
            return ty.FreeVector(ty.normalize_frame(texpr.frame.text))
        if isinstance(texpr, syntax.OptionalType):
            inner = self.resolve(texpr.inner)
            return inner if isinstance(inner, ty.OptionalT) else ty.OptionalT(inner)
        if isinstance(texpr, syntax.TrajectoryType):
            return ty.Trajectory(self.resolve(texpr.inner))
        if isinstance(texpr, syntax.RecordType):
            seen: set[str] = set()
            fields = []
            for f in texpr.fields:
                k = f.name.key()
                if not is_identifier(k):
                    self.sink.report("symbol", f.name.span, f"record field {k!r} must be a plain identifier")
                    continue
                if k in seen:
                    self.sink.report("duplicate", f.name.span, f"record field {k} is declared twice")
                    continue
                seen.add(k)
                fields.append((k, self.resolve(f.type)))
            return ty.RecordT(tuple(fields))
        if isinstance(texpr, syntax.OpaqueType):
            if not re.fullmatch(r"[A-Za-z_][\w.]*:[A-Za-z_]\w*", texpr.path):
                self.sink.report("type", texpr.span, f"opaque type path {texpr.path!r} is not module:Class")
                return ty.Unknown()
            return ty.Opaque(texpr.path)
        raise AssertionError(texpr)
