% Agent a_1 of "Specification of visual servo structures" (Pomiary Automatyka Robotyka 2/2012) on a
% Universal Robots UR5e (examples/ur5e/ur5e.xml): the paper's agent, spec/a1.spec, used as `paper`.
% Every element is the paper's (`like paper.X`); written here is only what differs on this arm:
% the devices, the virtual effector's memory (kinematic model, gear, encoder offsets, initial
% joints), the camera poses, and c_1's trajectory, workspace box and conveyor calibration (all moved
% with the conveyor, 0.25 m nearer the base). c_1's and the receptors' functions are the paper's.

use "../../spec/a1.spec" as paper {
  % ---- calibration of the scene (ur5e.xml; world.toml checks these against the model) ----
  constant ^0_C T : T[0 <- C] = pose(1.0, 0.0, 1.6, -2.79603704, 0.0, 1.57079633)   % SAC camera R_{1,1}
}

agent a_1 {
  real effector E_1 like paper.E_1 { device "ur5e" }
  real receptor R_{1,1} like paper.R_{1,1} { device "R_ur5e_scene" }   % stand-alone camera (SAC)
  real receptor R_{1,2} like paper.R_{1,2} { device "R_ur5e_hand" }    % camera on the gripper (EIH)

  virtual effector e_{1,1} like paper.e_{1,1} {
    init model    = load_kinematic_model("ur5e")
    init gear     = [101, 101, 101, 101, 101, 101]
    init offset   = [0.35, -1.2, 2.05, -0.6, 1.45, -2.7]
    init \Theta_p = [2.720965238, -1.446892867, 1.535335141, -1.659238601, -1.570796327, -1.991423743]
  }

  virtual receptor r_{1,1} like paper.r_{1,1} {}
  virtual receptor r_{1,2} like paper.r_{1,2} {}
  virtual receptor r_{1,3} like paper.r_{1,3} {}
  virtual receptor r_{1,4} like paper.r_{1,4} {}

  control subsystem c_1 like paper.c_1 {
    init ^E_C T = pose(-0.06, 0.0, -0.05, 0.0, 0.0, 0.0)   % EIH camera in the gripper
    init trajectory = [
        pose(0.55, 0.00, 0.55, 3.14159265, 0.0, 0.0),
        pose(0.45, 0.10, 0.50, 3.14159265, 0.0, 0.3),
        pose(0.50, 0.05, 0.55, 3.14159265, 0.0, 0.1)]
    init box_min = [0.30, -0.30, 0.45]                      % workspace of the servos
    init box_max = [0.70, 0.30, 0.70]
    init ^0_B T  = pose(0.55, 0.0, 0.0, 0.0, 0.0, 0.0)      % the conveyor's base B in 0
  }
}
