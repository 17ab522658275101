% Agent a_1 of "Specification of visual servo structures" (Pomiary Automatyka Robotyka 2/2012) on a
% Franka Emika Panda (7 joints): the paper's spec/a1.spec with another arm E_1
% (examples/panda/panda.xml), a stand-alone camera R_{1,1} above the conveyor (SAC) and a camera
% R_{1,2} on the hand (EIH). Only the virtual effector's memory (kinematic model, gear, encoder
% offsets, initial joints), the devices, the camera poses, the trajectory, the workspace and the
% size of the joint vectors (vector[7]) differ from a1.spec: c_1's and the receptors' functions are
% the paper's, unchanged. Units: metres, radians, seconds. Frames: 0 robot base (the foot of its
% pedestal), E end-effector, C camera, O object; qualifiers c current, d desired, d' realisable
% desired, p previous.

library geometry   = easpec.runtime.ops.geometry
library kinematics = easpec.runtime.ops.kinematics
library motion     = easpec.runtime.ops.motion
library vision     = easpec.runtime.ops.vision
library conditions = easpec.runtime.ops.conditions

type CameraFrame    = record { image : image[?, ?, 3], K : matrix[3, 3] }
type KinematicModel = opaque "easpec.runtime.ops.kinematics:KinematicModel"

% ---- operations: signatures the checker knows, bound to Python callables in runtime/ ----
operation pose(x: real, y: real, z: real, roll: real, pitch: real, yaw: real) -> T[?a <- ?b] = geometry.pose
operation aligned(p: P[?a <- ?b]) -> T[?a <- ?b] = geometry.aligned
operation waypoint(trajectory: trajectory[T[?a <- ?b]], k: int) -> T[?a <- ?b] = geometry.waypoint
operation next_waypoint(trajectory: trajectory[T[?a <- ?b]], k: int, pose: T[?a <- ?c], tolerance: real) -> int = geometry.next_waypoint

operation load_kinematic_model(name: string) -> KinematicModel = kinematics.load_kinematic_model
operation motors_to_joints(m: vector[7], gear: vector[7], offset: vector[7]) -> vector[7] = kinematics.motors_to_joints
operation joints_to_motors(\Theta: vector[7], gear: vector[7], offset: vector[7]) -> vector[7] = kinematics.joints_to_motors
operation forward_kinematics(model: KinematicModel, \Theta: vector[7]) -> T[0 <- ?e] = kinematics.forward_kinematics
operation inverse_kinematics(model: KinematicModel, pose: T[0 <- ?e], \Theta_p: vector[7]) -> optional[vector[7]] = kinematics.inverse_kinematics
operation admissible_joints(model: KinematicModel, \Theta: optional[vector[7]]) -> optional[vector[7]] = motion.admissible_joints

% The realisable-increment reduction (Sections 5.2, 5.4, 5.5): a proportional servo law, then the
% velocity and acceleration bounds of one time quantum, against the increment sent one period
% before (`previous`, which ends where this one starts). No increment (no target): stop.
operation realisable_increment(increment: optional[T[?c <- ?d]], gain: real, previous: T[?q <- ?c],
    dt: real, v_max: real, \omega_max: real, a_max: real,
    \varepsilon_max: real) -> T[?c <- ?r] = motion.realisable_increment
% The workspace the servos may not leave (MRROC++'s object follower: a box for the gripper position,
% a cone of allowed approach directions): a target outside stops the arm at the boundary.
operation limit_to_workspace(increment: T[?c <- ?d], pose_c: T[0 <- ?c], box_min: vector[3],
    box_max: vector[3], approach: vector[3], cone: real) -> T[?c <- ?d] = motion.limit_to_workspace

operation classify_colour(image: image[?, ?, 3], low: vector[3], high: vector[3]) -> binary[?, ?] = vision.classify_colour
operation segment(binary: binary[?, ?]) -> segments = vision.segment
operation describe_segments(segments: segments) -> features = vision.describe_segments
operation select_ball(features: features, min_area: real, max_aspect_deviation: real, max_hu1_deviation: real) -> optional[vector[12]] = vision.select_ball
operation ball_position(feature: vector[12], K: matrix[3, 3], radius: real, plane: vector[4]) -> optional[P[?c <- ?o]] = vision.ball_position
operation plane_in_camera(camera: T[0 <- ?c], height: real) -> vector[4] = vision.plane_in_camera
operation no_plane() -> vector[4] = vision.no_plane

% ---- for the invariants of the elements (as in spec/a1.spec): norms, finite values, joint limits ----
operation translation_norm(t: T[?a <- ?b]) -> real = conditions.translation_norm
operation rotation_norm(t: T[?a <- ?b]) -> real = conditions.rotation_norm
operation finite(v: vector[?]) -> bool = conditions.finite
operation finite_transform(t: T[?a <- ?b]) -> bool = conditions.finite_transform
operation within_joint_limits(model: KinematicModel, \Theta: vector[?]) -> bool = conditions.within_joint_limits
operation in_front(p: P[?a <- ?b]) -> bool = conditions.in_front
operation length(trajectory: trajectory[T[?a <- ?b]]) -> int = conditions.length

% ---- calibration of the scene (panda.xml; world.toml checks these against the model) ----
constant ^0_C T : T[0 <- C] = pose(0.95, 0.0, 1.6, -2.79603704, 0.0, 1.57079633)   % SAC camera R_{1,1}
constant h_O : real = 0.35                                                          % height of the ball's centre on the conveyor

agent a_1 {

  real effector E_1 {
    device "panda"
    period 2 ms
    input  ^e_x E_{1,1} : vector[7]      % desired motor shaft positions m_{d'}
    output ^e_y E_{1,1} : vector[7]      % encoder readings m_c
  }

  real receptor R_{1,1} {                % stand-alone camera above the scene (SAC)
    device "R_panda_scene"
    period 40 ms
    output ^r_y R_{1,1,1} : optional[CameraFrame]   % none: the frame was dropped
  }

  real receptor R_{1,2} {                % camera integrated with the gripper (EIH)
    device "R_panda_hand"
    period 40 ms
    output ^r_y R_{1,2,2} : optional[CameraFrame]
  }

  % ---- the virtual effector, shared by all three behaviours ----
  virtual effector e_{1,1} {
    period 2 ms
    input  ^E_x e_{1,1} : optional[vector[7]] within 10 ms   % m_c from the encoders of E_1
    input  ^c_x e_{1,1} : optional[T[E_p <- E_{d'}]]   % realisable increment from c_1 (none before the first)
    output ^E_y e_{1,1} : vector[7]           % m_{d'} to the motor drives of E_1
    output ^c_y e_{1,1} : optional[T[0 <- E_c]]    % current pose of the end-effector, to c_1
    output ^c_y e_{1,1,2} : T[0 <- E_p]            % the pose just commanded, to c_1 (as MRROC++'s EDP)
    memory ^e e_{1,1} {
      model    : KinematicModel = load_kinematic_model("panda")
      gear     : vector[7] = [100, 100, 100, 100, 100, 100, 100]
      offset   : vector[7] = [0.8, -1.6, 2.4, -0.4, 1.1, -2.2, 0.5]
      \Theta_p : vector[7] = [-0.091879247, -0.081670226, -0.103889378, -2.239716424, -0.010165542, 2.158460755, 0.595609446]
    }

    % Fig. 5: proprioception; and, as MRROC++'s EDP also reports it, the pose just commanded (the one
    % the next increment is composed with, Fig. 6), so that c_1 bounds the commanded motion itself.
    % It repeats the computation of ^{e,E}f_{1,1}; the generated step computes it once.
    function ^{e,c}f_{1,1} {
      \Theta_c = motors_to_joints(^E_x e_{1,1}^i, ^e e_{1,1}^i.gear, ^e e_{1,1}^i.offset)
      ^c_y e_{1,1}^{i+1} = forward_kinematics(^e e_{1,1}^i.model, \Theta_c)
      ^0_E T_p : T[0 <- E_p] = forward_kinematics(^e e_{1,1}^i.model, ^e e_{1,1}^i.\Theta_p)
      ^0_E T_{d'} = ^0_E T_p * ^c_x e_{1,1}^i
      ^c_y e_{1,1,2}^{i+1} = forward_kinematics(^e e_{1,1}^i.model, admissible_joints(^e e_{1,1}^i.model,
          inverse_kinematics(^e e_{1,1}^i.model, ^0_E T_{d'}, ^e e_{1,1}^i.\Theta_p)) ?? ^e e_{1,1}^i.\Theta_p)
    }

    % Fig. 6: control of the real effector. The paper composes the increment with the pose measured
    % by the encoders. A position servo lags its command, so commanding "measured pose + increment"
    % leaves the servo without stiffness, and with one period of delay the loop oscillates. As in
    % MRROC++'s EDP, the increment is applied to the pose last commanded (E_p), which the servo
    % tracks: \Theta_p in memory is the previous desired joint position (Fig. 7 keeps the measured one).
    function ^{e,E}f_{1,1} {
      ^0_E T_p : T[0 <- E_p] = forward_kinematics(^e e_{1,1}^i.model, ^e e_{1,1}^i.\Theta_p)
      ^0_E T_{d'} = ^0_E T_p * ^c_x e_{1,1}^i
      % the remembered \Theta_p picks the inverse-kinematics solution; the command is finite and
      % within the joint limits, or (unreachable pose, bad input) e_{1,1} holds the last one
      \Theta_{d'} = admissible_joints(^e e_{1,1}^i.model,
          inverse_kinematics(^e e_{1,1}^i.model, ^0_E T_{d'}, ^e e_{1,1}^i.\Theta_p)) ?? ^e e_{1,1}^i.\Theta_p
      ^E_y e_{1,1}^{i+1} = joints_to_motors(\Theta_{d'}, ^e e_{1,1}^i.gear, ^e e_{1,1}^i.offset)
    }

    % Fig. 7: memory of the joint positions, here the ones just commanded (see Fig. 6). It repeats
    % the computation of ^{e,E}f_{1,1}, as the paper allows; the generated step computes it once.
    function ^{e,e}f_{1,1} {
      ^0_E T_p : T[0 <- E_p] = forward_kinematics(^e e_{1,1}^i.model, ^e e_{1,1}^i.\Theta_p)
      ^0_E T_{d'} = ^0_E T_p * ^c_x e_{1,1}^i
      ^e e_{1,1}^{i+1}.\Theta_p = admissible_joints(^e e_{1,1}^i.model,
          inverse_kinematics(^e e_{1,1}^i.model, ^0_E T_{d'}, ^e e_{1,1}^i.\Theta_p)) ?? ^e e_{1,1}^i.\Theta_p
    }

    % Invariants of one step (spec-test checks them on drawn snapshots, spec-run at every step):
    % finite inputs give a finite command, and the joints commanded and remembered stay within the
    % model's limits (MRROC++'s EDP refuses a command outside them; here e_{1,1} holds the last one).
    invariant finite_command {
      assume: (finite(^E_x e_{1,1}) ?? true) and (finite_transform(^c_x e_{1,1}) ?? true) and
          finite(^e e_{1,1}.\Theta_p)
      holds: finite(^E_y e_{1,1}^{i+1})
    }
    invariant joints_within_limits {
      assume: within_joint_limits(^e e_{1,1}.model, ^e e_{1,1}.\Theta_p)
      holds: within_joint_limits(^e e_{1,1}.model, ^e e_{1,1}^{i+1}.\Theta_p) and
          within_joint_limits(^e e_{1,1}.model,
              motors_to_joints(^E_y e_{1,1}^{i+1}, ^e e_{1,1}.gear, ^e e_{1,1}.offset))
    }
  }

  % ---- the virtual receptor of the SAC camera; r_{1,2} below is the same definition ----
  virtual receptor r_{1,1} {
    period 40 ms
    input  ^R_x r_{1,1,1} : optional[CameraFrame] within 60 ms   % a dropped or late frame: no target
    output ^c_y r_{1,1}   : optional[P[C <- O_c]]   % none: no ball in view
    memory ^r r_{1,1} {
      hsv_low   : vector[3] = [100, 120, 40]
      hsv_high  : vector[3] = [140, 255, 255]
      min_area  : real = 12
      aspect    : real = 0.5                         % allowed |width/height - 1|
      hu_1      : real = 0.03                        % allowed |hu1 - 1/(2 pi)|
      radius    : real = 0.03                        % of the ball
      % The ball's centre lies on the conveyor's plane z_0 = h_O: intersecting the viewing ray with
      % it is far more precise than depth from apparent size for a camera over a metre away.
      plane     : vector[4] = plane_in_camera(^0_C T, h_O)
    }

    function ^{r,c}f_{1,1} {                  % Fig. 9: aggregation
      ^C I_B = classify_colour(^R_x r_{1,1,1}^i.image, ^r r_{1,1}^i.hsv_low, ^r r_{1,1}^i.hsv_high)
      ^C S   = segment(^C I_B)
      ^C F   = describe_segments(^C S)
      ^C F_O = select_ball(^C F, ^r r_{1,1}^i.min_area, ^r r_{1,1}^i.aspect, ^r r_{1,1}^i.hu_1)
      ^c_y r_{1,1}^{i+1} = ball_position(^C F_O, ^R_x r_{1,1,1}^i.K, ^r r_{1,1}^i.radius, ^r r_{1,1}^i.plane)
    }
    % the estimate is none (no ball in view) or in front of the camera
    invariant in_front_of_the_camera: in_front(^c_y r_{1,1}^{i+1}) ?? true
  }

  % The eye-in-hand camera moves with the gripper, so no fixed plane is known: depth from size.
  virtual receptor r_{1,2} like r_{1,1} (R_{1,1} -> R_{1,2}, C -> C_H) {   % the EIH camera's frame is C_H
    init plane = no_plane()
  }

  % ---- the control subsystem ----
  control subsystem c_1 {
    period 2 ms phase 1 ms                         % half a period after e_{1,1}: c_1 -> e_{1,1} in one period
    input  ^e_x c_{1,1} : optional[T[0 <- E_c]] within 10 ms    % from e_{1,1}: the measured pose
    input  ^e_x c_{1,1,2} : optional[T[0 <- E_p]] within 10 ms  % from e_{1,1}: the pose last commanded
    input  ^r_x c_{1,1} : optional[P[C <- O_c]] within 100 ms   % from r_{1,1} (SAC); older: no target
    input  ^r_x c_{1,2} : optional[P[C_H <- O_c]] within 100 ms   % from r_{1,2} (EIH), in its camera's frame
    output ^e_y c_{1,1} : optional[T[E_p <- E_{d'}]]             % to e_{1,1}; none: hold
    memory ^c c_1 {
      ^0_C T   : T[0 <- C] = ^0_C T                                  % pose of the SAC camera
      ^E_C T   : T[E_c <- C_H] = pose(-0.055, 0.0, -0.06, 0.0, 0.0, 0.0)  % EIH camera in the gripper
      ^E_O T_d : T[E_d <- O_c] = pose(0.0, 0.0, 0.25, 0.0, 0.0, 0.0)  % ball 0.25 m ahead of the gripper
      trajectory : trajectory[T[0 <- E_d]] = [
          pose(0.50, 0.00, 0.55, 3.14159265, 0.0, 0.0),
          pose(0.40, 0.10, 0.50, 3.14159265, 0.0, 0.3),
          pose(0.45, 0.05, 0.55, 3.14159265, 0.0, 0.1)]
      k          : int = 0                                           % current waypoint
      tolerance  : real = 0.00005                                     % reach a waypoint (nearly) at rest
      % the increment c_1 sent last (what is E_{d'} at i is E_p at i+1, E_p is E_{pp}): the bounds
      % are applied against it, the commanded velocity, so they hold on the command itself
      ^E T_{d',p} : T[E_{pp} <- E_p] = pose(0, 0, 0, 0, 0, 0)       % at rest
      \lambda_P  : real = 40                                         % servo gains, 1/s
      \lambda_S  : real = 25                                         % SAC: the target is absolute
      \lambda_H  : real = 12                                         % EIH: the target moves with the camera
      v_max      : real = 0.3                                        % bounds of MRROC++'s object follower
      \omega_max : real = 0.5
      a_max      : real = 1.0
      \varepsilon_max : real = 2.0
      box_min    : vector[3] = [0.25, -0.30, 0.45]                   % workspace of the servos
      box_max    : vector[3] = [0.65, 0.30, 0.70]
      approach   : vector[3] = [0, 0, -1]                            % gripper pointing down ...
      cone       : real = 0.35                                       % ... within 20 degrees
    }

    % Fig. 8: position motion through the trajectory held in memory.
    % The paper writes ^E T_{d,c} = (^0_E T_d)^{-1} ^0_E T_c, the pose of E_c in E_d; the virtual
    % effector composes ^0_E T_p ^E T_{d',p} (Fig. 6), which needs the pose of E_d in E_p, the pose
    % it last commanded (e_{1,1} reports it): the inverse, from E_p.
    function ^{c,e}f_{1,1} {
      ^0_E T_d : T[0 <- E_d] = waypoint(^c c_1^i.trajectory, ^c c_1^i.k)
      ^E T_{d,p} = ^e_x c_{1,1,2}^i^{-1} * ^0_E T_d
      ^e_y c_{1,1}^{i+1} = realisable_increment(^E T_{d,p}, ^c c_1^i.\lambda_P, ^c c_1^i.^E T_{d',p},
          period, ^c c_1^i.v_max, ^c c_1^i.\omega_max, ^c c_1^i.a_max, ^c c_1^i.\varepsilon_max)
    }
    % the memory of the increment repeats ^{c,e}f's computation (the generated step computes it once)
    function ^{c,c}f_{1,1} {
      ^c c_1^{i+1}.k = next_waypoint(^c c_1^i.trajectory, ^c c_1^i.k, ^e_x c_{1,1}^i, ^c c_1^i.tolerance) ?? ^c c_1^i.k
      ^0_E T_d : T[0 <- E_d] = waypoint(^c c_1^i.trajectory, ^c c_1^i.k)
      ^E T_{d,p} = ^e_x c_{1,1,2}^i^{-1} * ^0_E T_d
      ^c c_1^{i+1}.^E T_{d',p} = realisable_increment(^E T_{d,p}, ^c c_1^i.\lambda_P, ^c c_1^i.^E T_{d',p},
          period, ^c c_1^i.v_max, ^c c_1^i.\omega_max, ^c c_1^i.a_max, ^c c_1^i.\varepsilon_max)
    }

    % Fig. 10: PB-EOL-SAC. The paper's ^E T_{d,c} = ^E_O T_d (^0_O T_c)^{-1} ^0_E T_c is, again, the
    % pose of E_c in E_d; the increment is its inverse. It starts from the pose last commanded, E_p
    % (Fig. 6), so the ball is taken in E_p: (^0_E T_p)^{-1} ^0_E T_c ^E_O P_c with the paper's
    % ^E_O P_c = (^0_E T_c)^{-1} ^0_O P_c, that is (^0_E T_p)^{-1} ^0_O P_c. The ball's orientation is
    % undetermined, so the object frame takes the orientation of E_p: the servo keeps the commanded one.
    function ^{c,e}f_{1,2} {
      ^0_O P_c = ^c c_1^i.^0_C T * ^r_x c_{1,1}^i
      ^E_O P_p = ^e_x c_{1,1,2}^i^{-1} * ^0_O P_c
      % the desired pose is kept inside the workspace: a target outside stops the arm at its boundary
      ^E T_{d,p} = limit_to_workspace(aligned(^E_O P_p) * ^c c_1^i.^E_O T_d^{-1}, ^e_x c_{1,1,2}^i,
          ^c c_1^i.box_min, ^c c_1^i.box_max, ^c c_1^i.approach, ^c c_1^i.cone)
      ^e_y c_{1,1}^{i+1} = realisable_increment(^E T_{d,p}, ^c c_1^i.\lambda_S, ^c c_1^i.^E T_{d',p},
          period, ^c c_1^i.v_max, ^c c_1^i.\omega_max, ^c c_1^i.a_max, ^c c_1^i.\varepsilon_max)
    }
    function ^{c,c}f_{1,2} {
      ^0_O P_c = ^c c_1^i.^0_C T * ^r_x c_{1,1}^i
      ^E_O P_p = ^e_x c_{1,1,2}^i^{-1} * ^0_O P_c
      ^E T_{d,p} = limit_to_workspace(aligned(^E_O P_p) * ^c c_1^i.^E_O T_d^{-1}, ^e_x c_{1,1,2}^i,
          ^c c_1^i.box_min, ^c c_1^i.box_max, ^c c_1^i.approach, ^c c_1^i.cone)
      ^c c_1^{i+1}.^E T_{d',p} = realisable_increment(^E T_{d,p}, ^c c_1^i.\lambda_S, ^c c_1^i.^E T_{d',p},
          period, ^c c_1^i.v_max, ^c c_1^i.\omega_max, ^c c_1^i.a_max, ^c c_1^i.\varepsilon_max)
    }

    % Fig. 11: PB-EOL-EIH, ^E T_{d,c} = ^E_O T_d (^E_O T_c)^{-1} in the paper; inverted and taken
    % from the pose last commanded as above. The camera is on the gripper, so the ball is seen from
    % the measured pose E_c: in E_p it is (^0_E T_p)^{-1} ^0_E T_c ^E_O P_c.
    function ^{c,e}f_{1,3} {
      ^E_O P_c = ^c c_1^i.^E_C T * ^r_x c_{1,2}^i
      ^E_O P_p = ^e_x c_{1,1,2}^i^{-1} * ^e_x c_{1,1}^i * ^E_O P_c
      % the desired pose is kept inside the workspace: a target outside stops the arm at its boundary
      ^E T_{d,p} = limit_to_workspace(aligned(^E_O P_p) * ^c c_1^i.^E_O T_d^{-1}, ^e_x c_{1,1,2}^i,
          ^c c_1^i.box_min, ^c c_1^i.box_max, ^c c_1^i.approach, ^c c_1^i.cone)
      ^e_y c_{1,1}^{i+1} = realisable_increment(^E T_{d,p}, ^c c_1^i.\lambda_H, ^c c_1^i.^E T_{d',p},
          period, ^c c_1^i.v_max, ^c c_1^i.\omega_max, ^c c_1^i.a_max, ^c c_1^i.\varepsilon_max)
    }
    function ^{c,c}f_{1,3} {
      ^E_O P_c = ^c c_1^i.^E_C T * ^r_x c_{1,2}^i
      ^E_O P_p = ^e_x c_{1,1,2}^i^{-1} * ^e_x c_{1,1}^i * ^E_O P_c
      ^E T_{d,p} = limit_to_workspace(aligned(^E_O P_p) * ^c c_1^i.^E_O T_d^{-1}, ^e_x c_{1,1,2}^i,
          ^c c_1^i.box_min, ^c c_1^i.box_max, ^c c_1^i.approach, ^c c_1^i.cone)
      ^c c_1^{i+1}.^E T_{d',p} = realisable_increment(^E T_{d,p}, ^c c_1^i.\lambda_H, ^c c_1^i.^E T_{d',p},
          period, ^c c_1^i.v_max, ^c c_1^i.\omega_max, ^c c_1^i.a_max, ^c c_1^i.\varepsilon_max)
    }

    % Invariants under every behaviour: the increment is realisable, i.e. within the velocity bounds
    % of MRROC++'s object follower for one period (Sections 5.2, 5.4), and the current waypoint
    % stays one of the trajectory's.
    invariant increment_within_bounds {
      assume: ^c c_1.v_max >= 0 and ^c c_1.\omega_max >= 0
      holds: (translation_norm(^e_y c_{1,1}^{i+1}) ?? 0) <= ^c c_1.v_max * period + 1e-9 and
          (rotation_norm(^e_y c_{1,1}^{i+1}) ?? 0) <= ^c c_1.\omega_max * period + 1e-9
    }
    invariant waypoint_in_range {
      assume: 0 <= ^c c_1.k and ^c c_1.k < length(^c c_1.trajectory)
      holds: 0 <= ^c c_1^{i+1}.k and ^c c_1^{i+1}.k < length(^c c_1^{i+1}.trajectory)
    }

    behaviour position   { ^{c,e}f_{1,1} ^{c,c}f_{1,1} }
    behaviour pb_eol_sac { ^{c,e}f_{1,2} ^{c,c}f_{1,2} }
    behaviour pb_eol_eih { ^{c,e}f_{1,3} ^{c,c}f_{1,3} }
  }
}
