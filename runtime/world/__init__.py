"""Simulated worlds: a MuJoCo scene built from a world description file (TOML, see
docs/worlds.md). No world is built in: a spec's world lives beside it (the paper's is
``spec/world.toml`` with its MJCF ``spec/irp6.xml``).

:mod:`.description` is importable without MuJoCo; :class:`World` and :class:`SceneOptions` load
:mod:`.scene` (and MuJoCo) on first access. Import with ``MUJOCO_GL=egl`` in the environment
(``scene`` sets it by default if unset).
"""
from __future__ import annotations

from typing import Any

from .description import WorldDescription, WorldError, load_world

__all__ = ["SceneOptions", "World", "WorldDescription", "WorldError", "load_world"]


def __getattr__(name: str) -> Any:  # lazy: keep `import ...world` free of MuJoCo
    if name in ("World", "SceneOptions", "JointDrive", "CameraDevice", "SensorDevice"):
        from . import scene

        return getattr(scene, name)
    raise AttributeError(name)
