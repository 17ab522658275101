"""Faults in the loop (issue "Robustness"): short closed-loop runs of the paper's servos with faults
injected by easpec.harness.faults, judged on MuJoCo's ground truth (gripper and ball bodies) and on
every motor command the arm received. Bounds come from the spec's own memory (c_1's v_max, a_max,
box, cone) and the MJCF (joint ranges, gears, offsets). Over 500 lines on purpose: one closed-loop
test per fault class, sharing the runs (module fixtures) and the judging helpers above them.

What "never jumps" means here: in the 10 ms trace, the gripper's speed stays within v_max and its
acceleration within A_TOL * a_max. The commands themselves keep a_max exactly (section 5 below:
c_1 bounds each increment against the one e_{1,1} commanded last); the arm's servo follows them,
and nominal tracking measures 0.5 (EIH) to 1.03 (SAC) a_max at that sampling (1.5-1.6 a_max when
the bound was applied against the measured velocity); a velocity jump (an immediate stop from
tracking speed, as the servo did on a lost target before the fix in runtime/ops/motion.py) gives
3.6-10 a_max.
"""
from __future__ import annotations

import math

import numpy as np
import operations_for_tests
import pytest
from commanded_motion import CommandedMotion, commanded_motion
from conftest import PAPER_WORLD, ROOT

from easpec.harness.experiment import RunOptions, run_experiment
from easpec.harness.faults import (
    FAULT_NAMES,
    FaultPlan,
    FaultSyntaxError,
    Freeze,
    LinkFault,
    ReplaceInput,
    non_finite_like,
    parse_fault,
)
from easpec.harness.loader import load_agent_module
from easpec.runtime.ops import geometry, motion
from easpec.runtime.scheduler import Scheduler
from easpec.runtime.world.scene import SceneOptions, World

# the injected NaN/Inf values propagate through the operations (that is the point): numpy says so
pytestmark = pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")

A_TOL = 2.0  # acceleration bound, in units of the spec's a_max (see the module docstring)
#: the commanded motion's bounds hold exactly, up to the inverse kinematics' accuracy: its solution
#: reaches the desired pose within 1e-8 m (1e-8 rad, its stopping rule _IK_STOP in
#: runtime/ops/kinematics.py), so a velocity (a first difference over dt = 2 ms) is exact within
#: 2e-8 / 2e-3 = 1e-5, an acceleration (a second difference over dt^2) within 4e-8 / 4e-6 = 1e-2
#: (m/s, m/s^2; rad/s, rad/s^2)
V_CMD_TOL, A_CMD_TOL = 1e-5, 1e-2
V_TOL = 1.02  # speed bound, in units of v_max
REACQUIRE_M, REACQUIRE_S = 0.015, 2.0
#: a lost target is seen by c_1 one or two frames later (40-80 ms); braking to rest from the
#: conveyor's top speed (0.063 m/s) at a_max takes 63 ms of commands, and the arm's servo follows
#: them a few periods later: at rest well within this
HOLD_S = 0.35
SAMPLE = 0.01  # trace row spacing (RunOptions.sample_period_s)


@pytest.fixture(scope="module")
def a1():
    return load_agent_module(ROOT / "spec")


@pytest.fixture(scope="module")
def c1(a1):
    """c_1's memory as the spec initialises it: v_max, a_max, the box, the cone, ^0_C T, ^E_C T."""
    return a1.AGENT.initial_memory()["c_1"]


#: the commanded motion of each closed-loop run of this module and the windows in which a fault
#: replaced the commands, by the run's behaviour, faults, duration and seed: the bounds test at the
#: end of the module judges the runs the other tests made (the suite runs each once)
COMMANDED: dict[tuple, tuple[CommandedMotion, list[tuple[float, float]], list[float]]] = {}


def run(a1, behaviour: str, faults, duration: float, record=(), seed: int = 0):
    plan = FaultPlan(faults, seed=seed)
    result = run_experiment(a1, RunOptions(behaviour, duration_s=duration, settle_s=1.0, record=tuple(record)),
                            faults=plan)
    kinds = {e.slot: e.definition.kind for e in a1.AGENT.elements}
    replaced = [(f.t0, f.t1) for f in plan.faults if isinstance(f, LinkFault) and any(
        (kinds[producer], kinds[consumer]) == ("control_subsystem", "virtual_effector")
        for consumer, _, producer, _ in f.links)]
    COMMANDED[(behaviour, tuple(faults), duration, seed)] = (commanded_motion(plan.log), replaced,
                                                              guard_holds(result.trace, plan))
    return result, plan


def guard_holds(trace, plan) -> list[float]:
    """Times of the motor commands that repeat the one before while a ?? fell back (within the
    10 ms trace sample around it, and the period from e_{1,1}'s step to the command's write):
    e_{1,1}'s joint guard refusing an increment (unreachable, singular, past a joint limit) and
    holding its last command."""
    m, times = plan.log.array(), np.asarray(plan.log.times)
    repeats = times[1:][np.all(m[1:] == m[:-1], axis=1)]
    t, fb = trace["time"], trace["fallbacks"]
    rose = t[np.diff(fb, prepend=fb[0]) > 0]  # the count rose in the 10 ms before these samples
    return [float(x) for x in repeats if np.any((rose > x - 0.0041) & (rose < x + 0.0101))]


def window(fault: str) -> tuple[float, float]:
    f = parse_fault(fault)
    return f.t0, f.t1


def kinematics_of(trace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground-truth gripper speed (at the middle of each interval) and acceleration (at each
    inner sample) from the trace, and the times of the speeds."""
    t, g = trace["time"], trace["gripper"]
    v = np.diff(g, axis=0) / np.diff(t)[:, None]
    a = np.diff(v, axis=0) / np.diff(t)[1:, None]
    return np.linalg.norm(v, axis=1), np.linalg.norm(a, axis=1), (t[1:] + t[:-1]) / 2


def error(trace) -> np.ndarray:
    return np.linalg.norm(trace["gripper"] - trace["desired"], axis=1)


def reacquisition_time(trace, t_back: float, limit: float = REACQUIRE_M) -> float:
    """Seconds after t_back until the error is below ``limit`` for the rest of the run (inf: never)."""
    t, err = trace["time"], error(trace)
    bad = np.flatnonzero((t >= t_back) & (err >= limit))
    if not len(bad):
        return 0.0
    if bad[-1] == len(t) - 1:
        return math.inf
    return float(t[bad[-1] + 1] - t_back)


def assert_never_jumps(trace, c1, until: float = math.inf) -> tuple[float, float]:
    speed, acc, ts = kinematics_of(trace)
    speed, acc = speed[ts <= until], acc[ts[1:] <= until]
    assert speed.max() <= c1["v_max"] * V_TOL, f"gripper speed {speed.max():.3f} m/s > v_max {c1['v_max']}"
    assert acc.max() <= c1["a_max"] * A_TOL, f"gripper acceleration {acc.max():.2f} m/s^2 > {A_TOL} a_max"
    return float(speed.max()), float(acc.max())


def assert_commands_safe(plan: FaultPlan) -> dict:
    """Every motor command the arm received was finite and within gear * joint range + offset."""
    log = plan.log
    m = log.array()
    assert len(m) > 0
    assert np.isfinite(m).all(), "a non-finite motor command reached the arm"
    assert (m >= log.lower - 1e-6).all() and (m <= log.upper + 1e-6).all(), "a motor command out of limits"
    s = log.summary()
    assert s["non_finite"] == 0 and s["out_of_limits"] == 0
    return s


def targets_in_base(trace, behaviour: str, c1) -> np.ndarray:
    """The target the servo's receptor reported (c_1's input from it, recorded), in frame 0; NaN
    rows where it reported none. EIH: through the gripper's pose at the sample (the servo keeps
    the gripper's orientation, R[0 <- E] = diag(1, -1, -1)), so it includes the frames' latency."""
    if behaviour == "pb_eol_sac":
        p = trace["record/c_1.^r_x c_{1,1}"]
        T = np.asarray(c1["s_0_C_T"])
        return p @ T[:3, :3].T + T[:3, 3]
    p = trace["record/c_1.^r_x c_{1,2}"] + np.asarray(c1["E_C_T"])[:3, 3]
    return trace["gripper"] + p @ np.diag([1.0, -1.0, -1.0]).T


RECORD = {"pb_eol_sac": ("c_1.^r_x c_{1,1}",), "pb_eol_eih": ("c_1.^r_x c_{1,2}",)}


# =============================================================================================
# the tooling itself
# =============================================================================================
def test_every_fault_name_parses_and_bad_ones_are_rejected():
    examples = {"drop": "drop:0.3", "burst": "burst:5-6", "blind": "blind:R_1_2:5-6", "noise": "noise:20", "speckle": "speckle:0.01:1-2",
                "nan-camera": "nan-camera:1-2", "occlude": "occlude:8-10", "out-of-view": "out-of-view:1-2",
                "runaway": "runaway:1-3:0,0.5,0", "decoy": "decoy:1-:0.015:0.09,0,0",
                "decoy-at": "decoy-at:1-2:1,0.5,0.35:0.03", "nan-encoders": "nan-encoders:7-7.1",
                "inf-encoders": "inf-encoders:1-2", "stale-encoders": "stale-encoders:1-2",
                "nan-target": "nan-target:1-2", "nan-pose": "nan-pose:1-2", "nan-increment": "nan-increment:1-2",
                "nan": "nan:c_1.^r_x c_{1,1}:1-2", "inf": "inf:c_1.^e_x c_{1,1}:1-2",
                "stale": "stale:c_1.^r_x c_{1,2}:1-2", "freeze": "freeze:r_1_1:1-2", "unreachable": "unreachable:1-2",
                "singular": "singular:1-2", "stretch": "stretch:1-2", "joint-limit": "joint-limit:1-2",
                "bad-increment": "bad-increment:1-2", "push": "push:1-2:0.1,0,0:0,0,1"}
    assert set(examples) == set(FAULT_NAMES)
    for text in examples.values():
        assert parse_fault(text).text == text
    assert parse_fault("decoy:1-").t1 == math.inf
    for bad in ("zap:1-2", "drop:1.5", "burst:3-2", "burst:x", "occlude", "runaway:1-2:0,1", "noise:-1",
                "nan:c_1.^r_x c_{1,1}"):
        with pytest.raises(FaultSyntaxError):
            parse_fault(bad)


def test_buffer_names_are_checked_against_the_agent(a1):
    FaultPlan(["nan:c_1.^r_x c_{1,1}:1-2", "freeze:R_{1,2}:1-2", "stale:e_1_1.E_x:1-2"]).check(a1.AGENT)
    for bad in ("nan:c_1.^r_x c_{1,7}:1-2", "nan:c_1.^e_y c_{1,1}:1-2", "freeze:r_9_9:1-2"):
        with pytest.raises(FaultSyntaxError):
            FaultPlan([bad]).check(a1.AGENT)


def test_non_finite_like_keeps_structure_and_images():
    frame = {"image": np.zeros((2, 2, 3), np.uint8), "K": np.eye(3)}
    out = non_finite_like(frame, math.nan)
    assert out["image"] is frame["image"] and np.isnan(out["K"]).all()
    assert non_finite_like(None, math.nan) is None
    assert np.isinf(non_finite_like(np.zeros(6), math.inf)).all()


def test_scene_manipulations_are_seen_by_the_cameras():
    """The scene's fault hooks: the hidden decoy is invisible, a shown one is a second blob in both
    cameras, a hidden ball is seen by neither, a displaced ball moves the ground truth."""
    from easpec.runtime.ops import vision

    def blobs(world, camera):
        img = world.device(camera).read()["image"]
        feats = vision.describe_segments(vision.segment(vision.classify_colour(img, [100, 120, 40], [140, 255, 255])))
        return sorted(feats[:, 4].tolist(), reverse=True)  # areas

    with World(SceneOptions(), PAPER_WORLD) as w:
        base = {c: blobs(w, c) for c in ("R_1_1", "R_1_2")}
        assert all(len(b) == 1 for b in base.values()) and w.decoy_position() is None
        w.set_decoy(w.point("ball") + [0.09, 0, 0], 0.015)
        for c in ("R_1_1", "R_1_2"):
            seen = blobs(w, c)
            assert len(seen) == 2 and seen[0] == pytest.approx(base[c][0], rel=0.05) and seen[1] < seen[0] / 2
        w.set_visible("ball", False)
        assert all(len(blobs(w, c)) == 1 for c in ("R_1_1", "R_1_2"))  # only the decoy
        w.set_decoy(None)
        assert all(len(blobs(w, c)) == 0 for c in ("R_1_1", "R_1_2"))
        w.set_visible("ball", True)
        before = w.point("ball")
        w.set_offset("ball", [0, 0.5, 0])
        np.testing.assert_allclose(w.point("ball"), before + [0, 0.5, 0], atol=1e-12)
        w.set_offset("ball", [0, 0, 0])
        np.testing.assert_allclose(w.point("ball"), before, atol=1e-12)


def test_a_lost_target_brakes_within_a_max_instead_of_stopping_dead():
    """runtime/ops/motion.realisable_increment, on no target (none or non-finite), from 0.1 m/s:
    the speed falls by a_max * dt per period to rest (it used to drop to zero in one period)."""
    dt, v_max, w_max, a_max, eps_max = 0.002, 0.3, 0.5, 1.0, 2.0
    pose = geometry.pose(0.8, 0.0, 0.6, math.pi, 0.0, 0.0)
    step = np.eye(4)
    step[:3, 3] = (0.1 * dt, 0.0, 0.0)  # moving at 0.1 m/s along E x: the increment sent last
    for delta in (None, np.full((4, 4), np.nan)):
        p, previous, speeds = pose.copy(), step, [0.1]
        for _ in range(200):
            inc = motion.realisable_increment(delta, 25, previous, dt, v_max, w_max, a_max, eps_max)
            p, previous = p @ inc, inc
            speeds.append(np.linalg.norm(inc[:3, 3]) / dt)
        dv = -np.diff(speeds)
        assert dv.max() <= a_max * dt * (1 + 1e-6) and dv.min() >= -1e-12  # braking, bounded
        assert speeds[-1] < 1e-6  # at rest
        travelled = np.linalg.norm(p[:3, 3] - pose[:3, 3])
        assert travelled == pytest.approx(0.1 ** 2 / (2 * a_max), rel=0.1)  # v^2 / 2a: 5 mm
    # a non-finite previous increment: the velocity is unknown, hold now
    bad = np.full((4, 4), np.nan)
    assert np.array_equal(motion.realisable_increment(None, 25, bad, dt, v_max, w_max, a_max, eps_max), np.eye(4))


# =============================================================================================
# 1. perception faults: dropped frames, occlusion, out of view, decoy, noise
# =============================================================================================
# the faults start near the conveyor's top speed (at 2.5 s), where a velocity jump would show most
@pytest.mark.parametrize("behaviour,fault", [
    ("pb_eol_sac", "burst:2.2-3.2"),        # every frame dropped for 1 s
    ("pb_eol_sac", "occlude:2.2-3.2"),      # the ball hidden for 1 s
    ("pb_eol_eih", "burst:2.2-2.7"),
    ("pb_eol_eih", "out-of-view:2.2-2.7"),  # the ball 2 m away, out of every view
])
def test_lost_target_holds_without_a_jump_then_reacquires(a1, c1, behaviour, fault):
    t0, t1 = window(fault)
    result, plan = run(a1, behaviour, [fault], duration=t1 + 2.5)
    trace, m = result.trace, result.metrics
    t = trace["time"]
    # the receptor reported "no target" for every frame of the window, and only then
    lost = np.diff(trace["target_lost_frames"], prepend=0)
    assert lost[(t < t0) | (t > t1 + 0.05)].sum() == 0
    assert lost[(t >= t0) & (t <= t1 + 0.05)].sum() >= round((t1 - t0) / 0.04) - 1
    assert m["target_lost_frames"] >= round((t1 - t0) / 0.04) - 1
    assert plan.summary()["injected"][fault] >= 1
    # the servo braked and held its pose: at rest from HOLD_S into the window
    speed, _, ts = kinematics_of(trace)
    assert speed[(ts > t0 + HOLD_S) & (ts < t1)].max() < 1e-3
    # without a jump, losing the target, holding and catching up again
    assert_never_jumps(trace, c1)
    # and reacquired the ball once it was back
    assert reacquisition_time(trace, t1) <= REACQUIRE_S
    assert error(trace)[-1] < 0.01
    assert_commands_safe(plan)


def test_eih_catching_up_after_a_long_outage_keeps_the_acceleration_bound(a1, c1):
    """The eye-in-hand target is measured relative to the gripper 40-80 ms earlier, so at catch-up
    speed the arm reaches it sooner than the estimate says. c_1 bounds its increment against the
    one it sent last (not the measured velocity, four periods behind), so braking then stays
    within a_max (it reached ~4 a_max when the bound was applied against the measured velocity)."""
    result, plan = run(a1, "pb_eol_eih", ["burst:2.2-3.2"], duration=5.2)
    assert reacquisition_time(result.trace, 3.2) <= REACQUIRE_S
    assert_never_jumps(result.trace, c1)
    assert commanded_motion(plan.log).a.max() <= c1["a_max"] + A_CMD_TOL


@pytest.mark.parametrize("behaviour", ["pb_eol_sac", "pb_eol_eih"])
def test_random_frame_drops_keep_tracking_and_report_no_or_the_right_target(a1, c1, behaviour):
    result, plan = run(a1, behaviour, ["drop:0.3"], duration=5.0, record=RECORD[behaviour])
    trace, m = result.trace, result.metrics
    dropped = plan.faults[0].injected
    assert 0.2 <= dropped / m["frames"] <= 0.4
    assert m["target_lost_frames"] >= 0.8 * dropped * (4 / 5)  # after the 1 s settle window
    # every target the receptor reported is the ball (within the frames' latency); none otherwise
    target = targets_in_base(trace, behaviour, c1)
    seen = np.isfinite(target).all(axis=1)
    assert 0.4 < seen.mean() < 0.95
    assert np.linalg.norm(target[seen] - trace["ball"][seen], axis=1).max() < 0.012
    # tracking continues (nominal: max 8 mm), without jumps
    t, err = trace["time"], error(trace)
    assert err[t >= 1.0].max() < 0.025
    assert err[-1] < 0.005
    assert_never_jumps(trace, c1)


@pytest.mark.parametrize("behaviour", ["pb_eol_sac", "pb_eol_eih"])
def test_a_smaller_decoy_in_view_is_ignored(a1, c1, behaviour):
    """A second blue ball, half the size, riding 9 cm beside the ball (both cameras see it: see
    test_scene_manipulations_are_seen_by_the_cameras): select_ball takes the largest round blob."""
    result, _ = run(a1, behaviour, ["decoy:0.5-4"], duration=4.0, record=RECORD[behaviour])
    trace = result.trace
    target = targets_in_base(trace, behaviour, c1)
    t = trace["time"]
    during = (t > 0.6) & (t < 4.0)
    assert np.isfinite(target[during]).all()  # never lost
    to_ball = np.linalg.norm(target[during] - trace["ball"][during], axis=1)
    assert to_ball.max() < 0.012  # the decoy is 90 mm away
    assert error(trace)[t >= 1.0].max() < 0.012
    assert result.metrics["target_lost_frames"] == 0
    assert_never_jumps(trace, c1)


@pytest.mark.parametrize("behaviour", ["pb_eol_sac", "pb_eol_eih"])
def test_image_noise_and_blue_speckle_keep_tracking(a1, c1, behaviour):
    result, plan = run(a1, behaviour, ["noise:30", "speckle:0.01"], duration=4.0, record=RECORD[behaviour])
    trace = result.trace
    assert all(n > 90 for n in plan.summary()["injected"].values())  # every frame altered
    target = targets_in_base(trace, behaviour, c1)
    assert np.isfinite(target).all()
    assert np.linalg.norm(target - trace["ball"], axis=1).max() < 0.012
    assert error(trace)[trace["time"] >= 1.0].max() < 0.012
    assert_never_jumps(trace, c1)


# =============================================================================================
# 2. NaN/Inf and stale readings in input buffers; a virtual effector driven to bad poses
# =============================================================================================
SENSOR_FAULTS = {
    "pb_eol_sac": [  # (fault, where it must be visible)
        ("nan-encoders:1.0-1.05", "non_finite:e_{1,1}.^E_x e_{1,1}"),
        ("inf-encoders:1.3-1.35", "non_finite:e_{1,1}.^E_x e_{1,1}"),
        ("stale-encoders:1.6-1.7", "stale:e_{1,1}.^E_x e_{1,1}"),
        ("nan-pose:1.9-1.95", "non_finite:c_1.^e_x c_{1,1}"),
        ("nan-increment:2.2-2.25", "non_finite:e_{1,1}.^c_x e_{1,1}"),
        ("nan-target:2.5-2.7", "non_finite:c_1.^r_x c_{1,1}"),
        ("nan-camera:2.9-3.1", "non_finite:r_{1,1}.^R_x r_{1,1,1}"),
        ("inf:c_1.^r_x c_{1,1}:3.3-3.4", "non_finite:c_1.^r_x c_{1,1}"),
    ],
    "pb_eol_eih": [
        ("freeze:R_1_2:1.0-1.3", "stale:r_{1,2}.^R_x r_{1,2,2}"),
        ("stale:c_1.^e_x c_{1,1}:1.6-1.65", "stale:c_1.^e_x c_{1,1}"),
        ("inf:r_1_2.^R_x r_{1,2,2}:2.0-2.2", "non_finite:r_{1,2}.^R_x r_{1,2,2}"),
        ("nan:c_1.^r_x c_{1,2}:2.5-2.7", "non_finite:c_1.^r_x c_{1,2}"),
        ("inf:e_1_1.^c_x e_{1,1}:3.0-3.05", "non_finite:e_{1,1}.^c_x e_{1,1}"),
    ],
}


@pytest.mark.parametrize("behaviour", sorted(SENSOR_FAULTS))
def test_non_finite_and_stale_inputs_never_reach_the_motors_and_are_visible(a1, c1, behaviour):
    faults = SENSOR_FAULTS[behaviour]
    result, plan = run(a1, behaviour, [f for f, _ in faults], duration=5.0)
    trace, m = result.trace, result.metrics
    s = assert_commands_safe(plan)
    assert s["count"] == 2500
    assert m["faults"]["motor_commands"] == s  # also in metrics.json
    t = trace["time"]
    column = {"non_finite": trace["non_finite"], "stale": trace["stale_inputs"]}
    for fault, where in faults:
        kind, buffer = where.split(":", 1)
        t0, t1 = window(fault)
        assert m["faults"]["injected"][fault] > 0, fault
        totals = m["non_finite_inputs"] if kind == "non_finite" else m["stale_inputs_by_buffer"]
        assert totals.get(buffer, 0) > 0, (fault, totals)
        # visible in the trace at the time of the fault, and not after
        c = column[kind]
        inside = (t >= t0) & (t <= t1 + 0.12)
        assert np.diff(c, prepend=c[0])[inside].sum() > 0, fault
    assert sum(m["non_finite_inputs"].values()) == trace["non_finite"][-1]
    assert m["stale_inputs"] == trace["stale_inputs"][-1] == sum(m["stale_inputs_by_buffer"].values())
    # the arm held (no position jumps, speed within v_max) and the servo recovered
    speed, _, _ = kinematics_of(trace)
    assert speed.max() <= c1["v_max"] * V_TOL
    assert reacquisition_time(trace, window(faults[-1][0])[1]) <= REACQUIRE_S


#: the spec lines of e_{1,1}'s joint guard (`admissible_joints(...) ?? \Theta_p`), where the
#: metrics count its fallbacks
GUARD_LINES = [f"spec/a1.spec:{n}" for n, text in enumerate((ROOT / "spec" / "a1.spec").read_text().splitlines(), 1)
               if "admissible_joints(^e e_{1,1}^i.model," in text]

EFFECTOR_FAULTS = {
    # an unreachable increment, an increment to a singular pose, a non-rigid one (each: hold, then
    # c_1 takes over again), then a rotation about the approach axis past j6's limit
    "bad-poses": (["unreachable:1.0-1.1", "singular:1.2-1.3", "bad-increment:1.4-1.5", "joint-limit:3.0-4.0"],
                  5, 4.1),
    # a drive up and out toward the stretched arm: j3's range stops it before the elbow singularity
    "stretch": (["stretch:1.0-2.5"], 2, 4.5),
}


@pytest.mark.parametrize("case", sorted(EFFECTOR_FAULTS))
def test_virtual_effector_never_commands_a_non_finite_or_out_of_limit_position(a1, c1, case):
    """e_{1,1}'s input from c_1 is replaced by bad increments. The virtual effector holds (the ??
    of its joint guard, written in each of its three functions) and never sends a non-finite or
    out-of-limit motor command."""
    faults, joint, duration = EFFECTOR_FAULTS[case]
    result, plan = run(a1, "pb_eol_sac", faults, duration=duration)
    trace, m = result.trace, result.metrics
    s = assert_commands_safe(plan)
    assert s["min_margin"] >= -1e-6
    t, fb = trace["time"], trace["fallbacks"]
    for fault in faults:
        t0, t1 = window(fault)
        inside = (t >= t0) & (t <= t1 + 0.01)
        assert np.diff(fb, prepend=fb[0])[inside].sum() > 0, f"{fault}: no ?? fallback in its window"
        assert m["faults"]["injected"][fault] > 0
    assert len(GUARD_LINES) == 1 and all(m["fallbacks"][line] > 100 for line in GUARD_LINES)  # said once
    # the last drive reached the limit it aims at and stopped within one period's motion of it
    # (motor rad: j3 gear 110 at <= 0.25 m/s, j6 gear 60 at 3 rad/s: < 0.4 per period)
    cmds, times = plan.log.array(), np.array(plan.log.times)
    margin = np.minimum(cmds - plan.log.lower, plan.log.upper - cmds)[:, joint]
    t0, t1 = window(faults[-1])
    assert margin[(times > t0) & (times < t1)].min() < 0.4
    # the arm never moved faster than the drives (0.25 m/s) or c_1 (v_max) allow: no position jump
    speed, _, _ = kinematics_of(trace)
    assert speed.max() <= c1["v_max"] * V_TOL
    err = error(trace)
    if case == "bad-poses":  # after the first three, c_1 brought the arm back to the ball
        assert err[(t > 2.8) & (t < 3.0)].max() < REACQUIRE_M
    else:  # ... and from the end of the drive
        assert reacquisition_time(trace, t1) <= REACQUIRE_S


# =============================================================================================
# 3. data age limits (`within`)
# =============================================================================================
with operations_for_tests.allowed():  # the spec binds the tests' own operations
    AGING = load_agent_module(ROOT / "tests" / "specs" / "aging.spec")


class Clock:
    """A device that reports (time of the reading, number of commands received) and logs commands."""

    def __init__(self, ref: list) -> None:
        self.ref = ref
        self.commands: list[tuple[int, np.ndarray]] = []

    def read(self) -> np.ndarray:
        return np.array([float(self.ref[0].time_us if self.ref else -1), float(len(self.commands))])

    def write(self, value) -> None:
        self.commands.append((self.ref[0].time_us, np.array(value)))


def aging_scheduler(debug=True):
    ref: list = []
    clock = Clock(ref)
    commits: list = []
    s = Scheduler(AGING.AGENT, "relay", {"clock": clock}, debug=debug, on_commit=commits.append)
    ref.append(s)
    return s, clock, commits


def test_data_older_than_its_limit_is_treated_as_none():
    """tests/specs/aging.spec: c_1 writes every 10 ms, e_{1,1} (every 1 ms) may use it while it is at
    most 3 ms old (`within 3 ms`), else falls back to its own reading. The age is counted from the
    instant the value was produced, not from when it was last copied between buffers."""
    s, clock, commits = aging_scheduler()
    s.run_until(61_000)
    produced = [(r.time_us, r.outputs["e_y_1"]) for r in commits if r.element == "c_1"]
    assert [p for p, _ in produced] == [10_000, 20_000, 30_000, 40_000, 50_000, 60_000]
    used = stale = none = 0
    for t, command in clock.commands:
        te = t - 1000  # the e_{1,1} step that computed this command (its step at 61 ms: not yet written)
        if te < 1000:  # instant 0 relays the reading primed before the clock ran
            continue
        earlier = [(p, v) for p, v in produced if p < te]
        if earlier and te - earlier[-1][0] <= 3000:  # at most 3 ms old: used
            assert np.array_equal(command, earlier[-1][1]), t
            used += 1
        else:  # none yet, or older than 3 ms: e_{1,1}'s own reading (from 1 ms before its step)
            assert command[0] == te - 1000, t
            stale += bool(earlier)
            none += not earlier
    assert used == 3 * 5 and stale == 7 * 5  # per 10 ms: ages 1, 2, 3 ms used; 4..10 ms stale
    assert none == 10  # before c_1's first value (a none is not stale)
    assert s.stale_reads == stale
    assert s.stale_by_input == {("e_1_1", "c_x"): stale}
    fallback_line = next(i for i, text in enumerate((ROOT / "tests/specs/aging.spec").read_text().splitlines(), 1)
                         if "^{e,E}f_{1,1}" in text)
    # ?? fell back for each stale or missing value (and at instant 0)
    assert s.fallbacks == {f"tests/specs/aging.spec:{fallback_line}": stale + none + 1}


def test_a_hung_producer_is_seen_as_missing_after_the_age_limit():
    """A frozen c_1 (harness.faults.Freeze) writes nothing: e_{1,1} uses its last value while it is
    at most 3 ms old, then none; after the freeze the values come back."""
    s, clock, commits = aging_scheduler()
    plan = FaultPlan([Freeze("freeze:c_1:0.025-0.05", (0.025, 0.05), "c_1")])
    plan.attach(s, None)
    s.run_until(70_000)
    c1_times = [r.time_us for r in commits if r.element == "c_1"]
    assert c1_times == [10_000, 20_000, 50_000, 60_000, 70_000]  # 30 and 40 ms skipped
    assert plan.faults[0].injected == 2
    used_at = [t - 1000 for t, v in clock.commands if v[0] != t - 2000]
    assert [t for t in used_at if 20_000 < t < 50_000] == [21_000, 22_000, 23_000]


def test_stale_and_non_finite_link_faults_on_the_scheduler():
    """StaleInput keeps the value and its age (so the limit hides it); ReplaceInput alters it."""
    s, clock, _ = aging_scheduler()
    plan = FaultPlan(["stale:e_1_1.^E_x e_{1,1}:0.005-0.008",
                      ReplaceInput("inf", (0.012, 0.013), ("e_1_1.^c_x e_{1,1}",), lambda v: non_finite_like(v, math.inf))])
    plan.attach(s, None)
    s.run_until(16_000)
    own = {t: v for t, v in clock.commands}
    # E_x keeps the reading transported at 5 ms through the window; e_{1,1} relays it (c_x is none
    # before 10 ms), and the 8 ms reading once the window is over
    assert [own[t][0] for t in (6000, 7000, 8000, 9000, 10000)] == [4000, 5000, 5000, 5000, 8000]
    assert np.isinf(own[14_000]).all()  # the replaced c_x value, relayed to the device
    assert plan.faults[0].injected >= 2 and plan.faults[1].injected == 1


def test_a_frozen_receptor_makes_the_servo_hold_then_resume(a1, c1):
    """The closed loop: r_{1,1} hangs for 1 s. c_1's input from it ages past `within 100 ms`, the
    servo then holds (braking within a_max); the stale reads are counted per buffer."""
    result, plan = run(a1, "pb_eol_sac", ["freeze:r_1_1:1.5-2.5"], duration=4.5)
    trace, m = result.trace, result.metrics
    t = trace["time"]
    assert plan.faults[0].injected == 25  # receptor steps skipped
    stale = m["stale_inputs_by_buffer"]
    assert set(stale) == {"c_1.^r_x c_{1,1}"}
    # the receptor's last value before the freeze was committed at 1.48 s, the next at 2.52 s;
    # c_1 (every 2 ms, at odd ms) treats it as missing once over 100 ms old: steps 1.581 ... 2.519 s
    assert stale["c_1.^r_x c_{1,1}"] == 470
    assert m["target_lost_frames"] == 0  # the receptor never said "no target": it said nothing
    speed, _, ts = kinematics_of(trace)
    assert speed[(ts > 1.58 + 0.25) & (ts < 2.5)].max() < 1e-3  # held
    # the last value was used up to its age limit (the arm went to that last known target), not after
    stale_col = trace["stale_inputs"]
    assert stale_col[t <= 1.58].max() == 0 and stale_col[t >= 1.59].min() > 0
    assert_never_jumps(trace, c1)
    assert reacquisition_time(trace, 2.5) <= REACQUIRE_S


# =============================================================================================
# 4. the workspace: box and approach cone
# =============================================================================================
@pytest.mark.parametrize("behaviour,faults,face", [
    ("pb_eol_sac", ["runaway:1-3"], {1: "max"}),                      # the ball leaves along +y
    ("pb_eol_eih", ["runaway:1-3.5:0,0.35,0"], {1: "max"}),
    ("pb_eol_sac", ["occlude:1-4.5", "decoy-at:1-4.5:1.15,-0.4,0.35"], {0: "max", 1: "min"}),  # far decoy
])
def test_a_target_outside_the_box_stops_the_arm_at_its_boundary(a1, c1, behaviour, faults, face):
    result, plan = run(a1, behaviour, faults, duration=4.5)
    trace = result.trace
    g = trace["gripper"]
    lo, hi = np.asarray(c1["box_min"]), np.asarray(c1["box_max"])
    assert (g >= lo - 0.001).all() and (g <= hi + 0.001).all(), (g.min(axis=0), g.max(axis=0))
    # it got there and stays there (along the face the arm may still follow the target: the far
    # ball's SAC estimate jitters by a few tenths of a millimetre)
    t = trace["time"]
    v = np.diff(g, axis=0) / np.diff(t)[:, None]
    for axis, side in face.items():
        bound = hi[axis] if side == "max" else lo[axis]
        assert np.abs(g[t > 4.0, axis] - bound).max() < 0.002, (axis, g[-1])
        assert np.abs(v[t[1:] > 4.0, axis]).max() < 1e-3
    # the desired pose was outside: the ground-truth error is large
    assert error(trace)[-1] > 0.05
    # the approach direction stayed within the cone
    approach = trace["approach"] / np.linalg.norm(trace["approach"], axis=1, keepdims=True)
    axis = np.asarray(c1["approach"], dtype=float) / np.linalg.norm(c1["approach"])
    angle = np.arccos(np.clip(approach @ axis, -1, 1))
    assert angle.max() <= c1["cone"] + 1e-6
    assert_never_jumps(trace, c1)
    assert_commands_safe(plan)


def test_blind_hides_the_ball_from_one_camera_only(a1):
    """blind:CAMERA drops one camera's frames, named by device or by the real receptor's symbol."""
    from easpec.harness.faults import Blind

    for name in ("R_1_2", "R_{1,2}"):
        plan = FaultPlan([f"blind:{name}:0-1"])
        plan.check(a1.AGENT)
        assert isinstance(plan.faults[0], Blind) and plan.faults[0].cameras == ("R_1_2",)
    with pytest.raises(FaultSyntaxError, match="no camera"):
        FaultPlan(["blind:R_9:0-1"]).check(a1.AGENT)

    class Camera:
        def read(self):
            return "frame"

    world = type("World", (), {"cameras": {"R_1_1": 0, "R_1_2": 0}, "time": 0.5})()
    plan = FaultPlan(["blind:R_1_2:0-1"])
    blind = plan.faults[0]
    assert blind.wrap_device("R_1_1", Camera(), world).read() == "frame"
    assert blind.wrap_device("R_1_2", Camera(), world).read() is None


# =============================================================================================
# 5. the commanded motion: v_max, omega_max, a_max, epsilon_max under every fault class
# =============================================================================================
#: the closed-loop runs of this module (the same arguments as the tests above, which made them;
#: the last one is this test's own) and, together, every fault class
BOUND_RUNS = [
    ("pb_eol_sac", ("burst:2.2-3.2",), 5.7), ("pb_eol_sac", ("occlude:2.2-3.2",), 5.7),
    ("pb_eol_eih", ("burst:2.2-2.7",), 5.2), ("pb_eol_eih", ("out-of-view:2.2-2.7",), 5.2),
    ("pb_eol_eih", ("burst:2.2-3.2",), 5.2),
    ("pb_eol_sac", ("drop:0.3",), 5.0), ("pb_eol_eih", ("drop:0.3",), 5.0),
    ("pb_eol_sac", ("decoy:0.5-4",), 4.0), ("pb_eol_eih", ("decoy:0.5-4",), 4.0),
    ("pb_eol_sac", ("noise:30", "speckle:0.01"), 4.0), ("pb_eol_eih", ("noise:30", "speckle:0.01"), 4.0),
    *[(b, tuple(f for f, _ in SENSOR_FAULTS[b]), 5.0) for b in sorted(SENSOR_FAULTS)],
    *[("pb_eol_sac", tuple(EFFECTOR_FAULTS[c][0]), EFFECTOR_FAULTS[c][2]) for c in sorted(EFFECTOR_FAULTS)],
    ("pb_eol_sac", ("freeze:r_1_1:1.5-2.5",), 4.5),
    ("pb_eol_sac", ("runaway:1-3",), 4.5), ("pb_eol_eih", ("runaway:1-3.5:0,0.35,0",), 4.5),
    ("pb_eol_sac", ("occlude:1-4.5", "decoy-at:1-4.5:1.15,-0.4,0.35"), 4.5),
    ("pb_eol_eih", ("blind:R_1_2:1.5-1.8", "push:2.2-2.5:0.1,0,0.05"), 3.5),
]


def test_the_bound_runs_cover_every_fault_class():
    assert {parse_fault(f).text.partition(":")[0] for _, faults, _ in BOUND_RUNS for f in faults} == set(FAULT_NAMES)


@pytest.mark.parametrize("behaviour,faults,duration", BOUND_RUNS,
                         ids=[f"{b}-{'+'.join(f.partition(':')[0] for f in fs)}" for b, fs, _ in BOUND_RUNS])
def test_the_commanded_motion_never_exceeds_v_max_omega_max_a_max_epsilon_max(a1, c1, behaviour, faults, duration):
    """Issue 12, item 5. The motion every motor command asked for (E_1's input through the world's
    transmissions and MuJoCo's kinematics: tests/commanded_motion.py), never c_1's own values,
    stays within the spec's four bounds over each run. A fault that replaces e_{1,1}'s input from
    c_1 (a NaN or an unreachable increment, a drive past a joint limit) commands the arm itself:
    there the commands are the fault's, judged from the period after its window. Where e_{1,1}'s
    joint guard holds (the arm such a fault left at a joint limit refuses c_1's next increments)
    the command stops dead, which no bound of c_1 can prevent: those periods are left out too,
    and they happen in no other run."""
    key = (behaviour, faults, duration, 0)
    if key not in COMMANDED:  # run alone, or this test's own run
        run(a1, behaviour, list(faults), duration)
    motion, replaced, holds = COMMANDED[key]
    assert len(motion.t) == round(duration / 0.002) and np.allclose(np.diff(motion.t), 0.002)
    assert replaced or not holds, holds  # the guard holds only where a fault drove the arm

    def own(t):  # the commands c_1's increments made: not a replacing fault's window, not a hold
        keep = np.ones(t.shape, bool)
        for t0, t1 in replaced:
            keep &= (t < t0 - 1e-9) | (t > t1 + 0.0041)
        for h in holds:  # the stop, and the restart (c_1 sees the commanded pose stand still)
            keep &= (t < h - 1e-9) | (t > h + 0.0041)
        return keep

    peak = motion.window(own)
    bounds = {"v": c1["v_max"] + V_CMD_TOL, "w": c1["omega_max"] + V_CMD_TOL,
              "a": c1["a_max"] + A_CMD_TOL, "eps": c1["epsilon_max"] + A_CMD_TOL}
    assert all(peak[k] <= bounds[k] for k in bounds), (peak, bounds)
    assert peak["a"] > 0.5 * c1["a_max"]  # the servo did accelerate (the bound is not vacuous)
    if replaced:  # and the replacing faults did command motion outside the bounds (or a hold)
        inside = motion.window(lambda t: ~own(t))
        assert inside["a"] > c1["a_max"] or inside["eps"] > c1["epsilon_max"], inside


def test_a_routed_fault_acts_on_the_agent_being_run_and_names_its_targets(in_root):
    """In the two-agent system, nan-increment's route (control subsystem -> virtual effector)
    also matches the conveyor's own c_2 -> e_{2,1}: it must act on the arm only, and say so."""
    from easpec.harness.experiment import RunOptions, run_experiment
    from easpec.harness.faults import FaultPlan
    from easpec.harness.loader import load_agent_module

    system = load_agent_module("spec")
    plan = FaultPlan(["nan-increment:0.1-0.2"])
    result = run_experiment(system, RunOptions("pb_eol_eih", duration_s=0.3, settle_s=0.1), faults=plan)
    targets = result.metrics["faults"]["targets"]["nan-increment:0.1-0.2"]
    assert targets == ["e_{1,1}.^c_x e_{1,1}"], targets
    assert result.metrics["faults"]["injected"]["nan-increment:0.1-0.2"] > 0


def test_speckle_paints_the_colour_of_the_world_s_target():
    """Another scene's target (a red ball): the speckles are red, as that scene's receptor would
    classify them, not the paper's blue."""
    from types import SimpleNamespace

    from easpec.harness.faults import Speckle

    frame = {"image": np.zeros((40, 40, 3), np.uint8), "K": np.eye(3)}
    camera = SimpleNamespace(read=lambda: frame)
    world = SimpleNamespace(cameras=("cam",), time=0.0, target_colour=lambda: np.array([0.9, 0.05, 0.0, 1.0]))
    speckled = Speckle("speckle:0.2", 0.2).wrap_device("cam", camera, world).read()["image"]
    painted = speckled.reshape(-1, 3)[speckled.reshape(-1, 3).any(axis=1)]
    assert len(painted) > 100 and {tuple(p) for p in painted.tolist()} == {(230, 13, 0)}


def test_unreachable_and_stretch_are_stated_in_frame_0_for_any_gripper():
    """`unreachable` moves the commanded pose 2 m up in frame 0 and `stretch` along the arm's
    reach and up, whatever way the gripper points: the increments are turned into its frame."""
    from easpec.harness.faults import WorldMotion, _arm, _reach_out_and_up
    from easpec.runtime.ops.kinematics import forward_kinematics, load_kinematic_model

    with World(SceneOptions(), PAPER_WORLD) as world:
        drive, name = _arm(world, "test")
        pose = forward_kinematics(load_kinematic_model(name), drive.joint_positions())
        up = WorldMotion("unreachable", (0, 1), displacement=np.array([0.0, 0.0, 2.0]))
        out = WorldMotion("stretch", (0, 1), velocity=_reach_out_and_up)
        for fault in (up, out):
            fault.drive, fault.model, fault.dt = drive, name, 0.002
            fault.base = np.eye(4)
            fault.base[:3, 3] = load_kinematic_model(name).model.jointPlacements[1].translation
        moved = (pose @ up._in_gripper_frame(None))[:3, 3] - pose[:3, 3]
        assert np.allclose(moved, [0.0, 0.0, 2.0], atol=1e-12)
        step = (pose @ out._in_gripper_frame(None))[:3, 3] - pose[:3, 3]
        reach = pose[:3, 3] - out.base[:3, 3]
        reach[2] = 0.0
        assert step[2] > 0 and float(step[:2] @ reach[:2]) > 0
        assert np.isclose(np.linalg.norm(step), 0.25 * 0.002)
