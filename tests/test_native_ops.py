"""The C++ operations (native/include/easpec/ops.hpp) against their Python twins, on drawn inputs.

Each test says what it asserts: BITS (np.array_equal, NaN equal to NaN: the same sequence of IEEE
operations; for the ops with numpy products this holds when the module calls numpy's own BLAS and
scipy's dgesv, which it does whenever it finds them, see easpec.native.blas()) or 1e-12 (the
arithmetic differs: Eigen's SVD for LAPACK's, or the plain loops a C++ host without BLAS gets), and
always the same None-ness and the same exception. The module is skipped, with the build's reason,
where the native module cannot be built (no compiler, no headers)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_WORLD
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import easpec.native as native
from easpec.native import build, linalg

if not native.available():
    pytest.skip(native.why_unavailable(), allow_module_level=True)

from easpec.runtime import primitives, se3  # noqa: E402
from easpec.runtime.ops import conditions, geometry, kinematics, motion  # noqa: E402
from easpec.runtime.world.scene import SceneOptions, World  # noqa: E402

N = native.load()
#: with numpy's BLAS and scipy's dgesv the ops with products are bit-identical, else within 1e-12
WIRED = N.blas_backend() == "blas"
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
NAN, INF = math.nan, math.inf


@pytest.fixture(scope="module")
def arm():
    """The paper's arm (spec/a1.spec loads it as "irp6"), in Python and in C++."""
    World(SceneOptions(), PAPER_WORLD)
    model = kinematics.load_kinematic_model("irp6")
    return model, native.kinematic_model(model)


def bits(a, b) -> bool:
    """The same None-ness and, for values, the same bits (NaN equal to NaN)."""
    if a is None or b is None:
        return a is None and b is None
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


def close(a, b, tol: float = 1e-12) -> bool:
    """The same None-ness and values within ``tol`` (NaN where the other has NaN)."""
    if a is None or b is None:
        return a is None and b is None
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and np.allclose(a, b, rtol=0.0, atol=tol, equal_nan=True)


def products(a, b) -> bool:
    """BITS with numpy's BLAS wired in, else 1e-12."""
    return bits(a, b) if WIRED else close(a, b)


def outcome(f, *args):
    """("ok", value) or ("raises", the kind of Python error): twins raise where the other does."""
    try:
        return "ok", f(*args)
    except ZeroDivisionError:
        return "raises", ZeroDivisionError
    except OverflowError:
        return "raises", OverflowError
    except ValueError:
        return "raises", ValueError


def same_outcome(py, cpp, equal=bits) -> bool:
    return py[0] == cpp[0] and (equal(py[1], cpp[1]) if py[0] == "ok" else py[1] is cpp[1])


# ---------------------------------------------------------------------- strategies
unit = st.floats(-1.0, 1.0)
odd = st.sampled_from([NAN, INF, -INF, 0.0, -0.0, 1e300, -1e-300])


def vec(n: int, scale: float = 1.0, bad: bool = True):
    """n floats in [-scale, scale], sometimes with a NaN, an infinity or an extreme entry."""
    good = arrays(np.float64, n, elements=unit).map(lambda a: a * scale)
    if not bad:
        return good
    return st.one_of(good, good, good, st.tuples(good, st.integers(0, n - 1), odd).map(_poke))


def _poke(args):
    a, i, v = args
    a = a.copy()
    a.flat[i] = v
    return a


def pose(rot: float = math.pi, trans: float = 1.0):
    """A rigid pose: rotation vector up to ``rot`` rad, translation up to ``trans`` m."""
    return st.tuples(vec(3, rot, bad=False), vec(3, trans, bad=False)).map(lambda rt: se3.pose(se3.exp3(rt[0]), rt[1]))


def maybe_bad(poses):
    """Poses with, now and then, a non-finite entry."""
    return st.one_of(poses, poses, poses, st.tuples(poses, st.integers(0, 15), odd).map(_poke))


def joints(model, slack: float = 0.0):
    """Joint vectors across the limits (``slack``: fractions of the range beyond them)."""
    lo, hi = model.lower, model.upper
    return arrays(np.float64, model.nq, elements=st.floats(-slack, 1.0 + slack)).map(lambda u: lo + u * (hi - lo))


# ---------------------------------------------------------------------- the model crossing over
def test_model_crosses_exactly(arm):
    """The C++ model is the Python one: the same archive written back, frame, limits; one per model."""
    model, cpp = arm
    assert cpp.archive() == model.model.saveToString()
    assert (cpp.frame_id, cpp.nq) == (model.frame_id, model.nq)
    assert bits(cpp.lower, model.lower) and bits(cpp.upper, model.upper)
    assert native.kinematic_model(model) is cpp
    with pytest.raises(ValueError, match="archive"):
        N.KinematicModel("not an archive", "E")
    with pytest.raises(ValueError, match="no frame"):
        N.KinematicModel(model.model.saveToString(), "no_such_frame")


# ---------------------------------------------------------------------- kinematics.py
@SETTINGS
@given(m=vec(6, 10.0), gear=vec(6, 100.0), offset=vec(6, 3.0))
def test_motors_joints(m, gear, offset):
    """BITS: motors_to_joints and joints_to_motors, a subtraction and a division, a product and a sum
    per entry (NaN, infinities and a zero gear included)."""
    with np.errstate(all="ignore"):
        assert bits(kinematics.motors_to_joints(m, gear, offset), N.motors_to_joints(m, gear, offset))
        assert bits(kinematics.joints_to_motors(m, gear, offset), N.joints_to_motors(m, gear, offset))


@SETTINGS
@given(data=st.data())
def test_forward_kinematics(arm, data):
    """BITS: forward_kinematics within and beyond the limits, NaN entries included (both call
    Pinocchio's forwardKinematics and updateFramePlacement)."""
    model, cpp = arm
    q = data.draw(st.one_of(joints(model, 0.5), vec(6, 10.0)))
    with np.errstate(all="ignore"):
        assert bits(kinematics.forward_kinematics(model, q), N.forward_kinematics(cpp, q))
    with pytest.raises(ValueError, match="joint positions"):
        N.forward_kinematics(cpp, np.zeros(5))


def _near_target(model, q, move, scale):
    """forward_kinematics(q) moved by a pose (rotation vector and translation ``move``, times ``scale``)."""
    return kinematics.forward_kinematics(model, q) @ se3.pose(se3.exp3(move[:3] * scale), move[3:] * scale)


@SETTINGS
@given(data=st.data(), scale=st.sampled_from([1e-4, 0.01, 0.1, 0.5]))
def test_inverse_kinematics_near_the_workspace(arm, data, scale):
    """BITS (numpy's BLAS wired in; else 1e-12): inverse_kinematics toward forward_kinematics of drawn
    joints moved by up to ``scale`` (a control period's increment up to unreachable), from Θ_p within
    or beyond the limits: the same joints or the same None, after the same iterations."""
    model, cpp = arm
    q = data.draw(joints(model, 0.0))
    target = _near_target(model, q, data.draw(vec(6, 1.0, bad=False)), scale)
    theta_p = q + data.draw(vec(6, 0.3, bad=False)) * data.draw(st.sampled_from([0.0, 0.1, 1.0]))
    theta_p = np.clip(theta_p, model.lower - 0.2, model.upper + 0.2)
    assert products(kinematics.inverse_kinematics(model, target, theta_p), N.inverse_kinematics(cpp, target, theta_p))


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(["entry", "row", "scale", "reflect", "theta_p", "svd"]))
def test_inverse_kinematics_bad_input(arm, seed, kind):
    """BITS: non-finite, non-rigid (scaled, reflected, last row off) targets and a non-finite Θ_p give
    None in both; 1e-12 for a rotation off by 1e-9 (the SVD branch of _rigid: numpy's LAPACK gesdd
    against Eigen's Jacobi SVD)."""
    model, cpp = arm
    rng = np.random.default_rng(seed)
    q = model.lower + rng.uniform(size=model.nq) * (model.upper - model.lower)
    target = _near_target(model, q, rng.normal(size=6), 0.01)
    theta_p = q.copy()
    if kind == "entry":
        target[rng.integers(0, 3), rng.integers(0, 4)] = rng.choice([NAN, INF, -INF])
    elif kind == "row":
        target[3, rng.integers(0, 4)] += rng.choice([1e-8, -1e-3])
    elif kind == "scale":
        target[:3, :3] *= 1.0 + rng.choice([1e-5, -1e-3])
    elif kind == "reflect":
        target[:3, 0] *= -1.0
    elif kind == "theta_p":
        theta_p[rng.integers(0, model.nq)] = rng.choice([NAN, INF])
    else:  # a reachable pose, its rotation off by 1e-9: the nearest rotation by SVD
        target = kinematics.forward_kinematics(model, q) + np.pad(1e-9 * rng.normal(size=(3, 3)), (0, 1))
    py, cpp_q = kinematics.inverse_kinematics(model, target, theta_p), N.inverse_kinematics(cpp, target, theta_p)
    if kind == "svd":
        assert py is not None and close(py, cpp_q)
    else:
        assert py is None and cpp_q is None
    with pytest.raises(ValueError, match="joint positions"):
        N.inverse_kinematics(cpp, target, np.zeros(3))


@SETTINGS
@given(T=maybe_bad(pose()), noise=st.sampled_from([0.0, 1e-14, 1e-9, 1e-7, 1e-5]), seed=st.integers(0, 99))
def test_rigid(T, noise, seed):
    """BITS for a rotation within 1e-12 of orthonormal (one Newton step of the polar decomposition on
    floats), the translation, and the None of a non-rigid or non-finite T; 1e-12 beyond (the SVD
    branch: numpy's LAPACK gesdd against Eigen's Jacobi SVD)."""
    T = T.copy()
    T[:3, :3] += noise * np.random.default_rng(seed).normal(size=(3, 3))
    py, cpp = kinematics._rigid(T), N.rigid(T)
    if py is None or cpp is None:
        assert py is None and cpp is None
        return
    assert bits(py[1], cpp[1])
    R = T[:3, :3]
    svd = float(np.abs(R.T @ R - np.eye(3)).max()) > 1e-12  # _rigid's branch
    assert (close if svd else bits)(py[0], cpp[0])


# ---------------------------------------------------------------------- motion.py
bound = st.one_of(st.floats(0.0, 5.0), st.sampled_from([0.0, -1.0, NAN, INF]))


@SETTINGS
@given(delta=st.one_of(st.none(), maybe_bad(pose(0.5, 0.2))), previous=maybe_bad(pose(0.05, 0.01)),
       gain=st.one_of(st.floats(0.0, 20.0), st.sampled_from([-1.0, NAN])),
       dt=st.one_of(st.floats(1e-4, 0.1), st.sampled_from([0.0, -0.01, INF])),
       v_max=bound, w_max=bound, a_max=bound, eps_max=bound)
@example(delta=se3.pose(np.eye(3), [0.1, 0.0, 0.0]), previous=np.eye(4), gain=1.0, dt=1.0, v_max=1.0, w_max=1.0,
         a_max=1e200, eps_max=1.0)
@example(delta=se3.pose(se3.exp3(np.array([0.0, 0.0, 3.0])), [0, 0, 0]), previous=np.eye(4), gain=1.0, dt=0.01,
         v_max=1.0, w_max=1.0, a_max=1.0, eps_max=1.0)
def test_realisable_increment(delta, previous, gain, dt, v_max, w_max, a_max, eps_max):
    """BITS: realisable_increment (log3_floats, the servo law, _toward, exp3_floats on floats) for
    targets, none and non-finite ones, previous increments, good and bad bounds; the same Python
    error where the twin raises one (an overflowing (a_max dt)**2)."""
    args = (delta, gain, previous, dt, v_max, w_max, a_max, eps_max)
    assert same_outcome(outcome(motion.realisable_increment, *args), outcome(N.realisable_increment, *args))


workspace = dict(box_min=np.array([-0.6, -0.6, 0.0]), box_max=np.array([0.6, 0.6, 1.0]))


@SETTINGS
@given(increment=maybe_bad(pose(1.5, 0.3)), pose_c=pose(math.pi, 0.5),
       axis=st.one_of(vec(3, 1.0, bad=False), st.just(np.array([0.0, 0.0, -1.0])), st.just(np.zeros(3))),
       angle=st.one_of(st.floats(0.0, math.pi), st.sampled_from([INF, NAN])))
def test_limit_to_workspace(increment, pose_c, axis, angle):
    """BITS (numpy's BLAS wired in; else 1e-12): limit_to_workspace inside the cone (floats), outside
    it with the current orientation inside or not (numpy products, se3.align), non-finite
    increments; ZeroDivisionError for a zero axis and ValueError for an infinite angle in both."""
    args = (increment, pose_c, workspace["box_min"], workspace["box_max"], axis, angle)
    with np.errstate(all="ignore"):
        assert same_outcome(outcome(motion.limit_to_workspace, *args), outcome(N.limit_to_workspace, *args),
                            equal=products)


def test_limit_to_workspace_branches():
    """BITS (numpy's BLAS wired in; else 1e-12), one case per branch: within the cone, the current
    orientation kept, the boundary reached by se3.align (the axis opposite the cone's: perp's
    fallback), and align's half turn (a zero half-angle toward the opposite axis)."""
    down = np.array([0.0, 0.0, -1.0])
    tilt = se3.pose(se3.exp3(np.array([0.3, 0.0, 0.0])), [0.1, 0.0, 0.2])
    flip = se3.pose(se3.exp3(np.array([math.pi, 0.0, 0.0])), [0.0, 0.0, 0.5])
    cases = [(tilt, flip, 0.5), (tilt, flip, 0.2), (flip, tilt, 0.2), (np.eye(4), np.eye(4), 0.1),
             (np.eye(4), np.eye(4), 0.0)]
    for increment, pose_c, angle in cases:
        args = (increment, pose_c, workspace["box_min"], workspace["box_max"], down, angle)
        assert products(motion.limit_to_workspace(*args), N.limit_to_workspace(*args))


@SETTINGS
@given(data=st.data())
def test_admissible_joints_and_limits(arm, data):
    """BITS / the same bool: admissible_joints (None for none, non-finite, outside the limits by more
    than 1e-9) and within_joint_limits, across and beyond the limits, at their edges."""
    model, cpp = arm
    edge = data.draw(st.sampled_from([0.0, 1e-9, 2e-9, -2e-9]))
    q = data.draw(st.one_of(joints(model, 0.3), vec(6, 3.0), st.just(model.upper + edge),
                            st.just(model.lower - edge)))
    theta = data.draw(st.one_of(st.just(q), st.none()))
    assert bits(motion.admissible_joints(model, theta), N.admissible_joints(cpp, theta))
    assert conditions.within_joint_limits(model, q) == N.within_joint_limits(cpp, q)
    assert motion.admissible_joints(model, np.zeros(3)) is None and N.admissible_joints(cpp, np.zeros(3)) is None


# ---------------------------------------------------------------------- conditions.py, geometry.py
@SETTINGS
@given(t=maybe_bad(pose(math.pi, 10.0)), v=st.one_of(vec(3, 1e3), vec(20, 1.0), vec(1, 1.0)),
       held=st.floats(0.0, 100.0), dt=st.floats(0.0, 0.1), cond=st.booleans())
def test_conditions(t, v, held, dt, cond):
    """BITS: translation_norm and rotation_norm (CPython's math.hypot, Pinocchio's log3), finite (poses,
    vectors of 1, 3 and 20 entries), finite_transform, in_front (positions, behind, at and in front of
    the camera, non-finite ones), held_for, aligned."""
    assert bits(conditions.translation_norm(t), N.translation_norm(t))
    assert bits(conditions.rotation_norm(t), N.rotation_norm(t))
    assert conditions.finite(t) == N.finite(t) and conditions.finite(v) == N.finite(v)
    assert conditions.finite_transform(t) == N.finite_transform(t)
    if v.shape == (3,):
        assert conditions.in_front(v) == N.in_front(v)
    assert bits(conditions.held_for(cond, held, dt), N.held_for(cond, held, dt))
    if v.shape == (3,):
        assert bits(geometry.aligned(v), N.aligned(v))


@SETTINGS
@given(x=st.floats(allow_nan=True, allow_infinity=True), y=st.floats(), z=st.floats(),
       scale=st.sampled_from([1.0, 1e-310, 1e300]))
def test_hypot(x, y, z, scale):
    """BITS: math.hypot(x, y, z), this CPython's vector_norm ported (3.11's and 3.12's differ now and
    then in the last bit, and for subnormal values, which are drawn here as huge ones are)."""
    args = (x * scale, y, z * scale)
    assert bits(math.hypot(*args), N.hypot(*args))


# ---------------------------------------------------------------------- primitives.py, se3.py
@SETTINGS
@given(a=maybe_bad(pose(math.pi, 2.0)), b=maybe_bad(pose(math.pi, 2.0)), p=vec(3, 2.0))
def test_primitives(a, b, p):
    """BITS (numpy's BLAS wired in; else 1e-12): compose (a @ b), inverse (-r.T @ t) and
    transform_point (R p + t): the same BLAS calls numpy makes for C-ordered arrays."""
    with np.errstate(all="ignore"):
        assert products(primitives.compose(a, b), N.compose(a, b))
        assert products(primitives.inverse(a), N.inverse(a))
        assert products(primitives.transform_point(a, p), N.transform_point(a, p))
        assert bits(se3.inverse(a), N.se3_inverse(a))


rotvec = st.one_of(vec(3, math.pi, bad=False), vec(3, 1e-5, bad=False), vec(3, 1e-9, bad=False),
                   vec(3, 1.0, bad=False).map(lambda v: v / max(np.linalg.norm(v), 1e-300) * (math.pi - 1e-7)))


@SETTINGS
@given(w=rotvec, noise=st.sampled_from([0.0, 1e-12]), b=vec(3, 1.0, bad=False))
def test_se3(w, noise, b):
    """BITS: log3_floats (its Pinocchio branch near a half turn, its series near zero), exp3_floats
    (series below 1e-4 rad), rotation_angle, align (a half turn for opposite vectors)."""
    R = se3.exp3(w) + noise
    assert bits(se3.log3_floats(*R.ravel().tolist()), N.log3_floats(*R.ravel().tolist()))
    assert bits(se3.exp3_floats(*w.tolist()), N.exp3_floats(*w.tolist()))
    assert bits(se3.rotation_angle(R), N.rotation_angle(R))
    a = R[:, 2].copy()
    for target in (b / max(np.linalg.norm(b), 1e-300), -a, a):
        assert bits(se3.align(a, target), N.align(a, target))


def test_python_errors():
    """The same Python errors: ZeroDivisionError (a zero approach axis), ValueError (math.cos of an
    infinite cone angle), OverflowError ((a_max dt)**2 past the largest float)."""
    args = (np.eye(4), np.eye(4), workspace["box_min"], workspace["box_max"])
    for f in (motion.limit_to_workspace, N.limit_to_workspace):
        with pytest.raises(ZeroDivisionError):
            f(*args, np.zeros(3), 0.5)
        with pytest.raises(ValueError):
            f(*args, np.array([0.0, 0.0, 1.0]), INF)
    delta = se3.pose(np.eye(3), [0.1, 0.0, 0.0])
    for f in (motion.realisable_increment, N.realisable_increment):
        with pytest.raises(OverflowError):
            f(delta, 1.0, np.eye(4), 1.0, 1.0, 1.0, 1e200, 1.0)


# ---------------------------------------------------------------------- without numpy's BLAS
def test_plain_loops_within_1e_12(arm):
    """1e-12: with the plain loops and Eigen's LU (a C++ host without numpy's BLAS) the ops with
    products agree to rounding, with the same None-ness."""
    model, cpp = arm
    rng = np.random.default_rng(7)
    N.reset_blas()
    try:
        assert N.blas_backend() == "plain"
        for _ in range(200):
            q = model.lower + rng.uniform(size=model.nq) * (model.upper - model.lower)
            target = _near_target(model, q, rng.normal(size=6), 0.1)
            assert close(kinematics.inverse_kinematics(model, target, q), N.inverse_kinematics(cpp, target, q))
            a, b = target, se3.pose(se3.exp3(rng.normal(size=3)), rng.normal(size=3))
            assert close(primitives.compose(a, b), N.compose(a, b))
            args = (b, a, workspace["box_min"], workspace["box_max"], rng.normal(size=3), 0.4)
            assert close(motion.limit_to_workspace(*args), N.limit_to_workspace(*args))
    finally:
        linalg.wire(N)
    assert N.blas_backend() == ("blas" if WIRED else "plain")


# ---------------------------------------------------------------------- the build
def test_missing_compiler_gives_one_clear_message(monkeypatch, tmp_path):
    """EASPEC_CXX naming no compiler: one BuildError naming what to install, before any cache look-up;
    the same for a missing package (nanobind)."""
    monkeypatch.setenv("EASPEC_CXX", "/nonexistent")
    monkeypatch.setenv("EASPEC_NATIVE_CACHE", str(tmp_path))
    with pytest.raises(build.BuildError) as info:
        build.build()
    message = str(info.value)
    assert "EASPEC_CXX=/nonexistent" in message and "install g++" in message
    assert "\n" not in message and not any(tmp_path.iterdir())
    monkeypatch.delenv("EASPEC_CXX")
    real = build._package_dir
    monkeypatch.setattr(build, "_package_dir", lambda name: None if name == "nanobind" else real(name))
    with pytest.raises(build.BuildError, match=r"nanobind is not installed: pip install 'easpec\[native\]'"):
        build.build()


def test_cache_is_by_content(monkeypatch, tmp_path):
    """The loaded module is the cache entry of these sources, compiler, flags and ABI; a change of a
    flag or of a source's bytes is another entry; EASPEC_NATIVE_CACHE moves the cache."""
    tc = build.toolchain()
    keys = build.keys(tc)
    assert Path(N.__file__).parent.name == keys["module"]
    with monkeypatch.context() as m:
        m.setattr(build, "FLAGS", build.FLAGS + ("-DEXTRA",))
        assert all(build.keys(tc)[k] != keys[k] for k in keys)
    with monkeypatch.context() as m:
        m.setattr(build, "_sources", lambda names: [b"changed"])
        changed = build.keys(tc)
        assert changed["bindings"] != keys["bindings"] and changed["nanobind"] == keys["nanobind"]
    monkeypatch.setenv("EASPEC_NATIVE_CACHE", str(tmp_path))
    assert build.cache_root() == tmp_path


# ---------------------------------------------------------------------- issue 23: the ops the other steps call
from easpec.runtime.ops import estimation, scalar, vision  # noqa: E402
from easpec.runtime.values import Record  # noqa: E402


def _same_tuple(py, cpp) -> bool:
    return py[0] == cpp[0] and (all(bits(a, b) for a, b in zip(py[1], cpp[1])) if py[0] == "ok" else py[1] is cpp[1])


@SETTINGS
@given(delta=st.one_of(st.none(), maybe_bad(pose(0.5, 0.2))), velocity=st.one_of(st.none(), vec(3, 0.5)),
       previous=maybe_bad(pose(0.05, 0.01)), gain=st.one_of(st.floats(0.0, 40.0), st.sampled_from([-1.0, NAN])),
       dt=st.one_of(st.floats(1e-4, 0.1), st.sampled_from([0.0, INF])), v_max=bound, w_max=bound, a_max=bound,
       eps_max=bound)
def test_tracking_increment(delta, velocity, previous, gain, dt, v_max, w_max, a_max, eps_max):
    """BITS: tracking_increment (the feed-forward branch of _bounded_increment, on Python floats)
    with and without a velocity, non-finite ones, bad bounds; the same error where Python raises."""
    args = (delta, velocity, gain, previous, dt, v_max, w_max, a_max, eps_max)
    assert same_outcome(outcome(motion.tracking_increment, *args), outcome(N.tracking_increment, *args))


@SETTINGS
@given(increment=maybe_bad(pose(1.0, 0.3)), pose_c=maybe_bad(pose(math.pi, 1.0)), velocity=vec(3, 0.5),
       time=st.one_of(st.floats(-1.0, 1.0), st.sampled_from([NAN, INF])))
def test_lead(increment, pose_c, velocity, time):
    """BITS (numpy's dgemv on pose_c[:3, :3].T wired in; else 1e-12): lead."""
    with np.errstate(all="ignore"):
        assert products(motion.lead(increment, pose_c, velocity, time), N.lead(increment, pose_c, velocity, time))


@SETTINGS
@given(t=maybe_bad(pose(math.pi, 2.0)), v=vec(3, 2.0))
def test_rotate(t, v):
    """BITS (numpy's dgemv wired in): primitives.rotate, T * V."""
    with np.errstate(all="ignore"):
        assert products(primitives.rotate(t, v), N.rotate(t, v))


@SETTINGS
@given(data=st.data(), n=st.integers(0, 4), tolerance=st.sampled_from([5e-5, 1e-3, 0.1, 10.0, NAN]),
       k=st.integers(-2, 5), noise=st.sampled_from([0.0, 1e-6, 1e-4, 1e-2]))
def test_waypoints(data, n, tolerance, k, noise):
    """BITS: waypoint and next_waypoint (np.linalg.norm: ddot; the rotation error: numpy's dgemm on
    the two views, se3.rotation_angle) near and away from the waypoint; IndexError for no waypoint;
    length (empty trajectories too)."""
    trajectory = tuple(data.draw(pose(math.pi, 1.0)) for _ in range(n))
    if n:
        base = trajectory[min(max(k, 0), n - 1)]
        pose_c = base @ se3.pose(se3.exp3(data.draw(vec(3, noise, bad=False))), data.draw(vec(3, noise, bad=False)))
    else:
        pose_c = data.draw(pose())
    assert conditions.length(trajectory) == N.length(trajectory)
    for f, g in ((geometry.waypoint, N.waypoint),):
        py, cpp = outcome_any(f, trajectory, k), outcome_any(g, trajectory, k)
        assert py[0] == cpp[0] and (bits(py[1], cpp[1]) if py[0] == "ok" else py[1] is cpp[1])
    py = outcome_any(geometry.next_waypoint, trajectory, k, pose_c, tolerance)
    cpp = outcome_any(N.next_waypoint, trajectory, k, pose_c, tolerance)
    assert py[0] == cpp[0] and (type(py[1]) is type(cpp[1]) and py[1] == cpp[1] if py[0] == "ok" else py[1] is cpp[1])


def outcome_any(f, *args):
    """outcome() with IndexError too."""
    try:
        return "ok", f(*args)
    except IndexError:
        return "raises", IndexError
    except (ZeroDivisionError, OverflowError, ValueError) as exc:
        return "raises", type(exc)


@SETTINGS
@given(p=st.one_of(st.none(), vec(3, 2.0)), v=vec(3, 1.0), a=vec(3, 1.0), z=st.one_of(st.none(), vec(3, 2.0)),
       new=st.booleans(), since=st.one_of(st.floats(0.0, 0.5), st.sampled_from([INF, NAN, -0.002])),
       dt=st.sampled_from([0.002, 0.04, 0.0]), latency=st.floats(0.0, 0.2), alpha=st.floats(0.0, 1.0),
       beta=st.floats(0.0, 0.5), gamma=st.floats(0.0, 0.1), coast=st.sampled_from([0.2, 0.0, INF]))
def test_tracked_estimate(p, v, a, z, new, since, dt, latency, alpha, beta, gamma, coast):
    """BITS: tracked_position, tracked_velocity, tracked_acceleration (the alpha-beta-gamma step on
    numpy's elementwise float64 arithmetic) for first, new, old and non-finite measurements, and
    tracked, their record computed once; the same ZeroDivisionError for an interval whose square
    underflows."""
    args = (p, v, a, z, new, since, dt, latency, alpha, beta, gamma, coast)
    def fields(x, y) -> bool:
        return len(x) == len(y) and all(bits(i, j) for i, j in zip(x, y))

    for f, g, equal in ((estimation.tracked_position, N.tracked_position, bits),
                        (estimation.tracked_velocity, N.tracked_velocity, bits),
                        (estimation.tracked_acceleration, N.tracked_acceleration, bits),
                        (lambda *xs: tuple(estimation.tracked(*xs).values()), N.tracked, fields)):
        with np.errstate(all="ignore"):
            assert same_outcome(outcome(f, *args), outcome(g, *args), equal), f


@example(p=np.zeros(3), v=np.zeros(3), a=np.zeros(3), z=np.zeros(3), new=True, since=2.225073858507203e-309, dt=0.0,
         latency=0.0, alpha=0.0, beta=0.0, gamma=0.0, coast=0.2)
@given(p=st.none(), v=vec(3), a=vec(3), z=st.none(), new=st.just(False), since=st.just(0.0), dt=st.just(0.0),
       latency=st.just(0.0), alpha=st.just(0.0), beta=st.just(0.0), gamma=st.just(0.0), coast=st.just(0.0))
def test_tracked_estimate_underflowing_interval(p, v, a, z, new, since, dt, latency, alpha, beta, gamma, coast):
    """The drawn case Hypothesis found: (since + dt)**2 underflows to 0, ZeroDivisionError in both."""
    test_tracked_estimate.hypothesis.inner_test(p, v, a, z, new, since, dt, latency, alpha, beta, gamma, coast)


@SETTINGS
@given(p=st.one_of(st.none(), vec(3, 2.0)), camera=st.one_of(st.none(), maybe_bad(pose(math.pi, 2.0))),
       height=st.floats(-1.0, 2.0), mean=st.one_of(st.floats(-0.1, 0.1), st.sampled_from([0.0, NAN])),
       sample=st.one_of(st.none(), st.floats(0.0, 0.1), st.sampled_from([NAN, INF])), new=st.booleans(),
       weight=st.floats(0.0, 1.0), s=st.one_of(st.floats(-1.0, 3.0), st.sampled_from([NAN, INF, 0.0])))
def test_scale_estimates(p, camera, height, mean, sample, new, weight, s):
    """BITS: plane_scale (numpy's ddot of T[2, :3] and p), averaged, rescaled."""
    assert bits(estimation.plane_scale(p, camera, height), N.plane_scale(p, camera, height))
    py, cpp = estimation.averaged(mean, sample, new, weight), N.averaged(mean, sample, new, weight)
    assert type(py) is type(cpp) and bits(py, cpp)
    if p is not None:
        assert bits(estimation.rescaled(p, s), N.rescaled(p, s))


def _features(draw, n: int, image: float = 640.0):
    rows = []
    for _ in range(n):
        row = np.zeros(12)
        row[0], row[1] = draw(st.floats(-50.0, image + 50)), draw(st.floats(-50.0, image * 0.75 + 50))
        row[2] = row[3] = draw(st.floats(1.0, 80.0))
        row[4] = draw(st.one_of(st.floats(0.0, 5000.0), st.sampled_from([0.0, -1.0, NAN])))
        row[5] = draw(st.floats(0.15, 0.17))
        rows.append(row)
    return np.array(rows).reshape(n, 12)


def _camera(draw):
    f = draw(st.floats(100.0, 1500.0))
    K = np.array([[f, draw(st.sampled_from([0.0, 0.5])), 320.0], [0.0, f * draw(st.floats(0.9, 1.1)), 240.0],
                  [0.0, 0.0, draw(st.sampled_from([1.0, 1.0, 2.0, 1e-200, 0.0]))]])
    if draw(st.integers(0, 9)) == 0:
        K[draw(st.integers(0, 2)), draw(st.integers(0, 2))] = draw(odd)
    return K


@SETTINGS
@given(data=st.data(), n=st.integers(0, 5), new=st.booleans(), gate=st.sampled_from([40.0, 1e6, 0.0]))
def test_select_ball_near(data, n, new, gate):
    """BITS: select_ball_near (numpy's dgemv of K and the prediction, np.hypot, np.argmin) with and
    without a prediction, behind the camera, non-finite and bad camera matrices."""
    F, K = _features(data.draw, n), _camera(data.draw)
    prediction = data.draw(st.one_of(st.none(), vec(3, 1.0), st.just(np.array([0.05, -0.02, 1.2]))))
    py = outcome_any(vision.select_ball_near, Record(F=F, K=K), prediction, new, gate)
    cpp = outcome_any(N.select_ball_near, F, K, prediction, new, gate)
    assert py[0] == cpp[0] and (bits(py[1], cpp[1]) if py[0] == "ok" else py[1] is cpp[1])


@SETTINGS
@given(data=st.data(), radius=st.sampled_from([1.0, 0.03, 0, -1.0, NAN]),
       plane=st.one_of(st.just(np.zeros(4)), vec(4, 1.0), st.just(np.array([0.0, -0.34, -0.94, -1.2]))))
def test_ball_position(data, radius, plane):
    """BITS (numpy's dgesv and ddot wired in; else 1e-12): ball_position, both methods (the sphere's
    axis: CPython's atan, asin, log, log1p, pow, hypot; np.linalg.solve's dgesv), no_plane; the
    same ValueError for a bad camera matrix."""
    feature, K = _features(data.draw, 1)[0], _camera(data.draw)
    py = outcome_any(vision.ball_position, feature, K, radius, plane)
    cpp = outcome_any(N.ball_position, feature, K, radius, plane)
    assert py[0] == cpp[0] and (products(py[1], cpp[1]) if py[0] == "ok" else py[1] is cpp[1]), (py, cpp)
    assert bits(vision.no_plane(), N.no_plane())


@SETTINGS
@given(x=st.one_of(st.floats(-1e6, 1e6), st.sampled_from([NAN, INF])), v=vec(4, 3.0), k=st.integers(-5, 5),
       y=st.floats(allow_nan=True, allow_infinity=True))
def test_scalar_and_records(x, v, k, y):
    """BITS: scalar.cos, sin (math's; ValueError for an infinity), component (IndexError out of
    range), math.hypot of two; moving_point's fields."""
    for f, g in ((scalar.cos, N.cos), (scalar.sin, N.sin)):
        assert same_outcome(outcome(f, x), outcome(g, x))
    py, cpp = outcome_any(scalar.component, v, k), outcome_any(N.component, v, k)
    assert py[0] == cpp[0] and (bits(py[1], cpp[1]) if py[0] == "ok" else py[1] is cpp[1])
    assert bits(math.hypot(x, y), N.hypot2(x, y))
    r = geometry.moving_point(v[:3], v[1:])
    assert all(bits(a, b) for a, b in zip((r.position, r.velocity), N.moving_point(v[:3], v[1:])))
