"""Pass 1: declarations. Resolves libraries, types, operations, constants, agents and their
elements, expands ``like`` elements, checks the notation of every element and buffer and derives
the links between producer and consumer buffers from it."""
from __future__ import annotations

import re
from dataclasses import dataclass, field

from easpec.runtime.kinds import SINGLE_PER_AGENT, TRANSMISSION, ElementKind

from . import spec_types as ty
from . import syntax
from .diagnostics import DiagnosticSink
from .expand_like import expand_like
from .resolve_types import TypeResolver
from .source import Span
from .symbols import Symbol, is_identifier, malformed_reason

_MODULE_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_UNITS_US = {"us": 1, "ms": 1000, "s": 1_000_000}


def first_declaration(sink: DiagnosticSink, seen: dict[str, Span], key: str, span: Span, message: str) -> bool:
    """Record ``key`` as declared at ``span``; if it already was, report ``message`` and say where."""
    if key in seen:
        sink.report("duplicate", span, message, f"first declared at {seen[key]}")
        return False
    seen[key] = span
    return True


def plain_name(sink: DiagnosticSink, sym: syntax.Sym, seen: dict[str, Span], what: str, example: str,
               duplicate: str) -> str | None:
    """The name of a behaviour, condition or task: a plain identifier, declared once in ``seen``
    (None, reported, otherwise)."""
    name = sym.key()
    if not is_identifier(name):
        sink.report("symbol", sym.span, f"a {what} is named by a plain identifier, got {name}", example)
        return None
    return name if first_declaration(sink, seen, name, sym.span, duplicate) else None


def duration_us(value_text: str, unit: str, phase: bool = False) -> float:
    """A period, phase or age limit in microseconds (Hz: the period of that frequency)."""
    value = float(value_text)
    if unit == "Hz":
        return 1e6 / value if value > 0 and not phase else -1.0
    return value * _UNITS_US[unit]


#: an operation's parameters (name, type) and its result type
Signature = tuple[tuple[tuple[str, ty.Ty], ...], ty.Ty]


@dataclass
class Element:
    decl: syntax.ElementDecl  # after `like` expansion
    kind: ElementKind
    letter: str
    symbol: Symbol
    indices: tuple[str, ...]
    agent: "Agent"
    definition: str
    period_us: int = 0
    phase_us: int = 0
    device: str | None = None
    buffers: dict[str, syntax.BufferDecl] = field(default_factory=dict)
    memory: syntax.MemoryDecl | None = None
    functions: list[syntax.FunctionDecl] = field(default_factory=list)
    behaviours: list[syntax.BehaviourDecl] = field(default_factory=list)
    tasks: list[syntax.TaskDecl] = field(default_factory=list)
    invariants: list[syntax.InvariantDecl] = field(default_factory=list)  # of the element, every behaviour
    #: the operations written in it (they read its instant-i values), and their signatures
    operations: dict[str, syntax.OperationDecl] = field(default_factory=dict)
    operation_types: dict[str, "Signature"] = field(default_factory=dict)
    #: the types of its buffers and memory fields (by symbol), resolved once, here
    buffer_types: dict[str, ty.Ty] = field(default_factory=dict)
    memory_types: dict[str, ty.Ty] = field(default_factory=dict)

    @property
    def key(self) -> str:
        return self.symbol.text()


@dataclass
class Agent:
    decl: syntax.AgentDecl
    symbol: Symbol
    number: str
    elements: dict[str, Element] = field(default_factory=dict)
    links: list[tuple[Element, syntax.BufferDecl, Element, syntax.BufferDecl]] = field(default_factory=list)


@dataclass
class Declarations:
    libraries: dict[str, syntax.LibraryDecl] = field(default_factory=dict)
    types: dict[str, ty.Ty] = field(default_factory=dict)
    type_decls: dict[str, syntax.TypeDecl] = field(default_factory=dict)
    operations: dict[str, syntax.OperationDecl] = field(default_factory=dict)
    operation_types: dict[str, Signature] = field(default_factory=dict)
    constants: dict[str, syntax.ConstantDecl] = field(default_factory=dict)
    agents: list[Agent] = field(default_factory=list)
    #: operations that make a frame-typed value from plain numbers, with frames no argument gives
    #: (``pose(x, y, z, roll, pitch, yaw) -> T[?a <- ?b]``): called only with numbers written in the spec
    literal_constructors: set[str] = field(default_factory=set)


class DeclarationChecker:
    def __init__(self, spec: syntax.Spec, sink: DiagnosticSink) -> None:
        self.spec = spec
        self.sink = sink
        self.decls = Declarations()
        self.types = TypeResolver(self.decls, sink)

    # ---- entry ----
    def run(self) -> Declarations:
        names: dict[str, Span] = {}
        for item in self.spec.items:
            if isinstance(item, syntax.AgentDecl):
                continue
            if not self._valid_symbol(item.name):
                continue
            key = item.name.key()
            if not first_declaration(self.sink, names, key, item.name.span, f"{key} is already declared"):
                continue
            if isinstance(item, syntax.LibraryDecl):
                self._library(item)
            elif isinstance(item, syntax.TypeDecl):
                self.decls.type_decls[key] = item
            elif isinstance(item, syntax.OperationDecl):
                self.decls.operations[key] = item
            elif isinstance(item, syntax.ConstantDecl):
                self.decls.constants[key] = item
        for key, decl in self.decls.type_decls.items():
            self.decls.types[key] = self.types._named_type(key, decl.name.span)
        for key, op in self.decls.operations.items():
            self._operation(key, op)
        agent_names: dict[str, Span] = {}
        for item in self.spec.items:
            if isinstance(item, syntax.AgentDecl) and self._valid_symbol(item.name):
                key = item.name.key()
                if key in agent_names or key in names:
                    self.sink.report("duplicate", item.name.span, f"{key} is already declared",
                                     f"first declared at {agent_names.get(key) or names[key]}")
                    continue
                agent_names[key] = item.name.span
                self._agent(item)
        return self.decls

    def _valid_symbol(self, sym: syntax.Sym) -> bool:
        if sym.symbol is None:
            self.sink.report("symbol", sym.span, f"malformed symbol `{sym.text}`", malformed_reason(sym.text))
            return False
        return True

    # ---- libraries, types, operations ----
    def resolve_type(self, texpr: syntax.TypeExpr) -> ty.Ty:
        return self.types.resolve(texpr)

    def _library(self, lib: syntax.LibraryDecl) -> None:
        path = lib.module_path
        if not _MODULE_RE.match(path) or not is_identifier(lib.name.text):
            self.sink.report("library", lib.span, f"{path!r} is not a Python module path",
                             "write a dotted module name, e.g. easpec.runtime.ops.geometry")
        # declared even if invalid: its operations are not also reported as bound to an undeclared library
        self.decls.libraries[lib.name.key()] = lib

    def _signature(self, key: str, op: syntax.OperationDecl) -> Signature:
        """An operation's parameters and result, resolved (frame variables stay ``?a``: each call
        binds them; the body of an operation written in the spec is checked with them as they are)."""
        if key in ("new", "age", "origin", "at"):
            self.sink.report("duplicate", op.name.span, f"{key} is a built-in of the language (time of inputs)",
                             "name the operation otherwise")
        params = []
        seen: set[str] = set()
        for p in op.params:
            if not self._valid_symbol(p.name):
                continue
            pk = p.name.key()
            if pk in seen:
                self.sink.report("duplicate", p.name.span, f"parameter {pk} is declared twice")
            seen.add(pk)
            params.append((pk, self.resolve_type(p.type)))
        return tuple(params), self.resolve_type(op.result)

    def _operation(self, key: str, op: syntax.OperationDecl) -> None:
        params, result = self.decls.operation_types[key] = self._signature(key, op)
        if op.library is None or op.function is None:  # written in the spec: its body is checked (pass 2)
            return
        self._frame_sources(key, op, list(params), result)
        lib = op.library.key()
        if lib not in self.decls.libraries:
            self.sink.report("library", op.library.span,
                             f"operation {key} is bound to library {lib}, which is not declared",
                             f"declare it: library {lib} = <python.module>")
        if not is_identifier(key):
            self.sink.report("library", op.name.span, f"operation name `{key}` is not a Python identifier",
                             "operations are plain names, e.g. forward_kinematics")
        if not is_identifier(op.function.text):
            self.sink.report("library", op.function.span,
                             f"operation binding `{op.function.text}` is not a Python identifier",
                             "bind the operation to a function of the library: library.function")

    def _frame_sources(self, key: str, op: syntax.OperationDecl, params: list[tuple[str, ty.Ty]],
                       result: ty.Ty) -> None:
        """[frame-cast]: an operation may not convert between a frame-typed value (T, P, V) and its
        untyped coordinates (vector[3], matrix[4, 4]) in either direction, or the frame checker
        could be defeated by a round trip; ``unchecked "reason"`` takes the responsibility."""
        if op.unchecked is not None:
            if not op.unchecked.strip():
                self.sink.report("frame-cast", op.span, f"operation {key} is unchecked without a reason",
                                 'say why its frames are right: unchecked "a calibration in base coordinates"')
            return
        bound = {f for _, t in params for f in ty.frames_of(t) if _variable(f)}
        free = list(dict.fromkeys(f for f in ty.frames_of(result) if _variable(f) and f not in bound))
        coordinates = [(n, t) for n, t in params if _coordinate_form(t)]
        if free and coordinates:
            name, t = coordinates[0]
            self.sink.report(
                "frame-cast", op.result.span,
                f"operation {key} makes {result} from untyped coordinates ({name}: {t}): its frames "
                f"{', '.join(map(str, free))} come from no argument, so any value's coordinates could be "
                "relabelled in any frame",
                "take the frame-typed value itself (e.g. p: P[?a <- ?b]) or write a literal P[A <- B](x, y, z), "
                "V[A](x, y, z); if the frames come from outside the spec (a calibration), declare it "
                "`= library.function unchecked \"why\"`")
        elif free and all(t in (ty.REAL, ty.INT) for _, t in params):
            self.decls.literal_constructors.add(key)
        self._relabelling(key, op, params, result)
        framed = [(n, t) for n, t in params if ty.frames_of(t)]
        if framed and _coordinate_form(result):
            name, t = framed[0]
            self.sink.report(
                "frame-cast", op.result.span,
                f"operation {key} gives the coordinates of {name}: {t} as an untyped {result}: its frames "
                "are dropped, and nothing checks where those coordinates go next",
                "keep the frame in the result (V[?a], P[?a <- ?b]), or take a frame-invariant number "
                "(a norm, a dot product), or a component .x, which keeps its frame as real[A]; if it must, declare it "
                "`= library.function unchecked \"why\"`")

    def _relabelling(self, key: str, op: syntax.OperationDecl, params: list[tuple[str, ty.Ty]],
                     result: ty.Ty) -> None:
        """[frame-cast]: a signature may not concretise a parameter's frame: ``P[?a <- ?b] ->
        P[0 <- ?b]`` drops the frame variable ?a and puts the concrete frame 0 where nothing
        concrete came in, so a point of any frame comes out in frame 0 (``unchecked`` says why)."""
        result_frames = list(dict.fromkeys(ty.frames_of(result)))
        if not result_frames:
            return
        given = {f for _, t in params for f in ty.frames_of(t)}
        dropped = [f for f in dict.fromkeys(f for _, t in params for f in ty.frames_of(t))
                   if _variable(f) and f not in result_frames]
        introduced = [f for f in result_frames if not _variable(f) and f not in given]
        if dropped and introduced:
            self.sink.report(
                "frame-cast", op.result.span,
                f"operation {key} gives {result} from arguments in frame{'s' * (len(dropped) > 1)} "
                f"{', '.join(map(str, dropped))}: it relabels {', '.join(map(str, dropped))} as "
                f"{', '.join(map(str, introduced))}, so a value of any frame comes out in "
                f"{', '.join(map(str, introduced))}",
                "keep the frame variable in the result, or take a value in that frame (e.g. T[0 <- ?c]); if the "
                "frames come from outside the spec, declare it `= library.function unchecked \"why\"`")

    # ---- agents and elements ----
    def _agent(self, decl: syntax.AgentDecl) -> None:
        sym = decl.name.checked
        if sym.main != "a" or len(sym.right_sub) != 1 or sym.left_sup or sym.left_sub:
            self.sink.report("symbol", decl.name.span, f"an agent is written a_j, got {decl.name.text}",
                             "e.g. agent a_1 { ... }")
            return
        agent = Agent(decl, sym, sym.right_sub[0])
        declared: dict[str, syntax.ElementDecl] = {}
        spans: dict[str, Span] = {}
        for el in decl.elements:
            if not self._valid_symbol(el.name):
                continue
            k = el.name.key()
            if first_declaration(self.sink, spans, k, el.name.span, f"element {k} is already declared in {sym}"):
                declared[k] = el
        for k, el in declared.items():
            expanded = expand_like(el, el.like, declared, self.sink) if el.like is not None else el
            if expanded is None:
                continue
            element = self._element(agent, expanded, definition=self._definition_of(el, declared))
            if element is not None:
                agent.elements[k] = element
        self._links(agent)
        self.decls.agents.append(agent)

    def _definition_of(self, el: syntax.ElementDecl, declared: dict[str, syntax.ElementDecl]) -> str:
        """The element whose generated class ``el`` is: its base's, unless it writes an operation
        of the base otherwise (its functions then compute otherwise: a class of its own)."""
        seen = set()
        if any(isinstance(m, syntax.OperationDecl) for m in el.members):
            return el.name.symbol.python_name() if el.name.symbol else el.name.text
        while el.like is not None and el.like.base.key() in declared and el.name.key() not in seen:
            seen.add(el.name.key())
            el = declared[el.like.base.key()]
        return el.name.symbol.python_name() if el.name.symbol else el.name.text

    def _element(self, agent: Agent, decl: syntax.ElementDecl, definition: str) -> Element | None:
        sym = decl.name.checked
        kind = ElementKind(decl.kind)
        letter, kind_text = kind.letter, kind.text
        if sym.main != letter or sym.left_sup or sym.left_sub:
            self.sink.report("element-kind", decl.name.span,
                             f"a {kind_text} is written {letter}_{{...}}, got {decl.name.text}",
                             f"e.g. {kind_text} {_example(letter)}")
            return None
        if len(sym.right_sub) != kind.index_count:
            self.sink.report("index-arity", decl.name.span,
                             f"{decl.name.text} has {len(sym.right_sub)} index(es); a {kind_text} has "
                             f"{kind.index_count} (agent{', element' if kind.index_count == 2 else ''})",
                             f"e.g. {_example(letter)}")
            return None
        if sym.right_sub[0] != agent.number:
            self.sink.report("index-mismatch", decl.name.span,
                             f"{decl.name.text} belongs to agent a_{sym.right_sub[0]} but is declared in "
                             f"{agent.symbol}", f"the first index is the agent number: {agent.number}")
            return None
        element = Element(decl, kind, letter, sym, sym.right_sub, agent, definition)
        periods = [m for m in decl.members if isinstance(m, syntax.PeriodDecl)]
        devices = [m for m in decl.members if isinstance(m, syntax.DeviceDecl)]
        if not periods:
            self.sink.report("period", decl.name.span, f"{sym} declares no period",
                             "add e.g. `period 2 ms` (each element runs with its own clock)")
        else:
            element.period_us = self._period(periods[0].value, periods[0].unit, periods[0].span)
            if periods[0].phase_value is not None and periods[0].phase_unit is not None:
                element.phase_us = self._period(periods[0].phase_value, periods[0].phase_unit,
                                                periods[0].span, phase=True)
            for extra in periods[1:]:
                self.sink.report("duplicate", extra.span, f"{sym} declares its period twice")
        is_real = kind.is_device
        if is_real and not devices:
            self.sink.report("element-kind", decl.name.span, f"real {kind_text.split()[1]} {sym} is bound to no device",
                             'add `device "<name>"`: the world provides the device by that name')
        for d in devices:
            if not is_real:
                self.sink.report("element-kind", d.span, "only real effectors and receptors have a device")
            elif not re.fullmatch(r"[A-Za-z0-9_.\-]{1,64}", d.name):
                self.sink.report("element-kind", d.span, f"device name {d.name!r} must be a short identifier")
            else:
                element.device = d.name
        for m in decl.members:
            if isinstance(m, syntax.BufferDecl):
                self._buffer(element, m)
            elif isinstance(m, syntax.MemoryDecl):
                self._memory(element, m)
            elif isinstance(m, syntax.FunctionDecl):
                if is_real:
                    self.sink.report("element-kind", m.span, f"{sym} is real hardware: it has no transition functions",
                                     "functions belong to virtual effectors, virtual receptors and c_j")
                elif self._valid_symbol(m.name):
                    element.functions.append(m)
            elif isinstance(m, (syntax.BehaviourDecl, syntax.TaskDecl)):
                behaviour = isinstance(m, syntax.BehaviourDecl)
                if letter != "c":
                    self.sink.report("element-kind", m.span, "behaviours group the control subsystem's functions"
                                     if behaviour else "a task switches the control subsystem's behaviours",
                                     f"declare {'behaviours' if behaviour else 'tasks'} inside the control "
                                     "subsystem c_j")
                elif isinstance(m, syntax.BehaviourDecl):
                    element.behaviours.append(m)
                else:
                    element.tasks.append(m)
            elif isinstance(m, syntax.InvariantDecl):
                if is_real:
                    self.sink.report("element-kind", m.span, f"{sym} is real hardware: it has no step whose "
                                     "invariants could be checked", "state them of the virtual element it talks to")
                else:
                    element.invariants.append(m)
            elif isinstance(m, syntax.InitDecl):
                self.sink.report("like", m.span, "`init` overrides memory of an element declared `like` another",
                                 "give the initial value in the memory: field : type = value")
            elif isinstance(m, syntax.OperationDecl):
                self._element_operation(element, m)
        if is_real and element.memory is not None:
            self.sink.report("element-kind", element.memory.span, f"{sym} is real hardware: it has no memory")
        return element

    def _element_operation(self, element: Element, op: syntax.OperationDecl) -> None:
        """An operation written in an element: it may also read the element's instant-i values."""
        if element.kind.is_device:
            self.sink.report("element-kind", op.span, f"{element.symbol} is real hardware: it computes nothing",
                             "write the operation in the virtual element that uses it, or at the top of the file")
            return
        if not op.defined:
            self.sink.report("operation", op.span, f"operation {op.name.text} of {element.symbol} is bound to a library",
                             "bind library operations at the top of the file; in an element, write it in the "
                             "spec: operation name(x: type) -> type { return ... }")
            return
        if not self._valid_symbol(op.name):
            return
        key = op.name.key()
        if key in self.decls.operations or key in element.operations:
            first = (self.decls.operations.get(key) or element.operations[key]).name.span
            self.sink.report("duplicate", op.name.span, f"operation {key} is already declared",
                             f"first declared at {first}")
            return
        element.operations[key] = op
        element.operation_types[key] = self._signature(key, op)

    def _period(self, value_text: str, unit: str, span: Span, phase: bool = False) -> int:
        us = duration_us(value_text, unit, phase)
        low = 0 if phase else 1
        if not (low <= us <= 3600e6) or abs(us - round(us)) > 1e-6:
            what = "phase" if phase else "period"
            if not phase and float(value_text) <= 0:
                self.sink.report("period", span, f"period {value_text} {unit} is not positive",
                                 "each element runs with its own clock, e.g. `period 2 ms`")
                return 0
            self.sink.report("period", span, f"{what} {value_text} {unit} is not a whole number of "
                             f"microseconds between {low} us and 1 h")
            return 0
        return int(round(us))

    def _buffer(self, element: Element, b: syntax.BufferDecl) -> None:
        if not self._valid_symbol(b.name):
            return
        s = b.name.checked
        letter = element.letter
        sub = "x" if b.direction == "input" else "y"
        what = f"{b.direction} buffer {b.name.text}"
        if s.main != letter:
            self.sink.report("buffer-name", b.name.span, f"{what} must be named after its element {element.symbol}",
                             f"e.g. ^{element.kind.peers[0]}_{sub} {letter}_{{{','.join(element.indices)}}}")
            return
        if s.left_sub != (sub,):
            self.sink.report("buffer-name", b.name.span,
                             f"{what}: the left subscript of an {b.direction} buffer is {sub}",
                             "x marks input buffers, y output buffers; none marks memory")
            return
        peers = element.kind.peers
        if len(s.left_sup) != 1 or s.left_sup[0] not in peers:
            self.sink.report("buffer-name", b.name.span,
                             f"{what}: the left superscript names the peer, one of {', '.join(peers)}",
                             f"a {element.kind.text} talks to {', '.join(peers)}")
            return
        peer = s.left_sup[0]
        expected = len(element.indices) + (0 if peer in SINGLE_PER_AGENT else 1)
        # a second (third, ...) buffer toward the same peer carries its number last: ^c_y e_{1,1,2}
        numbered = len(s.right_sub) == expected + 1 and buffer_number(s.right_sub[-1]) >= 2
        if len(s.right_sub) != expected and not numbered:
            self.sink.report("index-arity", b.name.span,
                             f"{what} has {len(s.right_sub)} index(es), expected {expected}",
                             f"the element's indices {','.join(element.indices)}"
                             + ("" if peer in SINGLE_PER_AGENT else f" then the number of the {peer} it talks to")
                             + "; a second buffer toward the same peer adds its number, 2 or more")
            return
        if s.right_sub[:len(element.indices)] != element.indices:
            self.sink.report("index-mismatch", b.name.span,
                             f"{what} does not belong to {element.symbol}",
                             f"its indices start with {','.join(element.indices)}")
            return
        if peer == TRANSMISSION and s.right_sub[-1] == element.agent.number:
            self.sink.report("index-mismatch", b.name.span,
                             f"{what}: a transmission buffer links {element.agent.symbol} to another agent, "
                             f"not to itself", f"its last index is the peer agent's number; inside "
                             f"{element.agent.symbol}, c_{element.agent.number} talks to its e and r elements")
            return
        resolved: ty.Ty | None = None
        if b.max_age is not None:
            if b.direction != "input":
                self.sink.report("freshness", b.span, f"{what}: only input buffers have a data age limit",
                                 "put `within ...` on the consumer's input buffer")
            elif not isinstance(resolved := self.types.resolve_concrete(b.type, what), (ty.OptionalT, ty.Unknown)):
                self.sink.report("freshness", b.type.span,
                                 f"{what} has a data age limit, so it must be optional[...]",
                                 "data older than the limit is treated as missing (none)")
            elif self._period(b.max_age[0], b.max_age[1], b.span) <= 0:
                return
        if b.history is not None:
            if b.direction != "input":
                self.sink.report("time", b.span, f"{what}: only input buffers keep a history",
                                 "put `history ...` on the consumer's input buffer")
            elif self._period(b.history[0], b.history[1], b.span) <= 0:
                return
        key = s.text()
        if key in element.buffers:
            self.sink.report("duplicate", b.name.span, f"buffer {key} is declared twice",
                             f"first declared at {element.buffers[key].name.span}")
            return
        element.buffers[key] = b
        element.buffer_types[key] = self.types.resolve_concrete(b.type, what) if resolved is None else resolved

    def _memory(self, element: Element, mem: syntax.MemoryDecl) -> None:
        if not self._valid_symbol(mem.name):
            return
        s = mem.name.checked
        if element.memory is not None:
            self.sink.report("duplicate", mem.span, f"{element.symbol} declares its memory twice")
            return
        if s.main != element.letter or s.left_sup != (element.letter,) or s.left_sub or \
                s.right_sub != element.indices:
            self.sink.report("buffer-name", mem.name.span,
                             f"the memory of {element.symbol} is written ^{element.letter} {element.symbol}",
                             "memory has the element's letter as left superscript and no left subscript")
            return
        element.memory = mem
        for f in mem.fields:  # the checks of the fields themselves are pass 2's
            if f.name.symbol is not None and f.name.key() not in element.memory_types:
                element.memory_types[f.name.key()] = self.types.resolve_concrete(f.type, f"memory field {f.name.key()}")

    # ---- links ----
    def _links(self, agent: Agent) -> None:
        consumed: set[tuple[str, str]] = set()
        for el in agent.elements.values():
            for key, b in el.buffers.items():
                if b.direction != "input":
                    continue
                s = b.name.checked
                peer = s.left_sup[0]
                if peer == TRANSMISSION:  # a link between agents: check_agents.py, over the whole unit
                    continue
                j = agent.number
                own = len(el.indices)
                if peer in SINGLE_PER_AGENT:
                    producer_key = Symbol(peer, right_sub=(j,)).text()
                    number = s.right_sub[own:]  # the buffer's number, if it is not the first
                else:
                    producer_key = Symbol(peer, right_sub=(j, s.right_sub[own])).text()
                    number = s.right_sub[own + 1:]
                producer = agent.elements.get(producer_key)
                back = el.letter
                extra = () if el.letter in SINGLE_PER_AGENT else (el.indices[-1],)
                producer_indices = producer.indices if producer else \
                    ((j,) if peer in SINGLE_PER_AGENT else (j, s.right_sub[own]))
                out_key = Symbol(peer, left_sup=(back,), left_sub=("y",),
                                 right_sub=producer_indices + extra + number).text()
                if producer is None:
                    self.sink.report("link-missing", b.name.span,
                                     f"input buffer {key} expects a producer {producer_key}, which is not declared",
                                     f"declare {producer_key} with output buffer {out_key}")
                    continue
                out = producer.buffers.get(out_key)
                if out is None or out.direction != "output":
                    self.sink.report("link-missing", b.name.span,
                                     f"input buffer {key} has no producer: {producer_key} declares no "
                                     f"output buffer {out_key}", f"add `output {out_key} : ...` to {producer_key}")
                    continue
                t_in, t_out = el.buffer_types[key], producer.buffer_types[out_key]
                if not (same_type(t_in, t_out) or (isinstance(t_in, ty.OptionalT) and
                                                     same_type(t_in.inner, t_out))):
                    self.sink.report("link-type", b.type.span,
                                     f"input buffer {key} has type {t_in} but its producer {out_key} has type {t_out}",
                                     "a consumer buffer has its producer's type, frames included (or optional[...] of it: "
                                     "none until the first value arrives)")
                consumed.add((producer.key, out_key))
                agent.links.append((producer, out, el, b))
        for el in agent.elements.values():
            for key, b in el.buffers.items():
                if b.direction == "output" and (el.key, key) not in consumed and \
                        b.name.checked.left_sup[0] != TRANSMISSION:
                    self.sink.report("unconnected", b.name.span, f"output buffer {key} has no consumer",
                                     "declare the matching input buffer on the peer, or remove this one")


def buffer_number(component: str) -> int:
    """The number of a second (third, ...) buffer between the same two elements; 0 if not one."""
    return int(component) if component.isdigit() else 0


def same_type(a: ty.Ty, b: ty.Ty) -> bool:
    """Equal types, records by structure (their names aside), an error's type equal to any."""
    if isinstance(a, ty.Unknown) or isinstance(b, ty.Unknown):
        return True
    if isinstance(a, ty.RecordT) and isinstance(b, ty.RecordT):
        return len(a.fields) == len(b.fields) and all(
            ka == kb and same_type(ta, tb) for (ka, ta), (kb, tb) in zip(a.fields, b.fields))
    if isinstance(a, ty.Opaque) and isinstance(b, ty.Opaque):
        return a.path == b.path
    if isinstance(a, ty.OptionalT) and isinstance(b, ty.OptionalT):
        return same_type(a.inner, b.inner)
    return a == b


def _example(letter: str) -> str:
    return {"E": "E_1", "R": "R_{1,1}", "e": "e_{1,1}", "r": "r_{1,1}", "c": "c_1"}[letter]


def _variable(f: ty.Frame) -> bool:
    return isinstance(f, str) and f.startswith("?")


def _coordinate_form(t: ty.Ty) -> bool:
    """Could ``t`` hold the coordinates of a frame-typed value, as the runtime represents it
    (P and V: vector[3]; T: matrix[4, 4]; or arrays of unknown size)?"""
    if isinstance(t, (ty.OptionalT, ty.Trajectory)):
        return _coordinate_form(t.inner)
    if isinstance(t, ty.RecordT):
        return any(_coordinate_form(v) for _, v in t.fields)
    if isinstance(t, ty.Array):
        if t.kind == "vector":
            return t.dims[0] in (None, 3)
        if t.kind == "matrix":
            return all(d in (None, 4) for d in t.dims)
    return False
