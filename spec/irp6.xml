<!--
  IRp-6-like 6-DOF arm, a conveyor carrying a blue ball, a stand-alone camera (SAC, R_1_1)
  and an eye-in-hand camera (EIH, R_1_2).  Loaded by MuJoCo (simulation, rendering; see
  runtime/world/scene.py) and by Pinocchio (pinocchio.buildModelFromMJCF: kinematics of the six
  arm joints + frame "E"; Pinocchio 4.1 keeps only the arm tree, the frame of site E is named "E").

  Units: metres, radians, seconds.  World frame == robot base frame "0" (base at the origin,
  z up).  Arm joints j1..j6 are qpos[0..5] (same order in Pinocchio); the conveyor slide is qpos[6].
  Contacts are disabled (contype/conaffinity 0): nothing in the tasks needs them.

  Kinematics (all body frames parallel to the world frame at q = 0):
    j1 column      about +z at (0, 0, 0)                  range [-2.8, 2.8]
    j2 shoulder    about +y at (0, 0, 0.60)               range [-0.6, 1.2]  upper arm 0.45 m (vertical at q2 = 0)
    j3 elbow       about +y at (0, 0, 1.05)               range [-1.2, 0.9]  forearm 0.67 m (horizontal at q3 = 0)
    j4 wrist pitch about +y at the wrist centre (0.67, 0, 1.05)   range [-1.6, 1.6]
    j5 wrist roll  about +x at the wrist centre           range [-1.4, 1.4]  (|q5| = pi/2 would be singular)
    j6 gripper     about -z (approach axis) at the wrist centre   range [-2.8, 2.8]
    site E: 0.20 m from the wrist centre along the approach axis, quat (0 1 0 0) in the gripper
    body: at q = 0, E x = +x, E y = -y, E z = -z (out of the gripper, pointing down).
    The gripper points straight down whenever q2 + q3 + q4 = 0 and q5 = 0.

  Drives: motor shaft position (encoder) m = gear * q + motor_offset.
    gear         = 158 120 110 90 80 60
    motor_offset = 1.5 -2.25 0.75 3.1 -1.2 2.4      (rad of motor shaft, custom numeric below)
    MuJoCo position actuators act on the motor shaft (actuator length = gear*q, ctrl = m - offset,
    ctrlrange = gear * joint range); joint armature (reflected rotor inertia) dominates the link
    inertia; kp, kv give ~1200 rad/s natural frequency, damping ratio ~1.6 at the ready pose
    (a small step is ~93 % done after 5 ms, overshoot < 1 %); gravcomp="1" on all arm bodies.

  Ready pose (default initial joints): gripper pointing down, E 0.25 m above the ball's start:
    q_ready = -0.124354995 0.392076372 -0.064057066 -0.328019306 0.0 -0.124354995
    E = (0.8, -0.1, 0.6) in 0 (within 1e-9), R[0 <- E] = diag(1, -1, -1) (q1 = q6 = atan2(-0.1, 0.8)).

  Conveyor: ball centre at (0.8, -0.1 + s, 0.35), s = slide position along world +y (travel
    0..0.2 m, joint range -0.05..0.25); ball radius 0.03, rgba 0 0 1 1 (the only blue thing).

  Decoy (for fault injection, harness/faults.py): a mocap body "decoy" with a sphere geom, grey
    and hidden (rgba alpha 0, below the floor) unless World.set_decoy shows it in the ball's blue;
    no joint, no contact, so the model's qpos/actuators and the arm's kinematics are unchanged.

  Cameras (MuJoCo: looks along -z, y up; OpenCV pose = MuJoCo pose * diag(1, -1, -1)):
    R_1_1 (SAC), fovy 45: at (1.25, 0, 1.60) in 0, optical axis towards (0.8, 0, 0.35);
      T[0 <- C] (OpenCV axes) = [[0, 0.940887411869, -0.338719468273, 1.25],
                                 [1, 0,               0,              0   ],
                                 [0, -0.338719468273, -0.940887411869, 1.60],
                                 [0, 0, 0, 1]]
    R_1_2 (EIH), fovy 55: in the gripper body at (-0.045, 0, -0.20), i.e.
      T[E <- C] (OpenCV axes) = translation (-0.045, 0, 0), rotation identity (looks along E z).
-->
<mujoco model="irp6_conveyor">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <visual>
    <quality offsamples="0" shadowsize="0"/>
    <global offwidth="1280" offheight="960"/>
    <map znear="0.005"/>
    <headlight ambient="0.15 0.15 0.15" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
  </visual>

  <asset>
    <material name="ball_blue" rgba="0 0 1 1" specular="0" shininess="0" reflectance="0"/>
  </asset>

  <custom>
    <numeric name="motor_offset" data="1.5 -2.25 0.75 3.1 -1.2 2.4"/>
  </custom>

  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="arm">
      <geom rgba="0.95 0.55 0.15 1"/>
    </default>
    <default class="dark">
      <geom rgba="0.25 0.25 0.25 1"/>
    </default>
    <default class="conveyor">
      <geom rgba="0.75 0.75 0.75 1"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0.4 0 3.0" dir="0 0 -1" directional="true" diffuse="0.5 0.5 0.5" ambient="0.15 0.15 0.15" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.55 0.55 0.55 1"/>

    <!-- SAC camera R_1_1: pos (1.25, 0, 1.6), looking at (0.8, 0, 0.35). -->
    <camera name="R_1_1" pos="1.25 0 1.6" xyaxes="0 1 0 -0.940887411869 0 0.338719468273" fovy="45"/>

    <!-- ===================== IRp-6-like arm ===================== -->
    <body name="pedestal" pos="0 0 0">
      <geom name="pedestal" class="dark" type="cylinder" size="0.16 0.05" pos="0 0 0.05"/>
      <body name="column" pos="0 0 0" gravcomp="1">
        <joint name="j1" type="hinge" axis="0 0 1" range="-2.8 2.8" armature="2.5" damping="0"/>
        <inertial pos="0 0 0.35" mass="20" diaginertia="0.8 0.8 0.25"/>
        <geom name="column" class="arm" type="cylinder" size="0.1 0.25" pos="0 0 0.35"/>
        <geom name="shoulder_housing" class="arm" type="cylinder" size="0.09 0.1" pos="0 0 0.6" zaxis="0 1 0"/>
        <body name="upper_arm" pos="0 0 0.6" gravcomp="1">
          <joint name="j2" type="hinge" axis="0 1 0" range="-0.6 1.2" armature="2.2"/>
          <inertial pos="0 0 0.225" mass="6" diaginertia="0.11 0.11 0.02"/>
          <geom name="upper_arm" class="arm" type="capsule" size="0.06" fromto="0 0 0 0 0 0.45"/>
          <body name="forearm" pos="0 0 0.45" gravcomp="1">
            <joint name="j3" type="hinge" axis="0 1 0" range="-1.2 0.9" armature="1.8"/>
            <inertial pos="0.335 0 0" mass="4" diaginertia="0.01 0.15 0.15"/>
            <geom name="forearm" class="arm" type="capsule" size="0.05" fromto="0 0 0 0.67 0 0"/>
            <body name="wrist" pos="0.67 0 0" gravcomp="1">
              <joint name="j4" type="hinge" axis="0 1 0" range="-1.6 1.6" armature="0.2"/>
              <inertial pos="0 0 0" mass="1.0" diaginertia="0.002 0.002 0.002"/>
              <geom name="wrist" class="dark" type="cylinder" size="0.045 0.05" zaxis="0 1 0"/>
              <body name="wrist_roll" pos="0 0 0" gravcomp="1">
                <joint name="j5" type="hinge" axis="1 0 0" range="-1.4 1.4" armature="0.15"/>
                <inertial pos="0 0 -0.03" mass="0.5" diaginertia="0.001 0.001 0.001"/>
                <geom name="wrist_roll" class="arm" type="cylinder" size="0.035 0.03" pos="0 0 -0.03"/>
                <body name="gripper" pos="0 0 0" gravcomp="1">
                  <joint name="j6" type="hinge" axis="0 0 -1" range="-2.8 2.8" armature="0.08"/>
                  <inertial pos="0 0 -0.12" mass="0.8" diaginertia="0.004 0.004 0.001"/>
                  <geom name="gripper_flange" class="dark" type="cylinder" size="0.032 0.02" pos="0 0 -0.08"/>
                  <geom name="gripper_palm" class="arm" type="box" size="0.025 0.04 0.025" pos="0 0 -0.125"/>
                  <geom name="finger_l" class="dark" type="box" size="0.008 0.006 0.025" pos="0 0.03 -0.175"/>
                  <geom name="finger_r" class="dark" type="box" size="0.008 0.006 0.025" pos="0 -0.03 -0.175"/>
                  <geom name="eih_housing" class="dark" type="box" size="0.015 0.015 0.03" pos="-0.045 0 -0.168"/>
                  <site name="E" pos="0 0 -0.2" quat="0 1 0 0" size="0.005" rgba="1 0 0 1"/>
                  <!-- EIH camera R_1_2: in E at (-0.045, 0, 0), looking along E z. -->
                  <camera name="R_1_2" pos="-0.045 0 -0.2" quat="1 0 0 0" fovy="55"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- ===================== conveyor (separate machine) ===================== -->
    <body name="conveyor" pos="0.8 0 0">
      <geom name="track" class="conveyor" type="box" size="0.08 0.3 0.01" pos="0 0 0.29"/>
      <geom name="rail_l" class="conveyor" type="box" size="0.01 0.3 0.015" pos="0.07 0 0.305" rgba="0.9 0.9 0.9 1"/>
      <geom name="rail_r" class="conveyor" type="box" size="0.01 0.3 0.015" pos="-0.07 0 0.305" rgba="0.9 0.9 0.9 1"/>
      <geom name="leg_1" class="conveyor" type="box" size="0.02 0.02 0.14" pos="0.05 0.27 0.14"/>
      <geom name="leg_2" class="conveyor" type="box" size="0.02 0.02 0.14" pos="-0.05 0.27 0.14"/>
      <geom name="leg_3" class="conveyor" type="box" size="0.02 0.02 0.14" pos="0.05 -0.27 0.14"/>
      <geom name="leg_4" class="conveyor" type="box" size="0.02 0.02 0.14" pos="-0.05 -0.27 0.14"/>
      <body name="cart" pos="0 -0.1 0.31">
        <joint name="conveyor_slide" type="slide" axis="0 1 0" range="-0.05 0.25" armature="0" damping="0"/>
        <inertial pos="0 0 0" mass="2" diaginertia="0.01 0.01 0.01"/>
        <geom name="cart" type="box" size="0.06 0.06 0.01" rgba="0.95 0.95 0.95 1"/>
        <geom name="ball" type="sphere" size="0.03" pos="0 0 0.04" material="ball_blue"/>
      </body>
    </body>

    <!-- decoy: a second blue ball, hidden unless a fault shows it (World.set_decoy) -->
    <body name="decoy" mocap="true" pos="0.8 0 -1">
      <geom name="decoy" type="sphere" size="0.015" rgba="0.5 0.5 0.5 0"/>
    </body>
  </worldbody>

  <actuator>
    <!-- Motor position servos on the motor shaft: length = gear*q, ctrl = m - motor_offset.
         Joint-space stiffness kp*gear^2, damping kv*gear^2: natural frequency ~1200 rad/s,
         damping ratio ~1.6 at the ready pose (discrete-time response: ~93 % of a step after
         5 ms, overshoot < 1 %). ctrlrange = gear * joint range. -->
    <position name="m1" joint="j1" gear="158" kp="312.6" kv="0.8336" ctrlrange="-442.4 442.4"/>
    <position name="m2" joint="j2" gear="120" kp="566.1" kv="1.5096" ctrlrange="-72 144"/>
    <position name="m3" joint="j3" gear="110" kp="416.3" kv="1.1101" ctrlrange="-132 99"/>
    <position name="m4" joint="j4" gear="90" kp="38.9" kv="0.1038" ctrlrange="-144 144"/>
    <position name="m5" joint="j5" gear="80" kp="37.6" kv="0.1002" ctrlrange="-112 112"/>
    <position name="m6" joint="j6" gear="60" kp="32.4" kv="0.0864" ctrlrange="-168 168"/>
    <!-- Conveyor drive (the conveyor's own controller sets ctrl from x(t), see scene.py). -->
    <position name="conveyor_drive" joint="conveyor_slide" kp="20000" kv="400" ctrlrange="-0.05 0.25"/>
  </actuator>
</mujoco>
