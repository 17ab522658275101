% A small agent for time in the language: a camera R_{1,1} (40 ms) and an arm E_1 (2 ms) report the
% time of their reading; r_{1,1} and e_{1,1} relay it. c_1 (2 ms, phase 1 ms) records, every step,
% whether r_{1,1}'s estimate is new, its age, how old the frame behind it is, and the arm's reading
% when the frame was captured, from the history of its input from e_{1,1}.
library testing = operations_for_tests
operation stamp(reading: vector[2]) -> vector[2] = testing.pass_through

agent a_1 {
  real receptor R_{1,1} {
    device "camera"
    period 40 ms
    output ^r_y R_{1,1,1} : vector[2]
  }
  virtual receptor r_{1,1} {
    period 40 ms
    input  ^R_x r_{1,1,1} : vector[2]
    output ^c_y r_{1,1}   : vector[2]
    function ^{r,c}f_{1,1} { ^c_y r_{1,1}^{i+1} = stamp(^R_x r_{1,1,1}^i) }
  }
  real effector E_1 {
    device "arm"
    period 2 ms
    input  ^e_x E_{1,1} : vector[2]
    output ^e_y E_{1,1} : vector[2]
  }
  virtual effector e_{1,1} {
    period 2 ms
    input  ^E_x e_{1,1} : vector[2]
    input  ^c_x e_{1,1} : optional[vector[2]]
    output ^E_y e_{1,1} : vector[2]
    output ^c_y e_{1,1} : vector[2]
    function ^{e,c}f_{1,1} { ^c_y e_{1,1}^{i+1} = stamp(^E_x e_{1,1}^i) }
    function ^{e,E}f_{1,1} { ^E_y e_{1,1}^{i+1} = ^c_x e_{1,1}^i ?? ^E_x e_{1,1}^i }
  }
  control subsystem c_1 {
    period 2 ms phase 1 ms
    input  ^r_x c_{1,1} : vector[2]
    input  ^e_x c_{1,1} : vector[2] history 120 ms
    output ^e_y c_{1,1} : optional[vector[2]]
    memory ^c c_1 {
      fresh    : bool = false                   % r_{1,1}'s estimate is new at this step
      age      : real = 0                       % since r_{1,1} produced it, s
      since    : real = 0                       % since the frame behind it was captured, s
      captured : real = 0                       % when that frame was captured, s
      seen     : vector[2] = [0, 0]             % the estimate
      arm      : optional[vector[2]] = none     % the arm's reading when the frame was captured
    }
    function ^{c,e}f_{1,1} { ^e_y c_{1,1}^{i+1} = ^c c_1^i.arm ?? ^c c_1^i.seen }
    function ^{c,c}f_{1,1} {
      ^c c_1^{i+1}.fresh = new(^r_x c_{1,1})
      ^c c_1^{i+1}.age = age(^r_x c_{1,1})
      ^c c_1^{i+1}.since = now - origin(^r_x c_{1,1})
      ^c c_1^{i+1}.captured = origin(^r_x c_{1,1})
      ^c c_1^{i+1}.seen = ^r_x c_{1,1}^i
      ^c c_1^{i+1}.arm = at(^e_x c_{1,1}, origin(^r_x c_{1,1}))
    }
    % the frame behind an estimate is older than the estimate (a condition no task uses)
    behaviour capture { ^{c,e}f_{1,1} ^{c,c}f_{1,1}
      consistent: (^c c_1.since >= ^c c_1.age and ^c c_1.captured >= 0) or ^c c_1.fresh }
  }
}
