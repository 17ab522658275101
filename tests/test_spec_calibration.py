"""The spec's constants of the scene agree with the paper's world (spec/world.toml and
spec/irp6.xml): the world file's [[calibration]] entries, checked as spec-run checks them."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER_WORLD

from easpec.generated import a_1
from easpec.harness.binding import BindingError, check_calibration
from easpec.runtime.world.scene import SceneOptions, World


@pytest.fixture(scope="module")
def world():
    w = World(SceneOptions(), PAPER_WORLD)
    yield w
    w.close()


def test_the_paper_world_calibration_holds(world):
    done = check_calibration(world, a_1.AGENT, a_1.AGENT.initial_memory())
    assert {d.split(" == ")[0] for d in done} == {
        "e_1_1.gear", "e_1_1.offset", "e_1_1.\\Theta_p", "c_1.^0_C T", "c_1.^E_C T", "c_1.^0_B T"}


_SHIFT = np.zeros((4, 4))
_SHIFT[0, 3] = 0.01  # 1 cm


@pytest.mark.parametrize("element, field, change, key", [
    ("e_1_1", "gear", lambda v: v * 1.01, "e_1_1.gear"),
    ("e_1_1", "offset", lambda v: v + 0.1, "e_1_1.offset"),
    ("e_1_1", "Theta_p", lambda v: v + 0.01, "e_1_1.\\Theta_p"),
    ("c_1", "E_C_T", lambda v: v + _SHIFT, "c_1.^E_C T"),
    ("c_1", "s_0_C_T", lambda v: v + _SHIFT, "c_1.^0_C T"),
])
def test_a_calibration_mismatch_names_both_sides(world, element, field, change, key):
    memory = a_1.AGENT.initial_memory()
    memory[element] = {**memory[element], field: change(np.asarray(memory[element][field]))}
    with pytest.raises(BindingError) as err:
        check_calibration(world, a_1.AGENT, memory)
    text = str(err.value)
    assert str(PAPER_WORLD.path) in text and "[[calibration]]" in text
    assert f"spec {key} = " in text and "but world" in text


def test_ball_plane_height_matches_the_scene(world):
    assert a_1.k_h_O == pytest.approx(world.point("ball")[2], abs=1e-6)


# ---- a calibration is a pose with a direction -----------------------------------------------------
def _spec_with(tmp_path, old: str, new: str):
    """spec/ with one declaration of a1.spec changed, loaded as spec-run loads it."""
    import shutil

    from conftest import ROOT

    from easpec.harness.loader import load_agent_module

    folder = tmp_path / "spec"
    shutil.copytree(ROOT / "spec", folder)
    text = (folder / "a1.spec").read_text()
    assert old in text
    # the field declared the other way, used the other way: what the frame checker accepts
    text = text.replace(old, new, 1).replace("^c c_1^i.^0_B T * ", "^c c_1^i.^0_B T^{-1} * ")
    (folder / "a1.spec").write_text(text)
    return load_agent_module(folder / "a1.spec")


def test_a_calibration_declared_backwards_with_the_forward_numbers_is_refused(world, tmp_path):
    """The issue's case: ^0_B T declared T[a_2.0 <- 0] (the pose of 0 in a_2's base) holding the
    numbers of T[0 <- a_2.0]. The numbers agree with the world's pose; the direction does not."""
    module = _spec_with(tmp_path, "^0_B T     : T[0 <- a_2.0] =", "^0_B T     : T[a_2.0 <- 0] =")
    with pytest.raises(BindingError, match=r"spec c_1\.\^0_B T = .* but world bodies\.conveyor\.pose"):
        check_calibration(world, module.AGENT, module.AGENT.initial_memory())


def test_a_calibration_declared_backwards_with_the_inverse_numbers_holds(world, tmp_path):
    module = _spec_with(tmp_path, "^0_B T     : T[0 <- a_2.0] = pose(0.8, 0.0, 0.0, 0.0, 0.0, 0.0)",
                        "^0_B T     : T[a_2.0 <- 0] = pose(-0.8, 0.0, 0.0, 0.0, 0.0, 0.0)")
    done = check_calibration(world, module.AGENT, module.AGENT.initial_memory())
    assert "c_1.^0_B T == bodies.conveyor.pose" in done


def test_a_pose_between_other_frames_or_without_frames_is_refused(world, tmp_path):
    from dataclasses import replace

    from conftest import PAPER_WORLD

    d = PAPER_WORLD
    entries = list(d.calibration)
    k = next(i for i, c in enumerate(entries) if c.world == "bodies.conveyor.pose")
    for frames, says in ((("0", "C"), r"is T\[0 <- C\] in the spec's frames, but spec c_1\.\^0_B T is declared "
                                      r"T\[0 <- a_2\.0\]"), (None, r'frames = "0 <- a_2\.0"')):
        entries[k] = replace(entries[k], frames=frames)
        world.description = replace(d, calibration=tuple(entries))
        try:
            with pytest.raises(BindingError, match=says):
                check_calibration(world, a_1.AGENT, a_1.AGENT.initial_memory())
        finally:
            world.description = d
