% A small arm for the cases of tests/cases/imports.test (`use "tests/cases/files/imports/arm.spec"`):
% a real effector, its virtual effector and a control subsystem that moves it to a target pose.
% The files of this folder are used by the cases, not compiled as cases of their own.

library geometry   = easpec.runtime.ops.geometry
library kinematics = easpec.runtime.ops.kinematics
library motion     = easpec.runtime.ops.motion

type KinematicModel = opaque "easpec.runtime.ops.kinematics:KinematicModel"

operation pose(x: real, y: real, z: real, roll: real, pitch: real, yaw: real) -> T[?a <- ?b] = geometry.pose
operation load_kinematic_model(name: string) -> KinematicModel = kinematics.load_kinematic_model
operation joints_to_motors(\Theta: vector[6], gear: vector[6], offset: vector[6]) -> vector[6] = kinematics.joints_to_motors
operation forward_kinematics(model: KinematicModel, \Theta: vector[6]) -> T[0 <- ?e] = kinematics.forward_kinematics
operation inverse_kinematics(model: KinematicModel, pose: T[0 <- ?e], \Theta_p: vector[6]) -> optional[vector[6]] = kinematics.inverse_kinematics
operation realisable_increment(increment: optional[T[?c <- ?d]], gain: real, previous: T[?q <- ?c],
    dt: real, v_max: real, \omega_max: real, a_max: real,
    \varepsilon_max: real) -> T[?c <- ?r] = motion.realisable_increment

constant v : real = 0.3   % the arm's speed limit, m/s

agent a_1 {
  real effector E_1 {
    device "irp6"
    period 2 ms
    input  ^e_x E_{1,1} : vector[6]
    output ^e_y E_{1,1} : vector[6]
  }

  virtual effector e_{1,1} {
    period 2 ms
    input  ^E_x e_{1,1} : optional[vector[6]]
    input  ^c_x e_{1,1} : optional[T[E_p <- E_{d'}]]
    output ^E_y e_{1,1} : vector[6]
    output ^c_y e_{1,1} : T[0 <- E_p]
    memory ^e e_{1,1} {
      model    : KinematicModel = load_kinematic_model("irp6")
      gear     : vector[6] = [158, 120, 110, 90, 80, 60]
      offset   : vector[6] = [1.5, -2.25, 0.75, 3.1, -1.2, 2.4]
      \Theta_p : vector[6] = [-0.124355, 0.392076, -0.064057, -0.328019, 0.0, -0.124355]
    }
    function ^{e,E}f_{1,1} {
      ^0_E T_p : T[0 <- E_p] = forward_kinematics(^e e_{1,1}^i.model, ^e e_{1,1}^i.\Theta_p)
      \Theta_{d'} = inverse_kinematics(^e e_{1,1}^i.model, ^0_E T_p * ^c_x e_{1,1}^i, ^e e_{1,1}^i.\Theta_p) ?? ^e e_{1,1}^i.\Theta_p
      ^E_y e_{1,1}^{i+1} = joints_to_motors(\Theta_{d'}, ^e e_{1,1}^i.gear, ^e e_{1,1}^i.offset)
    }
    function ^{e,e}f_{1,1} {
      ^0_E T_p : T[0 <- E_p] = forward_kinematics(^e e_{1,1}^i.model, ^e e_{1,1}^i.\Theta_p)
      ^e e_{1,1}^{i+1}.\Theta_p = inverse_kinematics(^e e_{1,1}^i.model, ^0_E T_p * ^c_x e_{1,1}^i,
          ^e e_{1,1}^i.\Theta_p) ?? ^e e_{1,1}^i.\Theta_p
    }
    function ^{e,c}f_{1,1} {
      ^c_y e_{1,1}^{i+1} = forward_kinematics(^e e_{1,1}^i.model, ^e e_{1,1}^i.\Theta_p)
    }
  }

  control subsystem c_1 {
    period 2 ms phase 1 ms
    input  ^e_x c_{1,1} : optional[T[0 <- E_p]] within 10 ms
    output ^e_y c_{1,1} : optional[T[E_p <- E_{d'}]]
    memory ^c c_1 {
      target      : T[0 <- E_d] = pose(0.80, 0.00, 0.55, 3.14159265, 0.0, 0.0)
      ^E T_{d',p} : T[E_{pp} <- E_p] = pose(0, 0, 0, 0, 0, 0)
      \lambda     : real = 40
      v_max       : real = v
    }
    function ^{c,e}f_{1,1} {
      ^e_y c_{1,1}^{i+1} = realisable_increment(^e_x c_{1,1}^i^{-1} * ^c c_1^i.target, ^c c_1^i.\lambda,
          ^c c_1^i.^E T_{d',p}, period, ^c c_1^i.v_max, 0.5, 1.0, 2.0)
    }
    function ^{c,c}f_{1,1} {
      ^c c_1^{i+1}.^E T_{d',p} = realisable_increment(^e_x c_{1,1}^i^{-1} * ^c c_1^i.target, ^c c_1^i.\lambda,
          ^c c_1^i.^E T_{d',p}, period, ^c c_1^i.v_max, 0.5, 1.0, 2.0)
    }
    behaviour position { ^{c,e}f_{1,1} ^{c,c}f_{1,1} }
  }
}
