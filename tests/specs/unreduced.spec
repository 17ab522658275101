% The position motion of spec/a1.spec (Fig. 8, one waypoint) with the bound missing: c_1 sends the
% increment toward the desired pose as it is, not reduced to what one period allows
% (realisable_increment). Its frames say so -- the increment goes to E_d, not E_{d'} -- but the
% buffers were declared to match, so the checker has nothing to object to. The invariant the
% paper's bounds imply, copied from spec/a1.spec, fails under spec-test with a counterexample
% (tests/test_spec_test.py; docs/testing.md reads it).

library geometry   = easpec.runtime.ops.geometry
library conditions = easpec.runtime.ops.conditions

operation pose(x: real, y: real, z: real, roll: real, pitch: real, yaw: real) -> T[?a <- ?b] = geometry.pose
operation translation_norm(t: T[?a <- ?b]) -> real = conditions.translation_norm
operation rotation_norm(t: T[?a <- ?b]) -> real = conditions.rotation_norm

agent a_1 {
  virtual effector e_{1,1} {                     % stands still: c_1 is what is tested
    period 2 ms
    input  ^c_x e_{1,1} : optional[T[E_c <- E_d]]
    output ^c_y e_{1,1} : optional[T[0 <- E_c]]
    memory ^e e_{1,1} { ^0_E T_c : T[0 <- E_c] = pose(0.80, 0.00, 0.55, 3.14159265, 0.0, 0.0) }
    function ^{e,c}f_{1,1} { ^c_y e_{1,1}^{i+1} = ^e e_{1,1}^i.^0_E T_c }
  }

  control subsystem c_1 {
    period 2 ms phase 1 ms
    input  ^e_x c_{1,1} : optional[T[0 <- E_c]] within 10 ms
    output ^e_y c_{1,1} : optional[T[E_c <- E_d]]
    memory ^c c_1 {
      ^0_E T_d   : T[0 <- E_d] = pose(0.70, 0.10, 0.50, 3.14159265, 0.0, 0.3)
      v_max      : real = 0.3                   % the bounds of MRROC++'s object follower
      \omega_max : real = 0.5
    }
    function ^{c,e}f_{1,1} {
      ^e_y c_{1,1}^{i+1} = ^e_x c_{1,1}^i^{-1} * ^c c_1^i.^0_E T_d     % not reduced
    }

    invariant increment_within_bounds {
      assume: ^c c_1.v_max >= 0 and ^c c_1.\omega_max >= 0
      holds: (translation_norm(^e_y c_{1,1}^{i+1}) ?? 0) <= ^c c_1.v_max * period + 1e-9 and
          (rotation_norm(^e_y c_{1,1}^{i+1}) ?? 0) <= ^c c_1.\omega_max * period + 1e-9
    }
    behaviour position { ^{c,e}f_{1,1} }
  }
}
