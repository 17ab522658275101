"""The C++ target (compiler/cpp.py, spec-compile --target cpp): the steps it covers compute what
the Python target's fused steps compute, bit for bit, on the snapshots of a closed loop (every
behaviour of a_1, the task track_ball, a_2's elements) and on drawn variations of them (missing
inputs, non-finite values, other memory, other times), with the same ?? fallbacks counted; what
it does not cover it says; and spec-run --native gives the Python run's trace, bit for bit."""
from __future__ import annotations

import math
import subprocess
from array import array

import a1_doubles
import numpy as np
import pytest
from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

from easpec.compiler.cli import main as spec_compile
from easpec.generated import a_1 as A1
from easpec.generated import a_2 as A2
from easpec.runtime.agent import FallbackCounter, GivenInputTimes, InputTime, StepContext
from easpec.runtime.scheduler import Scheduler
from easpec.runtime.values import Record

native = pytest.importorskip("easpec.native")
if not native.available():
    pytest.skip(f"the native toolchain is missing here: {native.why_unavailable()}", allow_module_level=True)

BEHAVIOURS = ("position", "pb_eol_sac", "pb_eol_sac_predictive", "pb_eol_eih_predictive", "pb_eol_eih",
              "pb_eol_eih_ff")
COVERED = {("e_1_1", "step"), *(("c_1", f"step_{b}") for b in BEHAVIOURS), ("e_2_1", "step"), ("c_2", "step_convey")}
AGENTS = {"e_1_1": A1, "c_1": A1, "e_2_1": A2, "c_2": A2}


@pytest.fixture(scope="module")
def steps(tmp_path_factory):
    out = tmp_path_factory.mktemp("cpp")
    assert spec_compile([str(ROOT / "spec"), "--target", "cpp", "-o", str(out)]) == 0
    found = native.native_steps(native.load_generated(out / "a_1_native.cpp", "a_1_native"))
    found.update(native.native_steps(native.load_generated(out / "a_2_native.cpp", "a_2_native")))
    return found


class Conveyor:
    """a_2's drive as a perfect position servo: it reports the travel it was last commanded."""

    def __init__(self) -> None:
        self.travel = np.zeros(1)

    def read(self):
        return np.array(self.travel)

    def write(self, value) -> None:
        self.travel = np.array(value)


def _capture(scheduler, found, elements):
    """Record (definition, step method, x, m, period, now_us, times) of every step of ``elements``:
    the step's times frozen as a step in another process is given them."""
    def wrap(view, slot, fn):
        if view.slot not in elements:
            return fn

        def step(x, m, ctx):
            times = () if ctx.times is None else ctx.times.times_of(tuple(view.instance.definition.inputs))
            found.append((view.instance.definition.__name__, slot, x, m, ctx.period, ctx.now_us, times))
            return fn(x, m, ctx)
        return step
    scheduler.wrap_steps(wrap)


@pytest.fixture(scope="module")
def snapshots():
    """Every step of e_{1,1} and c_1 in 0.6 s of each behaviour of a_1 and of the task track_ball
    (1.2 s: it reaches the servos), and of e_{2,1} and c_2 in 0.6 s, stepped against the test doubles."""
    found: list = []
    for behaviour, until in (*((b, 600_000) for b in BEHAVIOURS), ("track_ball", 1_200_000)):
        s = Scheduler(A1.AGENT, behaviour, a1_doubles.devices())
        _capture(s, found, ("e_1_1", "c_1"))
        s.run_until(until)
    s = Scheduler(A2.AGENT, "convey", {"conveyor": Conveyor()})
    _capture(s, found, ("e_2_1", "c_2"))
    s.run_until(600_000)
    return found


def _context(period, now_us, times):
    return StepContext(period, FallbackCounter(), None, now_us, GivenInputTimes(times) if times else None)


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True)))
    if isinstance(a, Record) or isinstance(b, Record):
        return (type(a) is type(b) and list(a) == list(b) and all(_same(a[k], b[k]) for k in a))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def _python_step(definition, method):
    return getattr(AGENTS[definition].AGENT.element(definition).definition, method)


def _both(steps, definition, method, x, m, period, now_us, times):
    """The Python fused step's and the C++ step's (outputs, memory, fallbacks counted)."""
    results = []
    for fn in (_python_step(definition, method), steps[(definition, method)]):
        ctx = _context(period, now_us, times)
        out, mem = fn(x, m, ctx)
        results.append((dict(out), dict(mem), dict(ctx.fallbacks)))
    return results


def _assert_same(py, cpp):
    for part, a, b in zip(("outputs", "memory", "fallbacks"), py, cpp):
        assert a.keys() == b.keys(), part
        for k in a:
            assert _same(a[k], b[k]), (part, k, a[k], b[k])


def test_it_covers_every_step_but_the_receptors_and_says_so(tmp_path, capsys):
    assert spec_compile([str(ROOT / "spec"), "--target", "cpp", "-o", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "a_1 e_1_1: step in C++" in err
    assert f"a_1 c_1: {', '.join(f'step_{b}' for b in A1.c_1.fused_steps)} in C++\n" in err
    assert "a_2 e_2_1: step in C++\n" in err and "a_2 c_2: step_convey in C++\n" in err
    assert "a_1 r_1_1: nothing in C++; not f_r_c: a virtual receptor: its work is OpenCV's" in err
    text = (tmp_path / "a_1_native.cpp").read_text()
    theta_c = next(n for n, line in enumerate((ROOT / "spec/a1.spec").read_text().splitlines(), 1)
                   if "\\Theta_c = motors_to_joints(" in line)
    assert f"// spec/a1.spec:{theta_c}  \\Theta_c" in text  # every line traced to the spec
    assert "gen::at(t.e_x_1, " in text  # the step's times from its Times struct
    assert "static Outputs step_pb_eol_eih(const Inputs& x, const Memory& m, Memory& n, const Times& t" in text
    steps = text[text.index("// ---- the steps: plain C++ ----"):text.index("// ---- the nanobind adapter ----")]
    assert "nb::" not in steps and "ctx" not in steps  # the steps are plain C++: no Python in them
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_1_agent.hpp", "a_1_native.cpp", "a_2_agent.hpp",
                                                           "a_2_native.cpp"]  # (the hosts: test_cpp_host.py)


def test_the_coverage_table_names_every_kind_of_element():
    from easpec.compiler.cpp import COVERAGE

    kinds = {k for k, _, _ in COVERAGE}
    assert kinds == {"virtual effectors", "control subsystems", "virtual receptors", "real effectors and receptors"}
    assert dict((k, t) for k, t, _ in COVERAGE)["virtual receptors"] == ("python",)


def test_the_cpp_steps_compute_the_python_steps_bit_for_bit_in_the_closed_loop(steps, snapshots):
    assert {(d, s) for d, s, *_ in snapshots} == COVERED and len(snapshots) > 5000
    for definition, method, x, m, period, now_us, times in snapshots:
        py, cpp = _both(steps, definition, method, x, m, period, now_us, times)
        _assert_same(py, cpp)
    predictive = [m for d, s, x, m, *_ in snapshots if s.endswith("predictive")]
    assert any(m.s_0_O_P_e is not None for m in predictive)  # the estimate tracked: its whole arithmetic ran


def _vary_inputs(data, x):
    inputs = dict(x)
    for slot in inputs:
        choice = data.draw(st.sampled_from(["keep", "keep", "none", "nan", "scale"]))
        value = inputs[slot]
        if choice == "none":
            inputs[slot] = None
        elif isinstance(value, np.ndarray) and choice == "nan":
            v = value.copy()
            v.flat[data.draw(st.integers(0, v.size - 1))] = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]))
            inputs[slot] = v
        elif isinstance(value, np.ndarray) and choice == "scale":
            inputs[slot] = value * data.draw(st.floats(0.5, 1.5))
        elif isinstance(value, float) and choice in ("nan", "scale"):
            inputs[slot] = value * data.draw(st.floats(0.5, 1.5)) if choice == "scale" else math.nan
    if "T_x_2" in inputs and inputs["T_x_2"] is None and data.draw(st.booleans()):  # a_2's carrier, for ..._ff
        inputs["T_x_2"] = Record(position=np.array([0.0, data.draw(st.floats(-0.1, 0.2)), 0.35]),
                                 velocity=np.array([0.0, data.draw(st.floats(-0.1, 0.1)), 0.0]))
    return inputs


def _vary_memory(data, m):
    memory = dict(m)
    slot = data.draw(st.sampled_from(sorted(memory)))
    value = memory[slot]
    if isinstance(value, float) and data.draw(st.booleans()):
        memory[slot] = value * data.draw(st.floats(0.0, 2.0))
    elif isinstance(value, np.ndarray) and value.dtype == np.float64 and value.shape in ((3,), (4, 4)):
        memory[slot] = value + data.draw(st.floats(-0.01, 0.01))
    if "s_0_O_P_e" in memory and data.draw(st.integers(0, 3)) == 0:  # the estimate lost, or just found
        memory["s_0_O_P_e"] = None if memory["s_0_O_P_e"] is not None else np.array([0.8, 0.0, 0.35])
    return memory


def _vary_times(data, now_us, times):
    if not times:
        return now_us, times
    changed = []
    for t in times:
        choice = data.draw(st.sampled_from(["keep", "keep", "new", "origin", "never"]))
        if choice == "new":
            t = t._replace(new=not t.new)
        elif choice == "origin" and t.origin_us >= 0:
            t = t._replace(origin_us=t.origin_us - data.draw(st.integers(0, 80_000)))
        elif choice == "never":
            t = InputTime(t.slot, -1, -1, False, ())
        changed.append(t)
    return now_us + data.draw(st.sampled_from([0, 1000, 50_000])), tuple(changed)


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_on_drawn_variations_of_a_snapshot_they_agree_too(steps, snapshots, data):
    """Inputs missing or non-finite, memory moved, the step's times moved: the same values, the
    same fallbacks (the hold path of e_{1,1}, a lost target of c_1, no estimate, no carrier), or
    the same error raised."""
    definition, method, x, m, period, now_us, times = data.draw(st.sampled_from(snapshots))
    x2, m2 = Record(_vary_inputs(data, x)), Record(_vary_memory(data, m))
    now_us, times = _vary_times(data, now_us, times)
    outcomes = []
    for fn in (_python_step(definition, method), steps[(definition, method)]):
        ctx = _context(period, now_us, times)
        try:
            with np.errstate(all="ignore"):
                out, mem = fn(x2, m2, ctx)
            outcomes.append(("ok", dict(out), dict(mem), dict(ctx.fallbacks)))
        except Exception as exc:  # the twins raise where the Python ops raise
            outcomes.append(("raised", type(exc).__name__))
    if outcomes[0][0] == "raised" or outcomes[1][0] == "raised":
        assert outcomes[0][0] == outcomes[1][0] == "raised", outcomes
        return
    _assert_same(outcomes[0][1:], outcomes[1][1:])


def _python_and_native_runs(tmp_path, path, behaviour, duration="2", native_flag="--native"):
    """spec-run without and with the C++ steps: (trace, metrics) of each."""
    import json

    from easpec.harness.cli import main as spec_run

    runs = []
    for name, extra in (("python", []), ("native", [native_flag])):
        out = tmp_path / name
        assert spec_run([path, "-b", behaviour, "--duration", duration, "--settle", "0.2", "--out", str(out),
                         "--no-plot", "--quiet", *extra]) == 0
        runs.append((np.load(out / "trace.npz"), json.loads((out / "metrics.json").read_text())))
    return runs


def _assert_same_run(runs):
    (py, m_py), (cpp, m_cpp) = runs
    assert sorted(py.files) == sorted(cpp.files)
    for k in py.files:
        assert np.array_equal(py[k], cpp[k], equal_nan=True), k
    assert m_py["native"] is None
    for k in ("fallbacks", "invariants", "stale_inputs", "stale_inputs_by_buffer", "non_finite_inputs", "control_steps",
              "transitions", "frames", "target_lost_frames", "rms_error_m", "final_error_m"):
        assert m_cpp.get(k) == m_py.get(k), k


def test_spec_run_native_gives_the_python_run_s_trace_bit_for_bit(tmp_path, in_root, capsys):
    """--native computes e_{1,1}'s and c_1's steps in C++: the same trace, value for value, and
    metrics.json says which steps ran in C++ and which did not, and why."""
    runs = _python_and_native_runs(tmp_path, "spec/a1.spec", "pb_eol_eih", duration="0.6")
    _assert_same_run(runs)
    m_cpp = runs[1][1]
    assert m_cpp["native"]["steps"] == sorted(["e_1_1.step", *(f"c_1.step_{b}" for b in BEHAVIOURS)])
    assert set(m_cpp["native"]["not_covered"]) == {"a_1.r_1_1.f_r_c", "a_1.r_1_3.f_r_c"}
    assert m_cpp["native"]["invariants_checked"] == ["c_1.pb_eol_eih", "e_1_1"]  # by the C++ steps


@pytest.mark.parametrize("path, behaviour", [
    *(("spec/a1.spec", b) for b in BEHAVIOURS), ("spec/a1.spec", "track_ball"),
    ("spec", "pb_eol_eih_ff"), ("spec", "track_ball")])
def test_spec_run_native_gives_the_python_trace_for_every_behaviour_task_and_both_agents(tmp_path, in_root, path,
                                                                                          behaviour):
    """2 s of every behaviour of a_1, of its task (whose guards the scheduler evaluates in Python
    after the C++ step), and of both agents together (a_2's steps in C++ too): the same trace."""
    runs = _python_and_native_runs(tmp_path, path, behaviour)
    _assert_same_run(runs)
    if path == "spec":
        assert {"e_2_1.step", "c_2.step_convey"} <= set(runs[1][1]["native"]["steps"])


def test_spec_run_native_without_a_compiler_says_what_to_install(tmp_path, in_root):
    import os
    import subprocess
    import sys

    env = dict(os.environ, EASPEC_CXX=str(tmp_path / "no-such-compiler"), EASPEC_NATIVE_CACHE=str(tmp_path / "cache"))
    ran = subprocess.run([sys.executable, "-m", "easpec.harness.cli", "spec/a1.spec", "-b", "pb_eol_eih", "--native",
                          "--duration", "0.3", "--settle", "0.1", "--out", str(tmp_path / "o"), "--no-plot"],
                         capture_output=True, text=True, env=env, cwd=ROOT)
    assert ran.returncode == 1 and "Traceback" not in ran.stderr, ran.stderr[-2000:]
    assert "no-such-compiler" in ran.stderr and "spec-run: error:" in ran.stderr


def test_a_run_recording_named_values_gets_them_from_the_python_steps(tmp_path, in_root):
    """--record of a value a step names: the C++ steps do not name values, so a step whose context
    records them is the Python one; the recorded values and the trace are the Python run's."""
    import json

    from easpec.harness.cli import main as spec_run

    traces = []
    for name, extra in (("python", []), ("native", ["--native"])):
        out = tmp_path / name
        assert spec_run(["spec/a1.spec", "-b", "pb_eol_eih", "--duration", "0.4", "--settle", "0.1", "--out", str(out),
                         "--no-plot", "--quiet", "--record", "c_1.^E T_{d,p}", *extra]) == 0
        traces.append((np.load(out / "trace.npz"), json.loads((out / "metrics.json").read_text())))
    (py, _), (cpp, m_cpp) = traces
    assert "record__c_1.^E T_{d,p}" in py.files and sorted(py.files) == sorted(cpp.files)
    for k in py.files:
        assert np.array_equal(py[k], cpp[k], equal_nan=True), k
    assert "e_1_1.step" in m_cpp["native"]["steps"]


def test_spec_run_target_cpp_is_native(tmp_path, in_root):
    """spec-run --target cpp, spec-compile's spelling; --native is the same."""
    _assert_same_run(_python_and_native_runs(tmp_path, "spec/a1.spec", "pb_eol_sac", "0.6", "--target=cpp"))


# ---- frames as C++ types (native/include/easpec/frames.hpp) ----
def _frames_snippet(tmp_path, body: str) -> subprocess.CompletedProcess:
    """``body`` after frames.hpp and a stand-in of its coordinates (``frames::Ops``: plain doubles,
    so that only the frames are compiled: no Eigen, no Pinocchio), g++ -fsyntax-only."""
    from easpec.native import build

    tc = build.toolchain()
    source = tmp_path / "snippet.cpp"
    source.write_text("\n".join([
        '#include "easpec/frames.hpp"',
        "struct easpec::frames::Ops {",
        "  using Pose = double;", "  using Vec3 = double;",
        "  static double compose(double a, double b) { return a * b; }",
        "  static double inverse(double a) { return 1 / a; }",
        "  static double transform_point(double a, double p) { return a * p; }",
        "  static double rotate(double a, double v) { return a * v; }",
        "};", "namespace frames = easpec::frames;", body, ""]))
    cmd = [tc.cxx, "-std=c++17", "-fsyntax-only", *[f"-D{d}" for d in tc.defines], *tc.includes(), str(source)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


def test_the_steps_compose_typed_values_with_the_spec_s_frames(tmp_path):
    from easpec.compiler.cpp import build_unit, steps_text

    unit = build_unit(*_a1_agent())
    text = "\n".join(steps_text(unit))
    assert "struct F_E_c { using next = F_E_p; };  // E_c" in text
    assert "struct F_E_dprime { using next = F_E_p; };  // E_d'" in text
    assert "const auto x_e_x_1_2 = frames::typed<frames::T<F_0, F_E_p>>(x.e_x_1_2);" in text
    assert "return frames::compose(*l_t_1, l_v_s_0_E_T_d); });  // spec/a1.spec:" in text
    # every composition, inversion, transformation and rotation of the steps is a typed one
    for raw in ("ops::compose(", "ops::inverse(", "ops::transform_point(", "ops::rotate("):
        assert raw not in text, raw
    assert "frames::stored<frames::T<F_E_pp, F_E_p>>(" in text  # a memory write: E_d' at i is E_p at i+1


def _a1_agent():
    from easpec.compiler.driver import compile_paths

    result = compile_paths([ROOT / "spec" / "a1.spec"], generate=False)
    spec = result.checked[0]
    return spec, next(a for a in spec.agents if a.slot == "a_1")


def test_a_composition_with_mismatched_frames_does_not_compile_and_names_them(tmp_path):
    import time

    from easpec.compiler.cpp import build_unit

    tags = "\n".join(build_unit(*_a1_agent()).frames)  # the generated unit's own frame tags
    decls = tags + "\nvoid step(const frames::T<F_0, F_E_p>& x_e_x_1_2, const frames::T<F_0, F_E_d>& d) {\n"
    good = decls + "  frames::T<F_E_p, F_E_d> e = frames::compose(frames::inverse(x_e_x_1_2), d); (void)e;\n" \
        "  frames::T<F_E_pp, F_E_p> s = frames::typed<frames::T<F_E_pp, F_E_p>>(frames::stored<" \
        "frames::T<F_E_pp, F_E_p>>(frames::T<F_E_p, F_E_dprime>{}));  (void)s;\n}"
    started = time.monotonic()
    ok = _frames_snippet(tmp_path, good)
    assert ok.returncode == 0, ok.stderr
    # the step's ^E T_{d,p} = (^0_E T_p)^-1 ^0_E T_d with the two operands exchanged
    bad = _frames_snippet(tmp_path, decls + "  auto e = frames::compose(d, frames::inverse(x_e_x_1_2)); (void)e;\n}")
    assert bad.returncode != 0
    assert "the inner frames B and C differ" in bad.stderr
    assert "B = F_E_d" in bad.stderr and "C = F_E_p" in bad.stderr, bad.stderr
    stored = _frames_snippet(tmp_path, decls + "  (void)frames::stored<frames::T<F_E_pp, F_E_p>>(d);\n}")
    assert stored.returncode != 0 and "the value stored has other frames than its memory field's" in stored.stderr
    assert time.monotonic() - started < 10


# ---- the invariants, checked by the C++ steps as the monitor checks them (harness/monitor.py) ----
def _behaviour_of(method: str) -> str:
    return "" if method == "step" else method[len("step_"):]


def _verdicts(steps, definition, method, x, m, period, now_us, times):
    """The monitor's verdicts of the invariants a step requires (the generated Python checks, on
    the step's outputs and whole memory at i+1: runtime/invariants.py) and the C++ step's (None:
    one raised there, the monitor then evaluates them itself), or None when none are required."""
    from easpec.runtime import invariants as inv

    d = AGENTS[definition].AGENT.element(definition).definition
    infos = inv.applicable(d, _behaviour_of(method))
    if not infos:
        return None
    cpp = steps[(definition, method)]
    mask = cpp.mask_for(tuple(i.name for i in infos))
    assert mask is not None, (definition, method)  # every invariant of spec/ has a C++ twin
    checks = [mask, None, None, None]  # (no tally: the verdicts)
    out, mem = cpp.adapter(x, m, _context(period, now_us, times), checks)
    assert checks[1] is out  # the outputs the commit record will hold: how the monitor knows the step
    after = dict(m)
    after.update(mem)
    python = inv.check_step(d, _behaviour_of(method), infos, x, m, Record(dict(out)), Record(after), period)
    counted = [mask, None, None, array("q", [0, 0, -1] * len(infos))]  # the same step, counted in a tally
    cpp.adapter(x, m, _context(period, now_us, times), counted)
    expected = [(0, 0, -1) if v is None else (1, 0, -1) if v and f is None else (1, 1, now_us) for _, v, f in python]
    assert [tuple(counted[3][3 * k:3 * k + 3]) for k in range(len(infos))] == expected, (python, list(counted[3]))
    return [(v, f is None) for _, v, f in python], checks[2]


def test_the_cpp_steps_check_their_invariants_as_the_monitor_does_in_the_closed_loop(steps, snapshots):
    """On every step of the closed loops, the verdicts a C++ step leaves for the monitor are the
    ones the generated Python checks give, invariant by invariant, and what it counts in a tally
    is what the monitor counts of them."""
    checked = 0
    for definition, method, x, m, period, now_us, times in snapshots:
        found = _verdicts(steps, definition, method, x, m, period, now_us, times)
        if found is None:
            continue
        python, cpp = found
        assert all(ok for _, ok in python) and cpp is not None, (definition, method)
        assert list(cpp) == [v for v, _ in python], (definition, method, python, cpp)
        checked += 1
    assert checked > 5000


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_on_drawn_variations_the_verdicts_agree_too(steps, snapshots, data):
    """Inputs missing or non-finite, memory moved: the C++ verdicts are the Python checks' (an
    assumption that does not hold: None; an invariant broken: False), or, where one raises, none
    (the monitor evaluates them in Python, as it does for the Python steps); a tally counts what
    the monitor counts (one that raised: a violation, as evaluate_all has it)."""
    definition, method, x, m, period, now_us, times = data.draw(st.sampled_from(snapshots))
    x2, m2 = Record(_vary_inputs(data, x)), Record(_vary_memory(data, m))
    now_us, times = _vary_times(data, now_us, times)
    try:
        with np.errstate(all="ignore"):
            found = _verdicts(steps, definition, method, x2, m2, period, now_us, times)
    except Exception:  # the step itself raised (test_on_drawn_variations_of_a_snapshot_they_agree_too)
        return
    if found is None:
        return
    python, cpp = found
    if cpp is not None:
        assert all(ok for _, ok in python), (python, cpp)  # none raised in Python either
        assert list(cpp) == [v for v, _ in python], (python, cpp)


@pytest.fixture(scope="module")
def failing_spec(tmp_path_factory):
    """spec/a1.spec with c_1's increment_within_bounds made to fail (its bound 1 % of the law's)."""
    text = (ROOT / "spec" / "a1.spec").read_text(encoding="utf-8")
    bound = "v_max * period + 1e-9"
    assert text.count(bound) == 1
    folder = tmp_path_factory.mktemp("failing")
    (folder / "a1.spec").write_text(text.replace(bound, "v_max * period * 0.01"), encoding="utf-8")
    for name in ("world.toml", "irp6.xml"):
        if (ROOT / "spec" / name).exists():
            (folder / name).write_text((ROOT / "spec" / name).read_text(encoding="utf-8"), encoding="utf-8")
    return folder / "a1.spec"


@pytest.mark.parametrize("strict", [False, True])
def test_a_broken_invariant_is_counted_and_reported_as_the_python_run_does(tmp_path, in_root, failing_spec, capsys,
                                                                            strict):
    """The verdicts the C++ steps leave are counted as the monitor counts its own: violations, the
    time of the first, and with --strict the run stops at the same step with the same report."""
    import json

    from easpec.harness.cli import main as spec_run

    metrics, stopped = [], []
    for name, extra in (("python", []), ("native", ["--native"])):
        out = tmp_path / name
        spec_run([str(failing_spec), "-b", "position", "--duration", "0.6", "--settle", "0.2", "--out", str(out),
                  "--no-plot", "--quiet", *(["--strict"] if strict else []), *extra])
        metrics.append(json.loads((out / "metrics.json").read_text()))
        stopped.append([ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("spec-run: stopped")])
    m_py, m_cpp = metrics
    broken = m_py["invariants"]["c_1.increment_within_bounds"]
    assert broken["violations"] > 0 and broken["first_time_s"] is not None
    assert m_cpp["invariants"] == m_py["invariants"]
    assert m_cpp["status"] == m_py["status"] == ("invariant violated" if strict else "completed")
    assert m_cpp["control_steps"] == m_py["control_steps"] and "e_1_1.step" in m_cpp["native"]["steps"]
    assert stopped[0] == stopped[1] and bool(stopped[0]) == strict


def test_the_monitor_counts_the_cpp_steps_verdicts_and_evaluates_none_itself(steps):
    """harness/native.py: the C++ steps of e_{1,1} and c_1 check the invariants the monitor requires
    of them and count them (its own checks are not called for them, nor their records built); the
    monitor's summary is the one a run of the Python steps gives."""
    from dataclasses import replace

    from easpec.harness.monitor import InvariantMonitor
    from easpec.harness.native import NativeSteps, attach

    summaries, called = [], {}
    for native in (False, True):
        s = Scheduler(A1.AGENT, "pb_eol_eih", a1_doubles.devices())
        attached = attach(s, NativeSteps(steps, ())) if native else None
        monitor = InvariantMonitor(s)
        s.on_commit = monitor.committed
        if attached is not None:
            assert attached.check_invariants(s, monitor) == ["c_1.pb_eol_eih", "e_1_1"]
            assert monitor.elements == {"r_1_2"}  # the C++ steps count theirs: their records are not needed
        s.record_commits_of(monitor.elements)
        if attached is not None:
            for slot, by_behaviour in monitor._by_element.items():
                for b, required in by_behaviour.items():
                    def counted(*a, _checks=required.checks, _key=(slot, b)):
                        called[_key] = called.get(_key, 0) + 1
                        return _checks(*a)
                    by_behaviour[b] = replace(required, checks=counted)
        s.run_until(400_000)
        summaries.append(monitor.summary())
    assert summaries[0] == summaries[1]
    assert summaries[1]["c_1.lost_time_counts"]["checked"] > 150 and summaries[1]["e_{1,1}.finite_command"]["checked"] > 150
    assert ("c_1", "pb_eol_eih") not in called and ("e_1_1", "") not in called
    assert called.get(("r_1_2", ""), 0) > 0  # (a virtual receptor's step stays Python, and so do its checks)
