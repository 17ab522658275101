"""The C++ target (compiler/cpp.py, spec-compile --target cpp): the steps it covers compute what
the Python target's fused steps compute, bit for bit, on the snapshots of a closed loop and on
drawn variations of them (missing inputs, non-finite values, other memory), with the same ??
fallbacks counted; what it does not cover it says."""
from __future__ import annotations

import math

import a1_doubles
import numpy as np
import pytest
from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

from easpec.compiler.cli import main as spec_compile
from easpec.generated import a_1 as A1
from easpec.runtime.agent import FallbackCounter, StepContext
from easpec.runtime.scheduler import Scheduler
from easpec.runtime.values import Record

native = pytest.importorskip("easpec.native")
if not native.available():
    pytest.skip(f"the native toolchain is missing here: {native.why_unavailable()}", allow_module_level=True)

COVERED = {("e_1_1", "step"), ("c_1", "step_pb_eol_sac"), ("c_1", "step_pb_eol_eih")}


@pytest.fixture(scope="module")
def steps(tmp_path_factory):
    out = tmp_path_factory.mktemp("cpp")
    assert spec_compile([str(ROOT / "spec" / "a1.spec"), "--target", "cpp", "-o", str(out)]) == 0
    return native.native_steps(native.load_generated(out / "a_1_native.cpp", "a_1_native"))


@pytest.fixture(scope="module")
def snapshots():
    """(definition, step method, x, m, period) of every step of e_{1,1} and c_1 in 0.6 s of each
    servo, stepped against the test doubles."""
    found = []
    for behaviour in ("pb_eol_eih", "pb_eol_sac"):
        records: list = []
        s = Scheduler(A1.AGENT, behaviour, a1_doubles.devices(), on_commit=records.append)
        s.run_until(600_000)
        for rec in records:
            if rec.element in ("e_1_1", "c_1") and rec.inputs is not None:
                method = "step" if rec.element == "e_1_1" else f"step_{behaviour}"
                found.append((rec.element, method, rec.inputs, rec.memory_before,
                              A1.AGENT.element(rec.element).period_us * 1e-6))
    return found


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True)))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def _both(steps, definition, method, x, m, period):
    """The Python fused step's and the C++ step's (outputs, memory, fallbacks counted)."""
    python = getattr(A1.AGENT.element(definition).definition, method)
    results = []
    for fn in (python, steps[(definition, method)]):
        ctx = StepContext(period, FallbackCounter())
        out, mem = fn(x, m, ctx)
        results.append((dict(out), dict(mem), dict(ctx.fallbacks)))
    return results


def _assert_same(py, cpp):
    for part, a, b in zip(("outputs", "memory", "fallbacks"), py, cpp):
        assert a.keys() == b.keys(), part
        for k in a:
            assert _same(a[k], b[k]), (part, k, a[k], b[k])


def test_it_covers_the_servos_and_says_what_it_does_not(tmp_path, capsys):
    assert spec_compile([str(ROOT / "spec"), "--target", "cpp", "-o", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "a_1 e_1_1: step in C++" in err and "a_1 c_1: step_pb_eol_sac, step_pb_eol_eih in C++" in err
    assert "not step_pb_eol_eih_predictive: the primitive now" in err
    text = (tmp_path / "a_1_native.cpp").read_text()
    assert "// spec/a1.spec:145  \\Theta_{d'}" in text  # every line traced to the spec
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_1_native.cpp", "a_2_native.cpp"]


def test_the_cpp_steps_compute_the_python_steps_bit_for_bit_in_the_closed_loop(steps, snapshots):
    assert {(d, s) for d, s, *_ in snapshots} == COVERED and len(snapshots) > 900
    for definition, method, x, m, period in snapshots:
        py, cpp = _both(steps, definition, method, x, m, period)
        _assert_same(py, cpp)


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_on_drawn_variations_of_a_snapshot_they_agree_too(steps, snapshots, data):
    """Inputs missing or non-finite, memory moved: the same values, the same fallbacks (the hold
    path of e_{1,1}, a lost target of c_1), or the same error raised."""
    definition, method, x, m, period = data.draw(st.sampled_from(snapshots))
    inputs = dict(x)
    for slot in inputs:
        choice = data.draw(st.sampled_from(["keep", "none", "nan", "scale"]))
        value = inputs[slot]
        if choice == "none":
            inputs[slot] = None
        elif isinstance(value, np.ndarray) and choice == "nan":
            v = value.copy()
            v.flat[data.draw(st.integers(0, v.size - 1))] = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]))
            inputs[slot] = v
        elif isinstance(value, np.ndarray) and choice == "scale":
            inputs[slot] = value * data.draw(st.floats(0.5, 1.5))
    x2, m2 = Record(inputs), Record(dict(m))
    outcomes = []
    for fn in (getattr(A1.AGENT.element(definition).definition, method), steps[(definition, method)]):
        ctx = StepContext(period, FallbackCounter())
        try:
            out, mem = fn(x2, m2, ctx)
            outcomes.append(("ok", dict(out), dict(mem), dict(ctx.fallbacks)))
        except Exception as exc:  # the twins raise where the Python ops raise
            outcomes.append(("raised", type(exc).__name__))
    if outcomes[0][0] == "raised" or outcomes[1][0] == "raised":
        assert outcomes[0][0] == outcomes[1][0] == "raised", outcomes
        return
    _assert_same(outcomes[0][1:], outcomes[1][1:])


def test_spec_run_native_gives_the_python_run_s_trace_bit_for_bit(tmp_path, in_root, capsys):
    """--native computes e_{1,1}'s and c_1's steps in C++: the same trace, value for value, and
    metrics.json says which steps ran in C++ and which did not, and why."""
    from easpec.harness.cli import main as spec_run

    runs = {}
    for name, extra in (("python", []), ("native", ["--native"])):
        out = tmp_path / name
        assert spec_run(["spec/a1.spec", "-b", "pb_eol_eih", "--duration", "0.6", "--settle", "0.2", "--out", str(out),
                         "--no-plot", *extra]) == 0
        runs[name] = (np.load(out / "trace.npz"), __import__("json").loads((out / "metrics.json").read_text()))
    (py, m_py), (cpp, m_cpp) = runs["python"], runs["native"]
    assert sorted(py.files) == sorted(cpp.files)
    for k in py.files:
        assert np.array_equal(py[k], cpp[k], equal_nan=True), k
    assert m_py["native"] is None
    assert m_cpp["native"]["steps"] == ["c_1.step_pb_eol_eih", "c_1.step_pb_eol_sac", "e_1_1.step"]
    assert "a_1.c_1.step_pb_eol_eih_predictive" in m_cpp["native"]["not_covered"]
    assert m_cpp["fallbacks"] == m_py["fallbacks"] and m_cpp["invariants"] == m_py["invariants"]
    assert "--native: in C++ c_1.step_pb_eol_eih" in capsys.readouterr().err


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
