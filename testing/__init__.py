"""Property testing of specs: Hypothesis strategies for the values of every type of the language,
snapshots of an element's inputs and memory, a plain ``step`` calling generated code directly, and
the checks ``spec-test`` runs (docs/testing.md)."""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # (for the type checkers: at run time each is imported when first used)
    from .agents import load_agent, register_world_kinematics
    from .properties import PropertyViolation, check_step, describe_snapshot, describe_value, equal_values
    from .rendered import rendered_camera_frames
    from .runner import SETTINGS, Outcome, check_run
    from .stepping import ElementRun, Snapshot, StepResult, run_of, runs, step
    from .strategies import (
        OpaqueProviderError,
        around,
        binaries,
        camera_frames,
        features,
        fields,
        from_type,
        images,
        kinematic_models,
        matrices,
        positions,
        reals,
        register_opaque,
        rotations,
        segments,
        transforms,
        vectors,
    )

#: where each public name lives: imported when first used, so that ``spec-test --help`` and the
#: command's own check of the testing extra run without Hypothesis installed
_WHERE = {
    "load_agent": "agents", "register_world_kinematics": "agents",
    "PropertyViolation": "properties", "check_step": "properties", "describe_snapshot": "properties",
    "describe_value": "properties", "equal_values": "properties",
    "rendered_camera_frames": "rendered",
    "SETTINGS": "runner", "Outcome": "runner", "check_run": "runner",
    "ElementRun": "stepping", "Snapshot": "stepping", "StepResult": "stepping", "run_of": "stepping",
    "runs": "stepping", "step": "stepping",
    **{name: "strategies" for name in (
        "OpaqueProviderError", "around", "binaries", "camera_frames", "features", "fields", "from_type", "images",
        "kinematic_models", "matrices", "positions", "reals", "register_opaque", "rotations", "segments",
        "transforms", "vectors")},
}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


__all__ = [
    "SETTINGS", "ElementRun", "OpaqueProviderError", "Outcome", "PropertyViolation", "Snapshot", "StepResult",
    "around", "binaries", "camera_frames", "check_run", "check_step", "describe_snapshot", "describe_value",
    "equal_values", "features", "fields", "from_type", "images", "kinematic_models", "load_agent", "matrices",
    "positions", "reals", "register_opaque", "rendered_camera_frames", "register_world_kinematics", "rotations", "run_of", "runs",
    "segments", "step", "transforms", "vectors",
]
