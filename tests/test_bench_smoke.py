"""The benchmark runs: bench/run.py's smallest configuration ("smoke"), in-process, every section.
No timing assertions: the numbers of a loaded CI machine mean nothing; the checks are that every
section produces its figures and that the hand-written step computes what the generated one does."""
from __future__ import annotations

import importlib.util
import json
import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

BENCH = Path(__file__).resolve().parents[1] / "bench"


def _load_run():
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location("easpec_bench_run", BENCH / "run.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses look their module up
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(BENCH))


def test_smallest_benchmark_runs_in_process(tmp_path):
    run = _load_run()
    out = tmp_path / "results.json"
    results = run.run(run.CONFIGS["smoke"], out, echo=False)
    saved = json.loads(out.read_text())
    assert set(saved) >= {"compiler", "step", "vision", "closed_loop", "scaling", "processes", "cpp", "table",
                          "targets"}
    comp = results["compiler"]
    assert comp["agents_1"]["diagnostics"] == 0 and comp["agents_2"]["diagnostics"] == 0
    assert comp["a1.spec"]["parse"]["n"] == run.CONFIGS["smoke"].compile_reps
    assert comp["cli"]["a1.spec"]["n"] == 1 and comp["cli"]["grammar_build_s"]["n"] == 1
    assert len(comp["bad_input"]["seconds"]) > 1 and comp["bad_input"]["worst"] in comp["bad_input"]["seconds"]
    step = results["step"]
    assert all(c["outputs_match"] for c in step["checks"].values()), step["checks"]
    # the control step derived from the agent's structure: c_1 and the virtual effector it feeds;
    # with vision, the receptor of the eye-in-hand camera that pb_eol_eih reads (not r_{1,1})
    assert step["checks"]["control_step"]["elements"] == ["e_1_1", "c_1"]
    assert step["checks"]["control_step"]["ran"] == ["e_1_1", "c_1"]
    assert step["checks"]["control_step+vision"]["elements"] == ["e_1_1", "r_1_2", "c_1"]
    assert step["checks"]["control_step"]["compared"] == ["command", "commanded", "increment", "joints", "pose",
                                                           "previous_increment"]
    assert "target" in step["checks"]["control_step+vision"]["compared"]
    assert step["ratio"]["median"] > 0
    vis = results["vision"]["320x240"]
    assert vis["ball_found"] and vis["outputs_match"] and vis["element"] == "r_{1,2}"
    loop = results["closed_loop"]["behaviours"]["pb_eol_eih"]
    assert loop["realtime_factor"]["median"] > 0
    assert set(loop["time_split_s"]) >= {"physics", "rendering", "vision", "controller", "runtime_overhead"}
    assert loop["time_split_s"]["vision"]["median"] > 0  # timed apart through the on_scheduler hook
    assert loop["trace_npz_bytes"]["0.2"]["median"] > loop["trace_npz_bytes"]["0.1"]["median"] > 0
    for variant in ("separate", "merged"):
        assert set(results["scaling"]["variants"][variant]["per_window_s"]) == {"1", "2"}
    hand = results["realtime"]["by_hand"]
    (one,) = hand["runs"]
    assert hand["behaviour"] == "pb_eol_eih" and one["control_steps"] == 100 and one["frames"] == 4
    assert hand["realtime_factor"]["median"] > 0 and one["rms_error_m"] is not None
    assert hand["generated_alone"]["realtime_factor"]["median"] > 0 and hand["ratio"] > 0
    procs = results["processes"]
    if "skipped" not in procs:  # eclipse-zenoh installed (the processes extra)
        assert procs["identical_traces"] == [True]
        assert procs["processes_realtime_factor"]["median"] > 0
        assert procs["processes_latency_ms"]["median"]["median"] > 0
    cpp = results["cpp"]
    if "skipped" not in cpp:  # a C++ toolchain here (the native extra)
        (b,) = cpp["behaviours"]
        one = cpp["behaviours"][b]
        assert b == "pb_eol_eih" and one["ratio"]["n"] == 1 and one["ratio"]["median"] > 0
        assert one["trace_difference_m"] == 0.0 and one["rms_apart_m"] == 0.0  # the targets agree bit for bit
    assert "section" in results["table"].splitlines()[0]


def test_the_hand_written_loop_tracks_the_ball_from_ground_truth():
    """bench/handwritten_loop.py is the floor the generated loop's real-time factor is read
    against: it must do the real work (a loop that does not track would be fast for nothing)."""
    sys.path.insert(0, str(BENCH))
    try:
        import handwritten_loop
    finally:
        sys.path.remove(str(BENCH))
    r = handwritten_loop.run(3.0)
    assert r["control_steps"] == 1500 and r["frames"] == 74 and r["target_lost_frames"] == 0
    # PB-EOL-EIH lags the sinusoid by ~4-6 mm (the generated loop: 4.3 mm RMS over 20 s); a loop
    # whose step or vision were wrong would be centimetres off or lose the ball
    assert r["rms_error_m"] < 0.008 and r["max_error_m"] < 0.01, r


def test_synthetic_specs_reindex_every_agent_symbol():
    sys.path.insert(0, str(BENCH))
    try:
        import make_specs
    finally:
        sys.path.remove(str(BENCH))
    text = make_specs.make_spec(3)
    a3 = text[text.index("agent a_3"):]
    assert "_{1," not in a3 and "c_1" not in a3 and "E_1 " not in a3
    for symbol in ("E_3 {", "R_{3,2}", "e_{3,1}", "^e_x E_{3,1}", "^r_y R_{3,2,2}", "^c c_3^i", "^{c,e}f_{3,3}",
                   'device "irp6_3"', 'device "R_3_1"', "r_{3,2} like r_{3,1} (R_{3,1} -> R_{3,2}, C -> C_H)"):
        assert symbol in a3, symbol
    a1 = text[text.index("agent a_1"):text.index("agent a_2")]
    assert 'device "irp6"' in a1 and 'device "R_1_2"' in a1
    files = make_specs.agent_files(3)
    assert len(files) == 3 and "agent a_2" in files[1] and "agent a_1" not in files[1]
    assert files[2][files[2].index("agent a_3"):] == a3.rstrip("\n") + "\n"


def test_hand_written_step_fields_resolve_against_the_agent():
    """Every name bench/handwritten.py uses is a field of the paper's agent (paper.toml is data:
    a renamed memory field must fail here, not silently compare nothing)."""
    sys.path.insert(0, str(BENCH))
    try:
        import paper
    finally:
        sys.path.remove(str(BENCH))
    from easpec.generated.a_1 import AGENT

    p = paper.load()
    assert p.behaviour in AGENT.behaviours and set(p.closed_loop_behaviours) <= set(AGENT.behaviours)
    fields = {g: p.handwritten_fields(AGENT, g) for g in ("params", "inputs", "outputs")}
    assert fields["inputs"]["previous_increment"] == paper.FieldRef("c_1", "memory", "E_T_dprime_p")
    assert fields["inputs"]["commanded"] == paper.FieldRef("c_1", "inputs", "e_x_1_2")
    assert fields["outputs"]["command"] == paper.FieldRef("e_1_1", "outputs", "E_y")
    assert fields["params"]["max_angular_acceleration"].key == "epsilon_max"
    with pytest.raises(KeyError, match="no_such_field"):
        paper.resolve(AGENT, "c_1", "no_such_field")


def test_bench_code_names_no_field_of_the_paper_agent():
    """Beyond test_no_spec_knowledge's list: no element, device, behaviour, buffer or memory-field
    slot of the paper's agent in bench/ code (memory fields that are plain words such as model,
    gear or k excepted): bench/paper.toml is where they are."""
    import re

    from test_no_spec_knowledge import names_in_code, python_files

    from easpec.generated.a_1 import AGENT

    names = set(AGENT.behaviours)
    for e in AGENT.elements:
        names |= {e.slot} | ({e.device} if e.device else set()) | set(e.definition.inputs) \
            | set(e.definition.outputs) | {m for m in e.definition.memory if not re.fullmatch(r"[a-z]+", m)}
    assert {"E_x", "c_y", "hsv_low", "v_max", "E_T_dprime_p", "position"} <= names
    hits = [h for p in python_files("bench") for h in names_in_code(p, names)]
    assert not hits, "names of the paper's agent in bench/ code (put them in bench/paper.toml):\n" + "\n".join(hits)
