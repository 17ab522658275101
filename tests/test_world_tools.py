"""spec-world (harness/world_tools.py): a ready pose by inverse kinematics, a camera aimed by
look-at, each checked against the paper's world it must reproduce."""
from __future__ import annotations

import re

import numpy as np
from conftest import ROOT

from easpec.harness.world_tools import look_at, main


def _numbers(text: str) -> list[float]:
    return [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", text)]


def test_the_ready_pose_of_the_paper_s_arm_is_the_world_s_initial_joints(capsys):
    """0.25 m above the ball's track, pointing down: the joints spec/world.toml starts the arm at."""
    assert main(["ready-pose", str(ROOT / "spec/world.toml"), "--pose", "0.8,-0.1,0.6,3.141592653589793,0,0"]) == 0
    out = capsys.readouterr().out
    joints = _numbers(out.splitlines()[0].split(":", 1)[1])
    initial = [-0.124355, 0.392076, -0.064057, -0.328019, 0.0, -0.124355]
    assert np.allclose(joints, initial, atol=1e-6) and "differs from the pose by" in out


def test_an_unreachable_pose_has_no_ready_pose(capsys):
    assert main(["ready-pose", str(ROOT / "spec/world.toml"), "--pose", "5,0,0.6,3.14159,0,0"]) == 1
    assert "no joint angles" in capsys.readouterr().err


def test_look_at_gives_the_paper_s_stand_alone_camera(capsys):
    """From irp6.xml's R_1_1 position at the conveyor's middle: the spec's ^0_C T and the MJCF's xyaxes."""
    assert main(["look-at", "--eye", "1.25,0,1.6", "--target", "0.8,0,0.35"]) == 0
    out = capsys.readouterr().out
    spec = _numbers(out.splitlines()[0].split("pose(", 1)[1])
    assert np.allclose(spec, [1.25, 0.0, 1.6, -2.79603704, 0.0, 1.57079633], atol=1e-7)
    mjcf = (ROOT / "spec/irp6.xml").read_text()
    camera = re.search(r'<camera name="R_1_1" pos="([^"]+)" xyaxes="([^"]+)"', mjcf)
    assert camera and f'pos="{camera.group(1)}" xyaxes="{camera.group(2)}"' in out


def test_look_at_keeps_the_image_upright_and_refuses_a_vertical_line_of_sight():
    t = look_at(np.array([0.0, 0.0, 2.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    assert np.allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3)) and np.isclose(np.linalg.det(t[:3, :3]), 1.0)
    assert t[2, 1] < 0  # the image's y (down) points down in the world
    try:
        look_at(np.zeros(3), np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0]))
    except ValueError as exc:
        assert "--up" in str(exc)
    else:
        raise AssertionError("a vertical line of sight with up = z was accepted")
