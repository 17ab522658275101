"""spec-test --target cpp: every property checked of the C++ steps too, and "targets agree" (the
C++ step gives the Python step's outputs, memory and ?? fallbacks bit for bit on the same drawn
snapshot); a C++ step off by one ulp is caught at the spec line that wrote the value; elements the
C++ target does not cover are said to be tested in Python only; no compiler: one line, exit 1."""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

from easpec import testing as spt
from easpec.harness.loader import load_agent_module
from easpec.runtime.invariants import written_at
from easpec.testing.cli import main as spec_test
from easpec.testing.properties import describe_exactly, first_difference
from easpec.testing.runner import check_run

native = pytest.importorskip("easpec.native")
harness_native = pytest.importorskip("easpec.harness.native")

PAPER = load_agent_module(ROOT / "spec")
POSITION = ("c_1", "step_position")  # c_1's fused step under the behaviour position


@pytest.fixture(scope="module")
def built():
    """The paper's C++ steps, built once (cached across processes: native/build.py)."""
    if not native.available():
        pytest.skip(f"the native toolchain is missing here: {native.why_unavailable()}")
    return harness_native.build_native(ROOT / "spec")


def _with_cpp(run, cpp):
    return dataclasses.replace(run, cpp=cpp)


def _one_ulp_off(cpp, slot, index):
    """The C++ step ``cpp`` with the entry ``index`` of output ``slot`` moved by one ulp (when it is an array)."""
    def step(x, m, ctx):
        outputs, memory = cpp(x, m, ctx)
        outputs = dict(outputs)
        v = outputs.get(slot)
        if isinstance(v, np.ndarray):
            v = v.copy()
            v[index] = np.nextafter(v[index], np.inf)
            outputs[slot] = v
        return outputs, memory
    return step


def test_the_paper_s_spec_passes_with_target_cpp(in_root, capsys, tmp_path, built):
    report = tmp_path / "report.json"
    assert spec_test(["spec/", "--target", "cpp", "--examples", "5", "--report", str(report)]) == 0
    out = capsys.readouterr().out
    assert "target cpp (9 of the runs in C++ as well)" in out
    assert "13 passed, 0 failed" in out and "9 runs in Python and C++, 4 in Python only" in out
    assert "  ok    c_1 (behaviour pb_eol_eih): 5 steps, Python and C++ agree," in out
    assert "  ok    e_{2,1} (all functions): 5 steps, Python and C++ agree," in out
    for r in ("r_{1,1}", "r_{1,2}", "r_{1,3}", "r_{1,4}"):  # one line per element, the build's reason
        assert f"\n  {r}: Python only (a virtual receptor: its work is OpenCV's on images" in out
    data = json.loads(report.read_text())
    assert data["passed"] and data["target"] == "cpp"
    targets = {(r["slot"], r["behaviour"]): r["target"] for r in data["runs"]}
    assert targets[("e_1_1", "")] == targets[("c_1", "pb_eol_eih_ff")] == targets[("c_2", "convey")] == "cpp"
    assert targets[("r_1_1", "")] == "python"
    r11 = next(r for r in data["runs"] if r["slot"] == "r_1_1")
    assert r11["python_only"].startswith("a virtual receptor")


def test_a_cpp_step_one_ulp_off_is_caught_at_the_spec_line_that_wrote_it(in_root, capsys, tmp_path, built,
                                                                         monkeypatch):
    """The C++ step of c_1 under position, its increment ^e_y c_{1,1} moved by one ulp in-process
    (nothing generated is edited): "targets agree" fails there, names the buffer, both values at
    full precision and the spec line of the statement that writes it."""
    build = harness_native.build_native

    def perturbed(path):
        found = build(path)
        steps = dict(found.steps)
        steps[POSITION] = _one_ulp_off(steps[POSITION], "e_y_1", (0, 3))
        return dataclasses.replace(found, steps=steps)

    monkeypatch.setattr(harness_native, "build_native", perturbed)
    report = tmp_path / "report.json"
    assert spec_test(["spec/a1.spec", "--target", "cpp", "--examples", "5", "--element", "c_1",
                      "--report", str(report)]) == 1
    out = capsys.readouterr().out
    where = written_at(PAPER.AGENT.element("c_1"), "position")[0]["e_y_1"]
    file, line = where.rsplit(":", 1)
    assert file == "spec/a1.spec" and "^e_y c_{1,1}^{i+1} =" in (ROOT / file).read_text().splitlines()[int(line) - 1]
    assert "  FAIL  c_1 (behaviour position): targets agree\n" in out
    assert f"{where}: c_1: the Python and the C++ step part at output ^e_y c_{{1,1}}\n" in out
    assert f"  where the targets part:\n    output ^e_y c_{{1,1}}   (written at {where})\n      Python: " in out
    assert "1 ulp apart" in out and "entry [0, 3]: " in out
    assert "5 passed, 1 failed" in out  # the other behaviours' C++ steps are untouched
    v = next(r for r in json.loads(report.read_text())["runs"] if r["behaviour"] == "position")["violation"]
    assert v["property"] == "targets agree" and v["where"] == where and v["field"] == "^e_y c_{1,1}"
    assert v["kind"] == "output" and v["python"] != v["cpp"] and "1 ulp apart" in v["entry"]


def test_without_a_compiler_target_cpp_says_so_in_one_line(tmp_path, in_root):
    env = dict(os.environ, EASPEC_CXX=str(tmp_path / "no-such-compiler"), EASPEC_NATIVE_CACHE=str(tmp_path / "cache"),
               MUJOCO_GL="egl")
    ran = subprocess.run([sys.executable, "-m", "easpec.testing.cli", "spec/a1.spec", "--target", "cpp",
                          "--examples", "1"], capture_output=True, text=True, env=env, cwd=ROOT)
    assert ran.returncode == 1 and "Traceback" not in ran.stderr, ran.stderr[-2000:]
    lines = ran.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("spec-test: error:") and "no-such-compiler" in lines[0], lines
    assert ran.stdout == ""


def _twin(run):
    """A stand-in for a C++ step that agrees: the Python fused step itself (the checks' logic, apart
    from any build)."""
    return getattr(run.definition, run.fused)


def _violation(run, cpp, examples=5):
    outcome = check_run(_with_cpp(run, cpp), examples=examples)
    assert outcome.target == "cpp"
    return outcome.violation


def test_the_properties_are_checked_of_the_cpp_step_too():
    """A C++ step writing the wrong type, or giving another value each time: the property, of the
    C++ step; one that agrees passes."""
    run = spt.run_of(PAPER.AGENT, "e_{1,1}")
    cpp = _twin(run)
    assert check_run(_with_cpp(run, cpp), examples=5).passed

    def three_joints(x, m, ctx):
        outputs, memory = cpp(x, m, ctx)
        return {**outputs, "E_y": outputs["E_y"][:3]}, memory

    v = _violation(run, three_joints)
    assert (v.prop, v.target, v.title) == ("declared type", "cpp", "declared type (the C++ step)")
    assert "output ^E_y e_{1,1}: expected vector[6], got array float64[3] (wrong shape)" in v.message

    calls = iter(range(10**6))

    def drifting(x, m, ctx):
        return _one_ulp_off(cpp, "E_y", (0,))(x, m, ctx) if next(calls) % 2 else cpp(x, m, ctx)

    v = _violation(run, drifting)
    assert (v.prop, v.target) == ("determinism", "cpp") and "^E_y e_{1,1}" in v.message


def test_an_exception_of_one_target_only_and_a_fallback_miscounted_are_disagreements():
    run = spt.run_of(PAPER.AGENT, "e_{1,1}")
    cpp = _twin(run)

    def raising(x, m, ctx):
        raise ValueError("math domain error")

    v = _violation(run, raising)
    assert (v.prop, v.target, v.parting.kind) == ("targets agree", "both", "exception")
    assert "the Python step raised nothing; the C++ step raised ValueError: math domain error" in v.message

    def counting_more(x, m, ctx):
        result = cpp(x, m, ctx)
        ctx.fell_back("spec/a1.spec:145", None)
        return result

    v = _violation(run, counting_more)
    assert v.prop == "targets agree" and v.parting.kind == "fallbacks" and v.where == "spec/a1.spec:145"
    assert "where the targets part:\n    ?? fallbacks at spec/a1.spec:145" in v.counterexample()


def test_both_targets_raising_the_same_type_is_the_python_step_s_exception(in_root):
    """Agreement on an error is agreement; the error is then the Python step's "no exception",
    at its spec line, as with --target python; another type of error is a disagreement."""
    import operations_for_tests

    with operations_for_tests.allowed():
        run = spt.run_of(spt.load_agent("tests/specs/broken.spec").AGENT, "c_1", "servo")
        same = _twin(run)  # raises ValueError (a math domain error) where the Python step does

        def other(x, m, ctx):
            try:
                return same(x, m, ctx)
            except ValueError:
                raise TypeError("incompatible function arguments") from None

        v = _violation(run, same)
        assert (v.prop, v.target) == ("no exception", "python") and v.where == "tests/specs/broken.spec:29"
        v = _violation(run, other)
    assert v.prop == "targets agree" and v.where == "tests/specs/broken.spec:29"
    assert "the Python step raised ValueError: math domain error (at tests/specs/broken.spec:29); " \
           "the C++ step raised TypeError" in v.message


def test_where_values_part_is_said_at_full_precision():
    a = np.array([[1.0, 0.7], [np.nan, 2.0]])
    b = a.copy()
    b[0, 1] = np.nextafter(0.7, 1.0)
    assert first_difference(a, a.copy()) is None  # NaN equal to NaN
    assert first_difference(a, b) == "entry [0, 1]: 0.7 (Python) vs 0.7000000000000001 (C++), 1 ulp apart"
    from easpec.runtime.values import Record

    r1 = Record(position=np.zeros(3), velocity=np.zeros(3))
    r2 = Record(position=np.zeros(3), velocity=np.array([0.0, -0.0, 5e-324]))
    assert first_difference((r1,), (r2,)) == "entry [0].velocity[2]: 0.0 (Python) vs 5e-324 (C++), 1 ulp apart"
    assert first_difference(0.0, 1) == "float 0.0 (Python) vs int 1 (C++)"
    assert "0.7000000000000001" in describe_exactly(b)


# ---- conditional expressions in C++ (compiler/cpp.py: StepWriter._conditional) ----
CONDITIONALS = ROOT / "tests" / "specs" / "conditionals.spec"


def test_conditional_expressions_are_computed_in_cpp_and_agree_with_python(in_root, capsys, tmp_path):
    """``if c then a else b`` in C++: numbers, a none branch, a ``??`` of a computed value and a
    call made none by a computed none argument inside a branch (bound where they are tested),
    poses with their frames, a conditional in a branch, calls of operations written in the spec
    made none by none arguments (one, two, a pose). Both targets give the same memory and the same
    ``??`` fallbacks -- a fallback of the untaken branch is not counted -- on drawn snapshots."""
    from easpec.compiler.cli import main as spec_compile

    if not native.available():
        pytest.skip(f"the native toolchain is missing here: {native.why_unavailable()}")
    assert spec_compile([str(CONDITIONALS), "--target", "cpp", "-o", str(tmp_path)]) == 0
    assert "a_1 c_1: f_c_c_1 in C++\n" in capsys.readouterr().err
    text = (tmp_path / "a_1_native.cpp").read_text()
    assert "[&]() -> std::optional<double> { if ((m_n > 1)) return std::optional<double>(std::nullopt); " in text
    assert "[&] { const auto l_t_2 = when(m_q.has_value(), [&] { return mul(*m_q, 2); }); return when(" in text
    # aim(^0_O P) made none by a none argument: its body reads the point, the frames the call binds kept
    assert "frames::typed<frames::T<F_0, F_O>>(ops::aligned(frames::raw((*m_s_0_O_P))))" in text
    assert spec_test([str(CONDITIONALS), "--target", "cpp", "--examples", "200"]) == 0
    out = capsys.readouterr().out
    assert "  ok    c_1 (behaviour b): 200 steps, Python and C++ agree," in out
    assert "1 runs in Python and C++, 0 in Python only" in out


def test_a_call_made_none_by_a_none_argument_reads_the_argument_s_value_in_its_body(tmp_path):
    """The body of an operation written in the spec reads its parameter as a value; called with
    one that may be none, the call is a conditional that tests it, and the branch taken when it is
    not none reads its value (``*m_q``): C++ narrows the type as the test does."""
    from easpec.compiler.cpp import generate_cpp
    from easpec.compiler.driver import compile_paths

    path = tmp_path / "lifted.spec"
    path.write_text("""\
agent a_1 {
  control subsystem c_1 {
    period 2 ms
    memory ^c c_1 {
      s : real = 1.0
      q : optional[real] = none
    }
    operation twice(x: real) -> real {
      return 2 * x + ^c c_1^i.s
    }
    function ^{c,c}f_{1,1} {
      ^c c_1^{i+1}.s = twice(^c c_1^i.q) ?? 0.5
      ^c c_1^{i+1}.q = ^c c_1^i.q
    }
    behaviour b { ^{c,c}f_{1,1} }
  }
}
""")
    result = compile_paths([path], generate=False)
    assert result.ok
    spec = result.checked[0]
    text, (coverage,) = generate_cpp(spec, spec.agents[0], "test")
    assert coverage.steps == ("f_c_c_1",) and not coverage.missing
    assert "const auto l_t_1 = !m_q.has_value();" in text
    assert ("if (l_t_1) return std::optional<double>(std::nullopt); "
            "return std::optional<double>(add(mul(2, (*m_q)), m_s)); }();") in text


def test_the_times_of_an_input_that_is_not_optional_are_reals_in_cpp(in_root, capsys):
    """``age(x)`` and ``origin(x)`` of an input that is not optional are reals (the checker's type:
    the element runs once x holds a value), so ``now - origin(x)`` and ``at(y, origin(x))`` are C++
    of reals (tests/specs/capture.spec did not compile: ``at`` was given an optional), and the two
    targets agree on them."""
    if not native.available():
        pytest.skip(f"the native toolchain is missing here: {native.why_unavailable()}")
    from easpec.compiler.cpp import generate_cpp
    from easpec.compiler.driver import compile_paths

    path = ROOT / "tests" / "specs" / "capture.spec"
    spec = compile_paths([path], generate=False).checked[0]
    text, _ = generate_cpp(spec, spec.agents[0], "test")
    assert 'gen::known(gen::origin(t.r_x_1), "origin(r_x_1)")' in text
    assert spec_test([str(path), "--target", "cpp", "--examples", "50", "--allow-library", "operations_for_tests"]) == 0
    assert "  ok    c_1 (behaviour capture): 50 steps, Python and C++ agree," in capsys.readouterr().out
