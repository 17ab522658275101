"""Simulated world of the experiments (paper, section 6): an IRp-6-like arm, a conveyor
moving a blue ball sinusoidally, a stand-alone camera R_1_1 and an eye-in-hand camera R_1_2.

``SCENE_PATH`` and the constants below are importable without MuJoCo; :class:`World` and
:class:`SceneOptions` load :mod:`.scene` (and MuJoCo) on first access.  Import this package
with ``MUJOCO_GL=egl`` in the environment (``scene`` sets it by default if unset).
"""
from __future__ import annotations

import pathlib
from typing import Any

#: The MJCF file shared by MuJoCo (simulation, rendering) and Pinocchio (kinematics).
SCENE_PATH: pathlib.Path = pathlib.Path(__file__).resolve().with_name("irp6.xml")

#: Default initial joint positions: gripper pointing straight down, site E 0.25 m above the
#: ball centre at the conveyor's start position (E at (0.8, -0.1, 0.60) in frame 0).
READY_JOINTS: tuple[float, ...] = (-0.124354995, 0.392076372, -0.064057066, -0.328019306, 0.0, -0.124354995)

__all__ = ["READY_JOINTS", "SCENE_PATH", "SceneOptions", "World"]


def __getattr__(name: str) -> Any:  # lazy: keep `import ...world` free of MuJoCo
    if name in ("World", "SceneOptions", "ArmDevice", "CameraDevice"):
        from . import scene

        return getattr(scene, name)
    raise AttributeError(name)
