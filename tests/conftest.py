"""Shared test configuration: golden files, paths, the headless renderer."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from easpec.compiler.diagnostics import Diagnostic, render_text
from easpec.compiler.source import SourceFile

os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parent.parent

#: the paper's world, beside its spec (spec/world.toml; no world is built into the packages): its
#: MJCF (spec/irp6.xml) and the arm's ready pose
from easpec.runtime.world.description import load_world  # noqa: E402

PAPER_WORLD_FILE = ROOT / "spec" / "world.toml"
PAPER_WORLD = load_world(PAPER_WORLD_FILE)
SCENE_PATH = PAPER_WORLD.mjcf
READY_JOINTS = PAPER_WORLD.drives["irp6"].initial


def _register_paper_kinematics() -> None:
    """Tests that call the kinematic operations without a World get the paper's arm, as the
    world loader registers it."""
    from easpec.runtime.ops import kinematics

    for name, k in PAPER_WORLD.kinematics.items():
        kinematics.register_kinematic_model(name, PAPER_WORLD.mjcf, k.root, k.joints, k.frame)


_register_paper_kinematics()


def pytest_addoption(parser):
    parser.addoption("--update-golden", action="store_true", default=False,
                     help="rewrite golden files (parse dumps, generated modules, diagnostics) from the current output")


@pytest.fixture
def update_golden(request) -> bool:
    return bool(request.config.getoption("--update-golden"))


@pytest.fixture
def in_root(monkeypatch):
    """Run with the repository root as working directory, so file names print as spec/a1.spec."""
    monkeypatch.chdir(ROOT)
    return ROOT


def check_golden(path: Path, actual: str, update: bool) -> None:
    if update or not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(actual, encoding="utf-8")
        if not update:
            pytest.fail(f"golden file {path} did not exist; written — review and commit it")
        return
    expected = path.read_text(encoding="utf-8")
    assert actual == expected, f"output differs from {path} (run pytest --update-golden to accept)"


def assert_rendered(d: Diagnostic, sources: dict[str, SourceFile]) -> None:
    """Shown as one header line, the source line and a marker under it, then the hint: text taken
    from the mutant (a name with a line break in it, control characters) cannot add or break lines."""
    lines = render_text([d], sources).split("\n")[:-1]  # (raw \r or U+2028 in messages: test_cases.py)
    assert lines[0].startswith(f"{d.span}: {d.severity.value}: ") and lines[0].endswith(f"  [{d.code}]"), lines
    assert len(lines) == (1 if d.span.line == 0 else 3) + bool(d.hint), lines
    if d.span.line:
        assert lines[2].lstrip(" ").startswith("^") and set(lines[2].strip()) <= {"^", "~"}, lines
