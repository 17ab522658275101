% Two agents for the tests of links between agents (tests/test_system.py): each control
% subsystem counts its steps and sends the count to the other through its transmission buffer,
% and remembers the last count it received (-1: none, or older than its age limit). Each agent
% has its own clock: c_1 every 2 ms, c_2 every 3 ms from 1 ms.

agent a_1 {
  control subsystem c_1 {
    period 2 ms
    input  ^T_x c_{1,2} : optional[int] within 2 ms      % c_2's count; older than 2 ms: none
    output ^T_y c_{1,2} : int
    memory ^c c_1 { n : int = 0  got : int = -1 }
    function ^{c,c}f_{1,1} {
      ^c c_1^{i+1}.n = ^c c_1^i.n + 1
      ^c c_1^{i+1}.got = ^T_x c_{1,2}^i ?? -1
    }
    function ^{c,T}f_{1,1} { ^T_y c_{1,2}^{i+1} = ^c c_1^i.n }
    behaviour count { ^{c,c}f_{1,1} ^{c,T}f_{1,1} }
  }
}

agent a_2 {
  control subsystem c_2 {
    period 3 ms phase 1 ms
    input  ^T_x c_{2,1} : optional[int]
    output ^T_y c_{2,1} : int
    memory ^c c_2 { n : int = 0  got : int = -1 }
    function ^{c,c}f_{2,1} {
      ^c c_2^{i+1}.n = ^c c_2^i.n + 1
      ^c c_2^{i+1}.got = ^T_x c_{2,1}^i ?? -1
    }
    function ^{c,T}f_{2,1} { ^T_y c_{2,1}^{i+1} = ^c c_2^i.n }
    behaviour count { ^{c,c}f_{2,1} ^{c,T}f_{2,1} }
    behaviour idle { ^{c,c}f_{2,1} ^{c,T}f_{2,1} }
  }
}
