"""The paper's three behaviours against the MuJoCo world (issue "The world", done-when list).
Errors are measured from MuJoCo's ground truth, never from the controller's estimates."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER_WORLD, ROOT

from easpec.harness.experiment import RunOptions, run_experiment
from easpec.harness.loader import load_agent_module
from easpec.runtime.scheduler import Scheduler
from easpec.runtime.world.scene import SceneOptions, World


@pytest.fixture(scope="module")
def a1():
    return load_agent_module(ROOT / "spec" / "a1.spec")  # a_1 alone: the scripted conveyor


def test_position_reaches_its_final_pose_within_the_increment_bound(a1):
    world = World(SceneOptions(), PAPER_WORLD)
    increments = []

    def on_commit(r):
        if r.element == "c_1":
            increments.append(r.outputs["e_y_1"])

    s = Scheduler(a1.AGENT, "position", {n: world.device(n) for n in ("irp6", "R_1_1", "R_1_2")},
                  on_commit=on_commit)

    def advance(t_us):
        while world.time < t_us * 1e-6 - 1e-9:
            world.step()

    s.run_until(5_000_000, advance)
    mem = s.elements["c_1"].memory
    goal = mem["trajectory"][-1]
    grip = world.pose("gripper")
    assert np.linalg.norm(grip[:3, 3] - goal[:3, 3]) < 1e-3
    angle = np.arccos(np.clip((np.trace(goal[:3, :3].T @ grip[:3, :3]) - 1) / 2, -1, 1))
    assert angle < 0.01
    dt = 0.002
    steps = np.array([np.linalg.norm(t[:3, 3]) for t in increments])
    rot = np.array([np.arccos(np.clip((np.trace(t[:3, :3]) - 1) / 2, -1, 1)) for t in increments])
    assert steps.max() <= mem["v_max"] * dt + 1e-9
    assert rot.max() <= mem["omega_max"] * dt + 1e-9
    world.close()


def test_position_motion_respects_the_acceleration_bound(a1):
    world = World(SceneOptions(), PAPER_WORLD)
    s = Scheduler(a1.AGENT, "position", {n: world.device(n) for n in ("irp6", "R_1_1", "R_1_2")})

    def advance(t_us):
        while world.time < t_us * 1e-6 - 1e-9:
            world.step()

    positions = []
    for k in range(1, 401):
        s.run_until(k * 10_000, advance)
        positions.append(world.pose("gripper")[:3, 3])
    v = np.diff(np.array(positions), axis=0) / 0.01
    acc = np.linalg.norm(np.diff(v, axis=0), axis=1) / 0.01
    mem = s.elements["c_1"].memory
    assert np.linalg.norm(v, axis=1).max() <= mem["v_max"] * 1.02
    # the motion itself (ground truth) keeps to the acceleration bound, up to the servos' own dynamics
    assert acc.max() <= mem["a_max"] * 1.6, acc.max()
    world.close()


def _oscillations(signal: np.ndarray) -> int:
    """Sign changes of the velocity along the track (10 ms samples, lightly smoothed)."""
    v = np.convolve(np.diff(signal), np.ones(5) / 5, mode="valid")
    v = v[np.abs(v) > 1e-5]
    return int(np.sum(np.diff(np.sign(v)) != 0))


@pytest.mark.parametrize("behaviour", ["pb_eol_sac", "pb_eol_eih"])
def test_visual_servo_tracks_the_ball(a1, behaviour):
    result = run_experiment(a1, RunOptions(behaviour, duration_s=20.0))
    m = result.metrics
    assert m["rms_error_m"] <= 0.015, m
    assert m["target_lost_frames"] == 0
    assert m["frames"] >= 500 and m["control_steps"] >= 9990
    t, ball, grip = result.trace["time"], result.trace["ball"], result.trace["gripper"]
    after = t >= 2.0
    # the end-effector follows the ball, with lag but without oscillation
    assert np.corrcoef(ball[after, 1], grip[after, 1])[0, 1] > 0.99
    assert _oscillations(grip[after, 1]) <= _oscillations(ball[after, 1]) + 2
