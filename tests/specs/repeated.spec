% The functions of one step computing the same values, written out in each (as spec/a1.spec once
% wrote them, before it named each value once: docs/language.md, "Values of instant i+1 in a step"):
% the fusion pass computes each shared value once and a ?? of the same operands on three lines
% once, counting the three (tests/test_fuse.py).
library geometry   = easpec.runtime.ops.geometry
library kinematics = easpec.runtime.ops.kinematics
library motion     = easpec.runtime.ops.motion

type KinematicModel = opaque "easpec.runtime.ops.kinematics:KinematicModel"

operation pose(x: real, y: real, z: real, roll: real, pitch: real, yaw: real) -> T[?a <- ?b] = geometry.pose
operation load_kinematic_model(name: string) -> KinematicModel = kinematics.load_kinematic_model
operation joints_to_motors(\Theta: vector[6], gear: vector[6], offset: vector[6]) -> vector[6] = kinematics.joints_to_motors
operation forward_kinematics(model: KinematicModel, \Theta: vector[6]) -> T[0 <- ?e] = kinematics.forward_kinematics
operation inverse_kinematics(model: KinematicModel, pose: T[0 <- ?e], \Theta_p: vector[6]) -> optional[vector[6]] = kinematics.inverse_kinematics
operation admissible_joints(model: KinematicModel, \Theta: optional[vector[6]]) -> optional[vector[6]] = motion.admissible_joints

agent a_1 {
  real effector E_1 {
    device "irp6"
    period 2 ms
    input  ^e_x E_{1,1} : vector[6]
    output ^e_y E_{1,1} : vector[6]
  }
  virtual effector e_{1,1} {
    period 2 ms
    input  ^c_x e_{1,1} : optional[T[E_p <- E_{d'}]] within 10 ms
    output ^E_y e_{1,1} : vector[6]
    output ^c_y e_{1,1} : T[0 <- E_p]
    memory ^e e_{1,1} {
      model    : KinematicModel = load_kinematic_model("irp6")
      gear     : vector[6] = [158, 120, 110, 90, 80, 60]
      \Theta_p : vector[6] = [-0.124355, 0.392076, -0.064057, -0.328019, 0.0, -0.124355]
    }
    function ^{e,c}f_{1,1} {
      ^0_E T_p : T[0 <- E_p] = forward_kinematics(^e e_{1,1}^i.model, ^e e_{1,1}^i.\Theta_p)
      ^c_y e_{1,1}^{i+1} = forward_kinematics(^e e_{1,1}^i.model, admissible_joints(^e e_{1,1}^i.model,
          inverse_kinematics(^e e_{1,1}^i.model, ^0_E T_p * ^c_x e_{1,1}^i, ^e e_{1,1}^i.\Theta_p)) ?? ^e e_{1,1}^i.\Theta_p)
    }
    function ^{e,E}f_{1,1} {
      ^0_E T_p : T[0 <- E_p] = forward_kinematics(^e e_{1,1}^i.model, ^e e_{1,1}^i.\Theta_p)
      \Theta_{d'} = admissible_joints(^e e_{1,1}^i.model,
          inverse_kinematics(^e e_{1,1}^i.model, ^0_E T_p * ^c_x e_{1,1}^i, ^e e_{1,1}^i.\Theta_p)) ?? ^e e_{1,1}^i.\Theta_p
      ^E_y e_{1,1}^{i+1} = joints_to_motors(\Theta_{d'}, ^e e_{1,1}^i.gear, [0, 0, 0, 0, 0, 0])
    }
    function ^{e,e}f_{1,1} {
      ^0_E T_p : T[0 <- E_p] = forward_kinematics(^e e_{1,1}^i.model, ^e e_{1,1}^i.\Theta_p)
      ^e e_{1,1}^{i+1}.\Theta_p = admissible_joints(^e e_{1,1}^i.model,
          inverse_kinematics(^e e_{1,1}^i.model, ^0_E T_p * ^c_x e_{1,1}^i, ^e e_{1,1}^i.\Theta_p)) ?? ^e e_{1,1}^i.\Theta_p
    }
  }
  control subsystem c_1 {
    period 2 ms phase 1 ms
    input  ^e_x c_{1,1} : optional[T[0 <- E_p]] within 10 ms
    output ^e_y c_{1,1} : optional[T[E_p <- E_{d'}]]
    memory ^c c_1 {
      target : T[0 <- E_{d'}] = pose(0.8, 0.0, 0.55, 3.14159265, 0.0, 0.0)
      lead   : real = 0
    }
    % the same value, with a ?? 0 under a lifted call, in both functions
    function ^{c,e}f_{1,1} {
      ^e_y c_{1,1}^{i+1} = ^e_x c_{1,1}^i^{-1} * ^c c_1^i.target * pose(0, 0, 0, 0, 0, 0)
    }
    function ^{c,c}f_{1,1} {
      ^c c_1^{i+1}.lead = ((now - origin(^e_x c_{1,1})) ?? 0) + ^c c_1^i.lead
    }
    behaviour hold { ^{c,e}f_{1,1} ^{c,c}f_{1,1} }
  }
}
