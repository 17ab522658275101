"""Load the agent a spec defines and what its steps need from the world (its kinematic models)."""
from __future__ import annotations

import types
from pathlib import Path

from easpec.harness.loader import allow_libraries, find_world, load_agent_module
from easpec.runtime.ops import kinematics
from easpec.runtime.world.description import WorldDescription, load_world

__all__ = ["load_agent", "register_world_kinematics"]


def register_world_kinematics(world: str | Path | WorldDescription) -> list[str]:
    """Register the [kinematics] models of a world file, as a World does, so that
    ``load_kinematic_model(name)`` finds them; returns their names."""
    description = world if isinstance(world, WorldDescription) else load_world(world)
    for name, k in description.kinematics.items():
        kinematics.register_kinematic_model(name, description.mjcf, k.root, k.joints, k.frame)
    return sorted(description.kinematics)


def load_agent(path: str | Path, agent: str | None = None, world: str | Path | None = None,
               libraries: list[str] | tuple[str, ...] = ()) -> types.ModuleType:
    """The generated module of the agent at ``path`` (a .spec file, a folder of them, or a generated
    module), with the kinematic models of its world registered: ``world``, else world.toml in the
    spec's folder; with neither, none (spec-test simulates nothing: a world only lends its
    kinematic models); ``libraries``: operation libraries to allow besides the runtime's. Raises
    harness.loader.SpecError when the spec does not compile."""
    allow_libraries(libraries)
    found = find_world(path, world)
    if found is not None:
        register_world_kinematics(found)
    return load_agent_module(path, agent, prog="spec-test")
