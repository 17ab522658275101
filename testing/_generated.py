"""The one module that knows how generated code is called and how its tables are shaped; when
the code generator changes its calling convention, this is what changes."""
from __future__ import annotations

import inspect
import re
from typing import Callable

from easpec.runtime.agent import ElementDefinition, FallbackCounter, StepContext, spec_location
from easpec.runtime.primitives import freeze
from easpec.runtime.values import Record

__all__ = ["FallbackCounter", "call", "freeze", "function_line", "function_writes", "guard", "spec_location"]


#: the time of the instant a drawn snapshot is taken at (``now``), us
NOW_US = 1_000_000


class _SnapshotTimes:
    """The times of a drawn snapshot's inputs (for ``new``, ``age``, ``origin``, ``at``): each value
    held was just received, produced and read one period ago; its history is that value alone."""

    def __init__(self, x: Record, period_us: int) -> None:
        self.x, self.then = x, NOW_US - period_us

    def is_new(self, slot: str) -> bool:
        return self.x.get(slot) is not None

    def produced_us(self, slot: str) -> int | None:
        return None if self.x.get(slot) is None else self.then

    origin_us = produced_us

    def value_at(self, slot: str, origin_us: int):
        return self.x.get(slot) if origin_us >= self.then else None


def call(fn: Callable, x: Record, m: Record, period: float, fallbacks: FallbackCounter) -> tuple[dict, dict]:
    """Run one generated transition function (or step) on a snapshot, counting its ``??``
    fallbacks in ``fallbacks``; returns the output buffers and memory fields it wrote."""
    return fn(x, m, _context(x, period, fallbacks))


def _context(x: Record, period: float, fallbacks: FallbackCounter) -> StepContext:
    """The context of a step of a drawn snapshot: at NOW_US, its inputs just received."""
    return StepContext(period, fallbacks, None, NOW_US, _SnapshotTimes(x, int(round(period * 1e6))))


def guard(definition: type[ElementDefinition], transition, x: Record, m: Record, period: float) -> object:
    """The value of a task transition's guard (TransitionInfo.guard names its method) on a snapshot,
    in the context a step of that snapshot has (its ``??`` defaults counted nowhere: a guard's
    fallbacks are not the step's)."""
    return getattr(definition, transition.guard)(x, m, _context(x, period, FallbackCounter()))


def function_writes(definition: type[ElementDefinition], slot: str) -> tuple[str, tuple[str, ...], tuple[str, ...]]:
    """A transition function's spec symbol and the output buffers and memory fields it writes."""
    info = definition.functions[slot]
    return info.symbol, tuple(info.outputs), tuple(info.memory)


_SPEC_COMMENT = re.compile(r"#\s*(\S+\.spec):(\d+)")


def function_line(definition: type[ElementDefinition], slot: str) -> str | None:
    """The spec line (file:line) of a transition function: the first spec comment of its source."""
    try:
        lines, _ = inspect.getsourcelines(getattr(definition, slot))
    except (OSError, TypeError):
        return None
    for line in lines[:3]:
        m = _SPEC_COMMENT.search(line)
        if m:
            return f"{m.group(1)}:{m.group(2)}"
    return None
