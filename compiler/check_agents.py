"""Pass 3, over every agent of a compilation unit (all the files compiled together): the links
between agents. They follow from the notation as inside an agent: ``^T_x c_{j,j'}`` of a_j is fed
by ``^T_y c_{j',j}`` of a_{j'}. Frames do not cross agents silently: an agent's unqualified frames
are its own, and a frame of agent a_{j'} is written ``a_{j'}.F`` in any other agent, so the
consumer's type is the producer's with the producer's frames qualified by it (and frames of the
consumer's own agent unqualified). A value in another agent's frames is brought into one's own
by composing it with a calibration the agent holds, e.g. ``T[0 <- a_2.0]`` in memory.

A unit of one agent is that agent compiled alone (to be composed with its peers later, in one
process or over a transport): its transmission buffers may lead outside it. A unit of several
agents is a system, and is closed: every transmission buffer names an agent of the unit."""
from __future__ import annotations

from . import model
from . import spec_types as ty
from .check_declarations import same_type
from .diagnostics import DiagnosticSink
from .source import Span


def check_agents(agents: list[model.AgentDef], sink: DiagnosticSink) -> None:
    by_number: dict[str, model.AgentDef] = {}
    for a in agents:
        by_number.setdefault(a.symbol.right_sub[0], a)
    for a in agents:
        _own_frames(a, sink)
    if len(by_number) < 2:
        return
    names = ", ".join(str(a.symbol) for a in by_number.values())
    for a in by_number.values():
        for t in a.transmissions:
            peer = by_number.get(t.peer.right_sub[0])
            b = t.buffer
            if peer is None:
                sink.report("link-missing", b.span,
                            f"{b.direction} buffer {b.symbol} links {a.symbol} to agent {t.peer}, which is not "
                            f"declared in this compilation unit (its agents: {names})",
                            "the last index of a transmission buffer is the number of the peer agent")
                continue
            other = _peer_buffer(peer, t)
            if b.direction == "input":
                if other is None or other.direction != "output":
                    sink.report("link-missing", b.span,
                                f"input buffer {b.symbol} has no producer: {t.peer_element} of {t.peer} declares no "
                                f"output buffer {t.peer_buffer}",
                                f"add `output {t.peer_buffer} : ...` to {t.peer_element} (declared at {peer.span}) "
                                f"and write it in a ^{{c,T}}f function")
                    continue
                _link_type(a, b, peer, other, sink)
            elif other is None or other.direction != "input":
                sink.report("unconnected", b.span,
                            f"output buffer {b.symbol} has no consumer: {t.peer_element} of {t.peer} declares no "
                            f"input buffer {t.peer_buffer}",
                            f"declare `input {t.peer_buffer} : ...` in {t.peer_element}, or remove this one")


def _peer_buffer(peer: model.AgentDef, t: model.TransmissionDef) -> model.BufferDef | None:
    for el in peer.elements:
        if el.slot == t.peer_element_slot:
            return next((b for b in el.inputs + el.outputs if b.symbol == t.peer_buffer), None)
    return None


def requalified(t: ty.Ty, producer: str, consumer: str) -> ty.Ty:
    """The type ``t`` of agent a_{producer} as agent a_{consumer} writes it: the producer's own
    frames qualified by it, the consumer's own frames unqualified, others unchanged."""
    def frame(f: ty.Frame) -> ty.Frame:
        agent, inner = ty.frame_agent(f)
        if isinstance(f, ty.FrameVar):
            return f
        agent = producer if agent is None else agent
        return ty.frame_of_agent(None if agent == consumer else agent, inner)

    out = ty.map_frames(t, frame)
    return out if out == t else _unnamed(out)  # a record type's name is of the frames it had


def _link_type(a: model.AgentDef, b: model.BufferDef, peer: model.AgentDef, out: model.BufferDef,
               sink: DiagnosticSink) -> None:
    j, jp = a.symbol.right_sub[0], peer.symbol.right_sub[0]
    expected = requalified(out.type, jp, j)
    t_in = b.type
    if same_type(t_in, expected) or (isinstance(t_in, ty.OptionalT) and same_type(t_in.inner, expected)):
        return
    blank = ty.map_frames(expected, lambda f: "*")
    fits = same_type(ty.map_frames(t_in, lambda f: "*"), blank) or (
        isinstance(t_in, ty.OptionalT) and same_type(ty.map_frames(t_in.inner, lambda f: "*"), blank))
    where = f"{out.symbol} of {peer.symbol}"
    sent = _unnamed(out.type)  # a type named in the producer's file says nothing in the consumer's
    if not fits:
        sink.report("link-type", b.span, f"input buffer {b.symbol} has type {t_in} but its producer {where} has "
                    f"type {sent}" + ("" if expected == out.type else f", in {a.symbol} {expected}"),
                    "a consumer buffer has its producer's type (or optional[...] of it), frames qualified by the "
                    "producer's agent")
        return
    wanted = ty.OptionalT(expected) if isinstance(t_in, ty.OptionalT) and not isinstance(expected, ty.OptionalT) \
        else expected
    sink.report("frame", b.span,
                f"input buffer {b.symbol} has type {t_in}, but {where} sends {sent} in the frames of "
                f"{peer.symbol}: in {a.symbol} that is {expected}",
                f"frames do not cross agents unchanged; declare {b.symbol} : {wanted}"
                + _calibration_hint(expected, jp))


def _unnamed(t: ty.Ty) -> ty.Ty:
    """``t`` with its record types written out (their frames shown)."""
    if isinstance(t, ty.RecordT):
        return ty.RecordT(tuple((k, _unnamed(v)) for k, v in t.fields))
    if isinstance(t, ty.OptionalT):
        return ty.OptionalT(_unnamed(t.inner))
    if isinstance(t, ty.Trajectory):
        return ty.Trajectory(_unnamed(t.inner))
    return t


def _calibration_hint(t: ty.Ty, peer: str) -> str:
    """Name the calibration that brings the first frame of the peer's into the agent's own."""
    found: list[str] = []

    def frame(f: ty.Frame) -> ty.Frame:
        agent, inner = ty.frame_agent(f)
        if agent == peer and not found:
            found.append(str(inner))
        return f

    ty.map_frames(t, frame)
    if not found:
        return ""
    inner = found[0]
    return (f" and bring it into this agent's frames with a calibration held in memory, "
            f"e.g. a field : T[{inner} <- a_{peer}.{inner}] composed with it")


def _own_frames(a: model.AgentDef, sink: DiagnosticSink) -> None:
    """An agent writes its own frames unqualified: ``a_1.0`` inside a_1 would be a second name of 0."""
    j = a.symbol.right_sub[0]
    for el in a.elements:
        typed: list[tuple[str, ty.Ty, Span]] = [(f"buffer {b.symbol}", b.type, b.span) for b in el.inputs + el.outputs]
        typed += [(f"memory field {f.name}", f.type, f.span) for f in el.memory]
        for what, t, span in typed:
            own: list[str] = []

            def frame(f: ty.Frame, own: list[str] = own) -> ty.Frame:
                if ty.frame_agent(f)[0] == j:
                    own.append(str(f))
                return f

            ty.map_frames(t, frame)
            if own:
                sink.report("frame", span, f"{what} of {el.symbol} names frame {own[0]} of its own agent {a.symbol}",
                            f"write it {ty.frame_agent(own[0])[1]}: the frames of an agent are unqualified in it")
