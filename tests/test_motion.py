"""The spec's motion and geometry operations: the realisable increment (its servo law and its
velocity, acceleration and braking bounds), the workspace, the joint guard, waypoints."""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from easpec.runtime.ops import geometry, motion
from easpec.runtime.ops.kinematics import load_kinematic_model

DT, V, W, A, EPS = 0.002, 0.3, 0.5, 1.0, 2.0
DOWN = geometry.pose(0.8, 0.0, 0.6, np.pi, 0.0, 0.0)


def run_to(target_increment: np.ndarray, gain: float, steps: int):
    """Apply the reduction repeatedly as an ideal arm would (from rest): returns the commanded increments."""
    pose, prev, out = DOWN.copy(), np.eye(4), []
    goal = DOWN @ target_increment
    for _ in range(steps):
        inc = motion.realisable_increment(np.linalg.inv(pose) @ goal, gain, prev, DT, V, W, A, EPS)
        prev, pose = inc, pose @ inc
        out.append(inc)
    return pose, goal, out


def velocities(prev: np.ndarray, inc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Linear and angular velocity of two consecutive increments, both in the frame the second one
    starts from (where the first one ends): what the commanded motion's acceleration is made of."""
    v0 = prev[:3, :3].T @ prev[:3, 3] / DT
    w0 = np.asarray(pin.log3(prev[:3, :3])) / DT
    return v0, w0, inc[:3, 3] / DT, np.asarray(pin.log3(inc[:3, :3])) / DT


@settings(max_examples=25, deadline=None)
@given(st.tuples(*[st.floats(-0.2, 0.2)] * 3), st.tuples(*[st.floats(-0.4, 0.4)] * 3), st.floats(5, 60))
def test_increments_stay_within_the_bounds_and_reach_the_target(t, r, gain):
    target = geometry.pose(*t, *r)
    pose, goal, incs = run_to(target, gain, 3000)
    prev = np.eye(4)
    for inc in incs:
        v0, w0, v, w = velocities(prev, inc)
        assert np.linalg.norm(v) <= V * (1 + 1e-12) and np.linalg.norm(w) <= W * (1 + 1e-12)
        assert np.linalg.norm(v - v0) <= A * DT * (1 + 1e-9) and np.linalg.norm(w - w0) <= EPS * DT * (1 + 1e-9)
        prev = inc
    assert np.linalg.norm(pose[:3, 3] - goal[:3, 3]) < 1e-4


def test_no_target_holds_and_first_step_starts_from_rest():
    assert np.allclose(motion.realisable_increment(None, 10, np.eye(4), DT, V, W, A, EPS), np.eye(4))
    first = motion.realisable_increment(geometry.pose(0.1, 0, 0, 0, 0, 0), 10, np.eye(4), DT, V, W, A, EPS)
    assert np.linalg.norm(first[:3, 3]) <= A * DT * DT + 1e-12


# ---------------------------------------------------------------------- the bounds
FAST = settings(max_examples=150, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
#: a gain so high that the servo law always asks for more than the bounds allow
UNBOUNDED_GAIN = 1e12


def pose(rv, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = pin.exp3(np.asarray(rv, dtype=float))
    T[:3, 3] = t
    return T


def decompose(T):
    return T[:3, 3].copy(), np.asarray(pin.log3(T[:3, :3]))


vec3 = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array)


def _discrete_brake(dist, acc, dt):
    return -acc * dt + math.sqrt((acc * dt) ** 2 + 2 * acc * dist)


@FAST
@given(
    t_dir=vec3, t_len=st.floats(0.0, 0.5), r_dir=vec3, r_len=st.floats(0.0, 3.0),
    v_dir=vec3, v_frac=st.floats(0.0, 1.0), w_dir=vec3, w_frac=st.floats(0.0, 1.0),
    gain=st.one_of(st.floats(0.0, 200.0), st.just(UNBOUNDED_GAIN)),
    v_max=st.floats(0.01, 0.5), w_max=st.floats(0.05, 2.0), a_max=st.floats(0.1, 5.0), eps_max=st.floats(0.5, 20.0),
)
def test_realisable_increment_bounds(t_dir, t_len, r_dir, r_len, v_dir, v_frac, w_dir, w_frac, gain,
                                     v_max, w_max, a_max, eps_max):
    """From any previous increment within the speed bounds: the new one is within them too, its
    velocity differs from the previous one by at most a_max * dt (eps_max * dt) as a vector, and
    it moves toward the target as the servo law and the braking bound allow."""
    assume(np.linalg.norm(t_dir) > 1e-3 and np.linalg.norm(r_dir) > 1e-3)
    assume(np.linalg.norm(v_dir) > 1e-3 and np.linalg.norm(w_dir) > 1e-3)
    t_d = t_dir / np.linalg.norm(t_dir) * t_len
    r_d = r_dir / np.linalg.norm(r_dir) * r_len
    delta = pose(r_d, t_d)
    v_p = v_dir / np.linalg.norm(v_dir) * v_frac * v_max  # previous velocities, in the new start frame
    w_p = w_dir / np.linalg.norm(w_dir) * w_frac * w_max
    R = pin.exp3(w_p * DT)
    previous = pose(w_p * DT, R @ v_p * DT)  # its translation is along the axes it starts from
    out = motion.realisable_increment(delta, gain, previous, DT, v_max, w_max, a_max, eps_max)
    assert out.shape == (4, 4) and out.dtype == np.float64
    np.testing.assert_allclose(out[3], [0, 0, 0, 1])
    np.testing.assert_allclose(out[:3, :3].T @ out[:3, :3], np.eye(3), atol=1e-12)
    v0, w0, v, w = velocities(previous, out)
    np.testing.assert_allclose(v0, v_p, atol=1e-9)
    np.testing.assert_allclose(w0, w_p, atol=1e-9)
    tol = 1e-9
    for (o, d, prev, s_max, acc) in ((v, t_d, v0, v_max, a_max), (w, r_d, w0, w_max, eps_max)):
        assert np.linalg.norm(o) <= s_max * (1 + tol) + tol  # speed bound
        assert np.linalg.norm(o - prev) <= acc * DT * (1 + tol) + tol  # acceleration bound, as a vector
        dist = np.linalg.norm(d)
        # the velocity the law asks for: toward the target, gain * distance, braking-limited
        want = d / dist * min(s_max, gain * dist, _discrete_brake(dist, acc, DT)) if dist > 1e-12 else 0 * d
        if np.linalg.norm(want - prev) <= acc * DT:  # reachable within one period: reached
            np.testing.assert_allclose(o, want, atol=1e-9)
        else:  # else moved toward it by exactly acc * dt
            assert np.linalg.norm(o - prev) == pytest.approx(acc * DT, rel=1e-9)
            assert np.linalg.norm(o - want) < np.linalg.norm(prev - want)


def test_invalid_inputs_hold_and_no_target_brakes():
    delta = pose([0.1, 0, 0], [0.01, 0, 0])
    identity = np.eye(4)
    args = {"gain": 10.0, "dt": DT, "v_max": 0.2, "w_max": 1.0, "a_max": 1.0, "eps_max": 5.0}

    def inc(d, p, **kw):
        return motion.realisable_increment(d, kw["gain"], p, kw["dt"], kw["v_max"], kw["w_max"],
                                           kw["a_max"], kw["eps_max"])

    moving = pose([0, 0, 0], [0.1 * DT, 0, 0])  # 0.1 m/s along x
    for bad in (np.nan, np.inf):
        d = delta.copy()
        d[0, 3] = bad
        np.testing.assert_array_equal(inc(d, identity, **args), identity)  # no target, at rest
        braked = inc(d, moving, **args)  # no target, moving: one period's braking
        assert braked[0, 3] / DT == pytest.approx(0.1 - 1.0 * DT) and np.allclose(braked[:3, :3], np.eye(3))
        p = identity.copy()
        p[1, 1] = bad
        np.testing.assert_array_equal(inc(delta, p, **args), identity)  # the velocity is unknown
        for k in args:
            np.testing.assert_array_equal(inc(delta, identity, **{**args, k: bad}), identity)
    for k in ("dt", "a_max", "eps_max"):
        np.testing.assert_array_equal(inc(delta, identity, **{**args, k: 0.0}), identity)
    np.testing.assert_array_equal(inc(delta, identity, **{**args, "v_max": -1.0}), identity)
    np.testing.assert_array_equal(inc(np.eye(4), identity, **args), identity)
    np.testing.assert_array_equal(inc(None, identity, **args), identity)
    np.testing.assert_array_equal(inc(delta[:3], identity, **args), identity)
    assert not np.array_equal(inc(delta, identity, **args), identity)  # a valid one moves


@pytest.mark.parametrize(
    "goal_t, goal_r, v0",
    [
        ([0.10, 0.05, -0.02], [0.0, 0.0, 0.5], [0, 0, 0]),
        ([0.30, 0.0, 0.0], [0.3, -0.2, 0.1], [0, 0, 0]),
        ([0.001, 0.0, 0.0], [0.0, 0.0, 0.0], [0, 0, 0]),
        ([-0.05, 0.02, 0.0], [0.0, 0.0, 0.0], [0.15, 0.0, 0.0]),  # moving away from the goal at first
    ],
)
def test_bounded_motion_converges_in_near_minimum_time_without_overshoot(goal_t, goal_r, v0):
    v_max, w_max, a_max, eps_max = 0.2, 1.0, 1.0, 5.0
    start = pose([0.2, -0.1, 0.3], [0.5, 0.1, 0.6])
    goal = start @ pose(goal_r, goal_t)  # fixed target T[0 <- E_d]
    pose_c = start
    prev = pose([0, 0, 0], np.asarray(v0, float) * DT)
    d0 = np.linalg.norm(goal_t)
    a0 = np.linalg.norm(goal_r)
    dist_prev, ang_prev = math.inf, math.inf
    speeds, wspeeds = [np.linalg.norm(v0)], [0.0]
    n_steps = 0
    for n_steps in range(1, 5000):
        delta = np.linalg.inv(pose_c) @ goal
        inc = motion.realisable_increment(delta, UNBOUNDED_GAIN, prev, DT, v_max, w_max, a_max, eps_max)
        prev, pose_c = inc, pose_c @ inc  # ideal servo: the increment is executed exactly
        rem = np.linalg.inv(pose_c) @ goal
        dist = np.linalg.norm(rem[:3, 3])
        ang = np.linalg.norm(pin.log3(rem[:3, :3]))
        if not np.any(v0):
            # no overshoot: the origin stays on the segment towards the goal (world frame)
            to_goal = goal[:3, 3] - pose_c[:3, 3]
            start_to_goal = goal[:3, 3] - start[:3, 3]
            assert to_goal @ start_to_goal >= -1e-12
            assert dist <= dist_prev + 1e-12 or n_steps == 1
        assert ang <= ang_prev + 1e-12
        dist_prev, ang_prev = dist, ang
        speeds.append(np.linalg.norm(inc[:3, 3]) / DT)
        wspeeds.append(np.linalg.norm(pin.log3(inc[:3, :3])) / DT)
        if dist < 1e-10 and ang < 1e-10:
            break
    assert dist < 1e-10 and ang < 1e-10
    speeds, wspeeds = np.array(speeds), np.array(wspeeds)
    assert speeds.max() <= v_max + 1e-12 and wspeeds.max() <= w_max + 1e-12
    # speed changes of the planned profile stay within a*dt
    assert np.abs(np.diff(speeds)).max() <= a_max * DT * (1 + 1e-9)
    assert np.abs(np.diff(wspeeds)).max() <= eps_max * DT * (1 + 1e-9)
    # time close to the minimum-time trapezoid / triangle profile (plus reversing first)
    t_lin = d0 / v_max + v_max / a_max if d0 > v_max**2 / a_max else 2 * math.sqrt(d0 / a_max)
    t_ang = a0 / w_max + w_max / eps_max if a0 > w_max**2 / eps_max else 2 * math.sqrt(a0 / eps_max)
    t_rev = 2 * np.linalg.norm(v0) / a_max
    assert n_steps * DT <= 1.1 * max(t_lin + t_rev, t_ang) + 30 * DT


# ---------------------------------------------------------------------- workspace, joints, waypoints
BOX_MIN, BOX_MAX = np.array([0.55, -0.3, 0.45]), np.array([1.0, 0.3, 0.9])


@pytest.mark.parametrize("target", [(2.0, 0.0, 0.6), (0.8, -5.0, 0.6), (0.8, 0.0, -1.0), (0.9, 0.1, 0.7)])
def test_workspace_keeps_the_desired_position_in_the_box(target):
    desired = geometry.pose(*target, np.pi, 0, 0)
    inc = motion.limit_to_workspace(np.linalg.inv(DOWN) @ desired, DOWN, BOX_MIN, BOX_MAX,
                                    np.array([0, 0, -1.0]), 0.35)
    p = (DOWN @ inc)[:3, 3]
    assert np.all(p >= BOX_MIN - 1e-12) and np.all(p <= BOX_MAX + 1e-12)
    assert np.allclose(p, np.clip(target, BOX_MIN, BOX_MAX))


def test_workspace_keeps_the_approach_direction_in_the_cone():
    tilted = geometry.pose(0.8, 0.0, 0.6, np.pi - 1.0, 0, 0)  # 1 rad away from pointing down
    inc = motion.limit_to_workspace(np.linalg.inv(DOWN) @ tilted, DOWN, BOX_MIN, BOX_MAX, np.array([0, 0, -1.0]), 0.35)
    z = (DOWN @ inc)[:3, 2]
    assert z @ np.array([0, 0, -1.0]) >= np.cos(0.35) - 1e-9


def test_admissible_joints_rejects_non_finite_and_out_of_limit_commands():
    model = load_kinematic_model("irp6")
    mid = (model.lower + model.upper) / 2
    assert np.array_equal(motion.admissible_joints(model, mid), mid)
    assert motion.admissible_joints(model, None) is None
    assert motion.admissible_joints(model, np.full(6, np.nan)) is None
    assert motion.admissible_joints(model, model.upper + 0.1) is None


def test_waypoints_advance_only_when_reached():
    traj = (DOWN, geometry.pose(0.7, 0.1, 0.5, np.pi, 0, 0))
    assert geometry.next_waypoint(traj, 0, DOWN, 1e-4) == 1
    assert geometry.next_waypoint(traj, 1, DOWN, 1e-4) == 1  # the last one stays
    assert geometry.next_waypoint(traj, 0, traj[1], 1e-4) == 0
    assert np.array_equal(geometry.waypoint(traj, 7), traj[1])


def test_aligned_gives_the_reference_orientation():
    t = geometry.aligned(np.array([1.0, 2.0, 3.0]))
    assert np.allclose(t[:3, :3], np.eye(3)) and np.allclose(t[:3, 3], [1, 2, 3])
