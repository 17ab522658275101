"""easpec.native: the C++ twins of the runtime's operations (include/easpec/ops.hpp), compiled on
first use with the system C++ compiler against the headers of the pin, cmeel-eigen and nanobind
wheels, and cached by content (native/build.py; docs/native.md).

``load()`` returns the compiled module (building it when the cache lacks it: about a minute, progress
on stderr); ``available()`` says whether that works here and ``why_unavailable()`` why not, naming
what to install. ``kinematic_model(model)`` is the C++ twin of a Python KinematicModel, created once
per model. The Python target never needs any of this.
"""
from __future__ import annotations

import importlib.util
import weakref
from types import ModuleType
from typing import Any

from . import build
from .build import BuildError

__all__ = ["BuildError", "available", "blas", "kinematic_model", "load", "load_generated", "native_steps",
           "why_unavailable"]

_state: dict[str, Any] = {"module": None, "error": None, "blas": ""}
#: Python KinematicModel -> its C++ twin (model + data + frame + limits), one per model
_models: "weakref.WeakKeyDictionary[Any, Any]" = weakref.WeakKeyDictionary()


def _import(path, name: str = build.MODULE) -> ModuleType:
    """The extension module ``name`` from the shared object at ``path``."""
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise BuildError(f"easpec.native: cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def load() -> ModuleType:
    """The compiled module, built first if needed; raises BuildError (the reason, naming what to
    install) if it cannot be. It uses numpy's BLAS and scipy's dgesv when they are found (see
    ``blas()``), as the Python twins do."""
    module = _state["module"]
    if module is not None:
        return module
    if _state["error"] is not None:
        raise BuildError(_state["error"])
    try:
        module = _import(build.build())
    except BuildError as exc:
        _state["error"] = str(exc)
        raise
    from . import linalg

    _state["blas"] = linalg.wire(module)
    _state["module"] = module
    return module


def load_generated(source, module: str) -> ModuleType:
    """The compiled module of a translation unit ``spec-compile --target cpp`` wrote (``source``,
    its ``NB_MODULE`` named ``module``), built first if the cache does not have it, using numpy's
    BLAS as the native module does. Raises BuildError naming what to install."""
    from pathlib import Path

    compiled = _import(build.build_generated(Path(source), module), module)
    from . import linalg

    linalg.wire(compiled)
    return compiled


def native_steps(compiled: ModuleType) -> dict[tuple[str, str], "NativeStep"]:
    """The steps of a module ``load_generated`` gave, as the scheduler calls a step:
    ``(x, m, ctx) -> (outputs, memory)``, by (element definition, step method) as the Python
    target names them; the ``??`` fallbacks a step took are counted in ``ctx`` as the Python step
    counts them (a value shared by several lines of a fused step: each line)."""
    names = dict(getattr(compiled, "INVARIANTS", ()))
    checkable = {(d, s): int(mask) for d, s, mask in getattr(compiled, "CHECKS", ())}
    return {(definition, method): NativeStep(getattr(compiled, name), tuple(names.get(definition, ())),
                                             checkable.get((definition, method), 0))
            for definition, method, name in compiled.STEPS}


class NativeStep:
    """One C++ step: called as the scheduler calls a step, or :meth:`bound` to the Python step it
    replaces and to where its invariants' verdicts go (``checks``; which: :meth:`mask_for`)."""

    __slots__ = ("adapter", "invariants", "checkable")

    def __init__(self, adapter, invariants: tuple[str, ...], checkable: int) -> None:
        self.adapter = adapter  # (x, m, ctx, checks) -> (outputs, memory)
        self.invariants = invariants  # the definition's invariants, in order: bit k of a mask is the k-th
        self.checkable = checkable  # the mask of those this step can check in C++

    def __call__(self, x, m, ctx):
        return self.adapter(x, m, ctx, None)

    def mask_for(self, names: tuple[str, ...]) -> int | None:
        """The mask under which the step checks the invariants ``names`` (in the order the monitor
        has them: its verdicts come in that order); None when it cannot check them all in C++."""
        bits = [self.invariants.index(n) if n in self.invariants else -1 for n in names]
        mask = sum(1 << b for b in bits if b >= 0)
        if not names or -1 in bits or bits != sorted(set(bits)) or mask & ~self.checkable:
            return None
        return mask

    def bound(self, python, checks: list):
        """The scheduler's step: this one in C++, checking the invariants ``checks[0]`` names (a
        list ``[mask, outputs, verdicts, tally]``: a step checking some leaves its outputs dict
        there, and its verdicts, or counts them in ``tally`` when it is one; the mask may be set
        later, 0: none), unless the step's context records the values steps name (``--record
        E.NAME``): then ``python``, which names them."""
        adapter = self.adapter

        def step(x, m, ctx):
            return adapter(x, m, ctx, checks) if ctx.named is None else python(x, m, ctx)
        return step


def available() -> bool:
    """Whether the native module can be loaded here (building it when needed)."""
    try:
        load()
    except BuildError:
        return False
    return True


def why_unavailable() -> str:
    """Why ``available()`` is False (the message names what to install); empty when it is True."""
    return "" if available() else str(_state["error"])


def blas() -> str:
    """Which routines the C++ products and solve use: numpy's own (bit-identical twins) or plain loops."""
    load()
    return str(_state["blas"])


def kinematic_model(model) -> Any:
    """The C++ KinematicModel of a Python one (runtime/ops/kinematics.py), made once per model from
    its Pinocchio text archive (pin.Model.saveToString()): the same joints, placements, limits and
    frames, read back exactly."""
    native = _models.get(model)
    if native is None:
        native = load().KinematicModel(model.model.saveToString(), model.frame)
        if native.frame_id != model.frame_id or native.nq != model.nq:
            raise BuildError(f"easpec.native: the C++ model of {model!r} differs from the Python one")
        _models[model] = native
    return native
