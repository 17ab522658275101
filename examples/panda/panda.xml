<!--
  Franka Emika Panda (7 DOF) with the Franka Hand, an eye-in-hand camera on the hand
  (R_panda_hand), the paper's conveyor carrying a blue ball, the decoy, and a stand-alone camera
  above the conveyor (R_panda_scene).  Loaded by MuJoCo (simulation, rendering) and by Pinocchio
  (kinematics of the subtree "panda_base": joints joint1 .. joint7 and the site "E").
  Laid out like spec/irp6.xml; primitive geometry only (capsules, cylinders, boxes).

  Units: metres, radians, seconds.  World frame == robot base frame "0" (base at the origin, z up).
  Arm joints are qpos[0..6] (same order in Pinocchio); the conveyor slide is qpos[7].
  Contacts are disabled (contype/conaffinity 0): nothing in the tasks needs them.

  Kinematics: Franka Emika's published parameters (modified DH after Craig, frame i from frame
  i-1 by Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)), so joint angles are the real robot's:
      i   a_{i-1} (m)  d_i (m)  alpha_{i-1}   range (rad)
      1    0           0.333     0            -2.8973  2.8973
      2    0           0        -pi/2         -1.7628  1.7628
      3    0           0.316     pi/2         -2.8973  2.8973
      4    0.0825      0         pi/2         -3.0718 -0.0698
      5   -0.0825      0.384    -pi/2         -2.8973  2.8973
      6    0           0         pi/2         -0.0175  3.7525
      7    0.088       0         pi/2         -2.8973  2.8973
      flange: 0.107 m along z of frame 7
    Body "link<i>" carries joint i about its own z axis at pos (a, -d sin alpha, d cos alpha),
    quat Rx(alpha) in body i-1.
    Tool: the Franka Hand, rotated -pi/4 about the flange's z axis, TCP 0.1034 m from the flange.
    Site E: the TCP with the hand's orientation: z = approach axis (out of the hand), y = the
    fingers' travel.

  Drives: motor shaft position (encoder) m = gear * q + motor_offset.
    gear         = 100 100 100 100 100 100 100      (Franka does not publish its ratios: representative)
    motor_offset = 0.8 -1.6 2.4 -0.4 1.1 -2.2 0.5   (rad of motor shaft, custom numeric below)
    MuJoCo position actuators act on the motor shaft (actuator length = gear*q, ctrl = m - offset,
    ctrlrange = gear * joint range); joint armature (reflected rotor inertia) dominates the link
    inertia; kp, kv give ~1200 rad/s natural frequency, damping ratio ~1.6 at the ready pose
    (a small step is ~93 % done after 5 ms, no overshoot), as irp6.xml's; gravcomp="1" on all
    arm bodies.  Link masses and centres of mass: Franka's published dynamic parameters, rounded.

  Ready pose (default initial joints): gripper pointing down, E 0.25 m above the ball's start:
    q_ready = -0.091879247 -0.081670226 -0.103889378 -2.239716424 -0.010165542 2.158460755 0.595609446
    E = (0.5, -0.1, 0.6) in 0, R[0 <- E] = diag(1, -1, -1).

  Conveyor (the same machine as in irp6.xml, 0.3 m nearer the base): ball centre at
    (0.5, -0.1 + s, 0.35), s = slide position along world +y (travel 0..0.2 m, joint range
    -0.05..0.25); ball radius 0.03, rgba 0 0 1 1 (the only blue thing).

  Decoy (for fault injection): a mocap body "decoy" with a sphere geom, hidden (alpha 0, below
    the floor) unless shown in the ball's blue; no joint, no contact.

  Cameras (MuJoCo: looks along -z, y up; OpenCV pose = MuJoCo pose * diag(1, -1, -1)):
    R_panda_scene (SAC), fovy 45: at (0.95, 0, 1.6) in 0, optical axis towards (0.5, 0, 0.35);
      T[0 <- C] (OpenCV axes) = [[0, 0.940887411869, -0.338719468273, 0.95],
                                 [1, 0,               0,              0   ],
                                 [0, -0.338719468273, -0.940887411869, 1.60],
                                 [0, 0, 0, 1]]
    R_panda_hand (EIH), fovy 55: on the hand, 0.055 m beside and 0.06 m above the TCP:
      T[E <- C] (OpenCV axes) = translation (-0.055, 0, -0.06), rotation identity (looks along E z).
-->
<mujoco model="panda_conveyor">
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
    <numeric name="motor_offset" data="0.8 -1.6 2.4 -0.4 1.1 -2.2 0.5"/>
  </custom>

  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="link">
      <geom rgba="0.93 0.93 0.93 1"/>
    </default>
    <default class="dark">
      <geom rgba="0.25 0.25 0.25 1"/>
    </default>
    <default class="conveyor">
      <geom rgba="0.75 0.75 0.75 1"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0.3 0 3.0" dir="0 0 -1" directional="true" diffuse="0.5 0.5 0.5" ambient="0.15 0.15 0.15" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.55 0.55 0.55 1"/>

    <!-- SAC camera R_panda_scene: pos (0.95, 0, 1.6), looking at (0.5, 0, 0.35). -->
    <camera name="R_panda_scene" pos="0.95 0 1.6" xyaxes="0 1 0 -0.940887411869 0 0.338719468273" fovy="45"/>

    <!-- ===================== Franka Panda (modified DH frames, see above) ===================== -->
    <body name="panda_base" pos="0 0 0">
      <geom name="pedestal" class="dark" type="cylinder" size="0.12 0.15" pos="0 0 0.15"/>
      <geom name="link0" class="link" type="cylinder" size="0.09 0.07" pos="-0.03 0 0.37"/>
      <geom name="link0_top" class="dark" type="cylinder" size="0.07 0.02" pos="0 0 0.46"/>
      <!-- link0 (the robot's base, frame 0 of the manufacturer's parameters) on the pedestal, 0.3 m up -->
      <body name="link1" pos="0 0 0.633" gravcomp="1">
        <joint name="joint1" type="hinge" axis="0 0 1" range="-2.8973 2.8973" armature="1.8"/>
        <inertial pos="0.0039 0.0021 -0.175" mass="4.971" diaginertia="0.703 0.706 0.009"/>
        <geom name="link1" class="link" type="capsule" size="0.06" fromto="0 0 -0.15 0 0 -0.03"/>
        <geom name="joint2_housing" class="link" type="cylinder" size="0.06 0.06" zaxis="0 1 0"/>
        <body name="link2" pos="0 0 0" quat="0.707106781187 -0.707106781187 0 0" gravcomp="1">
          <joint name="joint2" type="hinge" axis="0 0 1" range="-1.7628 1.7628" armature="2.8"/>
          <inertial pos="-0.0031 -0.0287 0.0035" mass="0.647" diaginertia="0.008 0.028 0.026"/>
          <geom name="link2" class="link" type="capsule" size="0.06" fromto="0 -0.05 0 0 -0.2 0"/>
          <body name="link3" pos="0 -0.316 0" quat="0.707106781187 0.707106781187 0 0" gravcomp="1">
            <joint name="joint3" type="hinge" axis="0 0 1" range="-2.8973 2.8973" armature="1.9"/>
            <inertial pos="0.0275 0.0393 -0.0665" mass="3.229" diaginertia="0.037 0.036 0.011"/>
            <geom name="link3" class="link" type="capsule" size="0.055" fromto="0 0 -0.1 0 0 -0.02"/>
            <geom name="joint4_housing" class="dark" type="cylinder" size="0.055 0.055" pos="0.0825 0 0" zaxis="0 1 0"/>
            <body name="link4" pos="0.0825 0 0" quat="0.707106781187 0.707106781187 0 0" gravcomp="1">
              <joint name="joint4" type="hinge" axis="0 0 1" range="-3.0718 -0.0698" armature="1.5"/>
              <inertial pos="-0.0532 0.1044 0.0275" mass="3.588" diaginertia="0.026 0.016 0.021"/>
              <geom name="link4" class="link" type="capsule" size="0.055" fromto="0 0.02 0 -0.0825 0.12 0"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.707106781187 -0.707106781187 0 0" gravcomp="1">
                <joint name="joint5" type="hinge" axis="0 0 1" range="-2.8973 2.8973" armature="0.3"/>
                <inertial pos="-0.012 0.041 -0.0384" mass="1.226" diaginertia="0.036 0.032 0.009"/>
                <geom name="link5" class="link" type="capsule" size="0.05" fromto="0 0 -0.26 0 0 -0.06"/>
                <geom name="joint6_housing" class="link" type="cylinder" size="0.05 0.05" zaxis="0 1 0"/>
                <body name="link6" pos="0 0 0" quat="0.707106781187 0.707106781187 0 0" gravcomp="1">
                  <joint name="joint6" type="hinge" axis="0 0 1" range="-0.0175 3.7525" armature="0.3"/>
                  <inertial pos="0.0601 -0.0141 -0.0105" mass="1.667" diaginertia="0.002 0.004 0.005"/>
                  <geom name="link6" class="link" type="capsule" size="0.045" fromto="0.01 0 0 0.088 0 0"/>
                  <body name="link7" pos="0.088 0 0" quat="0.707106781187 0.707106781187 0 0" gravcomp="1">
                    <joint name="joint7" type="hinge" axis="0 0 1" range="-2.8973 2.8973" armature="0.2"/>
                    <inertial pos="0.0105 -0.0043 0.0916" mass="1.465" diaginertia="0.006 0.006 0.002"/>
                    <geom name="link7" class="dark" type="cylinder" size="0.045 0.0535" pos="0 0 0.0535"/>
                    <!-- Franka Hand on the flange (z = 0.107), rotated -pi/4 about z -->
                    <geom name="hand" class="link" type="box" size="0.025 0.1 0.03" pos="0 0 0.137" quat="0.923879532511 0 0 -0.382683432365"/>
                    <geom name="finger_l" class="dark" type="box" size="0.01 0.008 0.027" pos="0.0212 0.0212 0.1834" quat="0.923879532511 0 0 -0.382683432365"/>
                    <geom name="finger_r" class="dark" type="box" size="0.01 0.008 0.027" pos="-0.0212 -0.0212 0.1834" quat="0.923879532511 0 0 -0.382683432365"/>
                    <geom name="eih_housing" class="dark" type="box" size="0.012 0.03 0.015" pos="-0.0389 0.0389 0.1334" quat="0.923879532511 0 0 -0.382683432365"/>
                    <site name="E" pos="0 0 0.2104" quat="0.923879532511 0 0 -0.382683432365" size="0.005" rgba="1 0 0 1"/>
                    <!-- EIH camera R_panda_hand: in E at (-0.055, 0, -0.06), looking along E z. -->
                    <camera name="R_panda_hand" pos="-0.038890873 0.038890873 0.1504" quat="0 0.923879532511 -0.382683432365 0" fovy="55"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- ===================== conveyor (separate machine) ===================== -->
    <body name="conveyor" pos="0.5 0 0">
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
    <body name="decoy" mocap="true" pos="0.5 0 -1">
      <geom name="decoy" type="sphere" size="0.015" rgba="0.5 0.5 0.5 0"/>
    </body>
  </worldbody>

  <actuator>
    <!-- Motor position servos on the motor shaft: length = gear*q, ctrl = m - motor_offset.
         Joint-space stiffness kp*gear^2, damping kv*gear^2: natural frequency ~1200 rad/s,
         damping ratio ~1.6 at the ready pose (discrete-time response: ~93 % of a step after
         5 ms, no overshoot). ctrlrange = gear * joint range. -->
    <position name="m1" joint="joint1" gear="100" kp="431.9" kv="1.152" ctrlrange="-289.73 289.73"/>
    <position name="m2" joint="joint2" gear="100" kp="670.1" kv="1.787" ctrlrange="-176.28 176.28"/>
    <position name="m3" joint="joint3" gear="100" kp="451.7" kv="1.205" ctrlrange="-289.73 289.73"/>
    <position name="m4" joint="joint4" gear="100" kp="361.7" kv="0.9644" ctrlrange="-307.18 -6.98"/>
    <position name="m5" joint="joint5" gear="100" kp="46.12" kv="0.123" ctrlrange="-289.73 289.73"/>
    <position name="m6" joint="joint6" gear="100" kp="49.54" kv="0.1321" ctrlrange="-1.75 375.25"/>
    <position name="m7" joint="joint7" gear="100" kp="29.12" kv="0.07764" ctrlrange="-289.73 289.73"/>
    <!-- Conveyor drive (the conveyor's own controller sets ctrl from x(t)). -->
    <position name="conveyor_drive" joint="conveyor_slide" kp="20000" kv="400" ctrlrange="-0.05 0.25"/>
  </actuator>
</mujoco>
