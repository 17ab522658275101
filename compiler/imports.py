"""``use "PATH" as NAME``: another spec file's declarations in this one.

A used file is read, parsed and checked on its own (its diagnostics name it); it generates no
module. What it offers the file that uses it:

* its libraries, types, constants and operations (its own, and those of the files it uses), in
  scope unqualified, as if declared here; the ``use`` block's declarations replace those of the
  same names (``use "a1.spec" as paper { constant ^0_C T : T[0 <- C] = ... }``);
* its elements, as bases of ``like NAME.c_1`` (``like NAME.a_1.c_1`` when it has several agents),
  with all of ``like``'s renamings and overrides. The copy's spans stay those of the used file's
  text, with the ``like`` declaration as their ``via`` (expand_like.py): diagnostics and the
  generated ``# FILE:LINE`` comments name the file a line is in. An element the used file
  derives from another (``r_{1,2} like r_{1,1}``) is derived here from this agent's copy of that
  other when the copy is as it is (``like paper.r_{1,1} {}``), so that, as there, one generated
  class serves both (:func:`_shared`).

Resolving happens before the checker's passes: :meth:`Imports.resolve` gives the spec with the used
declarations put before its own and its ``like NAME.x`` elements expanded, which the passes check as
any spec. A file whose used files cannot be had (missing, in a cycle, with errors) is not checked
further: the ``use`` line says why.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Union

from . import syntax
from .check import check_spec
from .diagnostics import DiagnosticSink
from .expand_like import expand_like, reused_at
from .parser import parse_source
from .source import SourceFile
from .symbols import is_identifier

Declaration = Union[syntax.LibraryDecl, syntax.TypeDecl, syntax.ConstantDecl, syntax.OperationDecl]
_WHAT = {syntax.LibraryDecl: "library", syntax.TypeDecl: "type", syntax.ConstantDecl: "constant",
         syntax.OperationDecl: "operation"}


@dataclass(frozen=True)
class Used:
    """A used file, checked: what it puts in scope, and the elements it offers to ``like``."""

    file: str
    scope: tuple[Declaration, ...]
    #: agent -> element -> its definition (an element `like` another already expanded)
    agents: dict[str, dict[str, syntax.ElementDecl]]
    ok: bool
    #: agent -> element -> as declared (an element `like` another of its agent not expanded)
    declared: dict[str, dict[str, syntax.ElementDecl]] = field(default_factory=dict)


def _path_of(name: str) -> Path:
    """Where a source named ``name`` is (names are relative to the working directory)."""
    return Path(name).resolve()


class Imports:
    """The files used by the files of one compilation, each read and checked once."""

    def __init__(self, sink: DiagnosticSink) -> None:
        self.sink = sink
        self.sources: dict[str, SourceFile] = {}  # the used files, by name: to show their lines
        self._done: dict[Path, Used | None] = {}
        self._stack: list[Path] = []  # the files being resolved, outermost first: a cycle's trail

    def resolve(self, spec: syntax.Spec) -> syntax.Spec | None:
        """``spec`` with its uses resolved (itself, if it has none); None if one could not be."""
        uses = [item for item in spec.items if isinstance(item, syntax.UseDecl)]
        if not uses:
            return spec
        here = _path_of(spec.file)
        self._stack.append(here)
        try:
            used = self._uses(uses, here)
        finally:
            self._stack.pop()
        if used is None:
            return None
        scope, refused = self._scope(spec, used)
        items: list[syntax.Item] = list(scope)
        for item in spec.items:
            if isinstance(item, syntax.AgentDecl):
                items.append(self._agent(item, used))
            elif not isinstance(item, syntax.UseDecl) and not any(item is r for r in refused):
                items.append(item)
        return replace(spec, items=tuple(items))

    # ---- the used files ----
    def _uses(self, uses: list[syntax.UseDecl], here: Path) -> dict[str, tuple[syntax.UseDecl, Used]] | None:
        out: dict[str, tuple[syntax.UseDecl, Used]] = {}
        failed = False
        for use in uses:
            name = use.name.key()
            if not is_identifier(name):
                self.sink.report("symbol", use.name.span, f"a used file is named by a plain identifier, got {name}",
                                 'e.g. use "../spec/a1.spec" as paper')
                continue
            if name in out:
                self.sink.report("duplicate", use.name.span, f"{name} already names a used file",
                                 f"first at {out[name][0].name.span}; the second is not read")
                continue
            got = self._load(use, (here.parent / use.path).resolve())
            if got is None:
                failed = True
            else:
                out[name] = (use, got)
        return None if failed else out

    def _load(self, use: syntax.UseDecl, path: Path) -> Used | None:
        if path in self._stack:
            trail = self._stack[self._stack.index(path):] + [path]
            self.sink.report("cycle", use.span, f"{_shown(path)} uses itself: "
                             + " uses ".join(_shown(p) for p in trail),
                             "move what the files share into a file that uses neither")
            return None
        if path not in self._done:
            self._done[path] = self._read(use, path)
        used = self._done[path]
        if used is not None and not used.ok:
            self.sink.report("import", use.span, f"{used.file} has errors: this file is not checked further",
                             "they are reported in it")
            return None
        return used

    def _read(self, use: syntax.UseDecl, path: Path) -> Used | None:
        from .driver import display_name, source_of  # the driver imports this module
        name = display_name(path)
        if path.is_dir():
            self.sink.report("import", use.span, f"use names {name}, a folder: it names one .spec file",
                             "write the file's path, relative to the folder of the file that uses it")
            return None
        try:
            data = path.read_bytes()
        except OSError as exc:
            self.sink.report("import", use.span, f"cannot read {name}: {exc.strerror or exc}",
                             "the path is relative to the folder of the file that uses it")
            return None
        before = self.sink.error_count()
        source = source_of(name, data, self.sink)
        self.sources[name] = source
        tree = parse_source(source, self.sink) if self.sink.error_count() == before else None
        if tree is None:
            return Used(name, (), {}, ok=False)
        resolved = self.resolve(tree)
        if resolved is None:
            return Used(name, (), {}, ok=False)
        check_spec(resolved, self.sink)
        scope = tuple(i for i in resolved.items if isinstance(i, _DECLARATIONS))
        agents = [a for a in resolved.items if isinstance(a, syntax.AgentDecl)]
        return Used(name, scope, {a.name.key(): _definitions(a) for a in agents}, ok=self.sink.error_count() == before,
                    declared={a.name.key(): {el.name.key(): el for el in a.elements} for a in agents})

    # ---- what is in scope ----
    def _scope(self, spec: syntax.Spec, used: dict[str, tuple[syntax.UseDecl, Used]]
               ) -> tuple[list[Declaration], list[Declaration]]:
        """The used files' declarations, replaced by the ``use`` blocks', then the file's own: one
        of a name both here and in a used file is [duplicate], unless it is the same declaration
        (the same text, layout and comments aside); the one in the used file is then dropped."""
        scope: dict[str, Declaration] = {}
        for use, u in used.values():
            offered = {d.name.key(): d for d in u.scope}
            overrides: dict[str, Declaration] = {}
            for o in use.overrides:
                key = o.name.key()
                if key in overrides:
                    self.sink.report("duplicate", o.name.span, f"{key} is replaced twice",
                                     f"first at {overrides[key].name.span}")
                elif key not in offered or type(offered[key]) is not type(o):
                    self.sink.report("undefined", o.name.span, f"{u.file} declares no {_WHAT[type(o)]} {key} "
                                     "to replace", "a `use` block replaces declarations of the used file; "
                                     "declare new ones outside it")
                else:
                    overrides[key] = o
            for key, d in offered.items():
                d = overrides.get(key, d)
                first = scope.get(key)
                if first is None:
                    scope[key] = d
                elif first != d:
                    self.sink.report("duplicate", use.span, f"{key} is declared both in {first.span.file} and "
                                     f"in {d.span.file}, differently",
                                     f"at {first.name.span} and {d.name.span}; replace one in its `use` block")
        refused = []
        for item in spec.items:
            if not isinstance(item, _DECLARATIONS) or (first := scope.get(item.name.key())) is None:
                continue
            if first == item:
                del scope[item.name.key()]  # the same declaration: the file's own stands
            elif first.span.file != spec.file:
                self.sink.report("duplicate", item.name.span, f"{item.name.key()} is already declared in "
                                 f"{first.span.file}", f"at {first.name.span}; to replace it, declare it in the "
                                 "`use` block")
                refused.append(item)
        return list(scope.values()), refused

    # ---- elements like one of a used file ----
    def _agent(self, agent: syntax.AgentDecl, used: dict[str, tuple[syntax.UseDecl, Used]]) -> syntax.AgentDecl:
        own = {el.name.key(): el for el in agent.elements}
        elements = []
        for el in agent.elements:
            if el.like is None or not el.like.qualifier:
                elements.append(el)
                continue
            found = self._base_agent(el.like, used)
            if found is None:
                continue
            before = self.sink.error_count()
            expanded = expand_like(el, el.like, found[0], self.sink)
            if expanded is not None:
                clean = self.sink.error_count() == before
                elements.append((clean and _shared(el, found[1], own)) or expanded)
        return replace(agent, elements=tuple(elements))

    def _base_agent(self, like: syntax.LikeClause, used: dict[str, tuple[syntax.UseDecl, Used]]
                    ) -> tuple[dict[str, syntax.ElementDecl], dict[str, syntax.ElementDecl]] | None:
        """The elements of the agent ``like NAME.x`` or ``like NAME.a_j.x`` takes its base from:
        their definitions, and as declared."""
        name, *rest = like.qualifier
        if name.key() not in used:
            self.sink.report("undefined", name.span, f"no file is used as {name.key()}",
                             f'use one: use "PATH" as {name.key()}' if not used else
                             f"used here: {', '.join(used)}")
            return None
        u = used[name.key()][1]
        if len(rest) > 1:
            self.sink.report("like", rest[1].span, "a base is NAME.element or NAME.agent.element")
            return None
        if rest:
            agent = rest[0].key()
            if agent not in u.agents:
                self.sink.report("undefined", rest[0].span, f"{u.file} declares no agent {agent}",
                                 f"its agents: {', '.join(u.agents) or 'none'}")
                return None
        elif len(u.agents) == 1:
            agent = next(iter(u.agents))
        else:
            self.sink.report("like", name.span, f"{u.file} declares {len(u.agents) or 'no'} agents"
                             + (f" ({', '.join(u.agents)}): name the one of the base" if u.agents else ""),
                             f"e.g. like {name.key()}.{next(iter(u.agents), 'a_1')}.{like.base.key()}")
            return None
        if like.base.key() not in u.agents[agent]:
            self.sink.report("undefined", like.base.span, f"{u.file} declares no element {like.base.key()} "
                             f"in {agent}", f"its elements: {', '.join(u.agents[agent]) or 'none'}")
            return None
        return u.agents[agent], u.declared[agent]


def _shared(el: syntax.ElementDecl, declared: dict[str, syntax.ElementDecl],
            own: dict[str, syntax.ElementDecl]) -> syntax.ElementDecl | None:
    """``r_{1,2} like paper.r_{1,2}`` where the used file declares ``r_{1,2} like r_{1,1} (...)``
    and this agent ``r_{1,1} like paper.r_{1,1} {}`` (that one as it is): ``r_{1,2} like r_{1,1}
    (...)`` of this agent, with the used file's overrides and then its own, so that, as in the used
    file, one generated class serves both. None when it is not so (the copy has a class of its own),
    or when an element of this agent is declared like this one (which then holds the definition)."""
    like = el.like
    if like is None:
        return None
    base = declared[like.base.key()]
    if base.like is None or base.like.qualifier or like.renamings or _is_base_here(el, own):
        return None
    if not _copied_as_it_is(own.get(base.like.base.key()), base.like.base.key(), like.qualifier):
        return None
    theirs = reused_at(base.members, like.span)
    return replace(el, like=replace(base.like, span=like.span), members=_merged(theirs, el.members))


def _is_base_here(el: syntax.ElementDecl, own: dict[str, syntax.ElementDecl]) -> bool:
    """Whether an element of this agent is declared like ``el`` (``r_{1,3} like r_{1,2}``)."""
    return any(o.like is not None and not o.like.qualifier and o.like.base.key() == el.name.key()
               for o in own.values())


def _copied_as_it_is(mine: syntax.ElementDecl | None, key: str, qualifier: tuple[syntax.Sym, ...]) -> bool:
    """Whether ``mine`` is ``like NAME.key {}``, with ``qualifier`` its NAME: the used element as it is."""
    return (mine is not None and mine.like is not None and not mine.members and not mine.like.renamings
            and mine.like.base.key() == key and [q.key() for q in mine.like.qualifier] == [q.key() for q in qualifier])


def _merged(theirs: tuple[syntax.Member_, ...], own: tuple[syntax.Member_, ...]) -> tuple[syntax.Member_, ...]:
    """The overrides of a used element, then those of the element declared like it, which replace
    them: its period, device, a buffer of one name, an initial value; its memory replaces the used
    element's memory and initial values."""
    def key(m: syntax.Member_) -> tuple[str, ...]:
        if isinstance(m, syntax.InitDecl):
            return ("init", m.field.key())
        if isinstance(m, syntax.BufferDecl):
            return ("buffer", m.name.key())
        if isinstance(m, syntax.OperationDecl):
            return ("operation", m.name.key())
        return (type(m).__name__,)

    replaced = {key(m) for m in own}
    if ("MemoryDecl",) in replaced:
        replaced |= {key(m) for m in theirs if isinstance(m, syntax.InitDecl)}
    return tuple(m for m in theirs if key(m) not in replaced) + own


_DECLARATIONS = (syntax.LibraryDecl, syntax.TypeDecl, syntax.ConstantDecl, syntax.OperationDecl)


def _definitions(agent: syntax.AgentDecl) -> dict[str, syntax.ElementDecl]:
    """An agent's elements, those declared `like` another expanded (the file checked clean: no
    diagnostic is reported twice)."""
    declared = {el.name.key(): el for el in agent.elements}
    out = {}
    for key, el in declared.items():
        expanded = expand_like(el, el.like, declared, DiagnosticSink()) if el.like is not None else el
        if expanded is not None:
            out[key] = expanded
    return out


def _shown(path: Path) -> str:
    from .driver import display_name
    return display_name(path)
