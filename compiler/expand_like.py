"""``like``: an element declared like another is the other's members, re-indexed (pass 1 checks
the result as it checks any element). The copy's spans stay those of the base's text, with the
``like`` declaration as their ``via``: generated code and errors name both."""
from __future__ import annotations

import dataclasses
import re

from easpec.runtime.kinds import ElementKind

from . import syntax
from .diagnostics import DiagnosticSink
from .source import Span
from .symbols import Symbol


def expand_like(el: syntax.ElementDecl, like: syntax.LikeClause, declared: dict[str, syntax.ElementDecl],
                sink: DiagnosticSink) -> syntax.ElementDecl | None:
    """``r_{1,2} like r_{1,1} (R_{1,1} -> R_{1,2}, C -> C_H)``: the base's members, re-indexed,
    fed by other devices and with frames renamed. ``declared``: the elements of the agent the base
    is looked up in (this one, or an agent of a used file: ``like paper.c_1``)."""
    base_key = like.base.key()
    shown = ".".join([q.text for q in like.qualifier] + [base_key])  # as written, qualified
    base = declared.get(base_key)
    if base is None:
        sink.report("undefined", like.base.span, f"{base_key} is not declared in this agent")
        return None
    if base.like is not None:
        sink.report("like", like.base.span, f"{base_key} is itself declared `like` another element",
                    "derive from the element that holds the definition")
        return None
    if base.kind != el.kind:
        sink.report("like", like.base.span,
                    f"{el.name.text} is a {ElementKind(el.kind).text} but {shown} is a "
                    f"{ElementKind(base.kind).text}")
        return None
    old, new = base.name.symbol, el.name.symbol
    if old is None or new is None or len(old.right_sub) != len(new.right_sub):
        sink.report("like", el.name.span, f"{el.name.text} and {shown} have different index arity")
        return None
    peer_map: dict[tuple[str, str], str] = {}
    frame_map: dict[str, str] = {}
    base_frames = _frames_of(base)
    for r in like.renamings:
        o, n = r.old.symbol, r.new.symbol
        if _is_element(o):
            if n is None or o is None or o.main != n.main or not _is_element(n):
                sink.report("like", r.span, f"renaming {r.old.text} -> {r.new.text} must map one "
                            "element X_{j,k} to another of the same kind")
                continue
            peer_map[(o.main, o.right_sub[1])] = n.right_sub[1]
        elif _FRAME.fullmatch(r.old.text) and _FRAME.fullmatch(r.new.text):
            _rename_frame(r, shown, base_frames, frame_map, sink)
        else:
            sink.report("like", r.span, f"renaming {r.old.text} -> {r.new.text} must map one element X_{{j,k}} to "
                        "another of the same kind, or one frame to another")
    renamer = _Reindexer(old.right_sub, new.right_sub, peer_map, like.span, frame_map)
    members = []
    overrides = {m.field.key(): m for m in el.members if isinstance(m, syntax.InitDecl)}
    # what the element declares itself replaces the base's: its period, its device, a buffer of
    # the same name (another type), its whole memory, an operation of the same name
    own_period = [m for m in el.members if isinstance(m, syntax.PeriodDecl)]
    own_device = [m for m in el.members if isinstance(m, syntax.DeviceDecl)]
    own_buffers = {m.name.key(): m for m in el.members if isinstance(m, syntax.BufferDecl)}
    own_memory = [m for m in el.members if isinstance(m, syntax.MemoryDecl)]
    own_operations = {m.name.key(): m for m in el.members if isinstance(m, syntax.OperationDecl)}
    for m in el.members:
        if not isinstance(m, _OVERRIDES):
            sink.report("like", m.span, f"an element declared `like` {shown} may only override its period, "
                        "device, buffers' types, memory, memory initial values (`init field = value`) "
                        "and operations")
    used: set[str] = set()
    replaced: set[str] = set()
    for m in base.members:
        if isinstance(m, syntax.PeriodDecl) and own_period or isinstance(m, syntax.DeviceDecl) and own_device:
            continue
        m = renamer.visit(m)
        if isinstance(m, syntax.BufferDecl) and m.name.key() in own_buffers:
            replaced.add(m.name.key())
            m = own_buffers[m.name.key()]
        if isinstance(m, syntax.MemoryDecl) and own_memory:
            replaced.add("memory")
            m = own_memory[0]
        if isinstance(m, syntax.OperationDecl) and m.name.key() in own_operations:
            replaced.add("operation " + m.name.key())
            m = own_operations[m.name.key()]
        if isinstance(m, syntax.MemoryDecl):
            fields = []
            for f in m.fields:
                if f.name.key() in overrides:
                    used.add(f.name.key())
                    f = dataclasses.replace(f, value=overrides[f.name.key()].value)
                fields.append(f)
            m = dataclasses.replace(m, fields=tuple(fields))
        members.append(m)
    members.extend(own_period)
    members.extend(own_device)
    for k, b in own_buffers.items():
        if k not in replaced:
            sink.report("like", b.name.span, f"{shown} has no buffer {k} to replace",
                        "an element declared `like` another may give its buffers other types, not add buffers")
    for k, op in own_operations.items():
        if "operation " + k not in replaced:
            sink.report("like", op.name.span, f"{shown} has no operation {k} to replace",
                        "an element declared `like` another may write its operations otherwise, not add operations")
    for mem in own_memory[:1]:
        if "memory" not in replaced:
            sink.report("like", mem.span, f"{shown} has no memory to replace")
    members.extend(own_memory[1:])  # a second memory: reported as declared twice
    for k, init in overrides.items():
        if k not in used:
            sink.report("undefined", init.field.span, f"{shown}'s memory has no field {k}")
    return syntax.ElementDecl(el.kind, el.name, None, tuple(members), el.span)


#: the members an element declared `like` another may declare itself
_OVERRIDES = (syntax.InitDecl, syntax.PeriodDecl, syntax.DeviceDecl, syntax.BufferDecl, syntax.MemoryDecl,
              syntax.OperationDecl)


#: a frame as the grammar writes one in a type (its FRAME terminal; no frame variables here)
_FRAME = re.compile(r"(a_(\{[0-9]+\}|[0-9]+)\.)?[A-Za-z0-9]+(_(\{[^{}\n]*\}|[A-Za-z0-9']+))?")


def _is_element(s: Symbol | None) -> bool:
    """X_{j,k}: an element's symbol, two numeric indices (what a renaming maps among devices)."""
    return s is not None and len(s.right_sub) == 2 and all(i.isdigit() for i in s.right_sub)


def _frames_of(node) -> set[str]:
    """The frames the types and frame literals of an element name."""
    found: set[str] = set()
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, syntax.FrameRef):
            found.add(n.text)
        elif isinstance(n, tuple):
            stack.extend(n)
        elif dataclasses.is_dataclass(n) and not isinstance(n, type) and not isinstance(n, Span):
            stack.extend(getattr(n, f.name) for f in dataclasses.fields(n))
    return found


def _rename_frame(r: syntax.Renaming, base_key: str, base_frames: set[str], frame_map: dict[str, str],
                  sink: DiagnosticSink) -> None:
    """``C -> C_H``: the copy's values in frame C are in frame C_H (another camera's, say): a frame
    the base names, to one it does not (two frames merged would let the checker mix them up)."""
    old, new = r.old.text, r.new.text
    if old not in base_frames:
        sink.report("like", r.old.span, f"{base_key} names no frame {old} in its types",
                    f"its frames: {', '.join(sorted(base_frames)) or 'none'}")
    elif new in base_frames or new in frame_map.values():
        sink.report("like", r.new.span, f"renaming frame {old} -> {new} would merge two frames: {base_key} "
                    f"already has one named {new}", "rename to a frame of its own")
    elif old in frame_map:
        sink.report("like", r.span, f"frame {old} is renamed twice")
    else:
        frame_map[old] = new


class _Reindexer:
    """Rewrites the symbols of a base element for an element declared ``like`` it; every span of
    the copy keeps pointing at the base's text and records the ``like`` declaration as its ``via``."""

    def __init__(self, old: tuple[str, ...], new: tuple[str, ...], peers: dict[tuple[str, str], str],
                 site: Span, frames: dict[str, str] | None = None):
        self.old, self.new, self.peers, self.site = old, new, peers, site
        self.frames = frames or {}

    def symbol(self, s: Symbol) -> Symbol:
        sub = s.right_sub
        if sub[:len(self.old)] == self.old and s.main in ("e", "r", "f", "c"):
            sub = self.new + sub[len(self.old):]
            if s.left_sup and s.left_sub and len(sub) == len(self.new) + 1:
                peer = s.left_sup[0]
                if (peer, sub[-1]) in self.peers:
                    sub = sub[:-1] + (self.peers[(peer, sub[-1])],)
        return dataclasses.replace(s, right_sub=sub)

    def visit(self, node):
        if isinstance(node, Span):  # a copy of a copy (from a used file) keeps both sites, innermost first
            return dataclasses.replace(node, via=_through(node.via, self.site))
        if isinstance(node, syntax.FrameRef) and node.text in self.frames:
            return syntax.FrameRef(self.frames[node.text], self.visit(node.span))
        if isinstance(node, syntax.Sym):
            span = self.visit(node.span)
            if node.symbol is None:
                return dataclasses.replace(node, span=span)
            new = self.symbol(node.symbol)
            return dataclasses.replace(node, span=span) if new == node.symbol else syntax.Sym(new.text(), new, span)
        if isinstance(node, tuple):
            return tuple(self.visit(x) for x in node)
        if dataclasses.is_dataclass(node) and not isinstance(node, type):
            changes = {}
            for f in dataclasses.fields(node):
                v = getattr(node, f.name)
                nv = self.visit(v)
                if nv is not v:
                    changes[f.name] = nv
            return dataclasses.replace(node, **changes) if changes else node
        return node


def reused_at(node, site: Span):
    """``node`` as text written once and reused at ``site``: its spans record ``site`` as their ``via``."""
    return _Reindexer((), (), {}, site).visit(node)


def _through(via: Span | None, site: Span) -> Span:
    """The chain of instantiation sites ``via``, then ``site``."""
    return site if via is None else dataclasses.replace(via, via=_through(via.via, site))
