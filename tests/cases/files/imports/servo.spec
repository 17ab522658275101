% Used by the case import_diagnostic_in_a_copied_element (tests/cases/imports.test), which copies
% c_1 alone: its input then has no producer. The markers below are that case's (a file with
% markers is used by one case), at this file's lines.
use "arm.spec" as arm   % its declarations are this file's, and so of the files that use it

agent a_1 {
  real effector E_1 like arm.E_1 {}
  virtual effector e_{1,1} like arm.e_{1,1} {}
  control subsystem c_1 {
    period 2 ms phase 1 ms
    input  ^e_x c_{1,1} : optional[T[0 <- E_p]] within 10 ms  % E: [link-missing]
    output ^e_y c_{1,1} : optional[T[E_p <- E_{d'}]]  % W: [unconnected]
    memory ^c c_1 {
      target      : T[0 <- E_d] = pose(0.70, 0.10, 0.50, 3.14159265, 0.0, 0.0)
      ^E T_{d',p} : T[E_{pp} <- E_p] = pose(0, 0, 0, 0, 0, 0)
    }
    function ^{c,e}f_{1,1} {
      ^e_y c_{1,1}^{i+1} = realisable_increment(^e_x c_{1,1}^i^{-1} * ^c c_1^i.target, 25,
          ^c c_1^i.^E T_{d',p}, period, v, 0.5, 1.0, 2.0)
    }
    function ^{c,c}f_{1,1} {
      ^c c_1^{i+1}.^E T_{d',p} = realisable_increment(^e_x c_{1,1}^i^{-1} * ^c c_1^i.target, 25,
          ^c c_1^i.^E T_{d',p}, period, v, 0.5, 1.0, 2.0)
    }
    behaviour servo { ^{c,e}f_{1,1} ^{c,c}f_{1,1} }
  }
}
