"""Bad values cannot crash or hang a run: every number from the command line, a world file and
its MJCF, and every output path, is checked before the first step, and the error is a message
naming the option, file or key — never a traceback, never a silent or endless run."""
from __future__ import annotations

import pytest
from conftest import PAPER_WORLD, ROOT

from easpec.compiler.cli import main as spec_compile
from easpec.harness.cli import main as spec_run
from easpec.runtime.world.description import WorldError, load_world
from easpec.runtime.world.scene import SceneOptions, World

SPEC = str(ROOT / "spec" / "a1.spec")


def _usage_error(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exited:
        spec_run(argv)
    assert exited.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize("option", ["--duration", "--settle", "--amplitude", "--frequency", "--offset",
                                    "--process-timeout"])
@pytest.mark.parametrize("value", ["inf", "nan", "-inf"])
def test_numbers_of_the_command_line_must_be_finite(option, value, capsys):
    err = _usage_error([SPEC, "-b", "pb_eol_eih", f"{option}={value}"], capsys)
    assert f"{option} must be a finite number" in err


def test_an_output_folder_below_a_file_is_refused_before_the_run(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    err = _usage_error([SPEC, "-b", "pb_eol_eih", "--out", str(tmp_path / "file" / "run")], capsys)
    assert f"--out {tmp_path / 'file' / 'run'}: {tmp_path / 'file'} is not a folder" in err


def test_spec_compile_onto_a_file_says_so_and_leaves_nothing(tmp_path, capsys, in_root):
    target = tmp_path / "out"
    target.write_text("mine")
    assert spec_compile(["spec", "-o", str(target)]) == 1
    assert "cannot write the generated modules: not a folder" in capsys.readouterr().err
    assert target.read_text() == "mine" and list(tmp_path.iterdir()) == [target]


@pytest.mark.parametrize("setting, says", [
    ("c_1.^E_O T_d=pose(0, 0, 0.3)", "pose takes 6 arguments (x, y, z, roll, pitch, yaw), got 3"),
    ("c_1.v_max=1e999", "1e999 is not a finite number"),
])
def test_a_bad_set_value_is_a_message(setting, says, tmp_path, capsys):
    assert spec_run([SPEC, "-b", "pb_eol_eih", "--duration", "0.1", "--settle", "0", "--out", str(tmp_path),
                     "--set", setting]) == 1
    assert f"spec-run: error: --set {setting!r}: {says}" in capsys.readouterr().err


def _world(tmp_path, mjcf_old: str = "", mjcf_new: str = "", toml_old: str = "", toml_new: str = ""):
    mjcf = PAPER_WORLD.mjcf.read_text()
    assert mjcf_old in mjcf and toml_old in PAPER_WORLD.path.read_text()
    (tmp_path / PAPER_WORLD.mjcf.name).write_text(mjcf.replace(mjcf_old, mjcf_new, 1))
    path = tmp_path / "world.toml"
    path.write_text(PAPER_WORLD.path.read_text().replace(toml_old, toml_new, 1))
    return path


def test_a_world_file_that_is_not_utf8_is_a_message(tmp_path):
    path = tmp_path / "world.toml"
    path.write_bytes(b"\xff\xfe name = 1")
    with pytest.raises(WorldError, match="not a UTF-8 text file"):
        load_world(path)


@pytest.mark.parametrize("tolerance", ["nan", "inf", "-1e-6"])
def test_a_calibration_tolerance_must_be_a_finite_number_not_below_0(tolerance, tmp_path):
    text = PAPER_WORLD.path.read_text()
    [line] = [ln for ln in text.splitlines() if ln.strip().startswith("tolerance")][:1]
    path = _world(tmp_path, toml_old=line, toml_new=f"tolerance = {tolerance}")
    with pytest.raises(WorldError, match="tolerance must be a finite number >= 0"):
        load_world(path)


@pytest.mark.parametrize("old, new, says", [
    ('timestep="0.001"', 'timestep="0"', "<option timestep> must be a positive number"),
    ('range="-2.8 2.8"', 'range="-2.8 nan"', "the range of joint 'j1', .* is not finite"),
])
def test_an_mjcf_a_run_cannot_use_is_refused_at_load(old, new, says, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # (MuJoCo writes its warning of a NaN to MUJOCO_LOG.TXT here)
    world = load_world(_world(tmp_path, old, new))
    with pytest.raises(WorldError, match=says):
        World(SceneOptions(render_process=False), world)
