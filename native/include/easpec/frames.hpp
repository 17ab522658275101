// Frames as C++ types (issue 23): the spec's T[A <- B], P[A <- B] and V[A] as distinct types of
// the generated steps, so that the C++ compiler checks the frames of their compositions as the
// checker did. A frame is a tag type (the unit writes one per spec frame: `struct F_E_p`);
// `T<A, B>` is the pose of B in A, `P<A, O>` the position of O's origin in A, `V<A>` a free vector
// in A, each holding its coordinates in `.v` (the ops' own `ops::Pose`, `ops::Vec3`). The typed
// operations check the frames (a static_assert naming them) and call exactly the ops a step
// called before (compose, inverse, transform_point, rotate, the element-wise add/sub/mul/div), so
// the arithmetic is the same, bit for bit.
//
// This header is on purpose free of Eigen and Pinocchio: the coordinates' types and the
// arithmetic come from `Rep` (a template parameter, `frames::Ops` by default, which
// easpec/step.hpp defines on easpec/ops.hpp), so a frame error compiles in a fraction of a second.
#pragma once

#include <optional>
#include <type_traits>
#include <utility>

namespace easpec {
namespace frames {

/// The coordinates' types and arithmetic of the typed values (easpec/step.hpp: ops.hpp's).
struct Ops;

template <class A, class B, class Rep = Ops>
struct T {  // the pose of frame B in frame A: ^A_B T
  typename Rep::Pose v;
};
template <class A, class O, class Rep = Ops>
struct P {  // the position of O's origin in A: ^A P_O (orientation undetermined)
  typename Rep::Vec3 v;
};
template <class A, class Rep = Ops>
struct V {  // a free vector in A: rotated, never translated
  typename Rep::Vec3 v;
};

/// A frame an operation's signature leaves free (``-> T[?c <- ?r]``, ?r bound by where the value
/// goes, which the checker checked): it matches any frame, the others only themselves.
struct Free {};
template <class A, class B>
constexpr bool same_frame = std::is_same_v<A, B> || std::is_same_v<A, Free> || std::is_same_v<B, Free>;

/// The frame of instant i+1 that a frame of instant i is (X_c, X_d' -> X_p -> X_pp): a tag's
/// `using next = ...`, else itself.
template <class F, class = void>
struct next {
  using type = F;
};
template <class F>
struct next<F, std::void_t<typename F::next>> {
  using type = typename F::next;
};
template <class F>
using next_t = typename next<F>::type;

template <class X>
struct shifted {
  using type = X;
};
template <class A, class B, class R>
struct shifted<T<A, B, R>> {
  using type = T<next_t<A>, next_t<B>, R>;
};
template <class A, class B, class R>
struct shifted<P<A, B, R>> {
  using type = P<next_t<A>, next_t<B>, R>;
};
template <class A, class R>
struct shifted<V<A, R>> {
  using type = V<next_t<A>, R>;
};

/// Whether a value of type X may go where a W is wanted: the same kind, each frame the same (or free).
template <class X, class W>
struct matches : std::false_type {};
template <class A, class B, class C, class D, class R>
struct matches<T<A, B, R>, T<C, D, R>> : std::bool_constant<same_frame<A, C> && same_frame<B, D>> {};
template <class A, class B, class C, class D, class R>
struct matches<P<A, B, R>, P<C, D, R>> : std::bool_constant<same_frame<A, C> && same_frame<B, D>> {};
template <class A, class C, class R>
struct matches<V<A, R>, V<C, R>> : std::bool_constant<same_frame<A, C>> {};

template <class X>
struct unoptional {
  using type = X;
};
template <class X>
struct unoptional<std::optional<X>> {
  using type = X;
};

// ---- the typed operations: the checker's frame rules ------------------------------------------
/// ^A_B T ^B_C T = ^A_C T: the inner frames must be the same.
template <class A, class B, class C, class D, class R>
T<A, D, R> compose(const T<A, B, R>& a, const T<C, D, R>& b) {
  static_assert(same_frame<B, C>,
                "frames::compose(T<A, B>, T<C, D>): the inner frames B and C differ (see 'with B = ..., C = ...')");
  return {R::compose(a.v, b.v)};
}
/// (^A_B T)^-1 = ^B_A T.
template <class A, class B, class R>
T<B, A, R> inverse(const T<A, B, R>& a) {
  return {R::inverse(a.v)};
}
/// ^A_B T ^B P_O = ^A P_O: the point must be in the pose's inner frame.
template <class A, class B, class C, class O, class R>
P<A, O, R> transform_point(const T<A, B, R>& a, const P<C, O, R>& p) {
  static_assert(same_frame<B, C>,
                "frames::transform_point(T<A, B>, P<C, O>): the point is not in the pose's frame B "
                "(see 'with B = ..., C = ...')");
  return {R::transform_point(a.v, p.v)};
}
/// ^A_B T ^B V = ^A V (the rotation only).
template <class A, class B, class C, class R>
V<A, R> rotate(const T<A, B, R>& a, const V<C, R>& u) {
  static_assert(same_frame<B, C>,
                "frames::rotate(T<A, B>, V<C>): the vector is not in the pose's frame B (see 'with B = ..., C = ...')");
  return {R::rotate(a.v, u.v)};
}
/// V[A] + V[A], V[A] - V[A] = V[A]; P[A <- B] - P[A <- C] = V[A].
template <class A, class C, class R>
V<A, R> add(const V<A, R>& a, const V<C, R>& b) {
  static_assert(same_frame<A, C>, "frames::add(V<A>, V<C>): vectors of two frames (see 'with A = ..., C = ...')");
  return {R::add(a.v, b.v)};
}
template <class A, class C, class R>
V<A, R> sub(const V<A, R>& a, const V<C, R>& b) {
  static_assert(same_frame<A, C>, "frames::sub(V<A>, V<C>): vectors of two frames (see 'with A = ..., C = ...')");
  return {R::sub(a.v, b.v)};
}
template <class A, class B, class C, class D, class R>
V<A, R> sub(const P<A, B, R>& a, const P<C, D, R>& b) {
  static_assert(same_frame<A, C>, "frames::sub(P<A, B>, P<C, D>): points of two frames (see 'with A = ..., C = ...')");
  return {R::sub(a.v, b.v)};
}
/// V[A] k, k V[A], V[A] / k = V[A] (k a number).
template <class A, class K, class R, class = std::enable_if_t<std::is_arithmetic_v<K>>>
V<A, R> mul(const V<A, R>& a, K k) {
  return {R::mul(a.v, k)};
}
template <class A, class K, class R, class = std::enable_if_t<std::is_arithmetic_v<K>>>
V<A, R> mul(K k, const V<A, R>& a) {
  return {R::mul(k, a.v)};
}
template <class A, class K, class R, class = std::enable_if_t<std::is_arithmetic_v<K>>>
V<A, R> div(const V<A, R>& a, K k) {
  return {R::div(a.v, k)};
}

// ---- crossing: the ops' and the structs' plain coordinates ------------------------------------
/// A plain value (an op's result, a struct's field) as the typed ``W``; none stays none.
template <class W, class X>
W typed(const X& x) {
  return W{x};
}
template <class W, class X>
std::optional<W> typed(const std::optional<X>& x) {
  if (!x.has_value()) return std::nullopt;
  return W{*x};
}

/// A typed value's plain coordinates (what an op and a struct take); none stays none.
template <class X>
const X& raw(const X& x) {
  return x;
}
template <class A, class B, class R>
const typename R::Pose& raw(const T<A, B, R>& x) {
  return x.v;
}
template <class A, class B, class R>
const typename R::Vec3& raw(const P<A, B, R>& x) {
  return x.v;
}
template <class A, class R>
const typename R::Vec3& raw(const V<A, R>& x) {
  return x.v;
}
template <class X>
auto raw(const std::optional<X>& x) -> std::optional<std::decay_t<decltype(raw(*x))>> {
  if (!x.has_value()) return std::nullopt;
  return raw(*x);
}

/// A value written to an output buffer of type ``W`` (or optional W): its frames must be W's.
template <class W, class X>
decltype(auto) out(const X& x) {
  using U = typename unoptional<X>::type;
  static_assert(matches<U, W>::value,
                "frames::out<W, X>: the value written has other frames than its buffer's (see 'with W = ..., X = ...')");
  return raw(x);
}
/// A value written to a memory field of type ``W``: W's frames, or those of instant i that W's are
/// at i+1 (E_c, E_d' -> E_p; E_p -> E_pp).
template <class W, class X>
decltype(auto) stored(const X& x) {
  using U = typename unoptional<X>::type;
  static_assert(matches<U, W>::value || matches<typename shifted<U>::type, W>::value,
                "frames::stored<W, X>: the value stored has other frames than its memory field's, at i or "
                "(shifted to) i+1 (see 'with W = ..., X = ...')");
  return raw(x);
}

}  // namespace frames
}  // namespace easpec
