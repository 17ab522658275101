"""The primitives generated modules are written in: binding a spec's operations to Python
callables, read-only tables and constants, and the language's operators (``*`` of poses, ``^{-1}``,
arithmetic, list literals). Never imports the compiler."""
from __future__ import annotations

import importlib
import math
import re
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

from .libraries import allowed, library_roots
from .values import DeferredRecord, Record

__all__ = ["Record", "bind", "component", "compose", "inverse", "rotate", "transform_point"]

_MODULE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class OperationBindingError(ImportError):
    pass


def bind(module: str, function: str, name: str) -> Callable:
    """Resolve an operation's binding ``library.function`` to a Python callable."""
    if not _MODULE.match(module) or not _NAME.match(function) or function.startswith("_"):
        raise OperationBindingError(f"operation {name}: invalid binding {module}.{function}")
    if not allowed(module):
        raise OperationBindingError(
            f"operation {name}: {module} is not an allowed operation library (allowed: {', '.join(library_roots())}); "
            "allow it with EASPEC_LIBRARIES=<module> or spec-run --allow-library <module>")
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise OperationBindingError(f"operation {name}: cannot import {module}: {exc}") from exc
    fn = getattr(mod, function, None)
    if not callable(fn):
        raise OperationBindingError(f"operation {name}: {module} has no callable {function}")
    return fn


def frozen(mapping: dict) -> Mapping:
    """Read-only class-level tables of generated element definitions."""
    return MappingProxyType(mapping)


def constant(value, rtype, name: str):
    rtype.check(value, f"constant {name}")
    return freeze(value)


def freeze(value):
    """Values in buffers and memory are immutable: arrays become read-only."""
    if isinstance(value, np.ndarray) and value.flags.writeable:
        value.setflags(write=False)
    elif isinstance(value, tuple):
        for v in value:
            freeze(v)
    elif isinstance(value, Record) and not isinstance(value, DeferredRecord):  # that one arrives frozen
        for v in value.values():
            freeze(v)
    return value


def non_finite(value) -> bool:
    """Whether a buffer value holds a NaN or an infinity (in a float array, a float, a record's
    or a tuple's fields): what the scheduler counts in the inputs a step is given."""
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "f" and value.size <= 64:  # a pose or a vector: cheaper without a ufunc
            return not all(map(math.isfinite, value.ravel().tolist()))
        return value.dtype.kind in "fc" and not np.isfinite(value).all()
    if isinstance(value, float):
        return not math.isfinite(value)
    if isinstance(value, Mapping):
        return any(non_finite(v) for v in value.values())
    if isinstance(value, tuple):
        return any(non_finite(v) for v in value)
    return False


# ---- primitives of the language's operators ----
# The operators below keep their last two results for read-only arguments (frozen buffer and memory
# values: the same objects are the same values): between two camera frames a control step
# composes the same target with the same constants at every step, and a step inverting both a
# buffer value and a constant would evict one with the other if only one were kept. What they keep
# is read-only. Their arithmetic stays NumPy's: on Python floats they are no faster in a closed
# loop (compose, measured) or round differently from NumPy's BLAS products, which moves the
# predictive servos' 20 s RMS errors by ~0.01 mm (inverse, transform_point).


class _Kept:
    """The last two (arguments, result) of an operator, for read-only arguments."""

    __slots__ = ("a0", "b0", "r0", "a1", "b1", "r1")

    def __init__(self) -> None:
        self.a0 = self.b0 = self.r0 = self.a1 = self.b1 = self.r1 = None

    def keep(self, a, b, r) -> None:
        self.a1, self.b1, self.r1 = self.a0, self.b0, self.r0
        self.a0, self.b0, self.r0 = a, b, r


_last_compose = _Kept()
_last_point = _Kept()
_last_inverse = _Kept()  # b unused


def _frozen(a, b) -> bool:
    return type(a) is np.ndarray and type(b) is np.ndarray and not a.flags.writeable and not b.flags.writeable


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    k = _last_compose
    if a is k.a0 and b is k.b0:
        return k.r0
    if a is k.a1 and b is k.b1:
        return k.r1
    out = a @ b
    if _frozen(a, b):
        out.setflags(write=False)
        k.keep(a, b, out)
    return out


def inverse(t: np.ndarray) -> np.ndarray:
    """``T^{-1}`` of a rigid transformation: (R^T, -R^T t). The inverse of a value in memory that
    no function writes (``^E_O T_d^{-1}``) is the same at every step: the inverses of the last two
    read-only arguments are kept, read-only too. (A read-only array is a frozen buffer or memory
    value: the same object, the same value.)"""
    k = _last_inverse
    if t is k.a0:
        return k.r0
    if t is k.a1:
        return k.r1
    r = t[:3, :3]
    out = np.eye(4)
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ t[:3, 3]
    if type(t) is np.ndarray and not t.flags.writeable:
        out.setflags(write=False)
        k.keep(t, None, out)
    return out


def transform_point(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``T[A <- B] * P[B]``: R p + t."""
    k = _last_point
    if t is k.a0 and p is k.b0:
        return k.r0
    if t is k.a1 and p is k.b1:
        return k.r1
    out = t[:3, :3] @ p + t[:3, 3]
    if _frozen(t, p):
        out.setflags(write=False)
        k.keep(t, p, out)
    return out


def rotate(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``T[A <- B] * V[B]``: a free vector is rotated, never translated."""
    return t[:3, :3] @ v


def component(v: np.ndarray, index: int) -> float:
    """``p.x``, ``v.y``, ``v.z`` of a position or free vector."""
    return float(v[index])


def vector(items) -> np.ndarray:
    return np.asarray(items, dtype=np.float64)


def trajectory(items) -> tuple:
    return tuple(items)
