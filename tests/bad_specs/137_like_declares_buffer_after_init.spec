% expect: like
% after `init`, an element declared like another declares a buffer
library vision = easpec.runtime.ops.vision

type CameraFrame = record { image : image[?, ?, 3], K : matrix[3, 3] }

operation classify_colour(image: image[?, ?, 3], low: vector[3], high: vector[3]) -> binary[?, ?] = vision.classify_colour
operation segment(binary: binary[?, ?]) -> segments = vision.segment
operation describe_segments(segments: segments) -> features = vision.describe_segments
operation select_ball(features: features, min_area: real, max_aspect_deviation: real, max_hu1_deviation: real) -> optional[vector[12]] = vision.select_ball
operation ball_position(feature: vector[12], K: matrix[3, 3], radius: real, plane: vector[4]) -> optional[P[?c <- ?o]] = vision.ball_position
operation no_plane() -> vector[4] = vision.no_plane

agent a_1 {

  real receptor R_{1,1} {                % stand-alone camera above the scene (SAC)
    device "R_1_1"
    period 40 ms
    output ^r_y R_{1,1,1} : CameraFrame
  }

  virtual receptor r_{1,1} {
    period 40 ms
    input  ^R_x r_{1,1,1} : CameraFrame
    output ^c_y r_{1,1}   : optional[P[C <- O_c]]   % none: no ball in view
    memory ^r r_{1,1} {
      hsv_low  : vector[3] = [100, 120, 40]
      hsv_high : vector[3] = [140, 255, 255]
      min_area : real = 12
      aspect   : real = 0.5
      hu_1     : real = 0.03
      radius   : real = 0.03
      plane    : vector[4] = no_plane()
    }

    function ^{r,c}f_{1,1} {                  % Fig. 9: aggregation
      ^C I_B = classify_colour(^R_x r_{1,1,1}^i.image, ^r r_{1,1}^i.hsv_low, ^r r_{1,1}^i.hsv_high)
      ^C S   = segment(^C I_B)
      ^C F   = describe_segments(^C S)
      ^C F_O = select_ball(^C F, ^r r_{1,1}^i.min_area, ^r r_{1,1}^i.aspect, ^r r_{1,1}^i.hu_1)
      ^c_y r_{1,1}^{i+1} = ball_position(^C F_O, ^R_x r_{1,1,1}^i.K, ^r r_{1,1}^i.radius, ^r r_{1,1}^i.plane)
    }
  }

  real receptor R_{1,2} {
    device "R_1_2"
    period 40 ms
    output ^r_y R_{1,2,2} : CameraFrame
  }

  virtual receptor r_{1,2} like r_{1,1} (R_{1,1} -> R_{1,2}) {
    init radius = 0.05
    input ^c_x r_{1,2} : real
  }

  control subsystem c_1 {
    period 2 ms
    input  ^r_x c_{1,1} : optional[P[C <- O_c]]     % from r_{1,1} (SAC)
    input  ^r_x c_{1,2} : optional[P[C <- O_c]]     % from r_{1,2} (EIH)
  }
}
