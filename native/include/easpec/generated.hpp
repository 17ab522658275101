// What the C++ that spec-compile --target cpp writes is written in: reading a step's inputs and
// memory from the Python records the scheduler gives it, the language's optional values (a lifted
// call is none when an argument is none), its ?? fallbacks (counted per spec line, by the Python
// side, as the Python target counts them), its arithmetic with NumPy's meaning, and the values
// handed back. The operations themselves are easpec/ops.hpp's twins of the Python ones.
#pragma once

#include <cstdint>
#include <initializer_list>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <unordered_map>
#include <utility>
#include <vector>

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "easpec/model_io.hpp"
#include "easpec/ops.hpp"

namespace easpec {
namespace gen {

namespace nb = nanobind;
using ops::Pose;
using ops::Vec3;
using ops::VecX;

// ---- optional values ---------------------------------------------------------------------
template <class T>
struct optional_of {
  using type = std::optional<T>;
};
template <class T>
struct optional_of<std::optional<T>> {
  using type = std::optional<T>;
};

/// ``None if a is None or ... else f()``: f's value (itself optional or not) when ``ready``.
template <class F>
auto when(bool ready, F&& f) -> typename optional_of<std::decay_t<decltype(f())>>::type {
  if (!ready) return std::nullopt;
  return f();
}

/// The ?? sites that fell back in one step, by their index in the module's SITES table.
struct Fallbacks {
  std::vector<int> hit;
  void operator()(int site) { hit.push_back(site); }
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

// ---- reading the step's records ------------------------------------------------------------
template <class T>
struct is_optional : std::false_type {};
template <class T>
struct is_optional<std::optional<T>> : std::true_type {};

/// A generated record struct reads itself (``static T from_python(nb::handle)``).
template <class T, class = void>
struct is_record : std::false_type {};
template <class T>
struct is_record<T, std::void_t<decltype(T::from_python(std::declval<nb::handle>()))>> : std::true_type {};

/// A Python value as the C++ type T: none stays none for an optional type.
template <class T>
T cast(nb::handle value) {
  if constexpr (is_optional<T>::value) {
    if (value.is_none()) return std::nullopt;
    return cast<typename T::value_type>(value);
  } else if constexpr (is_record<T>::value) {
    return T::from_python(value);
  } else {
    return nb::cast<T>(value);
  }
}

/// A buffer or memory field of a record (``x.E_x``).
template <class T>
T read(nb::handle record, const char* field) {
  return cast<T>(record.attr(field));
}

/// A field of a Python Record value (``r["F"]``).
template <class T>
T field(nb::handle record, const char* name) {
  return cast<T>(record[name]);
}

/// A vector literal ``[a, b, ...]``: np.asarray(items, dtype=float64).
inline VecX vector(std::initializer_list<double> items) {
  VecX v(static_cast<Eigen::Index>(items.size()));
  Eigen::Index i = 0;
  for (double x : items) v[i++] = x;
  return v;
}

// ---- the step's times, from the scheduler's step context (runtime/agent.py:StepContext) -----
/// ``now``: ctx.now, the time of instant i in seconds.
inline double now(nb::handle ctx) { return nb::cast<double>(ctx.attr("now")); }
/// ``new(x)``: whether x received a value since the element's previous step.
inline bool is_new(nb::handle ctx, const char* slot) { return nb::cast<bool>(ctx.attr("new")(slot)); }
/// ``age(x)``, ``origin(x)``: seconds, none when x never received a value.
inline std::optional<double> age(nb::handle ctx, const char* slot) {
  return cast<std::optional<double>>(ctx.attr("age")(slot));
}
inline std::optional<double> origin(nb::handle ctx, const char* slot) {
  return cast<std::optional<double>>(ctx.attr("origin")(slot));
}
/// ``at(x, t)``: the value x held at time t, from the buffer's history (none: not that far back).
template <class T>
T at(nb::handle ctx, const char* slot, double t) {
  return cast<T>(ctx.attr("at")(slot, t));
}

/// The C++ twin of a Python KinematicModel (runtime/ops/kinematics.py), made once per model from
/// its Pinocchio text archive; the Python model is kept alive with it.
inline ops::KinematicModel& model(nb::handle record, const char* field) {
  struct Kept {
    nb::object python;
    std::unique_ptr<ops::KinematicModel> native;
  };
  // never destroyed: its Python references must not be released after the interpreter has ended
  static auto& models = *new std::unordered_map<PyObject*, Kept>();
  nb::object py = record.attr(field);
  auto found = models.find(py.ptr());
  if (found == models.end()) {
    std::string archive = nb::cast<std::string>(py.attr("model").attr("saveToString")());
    std::string frame = nb::cast<std::string>(py.attr("frame"));
    auto native = std::make_unique<ops::KinematicModel>(ops::model_from_archive(archive), frame);
    found = models.emplace(py.ptr(), Kept{py, std::move(native)}).first;
  }
  return *found->second.native;
}

// ---- handing values back ---------------------------------------------------------------------
/// runtime/values.py:Record, the class a record value is.
inline nb::handle record_type() {
  static nb::object type = nb::module_::import_("easpec.runtime.values").attr("Record");  // kept for the process
  return type;
}

template <class T>
nb::object to_python(const T& value) {
  if constexpr (is_record<T>::value) return value.to_python();
  else return nb::cast(value);
}
inline nb::object to_python(const ops::MovingPoint& value) {
  return record_type()(nb::arg("position") = nb::cast(value.position), nb::arg("velocity") = nb::cast(value.velocity));
}
template <class T>
nb::object to_python(const std::optional<T>& value) {
  return value.has_value() ? to_python(*value) : nb::none();
}

}  // namespace gen
}  // namespace easpec
