% Conditional expressions in both targets: numbers, a none branch, a ?? of a computed value in a
% branch (counted only when taken), a call made none by a computed none argument, poses with
% frames in the branches, a conditional nested in a branch; and calls of operations written here
% that a none argument makes none (a conditional testing the arguments: the body reads them as values,
% their frames bound by the call: aim).
library geometry   = easpec.runtime.ops.geometry
library conditions = easpec.runtime.ops.conditions
operation pose(x: real, y: real, z: real, roll: real, pitch: real, yaw: real) -> T[?a <- ?b] = geometry.pose
operation translation_norm(t: T[?a <- ?b]) -> real = conditions.translation_norm
operation aligned(p: P[?a <- ?b]) -> T[?a <- ?b] = geometry.aligned

agent a_1 {
  control subsystem c_1 {
    period 2 ms
    memory ^c c_1 {
      n : int = 0
      s : real = 1
      q : optional[real] = none
      g : real = 0
      ^0_E T : T[0 <- E] = pose(0.1, 0.2, 0.3, 0, 0, 0)
      ^E_G T : T[E <- G] = pose(0, 0, 0.1, 0, 0, 0)
      ^0_G T : optional[T[0 <- G]] = none
      d : real = 0
      r : optional[real] = none
      h : real = 0
      ^0_O P : optional[P[0 <- O]] = none
      ^0_A T : T[0 <- O] = pose(0, 0, 0.5, 0, 0, 0)
    }
    operation twice(x: real) -> real {
      return 2 * x + ^c c_1^i.s
    }
    operation aim(p: P[?a <- ?b]) -> T[?a <- ?b] {
      return aligned(p)
    }
    operation sum(x: real, y: real) -> real {
      return x + y
    }
    operation far(p: T[?a <- ?b]) -> real {
      d = translation_norm(p)
      return 2 * d
    }
    function ^{c,c}f_{1,1} {
      ^c c_1^{i+1}.s = if ^c c_1^i.n > 0 then ^c c_1^i.s / ^c c_1^i.n else (^c c_1^i.q ?? 2)
      ^c c_1^{i+1}.n = if ^c c_1^i.n > 0 then ^c c_1^i.n - 1 else ^c c_1^i.n + 3
      ^c c_1^{i+1}.g = if ^c c_1^i.s > 0.5 then (^c c_1^i.q * 2 + 1) ?? ^c c_1^i.g else (if ^c c_1^i.n == 1 then 0 else -1)
      ^c c_1^{i+1}.q = if ^c c_1^i.n > 1 then none else ^c c_1^i.s
      ^c c_1^{i+1}.^0_G T = if translation_norm(^c c_1^i.^0_E T) < 1 then ^c c_1^i.^0_E T * ^c c_1^i.^E_G T else ^c c_1^i.^0_G T
      ^c c_1^{i+1}.d = if ^c c_1^i.n > 2 then translation_norm(^c c_1^i.^0_G T) ?? ^c c_1^i.d else 1
      ^c c_1^{i+1}.h = twice(^c c_1^i.q) ?? sum(^c c_1^i.q, ^c c_1^i.r) ?? far(^c c_1^i.^0_G T) ?? ^c c_1^i.h
      ^c c_1^{i+1}.r = if ^c c_1^i.n == 2 then ^c c_1^i.h else ^c c_1^i.r
      ^c c_1^{i+1}.^0_A T = aim(^c c_1^i.^0_O P) ?? ^c c_1^i.^0_A T
      ^c c_1^{i+1}.^0_O P = ^c c_1^i.^0_O P
    }
    behaviour b { ^{c,c}f_{1,1} }
  }
}
