"""Tests of easpec.runtime.ops.kinematics: the Pinocchio model built from spec/irp6.xml and
from MJCF files that Pinocchio's own parser misreads, motor <-> joint conversion, forward / inverse
kinematics."""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from conftest import READY_JOINTS, SCENE_PATH
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from easpec.runtime.ops import kinematics as kin

GEAR = np.array([158.0, 120.0, 110.0, 90.0, 80.0, 60.0])
OFFSET = np.array([1.5, -2.25, 0.75, 3.1, -1.2, 2.4])
Q_READY = np.array(READY_JOINTS)

FAST = settings(max_examples=150, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def km() -> kin.KinematicModel:
    return kin.load_kinematic_model("irp6")


def random_pose_near(T: np.ndarray, rng: np.random.Generator, lin: float, ang: float) -> np.ndarray:
    d = np.eye(4)
    d[:3, 3] = rng.normal(size=3) * lin
    d[:3, :3] = pin.exp3(rng.normal(size=3) * ang)
    return T @ d


# ---------------------------------------------------------------------- model
def test_model_has_the_six_arm_joints_and_E(km):
    assert km.nq == 6 and km.model.nv == 6
    assert km.joint_names == ("j1", "j2", "j3", "j4", "j5", "j6")
    assert list(km.model.names)[1:] == list(km.joint_names)
    assert km.model.frames[km.frame_id].name == "E"
    assert kin.load_kinematic_model("irp6") is km  # cached
    with pytest.raises(ValueError):
        kin.load_kinematic_model("no-such-robot")


def test_limits_match_mjcf(km):
    m = mujoco.MjModel.from_xml_path(str(SCENE_PATH))
    rng_mj = np.array([m.joint(j).range for j in km.joint_names])
    np.testing.assert_array_equal(km.lower, rng_mj[:, 0])
    np.testing.assert_array_equal(km.upper, rng_mj[:, 1])
    assert np.all(km.lower < Q_READY) and np.all(Q_READY < km.upper)


def test_fk_equals_mujoco_site_E(km):
    m = mujoco.MjModel.from_xml_path(str(SCENE_PATH))
    d = mujoco.MjData(m)
    sid = m.site("E").id
    qadr = [m.jnt_qposadr[m.joint(j).id] for j in km.joint_names]
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.uniform(km.lower, km.upper)
        d.qpos[qadr] = q
        d.qpos[m.jnt_qposadr[m.joint("conveyor_slide").id]] = rng.uniform(0, 0.2)
        mujoco.mj_kinematics(m, d)
        T = kin.forward_kinematics(km, q)
        assert np.abs(T[:3, 3] - d.site_xpos[sid]).max() < 1e-9
        assert np.abs(T[:3, :3] - d.site_xmat[sid].reshape(3, 3)).max() < 1e-9
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])


def test_ready_pose_points_down_above_ball_start(km):
    T = kin.forward_kinematics(km, Q_READY)
    np.testing.assert_allclose(T[:3, 3], [0.8, -0.1, 0.60], atol=1e-8)
    np.testing.assert_allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-8)


def test_full_rank_over_the_working_poses(km):
    """Gripper pointing down 0.25 m above the ball anywhere on the travel (+ margin): reachable,
    and the 6x6 Jacobian is well conditioned (no singularity)."""
    theta = Q_READY.copy()
    for y in np.linspace(-0.15, 0.15, 13):
        for dz in (-0.05, 0.0, 0.05):
            T = np.eye(4)
            T[:3, :3] = np.diag([1.0, -1.0, -1.0])
            T[:3, 3] = [0.8, y, 0.60 + dz]
            q = kin.inverse_kinematics(km, T, theta)
            assert q is not None, (y, dz)
            pin.computeJointJacobians(km.model, km.data, q)
            J = pin.getFrameJacobian(km.model, km.data, km.frame_id, pin.LOCAL_WORLD_ALIGNED)
            sv = np.linalg.svd(J, compute_uv=False)
            assert sv.min() > 0.05, (y, dz, sv)
            assert np.all(km.lower + 0.1 < q) and np.all(q < km.upper - 0.1), q


# ---------------------------------------------------------------------- motors <-> joints
@FAST
@given(st.lists(st.floats(-3, 3), min_size=6, max_size=6))
def test_motor_joint_round_trip(theta):
    theta = np.array(theta)
    m = kin.joints_to_motors(theta, GEAR, OFFSET)
    np.testing.assert_allclose(m, GEAR * theta + OFFSET, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kin.motors_to_joints(m, GEAR, OFFSET), theta, rtol=0, atol=1e-12)
    assert kin.motors_to_joints(m, GEAR, OFFSET).dtype == np.float64


# ---------------------------------------------------------------------- inverse kinematics
def test_ik_round_trip_random(km):
    rng = np.random.default_rng(1)
    for _ in range(300):
        q0 = rng.uniform(km.lower * 0.95, km.upper * 0.95)
        target = random_pose_near(kin.forward_kinematics(km, q0), rng, 0.005, 0.005)
        q = kin.inverse_kinematics(km, target, q0)
        if q is None:  # the perturbed pose may leave the joint space at a limit: then it must be unreachable locally
            continue
        assert np.all(km.lower <= q) and np.all(q <= km.upper)
        T = kin.forward_kinematics(km, q)
        # iterations stop within 1e-8 (100x inside the 1e-6 acceptance tolerance)
        assert np.linalg.norm(T[:3, 3] - target[:3, 3]) < 1e-8
        assert np.linalg.norm(pin.log3(T[:3, :3].T @ target[:3, :3])) < 1e-8


def test_ik_round_trip_exact_and_nearest(km):
    rng = np.random.default_rng(2)
    for _ in range(200):
        qa = rng.uniform(km.lower * 0.9, km.upper * 0.9)
        T = kin.forward_kinematics(km, qa)
        q = kin.inverse_kinematics(km, T, qa + rng.normal(size=6) * 0.01)
        assert q is not None
        np.testing.assert_allclose(q, qa, atol=1e-6)


def test_ik_picks_the_solution_nearest_theta_p(km):
    # a pose with two solutions inside the limits (base turned by ~pi, other arm configuration)
    qa = np.array([-1.599, -0.442, -1.169, 1.259, 0.992, 2.119])
    T = kin.forward_kinematics(km, qa)
    qb = kin.inverse_kinematics(km, T, np.array([1.5, 0.0, -1.1, 1.5, -1.0, -1.0]))
    assert qb is not None and np.abs(qb - qa).max() > 1.0
    np.testing.assert_allclose(kin.forward_kinematics(km, qb), T, atol=1e-9)
    rng = np.random.default_rng(3)
    for _ in range(20):
        for q_ref in (qa, qb):
            q = kin.inverse_kinematics(km, T, q_ref + rng.normal(size=6) * 0.02)
            np.testing.assert_allclose(q, q_ref, atol=1e-6)


def test_ik_unreachable_and_invalid(km):
    T = kin.forward_kinematics(km, Q_READY)
    far = T.copy()
    far[:3, 3] += [3.0, 0.0, 0.0]
    assert kin.inverse_kinematics(km, far, Q_READY) is None
    for bad in (np.nan, np.inf, -np.inf):
        t = T.copy()
        t[0, 3] = bad
        assert kin.inverse_kinematics(km, t, Q_READY) is None
        t = T.copy()
        t[1, 1] = bad
        assert kin.inverse_kinematics(km, t, Q_READY) is None
        qp = Q_READY.copy()
        qp[2] = bad
        assert kin.inverse_kinematics(km, T, qp) is None
    sheared = T.copy()
    sheared[:3, :3] *= 1.1
    assert kin.inverse_kinematics(km, sheared, Q_READY) is None
    with pytest.raises(ValueError):
        kin.inverse_kinematics(km, T[:3], Q_READY)
    with pytest.raises(ValueError):
        kin.inverse_kinematics(km, T, Q_READY[:5])


def test_ik_respects_joint_limits(km):
    # poses reachable only with a joint slightly beyond its limit -> None (never a solution outside)
    for j in range(6):
        for side, lim in ((1, km.upper), (-1, km.lower)):
            q = Q_READY.copy()
            q[j] = lim[j] + side * 0.02
            T = kin.forward_kinematics(km, q)
            q_sol = kin.inverse_kinematics(km, T, np.clip(q, km.lower, km.upper))
            assert q_sol is None or (np.all(km.lower <= q_sol) and np.all(q_sol <= km.upper))
            assert q_sol is None, (j, side, q_sol)
    # exactly at the limit is fine
    q = Q_READY.copy()
    q[4] = km.upper[4]
    q_sol = kin.inverse_kinematics(km, kin.forward_kinematics(km, q), Q_READY)
    assert q_sol is not None and np.all(q_sol <= km.upper)


# ---------------------------------------------------------------------- models from any MJCF
# Each MJCF below is one that Pinocchio 4.1's own parser misreads (measured): the model must still
# be the robot MuJoCo simulates, which register_kinematic_model checks at random configurations.
ARM = """
  <body name="link1" pos="0 0 0.1"><joint name="a1" axis="0 0 1" range="-2 2"/>
    <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0"/>
    <body name="link2" pos="0.3 0 0" euler="0.3 0 0"><joint name="a2" axis="0 1 0" range="-2 2"/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0"/>
      <body name="link3" pos="0.3 0 0"><joint name="a3" axis="1 0 0" range="-2 2"/>
        <geom type="sphere" size="0.03"/>
        {tip}
      </body>
    </body>
  </body>"""
TIP = '<site name="tip" pos="0.05 0.02 0.01" euler="0.2 0.4 0.6"/>'
NESTED_TIP = ('<body name="flange" pos="0.05 0 0" euler="0 0.5 0"><body name="tool" pos="0.02 0.01 0.1" '
              'euler="0.3 0 0.2"><site name="tip" pos="0 0 0.05" euler="0.1 0 0"/></body></body>')
CART = ('<body name="cart" pos="1 0 0"><joint name="slide" type="slide" axis="1 0 0"/>'
        '<geom type="box" size="0.1 0.1 0.1"/></body>')
JOINTS = ("a1", "a2", "a3")


def robot(root_attrs: str = 'pos="0 0 0"', tip: str = TIP, name: str = "robot") -> str:
    return f'<body name="{name}" {root_attrs}><geom type="box" size="0.05 0.05 0.05"/>{ARM.format(tip=tip)}</body>'


def scene(bodies: str, extra: str = "") -> str:
    return f'<mujoco><compiler angle="radian"/><worldbody>{bodies}</worldbody>{extra}</mujoco>'


PITFALLS = {
    "two body trees in worldbody": scene(CART + robot()),
    "a jointless root body with a pose": scene(robot('pos="0.3 -0.2 0.5" euler="0.1 0.2 0.3"')),
    "a site nested in two jointless bodies": scene(robot(tip=NESTED_TIP)),
    "a keyframe of the whole scene": scene(robot() + CART,
                                           '<keyframe><key name="home" qpos="0.1 0.2 0.3 0.5"/></keyframe>'),
}


def write(tmp_path, text: str, name: str = "scene.xml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def assert_fk_equals_mujoco(model: kin.KinematicModel, path, site: str = "tip", n: int = 50) -> None:
    """An independent comparison (not kinematic_check): random configurations, MuJoCo's site pose."""
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    adr = [m.jnt_qposadr[m.joint(j).id] for j in model.joint_names]
    rng = np.random.default_rng(7)
    for _ in range(n):
        q = rng.uniform(model.lower, model.upper)
        d.qpos[:] = m.qpos0
        d.qpos[adr] = q
        mujoco.mj_kinematics(m, d)
        T = kin.forward_kinematics(model, q)
        np.testing.assert_allclose(T[:3, 3], d.site_xpos[m.site(site).id], atol=1e-9)
        np.testing.assert_allclose(T[:3, :3], d.site_xmat[m.site(site).id].reshape(3, 3), atol=1e-9)


@pytest.mark.parametrize("pitfall", sorted(PITFALLS))
def test_models_pinocchio_misreads_are_built_right(tmp_path, pitfall):
    path = write(tmp_path, PITFALLS[pitfall])
    model = kin.register_kinematic_model(f"test-{pitfall}", path, "robot", JOINTS, "tip")
    assert model.joint_names == JOINTS and model.nq == 3
    assert kin.load_kinematic_model(f"test-{pitfall}") is model
    assert_fk_equals_mujoco(model, path)


def test_a_scene_composed_with_attach(tmp_path):
    write(tmp_path, scene(robot(name="base")), "arm.xml")
    path = write(tmp_path, '<mujoco><asset><model name="arm" file="arm.xml"/></asset><worldbody>'
                           '<body name="table" pos="1 0.5 0.3" euler="0 0 0.7"><geom type="box" size="0.2 0.2 0.02"/>'
                           '<attach model="arm" body="base" prefix="left_"/></body></worldbody></mujoco>')
    model = kin.register_kinematic_model("test-attach", path, "left_base", [f"left_{j}" for j in JOINTS], "left_tip")
    assert model.nq == 3
    assert_fk_equals_mujoco(model, path, site="left_tip")


def test_joint_anchors_references_slides_and_several_joints_in_one_body(tmp_path):
    body = """<body name="robot" pos="0.1 0.2 0.3" quat="0.9 0.1 0.3 0.2">
      <body name="carriage"><joint name="rail" type="slide" axis="0.6 0.8 0" range="-0.5 0.5" ref="0.2"/>
        <geom type="box" size="0.05 0.05 0.05"/>
        <body name="wrist" pos="0 0 0.2">
          <joint name="w1" axis="0 0 1" pos="0.1 0 0" range="-2 2" ref="0.4"/>
          <joint name="w2" axis="0.3 0.4 0.5" pos="0 0.05 0.02" range="-1 1"/>
          <joint name="free_spin" axis="1 0 0"/>
          <geom type="sphere" size="0.03"/>
          <site name="tip" pos="0.1 0.2 0.3" zaxis="1 1 0"/>
        </body>
      </body>
    </body>"""
    path = write(tmp_path, scene(body))
    model = kin.register_kinematic_model("test-joints", path, "robot", ("rail", "w1", "w2"), "tip")
    assert_fk_equals_mujoco(model, path)  # free_spin, not listed, is held at its reference


def test_a_seven_joint_arm(tmp_path):
    links = "".join(f'<body name="l{i}" pos="0 0 0.15" euler="{0.4 * (i % 2)} 0 0"><joint name="q{i}" '
                    f'axis="{"0 0 1" if i % 2 else "0 1 0"}" range="-2.5 2.5"/><geom type="capsule" size="0.03" '
                    f'fromto="0 0 0 0 0 0.15"/>' for i in range(1, 8))
    path = write(tmp_path, scene(f'<body name="base">{links}<site name="E" pos="0 0 0.1"/>{"</body>" * 8}'))
    joints = tuple(f"q{i}" for i in range(1, 8))
    model = kin.register_kinematic_model("test-seven", path, "base", joints, "E")
    assert model.nq == 7
    assert_fk_equals_mujoco(model, path, site="E")
    q0 = np.full(7, 0.3)
    target = kin.forward_kinematics(model, q0 + 0.02)
    q = kin.inverse_kinematics(model, target, q0)
    assert q is not None and q.shape == (7,)
    np.testing.assert_allclose(kin.forward_kinematics(model, q), target, atol=1e-9)
    with pytest.raises(ValueError, match="expected 7 joint positions"):
        kin.forward_kinematics(model, np.zeros(6))


def test_a_wrong_model_fails_the_check_naming_frame_configuration_and_difference(tmp_path):
    from easpec.runtime.world.kinematic_check import check_forward_kinematics

    path = write(tmp_path, scene(robot()))
    model = kin.register_kinematic_model("test-right", path, "robot", JOINTS, "tip")
    check_forward_kinematics(model, mujoco.MjModel.from_xml_path(str(path)), "tip", JOINTS)
    longer = write(tmp_path, scene(robot().replace('<body name="link3" pos="0.3 0 0">',
                                                   '<body name="link3" pos="0.31 0 0">')), "longer.xml")
    with pytest.raises(ValueError, match=r"frame 'tip': .* at \(a1=.*, a2=.*, a3=.*\): position by .* m, "
                                         r"rotation by .* rad") as err:
        check_forward_kinematics(model, mujoco.MjModel.from_xml_path(str(longer)), "tip", JOINTS)
    assert "position by 0 m" not in str(err.value)
    turned = write(tmp_path, scene(robot(tip=TIP.replace('euler="0.2 0.4 0.6"', 'euler="0.2 0.4 0.7"'))), "turned.xml")
    with pytest.raises(ValueError, match=r"rotation by 0.1 rad"):
        check_forward_kinematics(model, mujoco.MjModel.from_xml_path(str(turned)), "tip", JOINTS)


@pytest.mark.parametrize("root, joints, frame, message", [
    ("nobody", JOINTS, "tip", "no body 'nobody'"),
    ("robot", ("a1", "a2", "nojoint"), "tip", "no joint 'nojoint'"),
    ("robot", ("a1", "a2", "slide"), "tip", "joint 'slide' is not in the subtree of body 'robot'"),
    ("robot", ("a2", "a1", "a3"), "tip", r"from the root outwards.*\['a1', 'a2', 'a3'\]"),
    ("robot", JOINTS, "nosite", "no site 'nosite' in the subtree of body 'robot'"),
    ("link2", ("a2", "a3"), "tip", "body 'link2' hangs below the joints of body 'link1'"),
])
def test_registration_errors_name_the_file_and_the_problem(tmp_path, root, joints, frame, message):
    path = write(tmp_path, scene(CART + robot()))
    with pytest.raises(ValueError, match=message) as err:
        kin.register_kinematic_model("test-bad", path, root, joints, frame)
    assert str(path) in str(err.value)
    with pytest.raises(ValueError, match="cannot load"):
        kin.register_kinematic_model("test-bad", tmp_path / "missing.xml", root, joints, frame)


def test_unknown_model_names_the_known_ones():
    with pytest.raises(ValueError, match=r"no kinematic model 'no-such-robot'; .*registered: .*'irp6'"):
        kin.load_kinematic_model("no-such-robot")
