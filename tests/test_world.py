"""Tests of the simulated world (the paper's MJCF spec/irp6.xml + easpec.runtime.world.scene): model
loading in MuJoCo and Pinocchio, drives (encoders, servo response), conveyor motion and cameras."""
from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from conftest import PAPER_WORLD, READY_JOINTS, SCENE_PATH

from easpec.runtime.world.scene import SceneOptions, World

GEAR = np.array([158.0, 120.0, 110.0, 90.0, 80.0, 60.0])
OFFSET = np.array([1.5, -2.25, 0.75, 3.1, -1.2, 2.4])
Q_READY = np.array(READY_JOINTS)
BALL_RADIUS = 0.03
BALL_Z = 0.35
TRACK_ORIGIN = np.array([0.8, -0.1, BALL_Z])  # ball centre at conveyor position 0
TRACK_DIR = np.array([0.0, 1.0, 0.0])
# SAC pose in 0 (OpenCV axes) and EIH pose in E (OpenCV axes), as stated in irp6.xml
_A, _B = 0.338719468273, 0.940887411869  # 0.45, 1.25 over hypot(0.45, 1.25)
T_0_SAC = np.array([[0.0, _B, -_A, 1.25], [1.0, 0.0, 0.0, 0.0], [0.0, -_A, -_B, 1.60], [0, 0, 0, 1.0]])
T_E_EIH = np.array([[1.0, 0, 0, -0.045], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])


@pytest.fixture(scope="module")
def world():
    w = World(SceneOptions(), PAPER_WORLD)
    yield w
    w.close()


def blue_mask(img: np.ndarray) -> np.ndarray:
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return (b > 50) & (b > r + 40) & (b > g + 40)


def project(K, T_0_C, p0):
    pc = np.linalg.inv(T_0_C) @ np.r_[p0, 1.0]
    uvw = K @ pc[:3]
    return uvw[:2] / uvw[2], pc[2]


# ---------------------------------------------------------------------- model files
def test_mjcf_loads_in_mujoco():
    m = mujoco.MjModel.from_xml_path(str(SCENE_PATH))
    assert m.nq == 7 and m.nv == 7 and m.nu == 7
    assert m.opt.timestep == 0.001
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for j in ("j1", "j2", "j3", "j4", "j5", "j6", "conveyor_slide"):
        assert m.jnt_limited[m.joint(j).id]
    for b in ("column", "upper_arm", "forearm", "wrist", "wrist_roll", "gripper"):
        assert m.body_gravcomp[m.body(b).id] == 1.0
    for n in ("R_1_1", "R_1_2"):
        assert 45.0 <= m.cam_fovy[m.camera(n).id] <= 60.0
    assert m.camera("R_1_2").bodyid[0] == m.body("gripper").id
    assert m.site("E").bodyid[0] == m.body("gripper").id
    np.testing.assert_array_equal(m.actuator_gear[:6, 0], GEAR)
    np.testing.assert_array_equal(m.numeric("motor_offset").data, OFFSET)
    # ball: pure blue sphere fixed to the cart; nothing else blue
    ball = m.geom("ball")
    assert ball.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE and ball.size[0] == BALL_RADIUS
    assert ball.bodyid[0] == m.body("cart").id
    np.testing.assert_array_equal(m.mat_rgba[ball.matid[0]], [0, 0, 1, 1])
    for g in range(m.ngeom):
        if g == ball.id:
            continue
        rgba = m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]
        assert not (rgba[2] > rgba[0] + 0.1 and rgba[2] > rgba[1] + 0.1), m.geom(g).name


def test_mjcf_loads_in_pinocchio():
    model = pin.buildModelFromMJCF(str(SCENE_PATH))
    assert [n for n in model.names][1:7] == ["j1", "j2", "j3", "j4", "j5", "j6"]
    assert model.existFrame("E")
    from easpec.runtime.ops.kinematics import load_kinematic_model

    km = load_kinematic_model("irp6")
    assert km.nq == 6


# ---------------------------------------------------------------------- world basics
def test_world_initial_state(world):
    np.testing.assert_allclose(world.drives["irp6"].joint_positions(), Q_READY)
    assert world.timestep == 0.001 and world.time == 0.0
    np.testing.assert_array_equal(world.drives["irp6"].gear, GEAR)
    np.testing.assert_array_equal(world.drives["irp6"].offset, OFFSET)
    assert np.all(world.drives["irp6"].offset != 0)
    T = world.pose("gripper")
    np.testing.assert_allclose(T[:3, 3], world.point("ball") + [0, 0, 0.25], atol=1e-6)
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-6)  # approach axis points down
    np.testing.assert_allclose(world.point("ball"), TRACK_ORIGIN, atol=1e-12)
    with pytest.raises(KeyError):
        world.device("nope")


def test_encoders_obey_gear_and_offset():
    w = World(SceneOptions(initial_joints=tuple(Q_READY + 0.05)), PAPER_WORLD)
    arm = w.device("irp6")
    rng = np.random.default_rng(0)
    for _ in range(5):
        q_cmd = Q_READY + rng.normal(size=6) * 0.02
        arm.write(GEAR * q_cmd + OFFSET)
        for _ in range(20):
            w.step()
        m = arm.read()
        q = w.drives["irp6"].joint_positions()
        np.testing.assert_allclose(m, GEAR * q + OFFSET, rtol=0, atol=1e-12)
        mujoco.mj_forward(w.model, w.data)
        np.testing.assert_allclose(m, w.data.actuator_length[:6] + OFFSET, rtol=0, atol=1e-9)
    # non-finite commands are ignored, out-of-range commands clipped
    before = arm.command().copy()
    bad = before.copy()
    bad[3] = np.nan
    arm.write(bad)
    np.testing.assert_array_equal(arm.command(), before)
    arm.write(np.full(6, 1e6))
    np.testing.assert_allclose(arm.command() - OFFSET, w.model.actuator_ctrlrange[:6, 1])
    with pytest.raises(ValueError):
        arm.write(np.zeros(5))
    w.close()


def test_pinocchio_fk_matches_world_gripper_pose():
    from easpec.runtime.ops.kinematics import forward_kinematics, load_kinematic_model, motors_to_joints

    km = load_kinematic_model("irp6")
    w = World(SceneOptions(initial_joints=(0.3, 0.5, -0.3, 0.2, 0.4, -1.0)), PAPER_WORLD)
    arm = w.device("irp6")
    arm.write(GEAR * np.array([0.25, 0.45, -0.2, 0.1, 0.3, -0.8]) + OFFSET)
    for _ in range(7):
        w.step()  # mid-motion
    T = forward_kinematics(km, motors_to_joints(arm.read(), w.drives["irp6"].gear, w.drives["irp6"].offset))
    np.testing.assert_allclose(T, w.pose("gripper"), atol=1e-9)
    w.close()


# ---------------------------------------------------------------------- servo
def _step_response(q0, dq, n, repeat=False, command_period=0.002):
    w = World(SceneOptions(initial_joints=tuple(q0), command_period=command_period), PAPER_WORLD)
    arm = w.device("irp6")
    traj = []
    for k in range(n):
        if k == 0 or (repeat and k % 2 == 0):  # repeat: the same target re-sent every 2 ms
            arm.write(GEAR * (q0 + dq) + OFFSET)
        w.step()
        traj.append(w.drives["irp6"].joint_positions() - q0)
    w.close()
    return np.array(traj)


@pytest.mark.parametrize("joint", [None, 0, 1, 2, 3, 4, 5])
@pytest.mark.parametrize("repeat, command_period", [(False, 0.002), (True, 0.002), (False, 0.0)])
def test_servo_step_response(joint, repeat, command_period):
    """A small motor step is 90 % done within 5 ms, without oscillation, and without static error
    (gravity compensated)."""
    dq = np.full(6, 2e-3) if joint is None else np.eye(6)[joint] * 2e-3
    traj = _step_response(Q_READY, dq, 300, repeat, command_period)
    idx = np.nonzero(dq)[0]
    frac = traj[:, idx] / dq[idx]
    assert frac[4].min() >= 0.9, frac[:6]  # after 5 steps of 1 ms
    assert frac.max() <= 1.02  # overshoot < 2 %
    # no oscillation: after the first peak the response never swings back by more than 1 %
    assert np.all(frac[10:] >= 0.99)
    np.testing.assert_allclose(traj[-1], dq, atol=1e-8)  # static error


@pytest.mark.parametrize("seed", [0, 1])
def test_servo_executes_a_stream_of_relative_commands(seed):
    """Commands sent every 2 ms, each a small step ahead of the measured position (as the
    virtual effector does), are executed fully within their period: measured speed ==
    commanded increment / period, so velocity limits computed from measured poses hold."""
    rng = np.random.default_rng(seed)
    w = World(SceneOptions(command_period=0.002), PAPER_WORLD)
    arm = w.device("irp6")
    v = rng.uniform(-0.1, 0.1, size=6)  # joint speeds, rad/s
    speeds = []
    for k in range(100):
        m = arm.read()
        arm.write(m + GEAR * v * 0.002)
        w.step()
        w.step()
        if k >= 10:
            speeds.append((arm.read() - m) / GEAR / 0.002)
    np.testing.assert_allclose(np.mean(speeds, axis=0), v, rtol=0.01, atol=1e-4)
    w.close()


def test_closed_loop_position_motion_through_ik_and_realisable_increment():
    """Virtual effector + realisable increment + servo: E moves to a fixed target 5 cm away
    without exceeding the speed bound and without overshoot."""
    from easpec.runtime.ops import kinematics as kin
    from easpec.runtime.ops import motion

    km = kin.load_kinematic_model("irp6")
    w = World(SceneOptions(command_period=0.002), PAPER_WORLD)
    arm = w.device("irp6")
    dt, v_max, w_max, a_max, eps_max = 0.002, 0.2, 1.0, 2.0, 5.0
    gain = 1e12  # so high that only the bounds shape the motion
    goal = w.pose("gripper") @ np.array([[1, 0, 0, 0.03], [0, 1, 0, -0.04], [0, 0, 1, 0.0], [0, 0, 0, 1.0]])
    goal[:3, :3] = goal[:3, :3] @ pin.exp3(np.array([0.0, 0.0, 0.2]))
    theta_p = kin.motors_to_joints(arm.read(), w.drives["irp6"].gear, w.drives["irp6"].offset)
    start = kin.forward_kinematics(km, theta_p)[:3, 3].copy()
    d0 = np.linalg.norm(goal[:3, 3] - start)
    speeds, previous = [], np.eye(4)
    for _ in range(400):  # 0.8 s
        pose_p = kin.forward_kinematics(km, theta_p)  # the pose last commanded, as e_{1,1} reports it
        delta = np.linalg.inv(pose_p) @ goal  # T[E_p <- E_d]
        inc = motion.realisable_increment(delta, gain, previous, dt, v_max, w_max, a_max, eps_max)
        theta_d = kin.inverse_kinematics(km, pose_p @ inc, theta_p)
        assert theta_d is not None
        before = w.pose("gripper")[:3, 3].copy()
        arm.write(kin.joints_to_motors(theta_d, w.drives["irp6"].gear, w.drives["irp6"].offset))
        theta_p, previous = theta_d, inc
        w.step()
        w.step()
        speeds.append(np.linalg.norm(w.pose("gripper")[:3, 3] - before) / dt)
        # progress along the straight line never passes the goal
        along = (w.pose("gripper")[:3, 3] - start) @ (goal[:3, 3] - start) / d0
        assert along <= d0 + 2e-4
    final = w.pose("gripper")
    assert np.linalg.norm(final[:3, 3] - goal[:3, 3]) < 1e-4
    assert np.linalg.norm(pin.log3(final[:3, :3].T @ goal[:3, :3])) < 1e-3
    assert max(speeds) <= v_max * 1.05
    w.close()


def test_servo_holds_pose_against_gravity():
    for q0 in (Q_READY, np.array([0.5, 1.0, 0.5, -1.2, 1.0, 2.0]), np.array([-1.0, -0.5, -1.0, 1.5, -1.3, -2.0])):
        w = World(SceneOptions(initial_joints=tuple(q0)), PAPER_WORLD)
        for _ in range(500):
            w.step()
        np.testing.assert_allclose(w.drives["irp6"].joint_positions(), q0, atol=1e-9)
        w.close()


# ---------------------------------------------------------------------- conveyor
@pytest.mark.parametrize("amplitude, freq, seconds", [(0.1, 0.1, 10.0), (0.1, 0.5, 2.0)])
def test_conveyor_follows_reference(amplitude, freq, seconds):
    w = World(SceneOptions(amplitude_m=amplitude, frequency_hz=freq), PAPER_WORLD)
    worst = 0.0
    z0 = w.point("ball")[2]
    for k in range(round(seconds / w.timestep)):
        w.step()
        t = w.time
        x_ref = amplitude * (1 - math.cos(2 * math.pi * freq * t))
        worst = max(worst, abs(w.scalar("conveyor") - x_ref))
        if k % 500 == 0:
            np.testing.assert_allclose(w.point("ball"), TRACK_ORIGIN + w.scalar("conveyor") * TRACK_DIR, atol=1e-9)
            assert w.point("ball")[2] == pytest.approx(z0, abs=1e-12)
    assert worst < 1e-3, worst
    assert w.time == pytest.approx(seconds)
    w.close()


# ---------------------------------------------------------------------- cameras
def test_intrinsics_consistent_with_fovy():
    for size in ((320, 240), (640, 480)):
        w = World(SceneOptions(image_width=size[0], image_height=size[1]), PAPER_WORLD)
        for n in ("R_1_1", "R_1_2"):
            K = w.cameras[n].intrinsics()
            fovy = math.radians(w.model.cam_fovy[w.model.camera(n).id])
            assert K[1, 1] == pytest.approx(size[1] / 2 / math.tan(fovy / 2))
            assert K[0, 0] == K[1, 1]
            assert (K[0, 2], K[1, 2]) == ((size[0] - 1) / 2, (size[1] - 1) / 2)
            np.testing.assert_array_equal(K[2], [0, 0, 1])
            assert K[0, 1] == K[1, 0] == 0
            np.testing.assert_array_equal(w.device(n).K, K)
        w.close()


def test_cameras_see_the_ball_at_ready_pose(world):
    for n, min_px in (("R_1_1", 60), ("R_1_2", 1500)):
        out = world.device(n).read()
        img = out["image"]
        assert img.shape == (240, 320, 3) and img.dtype == np.uint8
        assert img.mean() > 40  # not black
        np.testing.assert_array_equal(out["K"], world.cameras[n].intrinsics())
        mask = blue_mask(img)
        assert mask.sum() >= min_px, (n, mask.sum())


def _check_projection(w, name, tol_px=2.0):
    img = w.device(name).read()["image"]
    ys, xs = np.nonzero(blue_mask(img))
    assert len(xs) > 30, name
    h, w_ = img.shape[:2]
    assert xs.min() > 0 and ys.min() > 0 and xs.max() < w_ - 1 and ys.max() < h - 1, "blob touches the border"
    uv, depth = project(w.cameras[name].intrinsics(), w.cameras[name].pose_cv(), w.point("ball"))
    assert depth > 0
    assert np.hypot(xs.mean() - uv[0], ys.mean() - uv[1]) < tol_px, (name, uv, xs.mean(), ys.mean())
    # the blob's apparent radius matches the ball radius at that depth
    r_px = math.sqrt(len(xs) / math.pi)
    assert r_px == pytest.approx(w.cameras[name].intrinsics()[1, 1] * BALL_RADIUS / depth, rel=0.15)


def test_camera_pose_cv_projects_ball_onto_blob(world):
    for n in ("R_1_1", "R_1_2"):
        _check_projection(world, n)


def test_camera_pose_cv_other_poses():
    # conveyor at its far end (0.5 Hz: x(1 s) = 2A); SAC still sees the ball where predicted
    w = World(SceneOptions(frequency_hz=0.5), PAPER_WORLD)
    for _ in range(1000):
        w.step()
    assert w.scalar("conveyor") == pytest.approx(0.2, abs=1e-3)
    _check_projection(w, "R_1_1")
    w.close()
    # arm turned and tilted: EIH (moving with E) still consistent
    q = Q_READY + np.array([0.03, 0.02, 0.03, -0.03, -0.06, 0.7])
    w = World(SceneOptions(initial_joints=tuple(q)), PAPER_WORLD)
    _check_projection(w, "R_1_2")
    _check_projection(w, "R_1_1")
    w.close()


def test_camera_mounting_constants(world):
    """^0_C T of the SAC and ^E_C T of the EIH (OpenCV axes) are the constants the spec uses."""
    np.testing.assert_allclose(world.cameras["R_1_1"].pose_cv(), T_0_SAC, atol=1e-9)
    w = World(SceneOptions(initial_joints=(0.4, 0.2, 0.1, -0.5, 0.6, 1.0)), PAPER_WORLD)
    for T in (world, w):
        T_E_C = np.linalg.inv(T.pose("gripper")) @ T.cameras["R_1_2"].pose_cv()
        np.testing.assert_allclose(T_E_C, T_E_EIH, atol=1e-9)
        R = T.cameras["R_1_1"].pose_cv()[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0)
    # the SAC looks down at the track; the whole travel (0..0.2 m) projects inside the image
    K = world.cameras["R_1_1"].intrinsics()
    for s in np.linspace(-0.02, 0.22, 7):
        uv, depth = project(K, T_0_SAC, TRACK_ORIGIN + s * TRACK_DIR)
        assert 20 < uv[0] < 300 and 20 < uv[1] < 220 and 1.2 < depth < 1.5
    w.close()
