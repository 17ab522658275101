library geometry = easpec.runtime.ops.geometry
type Frame = record { image : image[?, ?, 3], K : matrix[3, 3] }
type Model = opaque "easpec.runtime.ops.kinematics:KinematicModel"
operation pose(x: real, y: real) -> T[?a <- ?b] = geometry.pose
constant ^0_C T : T[0 <- C] = pose(1, 2)
agent a_1 {
  real effector E_1 { device "irp6" period 2 ms input ^e_x E_{1,1} : vector[6] }
  virtual receptor r_{1,2} like r_{1,1} (R_{1,1} -> R_{1,2}) { init plane = no_plane() }
  control subsystem c_1 {
    period 2 ms phase 1 ms
    memory ^c c_1 { \Theta_p : optional[vector[6]] = none  traj : trajectory[T[0 <- E_d]] = [pose(1, 2)] }
    behaviour position { ^{c,e}f_{1,1} ^{c,c}f_{1,1} }
  }
}
