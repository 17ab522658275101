% expect: duplicate
% ^0_C T and s_0_C_T are one name in the generated code
library geometry = easpec.runtime.ops.geometry
library vision   = easpec.runtime.ops.vision

type CameraFrame = record { image : image[?, ?, 3], K : matrix[3, 3] }

operation pose(x: real, y: real, z: real, roll: real, pitch: real, yaw: real) -> T[?a <- ?b] = geometry.pose
operation aligned(p: P[?a <- ?b]) -> T[?a <- ?b] = geometry.aligned
operation classify_colour(image: image[?, ?, 3], low: vector[3], high: vector[3]) -> binary[?, ?] = vision.classify_colour
operation segment(binary: binary[?, ?]) -> segments = vision.segment
operation describe_segments(segments: segments) -> features = vision.describe_segments
operation select_ball(features: features, min_area: real, max_aspect_deviation: real, max_hu1_deviation: real) -> optional[vector[12]] = vision.select_ball
operation ball_position(feature: vector[12], K: matrix[3, 3], radius: real, plane: vector[4]) -> optional[P[?c <- ?o]] = vision.ball_position
operation no_plane() -> vector[4] = vision.no_plane

constant s_0_C_T : real = 1.25
constant ^0_C T : T[0 <- C] = pose(1.25, 0.0, 1.6, -2.79603704, 0.0, 1.57079633)   % SAC camera R_{1,1}

agent a_1 {

  real receptor R_{1,1} {
    device "R_1_1"
    period 40 ms
    output ^r_y R_{1,1,1} : CameraFrame
  }

  virtual receptor r_{1,1} {
    period 40 ms
    input  ^R_x r_{1,1,1} : CameraFrame
    output ^c_y r_{1,1}   : optional[P[C <- O_c]]
    memory ^r r_{1,1} {
      radius : real = 0.03
    }

    function ^{r,c}f_{1,1} {
      ^C F = describe_segments(segment(classify_colour(^R_x r_{1,1,1}^i.image, [100, 120, 40], [140, 255, 255])))
      ^C F_O = select_ball(^C F, 12, 0.5, 0.03)
      ^c_y r_{1,1}^{i+1} = ball_position(^C F_O, ^R_x r_{1,1,1}^i.K, ^r r_{1,1}^i.radius, no_plane())
    }
  }

  virtual effector e_{1,1} {
    period 2 ms
    input  ^c_x e_{1,1} : optional[T[E_c <- E_d]]
    output ^c_y e_{1,1} : T[0 <- E_c]
    memory ^e e_{1,1} {
      ^0_E T_c : T[0 <- E_c] = pose(0.80, 0.00, 0.55, 3.14159265, 0.0, 0.0)
    }

    function ^{e,c}f_{1,1} {
      ^c_y e_{1,1}^{i+1} = ^e e_{1,1}^i.^0_E T_c
    }
  }

  control subsystem c_1 {
    period 2 ms phase 1 ms
    input  ^e_x c_{1,1} : T[0 <- E_c]              % from e_{1,1}
    input  ^r_x c_{1,1} : optional[P[C <- O_c]]    % from r_{1,1} (SAC)
    output ^e_y c_{1,1} : T[E_c <- E_d]            % to e_{1,1}
    memory ^c c_1 {
      ^0_C T   : T[0 <- C] = ^0_C T
      ^E_O T_d : T[E_d <- O_c] = pose(0.0, 0.0, 0.25, 0.0, 0.0, 0.0)
    }

    % Fig. 10: PB-EOL-SAC; no ball in view: no motion
    function ^{c,e}f_{1,2} {
      ^0_O P_c = ^c c_1^i.^0_C T * ^r_x c_{1,1}^i
      ^E_O P_c = ^e_x c_{1,1}^i^{-1} * ^0_O P_c
      ^e_y c_{1,1}^{i+1} = aligned(^E_O P_c) * ^c c_1^i.^E_O T_d^{-1} ?? pose(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    }

    behaviour pb_eol_sac { ^{c,e}f_{1,2} }
  }
}
