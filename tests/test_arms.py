"""The example arms (examples/ur5e, examples/panda): each scene's kinematics are the manufacturer's
published ones, Pinocchio reads them as MuJoCo does, the drives settle like irp6.xml's, the ready
pose and the cameras are as the spec and the world file say, each spec (spec/a1.spec used, its
elements `like` the paper's, only what differs written) compiles to the paper's module but for the
arm's values and binds to its world with its calibration holding, a 6-joint spec is refused by a
7-joint world before the first step, and (slow) the three behaviours meet the targets of issue 8
and give examples/README.md's "Measured" table (bench/arms.py)."""
from __future__ import annotations

import difflib
import importlib.util
import math
import os
import re
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

from easpec.compiler import syntax
from easpec.compiler.diagnostics import DiagnosticSink
from easpec.compiler.driver import compile_paths
from easpec.compiler.parser import parse_source
from easpec.compiler.source import SourceFile
from easpec.harness.binding import BindingError, bind, check_calibration
from easpec.harness.cli import main as spec_run
from easpec.harness.loader import load_agent_module
from easpec.runtime.ops.kinematics import forward_kinematics, load_kinematic_model
from easpec.runtime.world.description import load_world
from easpec.runtime.world.scene import SceneOptions, World

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
ARMS = ("ur5e", "panda")
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


def _rx(a: float) -> np.ndarray:
    t = np.eye(4)
    t[1:3, 1:3] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return t


def _rz(a: float) -> np.ndarray:
    t = np.eye(4)
    t[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return t


def _tr(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def ur5e_published(q) -> np.ndarray:
    """T[0 <- E]: Universal Robots' standard DH parameters of the UR5e, the base flange 0.3 m up
    on the pedestal, the TCP 0.15 m beyond the tool flange."""
    d = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
    a = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
    alpha = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
    t = _tr(0.0, 0.0, 0.3)
    for i in range(6):
        t = t @ _rz(q[i]) @ _tr(0.0, 0.0, d[i]) @ _tr(a[i], 0.0, 0.0) @ _rx(alpha[i])
    return t @ _tr(0.0, 0.0, 0.15)


def panda_published(q) -> np.ndarray:
    """T[0 <- E]: Franka Emika's modified DH parameters of the Panda, link0 0.3 m up on the
    pedestal, the flange 0.107 m along z_7, the hand rotated -pi/4 with its TCP 0.1034 m out."""
    a = (0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088)
    d = (0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0)
    alpha = (0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2)
    t = _tr(0.0, 0.0, 0.3)
    for i in range(7):
        t = t @ _rx(alpha[i]) @ _tr(a[i], 0.0, 0.0) @ _rz(q[i]) @ _tr(0.0, 0.0, d[i])
    return t @ _tr(0.0, 0.0, 0.107) @ _rz(-math.pi / 4) @ _tr(0.0, 0.0, 0.1034)


PUBLISHED = {"ur5e": ur5e_published, "panda": panda_published}


class Scene:
    """An example's world file and its MJCF, loaded in MuJoCo alone (no harness)."""

    def __init__(self, arm: str) -> None:
        self.arm = arm
        self.world = load_world(EXAMPLES / arm / "world.toml")
        self.model = mujoco.MjModel.from_xml_path(str(self.world.mjcf))
        self.data = mujoco.MjData(self.model)
        self.drive = self.world.drives[arm]
        self.joints = self.drive.joints
        self.qadr = [int(self.model.jnt_qposadr[self.model.joint(j).id]) for j in self.joints]
        self.cameras = {n: c.camera for n, c in self.world.cameras.items()}

    def at(self, q) -> Scene:
        self.data.qpos[self.qadr] = q
        mujoco.mj_forward(self.model, self.data)
        return self

    def site(self, name: str = "E") -> np.ndarray:
        sid = self.model.site(name).id
        t = np.eye(4)
        t[:3, :3] = self.data.site_xmat[sid].reshape(3, 3)
        t[:3, 3] = self.data.site_xpos[sid]
        return t

    def camera_cv(self, name: str) -> np.ndarray:
        cid = self.model.camera(name).id
        t = np.eye(4)
        t[:3, :3] = self.data.cam_xmat[cid].reshape(3, 3) @ _MJ_TO_CV
        t[:3, 3] = self.data.cam_xpos[cid]
        return t

    def random_joints(self, rng: np.random.Generator) -> np.ndarray:
        lo, hi = self.model.jnt_range[[self.model.joint(j).id for j in self.joints]].T
        return rng.uniform(lo, hi)


@pytest.fixture(scope="module", params=ARMS)
def scene(request) -> Scene:
    return Scene(request.param)


def test_examples_compile():
    for arm in ARMS:
        result = compile_paths(sorted((EXAMPLES / arm).glob("*.spec")))
        assert result.ok and not result.diagnostics, (arm, result.diagnostics)


# ---------------------------------------------------------------------- the paper's agent, reused
#: what each example states of its own (examples/README.md, "What changes"): the declarations its
#: `use` block replaces, and per element what it overrides (device, a buffer's type, the memory,
#: a memory field's initial value); every other element is the paper's as it is
KINEMATICS = {"motors_to_joints", "joints_to_motors", "forward_kinematics", "inverse_kinematics", "admissible_joints"}
OWN = {
    "ur5e": {"use": {"^0_C T"},
             "E_1": {"device"}, "R_{1,1}": {"device"}, "R_{1,2}": {"device"},
             "e_{1,1}": {"init model", "init gear", "init offset", "init \\Theta_p"},
             "c_1": {"init ^E_C T", "init trajectory", "init box_min", "init box_max", "init ^0_B T"}},
    "panda": {"use": {"^0_C T"} | KINEMATICS,
              "E_1": {"device", "buffer ^e_x E_{1,1}", "buffer ^e_y E_{1,1}"},
              "R_{1,1}": {"device"}, "R_{1,2}": {"device"},
              "e_{1,1}": {"buffer ^E_x e_{1,1}", "buffer ^E_y e_{1,1}", "memory"},
              "c_1": {"init ^E_C T", "init trajectory", "init box_min", "init box_max", "init ^0_B T"}},
}
JOINTS = {"ur5e": 6, "panda": 7}
PAPER_ELEMENTS = ("E_1", "R_{1,1}", "R_{1,2}", "e_{1,1}", "r_{1,1}", "r_{1,2}", "r_{1,3}", "r_{1,4}", "c_1")


def _parsed(arm: str) -> syntax.Spec:
    path = EXAMPLES / arm / f"a1_{arm}.spec"
    sink = DiagnosticSink()
    tree = parse_source(SourceFile(path.name, path.read_text(encoding="utf-8")), sink)
    assert tree is not None and not sink.sorted()
    return tree


def _overrides(member) -> str:
    if isinstance(member, syntax.InitDecl):
        return f"init {member.field.key()}"
    if isinstance(member, syntax.BufferDecl):
        return f"buffer {member.name.key()}"
    return {syntax.DeviceDecl: "device", syntax.MemoryDecl: "memory"}.get(type(member), type(member).__name__)


def _stated(tree: syntax.Spec) -> dict[str, set[str]]:
    """What a spec states of its own: its use block's declarations, each element's overrides."""
    (use,) = [i for i in tree.items if isinstance(i, syntax.UseDecl)]
    (agent,) = [i for i in tree.items if isinstance(i, syntax.AgentDecl)]
    assert use.path == "../../spec/a1.spec" and use.name.key() == "paper"
    assert all(isinstance(i, (syntax.UseDecl, syntax.AgentDecl)) for i in tree.items), "declarations outside `use`"
    stated = {"use": {d.name.key() for d in use.overrides}}
    for el in agent.elements:
        like = el.like
        assert like is not None and [q.key() for q in like.qualifier] == ["paper"], f"{el.name.key()} is not the paper's"
        assert like.base.key() == el.name.key() and not like.renamings, el.name.key()
        if el.members:
            stated[el.name.key()] = {_overrides(m) for m in el.members}
    return stated | {"elements": tuple(el.name.key() for el in agent.elements)}


@pytest.mark.parametrize("arm", ARMS)
def test_examples_state_only_what_differs_from_the_paper(arm):
    """Every element is the paper's (`like paper.X`), no function is written again, and what is
    stated is what the arm changes: a function copied back in, or another override, fails here."""
    tree = _parsed(arm)
    assert "function" not in {w for line in (EXAMPLES / arm / f"a1_{arm}.spec").read_text().splitlines()
                              for w in line.split("%")[0].split()}
    stated = _stated(tree)
    assert stated.pop("elements") == PAPER_ELEMENTS
    assert stated == OWN[arm]


_LOCATION = re.compile(r"[\w./-]+\.spec:\d+(?: \(via [\w./-]+\.spec:\d+\))?")


def _without_locations(module: str) -> list[str]:
    """A generated module without what names spec lines: `# FILE:LINE` comments, locations in
    strings, the line table."""
    lines = []
    for line in module.split("\nSPEC_LINES = ")[0].splitlines():
        line = re.sub(r"  # [\w./-]+\.spec:\d+.*$", "", line)
        if not re.fullmatch(r" *# [\w./-]+\.spec:\d+.*", line):
            lines.append(_LOCATION.sub("LOC", line))
    return lines


def _memory_section(lines: list[str]) -> set[int]:
    """The lines of the function giving every element's memory at instant 0."""
    start = next(i for i, line in enumerate(lines) if line.startswith("def _memory_"))
    end = next(i for i in range(start + 1, len(lines)) if lines[i] and not lines[i][0].isspace())
    return set(range(start, end))


def _an_arm_value(paper: str, mine: str, joints: int) -> bool:
    """Whether two lines differ only in what an arm changes: the source file named, a constant's
    value, a device, the size of the joint vectors."""
    masks = ((r"(generated by \S+ \S+ from |SOURCE = |# ---- operations \()\S+", r"\1FILE"),
             (r"^(k_\w+ = _rt\.constant\().*?(, _types\.)", r"\1VALUE\2"), (r"device[= ]'?\w+'?", "device=DEVICE"))
    for pattern, mask in masks:
        paper, mine = re.sub(pattern, mask, paper), re.sub(pattern, mask, mine)
    return paper.replace("'vector', (6,)", f"'vector', ({joints},)") == mine


@pytest.mark.parametrize("arm", ARMS)
def test_examples_generate_the_papers_module_but_for_the_arms_values(arm, in_root):
    """The generated module is spec/a1.spec's, line for line (one class per definition, as there),
    but for the arm's values: the memory at instant 0, the constants, the devices, the joint
    vectors' size. Fails if an example's element diverges from the paper's in any other way."""
    paper, mine = (_without_locations(compile_paths([Path(p)]).modules["a_1.py"])
                   for p in ("spec/a1.spec", f"examples/{arm}/a1_{arm}.spec"))
    in_paper, in_mine = _memory_section(paper), _memory_section(mine)
    for op, i1, i2, j1, j2 in difflib.SequenceMatcher(None, paper, mine, autojunk=False).get_opcodes():
        if op == "equal":
            continue
        assert op == "replace" and i2 - i1 == j2 - j1, (op, paper[i1:i2], mine[j1:j2])
        for i, j in zip(range(i1, i2), range(j1, j2)):
            assert (i in in_paper and j in in_mine) or _an_arm_value(paper[i], mine[j], JOINTS[arm]), \
                (paper[i], mine[j])


def test_kinematics_are_the_manufacturers(scene):
    rng = np.random.default_rng(8)
    for _ in range(30):
        q = scene.random_joints(rng)
        np.testing.assert_allclose(scene.at(q).site(), PUBLISHED[scene.arm](q), atol=1e-12)


def test_pinocchio_reads_the_arm_as_mujoco_does(scene):
    World(SceneOptions(), scene.world).close()  # registers the world's kinematic models
    model = load_kinematic_model(scene.arm)
    assert model.joint_names == scene.joints
    rng = np.random.default_rng(9)
    for _ in range(30):
        q = scene.random_joints(rng)
        np.testing.assert_allclose(forward_kinematics(model, q), scene.at(q).site(), atol=1e-12)


def test_ready_pose_points_down_above_the_ball(scene):
    scene.at(scene.drive.initial)
    e = scene.site()
    ball = scene.data.geom_xpos[scene.model.geom("ball").id]
    np.testing.assert_allclose(e[:3, 3], ball + [0.0, 0.0, 0.25], atol=1e-8)
    np.testing.assert_allclose(e[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-8)
    lo, hi = scene.model.jnt_range[[scene.model.joint(j).id for j in scene.joints]].T
    assert np.all(lo < scene.drive.initial) and np.all(np.array(scene.drive.initial) < hi)
    # and at a distance from singularities
    jp, jr = np.zeros((3, scene.model.nv)), np.zeros((3, scene.model.nv))
    mujoco.mj_jacSite(scene.model, scene.data, jp, jr, scene.model.site("E").id)
    assert np.linalg.svd(np.vstack([jp, jr])[:, scene.qadr], compute_uv=False)[-1] > 0.1


def test_both_cameras_see_the_ball_at_the_ready_pose(scene):
    scene.at(scene.drive.initial)
    ball = scene.data.geom_xpos[scene.model.geom("ball").id]
    renderer = mujoco.Renderer(scene.model, height=240, width=320)
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    try:
        for camera in scene.cameras.values():
            cid = scene.model.camera(camera).id
            renderer.update_scene(scene.data, camera=camera)
            img = renderer.render().astype(int)
            blue = (img[..., 2] > 150) & (img[..., 0] < 60) & (img[..., 1] < 60)
            # the blob is where the pinhole model puts the ball's centre, and about its size
            f = 120.0 / math.tan(math.radians(scene.model.cam_fovy[cid]) / 2.0)
            p = np.linalg.inv(scene.camera_cv(camera)) @ np.r_[ball, 1.0]
            u, v = f * p[0] / p[2] + 159.5, f * p[1] / p[2] + 119.5
            ys, xs = np.nonzero(blue)
            # (off the axis, a sphere's image lies a little outward of its centre's projection)
            assert abs(xs.mean() - u) < 3.0 and abs(ys.mean() - v) < 3.0, (camera, xs.mean(), ys.mean(), u, v)
            radius = f * 0.03 / p[2]
            assert 0.8 < blue.sum() / (math.pi * radius ** 2) < 1.2, camera
    finally:
        renderer.close()


def test_drives_settle_in_5_ms_without_overshoot(scene):
    """Each joint's position servo, alone, at the ready pose: a small step is ~93 % done after
    5 ms and never overshoots (as irp6.xml's)."""
    m = scene.model
    q0 = np.array(scene.drive.initial)
    acts = [m.actuator(a).id for a in scene.drive.actuators]
    gear = m.actuator_gear[acts, 0]
    for j in range(len(q0)):
        d = mujoco.MjData(m)
        d.qpos[scene.qadr] = q0
        d.ctrl[acts] = gear * q0
        d.ctrl[acts[j]] += gear[j] * 1e-3
        mujoco.mj_forward(m, d)
        done = []
        for _ in range(20):
            mujoco.mj_step(m, d)
            done.append((d.qpos[scene.qadr[j]] - q0[j]) / 1e-3)
        assert 0.90 < done[4] < 0.96, (scene.joints[j], done[4])
        assert max(done) < 1.0 + 1e-3, (scene.joints[j], max(done))


def test_each_spec_binds_to_its_world_and_its_calibration_holds(scene):
    agent = load_agent_module(EXAMPLES / scene.arm).AGENT
    for behaviour in agent.behaviours:
        bind(agent, scene.world, behaviour)
    world = World(SceneOptions(), scene.world)
    try:
        done = check_calibration(world, agent, agent.initial_memory())
    finally:
        world.close()
    assert {d.split(" == ")[0] for d in done} == {
        "e_1_1.gear", "e_1_1.offset", "e_1_1.\\Theta_p", "c_1.^0_C T", "c_1.^E_C T", "c_1.^0_B T"}


def test_a_6_joint_spec_is_refused_by_a_7_joint_world():
    agent = load_agent_module(EXAMPLES / "ur5e").AGENT
    world = load_world(ROOT / "tests" / "worlds" / "panda_as_ur5e.toml")
    with pytest.raises(BindingError) as err:
        bind(agent, world, "pb_eol_eih")
    text = str(err.value)
    assert "^e_x E_{1,1} is vector[6]" in text and "drives 7 joints" in text
    assert "panda_as_ur5e.toml" in text and "a1_ur5e.spec" in text


def test_spec_run_refuses_the_pair_before_the_first_step(tmp_path, capsys):
    out = tmp_path / "out"
    code = spec_run([str(EXAMPLES / "ur5e"), "--world", str(ROOT / "tests" / "worlds" / "panda_as_ur5e.toml"),
                     "--behaviour", "pb_eol_eih", "--duration", "3", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code != 0 and "error:" in err and "vector[6]" in err and "drives 7 joints" in err
    assert "Traceback" not in err and not out.exists()


# ---------------------------------------------------------------------- closed loop (issue 8's targets)
def _bench_arms():
    """bench/arms.py, which measures examples/README.md's table."""
    spec = importlib.util.spec_from_file_location("easpec_bench_arms", ROOT / "bench" / "arms.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def measured():
    """Every arm's servos and position motion, 20 s each, as bench/arms.py runs them (9 runs)."""
    arms = _bench_arms()
    config = arms.load()
    return arms, config, arms.measure(config)


def _metrics(measured, arm: str, behaviour: str) -> dict:
    _, config, runs = measured
    (name,) = [name for name, spec in config.rows if spec == f"examples/{arm}"]
    return runs[name][behaviour]


@pytest.mark.slow
@pytest.mark.parametrize("arm", ARMS)
@pytest.mark.parametrize("behaviour", ["pb_eol_eih", "pb_eol_sac"])
def test_servos_track_the_ball(measured, arm, behaviour):
    m = _metrics(measured, arm, behaviour)
    assert m["rms_error_m"] <= 0.015 and m["target_lost_frames"] == 0, m


@pytest.mark.slow
@pytest.mark.parametrize("arm", ARMS)
def test_position_motion_ends_on_the_last_waypoint(measured, arm):
    m = _metrics(measured, arm, "position")
    assert m["final_position_error_m"] <= 0.001, m


def _readme_table() -> str:
    """The table under examples/README.md's "Measured" paragraph."""
    text = (EXAMPLES / "README.md").read_text(encoding="utf-8")
    after = text[text.index("**Measured**"):]
    lines = after.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    end = next(i for i in range(start, len(lines) + 1) if i == len(lines) or not lines[i].startswith("|"))
    return "\n".join(lines[start:end])


@pytest.mark.slow
def test_the_readme_quotes_what_the_arms_measure(measured):
    """examples/README.md's table is bench/arms.py's, to the printed precision."""
    arms, config, runs = measured
    assert _readme_table() == arms.table(config, runs)
