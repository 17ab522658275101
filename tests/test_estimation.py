"""The operations of the predictive servos (runtime/ops/estimation.py, tracking.py and the two new
vision operations): the point filter follows a moving point without lag and forgets a lost one,
the radius comes out of the plane constraint, the feed-forward law moves with the target within
its bounds, and the candidate nearest the prediction wins over a larger one."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from easpec.runtime import se3
from easpec.runtime.ops import estimation as est
from easpec.runtime.ops import motion, vision
from easpec.runtime.values import FEATURE_LENGTH

DT, T = 0.002, 0.04  # the control subsystem's period, the camera's
_points = st.lists(st.floats(-2, 2), min_size=3, max_size=3).map(np.array)


def _run_filter(track, latency: float, alpha=0.4, beta=0.08, gamma=0.005, seconds=6.0, drop=()):
    """Step the filter at DT on measurements of ``track(t)`` taken every T and readable ``latency``
    later (as a spec does: the latency given is now - the measurement's origin); returns times
    and the estimate of the point at each step."""
    p, v, a, since, last = None, np.zeros(3), np.zeros(3), 0.0, -1
    times, estimates = [], []
    for i in range(int(seconds / DT)):
        now = i * DT
        k = math.floor((now - latency) / T + 1e-9)  # the latest frame readable now
        new = k >= 0 and k != last and k not in drop
        last = max(k, last)
        z = track(k * T) if new else None
        args = (p, v, a, z, new, since, DT, now - k * T, alpha, beta, gamma, 0.2)
        p, v, a = est.tracked_position(*args), est.tracked_velocity(*args), est.tracked_acceleration(*args)
        since = 0.0 if new else since + DT
        times.append(now + DT)
        estimates.append(p)
    return np.array(times), estimates


def test_the_filter_follows_a_constant_velocity_point_without_lag():
    vel = np.array([0.06, -0.02, 0.0])
    track = lambda t: np.array([0.8, 0.0, 0.35]) + vel * t  # noqa: E731
    times, p = _run_filter(track, latency=0.041, gamma=0.0)
    err = [np.linalg.norm(pi - track(t)) for t, pi in zip(times, p) if t > 3.0]
    assert max(err) < 1e-5  # the latency is compensated: the estimate is where the point is now
    # without compensation it would trail by the latency times the speed
    # the latency it is told matters: were it 0, the estimate would trail by 41 ms times the speed
    p_late, v_late, since = None, np.zeros(3), 0.0
    for i in range(int(4.0 / DT)):
        new = i % 20 == 0
        z = track(i * DT - 0.041) if new else None
        args = (p_late, v_late, np.zeros(3), z, new, since, DT, 0.0, 0.4, 0.08, 0.0, 0.2)
        p_late, v_late = est.tracked_position(*args), est.tracked_velocity(*args)
        since = 0.0 if new else since + DT
    assert np.linalg.norm(p_late - track(4.0)) == pytest.approx(0.041 * np.linalg.norm(vel), rel=1e-3)


def test_the_acceleration_term_follows_the_conveyor_s_sinusoid():
    w = 2 * math.pi * 0.1
    track = lambda t: np.array([0.8, 0.1 * (1 - math.cos(w * t)), 0.35])  # noqa: E731
    times, p = _run_filter(track, latency=0.041, seconds=12.0)
    err = max(np.linalg.norm(pi - track(t)) for t, pi in zip(times, p) if t > 4.0)
    times, p = _run_filter(track, latency=0.041, gamma=0.0, seconds=12.0)
    err_cv = max(np.linalg.norm(pi - track(t)) for t, pi in zip(times, p) if t > 4.0)
    assert err < 3e-4 and err_cv > 3 * err, (err, err_cv)  # constant velocity lags an accelerating point


def test_the_filter_coasts_over_a_dropped_frame_and_forgets_a_lost_point():
    track = lambda t: np.array([0.8, 0.05 * t, 0.35])  # noqa: E731
    times, p = _run_filter(track, latency=0.041, drop={50})  # one frame: coast on the estimate
    assert all(q is not None for t, q in zip(times, p) if t > 0.05)
    times, p = _run_filter(track, latency=0.041, drop=set(range(50, 60)))  # 0.4 s: longer than coast
    lost = [t for t, q in zip(times, p) if q is None and t > 1.0]
    assert lost and 2.0 + 0.2 < lost[0] < 2.0 + 0.3 and p[-1] is not None  # dropped, then restarted


def test_the_first_measurement_starts_at_rest_and_bad_values_are_no_measurement():
    z = np.array([1.0, 2.0, 3.0])
    args = (None, np.zeros(3), np.zeros(3), z, True, 0.0, DT, 0.04, 0.4, 0.08, 0.005, 0.2)
    assert np.array_equal(est.tracked_position(*args), z)
    assert not est.tracked_velocity(*args).any()
    bad = (None, np.zeros(3), np.zeros(3), np.array([np.nan, 0, 0]), True, 0.0, DT, 0.04, 0.4, 0.08, 0.005, 0.2)
    assert est.tracked_position(*bad) is None


def test_plane_scale_is_the_radius_ratio_that_puts_the_ball_on_the_plane():
    camera = se3.pose(se3.rpy(math.pi, 0.0, 0.0), (0.8, 0.0, 0.6))  # looking down from z = 0.6
    ball_0 = np.array([0.82, 0.01, 0.35])
    ball_c = se3.inverse(camera)[:3, :3] @ ball_0 + se3.inverse(camera)[:3, 3]
    # a receptor that assumed a radius 1.2 times too large sees the ball 1.2 times too far
    s = est.plane_scale(ball_c * 1.2, camera, 0.35)
    assert s == pytest.approx(1 / 1.2)
    assert est.plane_scale(ball_c, camera, 0.7) is None  # the plane behind the camera
    assert est.averaged(0.0, 0.03, True, 0.05) == 0.03  # none yet: the first sample
    assert est.averaged(0.03, 0.04, True, 0.1) == pytest.approx(0.031)
    assert est.averaged(0.03, 0.04, False, 0.1) == 0.03
    assert np.allclose(est.rescaled(ball_c, 2.0), 2 * ball_c)
    assert est.rescaled(ball_c, 0.0) is None  # no radius yet: no position


def _bounds(**kw):
    b = dict(gain=20.0, dt=DT, v_max=0.3, w_max=0.5, a_max=1.0, eps_max=2.0)
    b.update(kw)
    return b


def _previous(v: np.ndarray) -> np.ndarray:
    """The increment sent one period before: moving at ``v`` (in E_p), no rotation."""
    q = np.eye(4)
    q[:3, 3] = v * DT
    return q


def _law(delta, v, previous, b):
    return motion.tracking_increment(delta, v, b["gain"], previous, DT, b["v_max"], b["w_max"], b["a_max"],
                                     b["eps_max"])


def test_the_feed_forward_law_moves_with_the_target_at_zero_error():
    v = np.array([0.06, 0.0, 0.0])
    b = _bounds()
    out = _law(np.eye(4), v, _previous(v), b)
    assert np.allclose(out[:3, 3], v * DT)  # the proportional law alone would stop: no error, no motion
    # with an error, the law adds gain * error: here more than the acceleration bound allows at once
    delta = np.eye(4)
    delta[:3, 3] = (0.0, 0.002, 0.0)
    out = _law(delta, v, _previous(v), b)
    assert np.allclose(out[:3, 3] / DT, v + [0.0, b["a_max"] * DT, 0.0])
    # already moving toward it at v + gain * error: that is kept
    out = _law(delta, v, _previous(v + [0.0, 20 * 0.002, 0.0]), b)
    assert np.allclose(out[:3, 3] / DT, v + [0.0, 20 * 0.002, 0.0])


def test_the_feed_forward_law_is_bounded_against_the_increment_sent_last():
    b = _bounds()
    fast = np.array([1.0, 0.0, 0.0])  # beyond v_max, from rest
    out = _law(np.eye(4), fast, _previous(np.zeros(3)), b)
    assert np.linalg.norm(out[:3, 3]) / DT == pytest.approx(b["a_max"] * DT)  # the change per period
    out = _law(np.eye(4), fast, _previous(np.array([0.299, 0.0, 0.0])), b)
    assert np.linalg.norm(out[:3, 3]) / DT == pytest.approx(b["v_max"])
    # no target: brake from the commanded velocity within a_max
    out = _law(None, fast, _previous(np.array([0.299, 0.0, 0.0])), b)
    speed = np.linalg.norm(out[:3, 3]) / DT
    assert 0.299 - b["a_max"] * DT - 1e-9 <= speed < 0.299
    bad = _previous(np.zeros(3))
    bad[0, 3] = np.nan
    assert np.array_equal(_law(np.eye(4), fast, bad, b), np.eye(4))


def _disc_row(cx: float, cy: float, r: float) -> list[float]:
    row = [0.0] * FEATURE_LENGTH
    row[:5] = [cx, cy, 2 * r, 2 * r, math.pi * r * r]
    row[5] = vision.DISC_HU1
    return row


K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])


def test_the_candidate_nearest_the_prediction_wins_over_a_larger_one():
    ball, decoy = _disc_row(100, 120, 10), _disc_row(220, 120, 16)
    square = _disc_row(160, 60, 20)  # (as a disc otherwise)
    square[5] = 0.25  # hu1 of an elongated shape: not ball-like
    cands = vision.ball_candidates(np.array([ball, square, decoy]), K, 12, 0.5, 0.03)
    assert cands is not None and cands["F"].shape == (2, FEATURE_LENGTH)
    assert cands["F"][0][0] == 220  # largest first
    # not tracking: the largest, as select_ball
    assert vision.select_ball_near(cands, None, True, 40)[0] == 220
    # tracking: the prediction (projects to u = 160 + 300 * x / z) near the ball
    prediction = np.array([(102 - 160) / 300 * 0.25, 0.0, 0.25])
    assert vision.select_ball_near(cands, prediction, True, 40)[0] == 100
    far = np.array([0.0, -0.2, 0.25])  # nothing within the gate: none, the decoy does not capture it
    assert vision.select_ball_near(cands, far, True, 40) is None
    assert vision.select_ball_near(cands, prediction, False, 40) is None  # a value already used
    assert vision.ball_candidates(np.array([square]), K, 12, 0.5, 0.03) is None


@settings(max_examples=200, deadline=None)
@given(p=st.none() | _points, v=_points, a=_points, z=st.none() | _points, new=st.booleans(),
       since=st.floats(0, 0.5), latency=st.floats(0, 0.1),
       gains=st.tuples(st.floats(0, 1), st.floats(0, 1), st.floats(0, 0.1)))
def test_tracked_is_the_three_tracked_values_computed_once(p, v, a, z, new, since, latency, gains):
    """The filter's step as one record: bit for bit what tracked_position, tracked_velocity and
    tracked_acceleration give for the same state and measurement."""
    args = (p, v, a, z, new, since, DT, latency, *gains, 0.2)
    one = est.tracked(*args)
    position = est.tracked_position(*args)
    assert (one["position"] is None) == (position is None)
    if position is not None:
        assert np.array_equal(one["position"], position)
    assert np.array_equal(one["velocity"], est.tracked_velocity(*args))
    assert np.array_equal(one["acceleration"], est.tracked_acceleration(*args))
