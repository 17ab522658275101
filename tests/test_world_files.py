"""World description files (docs/worlds.md): every error a user can make in one, or between a
spec and a world, is a clear message naming the file and the key, before the first step."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_WORLD, ROOT

from easpec.generated import a_1, a_2
from easpec.harness.binding import BindingError, bind
from easpec.harness.cli import main
from easpec.harness.experiment import RunOptions, run_experiment
from easpec.runtime.world.description import WorldError, load_world
from easpec.runtime.world.scene import SceneOptions, World

PAPER_TEXT = PAPER_WORLD.path.read_text(encoding="utf-8")


def world_file(tmp_path: Path, old: str = "", new: str = "", text: str | None = None) -> Path:
    """The paper's world file with ``old`` replaced by ``new``, beside a copy of its MJCF."""
    shutil.copy(PAPER_WORLD.mjcf, tmp_path / PAPER_WORLD.mjcf.name)
    body = PAPER_TEXT if text is None else text
    if old:
        assert old in body, old
        body = body.replace(old, new, 1)
    path = tmp_path / "world.toml"
    path.write_text(body, encoding="utf-8")
    return path


def test_the_paper_world_loads_and_binds():
    w = load_world(ROOT / "spec" / "world.toml")
    # the devices of both agents of spec/: a_1's arm and cameras, the conveyor agent a_2's drive
    assert set(w.devices) == {e.device for m in (a_1, a_2) for e in m.AGENT.elements if e.device}
    b = bind(a_1.AGENT, w, "pb_eol_eih")
    assert b.command_periods == {"irp6": 0.002} and b.offset.field == "E_O_T_d"


@pytest.mark.parametrize("old, new, key, says", [
    ('joints = ["j1", "j2", "j3", "j4", "j5", "j6"]\nactuators', 'joints = ["j1", "j2", "j3", "j4", "j5", "j7"]\nactuators',
     "[devices.irp6]", "joints: no joint 'j7' in irp6.xml"),
    ('camera = "R_1_2"', 'camera = "eih"', "[devices.R_1_2]", "camera: no camera 'eih' in irp6.xml"),
    ('actuators = ["m1", "m2", "m3", "m4", "m5", "m6"]', 'actuators = ["m1", "m2", "m3", "m4", "m6", "m5"]',
     "[devices.irp6]", "actuators: 'm6' drives joint 'j6', not 'j5'"),
    ('[truth.ball]\ngeom = "ball"', '[truth.ball]\ngeom = "sphere"', "[truth.ball]", "geom: no geom 'sphere'"),
    ('actuator = "conveyor_drive"', 'actuator = "m1"', "[machines.conveyor]", "does not drive joint 'conveyor_slide'"),
    ('frame = "E"', 'frame = "tool"', "[kinematics.irp6]", "frame: no site 'tool'"),
    ('root = "pedestal"', 'root = "gripper"', "[kinematics.irp6]", "body 'gripper' hangs below the joints of body 'wrist_roll'"),
])
def test_a_name_the_mjcf_does_not_have_is_an_error_naming_the_key_and_the_file(tmp_path, old, new, key, says):
    path = world_file(tmp_path, old, new)
    with pytest.raises(WorldError) as err:
        World(SceneOptions(), load_world(path)).close()
    assert str(path) in str(err.value) and key in str(err.value) and says in str(err.value), str(err.value)


@pytest.mark.parametrize("old, new, key, says", [
    ('servo = "stream"', 'servo = "pid"', "[devices.irp6.servo]", "unknown servo model 'pid'"),
    ('servo = "stream"', 'servo = "stream"\nspeed = 3', "[devices.irp6]", "unknown key 'speed'"),
    ('kind = "camera"', 'kind = "lidar"', "[devices.R_1_1.kind]", "unknown device kind 'lidar'"),
    ('offset = [1.5, -2.25, 0.75, 3.1, -1.2, 2.4]', 'offset = [1.5, -2.25]', "[devices.irp6.offset]", "must have 6 values"),
    ('amplitude = 0.1', 'amplitude = "far"', "[machines.conveyor.amplitude]", "must be float"),
    ('follower = "gripper"\ntarget = "ball"\noffset', 'follower = "hand"\ntarget = "ball"\noffset',
     "[metrics.default.follower]", "'hand' is not a [truth] quantity"),
    ('mjcf = "irp6.xml"', 'mjcf = "ur5e.xml"', "[world.mjcf]", "no MJCF file"),
    ("format = 1", "format = 2", "[world.format]", "format 2 is not supported"),
])
def test_a_malformed_world_file_is_an_error_naming_the_key_and_the_file(tmp_path, old, new, key, says):
    path = world_file(tmp_path, old, new)
    with pytest.raises(WorldError) as err:
        load_world(path)
    assert str(path) in str(err.value) and key in str(err.value) and says in str(err.value), str(err.value)


def test_invalid_toml_names_the_file(tmp_path):
    path = world_file(tmp_path, "[devices.irp6]", "[devices.irp6")
    with pytest.raises(WorldError, match=re.escape(str(path)) + ": not valid TOML"):
        load_world(path)


def test_a_device_the_world_does_not_provide(tmp_path):
    path = world_file(tmp_path, "[devices.irp6]", "[devices.arm]")
    path.write_text(path.read_text().replace("devices.irp6.", "devices.arm."))
    with pytest.raises(BindingError) as err:
        bind(a_1.AGENT, load_world(path), "pb_eol_eih")
    text = str(err.value)
    assert "E_1 is bound to device 'irp6'" in text and str(path) in text and "it has: arm, conveyor, R_1_1, R_1_2" in text


def test_a_camera_bound_where_the_spec_has_an_effector(tmp_path):
    path = world_file(tmp_path, '[devices.R_1_1]\nkind = "camera"\ncamera = "R_1_1"\nwidth = 320\nheight = 240',
                      '[devices.R_1_1]\nkind = "sensors"\nsensors = ["x"]')
    with pytest.raises(BindingError, match=r"R_\{1,1\}'s buffer \^r_y R_\{1,1,1\} is .*CameraFrame.*but device "
                                           r"'R_1_1' .* is a sensors device, which reads a vector"):
        bind(a_1.AGENT, load_world(path), "pb_eol_eih")
    path = world_file(tmp_path, '[devices.R_1_1]\nkind = "camera"\ncamera = "R_1_1"\nwidth = 320\nheight = 240',
                      '[devices.R_1_1]\nkind = "joint_drive"\njoints = ["j1"]\nactuators = ["m1"]')
    with pytest.raises(BindingError, match=r"R_\{1,1\} is a real receptor, but 'R_1_1' .* is a joint_drive"):
        bind(a_1.AGENT, load_world(path), "pb_eol_eih")


@pytest.mark.parametrize("old, new, behaviour, says", [
    ('offset = "c_1.^E_O T_d"', 'offset = "c_1.k"', "pb_eol_eih", r"\[metrics.default\] offset: c_1.k is int, not a transform"),
    ('trajectory = "c_1.trajectory"', 'trajectory = "c_1.k"', "position", r"trajectory: c_1.k is int, not a trajectory"),
    ('index = "c_1.k"', 'index = "c_1.trajectory"', "position", r"index: c_1.trajectory is trajectory.*, not an int"),
])
def test_a_metric_reference_of_the_wrong_type_is_refused_before_the_run(tmp_path, old, new, behaviour, says):
    """Issue 24: a metric's memory reference of another type ran on into a TypeError (the waypoint
    index given a trajectory); each is checked when the world is bound, naming the table and key."""
    path = world_file(tmp_path, old, new)
    with pytest.raises(BindingError, match=says):
        bind(a_1.AGENT, load_world(path), behaviour)


def test_a_six_joint_spec_against_a_five_joint_drive_names_the_buffer_and_both_sizes(tmp_path):
    path = world_file(tmp_path, 'joints = ["j1", "j2", "j3", "j4", "j5", "j6"]\nactuators = ["m1", "m2", "m3", "m4", "m5", "m6"]\n'
                                'offset = [1.5, -2.25, 0.75, 3.1, -1.2, 2.4]',
                      'joints = ["j1", "j2", "j3", "j4", "j5"]\nactuators = ["m1", "m2", "m3", "m4", "m5"]\n'
                      'offset = [1.5, -2.25, 0.75, 3.1, -1.2]')
    path.write_text(path.read_text().replace(
        "initial = [-0.124354995, 0.392076372, -0.064057066, -0.328019306, 0.0, -0.124354995]",
        "initial = [-0.124354995, 0.392076372, -0.064057066, -0.328019306, 0.0]"))
    with pytest.raises(BindingError) as err:
        run_experiment(a_1, RunOptions("pb_eol_eih", duration_s=0.1, world=load_world(path)))
    text = str(err.value)
    assert "^e_x E_{1,1} is vector[6], but device 'irp6'" in text and "drives 5 joints" in text and str(path) in text


def test_a_calibration_mismatch_between_spec_and_world_file(tmp_path):
    path = world_file(tmp_path, "offset = [1.5, -2.25, 0.75, 3.1, -1.2, 2.4]", "offset = [1.5, -2.25, 0.75, 3.1, -1.2, 2.5]")
    with pytest.raises(BindingError) as err:
        run_experiment(a_1, RunOptions("pb_eol_eih", duration_s=0.1, world=load_world(path)))
    text = str(err.value)
    assert str(path) in text and "[[calibration]] #2" in text and "spec e_1_1.offset" in text
    assert "world devices.irp6.offset" in text and "2.5" in text


def test_a_forward_kinematics_mismatch_names_the_model_and_the_file(tmp_path, monkeypatch):
    """A kinematic model that disagrees with MuJoCo (here: the builder made to lengthen every link
    by 1 cm, as a misread MJCF would) is refused when the world loads, naming the frame."""
    from easpec.runtime.ops import kinematics

    build = kinematics._pinocchio_model

    def misread(*args):
        model = build(*args)
        for i in range(2, model.njoints):
            placement = model.jointPlacements[i].copy()
            placement.translation = placement.translation + np.array([0.0, 0.0, 0.01])
            model.jointPlacements[i] = placement
        return model
    monkeypatch.setattr(kinematics, "_pinocchio_model", misread)
    path = world_file(tmp_path, "[kinematics.irp6]", "[kinematics.irp6_misread]")
    with pytest.raises(WorldError) as err:
        World(SceneOptions(), load_world(path)).close()
    text = str(err.value)
    assert str(path) in text and "[kinematics.irp6_misread]" in text and "frame 'E'" in text
    assert "differs from MuJoCo" in text


def test_spec_run_reports_world_errors_without_a_traceback(tmp_path, capsys):
    path = world_file(tmp_path, 'camera = "R_1_2"', 'camera = "eih"')
    code = main([str(ROOT / "spec"), "-b", "pb_eol_eih", "--duration", "0.1", "--settle", "0", "--world", str(path),
                 "--out", str(tmp_path / "out"), "-q"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err and "no camera 'eih'" in err and str(path) in err


def test_a_spec_folder_carries_its_own_world(tmp_path):
    from easpec.harness.loader import find_world

    (tmp_path / "a.spec").write_text("% nothing\n")
    assert find_world(tmp_path, None) is None
    world_file(tmp_path)
    assert find_world(tmp_path, None) == tmp_path / "world.toml"
    assert find_world(tmp_path / "a.spec", None) == tmp_path / "world.toml"
    assert find_world(tmp_path, "other.toml") == Path("other.toml")


NO_WORLD_FIX = "give one with --world FILE (see docs/worlds.md)"


@pytest.mark.parametrize("given, why", [
    ("folder", "no world.toml in it"),
    ("folder/a.spec", "no world.toml beside it"),
])
def test_a_spec_without_a_world_is_one_line_before_anything_runs(tmp_path, monkeypatch, capsys, given, why):
    """No world is built in: a spec folder (or file) without a world.toml, run without --world,
    stops with one line and the fix, exit status 2 (a usage error), no traceback, nothing written."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "folder").mkdir()
    shutil.copy(ROOT / "spec" / "a1.spec", tmp_path / "folder" / "a.spec")
    code = main([given, "-b", "pb_eol_eih", "--duration", "0.1", "--settle", "0", "--out", "out", "-q"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err == f"spec-run: error: no world for {given}: {why}; {NO_WORLD_FIX}\n"
    assert not (tmp_path / "out").exists()


def test_a_module_given_by_name_needs_a_world(tmp_path, capsys):
    """A generated module imported by name has no folder to look in: --world names its world."""
    code = main(["easpec.generated.a_1", "-b", "pb_eol_eih", "--duration", "0.1", "--settle", "0",
                 "--out", str(tmp_path / "out"), "-q"])
    err = capsys.readouterr().err
    assert code == 2 and err == ("spec-run: error: no world for easpec.generated.a_1: a module given by name has no "
                                 f"folder to look for a world.toml in; {NO_WORLD_FIX}\n")
    assert not (tmp_path / "out").exists()


def test_spec_agent_without_a_world_is_the_same_line(tmp_path, capsys):
    from easpec.harness.agent_process import main as spec_agent

    (tmp_path / "a.spec").write_text("% nothing\n")
    code = spec_agent([str(tmp_path / "a.spec"), "--name", "a_1", "--zenoh-key", "k"])  # (said before it compiles)
    assert code == 2
    assert capsys.readouterr().err == f"spec-agent: error: no world for {tmp_path / 'a.spec'}: no world.toml beside it; {NO_WORLD_FIX}\n"


def test_the_paper_spec_runs_in_the_world_beside_it(tmp_path, in_root):
    """spec-run spec/... without --world: spec/world.toml (and its MJCF spec/irp6.xml), as
    metrics.json records it; and run_experiment of a module loaded from spec/ finds the same."""
    import json

    from easpec.harness.loader import load_agent_module

    for path in ("spec/", "spec/a1.spec"):
        out = tmp_path / path.replace("/", "_")
        assert main([path, "-b", "pb_eol_eih", "--duration", "0.1", "--settle", "0", "--out", str(out), "-q",
                     "--no-plot"]) == 0
        m = json.loads((out / "metrics.json").read_text())
        assert Path(m["world"]).resolve() == ROOT / "spec" / "world.toml"
        assert m["mjcf_sha256"] == __import__("hashlib").sha256((ROOT / "spec" / "irp6.xml").read_bytes()).hexdigest()
    result = run_experiment(load_agent_module("spec/a1.spec"), RunOptions("position", duration_s=0.05, settle_s=0.0))
    assert Path(result.metrics["world"]).resolve() == ROOT / "spec" / "world.toml"
    with pytest.raises(WorldError, match="no world for easpec.generated.a_1: .*RunOptions\\(world=load_world\\(FILE\\)\\)"):
        run_experiment(a_1, RunOptions("position", duration_s=0.05, settle_s=0.0))


def test_no_world_is_built_into_the_packages():
    """The runtime's world package holds code only: no world file, no MJCF, no default."""
    import easpec.runtime.world as world

    folder = Path(world.__file__).parent
    assert not [p.name for p in folder.iterdir() if p.suffix in (".toml", ".xml")]
    assert not hasattr(world, "DEFAULT_WORLD")
    with pytest.raises(TypeError):
        load_world()  # type: ignore[call-arg]


def test_docs_show_the_paper_world_unchanged():
    page = (ROOT / "docs" / "worlds.md").read_text(encoding="utf-8")
    assert "```toml\n" + PAPER_TEXT + "```" in page
