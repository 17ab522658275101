// What a generated step (spec-compile --target cpp) is written in, in plain C++: the language's
// optional values (a lifted call is none when an argument is none), the ?? fallbacks a step took
// (by their index in the unit's SITES table), arithmetic with NumPy's meaning, the conversions
// between a value and the type of the buffer or field it is written to, and the step's times
// (now, new, age, origin, at) as the scheduler -- or a C++ host -- gives them. No Python: the
// nanobind adapter (easpec/generated.hpp) and the C++ host (easpec/host.hpp) both build on it.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <initializer_list>
#include <optional>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "easpec/frames.hpp"
#include "easpec/ops.hpp"

namespace easpec {
namespace gen {

using ops::Pose;
using ops::Vec3;
using ops::VecX;

// ---- optional values ---------------------------------------------------------------------
template <class T>
struct is_optional : std::false_type {};
template <class T>
struct is_optional<std::optional<T>> : std::true_type {};

template <class T>
struct optional_of {
  using type = std::optional<T>;
};
template <class T>
struct optional_of<std::optional<T>> {
  using type = std::optional<T>;
};

/// The value type behind an optional one (T for std::optional<T>, else T itself).
template <class T>
using value_t = typename frames::unoptional<T>::type;

/// ``None if a is None or ... else f()``: f's value (itself optional or not) when ``ready``.
template <class F>
auto when(bool ready, F&& f) -> typename optional_of<std::decay_t<decltype(f())>>::type {
  if (!ready) return std::nullopt;
  return f();
}

/// What one step reports besides its values: the ?? sites that fell back (by their index in the
/// unit's SITES table), and the real memory fields a write passed through unchanged (``x ?? m.f``
/// with x none: the adapter hands back the field's own Python object, an int staying an int).
struct Fallbacks {
  std::vector<int> hit;
  std::vector<const char*> kept;
  void operator()(int site) { hit.push_back(site); }
  void keep(const char* field) { kept.push_back(field); }
  bool was_kept(const char* field) const {
    for (const char* k : kept)
      if (std::strcmp(k, field) == 0) return true;
    return false;
  }
};

// ---- arithmetic with NumPy's meaning (element-wise on vectors) -------------------------------
template <class A>
constexpr bool is_dense = std::is_base_of_v<Eigen::DenseBase<A>, A>;

template <class A, class B>
auto add(const A& a, const B& b) {
  if constexpr (is_dense<A> && is_dense<B>) return (a.array() + b.array()).matrix().eval();
  else if constexpr (is_dense<A>) return (a.array() + b).matrix().eval();
  else if constexpr (is_dense<B>) return (a + b.array()).matrix().eval();
  else return a + b;
}
template <class A, class B>
auto sub(const A& a, const B& b) {
  if constexpr (is_dense<A> && is_dense<B>) return (a.array() - b.array()).matrix().eval();
  else if constexpr (is_dense<A>) return (a.array() - b).matrix().eval();
  else if constexpr (is_dense<B>) return (a - b.array()).matrix().eval();
  else return a - b;
}
template <class A, class B>
auto mul(const A& a, const B& b) {
  if constexpr (is_dense<A> && is_dense<B>) return (a.array() * b.array()).matrix().eval();
  else if constexpr (is_dense<A>) return (a.array() * b).matrix().eval();
  else if constexpr (is_dense<B>) return (a * b.array()).matrix().eval();
  else return a * b;
}
template <class A, class B>
auto div(const A& a, const B& b) {
  if constexpr (is_dense<A> || is_dense<B>) return (a.array() / b.array()).matrix().eval();
  else return ops::py::div(static_cast<double>(a), static_cast<double>(b));  // Python's ZeroDivisionError
}

/// A vector literal ``[a, b, ...]``: np.asarray(items, dtype=float64).
inline VecX vector(std::initializer_list<double> items) {
  VecX v(static_cast<Eigen::Index>(items.size()));
  Eigen::Index i = 0;
  for (double x : items) v[i++] = x;
  return v;
}

// ---- a value as the type of the buffer or field it goes to -------------------------------------
/// A generated record struct made from an op's record (``static T from(const ops::MovingPoint&)``).
template <class T, class = void>
struct from_moving_point : std::false_type {};
template <class T>
struct from_moving_point<T, std::void_t<decltype(T::from(std::declval<const ops::MovingPoint&>()))>>
    : std::true_type {};

/// A generated record struct made from estimation's ``tracked`` record (``static T from(const ops::Tracked&)``).
template <class T, class = void>
struct from_tracked : std::false_type {};
template <class T>
struct from_tracked<T, std::void_t<decltype(T::from(std::declval<const ops::Tracked&>()))>> : std::true_type {};

/// ``value`` as a ``To``: the same value (none stays none; a value given where an optional one is
/// expected is that value; an int where a real is, that number; ``moving_point``'s and
/// ``tracked``'s records as the unit's struct of the same fields).
template <class To, class From>
To as(const From& value) {
  if constexpr (std::is_same_v<To, From>) {
    return value;
  } else if constexpr (is_optional<To>::value) {
    using U = typename To::value_type;
    if constexpr (is_optional<From>::value) {
      if (!value.has_value()) return std::nullopt;
      return To(as<U>(*value));
    } else {
      return To(as<U>(value));
    }
  } else if constexpr (is_optional<From>::value) {
    if (!value.has_value()) throw std::invalid_argument("none where a value is required");
    return as<To>(*value);
  } else if constexpr (std::is_same_v<From, ops::MovingPoint> && from_moving_point<To>::value) {
    return To::from(value);
  } else if constexpr (std::is_same_v<From, ops::Tracked> && from_tracked<To>::value) {
    return To::from(value);
  } else {
    return To(value);
  }
}

// ---- the step's times ----------------------------------------------------------------------
/// What is known of the value in one input buffer at a step (runtime/agent.py:InputTimes):
/// when it was produced and the time of the oldest reading behind it (-1: never), whether it
/// arrived since the element's previous step, and ``lookup``, its history by origin (``at``;
/// empty: the step's context has no times, so ``at`` is none).
template <class V>
struct InputTime {
  std::int64_t produced_us = -1;
  std::int64_t origin_us = -1;
  bool fresh = false;
  std::function<std::optional<V>(std::int64_t)> lookup;
};

/// ``now``: the time of instant i in seconds (StepContext.now: now_us * 1e-6).
inline double seconds(std::int64_t us) { return static_cast<double>(us) * 1e-6; }
/// ``new(x)``: whether x received a value since the element's previous step.
template <class V>
bool is_new(const InputTime<V>& x) {
  return x.fresh;
}
/// ``age(x)``: seconds since x's value was produced, none when it never received one.
template <class V>
std::optional<double> age(std::int64_t now_us, const InputTime<V>& x) {
  if (x.produced_us < 0) return std::nullopt;
  return seconds(now_us - x.produced_us);
}
/// ``origin(x)``: the time (s) of the oldest reading behind x's value.
template <class V>
std::optional<double> origin(const InputTime<V>& x) {
  if (x.origin_us < 0) return std::nullopt;
  return seconds(x.origin_us);
}
/// ``age(x)`` or ``origin(x)`` of an input that is not optional: a real (the checker's type), there
/// at every step (an element runs once its inputs that are not optional hold values);
/// std::domain_error naming it if it is not (a step given no times).
inline double known(const std::optional<double>& t, const char* what) {
  if (!t) throw std::domain_error(std::string(what) + ": the input has no time (it never received a value)");
  return *t;
}
/// Python's int(round(t * 1e6)): half to even; ValueError for a NaN, OverflowError for an infinity.
inline std::int64_t round_us(double t) {
  const double us = t * 1e6;
  if (std::isnan(us)) throw std::domain_error("cannot convert float NaN to integer");
  if (std::isinf(us)) throw std::overflow_error("cannot convert float infinity to integer");
  if (!(us > -9.2e18 && us < 9.2e18)) throw std::overflow_error("the time is beyond the clock's range");
  return static_cast<std::int64_t>(std::nearbyint(us));
}
/// ``at(x, t)``: the value x held whose origin is the latest at or before t (none: its history
/// does not reach back to t, or the step has no times).
template <class V>
std::optional<V> at(const InputTime<V>& x, double t) {
  if (!x.lookup) return std::nullopt;
  return x.lookup(round_us(t));
}

/// runtime/agent.py:value_at over a history of (origin, value), oldest first.
template <class History>
auto value_at(const History& history, std::int64_t origin_us) -> std::decay_t<decltype(history.begin()->second)> {
  std::decay_t<decltype(history.begin()->second)> found{};
  std::int64_t latest = -1;
  for (const auto& [origin, value] : history) {
    if (latest <= origin && origin <= origin_us) {
      found = value;
      latest = origin;
    }
  }
  return found;
}

}  // namespace gen

// ---- the typed values' coordinates and arithmetic (easpec/frames.hpp): the ops' own -----------
namespace frames {
struct Ops {
  using Pose = ops::Pose;
  using Vec3 = ops::Vec3;
  static Pose compose(const Pose& a, const Pose& b) { return ops::compose(a, b); }
  static Pose inverse(const Pose& a) { return ops::inverse(a); }
  static Vec3 transform_point(const Pose& a, const Vec3& p) { return ops::transform_point(a, p); }
  static Vec3 rotate(const Pose& a, const Vec3& u) { return ops::rotate(a, u); }
  template <class X, class Y>
  static Vec3 add(const X& a, const Y& b) { return gen::add(a, b); }
  template <class X, class Y>
  static Vec3 sub(const X& a, const Y& b) { return gen::sub(a, b); }
  template <class X, class Y>
  static Vec3 mul(const X& a, const Y& b) { return gen::mul(a, b); }
  template <class X, class Y>
  static Vec3 div(const X& a, const Y& b) { return gen::div(a, b); }
};
}  // namespace frames
}  // namespace easpec
