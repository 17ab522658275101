% Agent a_1 of "Specification of visual servo structures" (Pomiary Automatyka Robotyka 2/2012):
% one IRp-6 manipulator E_1, a stand-alone camera R_{1,1} fixed above the scene (SAC) and a
% camera R_{1,2} integrated with the gripper (EIH). Three behaviours of the control subsystem c_1:
% Cartesian position motion (Fig. 8), PB-EOL-SAC (Fig. 10) and PB-EOL-EIH (Fig. 11). The virtual
% effector e_{1,1} (Figs. 5-7) serves all three; one virtual receptor definition (Fig. 9) serves both
% servos. Units: metres, radians, seconds. Frames: 0 robot base, E end-effector, C camera, O object;
% qualifiers c current, d desired, d' realisable desired, p previous.

library geometry   = easpec.runtime.ops.geometry
library kinematics = easpec.runtime.ops.kinematics
library motion     = easpec.runtime.ops.motion
library vision     = easpec.runtime.ops.vision
library conditions = easpec.runtime.ops.conditions
library estimation = easpec.runtime.ops.estimation

type CameraFrame    = record { image : image[?, ?, 3], K : matrix[3, 3] }
type Segments       = opaque "easpec.runtime.values:Segments"   % the vision library's types: a segmentation,
type Features       = matrix[?, 12]                             % a row per segment (centre, size, area, Hu 1-7)
type BallCandidates = record { F : Features, K : matrix[3, 3] }   % every ball-like segment, largest first
type KinematicModel = opaque "easpec.runtime.ops.kinematics:KinematicModel"

% ---- operations: signatures the checker knows, bound to Python callables in runtime/ ----
operation pose(x: real, y: real, z: real, roll: real, pitch: real, yaw: real) -> T[?a <- ?b] = geometry.pose
operation aligned(p: P[?a <- ?b]) -> T[?a <- ?b] = geometry.aligned
operation waypoint(trajectory: trajectory[T[?a <- ?b]], k: int) -> T[?a <- ?b] = geometry.waypoint
operation next_waypoint(trajectory: trajectory[T[?a <- ?b]], k: int, pose: T[?a <- ?c], tolerance: real) -> int = geometry.next_waypoint

operation load_kinematic_model(name: string) -> KinematicModel = kinematics.load_kinematic_model
operation motors_to_joints(m: vector[6], gear: vector[6], offset: vector[6]) -> vector[6] = kinematics.motors_to_joints
operation joints_to_motors(\Theta: vector[6], gear: vector[6], offset: vector[6]) -> vector[6] = kinematics.joints_to_motors
operation forward_kinematics(model: KinematicModel, \Theta: vector[6]) -> T[0 <- ?e] = kinematics.forward_kinematics
operation inverse_kinematics(model: KinematicModel, pose: T[0 <- ?e], \Theta_p: vector[6]) -> optional[vector[6]] = kinematics.inverse_kinematics
operation admissible_joints(model: KinematicModel, \Theta: optional[vector[6]]) -> optional[vector[6]] = motion.admissible_joints

% The realisable-increment reduction (Sections 5.2, 5.4, 5.5): a proportional servo law, then the
% velocity and acceleration bounds of one time quantum, against the increment sent one period
% before (`previous`, which ends where this one starts). No increment (no target): stop.
operation realisable_increment(increment: optional[T[?c <- ?d]], gain: real, previous: T[?q <- ?c],
    dt: real, v_max: real, \omega_max: real, a_max: real,
    \varepsilon_max: real) -> T[?c <- ?r] = motion.realisable_increment
% The workspace the servos may not leave (MRROC++'s object follower: a box for the gripper position,
% a cone of allowed approach directions): a target outside stops the arm at the boundary.
operation limit_to_workspace(increment: T[?c <- ?d], pose_c: T[0 <- ?c], box_min: vector[3],
    box_max: vector[3], approach: V[0], cone: real) -> T[?c <- ?d] = motion.limit_to_workspace

operation classify_colour(image: image[?, ?, 3], low: vector[3], high: vector[3]) -> binary[?, ?] = vision.classify_colour
operation segment(binary: binary[?, ?]) -> Segments = vision.segment
operation describe_segments(segments: Segments) -> Features = vision.describe_segments
operation select_ball(features: Features, min_area: real, max_aspect_deviation: real, max_hu1_deviation: real) -> optional[vector[12]] = vision.select_ball
operation ball_position(feature: vector[12], K: matrix[3, 3], radius: real, plane: vector[4]) -> optional[P[?c <- ?o]] = vision.ball_position
operation plane_in_camera(camera: T[0 <- ?c], height: real) -> vector[4] = vision.plane_in_camera
operation no_plane() -> vector[4] = vision.no_plane

% ---- the predictive servos: the receptor delivers every ball-like segment, c_1 chooses the one
% nearest to where it predicts the ball, and estimates the ball's motion (its state in c_1's memory)
operation ball_candidates(features: Features, K: matrix[3, 3], min_area: real, max_aspect_deviation: real,
    max_hu1_deviation: real) -> optional[BallCandidates] = vision.ball_candidates
operation select_ball_near(candidates: BallCandidates, prediction: optional[P[?c <- ?o]], new: bool,
    gate: real) -> optional[vector[12]] = vision.select_ball_near
% an alpha-beta-gamma filter of a point (gamma = 0: constant velocity), one step: its position,
% velocity and acceleration at the next step, from a measurement z taken `latency` seconds before
% the step that reads it
operation tracked(p: optional[P[?a <- ?o]], v: V[?a], acc: V[?a], z: optional[P[?a <- ?o]], new: bool,
    since: real, dt: real, latency: real, \alpha: real, \beta: real, \gamma: real, coast: real)
    -> record { position : optional[P[?a <- ?o]], velocity : V[?a], acceleration : V[?a] } = estimation.tracked
% the ball's radius, estimated: the factor that puts a ball located by size on the plane z_0 = height
operation plane_scale(p: optional[P[?c <- ?o]], camera: optional[T[0 <- ?c]], height: real) -> optional[real] = estimation.plane_scale
operation rescaled(p: P[?a <- ?b], s: real) -> optional[P[?a <- ?b]] = estimation.rescaled
operation averaged(mean: real, sample: optional[real], new: bool, weight: real) -> real = estimation.averaged
% the proportional law plus the target's velocity (feed-forward), bounded as realisable_increment
operation tracking_increment(increment: optional[T[?c <- ?d]], velocity: optional[V[?c]], gain: real,
    previous: T[?q <- ?c], dt: real, v_max: real, \omega_max: real, a_max: real,
    \varepsilon_max: real) -> T[?c <- ?r] = motion.tracking_increment

% ---- for the conditions of behaviours: norms, and how long a condition has held (kept in memory) ----
operation position_norm(p: P[?a <- ?b]) -> real = conditions.position_norm
operation translation_norm(t: T[?a <- ?b]) -> real = conditions.translation_norm
operation rotation_norm(t: T[?a <- ?b]) -> real = conditions.rotation_norm
operation held_for(condition: bool, held: real, dt: real) -> real = conditions.held_for

% ---- for what the conveyor a_2 sends (spec/a2.spec): the servo's target moved ahead by the
% carrier's velocity (a velocity feed-forward) ----
operation lead(increment: T[?c <- ?d], pose_c: T[0 <- ?c], velocity: V[0], time: real) -> T[?c <- ?d] = motion.lead

% ---- for the invariants of the elements: finite values, joint limits, what is in front of a camera ----
operation finite(v: vector[?]) -> bool = conditions.finite
operation finite_transform(t: T[?a <- ?b]) -> bool = conditions.finite_transform
operation within_joint_limits(model: KinematicModel, \Theta: vector[?]) -> bool = conditions.within_joint_limits
operation in_front(p: P[?a <- ?b]) -> bool = conditions.in_front
operation length(trajectory: trajectory[T[?a <- ?b]]) -> int = conditions.length

% ---- calibration of the scene (spec/irp6.xml; tests check these against the model) ----
constant ^0_C T : T[0 <- C] = pose(1.25, 0.0, 1.6, -2.79603704, 0.0, 1.57079633)   % SAC camera R_{1,1}
constant h_O : real = 0.35                                                          % height of the ball's centre on the conveyor

agent a_1 {

  real effector E_1 {
    device "irp6"
    period 2 ms
    input  ^e_x E_{1,1} : vector[6]      % desired motor shaft positions m_{d'}
    output ^e_y E_{1,1} : vector[6]      % encoder readings m_c
  }

  real receptor R_{1,1} {                % stand-alone camera above the scene (SAC)
    device "R_1_1"
    period 40 ms
    output ^r_y R_{1,1,1} : optional[CameraFrame]   % none: the frame was dropped
    output ^r_y R_{1,1,3} : optional[CameraFrame]   % the same frame, to r_{1,3}
  }

  real receptor R_{1,2} {                % camera integrated with the gripper (EIH)
    device "R_1_2"
    period 40 ms
    output ^r_y R_{1,2,2} : optional[CameraFrame]
    output ^r_y R_{1,2,4} : optional[CameraFrame]   % the same frame, to r_{1,4}
  }

  % ---- the virtual effector, shared by all three behaviours ----
  virtual effector e_{1,1} {
    period 2 ms
    input  ^E_x e_{1,1} : optional[vector[6]] within 10 ms   % m_c from the encoders of E_1
    input  ^c_x e_{1,1} : optional[T[E_p <- E_{d'}]] within 10 ms   % realisable increment from c_1 (none before the first; older: c_1 hung or gone, hold)
    output ^E_y e_{1,1} : vector[6]           % m_{d'} to the motor drives of E_1
    output ^c_y e_{1,1} : optional[T[0 <- E_c]]    % current pose of the end-effector, to c_1
    output ^c_y e_{1,1,2} : T[0 <- E_p]            % the pose just commanded, to c_1 (as MRROC++'s EDP)
    memory ^e e_{1,1} {
      model    : KinematicModel = load_kinematic_model("irp6")
      gear     : vector[6] = [158, 120, 110, 90, 80, 60]
      offset   : vector[6] = [1.5, -2.25, 0.75, 3.1, -1.2, 2.4]
      \Theta_p : vector[6] = [-0.124355, 0.392076, -0.064057, -0.328019, 0.0, -0.124355]
    }

    % Fig. 7: memory of the joint positions, here the ones commanded (Fig. 6 below). The paper
    % composes the increment with the pose measured by the encoders. A position servo lags its
    % command, so commanding "measured pose + increment" leaves the servo without stiffness, and with
    % one period of delay the loop oscillates. As in MRROC++'s EDP, the increment is applied to the
    % pose last commanded (E_p), which the servo tracks: \Theta_p is the previous desired joint
    % position (Fig. 7 keeps the measured one). The remembered \Theta_p picks the inverse-kinematics
    % solution; the joints are finite and within the limits, or (unreachable pose, bad input)
    % e_{1,1} holds the last ones.
    function ^{e,e}f_{1,1} {
      ^0_E T_p : T[0 <- E_p] = forward_kinematics(^e e_{1,1}^i.model, ^e e_{1,1}^i.\Theta_p)
      ^0_E T_{d'} = ^0_E T_p * ^c_x e_{1,1}^i
      ^e e_{1,1}^{i+1}.\Theta_p = admissible_joints(^e e_{1,1}^i.model,
          inverse_kinematics(^e e_{1,1}^i.model, ^0_E T_{d'}, ^e e_{1,1}^i.\Theta_p)) ?? ^e e_{1,1}^i.\Theta_p
    }

    % Fig. 6: control of the real effector: the joints just remembered, \Theta_{d'}, as motor positions
    % (^e e_{1,1}^{i+1}.\Theta_p names the value ^{e,e}f_{1,1} computes: docs/language.md, "Values of
    % instant i+1 in a step")
    function ^{e,E}f_{1,1} {
      ^E_y e_{1,1}^{i+1} = joints_to_motors(^e e_{1,1}^{i+1}.\Theta_p, ^e e_{1,1}^i.gear, ^e e_{1,1}^i.offset)
    }

    % Fig. 5: proprioception; and, as MRROC++'s EDP also reports it, the pose just commanded (the one
    % the next increment is composed with, Fig. 6), so that c_1 bounds the commanded motion itself.
    function ^{e,c}f_{1,1} {
      \Theta_c = motors_to_joints(^E_x e_{1,1}^i, ^e e_{1,1}^i.gear, ^e e_{1,1}^i.offset)
      ^c_y e_{1,1}^{i+1} = forward_kinematics(^e e_{1,1}^i.model, \Theta_c)
      ^c_y e_{1,1,2}^{i+1} = forward_kinematics(^e e_{1,1}^i.model, ^e e_{1,1}^{i+1}.\Theta_p)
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

  % ---- the receptors of the predictive servos: every ball-like segment; c_1, which predicts where
  % the ball is, chooses among them (a larger blue blob elsewhere does not capture the servo) ----
  virtual receptor r_{1,3} {
    period 40 ms
    input  ^R_x r_{1,3,1} : optional[CameraFrame] within 60 ms
    output ^c_y r_{1,3}   : optional[BallCandidates]   % none: no frame, or nothing ball-like in it
    memory ^r r_{1,3} {
      hsv_low   : vector[3] = [100, 120, 40]
      hsv_high  : vector[3] = [140, 255, 255]
      min_area  : real = 12
      aspect    : real = 0.5
      hu_1      : real = 0.03
    }

    function ^{r,c}f_{1,3} {
      ^C I_B = classify_colour(^R_x r_{1,3,1}^i.image, ^r r_{1,3}^i.hsv_low, ^r r_{1,3}^i.hsv_high)
      ^C F   = describe_segments(segment(^C I_B))
      ^c_y r_{1,3}^{i+1} = ball_candidates(^C F, ^R_x r_{1,3,1}^i.K, ^r r_{1,3}^i.min_area, ^r r_{1,3}^i.aspect,
          ^r r_{1,3}^i.hu_1)
    }
    % no frame (dropped, or older than its age limit): no candidates, never those of an older frame
    invariant no_frame_no_candidates {
      assume: ^R_x r_{1,3,1} is none
      holds: ^c_y r_{1,3}^{i+1} is none
    }
  }
  virtual receptor r_{1,4} like r_{1,3} (R_{1,1} -> R_{1,2}) {}

  % ---- the control subsystem ----
  control subsystem c_1 {
    period 2 ms phase 1 ms                         % half a period after e_{1,1}: c_1 -> e_{1,1} in one period
    input  ^e_x c_{1,1} : optional[T[0 <- E_c]] within 10 ms history 100 ms   % from e_{1,1}: the measured pose; kept 0.1 s for at(...)
    input  ^e_x c_{1,1,2} : optional[T[0 <- E_p]] within 10 ms  % from e_{1,1}: the pose last commanded
    input  ^r_x c_{1,1} : optional[P[C <- O_c]] within 100 ms   % from r_{1,1} (SAC); older: no target
    input  ^r_x c_{1,2} : optional[P[C_H <- O_c]] within 100 ms   % from r_{1,2} (EIH), in its camera's frame
    input  ^r_x c_{1,3} : optional[BallCandidates] within 100 ms   % from r_{1,3} (SAC, predictive)
    input  ^r_x c_{1,4} : optional[BallCandidates] within 100 ms   % from r_{1,4} (EIH, predictive)
    % from c_2 of the conveyor agent a_2: the carrier's position and velocity, in a_2's frames
    % (a_2.0 the conveyor's base); none while a_1 runs alone (spec-run spec/a1.spec)
    input  ^T_x c_{1,2} : optional[record { position : P[a_2.0 <- a_2.O_c], velocity : V[a_2.0] }] within 20 ms
    output ^e_y c_{1,1} : optional[T[E_p <- E_{d'}]]             % to e_{1,1}; none: hold
    memory ^c c_1 {
      ^0_C T   : T[0 <- C] = ^0_C T                                  % pose of the SAC camera
      ^E_C T   : T[E_c <- C_H] = pose(-0.045, 0.0, 0.0, 0.0, 0.0, 0.0)  % EIH camera in the gripper
      ^E_O T_d : T[E_d <- O_c] = pose(0.0, 0.0, 0.25, 0.0, 0.0, 0.0)  % ball 0.25 m ahead of the gripper
      trajectory : trajectory[T[0 <- E_d]] = [
          pose(0.80, 0.00, 0.55, 3.14159265, 0.0, 0.0),
          pose(0.70, 0.10, 0.50, 3.14159265, 0.0, 0.3),
          pose(0.75, 0.05, 0.55, 3.14159265, 0.0, 0.1)]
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
      box_min    : vector[3] = [0.55, -0.30, 0.45]                   % workspace of the servos
      box_max    : vector[3] = [1.00, 0.30, 0.90]
      approach   : V[0] = V[0](0, 0, -1)                             % gripper pointing down ...
      cone       : real = 0.35                                       % ... within 20 degrees
      lost_H     : real = 0                                          % for how long r_{1,2} has seen no ball, s
      lost_limit : real = 0.3                                        % then the task falls back to SAC
      ^0_B T     : T[0 <- a_2.0] = pose(0.8, 0.0, 0.0, 0.0, 0.0, 0.0) % calibration: a_2's base B in 0
      \tau_ff    : real = 0.0833333                                  % feed-forward lead: 1 / \lambda_H
      v_0        : V[0] = V[0](0, 0, 0)                               % no carrier velocity known
      % the predictive servos: the ball's estimated motion, and what estimating it needs
      ^0_O P_e   : optional[P[0 <- O_c]] = none                      % the ball now (none: not tracking)
      ^0 V_O     : V[0] = V[0](0, 0, 0)                              % its velocity ...
      ^0 A_O     : V[0] = V[0](0, 0, 0)                              % ... and acceleration
      \alpha_S   : real = 0.4                                        % gains of the alpha-beta-gamma filter: SAC,
      \beta_S    : real = 0.08                                       % whose measurements are noisier (1.3 m away) ...
      \gamma_S   : real = 0.005
      \alpha_H   : real = 0.4                                        % ... than EIH's (0.25 m)
      \beta_H    : real = 0.12
      \gamma_H   : real = 0.01
      coast      : real = 0.2                                        % no measurement for longer: not tracking
      gate       : real = 40                                         % pixels from the prediction
      \lambda_F  : real = 20                                         % gain of the predictive law, 1/s
      plane_S    : vector[4] = plane_in_camera(^0_C T, h_O)          % the SAC camera's plane constraint
      r_O        : real = 0                                          % the ball's radius as estimated (0: not yet)
      \kappa     : real = 0.05                                       % weight of each new radius sample
      since      : real = 0                                          % since the last new measurement, s
    }

    % The laws of the servos, each written once and called by the functions that use it
    % (docs/language.md, "Operations written in the spec"): they read c_1's memory and inputs at
    % instant i, as its functions do, and write nothing.
    % The desired pose for the ball at ^E_O P_p, in the frame of the pose last commanded, E_p: the
    % paper's ^E T_{d,c} is the pose of E_c in E_d, and the increment its inverse from E_p (Fig. 6).
    % The ball's orientation is undetermined, so the object frame takes the orientation of E_p: the
    % servo keeps the commanded one.
    operation desired(^E_O P_p: optional[P[E_p <- O_c]]) -> optional[T[E_p <- E_d]] {
      return aligned(^E_O P_p) * ^c c_1^i.^E_O T_d^{-1}
    }
    % a desired pose kept inside the workspace: a target outside stops the arm at its boundary
    operation in_workspace(^E T_{d,p}: optional[T[E_p <- E_d]]) -> optional[T[E_p <- E_d]] {
      return limit_to_workspace(^E T_{d,p}, ^e_x c_{1,1,2}^i, ^c c_1^i.box_min, ^c c_1^i.box_max,
          ^c c_1^i.approach, ^c c_1^i.cone)
    }
    % the increment realisable in one period towards ^E T_{d,p}, with gain \lambda, bounded against
    % the increment sent one period before
    operation increment(^E T_{d,p}: optional[T[E_p <- E_d]], \lambda: real) -> T[E_p <- E_{d'}] {
      return realisable_increment(^E T_{d,p}, \lambda, ^c c_1^i.^E T_{d',p}, period, ^c c_1^i.v_max,
          ^c c_1^i.\omega_max, ^c c_1^i.a_max, ^c c_1^i.\varepsilon_max)
    }
    % the ball the camera in the hand sees, in E_p: it is seen from the measured pose E_c, so in E_p
    % it is (^0_E T_p)^{-1} ^0_E T_c ^E_O P_c
    operation seen_in_hand() -> optional[P[E_p <- O_c]] {
      ^E_O P_c = ^c c_1^i.^E_C T * ^r_x c_{1,2}^i
      ^E_O P_p = ^e_x c_{1,1,2}^i^{-1} * ^e_x c_{1,1}^i * ^E_O P_c
      return ^E_O P_p
    }
    % how long ago the instant t_0 was, s (none: 0): the age of a reading, from its origin
    operation ago(t_0: optional[real]) -> real {
      return (now - t_0) ?? 0
    }
    % where the estimate of the ball's motion puts it \tau seconds ago
    operation estimated_ball(\tau: real) -> optional[P[0 <- O_c]] {
      return ^c c_1^i.^0_O P_e - ^c c_1^i.^0 V_O * \tau
    }
    % the ball's motion at the next step, as the filter estimates it from the measurement ^0_O P_z,
    % taken `latency` seconds ago, with the gains of the camera that made it
    operation filtered(^0_O P_z: optional[P[0 <- O_c]], latency: real, \alpha: real, \beta: real, \gamma: real)
        -> record { position : optional[P[0 <- O_c]], velocity : V[0], acceleration : V[0] } {
      return tracked(^c c_1^i.^0_O P_e, ^c c_1^i.^0 V_O, ^c c_1^i.^0 A_O, ^0_O P_z, ^0_O P_z is not none,
          ^c c_1^i.since, period, latency, \alpha, \beta, \gamma, ^c c_1^i.coast)
    }
    % for how long the filter will have had no measurement at the next step, s
    operation unmeasured_for(^0_O P_z: optional[P[0 <- O_c]]) -> real {
      return held_for(^0_O P_z is none, ^c c_1^i.since, period)
    }
    % the predictive servos' law: aim at the ball as estimated when the encoders behind the pose
    % were read (their origin), the pose the law closes on, and feed its velocity forward
    operation predictive_increment() -> T[E_p <- E_{d'}] {
      ^E_O P_p = ^e_x c_{1,1,2}^i^{-1} * estimated_ball(ago(origin(^e_x c_{1,1})))
      ^E V_O = ^e_x c_{1,1,2}^i^{-1} * ^c c_1^i.^0 V_O
      return tracking_increment(in_workspace(desired(^E_O P_p)), ^E V_O, ^c c_1^i.\lambda_F, ^c c_1^i.^E T_{d',p},
          period, ^c c_1^i.v_max, ^c c_1^i.\omega_max, ^c c_1^i.a_max, ^c c_1^i.\varepsilon_max)
    }

    % Fig. 8: position motion through the trajectory held in memory.
    % The paper writes ^E T_{d,c} = (^0_E T_d)^{-1} ^0_E T_c, the pose of E_c in E_d; the virtual
    % effector composes ^0_E T_p ^E T_{d',p} (Fig. 6), which needs the pose of E_d in E_p, the pose
    % it last commanded (e_{1,1} reports it): the inverse, from E_p.
    function ^{c,e}f_{1,1} {
      ^0_E T_d : T[0 <- E_d] = waypoint(^c c_1^i.trajectory, ^c c_1^i.k)
      ^e_y c_{1,1}^{i+1} = increment(^e_x c_{1,1,2}^i^{-1} * ^0_E T_d, ^c c_1^i.\lambda_P)
    }
    % the increment sent is remembered: ^e_y c_{1,1}^{i+1} names the value ^{c,e}f_{1,1} computes
    % (docs/language.md, "Values of instant i+1 in a step"); at i+1 its frames are E_{pp} <- E_p
    function ^{c,c}f_{1,1} {
      ^c c_1^{i+1}.k = next_waypoint(^c c_1^i.trajectory, ^c c_1^i.k, ^e_x c_{1,1}^i, ^c c_1^i.tolerance) ?? ^c c_1^i.k
      ^c c_1^{i+1}.^E T_{d',p} = ^e_y c_{1,1}^{i+1}
    }

    % Fig. 10: PB-EOL-SAC. The paper's ^E T_{d,c} = ^E_O T_d (^0_O T_c)^{-1} ^0_E T_c is, again, the
    % pose of E_c in E_d; the increment is its inverse. It starts from the pose last commanded, E_p
    % (Fig. 6), so the ball is taken in E_p: (^0_E T_p)^{-1} ^0_E T_c ^E_O P_c with the paper's
    % ^E_O P_c = (^0_E T_c)^{-1} ^0_O P_c, that is (^0_E T_p)^{-1} ^0_O P_c.
    function ^{c,e}f_{1,2} {
      ^0_O P_c = ^c c_1^i.^0_C T * ^r_x c_{1,1}^i
      ^E T_{d,p} = in_workspace(desired(^e_x c_{1,1,2}^i^{-1} * ^0_O P_c))
      ^e_y c_{1,1}^{i+1} = increment(^E T_{d,p}, ^c c_1^i.\lambda_S)
    }
    function ^{c,c}f_{1,2} {
      ^c c_1^{i+1}.^E T_{d',p} = ^e_y c_{1,1}^{i+1}
    }

    % Fig. 11: PB-EOL-EIH, ^E T_{d,c} = ^E_O T_d (^E_O T_c)^{-1} in the paper; inverted and taken
    % from the pose last commanded as above, with the ball the camera in the hand sees.
    function ^{c,e}f_{1,3} {
      ^E T_{d,p} = in_workspace(desired(seen_in_hand()))
      ^e_y c_{1,1}^{i+1} = increment(^E T_{d,p}, ^c c_1^i.\lambda_H)
    }
    function ^{c,c}f_{1,3} {
      ^c c_1^{i+1}.^E T_{d',p} = ^e_y c_{1,1}^{i+1}
      ^c c_1^{i+1}.lost_H = held_for(^r_x c_{1,2}^i is none, ^c c_1^i.lost_H, period)   % "held for N s"
    }

    % PB-EOL-EIH with the carrier's velocity from a_2 fed forward: the proportional law asks for
    % \lambda_H times the error plus the carrier's velocity (the target led by v \tau_ff, \tau_ff = 1/\lambda_H).
    % The velocity comes in a_2's frame: the calibration ^0_B T turns it into a_1's. Without a_2 (or
    % with its data older than 20 ms) it is PB-EOL-EIH.
    function ^{c,e}f_{1,4} {
      ^0 v_O = ^c c_1^i.^0_B T * ^T_x c_{1,2}^i.velocity ?? ^c c_1^i.v_0
      ^E T_{d,p} = in_workspace(lead(desired(seen_in_hand()), ^e_x c_{1,1,2}^i, ^0 v_O, ^c c_1^i.\tau_ff))
      ^e_y c_{1,1}^{i+1} = increment(^E T_{d,p}, ^c c_1^i.\lambda_H)
    }
    function ^{c,c}f_{1,4} {
      ^c c_1^{i+1}.^E T_{d',p} = ^e_y c_{1,1}^{i+1}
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

    % PB-EOL-SAC, predictive: the ball's motion is estimated in frame 0 from the stand-alone
    % camera's measurements (each compared with where the estimate put the ball when the image was
    % taken); the servo aims at the estimate now and feeds its velocity forward, so the lag of the
    % proportional law (its 1/lambda) and the camera's latency no longer leave the gripper behind.
    function ^{c,e}f_{1,5} {
      ^e_y c_{1,1}^{i+1} = predictive_increment()
    }
    function ^{c,c}f_{1,5} {
      % the latency: how long ago the frame behind the candidates was taken
      latency = ago(origin(^r_x c_{1,3}))
      % where the estimate put the ball then: the candidate nearest to it, in a new value only
      ^0_O P_m = estimated_ball(latency)
      ^C F_O = select_ball_near(^r_x c_{1,3}^i, ^c c_1^i.^0_C T^{-1} * ^0_O P_m, new(^r_x c_{1,3}), ^c c_1^i.gate)
      ^C_O P_z : optional[P[C <- O_c]] = ball_position(^C F_O, ^r_x c_{1,3}^i.K, 1, ^c c_1^i.plane_S)   % (no radius)
      ^0_O P_z = ^c c_1^i.^0_C T * ^C_O P_z
      ^0 X_O = filtered(^0_O P_z, latency, ^c c_1^i.\alpha_S, ^c c_1^i.\beta_S, ^c c_1^i.\gamma_S)
      ^c c_1^{i+1}.^0_O P_e = ^0 X_O.position
      ^c c_1^{i+1}.^0 V_O = ^0 X_O.velocity
      ^c c_1^{i+1}.^0 A_O = ^0 X_O.acceleration
      ^c c_1^{i+1}.since = unmeasured_for(^0_O P_z)
      ^c c_1^{i+1}.^E T_{d',p} = ^e_y c_{1,1}^{i+1}
    }

    % PB-EOL-EIH, predictive: as above, the measurement placed in frame 0 through the camera's pose
    % when the image was taken; depth from size with the ball's radius estimated by c_1 itself:
    % the radius that puts the ball's centre on the conveyor's plane z_0 = h_O (a running mean).
    function ^{c,e}f_{1,6} {
      ^e_y c_{1,1}^{i+1} = predictive_increment()
    }
    function ^{c,c}f_{1,6} {
      latency = ago(origin(^r_x c_{1,4}))
      ^0_E T_m : optional[T[0 <- E_c]] = at(^e_x c_{1,1}, origin(^r_x c_{1,4}) ?? now)   % when the frame was taken
      ^0_C T_m = ^0_E T_m * ^c c_1^i.^E_C T
      ^0_O P_m = estimated_ball(latency)
      ^C F_O = select_ball_near(^r_x c_{1,4}^i, ^0_C T_m^{-1} * ^0_O P_m, new(^r_x c_{1,4}), ^c c_1^i.gate)
      ^C_O P_1 : optional[P[C_H <- O_c]] = ball_position(^C F_O, ^r_x c_{1,4}^i.K, 1, no_plane())   % were its radius 1
      r = averaged(^c c_1^i.r_O, plane_scale(^C_O P_1, ^0_C T_m, h_O), ^C_O P_1 is not none, ^c c_1^i.\kappa)
      ^0_O P_z = ^0_C T_m * rescaled(^C_O P_1, r)
      ^0 X_O = filtered(^0_O P_z, latency, ^c c_1^i.\alpha_H, ^c c_1^i.\beta_H, ^c c_1^i.\gamma_H)
      ^c c_1^{i+1}.^0_O P_e = ^0 X_O.position
      ^c c_1^{i+1}.^0 V_O = ^0 X_O.velocity
      ^c c_1^{i+1}.^0 A_O = ^0 X_O.acceleration
      ^c c_1^{i+1}.r_O = r
      ^c c_1^{i+1}.since = unmeasured_for(^0_O P_z)
      ^c c_1^{i+1}.^E T_{d',p} = ^e_y c_{1,1}^{i+1}
    }

    % Conditions, read at instant i like the functions. Position ends at the last pose of its
    % trajectory (above the conveyor, within 1 cm) once the stand-alone camera sees the ball; the
    % error of PB-EOL-EIH: its camera has seen no ball for lost_limit seconds, and still sees none.
    behaviour position   { ^{c,e}f_{1,1} ^{c,c}f_{1,1}
      terminal: ^c c_1.k == 2 and ^r_x c_{1,1} is not none and
          (translation_norm(^e_x c_{1,1}^{-1} * waypoint(^c c_1.trajectory, 2)) ?? 1) < 0.01 }
    behaviour pb_eol_sac { ^{c,e}f_{1,2} ^{c,c}f_{1,2} }
    behaviour pb_eol_sac_predictive { ^{c,e}f_{1,5} ^{c,c}f_{1,5} }
    behaviour pb_eol_eih_predictive { ^{c,e}f_{1,6} ^{c,c}f_{1,6} }
    behaviour pb_eol_eih { ^{c,e}f_{1,3} ^{c,c}f_{1,3}
      error: ^r_x c_{1,2} is none and ^c c_1.lost_H >= ^c c_1.lost_limit
      % lost_H counts the time without a ball, and only that (a behaviour's own invariant)
      invariant lost_time_counts {
        assume: ^c c_1.lost_H >= 0
        holds: (^c c_1^{i+1}.lost_H > 0) == (^r_x c_{1,2} is none)
      }
    }
    behaviour pb_eol_eih_ff { ^{c,e}f_{1,4} ^{c,c}f_{1,4} }

    % The experiment as one task: from the ready pose above the conveyor, to the stand-alone camera's
    % servo once it sees the ball, to the eye-in-hand servo once its camera does; back to SAC while
    % the eye-in-hand camera has lost the ball, to EIH when it sees it again.
    task track_ball {
      initial position
      position   -> pb_eol_sac on terminal
      pb_eol_sac -> pb_eol_eih when ^r_x c_{1,2} is not none
      pb_eol_eih -> pb_eol_sac on error
    }

    % The workspace keeps the gripper pointing down, as the servos need (the camera in the hand looks
    % at the conveyor below): a cone about another axis steers the arm away from the ball (about
    % [0, 0, 1]: 97 mm RMS, and nothing else fails). Its parameters, which c_1 never writes; the
    % components of approach are coordinates in 0, real[0].
    invariant workspace_points_down {
      holds: ^c c_1^{i+1}.approach.z < 0 and
          ^c c_1^{i+1}.approach.x * ^c c_1^{i+1}.approach.x + ^c c_1^{i+1}.approach.y * ^c c_1^{i+1}.approach.y <=
              0.01 * ^c c_1^{i+1}.approach.z * ^c c_1^{i+1}.approach.z and
          0 < ^c c_1^{i+1}.cone and ^c c_1^{i+1}.cone < 1.5707963
    }
  }
}
