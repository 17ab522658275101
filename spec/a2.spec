% Agent a_2: the conveyor of the paper's Section 6 as an agent of its own. The paper drives it
% with a separate controller and logs its position; here that controller is specified like a_1:
% a real effector E_2 (the conveyor's drive: encoder reading and position command), a virtual
% effector e_{2,1} (travel in metres <-> the drive's vector), and a control subsystem c_2 whose
% memory holds the law of motion x(t) = A (1 - cos 2 pi f t) and its own time t. c_2 sends the ball
% carrier's position and velocity to a_1 through its transmission buffer ^T_y c_{2,1}.
% Frames of a_2: 0 is the conveyor's base (its body in spec/irp6.xml), O the ball it carries.
% In a_1 these frames are written a_2.0 and a_2.O_c (docs/language.md, "Links between agents").

library geometry = easpec.runtime.ops.geometry
library scalar   = easpec.runtime.ops.scalar

operation moving_point(position: P[?a <- ?b], velocity: V[?a])
    -> record { position : P[?a <- ?b], velocity : V[?a] } = geometry.moving_point
operation cos(x: real) -> real = scalar.cos
operation sin(x: real) -> real = scalar.sin
operation component(v: vector[?], k: int) -> real = scalar.component

constant \pi : real = 3.14159265358979

% the carrier as a_2 sends it: the ball's position in the conveyor's frame and its velocity
type Carrier = record { position : P[0 <- O_c], velocity : V[0] }

agent a_2 {

  real effector E_2 {
    device "conveyor"
    period 2 ms
    input  ^e_x E_{2,1} : vector[1]      % desired travel of the carriage s_d (m)
    output ^e_y E_{2,1} : vector[1]      % encoder reading: travel s_c (m)
  }

  virtual effector e_{2,1} {
    period 2 ms
    input  ^E_x e_{2,1} : optional[vector[1]] within 10 ms   % s_c from the encoder of E_2
    input  ^c_x e_{2,1} : optional[real]                     % s_d from c_2 (none before the first)
    output ^E_y e_{2,1} : vector[1]                          % s_d to the drive of E_2
    output ^c_y e_{2,1} : optional[real]                     % s_c, to c_2
    memory ^e e_{2,1} {
      s_p : real = 0                                         % the travel last commanded
    }

    function ^{e,c}f_{2,1} {                                 % proprioception
      ^c_y e_{2,1}^{i+1} = component(^E_x e_{2,1}^i, 0)
    }
    function ^{e,E}f_{2,1} {                                 % no command yet: hold the last one
      ^E_y e_{2,1}^{i+1} = [^c_x e_{2,1}^i ?? ^e e_{2,1}^i.s_p]
    }
    function ^{e,e}f_{2,1} {
      ^e e_{2,1}^{i+1}.s_p = ^c_x e_{2,1}^i ?? ^e e_{2,1}^i.s_p
    }

    % no command from c_2 (none yet, or older than its age limit): the drive holds the last one
    invariant holds_without_a_command {
      assume: ^c_x e_{2,1} is none
      holds: ^e e_{2,1}^{i+1}.s_p == ^e e_{2,1}.s_p
    }
  }

  control subsystem c_2 {
    period 2 ms phase 1 ms                         % as c_1: half a period after its virtual effector
    input  ^e_x c_{2,1} : optional[real] within 10 ms        % s_c from e_{2,1}
    output ^e_y c_{2,1} : real                               % s_d to e_{2,1}
    output ^T_y c_{2,1} : optional[Carrier]                  % to a_1: the carrier, measured
    memory ^c c_2 {
      A    : real = 0.1                                      % amplitude of the law, m
      f    : real = 0.1                                      % its frequency, Hz
      t    : real = 0                                        % c_2's own time: 0 at its first step
      % How far ahead of t each command is. A command of c_2's step at world time T (t = T - 1 ms:
      % c_2's first step is at 1 ms) is taken by e_{2,1} at T + 1 ms and by E_2 at T + 3 ms, whose
      % drive executes it as a ramp over E_2's 2 ms period, sampled at the start of each 1 ms physics
      % step: reached at T + 6 ms = t + 7 ms. So the carriage is at x(T) at world time T, as the
      % scripted conveyor was (within 3 um over 4 s, tests/test_system.py).
      lead : real = 0.007
      ^0_O P_0 : P[0 <- O_0] = P[0 <- O_0](0.0, -0.1, 0.35)  % the ball at travel 0
      axis : V[0] = V[0](0, 1, 0)                            % the direction of travel
    }

    % the law of motion, from memory: x(t) = A (1 - cos 2 pi f t), commanded ahead of time
    function ^{c,e}f_{2,1} {
      ^e_y c_{2,1}^{i+1} = ^c c_2^i.A * (1 - cos(2 * \pi * ^c c_2^i.f * (^c c_2^i.t + ^c c_2^i.lead)))
    }
    function ^{c,c}f_{2,1} {
      ^c c_2^{i+1}.t = ^c c_2^i.t + period
    }
    % to a_1: the ball where the encoder says the carriage is, moving with the law's velocity
    % dx/dt = 2 pi f A sin(2 pi f t) along the axis of travel
    function ^{c,T}f_{2,1} {
      \omega = 2 * \pi * ^c c_2^i.f
      ^0 v_O = ^c c_2^i.axis * (^c c_2^i.A * \omega * sin(\omega * ^c c_2^i.t))
      ^0_O P_c : optional[P[0 <- O_c]] = ^c c_2^i.^0_O P_0 + ^c c_2^i.axis * ^e_x c_{2,1}^i
      ^T_y c_{2,1}^{i+1} = moving_point(^0_O P_c, ^0 v_O)
    }

    % the law keeps the carriage within its travel [0, 2A], and c_2's clock advances by its period
    invariant travel_within_the_law {
      assume: ^c c_2.A >= 0
      holds: ^e_y c_{2,1}^{i+1} >= -1e-12 and ^e_y c_{2,1}^{i+1} <= 2 * ^c c_2.A + 1e-12
    }
    invariant own_time_advances: ^c c_2^{i+1}.t == ^c c_2.t + period

    behaviour convey { ^{c,e}f_{2,1} ^{c,c}f_{2,1} ^{c,T}f_{2,1} }
  }
}
