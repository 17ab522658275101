% The prelude of every case in tests/cases/*.test (unless its header says no-prelude): the
% declarations of spec/a1.spec above its agent, so that a case is only the agent its fault needs.

library geometry   = easpec.runtime.ops.geometry
library kinematics = easpec.runtime.ops.kinematics
library motion     = easpec.runtime.ops.motion
library vision     = easpec.runtime.ops.vision
library conditions = easpec.runtime.ops.conditions
% operations the cases declare only to check what uses them (never run): bound to a library outside
% the allowed ones, whose bindings the compiler does not check (compiler/check_bindings.py)
library fixture    = fixture

type CameraFrame    = record { image : image[?, ?, 3], K : matrix[3, 3] }
type Segments       = opaque "easpec.runtime.values:Segments"
type Features       = matrix[?, 12]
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
% before (`previous`, the result of the last call: hence its type). No increment (no target): stop.
operation realisable_increment(increment: optional[T[?c <- ?d]], gain: real, previous: T[?c <- ?r],
    dt: real, v_max: real, \omega_max: real, a_max: real,
    \varepsilon_max: real) -> T[?c <- ?r] = motion.realisable_increment
% The workspace the servos may not leave (MRROC++'s object follower: a box for the gripper position,
% a cone of allowed approach directions): a target outside stops the arm at the boundary.
operation limit_to_workspace(increment: T[?c <- ?d], pose_c: T[0 <- ?c], box_min: vector[3],
    box_max: vector[3], approach: vector[3], cone: real) -> T[?c <- ?d] = motion.limit_to_workspace

operation classify_colour(image: image[?, ?, 3], low: vector[3], high: vector[3]) -> binary[?, ?] = vision.classify_colour
operation segment(binary: binary[?, ?]) -> Segments = vision.segment
operation describe_segments(segments: Segments) -> Features = vision.describe_segments
operation select_ball(features: Features, min_area: real, max_aspect_deviation: real, max_hu1_deviation: real) -> optional[vector[12]] = vision.select_ball
operation ball_position(feature: vector[12], K: matrix[3, 3], radius: real, plane: vector[4]) -> optional[P[?c <- ?o]] = vision.ball_position
operation plane_in_camera(camera: T[0 <- ?c], height: real) -> vector[4] = vision.plane_in_camera
operation no_plane() -> vector[4] = vision.no_plane

% ---- for the conditions of behaviours: norms, and how long a condition has held (kept in memory) ----
operation position_norm(p: P[?a <- ?b]) -> real = conditions.position_norm
operation translation_norm(t: T[?a <- ?b]) -> real = conditions.translation_norm
operation rotation_norm(t: T[?a <- ?b]) -> real = conditions.rotation_norm
operation held_for(condition: bool, held: real, dt: real) -> real = conditions.held_for

% ---- for the invariants of the elements: finite values, joint limits, what is in front of a camera ----
operation finite(v: vector[?]) -> bool = conditions.finite
operation finite_transform(t: T[?a <- ?b]) -> bool = conditions.finite_transform
operation within_joint_limits(model: KinematicModel, \Theta: vector[?]) -> bool = conditions.within_joint_limits
operation in_front(p: P[?a <- ?b]) -> bool = conditions.in_front
operation length(trajectory: trajectory[T[?a <- ?b]]) -> int = conditions.length

% ---- calibration of the scene (spec/irp6.xml; tests check these against the model) ----
constant ^0_C T : T[0 <- C] = pose(1.25, 0.0, 1.6, -2.79603704, 0.0, 1.57079633)   % SAC camera R_{1,1}
constant h_O : real = 0.35                                                          % height of the ball's centre on the conveyor
