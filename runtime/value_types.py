"""Runtime type descriptors: the generated modules declare every buffer and memory field with one,
and in debug mode the scheduler checks each value written against it (type and shape). The
checker's types (compiler/spec_types.py, with frame variables and unification) map onto these in
compiler/codegen.py's emit_type; the runtime does not import the compiler, so they are two."""
from __future__ import annotations

import importlib
from dataclasses import dataclass

import numpy as np

from .libraries import allowed
from .values import Record


class BufferTypeError(TypeError):
    """A value written to a buffer or memory field does not match its declared type."""


class RuntimeType:
    def check(self, value, where: str) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def _fail(self, value, where: str, why: str) -> None:
        raise BufferTypeError(f"{where}: expected {self}, got {_describe(value)} ({why})")


def _describe(value) -> str:
    if isinstance(value, np.ndarray):
        return f"array {value.dtype}{list(value.shape)}"
    return type(value).__name__


@dataclass(frozen=True)
class AnyType(RuntimeType):
    def check(self, value, where):
        pass


@dataclass(frozen=True)
class Scalar(RuntimeType):
    name: str

    def check(self, value, where):
        ok = {
            "real": lambda v: isinstance(v, (float, int, np.floating, np.integer)) and not isinstance(v, bool),
            "int": lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, bool),
            "bool": lambda v: isinstance(v, (bool, np.bool_)),
            "string": lambda v: isinstance(v, str),
        }[self.name](value)
        if not ok:
            self._fail(value, where, "wrong scalar type")

    def __str__(self):
        return self.name


_DTYPES = {"vector": np.floating, "matrix": np.floating, "image": np.uint8, "binary": np.uint8}


@dataclass(frozen=True)
class Array(RuntimeType):
    kind: str
    dims: tuple

    def check(self, value, where):
        if not isinstance(value, np.ndarray):
            self._fail(value, where, "not an array")
        if value.ndim != len(self.dims) or any(d is not None and d != s for d, s in zip(self.dims, value.shape)):
            self._fail(value, where, "wrong shape")
        if not np.issubdtype(value.dtype, _DTYPES[self.kind]):
            self._fail(value, where, "wrong element type")

    def __str__(self):
        return f"{self.kind}[{', '.join('?' if d is None else str(d) for d in self.dims)}]"


@dataclass(frozen=True)
class TransformType(RuntimeType):
    reference: str
    frame: str

    def check(self, value, where):
        if not isinstance(value, np.ndarray) or value.shape != (4, 4) or value.dtype != np.float64:
            self._fail(value, where, "a transformation is a float64 4x4 array")

    def __str__(self):
        return f"T[{self.reference} <- {self.frame}]"


@dataclass(frozen=True)
class PositionType(RuntimeType):
    reference: str
    frame: str

    def check(self, value, where):
        if not isinstance(value, np.ndarray) or value.shape != (3,) or value.dtype != np.float64:
            self._fail(value, where, "a position is a float64 array of 3")

    def __str__(self):
        return f"P[{self.reference} <- {self.frame}]"


@dataclass(frozen=True)
class FreeVectorType(RuntimeType):
    """``V[A]``: a displacement or velocity in frame A, float64 (3,) like a position."""

    reference: str

    def check(self, value, where):
        if not isinstance(value, np.ndarray) or value.shape != (3,) or value.dtype != np.float64:
            self._fail(value, where, "a free vector is a float64 array of 3")

    def __str__(self):
        return f"V[{self.reference}]"


@dataclass(frozen=True)
class OptionalType(RuntimeType):
    inner: RuntimeType

    def check(self, value, where):
        if value is not None:
            self.inner.check(value, where)

    def __str__(self):
        return f"optional[{self.inner}]"


@dataclass(frozen=True)
class TrajectoryType(RuntimeType):
    inner: RuntimeType

    def check(self, value, where):
        if not isinstance(value, tuple) or not value:
            self._fail(value, where, "a trajectory is a non-empty tuple")
        for i, v in enumerate(value):
            self.inner.check(v, f"{where}[{i}]")

    def __str__(self):
        return f"trajectory[{self.inner}]"


@dataclass(frozen=True)
class RecordType(RuntimeType):
    fields: tuple
    name: str = ""

    def check(self, value, where):
        if not isinstance(value, Record) or tuple(value) != tuple(k for k, _ in self.fields):
            self._fail(value, where, f"a record with fields {', '.join(k for k, _ in self.fields)}")
        for k, t in self.fields:
            t.check(value[k], f"{where}.{k}")

    def __str__(self):
        return self.name or "record"


@dataclass(frozen=True)
class OpaqueType(RuntimeType):
    path: str

    def check(self, value, where):
        """Whether ``value`` is of the class ``module:Class`` names, by the names of its classes
        (nothing is imported for it); a class re-exported under another module's name is
        imported to compare, only from an allowed operation library."""
        module, _, cls = self.path.partition(":")
        if any(f"{c.__module__}:{c.__qualname__}" == self.path for c in type(value).__mro__):
            return
        if allowed(module):
            expected = getattr(importlib.import_module(module), cls, None)
            if isinstance(expected, type) and isinstance(value, expected):
                return
        self._fail(value, where, f"not a {cls}")

    def __str__(self):
        return self.path
