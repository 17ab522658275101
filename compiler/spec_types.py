"""Semantic types of the language, with frames of transformations and frame variables.

``T[A <- B]`` is the pose of frame B in frame A (the paper's ${}^{A}_{B}T$); ``P[A <- B]`` is
the position of B's origin in A with orientation undetermined (the ball); ``V[A]`` is a free
vector (a displacement, a velocity) expressed in A, with no point of application. Composition
needs equal inner frames: ``T[A <- B] * T[B <- C] = T[A <- C]``; inversion swaps them;
``P[A <- B] - P[A <- C] = V[A]`` and ``T[A <- B] * V[B] = V[A]`` (rotation only).
Frame variables (``?a``) appear in operation signatures and are bound by unification.

These are the checker's types; runtime/value_types.py has the runtime's, and the two are kept
apart on purpose: these carry what only checking needs (frame variables, ``Unknown`` for values
in error, a unifier) and the runtime's check values (dtype, shape, record fields) without the
compiler, which the runtime never imports. codegen.emit_type is the one mapping between them.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Union


@dataclass(frozen=True)
class FrameVar:
    name: str
    uid: int

    def __str__(self) -> str:
        return self.name


Frame = Union[str, FrameVar]


def frame_agent(frame: Frame) -> tuple[str | None, Frame]:
    """``a_2.O_c`` -> ("2", "O_c"): the agent a frame is qualified by (None: the agent's own
    frame, as every unqualified frame is), and the frame within that agent."""
    if isinstance(frame, str):
        m = re.fullmatch(r"a_([0-9]+)\.(.+)", frame)
        if m:
            return m.group(1), m.group(2)
    return None, frame


def frame_of_agent(agent: str | None, frame: Frame) -> Frame:
    """The inverse of :func:`frame_agent`."""
    return frame if agent is None or not isinstance(frame, str) else f"a_{agent}.{frame}"


def normalize_frame(text: str) -> str:
    """``E_{d'}`` and ``E_d'`` are the same frame; ``a_{2}.0`` and ``a_2.0`` (frame 0 of agent a_2)."""
    agent, dot, rest = text.partition(".")
    if dot:
        m = re.fullmatch(r"a_(?:\{([0-9]+)\}|([0-9]+))", agent)
        if m:
            return f"a_{m.group(1) or m.group(2)}.{normalize_frame(rest)}"
    m = re.fullmatch(r"([A-Za-z0-9]+)(?:_(?:\{([^{}]*)\}|(.+)))?", text)
    if not m:
        return text
    base, braced, plain = m.groups()
    qual = braced if braced is not None else plain
    return base if not qual else f"{base}_{qual.strip()}"


class Ty:
    def __str__(self) -> str:  # pragma: no cover - overridden
        return type(self).__name__


@dataclass(frozen=True)
class Unknown(Ty):
    """The type of an erroneous expression: compatible with everything, so errors do not cascade."""

    def __str__(self) -> str:
        return "<unknown>"


@dataclass(frozen=True)
class Scalar(Ty):
    name: str  # real | int | bool | string

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True)
class Array(Ty):
    """vector[n], matrix[n, m], image[h, w, c], binary[h, w]; a None dimension is ``?`` (any)."""

    kind: str
    dims: tuple[int | None, ...]
    #: the named type it was declared as (``type Features = matrix[?, 12]``): how it is shown; a
    #: name, not a type of its own (any matrix[?, 12] is one)
    name: str = field(default="", compare=False)

    def __str__(self) -> str:
        return self.name or self.structure()

    def structure(self) -> str:
        return f"{self.kind}[{', '.join('?' if d is None else str(d) for d in self.dims)}]"


@dataclass(frozen=True)
class Transform(Ty):
    reference: Frame
    frame: Frame

    def __str__(self) -> str:
        return f"T[{self.reference} <- {self.frame}]"


@dataclass(frozen=True)
class Position(Ty):
    reference: Frame
    frame: Frame

    def __str__(self) -> str:
        return f"P[{self.reference} <- {self.frame}]"


@dataclass(frozen=True)
class FreeVector(Ty):
    """``V[A]``: coordinates in A of a displacement or velocity; rotated, never translated."""

    reference: Frame

    def __str__(self) -> str:
        return f"V[{self.reference}]"


@dataclass(frozen=True)
class Coordinate(Ty):
    """``real[A]``: a real that is a coordinate of a value expressed in A (``p.x`` of a
    ``P[A <- B]``, ``v.z`` of a ``V[A]``). It keeps its frame as a unit would: arithmetic and
    comparisons with plain numbers keep it, coordinates of two frames do not mix, and it scales
    only vectors of its own frame, so a value's coordinates cannot be rebuilt in another frame.
    At run time it is a float, as ``real`` is."""

    reference: Frame

    def __str__(self) -> str:
        return f"real[{self.reference}]"


#: the types that carry frames, for messages and checks
FRAMED = (Transform, Position, FreeVector, Coordinate)


def frames_of(t: "Ty") -> list[Frame]:
    """Every frame (or frame variable) written in a type, outermost first."""
    if isinstance(t, (Transform, Position)):
        return [t.reference, t.frame]
    if isinstance(t, (FreeVector, Coordinate)):
        return [t.reference]
    if isinstance(t, (OptionalT, Trajectory)):
        return frames_of(t.inner)
    if isinstance(t, RecordT):
        return [f for _, v in t.fields for f in frames_of(v)]
    return []


def map_frames(t: "Ty", frame) -> "Ty":
    """``t`` with every frame replaced by ``frame(f)``."""
    if isinstance(t, Transform):
        return Transform(frame(t.reference), frame(t.frame))
    if isinstance(t, Position):
        return Position(frame(t.reference), frame(t.frame))
    if isinstance(t, FreeVector):
        return FreeVector(frame(t.reference))
    if isinstance(t, Coordinate):
        return Coordinate(frame(t.reference))
    if isinstance(t, OptionalT):
        return OptionalT(map_frames(t.inner, frame))
    if isinstance(t, Trajectory):
        return Trajectory(map_frames(t.inner, frame))
    if isinstance(t, RecordT):
        return RecordT(tuple((k, map_frames(v, frame)) for k, v in t.fields), t.name)
    return t


@dataclass(frozen=True)
class OptionalT(Ty):
    inner: Ty

    def __str__(self) -> str:
        return f"optional[{self.inner}]"


@dataclass(frozen=True)
class Trajectory(Ty):
    inner: Ty

    def __str__(self) -> str:
        return f"trajectory[{self.inner}]"


@dataclass(frozen=True)
class RecordT(Ty):
    fields: tuple[tuple[str, Ty], ...]
    name: str = ""

    def field(self, name: str) -> Ty | None:
        for k, t in self.fields:
            if k == name:
                return t
        return None

    def __str__(self) -> str:
        if self.name:
            return self.name
        return "record { " + ", ".join(f"{k} : {t}" for k, t in self.fields) + " }"


@dataclass(frozen=True)
class Opaque(Ty):
    path: str  # "module:Class"
    name: str = ""

    def __str__(self) -> str:
        return self.name or f'opaque "{self.path}"'


REAL, INT, BOOL, STRING = Scalar("real"), Scalar("int"), Scalar("bool"), Scalar("string")
NONE = OptionalT(Unknown())
ARRAY_KINDS = {"vector": 1, "matrix": 2, "image": 3, "binary": 2}
SCALARS = {"real": REAL, "int": INT, "bool": BOOL, "string": STRING}
#: the vision library's types, built in before (issue 25): the declaration a spec writes for each
VISION_TYPES = {"segments": 'type Segments = opaque "easpec.runtime.values:Segments"',
                "features": "type Features = matrix[?, 12]"}


def strip_optional(t: Ty) -> tuple[Ty, bool]:
    if isinstance(t, OptionalT):
        return t.inner, True
    return t, False


class Unifier:
    """Frame-variable bindings for one function body (or one constant expression)."""

    def __init__(self) -> None:
        self.bindings: dict[FrameVar, Frame] = {}
        self._next = 0

    def fresh(self, name: str) -> FrameVar:
        self._next += 1
        return FrameVar(name, self._next)

    def resolve(self, f: Frame) -> Frame:
        while isinstance(f, FrameVar) and f in self.bindings:
            f = self.bindings[f]
        return f

    def unify_frames(self, a: Frame, b: Frame) -> bool:
        a, b = self.resolve(a), self.resolve(b)
        if a == b:
            return True
        if isinstance(a, FrameVar):
            self.bindings[a] = b
            return True
        if isinstance(b, FrameVar):
            self.bindings[b] = a
            return True
        return False

    def apply(self, t: Ty) -> Ty:
        return map_frames(t, self.resolve)

    def unify(self, actual: Ty, expected: Ty) -> bool:
        """Can a value of type ``actual`` be used where ``expected`` is required? Binds variables."""
        if isinstance(actual, Unknown) or isinstance(expected, Unknown):
            return True
        if isinstance(expected, OptionalT):
            if isinstance(actual, OptionalT):
                return self.unify(actual.inner, expected.inner)
            return self.unify(actual, expected.inner)
        if isinstance(actual, OptionalT):
            return False
        if isinstance(actual, (Transform, Position)) and type(actual) is type(expected):
            snapshot = dict(self.bindings)
            if self.unify_frames(actual.reference, expected.reference) and \
                    self.unify_frames(actual.frame, expected.frame):
                return True
            self.bindings = snapshot
            return False
        if isinstance(actual, FreeVector) and isinstance(expected, FreeVector) or \
                isinstance(actual, Coordinate) and isinstance(expected, Coordinate):
            return self.unify_frames(actual.reference, expected.reference)
        if isinstance(expected, Coordinate):  # a plain number is a coordinate of any frame (a literal's are)
            return actual in (REAL, INT)
        if isinstance(actual, Array) and isinstance(expected, Array):
            return actual.kind == expected.kind and len(actual.dims) == len(expected.dims) and all(
                a is None or e is None or a == e for a, e in zip(actual.dims, expected.dims))
        if isinstance(actual, Trajectory) and isinstance(expected, Trajectory):
            return self.unify(actual.inner, expected.inner)
        if isinstance(actual, RecordT) and isinstance(expected, RecordT):
            if [k for k, _ in actual.fields] != [k for k, _ in expected.fields]:
                return False
            return all(self.unify(a, e) for (_, a), (_, e) in zip(actual.fields, expected.fields))
        if actual == INT and expected == REAL:
            return True
        return actual == expected


def instantiate(t: Ty, unifier: Unifier, scope: dict[str, FrameVar]) -> Ty:
    """Replace the named frame variables of a signature (``?a``) by fresh ones."""
    def frame(f: Frame) -> Frame:
        if isinstance(f, str) and f.startswith("?"):
            if f not in scope:
                scope[f] = unifier.fresh(f)
            return scope[f]
        return f

    return map_frames(t, frame)


#: the i -> i+1 rule for frame qualifiers: what is current (c) or realisable desired, about to be
#: commanded (d'), at i is previous (p) at i+1, and what is previous at i is the one before (pp)
_NEXT_QUALIFIER = {"c": "p", "d'": "p", "p": "pp"}


def shift_current_to_previous(t: Ty) -> Ty:
    """The i -> i+1 rule for frames: ``X_c`` and ``X_{d'}`` at i are ``X_p`` at i+1, ``X_p`` at i
    is ``X_{pp}`` at i+1 (all frames of the type at once)."""
    def frame(f: Frame) -> Frame:
        if isinstance(f, str) and "_" in f:
            base, _, qualifier = f.partition("_")
            if qualifier.strip("{}") in _NEXT_QUALIFIER:
                return f"{base}_{_NEXT_QUALIFIER[qualifier.strip('{}')]}"
        return f

    if isinstance(t, FRAMED):
        return map_frames(t, frame)
    if isinstance(t, OptionalT):
        return OptionalT(shift_current_to_previous(t.inner))
    return t
