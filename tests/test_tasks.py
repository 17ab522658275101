"""Tasks on the real Scheduler: which step belongs to which behaviour (the i -> i+1 rule), memory
across switches, idleness over a task's behaviours, and the optional ?? chain."""
from __future__ import annotations

import a1_doubles
import numpy as np
import operations_for_tests
import pytest
from conftest import PAPER_WORLD, ROOT
from test_scheduler import Clock

from easpec.generated import a_1 as A1
from easpec.harness.loader import load_agent_module
from easpec.runtime.scheduler import Scheduler

with operations_for_tests.allowed():
    SWITCH = load_agent_module(ROOT / "tests" / "specs" / "switch.spec")


def make(name: str = "ab", debug: bool = True, memory=None):
    ref: list = []
    s = Scheduler(SWITCH.AGENT, name, {"clock": Clock(ref)}, debug=debug, memory=memory)
    ref.append(s)
    return s


def control_steps(s: Scheduler, n: int) -> list[tuple[str, dict, dict, str | None]]:
    """Run until c_1 has stepped n times: (behaviour current before the step, memory before,
    memory after, behaviour after) for each of its steps."""
    out = []
    c = s.element("c_1")
    while c.step < n:
        before, state, step = dict(c.memory), c.behaviour, c.step
        s.tick()
        if c.step != step:
            out.append((state, before, dict(c.memory), c.behaviour))
    return out


@pytest.mark.parametrize("debug", [True, False])
def test_each_step_runs_one_behaviour_and_a_guard_at_i_switches_the_step_at_i_plus_1(debug):
    s = make(debug=debug)
    steps = control_steps(s, 12)
    ran = []
    for state, before, after, _ in steps:
        da, db = after["a"] - before["a"], after["b"] - before["b"]
        assert after["n"] == before["n"] + 1
        assert (da, db) in ((1, 0), (0, 1)), "a step runs exactly one behaviour"
        ran.append("a" if da else "b")
        assert ran[-1] == state, "the step belongs to the behaviour current when it starts"
    # a: terminal a >= 3 holds on the snapshot of its 4th step (a^i = 3), so the 5th step is b's;
    # b: error b >= 2 holds at b^i = 2 (its 3rd step); back in a, a^i = 4 >= 3 at once: memory
    # persists across switches, so from then on each behaviour runs one step
    assert "".join(ran) == "aaaa" + "bbb" + "ababa"
    times = [(t.source, t.target) for t in s.transitions]
    assert times[:3] == [("a", "b"), ("b", "a"), ("a", "b")]
    first = s.transitions[0]
    assert first.step == 4 and first.condition == "on terminal: ^c c_1.a >= 3"
    assert first.where.endswith("switch.spec:49")  # the terminal condition


def test_a_behaviour_alone_never_switches():
    s = make("a")
    steps = control_steps(s, 8)
    assert all(after["a"] == before["a"] + 1 and after["b"] == 0 for _, before, after, _ in steps)
    assert s.transitions == [] and s.element("c_1").behaviour is None


def test_the_running_functions_follow_the_state():
    s = make()
    c = s.element("c_1")
    assert c.running_functions == ("f_c_e_1", "f_c_c_1") and c.behaviour == "a"
    control_steps(s, 4)
    assert c.behaviour == "b" and c.running_functions == ("f_c_e_2", "f_c_c_2")


def test_wrapped_steps_stay_wrapped_across_switches():
    s = make(debug=False)
    seen: list[str] = []

    def wrapper(element, slot, fn):
        def wrapped(x, m, ctx):
            if element.slot == "c_1":
                seen.append(slot)
            return fn(x, m, ctx)
        return wrapped
    s.wrap_steps(wrapper)
    control_steps(s, 6)
    assert seen == ["step_a"] * 4 + ["step_b"] * 2


def test_the_optional_coalescing_chain_runs():
    """first ?? second is optional: the first estimate, else the second; else the reading."""
    for memory, expected in (({"first": np.array([1.0, 2.0])}, [1.0, 2.0]),
                             ({"second": np.array([3.0, 4.0])}, [3.0, 4.0]),
                             ({"first": np.array([1.0, 2.0]), "second": np.array([3.0, 4.0])}, [1.0, 2.0])):
        s = make("a", memory={"c_1": memory})
        control_steps(s, 1)
        assert s.element("c_1").outputs["e_y_1"].tolist() == expected
    s = make("a")
    control_steps(s, 2)
    reading = s.element("c_1").outputs["e_y_1"]
    assert reading is not None and reading[0] >= 0  # neither estimate: the reading itself


def test_unknown_name_lists_behaviours_and_tasks():
    with pytest.raises(ValueError, match="a, b, ab"):
        make("nope")


def test_idleness_is_computed_over_the_task():
    """Under one servo the other camera's receptor idles; under the task, whose guards and
    behaviours read both cameras, neither does."""
    alone = Scheduler(A1.AGENT, "pb_eol_eih", a1_doubles.devices())
    assert {"r_1_1", "R_1_1"} <= alone.idle
    task = Scheduler(A1.AGENT, "track_ball", a1_doubles.devices())
    assert not task.idle & {"r_1_1", "R_1_1", "r_1_2", "R_1_2"}
    assert task.element("c_1").behaviour == "position"


# ---- the paper's experiment as a task (20 s closed loops against the MuJoCo world) ----
def _order(metrics) -> list[tuple[str, str]]:
    return [(t["from"], t["to"]) for t in metrics["transitions"]]


def _inside_workspace(trace) -> bool:
    c1 = A1.AGENT.initial_memory()["c_1"]
    gripper = trace["gripper"]
    return bool(np.all(gripper >= np.asarray(c1["box_min"]) - 1e-3) and
                np.all(gripper <= np.asarray(c1["box_max"]) + 1e-3))


@pytest.mark.slow
def test_track_ball_moves_above_the_conveyor_then_servos_with_sac_then_eih():
    from easpec.harness.experiment import RunOptions, run_experiment

    result = run_experiment(A1, RunOptions("track_ball", duration_s=20.0, world=PAPER_WORLD))
    m = result.metrics
    assert _order(m) == [("position", "pb_eol_sac"), ("pb_eol_sac", "pb_eol_eih")]  # and no oscillation
    assert m["transitions"][0]["time_s"] > 1.0  # position ran its trajectory first
    # judged over the whole run after the settle time, and phase by phase
    assert m["error_from_s"] == m["settle_s"]
    assert [p["behaviour"] for p in m["phases"]] == ["position", "pb_eol_sac", "pb_eol_eih"]
    assert m["phases"][-1]["from_s"] == m["transitions"][-1]["time_s"] and m["phases"][-1]["to_s"] is None
    assert m["phases"][-1]["rms_error_m"] <= m["rms_error_m"] <= 0.015  # (the move onto the ball counts too)
    assert m["transitions"][1]["where"].startswith("spec/a1.spec:")
    assert _inside_workspace(result.trace)


@pytest.mark.slow
def test_track_ball_falls_back_to_sac_while_the_eye_in_hand_camera_is_blind():
    from easpec.harness.experiment import RunOptions, run_experiment
    from easpec.harness.faults import FaultPlan

    result = run_experiment(A1, RunOptions("track_ball", duration_s=20.0, world=PAPER_WORLD), faults=FaultPlan(["blind:R_1_2:8-9"]))
    m = result.metrics
    assert _order(m) == [("position", "pb_eol_sac"), ("pb_eol_sac", "pb_eol_eih"),
                         ("pb_eol_eih", "pb_eol_sac"), ("pb_eol_sac", "pb_eol_eih")]
    back, again = m["transitions"][2]["time_s"], m["transitions"][3]["time_s"]
    assert 8.0 < back < 9.0 < again < 9.5  # lost for lost_limit (0.3 s), then seen again
    assert m["faults"]["injected"]["blind:R_1_2:8-9"] > 0
    assert m["faults"]["motor_commands"]["out_of_limits"] == 0
    assert _inside_workspace(result.trace)
    assert m["phases"][-1]["behaviour"] == "pb_eol_eih" and m["phases"][-1]["rms_error_m"] <= 0.015


def test_spec_run_runs_a_task_like_a_behaviour(tmp_path, in_root, capsys):
    import json

    from easpec.harness.cli import main

    out = tmp_path / "out"
    assert main(["spec/", "-b", "track_ball", "--duration", "0.3", "--settle", "0.1", "--quiet", "--no-plot", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["behaviour"] == "track_ball" and m["metric"]["kind"] == "tracking"
    assert m["transitions"] == []  # position has not reached its last waypoint in 0.3 s
    assert set(m["frames_by_receptor"]) == {"r_1_1", "r_1_2"}  # the task's guards read both cameras
    with pytest.raises(SystemExit):
        main(["spec/", "-b", "track", "--out", str(out)])
    assert "position, pb_eol_sac, pb_eol_sac_predictive, pb_eol_eih_predictive, pb_eol_eih, pb_eol_eih_ff, convey, track_ball" in \
        capsys.readouterr().err


def test_entering_a_final_state_ends_the_run_at_that_instant(tmp_path):
    """A task whose b is final: the step that switches into b is the last one of c_1 (and of every
    element: the instant it commits at is the run's last), and :attr:`Scheduler.ended` says so."""
    text = (ROOT / "tests" / "specs" / "switch.spec").read_text(encoding="utf-8")
    text = text.replace("      b -> a on error\n", "      final b\n")
    path = tmp_path / "final.spec"
    path.write_text(text, encoding="utf-8")
    with operations_for_tests.allowed():
        module = load_agent_module(path)
    ref: list = []
    s = Scheduler(module.AGENT, "ab", {"clock": Clock(ref)})
    ref.append(s)
    s.run_until(100_000)
    ended = s.ended
    assert ended is not None and (ended.source, ended.target) == ("a", "b")
    c = s.element("c_1")
    # a >= 3 holds on the snapshot of the 4th step: it switches, and nothing steps after that instant
    assert c.step == 4 and ended.step == 4 and c.behaviour == "b"
    assert s.time_us == ended.time_us and all(v.step <= 50 for v in s.elements.values())
    s.run_until(200_000)
    assert s.time_us == ended.time_us and c.step == 4


def test_spec_run_stops_where_the_task_enters_its_final_state_and_says_so(tmp_path, in_root, capsys):
    """The paper's track_ball with pb_eol_eih final: spec-run ends at the switch into it (about
    2.1 s into a 3 s run), with status "task ended", the state and time in metrics.json and the
    console, and exit 0."""
    import json

    from easpec.harness.cli import main

    text = (ROOT / "spec" / "a1.spec").read_text(encoding="utf-8")
    assert "      pb_eol_eih -> pb_eol_sac on error\n" in text
    spec = tmp_path / "a1.spec"
    spec.write_text(text.replace("      pb_eol_eih -> pb_eol_sac on error\n", "      final pb_eol_eih\n"),
                    encoding="utf-8")
    out = tmp_path / "out"
    assert main([str(spec), "-b", "track_ball", "--duration", "3", "--settle", "1", "--out", str(out),
                 "--world", str(ROOT / "spec" / "world.toml"), "--no-plot"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    ended = m["task_ended"]
    assert m["status"] == "task ended" and ended["final_state"] == "pb_eol_eih" and ended["element"] == "c_1"
    assert m["transitions"][-1]["to"] == "pb_eol_eih" and m["transitions"][-1]["time_s"] == ended["time_s"]
    assert 1.0 < ended["time_s"] < 3.0 and m["duration_s"] == pytest.approx(ended["time_s"], abs=0.011)
    assert f"c_1 entered final state pb_eol_eih at {ended['time_s']:.3f} s" in capsys.readouterr().err
