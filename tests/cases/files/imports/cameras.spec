% Two cameras for the cases of tests/cases/imports.test: the receptor r_{1,2} is declared like
% r_{1,1}, as spec/a1.spec's are, so that one generated class serves both.

library vision     = easpec.runtime.ops.vision
library conditions = easpec.runtime.ops.conditions

type CameraFrame = record { image : image[?, ?, 3], K : matrix[3, 3] }
type Segments = opaque "easpec.runtime.values:Segments"
type Features = matrix[?, 12]

operation classify_colour(image: image[?, ?, 3], low: vector[3], high: vector[3]) -> binary[?, ?] = vision.classify_colour
operation segment(binary: binary[?, ?]) -> Segments = vision.segment
operation describe_segments(segments: Segments) -> Features = vision.describe_segments
operation held_for(condition: bool, held: real, dt: real) -> real = conditions.held_for

agent a_1 {
  real receptor R_{1,1} {
    device "R_1_1"
    period 40 ms
    output ^r_y R_{1,1,1} : optional[CameraFrame]
  }
  real receptor R_{1,2} {
    device "R_1_2"
    period 40 ms
    output ^r_y R_{1,2,2} : optional[CameraFrame]
  }

  virtual receptor r_{1,1} {
    period 40 ms
    input  ^R_x r_{1,1,1} : optional[CameraFrame] within 60 ms
    output ^c_y r_{1,1}   : optional[Features]
    memory ^r r_{1,1} {
      low  : vector[3] = [100, 120, 40]
      high : vector[3] = [140, 255, 255]
    }
    function ^{r,c}f_{1,1} {
      ^c_y r_{1,1}^{i+1} = describe_segments(segment(classify_colour(^R_x r_{1,1,1}^i.image,
          ^r r_{1,1}^i.low, ^r r_{1,1}^i.high)))
    }
  }
  virtual receptor r_{1,2} like r_{1,1} (R_{1,1} -> R_{1,2}) {
    init low = [90, 100, 40]
  }

  control subsystem c_1 {
    period 2 ms
    input ^r_x c_{1,1} : optional[Features] within 100 ms
    input ^r_x c_{1,2} : optional[Features] within 100 ms
    memory ^c c_1 {
      lost_1 : real = 0
      lost_2 : real = 0
    }
    function ^{c,c}f_{1,1} {
      ^c c_1^{i+1}.lost_1 = held_for(^r_x c_{1,1}^i is none, ^c c_1^i.lost_1, period)
      ^c c_1^{i+1}.lost_2 = held_for(^r_x c_{1,2}^i is none, ^c c_1^i.lost_2, period)
    }
    behaviour watch { ^{c,c}f_{1,1} }
  }
}
