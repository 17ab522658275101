% 60 constants each defined by the next
library vision = easpec.runtime.ops.vision

type CameraFrame = record { image : image[?, ?, 3], K : matrix[3, 3] }
type Segments = opaque "easpec.runtime.values:Segments"
type Features = matrix[?, 12]

operation classify_colour(image: image[?, ?, 3], low: vector[3], high: vector[3]) -> binary[?, ?] = vision.classify_colour
operation segment(binary: binary[?, ?]) -> Segments = vision.segment
operation describe_segments(segments: Segments) -> Features = vision.describe_segments
operation select_ball(features: Features, min_area: real, max_aspect_deviation: real, max_hu1_deviation: real) -> optional[vector[12]] = vision.select_ball
operation ball_position(feature: vector[12], K: matrix[3, 3], radius: real, plane: vector[4]) -> optional[P[?c <- ?o]] = vision.ball_position
operation no_plane() -> vector[4] = vision.no_plane

constant h_{0} : real = h_{1}
constant h_{1} : real = h_{2}
constant h_{2} : real = h_{3}
constant h_{3} : real = h_{4}
constant h_{4} : real = h_{5}
constant h_{5} : real = h_{6}
constant h_{6} : real = h_{7}
constant h_{7} : real = h_{8}
constant h_{8} : real = h_{9}
constant h_{9} : real = h_{10}
constant h_{10} : real = h_{11}
constant h_{11} : real = h_{12}
constant h_{12} : real = h_{13}
constant h_{13} : real = h_{14}
constant h_{14} : real = h_{15}
constant h_{15} : real = h_{16}
constant h_{16} : real = h_{17}
constant h_{17} : real = h_{18}
constant h_{18} : real = h_{19}
constant h_{19} : real = h_{20}
constant h_{20} : real = h_{21}
constant h_{21} : real = h_{22}
constant h_{22} : real = h_{23}
constant h_{23} : real = h_{24}
constant h_{24} : real = h_{25}
constant h_{25} : real = h_{26}
constant h_{26} : real = h_{27}
constant h_{27} : real = h_{28}
constant h_{28} : real = h_{29}
constant h_{29} : real = h_{30}
constant h_{30} : real = h_{31}
constant h_{31} : real = h_{32}
constant h_{32} : real = h_{33}
constant h_{33} : real = h_{34}
constant h_{34} : real = h_{35}
constant h_{35} : real = h_{36}
constant h_{36} : real = h_{37}
constant h_{37} : real = h_{38}
constant h_{38} : real = h_{39}
constant h_{39} : real = h_{40}
constant h_{40} : real = h_{41}
constant h_{41} : real = h_{42}
constant h_{42} : real = h_{43}
constant h_{43} : real = h_{44}
constant h_{44} : real = h_{45}
constant h_{45} : real = h_{46}
constant h_{46} : real = h_{47}
constant h_{47} : real = h_{48}
constant h_{48} : real = h_{49}
constant h_{49} : real = h_{50}
constant h_{50} : real = h_{51}  % E: [limit]
constant h_{51} : real = h_{52}
constant h_{52} : real = h_{53}
constant h_{53} : real = h_{54}
constant h_{54} : real = h_{55}
constant h_{55} : real = h_{56}
constant h_{56} : real = h_{57}
constant h_{57} : real = h_{58}
constant h_{58} : real = h_{59}
constant h_{59} : real = h_{60}
constant h_{60} : real = 0.35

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

  control subsystem c_1 {
    period 2 ms
    input  ^r_x c_{1,1} : optional[P[C <- O_c]]     % from r_{1,1} (SAC)
  }
}
