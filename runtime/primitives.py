"""The primitives generated modules are written in: binding a spec's operations to Python
callables, read-only tables and constants, and the language's operators (``*`` of poses, ``^{-1}``,
arithmetic, list literals). Never imports the compiler."""
from __future__ import annotations

import importlib
import os
import re
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

from .values import Record

__all__ = ["Record", "bind", "component", "compose", "inverse", "rotate", "transform_point"]

_MODULE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class OperationBindingError(ImportError):
    pass


#: Modules operations may be bound to: the runtime's own and those named (comma separated) in the
#: environment variable EASPEC_LIBRARIES, e.g. EASPEC_LIBRARIES=mylab.ops (spec-run --allow-library).
#: A spec naming any other module (os, subprocess, ...) cannot make the runtime import it.
DEFAULT_LIBRARY_ROOTS = ("easpec.runtime.ops",)


def library_roots() -> tuple[str, ...]:
    extra = tuple(r.strip() for r in os.environ.get("EASPEC_LIBRARIES", "").split(",") if r.strip())
    return DEFAULT_LIBRARY_ROOTS + extra


def bind(module: str, function: str, name: str) -> Callable:
    """Resolve an operation's binding ``library.function`` to a Python callable."""
    if not _MODULE.match(module) or not _NAME.match(function) or function.startswith("_"):
        raise OperationBindingError(f"operation {name}: invalid binding {module}.{function}")
    roots = library_roots()
    if not any(module == r or module.startswith(r + ".") for r in roots):
        raise OperationBindingError(
            f"operation {name}: {module} is not an allowed operation library (allowed: {', '.join(roots)}); "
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
    elif isinstance(value, Record):
        for v in value.values():
            freeze(v)
    return value


# ---- primitives of the language's operators ----
def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a @ b


def inverse(t: np.ndarray) -> np.ndarray:
    r = t[:3, :3]
    out = np.eye(4)
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ t[:3, 3]
    return out


def transform_point(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    return t[:3, :3] @ p + t[:3, 3]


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
