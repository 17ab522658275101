"""The spec's constants of the scene agree with the paper's world (runtime/world/paper.toml and
irp6.xml): the world file's [[calibration]] entries, checked as spec-run checks them."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER_WORLD

from easpec.generated import a_1
from easpec.harness.binding import BindingError, check_calibration
from easpec.runtime.world.scene import World


@pytest.fixture(scope="module")
def world():
    w = World()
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
