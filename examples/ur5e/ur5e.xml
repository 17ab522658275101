<!--
  Universal Robots UR5e (6 DOF) with a two-finger gripper, an eye-in-hand camera on the gripper
  (R_ur5e_hand), the paper's conveyor carrying a blue ball, the decoy, and a stand-alone camera
  above the conveyor (R_ur5e_scene).  Loaded by MuJoCo (simulation, rendering) and by Pinocchio
  (kinematics of the subtree "ur5e_base": joints shoulder_pan .. wrist_3 and the site "E").
  Laid out like spec/irp6.xml; primitive geometry only (capsules, cylinders, boxes).

  Units: metres, radians, seconds.  World frame == robot base frame "0" (base at the origin, z up).
  Arm joints are qpos[0..5] (same order in Pinocchio); the conveyor slide is qpos[6].
  Contacts are disabled (contype/conaffinity 0): nothing in the tasks needs them.

  Kinematics: Universal Robots' published DH parameters of the UR5e (standard DH, frame i from
  frame i-1 by Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)), so joint angles are the real robot's:
      i   d (m)     a (m)     alpha
      1   0.1625    0         pi/2
      2   0        -0.425     0
      3   0        -0.3922    0
      4   0.1333    0         pi/2
      5   0.0997    0        -pi/2
      6   0.0996    0         0        (frame 6 = the tool flange, z out of the flange)
    Body i carries joint i about its own z axis; body i+1 sits at Tz(d_i) Tx(a_i) Rx(alpha_i) in
    body i.  The links' lateral places along the parallel axes 2, 3, 4 (upper arm 0.138 m,
    forearm 0.007 m, wrist 0.1333 m out: only the last, d_4, enters the kinematics) show in
    the geometry only.  At q = 0 the arm stretches horizontally along -x.  Ranges: +-2 pi, the
    elbow +-pi (beyond, the forearm would pass through the upper arm; robosuite's UR5e model
    limits it so too).
    Tool: a parallel gripper on the flange, 0.15 m from the flange to the fingertips (TCP).
    Site E: the TCP, with the flange's orientation: z = approach axis (out of the gripper).

  Drives: motor shaft position (encoder) m = gear * q + motor_offset.
    gear         = 101 101 101 101 101 101          (harmonic drives of the UR e-series)
    motor_offset = 0.35 -1.2 2.05 -0.6 1.45 -2.7    (rad of motor shaft, custom numeric below)
    MuJoCo position actuators act on the motor shaft (actuator length = gear*q, ctrl = m - offset,
    ctrlrange = gear * joint range); joint armature (reflected rotor inertia) dominates the link
    inertia; kp, kv give ~1200 rad/s natural frequency, damping ratio ~1.6 at the ready pose
    (a small step is ~93 % done after 5 ms, no overshoot), as irp6.xml's; gravcomp="1" on all
    arm bodies.

  Ready pose (default initial joints): gripper pointing down, E 0.25 m above the ball's start:
    q_ready = 2.720965238 -1.446892867 1.535335141 -1.659238601 -1.570796327 -1.991423743
    E = (0.55, -0.1, 0.6) in 0, R[0 <- E] = diag(1, -1, -1).

  Conveyor (the same machine as in irp6.xml, 0.25 m nearer the base): ball centre at
    (0.55, -0.1 + s, 0.35), s = slide position along world +y (travel 0..0.2 m, joint range
    -0.05..0.25); ball radius 0.03, rgba 0 0 1 1 (the only blue thing).

  Decoy (for fault injection): a mocap body "decoy" with a sphere geom, hidden (alpha 0, below
    the floor) unless shown in the ball's blue; no joint, no contact.

  Cameras (MuJoCo: looks along -z, y up; OpenCV pose = MuJoCo pose * diag(1, -1, -1)):
    R_ur5e_scene (SAC), fovy 45: at (1.0, 0, 1.6) in 0, optical axis towards (0.55, 0, 0.35);
      T[0 <- C] (OpenCV axes) = [[0, 0.940887411869, -0.338719468273, 1.0 ],
                                 [1, 0,               0,              0   ],
                                 [0, -0.338719468273, -0.940887411869, 1.60],
                                 [0, 0, 0, 1]]
    R_ur5e_hand (EIH), fovy 55: on the gripper, 0.06 m behind and 0.05 m above the TCP:
      T[E <- C] (OpenCV axes) = translation (-0.06, 0, -0.05), rotation identity (looks along E z).
-->
<mujoco model="ur5e_conveyor">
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
    <numeric name="motor_offset" data="0.35 -1.2 2.05 -0.6 1.45 -2.7"/>
  </custom>

  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="link">
      <geom rgba="0.82 0.82 0.82 1"/>
    </default>
    <default class="cap">
      <geom rgba="0.49 0.68 0.80 1"/>
    </default>
    <default class="dark">
      <geom rgba="0.2 0.2 0.2 1"/>
    </default>
    <default class="conveyor">
      <geom rgba="0.75 0.75 0.75 1"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0.3 0 3.0" dir="0 0 -1" directional="true" diffuse="0.5 0.5 0.5" ambient="0.15 0.15 0.15" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.55 0.55 0.55 1"/>

    <!-- SAC camera R_ur5e_scene: pos (1.0, 0, 1.6), looking at (0.55, 0, 0.35). -->
    <camera name="R_ur5e_scene" pos="1.0 0 1.6" xyaxes="0 1 0 -0.940887411869 0 0.338719468273" fovy="45"/>

    <!-- ===================== UR5e (DH frames, see above) ===================== -->
    <body name="ur5e_base" pos="0 0 0">
      <geom name="pedestal" class="dark" type="cylinder" size="0.12 0.15" pos="0 0 0.15"/>
      <geom name="base" class="cap" type="cylinder" size="0.075 0.045" pos="0 0 0.345"/>
      <!-- the robot's base flange (DH frame 0 of the manufacturer) on the pedestal, 0.3 m up -->
      <body name="shoulder_link" pos="0 0 0.3" gravcomp="1">
        <joint name="shoulder_pan" type="hinge" axis="0 0 1" range="-6.2832 6.2832" armature="2"/>
        <inertial pos="0 0 0.1625" mass="3.7" diaginertia="0.0103 0.0103 0.0067"/>
        <geom name="shoulder" class="cap" type="cylinder" size="0.06 0.06" pos="0 0 0.12"/>
        <!-- shoulder_lift axis (body frame z of upper_arm_link) at (0, 0, 0.1625) -->
        <body name="upper_arm_link" pos="0 0 0.1625" quat="0.707106781187 0.707106781187 0 0" gravcomp="1">
          <joint name="shoulder_lift" type="hinge" axis="0 0 1" range="-6.2832 6.2832" armature="3.5"/>
          <inertial pos="-0.2125 0 0.138" mass="8.393" diaginertia="0.0151 0.1339 0.1339"/>
          <geom name="shoulder_housing" class="cap" type="cylinder" size="0.06 0.075" pos="0 0 0.075"/>
          <geom name="upper_arm" class="link" type="capsule" size="0.054" fromto="-0.05 0 0.138 -0.375 0 0.138"/>
          <body name="forearm_link" pos="-0.425 0 0" gravcomp="1">
            <joint name="elbow" type="hinge" axis="0 0 1" range="-3.1416 3.1416" armature="1.4"/>
            <inertial pos="-0.196 0 0.007" mass="2.275" diaginertia="0.0041 0.0312 0.0312"/>
            <geom name="elbow_housing" class="cap" type="cylinder" size="0.05 0.07" pos="0 0 0.07"/>
            <geom name="forearm" class="link" type="capsule" size="0.04" fromto="-0.05 0 0.007 -0.35 0 0.007"/>
            <body name="wrist_1_link" pos="-0.3922 0 0" gravcomp="1">
              <joint name="wrist_1" type="hinge" axis="0 0 1" range="-6.2832 6.2832" armature="0.2"/>
              <inertial pos="0 0 0.1333" mass="1.219" diaginertia="0.0026 0.0026 0.0022"/>
              <geom name="wrist_1_housing" class="cap" type="cylinder" size="0.04 0.07" pos="0 0 0.07"/>
              <body name="wrist_2_link" pos="0 0 0.1333" quat="0.707106781187 0.707106781187 0 0" gravcomp="1">
                <joint name="wrist_2" type="hinge" axis="0 0 1" range="-6.2832 6.2832" armature="0.15"/>
                <inertial pos="0 0 0.0997" mass="1.219" diaginertia="0.0026 0.0026 0.0022"/>
                <geom name="wrist_2_housing" class="cap" type="cylinder" size="0.04 0.05" pos="0 0 0.05"/>
                <body name="wrist_3_link" pos="0 0 0.0997" quat="0.707106781187 -0.707106781187 0 0" gravcomp="1">
                  <joint name="wrist_3" type="hinge" axis="0 0 1" range="-6.2832 6.2832" armature="0.1"/>
                  <inertial pos="0 0 0.16" mass="1.1" diaginertia="0.004 0.004 0.001"/>
                  <geom name="wrist_3_housing" class="cap" type="cylinder" size="0.04 0.045" pos="0 0 0.045"/>
                  <!-- tool flange at z = 0.0996 (DH frame 6); the gripper on it -->
                  <geom name="flange" class="dark" type="cylinder" size="0.032 0.005" pos="0 0 0.1046"/>
                  <geom name="gripper_palm" class="dark" type="box" size="0.035 0.045 0.035" pos="0 0 0.1446"/>
                  <geom name="finger_l" class="link" type="box" size="0.008 0.006 0.03" pos="0 0.03 0.2196"/>
                  <geom name="finger_r" class="link" type="box" size="0.008 0.006 0.03" pos="0 -0.03 0.2196"/>
                  <geom name="eih_housing" class="dark" type="box" size="0.015 0.02 0.025" pos="-0.06 0 0.172"/>
                  <site name="E" pos="0 0 0.2496" size="0.005" rgba="1 0 0 1"/>
                  <!-- EIH camera R_ur5e_hand: in E at (-0.06, 0, -0.05), looking along E z. -->
                  <camera name="R_ur5e_hand" pos="-0.06 0 0.1996" quat="0 1 0 0" fovy="55"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- ===================== conveyor (separate machine) ===================== -->
    <body name="conveyor" pos="0.55 0 0">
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

    <!-- decoy: a second blue ball, hidden unless a fault shows it -->
    <body name="decoy" mocap="true" pos="0.55 0 -1">
      <geom name="decoy" type="sphere" size="0.015" rgba="0.5 0.5 0.5 0"/>
    </body>
  </worldbody>

  <actuator>
    <!-- Motor position servos on the motor shaft: length = gear*q, ctrl = m - motor_offset.
         Joint-space stiffness kp*gear^2, damping kv*gear^2: natural frequency ~1200 rad/s,
         damping ratio ~1.6 at the ready pose (discrete-time response: ~93 % of a step after
         5 ms, no overshoot). ctrlrange = gear * joint range. -->
    <position name="m1" joint="shoulder_pan" gear="101" kp="473.2" kv="1.262" ctrlrange="-634.6 634.6"/>
    <position name="m2" joint="shoulder_lift" gear="101" kp="834.2" kv="2.225" ctrlrange="-634.6 634.6"/>
    <position name="m3" joint="elbow" gear="101" kp="326.9" kv="0.8717" ctrlrange="-317.3 317.3"/>
    <position name="m4" joint="wrist_1" gear="101" kp="36.7" kv="0.09788" ctrlrange="-634.6 634.6"/>
    <position name="m5" joint="wrist_2" gear="101" kp="26.02" kv="0.0694" ctrlrange="-634.6 634.6"/>
    <position name="m6" joint="wrist_3" gear="101" kp="14.26" kv="0.03802" ctrlrange="-634.6 634.6"/>
    <!-- Conveyor drive (the conveyor's own controller sets ctrl from x(t)). -->
    <position name="conveyor_drive" joint="conveyor_slide" kp="20000" kv="400" ctrlrange="-0.05 0.25"/>
  </actuator>
</mujoco>
