"""spec-run's monitors: the spec's invariants checked at every committed step of a run, through
the scheduler's extension points (harness/monitor.py), counted per invariant or, strict, stopping
at the first violation with the snapshot that broke it."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from easpec.harness.cli import main
from easpec.harness.loader import load_agent_module
from easpec.harness.monitor import InvariantMonitor, InvariantViolation
from easpec.runtime import invariants as inv
from easpec.runtime.scheduler import Scheduler


def _run(path: str, strict: bool, seconds: float = 0.1, **kw) -> InvariantMonitor:
    module = load_agent_module(path)
    monitor: list[InvariantMonitor] = []
    scheduler = Scheduler(module.AGENT, "position", {}, on_commit=lambda rec: monitor[0].committed(rec), **kw)
    monitor.append(InvariantMonitor(scheduler, strict))
    scheduler.run_until(int(seconds * 1e6))
    return monitor[0]


def test_violations_are_counted_per_invariant_with_the_first_time(in_root):
    """tests/specs/unreduced.spec sends the raw increment (about 0.22 m) every period: each step
    of c_1 from the first with a pose breaks the bound of 0.3 m/s * 2 ms."""
    summary = _run("tests/specs/unreduced.spec", strict=False).summary()
    entry = summary["c_1.increment_within_bounds"]
    assert entry["where"].startswith("tests/specs/unreduced.spec:")
    # e_{1,1} reports its pose at 0, c_1 (phase 1 ms) steps at 1, 3, 5 ms ...: all 50 steps break it
    assert entry["checked"] == 50 and entry["violations"] == 50
    assert entry["first_time_s"] == pytest.approx(0.001)


def test_an_invariant_that_holds_is_checked_without_violations(in_root):
    """The same spec with c_1 at its desired pose already: the increment is the identity."""
    module = load_agent_module("tests/specs/unreduced.spec")
    desired = module.AGENT.initial_memory()["c_1"]["s_0_E_T_d"]
    summary = _run("tests/specs/unreduced.spec", strict=False, memory={"e_1_1": {"s_0_E_T_c": desired}}).summary()
    assert summary["c_1.increment_within_bounds"]["checked"] == 50
    assert summary["c_1.increment_within_bounds"]["violations"] == 0


def test_strict_stops_at_the_first_violation_with_its_snapshot(in_root):
    with pytest.raises(InvariantViolation) as caught:
        _run("tests/specs/unreduced.spec", strict=True)
    report = caught.value.report
    assert "c_1: invariant increment_within_bounds does not hold at t = 0.001000 s" in report
    assert "inputs at instant i:\n    ^e_x c_{1,1} = " in report
    assert "outputs at instant i+1:\n    ^e_y c_{1,1} = " in report
    assert "v_max = 0.3" in report


def test_the_assumption_decides_what_is_required(in_root):
    module = load_agent_module("tests/specs/unreduced.spec")
    d = module.AGENT.element("c_1").definition
    info = d.invariants["increment_within_bounds"]
    step = np.eye(4)
    step[0, 3] = 1.0
    memory = {"v_max": 0.3, "omega_max": 0.5}
    assert inv.evaluate(d, info, {}, memory, {"e_y_1": step}, memory, 0.002) is False
    assert inv.evaluate(d, info, {}, memory, {"e_y_1": np.eye(4)}, memory, 0.002) is True
    assert inv.evaluate(d, info, {}, memory, {"e_y_1": None}, memory, 0.002) is True  # none: ?? 0
    negative = {**memory, "v_max": -1.0}
    assert inv.evaluate(d, info, {}, negative, {"e_y_1": step}, negative, 0.002) is None
    with pytest.raises(inv.InvariantFailure, match="increment_within_bounds"):
        inv.evaluate(d, info, {}, memory, {"e_y_1": "no pose"}, memory, 0.002)


def test_spec_run_reports_the_invariants_of_the_paper_agent(tmp_path, in_root):
    out = tmp_path / "run"
    assert main(["spec/", "--behaviour", "pb_eol_eih", "--duration", "0.5", "--settle", "0.1",
                 "--out", str(out), "--quiet", "--no-plot", "--strict"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    inv_ = m["invariants"]
    # every virtual element running states some (the conveyor agent a_2's too); r_{1,1} is idle
    # under pb_eol_eih, and so are the predictive servos' receptors r_{1,3}, r_{1,4}
    assert {k.split(".")[0] for k in inv_} == {"e_{1,1}", "r_{1,2}", "c_1", "e_{2,1}", "c_2"}
    assert all(v["violations"] == 0 and v["first_time_s"] is None for v in inv_.values())
    assert inv_["c_1.increment_within_bounds"]["checked"] == 250
    assert inv_["c_1.lost_time_counts"]["behaviour"] == "pb_eol_eih"
    assert m["status"] == "completed"


def test_no_monitor_and_strict_exclude_each_other(in_root, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        main(["spec/", "-b", "pb_eol_eih", "--strict", "--no-monitor", "--out", str(tmp_path)])
    assert e.value.code == 2
    assert main(["spec/", "-b", "pb_eol_eih", "--duration", "0.1", "--settle", "0", "--no-monitor",
                 "--out", str(tmp_path), "--quiet", "--no-plot"]) == 0
    assert json.loads((tmp_path / "metrics.json").read_text())["invariants"] is None


def test_the_operations_of_invariants():
    from easpec.runtime.ops import conditions as c

    assert c.finite(np.zeros(6)) and not c.finite(np.array([0.0, np.nan])) and not c.finite(np.array([np.inf]))
    assert c.finite(np.zeros((20, 20))) and not c.finite(np.full((20, 20), np.nan))
    assert c.finite_transform(np.eye(4)) and not c.finite_transform(np.full((4, 4), np.inf))
    assert c.all_within(np.array([1.0, 2.0]), np.zeros(2), np.full(2, 2.0))
    assert not c.all_within(np.array([1.0, np.nan]), np.zeros(2), np.full(2, 2.0))

    class Model:  # as a KinematicModel keeps its limits: arrays, and Python floats for the checks
        lower, upper = np.array([-1.0, -2.0]), np.array([1.0, np.inf])
        lower_list, upper_list = (-1.0, -2.0), (1.0, np.inf)

    assert c.within_joint_limits(Model, np.array([1.0 + 5e-10, 100.0]))
    assert not c.within_joint_limits(Model, np.array([1.0 + 1e-8, 0.0]))
    assert not c.within_joint_limits(Model, np.array([0.0, np.nan]))
    assert not c.within_joint_limits(Model, np.array([0.0, np.inf]))  # an unlimited joint: still finite
    assert not c.finite(np.array([1e308, 1e308, np.nan])) and c.finite(np.array([1e308, 1e308]))  # sum overflows
    assert not c.within_joint_limits(Model, np.zeros(3))
    assert c.in_front(np.array([0.0, 0.0, 0.1])) and not c.in_front(np.array([0.0, 0.0, -0.1]))
    assert not c.in_front(np.array([np.nan, 0.0, 1.0]))
    assert c.length((np.eye(4),) * 3) == 3


@pytest.mark.parametrize("path", ["spec/", "examples/ur5e", "examples/panda"])
def test_every_virtual_element_of_the_paper_agent_states_invariants(in_root, path):
    """e_{1,1}: finite commands, joints within limits; r_{1,1}, r_{1,2}: the estimate in front of
    the camera; c_1: the increment within the bounds under every behaviour, the waypoint in range."""
    agent = load_agent_module(path).AGENT
    for e in agent.elements:
        if not e.is_device:
            assert e.definition.invariants, f"{e.symbol} states no invariant"
    c1 = agent.element("c_1").definition.invariants
    assert c1["increment_within_bounds"].behaviour == "" and c1["waypoint_in_range"].behaviour == ""
    assert set(agent.element("e_{1,1}").definition.invariants) == {"finite_command", "joints_within_limits"}


def test_strict_spec_run_stops_writes_what_it_ran_and_exits_1(tmp_path, in_root, capsys, monkeypatch):
    """The paper's spec keeps its invariants, so a broken one is simulated: every check of
    increment_within_bounds fails. spec-run --strict stops at the first, prints it with its
    snapshot, still writes the metrics of the steps so far, and exits 1."""
    from easpec.harness import monitor

    real = monitor.inv.compiled_checks

    def broken(definition, behaviour, infos, period):
        checks, names = real(definition, behaviour, infos, period), [i.name for i in infos]
        return lambda *step: [False if name == "increment_within_bounds" and v is not None else v
                              for name, v in zip(names, checks(*step))]

    monkeypatch.setattr(monitor.inv, "compiled_checks", broken)
    out = tmp_path / "run"
    assert main(["spec/", "-b", "pb_eol_eih", "--duration", "0.5", "--settle", "0.1", "--out", str(out),
                 "--no-plot", "--strict"]) == 1
    err = capsys.readouterr().err
    assert "spec-run: stopped (--strict): spec/a1.spec:" in err
    assert "c_1: invariant increment_within_bounds does not hold at t = 0.001000 s" in err
    assert "inputs at instant i:\n    ^e_x c_{1,1} = " in err and "outputs at instant i+1:" in err
    written = re.search(r"\^e_y c_\{1,1\} = .*?\(written at (spec/a1\.spec:\d+)\)", err, re.S)
    spec = Path("spec/a1.spec").read_text().splitlines()  # (in_root)
    assert written and "^e_y c_{1,1}^{i+1}" in spec[int(written.group(1).split(":")[1]) - 1]  # pb_eol_eih's line
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "invariant violated"
    assert m["invariants"]["c_1.increment_within_bounds"]["violations"] == 1
    assert m["invariants"]["c_1.increment_within_bounds"]["first_time_s"] == pytest.approx(0.001)


def _element_runs():
    from easpec.generated import a_1, a_2
    from easpec.testing.stepping import runs

    return [r for agent in (a_1.AGENT, a_2.AGENT) for r in runs(agent) if r.definition.invariants]


@pytest.mark.parametrize("run", _element_runs(), ids=lambda r: r.test_name)
def test_the_compiled_check_gives_each_invariant_s_own_verdict(run):
    """What the monitor calls (one generated method per element and behaviour, checking every
    invariant the step requires) agrees, verdict for verdict, with each invariant evaluated on its
    own (the assumption's and the invariant's generated methods), on drawn snapshots; when it
    raises, each is evaluated on its own."""
    from hypothesis import HealthCheck, given, settings

    from easpec.runtime.values import Record

    infos = inv.applicable(run.definition, run.behaviour)
    checks = run.definition.checks[run.behaviour]
    assert tuple(name for c in checks for name in c.invariants) == tuple(i.name for i in infos)

    @settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
    @given(run.snapshots())
    def agree(snapshot):
        result = run.step(snapshot)
        x, m = Record(snapshot.inputs), Record(snapshot.memory)
        n = Record({**snapshot.memory, **result.memory})
        alone = inv.evaluate_all(run.definition, infos, x, m, result.outputs, n, run.period)
        together = inv.check_step(run.definition, run.behaviour, infos, x, m, result.outputs, n, run.period)
        assert [(i.name, v) for i, v, _ in together] == [(i.name, v) for i, v, _ in alone]
        assert [f is None for _, _, f in together] == [f is None for _, _, f in alone]

    agree()
