"""The C++ host (compiler/cpp_host.py, spec-compile --target cpp's AGENT_agent.hpp): docs/embedding.md's
C++ program, built with the system compiler, runs the paper's position behaviour against an ideal arm
and ends where the Python scheduler ends on the same devices, at every duration tried (the arm still
moving, and at rest); the page shows the program unchanged; the header says what it does not run."""
from __future__ import annotations

import subprocess

import numpy as np
import pytest
from conftest import ROOT

from easpec.compiler.cli import main as spec_compile

native = pytest.importorskip("easpec.native")
if not native.available():
    pytest.skip(f"the native toolchain is missing here: {native.why_unavailable()}", allow_module_level=True)

EXAMPLE = ROOT / "examples" / "embedding" / "step_agent.cpp"
JOINTS = ["j1", "j2", "j3", "j4", "j5", "j6"]
#: the C++ host has no numpy BLAS: its products are plain loops, its solve Eigen's LU (docs/native.md)
TOLERANCE = 1e-9


def _irp6():
    from easpec.runtime.ops import kinematics

    return kinematics.register_kinematic_model("irp6", ROOT / "spec" / "irp6.xml", "pedestal", JOINTS, "E")


@pytest.fixture(scope="module")
def program(tmp_path_factory):
    """The example built on a_1's host (cached by native/build.py), and the arm's model archive."""
    out = tmp_path_factory.mktemp("host")
    assert spec_compile([str(ROOT / "spec" / "a1.spec"), "--target", "cpp", "-o", str(out)]) == 0
    archive = out / "irp6.archive"
    archive.write_text(_irp6().model.saveToString())
    return native.build.build_program(EXAMPLE, (out,)), archive


def _cpp(program, seconds: float) -> tuple[str, np.ndarray, dict[str, int]]:
    exe, archive = program
    proc = subprocess.run([str(exe), str(archive), repr(seconds)], capture_output=True, text=True, timeout=120)
    lines = proc.stdout.splitlines()
    assert lines and lines[1].startswith("final motor positions:"), (proc.stdout, proc.stderr)
    m = np.array([float(v) for v in lines[1].split(":")[1].split()])
    fallbacks = {ln.split(": ")[0][len("fell back at "):]: int(ln.split(": ")[1]) for ln in lines[2:]}
    return lines[0], m, fallbacks


def _python(seconds: float) -> tuple[int, int, np.ndarray, dict[str, int]]:
    """The Python scheduler on the same devices, as examples/embedding/step_agent.py runs it."""
    from easpec.generated import a_1
    from easpec.runtime.scheduler import Scheduler

    _irp6()
    e = a_1.AGENT.initial_memory()["e_1_1"]
    arm = {"m": e["gear"] * e["Theta_p"] + e["offset"], "n": 0}

    class Arm:
        def read(self):
            return np.array(arm["m"])

        def write(self, value):
            arm["m"], arm["n"] = np.array(value, dtype=np.float64), arm["n"] + 1

    class NoCamera:
        def read(self):
            return None

    s = Scheduler(a_1.AGENT, "position", {"irp6": Arm(), "R_1_1": NoCamera(), "R_1_2": NoCamera()})
    while s.time_us < int(seconds * 1e6):
        s.tick()
    return arm["n"], s.element("c_1").memory["k"], arm["m"], dict(s.fallbacks)


@pytest.mark.parametrize("seconds", [0.05, 0.4, 1.5, 6.0])
def test_the_cpp_host_ends_where_the_python_scheduler_ends(program, seconds):
    summary, m_cpp, fallbacks_cpp = _cpp(program, seconds)
    commands, k, m_py, fallbacks_py = _python(seconds)
    assert summary.startswith(f"{commands} motor commands, waypoint {k}, "), summary
    assert fallbacks_cpp == fallbacks_py
    assert np.max(np.abs(m_cpp - m_py)) <= TOLERANCE, (m_cpp - m_py).tolist()


def test_the_example_reaches_the_last_waypoint(program):
    summary, _, _ = _cpp(program, 6.0)
    assert summary == "3000 motor commands, waypoint 2, final distance to the last waypoint 0.000 mm"


def test_the_page_shows_the_cpp_example_unchanged():
    page = (ROOT / "docs" / "embedding.md").read_text(encoding="utf-8")
    assert "```cpp\n" + EXAMPLE.read_text(encoding="utf-8") + "```" in page


def test_the_header_runs_only_what_is_all_cpp_and_says_why_not_the_rest(tmp_path, capsys):
    assert spec_compile([str(ROOT / "spec"), "--target", "cpp", "-o", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "a_1 host (a_1_agent.hpp) runs: position; not pb_eol_sac: r_{1,1}: a virtual receptor" in err
    assert "not track_ball: a task: its guards are evaluated by the Python scheduler" in err
    assert "a_2 host (a_2_agent.hpp) runs: convey\n" in err
    text = (tmp_path / "a_1_agent.hpp").read_text()
    assert 'BEHAVIOURS = {"position"};' in text and "virtual void write_irp6(const ops::VecX& value) = 0;" in text
    assert "#include <nanobind" not in text and "nb::" not in text and "Python.h" not in text
