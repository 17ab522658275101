% A small agent for the timing report: the reading of R_{1,1} (the time it was taken) travels
% r_{1,1} -> c_1 -> e_{1,1} -> E_1, each element passing its input on unchanged, so the command E_1
% receives says how old the sensor data behind it is (relay_held: kept for a step in c_1's memory).
% Tests override the periods and phases.
library testing = operations_for_tests
operation stamp(reading: vector[2]) -> vector[2] = testing.pass_through

agent a_1 {
  real receptor R_{1,1} {
    device "sensor"
    period 40 ms
    output ^r_y R_{1,1,1} : vector[2]
  }
  virtual receptor r_{1,1} {
    period 40 ms
    input  ^R_x r_{1,1,1} : vector[2]
    output ^c_y r_{1,1}   : vector[2]
    function ^{r,c}f_{1,1} { ^c_y r_{1,1}^{i+1} = stamp(^R_x r_{1,1,1}^i) }
  }
  control subsystem c_1 {
    period 2 ms phase 1 ms
    input  ^r_x c_{1,1} : vector[2]
    output ^e_y c_{1,1} : vector[2]
    memory ^c c_1 { held : vector[2] = [0, 0] }
    function ^{c,e}f_{1,1} { ^e_y c_{1,1}^{i+1} = ^r_x c_{1,1}^i }
    % the same data through c_1's memory: one tick of c_1 later
    function ^{c,c}f_{1,2} { ^c c_1^{i+1}.held = ^r_x c_{1,1}^i }
    function ^{c,e}f_{1,2} { ^e_y c_{1,1}^{i+1} = ^c c_1^i.held }
    behaviour relay { ^{c,e}f_{1,1} }
    behaviour relay_held { ^{c,e}f_{1,2} ^{c,c}f_{1,2} }
  }
  virtual effector e_{1,1} {
    period 2 ms
    input  ^c_x e_{1,1} : vector[2]
    output ^E_y e_{1,1} : vector[2]
    function ^{e,E}f_{1,1} { ^E_y e_{1,1}^{i+1} = ^c_x e_{1,1}^i }
  }
  real effector E_1 {
    device "actuator"
    period 2 ms
    input  ^e_x E_{1,1} : vector[2]
  }
}
