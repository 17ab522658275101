% Agent a_1 of "Specification of visual servo structures" (Pomiary Automatyka Robotyka 2/2012) on a
% Franka Emika Panda, 7 joints (examples/panda/panda.xml): the paper's agent, spec/a1.spec, used as
% `paper`. Every element is the paper's (`like paper.X`); written here is only what differs on this
% arm: the size of the joint vectors (vector[7], in the kinematic operations and the joint
% buffers), the devices, the virtual effector's memory (kinematic model, gear, encoder offsets,
% initial joints), the camera poses, and c_1's trajectory, workspace box and conveyor calibration
% (all moved with the conveyor, 0.3 m nearer the base). c_1's and the receptors' functions are the
% paper's.

use "../../spec/a1.spec" as paper {
  operation motors_to_joints(m: vector[7], gear: vector[7], offset: vector[7]) -> vector[7] = kinematics.motors_to_joints
  operation joints_to_motors(\Theta: vector[7], gear: vector[7], offset: vector[7]) -> vector[7] = kinematics.joints_to_motors
  operation forward_kinematics(model: KinematicModel, \Theta: vector[7]) -> T[0 <- ?e] = kinematics.forward_kinematics
  operation inverse_kinematics(model: KinematicModel, pose: T[0 <- ?e], \Theta_p: vector[7]) -> optional[vector[7]] = kinematics.inverse_kinematics
  operation admissible_joints(model: KinematicModel, \Theta: optional[vector[7]]) -> optional[vector[7]] = motion.admissible_joints

  % ---- calibration of the scene (panda.xml; world.toml checks these against the model) ----
  constant ^0_C T : T[0 <- C] = pose(0.95, 0.0, 1.6, -2.79603704, 0.0, 1.57079633)   % SAC camera R_{1,1}
}

agent a_1 {
  real effector E_1 like paper.E_1 {
    device "panda"
    input  ^e_x E_{1,1} : vector[7]      % desired motor shaft positions m_{d'}
    output ^e_y E_{1,1} : vector[7]      % encoder readings m_c
  }
  real receptor R_{1,1} like paper.R_{1,1} { device "R_panda_scene" }   % stand-alone camera (SAC)
  real receptor R_{1,2} like paper.R_{1,2} { device "R_panda_hand" }    % camera on the hand (EIH)

  virtual effector e_{1,1} like paper.e_{1,1} {
    input  ^E_x e_{1,1} : optional[vector[7]] within 10 ms   % m_c from the encoders of E_1
    output ^E_y e_{1,1} : vector[7]                          % m_{d'} to the motor drives of E_1
    memory ^e e_{1,1} {
      model    : KinematicModel = load_kinematic_model("panda")
      gear     : vector[7] = [100, 100, 100, 100, 100, 100, 100]
      offset   : vector[7] = [0.8, -1.6, 2.4, -0.4, 1.1, -2.2, 0.5]
      \Theta_p : vector[7] = [-0.091879247, -0.081670226, -0.103889378, -2.239716424, -0.010165542, 2.158460755, 0.595609446]
    }
  }

  virtual receptor r_{1,1} like paper.r_{1,1} {}
  virtual receptor r_{1,2} like paper.r_{1,2} {}
  virtual receptor r_{1,3} like paper.r_{1,3} {}
  virtual receptor r_{1,4} like paper.r_{1,4} {}

  control subsystem c_1 like paper.c_1 {
    init ^E_C T = pose(-0.055, 0.0, -0.06, 0.0, 0.0, 0.0)   % EIH camera in the hand
    init trajectory = [
        pose(0.50, 0.00, 0.55, 3.14159265, 0.0, 0.0),
        pose(0.40, 0.10, 0.50, 3.14159265, 0.0, 0.3),
        pose(0.45, 0.05, 0.55, 3.14159265, 0.0, 0.1)]
    init box_min = [0.25, -0.30, 0.45]                       % workspace of the servos
    init box_max = [0.65, 0.30, 0.70]
    init ^0_B T  = pose(0.5, 0.0, 0.0, 0.0, 0.0, 0.0)        % the conveyor's base B in 0
  }
}
