"""The C++ host (compiler/cpp_host.py, spec-compile --target cpp's AGENT_agent.hpp): docs/embedding.md's
C++ program, built with the system compiler, runs the paper's position behaviour against an ideal arm
and ends where the Python scheduler ends on the same devices, at every duration tried (the arm still
moving, and at rest), its invariants counted as the Python monitor counts them (and a variant of the
spec whose invariant fails, violated alike); the page shows the program unchanged; the header says what
it does not run, and which invariants it does not check."""
from __future__ import annotations

import re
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


#: a_1 with an invariant that the position behaviour breaks: c_1's increments bounded by 1 % of the law's
FAILING = ("v_max * period + 1e-9", "v_max * period * 0.01")
_INVARIANT = re.compile(r"invariant (\S+) \((.+)\): (\d+) checks, (\d+) violations(?:, the first at ([\d.]+) s)?")


def _build(out, spec) -> tuple:
    assert spec_compile([str(spec), "--target", "cpp", "-o", str(out)]) == 0
    archive = out / "irp6.archive"
    archive.write_text(_irp6().model.saveToString())
    return native.build.build_program(EXAMPLE, (out,)), archive


@pytest.fixture(scope="module")
def program(tmp_path_factory):
    """The example built on a_1's host (cached by native/build.py), and the arm's model archive."""
    return _build(tmp_path_factory.mktemp("host"), ROOT / "spec" / "a1.spec")


@pytest.fixture(scope="module")
def failing(tmp_path_factory):
    """The variant of spec/a1.spec whose increment_within_bounds fails: its file, and the example on it."""
    text = (ROOT / "spec" / "a1.spec").read_text(encoding="utf-8")
    assert text.count(FAILING[0]) == 1
    spec = tmp_path_factory.mktemp("variant") / "a1.spec"
    spec.write_text(text.replace(*FAILING), encoding="utf-8")
    return spec, _build(tmp_path_factory.mktemp("host"), spec)


def _cpp(program, seconds: float) -> tuple[str, np.ndarray, dict[str, int], dict[str, tuple]]:
    exe, archive = program
    proc = subprocess.run([str(exe), str(archive), repr(seconds)], capture_output=True, text=True, timeout=120)
    lines = proc.stdout.splitlines()
    assert lines and lines[1].startswith("final motor positions:"), (proc.stdout, proc.stderr)
    m = np.array([float(v) for v in lines[1].split(":")[1].split()])
    fallbacks = {ln.split(": ")[0][len("fell back at "):]: int(ln.split(": ")[1]) for ln in lines[2:]
                 if ln.startswith("fell back at ")}
    invariants = {}
    for ln in lines[2:]:
        if ln.startswith("invariant "):
            found = _INVARIANT.fullmatch(ln)
            assert found, ln
            name, where, checks, violations, first = found.groups()
            invariants[name] = (where, int(checks), int(violations), None if first is None else float(first))
    return lines[0], m, fallbacks, invariants


def _python(seconds: float, agent=None) -> tuple[int, int, np.ndarray, dict[str, int], dict[str, tuple]]:
    """The Python scheduler on the same devices, as examples/embedding/step_agent.py runs it, with the
    monitor spec-run checks the invariants with (harness/monitor.py) on its commits."""
    from easpec.generated import a_1
    from easpec.harness.monitor import InvariantMonitor
    from easpec.runtime.scheduler import Scheduler

    a_1 = agent or a_1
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
    monitor = InvariantMonitor(s)
    s.on_commit = monitor.committed
    while s.time_us < int(seconds * 1e6):
        s.tick()
    invariants = {k: (v["where"], v["checked"], v["violations"], v["first_time_s"])
                  for k, v in monitor.summary().items()}
    return arm["n"], s.element("c_1").memory["k"], arm["m"], dict(s.fallbacks), invariants


@pytest.mark.parametrize("seconds", [0.05, 0.4, 1.5, 6.0])
def test_the_cpp_host_ends_where_the_python_scheduler_ends(program, seconds):
    summary, m_cpp, fallbacks_cpp, invariants_cpp = _cpp(program, seconds)
    commands, k, m_py, fallbacks_py, invariants_py = _python(seconds)
    assert summary.startswith(f"{commands} motor commands, waypoint {k}, "), summary
    assert fallbacks_cpp == fallbacks_py
    assert np.max(np.abs(m_cpp - m_py)) <= TOLERANCE, (m_cpp - m_py).tolist()
    assert invariants_cpp == invariants_py  # (where, checks, violations, first violation), per invariant
    assert len(invariants_cpp) == 5 and all(c > 0 and v == 0 for _, c, v, _ in invariants_cpp.values())


@pytest.mark.parametrize("seconds", [0.05, 1.5])
def test_a_failing_invariant_is_violated_in_cpp_as_in_python(failing, seconds):
    from easpec.harness.loader import load_agent_module

    spec, program = failing
    *_, invariants_cpp = _cpp(program, seconds)
    *_, invariants_py = _python(seconds, load_agent_module(spec, "a_1"))
    assert invariants_cpp == invariants_py
    where, checks, violations, first = invariants_cpp["c_1.increment_within_bounds"]
    assert 0 < violations <= checks and first is not None, invariants_cpp


def test_the_example_reaches_the_last_waypoint(program):
    summary, _, _, _ = _cpp(program, 6.0)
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
    assert "a_1 host checks invariants: e_{1,1}.finite_command, e_{1,1}.joints_within_limits, " \
        "c_1.increment_within_bounds, c_1.waypoint_in_range, c_1.workspace_points_down\n" in err
    assert "a_2 host checks invariants: e_{2,1}.holds_without_a_command, c_2.travel_within_the_law, " \
        "c_2.own_time_advances\n" in err
    text = (tmp_path / "a_1_agent.hpp").read_text()
    assert 'BEHAVIOURS = {"position"};' in text and "virtual void write_irp6(const ops::VecX& value) = 0;" in text
    assert "#include <nanobind" not in text and "nb::" not in text and "Python.h" not in text
    assert "// It checks invariants: e_{1,1}.finite_command, " in text and "INVARIANTS_NOT_CHECKED = {\n};" in text


def test_the_header_says_which_invariants_it_does_not_check(tmp_path, capsys):
    """An invariant calling an operation with no C++ twin: the header and spec-compile say so."""
    text = (ROOT / "spec" / "a1.spec").read_text(encoding="utf-8")
    old = "holds: finite(^E_y e_{1,1}^{i+1})"
    assert text.count(old) == 1
    spec = tmp_path / "a1.spec"
    spec.write_text(text.replace(old, "holds: translation_norm(pose(0, 0, 0, 0, 0, 0)) == 0"), encoding="utf-8")
    assert spec_compile([str(spec), "--target", "cpp", "-o", str(tmp_path / "out")]) == 0
    said = "not e_{1,1}.finite_command: operation pose (easpec.runtime.ops.geometry.pose) has no C++ twin"
    assert said in capsys.readouterr().err
    header = (tmp_path / "out" / "a_1_agent.hpp").read_text()
    assert "//   " + said in header
    assert '{"e_{1,1}.finite_command", "operation pose' in header


CONVEY = """#include <cstdio>
#include "a_2_agent.hpp"
struct Drive : easpec::a_2::Devices {  // an ideal drive: it is where it was commanded
  easpec::ops::VecX s = easpec::ops::VecX::Zero(1);
  void write_conveyor(const easpec::ops::VecX& v) override { s = v; }
  easpec::ops::VecX read_conveyor() override { return s; }
};
int main() {
  Drive d;
  easpec::a_2::Agent agent(d, "convey");
  agent.run_until(1000000);
  for (const auto& v : agent.invariants)
    std::printf("%s %s %lld %lld\\n", v.name.c_str(), v.where.c_str(), static_cast<long long>(v.checks),
                static_cast<long long>(v.violations));
}
"""


def test_a_2_convey_counts_its_invariants_as_python_does(tmp_path):
    """a_2's host under convey, 1 s on an ideal drive: its three invariants counted as the monitor does."""
    from easpec.generated import a_2
    from easpec.harness.monitor import InvariantMonitor
    from easpec.runtime.scheduler import Scheduler

    assert spec_compile([str(ROOT / "spec" / "a2.spec"), "--target", "cpp", "-o", str(tmp_path)]) == 0
    source = tmp_path / "convey_invariants.cpp"
    source.write_text(CONVEY)
    out = subprocess.run([str(native.build.build_program(source, (tmp_path,)))], capture_output=True, text=True,
                         timeout=120).stdout
    drive = {"s": np.zeros(1)}

    class Drive:
        def read(self):
            return np.array(drive["s"])

        def write(self, value):
            drive["s"] = np.array(value, dtype=np.float64)

    s = Scheduler(a_2.AGENT, "convey", {"conveyor": Drive()})
    monitor = InvariantMonitor(s)
    s.on_commit = monitor.committed
    s.run_until(1_000_000)
    expected = "".join(f"{k} {v['where']} {v['checked']} {v['violations']}\n" for k, v in monitor.summary().items())
    assert out == expected and len(monitor.summary()) == 3


def test_building_a_program_that_is_not_there_is_one_line_not_a_traceback(tmp_path, capsys):
    from easpec.native.__main__ import main

    assert main(["--program", str(tmp_path / "none.cpp"), "-I", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert "--program" in err and "no such file" in err and "-I" in err and "no such folder" in err
    assert "Traceback" not in err
