"""easpec.testing and spec-test: strategies draw values of their declared types, a broken element
is caught with a counterexample in spec symbols, the paper's agent passes."""
from __future__ import annotations

import importlib.util
import json
import sys

import numpy as np
import operations_for_tests
import pytest
from conftest import PAPER_WORLD, ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

from easpec import testing as spt
from easpec.harness.loader import load_agent_module
from easpec.runtime import value_types as vt
from easpec.testing.cli import main as spec_test

PAPER = load_agent_module(ROOT / "spec")


@settings(max_examples=300, deadline=None)
@given(spt.transforms())
def test_transforms_are_proper_rigid_transforms(t):
    r = t[:3, :3]
    assert t.shape == (4, 4) and t.dtype == np.float64
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(r) - 1.0) < 1e-12
    np.testing.assert_array_equal(t[3], [0, 0, 0, 1])
    assert np.all(np.abs(t[:3, 3]) <= spt.strategies.TRANSLATION_BOUND)


@settings(max_examples=100, deadline=None)
@given(spt.transforms(translation_bound=0.05, max_angle=0.1))
def test_small_transforms_stay_small(t):
    angle = np.arccos(np.clip((np.trace(t[:3, :3]) - 1) / 2, -1, 1))
    assert angle <= 0.1 + 1e-9 and np.all(np.abs(t[:3, 3]) <= 0.05)


def _declared_types():
    for inst in PAPER.AGENT.elements:
        d = inst.definition
        for table in ("inputs", "outputs", "memory"):
            for slot, rtype in getattr(d, table).items():
                yield pytest.param(rtype, id=f"{inst.slot}.{table}.{slot}")


OTHER_TYPES = [vt.OpaqueType("easpec.runtime.values:Segments"), vt.Array("matrix", (None, 12)),
               vt.Array("binary", (None, None)),
               vt.TrajectoryType(vt.PositionType("A", "B")), vt.Scalar("bool"),
               vt.RecordType((("a", vt.Scalar("int")), ("b", vt.OptionalType(vt.Scalar("real")))))]


@pytest.mark.parametrize("rtype", list(dict.fromkeys(_declared_types())) + OTHER_TYPES)
def test_drawn_values_have_their_declared_type(rtype):
    """Every type the paper's agent declares, and the others of the language."""
    @settings(max_examples=25, deadline=None, database=None)
    @given(spt.from_type(rtype))
    def prop(value):
        rtype.check(value, "drawn")

    prop()


def test_images_show_a_disc_the_paper_s_receptor_can_find():
    """Drawn camera frames are realistic enough for the paper's receptor: some give a position."""
    run = spt.run_of(PAPER.AGENT, "r_{1,1}")
    found = []

    @settings(max_examples=150, deadline=None, database=None)
    @given(run.snapshots("initial"))
    def prop(snapshot):
        found.append(spt.check_step(run, snapshot).outputs["c_y"] is not None)

    prop()
    assert any(found) and not all(found)


def test_a_receptor_of_another_colour_is_given_discs_it_can_find(tmp_path):
    """The drawn discs are of any saturated hue: a receptor looking for a red ball (OpenCV hue
    0-10) finds one in some frames, as the paper's blue one does."""
    from easpec.harness.loader import load_agent_module

    text = (ROOT / "spec" / "a1.spec").read_text()
    red = text.replace("hsv_low   : vector[3] = [100, 120, 40]", "hsv_low   : vector[3] = [0, 120, 40]", 1) \
              .replace("hsv_high  : vector[3] = [140, 255, 255]", "hsv_high  : vector[3] = [10, 255, 255]", 1)
    assert red != text
    (tmp_path / "a1.spec").write_text(red)
    run = spt.run_of(load_agent_module(tmp_path / "a1.spec").AGENT, "r_{1,1}")
    found = []

    # derandomized: whether 200 random discs include a findable red one is a matter of luck (a
    # fresh clone's CI drew none, twice in a day); a fixed draw keeps the test about the strategy
    @settings(max_examples=200, deadline=None, database=None, derandomize=True)
    @given(run.snapshots("initial"))
    def prop(snapshot):
        found.append(spt.check_step(run, snapshot).outputs["c_y"] is not None)

    prop()
    assert any(found) and not all(found)


def test_unknown_opaque_type_asks_for_a_provider():
    with pytest.raises(spt.OpaqueProviderError, match="register_opaque"):
        spt.from_type(vt.OpaqueType("mylab.models:Gripper"))


@given(st.data())
@settings(max_examples=10, deadline=None)
def test_around_initial_memory_keeps_types_and_opaque_values(data):
    run = spt.run_of(PAPER.AGENT, "e_{1,1}")
    initial = run.initial_memory()
    snapshot = data.draw(run.snapshots("around"))
    assert snapshot.memory["model"] is initial["model"]
    for slot, rtype in run.definition.memory.items():
        rtype.check(snapshot.memory[slot], slot)


def test_step_calls_generated_code_directly():
    with operations_for_tests.allowed():
        relay = load_agent_module(ROOT / "tests" / "specs" / "relay.spec")
    e = relay.AGENT.element("e_{1,1}")
    reading = np.array([1.0, 2.0])
    outputs, memory = spt.step(e, {"E_x": reading, "c_x": None}, {"n": 4})
    np.testing.assert_array_equal(outputs["c_y"], reading)
    np.testing.assert_array_equal(outputs["E_y"], reading)  # c_x none: the ?? falls back to E_x
    assert memory == {"n": 5}
    c = relay.AGENT.element("c_1")
    with pytest.raises(ValueError, match="relay"):
        spt.step(c, {"e_x_1": reading}, {"n": 0})
    outputs, memory = spt.step(c, {"e_x_1": reading}, {"n": 0}, behaviour="relay")
    assert memory == {"n": 1}


def test_paper_agent_passes(in_root, capsys, tmp_path):
    report = tmp_path / "report.json"
    assert spec_test(["spec/", "--examples", "40", "--report", str(report)]) == 0
    out = capsys.readouterr().out
    assert "13 passed, 0 failed" in out  # a_1: 5 elements, c_1 in 6 behaviours; a_2: e_{2,1}, c_2
    data = json.loads(report.read_text())
    assert data["passed"] and len(data["runs"]) == 13
    assert {(r["element"], r["behaviour"]) for r in data["runs"]} >= {
        ("e_{1,1}", ""), ("c_1", "pb_eol_eih"), ("c_1", "pb_eol_eih_ff"), ("e_{2,1}", ""), ("c_2", "convey")}
    e11 = next(r for r in data["runs"] if r["slot"] == "e_1_1")
    # e_{1,1}'s fallbacks are its three ?? (the statements computing the admissible joints)
    lines = (ROOT / "spec/a1.spec").read_text().splitlines()
    sites = {f"spec/a1.spec:{n}" for n, line in enumerate(lines, 1) if "admissible_joints(^e e_{1,1}^i.model," in line}
    assert e11["examples"] == 40 and len(sites) == 1 and set(e11["fallbacks"]) <= sites  # said once (^{e,e}f)


def test_broken_spec_fails_with_counterexamples_in_spec_symbols(in_root, capsys, tmp_path):
    report = tmp_path / "report.json"
    with operations_for_tests.allowed():
        status = spec_test(["tests/specs/broken.spec", "--examples", "50", "--report", str(report)])
    out = capsys.readouterr().out
    assert status == 1
    # the output of the wrong shape, at the function that writes it, with the shrunk inputs
    assert "tests/specs/broken.spec:22: e_{1,1}: output ^E_y e_{1,1}: expected vector[6], got array float64[3]" in out
    assert "written by ^{e,E}f_{1,1}" in out
    assert "^E_x e_{1,1} = [0., 0., 0., 0., 0., 0.]" in out
    # the operation that raises, at its spec line, shrunk to the simplest negative input
    assert "tests/specs/broken.spec:29: c_1: ValueError: math domain error" in out
    assert "^e_x c_{1,1} = -1.0" in out and "gain = 2.0" in out
    assert "0 passed, 2 failed" in out
    data = json.loads(report.read_text())
    violations = {r["element"]: r["violation"] for r in data["runs"]}
    assert violations["c_1"]["property"] == "no exception"
    assert violations["c_1"]["inputs"] == {"^e_x c_{1,1}": "-1.0"}
    assert violations["e_{1,1}"]["property"] == "declared type"


def test_an_unreduced_increment_fails_its_invariant_at_its_line(in_root, capsys, tmp_path):
    """The bound missing (tests/specs/unreduced.spec): the invariant the paper's bounds imply fails,
    named by its spec line, with the shrunk snapshot and what the step wrote."""
    report = tmp_path / "report.json"
    status = spec_test(["tests/specs/unreduced.spec", "--examples", "50", "--report", str(report)])
    out = capsys.readouterr().out
    assert status == 1
    lines = (ROOT / "tests/specs/unreduced.spec").read_text().splitlines()
    line = next(n for n, text in enumerate(lines, 1) if "invariant increment_within_bounds" in text)
    assert f"tests/specs/unreduced.spec:{line}: c_1: invariant increment_within_bounds does not hold:" in out
    assert "FAIL  c_1 (behaviour position): invariant increment_within_bounds" in out
    assert "outputs at instant i+1:\n    ^e_y c_{1,1} = " in out and "memory at instant i:" in out
    writes = next(n for n, text in enumerate(lines, 1) if "^e_y c_{1,1}^{i+1} =" in text)
    assert f"(written at tests/specs/unreduced.spec:{writes})" in out  # the line that wrote the value
    assert "1 passed, 1 failed" in out
    data = json.loads(report.read_text())
    c1 = next(r for r in data["runs"] if r["slot"] == "c_1")
    assert c1["violation"]["property"] == "invariant increment_within_bounds"
    assert c1["violation"]["where"] == f"tests/specs/unreduced.spec:{line}"


def test_a_workspace_about_another_axis_fails_its_invariant(in_root, capsys, tmp_path):
    """Issue 24: the workspace limit's approach flipped (the gripper kept pointing up: 97 mm in the
    closed loop) passed spec-test; the paper's workspace_points_down now fails it, under every
    behaviour of c_1, at its line."""
    text = (ROOT / "spec/a1.spec").read_text()
    flipped = text.replace("approach   : V[0] = V[0](0, 0, -1)", "approach   : V[0] = V[0](0, 0, 1)", 1)
    assert flipped != text
    (tmp_path / "a1.spec").write_text(flipped)  # (c_1 needs no world)
    line = next(n for n, t in enumerate(text.splitlines(), 1) if "invariant workspace_points_down" in t)
    assert spec_test([str(tmp_path / "a1.spec"), "--element", "c_1", "--examples", "1", "--memory", "initial"]) == 1
    out = capsys.readouterr().out
    assert f"a1.spec:{line}: c_1: invariant workspace_points_down does not hold:" in out
    assert out.count("invariant workspace_points_down\n") == 6 and "0 passed, 6 failed" in out
    # (the paper's own spec passes: test_paper_agent_passes)


def test_invariants_are_checked_and_counted_on_the_paper_agent(in_root, capsys, tmp_path):
    report = tmp_path / "report.json"
    assert spec_test(["spec/", "--examples", "30", "--element", "c_1", "--report", str(report)]) == 0
    data = json.loads(report.read_text())
    runs = {r["behaviour"]: r["invariants"] for r in data["runs"]}
    # the element's invariants under every behaviour, a behaviour's own under it only
    every = {"increment_within_bounds", "waypoint_in_range", "workspace_points_down"}
    assert set(runs["position"]) == every
    assert set(runs["pb_eol_eih"]) == every | {"lost_time_counts"}
    for invariants in runs.values():
        for entry in invariants.values():
            assert 0 < entry["required"] <= 30 and entry["where"].startswith("spec/a1.spec:")
    # an assumption that never holds: the check is vacuous, and spec-test says so
    from easpec.testing.runner import Outcome

    outcome = Outcome(spt.run_of(spt.load_agent("spec/").AGENT, "c_1", "position"), examples=200,
                      invariants={"waypoint_in_range": 3, "increment_within_bounds": 200})
    assert outcome.vacuous() == ["waypoint_in_range"]


def test_a_violated_invariant_is_a_property_violation(in_root):
    """check_step raises on a step that breaks an invariant under its assumption, and not when
    the assumption does not hold of the snapshot."""
    module = spt.load_agent("tests/specs/unreduced.spec")
    run = spt.run_of(module.AGENT, "c_1", "position")
    memory = run.initial_memory()
    far = np.eye(4)
    far[0, 3] = 2.0  # the current pose 2 m from the desired one: the raw increment is about 2 m
    with pytest.raises(spt.PropertyViolation, match="invariant increment_within_bounds does not hold"):
        spt.check_step(run, spt.Snapshot({"e_x_1": far}, memory))
    result = spt.check_step(run, spt.Snapshot({"e_x_1": far}, {**memory, "v_max": -1.0}))  # assumption false
    assert result.required == {"increment_within_bounds": False}
    result = spt.check_step(run, spt.Snapshot({"e_x_1": None}, memory))  # no pose: no increment, none
    assert result.required == {"increment_within_bounds": True}


def _import(path):
    spec = importlib.util.spec_from_file_location(f"emitted_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_emitted_pytest_file_runs_the_same_checks(in_root, capsys, tmp_path):
    good, bad = tmp_path / "tests" / "test_paper.py", tmp_path / "tests" / "test_broken.py"
    assert spec_test(["spec/", "--examples", "5", "--element", "c_1", "--emit", str(good)]) == 0
    with operations_for_tests.allowed():
        assert spec_test(["tests/specs/broken.spec", "--examples", "50", "--emit", str(bad),
                          "--allow-library", "operations_for_tests"]) == 1
    paper = _import(good)
    tests = sorted(n for n in dir(paper) if n.startswith("test_"))
    assert tests == ["test_c_1_pb_eol_eih", "test_c_1_pb_eol_eih_ff", "test_c_1_pb_eol_eih_predictive",
                     "test_c_1_pb_eol_sac", "test_c_1_pb_eol_sac_predictive", "test_c_1_position"]
    for name in tests:
        getattr(paper, name)()
    assert "libraries=['operations_for_tests']" in bad.read_text()
    with operations_for_tests.allowed():
        broken = _import(bad)
    with pytest.raises(spt.PropertyViolation, match=r"\^e_x c_\{1,1\} = -1.0"):
        broken.test_c_1_servo()


def _definition(step_offset: float, noisy: bool):
    """An element definition written by hand (as the generator writes them) whose fused step is off
    by ``step_offset`` from its function, or whose function is not deterministic."""
    from easpec.runtime import agent
    from easpec.runtime import primitives as rt

    draws = iter(range(10**6))

    class Hand(agent.ElementDefinition):
        kind = "virtual_receptor"
        inputs = rt.frozen({"x": vt.Scalar("real")})
        outputs = rt.frozen({"y": vt.Scalar("real")})
        functions = rt.frozen({"f": agent.FunctionInfo("^{r,c}f_{1,1}", outputs=("y",), reads=("x",))})
        fused_steps = rt.frozen({"": "step"})

        @staticmethod
        def f(x, m, ctx):
            return {"y": 2 * x.x + (next(draws) if noisy else 0)}, {}

        @staticmethod
        def step(x, m, ctx):
            return {"y": 2 * x.x + step_offset + (next(draws) if noisy else 0)}, {}

    inst = agent.ElementInstance("r_1_1", "r_{1,1}", Hand, period_us=1000, buffers={"x": "^R_x r_{1,1}", "y": "^c_y r_{1,1}"})
    return spt.ElementRun(agent.AgentDefinition("a", "hand", (inst,), (), dict), inst)


@pytest.mark.parametrize("offset, noisy, prop", [(1e-9, False, "fused step"), (0.0, True, "determinism"),
                                                  (0.0, False, None)])
def test_fused_and_determinism_checks_bite(offset, noisy, prop):
    outcome = spt.check_run(_definition(offset, noisy), examples=20)
    if prop is None:
        assert outcome.passed and outcome.examples == 20
    else:
        assert outcome.violation.prop == prop and "^c_y r_{1,1}" in outcome.violation.message


def test_the_example_of_docs_testing_runs(in_root, tmp_path):
    """docs/testing.md's file of properties, run as the user would (from the repository root)."""
    text = (ROOT / "docs" / "testing.md").read_text(encoding="utf-8")
    block = text.split("```python\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "test_my_properties.py"
    path.write_text(block, encoding="utf-8")
    module = _import(path)
    tests = [n for n in dir(module) if n.startswith("test_")]
    assert len(tests) == 3
    for name in tests:
        getattr(module, name)()


def test_usage_and_load_errors_are_reported_without_traceback(in_root, capsys):
    assert spec_test(["nowhere/"]) == 1
    assert capsys.readouterr().out == "spec-test: error: nowhere: no such file or folder\n"
    with pytest.raises(SystemExit) as stop:
        spec_test(["spec/", "--element", "nobody"])
    assert stop.value.code == 2
    assert "has no element with functions named nobody (it has: e_{1,1}, r_{1,1}, r_{1,2}, r_{1,3}, r_{1,4}, c_1, e_{2,1}, c_2)" in \
        capsys.readouterr().err


def _receptor_finds(world, run, hidden_sometimes: bool) -> list[bool]:
    """Whether the receptor ``run`` finds the ball, frame by frame, in 16 frames rendered from ``world``."""
    from easpec.testing.rendered import rendered_camera_frames

    memory = run.initial_memory()
    found = []

    @settings(max_examples=16, deadline=None, database=None, derandomize=True)
    @given(rendered_camera_frames(world, "R_1_1", offset_bound=0.05, hidden_sometimes=hidden_sometimes))
    def prop(frame):
        result = spt.check_step(run, spt.Snapshot({"R_x_1": frame}, memory))
        found.append(result.outputs["c_y"] is not None)

    prop()
    return found


def test_rendered_frames_show_the_ball_to_the_receptor():
    """Frames rendered from the paper's world, the ball displaced: the receptor finds it in every
    frame that shows it, and not when it is hidden."""
    from easpec.runtime.world import SceneOptions, World

    run = spt.run_of(PAPER.AGENT, "r_{1,1}")
    with World(SceneOptions(), PAPER_WORLD) as world:
        shown, sometimes_hidden = _receptor_finds(world, run, False), _receptor_finds(world, run, True)
        assert world.visible("ball") and not world.offset("ball").any()  # the world is left as it was
    assert all(shown) and len(shown) == 16
    assert any(sometimes_hidden) and not all(sometimes_hidden)


@given(st.data())
@settings(max_examples=10, deadline=None)
def test_input_and_memory_values_cover_every_slot(data):
    run = spt.run_of(PAPER.AGENT, "c_1", "pb_eol_sac")
    inputs = data.draw(run.input_values())
    assert set(inputs) == set(run.definition.inputs)
    initial = data.draw(run.memory_values("initial"))
    assert all(spt.equal_values(v, run.initial_memory()[k]) for k, v in initial.items())
    memory = data.draw(run.memory_values("arbitrary"))
    for slot, rtype in run.definition.memory.items():
        rtype.check(memory[slot], slot)
    with pytest.raises(ValueError, match="around, arbitrary or initial"):
        run.memory_values("random")


def test_the_world_beside_the_spec_provides_its_kinematic_model(in_root, capsys):
    """examples/ur5e's e_{1,1} loads the UR5e's model, which only its world.toml registers."""
    assert spec_test(["examples/ur5e", "--examples", "10", "--element", "e_{1,1}"]) == 0
    assert "1 passed, 0 failed" in capsys.readouterr().out
    from easpec.runtime.ops import kinematics

    assert {"irp6", "ur5e"} <= set(kinematics.kinematic_model_names())


def test_a_default_most_drawn_steps_take_is_reported_on_its_line(in_root, capsys, tmp_path):
    """e_{1,1}'s inverse kinematics fails on almost every drawn increment (unreachable poses):
    spec-test warns on the lines of that ?? and the report lists them; a site taken by few
    steps is not reported."""
    report = tmp_path / "report.json"
    assert spec_test(["spec/", "--examples", "30", "--element", "e_{1,1}", "--report", str(report)]) == 0
    out = capsys.readouterr().out
    lines = (ROOT / "spec/a1.spec").read_text().splitlines()
    [site] = [f"spec/a1.spec:{n}" for n, line in enumerate(lines, 1) if "admissible_joints(^e e_{1,1}^i.model," in line]
    assert f"{site}: warning: e_{{1,1}} (all functions): " in out and "took this ?? default" in out
    run = json.loads(report.read_text())["runs"][0]
    assert site in run["mostly_default"]
    assert all(run["fell_back_in"][site] > 15 for site in run["mostly_default"])
    from easpec.testing.runner import Outcome

    outcome = Outcome(spt.run_of(spt.load_agent("spec/").AGENT, "e_{1,1}"), examples=10,
                      fell_back_in={"a.spec:1": 5, "a.spec:2": 6})
    assert outcome.mostly_default() == ["a.spec:2"]


def test_spec_test_without_hypothesis_says_which_extra_to_install(tmp_path):
    """--help and --version need nothing optional; a run without Hypothesis is told how to get it."""
    import subprocess
    import sys

    blocker = ("import sys, importlib.abc\n"
               "class Block(importlib.abc.MetaPathFinder):\n"
               "    def find_spec(self, name, path, target=None):\n"
               "        if name == 'hypothesis' or name.startswith('hypothesis.'):\n"
               "            raise ModuleNotFoundError(\"No module named 'hypothesis'\", name='hypothesis')\n"
               "sys.meta_path.insert(0, Block())\n"
               "from easpec.testing.cli import main\n"
               "raise SystemExit(main(sys.argv[1:]))\n")
    ran = [subprocess.run([sys.executable, "-c", blocker, *args], capture_output=True, text=True, cwd=ROOT)
           for args in (["--help"], ["--version"], ["spec/"])]
    assert ran[0].returncode == 0 and "spec-test" in ran[0].stdout
    assert ran[1].returncode == 0 and "spec-test" in ran[1].stdout
    assert ran[2].returncode == 1 and "needs Hypothesis" in ran[2].stderr and "[testing]" in ran[2].stderr
    assert "Traceback" not in ran[2].stderr


def test_task_guards_are_evaluated_on_the_drawn_snapshots(tmp_path):
    """A control subsystem's run under a state of a task also evaluates the guards leaving that
    state on each snapshot: how often each held is counted, and a guard that raises is a failure
    at its line (here ``1.0 / a`` with a drawn ``a = 0``)."""
    from easpec.harness.loader import load_agent_module

    spec = ROOT / "tests" / "specs" / "switch.spec"
    with operations_for_tests.allowed():
        agent = load_agent_module(spec).AGENT
        outcome = spt.check_run(spt.run_of(agent, "c_1", "a"), examples=60)
        assert outcome.passed and set(outcome.guards) == {"a -> b"} and 0 < outcome.guards["a -> b"] < 60
        broken = tmp_path / "switch.spec"
        broken.write_text(spec.read_text().replace("terminal: ^c c_1.a >= 3", "terminal: 1.0 / ^c c_1.a >= 3"))
        outcome = spt.check_run(spt.run_of(load_agent_module(broken).AGENT, "c_1", "a"), examples=60)
    assert not outcome.passed and outcome.violation.prop == "guard of a -> b"
    line = next(n for n, text in enumerate(spec.read_text().splitlines(), 1) if "terminal:" in text)
    assert "raised ZeroDivisionError" in outcome.violation.message and outcome.violation.where.endswith(f":{line}")
