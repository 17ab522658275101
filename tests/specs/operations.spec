% Operations written in the spec (tests/test_operations.py): pure and frame-generic ones, ones of
% c_1 that read its memory, a call lifted over an optional argument; invariants say by hand what
% each call is, and spec-test checks them on drawn snapshots.
library geometry   = easpec.runtime.ops.geometry
library conditions = easpec.runtime.ops.conditions
operation pose(x: real, y: real, z: real, roll: real, pitch: real, yaw: real) -> T[?a <- ?b] = geometry.pose
operation aligned(p: P[?a <- ?b]) -> T[?a <- ?b] = geometry.aligned
operation translation_norm(t: T[?a <- ?b]) -> real = conditions.translation_norm

% pure and frame-generic: checked once, with ?a, ?o, ?d frames of their own
operation offset(p: P[?a <- ?o], t: T[?o <- ?d]) -> T[?a <- ?d] {
  return aligned(p) * t
}
operation doubled(x: real) -> real {
  y = x + x
  return y
}
agent a_1 {
  control subsystem c_1 {
    period 2 ms
    memory ^c c_1 {
      ^0_C T : T[0 <- C] = pose(0, 0, 1, 0, 0, 0)
      ^O_E T : T[O_c <- E_d] = pose(0, 0, 0.25, 0, 0, 0)
      ^C_O P : optional[P[C <- O_c]] = none
      gain : real = 2
      n : real = 0
      ^0_E T_d : optional[T[0 <- E_d]] = none
    }
    % reads c_1's memory at instant i
    operation ball() -> optional[P[0 <- O_c]] {
      return ^c c_1^i.^0_C T * ^c c_1^i.^C_O P
    }
    operation scaled(x: real) -> real {
      return doubled(x) * ^c c_1^i.gain
    }
    function ^{c,c}f_{1,1} {
      % offset's p may not be none, ball() may: the call is none when it is
      ^c c_1^{i+1}.^0_E T_d = offset(ball(), ^c c_1^i.^O_E T)
      ^c c_1^{i+1}.n = scaled(^c c_1^i.n) + (translation_norm(^c c_1^i.^0_E T_d) ?? 0)
    }
    behaviour b { ^{c,c}f_{1,1} }
    % what the operations are, said again by hand: spec-test checks it on every drawn snapshot
    invariant lifted_when_none {
      holds: (^c c_1^{i+1}.^0_E T_d is none) == (^c c_1.^C_O P is none)
    }
    invariant expanded_as_written {
      holds: ^c c_1^{i+1}.n == (^c c_1.n + ^c c_1.n) * ^c c_1.gain + (translation_norm(^c c_1.^0_E T_d) ?? 0)
    }
    invariant composed_as_written {
      holds: (translation_norm((^c c_1^{i+1}.^0_E T_d ?? pose(0, 0, 0, 0, 0, 0))^{-1} *
          (aligned(^c c_1.^0_C T * ^c c_1.^C_O P) * ^c c_1.^O_E T)) ?? 0) < 1e-12
    }
  }
}
