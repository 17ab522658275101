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


def native_steps(compiled: ModuleType) -> dict[tuple[str, str], Any]:
    """The steps of a module ``load_generated`` gave, as the scheduler calls a step:
    ``(x, m, ctx) -> (outputs, memory)``, by (element definition, step method) as the Python
    target names them; the ``??`` fallbacks a step took are counted in ``ctx`` as the Python step
    counts them (a value shared by several lines of a fused step: each line)."""
    sites = compiled.SITES
    steps: dict[tuple[str, str], Any] = {}
    for definition, method, name in compiled.STEPS:
        steps[(definition, method)] = _step(getattr(compiled, name), sites)
    return steps


def _step(fn, sites):
    def run(x, m, ctx):
        outputs, memory, fell_back = fn(x, m, ctx.period, ctx)
        for i in fell_back:
            group = sites[i]
            ctx.fell_back(group if len(group) > 1 else group[0], None)
        return outputs, memory
    return run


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
